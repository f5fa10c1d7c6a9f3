"""The UAV's shaped commands (spec §7.8, issues 15 and 22): the projection onto a ball and
half-spaces, the jerk- and acceleration-bounded command that keeps the barrier, and the bounds
on every step of closed-loop episodes."""

import math

import numpy as np
import pytest

from mjlos.core.avoidance import _ball_and_halfspaces, shape_command
from mjlos.core.config import ControllerConfig
from mjlos.core.geometry import Cylinders, cylinder_normal, cylinder_sdf
from mjlos.core.missions import get_mission
from mjlos.experiments.episode import rollout

DT = 0.1


def _dykstra(z, c, r, nrm, b, iterations=20000):
    """The same projection by plain Dykstra alternating projections (a different algorithm):
    ball, then each half-space in turn; until a whole cycle leaves the point and every
    correction as they were (to 1e-15), or ``iterations`` cycles."""
    sets = 1 + len(b)
    x = z.copy()
    incr = np.zeros((sets, 3))
    for _ in range(iterations):
        x0, incr0 = x.copy(), incr.copy()
        for k in range(sets):
            y = x + incr[k]
            if k == 0:
                d = y - c
                n = np.linalg.norm(d)
                p = c + d * (r / n) if n > r else y
            else:
                a, beta = nrm[k - 1], b[k - 1]
                s = a @ y - beta
                p = y - s * a if s < 0 else y
            incr[k] = y - p
            x = p
        if np.abs(x - x0).max() <= 1e-15 and np.abs(incr - incr0).max() <= 1e-15:
            break
    return x


def _random_problem(rng, m):
    nrm = rng.normal(size=(m, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    c = rng.normal(size=3)
    r = rng.uniform(0.2, 1.0)
    inside = c + rng.normal(size=3) * 0.2 * r  # a point of the ball the half-spaces keep
    b = nrm @ inside - rng.uniform(0.0, 0.5, size=m)
    z = c + rng.normal(size=3) * 2.0
    return z, c, r, nrm, b


@pytest.mark.parametrize("m", [0, 1, 2, 3, 5])
def test_ball_and_halfspaces_is_the_exact_projection(m):
    """Against Dykstra's method run to convergence: the same point, feasible, to 1e-6."""
    rng = np.random.default_rng(m)
    for _ in range(40):
        z, c, r, nrm, b = _random_problem(rng, m)
        w, met = _ball_and_halfspaces(
            z, c, r, np.ascontiguousarray(nrm.reshape(-1, 3)), b.copy(), m
        )
        assert met
        assert np.linalg.norm(w - c) <= r * (1 + 1e-9) + 1e-12
        if m:
            assert np.all(nrm @ w >= b - 1e-9)
        ref = _dykstra(z, c, r, nrm, b)
        assert np.linalg.norm(w - ref) < 1e-6, (w, ref)


def test_ball_and_halfspaces_says_when_they_do_not_meet():
    nrm = np.array([[1.0, 0.0, 0.0]])
    _, met = _ball_and_halfspaces(np.zeros(3), np.zeros(3), 0.5, nrm, np.array([1.0]), 1)
    assert not met


def _wall():
    """One cylinder of radius 5 at the origin, 40 m tall; the UAV is a ball of 0.5 m."""
    return Cylinders([[0.0, 0.0, 0.0]], [5.0], [40.0]).table()


def test_shape_command_keeps_both_bounds_and_the_barrier():
    """Random states round a cylinder: the command changes by at most A·Δt, its acceleration by
    at most J·Δt unless the jerk bound gave way (relaxed 1), and the next step keeps half the
    clearance (the barrier); relaxed 2 never happens from commands that kept the bounds."""
    tab = _wall()
    rng = np.random.default_rng(7)
    a_lim, jerk, rate, inflate = 4.0, 40.0, 0.5, 0.5
    seen = {0: 0, 1: 0}
    for _ in range(400):
        ang = rng.uniform(0, 2 * math.pi)
        x = np.array([math.cos(ang), math.sin(ang), 0.0]) * rng.uniform(5.6, 9.0) + [0, 0, 20.0]
        n = np.array(cylinder_normal(tuple(x), tab, 0, 0.0))
        d = cylinder_sdf(tuple(x), tab, 0, 0.0) - inflate
        prev = rng.normal(size=3)
        prev += (
            max(0.0, -(n @ prev) - 0.3 * rate * d / DT) * n
        )  # a last command that kept the barrier
        prev *= min(1.0, 4.0 / np.linalg.norm(prev))  # ... and v_max
        a_prev = rng.normal(size=3) * 1.5
        v = rng.normal(size=3) * 3.0
        w, relaxed = shape_command(
            tuple(x), tuple(prev), tuple(a_prev), tuple(v), tab, inflate, rate, DT, 0.0, 4.0,
            0.0, 0.0, a_lim, jerk,
        )  # fmt: skip
        w = np.array(w)
        assert relaxed in (0, 1)
        seen[relaxed] += 1
        assert np.linalg.norm(w - prev) <= a_lim * DT + 1e-9
        if relaxed == 0:
            assert np.linalg.norm((w - prev) / DT - a_prev) <= jerk * DT + 1e-6
        assert n @ w >= -rate * d / DT - 1e-9
    assert seen[0] > 200  # the jerk bound holds in most


def test_shape_command_puts_the_barrier_first():
    """Heading straight at the grown surface faster than the bound can stop: the barrier wins
    and says so (relaxed 2)."""
    tab = _wall()
    x = (5.6, 0.0, 20.0)  # 0.1 m outside the grown surface
    prev = (-4.0, 0.0, 0.0)
    w, relaxed = shape_command(x, prev, (0.0, 0.0, 0.0), prev, tab, 0.5, 0.5, DT, 0.0, 4.0, 0.0,
                               0.0, 4.0, 40.0)  # fmt: skip
    assert relaxed == 2
    assert w[0] >= -0.5 * 0.1 / DT - 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("mission", ["forward", "fig8"])
def test_commands_keep_their_bounds_on_every_step(mission):
    """Kinematic rollouts, dense seeds 0-9: the UAV command's acceleration stays within
    accel_limit_u (recovery_accel_u while the link is blocked) on every step, from rest at the
    first; the acceleration bound never gave way."""
    m = get_mission(mission)
    cfg = m.config(ControllerConfig())
    for seed in range(10):
        traj = rollout(m.world("dense", seed), cfg)
        v = np.vstack([np.zeros((1, 3)), traj.v_u[:-1]])
        acc = np.linalg.norm(np.diff(v, axis=0), axis=1) / traj.dt
        blocked = traj.diagnostics["sigma_blk"][:-1] > 0
        bound = np.where(blocked, max(cfg.accel_limit_u, cfg.recovery_accel_u), cfg.accel_limit_u)
        assert np.all(acc <= bound + 1e-9), (seed, acc.max())
        assert not np.any(traj.diagnostics["command_relaxed"] == 2), seed
