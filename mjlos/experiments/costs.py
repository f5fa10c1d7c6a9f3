"""What the guards of issue 16 cost (docs/robustness.md, "Limits and costs"): a resume's check
of each journal row against its seed's world, a journal append (with its fsync), and the
controller step in a world of the loader's most obstacles (:data:`~mjlos.core.world.MAX_OBSTACLES`)."""

from __future__ import annotations

import os
import tempfile
import time

import numpy as np

from mjlos.core.missions import get_mission
from mjlos.core.world import MAX_OBSTACLES, World
from mjlos.experiments.journal import Journal
from mjlos.experiments.study import RunOptions, run, world_key

__all__ = ["measure"]


def measure(seeds: int = 200, rows: int = 200, steps: int = 20) -> dict:
    """``{"resume_ms_per_seed", "append_ms_per_row", "step_ms_max_obstacles"}`` on dense
    ``forward`` worlds, seeds ``0..seeds-1``; the last on a ±6 km field of ``MAX_OBSTACLES``
    copies of dense seed 0's first cylinder, uniformly placed (seed 0), ``steps`` rollout steps."""
    m = get_mission("forward")
    t = time.perf_counter()
    for s in range(seeds):
        world_key(m.world("dense", s))
    resume = 1e3 * (time.perf_counter() - t) / seeds
    with (
        tempfile.TemporaryDirectory() as d,
        Journal(os.path.join(d, "results.jsonl"), "costs") as j,
    ):
        t = time.perf_counter()
        for s in range(rows):
            j.append({"seed": s})
        append = 1e3 * (time.perf_counter() - t) / rows
    big = m.world("dense", 0).to_dict()
    rng = np.random.default_rng(0)
    one = big["obstacles"][0]
    big["obstacles"] = [
        {**one, "center": [float(rng.uniform(-5000, 5000)), float(rng.uniform(-5000, 5000)), 0.0]}
        for _ in range(MAX_OBSTACLES)
    ]
    big["bounds"] = [-6000.0, 6000.0, -6000.0, 6000.0, *big["bounds"][4:]]
    ep = run(
        World.from_dict(big), RunOptions(fidelity="rollout", max_steps=steps, config=m.config())
    )
    return {
        "resume_ms_per_seed": resume,
        "append_ms_per_row": append,
        "step_ms_max_obstacles": ep.metrics["step_time_ms_mean"],
    }
