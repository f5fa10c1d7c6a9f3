"""The one episode loop of mjlos, and the pure kinematic plant.

A *policy* maps the two positions to velocity commands (``reset()``, ``step(x_u, x_v) ->
(v_u, v_v, diagnostics)``: the proposed :class:`~mjlos.core.controller.Controller`, the paper's
variant, the baselines). A *plant* is what the commands move: :class:`KinematicPlant` integrates
``x ← x + v Δt`` (the "rollout" fidelity); :mod:`mjlos.tasks.plants` has the MuJoCo ones (the
bare physics and the dm_control task). :func:`run_episode` is the only loop; every tool uses it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from mjlos import checks
from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller, ControlOutput
from mjlos.core.diagnostics import DIAGNOSTICS, Diagnostics
from mjlos.errors import InputError

__all__ = [
    "KinematicPlant",
    "Plant",
    "Policy",
    "ScriptedPolicy",
    "Trajectory",
    "rollout",
    "run_episode",
]


class Policy(Protocol):
    """What :func:`run_episode` drives: ``reset()`` before the episode, then ``step(x_u, x_v)``
    at every row, the commands and the diagnostics (a :class:`ControlOutput`). One that follows
    a changing obstacle set (a scenario's :class:`~mjlos.core.scenarios.Scene`) has
    ``set_obstacles(obstacles)`` too."""

    def reset(self) -> None: ...

    def step(self, x_u: np.ndarray, x_v: np.ndarray) -> ControlOutput: ...


class Plant(Protocol):
    """What a policy's commands move. ``columns`` names the extra per-step records
    (``name -> (dtype, shape)``) that :meth:`extras` returns for the current state."""

    dt: float
    columns: dict

    def reset(self) -> tuple[np.ndarray, np.ndarray]: ...

    def apply(self, v_u: np.ndarray, v_v: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def extras(self) -> dict: ...

    def done(self) -> bool: ...

    def summary(self) -> dict: ...


class KinematicPlant:
    """``x ← x + v Δt`` from the world's starts: the pure kinematic rollout (no MuJoCo)."""

    def __init__(self, world, dt: float):
        self.columns: dict = {}
        self.world = world
        self.dt = float(dt)

    def reset(self) -> tuple[np.ndarray, np.ndarray]:
        self._x_u = np.array(self.world.start_u, dtype=float)
        self._x_v = np.array(self.world.start_v, dtype=float)
        return self._x_u, self._x_v

    def apply(self, v_u, v_v) -> tuple[np.ndarray, np.ndarray]:
        self._x_u = self._x_u + self.dt * np.asarray(v_u)
        self._x_v = self._x_v + self.dt * np.asarray(v_v)
        self._x_v[2] = 0.0
        return self._x_u, self._x_v

    def extras(self) -> dict:
        return {}

    def done(self) -> bool:
        return False

    def summary(self) -> dict:
        return {}


class ScriptedPolicy:
    """Any function ``fn(x_u, x_v) -> (v_u, v_v)`` as a policy (a scripted or learned one): its
    diagnostics hold the commands and the compute time, the other fields stay 0."""

    def __init__(self, fn: Callable):
        self.fn = fn

    def reset(self) -> None:
        if hasattr(self.fn, "reset"):
            self.fn.reset()

    def step(self, x_u, x_v) -> ControlOutput:
        t0 = time.perf_counter()
        v_u, v_v = self.fn(np.asarray(x_u, dtype=float), np.asarray(x_v, dtype=float))
        rec = np.zeros(1, DIAGNOSTICS)[0]
        rec["v_u"] = np.asarray(v_u, dtype=float)[:3]
        rec["v_v"][:2] = np.asarray(v_v, dtype=float)[:2]
        rec["compute_time"] = time.perf_counter() - t0
        return ControlOutput(rec["v_u"], rec["v_v"], Diagnostics(rec))


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One row per control step, the initial state included (T rows).

    A relay chain's (:class:`~mjlos.core.chain.ChainController`) ``x_u`` is ``(T, K + 1, 3)``,
    the relays first and the scout last, its diagnostics
    :data:`~mjlos.core.chain.CHAIN_DIAGNOSTICS` records.

    Row ``k`` holds the state after ``k`` control steps and the policy's output there
    (``diagnostics[k]``, a :data:`~mjlos.core.diagnostics.DIAGNOSTICS` record: the commands, Φ̄, the
    eigenvalues, ...). ``extras`` holds the plant's per-step records (the ray verdict, qpos, ...).
    Units: s, m, m/s.
    """

    t: np.ndarray  # (T,)
    x_u: np.ndarray  # (T, 3)
    x_v: np.ndarray  # (T, 3)
    diagnostics: np.ndarray  # (T,) DIAGNOSTICS records
    reached: bool
    dt: float
    extras: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    def __getattr__(self, name: str):
        """A diagnostics column by name: ``traj.phi_bar``, ``traj.v_u`` ..."""
        d = self.__dict__.get("diagnostics")
        if d is not None and name in d.dtype.names:
            return d[name]
        raise AttributeError(name)

    def columns(self) -> dict[str, np.ndarray]:
        """Every column as a plain array (``trajectory.npz``)."""
        out = {"t": self.t, "x_u": self.x_u, "x_v": self.x_v}
        out.update({name: self.diagnostics[name] for name in DIAGNOSTICS.names})
        out.update(self.extras)
        return out


def run_episode(
    policy: Policy,
    plant: Plant,
    goal_u,
    goal_v,
    max_steps: int = 4000,
    goal_tol: float | None = 1.0,
    on_step: Callable | None = None,
    scene=None,
) -> Trajectory:
    """Run ``policy`` on ``plant`` until both vehicles are within ``goal_tol`` m of their goals
    (``None``: never), ``max_steps`` control steps have been taken (Section 3.3: at most 4000),
    or the plant ends it. ``max_steps`` and ``goal_tol`` follow :mod:`mjlos.checks` (at least
    one step).

    ``on_step(k, x_u, x_v, output, extras)`` is called at every row (a logger, a video).
    ``scene`` (a :class:`mjlos.core.scenarios.Scene`) makes obstacles appear or move: whenever the
    set changes, the policy's and the plant's ``set_obstacles`` are given it before the step.
    """
    if scene is not None and not hasattr(policy, "set_obstacles"):
        raise InputError(
            f"scene: the policy {type(policy).__name__} cannot follow a changing obstacle set "
            "(it has no set_obstacles)"
        )
    max_steps = checks.max_steps(max_steps)
    tol = -1.0 if goal_tol is None else checks.goal_tol(goal_tol)
    g_u = tuple(float(c) for c in goal_u)
    g_v = tuple(float(c) for c in goal_v)
    policy.reset()
    x_u, x_v = plant.reset()
    n = max_steps + 1
    xs_u = np.empty((n, *np.shape(x_u)))  # (3,) a UAV; (K + 1, 3) a relay chain's, scout last
    xs_v = np.empty((n, 3))
    diag = np.zeros(n, getattr(policy, "diagnostics_dtype", DIAGNOSTICS))
    extras = {k: np.zeros((n, *shape), dtype) for k, (dtype, shape) in plant.columns.items()}
    k = 0
    while True:
        if scene is not None and scene.update(k * plant.dt, x_u, x_v):
            policy.set_obstacles(scene.obstacles)
            if hasattr(plant, "set_obstacles"):
                plant.set_obstacles(scene)
        out = policy.step(x_u, x_v)
        xs_u[k] = x_u
        xs_v[k] = x_v
        out.diagnostics.store(diag, k)
        ex = plant.extras()
        for name, value in ex.items():
            extras[name][k] = value
        if on_step is not None:
            on_step(k, x_u, x_v, out, ex)
        scout = x_u if np.ndim(x_u) == 1 else x_u[-1]
        reached = math.dist(scout, g_u) <= tol and math.dist(x_v, g_v) <= tol
        if reached or k == max_steps or plant.done():
            break
        x_u, x_v = plant.apply(out.v_u, out.v_v)
        k += 1
    rows = k + 1
    return Trajectory(
        t=plant.dt * np.arange(rows),
        x_u=xs_u[:rows],
        x_v=xs_v[:rows],
        diagnostics=diag[:rows],
        reached=bool(reached),
        dt=plant.dt,
        extras={name: a[:rows] for name, a in extras.items()},
    )


def rollout(
    world,
    config: ControllerConfig | None = None,
    *,
    policy: Policy | None = None,
    max_steps: int = 4000,
    goal_tol: float = 1.0,
) -> Trajectory:
    """A kinematic rollout (:class:`KinematicPlant`) of ``policy`` (default: the proposed
    :class:`~mjlos.core.controller.Controller` with ``config``) from the world's starts."""
    cfg = config if config is not None else getattr(policy, "config", None) or ControllerConfig()
    if policy is None:
        policy = Controller.from_world(world, cfg)
    plant = KinematicPlant(world, cfg.dt)
    return run_episode(policy, plant, world.goal_u, world.goal_v, max_steps, goal_tol)
