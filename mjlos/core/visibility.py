"""Exact visibility among cylinders, for the bounds of a relay chain (issue 19).

Segments are tested exactly (:func:`mjlos.core.geometry.segment_meets`, the closed-form clip of
the segment to a cylinder's slab): a link is clear when it meets no cylinder. Along a route's
centreline, :func:`single_link` says for each rover position whether some scout spot a lead
ahead sees the rover, and :func:`two_hop` whether some relay spot within range sees the rover
and some scout spot.
"""

from __future__ import annotations

import numpy as np

from mjlos.core.geometry import segment_meets
from mjlos.core.jit import njit

__all__ = ["link_clear", "single_link", "spots_along", "two_hop"]


@njit
def link_clear(a, b, tab) -> bool:
    """Whether the segment ``[a, b]`` meets none of the cylinders of ``tab`` (5, N)."""
    for i in range(tab.shape[1]):
        if segment_meets(a, b, tab, i, 0.0, 0.0):
            return False
    return True


def _arc(line: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))])


def spots_along(line: np.ndarray, s: np.ndarray, lateral, heights) -> np.ndarray:
    """``(len(s), len(lateral) · len(heights), 3)``: for each arc length ``s`` along the
    polyline ``line`` (K, 2) (clamped to its ends), the points offset ``lateral`` m to the left
    of its direction there, at each of ``heights``."""
    arc = _arc(line)
    s = np.clip(np.asarray(s, dtype=float), 0.0, arc[-1])
    k = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(line) - 2)
    d = line[k + 1] - line[k]
    d /= np.hypot(d[:, 0], d[:, 1])[:, None]
    base = line[k] + (s - arc[k])[:, None] * d
    left = np.column_stack([-d[:, 1], d[:, 0]])
    out = np.empty((len(s), len(lateral) * len(heights), 3))
    j = 0
    for off in lateral:
        for h in heights:
            out[:, j, :2] = base + off * left
            out[:, j, 2] = h
            j += 1
    return out


@njit
def single_link(rover, scout, tab, out) -> None:
    """``out[k]``: whether some spot ``scout[k, j]`` sees the rover point ``rover[k]``."""
    for k in range(rover.shape[0]):
        out[k] = False
        for j in range(scout.shape[1]):
            if link_clear(rover[k], scout[k, j], tab):
                out[k] = True
                break


@njit
def two_hop(rover, relay, scout, tab, reach: float, out) -> None:
    """``out[k]``: whether some relay spot ``relay[k, i]`` within ``reach`` (horizontally) of the
    rover point ``rover[k]`` sees it and sees some spot ``scout[k, j]``."""
    for k in range(rover.shape[0]):
        out[k] = False
        for i in range(relay.shape[1]):
            q = relay[k, i]
            if (q[0] - rover[k, 0]) ** 2 + (q[1] - rover[k, 1]) ** 2 > reach * reach:
                continue
            if not link_clear(rover[k], q, tab):
                continue
            for j in range(scout.shape[1]):
                if link_clear(q, scout[k, j], tab):
                    out[k] = True
                    break
            if out[k]:
                break
