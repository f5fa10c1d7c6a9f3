"""The front of reconnaissance against connectivity: the library behind ``mjlos tradeoff``.

For every target lead and cruise altitude (a :class:`~mjlos.core.missions.Mission` of
its own, the UAV starting 5 m ahead), the proposed controller on the same seeds: :func:`jobs`
builds the runs, :func:`table` reports them per cell (how often both goals are reached, the
exact LOS fraction, the lead achieved, the steps and the path length).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mjlos.core.missions import Mission
from mjlos.experiments.study import Job, RunOptions

__all__ = ["START_AHEAD", "cells", "jobs", "table"]

START_AHEAD = 5.0  # m: where every cell's UAV starts ahead of the rover


def cells(
    leads: Sequence[float], altitudes: Sequence[float], fidelity: str = "rollout"
) -> list[tuple[float, float, Mission, RunOptions]]:
    """``(lead, altitude, mission, options)`` per cell, leads outermost."""
    out = []
    for lead in leads:
        for alt in altitudes:
            m = Mission(f"lead{lead:g}_alt{alt:g}", lead, alt, START_AHEAD)
            out.append((lead, alt, m, RunOptions(fidelity=fidelity, config=m.config())))
    return out


def jobs(preset: str, seeds: Sequence[int], cell_list: Sequence[tuple]) -> list[Job]:
    """One job per cell of :func:`cells` and seed; each row carries its ``cell``
    (``[lead, altitude]``)."""
    return [Job(preset, s, m, opts, {"cell": [lead, alt]})
            for lead, alt, m, opts in cell_list for s in seeds]  # fmt: skip


def table(rows: list[dict], leads: Sequence[float], altitudes: Sequence[float]) -> str:
    """The rows as a Markdown table, one line per (lead, altitude) with finished runs: reached,
    collided runs, exact LOS fraction (mean / min), the lead achieved (the median over seeds of
    each episode's median lead), mean steps and path length."""
    out = [
        "| lead target [m] | altitude [m] | reached | collisions | LOS exact (mean / min) | "
        "lead achieved [m] | steps | path [m] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for lead in leads:
        for alt in altitudes:
            rs = [r for r in rows if r["cell"] == [lead, alt] and "error" not in r]
            if not rs:
                continue
            los = np.array([r["los_fraction_exact"] for r in rs])
            out.append(
                f"| {lead:g} | {alt:g} | {sum(r['reached'] for r in rs)}/{len(rs)} | "
                f"{sum(r['collisions'] > 0 for r in rs)} | {los.mean():.4f} / {los.min():.3f} | "
                f"{np.median([r['lead_m_median'] for r in rs]):.1f} | "
                f"{np.mean([r['steps'] for r in rs]):.0f} | {np.mean([r['path_length_m'] for r in rs]):.0f} |"
            )
    return "\n".join(out)
