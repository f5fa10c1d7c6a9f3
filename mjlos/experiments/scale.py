"""What a world's size costs, measured side by side: the library behind ``mjlos bench --scale``.

Worlds of the ``dense`` preset's density (45 cylinders per 100 m × 100 m, the rover from corner
to corner) from 100 m to 1 600 m: per size, the time :func:`~mjlos.core.world.sample_world` takes,
and ``Controller.step``'s median on the states of the proposed controller's own rollout, through
every cylinder (the brute force) and through the footprint grid (``local_range``, spec §7.11),
the two alternating. Every ratio is to the 45-cylinder world's step of the same kind, in the
same run. Peak memory is the process's own (:func:`mjlos.io.peak_rss_mb`).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller
from mjlos.core.world import WorldConfig, sample_world
from mjlos.experiments.episode import rollout
from mjlos.io import peak_rss_mb

__all__ = ["SIZES", "city_world_config", "scale_table", "task_floor"]

# (cylinders, field side [m]): the dense preset's density, the field doubled each time
SIZES = ((45, 100.0), (180, 200.0), (720, 400.0), (2880, 800.0), (11520, 1600.0))
LOCAL_RANGE = 60.0  # m, the range the city preset's step uses


def city_world_config(n: int, side: float) -> WorldConfig:
    """The ``dense`` preset scaled to ``n`` cylinders in a ``side`` m field, corner to corner."""
    return WorldConfig(n_obstacles=n, field_size=side, goal_v=(side, side))


def _sample_ms(cfg: WorldConfig, repeat: int) -> float:
    """``sample_world(cfg, 0)``'s fastest of ``repeat`` in thread CPU time [ms] (the compiled
    sampler runs in this thread; other processes on a shared machine do not count)."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.thread_time()
        sample_world(cfg, 0)
        best = min(best, time.thread_time() - t0)
    return best * 1e3


def _median_step_us(ctl: Controller, x_u, x_v) -> float:
    ctl.reset()
    ctl.step(x_u[0], x_v[0])  # the route is planned at the first step: not a step's cost
    clock = time.perf_counter_ns
    t = np.empty(len(x_u) - 1)
    for k in range(1, len(x_u)):
        t0 = clock()
        ctl.step(x_u[k], x_v[k])
        t[k - 1] = clock() - t0
    return float(np.median(t)) * 1e-3


def scale_table(
    sizes=SIZES, steps: int = 300, repeat: int = 3, brute_up_to: int = 3000
) -> list[dict]:
    """One row per ``(n, side)`` of ``sizes``: ``sample_ms`` (fastest of ``repeat``, thread CPU),
    ``step_us`` (brute force; only up to ``brute_up_to`` cylinders) and ``local_step_us``
    (``local_range`` = :data:`LOCAL_RANGE`), each the best median of ``repeat`` alternating
    rounds over the states of a ``steps``-step rollout, their ratios to the first row's brute
    force step (``step_ratio``, ``local_step_ratio``), and
    the process's peak memory after the row [MB]."""
    rows = []
    for n, side in sizes:
        cfg = city_world_config(n, side)
        world = sample_world(cfg, 0)
        local = ControllerConfig(local_range=LOCAL_RANGE)
        tr = rollout(world, local, max_steps=steps)
        policies = {"local_step_us": Controller.from_world(world, local)}
        if n <= brute_up_to:
            brute = dataclasses.replace(local, local_range=None)
            policies["step_us"] = Controller.from_world(world, brute)
        best = {k: np.inf for k in policies}
        for _ in range(repeat):
            for k, ctl in policies.items():
                best[k] = min(best[k], _median_step_us(ctl, tr.x_u, tr.x_v))
        rows.append({
            "n": n, "side_m": side, "sample_ms": _sample_ms(cfg, repeat), **best,
            "cylinders_visited": int(policies["local_step_us"]._local.shape[1]),
            "peak_mb": peak_rss_mb(),
        })  # fmt: skip
    base = rows[0].get("step_us")  # the 45-cylinder world's brute-force step: today's default
    for r in rows:
        for key in ("step_us", "local_step_us"):
            r[key.replace("_us", "_ratio")] = r[key] / base if key in r and base else None
    return rows


def task_floor(world=None, steps: int = 400, repeat: int = 3, interleave: bool = False) -> dict:
    """The dm_control task's step against its C-level floor, on the same states: the proposed
    controller driving the kinematic task (``controller + env.step``, per step), and the same
    controller calls on the states that loop recorded, each followed by the task's substeps of
    ``mj_step`` and one ``mj_ray`` on a bare ``MjData`` of the same model (the floor), timed
    after the episode (or, ``interleave``, after each task step, a second controller making the
    floor's calls). Medians of thread CPU time [µs] (so that a loaded machine moves both
    alike), best of ``repeat``, and their ratio. Default world: dense seed 0.
    ``tools/task_time.py`` runs this function with mjlos from other checkouts."""
    import mujoco

    from mjlos.sim.mjcf import OBSTACLE_GROUP
    from mjlos.tasks import make_environment

    world = world if world is not None else sample_world("dense", 0)
    cfg = ControllerConfig()
    env = make_environment(world, "kinematic", cfg, max_steps=steps)
    ctl = Controller.from_world(world, cfg)
    floor_ctl = Controller.from_world(world, cfg) if interleave else ctl
    model = env.physics.model.ptr
    data = mujoco.MjData(model)
    substeps = round(env.control_timestep() / model.opt.timestep)
    groups = np.zeros(6, dtype=np.uint8)
    groups[OBSTACLE_GROUP] = 1
    hit = np.zeros(1, dtype=np.int32)
    clock = time.thread_time_ns

    def floor(x_u, x_v) -> int:
        t0 = clock()
        floor_ctl.step(x_u, x_v)
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        mujoco.mj_ray(model, data, x_u, x_v - x_u, groups, 1, -1, hit)
        return clock() - t0

    best = {"task_us": np.inf, "floor_us": np.inf}
    for _ in range(repeat):
        ts, states, t_task, t_floor = env.reset(), [], [], []
        ctl.reset()
        if interleave:
            floor_ctl.reset()
        while not ts.last():
            o = ts.observation
            t0 = clock()
            out = ctl.step(o["uav_position"], o["rover_position"])
            ts = env.step(np.concatenate([out.v_u, out.v_v[:2]]))
            t_task.append(clock() - t0)
            states.append((o["uav_position"], o["rover_position"]))
            if interleave:
                t_floor.append(floor(*states[-1]))
        if not interleave:
            ctl.reset()
            t_floor = [floor(x_u, x_v) for x_u, x_v in states]
        best["task_us"] = min(best["task_us"], float(np.median(t_task)) * 1e-3)
        best["floor_us"] = min(best["floor_us"], float(np.median(t_floor)) * 1e-3)
    return {**best, "ratio": best["task_us"] / best["floor_us"], "substeps": substeps,
            "steps": len(states)}  # fmt: skip
