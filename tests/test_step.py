"""The compiled controller step as a whole: carried state, input handling, fresh outputs,
determinism, and the same code run as plain Python (``NUMBA_DISABLE_JIT=1``)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller
from mjlos.core.diagnostics import DIAGNOSTICS
from mjlos.core.jit import exp_fast, njit
from mjlos.errors import InputError
from mjlos.experiments.episode import rollout


def test_fallback_hysteresis_sequence_and_reset(dense0):
    """Overhead drift in and out of the band [δ_in, δ_out]: the UGV basis enters its fallback
    below δ_in, leaves it only above δ_out; ``reset()`` forgets it; the carried state changes
    the result inside the band."""
    cfg = ControllerConfig()
    ctl = Controller.from_world(dense0, cfg)
    x_v = np.array([30.0, 70.0, 0.0])
    t = (dense0.goal_v - x_v) / np.linalg.norm(dense0.goal_v - x_v)
    side = np.array([-t[1], t[0], 0.0])  # offsets across the heading: |q| ≈ off/20
    flags = []
    for off in (0.0, 0.01, 0.05, 0.15, 0.3, 0.15, 0.05, 0.01, 0.0, 0.05, 0.3):
        out = ctl.step(x_v + off * side + [0.0, 0.0, 20.0], x_v)
        flags.append(bool(out.diagnostics.fallback_v))
        assert bool(ctl.state["fallback_v"]) == flags[-1]
    # |q| ≈ 0, 5e-4 (< δ_in: fallback), 2.5e-3 (band: stays), 7.5e-3 (band), 0.015 (> δ_out: leaves)
    assert flags == [True, True, True, True, False, False, False, True, True, True, False]
    ctl.step(x_v + [0.0, 0.0, 20.0], x_v)
    assert ctl.state["fallback_v"]
    stuck = Controller.from_world(dense0, cfg)
    stuck.step(x_v + [0.0, 0.0, 20.0], x_v)
    ctl.reset()
    assert not ctl.state["fallback_v"] and not ctl.state["fallback_u"]
    fresh = Controller.from_world(dense0, cfg)
    x_u = x_v + 0.05 * side + [0.0, 0.0, 20.0]  # in the band: the result depends on the state
    a, b, c = ctl.step(x_u, x_v), fresh.step(x_u, x_v), stuck.step(x_u, x_v)
    assert np.array_equal(a.v_u, b.v_u) and np.array_equal(a.v_v, b.v_v)
    assert not a.diagnostics.fallback_v and c.diagnostics.fallback_v
    assert not np.array_equal(a.diagnostics.m_v, c.diagnostics.m_v)


@pytest.mark.parametrize(
    ("x_u", "x_v", "message"),
    [
        ([np.nan, 0.0, 20.0], [0.0, 0.0, 0.0], "x_u: must be finite"),
        ([10.0, 0.0, np.inf], [0.0, 0.0, 0.0], "x_u: must be finite"),
        ([10.0, 0.0, 20.0], [np.inf, 0.0, 0.0], "x_v: must be finite"),
        ([10.0, 0.0], [0.0, 0.0, 0.0], "x_u: expected shape (3,)"),
        ([10.0, 0.0, 20.0], [0.0, 0.0], "x_v: expected shape (3,)"),
        ([10.0, 0.0, 20.0, 1.0], [0.0, 0.0, 0.0], "x_u: expected shape (3,)"),
        ([5.0, 6.0, 0.0], [5.0, 6.0, 0.0], "x_u, x_v: UAV and UGV at the same point"),
        (
            [5.0, 6.0, 0.0],
            [5.0, 6.0, 7.0],
            "x_u, x_v: UAV and UGV at the same point",
        ),  # x_v on z = 0
        ([1e300, 0.0, 20.0], [0.0, 0.0, 0.0], "x_u, x_v: a position lies beyond ±1e7 m"),
    ],
)
@pytest.mark.parametrize("as_array", [True, False], ids=["array", "list"])
def test_bad_input_is_an_input_error_naming_the_field(dense0, x_u, x_v, message, as_array):
    conv = (lambda x: np.array(x, dtype=float)) if as_array else list
    ctl = Controller.from_world(dense0)
    with pytest.raises(InputError) as e:
        ctl.step(conv(x_u), conv(x_v))
    assert str(e.value).startswith(message)
    assert not ctl.state["fallback_u"] and not ctl.state["fallback_v"]


def test_input_conversions(dense0):
    """Lists, int arrays, read-only, strided and float32 views: the same result as float vectors."""
    ctl = Controller.from_world(dense0)
    x_u, x_v = np.array([12.0, 9.0, 20.0]), np.array([8.0, 6.0, 0.0])
    want = ctl.step(x_u, x_v)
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
        (tuple(x_u), tuple(x_v)),
    ):
        ctl.reset()
        got = ctl.step(*args)
        assert np.array_equal(got.v_u, want.v_u) and np.array_equal(got.v_v, want.v_v), args


def test_outputs_are_new_arrays(dense0):
    """Every step hands out its own arrays: a later step never changes an earlier output."""
    ctl = Controller.from_world(dense0)
    x_u, x_v = np.array([12.0, 9.0, 20.0]), np.array([8.0, 6.0, 0.0])
    outs = [ctl.step(x_u + k, x_v + k) for k in range(600)]  # crosses the record blocks
    kept = [(o.v_u.copy(), o.v_v.copy(), o.diagnostics.phi_bar) for o in outs]
    for k, o in enumerate(outs):
        assert np.array_equal(o.v_u, kept[k][0]) and o.diagnostics.phi_bar == kept[k][2]
        if k:
            assert not np.shares_memory(o.v_u, outs[k - 1].v_u)
    assert all(o.diagnostics.compute_time > 0 for o in outs)


def test_deterministic_bit_for_bit(dense0):
    traj = rollout(dense0, max_steps=60)
    a, b = Controller.from_world(dense0), Controller.from_world(dense0)
    for x_u, x_v in zip(traj.x_u, traj.x_v):
        ra, rb = a.step(x_u, x_v).diagnostics.record(), b.step(x_u, x_v).diagnostics.record()
        for name in DIAGNOSTICS.names:
            if name != "compute_time":
                assert np.array_equal(ra[name], rb[name]), name


_INTERPRETED = """
import json, sys, numpy as np
from mjlos import Controller, ControllerConfig, sample_world
from mjlos.core.jit import JIT_DISABLED
assert JIT_DISABLED
states = np.array(json.loads(sys.stdin.read()))
ctl = Controller.from_world(sample_world("dense", 0), ControllerConfig(**{cfg}))
out = [np.concatenate([o.v_u, o.v_v, [o.diagnostics.phi_bar, o.diagnostics.sigma_blk]]).tolist()
       for o in (ctl.step(s[:3], s[3:]) for s in states)]
print(json.dumps(out))
"""


@pytest.mark.parametrize(
    "cfg", [{}, {"clearance": "printed", "blockage": "softmin"}], ids=["default", "printed"]
)
def test_the_same_code_runs_as_plain_python(dense0, cfg):
    """``NUMBA_DISABLE_JIT=1`` runs the same functions interpreted; on states of a rollout (free
    flight, near obstacles) the two agree to rounding: it is one implementation, not two."""
    traj = rollout(dense0, ControllerConfig(**cfg), max_steps=300)
    states = np.hstack([traj.x_u, traj.x_v])[::25]
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    code = _INTERPRETED.replace("{cfg}", repr(cfg))
    r = subprocess.run([sys.executable, "-c", code], input=json.dumps(states.tolist()), env=env,
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    slow = np.array(json.loads(r.stdout))
    ctl = Controller.from_world(dense0, ControllerConfig(**cfg))
    assert slow.shape == (len(states), 8)
    for s, want in zip(states, slow):
        o = ctl.step(s[:3], s[3:])
        got = np.concatenate([o.v_u, o.v_v, [o.diagnostics.phi_bar, o.diagnostics.sigma_blk]])
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


def test_exp_fast_within_one_ulp():
    """The vectorisable exp against numpy's, over the range the soft-min and softmax use."""

    @njit
    def many(t, out):
        for i in range(t.size):
            out[i] = exp_fast(t[i])

    rng = np.random.default_rng(3)
    t = np.concatenate([-rng.random(20000) * s for s in (1e-3, 1.0, 40.0, 700.0)] + [[0.0]])
    out = np.empty_like(t)
    many(t, out)
    ref = np.exp(t)
    assert np.all(np.abs(out - ref) <= np.spacing(ref))
    assert out[-1] == 1.0
    assert exp_fast(-800.0) == 0.0
