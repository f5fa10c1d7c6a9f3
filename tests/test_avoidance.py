"""Obstacle modulation (spec §7.1): impenetrability, tangency, locality, the away rule."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mjlos.core.avoidance import (
    _CLOSER,
    _H_NEGLIGIBLE,
    acting_weights_into,
    avoidance_weights,
    avoidance_weights_into,
    modulate_obstacles,
)
from mjlos.core.geometry import Cylinders, signed_distance, signed_distance_gradient

ARGS = dict(buffer=0.0, gamma_scale=1.0, tangent_bias=1.0, away_taper=0.1)
ONE = Cylinders([[0.0, 0.0, 0.0]], [2.0], [10.0])


def test_weights_two_obstacles_match_formula():
    """w_1 = (Γ_2 − 1)/((Γ_1 − 1) + (Γ_2 − 1)) for two obstacles (Khansari-Zadeh & Billard 2012)."""
    w = avoidance_weights(np.array([2.0, 4.0]))
    assert np.allclose(w, [3.0 / 4.0, 1.0 / 4.0])


def test_weights_on_boundary_take_all():
    assert np.array_equal(avoidance_weights(np.array([1.0, 3.0, 5.0])), [1.0, 0.0, 0.0])


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 400),
    seed=st.integers(0, 2**32 - 1),
    ties=st.booleans(),
    elevated=st.integers(0, 30),
)
def test_acting_weights_are_the_full_product_where_they_can_act(n, seed, ties, elevated):
    """The O(K N) weights equal the O(N²) product bit for bit wherever a cylinder can act, and
    where one is written 0 the full product's gain w_i/Γ_i is below the negligible gain."""
    rng = np.random.default_rng(seed)
    g = rng.uniform(0.0, 300.0, n) ** 2 / 300.0  # many near, a long tail
    if ties:
        g = np.round(g)  # equal distances, and some on the boundary (g = 0)
    g[: min(elevated, n)] = np.inf  # the rover's elevated cylinders: Γ = inf
    full, fast = np.empty(n), np.empty(n)
    avoidance_weights_into(g, full)
    acting_weights_into(g, fast)
    kept = fast != 0.0
    assert np.array_equal(fast[kept], full[kept], equal_nan=True)
    assert np.all(~(full[~kept] / (1.0 + g[~kept]) > _H_NEGLIGIBLE))
    if n > _CLOSER + 1 and np.all(g > 0):
        assert kept.sum() >= min(_CLOSER + 1, np.isfinite(g).sum())  # the nearest always kept


@settings(max_examples=200, deadline=None)
@given(
    ang=st.floats(0, 2 * np.pi),
    z=st.floats(0.5, 9.5),
    fx=st.floats(-3, 3),
    fy=st.floats(-3, 3),
    fz=st.floats(-1, 1),
)
def test_no_normal_velocity_into_obstacle_on_boundary(ang, z, fx, fy, fz):
    """On the surface (Γ = 1) the normal component pointing inwards is removed (λ_n = 0)."""
    x = np.array([2.0 * np.cos(ang), 2.0 * np.sin(ang), z])
    f = np.array([fx, fy, fz])
    v = modulate_obstacles(x, f, ONE, planar=False, **ARGS)
    n = np.array([np.cos(ang), np.sin(ang), 0.0])
    assert v @ n >= -1e-9


@settings(max_examples=200, deadline=None)
@given(ang=st.floats(0, 2 * np.pi), d=st.floats(0.01, 3.0), speed=st.floats(0.1, 9.9))
def test_single_step_stays_outside(ang, d, speed):
    """A step x + Δt v towards the obstacle stays outside when v Δt < ℓ_Γ (docs/method.md)."""
    n = np.array([np.cos(ang), np.sin(ang), 0.0])
    x = (2.0 + d) * n + [0, 0, 5.0]
    f = -speed * n + 0.01 * np.array([-n[1], n[0], 0.0])
    v = modulate_obstacles(x, f, ONE, planar=False, **ARGS)
    v = v * min(1.0, 10.0 / np.linalg.norm(v))
    assert signed_distance(x + 0.1 * v, ONE)[0] > 0


def test_far_from_obstacle_nearly_unchanged():
    """The modulation fades with distance: ‖M f − f‖/‖f‖ ≈ 2/Γ far away, and falls monotonically."""
    f = np.array([-1.0, 0.0, 0.0])
    errs = []
    for d in (1.0, 5.0, 20.0, 100.0):
        x = np.array([2.0 + d, 0.3, 5.0])
        errs.append(np.linalg.norm(modulate_obstacles(x, f, ONE, planar=False, **ARGS) - f))
    assert all(a > b for a, b in zip(errs, errs[1:]))
    assert errs[-1] < 0.05


def test_moving_away_is_unmodulated():
    """No modulation once the flow points away by more than the taper (f̂·n ≥ away_taper)."""
    x = np.array([3.0, 0.0, 5.0])
    f = np.array([1.0, 0.5, 0.0])
    assert np.array_equal(modulate_obstacles(x, f, ONE, planar=False, **ARGS), f)


def test_head_on_escapes_tangentially():
    """Exactly head-on, the tangent bias gives a tangential (counter-clockwise) velocity."""
    x = np.array([3.0, 0.0, 5.0])
    v = modulate_obstacles(x, np.array([-2.0, 0.0, 0.0]), ONE, planar=False, **ARGS)
    assert v[1] > 0.1  # ẑ × n = +y at n = +x
    no_bias = modulate_obstacles(
        x, np.array([-2.0, 0.0, 0.0]), ONE, planar=False, **{**ARGS, "tangent_bias": 0.0}
    )
    assert abs(no_bias[1]) < 1e-12


def test_tangent_on_boundary_is_amplified():
    """A tangential flow on the surface is amplified by λ_t = 1 + 1/Γ = 2."""
    x = np.array([2.0, 0.0, 5.0])
    f = np.array([0.0, 1.0, 0.0])
    assert np.allclose(modulate_obstacles(x, f, ONE, planar=False, **ARGS), [0.0, 2.0, 0.0])


def test_planar_keeps_z_zero_and_ignores_elevated():
    cyl = Cylinders([[0, 0, 0], [10, 0, 5.0]], [2.0, 2.0], [10.0, 3.0])
    x = np.array([13.0, 0.0, 0.0])  # beside the elevated one only
    f = np.array([-1.0, 0.2, 0.0])
    v = modulate_obstacles(x, f, cyl, planar=True, **ARGS)
    assert v[2] == 0.0
    # the elevated occluder does not deflect the rover; only the far ground cylinder does, weakly
    far = modulate_obstacles(x, f, Cylinders([[0, 0, 0]], [2.0], [10.0]), planar=True, **ARGS)
    assert np.allclose(v, far)


def test_above_a_short_cylinder_the_normal_is_vertical():
    x = np.array([0.5, 0.0, 10.5])
    n = signed_distance_gradient(x, ONE)[0]
    assert np.allclose(n, [0, 0, 1])
    v = modulate_obstacles(x, np.array([0.0, 0.0, -1.0]), ONE, planar=False, **ARGS)
    # descending onto the top: the downward speed is damped by λ_n = 1 − 1/Γ = 1 − 1/1.5
    assert np.isclose(v[2], -(1 - 1 / 1.5))
