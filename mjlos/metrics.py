"""Episode metrics (spec §8 and the forward-reconnaissance measures), judged by exact geometry.

Everything is computed from the trajectory's positions against the true cylinders, so a metric
never depends on what a policy chose to report.
"""

from __future__ import annotations

import numpy as np

from mjlos.geometry import Cylinders, planar_signed_distance, segment_intersects, signed_distance

__all__ = [
    "STALL_SECONDS",
    "STALL_SPEED",
    "derived_columns",
    "episode_metrics",
    "failure_cause",
    "lead_along_heading",
    "los_clear",
    "path_length",
    "rover_step_collisions",
    "smoothness_deg",
    "stall_windows",
    "step_collisions",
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


def derived_columns(traj, world, height_v: float = 0.0) -> dict[str, np.ndarray]:
    """Per-row columns judged by exact geometry: ``los_exact``, ``clearance_u``, ``clearance_v``
    (signed distance of each vehicle to the nearest true cylinder, the rover's horizontal to
    those based below its height ``height_v``) and ``lead`` (eq. 4 from the positions)."""
    obs = world.obstacles
    x_v = traj.x_v * [1.0, 1.0, 0.0]
    inf = np.full(len(traj.t), np.inf)
    return {
        "los_exact": los_clear(traj.x_u, x_v, obs),
        "clearance_u": signed_distance(traj.x_u, obs).min(axis=-1) if len(obs) else inf,
        "clearance_v": planar_signed_distance(x_v, obs, 0.0, height_v).min(axis=-1)
        if len(obs)
        else inf,
        "lead": lead_along_heading(traj.x_u, x_v, world.goal_v),
    }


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
    obs = world.obstacles
    steps = traj.steps
    x_v = traj.x_v * [1.0, 1.0, 0.0]
    cols = derived_columns(traj, world, height_v)
    l_u, l_v = path_length(traj.x_u), path_length(x_v)
    ct = traj.diagnostics["compute_time"]
    ct = ct[:-1] if steps > 0 else ct
    t_exec = float(np.sum(ct))
    col_u = step_collisions(traj.x_u, obs, radius_u)
    col_v = rover_step_collisions(x_v, obs, radius_v, height_v)
    los = cols["los_exact"]
    length = l_u + l_v
    dist_v = np.linalg.norm(world.goal_v[:2] - x_v[:, :2], axis=1)
    cruise = dist_v > max(target_lead, goal_tol)
    lead = cols["lead"][cruise] if cruise.any() else cols["lead"]
    away = (np.linalg.norm(traj.x_u - world.goal_u, axis=1) > goal_tol) | (dist_v > goal_tol)
    stalls = stall_windows(traj.x_u, x_v, away, traj.dt)
    lost_runs = _runs(~los)
    d = traj.diagnostics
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
        "stalled": bool(stalls),
        "stall_longest_s": float(max((b - a for a, b in stalls), default=0) * traj.dt),
    }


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
    traj, world, metrics: dict, radius_u: float = 0.0, radius_v: float = 0.0, height_v: float = 0.0
) -> str:
    """A one-line cause for an episode that collided, stalled or missed a goal ('' if fine)."""
    obs = world.obstacles
    causes = []
    x_v = traj.x_v * [1.0, 1.0, 0.0]
    if metrics["collisions"]:
        lift = np.array([0.0, 0.0, 0.5 * height_v])
        for who, at, x, r, pad in (
            ("UAV", traj.x_u, traj.x_u, radius_u, radius_u),
            ("UGV", x_v, x_v + lift, radius_v, 0.5 * height_v),
        ):
            hits = segment_intersects(x[:-1], x[1:], obs, r, pad).any(axis=-1)
            if hits.any():
                k = int(np.argmax(hits))
                i = int(np.argmax(segment_intersects(x[k], x[k + 1], obs, r, pad)))
                causes.append(
                    f"{who} entered obstacle {i} at step {k} (x = {np.round(at[k], 1).tolist()})"
                )
    dist_v = np.linalg.norm(world.goal_v[:2] - x_v[:, :2], axis=1)
    away = (np.linalg.norm(traj.x_u - world.goal_u, axis=1) > 1.0) | (dist_v > 1.0)
    for a, b in stall_windows(traj.x_u, x_v, away, traj.dt)[:1]:
        los = "clear" if los_clear(traj.x_u[a : a + 1], x_v[a : a + 1], obs)[0] else "blocked"
        causes.append(
            f"deadlock: both vehicles below {STALL_SPEED} m/s for {(b - a) * traj.dt:.1f} s from "
            f"step {a} (UAV at {np.round(traj.x_u[a], 1).tolist()}, UGV at "
            f"{np.round(x_v[a], 1).tolist()}, LOS {los})"
        )
    if not metrics["reached"]:
        for who, x, g, planar in (
            ("UAV", traj.x_u, world.goal_u, False),
            ("UGV", x_v, world.goal_v, True),
        ):
            dist = float(np.linalg.norm(x[-1] - g))
            if dist <= 1.0:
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
