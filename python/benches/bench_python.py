"""psonn from Python against pyswarms 1.3 on this machine, in one sitting.

    python python/benches/bench_python.py [--repeats 3] [--json]

1. The paper's run (2-20-2, 45 particles, 5000 iterations, c1 = c2 = 2, inertia 0.9 -> 0.4,
   velocity clamp 0.5, initial weights in [-1, 1], the 60 training samples of the arbitrary
   trajectory) through ``psonn.train``, against pyswarms' ``GlobalBestPSO`` with the same
   settings (inertia by ``oh_strategy``) on a batched numpy E_T of the same samples.
2. The pyswarms drop-in on a numpy objective (Rastrigin, 10 dimensions, 100 particles, 2000
   iterations): pyswarms against ``psonn.compat.pyswarms``; the objective is the user's numpy
   in both, so the ratio says how much of the time is the swarm's.
3. The cost of one ``ask``/``tell`` round trip of ``psonn.Swarm`` at 45 and 100,000 particles
   (2 dimensions, an objective that returns a precomputed array), beside one iteration of the
   same swarm inside psonn (``psonn bench``-like: the paper's network evaluation excluded).

Needs pyswarms (``pip install pyswarms``) for parts 1 and 2; prints what it measured.
"""

import argparse
import json
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import psonn

LAYERS = (2, 20, 2)


def paper_samples():
    """The arbitrary trajectory's training samples, normalised (eq. 8), as `psonn simulate
    hydraulic` records them (the built-in data set)."""
    import csv

    psonn_bin = Path(__file__).resolve().parents[2] / "target" / "release" / "psonn"
    if not psonn_bin.exists():
        # pip builds the Python package, not the command line that records the data set.
        raise SystemExit(f"{psonn_bin} not found: build it first (cargo build --release)")
    with tempfile.TemporaryDirectory() as d:
        subprocess.run([str(psonn_bin), "simulate", "hydraulic", "--out", d, "--quiet"], check=True)
        with open(Path(d) / "arbitrary.csv") as f:
            rows = [r for r in csv.DictReader(f) if r["split"] == "train"]
    x = np.array([[float(r["in1"]), float(r["in2"])] for r in rows])
    y = np.array([[float(r["out1"]), float(r["out2"])] for r in rows])
    run = psonn.train(iterations=1, progress=False, backend="cpu")
    assert x.shape == (run.summary["train"]["samples"], 2), x.shape
    return x, y


def e_t(weights, x, y, gain=1.0):
    """E_T (eqs. 5-6) of every particle at once: a 2-20-2 network, sigmoid hidden layer with
    thresholds, linear outputs."""
    n = weights.shape[0]
    i, h, o = LAYERS
    at = 0
    w1 = weights[:, at : at + i * h].reshape(n, h, i)
    at += i * h
    b1 = weights[:, at : at + h]
    at += h
    w2 = weights[:, at : at + h * o].reshape(n, o, h)
    at += h * o
    b2 = weights[:, at : at + o]
    hidden = 1.0 / (
        1.0 + np.exp(-gain * (np.matmul(x[None], w1.transpose(0, 2, 1)) + b1[:, None, :]))
    )
    out = np.matmul(hidden, w2.transpose(0, 2, 1)) + b2[:, None, :]
    return 0.5 * ((out - y[None]) ** 2).sum(axis=(1, 2))


def best_of(times):
    return min(times)


def paper_run(repeats, results):
    import pyswarms as ps

    x, y = paper_samples()
    dims = sum(a * b + b for a, b in zip(LAYERS, LAYERS[1:]))
    psonn_times, outer = [], []
    for seed in range(1, repeats + 1):
        t = time.perf_counter()
        run = psonn.train(iterations=5000, seed=seed, backend="cpu", progress=False)
        outer.append(time.perf_counter() - t)
        psonn_times.append(run.summary["wall_time_s"])
    py_times = []
    for seed in range(1, repeats + 1):
        np.random.seed(seed)
        opt = ps.single.GlobalBestPSO(
            n_particles=45,
            dimensions=dims,
            options={"c1": 2.0, "c2": 2.0, "w": 0.9},
            oh_strategy={"w": "lin_variation"},
            velocity_clamp=(-0.5, 0.5),
            init_pos=np.random.uniform(-1, 1, (45, dims)),
        )
        t = time.perf_counter()
        opt.optimize(e_t, iters=5000, verbose=False, x=x, y=y)
        py_times.append(time.perf_counter() - t)
    results["paper_run"] = {
        "psonn_train_wall_time_s": psonn_times,
        "psonn_train_call_s": outer,
        "pyswarms_s": py_times,
        "ratio_best_of": best_of(py_times) / best_of(outer),
    }


def rastrigin(x):
    return 10.0 * x.shape[1] + (x**2 - 10.0 * np.cos(2.0 * np.pi * x)).sum(axis=1)


def drop_in(repeats, results):
    import pyswarms as ps

    from psonn.compat.pyswarms import GlobalBestPSO

    bounds = (-5.12 * np.ones(10), 5.12 * np.ones(10))
    options = {"c1": 0.5, "c2": 0.3, "w": 0.9}
    timed = {"pyswarms": [], "psonn.compat.pyswarms": []}
    costs = {"pyswarms": [], "psonn.compat.pyswarms": []}
    for seed in range(1, repeats + 1):
        for name, cls in (
            ("pyswarms", ps.single.GlobalBestPSO),
            ("psonn.compat.pyswarms", GlobalBestPSO),
        ):
            np.random.seed(seed)
            opt = cls(
                n_particles=100,
                dimensions=10,
                options=options,
                bounds=bounds,
                bh_strategy="nearest",
            )
            t = time.perf_counter()
            cost, _ = opt.optimize(rastrigin, iters=2000, verbose=False)
            timed[name].append(time.perf_counter() - t)
            costs[name].append(float(cost))
    objective = []
    x = np.random.uniform(-5.12, 5.12, (100, 10))
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(2000):
            rastrigin(x)
        objective.append(time.perf_counter() - t)
    results["drop_in_rastrigin"] = {
        "seconds": timed,
        "best_costs": costs,
        "objective_alone_s": objective,
        "ratio_best_of": best_of(timed["pyswarms"]) / best_of(timed["psonn.compat.pyswarms"]),
    }


def round_trips(results):
    out = {}
    for particles, rounds in ((45, 20000), (100_000, 40)):
        swarm = psonn.Swarm(2, particles, rounds + 1, bounds=(-1, 1))
        fitness = np.zeros(particles)
        swarm.tell(fitness)
        t = time.perf_counter()
        for _ in range(rounds):
            swarm.ask()
            swarm.tell(fitness)
        per = (time.perf_counter() - t) / rounds
        out[str(particles)] = {"seconds_per_round_trip": per, "rounds": rounds}
        swarm.close()
    results["ask_tell"] = out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = {
        "psonn": psonn.__version__,
        "numpy": np.__version__,
        "cpu": psonn.backends()["cpu"]["name"],
    }
    try:
        import pyswarms

        results["pyswarms"] = pyswarms.__version__
        paper_run(args.repeats, results)
        drop_in(args.repeats, results)
    except ImportError:
        results["pyswarms"] = None
    round_trips(results)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
