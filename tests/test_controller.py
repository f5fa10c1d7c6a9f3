"""The controller step: invariants, the paper's defect, recovery, determinism and bad input."""

import dataclasses

import numpy as np
import pytest

from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller
from mjlos.core.geometry import Cylinders, segment_intersects
from mjlos.experiments.episode import rollout


@pytest.fixture(scope="module")
def dense_traj(dense0):
    return rollout(dense0, max_steps=300)


def test_matrices_spd_and_rover_planar_along_a_rollout(dense0, dense_traj):
    """M_k symmetric, eigenvalues = the reported λ ≥ δ_λ; λ_v3 = 1; (v_v)_z = 0 exactly."""
    ctl = Controller.from_world(dense0)
    cfg = ctl.config
    for k in range(0, dense_traj.steps, 7):
        out = ctl.step(dense_traj.x_u[k], dense_traj.x_v[k])
        d = out.diagnostics
        for m, lam in ((d.m_u, d.eig_u), (d.m_v, d.eig_v)):
            assert np.allclose(m, m.T, atol=1e-14)
            assert np.allclose(np.sort(np.linalg.eigvalsh(m)), np.sort(lam), atol=1e-12)
            assert lam.min() >= cfg.delta_lambda
        assert d.eig_v[2] == 1.0
        assert out.v_v[2] == 0.0
        assert np.linalg.norm(out.v_u) <= cfg.v_max_u + 1e-12
        assert np.linalg.norm(out.v_v) <= cfg.v_max_v + 1e-12


def test_paper_mode_only_rescales_the_uav_velocity():
    """spec §7.1 defect: Algorithm 1 with no ahead or recovery term gives v_u ∥ f_u (no steering)."""
    obs = Cylinders([[30.0, 2.0, 0.0], [60.0, -3.0, 0.0]], [4.0, 5.0], [30.0, 30.0])
    goal_u, goal_v = np.array([100.0, 0.0, 20.0]), np.array([80.0, 0.0, 0.0])
    ctl = Controller(obs, goal_u, goal_v, ControllerConfig.paper())
    rng = np.random.default_rng(0)
    for _ in range(50):
        x_v = np.array([rng.uniform(0, 20), rng.uniform(-5, 5), 0.0])
        x_u = x_v + [rng.uniform(5, 15), rng.uniform(-5, 5), 20.0]  # ahead: σ_f = 0
        out = ctl.step(x_u, x_v)
        assert out.diagnostics.sigma_f == 0.0
        if out.diagnostics.sigma_blk > 0:
            continue
        f_u = -1.2 * (x_u - goal_u)
        cross = np.cross(out.v_u, f_u) / (np.linalg.norm(out.v_u) * np.linalg.norm(f_u))
        assert np.abs(cross).max() < 1e-12
        assert out.v_u @ f_u > 0


def test_recovery_from_a_blocked_start():
    """A scene that starts in NLOS: σ_blk > 0, the UGV brakes, and LOS comes back; then σ_blk = 0."""
    obs = Cylinders([[10.0, 0.0, 0.0]], [3.0], [25.0])
    x_v = np.array([0.0, 0.0, 0.0])
    x_u = np.array([20.0, 0.5, 15.0])  # behind the cylinder as seen from the rover
    ctl = Controller(obs, [60.0, 0.0, 20.0], [50.0, 0.0, 0.0])
    assert segment_intersects(x_u, x_v, obs).any()
    first = ctl.step(x_u, x_v).diagnostics
    assert first.sigma_blk > 0 and first.rho > 0
    regained = None
    for k in range(300):
        out = ctl.step(x_u, x_v)
        if not segment_intersects(x_u, x_v, obs, 0.5).any():
            regained = k
            break
        x_u = x_u + 0.1 * out.v_u
        x_v = x_v + 0.1 * out.v_v
    assert regained is not None
    assert ctl.step(x_u, x_v).diagnostics.sigma_blk == 0.0


def test_clear_line_of_sight_has_no_blockage():
    obs = Cylinders([[10.0, 30.0, 0.0]], [3.0], [25.0])
    ctl = Controller(obs, [60.0, 0.0, 20.0], [50.0, 0.0, 0.0])
    d = ctl.step([2.0, 0.0, 20.0], [0.0, 0.0, 0.0]).diagnostics
    assert d.sigma_blk == 0.0 and d.rho == 0.0


def test_empty_obstacle_set_is_well_defined():
    ctl = Controller(Cylinders.empty(), [60.0, 0.0, 20.0], [50.0, 0.0, 0.0])
    out = ctl.step([2.0, 0.0, 20.0], [0.0, 0.0, 0.0])
    assert out.diagnostics.phi_los == 0.0 and out.diagnostics.sigma_blk == 0.0
    assert np.all(np.isfinite(out.v_u)) and np.all(np.isfinite(out.v_v))


def test_same_inputs_same_outputs_bit_for_bit(dense0, dense_traj):
    a = Controller.from_world(dense0)
    b = Controller.from_world(dense0)
    for k in range(0, dense_traj.steps, 11):
        oa, ob = (
            a.step(dense_traj.x_u[k], dense_traj.x_v[k]),
            b.step(dense_traj.x_u[k], dense_traj.x_v[k]),
        )
        assert np.array_equal(oa.v_u, ob.v_u) and np.array_equal(oa.v_v, ob.v_v)
        da, db = oa.diagnostics.record(), ob.diagnostics.record()
        for name in da.dtype.names:  # all but the measured compute time
            assert name == "compute_time" or np.array_equal(da[name], db[name]), name


@pytest.mark.parametrize(
    "x_u,x_v,match",
    [
        ([np.nan, 0, 20], [0, 0, 0], "x_u: must be finite"),
        ([1, 0, 20], [np.inf, 0, 0], "x_v: must be finite"),
        ([1, 0], [0, 0, 0], r"x_u: expected shape \(3,\)"),
        ([3, 4, 0], [3, 4, 0], "same point"),
    ],
)
def test_bad_positions(dense0, x_u, x_v, match):
    ctl = Controller.from_world(dense0)
    with pytest.raises(ValueError, match=match):
        ctl.step(np.array(x_u, dtype=float), np.array(x_v, dtype=float))


def test_goal_inside_obstacle_is_rejected():
    obs = Cylinders([[10.0, 0.0, 0.0]], [3.0], [25.0])
    with pytest.raises(ValueError, match=r"goal_v.*inside obstacle 0"):
        Controller(obs, [60.0, 0.0, 20.0], [10.0, 1.0, 0.0])
    with pytest.raises(ValueError, match=r"goal_u.*inside obstacle 0"):
        Controller(obs, [10.0, 0.0, 20.0], [50.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="goal_v: the rover's goal must lie on z = 0"):
        Controller(obs, [60.0, 0.0, 20.0], [50.0, 1.0, 2.0])


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(kappa=0.0), "kappa: expected a number > 0"),
        (dict(buffer=-1.0), "buffer: expected a number >= 0"),
        (dict(clearance="exactish"), "clearance: expected one of"),
        (dict(n_samples=1), "n_samples"),
        (dict(delta_in=0.1, delta_out=0.01), "delta_in"),
        (dict(eta=float("nan")), "eta: expected a finite number"),
        (dict(anchors=(0.0, 0.5)), "table2"),
        (dict(cruise_u=-2.0), "cruise_u"),
    ],
)
def test_bad_config(kw, match):
    with pytest.raises(ValueError, match=match):
        ControllerConfig(**kw)


def test_paper_config_is_algorithm_1():
    p = ControllerConfig.paper()
    assert (p.clearance, p.blockage, p.uav_goal, p.k_d, p.avoidance) == (
        "printed",
        "softmin",
        "independent",
        0.0,
        False,
    )
    assert dataclasses.replace(p, k_d=0.3).k_d == 0.3
