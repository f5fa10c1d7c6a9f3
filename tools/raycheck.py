"""``mjlos raycheck``: MuJoCo's ``mj_ray`` against the exact segment test, and the soft-min metric's
confusion matrix against the ray, on random LOS segments in random worlds.

Segments join a random point above the ground (the UAV) to a random ground point (the rover),
both outside every cylinder. A disagreement between the ray and the exact test is reported with
the segment's exact clearance, which is ~0 for grazing segments.
"""

from __future__ import annotations

import argparse
import json

from mjlos import checks
from mjlos.errors import InputError
from mjlos.experiments.raycheck import check
from mjlos.tools.common import int_option


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="mjlos raycheck", description=__doc__)
    p.add_argument("--worlds", default="10", help="random worlds (default 10)")
    p.add_argument("--segments", default="1000", help="segments per world (default 1000)")
    p.add_argument("--seed", default="0", help="world i is drawn with seed 1000 × SEED + i")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    for name in ("worlds", "segments", "seed"):
        setattr(args, name, int_option(getattr(args, name), f"--{name}"))
    if not 1 <= args.worlds <= 10_000 or not 1 <= args.segments <= 10**6:
        raise InputError(
            f"--worlds/--segments: expected integers in [1, 10000]/[1, 10^6], got "
            f"{args.worlds}/{args.segments}"
        )
    # world i's seed, 1000 × --seed + i, must be a world seed (mjlos.checks)
    top = (checks.MAX_SEED - (args.worlds - 1)) // 1000
    checks.integer(args.seed, "--seed", 0, top)
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    r = check(args.worlds, args.segments, args.seed)
    if args.json:
        print(json.dumps(r, indent=1))
        return 0
    print(
        f"{r['segments']} random LOS segments in {args.worlds} worlds (40 cylinders + 5 elevated occluders each)"
    )
    print(f"mj_ray vs exact segment test: agreement {100 * r['ray_vs_exact_agreement']:.3f} %, "
          f"{len(r['disagreements'])} disagreements, max |exact clearance| among them "
          f"{r['max_disagreement_clearance_m']:.2e} m")  # fmt: skip
    c = r["metric_confusion"]
    print("soft-min metric (Δ_LOS^min < ε_LOS, inflated by b) against the ray:")
    print("                  metric clear   metric blocked")
    print(
        f"  ray clear       {c['ray_clear_metric_clear']:>12}   {c['ray_clear_metric_blocked']:>14}"
    )
    print(
        f"  ray blocked     {c['ray_blocked_metric_clear']:>12}   {c['ray_blocked_metric_blocked']:>14}"
    )
    print(f"  disagreements outside the band 0 <= clearance <= b + log S/κ + log N/κ = "
          f"{r['metric_band_m']:.2f} m: {r['metric_disagreements_outside_band']}")  # fmt: skip
    return 0
