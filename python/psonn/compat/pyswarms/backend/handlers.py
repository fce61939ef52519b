"""What happens to a particle that leaves the bounds (:class:`BoundaryHandler`) and to its
velocity (:class:`VelocityHandler`): pyswarms' strategies, by name."""

from __future__ import annotations

from typing import Any, Callable, Dict, Optional, Tuple

import numpy as np


def _bounds(bounds: Tuple[Any, Any]) -> Tuple[np.ndarray, np.ndarray]:
    lb, ub = bounds
    return np.asarray(lb, dtype=float), np.asarray(ub, dtype=float)


class _Strategies:
    """A handler: a strategy chosen by name among the public methods; ``memory`` keeps the
    last positions for the strategies that need them."""

    kind = "handler"

    def __init__(self, strategy: str) -> None:
        known = self._known()
        if strategy not in known:
            raise ValueError(
                f"unknown {self.kind} strategy '{strategy}'; choose one of {sorted(known)}"
            )
        self.strategy = strategy
        self.memory: Optional[np.ndarray] = None

    def _known(self) -> Dict[str, Callable[..., np.ndarray]]:
        return {
            name: getattr(self, name)
            for name in dir(type(self))
            if not name.startswith("_") and name not in ("kind", "strategy", "memory")
        }

    def _apply(self, *args: Any, **kwargs: Any) -> np.ndarray:
        result: np.ndarray = getattr(self, self.strategy)(*args, **kwargs)
        return result


class BoundaryHandler(_Strategies):
    """``BoundaryHandler(strategy)(position, bounds)``: the positions brought back inside."""

    kind = "boundary"

    def __call__(self, position: np.ndarray, bounds: Tuple[Any, Any], **kwargs: Any) -> np.ndarray:
        return self._apply(np.array(position, dtype=float), bounds)

    def nearest(self, position: np.ndarray, bounds: Tuple[Any, Any]) -> np.ndarray:
        """Onto the bound it crossed."""
        lb, ub = _bounds(bounds)
        return np.clip(position, lb, ub)

    def reflective(self, position: np.ndarray, bounds: Tuple[Any, Any]) -> np.ndarray:
        """Mirrored in the bound it crossed, again until inside."""
        lb, ub = _bounds(bounds)
        lb, ub = np.broadcast_to(lb, position.shape), np.broadcast_to(ub, position.shape)
        while True:
            low, high = position < lb, position > ub
            if not (low.any() or high.any()):
                return position
            position = np.where(low, 2 * lb - position, position)
            position = np.where(high, 2 * ub - position, position)

    def periodic(self, position: np.ndarray, bounds: Tuple[Any, Any]) -> np.ndarray:
        """Back in from the other side, by as far as it went out (modulo the width)."""
        lb, ub = _bounds(bounds)
        lb, ub = np.broadcast_to(lb, position.shape), np.broadcast_to(ub, position.shape)
        width = np.abs(ub - lb)
        low, high = position < lb, position > ub
        position = np.where(low, ub - np.mod(lb - position, width), position)
        return np.where(high, lb + np.mod(position - ub, width), position)

    def random(self, position: np.ndarray, bounds: Tuple[Any, Any]) -> np.ndarray:
        """A particle outside in any dimension drawn anew, uniform in the bounds (each its own
        draw: pyswarms 1.3 puts every particle outside on one drawn point)."""
        lb, ub = _bounds(bounds)
        outside = ((position < lb) | (position > ub)).any(axis=1)
        for row in np.flatnonzero(outside):
            position[row] = (ub - lb) * np.random.random_sample(position.shape[1]) + lb
        return position

    def intermediate(self, position: np.ndarray, bounds: Tuple[Any, Any]) -> np.ndarray:
        """Halfway between its last position and the bound it crossed."""
        if self.memory is not None:
            lb, ub = _bounds(bounds)
            last = np.broadcast_to(self.memory, position.shape)
            position = np.where(position < lb, 0.5 * (last + lb), position)
            position = np.where(position > ub, 0.5 * (last + ub), position)
        self.memory = position
        return position

    def shrink(self, position: np.ndarray, bounds: Tuple[Any, Any]) -> np.ndarray:
        """The step from its last position shortened until the particle is inside."""
        if self.memory is not None:
            lb, ub = _bounds(bounds)
            last = self.memory
            step = position - last
            low, high = position < lb, position > ub
            sigma = np.ones(position.shape)
            with np.errstate(divide="ignore", invalid="ignore"):
                sigma = np.where(low, (lb - last) / step, sigma)
                sigma = np.where(high, (ub - last) / step, sigma)
            shortest = sigma.min(axis=1)
            rows = (low | high).any(axis=1)
            position = np.where(rows[:, None], last + shortest[:, None] * step, position)
        self.memory = position
        return position


class VelocityHandler(_Strategies):
    """``VelocityHandler(strategy)(velocity, clamp, position=…, bounds=…)``: the velocities
    after the update, clamped to ``clamp`` where given."""

    kind = "velocity"

    def __call__(
        self, velocity: np.ndarray, clamp: Optional[Tuple[float, float]], **kwargs: Any
    ) -> np.ndarray:
        return self._apply(np.array(velocity, dtype=float), clamp, **kwargs)

    @staticmethod
    def _clamp(velocity: np.ndarray, clamp: Optional[Tuple[float, float]]) -> np.ndarray:
        if clamp is None:
            return velocity
        low, high = clamp
        return np.where(velocity <= low, low, np.where(velocity >= high, high, velocity))

    @staticmethod
    def _outside(kwargs: Dict[str, Any]) -> Tuple[np.ndarray, np.ndarray]:
        """The particles below a bound in some dimension, and those above one."""
        try:
            position, bounds = kwargs["position"], kwargs["bounds"]
        except KeyError as e:
            raise KeyError(f"this velocity strategy needs {e.args[0]}=") from None
        if bounds is None:
            none = np.zeros(len(position), dtype=bool)
            return none, none
        lb, ub = _bounds(bounds)
        return (position < lb).any(axis=1), (position > ub).any(axis=1)

    def unmodified(
        self, velocity: np.ndarray, clamp: Optional[Tuple[float, float]] = None, **kwargs: Any
    ) -> np.ndarray:
        """As updated, clamped."""
        return self._clamp(velocity, clamp)

    def adjust(
        self, velocity: np.ndarray, clamp: Optional[Tuple[float, float]] = None, **kwargs: Any
    ) -> np.ndarray:
        """The step the particle actually took (its position less the last one), clamped."""
        if "position" not in kwargs:
            raise KeyError("the adjust strategy needs position=")
        position = np.asarray(kwargs["position"], dtype=float)
        if self.memory is None:
            self.memory = position
            return velocity
        step = position - self.memory
        self.memory = position
        return self._clamp(step, clamp)

    def invert(
        self, velocity: np.ndarray, clamp: Optional[Tuple[float, float]] = None, **kwargs: Any
    ) -> np.ndarray:
        """Reversed and scaled by ``z`` (default 0.5) for a particle outside, clamped; as in
        pyswarms, once for being below a bound and once more for being above one."""
        z = kwargs.get("z", 0.5)
        for outside in self._outside(kwargs):
            velocity[outside] = -z * velocity[outside]
        return self._clamp(velocity, clamp)

    def zero(
        self, velocity: np.ndarray, clamp: Optional[Tuple[float, float]] = None, **kwargs: Any
    ) -> np.ndarray:
        """Zero for a particle outside."""
        for outside in self._outside(kwargs):
            velocity[outside] = 0.0
        return velocity
