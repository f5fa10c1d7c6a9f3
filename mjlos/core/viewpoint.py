"""Where the UAV scouts from: the viewpoint search of forward reconnaissance (spec §7.5).

The UAV's goal is a spot in the rover's heading frame (``t̂_v`` of eq. 3, ``n̂ = ẑ × t̂_v``):
``x^g_u = P x_v + a t̂_v + b n̂ + z ẑ``, with lead ``a``, lateral offset ``b`` and altitude ``z``.
Each step the search scores a grid of candidates — leads from the target down to 0, lateral
offsets on both sides, the cruise altitude and optionally one climb — by exact geometry:

- *feasible*: the spot keeps the UAV's hull clear of every cylinder, and the link from it to the
  rover keeps ``los_margin`` of horizontal clearance (within each cylinder's slab grown by the
  margin);
- *score*: lead gained, less lateral offset, climb and distance from the UAV; penalties if the
  same spot, carried along with the rover on its predicted path (:func:`predict_rover`: the
  rover's own field, eq. 1 and its obstacle modulation, a few seconds ahead), stops fitting or
  seeing it, if a link from the way there fails (one ``transit_near`` along it, then
  ``transit_points`` evenly spaced: a transit without LOS) or if the straight way there is
  obstructed; a bonus for the current choice (hysteresis, so it does not chatter).

While the link is blocked the score is the distance from the UAV alone: recovery flies to the
nearest visible spot. The spot straight above the rover is always among the candidates and its
link is vertical, so a feasible spot exists unless an elevated occluder hangs over the rover.

The search returns a :class:`Viewpoint`. Everything here reads a *near table*: the columns of
the cylinder table within reach of the rover (:func:`near_table`), so a search costs the few
cylinders around the rover, not all.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mjlos.core.avoidance import rover_avoidance, sort_descending
from mjlos.core.fields import nominal_field
from mjlos.core.geometry import (
    cylinder_planar_sdf,
    cylinder_sdf,
    radial_gap,
    segment_meets,
    segment_xy_clearance,
)
from mjlos.core.jit import njit
from mjlos.core.route import route_carrot

__all__ = [
    "Viewpoint",
    "choose_viewpoint",
    "link_clearance",
    "near_table",
    "predict_rover",
    "put_viewpoint",
    "spot",
]


class Viewpoint(NamedTuple):
    """A spot of the search (spec §7.5), in the rover's heading frame."""

    a: float  # lead along t̂_v [m]
    b: float  # lateral offset along n̂ [m]
    z: float  # altitude [m]
    index: tuple  # (ia, ib, iz): the candidate's lead, lateral and climb indices
    feasible: bool  # the UAV fits there and its link keeps the margin
    clearance: float  # horizontal clearance of its link to the rover [m]
    tried: int  # how many candidates the search examined


@njit
def spot(x_v, t_hat, a: float, b: float, z: float):
    """``P x_v + a t̂ + b n̂ + z ẑ`` with ``n̂ = ẑ × t̂ = (−t̂_y, t̂_x, 0)``."""
    return (x_v[0] + a * t_hat[0] - b * t_hat[1], x_v[1] + a * t_hat[1] + b * t_hat[0], z)


@njit
def near_table(x_v, tab, reach: float) -> np.ndarray:
    """The columns of ``tab`` whose cylinder side comes within ``reach`` of ``x_v``
    horizontally, as a new table: every spot, link and predicted rover position the search
    considers lies within ``reach`` of the rover, so no other cylinder can matter."""
    n = tab.shape[1]
    keep = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):
        if radial_gap(x_v[0], x_v[1], tab, i, 0.0) <= reach:
            keep[m] = i
            m += 1
    out = np.empty((tab.shape[0], m))
    for j in range(m):
        for r in range(tab.shape[0]):
            out[r, j] = tab[r, keep[j]]
    return out


@njit
def predict_rover(x_v, goal_v, near, rover_route, seg: int, p, out) -> None:
    """The rover's path ``out (K, 3)``: ``K`` steps of ``p.predict_dt`` seconds of its own field
    (eq. 1 at cruise speed towards its aim on the route, or the goal, made safe as the
    controller makes it: :func:`~mjlos.core.avoidance.rover_avoidance`), from ``x_v``. The LOS terms
    that would slow it are left out: a guide to where it goes, not how fast."""
    x = (x_v[0], x_v[1], 0.0)
    aim = (goal_v[0], goal_v[1], goal_v[2])
    for k in range(out.shape[0]):
        if p.route and rover_route.shape[0] >= 2:
            aim, seg, _ = route_carrot(rover_route, x, seg, p.route_lookahead)
        v = rover_avoidance(x, nominal_field(x, aim, p.mu_v, p.cruise_v), near, p, p.predict_dt)
        x = (x[0] + p.predict_dt * v[0], x[1] + p.predict_dt * v[1], 0.0)
        out[k, 0], out[k, 1], out[k, 2] = x


@njit
def link_clearance(a, b, near, pad: float) -> float:
    """The least horizontal clearance of the link ``[a, b]`` from the cylinders of ``near``
    (:func:`~mjlos.core.geometry.segment_xy_clearance`, slabs grown by ``pad``)."""
    c = math.inf
    for i in range(near.shape[1]):
        c = min(c, segment_xy_clearance(a, b, near, i, pad))
    return c


@njit
def _fits(c, near, inflate: float) -> bool:
    """A hull of radius ``inflate`` at ``c`` is clear of every cylinder."""
    for i in range(near.shape[1]):
        if cylinder_sdf(c, near, i, 0.0) <= inflate:  # a ball: the top face gets the margin too
            return False
    return True


@njit
def _move_clear(a, b, near, inflate: float) -> bool:
    """The straight move ``[a, b]`` keeps a hull of radius ``inflate`` off every cylinder."""
    for i in range(near.shape[1]):
        if segment_meets(a, b, near, i, inflate, inflate):
            return False
    return True


@njit
def link_margin(x_v, near, los_margin: float) -> float:
    """The clearance a link from the rover at ``x_v`` must keep: ``los_margin``, or 90 % of the
    rover's own horizontal clearance when it is closer than that to a ground-standing cylinder (a
    link starts at the rover and cannot be clearer than it); ``<= 0`` for a point inside one.
    Elevated cylinders do not lower it: a link must pass them with the full margin."""
    own = math.inf
    for i in range(near.shape[1]):
        own = min(own, cylinder_planar_sdf(x_v, near, i, 0.0))  # +inf for elevated ones
    return min(los_margin, 0.9 * own)


@njit
def _transit_fails(x_u, c, d_move: float, x_v, near, margin: float, p) -> bool:
    """Does a link from the straight way ``x_u → c`` (``d_move`` long) to the rover at ``x_v``
    miss ``margin``? Checked ``transit_near`` along it, then at ``transit_points`` evenly spaced
    points between."""
    for t in range(p.transit_points + 1):
        f = min(1.0, p.transit_near / max(d_move, 1e-9)) if t == 0 else t / (p.transit_points + 1)
        via = (
            x_u[0] + f * (c[0] - x_u[0]),
            x_u[1] + f * (c[1] - x_u[1]),
            x_u[2] + f * (c[2] - x_u[2]),
        )
        if link_clearance(via, x_v, near, margin) < margin:
            return True
    return False


@njit
def _grid(p):
    """``(n_a, n_b, n_z)``: the lead levels, the lateral offsets on each side, the altitudes."""
    return p.search_leads, p.search_lateral, 2 if p.search_climb > 0.0 else 1


@njit
def _indices(k: int, n_b: int, n_z: int):
    iz = k % n_z
    ib = (k // n_z) % (2 * n_b + 1) - n_b
    ia = k // (n_z * (2 * n_b + 1))
    return ia, ib, iz


@njit
def _candidate(ia: int, ib: int, iz: int, lead: float, n_a: int, p):
    a = lead * (1.0 - ia / (n_a - 1)) if n_a > 1 else lead
    return a, ib * p.lateral_step, p.altitude + iz * p.search_climb


@njit
def _base_scores(x_u, x_v, t_hat, lead, blocked, current, keep_current, p):
    """``(base, dist, order)``: each candidate's score before penalties (with ``w_keep`` for
    the ``current`` index when ``keep_current``), its distance from the UAV, and the candidates
    in descending order of that score."""
    n_a, n_b, n_z = _grid(p)
    n = n_a * (2 * n_b + 1) * n_z
    base = np.empty(n)
    dist = np.empty(n)
    order = np.empty(n, dtype=np.int64)
    for k in range(n):
        ia, ib, iz = _indices(k, n_b, n_z)
        a, b, z = _candidate(ia, ib, iz, lead, n_a, p)
        c = spot(x_v, t_hat, a, b, z)
        dist[k] = math.sqrt((c[0] - x_u[0]) ** 2 + (c[1] - x_u[1]) ** 2 + (c[2] - x_u[2]) ** 2)
        if blocked:
            base[k] = -dist[k]
        else:
            base[k] = p.w_lead * a - p.w_lateral * abs(b) - p.w_climb * (z - p.altitude)
            base[k] -= p.w_move * dist[k]
        if keep_current and (ia, ib, iz) == current:
            base[k] += p.w_keep
        order[k] = k
    sort_descending(order, n, base)
    return base, dist, order


@njit
def _penalised(score, x_u, x_v, abz, c, d_move, path, path_margin, t_hat, p, near, margin):
    """``score`` of the feasible candidate ``abz = (a, b, z)`` at ``c`` less what it loses
    while the link is clear: ``w_predict`` spread over the predicted ``path``, ``w_transit`` and
    ``w_pace`` (:func:`choose_viewpoint`); ``d_move``: its distance from the UAV."""
    n_path = path.shape[0]
    for q in range(n_path):  # the same spot, carried along with the rover
        xp = (path[q, 0], path[q, 1], 0.0)
        mp = path_margin[q]
        if mp <= 0.0:
            continue  # the prediction grazes a cylinder: no guide there
        cp = spot(xp, t_hat, abz[0], abz[1], abz[2])
        if not (_fits(cp, near, p.inflate_u) and link_clearance(cp, xp, near, mp) >= mp):
            score -= p.w_predict / n_path
    if _transit_fails(x_u, c, d_move, x_v, near, margin, p):
        score -= p.w_transit
    if p.w_pace > 0.0 and p.pace_steps > 0:  # would the rover wait for it there?
        qp = min(p.pace_steps, n_path) - 1
        xq = (path[qp, 0], path[qp, 1], 0.0)
        if path_margin[qp] > 0.0 and link_clearance(c, xq, near, path_margin[qp]) < path_margin[qp]:
            score -= p.w_pace
    return score


@njit
def _search(x_u, x_v, path, path_margin, t_hat, lead, blocked, p, near, base, dist, order, margin):
    """The best feasible candidate, tried in the order of their score before penalties:
    ``(best score, Viewpoint)`` (``-inf`` and an infeasible one when none is feasible).
    ``path_margin[q]``: :func:`link_margin` at the rover's predicted ``path[q]``; ``dist[k]``:
    candidate ``k``'s distance from the UAV."""
    n_a, n_b, n_z = _grid(p)
    best = -math.inf
    out = Viewpoint(0.0, 0.0, p.altitude, (0, 0, 0), False, -math.inf, 0)
    tried = 0
    for j in range(base.shape[0]):
        k = order[j]
        if base[k] <= best:
            break  # penalties only lower scores: nothing left can win
        ia, ib, iz = _indices(k, n_b, n_z)
        a, b, z = _candidate(ia, ib, iz, lead, n_a, p)
        c = spot(x_v, t_hat, a, b, z)
        tried += 1
        if not _fits(c, near, p.inflate_u):
            continue
        clr = link_clearance(c, x_v, near, margin)
        if clr < margin:
            continue
        score = base[k]
        if not blocked:
            score = _penalised(score, x_u, x_v, (a, b, z), c, dist[k], path, path_margin, t_hat,
                               p, near, margin)  # fmt: skip
        if not _move_clear(x_u, c, near, p.inflate_u):
            score -= p.w_reach
        if score > best:
            best = score
            out = Viewpoint(a, b, z, (ia, ib, iz), True, clr, 0)
    return best, Viewpoint(out.a, out.b, out.z, out.index, out.feasible, out.clearance, tried)


@njit
def _clearest(x_v, t_hat, lead, p, near, margin, tried: int) -> Viewpoint:
    """No candidate is feasible: the one the UAV fits at whose link has the most clearance,
    marked infeasible (the spot straight ahead at ``-inf`` clearance if it fits nowhere)."""
    n_a, n_b, n_z = _grid(p)
    out = Viewpoint(0.0, 0.0, p.altitude, (0, 0, 0), False, -math.inf, tried)
    for k in range(n_a * (2 * n_b + 1) * n_z):
        ia, ib, iz = _indices(k, n_b, n_z)
        a, b, z = _candidate(ia, ib, iz, lead, n_a, p)
        c = spot(x_v, t_hat, a, b, z)
        if _fits(c, near, p.inflate_u):
            clr = link_clearance(c, x_v, near, margin)
            if clr > out.clearance:
                out = Viewpoint(a, b, z, (ia, ib, iz), False, clr, tried)
    return out


@njit
def choose_viewpoint(
    x_u, x_v, path, t_hat, lead: float, blocked: bool, current, keep_current: bool, p, near,
    los_margin: float,
) -> Viewpoint:  # fmt: skip
    """The best candidate spot (spec §7.5), a :class:`Viewpoint`.

    Candidate ``(ia, ib, iz)`` has lead ``a = lead (1 − ia/(n_a − 1))``, lateral offset
    ``b = ib · lateral_step`` (``|ib| <= search_lateral``) and altitude ``altitude + iz · climb``.
    It is feasible when the UAV fits there and its link to the rover keeps the margin
    (:func:`link_margin` of ``los_margin``). The score: ``w_lead a − w_lateral |b| − w_climb Δz − w_move
    ‖spot − x_u‖`` (+ ``w_keep`` for the ``current`` index ``(ia, ib, iz)`` when ``keep_current``),
    less ``w_predict`` spread over the points of the rover's predicted ``path`` where the same
    spot, carried along, would not fit or see the rover, ``w_transit`` if a link from the way
    there fails, ``w_reach`` if the straight way there is obstructed, and ``w_pace`` (off by
    default) if from the spot itself the rover's pace point (``path[pace_steps − 1]``) is out of
    sight: at its spot the UAV moves only as the rover does, so the rover's wait for it would go
    on. While ``blocked`` the score is ``−‖spot − x_u‖`` (+ ``w_keep``): the nearest visible spot.

    Penalties only lower a score, so candidates are tried best first and the search stops at the
    first whose score before penalties cannot beat the best so far. When none is feasible the
    one whose link has the most clearance is returned, marked infeasible.
    """
    margin = link_margin(x_v, near, los_margin)
    base, dist, order = _base_scores(x_u, x_v, t_hat, lead, blocked, current, keep_current, p)
    path_margin = np.empty(path.shape[0])  # the margins along the rover's predicted path
    for q in range(path.shape[0]):
        path_margin[q] = link_margin((path[q, 0], path[q, 1], 0.0), near, los_margin)
    best, vp = _search(
        x_u, x_v, path, path_margin, t_hat, lead, blocked, p, near, base, dist, order, margin
    )
    if best == -math.inf:
        return _clearest(x_v, t_hat, lead, p, near, margin, vp.tried)
    return vp


@njit
def put_viewpoint(d, vp: Viewpoint) -> None:
    """The viewpoint fields of a :data:`~mjlos.core.diagnostics.DIAGNOSTICS` record ``d``."""
    d.viewpoint[0], d.viewpoint[1], d.viewpoint[2] = vp.a, vp.b, vp.z
    d.vp_feasible = vp.feasible
    d.vp_clearance = vp.clearance
    d.vp_candidates = vp.tried
