"""Episode metrics of SPEC §8 from a trajectory, judged by exact geometry."""

from __future__ import annotations

import numpy as np

from mjlos.geometry import Cylinders, planar_signed_distance, segment_intersects, signed_distance

__all__ = [
    "episode_metrics",
    "failure_cause",
    "los_clear",
    "path_length",
    "smoothness_deg",
    "step_collisions",
]


def path_length(x: np.ndarray) -> float:
    """Σ ‖x_{k+1} − x_k‖, ``(T, 3) -> m``."""
    return float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)))


def smoothness_deg(x: np.ndarray, min_step: float = 1e-6) -> float:
    """Mean turning angle between consecutive displacements, degrees (SPEC §8).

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


def step_collisions(x: np.ndarray, obstacles: Cylinders) -> np.ndarray:
    """Per step, does the straight move ``x_k → x_{k+1}`` meet a true cylinder? ``(T−1,) bool``.

    Tests the whole swept segment, so a step that tunnels through a thin obstacle counts.
    """
    return segment_intersects(x[:-1], x[1:], obstacles).any(axis=-1)


def episode_metrics(traj, world, eps_los: float = 1e-3) -> dict:
    """All SPEC §8 metrics of one episode as a JSON-ready dict (units in the key names)."""
    obs = world.obstacles
    steps = traj.steps
    l_u, l_v = path_length(traj.x_u), path_length(traj.x_v)
    ct = traj.compute_time[:-1] if steps > 0 else traj.compute_time
    t_exec = float(np.sum(ct))
    col_u = step_collisions(traj.x_u, obs)
    x_v_ground = traj.x_v.copy()
    x_v_ground[:, 2] = 0.0
    col_v = step_collisions(x_v_ground, obs)
    if len(obs):
        clr_u = float(np.min(signed_distance(traj.x_u, obs)))
        clr_v = float(np.min(planar_signed_distance(x_v_ground, obs)))
    else:
        clr_u = clr_v = float("inf")
    los = los_clear(traj.x_u, x_v_ground, obs)
    length = l_u + l_v
    return {
        "steps": int(steps),
        "reached": bool(traj.reached),
        "collisions": int(np.sum(col_u) + np.sum(col_v)),
        "collisions_uav": int(np.sum(col_u)),
        "collisions_ugv": int(np.sum(col_v)),
        "los_fraction_exact": float(np.mean(los)),
        "los_fraction_analytic": float(np.mean(traj.delta_los_min >= eps_los)),
        "los_lost_steps_exact": int(np.sum(~los)),
        "path_length_m": length,
        "path_length_m_uav": l_u,
        "path_length_m_ugv": l_v,
        "smoothness_deg_uav": smoothness_deg(traj.x_u),
        "smoothness_deg_ugv": smoothness_deg(x_v_ground),
        "exec_time_s": t_exec,
        "step_time_ms_mean": float(1e3 * np.mean(ct)),
        "step_time_ms_p95": float(1e3 * np.percentile(ct, 95)),
        "cost_per_meter_ms_per_m": 1e3 * t_exec / length if length > 0 else float("nan"),
        "min_clearance_m_uav": clr_u,
        "min_clearance_m_ugv": clr_v,
        "phi_bar_mean": float(np.mean(traj.phi_bar)),
        "phi_bar_max": float(np.max(traj.phi_bar)),
        "blocked_steps_sigma": int(np.sum(traj.sigma_blk > 0)),
    }


def failure_cause(
    traj, world, metrics: dict, stall_window: int = 50, stall_speed: float = 0.05
) -> str:
    """A one-line cause for an episode that collided or did not reach both goals ('' if fine)."""
    obs = world.obstacles
    causes = []
    if metrics["collisions"]:
        for who, x in (("UAV", traj.x_u), ("UGV", traj.x_v * [1.0, 1.0, 0.0])):
            hits = step_collisions(x, obs)
            if hits.any():
                k = int(np.argmax(hits))
                i = int(np.argmax(segment_intersects(x[k], x[k + 1], obs)))
                causes.append(
                    f"{who} entered obstacle {i} at step {k} (x = {np.round(x[k], 1).tolist()})"
                )
    if not metrics["reached"]:
        for who, x, g in (("UAV", traj.x_u, world.goal_u), ("UGV", traj.x_v, world.goal_v)):
            dist = float(np.linalg.norm(x[-1] - g))
            if dist <= 1.0:
                continue
            tail = x[-min(stall_window, len(x)) :]
            speed = path_length(tail) / max(len(tail) - 1, 1) / traj.dt
            where = ""
            if len(obs):
                d = (
                    signed_distance(x[-1], obs)
                    if who == "UAV"
                    else planar_signed_distance(x[-1], obs)
                )
                i = int(np.argmin(d))
                where = f", nearest obstacle {i} at {d[i]:.2f} m"
            state = "stalled" if speed < stall_speed else f"still moving ({speed:.2f} m/s)"
            causes.append(
                f"{who} {state} {dist:.1f} m from its goal after {traj.steps} steps{where}"
            )
    return "; ".join(causes)
