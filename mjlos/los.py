"""LOS assessment (eqs. 8–24, 36): the differentiable metric Φ_LOS and the blockage indicator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjlos.config import ControllerConfig
from mjlos.geometry import (
    Cylinders,
    printed_clearance,
    segment_clearance,
    segment_intersects,
    segment_samples,
    signed_distance,
    softmin,
)

__all__ = ["LOSAssessment", "assess_los", "blockage_exact", "clearance_fn"]


@dataclass(frozen=True, eq=False)
class LOSAssessment:
    """Everything eqs. 8–24 and 36 compute for one configuration. Lengths in m."""

    delta_min: np.ndarray  # (N,) Δ_i^min, per-obstacle soft-min clearance of the segment, eq. 14
    delta_los_min: float  # Δ_LOS^min, eq. 23 (+inf with no obstacles)
    d_min_u: float  # d_u^min, eq. 19
    d_min_v: float  # d_v^min, eq. 19
    c_u: float  # eq. 20
    c_v: float  # eq. 20
    x_c: np.ndarray  # (3,) reference point, eq. 15
    weights: np.ndarray  # (N,) w_i, eq. 21
    phi_los: float  # Φ_LOS, eq. 22
    phi_bar: float  # Φ̄ = Φ/(1+Φ), eq. 36
    sigma_blk: float  # blockage indicator, eq. 24 (or its exact variant, SPEC §7)


def clearance_fn(config: ControllerConfig):
    """The point-to-cylinder clearance selected by ``config.clearance`` (SPEC §3)."""
    return signed_distance if config.clearance == "sdf" else printed_clearance


def assess_los(
    x_u: np.ndarray, x_v: np.ndarray, obstacles: Cylinders, config: ControllerConfig
) -> LOSAssessment:
    """Evaluate eqs. 10–24 and 36 for UAV at ``x_u`` and UGV at ``x_v`` (both (3,), m).

    With no obstacles Φ_LOS = 0, Δ's are +inf, σ_blk = 0 and x_c is the centroid.
    """
    cfg = config
    x_u = np.asarray(x_u, dtype=float)
    x_v = np.asarray(x_v, dtype=float)
    n = len(obstacles)
    if n == 0:
        empty = np.zeros(0)
        return LOSAssessment(
            empty, np.inf, np.inf, np.inf, 0.0, 0.0, 0.5 * (x_u + x_v), empty, 0.0, 0.0, 0.0
        )
    clr = clearance_fn(cfg)
    pts = segment_samples(x_u, x_v, cfg.n_samples)  # eq. 10
    delta = clr(pts, obstacles, cfg.buffer)  # (S, N), eqs. 11-13
    delta_min = softmin(delta, cfg.kappa, axis=0)  # eq. 14
    agents = clr(np.stack([x_u, x_v]), obstacles, cfg.buffer)  # (2, N), eqs. 16-18
    d_min = softmin(agents, cfg.kappa_c, axis=1)  # eq. 19
    if cfg.reference == "centroid":
        c_u = c_v = 1.0
    else:
        c_u, c_v = 1.0 / (np.maximum(d_min, 0.0) + cfg.eps_c)  # eq. 20, clamped (SPEC §3)
    x_c = (c_u * x_u + c_v * x_v) / (c_u + c_v)  # eq. 15
    r2 = np.sum((obstacles.centers - x_c) ** 2, axis=1)
    w = np.exp(-r2 / (2.0 * cfg.sigma_c**2))  # eq. 21
    phi = float(np.sum(w / (np.maximum(delta_min, 0.0) + cfg.eps_los)))  # eq. 22, clamped
    delta_los_min = float(softmin(delta_min, cfg.kappa))  # eq. 23
    if cfg.blockage == "softmin":
        sigma = max(0.0, cfg.eps_los - delta_los_min)  # eq. 24
    else:
        sigma = blockage_exact(x_u, x_v, obstacles, cfg.buffer, cfg.eps_los)
    return LOSAssessment(
        delta_min=delta_min,
        delta_los_min=delta_los_min,
        d_min_u=float(d_min[0]),
        d_min_v=float(d_min[1]),
        c_u=float(c_u),
        c_v=float(c_v),
        x_c=x_c,
        weights=w,
        phi_los=phi,
        phi_bar=phi / (1.0 + phi),  # eq. 36
        sigma_blk=sigma,
    )


def blockage_exact(
    x_u: np.ndarray, x_v: np.ndarray, obstacles: Cylinders, buffer: float, eps_los: float
) -> float:
    """``max(0, ε_LOS − D)``, D the exact minimum clearance of the segment's interior (SPEC §7).

    Only cylinders that the segment meets after growing them by ``ε_LOS`` (radius and both ends)
    can give σ_blk > 0, so D is resolved for those alone; elsewhere σ_blk = 0 exactly.
    """
    hit = segment_intersects(x_u, x_v, obstacles, buffer + eps_los, height_pad=eps_los)
    if not hit.any():
        return 0.0
    sub = Cylinders(obstacles.centers[hit], obstacles.radii[hit], obstacles.heights[hit])
    d = float(segment_clearance(x_u, x_v, sub, buffer, interior=True).min())
    return max(0.0, eps_los - d)
