"""psonn.identify: the CLI's identification from Python, the same bits."""

import json
import math

import pytest

import psonn


def _record(path, n=360):
    """y(t) = 0.5 y(t-1) + 0.3 u(t-1)^2, u a sum of sines, as the CLI tests' series."""
    lines = ["u,y"]
    y = 0.0
    for t in range(n):
        u = math.sin(t * 0.37) + 0.5 * math.cos(t * 0.11)
        lines.append(f"{u!r},{y!r}")
        y = 0.5 * y + 0.3 * u * u
    path.write_text("\n".join(lines) + "\n")
    return path


NARX = "narx=--lags 2,2 --layers 4,4,1 --fit simulation --particles 16 --iterations 40"


def test_identify_chooses_as_the_cli_does_and_writes_the_model(tmp_path, cli):
    data = _record(tmp_path / "rec.csv")
    keywords = dict(grid="linear", candidate=[NARX], backend="cpu", seed=3)
    summary = psonn.identify(
        data=data, inputs=["u"], outputs=["y"], out=tmp_path / "py", progress=False, **keywords
    )
    assert summary["out"] == str(tmp_path / "py")
    assert (tmp_path / "py" / "model.json").exists()
    out = cli(
        "identify", "--data", data, "--inputs", "u", "--outputs", "y", "--out", tmp_path / "cli",
        "--grid", "linear", "--candidate", NARX, "--backend", "cpu", "--seed", "3", "--json",
    )
    expected = json.loads(out)
    assert summary["chosen"]["name"] == expected["chosen"]["name"]
    assert [c["cv"] for c in summary["candidates"]] == [c["cv"] for c in expected["candidates"]]
    assert (tmp_path / "py" / "model.json").read_bytes() == (tmp_path / "cli" / "model.json").read_bytes()


def test_identify_refuses_a_bad_candidate_by_name(tmp_path):
    data = _record(tmp_path / "rec.csv")
    with pytest.raises(ValueError, match="set by identify"):
        psonn.identify(
            data=data, inputs=["u"], outputs=["y"], out=tmp_path, candidate=["x=--lags 1,1 --seed 2"]
        )
    with pytest.raises(TypeError, match="unexpected keyword"):
        psonn.identify(data=data, inputs=["u"], outputs=["y"], out=tmp_path, particles=10)
