"""The state a hand-written PSO loop carries: pyswarms' ``Swarm``."""

from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np


class Swarm:
    """Positions and velocities (particles × dimensions), the options (``c1``, ``c2``, ``w``),
    personal bests and the swarm's best.

    ``pbest_pos`` starts as the positions, ``pbest_cost`` and ``current_cost`` empty,
    ``best_cost`` at infinity, as in pyswarms; the loop fills them.
    """

    def __init__(
        self,
        position: np.ndarray,
        velocity: np.ndarray,
        n_particles: Optional[int] = None,
        dimensions: Optional[int] = None,
        options: Optional[Dict[str, Any]] = None,
        pbest_pos: Optional[np.ndarray] = None,
        best_pos: Optional[np.ndarray] = None,
        pbest_cost: Optional[np.ndarray] = None,
        best_cost: float = np.inf,
        current_cost: Optional[np.ndarray] = None,
    ) -> None:
        position = np.asarray(position, dtype=float)
        velocity = np.asarray(velocity, dtype=float)
        if position.ndim != 2:
            raise ValueError(f"position must be particles × dimensions, got shape {position.shape}")
        if velocity.shape != position.shape:
            raise ValueError(
                f"velocity must have the positions' shape {position.shape}, got {velocity.shape}"
            )
        self.position = position
        self.velocity = velocity
        self.n_particles = position.shape[0] if n_particles is None else int(n_particles)
        self.dimensions = position.shape[1] if dimensions is None else int(dimensions)
        self.options = {} if options is None else dict(options)
        self.pbest_pos = position.copy() if pbest_pos is None else np.asarray(pbest_pos, float)
        self.best_pos = np.array([]) if best_pos is None else np.asarray(best_pos, float)
        self.pbest_cost = np.array([]) if pbest_cost is None else np.asarray(pbest_cost, float)
        self.best_cost = best_cost
        self.current_cost = (
            np.array([]) if current_cost is None else np.asarray(current_cost, float)
        )

    def __repr__(self) -> str:
        return (
            f"Swarm(n_particles={self.n_particles}, dimensions={self.dimensions}, "
            f"best_cost={self.best_cost}, options={self.options})"
        )
