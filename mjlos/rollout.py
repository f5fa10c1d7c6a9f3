"""Pure-numpy kinematic rollout ``x ← x + v Δt`` of a policy in a :class:`World` (issue 2, item 9)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjlos.config import ControllerConfig
from mjlos.controller import Controller
from mjlos.world import World

__all__ = ["Trajectory", "reached_goals", "rollout"]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One row per control step, the initial state included (T rows).

    ``v_u[k]``/``v_v[k]`` is the command computed at state ``k`` (so the last row's command is the
    one the controller would send next). Units: s, m, m/s; ``compute_time`` in s.
    """

    t: np.ndarray  # (T,)
    x_u: np.ndarray  # (T, 3)
    x_v: np.ndarray  # (T, 3)
    v_u: np.ndarray  # (T, 3)
    v_v: np.ndarray  # (T, 3)
    phi_bar: np.ndarray  # (T,)
    phi_los: np.ndarray  # (T,)
    delta_los_min: np.ndarray  # (T,)
    sigma_blk: np.ndarray  # (T,)
    eig_u: np.ndarray  # (T, 3)
    eig_v: np.ndarray  # (T, 3)
    lyapunov: np.ndarray  # (T,)
    compute_time: np.ndarray  # (T,)
    reached: bool
    dt: float

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    def as_dict(self) -> dict[str, np.ndarray]:
        return {
            k: getattr(self, k) for k in self.__dataclass_fields__ if k not in ("reached", "dt")
        }


def reached_goals(x_u, x_v, goal_u, goal_v, tol: float) -> bool:
    """Both vehicles within ``tol`` m of their final goals."""
    return bool(np.linalg.norm(x_u - goal_u) <= tol and np.linalg.norm(x_v - goal_v) <= tol)


def rollout(
    world: World,
    config: ControllerConfig | None = None,
    *,
    policy=None,
    max_steps: int = 4000,
    goal_tol: float = 1.0,
    backend: str = "numba",
) -> Trajectory:
    """Integrate ``x ← x + v Δt`` from the world's starts until both goals are reached or
    ``max_steps`` (Section 3.3: Δt = 0.1 s, at most 4000 steps).

    ``policy`` defaults to the proposed :class:`Controller`; any object with the same
    ``reset()``/``step(x_u, x_v)`` interface works.
    """
    if not isinstance(max_steps, int) or max_steps < 0:
        raise ValueError(f"max_steps: expected an integer >= 0, got {max_steps!r}")
    if not goal_tol > 0:
        raise ValueError(f"goal_tol: expected > 0, got {goal_tol!r}")
    cfg = config if config is not None else ControllerConfig()
    if policy is None:
        policy = Controller.from_world(world, cfg, backend=backend)
    policy.reset()
    dt = cfg.dt
    n = max_steps + 1
    x_u = np.zeros((n, 3))
    x_v = np.zeros((n, 3))
    v_u = np.zeros((n, 3))
    v_v = np.zeros((n, 3))
    scal = np.zeros((6, n))
    eig_u = np.zeros((n, 3))
    eig_v = np.zeros((n, 3))
    x_u[0] = world.start_u
    x_v[0] = world.start_v
    reached = False
    k = 0
    while True:
        out = policy.step(x_u[k], x_v[k])
        d = out.diagnostics
        v_u[k], v_v[k] = out.v_u, out.v_v
        scal[:, k] = (
            d.phi_bar,
            d.phi_los,
            d.delta_los_min,
            d.sigma_blk,
            d.lyapunov,
            d.compute_time,
        )
        eig_u[k], eig_v[k] = d.eig_u, d.eig_v
        reached = reached_goals(x_u[k], x_v[k], world.goal_u, world.goal_v, goal_tol)
        if reached or k == max_steps:
            break
        x_u[k + 1] = x_u[k] + dt * v_u[k]
        x_v[k + 1] = x_v[k] + dt * v_v[k]
        k += 1
    T = k + 1
    return Trajectory(
        t=dt * np.arange(T),
        x_u=x_u[:T],
        x_v=x_v[:T],
        v_u=v_u[:T],
        v_v=v_v[:T],
        phi_bar=scal[0, :T],
        phi_los=scal[1, :T],
        delta_los_min=scal[2, :T],
        sigma_blk=scal[3, :T],
        eig_u=eig_u[:T],
        eig_v=eig_v[:T],
        lyapunov=scal[4, :T],
        compute_time=scal[5, :T],
        reached=reached,
        dt=dt,
    )
