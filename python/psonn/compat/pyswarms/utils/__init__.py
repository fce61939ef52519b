"""pyswarms' ``pyswarms.utils``: its benchmark functions (``functions.single_obj``)."""

from . import functions

__all__ = ["functions"]
