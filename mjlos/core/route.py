"""The rover's route: a shortest path among the grown cylinders, followed by pursuit (spec §7.7).

The modulation of eq. 30 and the obstacle modulation are local: in front of touching or
overlapping cylinders (a concave cluster) the rover's straight-to-goal field (eq. 1) leads into a
pocket where every modulated direction is blocked, and it stops. The route removes that local
minimum: once per obstacle set the rover's footprint (cylinders based below its height, grown by
its radius and the buffer) is rasterised, A* finds the cheapest 8-connected path, cells near an
obstacle costing more so the path keeps to the middle of a passage, and the path is shortened by
pulling it taut wherever a straight piece keeps the clearance the grid path had. Each step the
rover's field aims at a *carrot* a look-ahead further along the route than its own projection
(:func:`route_carrot`), and the UAV scouts ahead along the same direction.

The grid's memory and work are bounded: a planning window that would hold more than
:data:`MAX_CELLS` cells at the asked resolution, or whose cylinders would take more than
:data:`MAX_WORK` cell visits to draw, is planned on the coarser grid that fits
(:func:`grid_step`), so one plan needs at most about ``MAX_CELLS × 161`` bytes (≈ 340 MB) and a
fraction of a second to draw, whatever the workspace and the cylinders. The presets' worlds plan
on at most ≈ 10⁵ cells (at most ≈ 7·10⁵ for a UAV detour across their 140 m workspace) and
≈ 10⁵ visits, far below both, so their routes are those of the asked grid. A coarse grid sees a
cylinder narrower than its spacing only where a cell centre falls inside it: the route is then a
guide, and the reactive avoidance keeps the vehicles clear.
"""

from __future__ import annotations

import math

import numpy as np

from mjlos.core.geometry import CX, CY, Z0, Z1, R
from mjlos.core.jit import njit

__all__ = [
    "MAX_CELLS",
    "MAX_WORK",
    "grid_step",
    "plan_path",
    "plan_route",
    "route_carrot",
    "route_clear",
    "segment_gap",
]

_SQRT2 = math.sqrt(2.0)
_WINDOW = 8  # route segments searched for the rover's projection, from its last one on
_ESCAPE = 3  # cells round a blocked start that a path may cross ...
_ESCAPE_COST = 50.0  # ... at this extra cost each
# A planning grid holds at most this many cells: 161 bytes each (two float grids, A*'s cost,
# parent and closed arrays, and its heap of up to 8 entries per cell), ≈ 340 MB in all.
MAX_CELLS = 2**21
# ... and drawing the cylinders on it visits at most this many cells (≈ 0.3 s): a few huge
# cylinders, or many, each covering much of the window, coarsen it further.
MAX_WORK = 2**26


@njit
def _blocks(tab, i: int, lo: float, hi: float) -> bool:
    """Does cylinder ``i`` reach into the height band ``[lo, hi]`` a vehicle occupies?"""
    return tab[Z0, i] <= hi and tab[Z1, i] >= lo


@njit
def _reach_of(tab, i: int, lo: float, hi: float, inflate: float, shade: float) -> float:
    """The radius cylinder ``i`` is drawn with on the clearance grid: grown by ``inflate`` if it
    reaches into the band ``[lo, hi]``, bare if it is based above it and ``shade`` > 0; -1 if it
    is not drawn."""
    over = tab[Z0, i] > hi
    if not (over or _blocks(tab, i, lo, hi)) or (over and shade <= 0.0):
        return -1.0
    return tab[R, i] + (0.0 if over else inflate)


@njit
def _span(a: float, b: float, origin: float, res: float, n: int):
    """The first and last of the ``n`` grid lines ``origin + k res`` that a cylinder spanning
    ``[a, b]`` is drawn on (``first > last``: none)."""
    return max(math.floor((a - origin) / res), 0), min(math.ceil((b - origin) / res), n - 1)


@njit
def _clearance_grid(tab, x0, y0, res, nx, ny, inflate, lo, hi, reach, shade, out, cost) -> None:
    """``out[iy, ix]``: the horizontal signed distance of the cell centre to the nearest
    cylinder reaching into the band ``[lo, hi]``, grown by ``inflate``; ``reach`` where that is
    farther. Cells under a cylinder based above the band (the rover passes beneath it, but the
    link cannot) add ``shade`` to ``cost``."""
    out[:, :] = reach
    for i in range(tab.shape[1]):
        r = _reach_of(tab, i, lo, hi, inflate, shade)
        if r < 0.0:
            continue
        over = tab[Z0, i] > hi
        cx, cy = tab[CX, i], tab[CY, i]
        lo_x, hi_x = _span(cx - r - reach, cx + r + reach, x0, res, nx)
        lo_y, hi_y = _span(cy - r - reach, cy + r + reach, y0, res, ny)
        for iy in range(lo_y, hi_y + 1):
            py = y0 + iy * res - cy
            for ix in range(lo_x, hi_x + 1):
                px = x0 + ix * res - cx
                d = math.sqrt(px * px + py * py) - r
                if over:
                    if d < 0.0:
                        cost[iy, ix] += shade
                elif d < out[iy, ix]:
                    out[iy, ix] = d


@njit
def _heap_push(hf, hi, n: int, f: float, i: int) -> int:
    k = n
    hf[k], hi[k] = f, i
    while k > 0:
        parent = (k - 1) // 2
        if hf[parent] <= hf[k]:
            break
        hf[parent], hf[k] = hf[k], hf[parent]
        hi[parent], hi[k] = hi[k], hi[parent]
        k = parent
    return n + 1


@njit
def _heap_pop(hf, hi, n: int):
    f, i = hf[0], hi[0]
    n -= 1
    hf[0], hi[0] = hf[n], hi[n]
    k = 0
    while True:
        a, b, m = 2 * k + 1, 2 * k + 2, k
        if a < n and hf[a] < hf[m]:
            m = a
        if b < n and hf[b] < hf[m]:
            m = b
        if m == k:
            break
        hf[m], hf[k] = hf[k], hf[m]
        hi[m], hi[k] = hi[k], hi[m]
        k = m
    return f, i, n


@njit
def _astar(cost, start: int, goal: int, nx: int):
    """Cheapest 8-connected path from cell ``start`` to ``goal`` over ``cost`` (inf: blocked),
    a step costing its length (in cells) times the mean cost of its two cells. Returns the cell
    indices from start to goal, empty if there is none."""
    ny = cost.shape[0]
    n = nx * ny
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    hf = np.empty(8 * n + 1)
    hi = np.empty(8 * n + 1, dtype=np.int64)
    gx, gy = goal % nx, goal // nx
    g[start] = 0.0
    size = _heap_push(hf, hi, 0, 0.0, start)
    while size > 0:
        _, c, size = _heap_pop(hf, hi, size)
        if closed[c]:
            continue
        closed[c] = True
        if c == goal:
            break
        cx, cy = c % nx, c // nx
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                if dx == 0 and dy == 0:
                    continue
                x, y = cx + dx, cy + dy
                if x < 0 or y < 0 or x >= nx or y >= ny or closed[y * nx + x]:
                    continue
                if not math.isfinite(cost[y, x]):
                    continue
                if (
                    dx != 0
                    and dy != 0
                    and not (math.isfinite(cost[cy, x]) and math.isfinite(cost[y, cx]))
                ):
                    continue  # no corner cutting past a blocked cell
                step = _SQRT2 if dx != 0 and dy != 0 else 1.0
                k = y * nx + x
                t = g[c] + step * 0.5 * (cost[cy, cx] + cost[y, x])
                if t < g[k]:
                    g[k] = t
                    parent[k] = c
                    ax, ay = abs(x - gx), abs(y - gy)
                    h = max(ax, ay) + (_SQRT2 - 1.0) * min(ax, ay)  # octile, cost >= 1
                    size = _heap_push(hf, hi, size, t + h, k)
    if not closed[goal]:
        return np.empty(0, dtype=np.int64)
    m = 0
    c = goal
    while c != -1:
        m += 1
        c = parent[c]
    out = np.empty(m, dtype=np.int64)
    c = goal
    for j in range(m - 1, -1, -1):
        out[j] = c
        c = parent[c]
    return out


@njit
def segment_gap(a, b, tab, inflate: float, lo: float, hi: float, over: bool = False) -> float:
    """Least horizontal clearance of the segment ``[a, b]`` from the cylinders reaching into the
    band ``[lo, hi]``, grown by ``inflate`` (``over``: from those based above it instead)."""
    best = math.inf
    dx, dy = b[0] - a[0], b[1] - a[1]
    dd = dx * dx + dy * dy
    for i in range(tab.shape[1]):
        if (tab[Z0, i] <= hi) if over else not _blocks(tab, i, lo, hi):
            continue
        wx, wy = tab[CX, i] - a[0], tab[CY, i] - a[1]
        s = min(max((wx * dx + wy * dy) / dd, 0.0), 1.0) if dd > 0.0 else 0.0
        ex, ey = a[0] + s * dx - tab[CX, i], a[1] + s * dy - tab[CY, i]
        best = min(best, math.sqrt(ex * ex + ey * ey) - tab[R, i] - inflate)
    return best


@njit
def _pull_taut(pts, tab, inflate: float, lo: float, hi: float, keep: float, shade: bool):
    """Drop the vertices of the path ``pts (K, 3)`` that a straight piece can skip while keeping
    ``min(keep, the least clearance of the skipped part)`` from the grown cylinders, and (with
    ``shade``) without passing under a cylinder over the band where the skipped part did not."""
    k = pts.shape[0]
    gap = np.empty(k)
    under = np.empty(k)
    for j in range(k):
        gap[j] = segment_gap(pts[j], pts[j], tab, inflate, lo, hi)
        under[j] = segment_gap(pts[j], pts[j], tab, 0.0, lo, hi, True) if shade else math.inf
    out = np.empty((k, 3))
    out[0] = pts[0]
    m = 1
    i = 0
    while i < k - 1:
        j = i + 1
        need = min(keep, gap[i], gap[j])
        need_u = min(0.0, under[i], under[j])
        while j + 1 < k:
            need_next = min(need, gap[j + 1])
            need_u_next = min(need_u, under[j + 1])
            if segment_gap(pts[i], pts[j + 1], tab, inflate, lo, hi) < need_next - 1e-9:
                break
            if (
                shade
                and segment_gap(pts[i], pts[j + 1], tab, 0.0, lo, hi, True) < need_u_next - 1e-9
            ):
                break
            j += 1
            need, need_u = need_next, need_u_next
        out[m] = pts[j]
        m += 1
        i = j
    return out[:m].copy()


@njit
def _cells(width: float, height: float, res: float) -> int:
    return (math.ceil(width / res) + 1) * (math.ceil(height / res) + 1)


@njit
def _work(tab, bounds, res: float, inflate: float, lo: float, hi: float, reach, shade) -> int:
    """The cell visits of :func:`_clearance_grid` on the grid of ``bounds`` at ``res``."""
    nx = math.ceil((bounds[1] - bounds[0]) / res) + 1
    ny = math.ceil((bounds[3] - bounds[2]) / res) + 1
    total = 0
    for i in range(tab.shape[1]):
        r = _reach_of(tab, i, lo, hi, inflate, shade)
        if r < 0.0:
            continue
        cx, cy = tab[CX, i], tab[CY, i]
        lo_x, hi_x = _span(cx - r - reach, cx + r + reach, bounds[0], res, nx)
        lo_y, hi_y = _span(cy - r - reach, cy + r + reach, bounds[2], res, ny)
        total += max(hi_x - lo_x + 1, 0) * max(hi_y - lo_y + 1, 0)
    return total


@njit
def grid_step(tab, bounds, res, inflate, lo, hi, reach, shade) -> float:
    """The spacing [m] of :func:`plan_path`'s grid over ``bounds = (x0, x1, y0, y1)``: ``res``,
    or, where that grid would hold more than :data:`MAX_CELLS` cells or drawing the cylinders
    on it would visit more than :data:`MAX_WORK` cells, about the least coarser one that keeps
    within both (a grid of 2 x 2 cells at the coarsest)."""
    w, h = bounds[1] - bounds[0], bounds[3] - bounds[2]
    if not (math.isfinite(w) and math.isfinite(h) and res > 0.0):
        return res
    step = res
    while step < max(w, h):
        over = _cells(w, h, step) / MAX_CELLS
        if over <= 1.0:  # (then the work, at most cylinders x cells, cannot overflow)
            over = _work(tab, bounds, step, inflate, lo, hi, reach, shade) / MAX_WORK
            if over <= 1.0:
                return step
        step *= max(1.01, 0.99 * math.sqrt(over))
    return step


@njit
def plan_path(tab, start, goal, inflate, lo, hi, bounds, res, margin, weight, shade):
    """The planner: A* over the cells of ``bounds = (x0, x1, y0, y1)`` at ``res`` (coarser
    where that grid would exceed :data:`MAX_CELLS` or :data:`MAX_WORK`: :func:`grid_step`),
    blocked within ``inflate`` of a cylinder reaching into the height band ``[lo, hi]``, a cell
    within ``margin`` of one costing up to ``1 + weight``, one under a cylinder over the band
    ``shade`` more; the path pulled taut. ``(K, 3)`` at z = 0, empty when the goal cannot be
    reached."""
    x0, x1, y0, y1 = bounds[0], bounds[1], bounds[2], bounds[3]
    res = grid_step(tab, bounds, res, inflate, lo, hi, margin, shade)
    nx = math.ceil((x1 - x0) / res) + 1
    ny = math.ceil((y1 - y0) / res) + 1
    dist = np.empty((ny, nx))
    cost = np.ones((ny, nx))
    _clearance_grid(tab, x0, y0, res, nx, ny, inflate, lo, hi, margin, shade, dist, cost)
    for iy in range(ny):
        for ix in range(nx):
            d = dist[iy, ix]
            if d <= 0.0:
                cost[iy, ix] = np.inf
            else:
                q = max(1.0 - d / margin, 0.0)
                cost[iy, ix] += weight * q * q
    sx = min(max(round((start[0] - x0) / res), 0), nx - 1)
    sy = min(max(round((start[1] - y0) / res), 0), ny - 1)
    gx = min(max(round((goal[0] - x0) / res), 0), nx - 1)
    gy = min(max(round((goal[1] - y0) / res), 0), ny - 1)
    # the ends are always enterable, and a start wedged between touching cylinders (where
    # every neighbouring cell is blocked) can get out through a few costly cells
    for cx, cy, reach in ((sx, sy, _ESCAPE), (gx, gy, 0)):
        for iy in range(max(cy - reach, 0), min(cy + reach, ny - 1) + 1):
            for ix in range(max(cx - reach, 0), min(cx + reach, nx - 1) + 1):
                if not math.isfinite(cost[iy, ix]):
                    cost[iy, ix] = 1.0 + weight + (_ESCAPE_COST if (ix, iy) != (cx, cy) else 0.0)
    cells = _astar(cost, sy * nx + sx, gy * nx + gx, nx)
    m = cells.shape[0]
    if m == 0:
        return np.empty((0, 3))
    pts = np.zeros((m, 3))
    for j in range(m):
        pts[j, 0] = x0 + (cells[j] % nx) * res
        pts[j, 1] = y0 + (cells[j] // nx) * res
    pts[0, 0], pts[0, 1] = start[0], start[1]
    pts[m - 1, 0], pts[m - 1, 1] = goal[0], goal[1]
    return _pull_taut(pts, tab, inflate, lo, hi, margin, shade > 0.0)


def plan_route(
    tab: np.ndarray,
    start,
    goal,
    inflate: float,
    top: float,
    resolution: float = 0.5,
    margin: float = 2.0,
    weight: float = 4.0,
    shade: float = 0.0,
    border: float = 20.0,
) -> np.ndarray:
    """The rover's route ``(K, 3)`` from ``start`` to ``goal`` (z = 0) among the cylinders of the
    table ``tab`` based below ``top``, grown by ``inflate`` (:func:`plan_path` over the
    obstacles, start and goal grown by ``border``; ``shade`` per cell under an elevated one,
    where the link to the UAV would be cut). With no path (the goal walled in) the straight
    segment, so the reactive field is left to do what it can.
    """
    s = np.array([float(start[0]), float(start[1]), 0.0])
    g = np.array([float(goal[0]), float(goal[1]), 0.0])
    xs = np.concatenate([tab[CX] - tab[R], tab[CX] + tab[R], [s[0], g[0]]])
    ys = np.concatenate([tab[CY] - tab[R], tab[CY] + tab[R], [s[1], g[1]]])
    bounds = np.array([xs.min() - border, xs.max() + border, ys.min() - border, ys.max() + border])
    path = plan_path(
        np.ascontiguousarray(tab, dtype=float), s, g, float(inflate), 0.0, float(top), bounds,
        float(resolution), float(margin), float(weight), float(shade),
    )  # fmt: skip
    return path if len(path) >= 2 else np.stack([s, g])


@njit
def route_carrot(route, x, first: int, lookahead: float):
    """The rover's aim on ``route (K, 3)``: its projection is searched on the :data:`_WINDOW`
    segments from ``first`` on (progress never goes back), then the point ``lookahead`` further
    along. Returns
    ``(carrot (3-tuple), segment of the projection, distance from x to the route)``."""
    k = route.shape[0]
    best, seg, best_s = math.inf, first, 0.0
    for j in range(first, min(first + _WINDOW, k - 1)):
        ax, ay = route[j, 0], route[j, 1]
        dx, dy = route[j + 1, 0] - ax, route[j + 1, 1] - ay
        dd = dx * dx + dy * dy
        s = min(max(((x[0] - ax) * dx + (x[1] - ay) * dy) / dd, 0.0), 1.0) if dd > 0.0 else 0.0
        ex, ey = ax + s * dx - x[0], ay + s * dy - x[1]
        d = math.sqrt(ex * ex + ey * ey)
        if d < best - 1e-9:
            best, seg, best_s = d, j, s
    if k < 2:
        return (route[0, 0], route[0, 1], 0.0), 0, 0.0
    # walk lookahead along the route from the projection
    left = lookahead
    j, s = seg, best_s
    while j < k - 1:
        ax, ay = route[j, 0], route[j, 1]
        dx, dy = route[j + 1, 0] - ax, route[j + 1, 1] - ay
        length = math.sqrt(dx * dx + dy * dy)
        rest = (1.0 - s) * length
        if rest >= left and length > 0.0:
            t = s + left / length
            return (ax + t * dx, ay + t * dy, 0.0), seg, best
        left -= rest
        j += 1
        s = 0.0
    return (route[k - 1, 0], route[k - 1, 1], 0.0), seg, best


@njit
def route_clear(route, tab, inflate: float, lo: float, hi: float) -> bool:
    """Does every piece of ``route`` keep clear of the cylinders of ``tab`` reaching into the
    height band ``[lo, hi]``, grown by ``inflate`` (an obstacle set that changed may still
    leave it usable)?"""
    for j in range(route.shape[0] - 1):
        if segment_gap(route[j], route[j + 1], tab, inflate, lo, hi) <= 0.0:
            return False
    return True
