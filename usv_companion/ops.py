"""Elementary functions for one boat (``math``, fast on floats) or many (``numpy``, arrays).

The guidance and control laws are written once against this small namespace, so that the
single-boat controller and the vectorised batch simulator run the same equations.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class ScalarOps:
    """Operations on Python floats."""

    sqrt = staticmethod(math.sqrt)
    atan = staticmethod(math.atan)
    atan2 = staticmethod(math.atan2)
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    exp = staticmethod(math.exp)
    pi = math.pi

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        return a if cond else b

    @staticmethod
    def maximum(a: float, b: float) -> float:
        """max(a, b), NaN propagating as numpy's (``max`` would turn a NaN into a limit)."""
        return a if a > b or a != a else b

    @staticmethod
    def minimum(a: float, b: float) -> float:
        """min(a, b), NaN propagating as numpy's."""
        return a if a < b or a != a else b

    @staticmethod
    def wrap(angle: float) -> float:
        """Wrap to [-pi, pi)."""
        return (angle + math.pi) % (2.0 * math.pi) - math.pi


class ArrayOps:
    """The same operations, element-wise on numpy arrays."""

    sqrt = staticmethod(np.sqrt)
    atan = staticmethod(np.arctan)
    atan2 = staticmethod(np.arctan2)
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    exp = staticmethod(np.exp)
    where = staticmethod(np.where)
    maximum = staticmethod(np.maximum)
    minimum = staticmethod(np.minimum)
    pi = math.pi

    @staticmethod
    def wrap(angle: Any) -> Any:
        """Wrap to [-pi, pi)."""
        return np.mod(angle + math.pi, 2.0 * math.pi) - math.pi


Ops = type[ScalarOps] | type[ArrayOps]


def wrap_angle(angle: float) -> float:
    """Wrap an angle in radians to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
