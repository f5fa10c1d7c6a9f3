"""``mjlos tradeoff``: the front of reconnaissance against connectivity.

For every target lead and cruise altitude, the proposed controller's rollouts (or MuJoCo runs)
on the same seeds: how often both goals are reached, the exact LOS fraction, the lead achieved
(the median over seeds of each episode's median lead), the steps and the path length. Printed
as a Markdown table, one row per (lead, altitude).
"""

from __future__ import annotations

import argparse

from mjlos.core.world import PRESETS
from mjlos.errors import InputError
from mjlos.experiments import tradeoff
from mjlos.experiments.study import FIDELITIES, run_jobs
from mjlos.tools.common import ascii_int, parse_seeds


def _floats(text: str, option: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise InputError(f"{option}: expected comma-separated numbers, got {text!r}") from None
    if not vals or not all(0 <= v <= 1000 for v in vals):  # NaN fails too
        raise InputError(f"{option}: expected numbers in [0, 1000] m, got {text!r}")
    if len(set(vals)) != len(vals):
        raise InputError(f"{option}: expected each value once, got {text!r}")
    return vals


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """The options, checked (``leads``, ``altitudes``, ``seed_list``, ``jobs_list`` added)."""
    p = argparse.ArgumentParser(prog="mjlos tradeoff", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--preset", choices=sorted(PRESETS), default="dense")
    p.add_argument("--seeds", default="0-19", help="seeds (default 0-19)")
    p.add_argument(
        "--leads", default="0,5,10,15,22", help="target leads [m] (default 0,5,10,15,22)"
    )
    p.add_argument("--altitudes", default="20,30", help="cruise altitudes [m] (default 20,30)")
    p.add_argument("--fidelity", choices=FIDELITIES, default="rollout")
    p.add_argument("--jobs", type=ascii_int, default=1, help="processes (default 1)")
    args = p.parse_args(argv)
    if not 1 <= args.jobs <= 256:
        raise InputError(f"--jobs: expected an integer in [1, 256], got {args.jobs}")
    args.leads = _floats(args.leads, "--leads")
    args.altitudes = _floats(args.altitudes, "--altitudes")
    args.seed_list = parse_seeds(args.seeds)
    cells = len(args.leads) * len(args.altitudes)
    if cells * len(args.seed_list) > 10**6:
        raise InputError(
            f"--seeds/--leads/--altitudes: expected at most 10^6 episodes, got {cells} cells x "
            f"{len(args.seed_list)} seeds"
        )
    args.cells = tradeoff.cells(args.leads, args.altitudes, args.fidelity)
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    leads, alts = args.leads, args.altitudes
    jobs = tradeoff.jobs(args.preset, args.seed_list, args.cells)
    rows = run_jobs(jobs, args.jobs)
    for r in rows:
        if "error" in r:
            print(f"seed {r['seed']} {r['mission']}: {r['error']}")
    print(f"proposed controller, {args.preset} seeds {args.seeds}, {args.fidelity}; "
          "the UAV starts 5 m ahead at the cruise altitude")  # fmt: skip
    print(tradeoff.table(rows, leads, alts))
    return 0
