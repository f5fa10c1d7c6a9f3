"""``mjlos bound``: what each canyon world allows a relay chain, by exact segment tests.

For rover positions every metre along the route: the share where one scout spot at the target
lead (across the street, up to the altitude ceiling) sees the rover (the single-link bound), and
where the rover is seen by such a spot or by one relay within range that sees one (the two-hop
bound), and the fewest relays a chain needs there; :mod:`mjlos.experiments.bounds`. Prints a
row per seed with ``--verbose``, then the means and the worst seeds.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from mjlos.core.canyon import CanyonConfig
from mjlos.core.missions import get_mission, needs
from mjlos.core.world import PRESETS
from mjlos.errors import InputError
from mjlos.experiments.bounds import BoundSpec, world_bounds
from mjlos.experiments.study import parse_seeds

_CANYONS = sorted(p for p, c in PRESETS.items() if isinstance(c, CanyonConfig))


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="mjlos bound", description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", choices=_CANYONS, default="canyon")
    p.add_argument("--seeds", default="0-99", help="N, A-B or a comma list (default 0-99)")
    p.add_argument("--lead", type=float, help="the scout's target lead [m] (default: the "
                   "preset's mission, lead30: 30 m)")  # fmt: skip
    p.add_argument("--relay-range", type=float, default=BoundSpec.relay_range,
                   help=f"a relay within this of the rover [m] (default {BoundSpec.relay_range:g})")  # fmt: skip
    p.add_argument("--verbose", action="store_true", help="a row per seed")
    p.add_argument("--json", action="store_true", help="print JSON")
    args = p.parse_args(argv)
    args.seed_list = list(parse_seeds(args.seeds))
    if not args.seed_list:
        raise InputError("--seeds: expected at least one seed")
    lead = args.lead if args.lead is not None else get_mission(needs(args.preset).mission).lead
    args.spec = BoundSpec(lead=lead, relay_range=args.relay_range)
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    mission = get_mission(needs(args.preset).mission)
    rows = []
    for s in args.seed_list:
        world = mission.world(args.preset, s)
        rows.append({"seed": s, **world_bounds(world, args.spec)})
    single = np.array([r["single_link"] for r in rows])
    both = np.array([r["two_hop"] for r in rows])
    if args.json:
        print(json.dumps({"lead": args.spec.lead, "rows": rows}, indent=1))
        return 0
    print(f"{args.preset}, seeds {args.seeds} ({len(rows)}), scout lead {args.spec.lead:g} m, "
          f"relay within {args.spec.relay_range:g} m, every {args.spec.step:g} m of the route")  # fmt: skip
    if args.verbose:
        print(f"{'seed':>6} {'single':>8} {'two-hop':>8}")
        for r in rows:
            print(f"{r['seed']:>6} {r['single_link']:>8.3f} {r['two_hop']:>8.4f}")
    worst = ", ".join(f"seed {r['seed']} {r['two_hop']:.4f}"
                      for r in sorted(rows, key=lambda r: r["two_hop"])[:3])  # fmt: skip
    print(f"single-link bound: mean {single.mean():.3f} (seeds from {single.min():.3f} to "
          f"{single.max():.3f})")  # fmt: skip
    print(f"two-hop bound:     mean {both.mean():.4f} (lowest: {worst})")
    share = np.mean([r["relays"] for r in rows], axis=0)
    counts = [f"{n} at {v:.1%}" for n, v in enumerate(share[:-1]) if v > 0]
    more = f", more than {args.spec.max_relays} at {share[-1]:.1%}" if share[-1] > 0 else ""
    print(f"fewest relays (positions, all seeds): {', '.join(counts)}{more}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
