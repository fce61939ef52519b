"""Who a particle learns from: pyswarms' ``Star`` (the whole swarm) and ``Ring`` (its k
nearest particles by distance)."""

from __future__ import annotations

import abc
from typing import Any, Optional, Tuple

import numpy as np

from . import operators
from .handlers import BoundaryHandler, VelocityHandler
from .swarms import Swarm


class Topology(abc.ABC):
    """A neighbourhood: its best (:meth:`compute_gbest`) and the step (velocity, position).
    ``static`` keeps the first neighbourhoods; ``neighbor_idx`` holds them."""

    def __init__(self, static: bool, **kwargs: Any) -> None:
        self.static = static
        self.neighbor_idx: Optional[np.ndarray] = None

    @abc.abstractmethod
    def compute_gbest(self, swarm: Swarm, **kwargs: Any) -> Tuple[np.ndarray, float]:
        """The best position each particle learns from, and the best cost among them."""

    def compute_velocity(
        self,
        swarm: Swarm,
        clamp: Optional[Tuple[float, float]] = None,
        vh: Optional[VelocityHandler] = None,
        bounds: Optional[Tuple[Any, Any]] = None,
    ) -> np.ndarray:
        """Eq. (1) toward ``swarm.best_pos`` (default handler: unmodified)."""
        vh = VelocityHandler("unmodified") if vh is None else vh
        return operators.compute_velocity(swarm, clamp, vh, bounds)

    def compute_position(
        self,
        swarm: Swarm,
        bounds: Optional[Tuple[Any, Any]] = None,
        bh: Optional[BoundaryHandler] = None,
    ) -> np.ndarray:
        """Eq. (2) (default handler: periodic, pyswarms' default)."""
        bh = BoundaryHandler("periodic") if bh is None else bh
        return operators.compute_position(swarm, bounds, bh)


class Star(Topology):
    """Every particle learns from the swarm's best personal best (global-best PSO)."""

    def __init__(self, static: Any = None, **kwargs: Any) -> None:
        super().__init__(static=True)

    def compute_gbest(self, swarm: Swarm, **kwargs: Any) -> Tuple[np.ndarray, float]:
        """The best personal best where it is below ``swarm.best_cost``, else the swarm's best."""
        if self.neighbor_idx is None:
            self.neighbor_idx = np.tile(np.arange(swarm.n_particles), (swarm.n_particles, 1))
        best = int(np.argmin(swarm.pbest_cost))
        if swarm.pbest_cost[best] < swarm.best_cost:
            return swarm.pbest_pos[best], float(swarm.pbest_cost[best])
        return swarm.best_pos, swarm.best_cost


class Ring(Topology):
    """Each particle learns from the best personal best among its ``k`` nearest particles
    (itself included) in the Minkowski ``p``-norm, found anew each call unless ``static``."""

    def __init__(self, static: bool = False) -> None:
        super().__init__(static)

    def compute_gbest(
        self, swarm: Swarm, p: float = 2, k: int = 1, **kwargs: Any
    ) -> Tuple[np.ndarray, float]:
        """Per particle, its neighbourhood's best personal best (particles × dimensions), and
        the lowest cost among those."""
        n = swarm.n_particles
        if not 1 <= k <= n:
            raise ValueError(f"k must be 1 to the {n} particles, got {k}")
        if self.neighbor_idx is None or not self.static:
            diff = swarm.position[:, None, :] - swarm.position[None, :, :]
            if p == np.inf:
                dist = np.abs(diff).max(axis=2)
            else:
                dist = (np.abs(diff) ** p).sum(axis=2)
            self.neighbor_idx = np.argsort(dist, axis=1, kind="stable")[:, :k]
        idx = self.neighbor_idx
        best = idx[np.arange(n), swarm.pbest_cost[idx].argmin(axis=1)]
        return swarm.pbest_pos[best], float(np.min(swarm.pbest_cost[best]))
