"""Closed-loop kinematic studies on seeded dense worlds: Algorithm 1 as printed, and the
proposed controller from random starts (the forward-reconnaissance studies are in
``test_reconnaissance.py``).

Marked slow; they run in CI too. Every failure is reported with its cause by
``mjlos.experiments.metrics.failure_cause``; the thresholds are the issue's, not tuned to the seeds.
"""

import dataclasses

import numpy as np
import pytest

from mjlos.core.config import ControllerConfig
from mjlos.core.geometry import planar_signed_distance, segment_intersects, signed_distance
from mjlos.core.world import sample_world
from mjlos.experiments.episode import rollout
from mjlos.experiments.metrics import episode_metrics, failure_cause

pytestmark = pytest.mark.slow


def _study(config, seeds):
    rows = []
    for s in seeds:
        w = sample_world("dense", s)
        tr = rollout(w, config)
        m = episode_metrics(tr, w)
        m["seed"] = s
        m["failure"] = failure_cause(tr, w, m)
        rows.append(m)
    return rows


def test_paper_mode_collides_as_spec_predicts():
    """Algorithm 1 as printed cannot steer (spec §7.1): it drives through cylinders on these seeds."""
    rows = _study(ControllerConfig.paper(), range(10))
    for r in rows:
        print(
            f"paper seed {r['seed']}: steps {r['steps']} reached {r['reached']} collisions {r['collisions']} "
            f"LOS {r['los_fraction_exact']:.3f}"
        )
    assert sum(r["collisions"] > 0 for r in rows) >= 8


def _random_start(world, rng, buffer):
    lo, hi = 5.0, 95.0
    while True:
        xv = np.array([*rng.uniform(lo, hi, 2), 0.0])
        if planar_signed_distance(xv, world.obstacles, buffer).min() < 0.5:
            continue
        xu = xv + np.array([*rng.uniform(-10, 10, 2), rng.uniform(8.0, 28.0)])
        if signed_distance(xu, world.obstacles, buffer).min() < 0.5:
            continue
        return xu, xv


def test_never_enters_an_inflated_cylinder_from_200_random_starts():
    """From 200 random starts in 10 dense worlds, no state and no step meets an inflated cylinder."""
    cfg = ControllerConfig()
    rng = np.random.default_rng(2026)
    starts = 0
    for s in range(10):
        w = sample_world("dense", s)
        for _ in range(20):
            xu, xv = _random_start(w, rng, cfg.buffer)
            tr = rollout(dataclasses.replace(w, start_u=xu, start_v=xv), cfg, max_steps=250)
            starts += 1
            assert signed_distance(tr.x_u, w.obstacles, cfg.buffer).min() >= 0.0, (s, xu, xv)
            assert planar_signed_distance(tr.x_v, w.obstacles, cfg.buffer).min() >= 0.0, (s, xu, xv)
            for x in (tr.x_u, tr.x_v):
                for a, b in zip(x[:-1], x[1:]):
                    assert not segment_intersects(a, b, w.obstacles, cfg.buffer).any(), (s, xu, xv)
    assert starts == 200
