"""Obstacle-avoidance modulation ``M^obs`` (spec §7; Khansari-Zadeh & Billard 2012).

Per cylinder ``i``: the outward normal ``n_i = ∇sdf_i``, the distance function
``Γ_i = 1 + max(sdf_i, 0)/ℓ_Γ`` and the eigenvalues ``1 − h_i`` (normal), ``1 + h_i`` (tangents),
``h_i = w_i a_i / Γ_i`` with the standard weights ``w_i = Π_{j≠i} (Γ_j − 1)/((Γ_i − 1) + (Γ_j − 1))``
and ``a_i`` fading the modulation out as the flow turns away from the obstacle. The product
``M^obs = Π_i M_i`` is applied nearest-last. A tangent bias breaks head-on symmetry.

Discrete impenetrability: for a single convex obstacle a step ``x + Δt v`` stays outside when
``Δt |v·n| < ℓ_Γ + sdf``; so ``ℓ_Γ >= v·Δt`` keeps every step outside (docs/method.md).
"""

from __future__ import annotations

import math

import numpy as np

from mjlos.geometry import (
    Cylinders,
    cylinder_normal,
    cylinder_planar_sdf,
    cylinder_sdf,
    horizontal_normal,
)
from mjlos.jit import njit
from mjlos.vec3 import dot, norm

__all__ = ["approach_limit", "avoidance_weights", "modulate_obstacles"]

# Share of ‖f‖ added along ẑ × n before normalising the bias direction: it decides the side only
# when the flow's own tangential part is smaller than that (a near head-on approach).
_CCW_PREFERENCE = 0.1
# A factor whose gain h is below this changes v by less than h‖v‖ and is not applied.
_H_NEGLIGIBLE = 1e-15


@njit
def avoidance_weights_into(g, out) -> None:
    """Khansari-Zadeh & Billard weights from ``g_i = Γ_i − 1 >= 0`` into ``out (N,)``.

    ``w_i = Π_{j≠i} g_j/(g_i + g_j) = 1/Π_{j≠i} (1 + g_i/g_j)``. Obstacles on their boundary
    (``g = 0``) take weight 1 each and the others 0.
    """
    n = g.shape[0]
    on = 0
    for i in range(n):
        if g[i] <= 0.0:
            on += 1
    if on:
        for i in range(n):
            out[i] = 1.0 if g[i] <= 0.0 else 0.0
        return
    inv = 1.0 / g
    for i in range(n):
        out[i] = 1.0
    for j in range(n):  # i innermost: independent products, so the loop vectorises
        for i in range(n):
            out[i] *= 1.0 + g[i] * inv[j]
    for i in range(n):
        out[i] = 2.0 / out[i]  # 2 cancels the j = i factor, 1 + g_i/g_i; overflow gives 0


def avoidance_weights(gamma: np.ndarray) -> np.ndarray:
    """The weights for ``Γ_i >= 1``, ``(N,) -> (N,)``."""
    g = np.ascontiguousarray(np.asarray(gamma, dtype=float) - 1.0)
    out = np.empty_like(g)
    avoidance_weights_into(g, out)
    return out


@njit
def obstacle_modulation(
    x,
    f,
    tab,
    inflate: float,
    gamma_scale: float,
    tangent_bias: float,
    away_taper: float,
    planar: bool,
):
    """``M^obs(x) f`` (spec §7) for the UAV (3D) or the rover (``planar``: horizontal, ground-
    standing cylinders only, vertical velocity 0), cylinders grown by ``inflate``.

    Distances and weights are computed for every cylinder; normals, taper and bias only for the
    ones whose gain ``w_i/Γ_i`` can exceed :data:`_H_NEGLIGIBLE` (the taper is at most 1).
    """
    n = tab.shape[1]
    fn = norm(f)
    if n == 0 or fn == 0.0:
        return (f[0], f[1], 0.0 if planar else f[2])
    g = np.empty(n)
    for i in range(n):
        d = cylinder_planar_sdf(x, tab, i, inflate) if planar else cylinder_sdf(x, tab, i, inflate)
        g[i] = max(d, 0.0) / gamma_scale  # Γ − 1 (inf for an elevated one in planar mode)
    w = np.empty(n)
    avoidance_weights_into(g, w)
    act = np.empty(n, dtype=np.int64)  # the acting cylinders, farthest first (insertion sort)
    h = np.empty(n)
    nrm = np.empty((n, 3))
    m = 0
    vx, vy, vz = f[0], f[1], f[2]
    for i in range(n):
        if not (math.isfinite(g[i]) and w[i] / (1.0 + g[i]) > _H_NEGLIGIBLE):
            continue
        ni = horizontal_normal(x, tab, i) if planar else cylinder_normal(x, tab, i, inflate)
        fnorm = dot(ni, f)
        cos = fnorm / fn
        taper = 1.0 if cos <= 0.0 else min(max(1.0 - cos / away_taper, 0.0), 1.0)
        hi = w[i] * taper / (1.0 + g[i])
        if hi <= _H_NEGLIGIBLE:
            continue
        if cos < 0.0:
            # tangent bias: along the tangent the flow already leans to (ẑ × n when head-on),
            # in proportion to how head-on the approach is
            bx = f[0] - fnorm * ni[0] - _CCW_PREFERENCE * fn * ni[1]
            by = f[1] - fnorm * ni[1] + _CCW_PREFERENCE * fn * ni[0]
            bz = f[2] - fnorm * ni[2]
            bn = math.sqrt(bx * bx + by * by + bz * bz)
            if bn > 1e-12:
                k = tangent_bias * hi * (-cos) * fn / bn
                vx += k * bx
                vy += k * by
                vz += k * bz
        h[i] = hi
        nrm[i, 0], nrm[i, 1], nrm[i, 2] = ni
        j = m
        while j > 0 and g[act[j - 1]] < g[i]:
            act[j] = act[j - 1]
            j -= 1
        act[j] = i
        m += 1
    for k in range(m):
        i = act[k]
        hi = h[i]
        vn = vx * nrm[i, 0] + vy * nrm[i, 1] + vz * nrm[i, 2]
        if planar:  # Λ = diag(1 − h, 1 + h, 1) on (n, ẑ × n, ẑ)
            tx = vx - vn * nrm[i, 0]
            ty = vy - vn * nrm[i, 1]
            vx += hi * (tx - vn * nrm[i, 0])
            vy += hi * (ty - vn * nrm[i, 1])
        else:  # Λ = diag(1 − h, 1 + h, 1 + h) on (n, two tangents)
            vx = (1.0 + hi) * vx - 2.0 * hi * vn * nrm[i, 0]
            vy = (1.0 + hi) * vy - 2.0 * hi * vn * nrm[i, 1]
            vz = (1.0 + hi) * vz - 2.0 * hi * vn * nrm[i, 2]
    return (vx, vy, 0.0 if planar else vz)


@njit
def approach_limit(x, v, tab, inflate: float, accel: float, delay: float, planar: bool):
    """Cap the speed towards each cylinder so a vehicle that answers a command ``delay``
    seconds late and brakes at ``accel`` stops before its grown surface (spec §7, the dynamic
    vehicles): ``v·n >= −a (sqrt(τ² + 2 d/a) − τ)`` at distance ``d``, the largest approach
    speed with ``v τ + v²/(2a) <= d``. The excess is removed along the normal."""
    vx, vy, vz = v[0], v[1], v[2]
    if accel <= 0.0:
        return (vx, vy, vz)
    for i in range(tab.shape[1]):
        d = cylinder_planar_sdf(x, tab, i, inflate) if planar else cylinder_sdf(x, tab, i, inflate)
        if not math.isfinite(d):
            continue
        n = horizontal_normal(x, tab, i) if planar else cylinder_normal(x, tab, i, inflate)
        allow = accel * (math.sqrt(delay * delay + 2.0 * max(d, 0.0) / accel) - delay)
        vn = vx * n[0] + vy * n[1] + vz * n[2]
        if vn < -allow:
            k = -allow - vn
            vx += k * n[0]
            vy += k * n[1]
            vz += k * n[2]
    return (vx, vy, 0.0 if planar else vz)


def modulate_obstacles(
    x,
    f,
    obstacles: Cylinders,
    buffer: float,
    gamma_scale: float,
    tangent_bias: float,
    away_taper: float,
    planar: bool,
) -> np.ndarray:
    """:func:`obstacle_modulation` for Python callers: arrays in, a ``(3,)`` array out."""
    xs = tuple(float(c) for c in np.asarray(x, dtype=float).reshape(3))
    fs = tuple(float(c) for c in np.asarray(f, dtype=float).reshape(3))
    v = obstacle_modulation(
        xs, fs, obstacles.table(), float(buffer), float(gamma_scale), float(tangent_bias),
        float(away_taper), bool(planar),
    )  # fmt: skip
    return np.array(v)
