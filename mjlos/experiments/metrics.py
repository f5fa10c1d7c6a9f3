"""Episode metrics (spec §8 and the forward-reconnaissance measures), judged by exact geometry.

Everything is computed from the trajectory's positions against the true cylinders, so a metric
never depends on what a policy chose to report.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from mjlos.core.geometry import (
    Cylinders,
    planar_signed_distance,
    segment_intersects,
    signed_distance,
)
from mjlos.core.visibility import arc_lengths

__all__ = [
    "STALL_SECONDS",
    "STALL_SPEED",
    "angular_deviation",
    "derived_columns",
    "episode_metrics",
    "failure_cause",
    "hull_collisions",
    "lead_along_heading",
    "los_clear",
    "los_recovery",
    "obstacle_sets",
    "path_length",
    "route_lead",
    "rover_step_collisions",
    "smoothness_deg",
    "stall_windows",
    "step_collisions",
    "turning_points",
]

STALL_SPEED = 0.1  # m/s: both vehicles slower than this ...
STALL_SECONDS = 5.0  # ... for this long, away from their goals, is a stall (a deadlock)


def path_length(x: np.ndarray) -> float:
    """Σ ‖x_{k+1} − x_k‖, ``(T, 3) -> m``."""
    return float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)))


def smoothness_deg(x: np.ndarray, min_step: float = 1e-6) -> float:
    """Mean turning angle between consecutive displacements, degrees (spec §8).

    Displacements shorter than ``min_step`` m (standing still) are skipped.
    """
    d = np.diff(x, axis=0)
    n = np.linalg.norm(d, axis=1)
    d = d[n > min_step] / n[n > min_step, None]
    if len(d) < 2:
        return 0.0
    c = np.clip(np.sum(d[1:] * d[:-1], axis=1), -1.0, 1.0)
    return float(np.degrees(np.mean(np.arccos(c))))


def los_clear(x_u: np.ndarray, x_v: np.ndarray, obstacles: Cylinders) -> np.ndarray:
    """Exact LOS per row: the segment meets no (true, uninflated) cylinder. ``(T,) bool``."""
    return ~segment_intersects(x_u, x_v, obstacles).any(axis=-1)


def step_collisions(x: np.ndarray, obstacles: Cylinders, radius: float = 0.0) -> np.ndarray:
    """Per step, does the straight move ``x_k → x_{k+1}`` bring the UAV's hull (a ball of
    ``radius`` around ``x``) into a true cylinder? ``(T−1,) bool``. The whole swept segment is
    tested, so a step that tunnels through a thin obstacle counts."""
    return segment_intersects(x[:-1], x[1:], obstacles, radius, radius).any(axis=-1)


def rover_step_collisions(
    x: np.ndarray, obstacles: Cylinders, radius: float = 0.0, height: float = 0.0
) -> np.ndarray:
    """:func:`step_collisions` for the rover, whose hull is an upright cylinder of ``radius`` and
    ``height`` standing on its ground point: the swept segment at half height, the cylinders
    grown by ``radius`` sideways and ``height/2`` up and down. ``(T−1,) bool``."""
    mid = x * [1.0, 1.0, 0.0] + [0.0, 0.0, 0.5 * height]
    return segment_intersects(mid[:-1], mid[1:], obstacles, radius, 0.5 * height).any(axis=-1)


def lead_along_heading(x_u: np.ndarray, x_v: np.ndarray, goal_v: np.ndarray) -> np.ndarray:
    """The UAV's horizontal lead ``s_f = t̂_v · P(x_u − x_v)`` per row (eq. 4), ``t̂_v`` the UGV's
    heading towards its goal (eq. 3)."""
    h = np.asarray(goal_v)[:2] - x_v[:, :2]
    n = np.linalg.norm(h, axis=1)
    t = np.where(n[:, None] > 0, h / np.where(n > 0, n, 1.0)[:, None], [1.0, 0.0])
    return np.sum(t * (x_u[:, :2] - x_v[:, :2]), axis=1)


def stall_windows(x_u, x_v, away: np.ndarray, dt: float) -> list[tuple[int, int]]:
    """``[(first, last)]`` step ranges where both vehicles move slower than :data:`STALL_SPEED`
    for at least :data:`STALL_SECONDS` while ``away`` (not both at their goals)."""
    if len(x_u) < 2:
        return []
    su = np.linalg.norm(np.diff(x_u, axis=0), axis=1) / dt
    sv = np.linalg.norm(np.diff(x_v, axis=0), axis=1) / dt
    slow = (su < STALL_SPEED) & (sv < STALL_SPEED) & away[:-1]
    need = max(1, round(STALL_SECONDS / dt))
    out, start = [], None
    for k, s in enumerate(np.append(slow, False)):
        if s and start is None:
            start = k
        elif not s and start is not None:
            if k - start >= need:
                out.append((start, k))
            start = None
    return out


def obstacle_sets(world, t: np.ndarray) -> list[tuple[int, int, Cylinders]]:
    """``[(a, b, cylinders)]``: the rows ``a <= k < b`` of the times ``t`` that saw the same
    obstacle set (one entry unless obstacles appear or move, :meth:`World.obstacles_at`)."""
    if not world.dynamic:
        return [(0, len(t), world.obstacles)]
    out: list = []
    prev = None
    for k, tk in enumerate(t):
        c = world.obstacles_at(float(tk))
        key = (c.centers.tobytes(), c.radii.tobytes())
        if key != prev:
            out.append([k, k + 1, c])
            prev = key
        else:
            out[-1][1] = k + 1
    return [tuple(g) for g in out]


def _per_row(sets, n: int, fn, fill) -> np.ndarray:
    """``fn(rows, cylinders)`` over each set's rows, assembled into ``(n,)``."""
    out = np.full(n, fill)
    for a, b, c in sets:
        out[a:b] = fn(slice(a, b), c) if len(c) else fill
    return out


def _per_step(sets, n: int, fn) -> np.ndarray:
    """``fn(rows, cylinders) -> (len(rows) − 1,) bool`` for the steps ``k → k+1``, a step
    counting if it meets the set of either end. ``(n − 1,)``."""
    out = np.zeros(max(n - 1, 0), dtype=bool)
    for a, b, c in sets:
        lo, hi = max(a - 1, 0), min(b, n - 1)
        if hi > lo and len(c):
            out[lo:hi] |= fn(slice(lo, hi + 1), c)
    return out


def derived_columns(traj, world, height_v: float = 0.0) -> dict[str, np.ndarray]:
    """Per-row columns judged by exact geometry: ``los_exact``, ``clearance_u``, ``clearance_v``
    (signed distance of each vehicle to the nearest true cylinder, the rover's horizontal to
    those based below its height ``height_v``) and ``lead`` (eq. 4 from the positions), each
    against the obstacles present at the row's time."""
    x_u = traj.x_u
    x_v = traj.x_v * [1.0, 1.0, 0.0]
    n = len(traj.t)
    sets = obstacle_sets(world, traj.t)

    def clear_u(r, c):
        return signed_distance(x_u[r], c).min(axis=-1)

    def clear_v(r, c):
        return planar_signed_distance(x_v[r], c, 0.0, height_v).min(axis=-1)

    return {
        "los_exact": _per_row(sets, n, lambda r, c: los_clear(x_u[r], x_v[r], c), True),
        "clearance_u": _per_row(sets, n, clear_u, np.inf),
        "clearance_v": _per_row(sets, n, clear_v, np.inf),
        "lead": lead_along_heading(x_u, x_v, world.goal_v),
    }


def hull_collisions(traj, world, radius_u: float, radius_v: float, height_v: float):
    """Per step, whether each vehicle's hull met a cylinder present then:
    ``(uav (T−1,), ugv (T−1,))`` (:func:`step_collisions`, :func:`rover_step_collisions`)."""
    x_v = traj.x_v * [1.0, 1.0, 0.0]
    n = len(traj.t)
    sets = obstacle_sets(world, traj.t)
    col_u = _per_step(sets, n, lambda r, c: step_collisions(traj.x_u[r], c, radius_u))
    col_v = _per_step(sets, n, lambda r, c: rover_step_collisions(x_v[r], c, radius_v, height_v))
    return col_u, col_v


def episode_metrics(
    traj,
    world,
    target_lead: float = 0.0,
    radius_u: float = 0.0,
    radius_v: float = 0.0,
    goal_tol: float = 1.0,
    eps_los: float = 1e-3,
    height_v: float = 0.0,
) -> dict:
    """Every metric of one episode as a JSON-ready dict (units in the key names).

    Collisions and clearances are measured from the vehicles' hulls (a ball of ``radius_u``; an
    upright cylinder of ``radius_v`` and ``height_v``, :func:`rover_step_collisions`). The lead
    metrics cover the cruise: the steps where the rover is farther than ``target_lead`` from its
    goal (beyond that the UAV, waiting above the final goal, cannot
    lead by the target). ``stalled``: both vehicles below 0.1 m/s for 5 s or more while not both
    at their goals.
    """
    steps = traj.steps
    x_v = traj.x_v * [1.0, 1.0, 0.0]
    cols = derived_columns(traj, world, height_v)
    l_u, l_v = path_length(traj.x_u), path_length(x_v)
    ct = traj.diagnostics["compute_time"]
    ct = ct[:-1] if steps > 0 else ct
    t_exec = float(np.sum(ct))
    col_u, col_v = hull_collisions(traj, world, radius_u, radius_v, height_v)
    los = cols["los_exact"]
    length = l_u + l_v
    dist_v = np.linalg.norm(world.goal_v[:2] - x_v[:, :2], axis=1)
    cruise = dist_v > max(target_lead, goal_tol)
    lead = cols["lead"][cruise] if cruise.any() else cols["lead"]
    away = (np.linalg.norm(traj.x_u - world.goal_u, axis=1) > goal_tol) | (dist_v > goal_tol)
    stalls = stall_windows(traj.x_u, x_v, away, traj.dt)
    lost_runs = _runs(~los)
    d = traj.diagnostics
    cmd = command_profile(traj.v_u, traj.dt)
    cmd_v = command_profile(traj.v_v, traj.dt)
    trk_u = tracking_errors(traj.v_u, traj.extras.get("uav_velocity"), cruise)
    trk_v = tracking_errors(traj.v_v, traj.extras.get("rover_velocity"), cruise)
    return {
        "steps": int(steps),
        "reached": bool(traj.reached),
        "collisions": int(np.sum(col_u) + np.sum(col_v)),
        "collisions_uav": int(np.sum(col_u)),
        "collisions_ugv": int(np.sum(col_v)),
        "los_fraction_exact": float(np.mean(los)),
        "los_fraction_analytic": float(np.mean(d["delta_los_min"] >= eps_los)),
        "los_lost_steps_exact": int(np.sum(~los)),
        "los_lost_longest_s": float(max(lost_runs, default=0) * traj.dt),
        "path_length_m": length,
        "path_length_m_uav": l_u,
        "path_length_m_ugv": l_v,
        "smoothness_deg_uav": smoothness_deg(traj.x_u),
        "smoothness_deg_ugv": smoothness_deg(x_v),
        "accel_max_m_s2_uav": cmd["accel_max"],
        "jerk_m_s3_uav_median": cmd["jerk_median"],
        "jerk_m_s3_uav_p95": cmd["jerk_p95"],
        "jerk_m_s3_uav_max": cmd["jerk_max"],
        "accel_max_m_s2_ugv": cmd_v["accel_max"],
        "jerk_m_s3_ugv_p95": cmd_v["jerk_p95"],
        "bounds_relaxed_steps_jerk": int(np.sum(d["command_relaxed"][:-1] == 1)),
        "bounds_relaxed_steps_accel": int(np.sum(d["command_relaxed"][:-1] == 2)),
        "tracking_error_m_s_uav": trk_u["median"],
        "tracking_error_m_s_uav_p95": trk_u["p95"],
        "tracking_error_m_s_ugv": trk_v["median"],
        "exec_time_s": t_exec,
        "step_time_ms_mean": float(1e3 * np.mean(ct)),
        "step_time_ms_p95": float(1e3 * np.percentile(ct, 95)),
        "cost_per_meter_ms_per_m": 1e3 * t_exec / length if length > 0 else None,
        "min_clearance_m_uav": float(np.min(cols["clearance_u"])) - radius_u,
        "min_clearance_m_ugv": float(np.min(cols["clearance_v"])) - radius_v,
        "phi_bar_mean": float(np.mean(d["phi_bar"])),
        "phi_bar_max": float(np.max(d["phi_bar"])),
        "blocked_steps_sigma": int(np.sum(d["sigma_blk"] > 0)),
        "target_lead_m": float(target_lead),
        "lead_m_median": float(np.median(lead)),
        "lead_m_p10": float(np.percentile(lead, 10)),
        "lead_fraction_half": float(np.mean(lead >= 0.5 * target_lead)),
        **_route_lead(traj, world, cruise, target_lead),
        **dict(zip(("los_recovery_s", "los_recovered"), los_recovery(traj.t, los, world))),
        "stalled": bool(stalls),
        "stall_longest_s": float(max((b - a for a, b in stalls), default=0) * traj.dt),
    }


def route_lead(world, x_u: np.ndarray, x_v: np.ndarray) -> np.ndarray:
    """The UAV's lead along the route ``(T,)`` [m]: the arc length of its nearest point on the
    world's centreline less the rover's. In a canyon the lead metric of eq. 4 (the projection on
    the heading to the goal) says little: the route doubles back."""
    line = np.asarray(world.meta["centerline"], dtype=float)
    arc = arc_lengths(line)
    seg = np.diff(line, axis=0)
    length2 = np.einsum("ij,ij->i", seg, seg)

    def along(p: np.ndarray) -> np.ndarray:
        w = p[:, None, :2] - line[None, :-1]
        t = np.clip(np.einsum("tkj,kj->tk", w, seg) / length2, 0.0, 1.0)
        q = line[None, :-1] + t[..., None] * seg[None]
        k = np.argmin(np.hypot(*(p[:, None, :2] - q).transpose(2, 0, 1)), axis=1)
        rows = np.arange(len(p))
        return arc[k] + t[rows, k] * np.sqrt(length2[k])

    return along(np.asarray(x_u, dtype=float)) - along(np.asarray(x_v, dtype=float))


def _route_lead(traj, world, cruise: np.ndarray, target_lead: float) -> dict:
    """Where the world has a route centreline (a canyon): the lead along it over the cruise,
    median, and the share of steps within 10 % of the target (:func:`route_lead`); else None."""
    if "centerline" not in world.meta:
        return {"route_lead_m_median": None, "route_lead_fraction": None}
    lead = route_lead(world, traj.x_u, traj.x_v)
    lead = lead[cruise] if cruise.any() else lead
    return {"route_lead_m_median": float(np.median(lead)),
            "route_lead_fraction": float(np.mean(lead >= 0.9 * target_lead))}  # fmt: skip


def command_profile(v: np.ndarray, dt: float) -> dict:
    """How a command sequence ``v (T, 3)`` changes (issue 22): its largest acceleration (from
    rest before the first row) and its jerk, median, P95 and largest, over the steps [m/s², m/s³];
    the commands of the last row, which no step follows, left out."""
    v = np.asarray(v, dtype=float)[:-1] if len(v) > 1 else np.asarray(v, dtype=float)
    acc = np.diff(np.vstack([np.zeros((1, 3)), v]), axis=0) / dt
    jerk = np.linalg.norm(np.diff(acc, axis=0), axis=1) / dt if len(acc) > 1 else np.zeros(1)
    return {
        "accel_max": float(np.max(np.linalg.norm(acc, axis=1))) if len(acc) else 0.0,
        "jerk_median": float(np.median(jerk)),
        "jerk_p95": float(np.percentile(jerk, 95)),
        "jerk_max": float(np.max(jerk)),
    }


def tracking_errors(commands: np.ndarray, realised: np.ndarray | None, cruise: np.ndarray) -> dict:
    """How far a vehicle's velocity at the end of each control step missed the command of that
    step, ``‖v(t_{k+1}) − v_cmd(k)‖`` [m/s], over the cruise rows (issue 15): median, P95.
    ``realised`` None (the kinematic rollout, which follows exactly): 0."""
    if realised is None or len(commands) < 2:
        return {"median": 0.0, "p95": 0.0}
    e = np.linalg.norm(np.asarray(realised)[1:] - np.asarray(commands)[:-1], axis=1)
    sel = e[cruise[1:]] if cruise[1:].any() else e
    return {"median": float(np.median(sel)), "p95": float(np.percentile(sel, 95))}


def los_recovery(t: np.ndarray, los: np.ndarray, world) -> tuple[float | None, bool | None]:
    """``(seconds, recovered)``: the longest time from an event that blocks the link (a blocked
    start; an obstacle appearing, if the link is blocked once it is there) to the first row with
    exact LOS [s], and whether LOS came back after every such event; ``(None, None)`` without
    one. When it never came back the time runs to the episode's last row (a lower bound, finite:
    a journal row keeps it) and ``recovered`` is False."""
    events = [0.0] if not los[0] else []
    events += [m.appear for m in world.motions if m.appear > 0.0]
    worst, recovered = None, None
    for e in events:
        after = np.flatnonzero(t >= e - 1e-9)
        if not len(after) or los[after[0]]:
            continue  # it did not block the link
        back = after[los[after]]
        took = float(t[back[0]] - e) if len(back) else float(t[-1] - e)
        worst = took if worst is None else max(worst, took)
        recovered = bool(len(back)) and recovered is not False
    return worst, recovered


def _runs(mask: np.ndarray) -> list[int]:
    """Lengths of the runs of True in ``mask``."""
    runs, n = [], 0
    for v in mask:
        if v:
            n += 1
        elif n:
            runs.append(n)
            n = 0
    if n:
        runs.append(n)
    return runs


def failure_cause(
    traj, world, metrics: dict, radius_u: float = 0.0, radius_v: float = 0.0, height_v: float = 0.0,
    goal_tol: float = 1.0,
) -> str:  # fmt: skip
    """A one-line cause for an episode that collided, stalled or missed a goal ('' if fine);
    ``goal_tol`` [m] as :func:`episode_metrics` took it."""
    causes = []
    x_v = traj.x_v * [1.0, 1.0, 0.0]
    if metrics["collisions"]:
        for who, x, hits in zip(
            ("UAV", "UGV"),
            (traj.x_u, x_v),
            hull_collisions(traj, world, radius_u, radius_v, height_v),
        ):
            if hits.any():
                k = int(np.argmax(hits))
                c = world.obstacles_at(float(traj.t[k + 1]))
                d = (
                    planar_signed_distance(x[k + 1], c)
                    if who == "UGV"
                    else signed_distance(x[k + 1], c)
                )
                i = int(np.argmin(d))
                causes.append(
                    f"{who} entered the cylinder at {np.round(c.centers[i][:2], 1).tolist()} "
                    f"(r = {c.radii[i]:.1f} m) at step {k} (x = {np.round(x[k], 1).tolist()})"
                )
    dist_v = np.linalg.norm(world.goal_v[:2] - x_v[:, :2], axis=1)
    away = (np.linalg.norm(traj.x_u - world.goal_u, axis=1) > goal_tol) | (dist_v > goal_tol)
    for a, b in stall_windows(traj.x_u, x_v, away, traj.dt)[:1]:
        obs = world.obstacles_at(float(traj.t[a]))
        los = "clear" if los_clear(traj.x_u[a : a + 1], x_v[a : a + 1], obs)[0] else "blocked"
        causes.append(
            f"deadlock: both vehicles below {STALL_SPEED} m/s for {(b - a) * traj.dt:.1f} s from "
            f"step {a} (UAV at {np.round(traj.x_u[a], 1).tolist()}, UGV at "
            f"{np.round(x_v[a], 1).tolist()}, LOS {los})"
        )
    obs = world.obstacles_at(float(traj.t[-1]))
    if not metrics["reached"]:
        for who, x, g, planar in (
            ("UAV", traj.x_u, world.goal_u, False),
            ("UGV", x_v, world.goal_v, True),
        ):
            dist = float(np.linalg.norm(x[-1] - g))
            if dist <= goal_tol:
                continue
            tail = x[-min(50, len(x)) :]
            speed = path_length(tail) / max(len(tail) - 1, 1) / traj.dt
            where = ""
            if len(obs):
                dd = (
                    planar_signed_distance(x[-1], obs, 0.0, height_v)
                    if planar
                    else signed_distance(x[-1], obs)
                )
                i = int(np.argmin(dd))
                where = f", nearest obstacle {i} at {dd[i]:.2f} m"
            state = "stopped" if speed < STALL_SPEED else f"still moving ({speed:.2f} m/s)"
            causes.append(
                f"{who} {state} {dist:.1f} m from its goal after {traj.steps} steps{where}"
            )
    return "; ".join(causes)


def angular_deviation(a: Mapping[str, np.ndarray], vehicle: str = "u") -> np.ndarray:
    """Angle (T,) in degrees: between the nominal field ``f`` and the command ``v`` where both are
    recorded (the modulation's deviation, Table 1), else the path's turning angle per step."""
    f, v = a.get(f"f_{vehicle}"), a.get(f"v_{vehicle}")
    if f is not None and v is not None:
        num = np.sum(f * v, axis=1)
        den = np.linalg.norm(f, axis=1) * np.linalg.norm(v, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            ang = np.degrees(np.arccos(np.clip(num / den, -1.0, 1.0)))
        return np.nan_to_num(ang)
    x = np.asarray(a[f"x_{vehicle}"], dtype=float)
    d = np.diff(x, axis=0)
    h = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-3
    turn = np.zeros(len(x))
    if len(d) > 1:
        step = np.abs(np.diff(h)) * (moving[1:] & moving[:-1])
        turn[1:-1] = np.degrees(step)
    return turn


def turning_points(
    a: Mapping[str, np.ndarray], vehicle: str = "u", n: int = 6, min_separation: int = 15
) -> np.ndarray:
    """Rows of the ``n`` largest peaks of :func:`angular_deviation` (smoothed over 5 steps), at
    least ``min_separation`` rows apart, in time order (the paper's Turn 1–6)."""
    dev = angular_deviation(a, vehicle)
    if len(dev) < 3 or n <= 0:
        return np.zeros(0, dtype=int)
    k = np.ones(5) / 5
    s = np.convolve(dev, k, mode="same")
    peaks = np.flatnonzero((s[1:-1] >= s[:-2]) & (s[1:-1] > s[2:])) + 1
    peaks = peaks[s[peaks] > max(1e-6, 0.05 * s.max())]
    # move each peak of the smoothed curve to the largest raw deviation within the window
    lo = np.maximum(peaks - 2, 0)
    peaks = np.unique([a + int(np.argmax(dev[a : p + 3])) for a, p in zip(lo, peaks)]).astype(int)
    chosen: list[int] = []
    for p in peaks[np.argsort(-s[peaks], kind="stable")]:
        if all(abs(p - c) >= min_separation for c in chosen):
            chosen.append(int(p))
        if len(chosen) == n:
            break
    return np.array(sorted(chosen), dtype=int)
