"""The free nodes of the sampler's fallback grid (spec §7.10, 7.11), counted and picked exactly.

A node of the grid ``g × g`` (nodes ``i / per_m``, :data:`mjlos.core.world._GRID` apart) is free
for a cylinder of radius ``r`` where no disc blocks it: a start or goal with need ``r +
keep_out``, or a placed cylinder of radius ``r_j`` with need ``max(r_j + r + min_gap, 0)``. A
disc blocks the nodes within ``need`` of its centre in x and y with ``dy² + dx² < need²``.

Two exact ways to the same free set: a sweep over every row of the field (:func:`_free_rows`),
and a list of the nodes that can still be free for any radius to come, each with its clearance,
kept across the fallbacks of one placement (:func:`_set_build`, :func:`_set_classify`). The
second is the first's answer for a cost that follows the free nodes, not the field's area.
"""

from __future__ import annotations

import math

import numpy as np

from mjlos.core.jit import njit

_SET_EPS = 1e-9  # m: a clearance this close to r is decided by the test itself (1e3x rounding)
_SET_MARGIN = 1e-6  # m: the list is drawn at needs this much short of the least radius's
MAX_SET_NODES = 1 << 22  # nodes the list may hold (13 bytes each); beyond, a sweep per fallback


@njit
def _bucket(x: float, y: float, cell: float, nx: int) -> int:
    ix = min(max(int(x // cell), 0), nx - 1)
    iy = min(max(int(y // cell), 0), nx - 1)
    return iy * nx + ix


@njit(inline="always")
def _blocks(x: float, c: float, dy2: float, need2: float) -> bool:
    """Whether a node ``x`` on a row ``dy2`` (squared) from a disc's centre ``c`` is blocked."""
    d = x - c
    return dy2 + d * d < need2


_SURE_W = 1e-3  # m: a half-width from which the roots decide the run without the test ...
_SURE_FRAC = 1e-6  # ... where each root is this far (in nodes) from a node: 1e3x the rounding


@njit
def _run(g, per_m: float, lo: int, hi: int, m: int, c: float, dy2: float, need2: float
         ) -> tuple[int, int]:  # fmt: skip
    """The nodes ``[i0, i1)`` of ``g[lo:hi]`` a disc of centre ``c`` (in x) blocks on a row
    ``dy2`` from its centre: those with ``dy2 + (g_i − c)² < need²`` (``g`` the nodes
    ``i / per_m``, exact multiples of the step, as :data:`_GRID`'s are). They are one run around
    ``m`` (the first node at or right of ``c``), between the roots ``c ± w``, ``w = √(need² −
    dy2)``.

    Where ``w`` >= :data:`_SURE_W` and each root is :data:`_SURE_FRAC` of a step or more from a
    node, the roots decide: the test's rounding (about 1e-10 of a step there) cannot move a
    node across. Else the run's ends start at the roots and step to the last nodes that pass the
    test itself (it is monotone on each side of ``c``)."""
    w = math.sqrt(max(need2 - dy2, 0.0))
    x0, x1 = (c - w) * per_m, (c + w) * per_m  # (rounded otherwise than the test: _SURE_FRAC)
    f0, f1 = math.floor(x0), math.floor(x1)
    i0 = min(max(int(f0) + 1, lo), m)  # left: a suffix of [lo, m)
    i1 = min(max(int(f1) + 1, m), hi)  # right: a prefix of [m, hi)
    sure = w >= _SURE_W and min(x0 - f0, f0 + 1.0 - x0) >= _SURE_FRAC
    if not (sure and min(x1 - f1, f1 + 1.0 - x1) >= _SURE_FRAC):
        while i0 > lo and _blocks(g[i0 - 1], c, dy2, need2):
            i0 -= 1
        while i0 < m and not _blocks(g[i0], c, dy2, need2):
            i0 += 1
        while i1 < hi and _blocks(g[i1], c, dy2, need2):
            i1 += 1
        while i1 > m and not _blocks(g[i1 - 1], c, dy2, need2):
            i1 -= 1
    return (i0, i1) if i0 < i1 else (0, 0)


@njit(inline="always")
def _nodes_below(g, v: float, per_m: float) -> int:
    """``np.searchsorted(g, v)`` on the grid ``g`` of nodes ``i / per_m``: the number of nodes
    below ``v``, from its estimate ``⌈v · per_m⌉`` stepped until the comparisons agree."""
    n = g.shape[0]
    i = min(max(math.ceil(v * per_m), 0), n)
    while i > 0 and g[i - 1] >= v:
        i -= 1
    while i < n and g[i] < v:
        i += 1
    return i


@njit(inline="always")
def _per_m(g) -> float:
    """The grid's nodes per metre (its nodes are ``i / per_m``)."""
    return 1.0 / g[1] if g.shape[0] > 1 else 1.0


@njit
def _disc_spans(g, per_m: float, centre, need):
    """Per disc ``(centre, need)``: the rows ``[r0, r1)`` and the nodes ``[lo, hi)`` of ``g``
    within ``need`` of its centre in y and x, and ``mid``, the first node at or right of it."""
    nd = centre.shape[0]
    span = np.empty((nd, 5), dtype=np.int64)
    for d in range(nd):
        x, y, r = centre[d, 0], centre[d, 1], need[d]
        span[d, 0] = _nodes_below(g, y - r, per_m)
        span[d, 1] = _nodes_below(g, y + r, per_m)
        span[d, 2] = _nodes_below(g, x - r, per_m)
        span[d, 3] = _nodes_below(g, x + r, per_m)
        span[d, 4] = min(max(_nodes_below(g, x, per_m), span[d, 2]), span[d, 3])
    return span


@njit
def _row_runs(g, per_m: float, iy, discs, n_discs, centre, need, span, start, stop) -> int:
    """The blocked runs of row ``iy`` by those of the discs ``discs[:n_discs]`` that reach it, into
    ``start``, ``stop``, sorted by start; the discs that end above the row are dropped from
    ``discs`` on the way, keeping their order. The discs come in order of their centres' x, so
    the runs come nearly sorted and an insertion sort orders them in about linear time (ties in
    any order: the union is the same). Returns the number of discs kept, one run each."""
    k = 0
    for q in range(n_discs):
        d = discs[q]
        if span[d, 1] <= iy:
            continue
        discs[k] = d
        dy = g[iy] - centre[d, 1]
        a, b = _run(g, per_m, span[d, 2], span[d, 3], span[d, 4], centre[d, 0], dy * dy,
                    need[d] * need[d])  # fmt: skip
        j = k
        while j > 0 and start[j - 1] > a:
            start[j], stop[j] = start[j - 1], stop[j - 1]
            j -= 1
        start[j], stop[j] = a, b
        k += 1
    return k


@njit
def _free_rows(g, centre, need):
    """The number of free nodes of each row of the grid ``g × g`` (a node is free where
    ``(x − c_x)² + (y − c_y)² >= need²`` for every disc, each disc touching the nodes within
    ``need`` of its centre in x and y), and the disc spans (:func:`_disc_spans`)."""
    free, span, _ = _sweep(g, centre, need, np.empty(0, np.int32))
    return free, span


@njit(inline="always")
def _activate(active, n_act: int, d: int, centre) -> int:
    """Insert disc ``d`` into the first ``n_act`` of ``active``, kept in order of their centres'
    x (after those with the same x); the new count."""
    j = n_act
    while j > 0 and centre[active[j - 1], 0] > centre[d, 0]:
        active[j] = active[j - 1]
        j -= 1
    active[j] = d
    return n_act + 1


@njit
def _sweep(g, centre, need, list_ix):
    """:func:`_free_rows`, and where ``list_ix`` is not empty, the free nodes' ``ix`` listed in
    row-major order into it while it holds them; also returns how many it listed, or its length
    + 1 where it could not hold them all (the sweep then stops). The rows are swept once, with
    the discs that reach the row kept in order of their centres' x."""
    n, nd, per_m = g.shape[0], centre.shape[0], _per_m(g)
    listing, listed = list_ix.shape[0] > 0, 0
    span = _disc_spans(g, per_m, centre, need)
    by_row = np.argsort(span[:, 0], kind="mergesort")
    active = np.empty(nd, dtype=np.int64)
    start, stop = np.empty(nd, dtype=np.int64), np.empty(nd, dtype=np.int64)
    free = np.zeros(n, dtype=np.int64)
    n_act, nxt = 0, 0
    for iy in range(n):
        while nxt < nd and span[by_row[nxt], 0] <= iy:  # add the discs that begin here
            d = by_row[nxt]
            nxt += 1
            if span[d, 1] > iy:
                n_act = _activate(active, n_act, d, centre)
        n_act = _row_runs(g, per_m, iy, active, n_act, centre, need, span, start, stop)
        free[iy] = n - _union(start, stop, n_act)
        if listing:
            if listed + free[iy] > list_ix.shape[0]:
                return free, span, list_ix.shape[0] + 1
            listed = _list_row(start, stop, n_act, n, list_ix, listed)
    return free, span, listed


@njit
def _list_row(start, stop, runs: int, n: int, list_ix, at: int) -> int:
    """List the free nodes of a row (of ``n``, blocked by the sorted runs) from ``at``."""
    x, reach = 0, 0
    for q in range(runs + 1):
        a, b = (max(start[q], reach), stop[q]) if q < runs else (n, n)
        if b <= a and q < runs:
            continue
        for ix in range(x, a):
            list_ix[at] = ix
            at += 1
        x = reach = b
    return at


@njit
def _union(start, stop, runs: int) -> int:
    """The number of nodes the first ``runs`` runs (sorted by start) cover together."""
    out, reach = 0, 0
    for k in range(runs):
        a, b = max(start[k], reach), stop[k]
        if b > a:
            out += b - a
            reach = b
    return out


@njit
def _free_node(g, centre, need, free, span, pick: int) -> tuple[int, int]:
    """``(ix, iy)`` of the free node number ``pick`` in row-major order (as ``np.nonzero`` of
    the free grid would list it), given each row's free count ``free`` (:func:`_free_rows`)."""
    nd = centre.shape[0]
    iy = 0
    while pick >= free[iy]:
        pick -= free[iy]
        iy += 1
    discs = np.empty(nd, dtype=np.int64)
    k = 0
    for d in np.argsort(centre[:, 0]):
        if span[d, 0] <= iy < span[d, 1]:
            discs[k] = d
            k += 1
    start, stop = np.empty(nd, dtype=np.int64), np.empty(nd, dtype=np.int64)
    runs = _row_runs(g, _per_m(g), iy, discs, k, centre, need, span, start, stop)
    x, reach = 0, 0  # x: the next node to look at; free nodes of this row before it counted
    for q in range(runs):
        a, b = max(start[q], reach), stop[q]
        if b <= a:
            continue
        if pick < a - x:
            return x + pick, iy
        pick -= a - x
        x = reach = b
    return x + pick, iy


@njit(inline="always")
def _in_disc(x: float, y: float, cx: float, cy: float, need: float) -> bool:
    """Whether the disc ``(cx, cy, need)`` blocks the node ``(x, y)``, as the sweep decides: the
    node within its spans (``c − need <= node < c + need`` in x and y), then the test."""
    if not (cy - need <= y < cy + need and cx - need <= x < cx + need):
        return False
    dy = y - cy
    return _blocks(x, cx, dy * dy, need * need)


@njit
def _node_free(g, ix, iy, r, keep, keep_out, xy, rad, head, nxt, cell, nx, min_gap) -> bool:
    """Whether node ``(ix, iy)`` is free for radius ``r``: no start or goal of ``keep`` and no
    placed cylinder (``xy``, ``rad``, bucketed from ``head`` through ``nxt`` by cells of side
    ``cell``, wider than any need) blocks it."""
    x, y = g[ix], g[iy]
    for q in range(keep.shape[0]):
        if _in_disc(x, y, keep[q, 0], keep[q, 1], r + keep_out):
            return False
    b = _bucket(x, y, cell, nx)
    bx, by = b % nx, b // nx
    for cy in range(max(by - 1, 0), min(by + 2, nx)):
        for cx in range(max(bx - 1, 0), min(bx + 2, nx)):
            j = head[cy * nx + cx]
            while j >= 0:
                if _in_disc(x, y, xy[j, 0], xy[j, 1], max(rad[j] + r + min_gap, 0.0)):
                    return False
                j = nxt[j]
    return True


@njit(inline="always")
def _seek(s_ix, a: int, b: int, k: int, lo: int) -> int:
    """The first index of the row segment ``s_ix[a:b]`` (sorted) at or right of ``lo``,
    stepped from a guess ``k`` in ``[a, b]``."""
    while k > a and s_ix[k - 1] >= lo:
        k -= 1
    while k < b and s_ix[k] < lo:
        k += 1
    return k


@njit(inline="always")
def _lower_row(g, per_m, s_ix, s_t, a, b, k, cx, dy, reach, base) -> int:
    """Lower the clearances of the listed nodes of one row (the segment ``[a, b)``, ``k`` a
    guess of where the disc's chord begins) that lie within ``reach`` of a disc's centre, ``dy``
    from its row, to their distance − ``base``. Returns where the chord began in the segment."""
    w2 = reach * reach - dy * dy
    if a == b or w2 < 0.0:
        return k
    w = math.sqrt(w2)
    lo, hi = math.floor((cx - w) * per_m) - 1, math.ceil((cx + w) * per_m) + 1
    k = _seek(s_ix, a, b, k, lo)
    for q in range(k, b):
        if s_ix[q] > hi:
            break
        dx = g[s_ix[q]] - cx
        s_t[q] = min(s_t[q], math.sqrt(dx * dx + dy * dy) - base)
    return k


@njit
def _set_lower(g, per_m: float, s_ix, s_t, row_ptr, cx: float, cy: float, base: float,
               cap: float) -> None:  # fmt: skip
    """Lower the listed nodes' clearances ``s_t`` by a disc of centre ``(cx, cy)`` whose need
    for radius ``r`` is ``base + r``: a node at distance ``d`` is free of it while ``r <= d −
    base``. Only nodes within ``base + cap`` can fall below ``cap`` (the clearances' ceiling);
    the rows are ``row_ptr``'s segments of the list, each in order of ``ix``."""
    reach = base + cap
    if not reach > 0.0:
        return
    n = row_ptr.shape[0] - 1
    for iy in range(max(math.floor((cy - reach) * per_m) - 1, 0),
                    min(math.ceil((cy + reach) * per_m) + 1, n - 1) + 1):  # fmt: skip
        a, b = row_ptr[iy], row_ptr[iy + 1]
        guess = a + (max(math.floor((cx - reach) * per_m), 0) * (b - a)) // n
        _lower_row(g, per_m, s_ix, s_t, a, b, min(guess, b), cx, g[iy] - cy, reach, base)


@njit
def _set_clearances(g, per_m: float, s_ix, s_t, row_ptr, centre, base, cap: float) -> None:
    """:func:`_set_lower` for every disc ``(centre, base)``, row by row: the discs that reach a
    row are kept in order of their centres' x, so each one's chord is found by a few steps from
    the last one's."""
    n, nd = row_ptr.shape[0] - 1, centre.shape[0]
    reach = base + cap
    first, last = np.full(nd, n, np.int64), np.empty(nd, np.int64)
    begins = np.zeros(n + 2, np.int64)  # the discs by their first row: a counting sort
    for d in range(nd):
        if reach[d] > 0.0:
            first[d] = min(max(math.floor((centre[d, 1] - reach[d]) * per_m) - 1, 0), n)
        last[d] = min(math.ceil((centre[d, 1] + reach[d]) * per_m) + 1, n - 1)
        begins[first[d] + 1] += 1
    for iy in range(n + 1):
        begins[iy + 1] += begins[iy]
    by_row = np.empty(nd, np.int64)
    for d in range(nd):
        by_row[begins[first[d]]] = d
        begins[first[d]] += 1
    active = np.empty(nd, np.int64)
    n_act, nxt = 0, 0
    for iy in range(n):
        while nxt < nd and first[by_row[nxt]] <= iy:
            n_act = _activate(active, n_act, by_row[nxt], centre)
            nxt += 1
        a, b = row_ptr[iy], row_ptr[iy + 1]
        kept, k = 0, a
        for q in range(n_act):
            d = active[q]
            if last[d] < iy:
                continue
            active[kept] = d
            kept += 1
            k = _lower_row(g, per_m, s_ix, s_t, a, b, k, centre[d, 0], g[iy] - centre[d, 1],
                           reach[d], base[d])  # fmt: skip
        n_act = kept


@njit
def _set_build(g, keep, keep_out, xy, rad, count, floor, cap, min_gap, limit):
    """The list of nodes that can be free for a radius at or above ``floor`` (against the
    starts and goals ``keep`` and the first ``count`` placed cylinders), in row-major order:
    ``(ok, s_ix, s_t, row_ptr)``, each node's ``ix`` and clearance ``s_t`` (the largest radius
    it is free for, at most ``cap``), and the rows' segments ``row_ptr``. ``ok`` is False (and
    the arrays empty) where more than ``limit`` nodes would be listed.

    The list is swept at needs :data:`_SET_MARGIN` short of ``floor``'s, so that it holds every
    node free at any radius from ``floor`` on, whatever the rounding; new cylinders only block
    more (:func:`_set_lower`)."""
    nk, n = keep.shape[0], g.shape[0]
    centre, base, need = np.empty((nk + count, 2)), np.empty(nk + count), np.empty(nk + count)
    for d in range(nk + count):
        c, base[d] = (keep[d], keep_out) if d < nk else (xy[d - nk], rad[d - nk] + min_gap)
        centre[d, 0], centre[d, 1] = c[0], c[1]
        need[d] = max(base[d] + (floor - _SET_MARGIN), 0.0)
    size = min(limit, n * n)
    s_ix = np.empty(size, np.int32)
    refused = False, s_ix[:0], np.empty(0), np.zeros(n + 1, np.int64)
    if size == 0:
        return refused
    free, _, listed = _sweep(g, centre, need, s_ix)
    if listed > size:
        return refused
    s_ix, s_t = s_ix[:listed], np.full(listed, cap)
    row_ptr = np.zeros(n + 1, np.int64)
    for iy in range(n):
        row_ptr[iy + 1] = row_ptr[iy] + free[iy]
    _set_clearances(g, _per_m(g), s_ix, s_t, row_ptr, centre, base, cap)
    return True, s_ix, s_t, row_ptr


@njit
def _set_classify(g, s_ix, s_t, free, row_ptr, r, floor, keep, keep_out, xy, rad, head, nxt,
                  cell, nx, min_gap) -> int:  # fmt: skip
    """Mark each listed node ``free`` (1) or not for radius ``r``, and drop those no radius at
    or above ``floor`` can free, keeping the order (``row_ptr`` follows): the number free. A
    clearance more than :data:`_SET_EPS` from ``r`` decides; one within it, the test against
    the nearby discs (:func:`_node_free`)."""
    kept, n_free, rows = 0, 0, row_ptr.shape[0] - 1
    for iy in range(rows):
        a, b = row_ptr[iy], row_ptr[iy + 1]
        row_ptr[iy] = kept  # (row iy + 1's start is read before it is written)
        for k in range(a, b):
            t = s_t[k]
            if t < floor - _SET_EPS:
                continue
            if kept < k:
                s_ix[kept], s_t[kept] = s_ix[k], t
            if t > r + _SET_EPS:
                ok = True
            elif t < r - _SET_EPS:
                ok = False
            else:
                ok = _node_free(g, s_ix[kept], iy, r, keep, keep_out, xy, rad, head, nxt, cell,
                                nx, min_gap)  # fmt: skip
            free[kept] = ok
            n_free += ok
            kept += 1
    row_ptr[rows] = kept
    return n_free


@njit
def _set_pick(free, row_ptr, pick: int) -> tuple[int, int]:
    """``(k, iy)``: the list index and the row of the free node number ``pick`` (in the list's
    row-major order)."""
    k = 0
    while True:
        if free[k]:
            if pick == 0:
                iy = 0
                while row_ptr[iy + 1] <= k:
                    iy += 1
                return k, iy
            pick -= 1
        k += 1
