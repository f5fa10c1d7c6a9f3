"""``mjlos compare``: every method on every seed, one row per run, a summary with confidence intervals.

Runs each (method, seed) pair of ``--methods`` × ``--seeds`` in the preset's worlds for the
mission, at the fidelity, on ``--jobs`` local processes or through Ray (``--backend ray``, with
``--address auto`` for an existing cluster). Writes to ``--out``:

- ``results.jsonl``: the journal, one row appended as each run finishes; an interrupted sweep
  keeps every finished run and a rerun skips them (same scenario and options: the run_key);
- ``sweep.json``: what the rows were made with; a rerun with other options is refused;
- ``rows.csv`` (and ``rows.parquet`` with pyarrow): one row per run the folder holds;
- ``summary.md`` and ``summary.json``: per method the success rate, collisions and contacts,
  LOS fraction, lead, stalls and the paper's Table 4 columns, each the mean with its 95 %
  confidence interval over seeds, and the paired differences against ``proposed`` (or
  ``--reference``).

Those files always cover every run of the folder, all seeds and methods any sweep into it ran;
what is printed is the summary of this invocation's seeds and methods (and, where the folder
holds more, a line saying what its files cover). Two sweeps into one folder at once: the second
is refused. A journal row edited by hand (its keys no longer those of its seed and method) or
of an unknown method is dropped, with one warning line.

A failing run (an exception, NaN physics) is recorded with its cause and the sweep goes on.
``docs/compare.md`` describes every column and the intervals.
"""

from __future__ import annotations

import argparse
import sys

from mjlos.core.missions import MISSIONS, get_mission, needs
from mjlos.core.scenarios import KINDS
from mjlos.core.world import PRESETS
from mjlos.errors import InputError
from mjlos.experiments.backends import BACKENDS, check_backend
from mjlos.experiments.compare import Sweep, run_sweep, seed_span, summary_markdown
from mjlos.experiments.methods import METHODS
from mjlos.experiments.study import FIDELITIES
from mjlos.tools.common import ascii_int, parse_seeds

MAX_RUNS = 1_000_000  # (method, seed) pairs in one sweep


# What a terminal shows (at most 140 characters wide); summary.md and summary.json have every column.
TERMINAL_COLUMNS = ("success", "los_exact", "collided", "steps", "step_ms")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mjlos compare", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--preset", choices=sorted(PRESETS), default="dense", help="(default dense)")
    p.add_argument("--seeds", default="0-19", help="N, A-B or a comma list (default 0-19)")
    p.add_argument("--methods", default="proposed,paper",
                   help=f"comma list of {', '.join(METHODS)} (default proposed,paper)")  # fmt: skip
    p.add_argument(
        "--mission", choices=tuple(MISSIONS), help="(default forward; the canyon's lead30)"
    )
    p.add_argument("--reference", help="the method the paired differences are against "
                   "(default proposed where it runs, else the first of --methods)")  # fmt: skip
    p.add_argument("--kind", choices=KINDS, default="plain", help="scenario kind (default plain)")
    p.add_argument("--fidelity", choices=FIDELITIES, default="rollout", help="(default rollout)")
    p.add_argument("--max-steps", type=ascii_int, help="episode limit (default 4000; city: 10000)")
    p.add_argument(
        "--jobs", type=ascii_int, default=1, help="processes, or local Ray CPUs (default 1)"
    )
    p.add_argument("--backend", choices=BACKENDS, default="process", help="(default process)")
    p.add_argument(
        "--address", help="--backend ray: an existing cluster (auto, HOST:PORT, ray://...)"
    )
    p.add_argument(
        "--out", help="output folder (default runs/compare_<preset>[_<kind>]_<mission>_<fidelity>)"
    )
    p.add_argument("--retry-errors", action="store_true", help="rerun the journal's failed runs")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    return p


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """The options, checked; ``args.sweep`` (a :class:`~mjlos.experiments.compare.Sweep`) and ``args.out``
    (with its default) filled in. Nothing is run or written."""
    return with_sweep(build_parser().parse_args(argv))


def with_sweep(args: argparse.Namespace) -> argparse.Namespace:
    """``args`` of :func:`build_parser`'s options, checked, with ``args.sweep`` and ``args.out``
    filled in."""
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    if not methods:
        raise InputError(f"--methods: expected a comma list of method names, got {args.methods!r}")
    seeds = parse_seeds(args.seeds)
    if len(seeds) * len(methods) > MAX_RUNS:
        raise InputError(
            f"--seeds: at most {MAX_RUNS} runs per sweep, got {len(seeds)} seeds x "
            f"{len(methods)} methods; split the sweep (the journal keeps adding to one --out)"
        )
    check_backend(args.backend, args.jobs, args.address)
    args.mission = args.mission or needs(args.preset).mission
    args.sweep = Sweep(preset=args.preset, seeds=tuple(seeds), methods=methods,
                       mission=get_mission(args.mission), fidelity=args.fidelity,
                       max_steps=args.max_steps if args.max_steps is not None else
                       needs(args.preset).max_steps, kind=args.kind,
                       reference=args.reference)  # fmt: skip
    kind = "" if args.kind == "plain" else f"_{args.kind}"
    args.out = args.out or f"runs/compare_{args.preset}{kind}_{args.mission}_{args.fidelity}"
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    sweep, out, methods = args.sweep, args.out, args.sweep.methods
    from tqdm import tqdm

    bar = tqdm(total=len(methods) * len(sweep.seeds), unit="run", file=sys.stderr,
               disable=args.no_progress, dynamic_ncols=True)  # fmt: skip
    failed = []

    def on_row(row: dict, kept: bool) -> None:
        if row.get("error"):
            failed.append(row)
        bar.update(1)
        bar.set_postfix_str(
            f"{row.get('method')} seed {row.get('seed')}" + (" (kept)" if kept else "")
        )

    try:
        res = run_sweep(
            sweep, out, args.jobs, args.backend, args.address, on_row, args.retry_errors
        )
    finally:
        bar.close()
    print(summary_markdown(res.summary, columns=TERMINAL_COLUMNS), end="")
    for r in failed:
        print(f"run failed: {r.get('method')} seed {r.get('seed')}: {r['error']}", file=sys.stderr)
    rate = f" = {res.runs_per_s:.2f} runs/s" if res.runs_per_s else ""
    files = f"{out}/{{rows.csv, summary.md, summary.json}}"
    print(f"\n(the columns above; every column: {out}/summary.md)")
    print(f"{res.ran} runs in {res.wall_s:.1f} s{rate} ({args.backend}, --jobs {args.jobs}); "
          f"{res.kept} kept from {out}/results.jsonl; wrote {files}")  # fmt: skip
    whole = res.folder_summary["setup"]
    n = sum(e["runs"] for e in res.folder_summary["methods"].values())
    if n != len(res.rows):
        print(
            f"{files} cover all {n} runs of the folder: methods {', '.join(whole['methods'])}; "
            f"seeds {seed_span(whole['seeds'])} ({len(whole['seeds'])})"
        )
    return 0
