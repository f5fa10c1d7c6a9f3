"""``mjlos rollout``: kinematic rollouts (x ← x + vΔt, pure numpy) in seeded worlds, with metrics.

With no arguments: the proposed controller on the dense preset, seed 0. ``--seeds 0-49`` runs a
study and prints one row per seed and a summary; with ``--out DIR`` each finished seed is appended
to ``DIR/results.jsonl`` at once, and a rerun skips the seeds already there (an interrupted study
keeps what it finished).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from mjlos.config import ControllerConfig
from mjlos.metrics import episode_metrics, failure_cause
from mjlos.rollout import rollout
from mjlos.world import PRESETS, World, sample_world

METHODS = ("proposed", "paper")


def parse_seeds(text: str) -> list[int]:
    """``"7"``, ``"0-49"`` or ``"1,4,9"`` -> a list of seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                a, b = part.split("-")
                seeds.extend(range(int(a), int(b) + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise ValueError(f"--seeds: expected N, A-B or a comma list, got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise ValueError(f"--seeds: expected non-negative seeds, got {text!r}")
    return seeds


def method_config(method: str) -> ControllerConfig:
    if method not in METHODS:
        raise ValueError(f"--method: expected one of {METHODS}, got {method!r}")
    return ControllerConfig.paper() if method == "paper" else ControllerConfig()


def run_episode(world: World, method: str, max_steps: int, backend: str) -> tuple[dict, object]:
    cfg = method_config(method)
    world.validate(0.0)
    traj = rollout(world, cfg, max_steps=max_steps, backend=backend)
    m = episode_metrics(traj, world, cfg.eps_los)
    m.update(seed=world.seed, preset=world.preset, method=method, fidelity="kinematic-numpy")
    m["failure"] = failure_cause(traj, world, m)
    return m, traj


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _row(m: dict) -> str:
    return (
        f"{m['seed']!s:>5} {m['steps']:>6} {'yes' if m['reached'] else 'no':>7} {m['collisions']:>5} "
        f"{m['los_fraction_exact']:>7.4f} {m['min_clearance_m_uav']:>7.2f} {m['min_clearance_m_ugv']:>7.2f} "
        f"{m['path_length_m']:>8.1f} {m['step_time_ms_mean'] * 1e3:>8.1f}"
    )


HEADER = (
    f"{'seed':>5} {'steps':>6} {'reached':>7} {'coll':>5} {'LOS':>7} {'clr_u':>7} {'clr_v':>7} "
    f"{'L [m]':>8} {'step µs':>8}"
)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="mjlos rollout",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--preset", choices=sorted(PRESETS), default="dense", help="world preset (default dense)"
    )
    p.add_argument("--seed", type=int, default=0, help="world seed (default 0)")
    p.add_argument("--seeds", help="a study over seeds: N, A-B or a comma list (overrides --seed)")
    p.add_argument("--scenario", help="a World JSON file instead of a preset")
    p.add_argument("--method", choices=METHODS, default="proposed")
    p.add_argument("--backend", choices=("numba", "numpy"), default="numba")
    p.add_argument(
        "--max-steps", type=int, default=4000, help="episode limit (default 4000, Section 3.3)"
    )
    p.add_argument(
        "--out",
        help="write metrics.json, trajectory.npz, scenario.json (or results.jsonl for --seeds)",
    )
    p.add_argument("--json", action="store_true", help="print metrics as JSON")
    args = p.parse_args(argv)
    out = Path(args.out) if args.out else None
    if out is not None:
        try:
            out.mkdir(parents=True, exist_ok=True)
            probe = tempfile.NamedTemporaryFile(dir=out)
            probe.close()
        except OSError as e:
            raise ValueError(f"--out: cannot write to {str(out)!r} ({e.strerror})") from None

    if args.seeds is None or args.scenario:
        world = World.load(args.scenario) if args.scenario else sample_world(args.preset, args.seed)
        m, traj = run_episode(world, args.method, args.max_steps, args.backend)
        if out is not None:
            _atomic_write(out / "scenario.json", world.to_json())
            fd, tmp = tempfile.mkstemp(dir=out, prefix=".trajectory.", suffix=".npz")
            os.close(fd)
            np.savez_compressed(tmp, **traj.as_dict())
            os.replace(tmp, out / "trajectory.npz")
            _atomic_write(out / "metrics.json", json.dumps(m, indent=1))
        if args.json:
            print(json.dumps(m, indent=1))
        else:
            print(
                f"{m['method']} on {m['preset']} seed {m['seed']}: "
                + ("reached both goals" if m["reached"] else "did NOT reach both goals")
            )
            for k in (
                "steps",
                "collisions",
                "los_fraction_exact",
                "los_fraction_analytic",
                "path_length_m",
                "smoothness_deg_uav",
                "smoothness_deg_ugv",
                "exec_time_s",
                "step_time_ms_mean",
                "step_time_ms_p95",
                "cost_per_meter_ms_per_m",
                "min_clearance_m_uav",
                "min_clearance_m_ugv",
            ):
                v = m[k]
                print(f"  {k:<26} {v:.4g}" if isinstance(v, float) else f"  {k:<26} {v}")
            if m["failure"]:
                print(f"  failure: {m['failure']}")
        return 0

    seeds = parse_seeds(args.seeds)
    results: dict[int, dict] = {}
    log = None
    if out is not None:
        path = out / "results.jsonl"
        if path.exists():
            for line in path.read_text().splitlines():
                try:
                    r = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line cut short by an interruption
                if r.get("preset") == args.preset and r.get("method") == args.method:
                    results[r["seed"]] = r
        log = path.open("a")
    print(
        f"{args.method} on {args.preset}, seeds {args.seeds}"
        + (f" (resuming: {len(results)} done)" if results else "")
    )
    print(HEADER)
    for s in seeds:
        if s not in results:
            m, _ = run_episode(
                sample_world(args.preset, s), args.method, args.max_steps, args.backend
            )
            results[s] = m
            if log is not None:
                log.write(json.dumps(m) + "\n")
                log.flush()
        print(_row(results[s]), flush=True)
    if log is not None:
        log.close()
    rs = [results[s] for s in seeds]
    summary = {
        "episodes": len(rs),
        "reached": sum(r["reached"] for r in rs),
        "episodes_with_collision": sum(r["collisions"] > 0 for r in rs),
        "los_fraction_exact_mean": float(np.mean([r["los_fraction_exact"] for r in rs])),
        "steps_mean_reached": float(np.mean([r["steps"] for r in rs if r["reached"]]))
        if any(r["reached"] for r in rs)
        else None,
        "step_time_ms_mean": float(np.mean([r["step_time_ms_mean"] for r in rs])),
    }
    print(
        f"reached both goals: {summary['reached']}/{len(rs)}   episodes with a collision: "
        f"{summary['episodes_with_collision']}   mean LOS fraction (exact): {summary['los_fraction_exact_mean']:.4f}"
    )
    for r in rs:
        if r["failure"]:
            print(f"  seed {r['seed']}: {r['failure']}")
    if args.json:
        print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
