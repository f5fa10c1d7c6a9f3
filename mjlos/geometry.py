"""Vertical finite cylinders and the exact geometry the LOS metric is built on (SPEC §1, §3).

Pure numpy, vectorised over points and obstacles. Shapes in the docstrings: ``S`` points,
``N`` obstacles. Lengths in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "Cylinders",
    "check_outside",
    "horizontal_normals",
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


def _as_points(points: np.ndarray, name: str = "points") -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.shape[-1:] != (3,):
        raise ValueError(f"{name}: expected shape (..., 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name}: must be finite, got {p.tolist()}")
    return p


@dataclass(frozen=True, eq=False)
class Cylinders:
    """N vertical cylinders: base centres ``(N, 3)``, radii ``(N,)``, heights ``(N,)`` (SPEC §1).

    The axial interval of cylinder ``i`` is ``[z_i, z_i + H_i]``; ``z_i > 0`` is an elevated
    occluder. Arrays are copied and made read-only, so a value never changes under you.
    """

    centers: np.ndarray
    radii: np.ndarray
    heights: np.ndarray

    def __post_init__(self) -> None:
        c = np.array(self.centers, dtype=float)
        if c.size == 0:
            c = np.zeros((0, 3))
        r = np.array(self.radii, dtype=float).reshape(-1).copy()
        h = np.array(self.heights, dtype=float).reshape(-1).copy()
        if c.ndim != 2 or c.shape[1] != 3:
            raise ValueError(f"Cylinders.centers: expected shape (N, 3), got {c.shape}")
        n = c.shape[0]
        for name, a in (("radii", r), ("heights", h)):
            if a.shape != (n,):
                raise ValueError(
                    f"Cylinders.{name}: expected shape ({n},) to match centers, got {a.shape}"
                )
        for name, a in (("centers", c), ("radii", r), ("heights", h)):
            bad = ~np.isfinite(a)
            if bad.any():
                idx = np.argwhere(bad)[0]
                raise ValueError(
                    f"Cylinders.{name}: must be finite, got {a[tuple(idx)]} at index {tuple(int(i) for i in idx)}"
                )
        for name, a in (("radii", r), ("heights", h)):
            if (a <= 0).any():
                i = int(np.argmax(a <= 0))
                raise ValueError(f"Cylinders.{name}: must be > 0, got {a[i]} at index {i}")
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

    def __len__(self) -> int:
        return self.centers.shape[0]

    @property
    def tops(self) -> np.ndarray:
        return self.centers[:, 2] + self.heights


def _gaps(p: np.ndarray, centers: np.ndarray, tops: np.ndarray, radii: np.ndarray):
    """Radial and axial gaps ``d_r = ‖P(p − o)‖ − R``, ``d_z = max(z − p_z, p_z − top)``, broadcast."""
    d_r = np.hypot(p[..., 0] - centers[..., 0], p[..., 1] - centers[..., 1]) - radii
    d_z = np.maximum(centers[..., 2] - p[..., 2], p[..., 2] - tops)
    return d_r, d_z


def _sdf(d_r: np.ndarray, d_z: np.ndarray) -> np.ndarray:
    return np.hypot(np.maximum(d_r, 0.0), np.maximum(d_z, 0.0)) + np.minimum(
        np.maximum(d_r, d_z), 0.0
    )


def signed_distance(points: np.ndarray, cyl: Cylinders, buffer: float = 0.0) -> np.ndarray:
    """Exact signed distance from points to finite cylinders of radius ``R + buffer``.

    ``points (..., 3) -> (..., N)`` m; negative inside. SPEC §3 (replaces eqs. 11–12):
    ``d_r = ‖P(p − o)‖ − R̃``, ``d_z = max(z_i − p_z, p_z − z_i − H_i)``,
    ``sdf = ‖(max(d_r, 0), max(d_z, 0))‖ + min(max(d_r, d_z), 0)``.
    """
    p = np.asarray(points, dtype=float)[..., None, :]
    return _sdf(*_gaps(p, cyl.centers, cyl.tops, cyl.radii + buffer))


def planar_signed_distance(points: np.ndarray, cyl: Cylinders, buffer: float = 0.0) -> np.ndarray:
    """The rover's view: signed horizontal distance to ground-standing cylinders, ``(..., N)`` m.

    The rover moves on z = 0; a cylinder obstructs it only if its base is at or below the ground
    (``z_i <= 0``). Elevated occluders (``z_i > 0``), which it drives under, read ``+inf``.
    """
    p = np.asarray(points, dtype=float)[..., None, :]
    d_r, _ = _gaps(p, cyl.centers, cyl.tops, cyl.radii + buffer)
    return np.where(cyl.centers[:, 2] <= 0.0, d_r, np.inf)


def check_outside(name: str, p: np.ndarray, cyl: Cylinders, buffer: float, planar: bool) -> None:
    """Raise ``ValueError`` naming ``name`` if ``p`` lies inside a cylinder inflated by ``buffer``.

    ``planar`` judges a rover position by :func:`planar_signed_distance`.
    """
    if len(cyl) == 0:
        return
    d = (planar_signed_distance if planar else signed_distance)(p, cyl, buffer)
    if np.min(d) <= 0.0:
        i = int(np.argmin(d))
        raise ValueError(
            f"{name}: {np.asarray(p).tolist()} lies inside obstacle {i} (centre "
            f"{cyl.centers[i].tolist()}, radius {cyl.radii[i]} + buffer {buffer})"
        )


def printed_clearance(points: np.ndarray, cyl: Cylinders, buffer: float = 0.0) -> np.ndarray:
    """The paper's clearance as printed (eqs. 11–12), ``(..., 3) -> (..., N)``, never negative.

    Kept only to reproduce the paper: inside a cylinder it is not negative (SPEC §3 defect).
    """
    p = np.asarray(points, dtype=float)[..., None, :]
    d_r, d_z = _gaps(p, cyl.centers, cyl.tops, cyl.radii + buffer)
    d_z = np.maximum(d_z, 0.0)
    return np.sqrt(d_r * d_r + d_z * d_z)


def _radial_unit(p: np.ndarray, cyl: Cylinders):
    """Horizontal unit vector from each axis to ``p (..., 1, 3)`` (+x on the axis) and its length."""
    dx = p[..., 0] - cyl.centers[:, 0]
    dy = p[..., 1] - cyl.centers[:, 1]
    rho = np.hypot(dx, dy)
    on_axis = rho <= 1e-12
    safe = np.where(on_axis, 1.0, rho)
    return np.where(on_axis, 1.0, dx / safe), np.where(on_axis, 0.0, dy / safe), rho


def horizontal_normals(points: np.ndarray, cyl: Cylinders) -> np.ndarray:
    """Horizontal outward unit normals of the cylinder sides, ``(..., 3) -> (..., N, 3)``."""
    ux, uy, _ = _radial_unit(np.asarray(points, dtype=float)[..., None, :], cyl)
    return np.stack([ux, uy, np.zeros_like(ux)], axis=-1)


def signed_distance_gradient(points: np.ndarray, cyl: Cylinders, buffer: float = 0.0) -> np.ndarray:
    """Unit outward normal ``∇sdf``, ``points (..., 3) -> (..., N, 3)``.

    On the axis, where the radial direction is undefined, +x is used.
    """
    p = np.asarray(points, dtype=float)[..., None, :]
    ux, uy, rho = _radial_unit(p, cyl)
    d_r = rho - (cyl.radii + buffer)
    below = cyl.centers[:, 2] - p[..., 2]
    above = p[..., 2] - cyl.tops
    d_z = np.maximum(below, above)
    sz = np.where(above >= below, 1.0, -1.0)
    a = np.maximum(d_r, 0.0)
    b = np.maximum(d_z, 0.0)
    outside = (a > 0) | (b > 0)
    norm = np.hypot(a, b)
    norm = np.where(norm > 0, norm, 1.0)
    radial_in = d_r >= d_z
    gr = np.where(outside, a / norm, np.where(radial_in, 1.0, 0.0))
    gz = np.where(outside, b / norm, np.where(radial_in, 0.0, 1.0)) * sz
    return np.stack([gr * ux, gr * uy, gz], axis=-1)


def segment_samples(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """``p_ℓ = a + s_ℓ (b − a)``, ``s_ℓ = (ℓ − 1)/(S − 1)``, ℓ = 1..S (eq. 10). ``-> (S, 3)``."""
    if n < 2:
        raise ValueError(f"n_samples: expected an integer >= 2, got {n}")
    s = np.linspace(0.0, 1.0, n)[:, None]
    return (1.0 - s) * np.asarray(a, dtype=float) + s * np.asarray(b, dtype=float)


def softmin(values: np.ndarray, kappa: float, axis: int = -1) -> np.ndarray:
    """``−(1/κ) log Σ exp(−κ a_j)``, computed stably (eq. 14). Lies in ``[min − log n/κ, min]``.

    An empty reduction gives ``+inf`` (the soft-min of nothing is "infinitely clear").
    """
    a = np.asarray(values, dtype=float)
    if a.shape[axis] == 0:
        return np.full(np.delete(a.shape, axis if axis >= 0 else a.ndim + axis), np.inf)
    m = np.min(a, axis=axis, keepdims=True)
    s = np.sum(np.exp(-kappa * (a - m)), axis=axis, keepdims=True)
    return np.squeeze(m - np.log(s) / kappa, axis=axis)


def softmax_neg(values: np.ndarray, kappa: float) -> np.ndarray:
    """``softmax(−κ a)`` over the last axis (eq. 25), stably."""
    a = np.asarray(values, dtype=float)
    e = np.exp(-kappa * (a - np.min(a, axis=-1, keepdims=True)))
    return e / np.sum(e, axis=-1, keepdims=True)


def _slab_interval(a: np.ndarray, b: np.ndarray, cyl: Cylinders, pad: float):
    """Parameter interval ``[s0, s1]`` of each segment inside each slab ``[z_i − pad, top_i + pad]``.

    ``a, b (..., 3) -> s0, s1 (..., N)``; an empty interval has ``s0 > s1``.
    """
    az = a[..., 2, None]
    dz = b[..., 2, None] - az
    lo = cyl.centers[:, 2] - pad
    hi = cyl.tops + pad
    flat = np.abs(dz) < 1e-15
    safe = np.where(flat, 1.0, dz)
    t_lo = (lo - az) / safe
    t_hi = (hi - az) / safe
    inside = (az >= lo) & (az <= hi)
    s0 = np.where(flat, np.where(inside, 0.0, 1.0), np.maximum(np.minimum(t_lo, t_hi), 0.0))
    s1 = np.where(flat, np.where(inside, 1.0, 0.0), np.minimum(np.maximum(t_lo, t_hi), 1.0))
    return s0, s1


def segment_intersects(
    a: np.ndarray, b: np.ndarray, cyl: Cylinders, buffer: float = 0.0, height_pad: float = 0.0
) -> np.ndarray:
    """Exact test: does the closed segment ``[a, b]`` meet the closed cylinder ``i``?

    ``a, b (..., 3) -> (..., N) bool`` (one segment per leading index). Clip the segment to the
    cylinder's slab (grown by ``height_pad`` at both ends), then compare the horizontal distance
    from the axis to the clipped piece with ``R + buffer``.
    """
    a = _as_points(a, "a")
    b = _as_points(b, "b")
    if len(cyl) == 0:
        return np.zeros(np.broadcast_shapes(a.shape, b.shape)[:-1] + (0,), dtype=bool)
    s0, s1 = _slab_interval(a, b, cyl, height_pad)
    d = (b - a)[..., None, :2]  # (..., 1, 2)
    w = cyl.centers[:, :2] - a[..., None, :2]  # (..., N, 2)
    dd = np.sum(d * d, axis=-1)  # (..., 1)
    s_star = np.sum(w * d, axis=-1) / np.where(dd > 0, dd, 1.0)
    s = np.clip(s_star, s0, s1)
    q = a[..., None, :2] + s[..., None] * d - cyl.centers[:, :2]
    dist = np.hypot(q[..., 0], q[..., 1])
    return (s0 <= s1) & (dist <= cyl.radii + buffer)


def segment_clearance(
    a: np.ndarray,
    b: np.ndarray,
    cyl: Cylinders,
    buffer: float = 0.0,
    iters: int = 200,
    interior: bool = False,
) -> np.ndarray:
    """Exact minimum of the signed distance along the segment, ``-> (N,)`` m.

    Negative values are penetration depths. The signed distance of a convex set is convex, so
    its restriction to a line is convex and golden-section search converges to the minimum
    (to machine precision after ``iters`` contractions).

    ``interior=True`` returns the minimum relative to the deeper endpoint,
    ``min_s sdf(p(s)) − min(sdf(a), sdf(b), 0)``: a vehicle standing inside the buffer of a
    cylinder does not by itself make the segment read as blocked; the segment must pass deeper
    into the cylinder than either vehicle is (SPEC §7).
    """
    a = _as_points(a, "a")
    b = _as_points(b, "b")
    n = len(cyl)
    if n == 0:
        return np.zeros(0)
    g = (np.sqrt(5.0) - 1.0) / 2.0
    lo = np.zeros(n)
    hi = np.ones(n)
    seg = b - a
    radii = cyl.radii + buffer

    def f(s: np.ndarray) -> np.ndarray:  # sdf of cylinder i at the point s_i, for every i
        return _sdf(*_gaps(a + s[:, None] * seg, cyl.centers, cyl.tops, radii))

    x1 = hi - g * (hi - lo)
    x2 = lo + g * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(iters):
        left = f1 <= f2
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x2n = np.where(left, x1, lo + g * (hi - lo))
        x1n = np.where(left, hi - g * (hi - lo), x2)
        fn = f(np.where(left, x1n, x2n))
        f1, f2 = np.where(left, fn, f2), np.where(left, f1, fn)
        x1, x2 = x1n, x2n
        if np.all(hi - lo < 1e-13):
            break
    ends = signed_distance(np.stack([a, b]), cyl, buffer)  # (2, N)
    d = np.minimum(np.minimum(f1, f2), ends.min(axis=0))
    return d - np.minimum(ends.min(axis=0), 0.0) if interior else d
