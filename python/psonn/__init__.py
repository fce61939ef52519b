"""psonn: particle-swarm training of feed-forward networks, numpy in and out.

The same library as the ``psonn`` command line: :func:`train` takes every ``psonn train`` flag
as a keyword (``init_range=(-1, 1)`` for ``--init-range -1:1``) and gives the same weights and
convergence as the CLI for the same flags and seed. :class:`Swarm` runs a swarm on your own
batched objective (ask/tell); :mod:`psonn.compat.pyswarms` is a drop-in for pyswarms scripts.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import warnings
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import _psonn


def _private_runtime_dir() -> None:
    """Mesa's Vulkan drivers complain on stderr at every instance made without
    XDG_RUNTIME_DIR (headless machines, CI): give them a private one, as the CLI does, used only
    if it is a real folder of this user that no one else can enter."""
    if os.environ.get("XDG_RUNTIME_DIR") or not hasattr(os, "geteuid"):
        return
    path = os.path.join(tempfile.gettempdir(), f"psonn-runtime-{os.geteuid()}")
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        info = os.lstat(path)
    except OSError:
        return
    import stat

    if stat.S_ISDIR(info.st_mode) and info.st_uid == os.geteuid() and info.st_mode & 0o077 == 0:
        os.environ["XDG_RUNTIME_DIR"] = path


_private_runtime_dir()

__version__ = _psonn.__version__

__all__ = [
    "train",
    "load",
    "Run",
    "Model",
    "Swarm",
    "sweep",
    "identify",
    "bench",
    "backends",
    "__version__",
]

Progress = Callable[[int, int, float], Any]

# Flags whose value is LO:HI (a pair from Python).
_INTERVALS = {"bounds", "init-range", "init-velocity", "inertia"}


_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))


def _warn(line: str) -> None:
    """A notice of psonn's (a run's, the automatic backend's) as a ``UserWarning`` at the
    caller's line: the first frame outside this package, so Python's default filter shows it
    once per line of the caller's code, not once per call."""
    level, frame = 2, sys._getframe(1)
    while frame is not None and os.path.dirname(os.path.abspath(frame.f_code.co_filename)) in (
        _PACKAGE_DIR,
        os.path.join(_PACKAGE_DIR, "compat"),
    ):
        level += 1
        frame = frame.f_back
    warnings.warn(line, UserWarning, stacklevel=level)


def _flags(command: str) -> Dict[str, bool]:
    return {name: switch for name, switch, _help in _psonn.flags(command)}


_TRAIN = _flags("train")
_SWEEP = _flags("sweep")
_BENCH = _flags("bench")
_IDENTIFY = _flags("identify")
# The swarm's own settings among train's flags, and the backend's.
_SWARM = {
    name: _TRAIN[name]
    for name in (
        "iterations",
        "inertia",
        "velocity",
        "c1",
        "c2",
        "v-max",
        "bounds",
        "walls",
        "init-range",
        "init-velocity",
        "topology",
        "ring-radius",
        "target-error",
        "seed",
        "backend",
        "adapter",
    )
}


def _text(value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return str(value)


def _argv(function: str, known: Dict[str, bool], flags: Dict[str, Any]) -> List[str]:
    """Keywords as the command line's flags: ``init_range=(-1, 1)`` is ``--init-range=-1:1``,
    ``layers=(2, 20, 2)`` is ``--layers=2,20,2``, ``range={'theta2': (-18, 18)}`` is
    ``--range=theta2=-18:18``, ``True`` a switch, ``None`` left out."""
    argv: List[str] = []
    for key, value in flags.items():
        name = key.replace("_", "-")
        if name not in known:
            raise TypeError(f"{function}() got an unexpected keyword argument '{key}'")
        if value is None:
            continue
        if known[name]:
            if not isinstance(value, (bool, np.bool_)):
                raise TypeError(f"{key}: expected True or False, got {value!r}")
            if value:
                argv.append(f"--{name}")
            continue
        if name == "range":
            items = value.items() if isinstance(value, dict) else None
            if items is not None:
                for column, (lo, hi) in items:
                    argv.append(f"--range={column}={_text(lo)}:{_text(hi)}")
            else:
                argv.extend(
                    f"--range={_text(v)}" for v in ([value] if isinstance(value, str) else value)
                )
            continue
        if name == "candidate":
            # Repeatable, and a candidate's flags hold commas of their own.
            argv.extend(f"--candidate={v}" for v in ([value] if isinstance(value, str) else value))
            continue
        if isinstance(value, (list, tuple, np.ndarray)):
            separator = ":" if name in _INTERVALS else ","
            value = separator.join(_text(v) for v in value)
        elif isinstance(value, (bool, np.bool_)):
            raise TypeError(f"{key}: expected a value, got {value!r}")
        argv.append(f"--{name}={_text(value)}")
    return argv


def _matrix(argument: str, values: Any, rows: Optional[int] = None) -> np.ndarray:
    """``values`` as a C-ordered float64 (rows, columns) array, or an error naming ``argument``."""
    if isinstance(values, (str, bytes)) or values is None:
        raise TypeError(f"{argument}: expected an array of numbers, got {type(values).__name__}")
    try:
        array = np.asarray(values)
    except Exception as e:  # ragged lists
        raise ValueError(f"{argument}: not an array: {e}") from None
    if array.dtype == object or not (
        np.issubdtype(array.dtype, np.floating)
        or np.issubdtype(array.dtype, np.integer)
        or np.issubdtype(array.dtype, np.bool_)
    ):
        raise TypeError(f"{argument}: expected numbers, got an array of {array.dtype}")
    if array.ndim == 1:
        array = array.reshape(-1, 1)
    if array.ndim != 2:
        raise ValueError(
            f"{argument}: expected a (rows, columns) array, got {array.ndim} dimensions"
        )
    if array.size == 0:
        raise ValueError(f"{argument}: empty array (shape {array.shape})")
    array = np.ascontiguousarray(array, dtype=np.float64)
    bad = ~np.isfinite(array)
    if bad.any():
        r, c = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{argument}: {array[r, c]} at row {r}, column {c} is not a finite number")
    if rows is not None and array.shape[0] != rows:
        raise ValueError(f"{argument}: {array.shape[0]} rows, expected {rows} (as x)")
    return array


def _names(argument: str, names: Optional[Sequence[str]], prefix: str, count: int) -> List[str]:
    if names is None:
        return [f"{prefix}{i}" for i in range(count)]
    names = [names] if isinstance(names, str) else list(names)
    if len(names) != count:
        raise ValueError(f"{argument}: {len(names)} names for {count} columns")
    return [str(n) for n in names]


class _Bar:
    """A tqdm bar fed by psonn's progress (iteration, total, best), when tqdm is installed;
    opened at the first progress, so a call refused before it starts shows none."""

    def __init__(self, description: str):
        from tqdm.auto import tqdm

        self.tqdm = tqdm
        self.description = description
        self.bar: Any = None

    def __call__(self, iteration: int, total: int, best: float) -> None:
        if self.bar is None:
            self.bar = self.tqdm(total=total, desc=self.description, unit="it", dynamic_ncols=True)
        if self.bar.total != total:
            self.bar.total = total
        self.bar.set_postfix(best=f"{best:.6g}", refresh=False)
        # tqdm redraws at most every mininterval.
        self.bar.update(iteration - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _with_progress(
    progress: Any, quiet: bool, description: str, call: Callable[[Optional[Progress]], Any]
) -> Any:
    if callable(progress):
        return call(progress)
    if progress is False or quiet:
        return call(None)
    try:
        bar = _Bar(description)
    except ImportError:
        return call(None)
    try:
        return call(bar)
    finally:
        bar.close()


class Model:
    """A trained network: layout, weights, columns and their ranges (``model.json``)."""

    def __init__(self, inner: "_psonn.Model"):
        self._inner = inner

    @property
    def weights(self) -> np.ndarray:
        """The parameters in psonn's particle order (float32)."""
        return self._inner.weights

    @property
    def layers(self) -> List[int]:
        """Layer sizes, inputs first."""
        return self._inner.layers

    @property
    def inputs(self) -> List[str]:
        """Input columns (a NARX model: its regressors)."""
        return self._inner.inputs

    @property
    def outputs(self) -> List[str]:
        """Output columns."""
        return self._inner.outputs

    @property
    def json(self) -> Dict[str, Any]:
        """``model.json`` as a dict."""
        return json.loads(self._inner.json)

    def predict(self, x: Any) -> np.ndarray:
        """Outputs in physical units for the rows of ``x`` (rows × inputs), as ``psonn predict``."""
        return self._inner.predict(_matrix("x", x))

    def simulate(self, u: Any, y: Any) -> Dict[str, Any]:
        """A NARX model over a record (``u``: rows × series inputs, ``y``: the measured outputs,
        rows in time order): ``one_step`` and ``free_run`` predictions from the first row with
        every regressor, and their ``fits`` (RMS, fit %), as ``psonn predict`` writes them."""
        u = _matrix("u", u)
        one, free, fits = self._inner.simulate(u, _matrix("y", y, rows=u.shape[0]))
        return {"one_step": one, "free_run": free, "fits": json.loads(fits)}

    def save(self, path: "os.PathLike[str] | str") -> None:
        """Writes ``model.json`` to ``path``."""
        self._inner.save(os.fspath(path))

    def __repr__(self) -> str:
        return repr(self._inner)


class Run:
    """A finished training: the model, its convergence and its summary."""

    def __init__(self, inner: "_psonn.Run"):
        self._inner = inner
        self._summary: Optional[Dict[str, Any]] = None

    @property
    def weights(self) -> np.ndarray:
        """The trained network's parameters in psonn's particle order (float32)."""
        return self._inner.weights

    @property
    def convergence(self) -> np.ndarray:
        """The best error after each iteration (epoch); index 0 is before the first."""
        return self._inner.convergence

    @property
    def summary(self) -> Dict[str, Any]:
        """``summary.json`` as a dict (E_T, MSE and correction rates per output, timings, ...)."""
        if self._summary is None:
            self._summary = json.loads(self._inner.summary_json)
        return self._summary

    @property
    def model(self) -> Model:
        """The trained model."""
        return Model(self._inner.model)

    def predict(self, x: Any) -> np.ndarray:
        """Outputs in physical units for the rows of ``x`` (rows × inputs)."""
        return self._inner.predict(_matrix("x", x))

    def save(self, directory: "os.PathLike[str] | str") -> None:
        """Writes the run folder ``psonn train --out DIR`` writes: model.json, summary.json,
        convergence.csv and, for a time series (``lags=``), the free-run pictures
        ``free-run-<output>.svg``/``.png``."""
        self._inner.save(os.fspath(directory))

    def __repr__(self) -> str:
        s = self.summary
        return f"psonn.Run(method={s['method']!r}, layers={s['layers']}, final_e_t={s['final_e_t']:.6g})"


def _series(argument: str, pair: Any) -> Tuple[np.ndarray, np.ndarray]:
    try:
        a, b = pair
    except (TypeError, ValueError):
        raise TypeError(f"{argument}: expected a pair (x, y) of arrays") from None
    a = _matrix(f"{argument}[0]", a)
    return a, _matrix(f"{argument}[1]", b, rows=a.shape[0])


def train(
    x: Any = None,
    y: Any = None,
    *,
    test: Any = None,
    records: Any = None,
    inputs: Optional[Sequence[str]] = None,
    outputs: Optional[Sequence[str]] = None,
    progress: Any = None,
    **flags: Any,
) -> Optional[Run]:
    """Trains a network as ``psonn train`` does, with every flag of the command as a keyword.

    ``x`` (rows × inputs) and ``y`` (rows × outputs) are the data (for a NARX model with
    ``lags=``: the input and output series, rows in time order); without them ``dataset=``
    (``"arbitrary"``, ``"circle"``) or ``data=`` (a CSV file, as the CLI) gives them.
    ``test=(x, y)`` is a separate test record; ``records`` numbers the experiments of a file
    holding several (``--record``). ``inputs``/``outputs`` name the columns (default ``x0, ...``,
    ``y0, ...``); ``range={'x0': (lo, hi)}`` fixes a normalisation range. ``progress`` is a
    callable ``(iteration, total, best)``, ``False`` for none, or by default a tqdm bar when tqdm
    is installed. Returns None only when ``stop_after=`` paused the run (its checkpoint is in
    ``out=``). Ctrl-C raises ``KeyboardInterrupt``; with ``checkpoint_every=`` and ``out=`` the
    run continues from its checkpoint with ``resume=``.
    """
    if (x is None) != (y is None):
        raise TypeError("train(): give both x and y, or neither (dataset= or data=)")
    if "json" in flags:
        raise TypeError("train(): json= is the CLI's; the summary is Run.summary")
    for owned in ("test_data", "inputs", "outputs"):
        if owned in flags:
            raise TypeError(
                f"train(): {owned}= is set from the arrays (use test=, inputs=, outputs=)"
            )
    data = None
    test_parts = None
    argv: List[str] = []
    if x is not None:
        if flags.get("data") is not None:
            raise TypeError("train(): give arrays x, y or a file data=, not both")
        # A DataFrame's (or a Series') own names, unless inputs= and outputs= are given.
        if inputs is None and hasattr(x, "columns"):
            inputs = [str(c) for c in x.columns]
        if outputs is None and hasattr(y, "columns"):
            outputs = [str(c) for c in y.columns]
        elif outputs is None and getattr(y, "name", None) is not None:
            outputs = [str(y.name)]
        x = _matrix("x", x)
        y = _matrix("y", y, rows=x.shape[0])
        names_x = _names("inputs", inputs, "x", x.shape[1])
        names_y = _names("outputs", outputs, "y", y.shape[1])
        data = [(names_x, x), (names_y, y)]
        if records is not None:
            column = flags.setdefault("record", "record")
            data.append(([column], _matrix("records", records, rows=x.shape[0])))
        argv += ["--data=arrays", f"--inputs={','.join(names_x)}", f"--outputs={','.join(names_y)}"]
        if test is not None:
            tx, ty = _series("test", test)
            if tx.shape[1] != x.shape[1] or ty.shape[1] != y.shape[1]:
                raise ValueError(
                    f"test: {tx.shape[1]} input and {ty.shape[1]} output columns, x and y have {x.shape[1]} and {y.shape[1]}"
                )
            test_parts = [(names_x, tx), (names_y, ty)]
            argv.append("--test-data=test arrays")
    else:
        if test is not None or records is not None:
            raise TypeError("train(): test= and records= go with arrays x and y")
        if inputs is not None:
            flags["inputs"] = inputs
        if outputs is not None:
            flags["outputs"] = outputs
    argv += _argv("train", _TRAIN, flags)
    quiet = bool(flags.get("quiet"))
    inner = _with_progress(
        progress, quiet, "psonn.train", lambda p: _psonn.train(argv, data, test_parts, p)
    )
    return None if inner is None else Run(inner)


def load(path: "os.PathLike[str] | str") -> Model:
    """Reads and checks a ``model.json`` written by ``psonn train`` or :meth:`Run.save`."""
    return Model(_psonn.load(os.fspath(path)))


class Swarm:
    """A particle swarm on your own batched objective, resident between calls.

    ``ask()`` gives the positions to evaluate (rows × dimensions, float64), ``tell(fitness)``
    takes their fitness (minimised; ``inf`` for a point that cannot be scored), and
    :meth:`optimize` does both for ``f(positions) -> fitness``. The settings are ``psonn
    train``'s swarm flags with their defaults (inertia 0.9 → 0.4 over ``iterations``, c1 = c2 = 2,
    ``v_max`` 0.5, initial positions in ``init_range`` (-1, 1), or in ``bounds`` when given, and
    the swarm at rest unless ``init_velocity=(lo, hi)`` draws each velocity uniform in it;
    ``walls`` "absorb", "clamp" or "periodic" says what ``bounds`` do to a particle passing them).
    The same seed and fitness values give the same run, bit for bit. ``checkpoint(path)`` saves
    the whole state; ``Swarm(..., resume=path)`` with the same settings continues it exactly.
    ``keep_velocities=True`` sends the velocities with every iteration's answer, so reading
    ``velocities`` after each ``tell`` costs no extra call to the swarm's thread.
    The objective runs in Python, so the swarm's own arithmetic runs on the CPU
    (``backend="gpu"`` says so with a warning).
    """

    def __init__(
        self,
        dimensions: int,
        particles: int = 45,
        iterations: int = 1000,
        *,
        bounds: Optional[Tuple[float, float]] = None,
        init_range: Optional[Tuple[float, float]] = None,
        init_velocity: Optional[Tuple[float, float]] = None,
        walls: Optional[str] = None,
        topology: Optional[str] = None,
        velocity: Optional[str] = None,
        seed: int = 1,
        backend: str = "cpu",
        resume: "os.PathLike[str] | str | None" = None,
        keep_velocities: bool = False,
        **settings: Any,
    ):
        if (
            isinstance(dimensions, bool)
            or not isinstance(dimensions, (int, np.integer))
            or dimensions < 1
        ):
            raise ValueError(f"dimensions: expected a positive integer, got {dimensions!r}")
        if init_range is None and bounds is not None:
            init_range = bounds
        flags = dict(
            settings,
            iterations=iterations,
            bounds=bounds,
            init_range=init_range,
            init_velocity=init_velocity,
            walls=walls,
            topology=topology,
            velocity=velocity,
            seed=seed,
            backend=backend,
        )
        argv = _argv("Swarm", _SWARM, flags) + [f"--particles={_text(particles)}"]
        self._iterations = int(iterations)
        self._inner = _psonn.Swarm(
            int(dimensions), argv, None if resume is None else os.fspath(resume), keep_velocities
        )

    def ask(self) -> np.ndarray:
        """The positions to evaluate next (the same rows again until told)."""
        return self._inner.ask()

    def tell(self, fitness: Any) -> None:
        """The fitness of the rows :meth:`ask` gave: one value each."""
        values = np.asarray(fitness, dtype=np.float64)
        if values.ndim != 1:
            values = values.reshape(-1)
        self._inner.tell(np.ascontiguousarray(values))

    def optimize(
        self,
        f: Callable[..., Any],
        iterations: Optional[int] = None,
        *,
        progress: Any = None,
        checkpoint: "os.PathLike[str] | str | None" = None,
        checkpoint_every: Optional[int] = None,
        **kwargs: Any,
    ) -> Tuple[float, np.ndarray]:
        """Evaluates ``f(positions, **kwargs) -> fitness`` until the swarm has run its
        iterations (or ``iterations`` more); returns ``(best_fitness, best_position)``.
        With ``checkpoint`` and ``checkpoint_every``, the state is saved every so many
        iterations. Ctrl-C leaves the swarm as it was: call again to go on."""
        if (checkpoint is None) != (checkpoint_every is None):
            raise TypeError("optimize(): checkpoint= and checkpoint_every= go together")
        stop_at = None if iterations is None else self.iteration + int(iterations)

        total = stop_at if stop_at is not None else self._iterations

        def run(report: Optional[Progress]) -> None:
            # The first pass tells a new swarm's initial positions (iteration stays 0).
            while not self.finished and (stop_at is None or self.iteration < stop_at):
                self.tell(f(self.ask(), **kwargs))
                if checkpoint_every and self.iteration % checkpoint_every == 0:
                    self.checkpoint(checkpoint)
                if report is not None:
                    report(self.iteration, total, self.best_fitness)

        _with_progress(progress, False, "psonn.Swarm", run)
        return self.best_fitness, self.best_position

    def set_coefficients(self, w: float, c1: float, c2: float) -> None:
        """From the next move on, the inertia weight ``w`` (constant until set again) and the
        accelerations ``c1``, ``c2``: a schedule of your own, set between ``tell`` and ``ask``
        (``velocity="inertia"`` only). A checkpoint keeps the state, not these values."""
        self._inner.set_coefficients(float(w), float(c1), float(c2))

    def checkpoint(self, path: "os.PathLike[str] | str") -> None:
        """Saves the whole swarm (psonn's checkpoint format)."""
        self._inner.checkpoint(os.fspath(path))

    def close(self) -> None:
        """Ends the swarm's thread (also when the object is collected)."""
        self._inner.close()

    @property
    def best_fitness(self) -> float:
        """The global best's fitness (inf before the first tell)."""
        return self._inner.best_fitness

    @property
    def best_position(self) -> np.ndarray:
        """The global best's position."""
        return self._inner.best_position

    @property
    def positions(self) -> np.ndarray:
        """The positions now (rows × dimensions)."""
        return self._inner.positions

    @property
    def velocities(self) -> np.ndarray:
        """The velocities now (rows × dimensions)."""
        return self._inner.velocities

    @property
    def personal_best_fitness(self) -> np.ndarray:
        """Each particle's best fitness."""
        return self._inner.personal_best_fitness

    @property
    def history(self) -> np.ndarray:
        """The global best after the initial evaluation (index 0) and after each iteration."""
        return self._inner.history

    @property
    def iteration(self) -> int:
        """Iterations done."""
        return self._inner.iteration

    @property
    def finished(self) -> bool:
        """True once the iterations are run or the target reached."""
        return self._inner.finished

    @property
    def particles(self) -> int:
        """Particles in the swarm."""
        return self._inner.particles

    @property
    def dimensions(self) -> int:
        """Dimensions of a particle."""
        return self._inner.dimensions


def _table(rows: List[Dict[str, Any]], as_frame: Optional[bool]) -> Any:
    if as_frame is False:
        return rows
    try:
        import pandas as pd
    except ImportError:
        if as_frame:
            raise
        return rows
    return pd.DataFrame(rows)


def _flat(row: Dict[str, Any], prefix: str = "") -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    for key, value in row.items():
        if isinstance(value, dict):
            out.update(_flat(value, ""))
        else:
            out[prefix + key] = value
    return out


def sweep(
    *,
    out: "os.PathLike[str] | str | None" = None,
    progress: Any = None,
    as_frame: Optional[bool] = None,
    **flags: Any,
) -> Any:
    """Runs ``psonn sweep`` with its flags as keywords (``particles=[45, 90]``, ``hidden=[5,
    20]``, ``seeds=5``, ...) into ``out`` (a new temporary folder by default; cells finished
    there are kept, so calling again continues). Returns one row per cell: a pandas DataFrame
    when pandas is installed (``as_frame=False`` for a list of dicts)."""
    if out is None:
        out = tempfile.mkdtemp(prefix="psonn-sweep-")
    if "json" in flags:
        raise TypeError("sweep(): json= is the CLI's; the rows come back")
    argv = _argv("sweep", _SWEEP, dict(flags, out=out))
    cells, _groups = _with_progress(
        progress, bool(flags.get("quiet")), "psonn.sweep", lambda p: _psonn.sweep(argv, p)
    )
    return _table([_flat(c) for c in json.loads(cells)], as_frame)


def identify(
    *,
    data: "os.PathLike[str] | str",
    inputs: Sequence[str],
    outputs: Sequence[str],
    out: "os.PathLike[str] | str | None" = None,
    progress: Any = None,
    **flags: Any,
) -> Dict[str, Any]:
    """Identifies a dynamic model of the record ``data`` (a CSV file) as ``psonn identify``
    does, with its flags as keywords (``test_data=``, ``budget=``, ``folds=``,
    ``candidate=["ss5=--model ss --lags 2,2 --hidden 5 --method lm"]``, ``grid="linear"``, ...),
    into ``out`` (a new temporary folder by default; the folds scored there are kept, so calling
    again continues). Returns the summary (``summary.json``) with ``out`` added; the chosen model
    is ``out/model.json`` (``psonn.load``). ``progress`` is called with (fits done, fits,
    NaN)."""
    if out is None:
        out = tempfile.mkdtemp(prefix="psonn-identify-")
    if "json" in flags:
        raise TypeError("identify(): json= is the CLI's; the summary comes back")
    keywords = dict(flags, data=os.fspath(data), inputs=inputs, outputs=outputs, out=out)
    argv = _argv("identify", _IDENTIFY, keywords)
    summary = json.loads(
        _with_progress(
            progress,
            bool(flags.get("quiet")),
            "psonn.identify",
            lambda p: _psonn.identify(argv, p),
        )
    )
    summary["out"] = os.fspath(out)
    return summary


def bench(*, progress: Any = None, as_frame: Optional[bool] = None, **flags: Any) -> Any:
    """Runs ``psonn bench`` with its flags as keywords (``particles=[45, 10000]``,
    ``samples=[120]``, ``backend="auto"``, ``budget_seconds=2``, ...). Returns one row per
    backend and case (forward passes per second, speed-up over the CPU): a pandas DataFrame
    when pandas is installed."""
    for owned in ("out", "json"):
        if owned in flags:
            raise TypeError(f"bench(): {owned}= is the CLI's; the rows come back")
    argv = _argv("bench", _BENCH, flags)
    measured = json.loads(
        _with_progress(
            progress, bool(flags.get("quiet")), "psonn.bench", lambda p: _psonn.bench(argv, p)
        )
    )
    return _table(measured["rows"], as_frame)


def backends() -> Dict[str, Any]:
    """What this machine can run swarms on: ``cpu`` (the CPU backend, the reference),
    ``adapters`` (every GPU adapter wgpu sees, best first, each with its agreement class with
    the CPU: ``bit-identical`` on Vulkan lavapipe, ``bounded`` elsewhere) and ``gpu`` (the
    adapter ``backend="gpu"`` takes, opened, or ``{"available": False, "reason": ...}``)."""
    return json.loads(_psonn.backends())


def _document_keywords(function: Callable[..., Any], command: str, taken: Sequence[str]) -> None:
    """Lists every flag of ``psonn COMMAND`` that ``function`` takes as a keyword in its
    docstring, with the command line's own help, so ``help()`` shows what ``**flags`` holds."""
    lines = [f"Keywords (the flags of ``psonn {command}``, dashes as underscores):", ""]
    for name, switch, text in _psonn.flags(command):
        if name in taken:
            continue
        value = "True" if switch else "…"
        lines.append(f"    {name.replace('-', '_')}={value}: {text}")
    function.__doc__ = (function.__doc__ or "").rstrip() + "\n\n" + "\n".join(lines) + "\n"


# The CLI's flags that these functions set themselves (the arrays, the summary on stdout).
_document_keywords(train, "train", ("json", "test-data", "inputs", "outputs"))
_document_keywords(sweep, "sweep", ("json",))
_document_keywords(identify, "identify", ("json",))
_document_keywords(bench, "bench", ("json",))
