"""Tests for ``mjlos.core.geometry`` (spec §1, §3), each checked against an independent truth.

The truths used here are written from the geometry itself, never from the code under test:
the distance to the cylinder surface as the minimum over its three pieces (side, top disc,
bottom disc), dense sampling of that surface, exact containment, dense sampling of segments,
finite differences, and the naive soft-min formula. A cylinder standing on the ground (base
z <= 0) has no bottom disc: the ground is the floor, so the solid continues below it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mjlos.core.geometry import (
    Cylinders,
    printed_clearance,
    segment_clearance,
    segment_intersects,
    segment_samples,
    signed_distance,
    signed_distance_gradient,
    softmax_neg,
    softmin,
)

FAST = settings(max_examples=150, deadline=None)
SLOW = settings(max_examples=60, deadline=None)

COORD = st.floats(-50.0, 50.0)
RADIUS = st.floats(0.5, 10.0)
HEIGHT = st.floats(1.0, 30.0)
BASE_Z = st.floats(0.0, 10.0)
BUFFER = st.one_of(st.just(0.0), st.floats(0.0, 2.0))

N_DENSE = 20_000  # samples per segment for the brute-force segment truths


# --------------------------------------------------------------------------------------------
# Independent truths
# --------------------------------------------------------------------------------------------


def _cyl(rows: np.ndarray) -> Cylinders:
    """Cylinders from rows ``[x, y, z_base, R, H]`` via the plain constructor."""
    rows = np.asarray(rows, dtype=float).reshape(-1, 5)
    return Cylinders(rows[:, :3], rows[:, 3], rows[:, 4])


def _parts(points: np.ndarray, rows: np.ndarray, b: float):
    """Horizontal distance to each axis, point height, inflated radius, base and top heights."""
    p = np.asarray(points, dtype=float)[..., None, :]
    x, y, zb, r, h = np.asarray(rows, dtype=float).reshape(-1, 5).T
    rho = np.sqrt((p[..., 0] - x) ** 2 + (p[..., 1] - y) ** 2)
    return rho, p[..., 2], r + b, np.where(zb <= 0.0, -np.inf, zb), zb + h


def _inside(points, rows, b=0.0, closed=False) -> np.ndarray:
    """Containment in the solid cylinder: strict (open) or closed."""
    rho, z, rt, zb, zt = _parts(points, rows, b)
    if closed:
        return (rho <= rt) & (z >= zb) & (z <= zt)
    return (rho < rt) & (z > zb) & (z < zt)


def _surface_distance(points, rows, b=0.0) -> np.ndarray:
    """Exact distance to the cylinder surface = min over side, top disc and bottom disc."""
    rho, z, rt, zb, zt = _parts(points, rows, b)
    gap = np.clip(z, zb, zt) - z  # vertical distance to the axial interval
    side = np.sqrt((rho - rt) ** 2 + gap**2)
    excess = np.maximum(rho - rt, 0.0)  # horizontal distance to a disc of radius rt
    top = np.sqrt(excess**2 + (z - zt) ** 2)
    bottom = np.sqrt(excess**2 + (z - zb) ** 2)
    return np.minimum(side, np.minimum(top, bottom))


def _truth_sdf(points, rows, b=0.0) -> np.ndarray:
    """Signed distance from the surface distance and exact containment (negative inside)."""
    d = _surface_distance(points, rows, b)
    return np.where(_inside(points, rows, b), -d, d)


def _grid_surface_distance(p, row, b, n_side=4096, n_theta=1024, n_rad=160):
    """Distance from ``p`` to a dense sampling of the surface, and the sampling's cover radius.

    The side is sampled by ``n_side`` vertical generator lines (nearest point on each line is a
    clamp in z); each disc by a polar grid. Every surface point lies within ``cover`` of a sample,
    so ``true <= brute <= true + cover``.
    """
    x, y, zb, r, h = (float(v) for v in row)
    rt, zt = r + b, zb + h
    zb = -math.inf if zb <= 0.0 else zb  # on the ground: no bottom disc
    th = np.linspace(0.0, 2.0 * np.pi, n_side, endpoint=False)
    gap = min(max(p[2], zb), zt) - p[2]
    side = np.sqrt((p[0] - x - rt * np.cos(th)) ** 2 + (p[1] - y - rt * np.sin(th)) ** 2 + gap**2)
    tt = np.linspace(0.0, 2.0 * np.pi, n_theta, endpoint=False)
    rr = np.linspace(0.0, rt, n_rad)[:, None]
    dxy2 = (p[0] - x - rr * np.cos(tt)) ** 2 + (p[1] - y - rr * np.sin(tt)) ** 2
    m = dxy2.min()
    top = math.sqrt(m + (p[2] - zt) ** 2)
    bottom = math.sqrt(m + (p[2] - zb) ** 2)
    cover = max(rt * np.pi / n_side, rt / (n_rad - 1) / 2.0 + rt * np.pi / n_theta)
    return min(side.min(), top, bottom), cover


def _dense(a, b, n=N_DENSE) -> np.ndarray:
    """``n`` points on the segment, endpoints exact."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1.0 - t) * np.asarray(a, float) + t * np.asarray(b, float)


def _naive_softmin(a, kappa, axis=-1):
    return -np.log(np.sum(np.exp(-kappa * a), axis=axis)) / kappa


# --------------------------------------------------------------------------------------------
# Strategies
# --------------------------------------------------------------------------------------------


@st.composite
def cyl_rows(draw, min_n=1, max_n=4):
    """(N, 5) table of random cylinders, some elevated."""
    n = draw(st.integers(min_n, max_n))
    rows = [[draw(COORD), draw(COORD), draw(BASE_Z), draw(RADIUS), draw(HEIGHT)] for _ in range(n)]
    return np.array(rows, dtype=float).reshape(n, 5)


def _near(draw, row, b, spread=2.0):
    """A point in a box around cylinder ``row``: inside, beside, above, below or in a corner."""
    x, y, zb, r, h = row
    rt = r + b
    rho = draw(st.floats(0.0, spread * rt))
    th = draw(st.floats(0.0, 2.0 * math.pi))
    z = draw(st.floats(zb - 0.5 * h - 2.0, zb + 1.5 * h + 2.0))
    return [x + rho * math.cos(th), y + rho * math.sin(th), z]


def _point(draw, rows, b):
    """A point either anywhere in the box or near one of the cylinders."""
    if draw(st.booleans()):
        return [draw(COORD), draw(COORD), draw(COORD)]
    i = draw(st.integers(0, len(rows) - 1))
    return _near(draw, rows[i], b)


@st.composite
def scenes(draw, max_n=4, max_points=8):
    """(rows, buffer, points (P, 3)) with points near the cylinders or anywhere."""
    rows = draw(cyl_rows(max_n=max_n))
    b = draw(BUFFER)
    n_pts = draw(st.integers(1, max_points))
    pts = np.array([_point(draw, rows, b) for _ in range(n_pts)], dtype=float)
    return rows, b, pts


@st.composite
def segment_scenes(draw, max_n=4):
    """(rows, buffer, a, b): segments anywhere, near the cylinders, or across one cylinder."""
    rows = draw(cyl_rows(max_n=max_n))
    buf = draw(BUFFER)
    kind = draw(st.sampled_from(["any", "across", "across", "degenerate"]))
    if kind == "across":  # both ends near the same cylinder: many hits and near misses
        i = draw(st.integers(0, len(rows) - 1))
        a = np.array(_near(draw, rows[i], buf), dtype=float)
        b = np.array(_near(draw, rows[i], buf), dtype=float)
    else:
        a = np.array(_point(draw, rows, buf), dtype=float)
        b = a.copy() if kind == "degenerate" else np.array(_point(draw, rows, buf), dtype=float)
    return rows, buf, a, b


# --------------------------------------------------------------------------------------------
# signed_distance
# --------------------------------------------------------------------------------------------

# A: ground cylinder, axis at origin, R = 2, slab [0, 10].
# E: elevated occluder, axis at (10, -5), R = 1, slab [4, 6].
CYL_A = [0.0, 0.0, 0.0, 2.0, 10.0]
CYL_E = [10.0, -5.0, 4.0, 1.0, 2.0]

SDF_CASES = [
    # (cylinder, point, buffer, expected sdf), each computed by hand
    (CYL_A, (0.5, 0.0, 5.0), 0.0, -1.5),  # inside, side nearest
    (CYL_A, (0.0, 0.0, 5.0), 0.0, -2.0),  # on the axis, mid-height
    (CYL_A, (0.0, 0.0, 9.5), 0.0, -0.5),  # on the axis, just under the top
    (CYL_A, (0.0, 0.0, 0.25), 0.0, -2.0),  # on the axis, just above the ground: no base face
    (CYL_E, (10.0, -5.0, 4.25), 0.0, -0.25),  # an elevated one: just above its base
    (CYL_A, (5.0, 0.0, 5.0), 0.0, 3.0),  # outside radially
    (CYL_A, (3.0, 4.0, 5.0), 0.0, 3.0),  # outside radially, oblique direction
    (CYL_A, (1.0, 0.0, 13.0), 0.0, 3.0),  # above the top, within the radius
    (CYL_A, (2.0, 0.0, 0.0), 0.0, 0.0),  # on the side at the ground
    (CYL_A, (5.0, 0.0, 14.0), 0.0, 5.0),  # corner region: hypot(3, 4) to the rim
    (CYL_A, (0.0, -5.0, -4.0), 0.0, 3.0),  # underground beside: the side continues below
    (CYL_A, (2.0, 0.0, 5.0), 0.0, 0.0),  # on the side
    (CYL_A, (0.0, 1.0, 10.0), 0.0, 0.0),  # on the top disc
    (CYL_A, (2.0, 0.0, 10.0), 0.0, 0.0),  # on the rim
    (CYL_A, (5.0, 0.0, 5.0), 1.0, 2.0),  # buffer inflates the radius
    (CYL_A, (0.0, 0.0, 5.0), 1.0, -3.0),  # buffer, inside on the axis
    (CYL_A, (5.0, 0.0, 14.0), 1.0, math.hypot(2.0, 4.0)),  # buffer, corner
    (CYL_A, (1.0, 0.0, 13.0), 1.0, 3.0),  # buffer does not raise the top
    (CYL_E, (10.0, -5.0, 1.0), 0.0, 3.0),  # below an elevated base, on the axis
    (CYL_E, (10.0, -5.0, 0.0), 0.0, 4.0),  # on the ground under an elevated occluder
    (CYL_E, (14.0, -5.0, 0.0), 0.0, 5.0),  # under the base, corner: hypot(3, 4)
    (CYL_E, (10.0, -2.0, 5.0), 0.0, 2.0),  # beside, within the elevated slab
    (CYL_E, (10.0, -5.5, 5.0), 0.0, -0.5),  # inside, side nearest
    (CYL_E, (10.0, -5.0, 5.8), 0.0, -0.2),  # inside, top nearest
    (CYL_E, (10.0, -5.0, 7.0), 0.0, 1.0),  # above the elevated top
]


@pytest.mark.parametrize(("row", "point", "buf", "expected"), SDF_CASES)
def test_signed_distance_hand_cases(row, point, buf, expected):
    """Hand-computed distances: inside, beside, above, below an elevated base, corners, axis."""
    got = signed_distance(np.array(point), _cyl(row), buffer=buf)
    assert got.shape == (1,)
    assert got[0] == pytest.approx(expected, abs=1e-12)


def test_signed_distance_shapes_and_columns():
    """``(..., 3) -> (..., N)``; column i is the hand-checked distance to cylinder i."""
    cyl = _cyl([CYL_A, CYL_E])
    p = np.array([5.0, 0.0, 5.0])
    # (5, 0, 5) to E: rho = hypot(5, 5) - 1, inside E's slab -> radial distance only.
    np.testing.assert_allclose(signed_distance(p, cyl), [3.0, math.hypot(5, 5) - 1], atol=1e-12)
    pts = np.zeros((4, 5, 3))
    assert signed_distance(pts, cyl).shape == (4, 5, 2)
    assert signed_distance(pts[0], cyl).shape == (5, 2)


@FAST
@given(scenes())
def test_signed_distance_sign_matches_containment(scene):
    """sdf < 0 iff strictly inside (rho < R+b and base < z < top), > 0 iff strictly outside."""
    rows, b, pts = scene
    sdf = signed_distance(pts, _cyl(rows), buffer=b)
    rho, z, rt, zb, zt = _parts(pts, rows, b)
    eps = 1e-9
    inside = (rho < rt - eps) & (z > zb + eps) & (z < zt - eps)
    outside = (rho > rt + eps) | (z < zb - eps) | (z > zt + eps)
    assert np.all(sdf[inside] < 0)
    assert np.all(sdf[outside] > 0)
    # Within eps of the surface the value is tiny, whichever side rounding puts it.
    on = ~inside & ~outside
    assert np.all(np.abs(sdf[on]) <= 2 * eps)


@FAST
@given(scenes())
def test_signed_distance_magnitude_is_surface_distance(scene):
    """|sdf| equals the exact distance to the surface (min over side, top and bottom discs)."""
    rows, b, pts = scene
    sdf = signed_distance(pts, _cyl(rows), buffer=b)
    np.testing.assert_allclose(np.abs(sdf), _surface_distance(pts, rows, b), rtol=0, atol=1e-9)
    np.testing.assert_allclose(sdf, _truth_sdf(pts, rows, b), rtol=0, atol=1e-9)


@SLOW
@given(st.data())
def test_signed_distance_matches_dense_surface_sampling(data):
    """|sdf| matches brute-force distance to a densely sampled surface, within its cover radius."""
    row = data.draw(cyl_rows(max_n=1))[0]
    b = data.draw(BUFFER)
    p = np.array(_near(data.draw, row, b, spread=2.5), dtype=float)
    brute, cover = _grid_surface_distance(p, row, b)
    got = abs(float(signed_distance(p, _cyl(row), buffer=b)[0]))
    assert got <= brute + 1e-9  # the samples lie on the surface: brute >= true
    assert brute <= got + cover + 1e-9


@FAST
@given(scenes(max_points=2), st.data())
def test_signed_distance_is_1_lipschitz(scene, data):
    """|sdf(p) - sdf(q)| <= |p - q| for random point pairs (a distance function is 1-Lipschitz)."""
    rows, b, pts = scene
    p = pts[0]
    if data.draw(st.booleans()):
        q = np.array(_point(data.draw, rows, b), dtype=float)
    else:  # a nearby point, so the pair often straddles the surface
        step = data.draw(arrays(np.float64, 3, elements=st.floats(-1.0, 1.0)))
        q = p + step
    cyl = _cyl(rows)
    dp = signed_distance(p, cyl, buffer=b)
    dq = signed_distance(q, cyl, buffer=b)
    assert np.all(np.abs(dp - dq) <= np.linalg.norm(p - q) + 1e-9)


def test_signed_distance_empty_set():
    """No obstacles: shape (S, 0)."""
    pts = np.zeros((7, 3))
    assert signed_distance(pts, Cylinders.empty()).shape == (7, 0)
    assert printed_clearance(pts, Cylinders.empty()).shape == (7, 0)
    assert signed_distance_gradient(pts, Cylinders.empty()).shape == (7, 0, 3)


# --------------------------------------------------------------------------------------------
# printed_clearance (eqs. 11-12 as printed)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("point", "printed", "sdf"),
    [
        ((5.0, 0.0, 5.0), 3.0, 3.0),  # beside: agrees
        ((5.0, 0.0, 14.0), 5.0, 5.0),  # corner: agrees
        ((0.0, 5.0, 0.0), 3.0, 3.0),  # on the ground beside: agrees
        ((1.0, 0.0, 13.0), math.sqrt(10.0), 3.0),  # above within radius: printed too far
        ((0.5, 0.0, 5.0), 1.5, -1.5),  # inside: printed reads clear
        ((0.0, 0.0, 9.5), 2.0, -0.5),  # inside on the axis: printed reads 2 m clear
    ],
)
def test_printed_clearance_hand_cases(point, printed, sdf):
    """Hand values of sqrt(d_r^2 + max(d_z, 0)^2) beside, at corners, above and inside."""
    cyl = _cyl(CYL_A)
    p = np.array(point)
    assert printed_clearance(p, cyl)[0] == pytest.approx(printed, abs=1e-12)
    assert signed_distance(p, cyl)[0] == pytest.approx(sdf, abs=1e-12)


@FAST
@given(st.data())
def test_printed_clearance_defect_inside_reads_clear(data):
    """spec §3 defect: for a point inside, printed = |d_r| >= 0 while the true sdf < 0."""
    row = data.draw(cyl_rows(max_n=1))[0]
    b = data.draw(BUFFER)
    x, y, zb, r, h = row
    rho = data.draw(st.floats(0.0, 0.99)) * (r + b)
    th = data.draw(st.floats(0.0, 2.0 * math.pi))
    z = zb + data.draw(st.floats(0.01, 0.99)) * h
    p = np.array([x + rho * math.cos(th), y + rho * math.sin(th), z])
    assume(_inside(p, row, b)[0])
    cyl = _cyl(row)
    pc = printed_clearance(p, cyl, buffer=b)[0]
    sdf = signed_distance(p, cyl, buffer=b)[0]
    assert pc >= 0.0
    assert sdf < 0.0
    assert pc == pytest.approx((r + b) - _parts(p, row, b)[0][0], abs=1e-9)


@FAST
@given(scenes())
def test_printed_clearance_vs_true_distance(scene):
    """printed >= 0 and >= |true sdf|; equal to the true sdf wherever rho >= R + b."""
    rows, b, pts = scene
    pc = printed_clearance(pts, _cyl(rows), buffer=b)
    truth = _truth_sdf(pts, rows, b)
    assert np.all(pc >= 0.0)
    assert np.all(pc >= np.abs(truth) - 1e-9)
    rho, _, rt, _, _ = _parts(pts, rows, b)
    beside = rho >= rt
    np.testing.assert_allclose(pc[beside], truth[beside], rtol=0, atol=1e-9)


# --------------------------------------------------------------------------------------------
# signed_distance_gradient
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("row", "point", "normal"),
    [
        (CYL_A, (5.0, 0.0, 5.0), (1.0, 0.0, 0.0)),
        (CYL_A, (0.0, -5.0, 5.0), (0.0, -1.0, 0.0)),
        (CYL_A, (0.0, 0.0, 13.0), (0.0, 0.0, 1.0)),  # above, on the axis
        (CYL_E, (10.0, -4.5, 3.0), (0.0, 0.0, -1.0)),  # below an elevated one, within the radius
        (CYL_A, (5.0, 0.0, 14.0), (0.6, 0.0, 0.8)),  # corner
        (CYL_A, (0.1, 0.0, 9.5), (0.0, 0.0, 1.0)),  # inside, top nearest
        (CYL_A, (0.1, 0.0, 0.5), (1.0, 0.0, 0.0)),  # inside near the ground: the side nearest
        (CYL_E, (10.0, -5.1, 4.5), (0.0, 0.0, -1.0)),  # inside an elevated one, base nearest
        (CYL_A, (0.0, 1.9, 5.0), (0.0, 1.0, 0.0)),  # inside, side nearest
        (CYL_E, (10.0, -5.0, 1.0), (0.0, 0.0, -1.0)),  # under an elevated base
    ],
)
def test_gradient_hand_cases(row, point, normal):
    """Hand-derived outward normals beside, above, below, at a corner and inside."""
    g = signed_distance_gradient(np.array(point), _cyl(row))
    assert g.shape == (1, 3)
    np.testing.assert_allclose(g[0], normal, atol=1e-12)


def test_gradient_unit_norm_on_special_points():
    """Unit norm also on the surface, the rim, the axis and the inner medial surface."""
    pts = np.array(
        [
            [2.0, 0.0, 5.0],  # side
            [0.0, 0.0, 10.0],  # top, on the axis
            [2.0, 0.0, 10.0],  # rim
            [0.0, 0.0, 5.0],  # axis, mid-height (medial)
            [1.0, 0.0, 9.0],  # d_r == d_z inside
            [0.0, 0.0, 0.0],  # bottom centre
        ]
    )
    g = signed_distance_gradient(pts, _cyl(CYL_A))
    assert g.shape == (6, 1, 3)
    np.testing.assert_allclose(np.linalg.norm(g, axis=-1), 1.0, atol=1e-12)


@FAST
@given(scenes())
def test_gradient_unit_norm(scene):
    """|grad sdf| = 1 at random points (a distance function has a unit gradient)."""
    rows, b, pts = scene
    g = signed_distance_gradient(pts, _cyl(rows), buffer=b)
    assert g.shape == (*pts.shape[:-1], len(rows), 3)
    np.testing.assert_allclose(np.linalg.norm(g, axis=-1), 1.0, atol=1e-12)


@FAST
@given(scenes(max_n=1))
def test_gradient_matches_finite_differences(scene):
    """The gradient equals central differences of sdf away from the rim, axis and medial set."""
    rows, b, pts = scene
    row = rows[0]
    cyl = _cyl(row)
    margin, h = 0.05, 1e-7
    rho, z, rt, zb, zt = (np.asarray(v).reshape(-1) for v in _parts(pts, row, b))
    d_r = rho - rt
    below, above = zb - z, z - zt
    d_z = np.maximum(below, above)
    inside = (d_r < 0) & (d_z < 0)
    ok = rho > margin
    ok &= np.hypot(d_r, z - zb) > margin
    ok &= np.hypot(d_r, z - zt) > margin
    ok &= ~inside | ((np.abs(d_r - d_z) > margin) & (np.abs(below - above) > margin))
    assume(ok.any())
    p = pts[ok]
    g = signed_distance_gradient(p, cyl, buffer=b)[:, 0, :]
    fd = np.empty_like(p)
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        hi = signed_distance(p + e, cyl, buffer=b)[:, 0]
        lo = signed_distance(p - e, cyl, buffer=b)[:, 0]
        fd[:, k] = (hi - lo) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=0, atol=2e-5)


# --------------------------------------------------------------------------------------------
# segment_samples (eq. 10)
# --------------------------------------------------------------------------------------------

POINT3 = arrays(np.float64, 3, elements=COORD)


@FAST
@given(POINT3, POINT3, st.integers(2, 200))
@example(a=np.array([0.7, 0.0, 0.0]), b=np.array([0.1, 0.0, 0.0]), n=50)
def test_segment_samples_endpoints_exact(a, b, n):
    """p_1 = a and p_S = b exactly (s_1 = 0, s_S = 1 in eq. 10)."""
    s = segment_samples(a, b, n)
    assert s.shape == (n, 3)
    assert np.array_equal(s[0], a)
    assert np.array_equal(s[-1], b)


@FAST
@given(POINT3, POINT3, st.integers(2, 200))
def test_segment_samples_uniform_spacing(a, b, n):
    """Shape (S, 3); p_l = a + (l-1)/(S-1) (b - a) to rounding; consecutive steps all equal."""
    s = segment_samples(a, b, n)
    assert s.shape == (n, 3)
    t = np.arange(n, dtype=float)[:, None] / (n - 1)
    np.testing.assert_allclose(s, (1.0 - t) * a + t * b, rtol=0, atol=1e-12)
    step = (b - a) / (n - 1)
    np.testing.assert_allclose(np.diff(s, axis=0), np.broadcast_to(step, (n - 1, 3)), atol=1e-12)


def test_segment_samples_two_points():
    """S = 2 gives exactly the two endpoints."""
    a, b = np.array([1.0, 2.0, 3.0]), np.array([-4.0, 5.0, 0.5])
    np.testing.assert_array_equal(segment_samples(a, b, 2), np.stack([a, b]))


@pytest.mark.parametrize("n", [1, 0, -3])
def test_segment_samples_rejects_fewer_than_two(n):
    """S < 2 cannot contain both endpoints: ValueError naming the bad value."""
    with pytest.raises(ValueError, match=rf"got {n}\b"):
        segment_samples(np.zeros(3), np.ones(3), n)


# --------------------------------------------------------------------------------------------
# softmin / softmax_neg (eqs. 14, 25)
# --------------------------------------------------------------------------------------------

KAPPA = st.floats(0.01, 1000.0)
BIG = st.floats(-1e6, 1e6)
BENIGN = st.floats(-5.0, 5.0)


@FAST
@given(arrays(np.float64, st.integers(1, 60), elements=BIG), KAPPA)
def test_softmin_bounds(a, kappa):
    """min - log(n)/kappa <= softmin <= min, finite, for values up to 1e6 in magnitude."""
    s = float(softmin(a, kappa))
    m = float(a.min())
    assert math.isfinite(s)
    assert s <= m
    assert s >= m - math.log(a.size) / kappa - 1e-9 * (1.0 + abs(m))


@FAST
@given(
    arrays(np.float64, st.tuples(st.integers(1, 6), st.integers(1, 6)), elements=BENIGN),
    st.floats(0.1, 10.0),
    st.sampled_from([0, 1, -1, -2]),
)
def test_softmin_matches_naive_formula(a, kappa, axis):
    """-(1/kappa) log sum exp(-kappa a) computed naively, on inputs where naive is safe."""
    got = softmin(a, kappa, axis=axis)
    want = _naive_softmin(a, kappa, axis=axis)
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


def test_softmin_huge_values_no_overflow():
    """Values of +-1e6 (naive exp overflows): finite, and equal to the analytic value."""
    a = np.full(50, 1e6)
    with np.errstate(all="raise"):
        s = float(softmin(a, 10.0))
    assert s == pytest.approx(1e6 - math.log(50) / 10.0, rel=0, abs=1e-8)
    s2 = float(softmin(np.array([1e6, -1e6, 1e6]), 10.0))
    assert s2 == pytest.approx(-1e6, abs=1e-9)
    s3 = softmin(np.array([[1e6, 1e6], [-1e6, 3.0]]), 100.0, axis=0)
    np.testing.assert_allclose(s3, [-1e6, 3.0], atol=1e-9)


def test_softmin_single_value_and_ties():
    """One value: itself. n equal values: value - log(n)/kappa."""
    assert float(softmin(np.array([3.25]), 7.0)) == 3.25
    assert float(softmin(np.full(4, 2.0), 0.5)) == pytest.approx(2.0 - math.log(4) / 0.5)


def test_softmin_empty_is_inf():
    """An empty reduction gives +inf with the reduced shape."""
    assert float(softmin(np.array([]), 10.0)) == math.inf
    r = softmin(np.zeros((3, 0)), 10.0, axis=1)
    assert r.shape == (3,)
    assert np.all(r == np.inf)
    r = softmin(np.zeros((0, 4)), 10.0, axis=0)
    assert r.shape == (4,)
    assert np.all(r == np.inf)


@FAST
@given(
    arrays(np.float64, st.tuples(st.integers(1, 5), st.integers(1, 8)), elements=BENIGN),
    st.floats(0.1, 10.0),
)
def test_softmax_neg_matches_naive(a, kappa):
    """softmax(-kappa a) over the last axis: matches exp(-kappa a)/sum exp, rows sum to 1."""
    w = softmax_neg(a, kappa)
    e = np.exp(-kappa * a)
    np.testing.assert_allclose(w, e / e.sum(axis=-1, keepdims=True), rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(w.sum(axis=-1), 1.0, atol=1e-12)


@FAST
@given(arrays(np.float64, st.integers(1, 60), elements=BIG), KAPPA)
def test_softmax_neg_huge_values(a, kappa):
    """Weights stay finite, in [0, 1], sum to 1, and the minimum entry gets the largest weight."""
    w = softmax_neg(a, kappa)
    assert np.all(np.isfinite(w))
    assert np.all((w >= 0) & (w <= 1))
    assert w.sum() == pytest.approx(1.0, abs=1e-12)
    assert w[np.argmin(a)] == w.max()


# --------------------------------------------------------------------------------------------
# segment_intersects / segment_clearance
# --------------------------------------------------------------------------------------------

SEG_CASES = [
    # (cylinder, a, b, intersects?, exact minimum clearance), by hand
    (CYL_A, (0, 0, -5), (0, 0, 15), True, -2.0),  # vertical along the axis
    (CYL_A, (3, 0, -5), (3, 0, 15), False, 1.0),  # vertical beside
    (CYL_A, (0, 0, 11), (0, 0, 20), False, 1.0),  # vertical above the top
    (CYL_A, (1, 1, 20), (1, 1, 5), True, -(2 - math.sqrt(2))),  # vertical, ends inside
    (CYL_A, (2, 0, 0), (2, 0, 10), True, 0.0),  # vertical along the side: touches
    (CYL_A, (-10, 0, 5), (10, 0, 5), True, -2.0),  # horizontal through the axis
    (CYL_A, (-10, 3, 5), (10, 3, 5), False, 1.0),  # horizontal beside
    (CYL_A, (-10, 2, 5), (10, 2, 5), True, 0.0),  # horizontal tangent to the side
    (CYL_A, (-10, 0, 10.5), (10, 0, 10.5), False, 0.5),  # horizontal above the top
    (CYL_A, (-10, 0, 10), (10, 0, 10), True, 0.0),  # horizontal along the top disc
    (CYL_A, (-10, 5, 14), (10, 5, 14), False, 5.0),  # passing over the corner region
    (CYL_A, (0.5, 0, 3), (-0.5, 0.5, 7), True, None),  # fully inside
    (CYL_A, (0, 1, 5), (0, 1, 5), True, -1.0),  # degenerate, inside
    (CYL_A, (5, 0, 5), (5, 0, 5), False, 3.0),  # degenerate, outside
    (CYL_A, (-10, 0, 9), (10, 0, 13), False, None),  # diagonal passing above the top
    (CYL_A, (-10, 0, 8), (10, 0, 12), True, None),  # diagonal clipping the rim
    (CYL_A, (-10, 0, 5), (-4, 0, 5), False, 2.0),  # stops short
    (CYL_A, (-10, 0, 5), (-2, 0, 5), True, 0.0),  # ends on the side
    (CYL_E, (0, -5, 3), (20, -5, 3), False, 1.0),  # under an elevated base
    (CYL_E, (0, -5, 5), (20, -5, 5), True, -1.0),  # through the elevated slab
    (CYL_E, (10, -5, 0), (10, -5, 10), True, -1.0),  # vertical through the occluder
    (CYL_E, (10, -5, 0), (10, -5, 3.5), False, 0.5),  # vertical, stops below the base
    (CYL_E, (6, -5, 0), (16, -5, 10), True, None),  # diagonal through
    (CYL_E, (6, -5, 10), (16, -5, 10), False, 4.0),  # high above
]


@pytest.mark.parametrize(("row", "a", "b", "hit", "clearance"), SEG_CASES)
def test_segment_intersects_hand_cases(row, a, b, hit, clearance):
    """Hand-decided hits: vertical, horizontal, tangent, inside, above, degenerate, elevated."""
    a, b = np.array(a, float), np.array(b, float)
    got = segment_intersects(a, b, _cyl(row))
    assert got.dtype == bool
    assert got.shape == (1,)
    assert bool(got[0]) is hit
    # the same answer from the brute-force truth (closed containment of dense samples),
    # except for tangent contacts, which samples need not land on
    if clearance != 0.0:
        assert bool(_inside(_dense(a, b), row, closed=True).any()) is hit


@pytest.mark.parametrize(("row", "a", "b", "hit", "clearance"), SEG_CASES)
def test_segment_clearance_hand_cases(row, a, b, hit, clearance):
    """Hand-computed minimum clearance along the segment; sign consistent with the hit."""
    a, b = np.array(a, float), np.array(b, float)
    got = float(segment_clearance(a, b, _cyl(row))[0])
    if clearance is not None:
        assert got == pytest.approx(clearance, abs=1e-9)
    assert (got <= 1e-12) is hit


def test_segment_buffer():
    """A segment 2.5 m from the axis misses R = 2 and hits R = 2 + 1 (buffer, eq. 9)."""
    cyl = _cyl(CYL_A)
    a, b = np.array([-10.0, 2.5, 5.0]), np.array([10.0, 2.5, 5.0])
    assert not segment_intersects(a, b, cyl)[0]
    assert segment_intersects(a, b, cyl, buffer=1.0)[0]
    assert segment_clearance(a, b, cyl)[0] == pytest.approx(0.5, abs=1e-9)
    assert segment_clearance(a, b, cyl, buffer=1.0)[0] == pytest.approx(-0.5, abs=1e-9)


def test_segment_functions_vectorised_and_empty():
    """One answer per cylinder (hand-checked); an empty set gives empty arrays."""
    cyl = _cyl([CYL_A, CYL_E])
    # through A's axis at s = 1/3 and E's axis (10, -5) at s = 2/3, at z = 5
    a, b = np.array([-10.0, 5.0, 5.0]), np.array([20.0, -10.0, 5.0])
    np.testing.assert_array_equal(segment_intersects(a, b, cyl), [True, True])
    np.testing.assert_allclose(segment_clearance(a, b, cyl), [-2.0, -1.0], atol=1e-9)
    assert segment_intersects(a, b, Cylinders.empty()).shape == (0,)
    assert segment_clearance(a, b, Cylinders.empty()).shape == (0,)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_segment_functions_reject_nonfinite(bad):
    """Non-finite endpoints raise ValueError naming the endpoint."""
    cyl = _cyl(CYL_A)
    with pytest.raises(ValueError, match=r"^b:"):
        segment_intersects(np.zeros(3), np.array([0.0, bad, 1.0]), cyl)
    with pytest.raises(ValueError, match=r"^a:"):
        segment_clearance(np.array([bad, 0.0, 1.0]), np.ones(3), cyl)


def _dense_truth(rows, buf, a, b):
    """Brute-force hit, minimum true sdf, and sample spacing over N_DENSE samples."""
    pts = _dense(a, b)
    hit = _inside(pts, rows, buf, closed=True).any(axis=0)
    brute_min = _truth_sdf(pts, rows, buf).min(axis=0)
    spacing = float(np.linalg.norm(b - a)) / (N_DENSE - 1)
    return hit, brute_min, spacing


@FAST
@given(segment_scenes())
def test_segment_intersects_agrees_with_dense_sampling(scene):
    """Exact test == any of 20,000 samples in the closed cylinder, grazing cases excluded."""
    rows, buf, a, b = scene
    hit, brute_min, spacing = _dense_truth(rows, buf, a, b)
    # A sample within `spacing` of zero clearance cannot decide a grazing contact.
    decided = np.abs(brute_min) > spacing + 1e-9
    assume(decided.any())
    got = segment_intersects(a, b, _cyl(rows), buffer=buf)
    assert got.shape == (len(rows),)
    np.testing.assert_array_equal(got[decided], hit[decided])


@FAST
@given(segment_scenes())
def test_segment_clearance_matches_dense_minimum(scene):
    """Exact min <= brute min of 20,000 samples, and brute - exact <= length/20,000 + 1e-9."""
    rows, buf, a, b = scene
    _, brute_min, _ = _dense_truth(rows, buf, a, b)
    got = segment_clearance(a, b, _cyl(rows), buffer=buf)
    assert got.shape == (len(rows),)
    assert np.all(got <= brute_min + 1e-9)
    assert np.all(brute_min - got <= np.linalg.norm(b - a) / N_DENSE + 1e-9)


@FAST
@given(segment_scenes())
def test_segment_clearance_sign_consistent_with_intersects(scene):
    """clearance < 0 => hit, clearance > 0 => miss (away from exact contact)."""
    rows, buf, a, b = scene
    cyl = _cyl(rows)
    clr = segment_clearance(a, b, cyl, buffer=buf)
    hit = segment_intersects(a, b, cyl, buffer=buf)
    clear = np.abs(clr) > 1e-9
    np.testing.assert_array_equal(hit[clear], clr[clear] < 0)


# --------------------------------------------------------------------------------------------
# Cylinders
# --------------------------------------------------------------------------------------------

GOOD_C = [[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]


@pytest.mark.parametrize(
    ("centers", "radii", "heights", "words"),
    [
        (GOOD_C, [1.0, -2.0], [5.0, 5.0], ["radii", "-2.0", "index 1"]),
        (GOOD_C, [0.0, 1.0], [5.0, 5.0], ["radii", "0.0", "index 0"]),
        (GOOD_C, [1.0, 1.0], [5.0, 0.0], ["heights", "0.0", "index 1"]),
        (GOOD_C, [1.0, 1.0], [-3.5, 5.0], ["heights", "-3.5"]),
        (GOOD_C, [np.nan, 1.0], [5.0, 5.0], ["radii", "nan"]),
        (GOOD_C, [1.0, np.inf], [5.0, 5.0], ["radii", "inf"]),
        (GOOD_C, [1.0, 1.0], [5.0, -np.inf], ["heights", "-inf"]),
        ([[0.0, np.nan, 0.0], [1.0, 2.0, 3.0]], [1.0, 1.0], [5.0, 5.0], ["centers", "nan"]),
        ([[0.0, 0.0, np.inf], [1.0, 2.0, 3.0]], [1.0, 1.0], [5.0, 5.0], ["centers", "inf"]),
        (GOOD_C, [1.0], [5.0, 5.0], ["radii", "(1,)"]),
        (GOOD_C, [1.0, 1.0], [5.0, 5.0, 5.0], ["heights", "(3,)"]),
        ([[0.0, 0.0], [1.0, 2.0]], [1.0, 1.0], [5.0, 5.0], ["centers", "(2, 2)"]),
        ([0.0, 0.0, 0.0], [1.0], [5.0], ["centers", "(3,)"]),
    ],
)
def test_cylinders_validation(centers, radii, heights, words):
    """Bad radius/height, non-finite entries and mismatched shapes: ValueError naming both
    the field and the bad value."""
    with pytest.raises(ValueError) as info:
        Cylinders(np.array(centers), np.array(radii), np.array(heights))
    msg = str(info.value)
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"


def test_cylinders_empty():
    """Cylinders.empty(): len 0, (0, 5) table, (S, 0) distances."""
    e = Cylinders.empty()
    assert len(e) == 0
    assert e.centers.shape == (0, 3)
    assert e.tops.shape == (0,)
    assert e.as_array().shape == (0, 5)
    assert signed_distance(np.zeros((5, 3)), e).shape == (5, 0)
    assert len(Cylinders.from_array(np.zeros((0, 5)))) == 0


def test_cylinders_read_only_and_copied():
    """Arrays are read-only, copies of the inputs, and the fields cannot be rebound."""
    c = np.array(GOOD_C)
    r = np.array([1.0, 2.0])
    h = np.array([5.0, 6.0])
    cyl = Cylinders(c, r, h)
    for arr in (cyl.centers, cyl.radii, cyl.heights):
        assert not arr.flags.writeable
    with pytest.raises(ValueError):
        cyl.radii[0] = 9.0
    with pytest.raises(ValueError):
        cyl.centers[0, 0] = 9.0
    with pytest.raises(ValueError):
        cyl.heights[1] = 9.0
    c[0, 0], r[0], h[0] = 99.0, 99.0, 99.0
    assert cyl.centers[0, 0] == 0.0
    assert cyl.radii[0] == 1.0
    assert cyl.heights[0] == 5.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        cyl.radii = np.array([3.0, 3.0])


@FAST
@given(cyl_rows(min_n=0, max_n=6))
def test_cylinders_array_round_trip(rows):
    """from_array(t).as_array() == t exactly; fields are the table's columns; tops = z + H."""
    cyl = Cylinders.from_array(rows)
    assert len(cyl) == rows.shape[0]
    np.testing.assert_array_equal(cyl.as_array(), rows)
    np.testing.assert_array_equal(cyl.centers, rows[:, :3])
    np.testing.assert_array_equal(cyl.radii, rows[:, 3])
    np.testing.assert_array_equal(cyl.heights, rows[:, 4])
    np.testing.assert_array_equal(cyl.tops, rows[:, 2] + rows[:, 4])
    np.testing.assert_array_equal(Cylinders.from_array(cyl.as_array()).as_array(), rows)


def test_cylinders_from_flat_row():
    """A single flat row [x, y, z, R, H] is one cylinder."""
    cyl = Cylinders.from_array(np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    assert len(cyl) == 1
    np.testing.assert_array_equal(cyl.centers, [[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(cyl.tops, [8.0])
