"""Running episodes and resumable studies over seeds: the library behind ``mjlos run``.

``run(world, RunOptions(...)) -> Episode`` runs one method in one world at one fidelity
(``"rollout"``: the pure kinematic plant; ``"kinematic"``/``"dynamic"``: MuJoCo through the
dm_control task) and measures it. ``save(episode, folder)`` writes it. ``run_study`` runs many
seeds, appending each finished row to ``results.jsonl`` at once, and resumes from it: a row is
reused only if it was made with exactly the same options (its ``run_key``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mjlos.config import ControllerConfig
from mjlos.episode import KinematicPlant, Trajectory, run_episode
from mjlos.errors import InputError
from mjlos.io import (
    atomic_savez,
    atomic_write_json,
    atomic_write_text,
    ensure_writable_dir,
    to_json,
)
from mjlos.methods import METHODS, make_policy, method_config
from mjlos.metrics import derived_columns, episode_metrics, failure_cause
from mjlos.missions import Mission
from mjlos.scenarios import NoisyPolicy, Scene, noise_buffer, scenario, scenario_noise
from mjlos.world import World

__all__ = [
    "FIDELITIES",
    "Episode",
    "Job",
    "RunOptions",
    "load_rows",
    "run",
    "run_job",
    "run_jobs",
    "run_study",
    "save",
]

FIDELITIES = ("rollout", "kinematic", "dynamic")


@dataclass(frozen=True)
class RunOptions:
    """Everything besides the world that changes an episode's result (the resume key)."""

    method: str = "proposed"
    fidelity: str = "kinematic"
    max_steps: int = 4000  # Section 3.3
    goal_tol: float = 1.0  # m
    stop_on_collision: bool = False
    config: ControllerConfig = field(default_factory=ControllerConfig)  # shared by all methods
    noise: float = 0.0  # localisation noise the policy sees, std per axis [m] (scenario "noisy")

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InputError(f"method: expected one of {', '.join(METHODS)}, got {self.method!r}")
        if self.fidelity not in FIDELITIES:
            raise InputError(f"fidelity: expected one of {FIDELITIES}, got {self.fidelity!r}")
        m = self.max_steps
        if isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= 10_000_000:
            raise InputError(f"max_steps: expected an integer in [1, 10000000], got {m!r}")
        g = self.goal_tol
        if isinstance(g, bool) or not isinstance(g, (int, float)) or not 0 < g < 1e3:
            raise InputError(f"goal_tol: expected a number in (0, 1000) m, got {g!r}")
        n = self.noise
        if isinstance(n, bool) or not isinstance(n, (int, float)) or not 0 <= n < 100:
            raise InputError(f"noise: expected a std in [0, 100) m, got {n!r}")
        if not isinstance(self.config, ControllerConfig):
            raise InputError(
                f"config: expected a ControllerConfig, got {type(self.config).__name__}"
            )

    def key(self) -> dict:
        return json.loads(to_json(dataclasses.asdict(self), indent=None))


@dataclass(frozen=True, eq=False)
class Episode:
    """One finished episode: where, how, what happened, and the measures."""

    world: World
    options: RunOptions
    trajectory: Trajectory
    metrics: dict


def world_key(world: World) -> str:
    """A short hash of the scenario (obstacles, starts, goals, bounds)."""
    return hashlib.sha256(world.to_json().encode()).hexdigest()[:12]


def run_key(world: World, options: RunOptions) -> str:
    """A short hash of everything that decides a row: the scenario and the options."""
    text = to_json({"world": world_key(world), "options": options.key()}, indent=None)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _plant(world: World, options: RunOptions, cfg: ControllerConfig):
    if options.fidelity == "rollout":
        return KinematicPlant(world, cfg.dt)
    from mjlos.tasks import make_environment  # MuJoCo only when a MuJoCo fidelity is asked for
    from mjlos.tasks.plants import TaskPlant

    env = make_environment(
        world,
        options.fidelity,
        options.config,  # the task's observation uses the shared config, whatever the method
        max_steps=options.max_steps,
        goal_tol=options.goal_tol,
        stop_on_collision=options.stop_on_collision,
    )
    return TaskPlant(env)


def run(
    world: World, options: RunOptions | None = None, on_step: Callable | None = None
) -> Episode:
    """Run ``options.method`` in ``world`` at ``options.fidelity`` and measure the episode."""
    opts = options if options is not None else RunOptions()
    size = vehicle_sizes(opts.fidelity)
    r_u, r_v, h_v = size
    world.validate(0.0, r_u, r_v, h_v)  # no vehicle starts or ends inside an obstacle
    shared = fidelity_config(opts.config, opts.fidelity)
    if opts.noise:  # the buffer covers the noise bound (scenario "noisy")
        shared = dataclasses.replace(shared, buffer=shared.buffer + noise_buffer(opts.noise))
    cfg = method_config(opts.method, shared)
    policy = make_policy(opts.method, world, shared, radius_u=r_u, radius_v=r_v, height_v=h_v)
    if opts.noise:
        policy = NoisyPolicy(policy, opts.noise, world.seed or 0)
    plant = _plant(world, opts, cfg)
    scene = Scene(world) if world.dynamic else None
    traj = run_episode(
        policy, plant, world.goal_u, world.goal_v, opts.max_steps, opts.goal_tol, on_step, scene
    )
    if scene is not None:  # where the occluders appeared: the world the episode happened in
        world = scene.realised()
    m = episode_metrics(
        traj, world, _target_lead(cfg), r_u, r_v, goal_tol=opts.goal_tol, height_v=h_v
    )
    m.update(plant.summary())
    if "los_ray" in traj.extras:
        m["los_fraction_ray"] = float(np.mean(traj.extras["los_ray"]))
    m.update(
        seed=world.seed,
        preset=world.preset,
        method=opts.method,
        fidelity=opts.fidelity,
        run_key=run_key(world, opts),
    )
    m["failure"] = failure_cause(traj, world, m, r_u, r_v, h_v)
    return Episode(world, opts, traj, m)


def fidelity_config(config: ControllerConfig, fidelity: str) -> ControllerConfig:
    """``config`` with what the fidelity's vehicles need: for the dynamic quadrotor the command
    limits of its onboard controller (:meth:`mjlos.vehicles.QuadrotorGains.command_limits`),
    unless ``config`` sets them itself; the kinematic vehicles follow any command."""
    if fidelity != "dynamic" or config.accel_limit_u or config.approach_accel_u:
        return config
    from mjlos.vehicles import QuadrotorGains  # the dynamic airframe's onboard gains

    return dataclasses.replace(config, **QuadrotorGains().command_limits())


def vehicle_sizes(fidelity: str):
    """The vehicles' sizes at a fidelity, read from its models (:func:`mjlos.mjcf.vehicle_sizes`;
    the rollout uses the kinematic ones)."""
    from mjlos import mjcf  # reads the vehicle assets with MuJoCo

    return mjcf.vehicle_sizes("kinematic" if fidelity == "rollout" else fidelity)


def _target_lead(cfg: ControllerConfig) -> float:
    return 0.0 if cfg.uav_goal == "independent" else float(cfg.lead)


def save(episode: Episode, folder: str | os.PathLike) -> Path:
    """``scenario.json``, ``world.xml`` (MuJoCo runs), ``trajectory.npz`` and ``metrics.json``
    (with the controller configuration the run actually used), each atomically; the metrics
    last, so their presence means the folder is complete."""
    out = ensure_writable_dir(folder, "folder")
    world, opts, traj = episode.world, episode.options, episode.trajectory
    used = method_config(opts.method, fidelity_config(opts.config, opts.fidelity))
    world.save(out / "scenario.json")
    if opts.fidelity != "rollout":
        from mjlos import mjcf

        atomic_write_text(out / "world.xml", mjcf.to_xml(world, opts.fidelity))
    derived = derived_columns(traj, world, vehicle_sizes(opts.fidelity).height_v)
    atomic_savez(out / "trajectory.npz", **{**traj.columns(), **derived})
    atomic_write_json(
        out / "metrics.json",
        {**episode.metrics, "options": opts.key(), "config": dataclasses.asdict(used)},
    )
    return out


def load_rows(path: Path) -> tuple[list[dict], list[str]]:
    """The rows of a ``results.jsonl`` and a note for each line that is not one (skipped)."""
    if path.is_dir():
        raise InputError(f"{path}: expected a results file, found a directory")
    rows, notes = [], []
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None
    for i, raw in enumerate(data.split(b"\n"), 1):
        if not raw.strip():
            continue
        try:
            r = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
            notes.append(f"line {i}: not a JSON row (cut short by an interruption?)")
            continue
        if not isinstance(r, dict) or not isinstance(r.get("seed"), int) or "run_key" not in r:
            notes.append(f"line {i}: not a result row")
            continue
        rows.append(r)
    return rows, notes


def run_study(
    seeds: Iterable[int],
    world_for_seed: Callable[[int], World],
    options: RunOptions,
    out: Path | None = None,
    on_row: Callable[[dict, bool], None] | None = None,
) -> list[dict]:
    """Run every seed; with ``out``, append each finished row to ``out/results.jsonl`` at once
    and reuse the rows already there that have the same ``run_key`` (same scenario, same
    options). Rows made with other options are refused, naming the difference.

    ``on_row(row, reused)`` is called as each seed is done.
    """
    done: dict[int, dict] = {}
    log = None
    if out is not None:
        path = Path(out) / "results.jsonl"
        if path.exists():
            rows, _notes = load_rows(path)
            for r in rows:
                done[r["seed"]] = r
        log = path.open("a", encoding="utf-8")
        if path.stat().st_size and not path.read_bytes().endswith(b"\n"):
            log.write("\n")  # close a line cut short by an interruption
    results = []
    try:
        for s in seeds:
            world = world_for_seed(s)
            key = run_key(world, options)
            row = done.get(s)
            if row is not None and row["run_key"] != key:
                raise InputError(
                    f"{out}/results.jsonl: seed {s} was run with other options or another "
                    f"scenario (run_key {row['run_key']} != {key}); use another --out folder"
                )
            reused = row is not None
            if not reused:
                row = run(world, options).metrics
                done[s] = row
                if log is not None:
                    log.write(to_json(row, indent=None) + "\n")
                    log.flush()
            results.append(row)
            if on_row is not None:
                on_row(row, reused)
    finally:
        if log is not None:
            log.close()
    return results


@dataclass(frozen=True)
class Job:
    """One episode to run anywhere: the world is rebuilt from its recipe in the worker."""

    preset: str
    seed: int
    mission: Mission
    options: RunOptions
    tag: dict = field(default_factory=dict)  # carried into the row (e.g. the sweep's cell)
    kind: str = "plain"  # the scenario kind (:data:`mjlos.scenarios.KINDS`)

    def world(self) -> World:
        return scenario(self.kind, self.preset, self.seed, self.mission)[0]

    def episode_options(self) -> RunOptions:
        """The options with the kind's localisation noise."""
        noise = scenario_noise(self.kind)
        return dataclasses.replace(self.options, noise=noise) if noise else self.options


def run_job(job: Job) -> dict:
    """The metrics row of one job; an exception is recorded in the row (``error``), not raised,
    so a sweep goes on."""
    try:
        row = run(job.world(), job.episode_options()).metrics
    except Exception as e:
        row = {"seed": job.seed, "preset": job.preset, "method": job.options.method,
               "error": f"{type(e).__name__}: {e}"}  # fmt: skip
    return {**row, "mission": job.mission.name, "kind": job.kind, **job.tag}


def run_jobs(jobs: list[Job], n_jobs: int = 1, on_done: Callable | None = None) -> list[dict]:
    """Every job's row, in order; ``n_jobs > 1`` runs them in a local process pool.
    ``on_done(row)`` is called as each finishes (in order)."""
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs < 1:
        raise InputError(f"jobs: expected an integer >= 1, got {n_jobs!r}")
    rows = []
    if n_jobs == 1:
        for job in jobs:
            rows.append(run_job(job))
            if on_done is not None:
                on_done(rows[-1])
        return rows
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(n_jobs) as pool:
        for row in pool.map(run_job, jobs, chunksize=max(1, len(jobs) // (8 * n_jobs))):
            rows.append(row)
            if on_done is not None:
                on_done(row)
    return rows
