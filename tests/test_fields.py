"""Tests for ``mjlos.core.fields`` (eqs. 1, 3–7, 25–29; spec §7.4 derived goal, §7.2 distance term).

Expected values are hand computations written out with plain arithmetic (math module), on
inputs picked so the numbers are easy (3-4-5 triangles and the like).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjlos.core.config import ControllerConfig
from mjlos.core.fields import (
    ahead_push,
    distance_term,
    handover_weight,
    nominal_field,
    recovery_terms,
    ugv_forward,
)
from mjlos.core.geometry import Cylinders
from mjlos.core.viewpoint import spot

# ----------------------------------------------------------------------------- eq. 1 + cruise


def test_nominal_field_eq1_no_cruise():
    """Eq. 1: f = −μ(x − x^g); x − x^g = (−3, −4, 0), μ = 1.2 -> (3.6, 4.8, 0)."""
    f = nominal_field(np.array([1.0, 2.0, 3.0]), np.array([4.0, 6.0, 3.0]), 1.2, math.inf)
    np.testing.assert_allclose(f, [3.6, 4.8, 0.0], atol=1e-14)


def test_nominal_field_cruise_saturates_above():
    """spec §7.3: ‖f‖ = 6 > cruise 2.5 -> f rescaled to norm 2.5, direction (0.6, 0.8, 0)."""
    f = nominal_field(np.array([1.0, 2.0, 3.0]), np.array([4.0, 6.0, 3.0]), 1.2, 2.5)
    np.testing.assert_allclose(f, [1.5, 2.0, 0.0], atol=1e-14)
    assert math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2) == pytest.approx(2.5, rel=1e-14)


def test_nominal_field_cruise_unchanged_below():
    """spec §7.3: ‖f‖ = 6 ≤ cruise 10 -> f unchanged from eq. 1."""
    f = nominal_field(np.array([1.0, 2.0, 3.0]), np.array([4.0, 6.0, 3.0]), 1.2, 10.0)
    np.testing.assert_allclose(f, [3.6, 4.8, 0.0], atol=1e-14)


@settings(deadline=None, max_examples=50)
@given(
    x=st.tuples(*[st.floats(-100, 100)] * 3),
    g=st.tuples(*[st.floats(-100, 100)] * 3),
    cruise=st.floats(0.1, 20.0),
)
def test_nominal_field_cruise_invariant(x, g, cruise):
    """Eq. 1 + spec §7.3: ‖f‖ = min(μ‖x − x^g‖, cruise) and f ∥ (x^g − x), same sense."""
    mu = 1.2
    f = nominal_field(np.array(x), np.array(g), mu, cruise)
    d = [gi - xi for gi, xi in zip(g, x, strict=True)]
    dn = math.sqrt(sum(c * c for c in d))
    fn = math.sqrt(sum(float(c) ** 2 for c in f))
    assert fn == pytest.approx(min(mu * dn, cruise), rel=1e-9, abs=1e-12)
    if dn > 1e-9:
        for fi, di in zip(f, d, strict=True):
            assert fi == pytest.approx(fn * di / dn, rel=1e-9, abs=1e-9)


# ----------------------------------------------------------------------------- eq. 3


def test_ugv_forward_eq3():
    """Eq. 3: t̂_v = P(x^g − x)/‖·‖; (3, 4, 7) − 0 -> (0.6, 0.8, 0), the z of the goal ignored."""
    t = ugv_forward(np.array([0.0, 0.0, 0.0]), np.array([3.0, 4.0, 7.0]))
    np.testing.assert_allclose(t, [0.6, 0.8, 0.0], atol=1e-15)


def test_ugv_forward_at_goal_eq3():
    """Eq. 3: at the goal (horizontally) t̂_v = [1, 0, 0]."""
    t = ugv_forward(np.array([2.0, -1.0, 0.0]), np.array([2.0, -1.0, 5.0]))
    assert list(t) == [1.0, 0.0, 0.0]


# ----------------------------------------------------------------------------- eqs. 4–6


def test_ahead_push_zero_when_ahead_eqs4_6():
    """Eqs. 4–6: s_f = t̂·P(x_u − x_v) = 5 > 0 -> σ_f = 0, push = 0."""
    push, sigma = ahead_push(np.array([5.0, 3.0, 20.0]), np.zeros(3), np.array([1.0, 0.0, 0.0]))
    assert sigma == 0.0
    assert list(push) == [0.0, 0.0, 0.0]


def test_ahead_push_behind_eqs4_6():
    """Eqs. 4–6: s_f = −3 -> σ_f = −s_f = 3, push = 3 t̂ = (3, 0, 0)."""
    push, sigma = ahead_push(np.array([-3.0, 1.0, 20.0]), np.zeros(3), np.array([1.0, 0.0, 0.0]))
    assert sigma == pytest.approx(3.0, abs=1e-15)
    np.testing.assert_allclose(push, [3.0, 0.0, 0.0], atol=1e-15)


def test_ahead_push_behind_oblique_eqs4_6():
    """Eqs. 4–6: t̂ = (0.6, 0.8, 0), P(x_u − x_v) = (−5, −5, ·): s_f = −3 − 4 = −7, push = 7 t̂.

    The vertical offset plays no part in s_f (eq. 4 projects with P)."""
    x_v = np.array([1.0, 1.0, 0.0])
    x_u = np.array([-4.0, -4.0, 30.0])
    push, sigma = ahead_push(x_u, x_v, np.array([0.6, 0.8, 0.0]))
    assert sigma == pytest.approx(7.0, abs=1e-13)
    np.testing.assert_allclose(push, [4.2, 5.6, 0.0], atol=1e-13)


# ----------------------------------------------------------------------------- distance term


def test_distance_term_spec7():
    """spec §7.2: −k_d e_d r̂; x_u − x_v = (3, 0, 4): ‖·‖ = 5, e_d = 5 − 20 = −15,
    r̂ = (0.6, 0, 0.8) -> −0.5 (−15) r̂ = (4.5, 0, 6.0) (pushes apart when too close)."""
    term, e_d = distance_term(np.array([3.0, 0.0, 4.0]), np.zeros(3), 20.0, 0.5)
    assert e_d == pytest.approx(-15.0, abs=1e-14)
    np.testing.assert_allclose(term, [4.5, 0.0, 6.0], atol=1e-13)


def test_distance_term_too_far_and_zero_gain():
    """spec §7.2: e_d > 0 pulls together; k_d = 0 gives Algorithm 1 (zero term)."""
    x_u, x_v = np.array([0.0, 30.0, 40.0]), np.zeros(3)  # distance 50, e_d = 30
    term, e_d = distance_term(x_u, x_v, 20.0, 0.1)
    assert e_d == pytest.approx(30.0, abs=1e-13)
    np.testing.assert_allclose(term, [0.0, -0.1 * 30 * 0.6, -0.1 * 30 * 0.8], atol=1e-13)
    term0, _ = distance_term(x_u, x_v, 20.0, 0.0)
    np.testing.assert_allclose(term0, [0.0, 0.0, 0.0], atol=0.0)


# ----------------------------------------------------------------------------- derived goal


def derived_uav_goal(x_v, goal_v, goal_u, t_hat, lead, altitude, radius):
    """The straight-ahead goal as the step composes it (uav_goal="ahead"): the spot ``lead``
    ahead at ``altitude``, blended into the final goal by the handover weight."""
    g = np.array(spot(x_v, t_hat, lead, 0.0, altitude))
    h = handover_weight(x_v, goal_v, radius)
    return (1.0 - h) * g + h * np.asarray(goal_u)


GOAL_U = np.array([120.0, 40.0, 15.0])
T_X = np.array([1.0, 0.0, 0.0])
LEAD30 = math.sqrt(30.0**2 - 20.0**2)  # the lead of d_d = 30 m at 20 m altitude


def test_derived_goal_ahead_distance_spec7():
    """spec §7.4: d_d = 30, z = 20 -> ℓ = sqrt(900 − 400) = sqrt(500) ≈ 22.36 m ahead along t̂."""
    g = derived_uav_goal(np.zeros(3), np.array([100.0, 0.0, 0.0]), GOAL_U, T_X, LEAD30, 20.0, 10.0)
    ell = math.sqrt(30.0**2 - 20.0**2)
    assert ell == pytest.approx(22.36, abs=0.005)
    np.testing.assert_allclose(g, [ell, 0.0, 20.0], atol=1e-12)


def test_derived_goal_oblique_and_overhead_spec7():
    """spec §7.4: g = P x_v + ℓ t̂ + z ẑ for an oblique t̂; ℓ = 0 is overhead."""
    x_v = np.array([5.0, -2.0, 0.3])  # P removes the rover's z
    t = np.array([0.6, 0.8, 0.0])
    g = derived_uav_goal(x_v, np.array([500.0, 500.0, 0.0]), GOAL_U, t, 20.0, 15.0, 10.0)
    np.testing.assert_allclose(g, [5.0 + 20.0 * 0.6, -2.0 + 20.0 * 0.8, 15.0], atol=1e-12)
    g0 = derived_uav_goal(x_v, np.array([500.0, 500.0, 0.0]), GOAL_U, t, 0.0, 20.0, 10.0)
    np.testing.assert_allclose(g0, [5.0, -2.0, 20.0], atol=1e-12)


def test_derived_goal_handover_endpoints_spec7():
    """spec §7.4 handover: UGV at its goal -> final UAV goal; beyond the radius -> pure derived."""
    goal_v = np.array([100.0, 0.0, 0.0])
    at = derived_uav_goal(goal_v.copy(), goal_v, GOAL_U, T_X, LEAD30, 20.0, 10.0)
    np.testing.assert_allclose(at, GOAL_U, atol=1e-12)
    ell = math.sqrt(500.0)
    for dist in (10.0, 10.5, 50.0):  # at or beyond handover_radius = 10
        x_v = np.array([100.0 - dist, 0.0, 0.0])
        g = derived_uav_goal(x_v, goal_v, GOAL_U, T_X, LEAD30, 20.0, 10.0)
        np.testing.assert_allclose(g, [100.0 - dist + ell, 0.0, 20.0], atol=1e-12)


def test_derived_goal_zero_handover_radius_spec7():
    """spec §7.4 / config: "hands over to the final goal within handover_radius". With radius 0
    (allowed, ≥ 0) the UGV is "within" only at its goal, so 50 m away the goal is the pure
    derived one — the limit of radius → 0⁺, which a tiny positive radius gives."""
    goal_v = np.array([100.0, 0.0, 0.0])
    x_v = np.array([50.0, 0.0, 0.0])
    expected = [50.0 + math.sqrt(500.0), 0.0, 20.0]
    tiny = derived_uav_goal(x_v, goal_v, GOAL_U, T_X, LEAD30, 20.0, 1e-9)
    np.testing.assert_allclose(tiny, expected, atol=1e-12)
    zero = derived_uav_goal(x_v, goal_v, GOAL_U, T_X, LEAD30, 20.0, 0.0)
    np.testing.assert_allclose(zero, expected, atol=1e-12)
    at = derived_uav_goal(goal_v.copy(), goal_v, GOAL_U, T_X, LEAD30, 20.0, 0.0)
    np.testing.assert_allclose(at, GOAL_U, atol=1e-12)


def test_derived_goal_handover_blend_continuous_spec7():
    """spec §7.4: between the endpoints the goal moves continuously (no jump on any small step)
    and at half the radius it lies between the derived and final goals."""
    goal_v = np.array([100.0, 0.0, 0.0])
    ell = math.sqrt(500.0)
    xs = np.linspace(80.0, 100.0, 2001)  # step 0.01 m across the handover zone [90, 100]
    gs = [
        np.array(derived_uav_goal(np.array([x, 0.0, 0.0]), goal_v, GOAL_U, T_X, LEAD30, 20.0, 10.0))
        for x in xs
    ]
    # Lipschitz bound: the derived part moves 1:1 with x_v, the blend moves at most
    # ‖g_derived − g_final‖/radius per metre (≤ (|100+ℓ−120| + 40 + 5)/10 + 1 < 10 per metre).
    jumps = [float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(gs)]
    assert max(jumps) < 10.0 * 0.01 + 1e-9
    mid = gs[1500]  # x = 95: 5 m from the goal
    derived_mid = np.array([95.0 + ell, 0.0, 20.0])
    lo = np.minimum(derived_mid, GOAL_U) - 1e-9
    hi = np.maximum(derived_mid, GOAL_U) + 1e-9
    assert np.all((mid >= lo) & (mid <= hi))
    assert not np.allclose(mid, derived_mid) and not np.allclose(mid, GOAL_U)


# ----------------------------------------------------------------------------- eqs. 25–29

OBS = Cylinders(
    centers=np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]]),
    radii=np.array([1.0, 2.0]),
    heights=np.array([10.0, 4.0]),
)


def test_recovery_terms_eqs25_29():
    """Eqs. 25–29 by hand: π = softmax(−κΔ), ō = Σπ o, n̂ = P(x_c − ō)/(‖·‖ + ε_n),
    f_add = μσ(n̂ + ẑ)/‖n̂ + ẑ‖, ρ = tanh(κσ)."""
    kappa, mu, eps_n, sigma = 10.0, 1.2, 1e-6, 0.05
    delta = np.array([-0.2, 0.3])
    x_c = np.array([3.0, 4.0, 5.0])
    e1, e2 = math.exp(2.0), math.exp(-3.0)  # exp(−κ Δ_i)
    pi1, pi2 = e1 / (e1 + e2), e2 / (e1 + e2)  # eq. 25
    ob = [pi1 * 0.0 + pi2 * 10.0, 0.0, 0.0]  # eq. 26
    dx, dy = 3.0 - ob[0], 4.0 - ob[1]
    nn = math.hypot(dx, dy) + eps_n
    n_hat = [dx / nn, dy / nn, 0.0]  # eq. 27
    u = [n_hat[0], n_hat[1], 1.0]
    un = math.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
    expected = [mu * sigma * c / un for c in u]  # eq. 28
    f_add, rho = recovery_terms(delta, x_c, OBS.table(), sigma, kappa, mu, eps_n)
    np.testing.assert_allclose(f_add, expected, rtol=1e-12, atol=1e-15)
    assert rho == pytest.approx(math.tanh(kappa * sigma), rel=1e-14)  # eq. 29
    # Sanity on the hand numbers: ‖f_add‖ = μσ, pointing 45° up (n̂ is unit to 1e-6).
    assert math.sqrt(sum(c * c for c in f_add)) == pytest.approx(mu * sigma, rel=1e-12)
    assert f_add[2] == pytest.approx(mu * sigma / math.sqrt(2.0), rel=1e-6)


def test_recovery_terms_single_obstacle_direction_eqs26_28():
    """Eqs. 26–28 with one obstacle: ō = o, n̂ = (0.6, 0.8, 0) for x_c − o = (3, 4, ·),
    direction (0.6, 0.8, 1)/sqrt(2)."""
    obs = Cylinders(np.array([[0.0, 0.0, 0.0]]), np.array([1.0]), np.array([10.0]))
    f_add, rho = recovery_terms(
        np.array([-1.0]), np.array([3.0, 4.0, 7.0]), obs.table(), 1.0, 10.0, 2.0, 0.0
    )
    s = math.sqrt(0.36 + 0.64 + 1.0)
    np.testing.assert_allclose(f_add, [2.0 * 0.6 / s, 2.0 * 0.8 / s, 2.0 / s], rtol=1e-12)
    assert rho == pytest.approx(math.tanh(10.0), rel=1e-14)


def test_recovery_terms_zero_when_clear_eq29():
    """Eqs. 28–29: σ_blk = 0 -> no escape term and ρ = 0 (the UGV is not braked)."""
    f_add, rho = recovery_terms(
        np.array([0.4, 3.0]), np.array([3.0, 4.0, 5.0]), OBS.table(), 0.0, 10.0, 1.2, 1e-6
    )
    assert list(f_add) == [0.0, 0.0, 0.0]
    assert rho == 0.0


def test_d_d_is_the_distance_of_lead_and_altitude_spec7():
    """d_d = hypot(lead, altitude): Table 3's 20 m is lead 0 at 20 m (overhead); 10 m ahead at
    20 m is sqrt(500); the paper's Fig. 8 (15 m, d_d = 30) sits at sqrt(675) m."""
    assert ControllerConfig(lead=0.0, altitude=20.0).d_d == 20.0
    assert ControllerConfig(lead=10.0, altitude=20.0).d_d == pytest.approx(math.sqrt(500.0))
    from mjlos.core.missions import MISSIONS

    assert MISSIONS["fig8"].altitude == pytest.approx(math.sqrt(30.0**2 - 15.0**2))
    assert MISSIONS["fig8"].d_d == pytest.approx(30.0)
    assert MISSIONS["fig7"].d_d == pytest.approx(20.0)
