#!/usr/bin/env python3
"""Six simulated records for checking `psonn identify`'s defaults on plants no setting was chosen on.

Each is written as NAME.csv into the folder given (columns u,y; the two-input, two-output one
u1,u2,ya,yb), from a fixed seed (the record's name), so the files are the same on every run:

  wh           Wiener-Hammerstein: a second-order filter, tanh, a second-order filter (1,000 rows)
  tanks        two tanks in cascade, square-root outflows, both overflowing at 10 (1,024 rows)
  duffing      a lightly damped oscillator with a cubic spring, Euler-integrated (1,000 rows)
  deadzone300  a dead zone before a second-order filter: a short record (300 rows)
  linear       a second-order linear plant with output noise (600 rows)
  mimo         a bilinear two-input, two-output plant (800 rows)

Usage: scripts/synthetic-records.py DIR
"""
import math
import os
import random
import sys

def steps(rng, n, hold_lo, hold_hi, lo, hi):
    u, v, left = [], 0.0, 0
    for _ in range(n):
        if left == 0:
            v = rng.uniform(lo, hi); left = rng.randint(hold_lo, hold_hi)
        u.append(v); left -= 1
    return u

def filtered_noise(rng, n, a, scale):
    u, x = [], 0.0
    for _ in range(n):
        x = a * x + (1 - a) * rng.gauss(0, 1)
        u.append(scale * x)
    return u

def write(path, cols, names):
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for row in zip(*cols):
            f.write(",".join(f"{v:.6g}" for v in row) + "\n")

def wiener_hammerstein(rng, n):
    u = filtered_noise(rng, n, 0.6, 3.0)
    y, x1, x2, z1, z2 = [], 0.0, 0.0, 0.0, 0.0
    for t in range(n):
        x1, x2 = 1.2 * x1 - 0.5 * x2 + 0.3 * u[t], x1  # first linear block
        w = math.tanh(x1)                             # static nonlinearity
        z1, z2 = 1.5 * z1 - 0.7 * z2 + 0.2 * w, z1    # second linear block
        y.append(z1 + rng.gauss(0, 0.01))
    return [u, y], ["u", "y"]

def two_tanks(rng, n):
    u = steps(rng, n, 20, 60, 0.0, 1.0)
    h1, h2, y = 2.0, 2.0, []
    dt = 1.0
    for t in range(n):
        for _ in range(10):
            q1 = 0.35 * math.sqrt(max(h1, 0))
            h1 += dt / 10 * (1.6 * u[t] - q1)
            h1 = min(max(h1, 0.0), 10.0)  # overflow of the upper tank
            q2 = 0.3 * math.sqrt(max(h2, 0))
            h2 += dt / 10 * (q1 - q2)
            h2 = min(max(h2, 0.0), 10.0)
        y.append(h2 + rng.gauss(0, 0.02))
    return [[10 * v for v in u], y], ["u", "y"]

def duffing(rng, n):
    u = filtered_noise(rng, n, 0.3, 1.5)
    x, v, y, dt = 0.0, 0.0, [], 0.05
    for t in range(n):
        for _ in range(5):
            a = u[t] - 0.4 * v - 1.0 * x - 2.0 * x ** 3
            v += dt / 5 * a
            x += dt / 5 * v
        y.append(x + rng.gauss(0, 0.005))
    return [u, y], ["u", "y"]

def hammerstein_deadzone(rng, n):
    u = steps(rng, n, 3, 12, -2.0, 2.0)
    y, y1, y2 = [], 0.0, 0.0
    for t in range(n):
        d = 0.0 if abs(u[t]) < 0.5 else u[t] - math.copysign(0.5, u[t])
        yt = 1.3 * y1 - 0.45 * y2 + 0.25 * d + rng.gauss(0, 0.02)
        y2, y1 = y1, yt
        y.append(yt)
    return [u, y], ["u", "y"]

def linear2(rng, n):
    u = steps(rng, n, 2, 10, -1.0, 1.0)
    y, y1, y2, e1 = [], 0.0, 0.0, 0.0
    for t in range(n):
        yt = 1.4 * y1 - 0.6 * y2 + 0.5 * u[t - 1 if t else 0]
        y2, y1 = y1, yt
        y.append(yt + rng.gauss(0, 0.05))
    return [u, y], ["u", "y"]

def mimo_bilinear(rng, n):
    u1 = steps(rng, n, 3, 15, -1.0, 1.0)
    u2 = filtered_noise(rng, n, 0.5, 1.0)
    ya, yb, out_a, out_b = 0.0, 0.0, [], []
    for t in range(n):
        ya = 0.8 * ya + 0.3 * u1[t] + 0.2 * u1[t] * yb
        yb = 0.7 * yb + 0.4 * math.sin(u2[t]) + 0.1 * ya
        out_a.append(ya + rng.gauss(0, 0.01)); out_b.append(yb + rng.gauss(0, 0.01))
    return [u1, u2, out_a, out_b], ["u1", "u2", "ya", "yb"]

PLANTS = {"wh": (wiener_hammerstein, 1000), "tanks": (two_tanks, 1024), "duffing": (duffing, 1000),
          "deadzone300": (hammerstein_deadzone, 300), "linear": (linear2, 600),
          "mimo": (mimo_bilinear, 800)}


def main(args):
    if len(args) != 1:
        sys.exit(__doc__)
    for name, (plant, rows) in PLANTS.items():
        cols, names = plant(random.Random(name), rows)
        write(os.path.join(args[0], name + ".csv"), cols, names)


if __name__ == "__main__":
    main(sys.argv[1:])
