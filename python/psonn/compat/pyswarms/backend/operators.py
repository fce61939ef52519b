"""One step of PSO on a :class:`Swarm`: personal bests, velocities (eq. (1)), positions
(eq. (2)), costs."""

from __future__ import annotations

import functools
from typing import Any, Callable, Optional, Tuple

import numpy as np

from .handlers import BoundaryHandler, VelocityHandler
from .swarms import Swarm


def compute_pbest(swarm: Swarm) -> Tuple[np.ndarray, np.ndarray]:
    """The personal bests after this iteration's costs: a particle's position and cost where
    ``current_cost`` is strictly below ``pbest_cost``, its old best elsewhere."""
    better = swarm.current_cost < swarm.pbest_cost
    pos = np.where(better[:, np.newaxis], swarm.position, swarm.pbest_pos)
    cost = np.where(better, swarm.current_cost, swarm.pbest_cost)
    return pos, cost


def compute_velocity(
    swarm: Swarm,
    clamp: Optional[Tuple[float, float]],
    vh: VelocityHandler,
    bounds: Optional[Tuple[Any, Any]] = None,
) -> np.ndarray:
    """Eq. (1): w v + c1 r1 (pbest − x) + c2 r2 (best − x), r1 and r2 uniform per particle and
    dimension, then the velocity handler (``clamp``: the velocity's range)."""
    try:
        c1, c2, w = (swarm.options[k] for k in ("c1", "c2", "w"))
    except KeyError as e:
        raise KeyError(f"swarm.options needs c1, c2 and w: {e.args[0]} is missing") from None
    shape = swarm.position.shape
    cognitive = c1 * np.random.uniform(0, 1, shape) * (swarm.pbest_pos - swarm.position)
    social = c2 * np.random.uniform(0, 1, shape) * (swarm.best_pos - swarm.position)
    velocity = w * swarm.velocity + cognitive + social
    return vh(velocity, clamp, position=swarm.position, bounds=bounds)


def compute_position(
    swarm: Swarm, bounds: Optional[Tuple[Any, Any]], bh: BoundaryHandler
) -> np.ndarray:
    """Eq. (2): x + v, then the boundary handler where bounds are given."""
    position = swarm.position + swarm.velocity
    return position if bounds is None else bh(position, bounds)


def compute_objective_function(
    swarm: Swarm, objective_func: Callable[..., np.ndarray], pool: Any = None, **kwargs: Any
) -> np.ndarray:
    """The objective of every position (its keywords passed on); with a
    ``multiprocessing.Pool``, the positions split into one block per process."""
    if pool is None:
        return objective_func(swarm.position, **kwargs)
    blocks = np.array_split(swarm.position, pool._processes)
    return np.concatenate(pool.map(functools.partial(objective_func, **kwargs), blocks))
