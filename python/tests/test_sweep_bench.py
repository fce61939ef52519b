"""psonn.sweep, psonn.bench, psonn.backends and the type stubs."""

import ast
import pathlib

import pytest

import psonn
from psonn import _psonn


def test_a_sweep_returns_one_row_per_cell_and_continues_in_its_folder(tmp_path):
    grid = {"particles": [10, 20], "hidden": [3], "seeds": 2, "iterations": 20, "backend": "cpu"}
    rows = psonn.sweep(out=tmp_path, progress=False, as_frame=False, **grid)
    assert len(rows) == 4
    assert sorted((r["particles"], r["seed"]) for r in rows) == [(10, 1), (10, 2), (20, 1), (20, 2)]
    assert all(r["train_e_t"] > 0 for r in rows)
    # The finished cells are read back, not run again.
    again = psonn.sweep(out=tmp_path, progress=False, as_frame=False, **grid)
    assert sorted(r["train_e_t"] for r in again) == sorted(r["train_e_t"] for r in rows)
    assert sorted(r["wall_time_s"] for r in again) == sorted(r["wall_time_s"] for r in rows)
    assert (tmp_path / "results.csv").exists()


def test_a_sweep_with_pandas_is_a_data_frame(tmp_path):
    pd = pytest.importorskip("pandas")
    frame = psonn.sweep(
        out=tmp_path,
        particles=[10],
        hidden=[3],
        seeds=1,
        iterations=5,
        backend="cpu",
        progress=False,
    )
    assert isinstance(frame, pd.DataFrame) and len(frame) == 1


def test_a_bad_sweep_is_refused_by_name(tmp_path):
    with pytest.raises(ValueError, match="hidden"):
        psonn.sweep(out=tmp_path, particles=[10], hidden=[], iterations=5, backend="cpu")


def test_bench_measures_the_cpu():
    rows = psonn.bench(
        particles=[45], samples=[60], iterations=3, backend="cpu", progress=False, as_frame=False
    )
    assert len(rows) == 1 and rows[0]["backend"] == "cpu" and rows[0]["forward_passes_per_s"] > 0


def test_backends_lists_the_cpu_as_the_reference_and_every_adapter():
    found = psonn.backends()
    assert found["cpu"]["kind"] == "cpu" and found["cpu"]["agreement"] == "bit-identical"
    for adapter in found["adapters"]:
        assert adapter["agreement"] in ("bit-identical", "bounded")
        lavapipe = adapter["graphics_backend"] == "Vulkan" and adapter["device_type"] == "Cpu"
        assert (adapter["agreement"] == "bit-identical") == lavapipe, adapter
    if found["gpu"].get("available") is not False:
        assert found["adapters"], "the adapter opened is among those listed"


STUB = pathlib.Path(psonn.__file__).with_name("__init__.pyi")


def stub_keys(cls):
    tree = ast.parse(STUB.read_text())
    node = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls)
    return {s.target.id for s in node.body if isinstance(s, ast.AnnAssign)}


@pytest.mark.parametrize(
    "command, cls, owned",
    [
        ("train", "TrainFlags", {"test_data", "inputs", "outputs", "json"}),
        ("sweep", "SweepFlags", {"json", "out"}),
        ("bench", "BenchFlags", {"json", "out"}),
    ],
)
def test_the_stubs_type_every_flag(command, cls, owned):
    flags = {name.replace("-", "_") for name, _switch, _help in _psonn.flags(command)}
    assert stub_keys(cls) == flags - owned
