"""The extension module under psonn's Python API (see psonn/__init__.pyi)."""

from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

__version__: str

Columns = Tuple[Sequence[str], np.ndarray]

def flags(command: str) -> List[Tuple[str, bool, str]]: ...
def train(
    argv: Sequence[str],
    data: Optional[Sequence[Columns]] = None,
    test: Optional[Sequence[Columns]] = None,
    progress: Optional[Any] = None,
) -> Optional["Run"]: ...
def load(path: str) -> "Model": ...
def sweep(argv: Sequence[str], progress: Optional[Any] = None) -> Tuple[str, str]: ...
def identify(argv: Sequence[str], progress: Optional[Any] = None) -> str: ...
def bench(argv: Sequence[str], progress: Optional[Any] = None) -> str: ...
def backends() -> str: ...

class Model:
    weights: np.ndarray
    layers: List[int]
    inputs: List[str]
    outputs: List[str]
    json: str
    def predict(self, x: np.ndarray) -> np.ndarray: ...
    def simulate(self, u: np.ndarray, y: np.ndarray) -> Tuple[np.ndarray, np.ndarray, str]: ...
    def save(self, path: str) -> None: ...

class Run:
    weights: np.ndarray
    convergence: np.ndarray
    summary_json: str
    model: Model
    def predict(self, x: np.ndarray) -> np.ndarray: ...
    def save(self, dir: str) -> None: ...

class Swarm:
    def __init__(
        self, dims: int, argv: Sequence[str], resume: Optional[str] = None, keep_velocities: bool = False
    ) -> None: ...
    def ask(self) -> np.ndarray: ...
    def tell(self, fitness: np.ndarray) -> None: ...
    def set_coefficients(self, inertia: float, c1: float, c2: float) -> None: ...
    def checkpoint(self, path: str) -> None: ...
    def close(self) -> None: ...
    best_position: np.ndarray
    best_fitness: float
    positions: np.ndarray
    velocities: np.ndarray
    personal_best_fitness: np.ndarray
    history: np.ndarray
    iteration: int
    finished: bool
    particles: int
    dimensions: int
