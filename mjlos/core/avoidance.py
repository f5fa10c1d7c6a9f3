"""Obstacle-avoidance modulation ``M^obs`` (spec §7.1; Khansari-Zadeh & Billard 2012).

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

from mjlos.core.fields import saturate
from mjlos.core.geometry import (
    Cylinders,
    cylinder_normal,
    cylinder_planar_sdf,
    cylinder_sdf,
    horizontal_normal,
)
from mjlos.core.jit import njit
from mjlos.core.vec3 import dot, norm

__all__ = [
    "approach_allowance",
    "avoidance_weights",
    "barrier_filter",
    "modulate_obstacles",
    "rover_avoidance",
    "shape_command",
    "sort_descending",
]

# Share of ‖f‖ added along ẑ × n before normalising the bias direction: it decides the side only
# when the flow's own tangential part is smaller than that (a near head-on approach).
_CCW_PREFERENCE = 0.1
# A factor whose gain h is below this changes v by less than h‖v‖ and is not applied.
_H_NEGLIGIBLE = 1e-15
_CLOSER = 64  # 2^-64 ≈ 5e-20: a weight with this many closer cylinders is negligible


@njit
def _sdf(x, tab, i: int, inflate: float, planar: bool, top: float) -> float:
    """The clearance a vehicle keeps: the rover's horizontal one from the cylinders based below
    its ``top``, grown sideways by ``inflate``; the UAV's from the cylinder grown by ``inflate``
    in every direction (``sdf − inflate``: its hull is a ball, so the top face gets the margin
    too)."""
    if planar:
        return cylinder_planar_sdf(x, tab, i, inflate, top)
    return cylinder_sdf(x, tab, i, 0.0) - inflate


@njit
def _normal(x, tab, i: int, planar: bool):
    return horizontal_normal(x, tab, i) if planar else cylinder_normal(x, tab, i, 0.0)


@njit
def sort_descending(order, m: int, key) -> None:
    """Sort the indices ``order[:m]`` by ``key`` descending, in place: an insertion sort (the
    few acting cylinders, the search's candidates), stable, so ties keep their order."""
    for k in range(1, m):
        i = order[k]
        j = k
        while j > 0 and key[order[j - 1]] < key[i]:
            order[j] = order[j - 1]
            j -= 1
        order[j] = i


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


@njit
def acting_weights_into(g, out) -> None:
    """:func:`avoidance_weights_into` for the cylinders whose gain can act, in O(K N), not
    O(N²): a cylinder with at least :data:`_CLOSER` others no farther (``g_j <= g_i``) has
    ``w_i <= 2^-_CLOSER``, so ``w_i/Γ_i`` lies below :data:`_H_NEGLIGIBLE` and its weight is
    written as 0; every other weight is the same product, in the same order, bit for bit."""
    n = g.shape[0]
    if n <= 2 * _CLOSER:  # below about 130 the vectorised full product is as fast
        avoidance_weights_into(g, out)
        return
    for i in range(n):
        if g[i] <= 0.0:
            avoidance_weights_into(g, out)
            return
    t = np.partition(g, _CLOSER)[_CLOSER]  # the (_CLOSER + 1)-th nearest
    idx = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):
        out[i] = 0.0
        if g[i] <= t:
            idx[m] = i
            m += 1
    gc = np.empty(m)
    w = np.ones(m)
    for k in range(m):
        gc[k] = g[idx[k]]
    for j in range(n):  # k innermost, as i is there: the same products, vectorised
        inv = 1.0 / g[j]
        for k in range(m):
            w[k] *= 1.0 + gc[k] * inv
    for k in range(m):
        out[idx[k]] = 2.0 / w[k]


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
    top: float = 0.0,
):
    """``M^obs(x) f`` (spec §7.1) for the UAV (3D) or the rover (``planar``: horizontal, the
    cylinders based below ``top`` only, vertical velocity 0), cylinders grown by ``inflate``.

    Distances and weights are computed for every cylinder; normals, taper and bias only for the
    ones whose gain ``w_i/Γ_i`` can exceed :data:`_H_NEGLIGIBLE` (the taper is at most 1).
    """
    n = tab.shape[1]
    fn = norm(f)
    if n == 0 or fn == 0.0:
        return (f[0], f[1], 0.0 if planar else f[2])
    g = np.empty(n)
    for i in range(n):
        d = _sdf(x, tab, i, inflate, planar, top)
        g[i] = max(d, 0.0) / gamma_scale  # Γ − 1 (inf for an elevated one in planar mode)
    w = np.empty(n)
    acting_weights_into(g, w)
    act = np.empty(n, dtype=np.int64)  # the acting cylinders, farthest first (insertion sort)
    h = np.empty(n)
    nrm = np.empty((n, 3))
    m = 0
    vx, vy, vz = f[0], f[1], f[2]
    for i in range(n):
        if not (math.isfinite(g[i]) and w[i] / (1.0 + g[i]) > _H_NEGLIGIBLE):
            continue
        ni = _normal(x, tab, i, planar)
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
        act[m] = i
        m += 1
    sort_descending(act, m, g)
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


_BARRIER_MAX = 6  # constraints considered at once (the nearest); more never bind together here
_BARRIER_TOL = 1e-12


@njit
def _satisfies(w, nrm, b, m: int) -> bool:
    for k in range(m):
        if nrm[k, 0] * w[0] + nrm[k, 1] * w[1] + nrm[k, 2] * w[2] < b[k] - _BARRIER_TOL:
            return False
    return True


@njit
def _on_planes(v, nrm, b, idx, k: int):
    """The point nearest ``v`` on the planes ``n_j·w = b_j`` for ``j`` in ``idx[:k]``
    (``k`` = 1, 2 or 3), and whether they were independent enough to define it."""
    g = np.zeros((3, 3))
    r = np.zeros(3)
    for a in range(k):
        ia = idx[a]
        r[a] = b[ia] - (nrm[ia, 0] * v[0] + nrm[ia, 1] * v[1] + nrm[ia, 2] * v[2])
        for c in range(k):
            ic = idx[c]
            g[a, c] = nrm[ia, 0] * nrm[ic, 0] + nrm[ia, 1] * nrm[ic, 1] + nrm[ia, 2] * nrm[ic, 2]
    det = 1.0
    if k == 1:
        det = g[0, 0]
        mult = (r[0] / det, 0.0, 0.0) if det > 1e-12 else (0.0, 0.0, 0.0)
    elif k == 2:
        det = g[0, 0] * g[1, 1] - g[0, 1] * g[1, 0]
        if det > 1e-9:
            mult = (
                (r[0] * g[1, 1] - r[1] * g[0, 1]) / det,
                (r[1] * g[0, 0] - r[0] * g[1, 0]) / det,
                0.0,
            )
        else:
            mult = (0.0, 0.0, 0.0)
    else:  # Cramer's rule
        c0 = g[1, 1] * g[2, 2] - g[1, 2] * g[2, 1]
        c1 = g[1, 2] * g[2, 0] - g[1, 0] * g[2, 2]
        c2 = g[1, 0] * g[2, 1] - g[1, 1] * g[2, 0]
        det = g[0, 0] * c0 + g[0, 1] * c1 + g[0, 2] * c2
        mult = (0.0, 0.0, 0.0)
        if abs(det) > 1e-9:
            m0 = (
                r[0] * c0
                + g[0, 1] * (g[1, 2] * r[2] - r[1] * g[2, 2])
                + g[0, 2] * (r[1] * g[2, 1] - g[1, 1] * r[2])
            )
            m1 = (
                g[0, 0] * (r[1] * g[2, 2] - g[1, 2] * r[2])
                + r[0] * c1
                + g[0, 2] * (g[1, 0] * r[2] - r[1] * g[2, 0])
            )
            m2 = (
                g[0, 0] * (g[1, 1] * r[2] - r[1] * g[2, 1])
                + g[0, 1] * (r[1] * g[2, 0] - g[1, 0] * r[2])
                + r[0] * c2
            )
            mult = (m0 / det, m1 / det, m2 / det)
    w = np.empty(3)
    for c in range(3):
        w[c] = v[c]
        for a in range(k):
            w[c] += mult[a] * nrm[idx[a], c]
    return w, abs(det) > 1e-9


@njit
def _closer(w0, nrm, b, m: int, idx, k: int, best, gap):
    """``(best, gap)`` updated with the projection on the active set ``idx[:k]`` if it is
    feasible and closer to ``w0``."""
    w, ok = _on_planes(w0, nrm, b, idx, k)
    if not (ok and _satisfies(w, nrm, b, m)):
        return best, gap
    g = (w[0] - w0[0]) ** 2 + (w[1] - w0[1]) ** 2 + (w[2] - w0[2]) ** 2
    return (w, g) if g < gap else (best, gap)


@njit
def approach_allowance(d: float, accel: float, delay: float, rate: float, dt: float) -> float:
    """The largest speed towards a cylinder at distance ``d`` from its grown surface (spec §7.8,
    the approach limit): a vehicle that answers ``delay`` s late and brakes at ``accel`` stops
    in time, ``v τ + v²/(2a) <= d``, so ``v <= a (sqrt(τ² + 2d/a) − τ)``; and at most
    ``rate/(1 + rate)·d/Δt``, so that a command kept for one more step still meets the barrier
    there."""
    d = max(d, 0.0)
    allow = accel * (math.sqrt(delay * delay + 2.0 * d / accel) - delay)
    return min(allow, rate / (1.0 + rate) * d / dt) if rate > 0.0 else allow


@njit
def safety_constraints(x, speed, tab, inflate, rate, dt, planar, top, v_max, accel, delay, nrm, b):
    """The half-spaces ``nrm[k]·w >= b[k]`` (``k < m``, returned) a command ``w`` of speed at most
    ``speed`` must meet at ``x`` (spec §7.8): for each of the :data:`_BARRIER_MAX` nearest cylinders
    that can bind, the barrier ``n·w >= −rate·sdf/Δt`` (inside one, an outward speed capped at
    ``v_max``), tightened by the approach allowance (:func:`approach_allowance`) with
    ``accel > 0``."""
    m = 0
    dist = np.empty(_BARRIER_MAX)
    reach = speed * dt / rate  # a cylinder farther than this cannot bind (|w| <= speed)
    if accel > 0.0:
        reach = max(reach * (1.0 + rate), speed * delay + speed * speed / (2.0 * accel))
    for i in range(tab.shape[1]):
        d = _sdf(x, tab, i, inflate, planar, top)
        if not d < reach:
            continue
        if m == _BARRIER_MAX:  # keep the nearest
            far = 0
            for k in range(1, m):
                if dist[k] > dist[far]:
                    far = k
            if d >= dist[far]:
                continue
            slot = far
        else:
            slot = m
            m += 1
        n = _normal(x, tab, i, planar)
        nrm[slot, 0], nrm[slot, 1], nrm[slot, 2] = n
        b[slot] = min(-rate * d / dt, v_max)
        if accel > 0.0 and d > 0.0:
            b[slot] = max(b[slot], -approach_allowance(d, accel, delay, rate, dt))
        dist[slot] = d
    return m


@njit
def _project(w0, nrm, b, m: int, planar: bool):
    """The point nearest ``w0`` meeting the half-spaces ``nrm[:m]·w >= b[:m]``, found by
    enumerating their active sets (at most 2 in the plane, 3 in space); ``(w, feasible)``. When
    none is feasible (inside several cylinders at once): out of the deepest, not feasible."""
    if m == 0 or _satisfies(w0, nrm, b, m):
        return w0, True
    best = w0
    gap = math.inf
    idx = np.zeros(3, dtype=np.int64)
    for i in range(m):  # the active sets {i}, {i, j} and (in space) {i, j, l}, i < j < l
        idx[0] = i
        best, gap = _closer(w0, nrm, b, m, idx, 1, best, gap)
        for j in range(i + 1, m):
            idx[1] = j
            best, gap = _closer(w0, nrm, b, m, idx, 2, best, gap)
            for q in range(j + 1, m if not planar else 0):
                idx[2] = q
                best, gap = _closer(w0, nrm, b, m, idx, 3, best, gap)
    if gap < math.inf:
        return best, True
    deep = 0
    for k in range(1, m):
        if b[k] > b[deep]:  # the largest outward speed asked: the deepest
            deep = k
    idx[0] = deep
    w, _ = _on_planes(w0, nrm, b, idx, 1)
    return w, False


@njit
def _capped(w, v_max: float, planar: bool):
    speed = math.sqrt(w[0] ** 2 + w[1] ** 2 + (0.0 if planar else w[2] ** 2))
    k = min(1.0, v_max / speed) if speed > 0.0 else 1.0
    return (k * w[0], k * w[1], 0.0 if planar else k * w[2])


@njit
def barrier_filter(
    x, v, tab, inflate: float, rate: float, dt: float, planar: bool, top: float = 0.0,
    v_max: float = math.inf, accel: float = 0.0, delay: float = 0.0,
):  # fmt: skip
    """The command nearest ``v`` that keeps every step outside every cylinder grown by
    ``inflate`` (spec §7.8, a discrete-time barrier): ``n_i·w >= −rate·sdf_i/Δt`` for each, and with
    ``accel > 0`` the approach allowance as well (:func:`safety_constraints`).

    A convex body's signed distance is a convex function, so ``sdf_i(x + Δt w) >= sdf_i(x) +
    Δt n_i·w >= (1 − rate) sdf_i(x)``: the next state keeps a share of the clearance, exactly,
    whatever the modulations of several touching or overlapping cylinders did. From outside every
    grown cylinder it never lengthens ``v``. Inside one (in the buffer) the constraint asks for
    an outward speed, capped at ``v_max``, and the result is saturated at ``v_max``: the vehicle
    leaves as fast as it may, and no faster.
    """
    speed = norm(v)
    w0 = np.array([v[0], v[1], 0.0 if planar else v[2]])
    if speed == 0.0 or rate <= 0.0:
        return (w0[0], w0[1], w0[2])
    nrm = np.empty((_BARRIER_MAX, 3))
    b = np.empty(_BARRIER_MAX)
    m = safety_constraints(
        x, speed, tab, inflate, rate, dt, planar, top, v_max, accel, delay, nrm, b
    )
    w, _ = _project(w0, nrm, b, m, planar)
    return _capped(w, v_max, planar)


_FEASIBLE_TOL = 1e-9


@njit
def _in_ball(w, c, r: float) -> bool:
    return (w[0] - c[0]) ** 2 + (w[1] - c[1]) ** 2 + (w[2] - c[2]) ** 2 <= r * r * (
        1.0 + 1e-12
    ) + 1e-18


@njit
def _keep(w, z, c, r, nrm, b, m, best, gap):
    """``(best, gap)`` with ``w`` if it is feasible (in the ball, on the right of every plane)
    and nearer ``z``."""
    if not _in_ball(w, c, r):
        return best, gap
    for k in range(m):
        if nrm[k, 0] * w[0] + nrm[k, 1] * w[1] + nrm[k, 2] * w[2] < b[k] - _FEASIBLE_TOL:
            return best, gap
    g = (w[0] - z[0]) ** 2 + (w[1] - z[1]) ** 2 + (w[2] - z[2]) ** 2
    return (w, g) if g < gap else (best, gap)


@njit
def _ball_and_halfspaces(z, c, r: float, nrm, b, m: int):
    """``(w, met)``: the point nearest ``z`` within ``r`` of ``c`` that meets the half-spaces
    ``nrm[:m]·w >= b[:m]`` (unit normals), and whether there is one. Exact, by its active sets:
    at most three planes with the sphere inactive; with it active, the sphere alone, its circle
    on one plane, or its two points on the line of two planes."""
    best = z
    gap = math.inf
    idx = np.zeros(3, dtype=np.int64)
    best, gap = _keep(z, z, c, r, nrm, b, m, best, gap)
    dz = z - c
    length = math.sqrt((dz**2).sum())
    if length > 0.0:
        best, gap = _keep(c + dz * (r / length), z, c, r, nrm, b, m, best, gap)
    for i in range(m):
        idx[0] = i
        w, _ = _on_planes(z, nrm, b, idx, 1)
        best, gap = _keep(w, z, c, r, nrm, b, m, best, gap)
        off = b[i] - (nrm[i, 0] * c[0] + nrm[i, 1] * c[1] + nrm[i, 2] * c[2])
        rho2 = r * r - off * off
        if rho2 >= 0.0:  # the sphere's circle on plane i: its point nearest z
            centre = c + off * nrm[i]
            t = w - centre
            tl = math.sqrt((t**2).sum())
            if tl > 0.0:
                best, gap = _keep(
                    centre + t * (math.sqrt(rho2) / tl), z, c, r, nrm, b, m, best, gap
                )
        for j in range(i + 1, m):
            idx[1] = j
            w2, ok2 = _on_planes(z, nrm, b, idx, 2)
            if not ok2:
                continue
            best, gap = _keep(w2, z, c, r, nrm, b, m, best, gap)
            u = np.cross(nrm[i], nrm[j])
            ul = math.sqrt((u**2).sum())
            p0, _ = _on_planes(c, nrm, b, idx, 2)  # the line's point nearest c
            h = p0 - c
            disc = ul * ul * (r * r - (h**2).sum())  # |p0 + t u − c| = r, u ⟂ h
            if ul > 1e-9 and disc >= 0.0:
                for sign in (-1.0, 1.0):
                    best, gap = _keep(
                        p0 + u * (sign * math.sqrt(disc) / (ul * ul)), z, c, r, nrm, b, m, best, gap
                    )
            for q in range(j + 1, m):
                idx[2] = q
                w3, ok3 = _on_planes(z, nrm, b, idx, 3)
                if ok3:
                    best, gap = _keep(w3, z, c, r, nrm, b, m, best, gap)
    return best, gap < math.inf


@njit
def _jerk_step(prev, a_prev, target, accel_limit: float, jerk: float, dt: float):
    """``(v, a)``: one step of a second-order rate limiter from the command ``prev`` with
    acceleration ``a_prev`` towards ``target``: the acceleration aims along the gap ``e`` at
    ``min(A, sqrt(2J‖e‖), ‖e‖/Δt)`` (so it can fall back to 0 as the gap closes, without
    overshoot) and changes by at most ``J Δt``; its norm stays within ``A``."""
    e = target - prev
    el = math.sqrt((e**2).sum())
    goal = np.zeros(3)
    if el > 0.0:
        goal = e * (min(accel_limit, math.sqrt(2.0 * jerk * el), el / dt) / el)
    da = goal - a_prev
    dl = math.sqrt((da**2).sum())
    if dl > jerk * dt:
        da = da * (jerk * dt / dl)
    a = a_prev + da
    al = math.sqrt((a**2).sum())
    if al > accel_limit:
        a = a * (accel_limit / al)
    return prev + a * dt, a


@njit
def shape_command(
    x, prev, a_prev, v, tab, inflate: float, rate: float, dt: float, top: float, v_max: float,
    accel: float, delay: float, accel_limit: float, jerk: float,
):  # fmt: skip
    """``(w, relaxed)``: the UAV's command, shaped (spec §7.8): from the last one ``prev`` (its
    acceleration ``a_prev``) towards the command nearest ``v`` that meets the safety constraints
    of :func:`barrier_filter` (the barrier, and the approach allowance ``accel``, ``delay``),
    with an acceleration of at most ``accel_limit`` that changes by at most ``jerk·Δt`` per step
    (:func:`_jerk_step`; ``jerk`` 0: no jerk bound). The bounds give way to safety only:
    ``relaxed`` is 0 when both hold, 1 when the jerk bound gave way (the command nearest the
    safe one within the acceleration bound, :func:`_ball_and_halfspaces`), 2 when the
    acceleration bound did too (the barrier first: where the segment from ``prev`` to the safe
    command enters its half-spaces). The approach allowance is dropped before either bound."""
    speed = max(norm(v), norm(prev) + accel_limit * dt)
    z = np.array([v[0], v[1], v[2]])
    c = np.array([prev[0], prev[1], prev[2]])
    ac = np.array([a_prev[0], a_prev[1], a_prev[2]])
    r = accel_limit * dt
    nrm = np.empty((_BARRIER_MAX, 3))
    b = np.empty(_BARRIER_MAX)
    safe = z
    m = 0
    for tier in range(2 if rate > 0.0 else 1):  # with the approach allowance, then without it
        if rate > 0.0:
            a = accel if tier == 0 else 0.0
            m = safety_constraints(
                x, speed, tab, inflate, rate, dt, False, top, v_max, a, delay, nrm, b
            )
        safe, _ = _project(z, nrm, b, m, False)
        if jerk > 0.0:
            w, _ = _jerk_step(c, ac, safe, accel_limit, jerk, dt)
            if _satisfies(w, nrm, b, m):
                return _capped(w, v_max, False), 0
            cj = c + ac * dt
            w, met = _ball_and_halfspaces(safe, cj, jerk * dt * dt, nrm, b, m)
            if met and _in_ball(w, c, r):
                return _capped(w, v_max, False), 0
        relaxed = 1 if jerk > 0.0 else 0
        if _in_ball(safe, c, r):
            return _capped(safe, v_max, False), relaxed
        w, met = _ball_and_halfspaces(z, c, r, nrm, b, m)
        if met:
            return _capped(w, v_max, False), relaxed
    # the bound and the barrier do not meet: along the segment to the safe command, its first
    # point inside the barrier's half-spaces (they are convex, so the rest of it is inside too)
    d = safe - c
    enter = 0.0
    for k in range(m):
        at = nrm[k, 0] * c[0] + nrm[k, 1] * c[1] + nrm[k, 2] * c[2]
        slope = nrm[k, 0] * d[0] + nrm[k, 1] * d[1] + nrm[k, 2] * d[2]
        if at < b[k] and slope > 0.0:
            enter = max(enter, min(1.0, (b[k] - at) / slope))
    length = math.sqrt((d**2).sum())
    return _capped(c + max(enter, r / length) * d, v_max, False), 2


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


@njit
def rover_avoidance(x, v, tab, p, dt: float):
    """The rover's command ``v`` at ``x`` made safe (spec §7.8), as the controller and its
    prediction of the rover both apply it: the obstacle modulation (with ``p.avoidance``),
    saturation at ``v_max_v`` on the ground plane, then the barrier over a step ``dt`` (with
    ``p.barrier_rate > 0``)."""
    if p.avoidance:
        v = obstacle_modulation(
            x, v, tab, p.inflate_v, p.gamma_scale, p.tangent_bias, p.away_taper, True, p.top_v
        )
    v = saturate(v, p.v_max_v)
    return rover_barrier(x, (v[0], v[1], 0.0), tab, p, dt)


@njit(inline="always")
def rover_barrier(x, v, tab, p, dt: float):
    """The rover's command ``v`` through the barrier over a step ``dt`` (``p.barrier_rate = 0``:
    unchanged)."""
    if p.barrier_rate > 0.0:
        v = barrier_filter(x, v, tab, p.inflate_v, p.barrier_rate, dt, True, p.top_v, p.v_max_v)
    return v
