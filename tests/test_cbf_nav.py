"""The stronger baseline and the equal scaffolding of issue 21, against independent truth: the QP
against SciPy's SLSQP and its KKT conditions, the link barrier against a brute-force minimum and
finite differences, the barrier inequalities by exact geometry, the ``+nav`` goals against the
proposed controller's own."""

import numpy as np
import pytest
from scipy.optimize import minimize

from mjlos.baselines.apf import APF, APFNav
from mjlos.baselines.cbf import CBF, CBFConfig, CBFNav, link_barriers
from mjlos.baselines.dwa import DWANav
from mjlos.baselines.vo import VONav
from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller
from mjlos.core.geometry import (
    Cylinders,
    planar_signed_distance,
    segment_clearance,
    signed_distance,
    signed_distance_gradient,
)
from mjlos.core.qp import QP_INFEASIBLE, QP_OK, solve_projection
from mjlos.errors import InputError
from mjlos.experiments.episode import rollout
from mjlos.experiments.methods import METHODS, make_policy
from mjlos.experiments.metrics import episode_metrics

R_U, R_V = 0.3, 0.4
NAV = {"apf_nav": APFNav, "dwa_nav": DWANav, "vo_nav": VONav, "cbf_nav": CBFNav}


# --- the QP -----------------------------------------------------------------------------------------
def test_projection_equals_slsqp_and_meets_kkt(rng):
    """300 random feasible problems (2–6 unknowns, 1–24 rows, ~30 % active): the optimum equals
    SciPy's SLSQP to 1e-7 and meets the KKT conditions: feasible, λ >= 0, ``w − w0 = Aᵀλ``,
    complementary slackness."""
    for _ in range(300):
        n, m = int(rng.integers(2, 7)), int(rng.integers(1, 25))
        A = rng.normal(size=(m, n))
        x_feasible = rng.normal(size=n)
        b = A @ x_feasible - rng.exponential(size=m) * (rng.random(m) < 0.7)
        w0 = 3.0 * rng.normal(size=n)
        w, lam, status = solve_projection(w0, A, b)
        assert status == QP_OK
        np.testing.assert_allclose(w, _slsqp(w0, A, b, x_feasible), atol=1e-7)
        assert np.all(A @ w - b >= -1e-9) and np.all(lam >= 0.0)
        np.testing.assert_allclose(w - w0, A.T @ lam, atol=1e-9)
        assert abs(lam @ (A @ w - b)) < 1e-9


def test_projection_proves_inconsistency_and_takes_degenerate_rows():
    _, _, status = solve_projection([0.0, 0.0], [[1.0, 0.0], [-1.0, 0.0]], [1.0, 0.5])
    assert status == QP_INFEASIBLE  # x >= 1 and x <= -0.5
    _, _, status = solve_projection([0.0], [[0.0]], [1.0])
    assert status == QP_INFEASIBLE  # 0 >= 1
    # the same row three times, a zero row that holds, and three rows through one point in 2D
    A = [[1.0, 1.0], [1.0, 1.0], [2.0, 2.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    w, lam, status = solve_projection([-1.0, -1.0], A, [2.0, 2.0, 4.0, -1.0, 1.0, 1.0])
    assert status == QP_OK
    np.testing.assert_allclose(w, [1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(w - [-1.0, -1.0], np.asarray(A).T @ lam, atol=1e-12)
    with pytest.raises(InputError, match="A, b"):
        solve_projection([0.0, 0.0], [[1.0, 0.0]], [1.0, 2.0])


# --- the link barrier -------------------------------------------------------------------------------
def test_link_barrier_is_the_exact_clearance_with_its_gradient(rng):
    """``h = min_s sdf − m`` equals a brute-force minimum over 20 001 points of the segment; its
    gradient ``(s* n, (1 − s*) n)`` equals central finite differences of that minimum."""
    obs = Cylinders([[10.0, 0.5, 0.0], [20.0, -3.0, 5.0]], [2.0, 1.5], [25.0, 10.0])
    tab = obs.table()
    n = len(obs)
    h, s_at, normal = np.empty(n), np.empty(n), np.empty((n, 3))
    s_grid = np.linspace(0.0, 1.0, 20001)[:, None]

    def brute(x_u, x_v, i):
        pts = x_v + s_grid * (x_u - x_v)
        return signed_distance(pts, obs)[:, i].min()

    for _ in range(20):
        x_v = np.array([rng.uniform(-5, 0), rng.uniform(-5, 5), 0.0])
        x_u = np.array([rng.uniform(25, 35), rng.uniform(-8, 8), rng.uniform(8, 30)])
        link_barriers(x_u, x_v, tab, 0.5, 1e9, h, s_at, normal)
        for i in range(n):
            assert h[i] == pytest.approx(brute(x_u, x_v, i) - 0.5, abs=2e-3)
            eps = 1e-5
            for k in range(3):
                e = np.zeros(3)
                e[k] = eps
                du = (brute(x_u + e, x_v, i) - brute(x_u - e, x_v, i)) / (2 * eps)
                assert s_at[i] * normal[i, k] == pytest.approx(du, abs=2e-2)
                if k < 2:
                    dv = (brute(x_u, x_v + e, i) - brute(x_u, x_v - e, i)) / (2 * eps)
                    assert (1 - s_at[i]) * normal[i, k] == pytest.approx(dv, abs=2e-2)


def test_link_barrier_sees_a_roof_just_below_the_link():
    """A link 0.3 m over a cylinder's top: within ``reach``, its barrier is that clearance less the
    margin, not skipped (the horizontal pre-test clips the segment to the slab grown by the
    reach, where the link passes); one 30 m above is beyond the reach."""
    obs = Cylinders([[10.0, 0.0, 0.0]], [2.0], [10.0])
    tab = obs.table()
    h, s_at, normal = np.empty(1), np.empty(1), np.empty((1, 3))
    x_v, x_u = np.array([0.0, 0.0, 10.3]), np.array([20.0, 0.0, 10.3])
    assert link_barriers(x_u, x_v, tab, 0.1, 5.0, h, s_at, normal) == 1
    assert h[0] == pytest.approx(0.3 - 0.1, abs=1e-9)
    np.testing.assert_allclose(normal[0], [0.0, 0.0, 1.0], atol=1e-6)  # (the top is flat: any s)
    high = np.array([0.0, 0.0, 40.3]), np.array([20.0, 0.0, 40.3])
    assert link_barriers(high[1], high[0], tab, 0.1, 5.0, h, s_at, normal) == 0 and h[0] == np.inf


def test_cbf_keeps_the_link_off_a_cylinder_the_nominal_motion_blocks_it_with():
    """The rover drives past one side of a tower and the UAV past the other: their nominal
    commands (eq. 1 to the goals) put the tower in the link; the CBF's commands keep the link's
    exact clearance (true radius) above 0 at every step, and it still gets both home."""
    obs = Cylinders([[20.0, 0.0, 0.0]], [3.0], [40.0])
    cfg = ControllerConfig(uav_goal="independent")
    world = _world(obs, start_u=[5.0, 8.0, 15.0], start_v=[5.0, -8.0, 0.0],
                   goal_u=[35.0, 8.0, 15.0], goal_v=[35.0, -8.0, 0.0])  # fmt: skip
    nominal = _nominal_link_clearance(world, cfg)
    assert nominal.min() < 0.0  # the straight lines put the tower in the link
    pol = CBF.from_world(world, cfg)
    tr = rollout(world, policy=pol, max_steps=400)
    c = _link_clearance(tr.x_u, tr.x_v, obs)
    assert c.min() > 0.0 and tr.reached


# --- the CBF policy -----------------------------------------------------------------------------------
def test_cbf_registered_and_refuses_bad_parameters(dense0):
    assert isinstance(make_policy("cbf", dense0, radius_u=R_U, radius_v=R_V), CBF)
    assert isinstance(make_policy("cbf_nav", dense0), CBFNav)
    with pytest.raises(InputError, match="alpha_obs"):
        CBF.from_world(dense0, params=CBFConfig(alpha_obs=20.0))  # α Δt = 2 > 1
    with pytest.raises(InputError, match="los_range"):
        CBFConfig(los_margin=3.0, los_range=2.0)
    with pytest.raises(InputError, match="max_links"):
        CBFConfig(max_links=0)


@pytest.fixture(scope="module")
def cbf_run(dense0):
    pol = CBF.from_world(dense0, radius_u=R_U, radius_v=R_V)
    return pol, rollout(dense0, policy=pol, max_steps=400)


def test_cbf_commands_meet_every_obstacle_barrier(dense0, cbf_run):
    """Every step's commands meet ``∇h·v >= −α h`` for every cylinder (exact signed distance
    and its gradient, the hulls grown by radius + buffer) and the ground, the speed limits hold,
    the QP solved every step and the run is deterministic."""
    pol, tr = cbf_run
    c, p = pol.config, pol.params
    obs = dense0.obstacles
    grow_u, grow_v = R_U + c.buffer, R_V + c.buffer
    h_u = signed_distance(tr.x_u, obs, grow_u)
    n_u = signed_distance_gradient(tr.x_u, obs, grow_u)
    assert np.all(np.einsum("kij,kj->ki", n_u, tr.v_u) >= -p.alpha_obs * h_u - 1e-9)
    assert np.all(tr.v_u[:, 2] >= -p.alpha_obs * (tr.x_u[:, 2] - grow_u) - 1e-9)
    h_v = planar_signed_distance(tr.x_v, obs, grow_v)
    d = tr.x_v[:, None, :2] - obs.centers[None, :, :2]
    n_v = d / np.linalg.norm(d, axis=2, keepdims=True)
    assert np.all(np.einsum("kij,kj->ki", n_v, tr.v_v[:, :2]) >= -p.alpha_obs * h_v - 1e-9)
    assert np.linalg.norm(tr.v_u, axis=1).max() <= c.v_max_u * (1 + 1e-12)
    assert np.linalg.norm(tr.v_v, axis=1).max() <= c.v_max_v * (1 + 1e-12)
    again = rollout(dense0, policy=pol, max_steps=400)
    assert np.array_equal(again.x_u, tr.x_u) and np.array_equal(again.x_v, tr.x_v)


def test_cbf_closed_loop_in_a_dense_world(dense0, cbf_run):
    pol, tr = cbf_run
    m = episode_metrics(tr, dense0, 10.0, R_U, R_V)
    assert m["collisions"] == 0 and m["los_fraction_exact"] == 1.0
    assert pol.state["qp_status"] == QP_OK


# --- +nav -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(NAV))
def test_nav_policy_follows_the_proposed_route_and_goal(dense0, name):
    """A ``*_nav`` baseline plans the rover route the proposed controller plans, and aims the UAV
    at the spot the proposed controller's "ahead" mode (no viewpoint search) aims at along it."""
    cfg = ControllerConfig(uav_goal="ahead", goal_slew=0.0)
    assert isinstance(make_policy(name, dense0, cfg), NAV[name])  # the registry builds this class
    for x_v in ([5.0, 3.0, 0.0], [50.0, 40.0, 0.0], [95.0, 97.0, 0.0]):
        x_u = np.array(x_v) + [2.0, -1.0, 18.0]
        ctl = Controller.from_world(dense0, cfg)
        pol = NAV[name].from_world(dense0, cfg)
        g_ctl = ctl.step(x_u, x_v).diagnostics.goal_u
        g_pol = pol.step(x_u, x_v).diagnostics.goal_u
        np.testing.assert_array_equal(pol.route, ctl.route)
        np.testing.assert_allclose(g_pol, g_ctl, atol=1e-12)
    pol.reset()
    assert pol.route is None  # planned again at the next step


@pytest.fixture(scope="module")
def nav_runs(dense0):
    out = {}
    for name in ("apf_nav", "cbf_nav"):
        pol = NAV[name].from_world(dense0, radius_u=R_U, radius_v=R_V)
        out[name] = (pol, rollout(dense0, policy=pol, max_steps=300))
    return out


@pytest.mark.parametrize("name", ["apf_nav", "cbf_nav"])
def test_nav_commands_keep_the_barrier(dense0, nav_runs, name):
    """Each command keeps a share ``1 − rate`` of every clearance over the next step, by exact
    geometry on the grown cylinders (the barrier's promise, spec §7.8), for both vehicles."""
    pol, tr = nav_runs[name]
    c = pol.config
    obs = dense0.obstacles
    for x, v, grow, planar in ((tr.x_u, tr.v_u, R_U, False), (tr.x_v, tr.v_v, R_V, True)):
        sdf = planar_signed_distance if planar else signed_distance
        now = sdf(x, obs, grow + c.buffer)
        nxt = sdf(x + c.dt * v, obs, grow + c.buffer)
        safe = now >= 0.0
        assert np.all(nxt[safe] >= (1.0 - c.barrier_rate) * now[safe] - 1e-9)


def test_nav_takes_apf_out_of_its_local_minimum():
    """Dense seed 2 stalls APF in a gap between two cylinders (test_baselines); with the route
    the same APF drives round them and reaches both goals, without a collision."""
    from mjlos.core.world import sample_world

    world = sample_world("dense", 2)
    tr = rollout(world, policy=APFNav.from_world(world, radius_u=R_U, radius_v=R_V),
                 max_steps=1200)  # fmt: skip
    m = episode_metrics(tr, world, 10.0, R_U, R_V)
    assert m["reached"] and m["collisions"] == 0 and not m["stalled"]
    bare = rollout(world, policy=APF.from_world(world, radius_u=R_U, radius_v=R_V), max_steps=900)
    assert not bare.reached


def test_proposed_bare_drops_only_the_navigation_stack():
    cfg = METHODS["proposed_bare"].configure()
    base = ControllerConfig()
    assert (cfg.route, cfg.detour, cfg.barrier_rate) == (False, False, 0.0)
    changed = {k for k in base.__dataclass_fields__ if getattr(cfg, k) != getattr(base, k)}
    assert changed == {"route", "detour", "barrier_rate"}


# --- helpers ------------------------------------------------------------------------------------------
def _slsqp(w0, A, b, x0) -> np.ndarray:
    """SciPy's SLSQP on ``min ½‖w − w0‖², A w >= b`` from ``x0`` (it may end on "positive
    directional derivative" at the optimum: its point is what is compared)."""
    cons = [{"type": "ineq", "fun": lambda x: A @ x - b, "jac": lambda x: A}]
    res = minimize(lambda x: 0.5 * np.sum((x - w0) ** 2), x0, jac=lambda x: x - w0,
                   constraints=cons, method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})  # fmt: skip
    return res.x


def _world(obs, start_u, start_v, goal_u, goal_v):
    from mjlos.core.world import World

    return World(obs, np.array(start_u), np.array(start_v), np.array(goal_u), np.array(goal_v),
                 (-20.0, 60.0, -40.0, 40.0, 0.0, 60.0))  # fmt: skip


def _link_clearance(x_u, x_v, obs) -> np.ndarray:
    """The exact least clearance of each link ``[x_v, x_u]`` from the true cylinders."""
    return np.array([segment_clearance(a, b, obs).min() for a, b in zip(x_u, x_v, strict=True)])


def _nominal_link_clearance(world, cfg):
    """The link's exact clearance along the straight, eq. 1 motion of both vehicles."""
    x_u, x_v = world.start_u.astype(float), world.start_v.astype(float)
    out = []
    for _ in range(400):
        for x, g, mu, v_max in ((x_u, world.goal_u, cfg.mu_u, cfg.v_max_u),
                                (x_v, world.goal_v, cfg.mu_v, cfg.v_max_v)):  # fmt: skip
            f = -mu * (x - g)
            x += cfg.dt * f * min(1.0, v_max / max(np.linalg.norm(f), 1e-12))
        out.append(_link_clearance([x_u], [x_v], world.obstacles)[0])
    return np.array(out)


@pytest.mark.parametrize("cls", [CBF, APFNav])
def test_baselines_follow_a_changing_obstacle_set(dense0, cls):
    """``set_obstacles`` (a sudden occluder, moving obstacles): the next step assesses the new set
    (its Φ̄ is the assessor's of the new cylinders), and a nav baseline's route that the new
    cylinder blocks is planned again."""
    from mjlos.core.los import Assessor

    pol = cls.from_world(dense0)
    x_u, x_v = dense0.start_u, dense0.start_v
    pol.step(x_u, x_v)
    mid = 0.5 * (x_u + x_v)
    tower = Cylinders([[mid[0], mid[1], 0.0]], [1.0], [40.0])
    more = Cylinders(np.vstack([dense0.obstacles.centers, tower.centers]),
                     np.concatenate([dense0.obstacles.radii, tower.radii]),
                     np.concatenate([dense0.obstacles.heights, tower.heights]))  # fmt: skip
    before = getattr(pol, "route", None)
    pol.set_obstacles(more)
    d = pol.step(x_u, x_v).diagnostics
    assert d.phi_bar == Assessor(more, pol.config)(x_u, x_v).phi_bar
    assert d.sigma_blk > 0.0  # the tower stands in the link
    if before is not None:  # (the tower is on the rover's first metres: the route is replanned)
        assert not np.array_equal(pol.route, before)
