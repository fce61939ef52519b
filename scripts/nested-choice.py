#!/usr/bin/env python3
"""Nested evaluation of `psonn identify`'s choice rule, from candidates.csv files alone.

Each held-out block in turn is the outer one: a rule chooses among the eligible candidates by
the geometric mean of their other blocks' scores, and the outer block's score of that choice is
the rule's loss there. A rule's nested score is the geometric mean of its four losses, so it
measures how well choosing on some blocks carries to a block the choice did not see, without
reading any test part. Two rules are compared:

  seeds   every eligible candidate competes, single seeds of a fit beside its seed mean;
  means   a fit with a seed mean (`<fit>/mean`) competes as that mean only (identify's rule).

Usage: scripts/nested-choice.py RUN/candidates.csv [...]
"""
import csv
import math
import re
import sys


def load(path):
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            blocks = [k for k in r if re.fullmatch(r"fold\d+", k)]
            folds = [r[k] for k in blocks]
            eligible = r["cv"] != "" and r["excluded"] == "" and all(folds)
            rows.append(
                {
                    "name": r["candidate"],
                    "eligible": eligible,
                    "folds": [float(x) if x else math.nan for x in folds],
                }
            )
    return rows


def geometric_mean(xs):
    return math.exp(sum(math.log(x) for x in xs) / len(xs))


def pool(rows, rule):
    means = {r["name"][: -len("/mean")] for r in rows if r["name"].endswith("/mean")}
    out = []
    for r in rows:
        if not r["eligible"]:
            continue
        seed = re.fullmatch(r"(.*)/s\d+", r["name"])
        if rule == "means" and seed and seed.group(1) in means:
            continue
        out.append(r)
    return out


def nested(rows, rule):
    candidates = pool(rows, rule)
    blocks = len(rows[0]["folds"])
    losses, picks = [], []
    for b in range(blocks):
        inner = lambda r: geometric_mean([f for i, f in enumerate(r["folds"]) if i != b])
        best = min(candidates, key=inner)
        losses.append(best["folds"][b])
        picks.append(best["name"])
    return geometric_mean(losses), losses, picks


def main(paths):
    if not paths:
        sys.exit(__doc__)
    print("| run | seeds: nested score | means: nested score | means ÷ seeds | means' picks by outer block |")
    print("|---|---|---|---|---|")
    for path in paths:
        rows = load(path)
        seeds, _, _ = nested(rows, "seeds")
        means, _, picks = nested(rows, "means")
        print(f"| {path} | {seeds:.4f} | {means:.4f} | {means / seeds:.3f} | {', '.join(picks)} |")


if __name__ == "__main__":
    main(sys.argv[1:])
