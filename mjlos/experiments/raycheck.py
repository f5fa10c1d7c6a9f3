"""MuJoCo's ``mj_ray`` against the exact segment test, and the soft-min metric's confusion matrix
against the ray, on random LOS segments in random worlds: the library behind ``mjlos raycheck``.

Segments join a random point above the ground (the UAV) to a random ground point (the rover),
both outside every cylinder. A disagreement between the ray and the exact test is reported with
the segment's exact clearance, which is ~0 for grazing segments; the metric may disagree with
the ray only within its band ``0 <= clearance <= b + log S/κ + log N/κ`` (the soft-min of
eq. 14 under the true clearance: spec §7.9).
"""

from __future__ import annotations

import numpy as np

from mjlos.core.config import ControllerConfig
from mjlos.core.geometry import segment_clearance, segment_intersects, signed_distance
from mjlos.core.los import assess_los
from mjlos.core.world import WorldConfig, sample_world
from mjlos.sim.physics import LOSPhysics

__all__ = ["check", "random_segments"]


def random_segments(world, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` (UAV, rover) pairs outside all cylinders, the UAV at 1–40 m, the rover on the ground."""
    x0, x1, y0, y1 = world.bounds[:4]
    out_a, out_b = [], []
    while len(out_a) < n:
        a = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(1.0, 40.0)])
        b = a + np.array([*rng.uniform(-40, 40, 2), 0.0])
        b[2] = 0.0
        if (
            len(world.obstacles)
            and min(signed_distance(np.stack([a, b]), world.obstacles).min(axis=1)) <= 0
        ):
            continue
        out_a.append(a)
        out_b.append(b)
    return np.array(out_a), np.array(out_b)


def check(
    n_worlds: int,
    n_segments: int,
    seed: int = 0,
    n_ground: int = 40,
    n_elevated: int = 5,
    metric: bool = True,
) -> dict:
    """Cast ``n_segments`` random segments in each of ``n_worlds`` worlds (world i drawn with
    seed 1000 × ``seed`` + i, ``n_ground`` cylinders and ``n_elevated`` occluders): the ray's
    agreement with the exact test, its disagreements, and (``metric``) the soft-min metric's
    confusion matrix against the ray with the disagreements outside its band."""
    rng = np.random.default_rng(seed)
    cfg = ControllerConfig()
    agree = total = 0
    disagreements = []
    confusion = {"ray_clear_metric_clear": 0, "ray_clear_metric_blocked": 0,
                 "ray_blocked_metric_clear": 0, "ray_blocked_metric_blocked": 0}  # fmt: skip
    band_violations = 0
    band = cfg.buffer + np.log(cfg.n_samples) / cfg.kappa
    for w_i in range(n_worlds):
        world = sample_world(
            WorldConfig(n_obstacles=n_ground, n_elevated=n_elevated), seed * 1000 + w_i
        )
        physics = LOSPhysics.from_world(world, "kinematic")
        physics.forward()
        band_w = band + np.log(len(world.obstacles)) / cfg.kappa
        for a, b in zip(*random_segments(world, n_segments, rng)):
            ray_blocked = not physics.ray_clear(a, b)
            exact_blocked = bool(segment_intersects(a, b, world.obstacles).any())
            total += 1
            if ray_blocked == exact_blocked:
                agree += 1
            else:
                clr = float(segment_clearance(a, b, world.obstacles).min())
                disagreements.append({"world": w_i, "a": a.tolist(), "b": b.tolist(), "ray": ray_blocked,
                                      "exact": exact_blocked, "exact_clearance_m": clr})  # fmt: skip
            if not metric:
                continue
            metric_blocked = assess_los(a, b, world.obstacles, cfg).delta_los_min < cfg.eps_los
            key = f"ray_{'blocked' if ray_blocked else 'clear'}_metric_{'blocked' if metric_blocked else 'clear'}"
            confusion[key] += 1
            if ray_blocked != metric_blocked:
                clr = float(segment_clearance(a, b, world.obstacles).min())
                if not (-1e-9 <= clr <= band_w + 1e-9):
                    band_violations += 1
    return {
        "segments": total,
        "ray_vs_exact_agreement": agree / total,
        "disagreements": disagreements,
        "max_disagreement_clearance_m": max(
            (abs(x["exact_clearance_m"]) for x in disagreements), default=0.0
        ),
        "metric_confusion": confusion,
        "metric_band_m": float(band + np.log(n_ground + n_elevated) / cfg.kappa),
        "metric_disagreements_outside_band": band_violations,
    }
