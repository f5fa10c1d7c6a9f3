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

from mjlos.errors import InputError
from mjlos.experiments.bench import measure, sweep_throughput
from mjlos.tools.common import ascii_int


def _sweep_bench(args) -> int:
    """Sweep throughput at --jobs 1, --jobs 2 and through a local Ray runtime of 2 CPUs."""
    if args.sweep < 1 or args.repeat < 1:
        raise InputError(f"--sweep >= 1 and --repeat >= 1 expected, got {args.sweep}/{args.repeat}")
    res = sweep_throughput(args.sweep, args.sweep_fidelity, args.repeat)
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
        "--repeat", type=ascii_int, default=None,
        help="repetitions, fastest kept (default 3); with --env, rounds, the median kept (default 9)",
    )  # fmt: skip
    p.add_argument("--interpreted", type=ascii_int, default=20, metavar="STATES",
                   help="states run with NUMBA_DISABLE_JIT=1 (default 20; 0: skip)")  # fmt: skip
    p.add_argument("--no-scaling", action="store_true", help="skip the N / S / anchor sweeps")
    p.add_argument("--methods", default="proposed,proposed_pred,apf,cbf,dwa,vo",
                   help="methods timed side by side on their own rollouts ('' to skip)")  # fmt: skip
    p.add_argument("--episode", type=ascii_int, default=462, metavar="STEPS",
                   help="MuJoCo episode length, bare physics vs task (default 462; 0: skip)")  # fmt: skip
    p.add_argument("--sweep", type=ascii_int, default=0, metavar="SEEDS",
                   help="instead: sweep throughput (runs/s) of mjlos compare on this many dense seeds "
                   "x (proposed, no_los_mod) at --jobs 1, --jobs 2 and through Ray")  # fmt: skip
    p.add_argument(
        "--sweep-fidelity", choices=("rollout", "kinematic", "dynamic"), default="rollout"
    )
    p.add_argument("--scale", action="store_true",
                   help="instead: what the world's size costs (45 to 11 520 cylinders at the dense "
                   "preset's density): sample_world, the step through every cylinder and through "
                   "the footprint grid (spec §7.11), peak memory; about 2 minutes")  # fmt: skip
    p.add_argument("--chain", action="store_true",
                   help="instead: the relay chain's step (K = 1) beside the single link's (K = 0) "
                   "on their own canyon rollouts, seeds 0-2, wall and thread CPU time; about 1 "
                   "minute (docs/relay.md)")  # fmt: skip
    p.add_argument("--env", action="store_true",
                   help="instead: environment steps/s, both fidelities: bare MuJoCo, the dm_env task, "
                   "Gymnasium single, two singles at once (the machine's ceiling), BatchedSyncVectorEnv "
                   "(make_vector, workers=1), AsyncVectorEnv and WorkerVectorEnv (2 processes) of 32 "
                   "kinematic and 8 dynamic copies, the median of --repeat rounds; about 2 minutes "
                   "(docs/learning.md)")  # fmt: skip
    p.add_argument("--check", action="store_true",
                   help="instead: the step-time ratios the README states (thread CPU time, "
                   "mjlos.experiments.bench.STATED_CPU_RATIOS) measured again; exit 1 when one "
                   "is off by more than 1.5x; about 1 minute")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--viz", action="store_true",
                   help="instead: what the viz costs (video frames/s, mjlos run --save, live "
                   "logging, replay; python -m mjlos.viz.bench)")  # fmt: skip
    args = p.parse_args(argv)
    if args.repeat is None:
        args.repeat = 9 if args.env else 3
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
    if args.scale:
        return _scale_bench(args)
    if args.chain:
        return _chain_bench(args)
    if args.env:
        return _env_bench(args)
    if args.check:
        return _ratio_check(args)
    if args.viz:
        from mjlos.viz import bench as viz_bench

        return viz_bench.main([])
    res = measure(args.steps, args.repeat, args.interpreted, not args.no_scaling,
                  [m for m in args.methods.split(",") if m], args.episode)  # fmt: skip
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
              f"{'CPU µs':>8} {'x proposed':>10} {'CPU x':>6} {'paper ms':>9} {'x faster':>9}")  # fmt: skip
        for m, r in res["methods"].items():
            ratio = "-" if r["over_proposed"] is None else f"{r['over_proposed']:.1f}"
            cpu_ratio = "-" if r["cpu_over_proposed"] is None else f"{r['cpu_over_proposed']:.1f}"
            paper = "-" if r["paper_ms"] is None else f"{r['paper_ms']:.2f}"
            fast = "-" if r["faster_than_paper"] is None else f"{r['faster_than_paper']:.1f}"
            print(f"{m:<14} {r['steps']:>6} {r['mean_us']:>9.1f} {r['median_us']:>10.1f} "
                  f"{r['p95_us']:>9.1f} {r['cpu_median_us']:>8.1f} {ratio:>10} {cpu_ratio:>6} "
                  f"{paper:>9} {fast:>9}")  # fmt: skip
        print(
            "(x proposed, x faster: ratios of the wall medians; CPU: the thread's CPU time, "
            "median, and its ratio)"
        )
    if "phi_pred" in res:
        print(f"one Φ̄_pred (3 LOS assessments, the least a sampled candidate costs): median "
              f"{res['phi_pred']['median_us']:.1f} µs")  # fmt: skip
    for fidelity, r in res.get("episode", {}).items():
        b, t = r["bare"], r["task"]
        print(f"{b['steps']}-step {fidelity} episode, dense seed 0 (fastest of {args.repeat}): bare physics "
              f"{b['wall_ms']:.1f} ms (controller {b['controller_ms']:.1f}, physics {b['plant_ms']:.1f}); "
              f"through the task {t['wall_ms']:.1f} ms = {r['task_over_bare']:.2f}x the bare loop")  # fmt: skip
    return 0


def _ratio_check(args: argparse.Namespace) -> int:
    from mjlos.experiments.bench import (
        RATIO_TOLERANCE,
        STATED_CPU_RATIOS,
        check_ratios,
        machine,
        method_steps,
    )

    res = method_steps(["proposed", *STATED_CPU_RATIOS], repeat=args.repeat)
    rows = check_ratios(res)
    if args.json:
        print(json.dumps({"machine": machine(), "methods": res, "check": rows}, indent=1))
    else:
        print(f"step-time ratios against the README's, thread CPU time ({machine()}); "
              f"proposed {res['proposed']['cpu_median_us']:.1f} µs")  # fmt: skip
        print(f"{'method':<14} {'stated':>8} {'measured':>9} {'factor':>7}")
        for r in rows:
            flag = "" if r["ok"] else f"  <- beyond {RATIO_TOLERANCE}x"
            print(f"{r['method']:<14} {r['stated']:>8.1f} {r['measured']:>9.2f} "
                  f"{r['factor']:>7.2f}{flag}")  # fmt: skip
    return 0 if all(r["ok"] for r in rows) else 1


def _scale_bench(args: argparse.Namespace) -> int:
    from mjlos.experiments.bench import machine
    from mjlos.experiments.scale import LOCAL_RANGE, scale_table, task_floor

    rows = scale_table(repeat=args.repeat)
    floor = task_floor(repeat=args.repeat)
    if args.json:
        print(json.dumps({"machine": machine(), "rows": rows, "task_floor": floor}, indent=1))
        return 0
    print(f"world size vs cost, dense density, seed 0 ({machine()})")
    print(f"step: Controller.step median [µs] on the proposed controller's own 300-step rollout; "
          f"local: local_range = {LOCAL_RANGE:g} m; x: over the 45-cylinder brute-force step; "
          f"sample: sample_world, thread CPU time")  # fmt: skip
    print(f"{'N':>6} {'field m':>8} {'sample ms':>10} {'step µs':>9} {'x':>6} {'local µs':>9} "
          f"{'x':>6} {'visited':>8} {'peak MB':>8}")  # fmt: skip
    for r in rows:
        brute = "-" if r.get("step_us") is None else f"{r['step_us']:.1f}"
        ratio = "-" if r.get("step_ratio") is None else f"{r['step_ratio']:.2f}"
        print(f"{r['n']:>6} {r['side_m']:>8.0f} {r['sample_ms']:>10.1f} {brute:>9} {ratio:>6} "
              f"{r['local_step_us']:>9.1f} {r['local_step_ratio']:>6.2f} "
              f"{r['cylinders_visited']:>8} {r['peak_mb']:>8.0f}")  # fmt: skip
    print(f"dm_control task step (controller + env.step, kinematic, dense seed 0): "
          f"{floor['task_us']:.1f} µs median (thread CPU time); its C-level floor (the same controller calls + "
          f"{floor['substeps']} mj_step + one mj_ray): {floor['floor_us']:.1f} µs; "
          f"{floor['ratio']:.2f}x")  # fmt: skip
    return 0


def _env_bench(args: argparse.Namespace) -> int:
    from mjlos.experiments.bench import env_throughput

    # copies per worker, the best measured with the packed steps (docs/learning.md, Throughput):
    # 16 kinematic (8 ran 1.59x a single env, 16 1.73x, 32 1.63x) and 8 dynamic (4 ran 1.55x,
    # 8 1.74x)
    res = [env_throughput(f, repeat=args.repeat, envs_per_worker=n)
           for f, n in (("kinematic", 16), ("dynamic", 8))]  # fmt: skip
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    labels = {"mujoco": "bare MuJoCo (floor)", "dm_env": "dm_env task", "gymnasium": "Gymnasium, single",
              "ceiling": f"ceiling: {res[0]['workers']} singles at once", "sync": "BatchedSyncVectorEnv",
              "async": "AsyncVectorEnv", "workers": "WorkerVectorEnv"}  # fmt: skip
    for r in res:
        print(f"env steps/s, {r['task']} (the median of {r['rounds']} rounds; x single: the median "
              f"of each round's ratio, least-greatest; vector envs: {r['envs']} copies, "
              f"WorkerVectorEnv in {r['workers']} processes; {r['machine']})")  # fmt: skip
        for k, label in labels.items():
            lo, hi = r["spread"][k]
            print(f"  {label:<26} {r['steps_per_s'][k]:>8.0f}  ({r['over_single'][k]:.2f}x single, "
                  f"{lo:.2f}-{hi:.2f})")  # fmt: skip
        w = r["over_single"]
        print(f"  WorkerVectorEnv reaches {w['workers'] / w['ceiling']:.0%} of the ceiling")
    return 0


def _chain_bench(args: argparse.Namespace) -> int:
    from mjlos.experiments.bench import machine
    from mjlos.experiments.relays import chain_step_times

    r = chain_step_times(repeat=args.repeat)
    if args.json:
        print(json.dumps({"machine": machine(), **r}, indent=1))
        return 0
    print(f"relay chain step, {r['preset']} ({r['mission']}) seeds {r['seeds']}, own rollouts "
          f"(fastest of {args.repeat} rounds; {machine()})")  # fmt: skip
    print(f"{'':<18} {'steps':>6} {'wall µs':>9} {'CPU µs':>8}")
    for key, label in (("single", "single link K=0"), ("chain", f"chain K={r['relays']}")):
        s = r[key]
        print(f"{label:<18} {s['steps']:>6} {s['wall_us']:>9.1f} {s['cpu_us']:>8.1f}")
    print(f"chain / single: {r['wall_ratio']:.2f}x wall, {r['cpu_ratio']:.2f}x CPU (medians)")
    return 0
