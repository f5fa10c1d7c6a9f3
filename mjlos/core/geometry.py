"""Vertical finite cylinders and the exact geometry the LOS metric is built on (spec §1, §3).

Each formula is one small compiled function of one point (or segment) and one cylinder; the
batch functions below (``signed_distance(points, cylinders)`` and so on) are loops over them,
for analysis, metrics and tests. The compiled code reads cylinders from a *table*: a C-contiguous
``(5, N)`` float64 array whose rows are :data:`CX`, :data:`CY` (axis), :data:`Z0`, :data:`Z1`
(base and top height) and :data:`R` (true radius); an inflation (buffer, vehicle radius) is an
argument, added to ``R``. Lengths in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjlos.core.jit import exp_fast, njit
from mjlos.errors import InputError

__all__ = [
    "CX",
    "CY",
    "Z0",
    "Z1",
    "Cylinders",
    "R",
    "check_outside",
    "nearest_rows",
    "planar_signed_distance",
    "printed_clearance",
    "segment_clearance",
    "segment_intersects",
    "segment_samples",
    "signed_distance",
    "signed_distance_gradient",
    "softmax_neg",
    "softmin",
]

CX, CY, Z0, Z1, R = 0, 1, 2, 3, 4  # rows of a cylinder table


# --- the value type ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Cylinders:
    """N vertical cylinders: base centres ``(N, 3)``, radii ``(N,)``, heights ``(N,)`` (spec §1).

    The axial interval of cylinder ``i`` is ``[z_i, z_i + H_i]``; ``z_i > 0`` is an elevated
    occluder. Arrays are copied and made read-only, so a value never changes under you.
    """

    centers: np.ndarray
    radii: np.ndarray
    heights: np.ndarray

    def __post_init__(self) -> None:
        try:
            c = np.array(self.centers, dtype=float)
            r = np.array(self.radii, dtype=float).reshape(-1)
            h = np.array(self.heights, dtype=float).reshape(-1)
        except (TypeError, ValueError) as e:
            raise InputError(f"Cylinders: expected numeric arrays ({e})") from None
        if c.size == 0:
            c = np.zeros((0, 3))
        if c.ndim != 2 or c.shape[1] != 3:
            raise InputError(f"Cylinders.centers: expected shape (N, 3), got {c.shape}")
        n = c.shape[0]
        for name, a in (("radii", r), ("heights", h)):
            if a.shape != (n,):
                raise InputError(
                    f"Cylinders.{name}: expected shape ({n},) to match centers, got {a.shape}"
                )
        for name, a in (("centers", c), ("radii", r), ("heights", h)):
            bad = ~np.isfinite(a)
            if bad.any():
                idx = tuple(int(i) for i in np.argwhere(bad)[0])
                raise InputError(f"Cylinders.{name}: must be finite, got {a[idx]} at index {idx}")
        for name, a in (("radii", r), ("heights", h)):
            if (a <= 0).any():
                i = int(np.argmax(a <= 0))
                raise InputError(f"Cylinders.{name}: must be > 0, got {a[i]} at index {i}")
        for name, a in (("centers", c), ("radii", r), ("heights", h)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @classmethod
    def empty(cls) -> Cylinders:
        return cls(np.zeros((0, 3)), np.zeros(0), np.zeros(0))

    @classmethod
    def from_array(cls, table: np.ndarray) -> Cylinders:
        """From rows ``[x, y, z_base, R, H]``, shape (N, 5)."""
        t = np.asarray(table, dtype=float).reshape(-1, 5)
        return cls(t[:, :3], t[:, 3], t[:, 4])

    def as_array(self) -> np.ndarray:
        """Rows ``[x, y, z_base, R, H]``, shape (N, 5)."""
        return np.column_stack([self.centers, self.radii, self.heights]).reshape(-1, 5)

    def table(self) -> np.ndarray:
        """The compiled code's ``(5, N)`` table: rows CX, CY, Z0, Z1, R (a new array)."""
        c = self.centers
        return np.ascontiguousarray(np.vstack([c[:, 0], c[:, 1], c[:, 2], self.tops, self.radii]))

    def __len__(self) -> int:
        return self.centers.shape[0]

    @property
    def tops(self) -> np.ndarray:
        return self.centers[:, 2] + self.heights


# --- one point, one cylinder --------------------------------------------------------------------
@njit
def xy_gap(px: float, py: float, cx: float, cy: float, radius: float) -> float:
    """``d_r = ‖P(p − o)‖ − R̃``: horizontal distance to the axis less the radius (eqs. 9, 11)."""
    dx = px - cx
    dy = py - cy
    return math.sqrt(dx * dx + dy * dy) - radius


@njit
def radial_gap(px: float, py: float, tab, i: int, inflate: float) -> float:
    """:func:`xy_gap` to cylinder ``i`` of the table, its radius grown by ``inflate``."""
    return xy_gap(px, py, tab[CX, i], tab[CY, i], tab[R, i] + inflate)


@njit
def axial_gap(pz: float, tab, i: int) -> float:
    """Signed ``d_z = max(z_i − p_z, p_z − (z_i + H_i))``, negative inside the slab (spec §3).

    A cylinder standing on the ground (base ``z_i <= 0``) has no bottom face: the ground is the
    floor, so its gap is ``p_z − (z_i + H_i)`` alone. Above the ground this changes only depths
    inside it: a rover standing in a cylinder is as deep in it as its horizontal gap says.
    """
    if tab[Z0, i] <= 0.0:
        return pz - tab[Z1, i]
    return max(tab[Z0, i] - pz, pz - tab[Z1, i])


@njit
def sdf_from_gaps(d_r: float, d_z: float) -> float:
    """Exact signed distance to a finite cylinder from its gaps (spec §3):
    ``‖(max(d_r, 0), max(d_z, 0))‖ + min(max(d_r, d_z), 0)``."""
    a = max(d_r, 0.0)
    b = max(d_z, 0.0)
    return math.sqrt(a * a + b * b) + min(max(d_r, d_z), 0.0)


@njit
def printed_from_gaps(d_r: float, d_z: float) -> float:
    """The paper's clearance as printed, ``sqrt(Δ_r² + max(d_z, 0)²)`` (eqs. 11–12): never
    negative, so a point inside a cylinder reads as clear (the defect spec §3 describes)."""
    b = max(d_z, 0.0)
    return math.sqrt(d_r * d_r + b * b)


@njit
def cylinder_sdf(p, tab, i: int, inflate: float) -> float:
    """Signed distance from ``p`` to cylinder ``i`` of radius ``R_i + inflate`` (negative inside)."""
    return sdf_from_gaps(radial_gap(p[0], p[1], tab, i, inflate), axial_gap(p[2], tab, i))


@njit
def cylinder_planar_sdf(p, tab, i: int, inflate: float, top: float = 0.0) -> float:
    """The rover's view: signed horizontal distance to a cylinder whose base is below the rover's
    ``top`` (its height, and a margin; ``top = 0``: ground-standing cylinders only); a cylinder
    based higher, which the rover drives under, reads ``+inf``."""
    if tab[Z0, i] > top:
        return math.inf
    return radial_gap(p[0], p[1], tab, i, inflate)


@njit
def horizontal_normal(p, tab, i: int):
    """Horizontal outward unit normal of the side of cylinder ``i`` at ``p`` (``+x`` on the axis)."""
    dx = p[0] - tab[CX, i]
    dy = p[1] - tab[CY, i]
    rho = math.sqrt(dx * dx + dy * dy)
    if rho <= 1e-12:
        return (1.0, 0.0, 0.0)
    return (dx / rho, dy / rho, 0.0)


@njit
def cylinder_normal(p, tab, i: int, inflate: float):
    """Unit outward normal ``∇sdf`` of cylinder ``i`` at ``p`` (``+x`` radially on the axis)."""
    nx, ny, _ = horizontal_normal(p, tab, i)
    d_r = radial_gap(p[0], p[1], tab, i, inflate)
    above = p[2] - tab[Z1, i]
    d_z = axial_gap(p[2], tab, i)
    sz = 1.0 if d_z == above else -1.0
    a = max(d_r, 0.0)
    b = max(d_z, 0.0)
    if a > 0.0 or b > 0.0:
        n = math.hypot(a, b)  # no underflow for tiny gaps
        gr, gz = a / n, b / n
    elif d_r >= d_z:
        gr, gz = 1.0, 0.0
    else:
        gr, gz = 0.0, 1.0
    return (gr * nx, gr * ny, gz * sz)


# --- one segment, one cylinder ------------------------------------------------------------------
@njit
def slab_interval(a, b, tab, i: int, pad: float):
    """Parameter interval ``[s0, s1]`` of the segment ``a + s (b − a)`` inside the slab
    ``[z_i − pad, z_i + H_i + pad]`` (unbounded below for a ground-standing cylinder, as in
    :func:`axial_gap`); empty when ``s0 > s1``."""
    lo = -math.inf if tab[Z0, i] <= 0.0 else tab[Z0, i] - pad
    hi = tab[Z1, i] + pad
    dz = b[2] - a[2]
    if abs(dz) < 1e-15:
        inside = lo <= a[2] <= hi
        return (0.0, 1.0) if inside else (1.0, 0.0)
    t_lo = (lo - a[2]) / dz
    t_hi = (hi - a[2]) / dz
    return max(min(t_lo, t_hi), 0.0), min(max(t_lo, t_hi), 1.0)


@njit
def segment_xy_clearance(a, b, tab, i: int, pad: float) -> float:
    """Horizontal clearance of the segment ``[a, b]`` from cylinder ``i`` within its slab grown
    by ``pad`` at both ends: the distance from the axis to the clipped piece less the radius
    (negative: the piece passes inside); ``+inf`` when the segment misses the slab."""
    s0, s1 = slab_interval(a, b, tab, i, pad)
    if s0 > s1:
        return math.inf
    dx = b[0] - a[0]
    dy = b[1] - a[1]
    wx = tab[CX, i] - a[0]
    wy = tab[CY, i] - a[1]
    dd = dx * dx + dy * dy
    s = (wx * dx + wy * dy) / dd if dd > 0.0 else 0.0
    s = min(max(s, s0), s1)
    return xy_gap(a[0] + s * dx, a[1] + s * dy, tab[CX, i], tab[CY, i], tab[R, i])


@njit
def segment_meets(a, b, tab, i: int, inflate: float, pad: float) -> bool:
    """Exact test: does the closed segment ``[a, b]`` meet cylinder ``i`` (radius ``R_i + inflate``,
    slab grown by ``pad`` at both ends)? Clip the segment to the slab, then compare the horizontal
    distance from the axis to the clipped piece with the radius."""
    return segment_xy_clearance(a, b, tab, i, pad) <= inflate


_GOLD = (math.sqrt(5.0) - 1.0) / 2.0


@njit
def segment_min_sdf(a, b, tab, i: int, inflate: float, iters: int = 200) -> float:
    """Exact minimum of the signed distance to cylinder ``i`` along the segment ``[a, b]``
    (:func:`segment_argmin_sdf`); negative values are penetration depths."""
    return segment_argmin_sdf(a, b, tab, i, inflate, iters)[0]


@njit(inline="always")
def segment_argmin_sdf(a, b, tab, i: int, inflate: float, iters: int = 200):
    """``(d, s)``: the exact minimum ``d`` of the signed distance to cylinder ``i`` along the
    segment ``a + s (b − a)``, ``s ∈ [0, 1]``, and where it is.

    The signed distance of a convex set is convex, so its restriction to the segment is too, and
    golden-section search converges to the minimum (to ~1e-13 of the parameter); the end points
    are compared as well. Negative values are penetration depths.
    """
    sx, sy, sz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    lo, hi = 0.0, 1.0
    x1 = hi - _GOLD * (hi - lo)
    x2 = lo + _GOLD * (hi - lo)
    f1 = cylinder_sdf((a[0] + x1 * sx, a[1] + x1 * sy, a[2] + x1 * sz), tab, i, inflate)
    f2 = cylinder_sdf((a[0] + x2 * sx, a[1] + x2 * sy, a[2] + x2 * sz), tab, i, inflate)
    for _ in range(iters):
        if hi - lo < 1e-13:
            break
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - _GOLD * (hi - lo)
            f1 = cylinder_sdf((a[0] + x1 * sx, a[1] + x1 * sy, a[2] + x1 * sz), tab, i, inflate)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + _GOLD * (hi - lo)
            f2 = cylinder_sdf((a[0] + x2 * sx, a[1] + x2 * sy, a[2] + x2 * sz), tab, i, inflate)
    d, s = (f1, x1) if f1 <= f2 else (f2, x2)
    fa, fb = cylinder_sdf(a, tab, i, inflate), cylinder_sdf(b, tab, i, inflate)
    if fa < d:
        d, s = fa, 0.0
    if fb < d:
        d, s = fb, 1.0
    return d, s


# --- reductions ---------------------------------------------------------------------------------
@njit
def softmin_of(values, kappa: float) -> float:
    """``softmin_κ(a) = −(1/κ) log Σ exp(−κ a_j)``, stably (eq. 14); ``+inf`` for no values.

    Lies in ``[min − log n/κ, min]``.
    """
    n = values.shape[0]
    if n == 0:
        return math.inf
    m = math.inf
    for j in range(n):
        m = min(m, values[j])
    if m == math.inf:
        return math.inf
    acc = 0.0
    for j in range(n):
        acc += exp_fast(-kappa * (values[j] - m))
    return m - math.log(acc) / kappa


@njit
def softmax_neg_into(values, kappa: float, out) -> None:
    """``out = softmax(−κ a)`` (eq. 25), stably."""
    n = values.shape[0]
    m = math.inf
    for j in range(n):
        m = min(m, values[j])
    acc = 0.0
    for j in range(n):
        out[j] = exp_fast(-kappa * (values[j] - m))
        acc += out[j]
    for j in range(n):
        out[j] /= acc


# --- batches: loops over the scalar functions ----------------------------------------------------
@njit
def _point_table(points, tab, inflate: float, kind: int, top: float, out) -> None:
    for k in range(points.shape[0]):
        p = (points[k, 0], points[k, 1], points[k, 2])
        for i in range(tab.shape[1]):
            if kind == 0:
                out[k, i] = cylinder_sdf(p, tab, i, inflate)
            elif kind == 1:
                out[k, i] = cylinder_planar_sdf(p, tab, i, inflate, top)
            else:
                d_r = radial_gap(p[0], p[1], tab, i, inflate)
                out[k, i] = printed_from_gaps(d_r, axial_gap(p[2], tab, i))


@njit
def _point_normals(points, tab, inflate: float, out) -> None:
    for k in range(points.shape[0]):
        p = (points[k, 0], points[k, 1], points[k, 2])
        for i in range(tab.shape[1]):
            out[k, i, 0], out[k, i, 1], out[k, i, 2] = cylinder_normal(p, tab, i, inflate)


@njit
def _segments_meet(a, b, tab, inflate: float, pad: float, out) -> None:
    for k in range(a.shape[0]):
        pa = (a[k, 0], a[k, 1], a[k, 2])
        pb = (b[k, 0], b[k, 1], b[k, 2])
        for i in range(tab.shape[1]):
            out[k, i] = segment_meets(pa, pb, tab, i, inflate, pad)


@njit
def _segment_min_sdf_all(a, b, tab, inflate: float, iters: int, out) -> None:
    pa = (a[0], a[1], a[2])
    pb = (b[0], b[1], b[2])
    for i in range(tab.shape[1]):
        out[i] = segment_min_sdf(pa, pb, tab, i, inflate, iters)


def _points(points: np.ndarray, name: str = "points") -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.shape[-1:] != (3,):
        raise InputError(f"{name}: expected shape (..., 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{name}: must be finite, got {p.tolist()}")
    return p


def _per_point(points, cyl: Cylinders, inflate: float, kind: int, top: float = 0.0) -> np.ndarray:
    p = _points(points)
    flat = np.ascontiguousarray(p.reshape(-1, 3))
    out = np.empty((flat.shape[0], len(cyl)))
    _point_table(flat, cyl.table(), float(inflate), kind, float(top), out)
    return out.reshape(p.shape[:-1] + (len(cyl),))


def signed_distance(points: np.ndarray, cyl: Cylinders, buffer: float = 0.0) -> np.ndarray:
    """Exact signed distance to cylinders of radius ``R + buffer``, ``(..., 3) -> (..., N)`` m."""
    return _per_point(points, cyl, buffer, 0)


def planar_signed_distance(
    points: np.ndarray, cyl: Cylinders, buffer: float = 0.0, top: float = 0.0
) -> np.ndarray:
    """The rover's signed horizontal distance, ``(..., 3) -> (..., N)``; cylinders based above
    ``top`` (the rover's height; 0: every elevated one) read ``+inf``."""
    return _per_point(points, cyl, buffer, 1, top)


def printed_clearance(points: np.ndarray, cyl: Cylinders, buffer: float = 0.0) -> np.ndarray:
    """The paper's clearance as printed (eqs. 11–12), ``(..., 3) -> (..., N)``, never negative."""
    return _per_point(points, cyl, buffer, 2)


def signed_distance_gradient(points: np.ndarray, cyl: Cylinders, buffer: float = 0.0) -> np.ndarray:
    """Unit outward normal ``∇sdf``, ``(..., 3) -> (..., N, 3)`` (``+x`` radially on the axis)."""
    p = _points(points)
    flat = np.ascontiguousarray(p.reshape(-1, 3))
    out = np.empty((flat.shape[0], len(cyl), 3))
    _point_normals(flat, cyl.table(), float(buffer), out)
    return out.reshape(p.shape[:-1] + (len(cyl), 3))


def check_outside(
    name: str, p: np.ndarray, cyl: Cylinders, buffer: float, planar: bool, top: float = 0.0
) -> None:
    """Raise :class:`InputError` naming ``name`` if ``p`` lies inside a cylinder grown by ``buffer``.

    ``planar`` judges a rover position by its horizontal distance to the cylinders based below
    ``top`` (its height).
    """
    if len(cyl) == 0:
        return
    d = planar_signed_distance(p, cyl, buffer, top) if planar else signed_distance(p, cyl, buffer)
    if np.min(d) <= 0.0:
        i = int(np.argmin(d))
        raise InputError(
            f"{name}: {np.asarray(p).tolist()} lies inside obstacle {i} (centre "
            f"{cyl.centers[i].tolist()}, radius {cyl.radii[i]} + margin {buffer})"
        )


def segment_samples(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """``p_ℓ = a + s_ℓ (b − a)``, ``s_ℓ = (ℓ − 1)/(S − 1)``, ℓ = 1..S (eq. 10). ``-> (S, 3)``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise InputError(f"n_samples: expected an integer >= 2, got {n!r}")
    s = np.linspace(0.0, 1.0, n)[:, None]
    return (1.0 - s) * np.asarray(a, dtype=float) + s * np.asarray(b, dtype=float)


def segment_intersects(
    a: np.ndarray, b: np.ndarray, cyl: Cylinders, buffer: float = 0.0, height_pad: float = 0.0
) -> np.ndarray:
    """Exact test per segment and cylinder, ``a, b (..., 3) -> (..., N) bool``
    (see :func:`segment_meets`; radius ``R + buffer``, slab grown by ``height_pad``)."""
    a, b = np.broadcast_arrays(_points(a, "a"), _points(b, "b"))
    fa = np.ascontiguousarray(a.reshape(-1, 3))
    fb = np.ascontiguousarray(b.reshape(-1, 3))
    out = np.empty((fa.shape[0], len(cyl)), dtype=bool)
    _segments_meet(fa, fb, cyl.table(), float(buffer), float(height_pad), out)
    return out.reshape(a.shape[:-1] + (len(cyl),))


def segment_clearance(
    a: np.ndarray,
    b: np.ndarray,
    cyl: Cylinders,
    buffer: float = 0.0,
    iters: int = 200,
    interior: bool = False,
) -> np.ndarray:
    """Exact minimum signed distance along the segment ``[a, b]`` to each cylinder, ``(N,)`` m.

    ``interior=True`` subtracts the deeper endpoint's own penetration, ``min(sdf(a), sdf(b), 0)``.
    """
    a = _points(a, "a").reshape(3)
    b = _points(b, "b").reshape(3)
    out = np.empty(len(cyl))
    _segment_min_sdf_all(a, b, cyl.table(), float(buffer), int(iters), out)
    if interior and len(cyl):
        ends = signed_distance(np.stack([a, b]), cyl, buffer).min(axis=0)
        out -= np.minimum(ends, 0.0)
    return out


@njit
def _softmin_rows(a, kappa: float, out) -> None:
    for k in range(a.shape[0]):
        out[k] = softmin_of(a[k], kappa)


def softmin(values: np.ndarray, kappa: float, axis: int = -1) -> np.ndarray:
    """``−(1/κ) log Σ exp(−κ a_j)`` along ``axis`` (eq. 14), stably; ``+inf`` over nothing."""
    a = np.moveaxis(np.asarray(values, dtype=float), axis, -1)
    if a.shape[-1] == 0:
        return np.full(a.shape[:-1], np.inf)[()]
    flat = np.ascontiguousarray(a.reshape(-1, a.shape[-1]))
    out = np.empty(flat.shape[0])
    _softmin_rows(flat, float(kappa), out)
    return out.reshape(a.shape[:-1])[()]


def softmax_neg(values: np.ndarray, kappa: float) -> np.ndarray:
    """``softmax(−κ a)`` over the last axis (eq. 25), stably."""
    a = np.asarray(values, dtype=float)
    flat = np.ascontiguousarray(a.reshape(-1, a.shape[-1]))
    out = np.empty_like(flat)
    for k in range(flat.shape[0]):
        softmax_neg_into(flat[k], float(kappa), out[k])
    return out.reshape(a.shape)


@njit
def nearest_rows(tab, x, planar: bool, out) -> None:
    """The ``k = len(out)`` cylinders nearest to ``x`` into ``out (k, 5)``: rows
    ``[dx, dy, dz_base, R, H]`` relative to ``x``, zero rows as padding. "Nearest" by the signed
    distance (UAV) or the horizontal one (``planar``, the rover); ties keep index order."""
    n = tab.shape[1]
    d = np.empty(n)
    p = (x[0], x[1], x[2])
    for i in range(n):
        d[i] = cylinder_planar_sdf(p, tab, i, 0.0) if planar else cylinder_sdf(p, tab, i, 0.0)
    order = np.argsort(d, kind="mergesort")
    out[:] = 0.0
    for j in range(min(out.shape[0], n)):
        i = order[j]
        out[j, 0] = tab[CX, i] - x[0]
        out[j, 1] = tab[CY, i] - x[1]
        out[j, 2] = tab[Z0, i] - x[2]
        out[j, 3] = tab[R, i]
        out[j, 4] = tab[Z1, i] - tab[Z0, i]
