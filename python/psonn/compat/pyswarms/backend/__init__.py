"""pyswarms' ``pyswarms.backend``: the pieces of a PSO loop written by hand.

``import psonn.compat.pyswarms.backend as P`` then pyswarms' "Custom Optimization Loop" runs as
written: :func:`create_swarm`, :func:`compute_pbest`, a topology's ``compute_gbest``,
``compute_velocity`` and ``compute_position``, the boundary and velocity handlers. Like
pyswarms', these operators are numpy on the arrays the loop holds (its random numbers from
``np.random``, so ``np.random.seed`` repeats a loop): a loop written by hand keeps its arithmetic
in the user's hands. psonn's engine, on either backend, runs the optimisers
(:class:`~psonn.compat.pyswarms.GlobalBestPSO`, :class:`~psonn.compat.pyswarms.LocalBestPSO`) and
:class:`psonn.Swarm`'s ask/tell loop.
"""

from . import generators, handlers, operators, swarms, topology
from .generators import create_swarm, generate_swarm, generate_velocity
from .handlers import BoundaryHandler, VelocityHandler
from .operators import (
    compute_objective_function,
    compute_pbest,
    compute_position,
    compute_velocity,
)
from .swarms import Swarm

__all__ = [
    "generators",
    "handlers",
    "operators",
    "swarms",
    "topology",
    "Swarm",
    "create_swarm",
    "generate_swarm",
    "generate_velocity",
    "compute_pbest",
    "compute_velocity",
    "compute_position",
    "compute_objective_function",
    "BoundaryHandler",
    "VelocityHandler",
]
