"""Obstacle-avoidance modulation ``M^obs`` (SPEC §7; Khansari-Zadeh & Billard 2012).

Per cylinder ``i``: the outward normal ``n_i = ∇sdf_i``, the distance function
``Γ_i = 1 + max(sdf_i, 0)/ℓ_Γ`` and the eigenvalues ``1 − h_i`` (normal), ``1 + h_i`` (tangents),
``h_i = w_i a_i / Γ_i`` with the standard weights ``w_i = Π_{j≠i} (Γ_j − 1)/((Γ_i − 1) + (Γ_j − 1))``
and ``a_i`` fading the modulation out as the flow turns away from the obstacle. The product
``M^obs = Π_i M_i`` is applied nearest-last. A tangent bias breaks head-on symmetry.

Discrete impenetrability: for a single convex obstacle a step ``x + Δt v`` stays outside when
``Δt |v·n| < ℓ_Γ + sdf``; so ``ℓ_Γ >= v·Δt`` keeps every step outside (docs/method.md).
"""

from __future__ import annotations

import numpy as np

from mjlos.geometry import (
    Cylinders,
    horizontal_normals,
    planar_signed_distance,
    signed_distance,
    signed_distance_gradient,
)

__all__ = ["avoidance_weights", "modulate_obstacles"]

_Z = np.array([0.0, 0.0, 1.0])
# Share of ‖f‖ added along ẑ × n before normalising the bias direction: it decides the side only
# when the flow's own tangential part is smaller than that (a near head-on approach).
_CCW_PREFERENCE = 0.1


def avoidance_weights(gamma: np.ndarray) -> np.ndarray:
    """Khansari-Zadeh & Billard weights from ``Γ_i >= 1``, ``(N,) -> (N,)``.

    Obstacles on their boundary (``Γ = 1``) share the weight; the others get 0 there.
    """
    g = np.asarray(gamma, dtype=float) - 1.0
    n = g.shape[0]
    if n == 1:
        return np.ones(1)
    on = g <= 0.0
    if on.any():
        return on.astype(float)
    ratio = g[None, :] / (g[:, None] + g[None, :])
    np.fill_diagonal(ratio, 1.0)
    return np.prod(ratio, axis=1)


def modulate_obstacles(
    x: np.ndarray,
    f: np.ndarray,
    obstacles: Cylinders,
    buffer: float,
    gamma_scale: float,
    tangent_bias: float,
    away_taper: float,
    planar: bool,
) -> np.ndarray:
    """``M^obs(x) f`` (SPEC §7) for the UAV (3D) or the rover (``planar``: horizontal only)."""
    f = np.asarray(f, dtype=float)
    fn = float(np.sqrt(f @ f))
    if len(obstacles) == 0 or fn == 0.0:
        return f.copy()
    if planar:
        d = planar_signed_distance(x, obstacles, buffer)
        n = horizontal_normals(x, obstacles)
    else:
        d = signed_distance(x, obstacles, buffer)
        n = signed_distance_gradient(x, obstacles, buffer)
    finite = np.isfinite(d)
    gamma = 1.0 + np.maximum(d, 0.0) / gamma_scale
    w = np.zeros(len(d))
    if finite.any():
        w[finite] = avoidance_weights(gamma[finite])
    cos = (n @ f) / fn
    taper = np.where(cos <= 0.0, 1.0, np.clip(1.0 - cos / away_taper, 0.0, 1.0))
    h = np.where(finite, w * taper / gamma, 0.0)
    # Tangent bias: push along the tangent the flow already leans to (counter-clockwise when
    # exactly head-on), in proportion to how head-on the approach is.
    ft = f - (n @ f)[:, None] * n
    ccw = np.cross(_Z, n)
    bias_dir = ft + _CCW_PREFERENCE * fn * ccw
    bn = np.linalg.norm(bias_dir, axis=1)
    ok = bn > 1e-12
    bias = np.where(ok, tangent_bias * h * np.maximum(-cos, 0.0) * fn / np.where(ok, bn, 1.0), 0.0)
    v = f + bias @ bias_dir
    for i in np.argsort(-gamma, kind="stable"):  # farthest first, nearest applied last
        if h[i] == 0.0:
            continue
        ni = n[i]
        vn = float(ni @ v)
        if planar:
            # Λ = diag(1 − h, 1 + h, 1) on (n, ẑ × n, ẑ): tangent = horizontal part minus normal
            tangential = np.array([v[0], v[1], 0.0]) - vn * ni
            v = v + h[i] * (tangential - vn * ni)
        else:
            v = (1.0 + h[i]) * v - 2.0 * h[i] * vn * ni
    if planar:
        v[2] = 0.0
    return v
