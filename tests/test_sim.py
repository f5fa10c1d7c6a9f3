"""The MuJoCo layer: MJCF from a World, vehicles, the LOS ray, determinism."""

import math

import mujoco
import numpy as np
import pytest

from mjlos.core.avoidance import _jerk_step
from mjlos.core.world import WorldConfig, sample_world
from mjlos.experiments.raycheck import check
from mjlos.sim.mjcf import FIDELITIES, OBSTACLE_GROUP, build_spec, obstacle_name, to_xml
from mjlos.sim.physics import LOSPhysics
from mjlos.sim.responses import quadrotor_ramp, quadrotor_step, rover_ramp, rover_step
from mjlos.sim.vehicles import LEGACY_QUADROTOR, _mix


def test_world_xml_same_seed_identical_different_seed_differs():
    for fidelity in FIDELITIES:
        a = to_xml(sample_world("dense", 7), fidelity)
        assert a == to_xml(sample_world("dense", 7), fidelity)
        assert a != to_xml(sample_world("dense", 8), fidelity)


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_every_model_element_named_and_obstacles_grouped(fidelity):
    w = sample_world(WorldConfig(n_obstacles=20, n_elevated=3), 2)
    m = build_spec(w, fidelity).compile()
    for kind, n in (("body", m.nbody), ("geom", m.ngeom), ("joint", m.njnt), ("actuator", m.nu),
                    ("site", m.nsite), ("camera", m.ncam)):  # fmt: skip
        names = [getattr(m, kind)(i).name for i in range(n)]
        assert all(names), (kind, names)
        assert len(set(names)) == len(names), kind
    for i in range(len(w.obstacles)):
        g = m.geom(obstacle_name(i))
        assert g.group[0] == OBSTACLE_GROUP
        assert np.allclose(g.size[:2], [w.obstacles.radii[i], w.obstacles.heights[i] / 2])
        assert np.allclose(g.pos, w.obstacles.centers[i] + [0, 0, w.obstacles.heights[i] / 2])
    vehicle_groups = {
        int(m.geom_group[i])
        for i in range(m.ngeom)
        if m.geom(i).name.startswith(("uav/", "rover/"))
    }
    assert OBSTACLE_GROUP not in vehicle_groups
    assert {"overview", "chase", "uav_view"} <= {m.camera(i).name for i in range(m.ncam)}
    assert m.vis.global_.offwidth >= 1280


def test_mj_ray_agrees_with_the_exact_segment_test():
    """>= 99.99 % agreement on 10 000 random LOS segments; any disagreement must be grazing."""
    r = check(10, 1000, seed=3, metric=False)
    assert r["segments"] == 10000
    assert r["ray_vs_exact_agreement"] >= 0.9999
    assert r["max_disagreement_clearance_m"] <= 1e-6


def test_soft_min_metric_never_misses_a_ray_blockage():
    """The soft-min metric errs only on the safe side, within the band of spec §3 (plus b)."""
    r = check(3, 300, seed=5)
    c = r["metric_confusion"]
    print(c)
    assert c["ray_blocked_metric_clear"] == 0
    assert r["metric_disagreements_outside_band"] == 0
    assert c["ray_clear_metric_blocked"] > 0  # conservative: it does flag near misses


def test_los_ray_is_the_ray_between_the_vehicles():
    """The per-step ``los_ray`` (no arrays built) gives ``ray_clear`` of the UAV and the rover's
    ground point, clear and blocked, on a random tour of the field."""
    w = sample_world("dense", 1)
    ph = LOSPhysics.from_world(w, "kinematic")
    ph.reset_to_start()
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(300):
        ph.data.qpos[:] = rng.uniform(-40.0, 40.0, ph.model.nq)  # the vehicles' joints
        mujoco.mj_kinematics(ph.model.ptr, ph.data.ptr)
        clear = ph.los_ray()
        assert clear == ph.ray_clear(ph.uav_position(), ph.rover_position())
        seen.add(clear)
    assert seen == {True, False}


def test_step_reports_mujoco_warnings_as_dm_control_does(caplog):
    """A substep that makes MuJoCo warn (here: a huge velocity) raises dm_control's
    ``PhysicsError`` with its message, naming every warning whose count rose during the step;
    inside ``suppress_physics_errors`` the same message is only logged, and a step without a new
    warning raises nothing."""
    from dm_control.rl.control import PhysicsError

    ph = LOSPhysics.from_world(sample_world("sparse", 0), "kinematic")
    ph.reset_to_start()
    ph.step(5)  # no warning
    before = ph.data.warning.number.copy()
    ph.data.qvel[0] = 1e12
    with pytest.raises(PhysicsError) as err:
        ph.step(5)
    rose = ph.data.warning.number > before
    names = [n for n, up in zip(mujoco.mjtWarning.__members__, rose) if up]
    assert (
        names
        and str(err.value) == f"Physics state is invalid. Warning(s) raised: {', '.join(names)}"
    )
    ph.reset_to_start()  # the counts back to 0
    ph.data.qvel[0] = 1e12
    with ph.suppress_physics_errors():
        ph.step(5)
    assert f"Physics state is invalid. Warning(s) raised: {', '.join(names)}" in caplog.text
    ph.step(5)  # the counts stay where they were: nothing new


def test_ray_ignores_the_vehicles():
    """A ray from the UAV to the rover never hits their own geoms (they are outside the group)."""
    w = sample_world("dense", 0)
    ph = LOSPhysics.from_world(w, "kinematic")
    ph.reset_to_start()
    assert ph.los_ray()
    assert ph.ray_fraction(ph.uav_position(), ph.rover_position()) == -1.0


def test_dynamic_quadrotor_holds_hover_and_follows_a_velocity_step():
    q = quadrotor_step("dynamic")
    print(q)
    assert q["hover_drift_m"] < 0.01
    assert 0.1 < q["rise_time_s"] < 1.0
    assert q["overshoot_pct"] < 15.0
    assert q["final_error_m_s"] < 0.03
    assert q["max_tilt_rad"] < 0.6
    assert abs(q["altitude_change_m"]) < 0.1


def test_dynamic_quadrotor_tracks_a_ramp_as_a_tuned_velocity_loop_does():
    """A command changing at 4 m/s² (from rest to 2.5 m/s, then a 90° turn): with the ramped
    setpoint and the acceleration fed forward the error stays a few tenths (median 0.19, at
    most 0.38 m/s measured); the plain P loop of before issue 15 lags by a/k_vel = 1 m/s."""
    new, old = quadrotor_ramp("dynamic"), quadrotor_ramp("dynamic", gains=LEGACY_QUADROTOR)
    print(new, old)
    assert new["changing_median_m_s"] <= 0.25 and new["changing_max_m_s"] <= 0.5
    assert new["final_m_s"] <= 0.03
    assert old["changing_median_m_s"] >= 2.5 * new["changing_median_m_s"]


def test_dynamic_quadrotor_stays_upright_under_jerk_limited_commands():
    """30 s of commands that change direction every second at the controller's bounds (4 m/s²,
    40 m/s³), climbs and descents included: it never flips, the tilt stays near its bound and
    the tracking error is bounded (the rotors keep room for the attitude torques)."""
    ph = LOSPhysics.from_world(sample_world(WorldConfig(n_obstacles=0), 3), "dynamic")
    ph.reset_to_start()
    rng = np.random.default_rng(1)
    v, a, target, errs, tilt = np.zeros(3), np.zeros(3), np.zeros(3), [], 0.0
    for k in range(300):
        if k % 10 == 0:
            ang = rng.uniform(0, 2 * math.pi)
            target = np.array([3.5 * math.cos(ang), 3.5 * math.sin(ang), rng.uniform(-2.0, 2.0)])
        v, a = _jerk_step(v, a, target, 4.0, 40.0, 0.1)
        ph.set_command(v, np.zeros(2))
        for _ in range(10):
            ph.step(1)
            tilt = max(tilt, ph.uav_tilt())
        errs.append(np.linalg.norm(ph.uav_velocity() - v))
    print(tilt, np.median(errs), np.max(errs))
    assert tilt < 0.8
    assert np.median(errs) < 0.4 and np.max(errs) < 1.5


def test_mixer_keeps_roll_and_pitch_torques_first():
    """Feasible wrenches are realised exactly; where the rotors cannot give everything, yaw
    gives way before roll and pitch, and no rotor leaves [0, f_max]."""
    ph = LOSPhysics.from_world(sample_world(WorldConfig(n_obstacles=0), 0), "dynamic")
    mix_inv, f_max = ph.quad._mix_inv, ph.quad.thrust_max
    mix = np.linalg.inv(mix_inv)
    rng = np.random.default_rng(2)
    out = np.empty(4)
    for _ in range(200):
        w = np.array([rng.uniform(8, 24), *rng.normal(scale=0.3, size=2), rng.normal(scale=0.05)])
        f = mix_inv @ w
        _mix(mix_inv, tuple(w), f_max, out)
        assert np.all(out >= 0) and np.all(out <= f_max)
        if np.all(f >= 0) and np.all(f <= f_max):
            assert np.allclose(out, f)
    big = (15.0, 0.4, 0.0, 0.5)  # roll fits, yaw does not
    _mix(mix_inv, big, f_max, out)
    got = mix @ out
    assert abs(got[1] - 0.4) < 1e-9 and abs(got[3]) < 0.5


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_rover_follows_planar_commands(fidelity):
    r = rover_step(fidelity)
    for label in ("straight", "turn_100deg"):
        assert r[label]["relative_error"] < 0.05, (fidelity, label, r[label])
    ramp = rover_ramp(fidelity)
    assert ramp["changing_median_m_s"] < 0.25 and ramp["final_m_s"] < 0.05, ramp


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_long_run_is_stable(fidelity):
    """2000 control periods of varying commands in an open field: finite state, no MuJoCo
    warnings, the quadrotor upright."""
    w = sample_world(WorldConfig(n_obstacles=0), 1)
    ph = LOSPhysics.from_world(w, fidelity)
    ph.reset_to_start()
    n = round(0.1 / ph.model.opt.timestep)
    for k in range(2000):
        t = 0.1 * k
        ph.set_command(np.array([2 * math.sin(0.1 * t), 2 * math.cos(0.13 * t), 0.5 * math.sin(0.3 * t)]),
                       np.array([1.5 * math.cos(0.07 * t), 1.5 * math.sin(0.07 * t)]))  # fmt: skip
        ph.step(n)
    assert np.all(np.isfinite(ph.data.qpos)) and np.all(np.isfinite(ph.data.qvel))
    assert sum(int(ph.data.warning[i].number) for i in range(len(ph.data.warning))) == 0
    assert ph.uav_tilt() < 0.7


def test_kinematic_vehicles_track_commands_exactly():
    w = sample_world("sparse", 0)
    ph = LOSPhysics.from_world(w, "kinematic")
    ph.reset_to_start()
    p0, r0 = ph.uav_position(), ph.rover_position()
    ph.set_command(np.array([1.0, -2.0, 0.5]), np.array([0.7, 0.3]))
    ph.step(5)
    assert np.allclose(ph.uav_position() - p0, [0.1, -0.2, 0.05], atol=2e-3)
    assert np.allclose(ph.rover_position() - r0, [0.07, 0.03, 0.0], atol=2e-3)
    mujoco.mj_forward(ph.model.ptr, ph.data.ptr)
    assert np.allclose(ph.uav_velocity(), [1.0, -2.0, 0.5], atol=1e-3)
