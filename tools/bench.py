"""``mjlos bench``: controller step time, compiled kernel vs the plain numpy step, side by side.

Replays states from real rollouts (dense preset) through both backends in the same run, prints
median / P95 / min / max per step and the speed-up ratio, checks that both backends agree, then
the cost as the obstacle count N, the segment samples S and the number of anchors vary.
Timings are wall-clock on a shared machine: compare the ratios, which are measured side by side.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from mjlos.config import ControllerConfig
from mjlos.controller import Controller
from mjlos.rollout import rollout
from mjlos.world import WorldConfig, sample_world


def _states(n: int) -> tuple[np.ndarray, np.ndarray]:
    xs_u, xs_v = [], []
    seed = 0
    while sum(len(x) for x in xs_u) < n:
        tr = rollout(sample_world("dense", seed), backend="numpy")
        xs_u.append(tr.x_u)
        xs_v.append(tr.x_v)
        seed += 1
    return np.concatenate(xs_u)[:n], np.concatenate(xs_v)[:n]


def _time_steps(ctl: Controller, x_u: np.ndarray, x_v: np.ndarray, repeat: int = 1):
    ctl.step(x_u[0], x_v[0])  # warm-up (compilation, caches)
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
    return out * 1e-3  # µs


def _stats(us: np.ndarray) -> dict:
    return {
        "median_us": float(np.median(us)),
        "p95_us": float(np.percentile(us, 95)),
        "min_us": float(us.min()),
        "max_us": float(us.max()),
        "steps": len(us),
    }


def _agreement(world, x_u, x_v, config) -> float:
    """Largest ``|numba − numpy| / (|numpy| + 1e-3 m/s)`` over the velocity components."""
    a = Controller.from_world(world, config, backend="numba")
    b = Controller.from_world(world, config, backend="numpy")
    worst = 0.0
    for p, q in zip(x_u, x_v):
        oa, ob = a.step(p, q), b.step(p, q)
        for u, v in ((oa.v_u, ob.v_u), (oa.v_v, ob.v_v)):
            worst = max(worst, float(np.max(np.abs(u - v) / (np.abs(v) + 1e-3))))
    return worst


def bare_loop(world, fidelity: str, steps: int) -> dict:
    """Controller + physics + one ``mj_ray`` per step, nothing else: the floor under the task."""
    from mjlos.sim import LOSPhysics

    ph = LOSPhysics.from_world(world, fidelity)
    ctl = Controller.from_world(world)
    n_sub = round(ctl.config.dt / ph.model.opt.timestep)
    ph.reset_to_start()
    ctl.step(ph.uav_position(), ph.rover_position())  # warm-up
    ctl.reset()
    ctrl = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        out = ctl.step(ph.uav_position(), ph.rover_position())
        ctrl += out.diagnostics.compute_time
        ph.los_ray()
        ph.set_command(out.v_u, out.v_v)
        ph.step(n_sub)
    wall = time.perf_counter() - t0
    return {"steps": steps, "wall_ms": 1e3 * wall, "controller_ms": 1e3 * ctrl,
            "physics_ms": 1e3 * ph.physics_time, "ray_ms": 1e3 * ph.ray_time}  # fmt: skip


def task_loop(world, fidelity: str, steps: int) -> dict:
    """The same episode through the dm_control task and :func:`mjlos.tasks.episode.run_episode`
    (observations, reward, recording and the metrics included)."""
    from mjlos.tasks import make_environment
    from mjlos.tasks.episode import ControllerPolicy, run_episode

    env = make_environment(world, fidelity, max_steps=steps)
    policy = ControllerPolicy(Controller.from_world(world))
    t0 = time.perf_counter()
    env.reset()
    reset_ms = 1e3 * (time.perf_counter() - t0)
    t0 = time.perf_counter()
    rec = run_episode(env, policy)
    wall = time.perf_counter() - t0
    m = rec.metrics
    return {"steps": m["steps"], "wall_ms": 1e3 * wall, "reset_ms": reset_ms,
            "controller_ms": 1e3 * m["exec_time_s"], "physics_ms": 1e3 * m["physics_time_s"],
            "ray_ms": 1e3 * m["ray_time_s"], "steps_per_s": m["steps"] / wall}  # fmt: skip


def episode_report(steps: int) -> dict:
    world = sample_world("dense", 0)
    res = {}
    for fidelity in ("kinematic", "dynamic"):
        bare_loop(world, fidelity, 5)  # compile caches, first-call costs
        task_loop(world, fidelity, 5)
        res[fidelity] = {
            "bare": bare_loop(world, fidelity, steps),
            "task": task_loop(world, fidelity, steps),
        }
        res[fidelity]["task_over_bare"] = (
            res[fidelity]["task"]["wall_ms"] / res[fidelity]["bare"]["wall_ms"]
        )
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="mjlos bench",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--steps", type=int, default=2000, help="states replayed per measurement (default 2000)"
    )
    p.add_argument(
        "--numpy-steps",
        type=int,
        default=500,
        help="states for the slower numpy backend (default 500)",
    )
    p.add_argument("--no-scaling", action="store_true", help="skip the N / S / anchor sweeps")
    p.add_argument(
        "--episode", type=int, default=462, metavar="STEPS",
        help="also time a STEPS-step MuJoCo episode, bare loop vs task loop (default 462; 0: skip)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print JSON")
    args = p.parse_args(argv)
    if args.steps < 10 or args.numpy_steps < 10:
        raise ValueError(
            f"--steps/--numpy-steps: expected >= 10, got {args.steps}/{args.numpy_steps}"
        )

    x_u, x_v = _states(args.steps)
    world = sample_world("dense", 0)
    cfg = ControllerConfig()
    t0 = time.perf_counter()
    fast = Controller.from_world(world, cfg, backend="numba")
    fast.step(x_u[0], x_v[0])
    first_call_s = time.perf_counter() - t0
    ref = Controller.from_world(world, cfg, backend="numpy")
    res: dict = {
        "machine": f"{platform.processor() or platform.machine()}, python {platform.python_version()}",
        "N": len(world.obstacles),
        "S": cfg.n_samples,
        "first_call_s": first_call_s,
        "numba": _stats(_time_steps(fast, x_u, x_v)),
        "numpy": _stats(_time_steps(ref, x_u[: args.numpy_steps], x_v[: args.numpy_steps])),
        "max_rel_dev_velocity": _agreement(world, x_u[::4], x_v[::4], cfg),
    }
    res["speedup_median"] = res["numpy"]["median_us"] / res["numba"]["median_us"]

    if not args.no_scaling:
        sub_u, sub_v = x_u[:1000], x_v[:1000]
        res["by_N"] = {}
        for n in (15, 30, 45, 90):
            w = sample_world(
                WorldConfig(n_obstacles=n, field_size=100.0 * np.sqrt(max(n, 45) / 45)), 0
            )
            res["by_N"][n] = _stats(_time_steps(Controller.from_world(w, cfg), sub_u, sub_v))
        res["by_S"] = {}
        for s in (25, 50, 100, 200):
            c = ControllerConfig(n_samples=s)
            res["by_S"][s] = _stats(_time_steps(Controller.from_world(world, c), sub_u, sub_v))
        res["by_anchors"] = {}
        for m in (3, 5, 10, 20):
            c = ControllerConfig(
                eigen_design="eq35", anchors=tuple(np.round(np.linspace(0, 0.99, m), 4))
            )
            res["by_anchors"][m] = _stats(
                _time_steps(Controller.from_world(world, c), sub_u, sub_v)
            )

    if args.episode:
        res["episode"] = episode_report(args.episode)

    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    print(f"controller step, dense world N = {res['N']}, S = {res['S']}  ({res['machine']})")
    print(f"first call (compile or load from cache): {first_call_s:.2f} s")
    print(
        f"{'backend':<8} {'steps':>6} {'median µs':>10} {'P95 µs':>9} {'min µs':>8} {'max µs':>9}"
    )
    for b in ("numba", "numpy"):
        s = res[b]
        print(
            f"{b:<8} {s['steps']:>6} {s['median_us']:>10.2f} {s['p95_us']:>9.2f} "
            f"{s['min_us']:>8.2f} {s['max_us']:>9.1f}"
        )
    print(f"speed-up (numpy median / numba median): {res['speedup_median']:.1f}x")
    print(
        f"max relative deviation of the velocities, numba vs numpy: {res['max_rel_dev_velocity']:.1e}"
    )
    for key, label in (("by_N", "obstacles N"), ("by_S", "samples S"), ("by_anchors", "anchors M")):
        if key in res:
            base = res[key][45 if key == "by_N" else 50 if key == "by_S" else 5]["median_us"]
            row = "  ".join(
                f"{k}: {v['median_us']:.2f} µs ({v['median_us'] / base:.2f}x)"
                for k, v in res[key].items()
            )
            print(f"numba median by {label:<12} {row}")
    for fidelity, r in res.get("episode", {}).items():
        b, t = r["bare"], r["task"]
        print(
            f"{b['steps']}-step {fidelity} episode, dense seed 0: bare loop {b['wall_ms']:.1f} ms "
            f"(controller {b['controller_ms']:.1f}, physics {b['physics_ms']:.1f}, ray {b['ray_ms']:.2f}); "
            f"through the task {t['wall_ms']:.1f} ms ({r['task_over_bare']:.2f}x the bare loop, "
            f"{t['steps_per_s']:.0f} steps/s, reset {t['reset_ms']:.2f} ms)"
        )
    return 0
