"""Exact visibility among cylinders, for the bounds of a relay chain (issue 19).

Segments are tested exactly (:func:`mjlos.core.geometry.segment_meets`, the closed-form clip of
the segment to a cylinder's slab): a link is clear when it meets no cylinder. Along a route's
centreline, :func:`single_link` says for each rover position whether some scout spot a lead
ahead sees the rover, and :func:`relay_hops` how few relays chain the rover to one.
"""

from __future__ import annotations

import numpy as np

from mjlos.core.geometry import segment_meets
from mjlos.core.jit import njit

__all__ = ["arc_lengths", "link_clear", "relay_hops", "single_link", "spots_along"]


@njit
def link_clear(a, b, tab) -> bool:
    """Whether the segment ``[a, b]`` meets none of the cylinders of ``tab`` (5, N)."""
    for i in range(tab.shape[1]):
        if segment_meets(a, b, tab, i, 0.0, 0.0):
            return False
    return True


def arc_lengths(line: np.ndarray) -> np.ndarray:
    """The arc length at each vertex of the polyline ``line`` (K, ≥ 2) [m], 0 at the first."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(line[:, :2], axis=0).T))])


def spots_along(line: np.ndarray, s: np.ndarray, lateral, heights) -> np.ndarray:
    """``(len(s), len(lateral) · len(heights), 3)``: for each arc length ``s`` along the
    polyline ``line`` (K, 2) (clamped to its ends), the points offset ``lateral`` m to the left
    of its direction there, at each of ``heights``."""
    arc = arc_lengths(line)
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
def relay_hops(rover, relay, scout, tab, reach: float, max_relays: int) -> int:
    """The fewest relays that chain the rover point ``rover`` to one of the ``scout`` spots
    through the ``relay`` spots (N, 3): a breadth-first search of the visibility graph whose edges
    are clear links no longer than ``reach`` horizontally (the last hop, to the scout, too);
    ``max_relays + 1`` when none up to ``max_relays`` does."""
    for j in range(scout.shape[0]):
        if link_clear(rover, scout[j], tab):
            return 0
    n = relay.shape[0]
    seen = np.zeros(n, dtype=np.bool_)
    frontier = np.empty(n, dtype=np.int64)
    nxt = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):  # the relays the rover sees
        if _near(rover, relay[i], reach) and link_clear(rover, relay[i], tab):
            seen[i] = True
            frontier[m] = i
            m += 1
    for hops in range(1, max_relays + 1):
        for f in range(m):
            q = relay[frontier[f]]
            for j in range(scout.shape[0]):
                if _near(q, scout[j], reach) and link_clear(q, scout[j], tab):
                    return hops
        if hops == max_relays:
            break
        k = 0
        for f in range(m):
            q = relay[frontier[f]]
            for i in range(n):
                if not seen[i] and _near(q, relay[i], reach) and link_clear(q, relay[i], tab):
                    seen[i] = True
                    nxt[k] = i
                    k += 1
        frontier[:k] = nxt[:k]
        m = k
        if m == 0:
            break
    return max_relays + 1


@njit
def _near(a, b, reach: float) -> bool:
    return (a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 <= reach * reach
