"""A drop-in for pyswarms' ``GlobalBestPSO`` and ``LocalBestPSO``: a pyswarms script runs on
psonn's swarm by changing its import::

    import psonn.compat.pyswarms as ps                # was: import pyswarms as ps
    from psonn.compat.pyswarms.utils.functions import single_obj as fx
    ps.single.GlobalBestPSO(n_particles=10, dimensions=2, options=...)

``single`` and ``utils.functions.single_obj`` are pyswarms' module paths;
``from psonn.compat.pyswarms import GlobalBestPSO`` works too.

The constructor and ``optimize(objective_func, iters, **kwargs)`` are pyswarms' (1.3), returning
``(best_cost, best_pos)`` and filling ``cost_history``, ``pos_history``, ``velocity_history``,
``mean_pbest_history`` and ``mean_neighbor_history``, and ``swarm`` (``best_cost``, ``best_pos``,
``position``, ``velocity``, ``pbest_cost``, ``pbest_pos``, ``current_cost``). The algorithm is
the same (eq. 1 with ``w``, ``c1`` and ``c2`` constant or varied by ``oh_strategy``,
per-dimension bounds and their boundary handler, the velocity clamp, and ``LocalBestPSO``'s k
nearest particles by distance); the random numbers are psonn's, so a run's digits differ from
pyswarms' while its behaviour does not. Where an option has no psonn equivalent the
constructor raises ``ValueError`` naming it; see docs/python.md for the table.
"""

from __future__ import annotations

import functools
import math
import multiprocessing
import warnings
from collections import deque
from types import SimpleNamespace
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ... import Swarm

__all__ = ["GlobalBestPSO", "LocalBestPSO", "ApproximationWarning"]


# Most particles in one nearest neighbourhood of psonn's swarm (its shader's fixed arrays).
MAX_NEAREST = 32


def _end(start: Dict[str, float], option: str) -> float:
    """pyswarms' default end of a varied option: w 0.4, c1 0.8·c1, c2 c2."""
    return {"w": 0.4, "c1": 0.8 * start["c1"], "c2": 1.0 * start["c2"]}[option]


# pyswarms' options handler's strategies (pyswarms.backend.handlers.OptionsHandler, with the
# defaults its optimizers leave: d1 = 0.2, d2 = 7, n = 1.2): an option's value after iteration i
# of a call of itermax iterations.
_VARIED: Dict[str, Callable[[Dict[str, float], str, int, int], float]] = {
    "exp_decay": lambda start, o, i, itermax: (
        (start[o] - _end(start, o) - 0.2) * math.exp(1 / (1 + 7 * i / itermax))
    ),
    "lin_variation": lambda start, o, i, itermax: (
        _end(start, o) + (start[o] - _end(start, o)) * (itermax - i) / itermax
    ),
    "nonlin_mod": lambda start, o, i, itermax: (
        _end(start, o) + (start[o] - _end(start, o)) * ((itermax - i) ** 1.2 / itermax**1.2)
    ),
}

# Most iterations of one psonn run (psonn.optim.pso.MAX_ITERATIONS).
_MAX_ITERATIONS = 100_000_000


class ApproximationWarning(UserWarning):
    """A pyswarms setting psonn carries out in a neighbouring way (said in the message)."""


def _refuse(option: str, value: Any, why: str) -> ValueError:
    return ValueError(f"{option}={value!r} has no psonn equivalent: {why}")


def _uniform(name: str, values: np.ndarray) -> float:
    if not np.all(values == values.flat[0]):
        raise _refuse(name, values.tolist(), "psonn's swarm takes one value for every dimension")
    return float(values.flat[0])


class _Base:
    _needed: Tuple[str, ...] = ("c1", "c2", "w")

    def __init__(
        self,
        n_particles: int,
        dimensions: int,
        options: Dict[str, float],
        bounds: Optional[Tuple[Sequence[float], Sequence[float]]] = None,
        oh_strategy: Optional[Dict[str, str]] = None,
        bh_strategy: str = "periodic",
        velocity_clamp: Optional[Tuple[float, float]] = None,
        vh_strategy: str = "unmodified",
        center: Any = 1.00,
        ftol: float = -np.inf,
        ftol_iter: int = 1,
        init_pos: Optional[np.ndarray] = None,
    ):
        missing = [k for k in self._needed if k not in options]
        if missing:
            raise KeyError(
                f"options: missing {', '.join(missing)} (pyswarms needs {', '.join(self._needed)})"
            )
        unknown = sorted(set(options) - set(self._needed))
        if unknown:
            raise _refuse(
                "options", unknown, f"{type(self).__name__} takes {', '.join(self._needed)}"
            )
        self._oh = dict(oh_strategy or {})
        for option, strategy in self._oh.items():
            if option not in ("w", "c1", "c2"):
                raise ValueError(f"oh_strategy: options are 'w', 'c1' and 'c2', got {option!r}")
            if strategy == "random":
                raise _refuse(
                    "oh_strategy",
                    {option: strategy},
                    "pyswarms' 'random' needs end_opts, which its optimizers never pass (it raises "
                    "KeyError there)",
                )
            if strategy not in _VARIED:
                raise ValueError(
                    f"oh_strategy[{option!r}]: expected one of {', '.join(sorted(_VARIED))}, "
                    f"got {strategy!r}"
                )
        # pyswarms' boundary handlers psonn's walls carry out (the velocity kept, as pyswarms'
        # vh_strategy='unmodified' keeps it).
        walls = {"periodic": "periodic", "nearest": "clamp"}
        if bh_strategy not in walls:
            raise _refuse(
                "bh_strategy",
                bh_strategy,
                "psonn's walls put a particle that leaves the bounds back in from the other side "
                "(bh_strategy='periodic') or on the nearest bound (bh_strategy='nearest')",
            )
        # pyswarms' 'invert' and 'zero' change the velocity of a particle whose current position
        # is outside the bounds; its boundary handlers leave none outside (and with no bounds
        # there is no outside), so both move every particle as 'unmodified' does.
        if vh_strategy not in ("unmodified", "invert", "zero"):
            raise _refuse(
                "vh_strategy",
                vh_strategy,
                "psonn clamps velocities and does nothing more (vh_strategy='unmodified'; "
                "'invert' and 'zero', which act on positions outside the bounds, are the same here)",
            )
        if isinstance(ftol_iter, bool) or int(ftol_iter) != ftol_iter or ftol_iter < 0:
            raise ValueError(f"ftol_iter: expected a whole number ≥ 0, got {ftol_iter!r}")
        # pyswarms' relative tolerance: a call stops once the best cost has changed by less than
        # ftol * (1 + |best|) in each of the last ftol_iter iterations.
        self.ftol, self.ftol_iter = float(ftol), int(ftol_iter)
        if init_pos is not None:
            raise _refuse(
                "init_pos",
                "array",
                "psonn draws the initial positions from its seed (uniform in the bounds)",
            )
        self.n_particles = int(n_particles)
        self.dimensions = int(dimensions)
        self.options = dict(options)
        self.bounds = bounds
        self.velocity_clamp = velocity_clamp
        self.center = center
        # Per-dimension bounds: the swarm flies in the unit box and the objective sees
        # lo + (hi - lo)·u, which is the same swarm in the bounds' own units.
        if bounds is not None:
            lo, hi = (
                np.broadcast_to(np.asarray(b, dtype=np.float64), (self.dimensions,)) for b in bounds
            )
            if not np.all(hi > lo):
                raise ValueError("bounds: every upper bound must be above its lower bound")
            self._lo, self._width = lo, hi - lo
            box: Optional[Tuple[float, float]] = (0.0, 1.0)
            init = (0.0, 1.0)
        else:
            self._lo, self._width = np.zeros(self.dimensions), np.ones(self.dimensions)
            box = None
            c = _uniform("center", np.atleast_1d(np.asarray(center, dtype=np.float64)))
            init = (0.0, c) if c > 0 else (c, 0.0)
        # pyswarms starts each velocity uniform in the clamp's range, or in [0, 1) without one.
        v_lo, v_hi = (0.0, 1.0) if velocity_clamp is None else (float(v) for v in velocity_clamp)
        if velocity_clamp is None:
            v_max = 1e6
        else:
            if v_lo != -v_hi or v_hi <= 0:
                raise _refuse(
                    "velocity_clamp", velocity_clamp, "psonn clamps every velocity to [-v, v]"
                )
            v_max = _uniform(
                "velocity_clamp (relative to the bounds' widths)", v_hi / self._width
            )
        # In the unit box the initial range is over each bound's width.
        widest = float(np.max(self._width))
        if not np.all(self._width == widest):
            warnings.warn(
                f"{type(self).__name__}: the bounds' widths differ across dimensions, so every "
                f"initial velocity is drawn in [{v_lo}, {v_hi}) over the widest bound's width "
                f"({widest}), not over each dimension's own",
                ApproximationWarning,
                stacklevel=2 if type(self).__init__ is _Base.__init__ else 3,
            )
        self._settings = dict(
            bounds=box,
            walls=None if box is None else walls[bh_strategy],
            init_range=init,
            init_velocity=(v_lo / widest, v_hi / widest),
            v_max=v_max,
            inertia=float(options["w"]),
            c1=float(options["c1"]),
            c2=float(options["c2"]),
        )
        self.reset()

    def _topology(self) -> Dict[str, Any]:
        return {"topology": "global"}

    def reset(self) -> None:
        """Forgets the swarm and the histories (as pyswarms' reset): the next ``optimize``
        starts a new swarm."""
        running = getattr(self, "_running", None)
        if running is not None:
            running.close()
        # The swarm, alive between optimize() calls so that each continues it, with each
        # particle's best cost and position kept here in float64.
        self._running: Optional[Swarm] = None
        self._pbest = np.full(self.n_particles, np.inf)
        self._pbest_pos = np.zeros((self.n_particles, self.dimensions))
        self.cost_history: List[float] = []
        self.mean_pbest_history: List[float] = []
        self.mean_neighbor_history: List[float] = []
        self.pos_history: List[np.ndarray] = []
        self.velocity_history: List[np.ndarray] = []
        self.swarm = SimpleNamespace(
            best_cost=np.inf,
            best_pos=None,
            position=None,
            velocity=None,
            pbest_cost=None,
            pbest_pos=None,
            current_cost=None,
        )

    def _outside(self, u: np.ndarray) -> np.ndarray:
        """``u`` (a fresh array of the swarm's) in the bounds' units, in place."""
        u *= self._width
        u += self._lo
        return u

    def optimize(
        self,
        objective_func: Callable[..., Any],
        iters: int,
        n_processes: Optional[int] = None,
        verbose: bool = True,
        **kwargs: Any,
    ) -> Tuple[float, np.ndarray]:
        """Evaluates ``objective_func(positions, **kwargs)`` (an (n_particles,) cost for an
        (n_particles, dimensions) array) ``iters`` times; returns ``(best_cost, best_pos)``.
        A second call continues the same swarm, as pyswarms' does (``reset()`` starts anew)."""
        if n_processes is not None and (
            isinstance(n_processes, bool) or int(n_processes) != n_processes or n_processes < 1
        ):
            raise ValueError(f"n_processes: expected a positive integer, got {n_processes!r}")
        iters = int(iters)
        if iters < 1:
            raise ValueError(f"iters: expected at least 1, got {iters}")
        if self._running is None:
            # psonn's initial evaluation is the first of pyswarms' iters; the swarm is started
            # for psonn's most iterations (its inertia is constant, so the limit changes no
            # move) and each call runs as many evaluations as it asks for.
            seed = int(np.random.randint(0, 2**31 - 1))
            self._running = Swarm(
                self.dimensions,
                self.n_particles,
                _MAX_ITERATIONS,
                seed=seed,
                keep_velocities=True,  # velocity_history, without a state copy each iteration
                **self._settings,
                **self._topology(),
            )
        swarm = self._running
        bar = None
        if verbose:
            try:
                from tqdm.auto import tqdm

                bar = tqdm(total=iters, desc=f"psonn {type(self).__name__}", unit="it")
            except ImportError:
                bar = None
        # Each particle's best cost, kept here from the costs told (the swarm asks for every
        # particle in order each iteration), so the histories cost no copy of the swarm.
        pbest, pbest_pos = self._pbest, self._pbest_pos
        cost = None
        # The loop's names, looked up once: at a hundred particles the swarm's own work is a few
        # microseconds an iteration, and the bookkeeping is the rest.
        ask, tell, outside = swarm.ask, swarm.tell, self._outside
        costs, mean_pbest = self.cost_history.append, self.mean_pbest_history.append
        mean_neighbour = self.mean_neighbor_history.append
        positions, velocities = self.pos_history.append, self.velocity_history.append
        width, n = self._width, self.n_particles
        ftol, ftol_history = self.ftol, deque(maxlen=self.ftol_iter)
        # pyswarms' n_processes: the swarm's rows split among a pool of processes, the costs put
        # back together in order (the objective must be picklable, as there).
        pool = None if n_processes is None else multiprocessing.Pool(int(n_processes))
        evaluate = functools.partial(objective_func, **kwargs)
        best = swarm.best_fitness
        try:
            for i in range(iters):
                best_yet = best
                x = outside(ask())
                if pool is None:
                    cost = np.asarray(evaluate(x), dtype=np.float64).reshape(-1)
                else:
                    parts = pool.map(evaluate, np.array_split(x, int(n_processes)))
                    cost = np.concatenate([np.asarray(c, dtype=np.float64).reshape(-1) for c in parts])
                tell(cost)
                # The engine's rule (a strictly lower cost replaces a personal best), in float64
                # (tell refuses NaN, so the minimum is that rule).
                better = cost < pbest
                np.minimum(cost, pbest, out=pbest)
                np.copyto(pbest_pos, x, where=better[:, None])
                best = swarm.best_fitness
                costs(best)
                mean_pbest(float(pbest.sum()) / n)
                # pyswarms' mean_neighbor_cost is the mean of its scalar best_cost: the
                # lowest personal best, under either topology.
                mean_neighbour(best)
                positions(x)
                v = swarm.velocities
                v *= width
                velocities(v)
                if bar is not None:
                    bar.set_postfix(best_cost=f"{best:.6g}", refresh=False)
                    bar.update(1)
                if ftol > -np.inf:
                    # pyswarms' rule, step for step (an infinite best compares as no change).
                    change = abs(best - best_yet)
                    ftol_history.append(bool(change < ftol * (1 + abs(best_yet))))
                    if i >= self.ftol_iter and all(ftol_history):
                        break
                if self._oh:
                    # pyswarms' options handler: the next move's options from iteration i of
                    # this call's iters.
                    start = self.options
                    w, c1, c2 = (
                        _VARIED[self._oh[o]](start, o, i, iters) if o in self._oh else start[o]
                        for o in ("w", "c1", "c2")
                    )
                    swarm.set_coefficients(w, c1, c2)
        finally:
            if bar is not None:
                bar.close()
            if pool is not None:
                pool.close()
        best_pos = self._outside(swarm.best_position)
        self.swarm = SimpleNamespace(
            best_cost=swarm.best_fitness,
            best_pos=best_pos,
            position=self._outside(swarm.positions),
            velocity=swarm.velocities * self._width,
            pbest_cost=swarm.personal_best_fitness,
            pbest_pos=pbest_pos.copy(),
            current_cost=cost,
        )
        return swarm.best_fitness, best_pos


class GlobalBestPSO(_Base):
    """pyswarms' ``GlobalBestPSO``: every particle follows the swarm's best (gbest)."""


class LocalBestPSO(_Base):
    """pyswarms' ``LocalBestPSO`` with ``options={'c1', 'c2', 'w', 'k', 'p'}``: each particle
    follows the best personal best among the ``k`` particles nearest to it (itself included) by
    the ``p``-norm distance of their current positions, found again every iteration (psonn's
    ``topology="nearest:K:P"``, on either backend). Ties in distance go to the lower index where
    pyswarms' k-d tree picks either. With ``bounds`` whose widths differ across dimensions the
    distances are measured in the unit box the swarm flies in (each coordinate divided by its
    bound's width): an ``ApproximationWarning`` says so."""

    _needed = ("c1", "c2", "w", "k", "p")

    def __init__(
        self,
        n_particles: int,
        dimensions: int,
        options: Dict[str, float],
        *args: Any,
        static: bool = False,
        **kw: Any,
    ):
        super().__init__(n_particles, dimensions, options, *args, **kw)
        k, p = int(options["k"]), options["p"]
        if not 1 <= k <= min(n_particles, MAX_NEAREST):
            raise ValueError(
                f"options['k']: expected 1 to {min(n_particles, MAX_NEAREST)} "
                f"(n_particles, at most {MAX_NEAREST}), got {k}"
            )
        if p not in (1, 2):
            raise ValueError(f"options['p']: expected 1 (L1) or 2 (L2), got {p!r}")
        if static:
            raise _refuse(
                "static", static, "psonn finds the nearest particles again every iteration"
            )
        self._nearest = f"nearest:{k}:{int(p)}"
        if not np.all(self._width == self._width[0]):
            warnings.warn(
                "LocalBestPSO: the bounds' widths differ across dimensions, so the nearest "
                "particles are found in the unit box the swarm flies in (each coordinate divided "
                "by its bound's width), not in the bounds' units",
                ApproximationWarning,
                stacklevel=2,
            )

    def _topology(self) -> Dict[str, Any]:
        return {"topology": self._nearest}


# pyswarms' module paths (``ps.single.GlobalBestPSO``, ``ps.utils.functions.single_obj``), after
# the classes they name.
from . import backend, single, utils  # noqa: E402

__all__ += ["backend", "single", "utils"]
