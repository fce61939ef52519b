"""The Python blocks of README.md and docs/python.md, run as written from the repository root."""

import pathlib
import re
import tempfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
DOCUMENTS = ("README.md", "docs/python.md")
BLOCKS = [
    (name, block)
    for name in DOCUMENTS
    for block in re.findall(r"```python\n(.*?)```", (ROOT / name).read_text(), re.S)
]


@pytest.mark.parametrize("name", DOCUMENTS)
def test_the_document_has_python_blocks(name):
    assert any(n == name for n, _ in BLOCKS), f"no ```python block in {name}"


@pytest.mark.parametrize(
    "name, block",
    BLOCKS,
    ids=[f"{name}-block{i + 1}" for i, (name, _) in enumerate(BLOCKS)],
)
def test_a_documented_python_block_runs_as_written(name, block, tmp_path, monkeypatch):
    if "import matplotlib" in block:
        pytest.importorskip("matplotlib", reason='the plot extra (pip install "./python[plot]")')
        # Pictures drawn off screen: plt.show() returns at once.
        monkeypatch.setenv("MPLBACKEND", "Agg")
    # Relative paths in the block are the repository's; results go to a temporary folder.
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    exec(compile(block, name, "exec"), {"__name__": "documented"})
