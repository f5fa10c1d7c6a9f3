"""``mjlos rejudge``: run a comparison's episodes again and judge each from its trajectory
independently of the package's metrics: LOS by MuJoCo's ``mj_ray``, collisions by sampling
every move against the cylinders (:mod:`mjlos.experiments.rejudge`).

Takes ``mjlos compare``'s options; ``--out``, ``--backend``, ``--address``, ``--retry-errors``
and ``--no-progress`` are not used (nothing is written; ``--jobs`` local processes). Prints one
line per run, the package's figures beside the independent ones, each run where they differ
marked. Exit status 1 when a collision was missed or an LOS fraction differs by more than
``--tolerance``.
"""

from __future__ import annotations

import argparse

from mjlos.errors import InputError
from mjlos.experiments.backends import imap_unordered
from mjlos.tools import compare


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = compare.build_parser()
    p.prog, p.description = "mjlos rejudge", __doc__
    p.add_argument("--tolerance", default="0.002",
                   help="largest LOS-fraction difference accepted (default 0.002: grazing rows)")  # fmt: skip
    args = p.parse_args(argv)
    try:
        tol = float(args.tolerance)
    except ValueError:
        raise InputError(f"--tolerance: expected a number, got {args.tolerance!r}") from None
    if not 0.0 <= tol <= 1.0:
        raise InputError(f"--tolerance: expected a number in [0, 1], got {args.tolerance!r}")
    args = compare.with_sweep(args)
    args.tolerance = tol
    return args


def _job(job) -> dict:
    from mjlos.experiments.rejudge import rejudge
    from mjlos.experiments.study import run

    return rejudge(run(job.world(), job.episode_options()))


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    sweep = args.sweep
    if sweep.jobs()[0].world().dynamic:  # (every seed of a kind alike)
        raise InputError(f"--kind: only static worlds are re-judged, got {sweep.kind!r}")
    print(f"# {sweep.preset} {sweep.kind}, mission {sweep.mission.name}, {sweep.fidelity}, "
          f"seeds {compare.seed_span(sweep.seeds)}: reported (by mjlos) vs re-judged")  # fmt: skip
    print(
        "method        seed   LOS reported   LOS by mj_ray   rows ray≠exact   collisions reported / sampled"
    )
    bad = 0
    rows = []
    for _, r in imap_unordered(_job, sweep.jobs(), args.jobs):
        rows.append(r)
        miss = r["collisions_sampled"] > r["collisions_reported"]
        off = abs(r["los_reported"] - r["los_ray"]) > args.tolerance
        bad += miss or off
        flag = "  <- " + ", ".join(t for t, c in (("missed collision", miss), ("LOS", off)) if c)
        print(f"{r['method']:<13} {r['seed']:>5}   {r['los_reported']:>12.4f}   "
              f"{r['los_ray']:>13.4f}   {r['ray_vs_exact_rows']:>14}   "
              f"{r['collisions_reported']:>10} / {r['collisions_sampled']}"
              f"{flag if miss or off else ''}")  # fmt: skip
    print(f"{len(rows)} runs: {bad} with a missed collision or an LOS fraction off by more than "
          f"{args.tolerance}")  # fmt: skip
    return 1 if bad else 0
