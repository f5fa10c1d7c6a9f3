"""Run directories made here, for the viz tests, the benchmark and the docs' pictures.

``simulate`` steps :class:`mjlos.sim.LOSPhysics` under a policy and records every column the viz
tools read, ``qpos`` included (the data contract of :mod:`mjlos.viz.rundir`); ``straight_run``
makes one without MuJoCo. ``write_run`` writes the four files of a run directory.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mjlos.world import World

__all__ = [
    "ConstantPolicy",
    "PursuitPolicy",
    "blocking_world",
    "clearance",
    "simulate",
    "straight_run",
    "write_run",
]

STEPS_PER_CONTROL = {"kinematic": 5, "dynamic": 10}  # Δt = 0.1 s over the physics timestep


def clearance(points: np.ndarray, world: World, planar: bool = False) -> np.ndarray:
    """Distance (T,) from each point (T, 3) to the nearest cylinder surface [m], < 0 inside.

    ``planar``: horizontal distance only (the rover's footprint against every cylinder).
    """
    obs = world.obstacles
    p = np.asarray(points, dtype=float)
    if len(obs) == 0:
        return np.full(len(p), np.inf)
    d = np.hypot(p[:, None, 0] - obs.centers[:, 0], p[:, None, 1] - obs.centers[:, 1]) - obs.radii
    if planar:
        return d.min(axis=1)
    z = p[:, None, 2]
    dz = np.maximum(obs.centers[:, 2] - z, z - (obs.centers[:, 2] + obs.heights))
    outside = np.hypot(np.maximum(d, 0), np.maximum(dz, 0))
    return (outside + np.minimum(np.maximum(d, dz), 0)).min(axis=1)


def _heading(world: World) -> np.ndarray:
    h = world.goal_v - world.start_v
    h[2] = 0.0
    n = np.linalg.norm(h)
    return h / n if n > 0 else np.array([1.0, 0.0, 0.0])


def blocking_world() -> World:
    """A 50 m scene with one tall cylinder (centre (15, 15), radius 3 m, 30 m high) and the rover
    parked at (5, 5): a UAV flying from (5, 25, 15) towards (25, 25, 15) sees it clear at first,
    then through the cylinder (blocked from x ≈ 17 m on)."""
    from mjlos.geometry import Cylinders

    cyl = Cylinders(np.array([[15.0, 15.0, 0.0]]), np.array([3.0]), np.array([30.0]))
    return World(
        cyl,
        (5.0, 25.0, 15.0),
        (5.0, 5.0, 0.0),
        (25.0, 25.0, 15.0),
        (5.0, 5.0, 0.0),
        bounds=(-10.0, 40.0, -10.0, 40.0, 0.0, 40.0),
        preset="blocking",
        seed=0,
    )


class ConstantPolicy:
    """Constant velocity commands: ``policy(x_u, x_v) -> (v_u, v_v)``."""

    def __init__(self, v_u, v_v=(0.0, 0.0, 0.0)):
        self.v_u, self.v_v = np.asarray(v_u, dtype=float), np.asarray(v_v, dtype=float)

    def __call__(self, x_u: np.ndarray, x_v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.v_u.copy(), self.v_v.copy()


class PursuitPolicy:
    """A scripted policy (no obstacle avoidance): the rover drives to its goal, the UAV flies to a
    point ``lead`` m ahead of the rover at its start altitude. ``policy(x_u, x_v) -> (v_u, v_v)``."""

    def __init__(self, world: World, speed_u: float = 3.0, speed_v: float = 2.0, lead: float = 8.0):
        self.world, self.speed_u, self.speed_v, self.lead = world, speed_u, speed_v, lead
        self.heading = _heading(world)

    def __call__(self, x_u: np.ndarray, x_v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        def towards(a, b, speed):
            d = b - a
            n = np.linalg.norm(d)
            return d * min(speed / n, 1.2) if n > 1e-9 else np.zeros(3)

        v_v = towards(x_v, self.world.goal_v, self.speed_v)
        target = x_v + self.lead * self.heading + np.array([0.0, 0.0, self.world.start_u[2]])
        return towards(x_u, target, self.speed_u), v_v


def simulate(
    world: World,
    fidelity: str = "kinematic",
    steps: int = 100,
    policy: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
    controller=None,
    goal_tol: float | None = 1.0,
) -> tuple[dict[str, np.ndarray], str]:
    """Step the MuJoCo scene up to ``steps`` control steps (fewer once both vehicles are within
    ``goal_tol`` m of their goals; ``None``: never stop); returns (columns, T rows, and the MJCF).

    ``controller`` (an :class:`mjlos.controller.Controller`) supplies the commands and the LOS
    diagnostics (Φ̄, eigenvalues, M_u, e_d, V); otherwise ``policy`` (default
    :class:`PursuitPolicy`) does, and the diagnostic columns are left out.
    """
    from mjlos.sim import LOSPhysics

    physics = LOSPhysics.from_world(world, fidelity)
    physics.reset_to_start()
    if controller is not None:
        controller.reset()
    elif policy is None:
        policy = PursuitPolicy(world)
    rows: dict[str, list] = {}

    def put(**kv):
        for k, v in kv.items():
            rows.setdefault(k, []).append(np.array(v, copy=True))

    heading = _heading(world)
    n_sub = STEPS_PER_CONTROL[fidelity]
    for k in range(steps + 1):
        x_u, x_v = physics.uav_position(), physics.rover_position()
        if controller is not None:
            out = controller.step(x_u, x_v)
            v_u, v_v, d = np.asarray(out.v_u), np.asarray(out.v_v), out.diagnostics
            put(
                phi_los=d.phi_los,
                phi_bar=d.phi_bar,
                sigma_blk=d.sigma_blk,
                e_d=d.e_d,
                lyapunov=d.lyapunov,
                delta_los_min=d.delta_los_min,
                eig_u=d.eig_u,
                eig_v=d.eig_v,
                m_u=d.m_u,
                m_v=d.m_v,
            )
        else:
            v_u, v_v = policy(x_u, x_v)
        v_v = np.array([v_v[0], v_v[1], 0.0])
        put(
            t=0.1 * k,
            x_u=x_u,
            x_v=x_v,
            v_u=v_u,
            v_v=v_v,
            qpos=physics.data.qpos,
            los_ray=physics.los_ray()[0],
            lead=float(heading @ (x_u - x_v)),
        )
        done = goal_tol is not None and (
            np.linalg.norm(x_u - world.goal_u) <= goal_tol
            and np.linalg.norm(x_v - world.goal_v) <= goal_tol
        )
        if done:
            break
        if k < steps:
            physics.set_command(v_u, v_v[:2])
            physics.step(n_sub)
    a = {k: np.array(v) for k, v in rows.items()}
    a["clearance_u"] = clearance(a["x_u"], world)
    a["clearance_v"] = clearance(a["x_v"], world, planar=True)
    return a, physics.xml


def straight_run(world: World, steps: int = 100, speed_v: float = 2.0) -> dict[str, np.ndarray]:
    """Both vehicles in straight lines from their starts towards their goals, no MuJoCo (T rows).

    Filled with plausible columns (Φ̄ a smooth bump, eigenvalues from it, M_u, verdicts) for tests.
    """
    T = steps + 1
    t = 0.1 * np.arange(T)

    def line(a, b, speed):
        d = b - a
        n = np.linalg.norm(d)
        s = np.minimum(speed * t, n)[:, None]
        return a + s * (d / n if n > 0 else 0.0), np.gradient(
            a + s * (d / max(n, 1e-9)), 0.1, axis=0
        )

    x_v, v_v = line(world.start_v, world.goal_v, speed_v)
    x_u, v_u = line(world.start_u, world.goal_u, speed_v * 1.2)
    phi_bar = 0.45 * (1 - np.cos(2 * math.pi * np.arange(T) / max(T - 1, 1)))
    eig_u = np.column_stack([1.2 + 0.3 * phi_bar, 1.1 - 0.2 * phi_bar, 1.3 + 0.5 * phi_bar])
    eig_v = np.column_stack([1.1 + 0.2 * phi_bar, 1.2 - 0.1 * phi_bar, np.ones(T)])
    basis = np.tile(np.eye(3), (T, 1, 1))
    los = phi_bar < 0.8
    return {
        "t": t,
        "x_u": x_u,
        "x_v": x_v,
        "v_u": v_u,
        "v_v": v_v,
        "f_u": 0.8 * v_u,
        "f_v": 0.8 * v_v,
        "phi_bar": phi_bar,
        "phi_los": phi_bar / (1 - phi_bar),
        "sigma_blk": np.where(los, 0.0, 0.05),
        "eig_u": eig_u,
        "eig_v": eig_v,
        "basis_u": basis,
        "m_u": basis * eig_u[:, None, :],
        "los_ray": los,
        "los_exact": los,
        "lead": _heading(world) @ (x_u - x_v).T,
        "e_d": np.linalg.norm(x_u - x_v, axis=1) - 20.0,
        "lyapunov": 0.5 * phi_bar,
        "clearance_u": clearance(x_u, world),
        "clearance_v": clearance(x_v, world, planar=True),
    }


def write_run(
    path: str | os.PathLike,
    world: World,
    arrays: dict[str, np.ndarray],
    metrics: dict | None = None,
    xml: str | None = None,
) -> Path:
    """Write a run directory: ``scenario.json``, ``trajectory.npz``, ``metrics.json`` (+ ``world.xml``)."""
    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    world.save(p / "scenario.json")
    np.savez(p / "trajectory.npz", **arrays)
    m = {"seed": world.seed, "preset": world.preset, "steps": len(arrays["t"]) - 1}
    m.update(metrics or {})
    (p / "metrics.json").write_text(json.dumps(m, indent=1, default=str))
    if xml is not None:
        (p / "world.xml").write_text(xml)
    return p
