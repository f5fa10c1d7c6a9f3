"""The compiled backend of :class:`mjlos.controller.Controller`: one fused numba kernel per step.

``make_step(config, obstacles, goal_u, goal_v, designs)`` packs everything that is constant for a
controller (config scalars, per-cylinder constants as rows, the anchors, the designs, the segment
parameters ``s_ℓ``) into one float64 buffer together with the preallocated scratch and the basis
hysteresis state, so a step passes four arrays to the kernel and allocates one output vector.

The kernel computes what :func:`mjlos.controller.step_reference` computes, branch for branch and
mostly operation for operation. Where it departs, it is for speed and changes rounding only:

- the S × N sample clearances use ``sqrt(dx² + dy²)`` where numpy uses ``hypot`` (≤ 1 ulp), run
  over the obstacles sorted by top height so that the second square root is skipped where the
  sample lies within the cylinder's slab (the value is then exactly the same);
- ``exp`` is an inlined polynomial (≤ 1 ulp from numpy's; 0 below 2.2e-308) so loops vectorise;
- the obstacle weights ``Π g_j/(g_k + g_j)`` are multiplied out in blocks of 8 (a few ulp), and
  obstacles whose modulation gain is below 2^-60 are skipped (each would move ``v`` by less than
  2^-59 ‖v‖);
- dot products are summed in index order where numpy may call BLAS.

Everything that feeds a branch (the exact blockage search, the avoidance distances, normals and
their order, the headings, the hysteresis) is computed with numpy's operations, ``hypot``
included, and sums numpy reduces pairwise are reduced in its pairwise order.
tests/test_kernel.py checks every output against the reference to rtol 1e-9.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from mjlos.config import ControllerConfig
from mjlos.controller import (
    COMPUTE_TIME,
    DELTA_LOS_MIN,
    E_D,
    EIG_U,
    EIG_V,
    FALLBACK_U,
    FALLBACK_V,
    GOAL_U,
    LYAPUNOV,
    M_U,
    M_V,
    N_DIAG,
    PHI_BAR,
    PHI_LOS,
    RHO,
    SIGMA_BLK,
    SIGMA_F,
    check_positions,
    step_reference,
)
from mjlos.geometry import Cylinders

__all__ = ["N_OUT", "StepKernel", "make_step"]

# Output vector of one step: v_u (3), v_v (3), then the diagnostics (N_DIAG).
N_OUT = 6 + N_DIAG
_D = 6  # offset of the diagnostics in the output vector
_EIG_U, _EIG_V, _M_U, _M_V, _GOAL_U = EIG_U.start, EIG_V.start, M_U.start, M_V.start, GOAL_U.start

# --- the work buffer's header: one float64 slot per scalar -----------------------------------
(
    I_N, I_ST, I_S, I_M,
    I_PRINTED, I_CENTROID, I_SOFTBLK, I_INDEP, I_AVOID,
    I_CRUISE_U_ON, I_CRUISE_U, I_CRUISE_V_ON, I_CRUISE_V,
    I_MU_U, I_MU_V, I_VMAX_U, I_VMAX_V,
    I_KAPPA, I_KAPPA_C, I_EPS_C, I_EPS_LOS, I_TWO_SIG2, I_EPS_N,
    I_ETA, I_DLAM, I_DIN, I_DOUT,
    I_DD, I_ALT, I_AHEAD, I_HR, I_KD,
    I_GSCALE, I_TBIAS, I_TAPER, I_KL, I_KO, I_GOLD,
    I_GU0, I_GU1, I_GU2, I_GV0, I_GV1, I_GV2, I_MAXCZ,
    I_FB_U, I_FB_V,
    I_O_ANCH, I_O_DES, I_O_SAMP, I_O_OBS, I_O_SCR,
    N_HEADER,
) = range(53)  # fmt: skip

# Obstacle rows (each N long, from I_O_OBS): centre x, y, base z, top z, R + b, R + (b + ε_LOS);
# then x, y, base, top, R + b again in the order of increasing top (for the sample loop), and
# that permutation.
(
    R_CX, R_CY, R_CZ, R_TOP, R_RB, R_RBE,
    R_PCX, R_PCY, R_PCZ, R_PTOP, R_PRB, R_PERM,
    N_OBS_ROWS,
) = range(13)  # fmt: skip
# Scratch rows (each N long, from I_O_SCR), then the S × N sample block, then M for eq. 37.
(
    S_MIN, S_ACC, S_CV, S_TMP,
    S_AD, S_ANX, S_ANY, S_ANZ, S_AGAM, S_AW, S_AH, S_AORD, S_AG, S_AGI,
    S_HIDX, S_LO, S_HI, S_X1, S_X2, S_F1, S_F2, S_DEN, S_ARHO, S_ANORM, S_DMIN, S_XU,
    N_SCR_ROWS,
) = range(27)  # fmt: skip

_ST_OK, _ST_SHAPE, _ST_FINITE, _ST_SAME, _ST_DEGENERATE = 0, 1, 2, 3, 4

# error_model="numpy": no zero-divisor checks (every division here has a nonzero divisor,
# or its lane is discarded by a select), so the loops vectorise.
_JIT = {"cache": True, "fastmath": False, "nogil": True, "error_model": "numpy"}
_H_NEGLIGIBLE = 2.0**-60  # an obstacle-modulation gain too small to change v (see _modulate)
# Unsigned indices: numba wraps negative signed indices around, which keeps LLVM from
# vectorising loops over ``w[offset + i]``; every offset here is >= 0.
_U = np.uint64


# --- exp as an inlinable polynomial ----------------------------------------------------------
@intrinsic
def _f64_from_bits(typingctx, x):
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


@intrinsic
def _fma(typingctx, a, b, c):
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


@intrinsic
def _bits_of_f64(typingctx, x):
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen


_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # fdlibm's split of ln 2
_LN2_LO = 1.90821492927058770002e-10
_SHIFT = 6755399441055744.0  # 1.5 * 2^52: t log2(e) + SHIFT holds round(t log2(e)) in its low bits
_SCALE_ADD = 1023 - int(np.float64(_SHIFT).view(np.int64))
_T_MIN = -708.39  # exp(-708.39) ~ 2.2e-308, the smallest normal; below it exp is taken as 0
# exp(r) on |r| <= ln2/2: the degree-11 interpolant at the Chebyshev nodes (computed in long
# double; relative error 1.7e-17 with these double coefficients). c0 = c1 = 1.
_E2, _E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10, _E11 = (
    0.5000000000000019,
    0.16666666666666688,
    0.04166666666648848,
    0.008333333333316305,
    0.0013888888952223396,
    0.00019841269896033603,
    2.480148556552001e-05,
    2.7557235967896475e-06,
    2.7632613796920517e-07,
    2.5111549891861688e-08,
)


@numba.njit(**_JIT)
def _exp(t):
    """``exp(t)`` for ``t <= 709``, within 1 ulp of numpy's (< 0.95 ulp from the exact value).

    Branch-free so loops over it vectorise. Results below the smallest normal number
    (``t < -708.39``) are 0 rather than subnormal.
    """
    tc = min(max(t, _T_MIN), 709.0)
    kf = _fma(tc, _LOG2E, _SHIFT)
    k = kf - _SHIFT
    r = _fma(k, -_LN2_HI, tc)
    r = _fma(k, -_LN2_LO, r)
    p = _fma(r, _E11, _E10)
    p = _fma(r, p, _E9)
    p = _fma(r, p, _E8)
    p = _fma(r, p, _E7)
    p = _fma(r, p, _E6)
    p = _fma(r, p, _E5)
    p = _fma(r, p, _E4)
    p = _fma(r, p, _E3)
    p = _fma(r, p, _E2)
    p = _fma(r, p, 1.0)
    p = _fma(r, p, 1.0)
    y = p * _f64_from_bits((_bits_of_f64(kf) + _SCALE_ADD) << 52)
    return 0.0 if t < _T_MIN else y


@numba.njit(**_JIT)
def _psum(w, off, n):
    """``0 + Σ w[off:off+n]`` in numpy's pairwise order (``np.add.reduce`` on a contiguous axis)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += w[off + i]
        return res
    if n <= 128:
        r0 = w[off]
        r1 = w[off + 1]
        r2 = w[off + 2]
        r3 = w[off + 3]
        r4 = w[off + 4]
        r5 = w[off + 5]
        r6 = w[off + 6]
        r7 = w[off + 7]
        i = 8
        end = n - n % 8
        while i < end:
            r0 += w[off + i]
            r1 += w[off + i + 1]
            r2 += w[off + i + 2]
            r3 += w[off + i + 3]
            r4 += w[off + i + 4]
            r5 += w[off + i + 5]
            r6 += w[off + i + 6]
            r7 += w[off + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += w[off + i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _psum(w, off, n2) + _psum(w, off + n2, n - n2)


@numba.njit(**_JIT)
def _sum(w, off, n):
    """``np.sum`` of a contiguous 1-D array (the identity 0 plus the pairwise sum)."""
    return 0.0 + _psum(w, off, n)


# --- point-to-cylinder clearances, bit-identical to mjlos.geometry ---------------------------
@numba.njit(**_JIT)
def _sdf(w, o, st, i, px, py, pz):
    """``signed_distance`` of one point to cylinder ``i`` (hypot, as numpy)."""
    d_r = math.hypot(px - w[o + R_CX * st + i], py - w[o + R_CY * st + i]) - w[o + R_RB * st + i]
    d_z = max(w[o + R_CZ * st + i] - pz, pz - w[o + R_TOP * st + i])
    return math.hypot(max(d_r, 0.0), max(d_z, 0.0)) + min(max(d_r, d_z), 0.0)


# --- LOS assessment -------------------------------------------------------------------------
@numba.njit(**_JIT)
def _sample_clearances(w, o, n, st, osamp, ns, od, omin, printed, maxcz, ax, ay, az, bx, by, bz):
    """The S × N clearances of the segment samples (eqs. 10–13) and their per-obstacle minimum.

    Obstacles are taken in the order of increasing top (rows R_P*), so at each sample the ones
    whose top lies below it (d_z > 0) are a prefix; past it, when the sample is also above
    every base, d_z <= 0 and the clearance needs no second square root: ``max(d_r, d_z)``
    (sdf) or ``|d_r|`` (printed), which equal the full formulas there exactly.
    """
    ocx = o + R_PCX * st
    ocy = o + R_PCY * st
    ocz = o + R_PCZ * st
    otop = o + R_PTOP * st
    orb = o + R_PRB * st
    for i in range(st):
        w[_U(omin + i)] = np.inf
    for ll in range(ns):
        s = w[_U(osamp + ll)]
        t = 1.0 - s
        px = t * ax + s * bx  # geometry.segment_samples: (1 - s) a + s b
        py = t * ay + s * by
        pz = t * az + s * bz
        row = od + ll * st
        lo = 0
        hi = n
        while lo < hi:
            mid = (lo + hi) >> 1
            if w[_U(otop + mid)] < pz:
                lo = mid + 1
            else:
                hi = mid
        # [0, nc): the full formula; [nc, st): d_z <= 0 (lanes past n are padding)
        nc = lo if pz >= maxcz else st
        if printed:
            for i in range(nc):
                dx = px - w[_U(ocx + i)]
                dy = py - w[_U(ocy + i)]
                d_r = math.sqrt(dx * dx + dy * dy) - w[_U(orb + i)]
                d_z = max(max(w[_U(ocz + i)] - pz, pz - w[_U(otop + i)]), 0.0)
                v = math.sqrt(d_r * d_r + d_z * d_z)
                w[_U(row + i)] = v
                w[_U(omin + i)] = min(w[_U(omin + i)], v)
            for i in range(nc, st):
                dx = px - w[_U(ocx + i)]
                dy = py - w[_U(ocy + i)]
                v = abs(math.sqrt(dx * dx + dy * dy) - w[_U(orb + i)])
                w[_U(row + i)] = v
                w[_U(omin + i)] = min(w[_U(omin + i)], v)
        else:
            for i in range(nc):
                dx = px - w[_U(ocx + i)]
                dy = py - w[_U(ocy + i)]
                d_r = math.sqrt(dx * dx + dy * dy) - w[_U(orb + i)]
                d_z = max(w[_U(ocz + i)] - pz, pz - w[_U(otop + i)])
                a = max(d_r, 0.0)
                b = max(d_z, 0.0)
                v = math.sqrt(a * a + b * b) + min(max(d_r, d_z), 0.0)
                w[_U(row + i)] = v
                w[_U(omin + i)] = min(w[_U(omin + i)], v)
            for i in range(nc, st):
                dx = px - w[_U(ocx + i)]
                dy = py - w[_U(ocy + i)]
                d_r = math.sqrt(dx * dx + dy * dy) - w[_U(orb + i)]
                v = max(d_r, max(w[_U(ocz + i)] - pz, pz - w[_U(otop + i)]))
                w[_U(row + i)] = v
                w[_U(omin + i)] = min(w[_U(omin + i)], v)


@numba.njit(**_JIT)
def _segment_softmin(w, n, ns, od, omin, oacc, kappa):
    """Eq. 14 over the samples, for every obstacle at once; overwrites the minimum row with Δ^min."""
    nk = -kappa
    for i in range(n):
        w[_U(oacc + i)] = 0.0
    for ll in range(ns):
        row = od + ll * n
        for i in range(n):
            w[_U(oacc + i)] += _exp(nk * (w[_U(row + i)] - w[_U(omin + i)]))
    for i in range(n):
        w[_U(omin + i)] = w[_U(omin + i)] - math.log(w[_U(oacc + i)]) / kappa


@numba.njit(**_JIT)
def _softmin_row(w, off, n, kappa, otmp):
    """``softmin`` of the contiguous row ``w[off:off+n]`` (eq. 14/19/23), pairwise-summed."""
    m = np.inf
    for i in range(n):
        m = min(m, w[_U(off + i)])
    nk = -kappa
    for i in range(n):
        w[_U(otmp + i)] = _exp(nk * (w[_U(off + i)] - m))
    return m - math.log(_sum(w, otmp, n)) / kappa


@numba.njit(**_JIT)
def _blockage_exact(w, o, n, st, oscr, ax, ay, az, bx, by, bz, eps_los, gold):
    """``los.blockage_exact``: the exact segment test, then golden-section search in lockstep."""
    ohidx = oscr + S_HIDX * st
    # segment_intersects(a, b, obstacles, buffer + eps_los, height_pad=eps_los)
    dz = bz - az
    d0 = bx - ax
    d1 = by - ay
    dd = d0 * d0 + d1 * d1
    inv_dd = 1.0 / dd if dd > 0 else 0.0
    nh = 0
    for i in range(n):
        cx = w[o + R_CX * st + i]
        cy = w[o + R_CY * st + i]
        # cheap rejection: the whole segment's horizontal distance to the axis bounds the
        # clipped piece's from below (1e-9 m of slack for the rounding of this estimate)
        s_full = min(max(((cx - ax) * d0 + (cy - ay) * d1) * inv_dd, 0.0), 1.0)
        ex = (ax + s_full * d0) - cx
        ey = (ay + s_full * d1) - cy
        r_hit = w[o + R_RBE * st + i] + 1e-9
        if ex * ex + ey * ey > r_hit * r_hit:
            continue
        lo = w[o + R_CZ * st + i] - eps_los
        hi = w[o + R_TOP * st + i] + eps_los
        if abs(dz) < 1e-15:
            inside = az >= lo and az <= hi
            s0 = 0.0 if inside else 1.0
            s1 = 1.0 if inside else 0.0
        else:
            t_lo = (lo - az) / dz
            t_hi = (hi - az) / dz
            s0 = max(min(t_lo, t_hi), 0.0)
            s1 = min(max(t_lo, t_hi), 1.0)
        if not s0 <= s1:
            continue
        s_star = ((cx - ax) * d0 + (cy - ay) * d1) / dd if dd > 0 else 0.0
        s = min(max(s_star, s0), s1)
        dist = math.hypot((ax + s * d0) - cx, (ay + s * d1) - cy)
        if dist <= w[o + R_RBE * st + i]:
            w[ohidx + nh] = i
            nh += 1
    if nh == 0:
        return 0.0
    # segment_clearance(a, b, hit cylinders, buffer): all hit cylinders contract together and
    # stop when every bracket is below 1e-13, as the vectorised reference does.
    olo = oscr + S_LO * st
    ohi = oscr + S_HI * st
    ox1 = oscr + S_X1 * st
    ox2 = oscr + S_X2 * st
    of1 = oscr + S_F1 * st
    of2 = oscr + S_F2 * st
    sx = bx - ax
    sy = by - ay
    sz = bz - az
    for j in range(nh):
        i = int(w[ohidx + j])
        lo = 0.0
        hi = 1.0
        x1 = hi - gold * (hi - lo)
        x2 = lo + gold * (hi - lo)
        w[olo + j] = lo
        w[ohi + j] = hi
        w[ox1 + j] = x1
        w[ox2 + j] = x2
        w[of1 + j] = _sdf(w, o, st, i, ax + x1 * sx, ay + x1 * sy, az + x1 * sz)
        w[of2 + j] = _sdf(w, o, st, i, ax + x2 * sx, ay + x2 * sy, az + x2 * sz)
    for _ in range(200):
        done = True
        for j in range(nh):
            i = int(w[ohidx + j])
            lo = w[olo + j]
            hi = w[ohi + j]
            x1 = w[ox1 + j]
            x2 = w[ox2 + j]
            f1 = w[of1 + j]
            f2 = w[of2 + j]
            if f1 <= f2:
                hi = x2
                x2n = x1
                x1n = hi - gold * (hi - lo)
                fn = _sdf(w, o, st, i, ax + x1n * sx, ay + x1n * sy, az + x1n * sz)
                f2 = f1
                f1 = fn
            else:
                lo = x1
                x2n = lo + gold * (hi - lo)
                x1n = x2
                fn = _sdf(w, o, st, i, ax + x2n * sx, ay + x2n * sy, az + x2n * sz)
                f1 = f2
                f2 = fn
            w[olo + j] = lo
            w[ohi + j] = hi
            w[ox1 + j] = x1n
            w[ox2 + j] = x2n
            w[of1 + j] = f1
            w[of2 + j] = f2
            if not hi - lo < 1e-13:
                done = False
        if done:
            break
    d = np.inf
    for j in range(nh):
        i = int(w[ohidx + j])
        ends = min(_sdf(w, o, st, i, ax, ay, az), _sdf(w, o, st, i, bx, by, bz))
        # segment_clearance(..., interior=True): relative to the deeper endpoint
        d = min(d, min(min(w[of1 + j], w[of2 + j]), ends) - min(ends, 0.0))
    return max(0.0, eps_los - d)


# --- obstacle modulation (mjlos.avoidance) -------------------------------------------------
@numba.njit(**_JIT)
def _avoidance_weights(w, st, oscr, nf):
    """``avoidance_weights`` over the ``nf`` compacted finite Γ − 1 values (row S_AG) -> row S_AW."""
    og = oscr + S_AG * st
    ow = oscr + S_AW * st
    if nf == 1:
        w[_U(ow)] = 1.0
        return
    on = False
    for k in range(nf):
        if w[_U(og + k)] <= 0.0:
            on = True
    if on:
        for k in range(nf):
            w[_U(ow + k)] = 1.0 if w[_U(og + k)] <= 0.0 else 0.0
        return
    # w_k = Π_{j≠k} g_j/(g_k + g_j) = 2 Π_j g_j/(g_k + g_j) (the j = k factor is exactly 1/2).
    # One division per block of 8 factors: the block's numerator (the same for every k) and
    # each denominator are multiplied out separately, so rounding differs from the reference's
    # ratio-by-ratio product by a few ulp; the k loops run over whole vectors (lanes past nf
    # are padding). A block whose products leave [1e-290, 1e290] (absurd distances) and the
    # last partial block are multiplied ratio by ratio, as the reference does.
    oden = oscr + S_DEN * st
    nfp = -(-nf // 8) * 8
    for k in range(nf, nfp):
        w[_U(og + k)] = 1.0
    for k in range(nfp):
        w[_U(ow + k)] = 2.0
    nfull = nf - nf % 8
    for j0 in range(0, nfull, 8):
        g0 = w[_U(og + j0)]
        g1 = w[_U(og + j0 + 1)]
        g2 = w[_U(og + j0 + 2)]
        g3 = w[_U(og + j0 + 3)]
        g4 = w[_U(og + j0 + 4)]
        g5 = w[_U(og + j0 + 5)]
        g6 = w[_U(og + j0 + 6)]
        g7 = w[_U(og + j0 + 7)]
        num = ((((((g0 * g1) * g2) * g3) * g4) * g5) * g6) * g7
        bad = not (num > 1e-290)
        for k in range(nfp):
            gk = w[_U(og + k)]
            den = (gk + g0) * (gk + g1)
            den = den * (gk + g2)
            den = den * (gk + g3)
            den = den * (gk + g4)
            den = den * (gk + g5)
            den = den * (gk + g6)
            den = den * (gk + g7)
            w[_U(oden + k)] = den
            bad |= not (den < 1e290)
        if not bad:
            for k in range(nfp):
                w[_U(ow + k)] *= num / w[_U(oden + k)]
        else:
            _weights_by_ratio(w, og, ow, nfp, j0, j0 + 8)
    _weights_by_ratio(w, og, ow, nfp, nfull, nf)


@numba.njit(**_JIT)
def _weights_by_ratio(w, og, ow, nk, j0, j1):
    """``w_k *= Π_{j0 <= j < j1} g_j/(g_k + g_j)`` for ``k < nk``, ratio by ratio."""
    for j in range(j0, j1):
        gj = w[_U(og + j)]
        for k in range(nk):
            w[_U(ow + k)] *= gj / (w[_U(og + k)] + gj)


@numba.njit(**_JIT)
def _modulate(w, o, n, st, oscr, planar, x0, x1, x2, f0, f1, f2, gscale, tbias, taper_rng):
    """``modulate_obstacles``: ``M^obs(x) f`` for the UAV (3D) or the rover (``planar``).

    Obstacles whose modulation gain ``h`` is below 2^-60 are left out of the product and the
    tangent bias: each would change ``v`` by less than 2^-59 ‖v‖ (under a quarter ulp).
    """
    fn = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    if n == 0 or fn == 0.0:
        return f0, f1, f2
    ocx = o + R_CX * st
    ocy = o + R_CY * st
    ocz = o + R_CZ * st
    otop = o + R_TOP * st
    orb = o + R_RB * st
    oad = oscr + S_AD * st
    onx = oscr + S_ANX * st
    ony = oscr + S_ANY * st
    onz = oscr + S_ANZ * st
    ogam = oscr + S_AGAM * st
    oaw = oscr + S_AW * st
    oh = oscr + S_AH * st
    oord = oscr + S_AORD * st
    og = oscr + S_AG * st
    ogi = oscr + S_AGI * st
    orho = oscr + S_ARHO * st
    onorm = oscr + S_ANORM * st
    # the hypot calls (bit-identical to numpy's), then everything else in vector loops
    for i in range(n):
        rho = math.hypot(x0 - w[_U(ocx + i)], x1 - w[_U(ocy + i)])
        w[_U(orho + i)] = rho
        if not planar:
            d_r = rho - w[_U(orb + i)]
            a = max(d_r, 0.0)
            b = max(max(w[_U(ocz + i)] - x2, x2 - w[_U(otop + i)]), 0.0)
            # hypot(a, 0) == a and hypot(0, b) == b exactly
            w[_U(onorm + i)] = math.hypot(a, b) if (a > 0.0 and b > 0.0) else a + b
    if planar:
        for i in range(n):
            dx = x0 - w[_U(ocx + i)]
            dy = x1 - w[_U(ocy + i)]
            rho = w[_U(orho + i)]
            on_axis = rho <= 1e-12
            w[_U(onx + i)] = 1.0 if on_axis else dx / rho
            w[_U(ony + i)] = 0.0 if on_axis else dy / rho
            w[_U(onz + i)] = 0.0
            d = rho - w[_U(orb + i)] if w[_U(ocz + i)] <= 0.0 else np.inf
            w[_U(oad + i)] = d
            w[_U(ogam + i)] = 1.0 + max(d, 0.0) / gscale
    else:
        for i in range(n):
            dx = x0 - w[_U(ocx + i)]
            dy = x1 - w[_U(ocy + i)]
            rho = w[_U(orho + i)]
            on_axis = rho <= 1e-12
            ux = 1.0 if on_axis else dx / rho
            uy = 0.0 if on_axis else dy / rho
            d_r = rho - w[_U(orb + i)]
            below = w[_U(ocz + i)] - x2
            above = x2 - w[_U(otop + i)]
            d_z = max(below, above)
            sz = 1.0 if above >= below else -1.0
            a = max(d_r, 0.0)
            b = max(d_z, 0.0)
            norm = w[_U(onorm + i)]
            d = norm + min(max(d_r, d_z), 0.0)
            outside = (a > 0.0) | (b > 0.0)
            radial_in = d_r >= d_z
            nn = norm if norm > 0.0 else 1.0
            gr = a / nn if outside else (1.0 if radial_in else 0.0)
            gz = (b / nn if outside else (0.0 if radial_in else 1.0)) * sz
            w[_U(onx + i)] = gr * ux
            w[_U(ony + i)] = gr * uy
            w[_U(onz + i)] = gz
            w[_U(oad + i)] = d
            w[_U(ogam + i)] = 1.0 + max(d, 0.0) / gscale
    nf = 0
    for i in range(n):
        w[_U(oaw + i)] = 0.0
        if math.isfinite(w[_U(oad + i)]):
            w[_U(og + nf)] = w[_U(ogam + i)] - 1.0
            w[_U(ogi + nf)] = i
            nf += 1
    if nf > 0:
        _avoidance_weights(w, st, oscr, nf)
        # scatter the compacted weights back (row S_AW is reused: walk backwards)
        for k in range(nf - 1, -1, -1):
            i = int(w[_U(ogi + k)])
            wk = w[_U(oaw + k)]
            if k != i:
                w[_U(oaw + k)] = 0.0
            w[_U(oaw + i)] = wk
    # taper and h (eigenvalues 1 -+ h)
    for i in range(n):
        cos = (w[_U(onx + i)] * f0 + w[_U(ony + i)] * f1 + w[_U(onz + i)] * f2) / fn
        tp = 1.0 if cos <= 0.0 else min(max(1.0 - cos / taper_rng, 0.0), 1.0)
        hi = (w[_U(oaw + i)] * tp) / w[_U(ogam + i)]
        w[_U(oh + i)] = hi if math.isfinite(w[_U(oad + i)]) else 0.0
    # tangent bias (v = f + Σ bias_i bias_dir_i) over the obstacles that modulate, which are
    # then put in the order of decreasing Γ (np.argsort(-Γ, kind="stable"): insertion sort
    # of indices taken in increasing order)
    b0 = 0.0
    b1 = 0.0
    b2 = 0.0
    nord = 0
    for i in range(n):
        h = w[_U(oh + i)]
        if not h >= _H_NEGLIGIBLE:
            continue
        nx = w[_U(onx + i)]
        ny = w[_U(ony + i)]
        nz = w[_U(onz + i)]
        nf_ = nx * f0 + ny * f1 + nz * f2
        cos = nf_ / fn
        if cos < 0.0:
            bd0 = (f0 - nf_ * nx) + (0.1 * fn) * (-ny)
            bd1 = (f1 - nf_ * ny) + (0.1 * fn) * nx
            bd2 = (f2 - nf_ * nz) + (0.1 * fn) * 0.0
            bn = math.sqrt(bd0 * bd0 + bd1 * bd1 + bd2 * bd2)
            if bn > 1e-12:
                bias = (((tbias * h) * (-cos)) * fn) / bn
                b0 += bias * bd0
                b1 += bias * bd1
                b2 += bias * bd2
        g = w[_U(ogam + i)]
        k = nord
        while k > 0 and w[_U(ogam + int(w[_U(oord + k - 1)]))] < g:
            w[_U(oord + k)] = w[_U(oord + k - 1)]
            k -= 1
        w[_U(oord + k)] = i
        nord += 1
    v0 = f0 + b0
    v1 = f1 + b1
    v2 = f2 + b2
    for k in range(nord):  # farthest first, nearest applied last
        i = int(w[_U(oord + k)])
        h = w[_U(oh + i)]
        nx = w[_U(onx + i)]
        ny = w[_U(ony + i)]
        nz = w[_U(onz + i)]
        vn = nx * v0 + ny * v1 + nz * v2
        if planar:
            t0 = v0 - vn * nx
            t1 = v1 - vn * ny
            t2 = 0.0 - vn * nz
            v0 = v0 + h * (t0 - vn * nx)
            v1 = v1 + h * (t1 - vn * ny)
            v2 = v2 + h * (t2 - vn * nz)
        else:
            a = 1.0 + h
            c = 2.0 * h * vn
            v0 = a * v0 - c * nx
            v1 = a * v1 - c * ny
            v2 = a * v2 - c * nz
    if planar:
        v2 = 0.0
    return v0, v1, v2


# --- the step -------------------------------------------------------------------------------
@numba.njit(**_JIT)
def _step(x_u, x_v, w, out):
    """One controller step into ``out`` (N_OUT); returns a status (0 = ok, else bad input)."""
    if x_u.shape[0] != 3 or x_v.shape[0] != 3:
        return _ST_SHAPE
    ax = x_u[0]
    ay = x_u[1]
    az = x_u[2]
    bx = x_v[0]
    by = x_v[1]
    bz = 0.0
    if not (
        math.isfinite(ax)
        and math.isfinite(ay)
        and math.isfinite(az)
        and math.isfinite(bx)
        and math.isfinite(by)
    ):
        return _ST_FINITE
    if ax == bx and ay == by and az == bz:
        return _ST_SAME

    n = int(w[I_N])
    st = int(w[I_ST])  # row stride: n padded to a multiple of 8
    ns = int(w[I_S])
    nm = int(w[I_M])
    o = int(w[I_O_OBS])
    oscr = int(w[I_O_SCR])
    od = oscr + N_SCR_ROWS * st
    omin = oscr + S_MIN * st
    odm = oscr + S_DMIN * st
    oxu = oscr + S_XU * st
    oacc = oscr + S_ACC * st
    ocv = oscr + S_CV * st
    otmp = oscr + S_TMP * st
    gu0 = w[I_GU0]
    gu1 = w[I_GU1]
    gu2 = w[I_GU2]
    gv0 = w[I_GV0]
    gv1 = w[I_GV1]
    gv2 = w[I_GV2]
    kappa = w[I_KAPPA]
    eps_los = w[I_EPS_LOS]

    # eq. 3: UGV heading
    td0 = gv0 - bx
    td1 = gv1 - by
    tn = math.hypot(td0, td1)
    if tn > 0:
        t0 = td0 / tn
        t1 = td1 / tn
    else:
        t0 = 1.0
        t1 = 0.0
    # UAV goal (SPEC §7 derived goal with handover, or the fixed goal)
    if w[I_INDEP] != 0.0:
        g0 = gu0
        g1 = gu1
        g2 = gu2
    else:
        ahead = w[I_AHEAD]
        hr = w[I_HR]
        q0 = bx + ahead * t0
        q1 = by + ahead * t1
        q2 = w[I_ALT] + ahead * 0.0
        if hr > 0:
            hh = min(max(1.0 - tn / hr, 0.0), 1.0)
        else:
            hh = 1.0 if tn == 0.0 else 0.0
        g0 = (1.0 - hh) * q0 + hh * gu0
        g1 = (1.0 - hh) * q1 + hh * gu1
        g2 = (1.0 - hh) * q2 + hh * gu2

    # eqs. 10-24
    sx = bx - ax
    sy = by - ay
    sz = bz - az
    if n == 0:
        phi = 0.0
        delta_los_min = np.inf
        sigma = 0.0
        xc0 = 0.5 * (ax + bx)
        xc1 = 0.5 * (ay + by)
        xc2 = 0.5 * (az + bz)
    else:
        printed = w[I_PRINTED] != 0.0
        _sample_clearances(
            w, o, n, st, int(w[I_O_SAMP]), ns, od, omin, printed, w[I_MAXCZ],
            ax, ay, az, bx, by, bz,
        )  # fmt: skip
        _segment_softmin(w, st, ns, od, omin, oacc, kappa)  # Δ^min, in the top order
        # back to the obstacles' order: Δ^min (row S_DMIN), and the clearances of x_u and x_v,
        # which are samples 0 and S - 1 exactly
        operm = o + R_PERM * st
        olast = od + (ns - 1) * st
        for j in range(n):
            i = int(w[_U(operm + j)])
            w[_U(odm + i)] = w[_U(omin + j)]
            w[_U(oxu + i)] = w[_U(od + j)]
            w[_U(ocv + i)] = w[_U(olast + j)]
        if w[I_CENTROID] != 0.0:
            c_u = 1.0
            c_v = 1.0
        else:
            kc = w[I_KAPPA_C]
            d_u = _softmin_row(w, oxu, n, kc, otmp)
            d_v = _softmin_row(w, ocv, n, kc, otmp)
            c_u = 1.0 / (max(d_u, 0.0) + w[I_EPS_C])
            c_v = 1.0 / (max(d_v, 0.0) + w[I_EPS_C])
        cs = c_u + c_v
        xc0 = (c_u * ax + c_v * bx) / cs
        xc1 = (c_u * ay + c_v * by) / cs
        xc2 = (c_u * az + c_v * bz) / cs
        two_sig2 = w[I_TWO_SIG2]
        for i in range(n):
            e0 = w[_U(o + R_CX * st + i)] - xc0
            e1 = w[_U(o + R_CY * st + i)] - xc1
            e2 = w[_U(o + R_CZ * st + i)] - xc2
            r2 = ((0.0 + e0 * e0) + e1 * e1) + e2 * e2
            w[_U(otmp + i)] = _exp(-r2 / two_sig2) / (max(w[_U(odm + i)], 0.0) + eps_los)
        phi = _sum(w, otmp, n)  # eq. 22
        delta_los_min = _softmin_row(w, odm, n, kappa, otmp)  # eq. 23
        if w[I_SOFTBLK] != 0.0:
            sigma = max(0.0, eps_los - delta_los_min)  # eq. 24
        else:
            sigma = _blockage_exact(w, o, n, st, oscr, ax, ay, az, bx, by, bz, eps_los, w[I_GOLD])
    phi_bar = phi / (1.0 + phi)

    # eq. 1 (UAV), with cruise saturation
    mu_u = w[I_MU_U]
    fu0 = -mu_u * (ax - g0)
    fu1 = -mu_u * (ay - g1)
    fu2 = -mu_u * (az - g2)
    if w[I_CRUISE_U_ON] != 0.0:
        cr = w[I_CRUISE_U]
        nrm = math.sqrt(fu0 * fu0 + fu1 * fu1 + fu2 * fu2)
        if nrm > cr:
            sc = cr / nrm
            fu0 = fu0 * sc
            fu1 = fu1 * sc
            fu2 = fu2 * sc
    # eqs. 4-6
    s_f = t0 * (ax - bx) + t1 * (ay - by)
    sigma_f = max(0.0, -s_f)
    # SPEC §7 distance term
    r0 = ax - bx
    r1 = ay - by
    r2_ = az - bz
    dist = math.sqrt(r0 * r0 + r1 * r1 + r2_ * r2_)
    if dist == 0.0:  # distinct points closer than ~1e-162 m: fields.distance_term refuses them
        return _ST_DEGENERATE
    e_d = dist - w[I_DD]
    kd = (-w[I_KD] * e_d) / dist
    fu0 = (fu0 + sigma_f * t0) + kd * r0
    fu1 = (fu1 + sigma_f * t1) + kd * r1
    fu2 = (fu2 + sigma_f * 0.0) + kd * r2_
    # eq. 1 (UGV)
    mu_v = w[I_MU_V]
    fv0 = -mu_v * (bx - gv0)
    fv1 = -mu_v * (by - gv1)
    fv2 = -mu_v * (bz - gv2)
    if w[I_CRUISE_V_ON] != 0.0:
        cr = w[I_CRUISE_V]
        nrm = math.sqrt(fv0 * fv0 + fv1 * fv1 + fv2 * fv2)
        if nrm > cr:
            sc = cr / nrm
            fv0 = fv0 * sc
            fv1 = fv1 * sc
            fv2 = fv2 * sc
    # eqs. 25-29
    rho = 0.0
    if sigma > 0.0 and n > 0:
        dm = np.inf
        for i in range(n):
            dm = min(dm, w[odm + i])
        nk = -kappa
        for i in range(n):
            w[otmp + i] = _exp(nk * (w[odm + i] - dm))
        es = _sum(w, otmp, n)
        ob0 = 0.0
        ob1 = 0.0
        for i in range(n):
            p = w[otmp + i] / es
            ob0 += p * w[o + R_CX * st + i]
            ob1 += p * w[o + R_CY * st + i]
        nd0 = xc0 - ob0
        nd1 = xc1 - ob1
        den = math.hypot(nd0, nd1) + w[I_EPS_N]
        nh0 = nd0 / den
        nh1 = nd1 / den
        nh2 = 0.0 / den
        u0 = nh0 + 0.0
        u1 = nh1 + 0.0
        u2 = nh2 + 1.0
        sc = (mu_u * sigma) / math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        fu0 = fu0 + sc * u0
        fu1 = fu1 + sc * u1
        fu2 = fu2 + sc * u2
        rho = math.tanh(kappa * sigma)
        x2 = 2.0 * kappa * sigma
        keep = 0.0 if x2 > 700.0 else 2.0 / (1.0 + math.exp(x2))  # 1 - rho, fields.brake_keep
        fv0 = keep * fv0
        fv1 = keep * fv1
        fv2 = keep * fv2

    # eqs. 37-38: anchor interpolation
    oan = int(w[I_O_ANCH])
    ode = int(w[I_O_DES])
    eta = w[I_ETA]
    oe = od + ns * st
    amax = -np.inf
    for m in range(nm):
        dd_ = phi_bar - w[oan + m]
        am = (-eta * dd_) * dd_
        w[oe + m] = am
        amax = max(amax, am)
    for m in range(nm):
        w[oe + m] = _exp(w[oe + m] - amax)
    es = _sum(w, oe, nm)
    lam0 = 0.0
    lam1 = 0.0
    lam2 = 0.0
    lam3 = 0.0
    lam4 = 0.0
    for m in range(nm):
        p = w[oe + m] / es
        lam0 += p * w[ode + 5 * m]
        lam1 += p * w[ode + 5 * m + 1]
        lam2 += p * w[ode + 5 * m + 2]
        lam3 += p * w[ode + 5 * m + 3]
        lam4 += p * w[ode + 5 * m + 4]
    dl = w[I_DLAM]
    lam0 = max(lam0, dl)
    lam1 = max(lam1, dl)
    lam2 = max(lam2, dl)
    lam3 = max(lam3, dl)
    lam4 = max(lam4, dl)

    # eqs. 32-33: UAV basis, with hysteresis
    d_in = w[I_DIN]
    d_out = w[I_DOUT]
    e0 = g0 - ax
    e1 = g1 - ay
    e2 = g2 - az
    gn = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if gn > 1e-12:
        e0 = e0 / gn
        e1 = e1 / gn
        e2 = e2 / gn
    else:
        e0 = 1.0
        e1 = 0.0
        e2 = 0.0
    dn = math.sqrt(sx * sx + sy * sy + sz * sz)
    dh0 = sx / dn
    dh1 = sy / dn
    dh2 = sz / dn
    de = dh0 * e0 + dh1 * e1 + dh2 * e2
    p0 = dh0 - de * e0
    p1 = dh1 - de * e1
    p2 = dh2 - de * e2
    pn = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
    fb_u = pn <= d_out if w[I_FB_U] != 0.0 else pn < d_in
    if not fb_u:
        a0 = p0 / pn
        a1 = p1 / pn
        a2 = p2 / pn
    else:
        c0 = e1 * 1.0 - e2 * 0.0
        c1 = e2 * 0.0 - e0 * 1.0
        c2 = e0 * 0.0 - e1 * 0.0
        cn = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if cn > 1e-9:
            a0 = c0 / cn
            a1 = c1 / cn
            a2 = c2 / cn
        else:
            a0 = 1.0
            a1 = 0.0
            a2 = 0.0
    z0 = e1 * a2 - e2 * a1
    z1 = e2 * a0 - e0 * a2
    z2 = e0 * a1 - e1 * a0
    # UGV basis
    dp0 = dh0
    dp1 = dh1
    dpe = dp0 * t0 + dp1 * t1 + 0.0 * 0.0
    q0 = dp0 - dpe * t0
    q1 = dp1 - dpe * t1
    qn = math.hypot(q0, q1)
    fb_v = qn <= d_out if w[I_FB_V] != 0.0 else qn < d_in
    if not fb_v:
        b20 = q0 / qn
        b21 = q1 / qn
    else:
        b20 = -t1
        b21 = t0
    w[I_FB_U] = 1.0 if fb_u else 0.0
    w[I_FB_V] = 1.0 if fb_v else 0.0

    # eq. 31: M = E Λ Eᵀ, written into the diagnostics; eq. 30: v = M f
    dg = _D
    # UAV: columns (e, a, z) with eigenvalues (lam0, lam1, lam2)
    E = (e0, e1, e2)
    A = (a0, a1, a2)
    Z = (z0, z1, z2)
    for r in range(3):
        er = E[r] * lam0
        ar = A[r] * lam1
        zr = Z[r] * lam2
        for c in range(3):
            out[dg + _M_U + 3 * r + c] = (er * E[c] + ar * A[c]) + zr * Z[c]
    # UGV: columns (t, b2, ẑ) with eigenvalues (lam3, lam4, 1)
    T = (t0, t1, 0.0)
    B = (b20, b21, 0.0)
    ZZ = (0.0, 0.0, 1.0)
    for r in range(3):
        tr = T[r] * lam3
        br = B[r] * lam4
        zr = ZZ[r] * 1.0
        for c in range(3):
            out[dg + _M_V + 3 * r + c] = (tr * T[c] + br * B[c]) + zr * ZZ[c]
    mu = dg + _M_U
    vu0 = (out[mu] * fu0 + out[mu + 1] * fu1) + out[mu + 2] * fu2
    vu1 = (out[mu + 3] * fu0 + out[mu + 4] * fu1) + out[mu + 5] * fu2
    vu2 = (out[mu + 6] * fu0 + out[mu + 7] * fu1) + out[mu + 8] * fu2
    mv = dg + _M_V
    vv0 = (out[mv] * fv0 + out[mv + 1] * fv1) + out[mv + 2] * fv2
    vv1 = (out[mv + 3] * fv0 + out[mv + 4] * fv1) + out[mv + 5] * fv2
    vv2 = (out[mv + 6] * fv0 + out[mv + 7] * fv1) + out[mv + 8] * fv2

    # SPEC §7 obstacle modulation
    if w[I_AVOID] != 0.0:
        gs = w[I_GSCALE]
        tb = w[I_TBIAS]
        ta = w[I_TAPER]
        vu0, vu1, vu2 = _modulate(w, o, n, st, oscr, False, ax, ay, az, vu0, vu1, vu2, gs, tb, ta)
        vv0, vv1, vv2 = _modulate(w, o, n, st, oscr, True, bx, by, bz, vv0, vv1, vv2, gs, tb, ta)
    # output saturation
    nrm = math.sqrt(vu0 * vu0 + vu1 * vu1 + vu2 * vu2)
    vmax = w[I_VMAX_U]
    if nrm > vmax:
        sc = vmax / nrm
        vu0 = vu0 * sc
        vu1 = vu1 * sc
        vu2 = vu2 * sc
    nrm = math.sqrt(vv0 * vv0 + vv1 * vv1 + vv2 * vv2)
    vmax = w[I_VMAX_V]
    if nrm > vmax:
        sc = vmax / nrm
        vv0 = vv0 * sc
        vv1 = vv1 * sc
    out[0] = vu0
    out[1] = vu1
    out[2] = vu2
    out[3] = vv0
    out[4] = vv1
    out[5] = 0.0

    # eq. 43
    eu0 = ax - g0
    eu1 = ay - g1
    eu2 = az - g2
    ev0 = bx - gv0
    ev1 = by - gv1
    ev2 = bz - gv2
    lyap = 0.5 * (
        (
            ((eu0 * eu0 + eu1 * eu1) + eu2 * eu2)
            + ((ev0 * ev0 + ev1 * ev1) + ev2 * ev2)
            + w[I_KL] * (e_d * e_d)
        )
        + w[I_KO] * (sigma * sigma)
    )
    out[dg + PHI_LOS] = phi
    out[dg + PHI_BAR] = phi_bar
    out[dg + SIGMA_BLK] = sigma
    out[dg + SIGMA_F] = sigma_f
    out[dg + E_D] = e_d
    out[dg + LYAPUNOV] = lyap
    out[dg + DELTA_LOS_MIN] = delta_los_min
    out[dg + RHO] = rho
    out[dg + _EIG_U] = lam0
    out[dg + _EIG_U + 1] = lam1
    out[dg + _EIG_U + 2] = lam2
    out[dg + _EIG_V] = lam3
    out[dg + _EIG_V + 1] = lam4
    out[dg + _EIG_V + 2] = 1.0
    out[dg + _GOAL_U] = g0
    out[dg + _GOAL_U + 1] = g1
    out[dg + _GOAL_U + 2] = g2
    out[dg + FALLBACK_U] = 1.0 if fb_u else 0.0
    out[dg + FALLBACK_V] = 1.0 if fb_v else 0.0
    out[dg + COMPUTE_TIME] = 0.0
    return _ST_OK


# --- the Python side ------------------------------------------------------------------------
_ARR = types.float64[::1]
_SIG = types.int64(_ARR, _ARR, _ARR, _ARR)
_READY = False


def _kernel_fn():
    """The step kernel, compiled (or loaded from numba's on-disk cache) on first use.

    Compilation of other signatures is then disabled, so an argument that is not a writable
    C-contiguous float64 vector raises ``TypeError`` at dispatch (caught by :meth:`StepKernel.step`,
    which converts and retries) instead of silently compiling a new specialisation.
    """
    global _READY
    if not _READY:
        _step.compile(_SIG)
        _step.disable_compile()
        _READY = True
    return _step


class StepKernel:
    """One controller's compiled step: constants, scratch and hysteresis state in one buffer."""

    __slots__ = ("_fn", "_reference_args", "_w", "n_obstacles", "n_samples")

    def __init__(self, work: np.ndarray, n_obstacles: int, n_samples: int, reference_args: tuple):
        self._w = work
        self._fn = _kernel_fn()
        self._reference_args = reference_args  # (goal_u, goal_v, obstacles, config, designs)
        self.n_obstacles = n_obstacles
        self.n_samples = n_samples

    def step(self, x_u, x_v) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(v_u (3,), v_v (3,), diagnostics (N_DIAG,))``, new arrays (views of one new buffer).

        ``x_v`` is projected to z = 0; raises ``ValueError`` as the numpy backend does.
        """
        out = np.empty(N_OUT)
        try:
            status = self._fn(x_u, x_v, self._w, out)
        except TypeError:  # not float64 C-contiguous writable vectors: convert (copy) and retry
            x_u = np.array(x_u, dtype=float)
            x_v = np.array(x_v, dtype=float)
            if x_u.shape != (3,) or x_v.shape != (3,):
                self._raise_bad_input(x_u, x_v)
            status = self._fn(x_u, x_v, self._w, out)
        if status:
            self._raise_bad_input(x_u, x_v)
        return out[:3], out[3:6], out[_D:]

    def _raise_bad_input(self, x_u, x_v) -> None:
        """Raise the reference's ``ValueError`` for input the kernel refused (slow path only)."""
        x_u = np.asarray(x_u, dtype=float)
        x_v = np.asarray(x_v, dtype=float)
        check_positions(x_u, np.array([x_v[0], x_v[1], 0.0]) if x_v.shape == (3,) else x_v)
        step_reference(x_u, x_v, *self._reference_args, (False, False))
        raise AssertionError(f"kernel refused x_u={x_u.tolist()}, x_v={x_v.tolist()}")

    def reset(self) -> None:
        """Both bases back in their primary branch (hysteresis state ``(False, False)``)."""
        self._w[I_FB_U] = 0.0
        self._w[I_FB_V] = 0.0

    @property
    def fallback(self) -> tuple[bool, bool]:
        """The hysteresis state carried to the next step: ``(fallback_u, fallback_v)``."""
        return bool(self._w[I_FB_U]), bool(self._w[I_FB_V])


def make_step(
    config: ControllerConfig,
    obstacles: Cylinders,
    goal_u: np.ndarray,
    goal_v: np.ndarray,
    designs: np.ndarray,
) -> StepKernel:
    """Pack ``config``, the obstacles, both goals and the ``(M, 5)`` anchor designs for the kernel."""
    cfg = config
    anchors = np.asarray(cfg.anchors, dtype=float)
    des = np.asarray(designs, dtype=float)
    if des.shape != (len(anchors), 5) or not np.all(np.isfinite(des)):
        raise ValueError(
            f"designs: expected {len(anchors)} x 5 finite values (one row per anchor), "
            f"got shape {des.shape}"
        )
    g_u = np.asarray(goal_u, dtype=float).reshape(3)
    g_v = np.asarray(goal_v, dtype=float).reshape(3)
    n, ns, nm = len(obstacles), cfg.n_samples, len(anchors)
    st = -(-n // 8) * 8  # rows padded so the sample loops run in whole vectors
    o_anch = N_HEADER
    o_des = o_anch + nm
    o_samp = o_des + 5 * nm
    o_obs = o_samp + ns
    o_scr = o_obs + N_OBS_ROWS * st
    size = o_scr + N_SCR_ROWS * st + ns * st + nm
    w = np.zeros(size)
    head = {
        I_N: n,
        I_ST: st,
        I_S: ns,
        I_M: nm,
        I_PRINTED: cfg.clearance == "printed",
        I_CENTROID: cfg.reference == "centroid",
        I_SOFTBLK: cfg.blockage == "softmin",
        I_INDEP: cfg.uav_goal == "independent",
        I_AVOID: bool(cfg.avoidance),
        I_CRUISE_U_ON: cfg.cruise_u is not None,
        I_CRUISE_U: 0.0 if cfg.cruise_u is None else cfg.cruise_u,
        I_CRUISE_V_ON: cfg.cruise_v is not None,
        I_CRUISE_V: 0.0 if cfg.cruise_v is None else cfg.cruise_v,
        I_MU_U: cfg.mu_u,
        I_MU_V: cfg.mu_v,
        I_VMAX_U: cfg.v_max_u,
        I_VMAX_V: cfg.v_max_v,
        I_KAPPA: cfg.kappa,
        I_KAPPA_C: cfg.kappa_c,
        I_EPS_C: cfg.eps_c,
        I_EPS_LOS: cfg.eps_los,
        I_TWO_SIG2: 2.0 * cfg.sigma_c**2,
        I_EPS_N: cfg.eps_n,
        I_ETA: cfg.eta,
        I_DLAM: cfg.delta_lambda,
        I_DIN: cfg.delta_in,
        I_DOUT: cfg.delta_out,
        I_DD: cfg.d_d,
        I_ALT: cfg.altitude,
        I_AHEAD: np.sqrt(max(cfg.d_d * cfg.d_d - cfg.altitude * cfg.altitude, 0.0)),
        I_HR: cfg.handover_radius,
        I_KD: cfg.k_d,
        I_GSCALE: cfg.gamma_scale,
        I_TBIAS: cfg.tangent_bias,
        I_TAPER: cfg.away_taper,
        I_KL: cfg.k_l,
        I_KO: cfg.k_o,
        I_GOLD: (np.sqrt(5.0) - 1.0) / 2.0,
        I_GU0: g_u[0],
        I_GU1: g_u[1],
        I_GU2: g_u[2],
        I_GV0: g_v[0],
        I_GV1: g_v[1],
        I_GV2: g_v[2],
        I_MAXCZ: obstacles.centers[:, 2].max() if n else 0.0,
        I_FB_U: 0.0,
        I_FB_V: 0.0,
        I_O_ANCH: o_anch,
        I_O_DES: o_des,
        I_O_SAMP: o_samp,
        I_O_OBS: o_obs,
        I_O_SCR: o_scr,
    }
    assert len(head) == N_HEADER
    for k, v in head.items():
        w[k] = float(v)
    w[o_anch : o_anch + nm] = anchors
    w[o_des : o_des + 5 * nm] = des.ravel()
    w[o_samp : o_samp + ns] = np.linspace(0.0, 1.0, ns)  # as geometry.segment_samples
    rows = w[o_obs:o_scr].reshape(N_OBS_ROWS, st)
    # padding lanes: a unit cylinder far away (computed in the vector loops, never read)
    rows[R_CX, n:] = rows[R_CY, n:] = 1e6
    rows[R_TOP, n:] = rows[R_RB, n:] = rows[R_RBE, n:] = 1.0
    rows[R_CX, :n] = obstacles.centers[:, 0]
    rows[R_CY, :n] = obstacles.centers[:, 1]
    rows[R_CZ, :n] = obstacles.centers[:, 2]
    rows[R_TOP, :n] = obstacles.tops
    rows[R_RB, :n] = obstacles.radii + cfg.buffer
    rows[R_RBE, :n] = obstacles.radii + (cfg.buffer + cfg.eps_los)
    perm = np.argsort(obstacles.tops, kind="stable")
    for r_p, r in ((R_PCX, R_CX), (R_PCY, R_CY), (R_PCZ, R_CZ), (R_PTOP, R_TOP), (R_PRB, R_RB)):
        rows[r_p] = rows[r]
        rows[r_p, :n] = rows[r, perm]
    rows[R_PERM, :n] = perm
    return StepKernel(w, n, ns, (g_u, g_v, obstacles, cfg, des))


@numba.njit(cache=True)
def nearest_rows(table, x, planar, out):
    """The ``k = len(out)`` cylinders nearest to ``x`` into ``out (k, 5)``, rows
    ``[dx, dy, dz_base, R, H]`` relative to ``x``, zero rows as padding.

    "Nearest" by :func:`mjlos.geometry.signed_distance` (UAV) or by
    :func:`mjlos.geometry.planar_signed_distance` (``planar``, the rover); ties keep index order.
    """
    n = table.shape[0]
    d = np.empty(n)
    for i in range(n):
        d_r = math.sqrt((table[i, 0] - x[0]) ** 2 + (table[i, 1] - x[1]) ** 2) - table[i, 3]
        if planar:
            d[i] = d_r if table[i, 2] <= 0.0 else np.inf
        else:
            d_z = max(table[i, 2] - x[2], x[2] - (table[i, 2] + table[i, 4]))
            d[i] = math.hypot(max(d_r, 0.0), max(d_z, 0.0)) + min(max(d_r, d_z), 0.0)
    order = np.argsort(d, kind="mergesort")
    out[:] = 0.0
    for j in range(min(out.shape[0], n)):
        i = order[j]
        for c in range(3):
            out[j, c] = table[i, c] - x[c]
        out[j, 3] = table[i, 3]
        out[j, 4] = table[i, 4]
