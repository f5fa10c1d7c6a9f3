"""``mjlos soak``: many random seeds across presets and scenario kinds (a benchmark, not CI).

Draws ``--episodes`` (preset, kind, seed) triples from one seeded stream, runs each (rollout by
default, or ``--fidelity kinematic`` in MuJoCo) in a process pool, and reports crashes (an
exception in a run), the failure rate (not reached, collision or stall), LOS statistics and the
recovery times, per preset and kind. ``--seeds A-B`` runs instead every preset and kind on
those seeds (the robustness table of docs/robustness.md); ``--noise STD`` adds localisation
noise to every kind. ``--worlds N`` first samples N worlds per preset and
reports how many needed the grid fallback or a redraw and what one costs. Every failure is
listed with its cause; ``--out DIR`` keeps every row in ``DIR/soak.jsonl``, appended as each
episode ends (one soak at a time per folder; a line cut short by an interruption is closed).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from mjlos import checks
from mjlos.core.missions import MISSIONS, needs
from mjlos.core.scenarios import KINDS
from mjlos.core.world import PRESETS
from mjlos.errors import InputError
from mjlos.experiments.journal import Journal
from mjlos.experiments.soak import drawn_jobs, grid_jobs, summary, world_sampling
from mjlos.experiments.study import RunOptions, parse_seeds, run_jobs
from mjlos.io import ensure_writable_dir


def _positive(text: str, option: str) -> int:
    return checks.integer(checks.ascii_int(text, option), option, 0, 1_000_000)


def world_sweep(n: int, presets) -> list[str]:
    """Sample ``n`` worlds per preset: lines with the time per world and the redraws."""
    return [f"  {w['preset']:8s} {n} seeds: every one a world, {w['redrawn']} redrawn from the "
            f"seed's next stream, {w['ms_per_world']:.2f} ms per world"
            for w in world_sampling(n, presets)]  # fmt: skip


_SMALL = tuple(p for p in sorted(PRESETS) if not needs(p).own)


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """The options, checked (integers in place of their text), without running anything."""
    p = argparse.ArgumentParser(prog="mjlos soak", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--episodes", default="1000", help="episodes to draw (default 1000)")
    p.add_argument("--worlds", default="0", help="also sample this many worlds per preset")
    p.add_argument(
        "--seed", default="0", help="the stream the (preset, kind, seed) draws come from"
    )
    p.add_argument("--seeds", help="every preset and kind on these seeds (N, A-B or a list) "
                   "instead of random draws")  # fmt: skip
    p.add_argument("--presets", default=",".join(_SMALL), help="with --seeds: which (default: "
                   "all but the city and the canyon)")  # fmt: skip
    p.add_argument("--kinds", default=",".join(KINDS), help="with --seeds: which kinds")
    p.add_argument("--noise", type=float, default=0.0,
                   help="localisation noise std per axis for every kind [m] (default 0)")  # fmt: skip
    p.add_argument("--fidelity", choices=("rollout", "kinematic"), default="rollout")
    p.add_argument("--jobs", default="2", help="processes (default 2)")
    p.add_argument("--out", help="folder for soak.jsonl (every row)")
    args = p.parse_args(argv)
    args.episodes = _positive(args.episodes, "--episodes")
    args.jobs = _positive(args.jobs, "--jobs")
    if args.jobs < 1:
        raise InputError("--jobs: expected an integer >= 1, got 0")
    args.worlds = _positive(args.worlds, "--worlds")
    args.seed = _positive(args.seed, "--seed")
    if args.seeds is not None:
        args.seeds = parse_seeds(args.seeds)
    args.presets = _names(args.presets, sorted(PRESETS), "--presets")
    args.kinds = _names(args.kinds, KINDS, "--kinds")
    return args


def _names(text: str, allowed, option: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in names if t not in allowed]
    if bad or not names:
        raise InputError(f"{option}: expected a comma list of {', '.join(allowed)}, got {text!r}")
    return names


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    out = ensure_writable_dir(args.out) if args.out else None
    # held from the start: a second soak into the folder is refused before anything runs
    log = Journal(Path(out) / "soak.jsonl", "soak").open() if out else None
    try:
        return _soak(args, log)
    finally:
        if log is not None:
            log.close()


def _soak(args: argparse.Namespace, log: Journal | None) -> int:
    presets = list(_SMALL)
    if args.worlds:
        print("worlds:")
        print("\n".join(world_sweep(args.worlds, presets)))
    mission = MISSIONS["forward"]
    noise = checks.noise(args.noise, "--noise")
    opts = RunOptions(fidelity=args.fidelity, config=mission.config(), noise=noise)
    if args.seeds is not None:  # the grid: every preset and kind on the same seeds
        jobs = grid_jobs(mission, opts, args.presets, args.kinds, args.seeds)
    else:
        jobs = drawn_jobs(mission, opts, args.episodes, args.seed, presets)
    n, jobs_n = len(jobs), args.jobs
    done = [0]
    t0 = time.perf_counter()

    def on_done(row: dict) -> None:
        done[0] += 1
        if log is not None:
            log.append(row)
        if done[0] % 50 == 0:
            print(f"  {done[0]}/{n} episodes, {time.perf_counter() - t0:.0f} s", flush=True)

    rows = run_jobs(jobs, jobs_n, on_done)
    noise = f", noise {args.noise:g} m" if args.noise else ""
    print(f"{n} episodes ({args.fidelity}, mission forward{noise}) in "
          f"{time.perf_counter() - t0:.0f} s")  # fmt: skip
    print(summary(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
