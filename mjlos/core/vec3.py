"""3-vectors as tuples of floats for the compiled code: they live in registers, never on the heap.

Every function takes and returns ``(x, y, z)`` tuples (a length-3 array works as input too).
"""

from __future__ import annotations

import math

from mjlos.core.jit import njit

__all__ = ["add", "cross", "dot", "finite", "norm", "put", "scale", "sub", "unit"]


@njit
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit
def scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


@njit
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit
def norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit
def unit(a, fallback):
    """``a / ‖a‖``, or ``fallback`` when ``‖a‖ <= 1e-12``."""
    n = norm(a)
    if n <= 1e-12:
        return (fallback[0], fallback[1], fallback[2])
    return (a[0] / n, a[1] / n, a[2] / n)


@njit
def finite(a) -> bool:
    """Are all three components finite?"""
    return math.isfinite(a[0]) and math.isfinite(a[1]) and math.isfinite(a[2])


@njit
def put(arr, a) -> None:
    """Write the 3-vector ``a`` into the array ``arr`` (a record's (3,) field)."""
    arr[0], arr[1], arr[2] = a[0], a[1], a[2]
