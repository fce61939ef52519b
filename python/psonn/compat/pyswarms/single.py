"""pyswarms' ``pyswarms.single``: the single-objective optimisers, on psonn's swarm."""

from . import GlobalBestPSO, LocalBestPSO

__all__ = ["GlobalBestPSO", "LocalBestPSO"]
