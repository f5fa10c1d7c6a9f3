"""Re-judging an episode from its trajectory, independently of the metrics that reported it
(issue 21): LOS by MuJoCo's ``mj_ray`` on the world's model, collisions by sampling each step's
move densely against the cylinders with a distance written here, not :mod:`mjlos.core.geometry`.

``rejudge(episode)`` compares what the package reported (``los_fraction_exact``,
``collisions``) with those verdicts: a collision the package did not report, or an LOS
fraction other than the ray's, is a finding. Sampling can miss a graze shallower than about
``spacing² / (8 R)`` that the exact segment test counts, so a collision the re-judge misses
comes with its depth; the ray and the exact test disagree only on segments that graze a
cylinder (``mjlos raycheck``). Static obstacle sets only: a scenario whose obstacles appear or
move is refused.
"""

from __future__ import annotations

import numpy as np

from mjlos.errors import InputError

__all__ = ["cylinder_distance", "rejudge", "sampled_collisions"]


def cylinder_distance(points: np.ndarray, centers, radii, heights) -> np.ndarray:
    """Euclidean distance ``(P, N)`` from each point to each solid upright cylinder (0 inside);
    ``centers[:, 2]`` is the base, ``heights`` the length up from it."""
    p = np.asarray(points, dtype=float)[:, None, :]
    c = np.asarray(centers, dtype=float)[None]
    radial = np.hypot(p[..., 0] - c[..., 0], p[..., 1] - c[..., 1]) - np.asarray(radii)[None]
    below = c[..., 2] - p[..., 2]
    above = p[..., 2] - (c[..., 2] + np.asarray(heights)[None])
    axial = np.maximum(below, above)
    return np.hypot(np.maximum(radial, 0.0), np.maximum(axial, 0.0))


def _samples(x: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` m or closer along each move ``x_k → x_{k+1}``, and each point's
    step ``k``."""
    pts, step = [], []
    for k in range(len(x) - 1):
        n = max(2, int(np.ceil(np.linalg.norm(x[k + 1] - x[k]) / spacing)) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        pts.append(x[k] + s * (x[k + 1] - x[k]))
        step.append(np.full(n, k))
    return np.concatenate(pts), np.concatenate(step)


def sampled_collisions(x_u, x_v, obstacles, radius_u: float, radius_v: float, height_v: float,
                       spacing: float = 0.02) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Per step, does the UAV's hull (a ball) or the rover's (an upright cylinder of
    ``radius_v``, ``height_v`` on its ground point) meet a true cylinder somewhere along its
    move? ``(uav (T−1,), ugv (T−1,))`` bool, by points ``spacing`` m apart."""
    c, r, h = obstacles.centers, obstacles.radii, obstacles.heights
    n = len(x_u) - 1
    col_u, col_v = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    if not len(r) or n < 1:
        return col_u, col_v
    pts, k = _samples(np.asarray(x_u, dtype=float), spacing)
    for lo in range(0, len(pts), 4096):
        d = cylinder_distance(pts[lo : lo + 4096], c, r, h)
        hit = (d <= radius_u).any(axis=1)
        col_u[k[lo : lo + 4096][hit]] = True
    ground = np.asarray(x_v, dtype=float) * [1.0, 1.0, 0.0]
    pts, k = _samples(ground, spacing)
    overlaps = (c[:, 2] <= height_v) & (c[:, 2] + h >= 0.0)  # the hull's height span meets it
    for lo in range(0, len(pts), 4096):
        p = pts[lo : lo + 4096]
        radial = np.hypot(p[:, None, 0] - c[None, :, 0], p[:, None, 1] - c[None, :, 1])
        hit = ((radial <= r[None] + radius_v) & overlaps[None]).any(axis=1)
        col_v[k[lo : lo + 4096][hit]] = True
    return col_u, col_v


def rejudge(episode, spacing: float = 0.02) -> dict:
    """What ``episode`` (a :class:`~mjlos.experiments.study.Episode`) reported beside the
    independent verdicts: ``los_reported`` / ``los_ray`` (the share of rows whose link the ray
    finds clear), ``collisions_reported`` / ``collisions_sampled`` (steps), and the rows where
    the ray and the package's exact LOS disagree."""
    from mjlos.experiments.metrics import los_clear
    from mjlos.experiments.study import vehicle_sizes
    from mjlos.sim.physics import LOSPhysics

    world, tr, m = episode.world, episode.trajectory, episode.metrics
    if world.dynamic:
        raise InputError("episode: its obstacles appear or move; only static worlds are re-judged")
    r_u, r_v, h_v = vehicle_sizes(episode.options.fidelity)
    physics = LOSPhysics.from_world(world, "kinematic")
    physics.forward()
    ray = np.array([physics.ray_clear(a, b) for a, b in zip(tr.x_u, tr.x_v, strict=True)])
    exact = los_clear(tr.x_u, tr.x_v, world.obstacles)
    col_u, col_v = sampled_collisions(tr.x_u, tr.x_v, world.obstacles, r_u, r_v, h_v, spacing)
    return {
        "method": episode.options.method,
        "seed": world.seed,
        "los_reported": float(m["los_fraction_exact"]),
        "los_ray": float(ray.mean()),
        "ray_vs_exact_rows": int(np.sum(ray != exact)),
        "collisions_reported": int(m["collisions"]),
        "collisions_sampled": int(np.sum(col_u) + np.sum(col_v)),
    }
