"""The controller step, compiled: the equations of :mod:`mjlos.core.fields`, :mod:`mjlos.core.los`,
:mod:`mjlos.core.modulation` and :mod:`mjlos.core.avoidance`, composed in the order of Algorithm 1.

Arguments cross the compiled boundary as typed arrays: the positions ``(3,)``, the cylinder
table (:func:`mjlos.core.los.controller_table`), the anchor table (:func:`mjlos.core.modulation.anchor_table`)
and one-element records of :data:`mjlos.core.params.PARAMS`, :data:`STATE` and
:data:`mjlos.core.diagnostics.DIAGNOSTICS`. Inside, :func:`controller_step` is a sequence of
steps, one per part of the method, each returning a named record: the rover's :class:`Heading`,
the :class:`~mjlos.core.los.LOS` and the :class:`Link` over time, the :class:`Scouting` of the
viewpoint search, the :class:`UAVGoal`, a :class:`Detour`, the :class:`UAVField`, the rover's
:class:`Pace`, the :class:`Frames` of the modulation and the :class:`Commands`; the state carried
on (:func:`carry`) and the diagnostics (:func:`report`) are written from those. Those steps are
inlined into it (``inline="always"``): as calls they cost a few % of the step, inlined nothing.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mjlos.core.avoidance import barrier_filter, obstacle_modulation, rover_avoidance, shape_command
from mjlos.core.fields import (
    ahead_push,
    ahead_score,
    brake_keep,
    distance_term,
    handover_weight,
    nominal_field,
    recovery_terms,
    saturate,
    ugv_forward,
)
from mjlos.core.jit import njit
from mjlos.core.los import LOS, assess, phi_pred_cv, put_los
from mjlos.core.modulation import (
    eigenvalues,
    modulate,
    modulation_matrix_into,
    uav_basis,
    ugv_basis,
)
from mjlos.core.route import plan_path, route_carrot, route_clear, segment_gap
from mjlos.core.vec3 import add, dot, finite, norm, put, scale, sub
from mjlos.core.viewpoint import (
    Viewpoint,
    choose_viewpoint,
    link_clearance,
    near_table,
    predict_rover,
    put_viewpoint,
    spot,
)

__all__ = [
    "DETOUR_POINTS",
    "POSITION_LIMIT",
    "STATE",
    "Commands",
    "Detour",
    "Frames",
    "Heading",
    "Link",
    "Pace",
    "Scouting",
    "UAVField",
    "UAVGoal",
    "controller_step",
    "keep_detour",
    "put_commands_and_los",
    "rover_heading",
    "step_positions",
    "uav_barrier",
    "uav_command",
    "uav_detour",
    "uav_escape",
]

DETOUR_POINTS = 64  # the longest detour kept from one step to the next (a longer one is replanned)

# What the controller carries from one step to the next.
STATE = np.dtype(
    [
        ("fallback_u", np.bool_),  # the UAV basis in its fallback branch (eq. 33 hysteresis)
        ("fallback_v", np.bool_),
        ("vp_valid", np.bool_),  # a viewpoint has been chosen ...
        ("vp_index", np.int64, (3,)),  # ... this candidate (lead, lateral, climb indices)
        ("blocked_time", np.float64),  # how long the link has been blocked in a row [s]
        ("clear_time", np.float64),  # how long since it was last blocked [s]
        ("goal_set", np.bool_),  # the UAV goal's offset from the rover ...
        ("goal_offset", np.float64, (3,)),  # ... last step [m] (the goal slew)
        ("v_v", np.float64, (3,)),  # the last rover command, for the prediction [m/s]
        ("v_set", np.bool_),  # a command has been given ...
        ("v_u", np.float64, (3,)),  # ... this UAV command last [m/s] (the accel limit) ...
        ("a_u", np.float64, (3,)),  # ... and its change from the one before [m/s²] (jerk)
        ("x_set", np.bool_),  # a position has been seen ...
        ("x_u", np.float64, (3,)),  # ... the UAV's, last step [m]
        ("track_u", np.float64),  # the UAV's tracking error, averaged over ~track_time [m/s]
        ("v_model_u", np.float64, (3,)),  # the response model's UAV velocity [m/s]
        ("route_seg", np.int64),  # the route segment the rover was last projected on
        ("stuck_time", np.float64),  # how long the UAV has made no headway to its goal [s]
        ("detour", np.bool_),  # ... and so follows a planned path round what blocks it:
        ("detour_len", np.int64),  # this many points of it are kept (0: none) ...
        ("detour_path", np.float64, (DETOUR_POINTS, 3)),
        ("detour_goal", np.float64, (3,)),  # ... planned to this UAV goal ...
        ("detour_seg", np.int64),  # ... the UAV last projected on this segment of it
    ],
    align=True,
)


# --- what the steps return -----------------------------------------------------------------------
class Heading(NamedTuple):
    """Where the rover goes (eq. 3, spec §7.7)."""

    aim: tuple  # what its field points at: a carrot on its route, or its goal [m]
    t_hat: tuple  # its heading t̂_v, towards the route a lead on (the UAV scouts its way)
    seg: int  # the route segment it is projected on


class Link(NamedTuple):
    """The link's blockage over time (spec §7.6)."""

    blocked: bool  # σ_blk > 0 with recovery on (off: a blocked link is ignored)
    blocked_time: float  # how long it has been blocked in a row [s]
    clear_time: float  # how long since it was last blocked [s]
    recovering: bool  # less than recover_time since then: recovery lasts a while


class Scouting(NamedTuple):
    """The viewpoint search of one step (spec §7.5) and what it was made on."""

    vp: Viewpoint  # the chosen spot
    path: np.ndarray  # (predict_steps, 3) the rover's predicted path (filled when searching)
    near: np.ndarray  # the cylinder table within the search's reach


class UAVGoal(NamedTuple):
    """The UAV's goal (spec §7.4): the chosen spot, slewed, handed over near the end."""

    g_u: tuple  # the goal [m]
    d_set: float  # the distance setpoint ‖g_u − x_v‖ (d_d with the fixed goal) [m]
    offset: tuple  # the spot's offset from the rover, carried for the slew [m]


class Detour(NamedTuple):
    """The UAV's way round the cylinders in front of it (spec §7.7)."""

    aim: tuple  # where its field points: a point along the path, or the goal itself [m]
    active: bool  # it is detouring
    path: np.ndarray  # (K, 3) the path round (K = 0: none)
    seg: int  # the path's segment it is projected on
    fresh: bool  # the path was planned this step


class UAVField(NamedTuple):
    """The UAV's field before modulation (eqs. 1, 4–7, 25–28, spec §7.2)."""

    f_u: tuple  # [m/s]
    sigma_f: float  # the ahead hinge σ_f, eq. 5 [m]
    e_d: float  # the distance error ‖x_u − x_v‖ − d_set, eq. 42 [m]


class Pace(NamedTuple):
    """How much of its field the rover keeps (eq. 29, spec §7.7)."""

    keep: float  # what eq. 29's brake leaves (1: no brake)
    leash: float  # what the leash leaves while the UAV lags or would lose sight of it


class Frames(NamedTuple):
    """The modulation's bases (eqs. 32–33) and their fallback flags (the hysteresis)."""

    e_u: tuple  # (e_u1, e_u2, e_u3)
    e_v: tuple  # (e_v1, e_v2, ẑ)
    fallback_u: bool
    fallback_v: bool


class Commands(NamedTuple):
    """The step's velocity commands (eqs. 30–31, spec §7.1, §7.8)."""

    v_u: tuple  # [m/s]
    v_v: tuple  # [m/s], z = 0
    relaxed: int  # which bound of the UAV's command gave way to safety (0: none)
    lam: tuple  # the eigenvalues they were modulated with (λ_u1..3, λ_v1, λ_v2), eq. 38


# --- the inputs ----------------------------------------------------------------------------------
POSITION_LIMIT = 1e7  # m: ten times the largest workspace (mjlos.checks.MAX_COORD)


@njit(inline="always")
def step_positions(x_u_in, x_v_in):
    """``(x_u, x_v, status)``: the positions as tuples, the rover's on z = 0, and the status a
    step returns for them (0: fine; 1: not finite, 2: coincident, 5: a coordinate beyond
    :data:`POSITION_LIMIT`; see :data:`mjlos.core.diagnostics.STATUS`)."""
    x_u = (x_u_in[0], x_u_in[1], x_u_in[2])
    x_v = (x_v_in[0], x_v_in[1], 0.0)  # the UGV lives on z = 0
    if not (finite(x_u) and finite(x_v)):
        return x_u, x_v, 1
    lim = POSITION_LIMIT
    if not (abs(x_u[0]) <= lim and abs(x_u[1]) <= lim and abs(x_u[2]) <= lim
            and abs(x_v[0]) <= lim and abs(x_v[1]) <= lim):  # fmt: skip
        return x_u, x_v, 5  # squares of such coordinates overflow, and grid sizes with them
    if x_u[0] == x_v[0] and x_u[1] == x_v[1] and x_u[2] == x_v[2]:
        return x_u, x_v, 2
    return x_u, x_v, 0


@njit(inline="always")
def rover_heading(x_v, goal_v, rover_route, p, s) -> Heading:
    """The rover's aim and heading: along its route (spec §7.7) if it has one, else at its goal."""
    aim, scout, seg = goal_v, goal_v, s.route_seg
    if p.route and rover_route.shape[0] >= 2:
        aim, seg, _ = route_carrot(rover_route, x_v, s.route_seg, p.route_lookahead)
        scout, _, _ = route_carrot(rover_route, x_v, seg, max(p.lead, p.route_lookahead))
    return Heading(aim, ugv_forward(x_v, scout), seg)  # eq. 3


@njit(inline="always")
def _link(los: LOS, p, s) -> Link:
    blocked = los.sigma_blk > 0.0 and p.recovery
    blocked_time = s.blocked_time + p.dt if blocked else 0.0
    clear_time = 0.0 if blocked else s.clear_time + p.dt
    return Link(blocked, blocked_time, clear_time, clear_time < p.recover_time)


@njit
def committed_position(x_u, s, p):
    """Where the UAV's present motion carries it before a new command takes hold (spec §7.8): its
    last command ``v`` for the response time ``τ`` (``response_time_u``), then braking at the
    command's acceleration limit ``a``: ``x + v (τ + ‖v‖/(2a))``. The exact-follow model
    (``τ = 0``, no limit) gives ``x`` itself."""
    if not s.v_set:
        return x_u
    v = (s.v_u[0], s.v_u[1], s.v_u[2])
    t = p.response_time_u
    if p.accel_limit_u > 0.0:
        t += norm(v) / (2.0 * p.accel_limit_u)
    return add(x_u, scale(v, t))


# --- the UAV's goal ------------------------------------------------------------------------------
@njit(inline="always")
def _scout(x_u, x_v, heading: Heading, recovering: bool, margin: float, rover_route, tab, p, s):
    """The :class:`Scouting` of this step: the spot of the viewpoint search (spec §7.5) from where
    the UAV is committed to be, with the rover's path predicted among the cylinders within reach;
    the spot straight ahead without the search, none with the fixed goal."""
    path = np.empty((p.predict_steps, 3))
    if p.fixed_uav_goal:
        return Scouting(Viewpoint(0.0, 0.0, p.altitude, (0, 0, 0), True, math.inf, 0), path, tab)
    goal_v = (p.goal_v[0], p.goal_v[1], p.goal_v[2])
    remaining = math.sqrt((goal_v[0] - x_v[0]) ** 2 + (goal_v[1] - x_v[1]) ** 2)
    lead = min(p.lead, remaining)  # never past the rover's goal
    if not p.search:
        return Scouting(Viewpoint(lead, 0.0, p.altitude, (0, 0, 0), True, math.inf, 0), path, tab)
    travel = p.predict_steps * p.predict_dt * p.v_max_v
    reach = math.hypot(lead, p.search_lateral * p.lateral_step) + travel
    near = near_table(x_v, tab, reach + p.inflate_u + margin)
    predict_rover(x_v, goal_v, near, rover_route, heading.seg, p, path)
    current = (s.vp_index[0], s.vp_index[1], s.vp_index[2])
    x_from = committed_position(x_u, s, p)
    vp = choose_viewpoint(x_from, x_v, path, heading.t_hat, lead, recovering, current, s.vp_valid,
                          p, near, margin)  # fmt: skip
    return Scouting(vp, path, near)


@njit(inline="always")
def _uav_goal(x_v, t_hat, vp: Viewpoint, p, s) -> UAVGoal:
    """The spot ``vp`` as a position, its offset from the rover moving at most ``goal_slew``
    (a new spot is reached along a ramp, not by a jump the quadrotor could not follow), blended
    into the final UAV goal within ``handover_radius`` (spec §7.4)."""
    goal_u = (p.goal_u[0], p.goal_u[1], p.goal_u[2])
    if p.fixed_uav_goal:
        return UAVGoal(goal_u, p.d_d, (0.0, 0.0, 0.0))
    g = spot(x_v, t_hat, vp.a, vp.b, vp.z)
    if s.goal_set and p.goal_slew > 0.0:
        off = (s.goal_offset[0], s.goal_offset[1], s.goal_offset[2])
        step = sub(sub(g, x_v), off)
        k = min(1.0, p.goal_slew * p.dt / max(norm(step), 1e-12))
        g = add(x_v, add(off, scale(step, k)))
    h = handover_weight(x_v, (p.goal_v[0], p.goal_v[1], p.goal_v[2]), p.handover_radius)
    g_u = add(scale(g, 1.0 - h), scale(goal_u, h))
    return UAVGoal(g_u, norm(sub(g_u, x_v)), sub(g, x_v))  # the setpoint follows the goal


# --- the UAV's escape from a local minimum (spec §7.7) -------------------------------------------
@njit
def _stuck(x_u, g_u, p, s):
    """``(stuck_time, stuck)``: how long the UAV has made no headway (its last command gains less
    than ``detour_speed`` towards a goal more than ``detour_far`` away), and whether it should
    detour (``detour_after`` s of that, or detouring already)."""
    if not p.detour:
        return 0.0, False
    d = sub(g_u, x_u)
    dist = norm(d)
    headway = dot((s.v_u[0], s.v_u[1], s.v_u[2]), d) / dist if dist > 0.0 else 0.0
    stuck = s.v_set and dist > p.detour_far and headway < p.detour_speed
    t = s.stuck_time + p.dt if stuck else 0.0
    return t, s.detour or t >= p.detour_after


@njit(inline="always")
def _no_detour(g_u) -> Detour:
    return Detour(g_u, False, np.empty((0, 3)), 0, False)


@njit
def _kept_detour(x_u, g_u, tab, lo, hi, p, s) -> bool:
    """Does last step's detour still serve? It was planned to a goal less than
    ``detour_replan`` from the current one, the UAV is within ``detour_lookahead`` of it and the part
    still ahead keeps clear of the grown cylinders. Replanning every step from positions that
    jitter (noise) flips between two ways round a wall as their costs cross; this keeps one."""
    k = s.detour_len
    if k < 2 or norm(sub(g_u, (s.detour_goal[0], s.detour_goal[1], s.detour_goal[2]))) > (
        p.detour_replan
    ):
        return False
    path = s.detour_path[:k]
    _, seg, off = route_carrot(path, x_u, s.detour_seg, 0.0)
    return off <= p.detour_lookahead and route_clear(path[seg + 1 :], tab, p.inflate_u, lo, hi)


@njit
def _plan_detour(x_u, g_u, tab, lo: float, hi: float, p) -> np.ndarray:
    """A path ``(K, 3)`` from ``x_u`` to ``g_u`` round the grown cylinders between heights ``lo``
    and ``hi`` (:func:`mjlos.core.route.plan_path` on a window ``detour_border`` around both,
    then three and nine times larger for a longer wall); ``K < 2``: walled in."""
    a = np.array([x_u[0], x_u[1], 0.0])
    b = np.array([g_u[0], g_u[1], 0.0])
    path = np.empty((0, 3))
    m = p.detour_border
    for _ in range(3):
        bounds = np.array([min(a[0], b[0]) - m, max(a[0], b[0]) + m,
                           min(a[1], b[1]) - m, max(a[1], b[1]) + m])  # fmt: skip
        res = p.route_resolution
        path = plan_path(tab, a, b, p.inflate_u, lo, hi, bounds, res, 1.0, 2.0, 0.0)
        if path.shape[0] >= 2:
            break
        m *= 3.0
    return path


@njit
def uav_detour(x_u, g_u, tab, p, s) -> Detour:
    """While the straight way from ``x_u`` to ``g_u`` meets a cylinder at the UAV's height, a
    point ``detour_lookahead`` along a path round them at that height: last step's while it
    serves (:func:`_kept_detour`), else a new one (:func:`_plan_detour`, ``fresh``). Not
    detouring (the goal itself, an empty path) when the way is clear or no path is found."""
    lo = min(x_u[2], g_u[2]) - p.inflate_u
    hi = max(x_u[2], g_u[2]) + p.inflate_u
    if segment_gap(x_u, g_u, tab, p.inflate_u, lo, hi) > 0.0:
        return _no_detour(g_u)  # the way is clear: the field and modulation take it on
    fresh = not _kept_detour(x_u, g_u, tab, lo, hi, p, s)
    if not fresh:
        path, first = s.detour_path[: s.detour_len].copy(), s.detour_seg
    else:
        path, first = _plan_detour(x_u, g_u, tab, lo, hi, p), 0
        if path.shape[0] < 2:
            return _no_detour(g_u)  # walled in at this height: leave it to the field
    c, seg, _ = route_carrot(path, x_u, first, p.detour_lookahead)
    return Detour((c[0], c[1], g_u[2]), True, path, seg, fresh)


@njit(inline="always")
def uav_escape(x_u, g_u, tab, p, s):
    """``(stuck_time, Detour)``: the stuck clock (:func:`_stuck`) and, when the UAV is stuck, its
    :func:`uav_detour` to ``g_u`` (else none)."""
    stuck_time, stuck = _stuck(x_u, g_u, p, s)
    return stuck_time, uav_detour(x_u, g_u, tab, p, s) if stuck else _no_detour(g_u)


@njit
def keep_detour(s, path, seg: int, g_u, fresh: bool) -> None:
    """Carry ``path`` to the next step, unless it is empty or too long; a ``fresh`` one with the
    goal ``g_u`` it was planned for."""
    k = path.shape[0]
    if k == 0 or k > DETOUR_POINTS:
        s.detour_len = 0
        return
    if fresh:
        s.detour_path[:k] = path
        put(s.detour_goal, g_u)
    s.detour_len = k
    s.detour_seg = seg


# --- the fields ----------------------------------------------------------------------------------
@njit(inline="always")
def uav_nominal(x_u, aim, hurry: bool, p, s):
    """Eq. 1 towards ``aim`` saturated at ``cruise_u`` (``v_max_u`` in a ``hurry``), the
    rover's last command (carried in ``s``) fed forward (spec §7.4)."""
    f_u = nominal_field(x_u, aim, p.mu_u, p.v_max_u if hurry else p.cruise_u)
    if p.feedforward:
        f_u = add(f_u, (s.v_v[0], s.v_v[1], 0.0))
    return f_u


@njit(inline="always")
def lag_leash(lag: float, p) -> float:
    """The leash (spec §7.7) of a UAV ``lag`` m (horizontally) from its goal: 1 within
    ``leash_free``, down to ``leash_min`` over ``leash_span``."""
    return min(1.0, max(p.leash_min, 1.0 - (lag - p.leash_free) / max(p.leash_span, 1e-9)))


@njit(inline="always")
def sight_leash(clearance: float, margin: float, p) -> float:
    """The leash (spec §7.7) of a link to the rover's pace point with ``clearance``: 1 from
    ``margin`` up, down to ``leash_min``."""
    return max(p.leash_min, min(1.0, clearance / margin))


@njit(inline="always")
def pace_index(p) -> int:
    """The rover's pace point: its predicted path's row ``pace_steps − 1`` (at most the last)."""
    return min(p.pace_steps, p.predict_steps) - 1


@njit(inline="always")
def accel_limit(hurry: bool, p) -> float:
    """How fast a UAV's command may change [m/s²]: ``accel_limit_u``, or ``recovery_accel_u``
    if larger while its link is blocked (spec §7.8)."""
    return max(p.accel_limit_u, p.recovery_accel_u) if hurry else p.accel_limit_u


@njit(inline="always")
def _uav_field(x_u, x_v, t_hat, escape: Detour, d_set: float, blocked: bool, los: LOS, tab, p, s):
    """The UAV's :class:`UAVField`: eq. 1 towards the detour's aim (in a hurry, ``v_max``, while
    the link is blocked or it detours), the rover's last command fed forward (its goal moves with
    the rover), the push ahead (eqs. 4–6) and the distance term (spec §7.2) unless detouring, and
    the recovery push (eqs. 25–28)."""
    f_u = uav_nominal(x_u, escape.aim, blocked or escape.active, p, s)
    push, sigma_f = ahead_push(x_u, x_v, t_hat)  # eqs. 4-6
    f_dist, e_d = distance_term(x_u, x_v, d_set, p.k_d)  # spec §7.2
    if not escape.active:
        f_u = add(add(f_u, push), f_dist)  # eq. 7
    if p.recovery_push:  # eqs. 25-28
        f_rec, _ = recovery_terms(los.delta_min, los.x_c, tab, los.sigma_blk, p.kappa, p.mu_u,
                                  p.eps_n)  # fmt: skip
        f_u = add(f_u, f_rec)
    return UAVField(f_u, sigma_f, e_d)


@njit(inline="always")
def _pace(x_u, g_u, link: Link, scouting: Scouting, sigma_blk: float, margin: float, p) -> Pace:
    """The rover's :class:`Pace`: eq. 29 brakes it while the UAV can fix the link (a feasible
    spot exists), at most ``brake_timeout`` in a row; the leash slows it while the UAV lags its
    goal, and while the UAV, where it is, would not see it ``pace_steps`` on along its path."""
    keep = 1.0
    if link.blocked and scouting.vp.feasible and link.blocked_time <= p.brake_timeout:
        keep = brake_keep(p.kappa * sigma_blk)
    leash = lag_leash(math.sqrt((x_u[0] - g_u[0]) ** 2 + (x_u[1] - g_u[1]) ** 2), p)
    if p.pace_steps > 0 and p.search:
        q = pace_index(p)
        x_next = (scouting.path[q, 0], scouting.path[q, 1], 0.0)
        c = link_clearance(x_u, x_next, scouting.near, margin)
        leash = min(leash, sight_leash(c, margin, p))
    return Pace(keep, leash)


# --- the modulation and the commands -------------------------------------------------------------
@njit(inline="always")
def uav_frame(x_u, x_v, g_u, fallback: bool, p):
    """The UAV's basis (eq. 33) and its fallback flag (the hysteresis ``delta_in``/``delta_out``)."""
    return uav_basis(x_u, x_v, g_u, fallback, p.delta_in, p.delta_out)


@njit(inline="always")
def rover_frame(x_u, x_v, t_hat, fallback: bool, p):
    """The rover's basis (eq. 32) and its fallback flag."""
    return ugv_basis(x_u, x_v, t_hat, fallback, p.delta_in, p.delta_out)


@njit(inline="always")
def _frames(x_u, x_v, g_u, t_hat, p, s) -> Frames:
    """Both bases (eqs. 32–33) with the fallback hysteresis carried in ``s``."""
    e_u1, e_u2, e_u3, fb_u = uav_frame(x_u, x_v, g_u, s.fallback_u, p)
    e_v1, e_v2, e_v3, fb_v = rover_frame(x_u, x_v, t_hat, s.fallback_v, p)
    return Frames((e_u1, e_u2, e_u3), (e_v1, e_v2, e_v3), fb_u, fb_v)


@njit(inline="always")
def _eigenvalues(phi_bar: float, anchors, p):
    """Eqs. 37–38 at ``phi_bar``; all 1 (``M = I``) in the ablation without LOS modulation."""
    if p.los_modulation:
        return eigenvalues(phi_bar, anchors, p.eta, p.delta_lambda)
    return (1.0, 1.0, 1.0, 1.0, 1.0)


@njit
def uav_command(x_u, f_u, lam, e_u, tab, p, s, accel_limit):
    """``(v_u, relaxed)``: the UAV's field ``f_u`` modulated by the eigenvalues ``lam`` (its first
    three) on the basis ``e_u`` (eqs. 30–31), then by the obstacles (spec §7.1), saturated, made
    safe and shaped (:func:`~mjlos.core.avoidance.shape_command`: the barrier, the approach
    allowance, the bounds on its acceleration and jerk; ``relaxed`` says which bound gave way to
    safety, if any) from the last command carried in ``s``."""
    e_u1, e_u2, e_u3 = e_u
    v_u = modulate(e_u1, e_u2, e_u3, lam[0], lam[1], lam[2], f_u)  # eqs. 30-31
    if p.avoidance:  # spec §7.1
        v_u = obstacle_modulation(
            x_u, v_u, tab, p.inflate_u, p.gamma_scale, p.tangent_bias, p.away_taper, False
        )
    v_u = saturate(v_u, p.v_max_u)
    # spec §7.8: no step enters a grown cylinder (the barrier), the UAV can stop in time (the
    # approach allowance, for one that answers late), and its command changes by a bounded
    # acceleration: the command nearest v_u that meets all three
    rate, acc, lag = p.barrier_rate, p.approach_accel_u, p.response_time_u
    if not finite(v_u):  # (overflow: the step reports it rather than shaping it away)
        return v_u, 0
    if accel_limit > 0.0 and s.v_set:
        prev = (s.v_u[0], s.v_u[1], s.v_u[2])
        a_prev = (s.a_u[0], s.a_u[1], s.a_u[2])
        if p.jerk_limit_u > 0.0:  # braking waits for the acceleration to turn round
            lag += accel_limit / p.jerk_limit_u
        return shape_command(
            x_u, prev, a_prev, v_u, tab, p.inflate_u, rate, p.dt, 0.0, p.v_max_u, acc, lag,
            accel_limit, p.jerk_limit_u,
        )  # fmt: skip
    return uav_barrier(x_u, v_u, tab, p), 0


@njit(inline="always")
def uav_barrier(x_u, v_u, tab, p):
    """The UAV's command ``v_u`` through the barrier with the approach allowance (spec §7.8;
    ``barrier_rate = 0``: unchanged), as :func:`uav_command` makes it safe when its acceleration
    is not limited."""
    if p.barrier_rate <= 0.0:
        return v_u
    return barrier_filter(x_u, v_u, tab, p.inflate_u, p.barrier_rate, p.dt, False, 0.0, p.v_max_u,
                          p.approach_accel_u, p.response_time_u)  # fmt: skip


@njit
def _commands(x_u, x_v, f_u, f_v, lam, frames: Frames, tab, p, s, accel_limit):
    """``(v_u, relaxed, v_v)``: the UAV's :func:`uav_command` and the rover's field modulated by
    the eigenvalues ``lam`` (its last two) on its basis (eqs. 30–31), made safe
    (:func:`~mjlos.core.avoidance.rover_avoidance`)."""
    e_v1, e_v2, e_v3 = frames.e_v
    v_v = modulate(e_v1, e_v2, e_v3, lam[3], lam[4], 1.0, f_v)
    v_u, relaxed = uav_command(x_u, f_u, lam, frames.e_u, tab, p, s, accel_limit)
    if not finite(v_u):
        return v_u, 0, v_v
    return v_u, relaxed, rover_avoidance(x_v, v_v, tab, p, p.dt)


@njit(inline="always")
def _modulated(x_u, x_v, f_u, f_v, phi_bar: float, frames: Frames, blocked: bool, tab, anchors,
               p, s, clr) -> Commands:  # fmt: skip
    """The :class:`Commands` of the fields: the eigenvalues of Φ̄ (eqs. 37–38), or (Section 3.4,
    ``los_feedback="predicted"``) of Φ̄_pred of the command they first gave (its samples'
    clearances in the step's scratch ``clr``); the UAV's command changes by at most
    ``accel_limit_u``, ``recovery_accel_u`` while the link is blocked."""
    limit = accel_limit(blocked, p)
    lam = _eigenvalues(phi_bar, anchors, p)
    v_u, relaxed, v_v = _commands(x_u, x_v, f_u, f_v, lam, frames, tab, p, s, limit)
    if p.predicted_phi and p.los_modulation:
        n = tab.shape[1]
        dmin, weights = np.empty(n), np.empty(n)  # the LOS record keeps the step's own
        phi_p = phi_pred_cv(x_u, v_u, x_v, v_v, tab, p, clr, dmin, weights)
        lam = eigenvalues(phi_p, anchors, p.eta, p.delta_lambda)
        v_u, relaxed, v_v = _commands(x_u, x_v, f_u, f_v, lam, frames, tab, p, s, limit)
    return Commands(v_u, v_v, relaxed, lam)


# --- what the step leaves ------------------------------------------------------------------------
@njit
def _lag(p) -> float:
    """The response model's decay over one step: ``e^(−Δt/τ)`` for the first-order lag of time
    constant ``τ = response_time_u`` (0: the exact-follow model)."""
    tau = p.response_time_u
    return math.exp(-p.dt / tau) if tau > 0.0 else 0.0


@njit
def tracking_error(x_u, s, p) -> float:
    """The UAV's tracking error, measured (spec §7.8): how far its mean velocity over the last
    step, from the two positions, missed what the response model expected (the command ``v``
    reached from the model's velocity ``v_m`` along a first-order lag of ``τ =
    response_time_u``: ``v + (v_m − v)(τ/Δt)(1 − e^(−Δt/τ))``), averaged over ``track_time``
    (a first-order filter). What the model leaves out, not the lag it knows."""
    if not (s.x_set and s.v_set):
        return s.track_u
    a = _lag(p)
    share = p.response_time_u / p.dt * (1.0 - a)
    e = 0.0
    for c in range(3):
        expected = s.v_u[c] + (s.v_model_u[c] - s.v_u[c]) * share
        e += ((x_u[c] - s.x_u[c]) / p.dt - expected) ** 2
    k = min(1.0, p.dt / p.track_time)
    return s.track_u + k * (math.sqrt(e) - s.track_u)


@njit(inline="always")
def _carry_motion(s, x_u, cmd: Commands, track: float, p) -> None:
    """The motion carried on: the commands, the UAV's acceleration and its response model's
    velocity after the last command's step, its position and tracking error."""
    put(s.v_v, cmd.v_v)
    if s.v_set:
        last = (s.v_u[0], s.v_u[1], s.v_u[2])
        put(s.a_u, scale(sub(cmd.v_u, last), 1.0 / p.dt))
        decay = _lag(p)
        v_model = (s.v_model_u[0], s.v_model_u[1], s.v_model_u[2])
        put(s.v_model_u, add(last, scale(sub(v_model, last), decay)))
    put(s.v_u, cmd.v_u)
    s.v_set = True
    s.x_set = True
    put(s.x_u, x_u)
    s.track_u = track


@njit(inline="always")
def carry_detour(s, stuck_time: float, escape: Detour, g_u) -> None:
    """The stuck clock and the detour (its path kept while it leads to ``g_u``) into ``s``."""
    s.stuck_time = stuck_time
    s.detour = escape.active
    keep_detour(s, escape.path, escape.seg, g_u, escape.fresh)


@njit(inline="always")
def carry(s, x_u, heading, link, vp, goal, stuck_time, escape, frames, cmd, track, p) -> None:
    """What the step carries to the next into the :data:`STATE` record ``s``."""
    s.route_seg = heading.seg
    carry_detour(s, stuck_time, escape, goal.g_u)
    s.fallback_u = frames.fallback_u
    s.fallback_v = frames.fallback_v
    s.vp_valid = vp.feasible and not p.fixed_uav_goal
    s.vp_index[0], s.vp_index[1], s.vp_index[2] = vp.index
    s.blocked_time = link.blocked_time
    s.clear_time = link.clear_time
    put(s.goal_offset, goal.offset)
    s.goal_set = not p.fixed_uav_goal
    _carry_motion(s, x_u, cmd, track, p)


@njit
def _put_basis(arr, e1, e2, e3) -> None:
    for r in range(3):
        arr[r, 0], arr[r, 1], arr[r, 2] = e1[r], e2[r], e3[r]


@njit(inline="always")
def put_modulation(d, lam, frames: Frames) -> None:
    """The modulation fields of a :data:`~mjlos.core.diagnostics.DIAGNOSTICS` record ``d``: the
    eigenvalues ``lam`` (eq. 38), the bases and their flags (eqs. 32–33), ``M`` (eq. 31)."""
    e_u1, e_u2, e_u3 = frames.e_u
    e_v1, e_v2, e_v3 = frames.e_v
    put(d.eig_u, (lam[0], lam[1], lam[2]))
    put(d.eig_v, (lam[3], lam[4], 1.0))
    _put_basis(d.basis_u, e_u1, e_u2, e_u3)
    _put_basis(d.basis_v, e_v1, e_v2, e_v3)
    modulation_matrix_into(e_u1, e_u2, e_u3, lam[0], lam[1], lam[2], d.m_u)
    modulation_matrix_into(e_v1, e_v2, e_v3, lam[3], lam[4], 1.0, d.m_v)
    d.fallback_u = frames.fallback_u
    d.fallback_v = frames.fallback_v


@njit(inline="always")
def put_commands_and_los(d, v_u, v_v, f_u, f_v, g_u, los: LOS) -> None:
    """The fields every policy's record shares: the commands, the fields they came from, the
    UAV goal and the :class:`~mjlos.core.los.LOS` of the state."""
    put(d.v_u, v_u)
    put(d.v_v, v_v)
    put(d.f_u, f_u)
    put(d.f_v, f_v)
    put(d.goal_u, g_u)
    put_los(d, los)


@njit(inline="always")
def report(d, x_u, x_v, t_hat, los, link, goal, field, f_v, pace, frames, cmd, vp, track, margin,
           p) -> None:  # fmt: skip
    """The step's :data:`~mjlos.core.diagnostics.DIAGNOSTICS` record ``d`` from its parts."""
    e_u = sub(x_u, goal.g_u)
    e_v = sub(x_v, (p.goal_v[0], p.goal_v[1], p.goal_v[2]))
    d.lyapunov = 0.5 * (
        dot(e_u, e_u) + dot(e_v, e_v) + p.k_l * field.e_d * field.e_d + p.k_o * los.sigma_blk**2
    )  # eq. 43
    put_commands_and_los(d, cmd.v_u, cmd.v_v, field.f_u, f_v, goal.g_u, los)
    d.rho = 1.0 - pace.keep
    d.leash = pace.leash
    d.sigma_f = field.sigma_f
    d.lead = ahead_score(x_u, x_v, t_hat)
    d.e_d = field.e_d
    put_modulation(d, cmd.lam, frames)
    put_viewpoint(d, vp)
    d.blocked_time = link.blocked_time
    d.command_relaxed = cmd.relaxed
    d.tracking_error = track
    d.link_margin = margin
    d.status = 0


# --- the step ------------------------------------------------------------------------------------
@njit
def controller_step(x_u_in, x_v_in, tab, anchors, rover_route, params, state, out) -> int:
    """One step of the proposed controller into ``out[0]``; returns a status (0: ok, see
    :data:`mjlos.core.diagnostics.STATUS`). ``state[0]`` is read and, on success, updated.
    ``rover_route (K, 3)`` is the rover's route (:mod:`mjlos.core.route`; used when ``p.route``
    and K >= 2)."""
    p, s, d = params[0], state[0], out[0]
    x_u, x_v, status = step_positions(x_u_in, x_v_in)
    if status:
        return status
    goal_v = (p.goal_v[0], p.goal_v[1], p.goal_v[2])
    heading = rover_heading(x_v, goal_v, rover_route, p, s)
    n = tab.shape[1]
    clr = np.empty((p.n_samples, n))  # the LOS samples' clearances, scratch for the step
    los = assess(x_u, x_v, tab, p, clr, np.empty(n), np.empty(n))
    link = _link(los, p, s)
    track = tracking_error(x_u, s, p)
    margin = p.los_margin + p.track_margin * track  # a UAV that lags keeps a wider berth
    scouting = _scout(x_u, x_v, heading, link.recovering, margin, rover_route, tab, p, s)
    goal = _uav_goal(x_v, heading.t_hat, scouting.vp, p, s)
    stuck_time, escape = uav_escape(x_u, goal.g_u, tab, p, s)
    field = _uav_field(x_u, x_v, heading.t_hat, escape, goal.d_set, link.blocked, los, tab, p, s)
    pace = _pace(x_u, goal.g_u, link, scouting, los.sigma_blk, margin, p)
    f_v = scale(nominal_field(x_v, heading.aim, p.mu_v, p.cruise_v), pace.keep * pace.leash)
    frames = _frames(x_u, x_v, goal.g_u, heading.t_hat, p, s)
    cmd = _modulated(x_u, x_v, field.f_u, f_v, los.phi_bar, frames, link.blocked, tab, anchors,
                     p, s, clr)  # fmt: skip
    if not (finite(cmd.v_u) and finite(cmd.v_v)):
        return 3
    carry(s, x_u, heading, link, scouting.vp, goal, stuck_time, escape, frames, cmd, track, p)
    report(d, x_u, x_v, heading.t_hat, los, link, goal, field, f_v, pace, frames, cmd,
           scouting.vp, track, margin, p)  # fmt: skip
    return 0
