"""``mjlos bench``: what the controller and an episode cost, measured side by side in one run.

- The controller step (dense world, N = 45, S = 50) on states replayed from real rollouts:
  through ``Controller.step`` and as the bare compiled call, median / P95 / min / max, and
  without the viewpoint search (``uav_goal="ahead"``, the goal straight ahead) for comparison.
- The same code interpreted (``NUMBA_DISABLE_JIT=1``, in a subprocess) on a few states.
- The step's cost as the obstacle count N, the segment samples S and the anchors M vary.
- Every registered method's step on its own closed-loop rollouts (dense worlds 0, 1, 2): the
  proposed controller beside the baselines APF-LOS, DWA-LOS and VO-LOS, with the ratios and the
  paper's per-step times (Table 4); methods alternate and each keeps its fastest round.
- A MuJoCo episode of ``--episode`` steps through the one episode loop, on the bare physics and
  through the dm_control task, both fidelities; the runs alternate and the fastest of
  ``--repeat`` is kept.

Timings are wall-clock on a shared machine: compare the ratios, measured side by side.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

from mjlos.baselines.common import LOSPredictor
from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller
from mjlos.core.diagnostics import DIAGNOSTICS
from mjlos.core.step import controller_step
from mjlos.core.world import WorldConfig, sample_world
from mjlos.errors import InputError
from mjlos.experiments.episode import rollout, run_episode
from mjlos.experiments.methods import make_policy
from mjlos.tools.common import ascii_int


def replay_states(n: int, config: ControllerConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``n`` (x_u, x_v) states of the proposed controller's own rollout of dense world 0, the
    world it is timed in (repeated end to end when the rollout is shorter than ``n``)."""
    tr = rollout(sample_world("dense", 0), config)
    reps = -(-n // len(tr.x_u))
    x_u, x_v = np.tile(tr.x_u, (reps, 1))[:n], np.tile(tr.x_v, (reps, 1))[:n]
    return np.ascontiguousarray(x_u), np.ascontiguousarray(x_v)


def time_steps(ctl: Controller, x_u: np.ndarray, x_v: np.ndarray, repeat: int = 1) -> np.ndarray:
    """Per-step wall time of ``ctl.step`` [µs] over the states (after one warm-up call)."""
    ctl.step(x_u[0], x_v[0])
    ctl.reset()
    clock = time.perf_counter_ns
    out = np.empty(len(x_u) * repeat)
    k = 0
    for _ in range(repeat):
        for a, b in zip(x_u, x_v):
            t0 = clock()
            ctl.step(a, b)
            out[k] = clock() - t0
            k += 1
    return out * 1e-3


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


def method_steps(methods, seeds=(0, 1, 2), steps: int = 500, repeat: int = 3) -> dict:
    """Per-step compute time [µs] of each method on its own kinematic rollouts of dense worlds
    ``seeds`` (at most ``steps`` each): the methods alternate, ``repeat`` rounds, and each keeps
    the round with the lowest median. The ratios are of medians, which a shared machine's
    interruptions move far less than the means."""
    worlds = [sample_world("dense", s) for s in seeds]
    policies = {m: [make_policy(m, w) for w in worlds] for m in methods}
    best: dict = {}
    for _ in range(repeat + 1):  # the first round warms up
        for m in methods:
            ct = np.concatenate([
                rollout(w, policy=p, max_steps=steps).diagnostics["compute_time"][:-1]
                for w, p in zip(worlds, policies[m])
            ]) * 1e6  # fmt: skip
            r = {**stats(ct), "mean_us": float(np.mean(ct))}
            if m not in best or r["median_us"] < best[m]["median_us"]:
                best[m] = r
    for m, r in best.items():
        r["over_proposed"] = (
            r["median_us"] / best["proposed"]["median_us"] if "proposed" in best else None
        )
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
    clock = time.perf_counter_ns
    out = np.empty(len(x_u) * repeat)
    k = 0
    for _ in range(repeat):
        for a, b in zip(x_u, x_v):
            t0 = clock()
            pred(a, v, b, v)
            out[k] = clock() - t0
            k += 1
    return out * 1e-3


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


def _sweep_bench(args) -> int:
    """Sweep throughput at --jobs 1, --jobs 2 and through a local Ray runtime of 2 CPUs."""
    import importlib.util
    import tempfile

    from mjlos.experiments.compare import Sweep, throughput

    if args.sweep < 1 or args.repeat < 1:
        raise InputError(f"--sweep >= 1 and --repeat >= 1 expected, got {args.sweep}/{args.repeat}")
    sweep = Sweep(seeds=tuple(range(args.sweep)), methods=("proposed", "no_los_mod"),
                  fidelity=args.sweep_fidelity)  # fmt: skip
    settings = [("process", 1), ("process", 2)]
    if importlib.util.find_spec("ray") is not None:
        settings.append(("ray", 2))
    with tempfile.TemporaryDirectory() as tmp:
        res = throughput(sweep, settings, tmp, args.repeat)
    if args.json:
        print(
            json.dumps(
                {"machine": platform.processor() or platform.machine(), "sweep": res}, indent=1
            )
        )
        return 0
    base = res[0]["runs_per_s"]
    print(f"sweep throughput: dense seeds 0-{args.sweep - 1} x (proposed, no_los_mod), "
          f"{args.sweep_fidelity}, {os.cpu_count()} cores (fastest of {args.repeat})")  # fmt: skip
    for r in res:
        extra = f", runtime start {r['init_s']:.1f} s not counted" if r["backend"] == "ray" else ""
        print(f"  {r['backend']:<7} --jobs {r['jobs']}: {r['runs']} runs in {r['wall_s']:.2f} s = "
              f"{r['runs_per_s']:.2f} runs/s ({r['runs_per_s'] / base:.2f}x --jobs 1){extra}")  # fmt: skip
    if len(res) < 3:
        print("  ray: not installed (pip install 'mjlos[ray]')")
    return 0


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="mjlos bench",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--steps", type=ascii_int, default=2000, help="states replayed (default 2000)")
    p.add_argument(
        "--repeat", type=ascii_int, default=3, help="repetitions, fastest kept (default 3)"
    )
    p.add_argument("--interpreted", type=ascii_int, default=20, metavar="STATES",
                   help="states run with NUMBA_DISABLE_JIT=1 (default 20; 0: skip)")  # fmt: skip
    p.add_argument("--no-scaling", action="store_true", help="skip the N / S / anchor sweeps")
    p.add_argument("--methods", default="proposed,proposed_pred,apf,dwa,vo",
                   help="methods timed side by side on their own rollouts ('' to skip)")  # fmt: skip
    p.add_argument("--episode", type=ascii_int, default=462, metavar="STEPS",
                   help="MuJoCo episode length, bare physics vs task (default 462; 0: skip)")  # fmt: skip
    p.add_argument("--sweep", type=ascii_int, default=0, metavar="SEEDS",
                   help="instead: sweep throughput (runs/s) of mjlos compare on this many dense seeds "
                   "x (proposed, no_los_mod) at --jobs 1, --jobs 2 and through Ray")  # fmt: skip
    p.add_argument(
        "--sweep-fidelity", choices=("rollout", "kinematic", "dynamic"), default="rollout"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--viz", action="store_true",
                   help="instead: what the viz costs (video frames/s, mjlos run --save, live "
                   "logging, replay; python -m mjlos.viz.bench)")  # fmt: skip
    args = p.parse_args(argv)
    if args.sweep:
        return args  # mjlos bench --sweep: checked by _sweep_bench
    if not (
        10 <= args.steps <= 10**6
        and 1 <= args.repeat <= 100
        and 0 <= args.episode <= 10**6
        and 0 <= args.interpreted <= 10**5
    ):
        raise InputError(
            "--steps in [10, 10^6], --repeat in [1, 100], --episode in [0, 10^6], --interpreted "
            f"in [0, 10^5] expected, got {args.steps}/{args.repeat}/{args.episode}/{args.interpreted}"
        )
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    if args.sweep:
        return _sweep_bench(args)
    if args.viz:
        from mjlos.viz import bench as viz_bench

        return viz_bench.main([])
    x_u, x_v = replay_states(args.steps)
    world = sample_world("dense", 0)
    cfg = ControllerConfig()
    t0 = time.perf_counter()
    ctl = Controller.from_world(world, cfg)
    ctl.step(x_u[0], x_v[0])
    res: dict = {
        "machine": f"{platform.processor() or platform.machine()}, python {platform.python_version()}",
        "N": len(world.obstacles),
        "S": cfg.n_samples,
        "first_call_s": time.perf_counter() - t0,
        "step": stats(time_steps(ctl, x_u, x_v, args.repeat)),
        "compiled_call": stats(
            np.concatenate([time_compiled(ctl, x_u, x_v) for _ in range(args.repeat)])
        ),
    }
    ahead = Controller.from_world(world, ControllerConfig(uav_goal="ahead"))
    res["step_no_search"] = stats(time_steps(ahead, x_u, x_v, args.repeat))
    if args.interpreted:
        res["interpreted"] = interpreted(x_u[: args.interpreted], x_v[: args.interpreted])
    if not args.no_scaling:
        sub_u, sub_v = x_u[:1000], x_v[:1000]
        res["by_N"] = {}
        for n in (15, 30, 45, 90):
            w = sample_world(
                WorldConfig(n_obstacles=n, field_size=100.0 * np.sqrt(max(n, 45) / 45)), 0
            )
            res["by_N"][n] = stats(time_steps(Controller.from_world(w, cfg), sub_u, sub_v))
        res["by_S"] = {}
        for s in (25, 50, 100, 200):
            c = ControllerConfig(n_samples=s)
            res["by_S"][s] = stats(time_steps(Controller.from_world(world, c), sub_u, sub_v))
        res["by_anchors"] = {}
        for m in (3, 5, 10, 20):
            c = ControllerConfig(
                eigen_design="eq35", anchors=tuple(np.round(np.linspace(0, 0.99, m), 4))
            )
            res["by_anchors"][m] = stats(time_steps(Controller.from_world(world, c), sub_u, sub_v))
    methods = [m for m in args.methods.split(",") if m]
    if methods:
        res["methods"] = method_steps(methods, repeat=args.repeat)
        res["phi_pred"] = stats(phi_pred_cost(x_u, x_v, args.repeat))
    if args.episode:
        res["episode"] = {
            f: episode_pair(world, f, args.episode, args.repeat) for f in ("kinematic", "dynamic")
        }

    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    print(f"controller step, dense world N = {res['N']}, S = {res['S']}  ({res['machine']})")
    print(f"first call (compile, or load from the cache): {res['first_call_s']:.2f} s")
    print(f"{'':<22} {'steps':>6} {'median µs':>10} {'P95 µs':>9} {'min µs':>8} {'max µs':>9}")
    for key, label in (("step", "Controller.step"), ("compiled_call", "compiled call alone"),
                       ("step_no_search", "... no viewpoint search")):  # fmt: skip
        s = res[key]
        print(f"{label:<22} {s['steps']:>6} {s['median_us']:>10.2f} {s['p95_us']:>9.2f} "
              f"{s['min_us']:>8.2f} {s['max_us']:>9.1f}")  # fmt: skip
    if "interpreted" in res:
        i = res["interpreted"]
        print(f"interpreted (NUMBA_DISABLE_JIT=1), {i['steps']} states: median {i['median_us'] / 1e3:.1f} ms "
              f"({i['median_us'] / res['step']['median_us']:.0f}x the compiled step)")  # fmt: skip
    for key, label, base in (
        ("by_N", "obstacles N", 45),
        ("by_S", "samples S", 50),
        ("by_anchors", "anchors M", 5),
    ):
        if key in res:
            b = res[key][base]["median_us"]
            cells = "  ".join(
                f"{k}: {v['median_us']:.2f} µs ({v['median_us'] / b:.2f}x)"
                for k, v in res[key].items()
            )
            print(f"median by {label:<12} {cells}")
    if "methods" in res:
        print("step time by method, own rollouts of dense worlds 0-2 (fastest of "
              f"{args.repeat} rounds); paper: Table 4, i7-12700H")  # fmt: skip
        print(f"{'':<14} {'steps':>6} {'mean µs':>9} {'median µs':>10} {'P95 µs':>9} "
              f"{'x proposed':>10} {'paper ms':>9} {'x faster':>9}")  # fmt: skip
        for m, r in res["methods"].items():
            ratio = "-" if r["over_proposed"] is None else f"{r['over_proposed']:.1f}"
            paper = "-" if r["paper_ms"] is None else f"{r['paper_ms']:.2f}"
            fast = "-" if r["faster_than_paper"] is None else f"{r['faster_than_paper']:.1f}"
            print(f"{m:<14} {r['steps']:>6} {r['mean_us']:>9.1f} {r['median_us']:>10.1f} "
                  f"{r['p95_us']:>9.1f} {ratio:>10} {paper:>9} {fast:>9}")  # fmt: skip
        print("(x proposed, x faster: ratios of the medians)")
    if "phi_pred" in res:
        print(f"one Φ̄_pred (3 LOS assessments, the least a sampled candidate costs): median "
              f"{res['phi_pred']['median_us']:.1f} µs")  # fmt: skip
    for fidelity, r in res.get("episode", {}).items():
        b, t = r["bare"], r["task"]
        print(f"{b['steps']}-step {fidelity} episode, dense seed 0 (fastest of {args.repeat}): bare physics "
              f"{b['wall_ms']:.1f} ms (controller {b['controller_ms']:.1f}, physics {b['plant_ms']:.1f}); "
              f"through the task {t['wall_ms']:.1f} ms = {r['task_over_bare']:.2f}x the bare loop")  # fmt: skip
    return 0
