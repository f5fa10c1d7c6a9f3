"""``mjlos replay RUN_DIR --save OUT.rrd``: a finished run directory into a Rerun recording.

Nothing is re-simulated: the scene comes from ``scenario.json``, every step from
``trajectory.npz`` (attitudes from its ``qpos`` where recorded), the recording properties from
``metrics.json``. The shipped blueprint (3D scene beside the plots) comes with it. Instead of
``--save``: ``--spawn`` (a local viewer), ``--connect [--url URL]``, ``--serve``, ``--stdout``.
"""

from __future__ import annotations

import argparse
import time

from mjlos.errors import InputError
from mjlos.experiments.runfolder import load_run, run_files
from mjlos.io import check_output
from mjlos.viz.rerun_log import (
    add_rerun_args,
    check_rerun_args,
    replay_run,
    rerun_session,
    rerun_wanted,
)


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="mjlos replay",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory written by mjlos run")
    add_rerun_args(p)
    args = p.parse_args(argv)
    if not rerun_wanted(args):
        raise InputError(
            "no Rerun sink: give --save OUT.rrd, --spawn, --connect [--url URL], --serve or --stdout"
        )
    check_rerun_args(args)
    if args.save is not None:
        check_output(args.save, "--save", ".rrd", protected=run_files(args.run_dir, "RUN_DIR"))
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    t0 = time.perf_counter()
    run = load_run(args.run_dir)
    with rerun_session(args, run.world, recording_id=run.path.resolve().name) as rec:
        replay_run(run, rec)
    if not args.stdout:
        where = args.save or args.url or ("a spawned viewer" if args.spawn else "the viewer")
        print(
            f"replayed {run.steps} steps of {run.path} into {where} in {time.perf_counter() - t0:.2f} s"
        )
    return 0
