"""The baselines of Section 3.4 (APF-LOS, DWA-LOS, VO-LOS), each on its own terms, against
independent truth: exact geometry, the LOS assessor, closed-form arcs, the proposed controller's
own mission goal."""

import dataclasses
import math

import numpy as np
import pytest

from mjlos.baselines import apf
from mjlos.baselines.apf import APF, APFConfig
from mjlos.baselines.common import H, LOSPredictor
from mjlos.baselines.dwa import DWA, DWAConfig
from mjlos.baselines.vo import VO, VOConfig
from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller
from mjlos.core.geometry import (
    Cylinders,
    planar_signed_distance,
    segment_intersects,
    signed_distance,
)
from mjlos.core.los import Assessor
from mjlos.errors import InputError
from mjlos.experiments.episode import rollout
from mjlos.experiments.methods import METHODS, make_policy
from mjlos.experiments.metrics import episode_metrics, lead_along_heading

POLICIES = {"apf": APF, "dwa": DWA, "vo": VO}
R_U, R_V = 0.3, 0.4  # vehicle radii for the tests [m]


@pytest.fixture(scope="module")
def trajectories(dense0):
    """300 steps of each baseline in dense world 0, and the policy that flew it."""
    out = {}
    for name, cls in POLICIES.items():
        pol = cls.from_world(dense0, radius_u=R_U, radius_v=R_V)
        out[name] = (pol, rollout(dense0, policy=pol, max_steps=300))
    return out


def _one(x, y, r=4.0, h=30.0, z=0.0):
    return Cylinders([[x, y, z]], [r], [h])


# --- the registry -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(POLICIES))
def test_registered_and_built_with_the_vehicle_radii(dense0, name):
    assert name in METHODS
    pol = make_policy(name, dense0, ControllerConfig(), radius_u=R_U, radius_v=R_V)
    assert isinstance(pol, POLICIES[name])
    assert (pol.radius_u, pol.radius_v) == (R_U, R_V)


# --- shared: limits, ground, diagnostics, determinism ----------------------------------------------
@pytest.mark.parametrize("name", sorted(POLICIES))
def test_speed_limits_ground_and_no_nan_along_a_rollout(trajectories, name):
    pol, tr = trajectories[name]
    cfg = pol.config
    assert np.all(np.isfinite(tr.x_u)) and np.all(np.isfinite(tr.x_v))
    assert np.all(tr.v_v[:, 2] == 0.0) and np.all(tr.x_v[:, 2] == 0.0)
    assert np.linalg.norm(tr.v_u, axis=1).max() <= cfg.v_max_u * (1 + 1e-12)
    assert np.linalg.norm(tr.v_v, axis=1).max() <= cfg.v_max_v * (1 + 1e-12)
    assert np.all(tr.compute_time > 0)


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_diagnostics_match_the_assessor_and_the_metrics(dense0, trajectories, name):
    """Φ̄, σ_blk, clearances of the current state are the LOS assessor's; the lead is eq. 4."""
    _, tr = trajectories[name]
    a = Assessor(dense0.obstacles, ControllerConfig())
    for k in range(0, tr.steps, 37):
        r = a(tr.x_u[k], tr.x_v[k])
        d = tr.diagnostics[k]
        assert d["phi_bar"] == r.phi_bar and d["sigma_blk"] == r.sigma_blk
        assert d["delta_los_min"] == r.delta_los_min and d["d_min_v"] == r.d_min_v
    lead = lead_along_heading(tr.x_u, tr.x_v, dense0.goal_v)
    assert np.allclose(tr.lead, lead, atol=1e-9)


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_uav_goal_is_the_proposed_ahead_goal(dense0, name):
    """The shared mission: the same UAV goal the proposed controller's "ahead" mode uses, along
    the way and inside the handover radius (with the heading to the goal, eq. 3: the baselines
    have no route)."""
    cfg = ControllerConfig(uav_goal="ahead", goal_slew=0.0, route=False)
    ctl = Controller.from_world(dense0, cfg)
    pol = POLICIES[name].from_world(dense0, cfg)
    for x_v in ([5.0, 3.0, 0.0], [50.0, 40.0, 0.0], [95.0, 97.0, 0.0], [99.5, 99.8, 0.0]):
        x_u = np.array(x_v) + [2.0, -1.0, 18.0]
        assert np.allclose(pol.step(x_u, x_v).diagnostics.goal_u, ctl.step(x_u, x_v).diagnostics.goal_u,
                           atol=1e-12)  # fmt: skip


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_same_seed_same_trajectory_and_reset(dense0, name):
    pol = POLICIES[name].from_world(dense0, radius_u=R_U, radius_v=R_V)
    a = rollout(dense0, policy=pol, max_steps=120)
    b = rollout(dense0, policy=pol, max_steps=120)  # run_episode resets the policy
    c = rollout(dense0, policy=POLICIES[name].from_world(dense0, radius_u=R_U, radius_v=R_V),
                max_steps=120)  # fmt: skip
    for other in (b, c):
        assert np.array_equal(a.x_u, other.x_u) and np.array_equal(a.x_v, other.x_v)


@pytest.mark.parametrize("name", sorted(POLICIES))
@pytest.mark.parametrize(
    ("x_u", "x_v", "message"),
    [
        ([np.nan, 0.0, 20.0], [0.0, 0.0, 0.0], "x_u: must be finite"),
        ([1.0, 0.0, 20.0], [np.inf, 0.0, 0.0], "x_v: must be finite"),
        ([1.0, 0.0], [0.0, 0.0, 0.0], "x_u: expected shape (3,)"),
        ([5.0, 6.0, 0.0], [5.0, 6.0, 3.0], "x_u, x_v: UAV and UGV at the same point"),
    ],
)
def test_bad_positions_are_input_errors(dense0, name, x_u, x_v, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        POLICIES[name].from_world(dense0).step(x_u, x_v)


@pytest.mark.parametrize(
    ("cls", "field", "value"),
    [
        (APFConfig, "rho0", 0.0),
        (APFConfig, "k_rep", -1.0),
        (APFConfig, "band", float("nan")),
        (APFConfig, "rho_min", 9.0),
        (DWAConfig, "accel_v", 0.0),
        (DWAConfig, "n_w", 0),
        (DWAConfig, "n_xy", 4),
        (DWAConfig, "horizon", 2),
        (DWAConfig, "w_los", -0.3),
        (DWAConfig, "n_v", 2.5),
        (VOConfig, "directions", 1),
        (VOConfig, "speed_levels", (0.5, 1.5)),
        (VOConfig, "fan", 4.0),
        (VOConfig, "safety_range", 0.0),
        (VOConfig, "w_align", True),
    ],
)
def test_bad_config_names_field_and_value(cls, field, value):
    with pytest.raises(InputError) as e:
        cls(**{field: value})
    assert str(e.value).startswith(f"{cls.__name__}.{field}:") and repr(value) in str(e.value)


def test_policy_refuses_a_config_of_another_baseline(dense0):
    with pytest.raises(InputError, match="params: expected a VOConfig, got DWAConfig"):
        VO.from_world(dense0, params=DWAConfig())


# --- the unified LOS protocol --------------------------------------------------------------------
def test_phi_pred_is_the_mean_of_assessor_calls(dense0, rng):
    cfg = ControllerConfig()
    pred = LOSPredictor(dense0.obstacles, cfg)
    a = Assessor(dense0.obstacles, cfg)
    for _ in range(20):
        x_v = np.array([rng.uniform(0, 100), rng.uniform(0, 100), 0.0])
        x_u = x_v + [rng.uniform(-15, 15), rng.uniform(-15, 15), rng.uniform(10, 25)]
        v_u = rng.uniform(-4, 4, 3)
        v_v = np.append(rng.uniform(-3, 3, 2), 0.0)
        want = np.mean([a(x_u + j * cfg.dt * v_u, x_v + j * cfg.dt * v_v).phi_bar
                        for j in range(1, H + 1)])  # fmt: skip
        assert pred(x_u, v_u, x_v, v_v) == pytest.approx(want, rel=1e-13, abs=1e-15)
        path_u = x_u + np.arange(1, H + 1)[:, None] * cfg.dt * v_u
        path_v = x_v + np.arange(1, H + 1)[:, None] * cfg.dt * v_v
        assert pred.along(path_u, path_v) == pytest.approx(want, rel=1e-13, abs=1e-15)


def test_proposed_with_predicted_phi_follows_phi_pred_of_its_first_command(dense0):
    """``los_feedback="predicted"`` (the method ``proposed_pred``): the eigenvalues are eq. 38 at
    Φ̄_pred of the command the current-state eigenvalues give; the reported Φ̄ stays the
    current state's."""
    from mjlos.core.modulation import anchor_designs, interpolate_eigenvalues
    from mjlos.experiments.methods import method_config

    cur = ControllerConfig()
    pred_cfg = method_config("proposed_pred", cur)
    assert pred_cfg == dataclasses.replace(cur, los_feedback="predicted")
    predictor = LOSPredictor(dense0.obstacles, cur)
    tr = rollout(dense0, cur, max_steps=200)
    designs = anchor_designs(cur)
    differs = 0
    for k in range(0, 200, 23):
        x_u, x_v = tr.x_u[k], tr.x_v[k]
        a = Controller.from_world(dense0, cur).step(x_u, x_v)
        b = Controller.from_world(dense0, pred_cfg).step(x_u, x_v)
        phi = predictor(x_u, a.v_u, x_v, a.v_v)
        lam = interpolate_eigenvalues(np.array([phi]), np.array(cur.anchors), designs, cur.eta,
                                      cur.delta_lambda)[0]  # fmt: skip
        assert np.allclose(b.diagnostics.eig_u, lam[:3], rtol=1e-12)
        assert np.allclose(b.diagnostics.eig_v[:2], lam[3:], rtol=1e-12)
        assert b.diagnostics.phi_bar == a.diagnostics.phi_bar
        differs += not np.allclose(a.diagnostics.eig_u, b.diagnostics.eig_u, rtol=1e-6)
    assert differs >= 3


# --- APF-LOS ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("planar", [False, True], ids=["uav", "rover"])
def test_apf_repulsion_acts_only_inside_rho0(planar):
    """Zero at and beyond ρ0 (exact geometry), FIRAS inside, along the outward normal."""
    cyl = _one(0.0, 0.0, r=3.0, h=30.0)
    tab = cyl.table()
    c = APFConfig()
    inflate = 0.8
    z = 0.0 if planar else 10.0
    for rho in (c.rho0 + 1e-9, c.rho0, c.rho0 + 3.0, 0.3, 2.0, c.rho0 - 1e-3):
        x = np.array([(3.0 + inflate + rho) * 0.6, (3.0 + inflate + rho) * 0.8, z])
        truth = (planar_signed_distance if planar else signed_distance)(x, cyl, inflate)[0]
        assert truth == pytest.approx(rho, abs=1e-12)
        f = np.array(apf.repulsion(x, tab, inflate, planar, c.k_rep, c.rho0, c.rho_min))
        if truth >= c.rho0:
            assert np.all(f == 0.0)
        else:
            mag = c.k_rep * (1 / truth - 1 / c.rho0) / truth**2
            assert np.allclose(f, mag * np.array([0.6, 0.8, 0.0]), rtol=1e-10, atol=0)


def test_apf_repulsion_outside_rho0_leaves_the_command_unchanged():
    """A cylinder just beyond ρ0 of both vehicles changes nothing; moved inside, it does."""
    goal_u, goal_v = [60.0, 0.0, 20.0], [50.0, 0.0, 0.0]
    x_v, x_u = np.array([0.0, 0.0, 0.0]), np.array([10.0, 0.0, 20.0])
    free = APF(Cylinders.empty(), goal_u, goal_v).step(x_u, x_v)
    c = APFConfig()
    far = _one(5.0, -(4.0 + 0.5 + c.rho0 + 1e-6))  # beyond ρ0 of both (buffer 0.5)
    near = _one(5.0, -(4.0 + 0.5 + c.rho0 - 2.0))
    out_far = APF(far, goal_u, goal_v).step(x_u, x_v)
    out_near = APF(near, goal_u, goal_v).step(x_u, x_v)
    assert np.array_equal(out_far.v_u, free.v_u) and np.array_equal(out_far.v_v, free.v_v)
    assert out_near.v_u[1] > free.v_u[1] and out_near.v_v[1] > free.v_v[1]  # pushed away (+y)


def test_apf_los_term_deadband_and_sign():
    """No obstacles (Φ̄_pred = 0): inside the deadband the LOS term is 0; beyond d_d + 5 the
    vehicles attract with strength k_LOS along the link, within d_d − 5 they repel."""
    cfg = ControllerConfig()
    d_d = cfg.d_d
    goal_u, goal_v = [300.0, 0.0, 20.0], [300.0, 0.0, 0.0]
    x_v = np.array([0.0, 0.0, 0.0])
    on = APF(Cylinders.empty(), goal_u, goal_v, cfg)
    off = APF(Cylinders.empty(), goal_u, goal_v, cfg, APFConfig(k_los=0.0))
    u = np.array([0.0, 0.6, 0.8])  # the link's direction from the rover
    for d, sign in ((d_d - 5.0 - 1e-6, -1), (d_d - 4.0, 0), (d_d, 0), (d_d + 4.99, 0),
                    (d_d + 5.0 + 1e-6, 1), (d_d + 12.0, 1)):  # fmt: skip
        x_u = x_v + d * u
        a, b = on.step(x_u, x_v).diagnostics, off.step(x_u, x_v).diagnostics
        f_u = a.f_u - b.f_u
        f_v = a.f_v - b.f_v
        if sign == 0:
            assert np.all(f_u == 0.0) and np.all(f_v == 0.0)
            assert math.isnan(on.state["phi_pred"])
        else:
            assert on.state["phi_pred"] == 0.0
            assert np.allclose(f_u, -sign * 0.5 * u, atol=1e-12)  # attract: towards the rover
            assert np.allclose(f_v, sign * 0.5 * u * [1, 1, 0], atol=1e-12)  # ... and back
        assert np.array_equal(apf.los_term(x_u, x_v, d_d, 5.0)[2], float(sign))


def test_apf_los_gain_follows_phi_pred_of_the_command_without_it(dense0):
    """Where Φ̄_pred > 0 the LOS term is k_LOS (1 + Φ̄_pred) r̂, Φ̄_pred that of the command the
    attraction and repulsion alone would give."""
    cfg = ControllerConfig()
    on = APF.from_world(dense0, cfg)
    off = APF.from_world(dense0, cfg, APFConfig(k_los=0.0))
    pred = LOSPredictor(dense0.obstacles, cfg)
    checked = 0
    for x_v in ([30.0, 20.0, 0.0], [50.0, 55.0, 0.0], [70.0, 60.0, 0.0], [20.0, 60.0, 0.0]):
        x_v = np.array(x_v)
        x_u = x_v + [26.0, 8.0, 12.0]  # beyond d_d + 5
        a, b = on.step(x_u, x_v), off.step(x_u, x_v)
        phi = on.state["phi_pred"]
        assert phi == pred(x_u, b.v_u, x_v, b.v_v)
        r = (x_u - x_v) / np.linalg.norm(x_u - x_v)
        assert np.allclose(a.diagnostics.f_u - b.diagnostics.f_u, -0.5 * (1 + phi) * r, atol=1e-12)
        checked += phi > 0.01
    assert checked >= 2


# --- DWA-LOS ----------------------------------------------------------------------------------------
def _arc(x, theta, v, w, t):
    """Closed-form unicycle position after ``t`` s holding ``(v, ω)`` from heading ``θ``."""
    if abs(w) < 1e-12:
        return x + v * t * np.array([math.cos(theta), math.sin(theta), 0.0])
    return x + v / w * np.array([math.sin(theta + w * t) - math.sin(theta),
                                 math.cos(theta) - math.cos(theta + w * t), 0.0])  # fmt: skip


def test_dwa_commands_stay_inside_the_dynamic_window(dense0):
    """Each step's rover (v, ω) and UAV velocity are reachable from the previous command under
    the acceleration bounds, and so is every candidate it sampled; the rover lands on its arc."""
    cfg, c = ControllerConfig(), DWAConfig()
    pol = DWA.from_world(dense0, cfg, radius_u=R_U, radius_v=R_V)
    dt = cfg.dt
    tr = rollout(dense0, policy=pol, max_steps=400)
    pol.reset()
    eps = 1e-12
    for k in range(tr.steps):
        before = pol.state
        out = pol.step(tr.x_u[k], tr.x_v[k])
        after = pol.state
        cand = pol.candidates()
        rover, uav = cand[cand["vehicle"] == 0], cand[cand["vehicle"] == 1]
        v0, w0 = (before["speed_v"], before["turn_v"]) if k else (0.0, 0.0)
        for v, w in [(after["speed_v"], after["turn_v"])] + [
            tuple(r[:2]) for r in rover["command"]
        ]:
            assert abs(v - v0) <= c.accel_v * dt + eps and 0.0 <= v <= cfg.v_max_v + eps
            assert abs(w - w0) <= c.yaw_accel_v * dt + eps and abs(w) <= c.yaw_rate_v + eps
        u0 = before["vel_u"]
        for u in [after["vel_u"], *uav["command"]]:
            assert np.all(np.abs(u - u0)[:2] <= c.accel_u * dt + eps)
            assert abs(u[2] - u0[2]) <= c.accel_z * dt + eps and abs(u[2]) <= c.vz_max + eps
            assert np.linalg.norm(u) <= cfg.v_max_u * (1 + eps)
        assert np.array_equal(out.v_u, after["vel_u"])
        theta = before["heading_v"] if k else math.atan2(*(dense0.goal_v - tr.x_v[k])[1::-1])
        end = _arc(tr.x_v[k], theta, after["speed_v"], after["turn_v"], dt)
        assert np.allclose(tr.x_v[k] + dt * out.v_v, end, atol=1e-9)
        if not after["fallback_v"]:  # the chosen one is the cheapest admissible sample
            ok = rover[rover["admissible"]]
            best = ok[np.argmin(ok["objective"])]["command"]
            assert (best[0], best[1]) == (after["speed_v"], after["turn_v"])


def test_dwa_los_cost_is_phi_pred_of_the_rollout(dense0):
    """Rover samples: Φ̄_pred of its arc against the UAV holding its last velocity; UAV samples:
    of their line against the rover's chosen arc (closed forms here)."""
    cfg = ControllerConfig()
    pol = DWA.from_world(dense0, cfg, radius_u=R_U, radius_v=R_V)
    pred = LOSPredictor(dense0.obstacles, cfg)
    tr = rollout(dense0, policy=pol, max_steps=200)
    pol.reset()
    ts = cfg.dt * np.arange(1, H + 1)
    for k in range(tr.steps):
        before = pol.state
        pol.step(tr.x_u[k], tr.x_v[k])
        if k % 40 != 5:
            continue
        after = pol.state
        cand = pol.candidates()
        u_path = tr.x_u[k] + ts[:, None] * before["vel_u"]
        for r in cand[(cand["vehicle"] == 0) & cand["admissible"]][::5]:
            v_path = np.array(
                [_arc(tr.x_v[k], before["heading_v"], *r["command"][:2], t) for t in ts]
            )
            assert r["phi_pred"] == pytest.approx(pred.along(u_path, v_path), rel=1e-9)
        v_path = np.array([_arc(tr.x_v[k], before["heading_v"], after["speed_v"], after["turn_v"], t)
                           for t in ts])  # fmt: skip
        for r in cand[(cand["vehicle"] == 1) & cand["admissible"]][::4]:
            u_path = tr.x_u[k] + ts[:, None] * r["velocity"]
            assert r["phi_pred"] == pytest.approx(pred.along(u_path, v_path), rel=1e-9)


def test_dwa_with_nothing_admissible_brakes_inside_the_window():
    """Moving fast at a wall too close to stop for: every sample is inadmissible and the rover
    brakes at its bound, keeping its turn rate (still inside the window)."""
    cfg, c = ControllerConfig(), DWAConfig()
    wall = Cylinders([[0.0, y, 0.0] for y in np.arange(-30.0, 31.0, 4.0)], [2.5] * 16, [30.0] * 16)
    pol = DWA(wall, [20.0, 0.0, 20.0], [20.0, 0.0, 0.0], cfg)
    x_v = np.array([-2.5 - 0.5 - 0.35, 0.0, 0.0])  # 0.35 m before the grown wall, facing it
    pol.step([x_v[0], 0.0, 30.0], x_v)  # first step: heading towards the goal, at rest
    pol._state[0]["speed_v"] = 3.0  # as if arriving at full speed
    out = pol.step([x_v[0], 0.0, 30.0], x_v)
    s = pol.state
    rover = pol.candidates()
    rover = rover[rover["vehicle"] == 0]
    assert not rover["admissible"].any() and s["fallback_v"]
    assert s["speed_v"] == pytest.approx(3.0 - c.accel_v * cfg.dt) and s["turn_v"] == 0.0
    assert out.v_v[0] > 0  # still braking towards it: DWA's known limit at a wall


# --- VO-LOS -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("preset_seed", [("dense", 0), ("dense", 3), ("sparse", 1)])
def test_vo_rejects_exactly_the_candidates_whose_rollout_collides(preset_seed):
    """Every candidate's H-step rollout against the grown cylinders by the exact segment test
    (and the UAV's against the ground): the admissible ones are clear, the rejected ones are
    not; the command is the best-scoring admissible one. 64 per vehicle."""
    from mjlos.core.world import sample_world

    world = sample_world(*preset_seed)
    cfg = ControllerConfig()
    pol = VO.from_world(world, cfg, radius_u=R_U, radius_v=R_V)
    tr = rollout(world, policy=pol, max_steps=300)
    pol.reset()
    obs = world.obstacles
    steps = np.arange(0, H + 1)[:, None] * cfg.dt
    for k in range(tr.steps):
        out = pol.step(tr.x_u[k], tr.x_v[k])
        if k % 3:
            continue
        cand = pol.candidates()
        assert (cand["vehicle"] == 0).sum() == 64 and (cand["vehicle"] == 1).sum() == 64
        for who, x, inflate, v_out in ((0, tr.x_v[k], R_V + cfg.buffer, out.v_v),
                                       (1, tr.x_u[k], R_U + cfg.buffer, out.v_u)):  # fmt: skip
            rows = cand[cand["vehicle"] == who]
            path = x + steps[None] * rows["velocity"][:, None, :]  # (64, H + 1, 3)
            hits = segment_intersects(path[:, :-1], path[:, 1:], obs, inflate, inflate).any(
                axis=(1, 2)
            )
            if who == 1:
                hits |= (path[:, 1:, 2] <= inflate).any(axis=1)
            assert np.array_equal(~hits, rows["admissible"])
            if rows["admissible"].any():
                ok = rows[rows["admissible"]]
                assert np.array_equal(v_out, ok[np.argmax(ok["objective"])]["velocity"])


def test_vo_phi_pred_of_each_candidate(dense0):
    cfg = ControllerConfig()
    pol = VO.from_world(dense0, cfg)
    pred = LOSPredictor(dense0.obstacles, cfg)
    x_v, x_u = np.array([40.0, 35.0, 0.0]), np.array([46.0, 41.0, 20.0])
    pol.step(x_u, x_v)
    last_u = pol.state["vel_u"]
    out = pol.step(x_u, x_v)
    cand = pol.candidates()
    for r in cand[cand["admissible"]][::7]:
        if r["vehicle"] == 0:
            want = pred(x_u, last_u, x_v, r["velocity"])
        else:
            want = pred(x_u, r["velocity"], x_v, out.v_v)
        assert r["phi_pred"] == want


def test_vo_all_rejected_stops_or_escapes():
    """A rover in a ring of cylinders closer than its slowest candidate's H-step reach: every
    candidate is rejected and it stops; placed inside a grown cylinder, it takes the candidate
    that ends clearest, and that gets it out."""
    cfg = ControllerConfig()
    ring = Cylinders([[6.0 * math.cos(a), 6.0 * math.sin(a), 0.0] for a in np.arange(8) * math.pi / 4],
                     [6.0 - cfg.buffer - 0.1] * 8, [30.0] * 8)  # fmt: skip
    pol = VO(ring, [50.0, 0.0, 20.0], [50.0, 0.0, 0.0], cfg)
    x_v, x_u = np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 40.0])
    assert planar_signed_distance(x_v, ring, cfg.buffer).min() > 0  # the rover itself is clear
    out = pol.step(x_u, x_v)
    rover = pol.candidates()
    rover = rover[rover["vehicle"] == 0]
    assert not rover["admissible"].any() and pol.state["fallback_v"]
    assert np.all(out.v_v == 0.0)
    one = _one(0.0, 0.0, r=3.0)
    pol = VO(one, [50.0, 0.0, 20.0], [50.0, 0.0, 0.0], cfg)
    x_v = np.array([3.2, 0.4, 0.0])  # in the buffer: every rollout starts inside
    out = pol.step([3.0, 0.0, 40.0], x_v)
    assert pol.state["fallback_v"]
    before = planar_signed_distance(x_v, one, cfg.buffer)[0]
    after = planar_signed_distance(x_v + H * cfg.dt * out.v_v, one, cfg.buffer)[0]
    assert before < 0 < np.linalg.norm(out.v_v) and after > before


_INTERPRETED = """
import json, sys
import numpy as np
from mjlos.baselines.{mod} import {cls}
from mjlos.experiments.episode import rollout
from mjlos.core.world import sample_world
w = sample_world("dense", 0)
tr = rollout(w, policy={cls}.from_world(w, radius_u=0.3, radius_v=0.4), max_steps=6)
print(json.dumps(np.hstack([tr.x_u, tr.x_v, tr.phi_bar[:, None]]).tolist()))
"""


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_the_same_code_runs_as_plain_python(dense0, name):
    """``NUMBA_DISABLE_JIT=1`` runs each baseline's step interpreted: the same trajectory."""
    import json
    import os
    import subprocess
    import sys

    cls = POLICIES[name]
    code = _INTERPRETED.replace("{mod}", name).replace("{cls}", cls.__name__)
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    slow = np.array(json.loads(r.stdout))
    tr = rollout(dense0, policy=cls.from_world(dense0, radius_u=R_U, radius_v=R_V), max_steps=6)
    fast = np.hstack([tr.x_u, tr.x_v, tr.phi_bar[:, None]])
    np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-12)


# --- closed loop ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(POLICIES))
def test_closed_loop_smoke_in_a_dense_world(dense0, trajectories, name):
    """300 steps in dense world 0: no collision (none in the 40 measured 4000-step episodes
    either). DWA and VO test their rollouts against the grown cylinders, so their hulls keep the
    buffer; APF stops short where its repulsion balances (measured >= 1.10 m over those 40). The
    UAV trails its 10 m target lead (measured medians 9.3 / 7.0 / 7.7 m): no baseline feeds the
    rover's velocity forward, so it lags its moving goal."""
    pol, tr = trajectories[name]
    m = episode_metrics(tr, dense0, 10.0, R_U, R_V)
    assert m["collisions"] == 0 and not m["stalled"]
    floor = 1.0 if name == "apf" else pol.config.buffer - 1e-9
    assert min(m["min_clearance_m_uav"], m["min_clearance_m_ugv"]) >= floor
    assert m["lead_m_median"] < 10.0
    assert m["lead_m_median"] == pytest.approx({"apf": 9.3, "dwa": 7.0, "vo": 7.7}[name], abs=0.5)


def test_apf_stalls_in_a_local_minimum_between_two_cylinders():
    """The APF failure seen in 7 of 20 dense worlds: the rover heads into the gap between two
    cylinders towards its goal and stops where the two repulsions cancel the attraction (the
    force vanishes), short of both (dense seed 2, from step 499)."""
    from mjlos.core.world import sample_world

    world = sample_world("dense", 2)
    pol = APF.from_world(world, radius_u=R_U, radius_v=R_V)
    tr = rollout(world, policy=pol, max_steps=900)
    m = episode_metrics(tr, world, 10.0, R_U, R_V)
    assert m["stalled"] and not m["reached"] and m["collisions"] == 0
    assert np.linalg.norm(tr.f_v[-1]) < 1e-6
    grown = planar_signed_distance(tr.x_v[-1], world.obstacles, R_V + pol.config.buffer)
    assert np.sum(grown < APFConfig().rho0) >= 2 and grown.min() > 0
    assert np.linalg.norm(tr.x_v[-1] - world.goal_v) > 50.0


# --- the command line -----------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["apf", "vo"])
def test_rollout_command_runs_a_baseline(capsys, name):
    from mjlos.tools.cli import main

    assert main(["rollout", "--method", name, "--seeds", "0-1", "--max-steps", "40"]) == 0
    out = capsys.readouterr().out
    assert f"{name} on dense, seeds 0-1" in out and "reached both goals: 0/2" in out


def test_study_runs_a_baseline_with_its_metrics(dense0):
    from mjlos.experiments.study import RunOptions, run

    ep = run(dense0, RunOptions(method="dwa", fidelity="rollout", max_steps=60))
    m = ep.metrics
    assert m["method"] == "dwa" and m["steps"] == 60 and m["collisions"] == 0
    assert m["step_time_ms_mean"] > 0 and m["target_lead_m"] == 10.0


def test_metrics_of_a_baseline_rollout(dense0, trajectories):
    pol, tr = trajectories["vo"]
    m = episode_metrics(tr, dense0, 10.0, R_U, R_V)
    assert m["steps"] == 300 and np.isfinite(m["lead_m_median"])
    assert dataclasses.asdict(pol.params)["directions"] == 16


def test_bench_times_the_methods_side_by_side(capsys):
    import json

    from mjlos.tools.cli import main

    argv = ["bench", "--steps", "10", "--repeat", "1", "--interpreted", "0", "--no-scaling",
            "--episode", "0", "--methods", "proposed,apf", "--json"]  # fmt: skip
    assert main(argv) == 0
    r = json.loads(capsys.readouterr().out)
    assert list(r["methods"]) == ["proposed", "apf"]
    assert r["methods"]["proposed"]["over_proposed"] == 1.0
    assert r["methods"]["apf"]["paper_ms"] == 4.32 and r["methods"]["apf"]["faster_than_paper"] > 0
    assert r["methods"]["proposed"]["cpu_over_proposed"] == 1.0
    for m in r["methods"].values():  # the thread's CPU time cannot exceed the wall time of a call
        assert 0 < m["cpu_median_us"] <= m["median_us"] * 1.05 + 1.0
    assert r["phi_pred"]["median_us"] > 0


def test_docs_python_block_runs():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "baselines.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks
    for code in blocks:
        exec(compile(code, "docs/baselines.md", "exec"), {"__name__": "__docs__"})


@pytest.mark.parametrize("cls", [APF, DWA, VO, Controller])
@pytest.mark.parametrize("bad", [None, 3.0, [1.0, 2.0], [0.0, float("nan"), 1.0]])
def test_every_policy_refuses_a_bad_position_in_one_line(cls, bad, dense0):
    """The policies share one checked call (``mjlos.core.controller.run_kernel``): a position that
    is not 3 finite numbers is an InputError naming ``x_u``, not a TypeError from inside."""
    pol = cls.from_world(dense0, ControllerConfig())
    with pytest.raises(InputError, match="x_u"):
        pol.step(bad, dense0.start_v)
    out = pol.step(dense0.start_u, dense0.start_v)  # and it still steps
    assert np.all(np.isfinite(out.v_u)) and out.diagnostics.status == 0
