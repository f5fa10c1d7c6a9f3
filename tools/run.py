"""``mjlos run``: an episode in MuJoCo through the dm_control task, LOS checked by ``mj_ray``.

With no arguments: the proposed controller, dense preset, seed 0, kinematic fidelity, results in
``runs/dense_s0_proposed_kinematic/``: ``world.xml`` (the exact MJCF simulated), ``scenario.json``
(loadable with ``--scenario``), ``trajectory.npz`` and ``metrics.json``, each written atomically.
``--seeds A-B`` runs a study (rows, summary, failures with causes; resumable ``results.jsonl``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mjlos.tasks import make_environment
from mjlos.tasks.episode import ControllerPolicy, run_episode
from mjlos.tools.common import (
    add_episode_args,
    method_config,
    parse_seeds,
    print_metrics,
    run_study,
    write_episode,
)

from mjlos.controller import Controller
from mjlos.io import ensure_writable_dir
from mjlos.mjcf import FIDELITIES
from mjlos.world import World, sample_world

KEYS = (
    "steps", "reached", "collisions", "collisions_contact", "los_fraction_ray", "los_fraction_exact",
    "los_fraction_analytic", "path_length_m", "smoothness_deg_uav", "smoothness_deg_ugv", "exec_time_s",
    "step_time_ms_mean", "step_time_ms_p95", "cost_per_meter_ms_per_m", "min_clearance_m_uav",
    "min_clearance_m_ugv", "physics_time_s", "ray_time_s",
)  # fmt: skip
ROW = ("seed", "steps", "reached", "collisions", "collisions_contact", "los_fraction_exact", "los_fraction_ray",
       "min_clearance_m_uav", "min_clearance_m_ugv", "path_length_m", "step_time_ms_mean")  # fmt: skip


def episode(
    world: World, method: str, fidelity: str, max_steps: int, backend: str, stop_on_collision: bool
):
    cfg = method_config(method)
    env = make_environment(
        world, fidelity, cfg, max_steps=max_steps, stop_on_collision=stop_on_collision
    )
    rec = run_episode(env, ControllerPolicy(Controller.from_world(world, cfg, backend=backend)))
    rec.metrics.update(seed=world.seed, preset=world.preset, method=method, fidelity=fidelity)
    return rec, env.physics.xml


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="mjlos run", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_episode_args(p)
    p.add_argument("--fidelity", choices=FIDELITIES, default="kinematic")
    p.add_argument(
        "--stop-on-collision", action="store_true", help="end the episode at the first contact"
    )
    p.add_argument(
        "--out", help="output folder (default runs/<preset>_s<seed>_<method>_<fidelity>)"
    )
    args = p.parse_args(argv)
    opts = (args.method, args.fidelity, args.max_steps, args.backend, args.stop_on_collision)

    if args.seeds is None or args.scenario:
        world = (
            World.load(args.scenario).validate(0.0)
            if args.scenario
            else sample_world(args.preset, args.seed)
        )
        tag = Path(args.scenario).stem if args.scenario else f"{world.preset}_s{world.seed}"
        out = ensure_writable_dir(args.out or f"runs/{tag}_{args.method}_{args.fidelity}")
        rec, xml = episode(world, *opts)
        write_episode(out, world, rec.metrics, rec.arrays(), xml)
        m = rec.metrics
        if args.json:
            print(json.dumps(m, indent=1))
            return 0
        verdict = "reached both goals" if m["reached"] else "did NOT reach both goals"
        print(f"{args.method} on {m['preset']} seed {m['seed']}, {args.fidelity} MuJoCo: {verdict}")
        print_metrics(m, KEYS)
        print(f"  wrote {out}/{{world.xml, scenario.json, trajectory.npz, metrics.json}}")
        return 0

    out = ensure_writable_dir(args.out) if args.out else None
    rs = run_study(
        parse_seeds(args.seeds),
        lambda s: episode(sample_world(args.preset, s), *opts)[0].metrics,
        out,
        {"preset": args.preset, "method": args.method, "fidelity": args.fidelity},
        ROW,
        f"{args.method} on {args.preset}, seeds {args.seeds}, {args.fidelity} MuJoCo",
    )
    if args.json:
        print(json.dumps(rs, indent=1))
    return 0
