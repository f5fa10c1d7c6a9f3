"""The one episode loop of mjlos (``mjlos run`` and the dm_control tasks share it), and policies.

A policy maps a ``dm_env.TimeStep`` to an action ``[v_u (3), v_v planar (2)]``;
:class:`ControllerPolicy` wraps the proposed controller (any object with ``reset()`` and
``step(x_u, x_v) -> (v_u, v_v, diagnostics)`` fits, the baselines included).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjlos.controller import Controller
from mjlos.metrics import episode_metrics, failure_cause
from mjlos.rollout import Trajectory

__all__ = ["ControllerPolicy", "EpisodeRecord", "run_episode"]

# The per-step columns of a Trajectory (t, reached and dt are set once per episode).
_TRAJECTORY_COLUMNS = ("x_u", "x_v", "v_u", "v_v", "phi_bar", "phi_los", "delta_los_min", "sigma_blk",
                       "eig_u", "eig_v", "lyapunov", "compute_time")  # fmt: skip


class ControllerPolicy:
    """``policy(time_step) -> action`` around a controller; keeps the last output for logging."""

    def __init__(self, controller: Controller):
        self.controller = controller
        self.last = None

    def reset(self) -> None:
        self.controller.reset()
        self.last = None

    def __call__(self, time_step) -> np.ndarray:
        o = time_step.observation
        self.last = self.controller.step(o["uav_position"], o["rover_position"])
        return np.concatenate([self.last.v_u, self.last.v_v[:2]])


@dataclass(frozen=True, eq=False)
class EpisodeRecord:
    """What one episode produced: the trajectory, the per-step ray verdicts, the metrics."""

    trajectory: Trajectory
    los_ray: np.ndarray  # (T,) bool, the mj_ray verdict per row
    los_analytic: np.ndarray  # (T,) bool, Δ_LOS^min ≥ ε_LOS per row
    reward: np.ndarray  # (T,), 0 in the first row
    metrics: dict

    def arrays(self) -> dict[str, np.ndarray]:
        """The ``trajectory.npz`` columns."""
        d = self.trajectory.as_dict()
        d.update(los_ray=self.los_ray, los_analytic=self.los_analytic, reward=self.reward)
        return d


def run_episode(env, policy: ControllerPolicy) -> EpisodeRecord:
    """Run ``policy`` in ``env`` (a :mod:`mjlos.tasks` environment) until it ends.

    Row ``k`` holds the state after ``k`` control steps and the command computed there; the
    episode ends at both goals, at a collision (if the task stops on one), or at the time limit.
    """
    physics, task = env.physics, env.task
    policy.reset()
    ts = env.reset()
    rows: dict[str, list] = {k: [] for k in (*_TRAJECTORY_COLUMNS, "los_ray", "reward")}
    nan3 = np.full(3, np.nan)
    while True:
        action = policy(ts)
        d = policy.last.diagnostics if policy.last is not None else None
        los = task.assessment
        obs = ts.observation
        for key, value in (
            ("x_u", obs["uav_position"]),
            ("x_v", obs["rover_position"]),
            ("v_u", action[:3]),
            ("v_v", np.array([action[3], action[4], 0.0])),
            ("phi_bar", los.phi_bar),
            ("phi_los", los.phi_los),
            ("delta_los_min", los.delta_los_min),
            ("sigma_blk", los.sigma_blk),
            ("eig_u", nan3 if d is None else d.eig_u),
            ("eig_v", nan3 if d is None else d.eig_v),
            ("lyapunov", np.nan if d is None else d.lyapunov),
            ("compute_time", np.nan if d is None else d.compute_time),
            ("los_ray", bool(obs["los_ray_clear"][0])),
            ("reward", 0.0 if ts.reward is None else float(ts.reward)),
        ):
            rows[key].append(value)
        if ts.last():
            break
        ts = env.step(action)
    a = {k: np.array(v) for k, v in rows.items()}
    dt = task.config.dt
    traj = Trajectory(
        t=dt * np.arange(len(a["x_u"])),
        reached=task.reached(),
        dt=dt,
        **{k: a[k] for k in _TRAJECTORY_COLUMNS},
    )
    world = task.world
    m = episode_metrics(traj, world, task.config.eps_los)
    contacts = physics.contact_log
    m.update(
        los_fraction_ray=float(np.mean(a["los_ray"])),
        collisions_contact=physics.contact_control_steps,
        contact_first=(
            None
            if not contacts
            else {"time_s": contacts[0][0], "vehicle": contacts[0][1], "obstacle": contacts[0][2]}
        ),
        physics_time_s=physics.physics_time,
        ray_time_s=physics.ray_time,
    )
    m["failure"] = failure_cause(traj, world, m)
    los_analytic = a["delta_los_min"] >= task.config.eps_los
    return EpisodeRecord(traj, a["los_ray"], los_analytic, a["reward"], m)
