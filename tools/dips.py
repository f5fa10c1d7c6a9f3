"""``mjlos dips``: why the UAV's lead dips under half its target (issue 22).

Runs the proposed controller on the seeds and names the cause of every cruise stretch with a
lead under half the target (:mod:`mjlos.experiments.dips`): the mission's start, a blocked link, the rover
turning, a short spot chosen because no spot at half the lead could see the rover (now, or
over the next 3 s), or chosen although one could, and the UAV catching up with a spot that
moved ahead. Prints one row per cause: stretches, steps and their share of all cruise steps;
``--list`` adds every stretch.
"""

from __future__ import annotations

import argparse
from collections import Counter

from mjlos.core.missions import MISSIONS, get_mission
from mjlos.core.world import PRESETS
from mjlos.errors import InputError
from mjlos.experiments.backends import imap_unordered
from mjlos.experiments.dips import CAUSES, classify_dips
from mjlos.experiments.study import FIDELITIES, Job, RunOptions, fidelity_config, run, vehicle_sizes
from mjlos.tools.common import ascii_int, parse_seeds


def _one(job: Job) -> tuple[int, int, list[dict]]:
    world = job.world()
    ep = run(world, job.options)
    cfg = fidelity_config(job.options.config, job.options.fidelity)
    r_u = vehicle_sizes(job.options.fidelity)[0]
    cruise, dips = classify_dips(
        ep.trajectory, ep.world, ep.metrics["target_lead_m"], r_u + cfg.buffer, cfg.los_margin
    )
    return job.seed, cruise, dips


def table(cruise: int, dips: list[dict]) -> str:
    """Markdown: per cause, the stretches, their steps and the steps' share of the cruise."""
    n, steps = Counter(), Counter()
    for d in dips:
        n[d["cause"]] += 1
        steps[d["cause"]] += d["steps"]
    out = ["| cause | stretches | steps | share of cruise steps |", "|---|---|---|---|"]
    for c in CAUSES:
        out.append(f"| {c} | {n[c]} | {steps[c]} | {100 * steps[c] / max(cruise, 1):.2f} % |")
    total = sum(steps.values())
    out.append(f"| all | {len(dips)} | {total} | {100 * total / max(cruise, 1):.2f} % |")
    return "\n".join(out)


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="mjlos dips", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--preset", choices=sorted(PRESETS), default="dense")
    p.add_argument("--mission", choices=tuple(MISSIONS), default="forward")
    p.add_argument("--seeds", default="0-99", help="seeds (default 0-99)")
    p.add_argument("--fidelity", choices=FIDELITIES, default="rollout")
    p.add_argument("--jobs", type=ascii_int, default=1, help="processes (default 1)")
    p.add_argument("--list", action="store_true", help="every stretch too")
    args = p.parse_args(argv)
    if not 1 <= args.jobs <= 256:
        raise InputError(f"--jobs: expected an integer in [1, 256], got {args.jobs}")
    args.seed_list = parse_seeds(args.seeds)
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    m = get_mission(args.mission)
    opts = RunOptions(fidelity=args.fidelity, config=m.config())
    jobs = [Job(args.preset, s, m, opts) for s in args.seed_list]
    res = sorted(r for _, r in imap_unordered(_one, jobs, args.jobs))
    cruise = sum(c for _, c, _ in res)
    dips = [{"seed": s, **d} for s, _, ds in res for d in ds]
    print(f"proposed controller, {args.preset} {args.mission} seeds {args.seeds}, "
          f"{args.fidelity}: {cruise} cruise steps, lead under half the target "
          f"({m.lead:g} m) on {sum(d['steps'] for d in dips)}")  # fmt: skip
    print(table(cruise, dips))
    if args.list:
        for d in dips:
            print(f"seed {d['seed']:>5}  steps {d['start']:>5}+{d['steps']:<4} least lead "
                  f"{d['lead']:5.1f} m  {d['cause']} (judged at step {d['at']})")  # fmt: skip
    return 0
