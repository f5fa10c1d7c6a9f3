"""Run directories made here, for the viz tests, the benchmark and the docs' pictures.

``simulate`` steps :class:`mjlos.sim.physics.LOSPhysics` under a policy and records every column
the viz tools read, ``qpos`` included (the data contract of :mod:`mjlos.experiments.runfolder`);
``straight_run`` makes one without MuJoCo. ``write_run`` writes them as a run folder.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mjlos.core.diagnostics import DIAGNOSTICS
from mjlos.core.geometry import planar_signed_distance, signed_distance
from mjlos.core.world import World
from mjlos.experiments import runfolder
from mjlos.experiments.episode import Policy, ScriptedPolicy, run_episode
from mjlos.experiments.metrics import derived_columns

__all__ = [
    "ConstantPolicy",
    "PursuitPolicy",
    "blocking_world",
    "simulate",
    "straight_run",
    "write_run",
]


def _heading(world: World) -> np.ndarray:
    h = world.goal_v - world.start_v
    h[2] = 0.0
    n = np.linalg.norm(h)
    return h / n if n > 0 else np.array([1.0, 0.0, 0.0])


def blocking_world() -> World:
    """A 50 m scene with one tall cylinder (centre (15, 15), radius 3 m, 30 m high) and the rover
    parked at (5, 5): a UAV flying from (5, 25, 15) towards (25, 25, 15) sees it clear at first,
    then through the cylinder (blocked from x ≈ 17 m on)."""
    from mjlos.core.geometry import Cylinders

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
    controller: Policy | None = None,
    goal_tol: float | None = 1.0,
) -> tuple[dict[str, np.ndarray], str]:
    """Up to ``steps`` control steps of the bare MuJoCo scene through the one episode loop (fewer
    once both vehicles are within ``goal_tol`` m of their goals; ``None``: never stop); returns
    (the ``trajectory.npz`` columns, T rows, and the MJCF).

    ``controller`` (an :class:`mjlos.core.controller.Controller`) supplies the commands and the LOS
    diagnostics; otherwise ``policy`` (default :class:`PursuitPolicy`) does, and only the commands
    of the diagnostic columns are kept.
    """
    from mjlos.sim import mjcf
    from mjlos.sim.physics import LOSPhysics
    from mjlos.tasks.plants import PhysicsPlant

    xml = mjcf.to_xml(world, fidelity)
    plant = PhysicsPlant(LOSPhysics.from_xml_string(xml), 0.1)
    pol = controller if controller is not None else ScriptedPolicy(policy or PursuitPolicy(world))
    tr = run_episode(pol, plant, world.goal_u, world.goal_v, max_steps=steps, goal_tol=goal_tol)
    a = {**tr.columns(), **derived_columns(tr, world)}
    if controller is None:
        a = {k: v for k, v in a.items() if k not in DIAGNOSTICS.names or k in ("v_u", "v_v")}
    return a, xml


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
        "clearance_u": signed_distance(x_u, world.obstacles).min(axis=-1),
        "clearance_v": planar_signed_distance(x_v, world.obstacles).min(axis=-1),
    }


def write_run(
    path: str | os.PathLike,
    world: World,
    arrays: dict[str, np.ndarray],
    metrics: dict | None = None,
    xml: str | None = None,
) -> Path:
    """A run folder of ``arrays`` (:func:`mjlos.experiments.runfolder.write_run`), its metrics the
    world's seed and preset, the steps and ``metrics``."""
    m = {"seed": world.seed, "preset": world.preset, "steps": len(arrays["t"]) - 1}
    m.update(metrics or {})
    return runfolder.write_run(path, world, arrays, m, xml)
