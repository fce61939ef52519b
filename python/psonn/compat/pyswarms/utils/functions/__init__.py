"""pyswarms' ``pyswarms.utils.functions``: the single-objective benchmark functions."""

from . import single_obj

__all__ = ["single_obj"]
