"""The controller step, compiled: the equations of :mod:`mjlos.core.fields`, :mod:`mjlos.core.los`,
:mod:`mjlos.core.modulation` and :mod:`mjlos.core.avoidance`, composed in the order of Algorithm 1.

Arguments cross the compiled boundary as typed arrays: the positions ``(3,)``, the cylinder
table (:func:`mjlos.core.los.controller_table`), the anchor table (:func:`mjlos.core.modulation.anchor_table`)
and one-element records of :data:`mjlos.core.params.PARAMS`, :data:`STATE` and
:data:`mjlos.core.diagnostics.DIAGNOSTICS`.
"""

from __future__ import annotations

import math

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
from mjlos.core.los import assess, phi_pred_cv
from mjlos.core.modulation import (
    eigenvalues,
    modulate,
    modulation_matrix_into,
    uav_basis,
    ugv_basis,
)
from mjlos.core.route import plan_path, route_carrot, route_clear, segment_gap
from mjlos.core.vec3 import add, dot, finite, norm, put, scale, sub
from mjlos.core.viewpoint import choose_viewpoint, link_clearance, near_table, predict_rover, spot

__all__ = [
    "DETOUR_POINTS",
    "STATE",
    "controller_step",
    "keep_detour",
    "put_commands_and_los",
    "uav_detour",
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


@njit
def _put_basis(arr, e1, e2, e3) -> None:
    for r in range(3):
        arr[r, 0], arr[r, 1], arr[r, 2] = e1[r], e2[r], e3[r]


@njit
def put_commands_and_los(d, v_u, v_v, f_u, f_v, g_u, los) -> None:
    """The fields every policy's record shares: the commands, the fields they came from, the
    UAV goal and the LOS assessment of the state (a :class:`mjlos.core.los.LOSValues`)."""
    put(d.v_u, v_u)
    put(d.v_v, v_v)
    put(d.f_u, f_u)
    put(d.f_v, f_v)
    put(d.goal_u, g_u)
    d.phi_los = los.phi_los
    d.phi_bar = los.phi_bar
    d.delta_los_min = los.delta_los_min
    d.sigma_blk = los.sigma_blk
    d.d_min_u = los.d_min_u
    d.d_min_v = los.d_min_v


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


@njit
def _stuck(x_u, g_u, s, p):
    """``(stuck_time, detour)``: the UAV makes no headway (its last command gains less than
    ``detour_speed`` towards a goal more than ``detour_far`` away) for ``detour_after`` s, or
    is detouring already."""
    if not p.detour:
        return 0.0, False
    d = sub(g_u, x_u)
    dist = norm(d)
    headway = dot((s.v_u[0], s.v_u[1], s.v_u[2]), d) / dist if dist > 0.0 else 0.0
    stuck = s.v_set and dist > p.detour_far and headway < p.detour_speed
    t = s.stuck_time + p.dt if stuck else 0.0
    return t, s.detour or t >= p.detour_after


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
def uav_detour(x_u, g_u, tab, p, s):
    """``(aim, detouring, path, segment, fresh)``: while the straight way from ``x_u`` to ``g_u`` meets a
    cylinder at the UAV's height, a point ``detour_lookahead`` along a path round them at that
    height: last step's while it serves (:func:`_kept_detour`), else one planned by
    :func:`mjlos.core.route.plan_path` on a window ``detour_border`` around both (``fresh``). ``path``
    is empty when there is none."""
    none = np.empty((0, 3))
    lo = min(x_u[2], g_u[2]) - p.inflate_u
    hi = max(x_u[2], g_u[2]) + p.inflate_u
    if segment_gap(x_u, g_u, tab, p.inflate_u, lo, hi) > 0.0:
        return g_u, False, none, 0, False  # the way is clear: the field and modulation take it on
    fresh = not _kept_detour(x_u, g_u, tab, lo, hi, p, s)
    if not fresh:
        path, first = s.detour_path[: s.detour_len].copy(), s.detour_seg
    else:
        a = np.array([x_u[0], x_u[1], 0.0])
        b = np.array([g_u[0], g_u[1], 0.0])
        path, first = none, 0
        m = p.detour_border
        for _ in range(3):  # a wall longer than the window: a window three times larger
            bounds = np.array([min(a[0], b[0]) - m, max(a[0], b[0]) + m,
                               min(a[1], b[1]) - m, max(a[1], b[1]) + m])  # fmt: skip
            res = p.route_resolution
            path = plan_path(tab, a, b, p.inflate_u, lo, hi, bounds, res, 1.0, 2.0, 0.0)
            if path.shape[0] >= 2:
                break
            m *= 3.0
        if path.shape[0] < 2:
            return g_u, False, none, 0, False  # walled in at this height: leave it to the field
    c, seg, _ = route_carrot(path, x_u, first, p.detour_lookahead)
    return (c[0], c[1], g_u[2]), True, path, seg, fresh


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


@njit
def _commands(x_u, x_v, f_u, f_v, lam, basis_u, basis_v, tab, p, s, accel_limit):
    """``(v_u, relaxed, v_v)``: the fields modulated by the eigenvalues ``lam`` on the bases
    (eqs. 30–31), then by the obstacles (spec §7.1), saturated, and the UAV's made safe and shaped
    (:func:`~mjlos.core.avoidance.shape_command`: the barrier, the approach allowance, the bounds on
    its acceleration and jerk; ``relaxed`` says which bound gave way to safety, if any)."""
    e_u1, e_u2, e_u3 = basis_u
    e_v1, e_v2, e_v3 = basis_v
    v_u = modulate(e_u1, e_u2, e_u3, lam[0], lam[1], lam[2], f_u)  # eqs. 30-31
    v_v = modulate(e_v1, e_v2, e_v3, lam[3], lam[4], 1.0, f_v)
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
        return v_u, 0, v_v
    if accel_limit > 0.0 and s.v_set:
        prev = (s.v_u[0], s.v_u[1], s.v_u[2])
        a_prev = (s.a_u[0], s.a_u[1], s.a_u[2])
        if p.jerk_limit_u > 0.0:  # braking waits for the acceleration to turn round
            lag += accel_limit / p.jerk_limit_u
        v_u, relaxed = shape_command(
            x_u, prev, a_prev, v_u, tab, p.inflate_u, rate, p.dt, 0.0, p.v_max_u, acc, lag,
            accel_limit, p.jerk_limit_u,
        )  # fmt: skip
        return v_u, relaxed, rover_avoidance(x_v, v_v, tab, p, p.dt)
    if rate > 0.0:
        v_u = barrier_filter(
            x_u, v_u, tab, p.inflate_u, rate, p.dt, False, 0.0, p.v_max_u, acc, lag
        )
    return v_u, 0, rover_avoidance(x_v, v_v, tab, p, p.dt)


@njit
def controller_step(x_u_in, x_v_in, tab, anchors, route, params, state, out) -> int:
    """One step of the proposed controller into ``out[0]``; returns a status (0: ok, see
    :data:`mjlos.core.diagnostics.STATUS`). ``state[0]`` is read and, on success, updated.
    ``route (K, 3)`` is the rover's (:mod:`mjlos.core.route`; used when ``p.route`` and K >= 2)."""
    p = params[0]
    s = state[0]
    d = out[0]
    x_u = (x_u_in[0], x_u_in[1], x_u_in[2])
    x_v = (x_v_in[0], x_v_in[1], 0.0)  # the UGV lives on z = 0
    if not (finite(x_u) and finite(x_v)):
        return 1
    if x_u[0] == x_v[0] and x_u[1] == x_v[1] and x_u[2] == x_v[2]:
        return 2
    goal_u = (p.goal_u[0], p.goal_u[1], p.goal_u[2])
    goal_v = (p.goal_v[0], p.goal_v[1], p.goal_v[2])
    aim, ahead, seg = goal_v, goal_v, s.route_seg
    if p.route and route.shape[0] >= 2:  # spec §7.7: along the route, not straight at the goal
        aim, seg, _ = route_carrot(route, x_v, s.route_seg, p.route_lookahead)
        # the heading: towards where the rover will be a lead on, so the UAV scouts its way
        ahead, _, _ = route_carrot(route, x_v, seg, max(p.lead, p.route_lookahead))
    t_hat = ugv_forward(x_v, ahead)  # eq. 3 (towards the route a lead on)
    n = tab.shape[1]
    clr = np.empty((p.n_samples, n))
    delta_min = np.empty(n)
    los = assess(x_u, x_v, tab, p, clr, delta_min, np.empty(n))  # eqs. 10-24, 36
    blocked = los.sigma_blk > 0.0 and p.recovery  # (recovery off: a blocked link is ignored)
    blocked_time = s.blocked_time + p.dt if blocked else 0.0
    clear_time = 0.0 if blocked else s.clear_time + p.dt
    recovering = clear_time < p.recover_time  # recovery lasts a while after LOS is back

    v_prev = (s.v_v[0], s.v_v[1], 0.0)
    track = tracking_error(x_u, s, p)
    margin = p.los_margin + p.track_margin * track  # a UAV that lags keeps a wider berth
    vp = (0.0, 0.0, p.altitude, (0, 0, 0), True, math.inf, 0)  # a, b, z, index, ok, clr, tried
    path = np.empty((p.predict_steps, 3))
    near = tab
    goal_offset = (0.0, 0.0, 0.0)
    if p.fixed_uav_goal:
        g_u = goal_u
        d_set = p.d_d
    else:
        remaining = math.sqrt((goal_v[0] - x_v[0]) ** 2 + (goal_v[1] - x_v[1]) ** 2)
        lead = min(p.lead, remaining)  # never past the rover's goal
        if p.search:
            ahead = p.predict_steps * p.predict_dt * p.v_max_v
            reach = math.hypot(lead, p.search_lateral * p.lateral_step) + ahead
            near = near_table(x_v, tab, reach + p.inflate_u + margin)
            predict_rover(x_v, goal_v, near, route, seg, p, path)
            current = (s.vp_index[0], s.vp_index[1], s.vp_index[2], s.vp_valid)
            x_from = committed_position(x_u, s, p)
            vp = choose_viewpoint(
                x_from, x_v, path, t_hat, lead, recovering, current, p, near, margin
            )
        else:
            vp = (lead, 0.0, p.altitude, (0, 0, 0), True, math.inf, 0)
        g = spot(x_v, t_hat, vp[0], vp[1], vp[2])
        if s.goal_set and p.goal_slew > 0.0:
            # the goal's offset from the rover moves at most goal_slew: a new spot is reached
            # along a ramp, not by a jump the quadrotor could not follow
            off = (s.goal_offset[0], s.goal_offset[1], s.goal_offset[2])
            step = sub(sub(g, x_v), off)
            k = min(1.0, p.goal_slew * p.dt / max(norm(step), 1e-12))
            g = add(x_v, add(off, scale(step, k)))
        goal_offset = sub(g, x_v)
        h = handover_weight(x_v, goal_v, p.handover_radius)
        g_u = add(scale(g, 1.0 - h), scale(goal_u, h))
        d_set = norm(sub(g_u, x_v))  # the setpoint follows the goal, so the two never fight

    # the UAV's escape from a local minimum (spec §7.7): stuck on its way to the goal behind
    # touching cylinders, it follows a path planned round them at its altitude
    stuck_time, detour = _stuck(x_u, g_u, s, p)
    aim_u, detour_path, detour_seg, fresh = g_u, np.empty((0, 3)), 0, False
    if detour:
        aim_u, detour, detour_path, detour_seg, fresh = uav_detour(x_u, g_u, tab, p, s)

    # eqs. 1, 4-7: the UAV field; in a hurry (v_max) while the link is blocked or detouring
    f_u = nominal_field(x_u, aim_u, p.mu_u, p.v_max_u if blocked or detour else p.cruise_u)
    if p.feedforward:
        f_u = add(f_u, v_prev)  # its goal moves with the rover
    push, sigma_f = ahead_push(x_u, x_v, t_hat)  # eqs. 4-6
    f_dist, e_d = distance_term(x_u, x_v, d_set, p.k_d)  # spec §7.2
    if not detour:
        f_u = add(add(f_u, push), f_dist)  # eq. 7
    if p.recovery_push:  # eqs. 25-28
        f_rec, _ = recovery_terms(delta_min, los.x_c, tab, los.sigma_blk, p.kappa, p.mu_u, p.eps_n)
        f_u = add(f_u, f_rec)
    # eq. 29 brakes the rover while the UAV can fix the link (a feasible spot exists), at most
    # brake_timeout in a row; the leash slows it while the UAV lags its goal
    keep = 1.0
    if blocked and vp[4] and blocked_time <= p.brake_timeout:
        keep = brake_keep(p.kappa * los.sigma_blk)
    lag = math.sqrt((x_u[0] - g_u[0]) ** 2 + (x_u[1] - g_u[1]) ** 2)
    leash = min(1.0, max(p.leash_min, 1.0 - (lag - p.leash_free) / max(p.leash_span, 1e-9)))
    if p.pace_steps > 0 and p.search:
        # the rover's pace: slower while the UAV, where it is, would not see it on its path
        q = min(p.pace_steps, p.predict_steps) - 1
        x_next = (path[q, 0], path[q, 1], 0.0)
        c = link_clearance(x_u, x_next, near, margin)
        leash = min(leash, max(p.leash_min, min(1.0, c / margin)))
    f_v = scale(nominal_field(x_v, aim, p.mu_v, p.cruise_v), keep * leash)

    if p.los_modulation:
        lam = eigenvalues(los.phi_bar, anchors, p.eta, p.delta_lambda)  # eqs. 37-38
    else:  # the ablation without LOS modulation: M = I
        lam = (1.0, 1.0, 1.0, 1.0, 1.0)
    e_u1, e_u2, e_u3, fb_u = uav_basis(x_u, x_v, g_u, s.fallback_u, p.delta_in, p.delta_out)
    e_v1, e_v2, e_v3, fb_v = ugv_basis(x_u, x_v, t_hat, s.fallback_v, p.delta_in, p.delta_out)
    basis_u, basis_v = (e_u1, e_u2, e_u3), (e_v1, e_v2, e_v3)
    # the UAV's commands change by at most accel_limit_u, recovery_accel_u while the link is blocked
    accel_limit = max(p.accel_limit_u, p.recovery_accel_u) if blocked else p.accel_limit_u
    v_u, relaxed, v_v = _commands(x_u, x_v, f_u, f_v, lam, basis_u, basis_v, tab, p, s, accel_limit)
    if p.predicted_phi and p.los_modulation:
        # Section 3.4: the eigenvalues follow Φ̄_pred of the command they first gave
        phi_p = phi_pred_cv(x_u, v_u, x_v, v_v, tab, p, clr, delta_min, np.empty(n))
        lam = eigenvalues(phi_p, anchors, p.eta, p.delta_lambda)
        v_u, relaxed, v_v = _commands(
            x_u, x_v, f_u, f_v, lam, basis_u, basis_v, tab, p, s, accel_limit
        )
    if not (finite(v_u) and finite(v_v)):
        return 3

    s.route_seg = seg
    s.stuck_time = stuck_time
    s.detour = detour
    keep_detour(s, detour_path, detour_seg, g_u, fresh)
    s.fallback_u = fb_u
    s.fallback_v = fb_v
    s.vp_valid = vp[4] and not p.fixed_uav_goal
    s.vp_index[0], s.vp_index[1], s.vp_index[2] = vp[3]
    s.blocked_time = blocked_time
    s.clear_time = clear_time
    put(s.goal_offset, goal_offset)
    s.goal_set = not p.fixed_uav_goal
    put(s.v_v, v_v)
    if s.v_set:
        last = (s.v_u[0], s.v_u[1], s.v_u[2])
        put(s.a_u, scale(sub(v_u, last), 1.0 / p.dt))
        lag = _lag(p)  # the model's velocity after the last command's step
        put(
            s.v_model_u,
            add(last, scale(sub((s.v_model_u[0], s.v_model_u[1], s.v_model_u[2]), last), lag)),
        )
    put(s.v_u, v_u)
    s.v_set = True
    s.x_set = True
    put(s.x_u, x_u)
    s.track_u = track
    e_u = sub(x_u, g_u)
    e_v = sub(x_v, goal_v)
    d.lyapunov = 0.5 * (
        dot(e_u, e_u) + dot(e_v, e_v) + p.k_l * e_d * e_d + p.k_o * los.sigma_blk**2
    )  # eq. 43
    put_commands_and_los(d, v_u, v_v, f_u, f_v, g_u, los)
    d.rho = 1.0 - keep
    d.leash = leash
    d.sigma_f = sigma_f
    d.lead = ahead_score(x_u, x_v, t_hat)
    d.e_d = e_d
    put(d.eig_u, (lam[0], lam[1], lam[2]))
    put(d.eig_v, (lam[3], lam[4], 1.0))
    _put_basis(d.basis_u, e_u1, e_u2, e_u3)
    _put_basis(d.basis_v, e_v1, e_v2, e_v3)
    modulation_matrix_into(e_u1, e_u2, e_u3, lam[0], lam[1], lam[2], d.m_u)
    modulation_matrix_into(e_v1, e_v2, e_v3, lam[3], lam[4], 1.0, d.m_v)
    d.fallback_u = fb_u
    d.fallback_v = fb_v
    put(d.viewpoint, (vp[0], vp[1], vp[2]))
    d.vp_feasible = vp[4]
    d.vp_clearance = vp[5]
    d.vp_candidates = vp[6]
    d.blocked_time = blocked_time
    d.command_relaxed = relaxed
    d.tracking_error = track
    d.link_margin = margin
    d.status = 0
    return 0
