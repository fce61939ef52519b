"""The pyswarms drop-in against pyswarms 1.3 on pyswarms' own documented examples, seed by seed.

    python python/benches/behaviour_vs_pyswarms.py [--seeds 300] [--json]

The random numbers differ (psonn's Philox against numpy's), so single runs differ; what must
agree is how the swarm behaves over many seeds. Each case is run with ``np.random.seed(s)`` for
every seed, once through ``pyswarms`` and once through ``psonn.compat.pyswarms`` (the import line
is the only difference), and the share of runs that reach the optimum (cost < 1e-6), the median
and the mean final cost are printed side by side. The cases are pyswarms' "Basic Optimization"
tutorial (GlobalBestPSO and LocalBestPSO on the sphere, c1 = 0.5, c2 = 0.3, w = 0.9, 10
particles, 1000 iterations) and its Rastrigin example in [-5.12, 5.12]^2, with the default
boundary handler (periodic) and with ``bh_strategy="nearest"``.

Needs pyswarms (``pip install pyswarms``).
"""

import argparse
import json

import numpy as np
import pyswarms

import psonn.compat.pyswarms as dropin

OPTIONS = {"c1": 0.5, "c2": 0.3, "w": 0.9}
BOUNDS = (-5.12 * np.ones(2), 5.12 * np.ones(2))


def sphere(x):
    return (x**2.0).sum(axis=1)


def rastrigin(x):
    return 10.0 * x.shape[1] + (x**2.0 - 10.0 * np.cos(2.0 * np.pi * x)).sum(axis=1)


CASES = {
    "GlobalBestPSO, sphere": (lambda ps: ps.single.GlobalBestPSO(10, 2, OPTIONS), sphere),
    "LocalBestPSO k=2 p=2, sphere": (
        lambda ps: ps.single.LocalBestPSO(10, 2, {**OPTIONS, "k": 2, "p": 2}),
        sphere,
    ),
    "GlobalBestPSO, Rastrigin, periodic": (
        lambda ps: ps.single.GlobalBestPSO(10, 2, OPTIONS, bounds=BOUNDS),
        rastrigin,
    ),
    "GlobalBestPSO, Rastrigin, nearest": (
        lambda ps: ps.single.GlobalBestPSO(10, 2, OPTIONS, bounds=BOUNDS, bh_strategy="nearest"),
        rastrigin,
    ),
    "LocalBestPSO k=3 p=2 (20 particles), Rastrigin, periodic": (
        lambda ps: ps.single.LocalBestPSO(20, 2, {**OPTIONS, "k": 3, "p": 2}, bounds=BOUNDS),
        rastrigin,
    ),
}


def final_costs(module, make, objective, seeds):
    costs = []
    for s in range(seeds):
        np.random.seed(s)
        cost, _ = make(module).optimize(objective, iters=1000, verbose=False)
        costs.append(float(cost))
    return np.array(costs)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=300)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = []
    for name, (make, objective) in CASES.items():
        for label, module in (("pyswarms", pyswarms), ("psonn", dropin)):
            c = final_costs(module, make, objective, args.seeds)
            rows.append(
                {
                    "case": name,
                    "swarm": label,
                    "seeds": args.seeds,
                    "solved": float(np.mean(c < 1e-6)),
                    "median": float(np.median(c)),
                    "mean": float(np.mean(c)),
                }
            )
            if not args.json:
                r = rows[-1]
                print(
                    f"{name:58s} {label:9s} solved {100 * r['solved']:5.1f} %  "
                    f"median {r['median']:.2e}  mean {r['mean']:.3g}"
                )
    if args.json:
        print(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
