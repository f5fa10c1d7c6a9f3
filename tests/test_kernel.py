"""The compiled step (mjlos._kernel) against the numpy reference (step_reference), step by step.

Both backends are stepped along the same states, which carry the basis hysteresis from step to
step: states of a numpy rollout, then probes near obstacles, through them (σ_blk > 0), overhead
(the basis fallbacks and their hysteresis band), at the goals and on cylinder axes.
"""

import numpy as np
import pytest

from mjlos import _kernel
from mjlos.config import ControllerConfig
from mjlos.controller import (
    COMPUTE_TIME,
    FALLBACK_U,
    FALLBACK_V,
    N_DIAG,
    SIGMA_BLK,
    Controller,
)
from mjlos.modulation import anchor_designs
from mjlos.rollout import rollout
from mjlos.world import WorldConfig, sample_world

RTOL, ATOL = 1e-9, 1e-12

_WORLDS = {
    "dense": ("dense", 0),
    "sparse": ("sparse", 3),
    "elevated": (WorldConfig(n_elevated=5), 1),
    "empty": (WorldConfig(n_obstacles=0), 0),
}

# (id, world, config overrides or "paper", rollout steps)
CASES = [
    ("default", "dense", {}, 160),
    ("paper", "dense", "paper", 120),
    ("centroid", "dense", {"reference": "centroid"}, 80),
    (
        "eq35-9-anchors",
        "dense",
        {"eigen_design": "eq35", "anchors": tuple(np.linspace(0.0, 0.96, 9)), "beta": 5.0},
        80,
    ),
    ("no-avoidance", "dense", {"avoidance": False}, 80),
    ("no-cruise", "dense", {"cruise_u": None, "cruise_v": None}, 60),
    ("independent-goal", "dense", {"uav_goal": "independent"}, 80),
    ("printed-clearance", "dense", {"clearance": "printed"}, 60),
    ("softmin-blockage", "dense", {"blockage": "softmin"}, 60),
    ("ahead-goal-no-handover", "sparse", {"d_d": 30.0, "handover_radius": 0.0}, 80),
    (
        "odd-sizes",
        "sparse",
        {"n_samples": 7, "kappa": 3.0, "gamma_scale": 0.4, "tangent_bias": 2.0, "away_taper": 0.5},
        60,
    ),
    ("wide-hysteresis", "dense", {"delta_in": 0.05, "delta_out": 0.3}, 60),
    # Γ − 1 ~ 1e39: the weight products overflow and are redone ratio by ratio
    ("tiny-gamma-scale", "dense", {"gamma_scale": 1e-38}, 20),
    ("empty", "empty", {}, 60),
    ("empty-paper", "empty", "paper", 40),
    ("elevated", "elevated", {}, 100),
    ("elevated-paper", "elevated", "paper", 60),
]


def _world(name):
    preset, seed = _WORLDS[name]
    return sample_world(preset, seed)


def _config(overrides):
    return ControllerConfig.paper() if overrides == "paper" else ControllerConfig(**overrides)


def _probes(world, cfg, rng):
    """Hand-placed states: near, through and over obstacles, overhead, at the goals."""
    obs = world.obstacles
    b = cfg.buffer
    states = []
    for i in rng.permutation(len(obs))[:6]:
        c, r, top = obs.centers[i], obs.radii[i] + b, obs.tops[i]
        for dr in (-0.4, -1e-3, 0.0, 1e-6, 1e-3, 0.3, 2.0):
            ang = rng.uniform(0.0, 2.0 * np.pi)
            x_v = np.array([c[0] + (r + dr) * np.cos(ang), c[1] + (r + dr) * np.sin(ang), 0.0])
            for z in (top + 1e-4, top + 0.5, rng.uniform(1.0, 40.0)):
                x_u = np.array([c[0] - (r + dr) * np.cos(ang), c[1] + rng.normal(0, 1.0), z])
                states.append((x_u, x_v))  # across the cylinder: blocked below its top
        states.append((np.array([c[0], c[1], top + 1.0]), np.array([c[0] + r + 1, c[1], 0])))
        states.append((np.array([c[0] + r + 2, c[1], 15.0]), np.array([c[0], c[1], 0.0])))
    # overhead: UAV straight above the rover, then drifting through the hysteresis band
    x_v = np.array([30.0, 70.0, 0.0])
    for off in (0.0, 0.0, 1e-3, 5e-3, 0.02, 0.2, 1.0, 3.0, 6.0, 2.0, 0.5, 0.1, 0.01, 0.0):
        for z in (20.0, 10.0):
            states.append((x_v + [off, 0.3 * off, z], x_v))
    # at and around the goals (handover, t̂ fallback, e_u1 fallback)
    gu, gv = world.goal_u, world.goal_v
    states += [
        (gu.copy(), gv.copy()),
        (gu + [0.0, 0.0, 3.0], gv.copy()),
        (gv + [0.0, 0.0, 20.0], gv + [-4.0, -3.0, 0.0]),
        (gu + [1.0, -2.0, 0.5], gv + [-1.0, 2.0, 0.0]),
        (gu - [3.0, 3.0, 5.0], gv - [7.0, 5.0, 0.0]),
    ]
    # the rover's z is ignored (projected to 0)
    states.append((np.array([20.0, 20.0, 20.0]), np.array([15.0, 18.0, 3.5])))
    states.append((np.array([20.0, 20.0, 20.0]), np.array([15.0, 18.0, np.nan])))
    return states


def _assert_close(got, ref, what):
    fin = np.isfinite(ref)
    np.testing.assert_array_equal(got[~fin], ref[~fin], err_msg=what)
    np.testing.assert_allclose(got[fin], ref[fin], rtol=RTOL, atol=ATOL, err_msg=what)


def _step_both(fast, ref, x_u, x_v):
    a, b = fast.step(x_u, x_v), ref.step(x_u, x_v)
    da, db = a.diagnostics.as_array(), b.diagnostics.as_array()
    assert da.shape == db.shape == (N_DIAG,)
    da[COMPUTE_TIME] = db[COMPUTE_TIME] = 0.0
    return (a.v_u, a.v_v, da), (b.v_u, b.v_v, db)


@pytest.mark.parametrize(
    ("world_name", "overrides", "steps"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_kernel_matches_reference_along_states(world_name, overrides, steps):
    world = _world(world_name)
    cfg = _config(overrides)
    traj = rollout(world, cfg, backend="numpy", max_steps=steps)
    rng = np.random.default_rng(7)
    states = [(traj.x_u[k], traj.x_v[k]) for k in range(len(traj.x_u))]
    states += _probes(world, cfg, rng)
    fast = Controller.from_world(world, cfg, backend="numba")
    ref = Controller.from_world(world, cfg, backend="numpy")
    blocked = 0
    fallbacks = np.zeros(2, dtype=int)
    for k, (x_u, x_v) in enumerate(states):
        got, want = _step_both(fast, ref, x_u, x_v)
        for name, g, r in zip(("v_u", "v_v", "diagnostics"), got, want):
            _assert_close(g, r, f"{name} at state {k}: x_u={x_u.tolist()}, x_v={x_v.tolist()}")
        assert fast._kernel.fallback == ref._fallback, f"hysteresis state after state {k}"
        assert got[2][FALLBACK_U] == want[2][FALLBACK_U]
        assert got[2][FALLBACK_V] == want[2][FALLBACK_V]
        blocked += want[2][SIGMA_BLK] > 0
        fallbacks += want[2][[FALLBACK_U, FALLBACK_V]] > 0
    if len(world.obstacles):
        assert blocked > 0, "no blocked state exercised"
    assert fallbacks[1] > 0, "the UGV basis fallback was not exercised"
    if overrides == "paper" and len(world.obstacles):
        assert (traj.sigma_blk > 0).any(), "paper mode should meet blocked states on its rollout"


def test_fallback_hysteresis_sequence_and_reset(dense0):
    """Overhead drift in and out of the band [δ_in, δ_out]: same flags; reset() forgets them."""
    cfg = ControllerConfig()
    fast = Controller.from_world(dense0, cfg, backend="numba")
    ref = Controller.from_world(dense0, cfg, backend="numpy")
    x_v = np.array([30.0, 70.0, 0.0])
    t = (dense0.goal_v - x_v) / np.linalg.norm(dense0.goal_v - x_v)
    side = np.array([-t[1], t[0], 0.0])  # offsets across the heading: |q| ≈ off/20
    seen = set()
    for off in (0.0, 0.01, 0.05, 0.15, 0.3, 0.15, 0.05, 0.01, 0.0, 0.05, 0.3):
        x_u = x_v + off * side + [0.0, 0.0, 20.0]
        _step_both(fast, ref, x_u, x_v)
        assert fast._kernel.fallback == ref._fallback
        seen.add(ref._fallback[1])
    assert seen == {True, False}
    stuck = Controller.from_world(dense0, cfg, backend="numba")
    for ctl in (fast, stuck):
        ctl.step(x_v + [0.0, 0.0, 20.0], x_v)
        assert ctl._kernel.fallback[1]
    fast.reset()
    assert fast._kernel.fallback == (False, False)
    fresh = Controller.from_world(dense0, cfg, backend="numba")
    x_u = x_v + 0.05 * side + [0.0, 0.0, 20.0]  # in the band: the result depends on the state
    a, b, c = fast.step(x_u, x_v), fresh.step(x_u, x_v), stuck.step(x_u, x_v)
    assert np.array_equal(a.v_u, b.v_u) and np.array_equal(a.v_v, b.v_v)
    assert not a.diagnostics.fallback_v and c.diagnostics.fallback_v
    assert not np.array_equal(a.diagnostics.m_v, c.diagnostics.m_v)


@pytest.mark.parametrize(
    ("x_u", "x_v", "field"),
    [
        ([np.nan, 0.0, 20.0], [0.0, 0.0, 0.0], "x_u"),
        ([10.0, 0.0, np.inf], [0.0, 0.0, 0.0], "x_u"),
        ([10.0, 0.0, 20.0], [np.inf, 0.0, 0.0], "x_v"),
        ([10.0, 0.0], [0.0, 0.0, 0.0], "x_u"),
        ([10.0, 0.0, 20.0], [0.0, 0.0], "x_v"),
        ([10.0, 0.0, 20.0, 1.0], [0.0, 0.0, 0.0], "x_u"),
        ([5.0, 6.0, 0.0], [5.0, 6.0, 0.0], "x_u, x_v"),
        ([5.0, 6.0, 0.0], [5.0, 6.0, 7.0], "x_u, x_v"),  # equal after projecting x_v
        ([5.0, 6.0, 1e-200], [5.0, 6.0, 0.0], "x_u, x_v"),  # distinct, but ‖x_u − x_v‖ = 0
    ],
)
@pytest.mark.parametrize("as_array", [True, False], ids=["array", "list"])
def test_bad_input_raises_the_reference_error(dense0, x_u, x_v, field, as_array):
    conv = (lambda x: np.array(x, dtype=float)) if as_array else list
    fast = Controller.from_world(dense0, backend="numba")
    ref = Controller.from_world(dense0, backend="numpy")
    with pytest.raises(ValueError) as got:
        fast.step(conv(x_u), conv(x_v))
    with pytest.raises(ValueError) as want:
        ref.step(conv(x_u), conv(x_v))
    assert str(got.value).startswith(f"{field}: ")
    assert str(got.value) == str(want.value)
    assert fast._kernel.fallback == (False, False)


def test_input_conversions(dense0):
    """Lists, int arrays, read-only and strided views: the same result as float vectors."""
    fast = Controller.from_world(dense0, backend="numba")
    x_u, x_v = np.array([12.0, 9.0, 20.0]), np.array([8.0, 6.0, 0.0])
    want = fast._kernel.step(x_u, x_v)
    ro_u, ro_v = x_u.copy(), x_v.copy()
    ro_u.setflags(write=False)
    ro_v.setflags(write=False)
    strided = np.zeros((3, 2))
    strided[:, 0] = x_u
    for args in (
        (x_u.tolist(), x_v.tolist()),
        (x_u.astype(int), x_v.astype(np.int32)),
        (ro_u, ro_v),
        (strided[:, 0], x_v),
        (x_u.astype(np.float32), x_v),
    ):
        got = fast._kernel.step(*args)
        for g, w in zip(got, want):
            assert np.array_equal(g, w)


def test_outputs_are_new_arrays(dense0):
    ker = Controller.from_world(dense0, backend="numba")._kernel
    x_u, x_v = np.array([12.0, 9.0, 20.0]), np.array([8.0, 6.0, 0.0])
    first = ker.step(x_u, x_v)
    kept = [a.copy() for a in first]
    second = ker.step(x_u + 1.0, x_v + 1.0)
    for a, b, k in zip(first, second, kept):
        assert not np.shares_memory(a, b)
        assert np.array_equal(a, k)
    assert [a.shape for a in first] == [(3,), (3,), (N_DIAG,)]
    assert first[2][COMPUTE_TIME] == 0.0


def test_deterministic(dense0):
    traj = rollout(dense0, backend="numpy", max_steps=40)
    a = Controller.from_world(dense0, backend="numba")
    b = Controller.from_world(dense0, backend="numba")
    for x_u, x_v in zip(traj.x_u, traj.x_v):
        oa, ob = a.step(x_u, x_v), b.step(x_u, x_v)
        assert np.array_equal(oa.v_u, ob.v_u) and np.array_equal(oa.v_v, ob.v_v)
        da, db = oa.diagnostics.as_array(), ob.diagnostics.as_array()
        da[COMPUTE_TIME] = db[COMPUTE_TIME] = 0.0
        assert np.array_equal(da, db, equal_nan=True)


def test_make_step_rejects_designs_of_the_wrong_shape(dense0):
    cfg = ControllerConfig()
    designs = anchor_designs(cfg)
    with pytest.raises(ValueError, match="designs"):
        _kernel.make_step(cfg, dense0.obstacles, dense0.goal_u, dense0.goal_v, designs[:4])
    with pytest.raises(ValueError, match="designs"):
        _kernel.make_step(cfg, dense0.obstacles, dense0.goal_u, dense0.goal_v, designs[:, :4])


def test_exp_polynomial_within_one_ulp():
    """The kernel's vectorisable exp against numpy's, over the range the kernel uses."""
    import numba

    @numba.njit
    def many(t, out):
        for i in range(t.size):
            out[i] = _kernel._exp(t[i])

    rng = np.random.default_rng(3)
    t = np.concatenate([-rng.random(20000) * s for s in (1e-3, 1.0, 40.0, 700.0)] + [[0.0]])
    out = np.empty_like(t)
    many(t, out)
    ref = np.exp(t)
    assert np.all(np.abs(out - ref) <= np.spacing(ref))
    assert out[-1] == 1.0
