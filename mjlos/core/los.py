"""LOS assessment (eqs. 10–24, 36): the differentiable metric Φ_LOS and the blockage indicator.

The compiled pieces take the controller's cylinder table (see :mod:`mjlos.core.geometry`) sorted by
top height, which lets :func:`sample_clearances` skip a square root exactly where a sample lies
inside a cylinder's slab. One record type, :class:`LOS`, carries an assessment everywhere: out of
:func:`assess` in compiled code, into the diagnostics (:func:`put_los`) and out of
:func:`assess_los`, the Python entry point for analysis and tests.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import uint64

from mjlos.core.diagnostics import vector3
from mjlos.core.geometry import (
    CX,
    CY,
    Z0,
    Z1,
    Cylinders,
    R,
    axial_gap,
    cylinder_sdf,
    printed_from_gaps,
    sdf_from_gaps,
    segment_meets,
    segment_min_sdf,
    softmin_of,
    xy_gap,
)
from mjlos.core.jit import exp_fast, njit, pin
from mjlos.core.params import pack_params
from mjlos.core.vec3 import finite

__all__ = [
    "H_PRED",
    "LOS",
    "Assessor",
    "assess",
    "assess_checked",
    "assess_los",
    "controller_table",
    "cv_path",
    "phi_pred",
    "phi_pred_cv",
    "put_los",
]

H_PRED = 3  # prediction horizon H of the unified LOS protocol [steps], Section 3.4


def controller_table(cyl: Cylinders) -> tuple[np.ndarray, np.ndarray]:
    """The compiled controller's cylinder table, sorted by top: ``(table (5, N), order (N,))``.

    ``table[:, j]`` is cylinder ``order[j]``; the sort lets :func:`sample_clearances` skip a
    square root wherever a sample lies inside a cylinder's slab.
    """
    tab = cyl.table()
    order = np.argsort(tab[Z1], kind="stable")
    return np.ascontiguousarray(tab[:, order]), order


@njit
def sample_clearances(a, b, tab, inflate: float, printed: bool, out) -> None:
    """Clearance of every segment sample to every cylinder, ``out (S, N)`` (eqs. 10–13).

    ``p_ℓ = (1 − s_ℓ) a + s_ℓ b``, ``s_ℓ = (ℓ − 1)/(S − 1)`` (eq. 10, exact at both ends);
    the exact signed distance (spec §3) or, with ``printed``, eqs. 11–12. ``tab`` is sorted by
    top. A sample at or above the ground and every base has ``d_z = p_z − top`` for every
    cylinder, and for those whose top is above it (a suffix of ``tab``) ``d_z <= 0``, where both
    clearances reduce exactly to ``max(d_r, d_z)`` and ``|d_r|``: one square root, not two.
    """
    n_s, n = out.shape
    cx, cy, z0, z1, rr = tab[CX], tab[CY], tab[Z0], tab[Z1], tab[R]
    z_base = 0.0  # the highest base (ground-standing cylinders have no bottom face)
    for i in range(n):
        z_base = max(z_base, z0[i])
    for ll in range(n_s):
        s = ll / (n_s - 1)
        px = (1.0 - s) * a[0] + s * b[0]
        py = (1.0 - s) * a[1] + s * b[1]
        pz = (1.0 - s) * a[2] + s * b[2]
        row = out[ll]
        if pz < z_base:  # below an elevated base: the full formula everywhere
            for i in range(n):
                d_r = xy_gap(px, py, cx[i], cy[i], rr[i] + inflate)
                d_z = axial_gap(pz, tab, i)
                row[i] = printed_from_gaps(d_r, d_z) if printed else sdf_from_gaps(d_r, d_z)
            continue
        lo, hi = 0, n
        while lo < hi:  # k = the first cylinder whose top is at or above the sample
            mid = (lo + hi) // 2
            if z1[mid] < pz:
                lo = mid + 1
            else:
                hi = mid
        # unsigned indices: numba then emits no negative-index wraparound, and LLVM vectorises
        k, nu = uint64(lo), uint64(n)
        if printed:
            for i in range(uint64(0), k):
                row[i] = printed_from_gaps(
                    xy_gap(px, py, cx[i], cy[i], rr[i] + inflate), pz - z1[i]
                )
            for i in range(k, nu):
                row[i] = abs(xy_gap(px, py, cx[i], cy[i], rr[i] + inflate))
        else:
            for i in range(uint64(0), k):
                row[i] = sdf_from_gaps(xy_gap(px, py, cx[i], cy[i], rr[i] + inflate), pz - z1[i])
            for i in range(k, nu):
                row[i] = max(xy_gap(px, py, cx[i], cy[i], rr[i] + inflate), pz - z1[i])


@njit
def segment_softmin(clr, kappa: float, out) -> None:
    """``Δ_i^min = softmin_κ over ℓ of Δ_i(p_ℓ)`` for every cylinder at once (eq. 14),
    ``clr (S, N) -> out (N,)``."""
    n_s, n = clr.shape
    nu = uint64(n)
    acc = np.zeros(n)
    for i in range(nu):
        out[i] = math.inf
    for ll in range(n_s):
        row = clr[ll]
        for i in range(nu):
            out[i] = min(out[i], row[i])
    for ll in range(n_s):
        row = clr[ll]
        for i in range(nu):
            acc[i] += exp_fast(-kappa * (row[i] - out[i]))
    for i in range(nu):
        out[i] -= math.log(acc[i]) / kappa


@njit
def blockage_exact(a, b, tab, inflate: float, eps_los: float) -> float:
    """``σ_blk = max(0, e − D)``: how far the link's closest approach to a cylinder falls short of
    the margin (spec §7.9, replacing eq. 24's soft-min).

    ``D = min_s sdf(p(s)) − min(sdf(a), sdf(b), 0)`` is the exact minimum clearance of the
    segment, less the deeper endpoint's own penetration, and ``e = clip(min(sdf(a), sdf(b)), 0,
    ε_LOS)``: a vehicle standing in a cylinder does not by itself make the link read as blocked,
    and σ_blk = 0 whenever the segment comes no closer than its ends. Only cylinders that the
    segment meets when grown by ``ε_LOS`` are searched; σ_blk = 0 exactly elsewhere.
    """
    worst = 0.0
    for i in range(tab.shape[1]):
        if not segment_meets(a, b, tab, i, inflate + eps_los, eps_los):
            continue
        ends = min(cylinder_sdf(a, tab, i, inflate), cylinder_sdf(b, tab, i, inflate))
        d = segment_min_sdf(a, b, tab, i, inflate) - min(ends, 0.0)
        worst = max(worst, min(max(ends, 0.0), eps_los) - d)
    return worst


class LOS(NamedTuple):
    """One LOS assessment (eqs. 10–24, 36): what :func:`assess` returns to compiled code and
    :func:`assess_los` to Python. Compiled, ``delta_min`` and ``weights`` are the caller's scratch
    arrays in the table's order (sorted by top); from :func:`assess_los` and :class:`Assessor`
    they are new arrays in the obstacles' own order."""

    phi_los: float  # Φ_LOS, eq. 22
    phi_bar: float  # Φ̄ = Φ/(1 + Φ), eq. 36
    delta_los_min: float  # Δ_LOS^min [m], eq. 23 (+inf with no obstacles)
    sigma_blk: float  # blockage indicator [m] (eq. 24 or spec §7.9's exact one)
    d_min_u: float  # d_u^min [m], eq. 19
    d_min_v: float  # d_v^min [m], eq. 19
    c_u: float  # eq. 20
    c_v: float  # eq. 20
    x_c: tuple  # reference point (x, y, z) [m], eq. 15
    delta_min: np.ndarray  # (N,) Δ_i^min [m], eq. 14
    weights: np.ndarray  # (N,) w_i, eq. 21


@njit
def assess(x_u, x_v, tab, p, clr, delta_min, weights) -> LOS:
    """Eqs. 10–24 and 36 for the UAV at ``x_u`` and the UGV at ``x_v`` (3-tuples, m).

    ``p`` is the controller's parameter record; ``clr (S, N)``, ``delta_min (N,)`` and
    ``weights (N,)`` are filled with the sample clearances, Δ_i^min and w_i (the last two are
    the :class:`LOS`'s arrays). With no obstacles Φ = 0, Δ = +inf and σ_blk = 0.
    """
    n = tab.shape[1]
    n_s = clr.shape[0]
    sample_clearances(x_u, x_v, tab, p.buffer, p.printed_clearance, clr)  # eqs. 10-13
    segment_softmin(clr, p.kappa, delta_min)  # eq. 14
    d_u = softmin_of(clr[0], p.kappa_c)  # eqs. 16-19: the end samples are the vehicles
    d_v = softmin_of(clr[n_s - 1], p.kappa_c)
    if p.centroid_reference:
        c_u = c_v = 1.0
    else:  # eq. 20, clamped at 0 (spec §3)
        c_u = 1.0 / (max(d_u, 0.0) + p.eps_c)
        c_v = 1.0 / (max(d_v, 0.0) + p.eps_c)
    w = c_u + c_v
    x_c = (
        (c_u * x_u[0] + c_v * x_v[0]) / w,
        (c_u * x_u[1] + c_v * x_v[1]) / w,
        (c_u * x_u[2] + c_v * x_v[2]) / w,
    )  # eq. 15
    phi = 0.0
    two_s2 = 2.0 * p.sigma_c * p.sigma_c
    for i in range(n):
        r2 = (tab[CX, i] - x_c[0]) ** 2 + (tab[CY, i] - x_c[1]) ** 2 + (tab[Z0, i] - x_c[2]) ** 2
        weights[i] = exp_fast(-r2 / two_s2)  # eq. 21
        phi += weights[i] / (max(delta_min[i], 0.0) + p.eps_los)  # eq. 22
    dlos = softmin_of(delta_min, p.kappa)  # eq. 23
    if p.softmin_blockage:
        sigma = max(0.0, p.eps_los - dlos)  # eq. 24
    else:
        sigma = blockage_exact(x_u, x_v, tab, p.blockage_buffer, p.eps_los)
    return LOS(phi, phi / (1.0 + phi), dlos, sigma, d_u, d_v, c_u, c_v, x_c, delta_min, weights)


@njit
def put_los(d, los: LOS) -> None:
    """The LOS fields of a :data:`~mjlos.core.diagnostics.DIAGNOSTICS` record ``d`` from ``los``."""
    d.phi_los = los.phi_los
    d.phi_bar = los.phi_bar
    d.delta_los_min = los.delta_los_min
    d.sigma_blk = los.sigma_blk
    d.d_min_u = los.d_min_u
    d.d_min_v = los.d_min_v


@njit
def phi_pred(path_u, path_v, tab, p, clr, delta_min, weights) -> float:
    """The unified LOS protocol (Section 3.4): ``Φ̄_pred = (1/H) Σ_j Φ̄(x_u(j), x_v(j))`` over the
    ``H`` rows of the predicted positions ``path_u``, ``path_v`` ``(H, 3)``, the rover's rows on
    z = 0; :func:`assess`'s scratch arrays as there."""
    n = path_u.shape[0]
    acc = 0.0
    for j in range(n):
        a = (path_u[j, 0], path_u[j, 1], path_u[j, 2])
        b = (path_v[j, 0], path_v[j, 1], 0.0)
        acc += assess(a, b, tab, p, clr, delta_min, weights).phi_bar
    return acc / n


@njit
def cv_path(x, v, dt: float, out) -> None:
    """Constant-velocity rollout ``out[j − 1] = x + j Δt v``, j = 1..len(out)."""
    for j in range(out.shape[0]):
        s = (j + 1) * dt
        out[j, 0], out[j, 1], out[j, 2] = x[0] + s * v[0], x[1] + s * v[1], x[2] + s * v[2]


@njit
def phi_pred_cv(x_u, v_u, x_v, v_v, tab, p, clr, delta_min, weights) -> float:
    """:func:`phi_pred` of holding the velocities ``v_u``, ``v_v`` for ``H_PRED`` periods
    ``p.dt`` from ``x_u``, ``x_v``."""
    path_u = np.empty((H_PRED, 3))
    path_v = np.empty((H_PRED, 3))
    cv_path(x_u, v_u, p.dt, path_u)
    cv_path(x_v, v_v, p.dt, path_v)
    return phi_pred(path_u, path_v, tab, p, clr, delta_min, weights)


@njit
def assess_checked(x_u_in, x_v_in, tab, params, delta_min, weights):
    """``(status, LOS)``: :func:`assess` of the positions ``(3,)`` with the parameter record
    ``params[0]``, filling ``delta_min`` and ``weights``; status 1 (and an LOS of NaN) if a
    position is not finite, else 0. Any segment: ``x_v`` is not projected to the ground."""
    x_u = (x_u_in[0], x_u_in[1], x_u_in[2])
    x_v = (x_v_in[0], x_v_in[1], x_v_in[2])
    if not (finite(x_u) and finite(x_v)):
        nan = math.nan
        return 1, LOS(nan, nan, nan, nan, nan, nan, nan, nan, (nan, nan, nan), delta_min, weights)
    p = params[0]
    clr = np.empty((p.n_samples, tab.shape[1]))
    return 0, assess(x_u, x_v, tab, p, clr, delta_min, weights)


class Assessor:
    """The LOS assessment alone (eqs. 10–24, 36) for one obstacle set and configuration: the
    compiled functions of the controller's step, without a controller."""

    def __init__(self, obstacles: Cylinders, config):
        self._params = pack_params(config)
        self.set_obstacles(obstacles)
        pin(assess_checked, np.zeros(3), np.zeros(3), *self.compiled_args)

    def set_obstacles(self, obstacles: Cylinders) -> None:
        """Assess against ``obstacles`` from now on (the set changed; the configuration stays)."""
        self.obstacles = obstacles
        self._table, self._order = controller_table(obstacles)
        self._dmin = np.empty(len(obstacles))
        self._w = np.empty(len(obstacles))

    @property
    def compiled_args(self) -> tuple:
        """``(table, params, delta_min, weights)``: what :func:`assess_checked` takes after the
        positions, for compiled callers (the arrays are this assessor's own)."""
        return self._table, self._params, self._dmin, self._w

    def update(self, x_u, x_v) -> LOS:
        """Assess the UAV at ``x_u`` and the UGV at ``x_v``: the :class:`LOS` with its arrays
        in the table's order, this assessor's own, overwritten by the next call."""
        args = self.compiled_args
        if len(x_u) != 3 or len(x_v) != 3:
            _vec(x_u, "x_u"), _vec(x_v, "x_v")  # raises, naming the bad one
        try:
            status, los = assess_checked(x_u, x_v, *args)
        except TypeError:  # not writable float64 vectors
            status, los = assess_checked(np.array(_vec(x_u, "x_u")), np.array(_vec(x_v, "x_v")),
                                         *args)  # fmt: skip
        if status:
            _vec(x_u, "x_u"), _vec(x_v, "x_v")  # raises, naming the non-finite one
        return los

    def __call__(self, x_u, x_v) -> LOS:
        """The :class:`LOS` of the UAV at ``x_u`` and the UGV at ``x_v``, its arrays new and in
        the obstacles' own order."""
        los = self.update(x_u, x_v)
        dmin = np.empty(len(self.obstacles))
        dmin[self._order] = los.delta_min
        w = np.empty(len(self.obstacles))
        w[self._order] = los.weights
        return los._replace(delta_min=dmin, weights=w)


def assess_los(x_u, x_v, obstacles: Cylinders, config) -> LOS:
    """Evaluate eqs. 10–24 and 36 for one configuration (``config`` a ControllerConfig)."""
    return Assessor(obstacles, config)(x_u, x_v)


def _vec(x, name: str) -> tuple:
    a = vector3(x, name)
    return (float(a[0]), float(a[1]), float(a[2]))
