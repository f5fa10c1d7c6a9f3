"""Tests for ``mjlos.core.modulation`` (eqs. 30–38; spec §5, §6, §7).

Truths: the paper's Table 2 and spec §6's four-place designs (typed in here), eq. 35 and the
eq. 37 kernel evaluated by hand with the math module, and invariants of orthonormal bases and
symmetric matrices.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mjlos.core.config import ControllerConfig
from mjlos.core.modulation import (
    eq35_designs,
    interpolate_eigenvalues,
    kernel_weights,
    modulation_matrix,
    table2_designs,
    uav_basis,
    ugv_basis,
)

ANCHORS = [0.0, 0.2, 0.5, 0.8, 0.99]
ETA = 30.0
DELTA_LAMBDA = 1e-3

# The paper's Table 2 (Section 3.2), typed from the paper: rows Φ̄ = 0, 0.2, 0.5, 0.8, 0.99;
# columns λ_u1 λ_u2 λ_u3 λ_v1 λ_v2.
PAPER_TABLE2 = [
    [1.27, 1.13, 1.39, 1.15, 1.25],
    [1.56, 0.92, 1.66, 1.41, 1.02],
    [1.48, 0.99, 1.75, 1.34, 1.10],
    [1.36, 1.08, 1.80, 1.23, 1.20],
    [1.31, 1.11, 1.77, 1.18, 1.23],
]

# spec §6's four-place solution of W A = T.
SPEC6_DESIGNS = [
    [1.1429, 1.2223, 1.2753, 1.0361, 1.3511],
    [1.6915, 0.8239, 1.7702, 1.5277, 0.9145],
    [1.4730, 0.9955, 1.7442, 1.3339, 1.1061],
    [1.3771, 1.0710, 1.8196, 1.2477, 1.1917],
    [1.2872, 1.1233, 1.7532, 1.1569, 1.2430],
]

Z = np.array([0.0, 0.0, 1.0])


def _uav(*args):
    """``uav_basis`` as (E (3, 3) with the basis as columns, fallback)."""
    *cols, fb = uav_basis(*args)
    return np.column_stack(cols), fb


def _ugv(*args):
    *cols, fb = ugv_basis(*args)
    return np.column_stack(cols), fb


def _kernel(phi: float, anchors=ANCHORS, eta=ETA) -> list[float]:
    """Eq. 37 by hand: w_m = exp(−η(Φ̄ − Φ̄*_m)²) / Σ_j exp(−η(Φ̄ − Φ̄*_j)²)."""
    e = [math.exp(-eta * (phi - a) ** 2) for a in anchors]
    s = sum(e)
    return [x / s for x in e]


def _blend(phi: float, designs, anchors=ANCHORS, eta=ETA, floor=DELTA_LAMBDA) -> list[float]:
    """Eq. 38 by hand: λ_i = max(Σ_m w_m λ_i^(m), δ_λ)."""
    w = _kernel(phi, anchors, eta)
    cols = len(designs[0])
    return [max(sum(w[m] * designs[m][i] for m in range(len(w))), floor) for i in range(cols)]


# ----------------------------------------------------------------------------- eqs. 37–38


def test_table2_designs_reproduce_table2_eq37():
    """spec §6 / eq. 37: with the table2 designs the kernel blend returns Table 2 at the anchors."""
    designs = np.asarray(table2_designs(ETA)).tolist()
    for m, phi in enumerate(ANCHORS):
        got = _blend(phi, designs)
        for i in range(5):
            assert got[i] == pytest.approx(PAPER_TABLE2[m][i], abs=0.005)
        lib = interpolate_eigenvalues(
            phi, np.array(ANCHORS), np.asarray(designs), ETA, DELTA_LAMBDA
        )
        np.testing.assert_allclose(lib, PAPER_TABLE2[m], atol=0.005)


def test_table2_designs_match_spec6():
    """spec §6: the designs equal the four-place numbers printed there (to 1e-4)."""
    np.testing.assert_allclose(table2_designs(ETA), SPEC6_DESIGNS, atol=1e-4, rtol=0)


def test_table2_designs_solve_wa_equals_t():
    """spec §6: A solves W A = T with W_mj = w_j(Φ̄*_m) (W written out by hand)."""
    a = np.asarray(table2_designs(ETA))
    for m, phi in enumerate(ANCHORS):
        w = _kernel(phi)
        for i in range(5):
            assert sum(w[j] * a[j, i] for j in range(5)) == pytest.approx(
                PAPER_TABLE2[m][i], abs=1e-9
            )


def test_kernel_weights_at_zero_hand_eq37():
    """Eq. 37 at Φ̄ = 0: weights ∝ exp(−30·[0, 0.04, 0.25, 0.64, 0.9801])."""
    e = [1.0, math.exp(-1.2), math.exp(-7.5), math.exp(-19.2), math.exp(-29.403)]
    s = sum(e)
    np.testing.assert_allclose(
        kernel_weights(0.0, np.array(ANCHORS), ETA), [x / s for x in e], rtol=1e-12
    )


@settings(deadline=None, max_examples=100)
@given(phi=st.floats(0.0, 1.0))
def test_kernel_weights_sum_to_one_and_peak_nearest_eq37(phi):
    """Eq. 37: the weights are a softmax (positive, sum 1) peaking at the nearest anchor."""
    dist = [abs(phi - a) for a in ANCHORS]
    order = sorted(range(5), key=lambda m: dist[m])
    assume(dist[order[1]] - dist[order[0]] > 1e-9)  # no tie between the two nearest
    w = kernel_weights(phi, np.array(ANCHORS), ETA)
    assert w.shape == (5,)
    assert np.all(w > 0.0)
    assert float(np.sum(w)) == pytest.approx(1.0, abs=1e-12)
    assert int(np.argmax(w)) == order[0]
    np.testing.assert_allclose(w, _kernel(phi), rtol=1e-10, atol=1e-300)


def _eq35_row(phi, l0, al, beta, gamma):
    return [
        l0[0] * (1 + al[0] * math.tanh(beta * phi)),
        l0[1] * (1 - al[1] * phi),
        l0[2] * (1 + al[2] * math.tanh(gamma * phi)),
        l0[3] * (1 + al[3] * math.tanh(beta * phi)),
        l0[4] * (1 - al[4] * phi),
    ]


@pytest.mark.parametrize(
    ("l0", "al", "beta", "gamma"),
    [
        ((1.0,) * 5, (0.5, 0.3, 0.6, 0.4, 0.3), 3.0, 3.0),
        ((1.2, 0.9, 1.1, 1.3, 0.8), (0.2, 0.7, 0.1, 0.5, 0.4), 2.0, 5.0),
    ],
)
def test_eq35_designs_hand_eq35(l0, al, beta, gamma):
    """Eq. 35 evaluated by hand at every anchor, both with λ⁰ = 1 and with other parameters."""
    got = eq35_designs(np.array(ANCHORS), np.array(l0), np.array(al), beta, gamma)
    assert got.shape == (5, 5)
    for m, phi in enumerate(ANCHORS):
        np.testing.assert_allclose(got[m], _eq35_row(phi, l0, al, beta, gamma), rtol=1e-13)


def test_eq35_lambda_one_at_zero_but_blend_is_not_eq35_38():
    """Eq. 35 with λ⁰ = 1 gives λ = 1 at Φ̄ = 0, yet the eq. 37 blend at Φ̄ = 0 is not 1
    (the kernel mixes in the Φ̄* = 0.2 anchor): the documented spec §6 fact."""
    cfg = ControllerConfig(eigen_design="eq35")
    d = eq35_designs(
        np.array(cfg.anchors), np.array(cfg.lambda0), np.array(cfg.alpha), cfg.beta, cfg.gamma
    )
    np.testing.assert_allclose(d[0], [1.0] * 5, atol=0.0)
    lam0 = interpolate_eigenvalues(0.0, np.array(cfg.anchors), d, cfg.eta, cfg.delta_lambda)
    hand = _blend(0.0, d.tolist())
    np.testing.assert_allclose(lam0, hand, rtol=1e-12)
    assert np.all(np.abs(lam0 - 1.0) > 0.0)
    assert abs(lam0[0] - 1.0) > 0.01  # λ_u1(0) ≈ 1.06 with the default α, β


def test_delta_lambda_floor_eq38():
    """Eq. 38: λ = max(Σ w λ^(m), δ_λ); all-negative designs give exactly δ_λ."""
    neg = -np.ones((5, 5))
    for phi in (0.0, 0.3, 0.99):
        lam = interpolate_eigenvalues(phi, np.array(ANCHORS), neg, ETA, DELTA_LAMBDA)
        assert lam.tolist() == [DELTA_LAMBDA] * 5


@settings(deadline=None, max_examples=60)
@given(
    designs=st.lists(
        st.lists(st.floats(-2.0, 2.0), min_size=5, max_size=5), min_size=5, max_size=5
    ),
    phi=st.floats(0.0, 0.999),
)
def test_delta_lambda_floor_random_eq38(designs, phi):
    """Eq. 38: with designs of any sign the interpolated λ ≥ δ_λ and equals the hand blend."""
    lam = interpolate_eigenvalues(phi, np.array(ANCHORS), np.array(designs), ETA, DELTA_LAMBDA)
    assert np.all(lam >= DELTA_LAMBDA)
    np.testing.assert_allclose(lam, _blend(phi, designs), rtol=1e-9, atol=1e-12)


# ----------------------------------------------------------------------------- bases (eqs. 32–33)

_c = st.floats(-50.0, 50.0, allow_nan=False)
_pt = st.tuples(_c, _c, _c)


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / math.sqrt(float(v @ v))


@settings(deadline=None, max_examples=80)
@given(x_u=_pt, x_v=_pt, goal=_pt, fallback=st.booleans())
def test_uav_basis_orthonormal_right_handed_eqs32_33(x_u, x_v, goal, fallback):
    """Eqs. 32–33: E_u orthonormal (EᵀE = I), right-handed, e_u1 towards the goal, e_u2 in the
    plane of e_u1 and d̂ (on d̂'s side) when not in the fallback."""
    x_u, x_v, goal = np.array(x_u), np.array(x_v), np.array(goal)
    assume(np.linalg.norm(goal - x_u) > 1e-3 and np.linalg.norm(x_v - x_u) > 1e-3)
    e, fb = _uav(x_u, x_v, goal, fallback, 1e-3, 1e-2)
    np.testing.assert_allclose(e.T @ e, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.cross(e[:, 0], e[:, 1]), e[:, 2], atol=1e-12)
    assert np.linalg.det(e) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(e[:, 0], _unit(goal - x_u), atol=1e-12)
    d = _unit(x_v - x_u)
    pn = float(np.linalg.norm(d - (d @ e[:, 0]) * e[:, 0]))
    if not fb:
        assert pn > 1e-3
        assert abs(float(d @ e[:, 2])) < 1e-12  # d̂ lies in span(e_u1, e_u2)
        assert float(d @ e[:, 1]) == pytest.approx(pn, abs=1e-12)
    else:
        assert pn <= 1e-2


@settings(deadline=None, max_examples=80)
@given(
    x_u=_pt,
    x_v=st.tuples(_c, _c, st.just(0.0)),
    goal=st.tuples(_c, _c, st.just(0.0)),
    fallback=st.booleans(),
)
def test_ugv_basis_orthonormal(x_u, x_v, goal, fallback):
    """spec §5: E_v orthonormal, e_v1 = t̂_v (eq. 3), e_v2 = the normalised part of P d̂
    orthogonal to e_v1 (or ẑ × e_v1), e_v3 = ẑ.

    spec §5 fixes e_v3 = ẑ *and* e_v2 on d̂'s side, so E_v is right-handed exactly when d̂ lies
    on the left of e_v1 (or in the fallback) and left-handed otherwise; M = EΛEᵀ does not care.
    """
    x_u, x_v, goal = np.array(x_u), np.array(x_v), np.array(goal)
    assume(np.hypot(*(goal - x_v)[:2]) > 1e-3 and np.linalg.norm(x_v - x_u) > 1e-3)
    t_hat = _unit([goal[0] - x_v[0], goal[1] - x_v[1], 0.0])
    e, fb = _ugv(x_u, x_v, t_hat, fallback, 1e-3, 1e-2)
    np.testing.assert_allclose(e.T @ e, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(e[:, 0], t_hat, atol=1e-15)
    assert e[2, 1] == 0.0
    assert e[:, 2].tolist() == [0.0, 0.0, 1.0]
    left = np.array([-t_hat[1], t_hat[0], 0.0])  # ẑ × e_v1
    d = _unit(x_v - x_u)
    q_signed = float(d[0] * left[0] + d[1] * left[1])  # P d̂ minus its e_v1 part, on `left`
    if fb:
        assert abs(q_signed) <= 1e-2
        np.testing.assert_allclose(e[:, 1], left, atol=1e-15)
        assert np.linalg.det(e) == pytest.approx(1.0, abs=1e-12)
    else:
        assert abs(q_signed) > 1e-3
        np.testing.assert_allclose(e[:, 1], math.copysign(1.0, q_signed) * left, atol=1e-12)
        assert np.linalg.det(e) == pytest.approx(math.copysign(1.0, q_signed), abs=1e-12)


def test_uav_basis_fallback_parallel_eq33():
    """Eq. 33 fallback: d̂ ∥ e_u1 = x̂ -> e_u2 = (e_u1 × ẑ)/‖·‖ = −ŷ, e_u3 = e_u1 × e_u2 = −ẑ."""
    e, fb = _uav(
        np.zeros(3), np.array([5.0, 0.0, 0.0]), np.array([10.0, 0.0, 0.0]), False, 1e-3, 1e-2
    )
    assert fb is True
    np.testing.assert_allclose(e[:, 0], [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(e[:, 1], [0.0, -1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(e[:, 2], [0.0, 0.0, -1.0], atol=1e-15)


def test_uav_basis_fallback_oblique_eq33():
    """Eq. 33 fallback for an oblique e_u1 = (3, 4, 5)/√50: e_u2 = (e_u1 × ẑ)/‖e_u1 × ẑ‖."""
    goal = np.array([3.0, 4.0, 5.0])
    e, fb = _uav(np.zeros(3), 2.0 * goal, goal, False, 1e-3, 1e-2)  # UGV behind the goal
    assert fb is True
    e1 = [3.0 / math.sqrt(50.0), 4.0 / math.sqrt(50.0), 5.0 / math.sqrt(50.0)]
    c = [e1[1], -e1[0], 0.0]  # e1 × ẑ = (e1y, −e1x, 0)
    cn = math.hypot(c[0], c[1])
    np.testing.assert_allclose(e[:, 1], [c[0] / cn, c[1] / cn, 0.0], atol=1e-14)
    np.testing.assert_allclose(e.T @ e, np.eye(3), atol=1e-12)


def test_uav_basis_vertical_e1_fallback_spec5():
    """spec §5: vertical e_u1 with d̂ ∥ e_u1 (e_u1 × ẑ = 0) -> a fixed horizontal e_u2,
    still an orthonormal right-handed basis, the same axis for up and down."""
    e_up, fb1 = _uav(
        np.zeros(3), np.array([0.0, 0.0, -5.0]), np.array([0.0, 0.0, 10.0]), False, 1e-3, 1e-2
    )
    e_dn, fb2 = _uav(
        np.array([1.0, 2.0, 30.0]),
        np.array([1.0, 2.0, 0.0]),
        np.array([1.0, 2.0, 20.0]),
        False,
        1e-3,
        1e-2,
    )
    for e, fb, s in ((e_up, fb1, 1.0), (e_dn, fb2, -1.0)):
        assert fb is True
        np.testing.assert_allclose(e[:, 0], [0.0, 0.0, s], atol=1e-15)
        assert e[2, 1] == 0.0
        np.testing.assert_allclose(e.T @ e, np.eye(3), atol=1e-12)
        assert np.linalg.det(e) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(e_up[:, 1], e_dn[:, 1], atol=0.0)


def test_ugv_basis_fallback_eq33():
    """spec §5: P d̂ ∥ e_v1 -> e_v2 = ẑ × e_v1; for e_v1 = (0.6, 0.8, 0) that is (−0.8, 0.6, 0)."""
    t = np.array([0.6, 0.8, 0.0])
    x_v = np.zeros(3)
    x_u = np.array([-6.0, -8.0, 20.0])  # UAV straight behind, above: P d̂ ∥ t̂
    e, fb = _ugv(x_u, x_v, t, False, 1e-3, 1e-2)
    assert fb is True
    np.testing.assert_allclose(e[:, 1], [-0.8, 0.6, 0.0], atol=1e-15)
    np.testing.assert_allclose(e[:, 2], [0.0, 0.0, 1.0], atol=0.0)


# ----------------------------------------------------------------------------- hysteresis (spec §5)

D_IN, D_OUT = 1e-3, 1e-2
# Projection norms ‖p‖ = sin θ: start between, dip below δ_in, oscillate between, jump above
# δ_out, oscillate between again. Expected flag after each step, starting from False.
SINES = [5e-3, 5e-4, 2e-3, 8e-3, 3e-3, 9e-3, 2e-2, 8e-3, 2e-3, 9e-3, 1.5e-3, 5e-4, 9.5e-3, 0.5]
FLAGS = [False, True, True, True, True, True, False, False, False, False, False, True, True, False]


def test_uav_basis_hysteresis_spec5():
    """spec §5: d̂ rotated off e_u1 by θ, ‖p‖ = sin θ: the fallback enters only below δ_in,
    leaves only above δ_out and never toggles while δ_in ≤ ‖p‖ ≤ δ_out."""
    x_u = np.zeros(3)
    goal = np.array([10.0, 0.0, 0.0])  # e_u1 = x̂
    flag = False
    for s, want in zip(SINES, FLAGS, strict=True):
        th = math.asin(s)
        x_v = np.array([5.0 * math.cos(th), 5.0 * math.sin(th), 0.0])
        e, flag = _uav(x_u, x_v, goal, flag, D_IN, D_OUT)
        assert flag is want, s
        # fallback: e_u2 = x̂ × ẑ = −ŷ; otherwise p/‖p‖ = +ŷ
        np.testing.assert_allclose(e[:, 1], [0.0, -1.0 if want else 1.0, 0.0], atol=1e-12)


def test_ugv_basis_hysteresis_spec5():
    """spec §5: the same hysteresis for the UGV basis, ‖q‖ = sin θ of the horizontal d̂."""
    x_v = np.zeros(3)
    t = np.array([1.0, 0.0, 0.0])
    flag = False
    for s, want in zip(SINES, FLAGS, strict=True):
        th = math.asin(s)
        x_u = -np.array([5.0 * math.cos(th), 5.0 * math.sin(th), 0.0])  # d̂ = (cos θ, sin θ, 0)
        e, flag = _ugv(x_u, x_v, t, flag, D_IN, D_OUT)
        assert flag is want, s
        np.testing.assert_allclose(e[:, 1], [0.0, 1.0, 0.0], atol=1e-12)


# ----------------------------------------------------------------------------- eqs. 30–31


def _random_basis(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 2] = -q[:, 2]
    return q


@settings(deadline=None, max_examples=50)
@given(seed=st.integers(0, 2**31 - 1), lam=st.lists(st.floats(1e-3, 3.0), min_size=3, max_size=3))
def test_modulation_matrix_eigen_eq31(seed, lam):
    """Eq. 31: M = E Λ Eᵀ is symmetric, eigvalsh(M) = sorted Λ and M e_i = λ_i e_i."""
    e = _random_basis(np.random.default_rng(seed))
    m = modulation_matrix(e, np.array(lam))
    np.testing.assert_allclose(m, m.T, atol=1e-14)
    np.testing.assert_allclose(np.linalg.eigvalsh(m), sorted(lam), atol=1e-12)
    for i in range(3):
        np.testing.assert_allclose(m @ e[:, i], lam[i] * e[:, i], atol=1e-12)


@settings(deadline=None, max_examples=50)
@given(
    x_u=_pt,
    x_v=st.tuples(_c, _c, st.just(0.0)),
    goal=st.tuples(_c, _c, st.just(0.0)),
    fx=_c,
    fy=_c,
    lam=st.lists(st.floats(1e-3, 3.0), min_size=2, max_size=2),
)
def test_ugv_modulation_keeps_ground_plane(x_u, x_v, goal, fx, fy, lam):
    """spec §5: λ_v3 = 1 with e_v3 = ẑ -> for horizontal f, (M_v f)_z == 0 exactly."""
    x_u, x_v, goal = np.array(x_u), np.array(x_v), np.array(goal)
    assume(np.hypot(*(goal - x_v)[:2]) > 1e-3 and np.linalg.norm(x_v - x_u) > 1e-3)
    t_hat = _unit([goal[0] - x_v[0], goal[1] - x_v[1], 0.0])
    e, _ = _ugv(x_u, x_v, t_hat, False, 1e-3, 1e-2)
    m = modulation_matrix(e, np.array([lam[0], lam[1], 1.0]))
    v = m @ np.array([fx, fy, 0.0])
    assert v[2] == 0.0


# ----------------------------------------------------------------------------- spec §7.1 defect


@settings(deadline=None, max_examples=60)
@given(x_u=_pt, x_v=_pt, goal=_pt, phi=st.floats(0.0, 0.999))
def test_paper_defect_modulation_only_rescales_uav_spec7(x_u, x_v, goal, phi):
    """spec §7.1: f_u = −μ(x_u − x_u^g) ∥ e_u1, so M_u f_u = λ_u1 f_u: (M f) × f vanishes
    (to 1e-12, relative to ‖M f‖‖f‖) — Algorithm 1 alone never turns the UAV."""
    x_u, x_v, goal = np.array(x_u), np.array(x_v), np.array(goal)
    assume(np.linalg.norm(goal - x_u) > 1e-2 and np.linalg.norm(x_v - x_u) > 1e-2)
    f = -1.2 * (x_u - goal)
    e, _ = _uav(x_u, x_v, goal, False, 1e-3, 1e-2)
    lam = _blend(phi, PAPER_TABLE2)[:3]
    mf = modulation_matrix(e, np.array(lam)) @ f
    cross = np.cross(mf, f) / (np.linalg.norm(mf) * np.linalg.norm(f))
    assert float(np.linalg.norm(cross)) < 1e-12
    np.testing.assert_allclose(mf, lam[0] * f, rtol=1e-12, atol=1e-12 * np.linalg.norm(f))


@settings(deadline=None, max_examples=40)
@given(
    x_u=_pt,
    x_v=st.tuples(_c, _c, st.just(0.0)),
    goal=st.tuples(_c, _c, st.just(0.0)),
    phi=st.floats(0.0, 0.999),
)
def test_paper_defect_modulation_only_rescales_ugv_spec7(x_u, x_v, goal, phi):
    """spec §7.1: the same for the UGV: f_v ∥ e_v1 = t̂_v, so M_v f_v = λ_v1 f_v."""
    x_u, x_v, goal = np.array(x_u), np.array(x_v), np.array(goal)
    assume(np.hypot(*(goal - x_v)[:2]) > 1e-2 and np.linalg.norm(x_v - x_u) > 1e-2)
    f = -1.2 * (x_v - goal)
    t_hat = _unit([goal[0] - x_v[0], goal[1] - x_v[1], 0.0])
    e, _ = _ugv(x_u, x_v, t_hat, False, 1e-3, 1e-2)
    lv = _blend(phi, PAPER_TABLE2)[3:]
    mf = modulation_matrix(e, np.array([lv[0], lv[1], 1.0])) @ f
    cross = np.cross(mf, f) / (np.linalg.norm(mf) * np.linalg.norm(f))
    assert float(np.linalg.norm(cross)) < 1e-12
