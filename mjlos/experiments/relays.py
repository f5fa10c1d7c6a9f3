"""Relay-chain episodes (issue 19, docs/relay.md): the chain on a plant, its metrics per link and
for the whole chain, and the table of a set of seeds beside the single link (``K = 0``).

``run_chain(world, relays=1, fidelity="rollout")`` runs :class:`~mjlos.core.chain.ChainController`
(``relays = 0``: today's :class:`~mjlos.core.controller.Controller`, unchanged) through
:func:`~mjlos.experiments.episode.run_episode` on the kinematic rollout or MuJoCo's bare physics
(:class:`~mjlos.sim.physics.ChainPhysics`, kinematic or dynamic, every link checked by
``mj_ray``) and measures it with :func:`chain_metrics`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from mjlos.core.chain import ChainConfig, ChainController, relay_starts
from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller
from mjlos.core.world import World
from mjlos.errors import InputError
from mjlos.experiments.episode import KinematicPlant, Trajectory, run_episode
from mjlos.experiments.metrics import (
    lead_along_heading,
    los_clear,
    path_length,
    route_lead,
    rover_step_collisions,
    smoothness_deg,
    stall_windows,
    step_collisions,
)

__all__ = ["ChainEpisode", "chain_metrics", "chain_step_times", "chain_table", "run_chain"]

FIDELITIES = ("rollout", "kinematic", "dynamic")


class ChainEpisode(NamedTuple):
    trajectory: Trajectory
    metrics: dict


class _ChainRollout(KinematicPlant):
    """The kinematic rollout of a chain: every UAV from its start (``starts (K + 1, 3)``)."""

    def __init__(self, world: World, dt: float, starts: np.ndarray):
        super().__init__(world, dt)
        self.starts = np.asarray(starts, dtype=float)

    def reset(self):
        self._x_u = self.starts.copy()
        self._x_v = np.array(self.world.start_v, dtype=float)
        return self._x_u, self._x_v


def _plant(world: World, fidelity: str, dt: float, starts: np.ndarray, relays: int):
    if fidelity == "rollout":
        return _ChainRollout(world, dt, starts) if relays else KinematicPlant(world, dt)
    from mjlos.sim.physics import ChainPhysics, LOSPhysics
    from mjlos.tasks.plants import ChainPlant, PhysicsPlant

    if not relays:
        return PhysicsPlant(LOSPhysics.from_world(world, fidelity), dt)
    return ChainPlant(ChainPhysics.from_chain(world, starts, fidelity), dt)


def run_chain(
    world: World,
    relays: int = 1,
    fidelity: str = "rollout",
    config: ControllerConfig | None = None,
    chain: ChainConfig | None = None,
    max_steps: int = 4000,
    goal_tol: float = 1.0,
    on_step: Callable | None = None,
) -> ChainEpisode:
    """One episode of a chain of ``relays`` relays (0: the single link) in ``world`` at
    ``fidelity`` (``rollout``, or MuJoCo's ``kinematic`` / ``dynamic`` bare physics). The
    relays start behind the scout (:func:`~mjlos.core.chain.relay_starts`); the dynamic
    quadrotors' command limits enter the config as in ``mjlos run``."""
    from mjlos.experiments.study import fidelity_config, vehicle_sizes

    if fidelity not in FIDELITIES:
        raise InputError(f"fidelity: expected one of {FIDELITIES}, got {fidelity!r}")
    if isinstance(relays, bool) or not isinstance(relays, int) or not 0 <= relays <= 4:
        raise InputError(f"relays: expected an integer in [0, 4], got {relays!r}")
    chain = dataclasses.replace(chain or ChainConfig(), relays=max(relays, 1))
    cfg = fidelity_config(config or ControllerConfig(), fidelity)
    r_u, r_v, h_v = vehicle_sizes(fidelity)
    world.validate(0.0, r_u, r_v, h_v)
    sizes = dict(radius_u=r_u, radius_v=r_v, height_v=h_v)
    if relays:
        policy = ChainController.from_world(world, cfg, chain, **sizes)
        starts = relay_starts(world, relays, chain.separation)
    else:
        policy = Controller.from_world(world, cfg, **sizes)
        starts = np.asarray(world.start_u, dtype=float)[None]
    plant = _plant(world, fidelity, cfg.dt, starts, relays)
    traj = run_episode(policy, plant, world.goal_u, world.goal_v, max_steps, goal_tol, on_step)
    m = chain_metrics(traj, world, cfg.lead, r_u, r_v, h_v, goal_tol)
    m.update(plant.summary())
    m.update(relays=relays, fidelity=fidelity, seed=world.seed, preset=world.preset)
    if "los_ray" in traj.extras:
        m["los_chain_ray"] = m["los_fraction_ray"] = float(np.mean(traj.extras["los_ray"]))
    if "los_ray_links" in traj.extras:
        m["los_link_ray"] = np.mean(traj.extras["los_ray_links"], axis=0).tolist()
    return ChainEpisode(traj, m)


def chain_metrics(
    traj: Trajectory,
    world: World,
    target_lead: float,
    radius_u: float,
    radius_v: float,
    height_v: float,
    goal_tol: float = 1.0,
) -> dict:
    """The chain's metrics by exact geometry: each link's LOS share (the true cylinders) and the
    chain's (every link clear at once), collisions of every UAV's hull and the rover's over each
    step's swept segment, the least UAV–UAV distance, the highest UAV, the scout's lead along
    the route over the cruise (:func:`~mjlos.experiments.metrics.route_lead`: median, share
    within 10 % of ``target_lead``), the step's compute time; and under the names of
    :func:`~mjlos.experiments.metrics.episode_metrics` what ``mjlos compare`` tables
    (``los_fraction_exact`` the chain's, ``lead_m_median`` the scout's, ``path_length_m`` every
    vehicle's, stalls of the scout and the rover)."""
    x_u = traj.x_u if traj.x_u.ndim == 3 else traj.x_u[:, None]
    x_v = traj.x_v
    nodes = [x_v, *(x_u[:, i] for i in range(x_u.shape[1]))]
    links = np.stack([los_clear(nodes[j + 1], nodes[j], world.obstacles)
                      for j in range(len(nodes) - 1)], axis=1)  # fmt: skip
    col_u = sum(int(np.sum(step_collisions(x_u[:, i], world.obstacles, radius_u)))
                for i in range(x_u.shape[1]))  # fmt: skip
    col_v = int(np.sum(rover_step_collisions(x_v, world.obstacles, radius_v, height_v)))
    sep = np.inf
    for i in range(x_u.shape[1]):
        for j in range(i + 1, x_u.shape[1]):
            sep = min(sep, float(np.min(np.linalg.norm(x_u[:, i] - x_u[:, j], axis=1))))
    dist_v = np.linalg.norm(world.goal_v[:2] - x_v[:, :2], axis=1)
    cruise = dist_v > max(target_lead, goal_tol)
    scout, ground = x_u[:, -1], x_v * [1.0, 1.0, 0.0]
    away = (np.linalg.norm(scout - world.goal_u, axis=1) > goal_tol) | (dist_v > goal_tol)
    stalls = stall_windows(scout, ground, away, traj.dt)
    lead = lead_along_heading(scout, ground, world.goal_v)
    lead = lead[cruise] if cruise.any() else lead
    ct = traj.diagnostics["compute_time"]
    ct = ct[:-1] if traj.steps > 0 else ct
    length = sum(path_length(x_u[:, i]) for i in range(x_u.shape[1])) + path_length(ground)
    chain_los = float(np.mean(links.all(axis=1)))
    causes = [what for what, bad in (("collided", col_u + col_v), ("stalled", stalls),
              ("missed its goals", not traj.reached)) if bad]  # fmt: skip
    out = {
        "reached": bool(traj.reached),
        "steps": traj.steps,
        "time_s": float(traj.t[-1]),
        "los_chain": chain_los,
        "los_link": np.mean(links, axis=0).tolist(),
        "collisions": col_u + col_v,
        "collisions_uav": col_u,
        "collisions_ugv": col_v,
        "min_separation_m": sep if np.isfinite(sep) else None,
        "max_altitude_m": float(np.max(x_u[:, :, 2])),
        "compute_time_ms_median": float(1e3 * np.median(traj.diagnostics["compute_time"])),
        "route_lead_m_median": None,
        "route_lead_fraction": None,
        # the study's and mjlos compare's names: the chain's LOS, the scout's lead (eq. 4), ...
        "los_fraction_exact": chain_los,
        "lead_m_median": float(np.median(lead)),
        "stalled": bool(stalls),
        "exec_time_s": float(np.sum(ct)),
        "step_time_ms_mean": float(1e3 * np.mean(ct)),
        "step_time_ms_p95": float(1e3 * np.percentile(ct, 95)),
        "path_length_m": length,  # every vehicle's
        "cost_per_meter_ms_per_m": 1e3 * float(np.sum(ct)) / length if length > 0 else None,
        "smoothness_deg_uav": smoothness_deg(scout),
        "smoothness_deg_ugv": smoothness_deg(ground),
        "failure": ", ".join(causes),
    }
    if "centerline" in world.meta:
        lead = route_lead(world, x_u[:, -1], x_v)
        lead = lead[cruise] if cruise.any() else lead
        out["route_lead_m_median"] = float(np.median(lead))
        out["route_lead_fraction"] = float(np.mean(lead >= 0.9 * target_lead))
    return out


def chain_table(rows: list[dict]) -> str:
    """A Markdown table of chain episodes' metrics, one row per run."""
    head = ("| seed | K | fidelity | reached | collisions | chain LOS | per link | ray | "
            "lead→ median | within 10 % | min sep | steps |")  # fmt: skip
    lines = [head, "|" + "---|" * 12]
    for m in rows:
        ray = m.get("los_chain_ray")
        lines.append(
            f"| {m['seed']} | {m['relays']} | {m['fidelity']} | {m['reached']} | {m['collisions']}"
            f" | {100 * m['los_chain']:.1f} % | {' / '.join(f'{100 * x:.1f}' for x in m['los_link'])}"
            f" | {'—' if ray is None else f'{100 * ray:.1f} %'}"
            f" | {_num(m['route_lead_m_median'])} | {_pct(m['route_lead_fraction'])}"
            f" | {_num(m['min_separation_m'])} | {m['steps']} |"
        )
    return "\n".join(lines)


def _num(x) -> str:
    return "—" if x is None else f"{x:.1f}"


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.0f} %"


def chain_step_times(
    seeds=(0, 1, 2), relays: int = 1, preset: str = "canyon", repeat: int = 3, mission=None
) -> dict:
    """The step's cost of the chain of ``relays`` relays beside the single link (``K = 0``), in
    one run: each replays its own closed-loop rollout (``rollout`` fidelity) of ``preset``'s
    worlds ``seeds`` from a reset, the two alternate for ``repeat`` rounds after a warm-up, and
    each keeps its round of lowest median. Per step the wall time (``perf_counter_ns``) and the
    thread's CPU time (``thread_time_ns``, which a loaded machine moves far less) [µs]."""
    from mjlos.core.missions import get_mission, needs
    from mjlos.experiments.study import fidelity_config, vehicle_sizes

    mission = mission or get_mission(needs(preset).mission)
    cfg = fidelity_config(mission.config(preset=preset), "rollout")
    r_u, r_v, h_v = vehicle_sizes("rollout")
    sizes = dict(radius_u=r_u, radius_v=r_v, height_v=h_v)
    worlds = [mission.world(preset, s) for s in seeds]
    chain = ChainConfig(relays=max(relays, 1))

    def policy(world, k):
        if k:
            return ChainController.from_world(world, cfg, chain, **sizes)
        return Controller.from_world(world, cfg, **sizes)

    runs = {k: [(w, run_chain(w, k, "rollout", mission.config(preset=preset), chain).trajectory)
                for w in worlds] for k in (0, relays)}  # fmt: skip
    best: dict = {}
    for _ in range(repeat + 1):  # the first round warms up
        for k, episodes in runs.items():
            wall, cpu = [], []
            for world, tr in episodes:
                ctl = policy(world, k)
                for a, b in zip(tr.x_u[:-1], tr.x_v[:-1]):
                    t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
                    ctl.step(a, b)
                    cpu.append(time.thread_time_ns() - c0)
                    wall.append(time.perf_counter_ns() - t0)
            r = {"steps": len(wall), "wall_us": float(np.median(wall)) * 1e-3,
                 "cpu_us": float(np.median(cpu)) * 1e-3}  # fmt: skip
            if k not in best or r["wall_us"] < best[k]["wall_us"]:
                best[k] = r
    return {
        "preset": preset,
        "mission": mission.name,
        "seeds": list(seeds),
        "relays": relays,
        "single": best[0],
        "chain": best[relays],
        "wall_ratio": best[relays]["wall_us"] / best[0]["wall_us"],
        "cpu_ratio": best[relays]["cpu_us"] / best[0]["cpu_us"],
    }
