"""``mjlos rollout``: kinematic rollouts (x ← x + vΔt, pure numpy) in seeded worlds, with metrics.

With no arguments: the proposed controller on the dense preset, seed 0. ``--seeds 0-49`` runs a
study and prints one row per seed and a summary; with ``--out DIR`` each finished seed is appended
to ``DIR/results.jsonl`` at once, and a rerun skips the seeds already there (an interrupted study
keeps what it finished).
"""

from __future__ import annotations

import argparse
import json

from mjlos.tools.common import (
    add_episode_args,
    method_config,
    parse_seeds,
    print_metrics,
    run_study,
    write_episode,
)

from mjlos.io import ensure_writable_dir
from mjlos.metrics import episode_metrics, failure_cause
from mjlos.rollout import rollout
from mjlos.world import World, sample_world

KEYS = (
    "steps", "collisions", "los_fraction_exact", "los_fraction_analytic", "path_length_m",
    "smoothness_deg_uav", "smoothness_deg_ugv", "exec_time_s", "step_time_ms_mean", "step_time_ms_p95",
    "cost_per_meter_ms_per_m", "min_clearance_m_uav", "min_clearance_m_ugv",
)  # fmt: skip
ROW = ("seed", "steps", "reached", "collisions", "los_fraction_exact", "min_clearance_m_uav",
       "min_clearance_m_ugv", "path_length_m", "step_time_ms_mean")  # fmt: skip


def run_episode(world: World, method: str, max_steps: int, backend: str):
    cfg = method_config(method)
    world.validate(0.0)
    traj = rollout(world, cfg, max_steps=max_steps, backend=backend)
    m = episode_metrics(traj, world, cfg.eps_los)
    m.update(seed=world.seed, preset=world.preset, method=method, fidelity="kinematic-numpy")
    m["failure"] = failure_cause(traj, world, m)
    return m, traj


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="mjlos rollout",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_episode_args(p)
    p.add_argument(
        "--out",
        help="write metrics.json, trajectory.npz, scenario.json (results.jsonl for --seeds)",
    )
    args = p.parse_args(argv)
    out = ensure_writable_dir(args.out) if args.out else None

    if args.seeds is None or args.scenario:
        world = World.load(args.scenario) if args.scenario else sample_world(args.preset, args.seed)
        m, traj = run_episode(world, args.method, args.max_steps, args.backend)
        if out is not None:
            write_episode(out, world, m, traj.as_dict())
        if args.json:
            print(json.dumps(m, indent=1))
        else:
            verdict = "reached both goals" if m["reached"] else "did NOT reach both goals"
            print(f"{m['method']} on {m['preset']} seed {m['seed']} (kinematic rollout): {verdict}")
            print_metrics(m, KEYS)
        return 0

    rs = run_study(
        parse_seeds(args.seeds),
        lambda s: run_episode(
            sample_world(args.preset, s), args.method, args.max_steps, args.backend
        )[0],
        out,
        {"preset": args.preset, "method": args.method, "fidelity": "kinematic-numpy"},
        ROW,
        f"{args.method} on {args.preset}, seeds {args.seeds} (kinematic rollout)",
    )
    if args.json:
        print(json.dumps(rs, indent=1))
    return 0
