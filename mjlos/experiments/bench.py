"""What the controller and an episode cost, measured side by side: the library behind
``mjlos bench``.

- The controller step (dense world, N = 45, S = 50) on states replayed from real rollouts:
  through ``Controller.step`` and as the bare compiled call, and without the viewpoint search
  (``uav_goal="ahead"``, spec §7.5) for comparison.
- The same code interpreted (``NUMBA_DISABLE_JIT=1``, in a subprocess) on a few states.
- The step's cost as the obstacle count N, the segment samples S and the anchors M vary.
- Every registered method's step on its own closed-loop rollouts beside the paper's per-step
  times (Table 4); one Φ̄_pred (Section 3.4), the least a sampled candidate costs.
- A MuJoCo episode through the one episode loop, on the bare physics and through the
  dm_control task; the runs alternate and the fastest is kept.
- The sweep throughput of ``mjlos compare`` on local processes and through Ray.

Timings are wall-clock on a shared machine: compare the ratios, measured side by side. The
methods' steps are also timed in the thread's CPU time, whose ratios a loaded machine moves far
less (``method_steps``).
"""

from __future__ import annotations

import importlib.util
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from mjlos.baselines.common import LOSPredictor
from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller
from mjlos.core.diagnostics import DIAGNOSTICS
from mjlos.core.step import controller_step
from mjlos.core.world import WorldConfig, sample_world
from mjlos.experiments.compare import Sweep, throughput
from mjlos.experiments.episode import rollout, run_episode
from mjlos.experiments.methods import make_policy

__all__ = [
    "PAPER_STEP_MS",
    "RATIO_TOLERANCE",
    "STATED_CPU_RATIOS",
    "check_ratios",
    "episode_pair",
    "interpreted",
    "machine",
    "measure",
    "method_steps",
    "phi_pred_cost",
    "replay_states",
    "scaling_steps",
    "stats",
    "sweep_throughput",
    "time_compiled",
    "time_steps",
]


def machine() -> str:
    """The machine and the versions every figure is quoted with."""
    import mujoco
    import numba

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, python "
            f"{platform.python_version()}, mujoco {mujoco.__version__}, numba {numba.__version__}, "
            f"numpy {np.__version__}")  # fmt: skip


def replay_states(n: int, config: ControllerConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``n`` (x_u, x_v) states of the proposed controller's own rollout of dense world 0, the
    world it is timed in (repeated end to end when the rollout is shorter than ``n``)."""
    tr = rollout(sample_world("dense", 0), config)
    reps = -(-n // len(tr.x_u))
    x_u, x_v = np.tile(tr.x_u, (reps, 1))[:n], np.tile(tr.x_v, (reps, 1))[:n]
    return np.ascontiguousarray(x_u), np.ascontiguousarray(x_v)


def _per_call_us(call: Callable, x_u: np.ndarray, x_v: np.ndarray, repeat: int) -> np.ndarray:
    """Wall time [µs] of ``call(a, b)`` for each state ``(a, b)``, ``repeat`` passes."""
    clock = time.perf_counter_ns
    out = np.empty(len(x_u) * repeat)
    k = 0
    for _ in range(repeat):
        for a, b in zip(x_u, x_v):
            t0 = clock()
            call(a, b)
            out[k] = clock() - t0
            k += 1
    return out * 1e-3


def time_steps(ctl: Controller, x_u: np.ndarray, x_v: np.ndarray, repeat: int = 1) -> np.ndarray:
    """Per-step wall time of ``ctl.step`` [µs] over the states (after one warm-up call)."""
    ctl.step(x_u[0], x_v[0])
    ctl.reset()
    return _per_call_us(ctl.step, x_u, x_v, repeat)


def time_compiled(ctl: Controller, x_u: np.ndarray, x_v: np.ndarray) -> np.ndarray:
    """Per-step wall time of the bare compiled call (one preallocated record) [µs]."""
    out = np.zeros(1, DIAGNOSTICS)
    args = (*ctl.compiled_args(), out)
    clock = time.perf_counter_ns
    res = np.empty(len(x_u))
    for k, (a, b) in enumerate(zip(x_u, x_v)):
        t0 = clock()
        controller_step(a, b, *args)
        res[k] = clock() - t0
    return res * 1e-3


def stats(us: np.ndarray) -> dict:
    return {"median_us": float(np.median(us)), "p95_us": float(np.percentile(us, 95)),
            "min_us": float(us.min()), "max_us": float(us.max()), "steps": len(us)}  # fmt: skip


_INTERPRETED = """
import json, sys, time, numpy as np
from mjlos import Controller, sample_world
x = np.array(json.loads(sys.stdin.read()))
ctl = Controller.from_world(sample_world("dense", 0))
t = []
for row in x:
    t0 = time.perf_counter(); ctl.step(row[:3], row[3:]); t.append(time.perf_counter() - t0)
print(json.dumps({"median_us": 1e6 * float(np.median(t)), "steps": len(t)}))
"""


def interpreted(x_u: np.ndarray, x_v: np.ndarray) -> dict:
    """The same step under ``NUMBA_DISABLE_JIT=1`` (plain Python), in a fresh process."""
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    states = json.dumps(np.hstack([x_u, x_v]).tolist())
    r = subprocess.run([sys.executable, "-c", _INTERPRETED], input=states, env=env,
                       capture_output=True, text=True, check=True)  # fmt: skip
    return json.loads(r.stdout)


# Table 4's per-step times [ms] (i7-12700H).
PAPER_STEP_MS = {"proposed": 3.79, "apf": 4.32, "dwa": 4.39, "vo": 164.68}  # Table 4


# The step-time ratios the README states: each method's median step in the thread's CPU time over
# the proposed controller's, on their own kinematic rollouts of dense seeds 0-2 (`mjlos bench`;
# tests/test_readme.py keeps the README's row equal to these). `mjlos bench --check` measures
# them again and fails when one strays by more than RATIO_TOLERANCE either way: the quiet and
# loaded runs agreed within 1.02x (2026-12-23) and 1.06x (2026-12-24, CBF-LOS added), the
# same method on the two days within 1.04x; 1.5x is the bar of issue 21 and leaves room for
# another machine of the same kind.
STATED_CPU_RATIOS = {"proposed_pred": 2.1, "apf": 0.6, "cbf": 0.75, "dwa": 63.0, "vo": 126.0}
RATIO_TOLERANCE = 1.5


def check_ratios(methods: dict, stated: dict | None = None,
                 tolerance: float = RATIO_TOLERANCE) -> list[dict]:  # fmt: skip
    """Per stated method: ``{method, stated, measured, factor, ok}``, ``factor`` how far the
    measured CPU ratio (:func:`method_steps`' ``cpu_over_proposed``) is from the stated one
    (>= 1, either way) and ``ok`` whether it is within ``tolerance``."""
    out = []
    for m, want in (stated if stated is not None else STATED_CPU_RATIOS).items():
        got = methods[m]["cpu_over_proposed"]
        factor = max(got / want, want / got)
        out.append({"method": m, "stated": want, "measured": got, "factor": factor,
                    "ok": factor <= tolerance})  # fmt: skip
    return out


def method_steps(methods, seeds=(0, 1, 2), steps: int = 500, repeat: int = 3) -> dict:
    """Per-step compute time [µs] of each method on its own kinematic rollouts of dense worlds
    ``seeds`` (at most ``steps`` each), as wall time and as the thread's CPU time
    (``time.thread_time_ns``: what other processes on a loaded machine take from the wall
    clock does not count). Each method's states are recorded once, then replayed through its
    policy from a reset (the same calls in the same order): the methods alternate, ``repeat``
    rounds after a warm-up round, and each keeps its round with the lowest median wall time.
    The ratios are of medians, which interruptions move far less than the means."""
    worlds = [sample_world("dense", s) for s in seeds]
    policies = {m: [make_policy(m, w) for w in worlds] for m in methods}
    states = {
        m: [(np.asarray(tr.x_u), np.asarray(tr.x_v))
            for tr in (rollout(w, policy=p, max_steps=steps) for w, p in zip(worlds, policies[m]))]
        for m in methods
    }  # fmt: skip
    wall_ns, cpu_ns = time.perf_counter_ns, time.thread_time_ns
    best: dict = {}
    for _ in range(repeat + 1):  # the first round warms up
        for m in methods:
            wall, cpu = [], []
            for p, (x_u, x_v) in zip(policies[m], states[m]):
                p.reset()
                for a, b in zip(x_u[:-1], x_v[:-1]):
                    t0, c0 = wall_ns(), cpu_ns()
                    p.step(a, b)
                    c1, t1 = cpu_ns(), wall_ns()
                    wall.append(t1 - t0)
                    cpu.append(c1 - c0)
            w, c = np.array(wall) * 1e-3, np.array(cpu) * 1e-3
            r = {**stats(w), "mean_us": float(np.mean(w)), "cpu_median_us": float(np.median(c)),
                 "cpu_mean_us": float(np.mean(c))}  # fmt: skip
            if m not in best or r["median_us"] < best[m]["median_us"]:
                best[m] = r
    base = best.get("proposed")
    for m, r in best.items():
        r["over_proposed"] = r["median_us"] / base["median_us"] if base else None
        r["cpu_over_proposed"] = r["cpu_median_us"] / base["cpu_median_us"] if base else None
        paper = PAPER_STEP_MS.get(m)
        r["paper_ms"] = paper
        r["faster_than_paper"] = 1e3 * paper / r["median_us"] if paper else None
    return best


def phi_pred_cost(x_u: np.ndarray, x_v: np.ndarray, repeat: int = 1) -> np.ndarray:
    """Per-call wall time [µs] of one Φ̄_pred (H = 3 assessments, Section 3.4) from Python on the
    replayed states, each holding a 1 m/s command: what every sampled candidate of DWA-LOS and
    VO-LOS costs at least."""
    pred = LOSPredictor(sample_world("dense", 0).obstacles)
    v = np.array([1.0, 0.0, 0.0])
    pred(x_u[0], v, x_v[0], v)
    return _per_call_us(lambda a, b: pred(a, v, b, v), x_u, x_v, repeat)


def episode_pair(world, fidelity: str, steps: int, repeat: int) -> dict:
    """The same episode on the bare physics and through the task, alternated; fastest kept."""
    from mjlos.sim.physics import LOSPhysics
    from mjlos.tasks import make_environment
    from mjlos.tasks.plants import PhysicsPlant, TaskPlant

    cfg = ControllerConfig()
    plants = {
        "bare": PhysicsPlant(LOSPhysics.from_world(world, fidelity), cfg.dt),
        "task": TaskPlant(make_environment(world, fidelity, cfg, max_steps=steps)),
    }
    policy = Controller.from_world(world, cfg)
    best: dict = {}
    for _ in range(repeat + 1):  # the first round warms up
        for name, plant in plants.items():
            t0 = time.perf_counter()
            tr = run_episode(policy, plant, world.goal_u, world.goal_v, max_steps=steps)
            wall = time.perf_counter() - t0
            ctrl = float(np.sum(tr.diagnostics["compute_time"]))
            r = {"steps": tr.steps, "wall_ms": 1e3 * wall, "controller_ms": 1e3 * ctrl,
                 "plant_ms": 1e3 * plant.summary()["plant_time_s"]}  # fmt: skip
            if name not in best or r["wall_ms"] < best[name]["wall_ms"]:
                best[name] = r
    best["task_over_bare"] = best["task"]["wall_ms"] / best["bare"]["wall_ms"]
    return best


def scaling_steps(world, cfg: ControllerConfig, x_u: np.ndarray, x_v: np.ndarray) -> dict:
    """The step's cost [µs] on the states as the obstacle count N (``by_N``; the field grown to
    keep the density), the segment samples S (``by_S``) and the eq. 35 anchors M
    (``by_anchors``) vary."""
    out: dict = {"by_N": {}, "by_S": {}, "by_anchors": {}}
    for n in (15, 30, 45, 90):
        w = sample_world(WorldConfig(n_obstacles=n, field_size=100.0 * np.sqrt(max(n, 45) / 45)), 0)
        out["by_N"][n] = stats(time_steps(Controller.from_world(w, cfg), x_u, x_v))
    for s in (25, 50, 100, 200):
        c = ControllerConfig(n_samples=s)
        out["by_S"][s] = stats(time_steps(Controller.from_world(world, c), x_u, x_v))
    for m in (3, 5, 10, 20):
        c = ControllerConfig(
            eigen_design="eq35", anchors=tuple(np.round(np.linspace(0, 0.99, m), 4))
        )
        out["by_anchors"][m] = stats(time_steps(Controller.from_world(world, c), x_u, x_v))
    return out


def measure(
    steps: int = 2000,
    repeat: int = 3,
    interpreted_states: int = 20,
    scaling: bool = True,
    methods: Sequence[str] = ("proposed", "proposed_pred", "apf", "dwa", "vo"),
    episode: int = 462,
) -> dict:
    """Everything ``mjlos bench`` reports, measured side by side: the controller step on
    ``steps`` replayed states (``repeat`` passes), the bare compiled call, the step without
    the viewpoint search; ``interpreted_states`` states without the JIT (0: skip); with
    ``scaling`` the step as N, S and the anchors vary; each of ``methods`` on its own rollouts
    and one Φ̄_pred; and an ``episode``-step MuJoCo episode per fidelity (0: skip)."""
    x_u, x_v = replay_states(steps)
    world = sample_world("dense", 0)
    cfg = ControllerConfig()
    t0 = time.perf_counter()
    ctl = Controller.from_world(world, cfg)
    ctl.step(x_u[0], x_v[0])
    res: dict = {
        "machine": machine(),
        "N": len(world.obstacles),
        "S": cfg.n_samples,
        "first_call_s": time.perf_counter() - t0,
        "step": stats(time_steps(ctl, x_u, x_v, repeat)),
        "compiled_call": stats(
            np.concatenate([time_compiled(ctl, x_u, x_v) for _ in range(repeat)])
        ),
    }
    ahead = Controller.from_world(world, ControllerConfig(uav_goal="ahead"))
    res["step_no_search"] = stats(time_steps(ahead, x_u, x_v, repeat))
    if interpreted_states:
        res["interpreted"] = interpreted(x_u[:interpreted_states], x_v[:interpreted_states])
    if scaling:
        res.update(scaling_steps(world, cfg, x_u[:1000], x_v[:1000]))
    if methods:
        res["methods"] = method_steps(methods, repeat=repeat)
        res["phi_pred"] = stats(phi_pred_cost(x_u, x_v, repeat))
    if episode:
        res["episode"] = {
            f: episode_pair(world, f, episode, repeat) for f in ("kinematic", "dynamic")
        }
    return res


def sweep_throughput(seeds: int, fidelity: str = "rollout", repeat: int = 1) -> list[dict]:
    """:func:`mjlos.experiments.compare.throughput` of dense seeds ``0..seeds-1`` x (proposed,
    no_los_mod) at ``--jobs 1``, ``--jobs 2`` and, where Ray is installed, a local Ray runtime
    of 2 CPUs, each sweep into a temporary folder."""
    sweep = Sweep(seeds=tuple(range(seeds)), methods=("proposed", "no_los_mod"), fidelity=fidelity)
    settings = [("process", 1), ("process", 2)]
    if importlib.util.find_spec("ray") is not None:
        settings.append(("ray", 2))
    with tempfile.TemporaryDirectory() as tmp:
        return throughput(sweep, settings, tmp, repeat)


class _GymRunner:
    """One Gymnasium environment of task ``name`` under random actions, stepped in blocks."""

    def __init__(self, name: str, kw: dict, seed: int = 0) -> None:
        from mjlos.tasks import gym as mjlos_gym

        self._rng = np.random.default_rng(seed)
        self._env = mjlos_gym.make(name, seed=seed, **kw)
        self._env.reset(seed=seed)

    def __call__(self, steps: int) -> float:
        """Steps/s over ``steps`` steps, episodes reset as they end."""
        env, a = self._env, self._rng.uniform(-1, 1, (steps, 5))
        t0 = time.perf_counter()
        for i in range(steps):
            _, _, term, trunc, _ = env.step(a[i])
            if term or trunc:
                env.reset()
        return steps / (time.perf_counter() - t0)

    def close(self) -> None:
        self._env.close()


def _make_in_worker(name: str, seed: int, kw: dict):
    """An ``AsyncVectorEnv`` worker's environment, SIGINT ignored in the worker (forked ones
    also start inside ``SIGINT_HOLD.held_back``; spawned ones need this). Gymnasium builds the
    first one in the main process too, which keeps its Ctrl-C."""
    from mjlos.tasks import gym as mjlos_gym
    from mjlos.tasks.worker_link import ignore_sigint

    ignore_sigint()
    return mjlos_gym.make(name, seed=seed, **kw)


def _ceiling_process(conn, name: str, kw: dict, seed: int) -> None:
    from mjlos.tasks.worker_link import ignore_sigint

    ignore_sigint()  # a Ctrl-C is the main process's: its one line, exit 130
    runner = _GymRunner(name, kw, seed)
    try:
        while (steps := conn.recv()) is not None:
            t0 = time.perf_counter()  # CLOCK_MONOTONIC: one clock for every process
            runner(steps)
            conn.send((t0, time.perf_counter()))
    except (EOFError, BrokenPipeError):  # the main process has gone: so does this one
        pass
    finally:
        runner.close()


class _Ceiling:
    """``n`` single environments, each in a process of its own, stepped at once: their steps
    over the wall time from the first start to the last end."""

    def __init__(self, n: int, name: str, kw: dict) -> None:
        import multiprocessing as mp

        from mjlos.tasks.worker_link import SIGINT_HOLD

        self._conns, self._procs = [], []
        with SIGINT_HOLD.held_back():  # as the vector envs' workers: no Ctrl-C lost in a fork
            for i in range(n):
                parent, child = mp.Pipe()
                p = mp.Process(target=_ceiling_process, args=(child, name, kw, i), daemon=True)
                p.start()
                self._conns.append(parent)
                self._procs.append(p)
        self(50)  # each builds its environment and takes its first steps

    def __call__(self, steps: int) -> float:
        for c in self._conns:
            c.send(steps)
        spans = [c.recv() for c in self._conns]
        return len(spans) * steps / (max(e for _, e in spans) - min(s for s, _ in spans))

    def close(self) -> None:
        for c, p in zip(self._conns, self._procs):
            try:
                c.send(None)
            except OSError:  # it has died already
                pass
            p.join(timeout=10)
            if p.is_alive():
                p.terminate()


def env_throughput(fidelity: str = "kinematic", steps: int = 2000, repeat: int = 9,
                   workers: int = 2, envs_per_worker: int = 16,
                   task: str = "recon_dense_{fidelity}") -> dict:  # fmt: skip
    """Environment steps per second on one task, side by side: the bare MuJoCo scene (commands
    held for Δt, one ``mj_ray``: the floor), the dm_env task, the Gymnasium environment, and
    vector environments of ``workers × envs_per_worker`` copies:
    :class:`~mjlos.tasks.vector.BatchedSyncVectorEnv` (``make_vector(..., workers=1)``: Gymnasium's
    ``SyncVectorEnv``, batching faster), Gymnasium's ``AsyncVectorEnv`` (one process per copy) and
    :class:`~mjlos.tasks.vector.WorkerVectorEnv` (``workers`` processes); and the machine's
    ceiling for them, ``workers`` single environments in as many processes at once, with no
    communication (their steps over the wall time from the first start to the last end).
    Random normalised actions, episodes reset as they end; each configuration is built once,
    then timed for about ``steps`` steps in each of ``repeat`` rounds, the order reversed every
    other round, the single environment always next to ``WorkerVectorEnv``. ``steps_per_s`` is
    each configuration's median over the rounds, ``over_single`` the median of its ratios to the
    single environment's steps/s in the same round (a ratio of neighbours in time: this
    machine's speed drifts by up to 2x within a minute), ``spread`` their least and greatest."""
    import gymnasium

    from mjlos import tasks
    from mjlos.tasks.vector import make_vector

    name = task.format(fidelity=fidelity)
    kw = dict(normalize_actions=True, flatten=True)
    rng = np.random.default_rng(0)
    n_vec = workers * envs_per_worker
    opened: list = []

    def raw():
        env = tasks.load(name, seed=0)
        ph = env.physics
        n_sub = max(1, round(env.control_timestep() / ph.model.opt.timestep))
        ph.reset_to_start()

        def run(k: int) -> float:
            a = rng.uniform(-1, 1, (k, 5)) * 2.0
            t0 = time.perf_counter()
            for i in range(k):
                if i % 400 == 0:
                    ph.reset_to_start()
                ph.set_command(a[i, :3], a[i, 3:])
                ph.step(n_sub)
                ph.los_ray()
            return k / (time.perf_counter() - t0)

        return run

    def dm():
        env = tasks.load(name, seed=0, normalize_actions=True)
        env.reset()

        def run(k: int) -> float:
            a = rng.uniform(-1, 1, (k, 5))
            t0 = time.perf_counter()
            for i in range(k):
                env.step(a[i])  # a step after the last one is the next episode's reset
            return k / (time.perf_counter() - t0)

        return run

    def gym():
        runner = _GymRunner(name, kw)
        opened.append(runner)
        return runner

    def ceiling():
        runner = _Ceiling(workers, name, kw)
        opened.append(runner)
        return runner

    def vector(kind: str):
        def build():
            if kind == "async":
                from functools import partial

                from mjlos.tasks.worker_link import SIGINT_HOLD

                fns = [partial(_make_in_worker, name, i, kw) for i in range(n_vec)]
                with SIGINT_HOLD.held_back():  # no Ctrl-C lost in a fork, or killing a worker
                    env = gymnasium.vector.AsyncVectorEnv(fns)  # before it ignores SIGINT
                    opened.append(env)
            else:
                env = make_vector(name, n_vec, workers if kind == "workers" else 1, seed=0, **kw)
                opened.append(env)
            env.reset(seed=0)
            for _ in range(20):  # the workers' first steps (page faults, caches)
                env.step(rng.uniform(-1, 1, (n_vec, 5)))

            def run(k: int) -> float:
                rounds = max(1, k // n_vec)
                a = rng.uniform(-1, 1, (rounds, n_vec, 5))
                t0 = time.perf_counter()
                for i in range(rounds):
                    env.step(a[i])
                return rounds * n_vec / (time.perf_counter() - t0)

            return run

        return build

    # the single environment beside WorkerVectorEnv: every round times them one after the other
    builders = {"mujoco": raw, "dm_env": dm, "ceiling": ceiling, "sync": vector("sync"),
                "async": vector("async"), "gymnasium": gym, "workers": vector("workers")}  # fmt: skip
    rates: dict[str, list[float]] = {k: [] for k in builders}
    interrupted = False
    try:
        runners = {k: build() for k, build in builders.items()}
        for r in range(repeat):
            for k in list(runners)[:: 1 if r % 2 == 0 else -1]:
                rates[k].append(runners[k](steps))
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        with warnings.catch_warnings():
            if interrupted:  # AsyncVectorEnv warns of the step it was waiting for
                warnings.simplefilter("ignore")
            for thing in opened:
                if interrupted and isinstance(thing, gymnasium.vector.AsyncVectorEnv):
                    # its close would wait for the answers the interrupted step already read
                    thing.close(terminate=True)
                else:
                    thing.close()
    ratios = {k: np.array(v) / np.array(rates["gymnasium"]) for k, v in rates.items()}
    return {
        "task": name,
        "fidelity": fidelity,
        "machine": machine(),
        "envs": n_vec,
        "workers": workers,
        "rounds": repeat,
        "steps_per_s": {k: float(np.median(v)) for k, v in rates.items()},
        "over_single": {k: float(np.median(v)) for k, v in ratios.items()},
        "spread": {k: (float(v.min()), float(v.max())) for k, v in ratios.items()},
    }
