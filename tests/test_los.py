"""Tests for ``mjlos.core.los.assess_los`` (eqs. 10–24, 36; spec §3, §4, §7).

Every expected value is written out by hand below with the math module and explicit sums over
the (few) samples and obstacles, never taken from the code under test. Worlds are chosen so
that every clearance Δ can be read off on paper.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjlos.core.config import ControllerConfig
from mjlos.core.geometry import Cylinders, segment_intersects
from mjlos.core.los import assess_los

KAPPA = 10.0
EPS = 1e-3  # ε_LOS = ε_c
SIGMA_C = 10.0
B = 0.5  # buffer


def _cfg(**kw) -> ControllerConfig:
    base = dict(
        n_samples=3,
        buffer=B,
        kappa=KAPPA,
        kappa_c=KAPPA,
        eps_c=EPS,
        eps_los=EPS,
        sigma_c=SIGMA_C,
        clearance="sdf",
        reference="adaptive",
        blockage="softmin",
    )
    base.update(kw)
    return ControllerConfig(**base)


def _softmin(values, kappa=KAPPA) -> float:
    """Naive ``−(1/κ) log Σ exp(−κ a)``, shifted by the min (plain math)."""
    m = min(values)
    return m - math.log(sum(math.exp(-kappa * (a - m)) for a in values)) / kappa


# ---------------------------------------------------------------------------------------------
# A hand-computed two-cylinder, three-sample world.
#
#   cylinder 1: o = (0, 0, 0),  R = 1, H = 10  -> R̃ = 1.5, z-interval [0, 10]
#   cylinder 2: o = (10, 0, 0), R = 2, H = 4   -> R̃ = 2.5, z-interval [0, 4]
#   x_u = (-4, 3, 10), x_v = (4, 3, 0); S = 3 samples: (-4,3,10), (0,3,5), (4,3,0)
#
# Cylinder 1, every sample inside its z-interval: horizontal distances 5, 3, 5
#   -> Δ = 3.5, 1.5, 3.5.
# Cylinder 2: horizontal distances sqrt(14²+3²)=sqrt(205), sqrt(10²+3²)=sqrt(109),
#   sqrt(6²+3²)=sqrt(45); heights above the top (4): 6, 1, 0 (z = 0 lies in [0, 4])
#   -> Δ = hypot(sqrt(205)-2.5, 6), hypot(sqrt(109)-2.5, 1), sqrt(45)-2.5.
# Every sample is outside both cylinders, so "sdf" and "printed" agree here.
# ---------------------------------------------------------------------------------------------

CYL2 = Cylinders(
    centers=np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]]),
    radii=np.array([1.0, 2.0]),
    heights=np.array([10.0, 4.0]),
)
XU = np.array([-4.0, 3.0, 10.0])
XV = np.array([4.0, 3.0, 0.0])

D1 = [3.5, 1.5, 3.5]
D2 = [
    math.hypot(math.sqrt(205.0) - 2.5, 6.0),
    math.hypot(math.sqrt(109.0) - 2.5, 1.0),
    math.sqrt(45.0) - 2.5,
]
DMIN = [_softmin(D1), _softmin(D2)]  # eq. 14
DU = _softmin([D1[0], D2[0]])  # eq. 19, agent clearances at x_u = sample 1
DV = _softmin([D1[2], D2[2]])  # eq. 19, at x_v = sample 3
CU = 1.0 / (DU + EPS)  # eq. 20
CV = 1.0 / (DV + EPS)


def _xc(cu: float, cv: float) -> list[float]:
    return [(cu * a + cv * b) / (cu + cv) for a, b in zip(XU, XV, strict=True)]  # eq. 15


def _weights(xc: list[float]) -> list[float]:
    out = []
    for o in ([0.0, 0.0, 0.0], [10.0, 0.0, 0.0]):
        r2 = sum((oi - ci) ** 2 for oi, ci in zip(o, xc, strict=True))
        out.append(math.exp(-r2 / (2.0 * SIGMA_C**2)))  # eq. 21
    return out


@pytest.mark.parametrize("clearance", ["sdf", "printed"])
def test_hand_case_delta_min_eq14(clearance):
    """Eq. 14: Δ_i^min is the soft-min over the three samples of each cylinder's clearance."""
    a = assess_los(XU, XV, CYL2, _cfg(clearance=clearance))
    assert a.delta_min.shape == (2,)
    assert a.delta_min[0] == pytest.approx(DMIN[0], abs=1e-12)
    assert a.delta_min[1] == pytest.approx(DMIN[1], abs=1e-12)
    # Δ_1^min = 1.5 − 0.1 log(1 + 2 e^{−20}), just below the hard min 1.5.
    assert a.delta_min[0] == pytest.approx(1.5 - 0.1 * math.log(1 + 2 * math.exp(-20)), abs=1e-14)


def test_hand_case_agent_clearance_eqs19_20():
    """Eqs. 19–20: d_k^min = soft-min over obstacles at x_k, c_k = 1/(d_k^min + ε_c)."""
    a = assess_los(XU, XV, CYL2, _cfg())
    assert a.d_min_u == pytest.approx(DU, abs=1e-12)
    assert a.d_min_v == pytest.approx(DV, abs=1e-12)
    assert a.c_u == pytest.approx(CU, rel=1e-12)
    assert a.c_v == pytest.approx(CV, rel=1e-12)


def test_hand_case_reference_point_eq15():
    """Eq. 15: adaptive x_c = (c_u x_u + c_v x_v)/(c_u + c_v); centroid uses c_u = c_v = 1."""
    a = assess_los(XU, XV, CYL2, _cfg())
    np.testing.assert_allclose(a.x_c, _xc(CU, CV), atol=1e-12)
    b = assess_los(XU, XV, CYL2, _cfg(reference="centroid"))
    np.testing.assert_allclose(b.x_c, [0.0, 3.0, 5.0], atol=1e-14)
    assert b.c_u == 1.0 and b.c_v == 1.0


@pytest.mark.parametrize("reference", ["adaptive", "centroid"])
def test_hand_case_weights_phi_eqs21_22_36(reference):
    """Eqs. 21, 22, 36: w_i = exp(−‖o_i − x_c‖²/2σ_c²), Φ = Σ w_i/(Δ_i^min + ε), Φ̄ = Φ/(1+Φ)."""
    a = assess_los(XU, XV, CYL2, _cfg(reference=reference))
    xc = _xc(CU, CV) if reference == "adaptive" else [0.0, 3.0, 5.0]
    w = _weights(xc)
    np.testing.assert_allclose(a.weights, w, rtol=1e-12)
    phi = w[0] / (DMIN[0] + EPS) + w[1] / (DMIN[1] + EPS)
    assert a.phi_los == pytest.approx(phi, rel=1e-12)
    assert a.phi_bar == pytest.approx(phi / (1.0 + phi), rel=1e-12)
    if reference == "centroid":
        # x_c = (0, 3, 5): ‖o_1 − x_c‖² = 34, ‖o_2 − x_c‖² = 134.
        assert a.weights[0] == pytest.approx(math.exp(-34 / 200), rel=1e-12)
        assert a.weights[1] == pytest.approx(math.exp(-134 / 200), rel=1e-12)


@pytest.mark.parametrize("blockage", ["softmin", "exact"])
def test_hand_case_delta_los_and_clear_sigma_eqs23_24(blockage):
    """Eqs. 23–24: Δ_LOS^min = soft-min of the Δ_i^min; a clear segment gives σ_blk = 0."""
    a = assess_los(XU, XV, CYL2, _cfg(blockage=blockage))
    assert a.delta_los_min == pytest.approx(_softmin(DMIN), abs=1e-12)
    assert a.sigma_blk == 0.0


# ---------------------------------------------------------------------------------------------
# A segment straight through the axis of one cylinder: o = 0, R = 1, H = 10, b = 0.5.
# x_u = (-5, 0, 5), x_v = (5, 0, 5); samples (-5,0,5), (0,0,5), (5,0,5).
# sdf: 3.5, max(-1.5, max(0-5, 5-10)) = -1.5, 3.5. printed: 3.5, sqrt(1.5² + 0²) = 1.5, 3.5.
# The exact min clearance of the segment is -1.5 = -(R + b): σ_exact = ε + R + b.
# ---------------------------------------------------------------------------------------------

CYL1 = Cylinders(np.array([[0.0, 0.0, 0.0]]), np.array([1.0]), np.array([10.0]))
AU = np.array([-5.0, 0.0, 5.0])
AV = np.array([5.0, 0.0, 5.0])


def test_blockage_softmin_through_axis_eq24():
    """Eq. 24: σ_blk = max(0, ε − Δ_LOS^min) with the soft-min of (3.5, −1.5, 3.5)."""
    a = assess_los(AU, AV, CYL1, _cfg(blockage="softmin"))
    dmin = _softmin([3.5, -1.5, 3.5])
    assert a.delta_min[0] == pytest.approx(dmin, abs=1e-12)
    assert a.delta_los_min == pytest.approx(dmin, abs=1e-12)  # one obstacle: soft-min of one
    assert a.sigma_blk == pytest.approx(EPS - dmin, abs=1e-12)
    assert a.sigma_blk == pytest.approx(EPS + 1.5, abs=1e-12)


def test_blockage_exact_through_axis_spec7():
    """spec §7.9: exact σ_blk = max(0, ε − min segment clearance) = ε + R + b through the axis."""
    a = assess_los(AU, AV, CYL1, _cfg(blockage="exact", blockage_buffer=B))
    assert a.sigma_blk == pytest.approx(EPS + 1.0 + B, abs=1e-9)
    true = assess_los(AU, AV, CYL1, _cfg(blockage="exact"))  # default: the true cylinder
    assert true.sigma_blk == pytest.approx(EPS + 1.0, abs=1e-9)


@pytest.mark.parametrize(
    ("y", "z", "expected"),
    [
        (0.5, 5.0, EPS + 1.0),  # 0.5 m off the axis: penetration 1.5 − 0.5 = 1.0
        (0.0, 9.7, EPS + 0.3),  # through the axis 0.3 m below the top: sdf = max(−1.5, −0.3)
        (0.0, 10.2, 0.0),  # 0.2 m above the top: clear
        (1.6, 5.0, 0.0),  # passes 0.1 m outside the inflated radius: clear
    ],
)
def test_blockage_exact_penetration_depths_spec7(y, z, expected):
    """spec §7.9: σ_blk (exact) equals ε + penetration depth, and 0 when the segment is clear."""
    a = assess_los(
        np.array([-5.0, y, z]),
        np.array([5.0, y, z]),
        CYL1,
        _cfg(blockage="exact", blockage_buffer=B),
    )
    assert a.sigma_blk == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize(
    ("x_v", "x_u"),
    [
        ([1.3, 0.0, 0.0], [8.0, 0.0, 20.0]),  # the rover 0.2 m inside the buffer, link away from it
        ([0.0, 1.2, 0.0], [0.0, 1.2, 20.0]),  # straight up beside the cylinder, in its buffer
        ([3.0, 0.0, 0.0], [-3.0, 0.0, 40.0]),  # over the top, 3 m clear of its rim
        ([5.0, 1.05, 0.0], [-5.0, 1.05, 5.0]),  # past the side, 5 cm clear of the true radius
    ],
)
def test_blockage_is_zero_whenever_the_true_link_is_clear(x_v, x_u):
    """spec §7.9 / issue 9: σ_blk measures actual blockage, on the true cylinder, so a clear link
    (even inside the buffer, even with the rover in it) never brakes the rover."""
    a, b = np.array(x_u), np.array(x_v)
    assert not segment_intersects(a, b, CYL1).any()
    assert assess_los(a, b, CYL1, _cfg(blockage="exact")).sigma_blk == 0.0


def test_blockage_exact_vs_softmin_near_miss_spec7():
    """spec §7.9: a segment 0.05 m clear of a cylinder gives exact σ_blk = 0, but the eq. 24
    soft-min over 50 samples drops below the true clearance and fires."""
    y = 1.55  # R̃ = 1.5 -> true clearance 0.05 m at x = 0
    xu, xv = np.array([-5.0, y, 5.0]), np.array([5.0, y, 5.0])
    s = 50
    deltas = []
    for ell in range(s):
        x = -5.0 + 10.0 * ell / (s - 1)
        deltas.append(math.hypot(x, y) - 1.5)
    dmin = _softmin(deltas)
    assert dmin < 0.0  # the soft-min lies below the hard min 0.05 (by up to log S / κ)
    soft = assess_los(xu, xv, CYL1, _cfg(n_samples=s, blockage="softmin"))
    assert soft.sigma_blk == pytest.approx(EPS - dmin, abs=1e-12)
    exact = assess_los(xu, xv, CYL1, _cfg(n_samples=s, blockage="exact"))
    assert exact.sigma_blk == 0.0


def test_clamps_phi_nonnegative_finite_inside_spec3():
    """spec §3: Δ_i^min < 0 is clamped at 0 in eq. 22, so Φ_LOS = w/ε (finite, ≥ 0)."""
    a = assess_los(AU, AV, CYL1, _cfg(clearance="sdf"))
    assert a.delta_min[0] < 0.0
    # Both agents at clearance 3.5 -> c_u = c_v, x_c = (0, 0, 5), ‖o − x_c‖² = 25.
    np.testing.assert_allclose(a.x_c, [0.0, 0.0, 5.0], atol=1e-12)
    w = math.exp(-25.0 / 200.0)
    assert a.phi_los == pytest.approx(w / EPS, rel=1e-12)
    assert math.isfinite(a.phi_los) and a.phi_los >= 0.0
    assert 0.0 <= a.phi_bar < 1.0


def test_clearance_printed_vs_sdf_inside_spec3():
    """spec §3: inside a cylinder the printed clearance (eqs. 11–12) is +1.5, the sdf −1.5."""
    p = assess_los(AU, AV, CYL1, _cfg(clearance="printed"))
    s = assess_los(AU, AV, CYL1, _cfg(clearance="sdf"))
    assert p.delta_min[0] == pytest.approx(_softmin([3.5, 1.5, 3.5]), abs=1e-12)
    assert s.delta_min[0] == pytest.approx(_softmin([3.5, -1.5, 3.5]), abs=1e-12)
    w = math.exp(-25.0 / 200.0)
    assert p.phi_los == pytest.approx(w / (_softmin([3.5, 1.5, 3.5]) + EPS), rel=1e-12)
    # The printed metric reads "clear" for eq. 24; the sdf one reads blocked.
    assert assess_los(AU, AV, CYL1, _cfg(clearance="printed")).sigma_blk == 0.0
    assert s.sigma_blk > 1.0


def test_clamp_agent_inside_eq20():
    """spec §3: a vehicle inside a cylinder has d_k^min < 0, clamped in eq. 20: c_k = 1/ε_c."""
    xu = np.array([0.2, 0.0, 5.0])  # sdf = max(0.2 − 1.5, −5) = −1.3
    xv = np.array([20.0, 0.0, 0.0])  # sdf = 18.5
    a = assess_los(xu, xv, CYL1, _cfg())
    assert a.d_min_u == pytest.approx(-1.3, abs=1e-12)
    assert a.c_u == pytest.approx(1.0 / EPS, rel=1e-12)
    assert a.c_v == pytest.approx(1.0 / (18.5 + EPS), rel=1e-12)
    assert math.isfinite(a.phi_los) and a.phi_los >= 0.0


@pytest.mark.parametrize("blockage", ["softmin", "exact"])
def test_empty_obstacles(blockage):
    """Eqs. 22–24 with N = 0: Φ_LOS = 0, Φ̄ = 0, σ_blk = 0, Δ_LOS^min = +inf."""
    a = assess_los(XU, XV, Cylinders.empty(), _cfg(blockage=blockage))
    assert a.phi_los == 0.0
    assert a.phi_bar == 0.0
    assert a.sigma_blk == 0.0
    assert a.delta_los_min == math.inf
    assert a.delta_min.shape == (0,)
    assert a.weights.shape == (0,)


_coord = st.floats(-30.0, 30.0, allow_nan=False)


@settings(deadline=None, max_examples=60)
@given(
    xu=st.tuples(_coord, _coord, st.floats(0.0, 40.0)),
    xv=st.tuples(_coord, _coord, st.just(0.0)),
    clearance=st.sampled_from(["sdf", "printed"]),
    blockage=st.sampled_from(["softmin", "exact"]),
)
def test_phi_bar_range_and_clamps_invariant(xu, xv, clearance, blockage):
    """Eqs. 22, 36 with the spec §3 clamps: Φ_LOS ≥ 0 finite, Φ̄ = Φ/(1+Φ) ∈ [0, 1), σ_blk ≥ 0."""
    xu, xv = np.array(xu), np.array(xv)
    if np.linalg.norm(xu - xv) < 1e-6:
        xu = xu + np.array([0.0, 0.0, 1.0])
    a = assess_los(xu, xv, CYL2, _cfg(n_samples=20, clearance=clearance, blockage=blockage))
    assert math.isfinite(a.phi_los) and a.phi_los >= 0.0
    assert 0.0 <= a.phi_bar < 1.0
    assert a.phi_bar == pytest.approx(a.phi_los / (1.0 + a.phi_los), rel=1e-12)
    assert a.sigma_blk >= 0.0
    assert np.all((a.weights > 0.0) & (a.weights <= 1.0))


def test_phi_decreases_moving_away_sweep():
    """Eqs. 21–22: Φ_LOS decreases strictly as a segment slides away from an obstacle."""
    cfg = ControllerConfig()  # S = 50, the paper's values
    phis = []
    for y in np.linspace(2.5, 30.0, 40):
        a = assess_los(np.array([-10.0, y, 20.0]), np.array([10.0, y, 0.0]), CYL1, cfg)
        phis.append(a.phi_los)
    assert all(p1 > p2 for p1, p2 in itertools.pairwise(phis))
