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
from collections import defaultdict
from pathlib import Path

import numpy as np

from mjlos import checks
from mjlos.core.world import PRESETS, sample_world
from mjlos.errors import InputError
from mjlos.experiments.journal import Journal
from mjlos.experiments.missions import MISSIONS
from mjlos.experiments.scenarios import KINDS
from mjlos.experiments.study import Job, RunOptions, parse_seeds, run_jobs
from mjlos.io import ensure_writable_dir


def _positive(text: str, option: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise InputError(f"{option}: expected an integer >= 0, got {text!r}") from None
    if not 0 <= v <= 1_000_000:
        raise InputError(f"{option}: expected an integer in [0, 1000000], got {v}")
    return v


def world_sweep(n: int, presets) -> list[str]:
    """Sample ``n`` worlds per preset: lines with the time per world and the redraws."""
    lines = []
    for preset in presets:
        t0 = time.perf_counter()
        attempts = [sample_world(preset, s).meta["attempt"] for s in range(n)]
        dt = (time.perf_counter() - t0) / max(n, 1)
        redrawn = sum(a > 0 for a in attempts)
        lines.append(f"  {preset:8s} {n} seeds: every one a world, {redrawn} redrawn from the "
                     f"seed's next stream, {1e3 * dt:.2f} ms per world")  # fmt: skip
    return lines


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
    p.add_argument("--presets", default=",".join(sorted(PRESETS)), help="with --seeds: which")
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
    presets = sorted(PRESETS)
    if args.worlds:
        print("worlds:")
        print("\n".join(world_sweep(args.worlds, presets)))
    mission = MISSIONS["forward"]
    noise = checks.noise(args.noise, "--noise")
    opts = RunOptions(fidelity=args.fidelity, config=mission.config(), noise=noise)
    if args.seeds is not None:  # the grid: every preset and kind on the same seeds
        jobs = [Job(preset, seed, mission, opts, kind=kind)
                for preset in args.presets for kind in args.kinds for seed in args.seeds]  # fmt: skip
    else:
        rng = np.random.default_rng(args.seed)
        jobs = [
            Job(str(rng.choice(presets)), int(rng.integers(0, 2**31 - 1)), mission, opts,
                kind=str(rng.choice(KINDS)))
            for _ in range(args.episodes)
        ]  # fmt: skip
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


def summary(rows: list[dict]) -> str:
    """Crashes, failures, LOS and recovery per preset and kind, then every failure's cause."""
    crashes = [r for r in rows if "error" in r]
    ok = [r for r in rows if "error" not in r]
    lines = [f"crashes: {len(crashes)}"]
    lines += [f"  {r['preset']} {r.get('kind')} seed {r['seed']}: {r['error']}" for r in crashes]
    groups: dict = defaultdict(list)
    for r in ok:
        groups[(r["preset"], r["kind"])].append(r)
    lines.append("| preset | kind | episodes | failed | collisions | LOS mean | LOS worst | "
                 "recovery median / max [s] | least clearance UAV / rover [m] |")  # fmt: skip
    lines.append("|---|---|---|---|---|---|---|---|---|")
    for (preset, kind), rs in sorted(groups.items()):
        los = np.array([r["los_fraction_exact"] for r in rs])
        rec = [r["los_recovery_s"] for r in rs if r.get("los_recovery_s") is not None]
        rec_s = f"{np.median(rec):.1f} / {max(rec):.1f}" if rec else "—"
        lines.append(
            f"| {preset} | {kind} | {len(rs)} | {sum(bool(r['failure']) for r in rs)} | "
            f"{sum(r['collisions'] > 0 for r in rs)} | {los.mean():.4f} | {los.min():.3f} | {rec_s} | "
            f"{min(r['min_clearance_m_uav'] for r in rs):.2f} / "
            f"{min(r['min_clearance_m_ugv'] for r in rs):.2f} |"
        )
    failed = [r for r in ok if r["failure"]]
    rate = len(failed) / max(len(ok), 1)
    lines.append(f"failure rate {rate:.2%} ({len(failed)} of {len(ok)})")
    lines += [f"  {r['preset']} {r['kind']} seed {r['seed']}: {r['failure']}" for r in failed]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
