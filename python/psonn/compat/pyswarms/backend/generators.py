"""Initial positions and velocities, drawn from ``np.random`` as pyswarms draws them."""

from __future__ import annotations

from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

from .swarms import Swarm

Bounds = Tuple[Sequence[float], Sequence[float]]


def generate_swarm(
    n_particles: int,
    dimensions: int,
    bounds: Optional[Bounds] = None,
    center: float = 1.0,
    init_pos: Optional[np.ndarray] = None,
) -> np.ndarray:
    """Positions uniform in the bounds (in [0, 1) without them), scaled by ``center``; or
    ``init_pos``, which must lie inside the bounds when both are given."""
    if init_pos is not None:
        init_pos = np.asarray(init_pos, dtype=float)
        if bounds is not None:
            lb, ub = (np.asarray(b, dtype=float) for b in bounds)
            if not (np.all(lb <= init_pos) and np.all(init_pos <= ub)):
                raise ValueError("init_pos is outside the bounds")
        return init_pos
    if bounds is None:
        return center * np.random.uniform(0.0, 1.0, size=(n_particles, dimensions))
    lb, ub = (np.asarray(b, dtype=float) for b in bounds)
    if lb.shape != (dimensions,) or ub.shape != (dimensions,):
        raise ValueError(
            f"bounds must be two arrays of shape ({dimensions},), got {lb.shape} and {ub.shape}"
        )
    low = np.repeat(lb[np.newaxis, :], n_particles, axis=0)
    high = np.repeat(ub[np.newaxis, :], n_particles, axis=0)
    return center * np.random.uniform(low=low, high=high, size=(n_particles, dimensions))


def generate_velocity(
    n_particles: int, dimensions: int, clamp: Optional[Tuple[float, float]] = None
) -> np.ndarray:
    """Velocities uniform in ``clamp`` (in [0, 1) without it)."""
    low, high = (0.0, 1.0) if clamp is None else clamp
    return (high - low) * np.random.random_sample(size=(n_particles, dimensions)) + low


def create_swarm(
    n_particles: int,
    dimensions: int,
    discrete: bool = False,
    binary: bool = False,
    options: Optional[Dict[str, Any]] = None,
    bounds: Optional[Bounds] = None,
    center: float = 1.0,
    init_pos: Optional[np.ndarray] = None,
    clamp: Optional[Tuple[float, float]] = None,
) -> Swarm:
    """A :class:`Swarm` of continuous positions from :func:`generate_swarm` and velocities from
    :func:`generate_velocity`. Discrete and binary swarms are refused: psonn's swarms are
    continuous."""
    if discrete or binary:
        raise ValueError("discrete and binary swarms are not in psonn: its swarms are continuous")
    position = generate_swarm(n_particles, dimensions, bounds, center, init_pos)
    velocity = generate_velocity(n_particles, dimensions, clamp)
    return Swarm(position, velocity, options={} if options is None else options)
