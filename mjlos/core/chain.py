"""The relay chain (issue 19, docs/spec.md §9): the rover, ``K`` relay UAVs and the scout, each
link of the chain kept in LOS by the modulation of the UAVs it joins.

The chain's nodes are ``n_0`` the rover, ``n_1 … n_K`` the relays and ``n_{K+1}`` the scout;
link ``j`` joins ``n_j`` and ``n_{j+1}``. Each link gets its own assessment (eqs. 10–24: Φ̄_j,
σ_blk,j) and its own blockage clock. Each UAV is modulated (eqs. 30–38) by the worse of the
links it is part of, on the basis of that link (eq. 33 with its other end as ``x_v``). The scout
holds the mission's lead *along the rover's route*; each relay's goal is the spot of a placement
search that scores both its links (:func:`relay_spot`). The rover keeps eq. 29's brake on every
link, its leash on every UAV and its modulation on its own link. UAVs keep apart and under the
ceiling by two more constraints on the final command (:func:`keep_apart`).

:func:`chain_step` is the compiled step; :class:`ChainController` the policy around it (the
positions of the UAVs as one ``(K + 1, 3)`` array, the relays first, the scout last).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import numpy as np

from mjlos.core.avoidance import rover_avoidance
from mjlos.core.controller import Controller, ControlOutput
from mjlos.core.declare import record_dtype, setting, validate, write_record
from mjlos.core.diagnostics import raise_for_status
from mjlos.core.fields import brake_keep, handover_weight, nominal_field
from mjlos.core.geometry import check_outside
from mjlos.core.jit import njit, pin, records
from mjlos.core.los import assess
from mjlos.core.modulation import modulate
from mjlos.core.route import route_carrot
from mjlos.core.step import (
    STATE,
    Commands,
    _carry_motion,
    _eigenvalues,
    accel_limit,
    carry_detour,
    lag_leash,
    pace_index,
    rover_frame,
    rover_heading,
    sight_leash,
    tracking_error,
    uav_command,
    uav_escape,
    uav_frame,
    uav_nominal,
)
from mjlos.core.vec3 import add, dot, finite, norm, put, scale, sub, unit
from mjlos.core.viewpoint import _fits, link_clearance, near_table
from mjlos.errors import InputError

__all__ = [
    "CHAIN",
    "CHAIN_DIAGNOSTICS",
    "CHAIN_STATE",
    "MAX_RELAYS",
    "ChainConfig",
    "ChainController",
    "chain_step",
    "connectivity_goal",
    "graph_spots",
    "keep_apart",
    "relay_spot",
    "relay_starts",
    "spot_grid",
    "symmetric_eigenvalues",
]

MAX_RELAYS = 4
MAX_UAVS = MAX_RELAYS + 1

_CHAIN = functools.partial(setting, group="chain")


@dataclass(frozen=True)
class ChainConfig:
    """The relay chain's settings (docs/spec.md §9); the rest is the :class:`ControllerConfig`'s."""

    relays: int = _CHAIN(
        1, "", "[1, 4]", "spec §9", "relay UAVs between rover and scout (K)", compiled="policy"
    )
    placement: str = _CHAIN(
        "search", "", ("search", "midpoint", "graph", "connectivity"), "spec §9",
        "relay goals: the placement search, or a baseline's: midpoints at the ceiling, the "
        "visibility graph's widest path, the ascent of the algebraic connectivity",
        compiled={"midpoint": "midpoint", "graph": "graph", "connectivity": "connectivity"},
    )  # fmt: skip
    ceiling: float = _CHAIN(30.0, "m", "> 0", "spec §9", "no UAV flies higher (airspace rules)")
    relay_range: float = _CHAIN(
        40.0, "m", "> 0", "spec §9", "a hop's longest horizontal length (radio range)"
    )
    separation: float = _CHAIN(2.0, "m", ">= 0", "spec §9", "UAV centres keep at least this far apart")  # fmt: skip
    spots_along: int = _CHAIN(
        13, "", "[1, 32]", "spec §9", "relay spots along the route up to the lead ..."
    )
    spots_across: int = _CHAIN(5, "", "[1, 15]", "spec §9", "... across the route at each ...")
    spot_spacing: float = _CHAIN(1.75, "m", ">= 0", "spec §9", "... this far apart ...")
    spots_up: int = _CHAIN(2, "", "[1, 8]", "spec §9", "... at heights from the altitude to the ceiling")  # fmt: skip
    clear_cap: float = _CHAIN(
        2.0, "m", "> 0", "spec §9", "links clearer than this score alike (nearest wins)"
    )
    keep_bonus: float = _CHAIN(1.0, "m", ">= 0", "spec §9", "last step's spot counts this much nearer")  # fmt: skip
    move_cost: float = _CHAIN(0.05, "", ">= 0", "spec §9", "clearance a spot loses per metre away")
    predict_time: float = _CHAIN(
        3.0, "s", "[0, 30]", "spec §9", "a relay also sees the rover this long on"
    )
    connectivity_gain: float = _CHAIN(
        80.0, "m²", "> 0", "spec §9.6",
        "placement connectivity: a relay's goal is this times the gradient of log λ₂ away",
    )  # fmt: skip

    def __post_init__(self) -> None:
        validate(self)


CHAIN = record_dtype(ChainConfig)

# What the chain carries from one step to the next (each UAV's own motion in a STATE record).
CHAIN_STATE = np.dtype(
    [
        ("route_seg", np.int64),  # the route segment the rover was last projected on
        ("fallback_v", np.bool_),  # the rover basis in its fallback branch (eq. 32 hysteresis)
        ("blocked_time", np.float64, (MAX_UAVS,)),  # per link: blocked this long in a row [s]
        ("clear_time", np.float64, (MAX_UAVS,)),  # ... clear this long since [s]
        ("goal_set", np.bool_),  # the goals below were set ...
        ("goal", np.float64, (MAX_UAVS, 3)),  # ... each UAV's, last step [m]
        ("spot_valid", np.uint8, (MAX_RELAYS,)),  # each relay's spot of the last step ...
        ("spot_index", np.int64, (MAX_RELAYS,)),  # ... this candidate
    ],
    align=True,
)

# One step of the chain: per UAV (rows 0..K-1 the relays, row K the scout), per link (row j
# joins node j and node j + 1: row 0 the rover's link), and the rover's. Rows past K + 1 stay 0.
CHAIN_DIAGNOSTICS = np.dtype(
    [
        ("v_u", np.float64, (MAX_UAVS, 3)),
        ("f_u", np.float64, (MAX_UAVS, 3)),
        ("goal_u", np.float64, (MAX_UAVS, 3)),
        ("eig_u", np.float64, (MAX_UAVS, 3)),
        ("phi_uav", np.float64, (MAX_UAVS,)),  # the Φ̄ each UAV was modulated by (its worse link)
        ("command_relaxed", np.int64, (MAX_UAVS,)),
        ("tracking_error", np.float64, (MAX_UAVS,)),
        ("phi_bar", np.float64, (MAX_UAVS,)),  # per link, eq. 36
        ("sigma_blk", np.float64, (MAX_UAVS,)),
        ("delta_los_min", np.float64, (MAX_UAVS,)),
        ("blocked_time", np.float64, (MAX_UAVS,)),
        ("spot_clearance", np.float64, (MAX_RELAYS,)),  # the relay spot's worse link clearance
        ("spot_found", np.uint8, (MAX_RELAYS,)),
        ("spot_tried", np.int64, (MAX_RELAYS,)),
        ("v_v", np.float64, (3,)),
        ("f_v", np.float64, (3,)),
        ("eig_v", np.float64, (3,)),
        ("rho", np.float64),  # 1 - eq. 29's keep
        ("leash", np.float64),
        ("compute_time", np.float64),
        ("status", np.int64),
    ],
    align=True,
)


@njit
def _row(a, i: int):
    return (a[i, 0], a[i, 1], a[i, 2])


@njit
def _hdist(a, b) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2)


@njit
def route_point(route, x_v, seg: int, ahead: float, t_hat):
    """``(point, tangent)``: the point ``ahead`` m along the rover's ``route`` from its projection
    (:func:`~mjlos.core.route.route_carrot`) and the route's direction there; without a route the
    point ``ahead`` along ``t_hat``."""
    if route.shape[0] < 2:
        return (x_v[0] + ahead * t_hat[0], x_v[1] + ahead * t_hat[1], 0.0), t_hat
    a, _, _ = route_carrot(route, x_v, seg, ahead)
    b, _, _ = route_carrot(route, x_v, seg, ahead + 1.0)
    t = unit(sub(b, a), t_hat)
    return a, (t[0], t[1], 0.0)


@njit
def spot_grid(route, x_v, seg: int, t_hat, lead: float, p, c):
    """The candidate relay spots ``(spots_along · spots_across · spots_up, 3)`` (spec §9):
    ``spots_along`` points on the rover's route between it and ``lead`` ahead, ``spots_across``
    across the route at each, ``spot_spacing`` apart, at ``spots_up`` heights from the altitude
    to the ceiling (less the UAV's inflate)."""
    n_a, n_b, n_z = c.spots_along, c.spots_across, c.spots_up
    pos = np.empty((n_a * n_b * n_z, 3))
    z_top = c.ceiling - p.inflate_u
    z_lo = min(p.altitude, z_top)
    for ia in range(n_a):
        base, tan = route_point(route, x_v, seg, lead * (ia + 1) / (n_a + 1), t_hat)
        for ib in range(n_b):
            b = (ib - 0.5 * (n_b - 1)) * c.spot_spacing
            for iz in range(n_z):
                z = z_lo + (z_top - z_lo) * iz / (n_z - 1) if n_z > 1 else z_lo
                k = (ia * n_b + ib) * n_z + iz
                pos[k, 0], pos[k, 1], pos[k, 2] = base[0] - b * tan[1], base[1] + b * tan[0], z
    return pos


@njit
def relay_spot(i, prev, prev_ahead, nxt, nxt_now, x_self, nodes, goals, m, lead, route, x_v,
               seg, t_hat, near, p, c, cs):  # fmt: skip
    """Relay ``i``'s spot (spec §9): among the candidates on the rover's route (``spots_along``
    points between the rover and ``lead`` ahead, ``spots_across`` across the route at each,
    ``spots_up`` heights up to the ceiling) that fit a UAV, lie within ``relay_range`` of both
    neighbours and ``separation`` + ``spot_spacing`` from every other UAV and goal, the one that
    maximises ``min(C, clear_cap) − move_cost·d``: ``C`` the clearance of its worse link (to the node
    below now, ``prev``, and ``predict_time`` on, ``prev_ahead``; to the node above where it is,
    ``nxt_now``, and where it is going, ``nxt``), ``d`` its distance from the relay (the spot of
    the last step ``keep_bonus`` nearer). Returns ``(spot, index, C, tried, found)``; candidates
    are tried nearest first, and the search stops where no farther one can score more."""
    pos = spot_grid(route, x_v, seg, t_hat, lead, p, c)
    total = pos.shape[0]
    cost = np.empty(total)
    apart = c.separation + c.spot_spacing
    for k in range(total):
        q = _row(pos, k)
        cost[k] = norm(sub(q, x_self))
        if cs.spot_valid[i] and cs.spot_index[i] == k:
            cost[k] -= c.keep_bonus
        if _hdist(q, prev) > c.relay_range or _hdist(q, nxt) > c.relay_range:
            cost[k] = math.inf
        for j in range(m):
            if j != i and (norm(sub(q, _row(nodes, j + 1))) < apart
                           or norm(sub(q, _row(goals, j))) < apart):  # fmt: skip
                cost[k] = math.inf
    order = np.argsort(cost, kind="mergesort")  # stable: ties keep the candidates' order
    best, best_k, best_clear, tried = -math.inf, -1, -math.inf, 0
    pad = p.los_margin
    for k in order:
        if cost[k] == math.inf or c.clear_cap - c.move_cost * cost[k] <= best:
            break  # (no farther candidate can score more)
        q = _row(pos, k)
        if not _fits(q, near, p.inflate_u):
            continue
        tried += 1
        clear = c.clear_cap
        for a, b in ((prev, q), (prev_ahead, q), (q, nxt_now), (q, nxt)):
            clear = min(clear, link_clearance(a, b, near, pad))
            if clear - c.move_cost * cost[k] <= best:
                break
        if clear - c.move_cost * cost[k] > best:
            best, best_k, best_clear = clear - c.move_cost * cost[k], k, clear
    if best_k < 0:
        return x_self, -1, -math.inf, tried, False
    return _row(pos, best_k), best_k, best_clear, tried, True


@njit
def graph_spots(x_v, x_s, pos, near, m: int, p, c, goals) -> bool:
    """The graph baseline (spec §9.6): the relays' spots of the widest path of ``m`` hops from the
    rover ``x_v`` to the scout ``x_s`` through the candidates ``pos`` (those that fit a UAV) of
    the visibility graph whose edges are hops within ``relay_range``, each weighted by its link's
    clearance: the path whose worst link is clearest, by dynamic programming over the hops,
    recomputed from scratch every step. Writes ``goals[:m - 1]``; False when no path exists."""
    n, hops, pad = pos.shape[0], m - 1, p.los_margin
    ok = np.zeros(n, dtype=np.bool_)
    for q in range(n):
        ok[q] = _fits(_row(pos, q), near, p.inflate_u)
    best = np.full((hops, n), -math.inf)
    back = np.full((hops, n), -1, dtype=np.int64)
    for q in range(n):
        if ok[q] and _hdist(x_v, _row(pos, q)) <= c.relay_range:
            best[0, q] = link_clearance(x_v, _row(pos, q), near, pad)
    for h in range(1, hops):
        for q in range(n):
            if not ok[q]:
                continue
            for r in range(n):
                if r == q or best[h - 1, r] <= best[h, q]:
                    continue
                if _hdist(_row(pos, r), _row(pos, q)) > c.relay_range:
                    continue
                v = min(best[h - 1, r], link_clearance(_row(pos, r), _row(pos, q), near, pad))
                if v > best[h, q]:
                    best[h, q], back[h, q] = v, r
    end, top = -1, -math.inf
    for q in range(n):
        if best[hops - 1, q] > top and _hdist(_row(pos, q), x_s) <= c.relay_range:
            v = min(best[hops - 1, q], link_clearance(_row(pos, q), x_s, near, pad))
            if v > top:
                end, top = q, v
    if end < 0:
        return False
    q = end
    for h in range(hops - 1, -1, -1):
        goals[h, 0], goals[h, 1], goals[h, 2] = pos[q, 0], pos[q, 1], pos[q, 2]
        q = back[h, q]
    return True


@njit
def _smooth01(t: float) -> float:
    """0 below 0, 1 above 1, the cubic smoothstep between."""
    t = min(max(t, 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t)


@njit
def _lambda2(x, near, p, c) -> float:
    """The algebraic connectivity (the Laplacian's second-smallest eigenvalue) of the chain's
    links over its nodes ``x (n, 3)``, link ``j`` weighted ``s(½ + ½ C_j / clear_cap) ·
    s((R − d_j) / (0.2 R))`` (spec §9.6): ``C_j`` its clearance (negative inside a cylinder),
    ``d_j`` its horizontal length, ``R`` the range, ``s`` the smoothstep. Positive while every
    link is less than ``clear_cap`` deep in a cylinder and within range."""
    n = x.shape[0]
    lap = np.zeros((n, n))
    r = c.relay_range
    for i in range(n - 1):
        a, b = _row(x, i), _row(x, i + 1)
        w = _smooth01(0.5 + 0.5 * link_clearance(a, b, near, p.los_margin) / c.clear_cap)
        w *= _smooth01((r - _hdist(a, b)) / (0.2 * r))
        lap[i, i + 1] = lap[i + 1, i] = -w
        lap[i, i] += w
        lap[i + 1, i + 1] += w
    return symmetric_eigenvalues(lap)[1]


@njit
def symmetric_eigenvalues(a_in):
    """The eigenvalues of the small symmetric matrix ``a_in``, ascending (cyclic Jacobi
    rotations to off-diagonal norm below 1e-12 of its norm)."""
    a = a_in.copy()
    n = a.shape[0]
    scale_ = max(np.sqrt(np.sum(a * a)), 1e-300)
    for _ in range(100):
        off = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                off += a[i, j] * a[i, j]
        if math.sqrt(off) <= 1e-12 * scale_:
            break
        for i in range(n):
            for j in range(i + 1, n):
                if a[i, j] == 0.0:
                    continue
                theta = (a[j, j] - a[i, i]) / (2.0 * a[i, j])
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                cos = 1.0 / math.sqrt(t * t + 1.0)
                sin = t * cos
                for k in range(n):
                    aik, ajk = a[i, k], a[j, k]
                    a[i, k], a[j, k] = cos * aik - sin * ajk, sin * aik + cos * ajk
                for k in range(n):
                    aki, akj = a[k, i], a[k, j]
                    a[k, i], a[k, j] = cos * aki - sin * akj, sin * aki + cos * akj
    return np.sort(np.diag(a).copy())


@njit
def connectivity_goal(i: int, nodes, near, p, c):
    """The connectivity baseline (spec §9.6, after Realm's connectivity potential): relay ``i``'s
    goal the midpoint of its neighbours (its task) and ``connectivity_gain · ∇ log λ₂``, the
    ascent of the barrier potential
    that keeps λ₂ positive (central differences of :func:`_lambda2` over its own position,
    0.25 m; λ₂ floored at 0.01), at most ``v_max_u · predict_time`` away, under the ceiling."""
    h = 0.25
    x = nodes.copy()
    g = np.zeros(3)
    lam = max(_lambda2(x, near, p, c), 0.01)
    for r in range(3):
        x[i + 1, r] = nodes[i + 1, r] + h
        up = _lambda2(x, near, p, c)
        x[i + 1, r] = nodes[i + 1, r] - h
        down = _lambda2(x, near, p, c)
        x[i + 1, r] = nodes[i + 1, r]
        g[r] = (up - down) / (2.0 * h) / lam
    step = scale((g[0], g[1], g[2]), c.connectivity_gain)
    far = p.v_max_u * max(c.predict_time, p.dt)
    length = norm(step)
    if length > far:
        step = scale(step, far / length)
    q = add(_row(nodes, i + 1), step)
    return (q[0], q[1], min(q[2], c.ceiling - p.inflate_u))


@njit
def keep_apart(i: int, v, nodes, m: int, c, p):
    """UAV ``i``'s command ``v`` limited so that its approach to every other UAV shrinks their
    distance by at most ``barrier_rate`` of its excess over ``separation`` a step (each of the
    two taking half), and its climb so that it stays under the ceiling (its hull's top at
    ``ceiling``): the chain's discrete barriers (spec §9.4). The constraints are half-spaces of
    ``v``, met by cyclic projections onto them (at most 64 sweeps; their
    intersection holds 0 while the UAVs are ``separation`` apart and under the ceiling); the
    ceiling has the last word."""
    x = _row(nodes, i + 1)
    rate = p.barrier_rate / p.dt
    n_c = m  # the other UAVs, then the ceiling
    normals = np.zeros((n_c, 3))
    bounds = np.full(n_c, math.inf)
    k = 0
    for j in range(m):
        if j == i:
            continue
        d = sub(_row(nodes, j + 1), x)
        dist = norm(d)
        if dist > 0.0:
            n = scale(d, 1.0 / dist)
            normals[k, 0], normals[k, 1], normals[k, 2] = n
            bounds[k] = 0.5 * rate * (dist - c.separation)
        k += 1
    normals[k, 2] = 1.0
    bounds[k] = rate * (c.ceiling - p.inflate_u - x[2])
    for _ in range(64):
        moved = False
        for r in range(n_c):
            n = _row(normals, r)
            excess = dot(v, n) - bounds[r]
            if excess > 0.0:
                v = sub(v, scale(n, excess))
                moved = True
        if not moved:
            break
    if v[2] > bounds[k]:
        v = (v[0], v[1], bounds[k])
    return v


@njit(inline="always")
def _nodes(x_in, x_v_in):
    """``(nodes (m + 1, 3), status)``: the rover's ground point then the UAVs; status 1 for a
    non-finite position, 4 for two neighbours in the chain at one point."""
    m = x_in.shape[0]
    nodes = np.empty((m + 1, 3))
    nodes[0, 0], nodes[0, 1], nodes[0, 2] = x_v_in[0], x_v_in[1], 0.0
    for i in range(m):
        for r in range(3):
            nodes[i + 1, r] = x_in[i, r]
    for i in range(m + 1):
        if not finite(_row(nodes, i)):
            return nodes, 1
    for i in range(m):
        if norm(sub(_row(nodes, i + 1), _row(nodes, i))) == 0.0:
            return nodes, 4
    return nodes, 0


@njit(inline="always")
def _assess_links(nodes, m, tab, p, cs, d):
    """Each link's assessment (eqs. 10–24, 36, the UAV end first) and blockage clock (spec §7.6)
    into the record ``d``; returns ``(phi_bar, sigma, blocked, blocked_time)`` per link."""
    n = tab.shape[1]
    clr = np.empty((p.n_samples, n))
    dmin, w = np.empty(n), np.empty(n)
    phi, sigma = np.zeros(m), np.zeros(m)
    blocked = np.zeros(m, dtype=np.bool_)
    bt = np.zeros(m)
    for j in range(m):
        los = assess(_row(nodes, j + 1), _row(nodes, j), tab, p, clr, dmin, w)
        phi[j], sigma[j] = los.phi_bar, los.sigma_blk
        blocked[j] = los.sigma_blk > 0.0 and p.recovery
        bt[j] = cs.blocked_time[j] + p.dt if blocked[j] else 0.0
        cs.clear_time[j] = 0.0 if blocked[j] else cs.clear_time[j] + p.dt
        cs.blocked_time[j] = bt[j]
        d.phi_bar[j], d.sigma_blk[j] = los.phi_bar, los.sigma_blk
        d.delta_los_min[j], d.blocked_time[j] = los.delta_los_min, bt[j]
    return phi, sigma, blocked, bt


@njit(inline="always")
def _goals(nodes, m, heading, tab, route, p, c, cs, d):
    """Every UAV's goal (spec §9): the scout's ``lead`` along the route at the mission's altitude
    (handed over to the final UAV goal near the end, spec §7.4), each relay's the spot of
    :func:`relay_spot`, from the rover up; a relay without a spot keeps its last goal."""
    x_v = _row(nodes, 0)
    goal_v = (p.goal_v[0], p.goal_v[1], p.goal_v[2])
    lead = min(p.lead, _hdist(goal_v, x_v))  # never past the rover's goal
    ahead, _ = route_point(route, x_v, heading.seg, lead, heading.t_hat)
    z = min(p.altitude, c.ceiling - p.inflate_u)
    h = handover_weight(x_v, goal_v, p.handover_radius)
    g_s = add(
        scale((ahead[0], ahead[1], z), 1.0 - h), scale((p.goal_u[0], p.goal_u[1], p.goal_u[2]), h)
    )
    goals = np.empty((m, 3))
    for i in range(m - 1):
        goals[i] = cs.goal[i] if cs.goal_set else nodes[i + 1]
    goals[m - 1, 0], goals[m - 1, 1], goals[m - 1, 2] = g_s
    x_s = _row(nodes, m)
    reach = (
        max(lead, _hdist(x_s, x_v)) + c.spots_across * c.spot_spacing + p.v_max_v * c.predict_time
    )
    near = near_table(x_v, tab, reach + p.inflate_u + p.los_margin)
    x_ahead, _ = route_point(route, x_v, heading.seg, p.cruise_v * c.predict_time, heading.t_hat)
    if not math.isfinite(x_ahead[0]):  # (an unset cruise speed)
        x_ahead = x_v
    if c.midpoint:  # the baseline: evenly along the straight rover-scout line, at the ceiling
        for i in range(m - 1):
            q = add(x_v, scale(sub(x_s, x_v), (i + 1) / m))
            goals[i, 0], goals[i, 1], goals[i, 2] = q[0], q[1], c.ceiling - p.inflate_u
        return goals, near, x_ahead
    if c.graph:  # the baseline: the widest path of the visibility graph, from scratch
        pos = spot_grid(route, x_v, heading.seg, heading.t_hat, lead, p, c)
        found = graph_spots(x_v, x_s, pos, near, m, p, c, goals)
        for i in range(m - 1):
            d.spot_found[i], d.spot_tried[i] = found, pos.shape[0]
        return goals, near, x_ahead
    if c.connectivity:  # the baseline: each relay up the gradient of λ₂
        for i in range(m - 1):
            q = connectivity_goal(i, nodes, near, p, c)
            goals[i, 0], goals[i, 1], goals[i, 2] = q
        return goals, near, x_ahead
    for i in range(m - 1):
        prev = x_v if i == 0 else _row(goals, i - 1)
        ahead_prev = x_ahead if i == 0 else prev
        nxt, nxt_now = _row(goals, i + 1), _row(nodes, i + 2)
        q, k, clear, tried, found = relay_spot(
            i, prev, ahead_prev, nxt, nxt_now, _row(nodes, i + 1), nodes, goals, m, lead, route,
            x_v, heading.seg, heading.t_hat, near, p, c, cs,
        )  # fmt: skip
        if found:
            goals[i, 0], goals[i, 1], goals[i, 2] = q
        cs.spot_valid[i], cs.spot_index[i] = found, k
        d.spot_clearance[i], d.spot_tried[i], d.spot_found[i] = clear, tried, found
    return goals, near, x_ahead


@njit(inline="always")
def _rover(nodes, m, heading, phi, sigma, blocked, bt, goals, near, route, anchors, tab, p, cs,
           d):  # fmt: skip
    """The rover's command (spec §9): eq. 29's brake while any link is blocked (at most
    ``brake_timeout`` each), the leash on the UAV that lags its goal most and on its relay's
    sight of it ``pace_steps`` on, the modulation (eqs. 30–38) by its own link."""
    x_v, x_1 = _row(nodes, 0), _row(nodes, 1)
    keep = 1.0
    for j in range(m):
        if blocked[j] and bt[j] <= p.brake_timeout:
            keep = min(keep, brake_keep(p.kappa * sigma[j]))
    leash = 1.0
    for i in range(m):
        leash = min(leash, lag_leash(_hdist(_row(nodes, i + 1), _row(goals, i)), p))
    if p.pace_steps > 0:
        on = (pace_index(p) + 1) * p.predict_dt * p.cruise_v
        x_next, _ = route_point(route, x_v, heading.seg, on, heading.t_hat)
        if math.isfinite(x_next[0]):
            clear = link_clearance(x_1, x_next, near, p.los_margin)
            leash = min(leash, sight_leash(clear, p.los_margin, p))
    f_v = scale(nominal_field(x_v, heading.aim, p.mu_v, p.cruise_v), keep * leash)
    e1, e2, e3, fb = rover_frame(x_1, x_v, heading.t_hat, cs.fallback_v, p)
    cs.fallback_v = fb
    lam = _eigenvalues(phi[0], anchors, p)
    v_v = rover_avoidance(x_v, modulate(e1, e2, e3, lam[3], lam[4], 1.0, f_v), tab, p, p.dt)
    put(d.v_v, v_v)
    put(d.f_v, f_v)
    put(d.eig_v, (lam[3], lam[4], 1.0))
    d.rho, d.leash = 1.0 - keep, leash
    return v_v


@njit(inline="always")
def _uav(i, nodes, m, phi, blocked, goals, v_v, anchors, tab, p, c, s, d) -> int:
    """UAV ``i``'s command (spec §9) into ``d``, its motion carried in its :data:`STATE` ``s``:
    eq. 1 towards its goal (a detour's aim when stuck, spec §7.7; in a hurry while one of its
    links is blocked) with the rover's last command fed forward, modulated (eqs. 30–38) by the
    worse of its links on that link's basis, made safe and shaped as the single UAV's
    (:func:`~mjlos.core.step.uav_command`), then kept apart and under the ceiling
    (:func:`keep_apart`). Returns 3 for a command that is not finite, else 0."""
    x = _row(nodes, i + 1)
    g = _row(goals, i)
    worst = i  # the link below
    if i + 1 < m and phi[i + 1] > phi[i]:
        worst = i + 1  # the link above
    partner = _row(nodes, i) if worst == i else _row(nodes, i + 2)
    hurry = blocked[i] or (i + 1 < m and blocked[i + 1])
    track = tracking_error(x, s, p)
    stuck_time, escape = uav_escape(x, g, tab, p, s)
    f = uav_nominal(x, escape.aim, hurry or escape.active, p, s)
    lam = _eigenvalues(phi[worst], anchors, p)
    e1, e2, e3, fb = uav_frame(x, partner, g, s.fallback_u, p)
    v, relaxed = uav_command(x, f, lam, (e1, e2, e3), tab, p, s, accel_limit(hurry, p))
    if not finite(v):
        return 3
    v = keep_apart(i, v, nodes, m, c, p)
    carry_detour(s, stuck_time, escape, g)
    s.fallback_u = fb
    _carry_motion(s, x, Commands(v, v_v, relaxed, lam), track, p)
    put(d.v_u[i], v)
    put(d.f_u[i], f)
    put(d.goal_u[i], g)
    put(d.eig_u[i], (lam[0], lam[1], lam[2]))
    d.phi_uav[i] = phi[worst]
    d.command_relaxed[i] = relaxed
    d.tracking_error[i] = track
    return 0


@njit
def chain_step(x_in, x_v_in, tab, anchors, route, params, chain, cstate, ustate, out) -> int:
    """One step of the relay chain into ``out[0]`` (a :data:`CHAIN_DIAGNOSTICS` record); returns a
    status (0: ok, see :data:`mjlos.core.diagnostics.STATUS`). ``x_in (K + 1, 3)`` holds the UAVs,
    the relays first and the scout last; ``cstate[0]`` (:data:`CHAIN_STATE`) and ``ustate[i]``
    (each UAV's :data:`~mjlos.core.step.STATE`) are read and, on success, updated."""
    p, c, cs, d = params[0], chain[0], cstate[0], out[0]
    m = x_in.shape[0]
    nodes, status = _nodes(x_in, x_v_in)
    if status:
        return status
    x_v = _row(nodes, 0)
    heading = rover_heading(x_v, (p.goal_v[0], p.goal_v[1], p.goal_v[2]), route, p, cs)
    phi, sigma, blocked, bt = _assess_links(nodes, m, tab, p, cs, d)
    goals, near, _ = _goals(nodes, m, heading, tab, route, p, c, cs, d)
    v_v = _rover(nodes, m, heading, phi, sigma, blocked, bt, goals, near, route, anchors, tab, p,
                 cs, d)  # fmt: skip
    for i in range(m):
        if _uav(i, nodes, m, phi, blocked, goals, v_v, anchors, tab, p, c, ustate[i], d):
            return 3
    cs.route_seg = heading.seg
    cs.goal[:m] = goals
    cs.goal_set = True
    d.status = 0
    return 0


def relay_starts(world, relays: int, separation: float = 2.0) -> np.ndarray:
    """Where the UAVs of a chain with ``relays`` relays start, ``(relays + 1, 3)``: the scout at
    the world's UAV start, relay ``i`` behind it, ``(K − i)(separation + 1)`` m back towards the
    rover's start (horizontally; straight back along −x when the two starts are stacked) at the
    same altitude. :class:`InputError` when a relay would start inside an obstacle."""
    s_u = np.asarray(world.start_u, dtype=float)
    back = s_u[:2] - np.asarray(world.start_v, dtype=float)[:2]
    n = np.hypot(*back)
    back = back / n if n > 0 else np.array([1.0, 0.0])
    out = np.empty((relays + 1, 3))
    for i in range(relays + 1):
        k = (relays - i) * (separation + 1.0)
        out[i] = (s_u[0] - k * back[0], s_u[1] - k * back[1], s_u[2])
    for i in range(relays):
        check_outside(f"relay_{i} start", out[i], world.obstacles, 0.0, planar=False)
    return out


class ChainDiagnostics:
    """Read-only view of one step's :data:`CHAIN_DIAGNOSTICS` record."""

    __slots__ = ("_r",)

    def __init__(self, record):
        self._r = record

    def record(self) -> np.void:
        return self._r.copy()

    def store(self, records_: np.ndarray, k: int) -> None:
        records_[k] = self._r

    def __getattr__(self, name: str):
        return self._r[name]


class ChainController(Controller):
    """The relay chain's policy (spec §9): ``step(x_u, x_v)`` with ``x_u (K + 1, 3)`` the UAVs
    (relays first, scout last) returns their commands ``(K + 1, 3)``, the rover's and a
    :class:`ChainDiagnostics`. The arguments are :class:`~mjlos.core.controller.Controller`'s and
    ``chain``, a :class:`ChainConfig`. The route (``config.route``) is required: the scout's lead
    and the relays' spots are measured along it."""

    kernel = staticmethod(chain_step)
    diagnostics_dtype = CHAIN_DIAGNOSTICS

    def __init__(self, obstacles, goal_u, goal_v, config=None, chain: ChainConfig | None = None,
                 radius_u: float = 0.0, radius_v: float = 0.0, height_v: float = 0.0):  # fmt: skip
        if chain is not None and not isinstance(chain, ChainConfig):
            raise InputError(f"chain: expected a ChainConfig, got {type(chain).__name__}")
        self.chain = chain if chain is not None else ChainConfig()
        super().__init__(obstacles, goal_u, goal_v, config, radius_u, radius_v, height_v)

    @classmethod
    def from_world(cls, world, config=None, chain: ChainConfig | None = None, **sizes):
        return cls(world.obstacles, world.goal_u, world.goal_v, config, chain, **sizes)

    @property
    def relays(self) -> int:
        return self.chain.relays

    def _build(self) -> None:
        cfg = self.config
        for name, ok in (("route", cfg.route), ("local_range", cfg.local_range is None),
                         ("los_feedback", cfg.los_feedback != "predicted"),
                         ("uav_goal", cfg.uav_goal != "independent")):  # fmt: skip
            if not ok:
                raise InputError(
                    f"config.{name}: {getattr(cfg, name)!r} is not supported by the relay chain"
                )
        self._chain = records(1, CHAIN)
        write_record(self._chain[0], self.chain)
        self._cstate = records(1, CHAIN_STATE)
        self._ustate = records(self.relays + 1, STATE)
        self._records_chain = records(512, CHAIN_DIAGNOSTICS)
        self._next = 0
        super()._build()

    def reset(self) -> None:
        """Forget the carried state: every link never blocked, no spot, every UAV at rest."""
        super().reset()
        self._cstate[:] = records(1, CHAIN_STATE)
        self._cstate["clear_time"] = np.inf
        self._ustate[:] = records(self.relays + 1, STATE)
        self._ustate["clear_time"] = np.inf
        self._ustate["v_set"] = True

    def compiled_args(self) -> tuple:
        return (self._local, self._anchors, self._route, self._params, self._chain, self._cstate,
                self._ustate)  # fmt: skip

    def _pin(self) -> None:
        x = np.zeros((self.relays + 1, 3))
        pin(self.kernel, x, np.zeros(3), *self.compiled_args(), records(1, CHAIN_DIAGNOSTICS))

    def _out(self) -> np.ndarray:
        if self._next == len(self._records_chain):
            self._records_chain = records(512, CHAIN_DIAGNOSTICS)
            self._next = 0
        self._next += 1
        return self._records_chain[self._next - 1 : self._next]

    def step(self, x_u, x_v) -> ControlOutput:
        """Commands for the UAVs at ``x_u (K + 1, 3)`` and the rover at ``x_v (3,)``."""
        t0 = time.perf_counter()
        k = self.relays + 1
        try:
            xs = np.array(x_u, dtype=float)  # (copies: the kernel takes writable arrays)
            xv = np.array(x_v, dtype=float)
        except (TypeError, ValueError) as e:
            raise InputError(f"x_u, x_v: expected arrays of numbers ({e})") from None
        if xs.shape != (k, 3) or xv.shape != (3,):
            raise InputError(
                f"x_u, x_v: expected shapes ({k}, 3) and (3,), got {xs.shape} and {xv.shape}"
            )
        self._before_step(xs[-1], xv)
        out = self._out()
        status = self.kernel(xs, xv, *self.compiled_args(), out)
        if status:
            raise_for_status(status, xs, xv)
        rec = out[0]
        rec["compute_time"] = time.perf_counter() - t0
        return ControlOutput(out["v_u"][0, :k], out["v_v"][0], ChainDiagnostics(rec))
