"""``mjlos figure KIND RUN_DIR --out FILE.png|svg``: a static figure of a finished run.

KIND: ``topview`` (trajectories among the obstacles, turning points ×, LOS-lost stretches red;
the paper's Figs. 4, 5, 9), ``timeseries`` (Φ̄ and σ_blk, speeds, clearance, eigenvalues,
lead against time), ``eigen`` (λ against Φ̄ by eq. 38, Table 2 as markers, the run's steps over
them; the paper's Fig. 6).
"""

from __future__ import annotations

import argparse

from mjlos.errors import InputError
from mjlos.experiments.runfolder import load_run, run_files
from mjlos.io import atomic_output, check_output
from mjlos.tools.common import ascii_int
from mjlos.viz.figures import KINDS, eigen_figure, save_figure, timeseries, topview

SUFFIXES = (".png", ".svg", ".pdf")


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="mjlos figure",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("kind", choices=KINDS, metavar="KIND", help=" | ".join(KINDS))
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory written by mjlos run")
    p.add_argument("--out", required=True, help="the .png, .svg or .pdf file to write")
    p.add_argument(
        "--turns", type=ascii_int, default=6, help="turning points to mark (topview; default 6)"
    )
    args = p.parse_args(argv)
    if not 0 <= args.turns <= 100:
        raise InputError(f"--turns: expected an integer in [0, 100], got {args.turns}")
    check_output(args.out, "--out", SUFFIXES, protected=run_files(args.run_dir, "RUN_DIR"))
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    run = load_run(args.run_dir)
    m = run.properties()
    title = f"{m['preset']} seed {m['seed']}, {m['method']}, {m['fidelity']} ({run.steps} steps)"
    if args.kind == "topview":
        fig = topview(run.world, run.arrays, n_turns=args.turns, title=title)
    elif args.kind == "timeseries":
        fig = timeseries(run.arrays, title=title)
    else:
        fig = eigen_figure(run.arrays)
    with atomic_output(args.out, "--out") as tmp:  # no half-written figure, ever
        save_figure(fig, tmp)
    print(f"wrote {args.out}")
    return 0
