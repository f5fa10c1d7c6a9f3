"""Pieces shared by the command-line tools: methods, seed lists, resumable studies, output."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mjlos.config import ControllerConfig
from mjlos.io import atomic_savez, atomic_write_text
from mjlos.world import PRESETS

METHODS = ("proposed", "paper")


def add_episode_args(p: argparse.ArgumentParser) -> None:
    """The options ``mjlos run`` and ``mjlos rollout`` share."""
    p.add_argument(
        "--preset", choices=sorted(PRESETS), default="dense", help="world preset (default dense)"
    )
    p.add_argument("--seed", type=int, default=0, help="world seed (default 0)")
    p.add_argument("--seeds", help="a study over seeds: N, A-B or a comma list (overrides --seed)")
    p.add_argument("--scenario", help="a World JSON file instead of a preset")
    p.add_argument("--method", choices=METHODS, default="proposed")
    p.add_argument(
        "--backend", choices=("numba", "numpy"), default="numba", help="controller backend"
    )
    p.add_argument(
        "--max-steps", type=int, default=4000, help="episode limit (default 4000, Section 3.3)"
    )
    p.add_argument("--json", action="store_true", help="print metrics as JSON")


def method_config(method: str) -> ControllerConfig:
    if method not in METHODS:
        raise ValueError(f"--method: expected one of {METHODS}, got {method!r}")
    return ControllerConfig.paper() if method == "paper" else ControllerConfig()


def parse_seeds(text: str) -> list[int]:
    """``"7"``, ``"0-49"`` or ``"1,4,9"`` -> a list of seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                a, b = part.split("-")
                seeds.extend(range(int(a), int(b) + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise ValueError(f"--seeds: expected N, A-B or a comma list, got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise ValueError(f"--seeds: expected non-negative seeds, got {text!r}")
    return seeds


# (metrics key, column width, format spec, label); "step µs" shows step_time_ms_mean × 1000.
COLUMNS = (
    ("seed", 5, "", "seed"),
    ("steps", 6, "", "steps"),
    ("reached", 7, "", "reached"),
    ("collisions", 5, "", "coll"),
    ("collisions_contact", 7, "", "contact"),
    ("los_fraction_exact", 7, ".4f", "LOS"),
    ("los_fraction_ray", 7, ".4f", "LOSray"),
    ("min_clearance_m_uav", 7, ".2f", "clr_u"),
    ("min_clearance_m_ugv", 7, ".2f", "clr_v"),
    ("path_length_m", 8, ".1f", "L [m]"),
    ("step_time_ms_mean", 8, ".1f", "step µs"),
)


def header(keys: tuple[str, ...]) -> str:
    return " ".join(f"{label:>{w}}" for k, w, _, label in COLUMNS if k in keys)


def row(m: dict, keys: tuple[str, ...]) -> str:
    def cell(k, v):
        if k == "reached":
            return "yes" if v else "no"
        return v * 1e3 if k == "step_time_ms_mean" else v

    return " ".join(f"{cell(k, m[k]):>{w}{spec}}" for k, w, spec, _ in COLUMNS if k in keys)


def write_episode(
    out: Path, world, metrics: dict, arrays: dict[str, np.ndarray], xml: str | None = None
) -> None:
    """``scenario.json``, ``trajectory.npz``, ``metrics.json`` (and ``world.xml``), each atomically;
    the metrics last, so their presence means the episode's files are complete."""
    world.save(out / "scenario.json")
    if xml is not None:
        atomic_write_text(out / "world.xml", xml)
    atomic_savez(out / "trajectory.npz", **arrays)
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=1))


def run_study(
    seeds: list[int],
    run_one: Callable[[int], dict],
    out: Path | None,
    match: dict,
    keys: tuple[str, ...],
    title: str,
) -> list[dict]:
    """Run ``run_one(seed)`` per seed, printing a row each; with ``out`` append every finished seed
    to ``out/results.jsonl`` at once and skip the seeds already there whose ``match`` fields agree."""
    done: dict[int, dict] = {}
    log = None
    if out is not None:
        path = out / "results.jsonl"
        if path.exists():
            for line in path.read_text().splitlines():
                try:
                    r = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line cut short by an interruption
                if all(r.get(k) == v for k, v in match.items()):
                    done[r["seed"]] = r
        log = path.open("a")
        if path.stat().st_size and not path.read_bytes().endswith(b"\n"):
            log.write("\n")  # close a line cut short by an interruption
    print(title + (f" (resuming: {len(set(done) & set(seeds))} done)" if done else ""))
    print(header(keys))
    try:
        for s in seeds:
            if s not in done:
                done[s] = run_one(s)
                if log is not None:
                    log.write(json.dumps(done[s]) + "\n")
                    log.flush()
            print(row(done[s], keys), flush=True)
    finally:
        if log is not None:
            log.close()
    rs = [done[s] for s in seeds]
    reached = [r for r in rs if r["reached"]]
    line = (
        f"reached both goals: {len(reached)}/{len(rs)}   episodes with a collision: "
        f"{sum(r['collisions'] > 0 or r.get('collisions_contact', 0) > 0 for r in rs)}   "
        f"mean LOS fraction (exact): {np.mean([r['los_fraction_exact'] for r in rs]):.4f}"
    )
    if "los_fraction_ray" in keys:
        line += f"   (ray): {np.mean([r['los_fraction_ray'] for r in rs]):.4f}"
    if reached:
        line += f"   mean steps (reached): {np.mean([r['steps'] for r in reached]):.0f}"
    print(line)
    for r in rs:
        if r.get("failure"):
            print(f"  seed {r['seed']}: {r['failure']}")
    return rs


def print_metrics(m: dict, keys: tuple[str, ...]) -> None:
    for k in keys:
        v = m[k]
        print(f"  {k:<26} {v:.4g}" if isinstance(v, float) else f"  {k:<26} {v}")
    if m.get("failure"):
        print(f"  failure: {m['failure']}")
