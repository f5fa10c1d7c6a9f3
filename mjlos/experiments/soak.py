"""Many random seeds across presets and scenario kinds: the library behind ``mjlos soak``.

:func:`drawn_jobs` draws the episodes from one seeded stream (:func:`grid_jobs`: every preset
and kind on the same seeds instead); :func:`world_sampling` measures what sampling a world
costs and how often the sampler redraws; :func:`summary` reports the rows: crashes, failures,
LOS statistics and recovery times per preset and kind, then every failure with its cause.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterable, Sequence

import numpy as np

from mjlos.core.missions import Mission
from mjlos.core.scenarios import KINDS
from mjlos.core.world import sample_world
from mjlos.experiments.study import Job, RunOptions

__all__ = ["drawn_jobs", "grid_jobs", "summary", "world_sampling"]


def world_sampling(n: int, presets: Iterable[str]) -> list[dict]:
    """Sample ``n`` worlds per preset: per preset, ``{"preset", "worlds", "redrawn",
    "ms_per_world"}`` (``redrawn``: worlds the sampler drew from the seed's next stream)."""
    out = []
    for preset in presets:
        t0 = time.perf_counter()
        attempts = [sample_world(preset, s).meta["attempt"] for s in range(n)]
        dt = (time.perf_counter() - t0) / max(n, 1)
        out.append({"preset": preset, "worlds": n, "redrawn": sum(a > 0 for a in attempts),
                    "ms_per_world": 1e3 * dt})  # fmt: skip
    return out


def grid_jobs(
    mission: Mission,
    options: RunOptions,
    presets: Sequence[str],
    kinds: Sequence[str],
    seeds: Sequence[int],
) -> list[Job]:
    """Every preset and kind on the same seeds, presets outermost."""
    return [Job(preset, seed, mission, options, kind=kind)
            for preset in presets for kind in kinds for seed in seeds]  # fmt: skip


def drawn_jobs(
    mission: Mission, options: RunOptions, episodes: int, stream: int, presets: Sequence[str]
) -> list[Job]:
    """``episodes`` (preset, kind, seed) triples drawn from ``np.random.default_rng(stream)``:
    a preset of ``presets``, a kind of :data:`~mjlos.core.scenarios.KINDS`, a seed
    in [0, 2³¹ − 1)."""
    rng = np.random.default_rng(stream)
    return [
        Job(str(rng.choice(presets)), int(rng.integers(0, 2**31 - 1)), mission, options,
            kind=str(rng.choice(KINDS)))
        for _ in range(episodes)
    ]  # fmt: skip


def _group_line(preset: str, kind: str, rs: list[dict]) -> str:
    los = np.array([r["los_fraction_exact"] for r in rs])
    rec = [r["los_recovery_s"] for r in rs if r.get("los_recovery_s") is not None]
    rec_s = f"{np.median(rec):.1f} / {max(rec):.1f}" if rec else "—"
    return (
        f"| {preset} | {kind} | {len(rs)} | {sum(bool(r['failure']) for r in rs)} | "
        f"{sum(r['collisions'] > 0 for r in rs)} | {los.mean():.4f} | {los.min():.3f} | {rec_s} | "
        f"{min(r['min_clearance_m_uav'] for r in rs):.2f} / "
        f"{min(r['min_clearance_m_ugv'] for r in rs):.2f} |"
    )


def summary(rows: list[dict]) -> str:
    """Crashes, failures, LOS and recovery per preset and kind (a Markdown table), then every
    failure's cause."""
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
    lines += [_group_line(preset, kind, rs) for (preset, kind), rs in sorted(groups.items())]
    failed = [r for r in ok if r["failure"]]
    rate = len(failed) / max(len(ok), 1)
    lines.append(f"failure rate {rate:.2%} ({len(failed)} of {len(ok)})")
    lines += [f"  {r['preset']} {r['kind']} seed {r['seed']}: {r['failure']}" for r in failed]
    return "\n".join(lines)
