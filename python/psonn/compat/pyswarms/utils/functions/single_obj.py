"""pyswarms' ``pyswarms.utils.functions.single_obj``: benchmark functions of an
``(n_particles, dimensions)`` array, one cost per particle, as pyswarms 1.3 defines them (the
same formulas; pyswarms also refuses positions outside each function's domain, these do not).
"""

import numpy as np

__all__ = [
    "ackley",
    "beale",
    "booth",
    "easom",
    "goldstein",
    "himmelblau",
    "levi",
    "matyas",
    "rastrigin",
    "rosenbrock",
    "sphere",
    "threehump",
]


def sphere(x):
    """Σ x², minimum 0 at the origin."""
    return (x**2.0).sum(axis=1)


def rastrigin(x):
    """10 d + Σ (x² − 10 cos 2πx), minimum 0 at the origin."""
    d = x.shape[1]
    return 10.0 * d + (x**2.0 - 10.0 * np.cos(2.0 * np.pi * x)).sum(axis=1)


def ackley(x):
    """Ackley's function, minimum 0 at the origin."""
    d = x.shape[1]
    j = (
        -20.0 * np.exp(-0.2 * np.sqrt((1 / d) * (x**2).sum(axis=1)))
        - np.exp((1 / float(d)) * np.cos(2 * np.pi * x).sum(axis=1))
        + 20.0
        + np.exp(1)
    )
    return j


def rosenbrock(x):
    """Σ 100 (x_{i+1} − x_i²)² + (1 − x_i)², minimum 0 at (1, …, 1)."""
    r = np.sum(100 * (x.T[1:] - x.T[:-1] ** 2.0) ** 2 + (1 - x.T[:-1]) ** 2.0, axis=0)
    return r


def beale(x):
    """Beale's function (2-D), minimum 0 at (3, 0.5)."""
    a, b = x[:, 0], x[:, 1]
    return (1.5 - a + a * b) ** 2.0 + (2.25 - a + a * b**2.0) ** 2.0 + (2.625 - a + a * b**3.0) ** 2.0


def booth(x):
    """Booth's function (2-D), minimum 0 at (1, 3)."""
    a, b = x[:, 0], x[:, 1]
    return (a + 2 * b - 7) ** 2.0 + (2 * a + b - 5) ** 2.0


def easom(x):
    """Easom's function (2-D), minimum −1 at (π, π)."""
    a, b = x[:, 0], x[:, 1]
    return -1 * np.cos(a) * np.cos(b) * np.exp(-1 * ((a - np.pi) ** 2 + (b - np.pi) ** 2))


def goldstein(x):
    """Goldstein–Price (2-D), minimum 3 at (0, −1)."""
    a, b = x[:, 0], x[:, 1]
    term1 = 1 + (a + b + 1) ** 2.0 * (19 - 14 * a + 3 * a**2.0 - 14 * b + 6 * a * b + 3 * b**2.0)
    term2 = 30 + (2 * a - 3 * b) ** 2.0 * (
        18 - 32 * a + 12 * a**2.0 + 48 * b - 36 * a * b + 27 * b**2.0
    )
    return term1 * term2


def himmelblau(x):
    """Himmelblau's function (2-D), minimum 0 at four points, (3, 2) among them."""
    a, b = x[:, 0], x[:, 1]
    return (a**2.0 + b - 11) ** 2.0 + (a + b**2.0 - 7) ** 2.0


def levi(x):
    """Lévi's function N.13 (2-D), minimum 0 at (1, 1)."""
    a, b = x[:, 0], x[:, 1]
    mask = np.full(a.shape, np.pi)
    return (
        np.sin(3 * mask * a) ** 2.0
        + (a - 1) ** 2.0 * (1 + np.sin(3 * mask * b) ** 2.0)
        + (b - 1) ** 2.0 * (1 + np.sin(2 * mask * b) ** 2.0)
    )


def matyas(x):
    """Matyas' function (2-D), minimum 0 at the origin."""
    a, b = x[:, 0], x[:, 1]
    return 0.26 * (a**2.0 + b**2) - 0.48 * a * b


def threehump(x):
    """The three-hump camel (2-D), minimum 0 at the origin."""
    a, b = x[:, 0], x[:, 1]
    return 2 * a**2 - 1.05 * (a**4) + (a**6) / 6 + a * b + b**2
