"""What the three baselines share (Section 3.4, spec §8): the mission, the unified LOS protocol,
the obstacle model and the policy shell.

- **Mission.** The UGV drives to its goal; the UAV's goal is the spot ``config.lead`` ahead of
  the rover along its heading ``t̂_v`` (eq. 3) at ``config.altitude``, blending into the final
  UAV goal within ``handover_radius`` of the rover's goal — the proposed method's "ahead" mode,
  composed from the same functions (:func:`mission_goal`). ``uav_goal="independent"`` flies to
  the fixed final goal instead.
- **LOS protocol.** ``Φ̄_pred = (1/H) Σ_{j=1..H} Φ̄(x_u(j), x_v(j))``, ``H = 3``, over the
  positions a candidate command reaches (:func:`mjlos.core.los.phi_pred`); Φ̄ is
  :func:`mjlos.core.los.assess` (eq. 36), the proposed controller's own metric.
- **Obstacles.** Each cylinder grows by the vehicle's radius plus ``config.buffer`` (as the
  proposed method's avoidance does); the UAV sees the exact signed distance, the rover the
  horizontal one to ground-standing cylinders. A move collides when the exact segment test
  (:func:`mjlos.core.geometry.segment_meets`) finds the step meeting a grown cylinder.
- **Limits.** Every command is saturated at ``v_max_u`` / ``v_max_v``; the rover's z is 0.

Compiled pieces are small functions of 3-tuples; each baseline's step composes them.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from mjlos.core.config import ControllerConfig
from mjlos.core.controller import CompiledPolicy
from mjlos.core.declare import record_dtype, write_record
from mjlos.core.diagnostics import vector3
from mjlos.core.fields import ahead_score, handover_weight, ugv_forward
from mjlos.core.geometry import (
    Cylinders,
    cylinder_planar_sdf,
    cylinder_sdf,
    segment_meets,
)
from mjlos.core.jit import njit, records
from mjlos.core.los import H_PRED as H
from mjlos.core.los import assess, controller_table, cv_path, phi_pred, phi_pred_cv
from mjlos.core.params import pack_params
from mjlos.core.step import put_commands_and_los, step_positions
from mjlos.core.vec3 import add, norm, put, scale, sub
from mjlos.core.viewpoint import spot
from mjlos.errors import InputError

__all__ = [
    "CANDIDATE",
    "BaselinePolicy",
    "Frame",
    "H",
    "LOSPredictor",
    "begin_step",
    "cv_path",
    "mission_goal",
    "no_frame",
    "phi_pred",
    "start_step",
    "uav_spot",
]

# One evaluated candidate command of a sampling baseline (DWA-LOS, VO-LOS).
CANDIDATE = np.dtype(
    [
        ("vehicle", np.int64),  # 0: rover, 1: UAV, -1: unused row
        ("command", np.float64, (3,)),  # DWA rover: (v, ω, 0); otherwise the velocity [m/s]
        ("velocity", np.float64, (3,)),  # the velocity this step's command gives [m/s]
        ("admissible", np.bool_),  # survives the collision test
        ("clearance", np.float64),  # least hull clearance along its rollout [m]
        ("phi_pred", np.float64),  # Φ̄_pred (NaN when not evaluated: not admissible)
        ("objective", np.float64),  # DWA: cost (minimised); VO: score (maximised)
    ],
    align=True,
)


def pack_config(cfg) -> np.ndarray:
    """A one-element record of ``cfg``'s compiled fields
    (:func:`mjlos.core.declare.record_dtype`, the generator of :data:`~mjlos.core.params.PARAMS`
    too)."""
    rec = records(1, record_dtype(type(cfg)))
    write_record(rec[0], cfg)
    return rec


# --- the mission --------------------------------------------------------------------------------
@njit
def mission_goal(x_v, p):
    """``(x_u^g, t̂_v)``: the UAV's goal this step and the rover's heading (eq. 3).

    ``P x_v + min(ℓ, remaining) t̂_v + z_alt ẑ``, blended into the final UAV goal by
    :func:`~mjlos.core.fields.handover_weight` (the proposed method's "ahead" mode, spec §7.4), or the
    fixed final goal when ``p.fixed_uav_goal``.
    """
    t_hat = ugv_forward(x_v, (p.goal_v[0], p.goal_v[1], p.goal_v[2]))
    return uav_spot(x_v, t_hat, p), t_hat


@njit
def uav_spot(x_v, t_hat, p):
    """The UAV's goal for the rover at ``x_v`` heading along ``t_hat``: the spot ``min(ℓ,
    remaining)`` ahead at the altitude, blended into the final UAV goal within
    ``handover_radius`` of the rover's goal (or that goal itself when ``p.fixed_uav_goal``)."""
    goal_u = (p.goal_u[0], p.goal_u[1], p.goal_u[2])
    if p.fixed_uav_goal:
        return goal_u
    goal_v = (p.goal_v[0], p.goal_v[1], p.goal_v[2])
    remaining = math.sqrt((goal_v[0] - x_v[0]) ** 2 + (goal_v[1] - x_v[1]) ** 2)
    g = spot(x_v, t_hat, min(p.lead, remaining), 0.0, p.altitude)
    h = handover_weight(x_v, goal_v, p.handover_radius)
    return add(scale(g, 1.0 - h), scale(goal_u, h))


# --- the unified LOS protocol -------------------------------------------------------------------
@njit
def _phi_pred_cv(x_u, v_u, x_v, v_v, tab, pp, clr, dmin, w) -> float:
    return phi_pred_cv(x_u, v_u, x_v, v_v, tab, pp[0], clr, dmin, w)


@njit
def _phi_pred_paths(path_u, path_v, tab, pp, clr, dmin, w) -> float:
    return phi_pred(path_u, path_v, tab, pp[0], clr, dmin, w)


def prediction_params(config: ControllerConfig) -> np.ndarray:
    """The parameter record the predictions assess with: ``config``'s, with eq. 24's cheap
    blockage indicator (Φ̄ does not depend on it; the exact segment search would only cost)."""
    return pack_params(dataclasses.replace(config, blockage="softmin"))


class LOSPredictor:
    """``Φ̄_pred`` (Section 3.4) for one obstacle set and config, from Python: what every baseline
    computes for each candidate, here for analysis and tests."""

    def __init__(self, obstacles: Cylinders, config: ControllerConfig | None = None):
        cfg = config if config is not None else ControllerConfig()
        self.config = cfg
        self._table, _ = controller_table(obstacles)
        self._pp = prediction_params(cfg)
        n = len(obstacles)
        self._scratch = (np.empty((cfg.n_samples, n)), np.empty(n), np.empty(n))

    def __call__(self, x_u, v_u, x_v, v_v) -> float:
        """Φ̄_pred of holding the velocities ``v_u``, ``v_v`` for ``H`` steps from ``x_u``, ``x_v``."""
        a, b, c, d = (
            vector3(x, n) for x, n in ((x_u, "x_u"), (v_u, "v_u"), (x_v, "x_v"), (v_v, "v_v"))
        )
        return float(_phi_pred_cv(a, b, c, d, self._table, self._pp, *self._scratch))

    def along(self, path_u, path_v) -> float:
        """Φ̄_pred over given predicted positions ``(H, 3)`` each."""
        pu = np.ascontiguousarray(path_u, dtype=float)
        pv = np.ascontiguousarray(path_v, dtype=float)
        if pu.shape != pv.shape or pu.ndim != 2 or pu.shape[1] != 3 or len(pu) < 1:
            raise InputError(f"paths: expected two (H, 3) arrays, got {pu.shape} and {pv.shape}")
        return float(_phi_pred_paths(pu, pv, self._table, self._pp, *self._scratch))


# --- the obstacle model ---------------------------------------------------------------------------
@njit
def hull_clearance(x, tab, inflate: float, planar: bool) -> float:
    """Least signed distance from ``x`` to the cylinders grown by ``inflate`` (the rover:
    horizontal, ground-standing cylinders only); for the UAV the ground is an obstacle too."""
    c = math.inf if planar else x[2] - inflate
    for i in range(tab.shape[1]):
        if planar:
            c = min(c, cylinder_planar_sdf(x, tab, i, inflate))
        else:
            c = min(c, cylinder_sdf(x, tab, i, inflate))
    return c


@njit
def first_hit(x0, path, tab, inflate: float, ground: bool) -> int:
    """Index ``j`` of the first move ``path[j − 1] → path[j]`` (``path[−1]`` = ``x0``) that meets
    a cylinder grown by ``inflate`` (its slab grown alike), by the exact segment test, or with
    ``ground`` ends within ``inflate`` of the ground (the UAV's floor); −1: none."""
    a = (x0[0], x0[1], x0[2])
    for j in range(path.shape[0]):
        b = (path[j, 0], path[j, 1], path[j, 2])
        if ground and b[2] <= inflate:
            return j
        for i in range(tab.shape[1]):
            if segment_meets(a, b, tab, i, inflate, inflate):
                return j
        a = b
    return -1


@njit
def path_clearance(path, tab, inflate: float, planar: bool) -> float:
    """Least :func:`hull_clearance` over the rows of ``path``."""
    c = math.inf
    for j in range(path.shape[0]):
        c = min(c, hull_clearance((path[j, 0], path[j, 1], path[j, 2]), tab, inflate, planar))
    return c


# --- diagnostics ------------------------------------------------------------------------------------
@njit
def fill_record(d, x_u, x_v, v_u, v_v, f_u, f_v, g_u, t_hat, tab, p) -> None:
    """The :data:`~mjlos.core.diagnostics.DIAGNOSTICS` fields a baseline has: the commands, its
    preference ``f`` (APF: the force; VO: the desired velocity; DWA: 0), the UAV goal, the LOS
    assessment of the current state (eqs. 10–24, 36), the lead (eq. 4) and ``e_d``. The
    modulation fields read as no modulation (``M = I``)."""
    n = tab.shape[1]
    los = assess(x_u, x_v, tab, p, np.empty((p.n_samples, n)), np.empty(n), np.empty(n))
    put_commands_and_los(d, v_u, v_v, f_u, f_v, g_u, los)
    d.rho = 0.0
    d.leash = 1.0
    d.sigma_f = max(0.0, -ahead_score(x_u, x_v, t_hat))
    d.lead = ahead_score(x_u, x_v, t_hat)
    d.e_d = norm(sub(x_u, x_v)) - p.d_d
    for r in range(3):
        d.eig_u[r] = 1.0
        d.eig_v[r] = 1.0
        for c in range(3):
            one = 1.0 if r == c else 0.0
            d.basis_u[r, c] = one
            d.basis_v[r, c] = one
            d.m_u[r, c] = one
            d.m_v[r, c] = one
    put(d.viewpoint, (0.0 if p.fixed_uav_goal else p.lead, 0.0, p.altitude))
    d.status = 0


class Frame(NamedTuple):
    """What every baseline's step starts from: the positions and the shared mission's goals."""

    x_u: tuple  # the UAV's position [m]
    x_v: tuple  # the rover's, on z = 0 [m]
    g_u: tuple  # the UAV's goal this step (:func:`mission_goal`) [m]
    g_v: tuple  # the rover's goal [m]
    t_hat: tuple  # the rover's heading t̂_v, eq. 3


@njit(inline="always")
def start_step(x_u_in, x_v_in, cand):
    """``(x_u, x_v, status)``: the positions and the status the proposed step would return for
    them (:func:`mjlos.core.step.step_positions`); when it is 0, the candidate rows ``cand``
    marked unused."""
    x_u, x_v, status = step_positions(x_u_in, x_v_in)
    if status == 0:
        for r in range(cand.shape[0]):
            cand[r].vehicle = -1
    return x_u, x_v, status


@njit(inline="always")
def no_frame(x_u, x_v) -> Frame:
    """The frame of a step that failed its positions' check (it means nothing)."""
    return Frame(x_u, x_v, x_u, x_v, (1.0, 0.0, 0.0))


@njit
def begin_step(x_u_in, x_v_in, p, cand):
    """``(status, Frame)`` of a baseline's step (:func:`start_step`): the frame of the shared
    mission when the status is 0 (else :func:`no_frame`)."""
    x_u, x_v, status = start_step(x_u_in, x_v_in, cand)
    if status:
        return status, no_frame(x_u, x_v)
    g_u, t_hat = mission_goal(x_v, p)
    return 0, Frame(x_u, x_v, g_u, (p.goal_v[0], p.goal_v[1], 0.0), t_hat)


# --- the policy shell -------------------------------------------------------------------------------
class BaselinePolicy(CompiledPolicy):
    """A baseline as a policy (``reset()``, ``step(x_u, x_v)``): the shell of
    :class:`~mjlos.core.controller.Controller` (:class:`~mjlos.core.controller.CompiledPolicy`,
    whose arguments it takes, and ``params``: the baseline's own config), its carried state in a
    record that ``reset()`` restores.

    Subclasses set ``kernel`` (the compiled step, a staticmethod), ``STATE`` (the carried state's dtype),
    ``CONFIG`` (their config class) and ``n_candidates(params)``.
    """

    STATE = np.dtype([("phi_pred", np.float64)])
    CONFIG = None

    def __init__(self, obstacles: Cylinders, goal_u, goal_v, config: ControllerConfig | None = None,
                 params=None, radius_u: float = 0.0, radius_v: float = 0.0):  # fmt: skip
        self.params = params
        super().__init__(obstacles, goal_u, goal_v, config, radius_u, radius_v)

    def _build(self) -> None:
        if self.params is None:
            self.params = self.CONFIG()
        elif not isinstance(self.params, self.CONFIG):
            raise InputError(
                f"params: expected a {self.CONFIG.__name__}, got {type(self.params).__name__}"
            )
        cfg = self.config
        self._p = pack_params(cfg, self.goal_u, self.goal_v, self.radius_u, self.radius_v)
        self._pp = prediction_params(cfg)
        self._c = pack_config(self.params)
        self._state = records(1, self.STATE)
        self._cand = records(max(self.n_candidates(self.params), 1), CANDIDATE)
        self._args = self._extra_args()
        self.reset()
        self._pin()

    @staticmethod
    def n_candidates(params) -> int:
        return 0

    def _extra_args(self) -> tuple:
        """Arrays the kernel takes after the config record (VO: its speed levels)."""
        return ()

    def compiled_args(self) -> tuple:
        return (self._local, self._p, self._pp, self._c, *self._args, self._state, self._cand)

    def reset(self) -> None:
        """Forget the carried state: the next step is an episode's first."""
        self._state[:] = records(1, self.STATE)
        self._cand[:] = records(len(self._cand), CANDIDATE)
        self._cand["vehicle"] = -1
        self._local_at = None  # the local table is chosen again at the next step (spec §7.11)

    def candidates(self) -> np.ndarray:
        """A copy of the last step's evaluated candidates (:data:`CANDIDATE` rows; unused rows
        dropped): rover rows first, then the UAV's."""
        c = self._cand[self._cand["vehicle"] >= 0]
        return np.array(c, dtype=CANDIDATE)
