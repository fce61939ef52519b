"""Type stubs of psonn: every keyword of train, sweep and bench is typed and documented
(``TrainFlags``, ``SweepFlags``, ``BenchFlags``), so an editor completes them."""

import os
import sys
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

if sys.version_info >= (3, 11):
    from typing import TypedDict, Unpack
else:
    from typing_extensions import TypedDict, Unpack

__version__: str

ArrayLike = npt.ArrayLike
PathLike = Union[str, "os.PathLike[str]"]
Progress = Callable[[int, int, float], Any]
"""``progress(iteration, total, best)``."""

class TrainFlags(TypedDict, total=False):
    """Every flag of ``psonn train`` as a keyword (``--init-range`` is ``init_range``)."""

    out: Union[str, "os.PathLike[str]"]
    """The results folder."""
    quiet: bool
    """No progress bar and no report lines."""
    seed: int
    """Seed of every random number (same seed, same run, whatever the thread count); the default
    is 1, for `simulate` the built-in data's seed."""
    backend: str
    """Where swarms run: auto (a GPU if one exists, else the CPU), cpu or gpu."""
    adapter: str
    """With a GPU backend: only adapters whose name contains this."""
    gpu_kernel: str
    """With a GPU backend: the network evaluation's kernel shape (auto: by size; the results are
    the same bits in every shape, only the speed differs)."""
    threads: int
    """CPU threads (0 = every core)."""
    data: Union[str, "os.PathLike[str]"]
    """CSV file with a header; without it a built-in data set is used."""
    data_name: str
    """What summary.json and messages call the --data file (default: its path)."""
    dataset: str
    """The built-in data set used without --data: arbitrary (120 samples) or circle (240)."""
    range: Union[Mapping[str, Tuple[float, float]], Sequence[str]]
    """Fixed normalisation range of a column, eq. (8); repeatable. Unset columns use the training
    data's min and max."""
    split: str
    """interleaved (even rows train), halves (first half trains) or column (a `split` column says
    train/test)."""
    layers: Union[str, Sequence[int]]
    """Layer sizes, inputs first."""
    gain: float
    """Sigmoid gain λ of eq. (3)."""
    output_activation: str
    """Output layer: linear (eq. 4) or sigmoid."""
    numerics: str
    """Arithmetic of the evaluation: exact (bit-identical CPU and lavapipe; the reference) or
    fast (fused multiply-adds: faster, within a stated bound of exact, still deterministic)."""
    method: str
    """pso (PSO-NN), bp (BP-NN), lm (Levenberg–Marquardt, LM-NN), pso-lm (PSO whose best
    particles LM polishes every --polish-every iterations) or clpso (comprehensive learning
    PSO, Liang et al. 2006: --velocity comprehensive[:GAP]); bp and lm start from the
    initial swarm's best particle."""
    polish_every: int
    """pso-lm: iterations between polishes, the run ending with one more (default 250)."""
    polish_particles: int
    """pso-lm: personal bests polished each time, the global best first (default 5)."""
    polish_steps: int
    """pso-lm: LM epochs per polished particle, each polish from --mu (default 250)."""
    validation_split: float
    """bp and lm: hold out this fraction of the training samples (the latest) and keep the
    weights of the epoch where their error was lowest (a time series: the held-out segment's
    simulation error); --model ss with pso: keep the global best (checked every 50 iterations) that
    simulates them best; 0 turns it off (default: 0.15 for lm with --lags, off otherwise)."""
    patience: int
    """bp and lm with early stopping: epochs without a lower held-out error before the run stops
    (default 6)."""
    particles: int
    """Swarm size (for bp and lm: the initial swarm they start from)."""
    iterations: int
    """PSO iterations, BP or LM epochs."""
    inertia: Union[float, str, Tuple[float, float]]
    """Inertia weight: W (constant) or START:END (linearly decreasing); default 0.9:0.4."""
    velocity: str
    """Velocity rule: inertia (eq. 1 with --inertia), constriction (Clerc & Kennedy's χ from c1 +
    c2 > 4, in place of the inertia weight), competitive[:PHI] (Cheng & Jin's competitive
    swarm: random pairs, losers learn from winners and, with PHI (default 0.1), from the mean
    position) or comprehensive[:GAP] (Liang et al.'s CLPSO: each dimension learns from its own
    exemplar's personal best, exemplars drawn again after GAP, default 7, iterations without a
    better personal best; c2 does not apply)."""
    c1: float
    """Cognitive acceleration c1 (default 2; 2.05 with --velocity constriction; 1.49445 with
    --velocity comprehensive)."""
    c2: float
    """Social acceleration c2 (default 2; 2.05 with --velocity constriction)."""
    v_max: float
    """Velocity clamp per dimension."""
    bounds: Union[str, Tuple[float, float]]
    """Position bounds LO:HI (none by default)."""
    init_range: Union[str, Tuple[float, float]]
    """Initial positions uniform in LO:HI (default -1:1; with --model ss or narx-linear, offsets
    from the ARX start, -0.01:0.01)."""
    walls: str
    """With --bounds, what a bound does to a particle that would pass it: absorb (it stops
    there and loses that velocity component), clamp (it stops there and keeps its velocity:
    pyswarms' bh_strategy nearest) or periodic (it comes back in from the other side)."""
    init_velocity: Union[str, Tuple[float, float]]
    """Initial velocities uniform in LO:HI per dimension (default 0:0, the paper's: at rest)."""
    topology: str
    """global (gbest), ring or von-neumann (lbest), random (3 informants, re-drawn when the
    global best stalls: SPSO 2011), dms[:GROUP:REGROUP] (dynamic multi-swarm, default 3:5) or
    nearest[:K[:P]] (the K nearest particles by the P-norm distance, itself included,
    default 3:2: pyswarms' LocalBestPSO)."""
    ring_radius: int
    """Neighbours on each side for --topology ring."""
    target_error: float
    """Stop once the training E_T is at or below this."""
    fit: str
    """With --lags: fit the one-step-ahead error (measured past outputs in the regressors) or the
    simulation error (the model fed its own past outputs), PSO and LM (default: one-step for
    --model net, simulation for --model ss)."""
    model: str
    """The model: net (a feed-forward network of --layers; NARX with --lags), narx-linear (a NARX
    network of --layers beside a linear path, ŷ = ARX part + network, started at the
    least-squares ARX model with the network's output at zero, fitted by PSO) or ss (a neural
    state-space model of a time series: x(t+1) = A x + B u + f(x, u), y = C x + g(x), its initial
    state encoded from the past N inputs and outputs of --lags N,N, started from the realisation
    of the ARX model of those lags and fitted by PSO, LM or PSO–LM on the simulation error)."""
    states: int
    """--model ss: states (default: outputs × N, the ARX realisation's; more start at zero)."""
    hidden: int
    """--model ss: sigmoid neurons of f and of g (default 10)."""
    horizon: int
    """With --fit simulation: steps per window, each started from the measured outputs before it
    (multiple shooting); without it, whole training segments."""
    init_from: Union[str, "os.PathLike[str]"]
    """With --fit simulation: start the swarm around this model.json's weights (a run on the same
    columns and ranges, e.g. the one-step fit); --init-range is then the spread."""
    init_from_arx: bool
    """With --fit simulation: start the swarm around a network that reproduces the ARX model of
    the same regressors (one hidden layer, linear outputs); --init-range is the spread."""
    lags: Union[str, Sequence[int]]
    """NARX regressors for a recorded time series (rows in time order): NU,NY[,NK] uses u(t−NK …
    t−NK−NU+1) and y(t−1 … t−NY), NK = 1 by default; --layers' first size must be NU·inputs +
    NY·outputs."""
    record: str
    """With --lags, for a file holding several experiments: the numeric column that numbers them.
    Lags, simulation windows and free runs stay inside a record, each record simulated from
    its own first measured outputs."""
    checkpoint_every: int
    """Write the swarm state to DIR/checkpoint.bin every N iterations (PSO)."""
    resume: Union[str, "os.PathLike[str]"]
    """Continue the run whose checkpoint is in DIR (same flags; --out defaults to DIR); ends bit-
    identical to an uninterrupted run."""
    stop_after: int
    """Stop after N more iterations, leaving a checkpoint (a time slice on a cluster)."""
    learning_rate: float
    """BP learning rate η on the gradient of the mean error E_T / N (with --bp-step adaptive: the
    starting rate)."""
    momentum: float
    """BP momentum α."""
    bp_mode: str
    """BP updates: batch or online (per sample)."""
    bp_step: str
    """BP rate: adaptive (bold driver: grows after a better epoch, halves and undoes a worse one)
    or fixed (under the divergence guard)."""
    mu: float
    """LM's initial damping μ."""
    mu_max: float
    """LM ends when μ passes this without a lower E_T."""
    min_gradient: float
    """LM ends when the gradient's norm ‖∇E_T‖ / N falls below this (default 1e-7; pso-lm's
    polishes 0: they end at μ's ceiling or after --polish-steps)."""
    weight_decay: float
    """LM on a simulation error: weight decay α of the model's nonlinear part toward its start,
    ½ α N ‖w − w₀‖² added to the error of N simulated steps."""

class SweepFlags(TypedDict, total=False):
    """Every flag of ``psonn sweep`` as a keyword (``--init-range`` is ``init_range``)."""

    quiet: bool
    """No progress bar and no report lines."""
    seed: int
    """Seed of every random number (same seed, same run, whatever the thread count); the default
    is 1, for `simulate` the built-in data's seed."""
    backend: str
    """Where swarms run: auto (a GPU if one exists, else the CPU), cpu or gpu."""
    adapter: str
    """With a GPU backend: only adapters whose name contains this."""
    gpu_kernel: str
    """With a GPU backend: the network evaluation's kernel shape (auto: by size; the results are
    the same bits in every shape, only the speed differs)."""
    threads: int
    """CPU threads (0 = every core)."""
    particles: Sequence[int]
    """Swarm sizes."""
    hidden: Sequence[int]
    """Hidden-layer sizes (for H in --layers-template)."""
    seeds: int
    """Seeds 1..=N per (particles, hidden)."""
    dataset: Union[str, Sequence[str]]
    """Data sets: arbitrary, circle or CSV files (with --inputs/--outputs)."""
    inputs: Sequence[str]
    """Input columns of CSV data sets."""
    outputs: Sequence[str]
    """Output columns of CSV data sets."""
    layers_template: str
    """Layer list with H for the hidden size."""
    iterations: int
    """PSO iterations (BP/LM epochs) per run."""
    method: str
    """pso, bp, lm, pso-lm or clpso in every cell (bp and lm start from the best particle of the cell's
    initial swarm; pso-lm polishes with the train command's defaults)."""
    topology: str
    """The swarm's topology in every cell: global, ring (radius 1), von-neumann, random,
    dms[:GROUP:REGROUP] or nearest[:K[:P]]."""
    velocity: str
    """The velocity rule in every cell: inertia (0.9 → 0.4, c1 = c2 = 2), constriction (χ with c1
    = c2 = 2.05), competitive[:PHI] or comprehensive[:GAP]."""
    numerics: str
    """exact or fast arithmetic (see `psonn train --help`)."""
    lags: Union[str, Sequence[int]]
    """NARX lags NU,NY[,NK] for CSV time series (see `psonn train --help`)."""
    split: str
    """Train/test split of CSV data sets: interleaved, halves or column."""
    fit: str
    """With --lags: one-step or simulation (see `psonn train --help`)."""
    horizon: int
    """With --fit simulation: windows of H steps."""
    record: str
    """With --lags: the numeric column numbering the records of a CSV data set."""
    model: str
    """net (the template's network) or ss (a neural state-space model whose f and g have each
    cell's hidden size; needs --lags N,N and --fit simulation; see `psonn train --help`)."""
    states: int
    """--model ss: states (default: outputs × N, the ARX realisation's)."""
    config: Union[str, "os.PathLike[str]"]
    """The grid from a TOML file instead of the flags above."""
    no_batch: bool
    """Run every cell alone even on a GPU (by default a GPU runs the cells of one network and
    data set together in the same dispatches)."""
    shard: str
    """Run only cells i, i+N, … of the sorted grid (0-based I/N), e.g. a Slurm array task."""

class BenchFlags(TypedDict, total=False):
    """Every flag of ``psonn bench`` as a keyword (``--init-range`` is ``init_range``)."""

    quiet: bool
    """No progress bar and no report lines."""
    seed: int
    """Seed of every random number (same seed, same run, whatever the thread count); the default
    is 1, for `simulate` the built-in data's seed."""
    backend: str
    """Where swarms run: auto (a GPU if one exists, else the CPU), cpu or gpu."""
    adapter: str
    """With a GPU backend: only adapters whose name contains this."""
    gpu_kernel: str
    """With a GPU backend: the network evaluation's kernel shape (auto: by size; the results are
    the same bits in every shape, only the speed differs)."""
    threads: int
    """CPU threads (0 = every core)."""
    layers: Union[str, Sequence[int]]
    """Layer sizes (default 2,20,2; with --fit simulation NU+NY,10,1)."""
    particles: Sequence[int]
    """Swarm sizes."""
    samples: Sequence[int]
    """Training-set sizes (default 60,120), or with --fit simulation steps per window (default
    1000)."""
    fit: str
    """one-step (E_T of a static network) or simulation (a NARX network's free-run error over one
    window: particle·steps per second)."""
    lags: Union[str, Sequence[int]]
    """NARX lags NU,NY of --fit simulation (one input, one output); with --model ss the encoder's
    N,N."""
    model: str
    """With --fit simulation: net (a NARX network of --layers) or ss (a neural state-space model
    of --states states, f and g of --hidden neurons, default 10)."""
    states: int
    """--model ss: states (default 2)."""
    iterations: int
    """Timed PSO iterations per case."""
    budget_seconds: float
    """Instead of --iterations: as many iterations as fit in this many seconds per case."""
    budget_evaluations: int
    """Instead of --iterations: about this many network evaluations per case."""
    hidden: Sequence[int]
    """Hidden sizes for the template --layers-template (instead of --layers); with --model ss, f's
    and g's (default 10)."""
    layers_template: str
    """Layer list with H, used with --hidden."""
    numerics: str
    """exact or fast arithmetic (see `psonn train --help`)."""

class Model:
    """A trained network: layout, weights, columns and their ranges (``model.json``)."""

    @property
    def weights(self) -> np.ndarray: ...
    @property
    def layers(self) -> List[int]: ...
    @property
    def inputs(self) -> List[str]: ...
    @property
    def outputs(self) -> List[str]: ...
    @property
    def json(self) -> Dict[str, Any]: ...
    def predict(self, x: ArrayLike) -> np.ndarray:
        """Outputs in physical units for the rows of ``x`` (rows × inputs)."""
    def simulate(self, u: ArrayLike, y: ArrayLike) -> Dict[str, Any]:
        """A NARX model over a record: ``one_step``, ``free_run`` and their ``fits``."""
    def save(self, path: PathLike) -> None: ...

class Run:
    """A finished training: the model, its convergence and its summary."""

    @property
    def weights(self) -> np.ndarray:
        """The trained parameters in psonn's particle order (float32)."""
    @property
    def convergence(self) -> np.ndarray:
        """The best error after each iteration (epoch); index 0 is before the first."""
    @property
    def summary(self) -> Dict[str, Any]:
        """``summary.json`` as a dict."""
    @property
    def model(self) -> Model: ...
    def predict(self, x: ArrayLike) -> np.ndarray: ...
    def save(self, directory: PathLike) -> None:
        """Writes the run folder ``psonn train --out DIR`` writes."""

def train(
    x: Optional[ArrayLike] = None,
    y: Optional[ArrayLike] = None,
    *,
    test: Optional[Tuple[ArrayLike, ArrayLike]] = None,
    records: Optional[ArrayLike] = None,
    inputs: Optional[Sequence[str]] = None,
    outputs: Optional[Sequence[str]] = None,
    progress: Union[None, bool, Progress] = None,
    **flags: Unpack[TrainFlags],
) -> Optional[Run]:
    """Trains a network as ``psonn train`` does, every flag of the command a keyword."""

def load(path: PathLike) -> Model:
    """Reads and checks a ``model.json``."""

class Swarm:
    """A particle swarm on your own batched objective (ask/tell), resident between calls."""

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
        resume: Optional[PathLike] = None,
        keep_velocities: bool = False,
        inertia: Union[None, float, str, Tuple[float, float]] = None,
        c1: Optional[float] = None,
        c2: Optional[float] = None,
        v_max: Optional[float] = None,
        ring_radius: Optional[int] = None,
        target_error: Optional[float] = None,
        adapter: Optional[str] = None,
    ) -> None: ...
    def ask(self) -> np.ndarray:
        """The positions to evaluate next (rows × dimensions, float64)."""
    def tell(self, fitness: ArrayLike) -> None:
        """The fitness of the rows ``ask`` gave."""
    def optimize(
        self,
        f: Callable[..., ArrayLike],
        iterations: Optional[int] = None,
        *,
        progress: Union[None, bool, Progress] = None,
        checkpoint: Optional[PathLike] = None,
        checkpoint_every: Optional[int] = None,
        **kwargs: Any,
    ) -> Tuple[float, np.ndarray]:
        """Runs ``f(positions, **kwargs)``; returns ``(best_fitness, best_position)``."""
    def set_coefficients(self, w: float, c1: float, c2: float) -> None: ...
    def checkpoint(self, path: PathLike) -> None: ...
    def close(self) -> None: ...
    @property
    def best_fitness(self) -> float: ...
    @property
    def best_position(self) -> np.ndarray: ...
    @property
    def positions(self) -> np.ndarray: ...
    @property
    def velocities(self) -> np.ndarray: ...
    @property
    def personal_best_fitness(self) -> np.ndarray: ...
    @property
    def history(self) -> np.ndarray: ...
    @property
    def iteration(self) -> int: ...
    @property
    def finished(self) -> bool: ...
    @property
    def particles(self) -> int: ...
    @property
    def dimensions(self) -> int: ...

def sweep(
    *,
    out: Optional[PathLike] = None,
    progress: Union[None, bool, Progress] = None,
    as_frame: Optional[bool] = None,
    **flags: Unpack[SweepFlags],
) -> Any:
    """Runs ``psonn sweep``; one row per cell (a DataFrame when pandas is installed)."""

def identify(
    *,
    data: PathLike,
    inputs: Sequence[str],
    outputs: Sequence[str],
    out: Optional[PathLike] = None,
    progress: Union[None, bool, Progress] = None,
    **flags: Any,
) -> Dict[str, Any]:
    """Runs ``psonn identify`` on the CSV record ``data``; its summary with ``out`` added."""

def bench(
    *,
    progress: Union[None, bool, Progress] = None,
    as_frame: Optional[bool] = None,
    **flags: Unpack[BenchFlags],
) -> Any:
    """Runs ``psonn bench``; one row per backend and case."""

def backends() -> Dict[str, Any]:
    """``cpu``, every GPU ``adapters`` with its agreement class, and the ``gpu`` ``backend="gpu"``
    takes (or why there is none)."""
