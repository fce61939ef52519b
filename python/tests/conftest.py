"""Shared fixtures: the psonn binary the CLI comparisons run, and the GPU adapter if any."""

import os
import pathlib
import subprocess

import pytest

import psonn

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def cli():
    """Runs the `psonn` binary (PSONN_BIN, else target/release/psonn) and returns its stdout."""
    binary = os.environ.get("PSONN_BIN") or str(ROOT / "target" / "release" / "psonn")
    if not os.path.exists(binary):
        pytest.fail(
            f"no psonn binary at {binary}: build it (cargo build --release) or set PSONN_BIN"
        )

    def run(*args):
        done = subprocess.run([binary, *map(str, args)], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        return done.stdout

    return run


@pytest.fixture(scope="session")
def gpu():
    """The GPU adapter's description; skips visibly without one, fails with PSONN_REQUIRE_GPU=1."""
    gpu = psonn.backends()["gpu"]
    if gpu.get("available") is False:
        if os.environ.get("PSONN_REQUIRE_GPU") == "1":
            pytest.fail(f"PSONN_REQUIRE_GPU=1 but no GPU adapter: {gpu['reason']}")
        pytest.skip(f"no GPU adapter here ({gpu['reason']})")
    return gpu
