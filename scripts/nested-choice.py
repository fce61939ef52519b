#!/usr/bin/env python3
"""Nested evaluation of `psonn identify`'s choice rule, from candidates.csv files alone.

Each held-out block in turn is the outer one: a rule chooses among the eligible candidates by
the geometric mean of their other blocks' scores, and the outer block's score of that choice is
the rule's loss there. A rule's nested score is the geometric mean of its four losses, so it
measures how well choosing on some blocks carries to a block the choice did not see, without
reading any test part. Three rules are compared:

  seeds    every eligible candidate competes, single seeds of a fit beside its seed mean
           (identify's rule);
  means    a fit with a seed mean (`<fit>/mean`) competes as that mean only;
  typical  a single seed of a nonlinear fit competes only when the geometric mean of its fit's
           seeds' scores is below the best linear candidate's (the refit is one more draw).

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
                    "linear": r["linear"] == "true",
                    "eligible": eligible,
                    "folds": [float(x) if x else math.nan for x in folds],
                }
            )
    return rows


def geometric_mean(xs):
    return math.exp(sum(math.log(x) for x in xs) / len(xs))


def fit_of(name):
    seed = re.fullmatch(r"(.*)/s\d+", name)
    return seed.group(1) if seed else None


def pool(rows, rule, inner):
    means = {r["name"][: -len("/mean")] for r in rows if r["name"].endswith("/mean")}
    eligible = [r for r in rows if r["eligible"]]
    if rule == "typical":
        best_linear = min(inner(r) for r in eligible if r["linear"])
    out = []
    for r in eligible:
        fit = fit_of(r["name"])
        if rule == "means" and fit in means:
            continue
        if rule == "typical" and fit and not r["linear"]:
            seeds = [x for x in rows if fit_of(x["name"]) == fit and not math.isnan(inner(x))]
            if geometric_mean([inner(x) for x in seeds]) >= best_linear:
                continue
        out.append(r)
    return out


def nested(rows, rule):
    blocks = len(rows[0]["folds"])
    losses, picks = [], []
    for b in range(blocks):
        def inner(r):
            other = [f for i, f in enumerate(r["folds"]) if i != b]
            return math.nan if any(math.isnan(f) for f in other) else geometric_mean(other)

        best = min(pool(rows, rule, inner), key=inner)
        losses.append(best["folds"][b])
        picks.append(best["name"])
    return geometric_mean(losses), losses, picks


def main(paths):
    if not paths:
        sys.exit(__doc__)
    rules = ["seeds", "means", "typical"]
    print("| run | " + " | ".join(f"{r}: nested score" for r in rules) + " | typical's picks by outer block |")
    print("|---|" + "---|" * (len(rules) + 1))
    for path in paths:
        rows = load(path)
        scores = [nested(rows, rule) for rule in rules]
        cells = " | ".join(f"{score:.4f}" for score, _, _ in scores)
        print(f"| {path} | {cells} | {', '.join(scores[-1][2])} |")


if __name__ == "__main__":
    main(sys.argv[1:])
