"""DWA-LOS (Section 3.4): a dynamic window from the current velocity and acceleration bounds,
uniform samples, rollouts, and a weighted cost with an LOS term from Φ̄_pred.

- **Rover** (a unicycle, as DWA is written for): heading ``θ``, command ``(v, ω)``. The window
  is ``v ∈ [v − a_v Δt, v + a_v Δt] ∩ [0, v_max_v]``, ``ω ∈ [ω − α_v Δt, ω + α_v Δt] ∩
  [−ω_max, ω_max]``, sampled on a uniform ``n_v × n_w`` grid (end points included). A
  candidate's rollout is the exact arc of holding ``(v, ω)``; its velocity this step is the
  chord of one period, so the kinematic plant lands on the arc. No reversing.
- **UAV** (the 3D analogue): a quadrotor has no heading constraint, so its window is the set of
  velocity vectors reachable in one period, the box ``v_prev ± (a_u, a_u, a_z) Δt`` clipped to
  ``|v_z| <= vz_max``, sampled on a uniform ``n_xy × n_xy × n_z`` grid; samples faster than
  ``v_max_u`` are left out (odd counts keep the box centre, the previous velocity, in the set).
  Its rollout is the straight line of holding the velocity; the ground is an obstacle for it.
- **Admissible** (Fox et al. 1997): a rollout of ``horizon`` steps that meets a grown cylinder
  after a path length ``s`` is admissible only if the vehicle can brake within it,
  ``v² <= 2 a s`` (``a`` its acceleration bound).
- **Cost** (minimised), each term in [0, 1]: ``w_goal`` × the goal-reaching error, the change of
  the distance to the goal over the rollout normalised by ``v_max T`` and mapped to [0, 1];
  ``w_obs`` × ``1 − min(c, obstacle_range)/obstacle_range``, ``c`` the least hull clearance along
  the rollout (1 when it meets a cylinder later on); ``w_vel`` × ``|u − v_pref|/v_max`` (at most
  1), ``u`` the forward speed (the UAV's: along its goal direction) and ``v_pref = min(v_max,
  sqrt(2 a d_goal))`` the fastest from which the vehicle can still stop at its goal (with
  ``1 − u/v_max`` DWA circles its goal, and the UAV is paid for moving anywhere); ``w_los`` ×
  Φ̄_pred over the rollout's first H = 3 positions. Weights 1.0/1.0/0.5/0.3 (Section 3.4).
- **Order**: the rover chooses first, its LOS judged against the UAV holding its last velocity;
  then the UAV, against the rover's chosen arc.
- **Fallback** when no sample is admissible: brake at the bound (the rover keeping its turn
  rate, clamped to the window; the UAV each component towards 0) — always inside the window.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mjlos.baselines.common import (
    BaselinePolicy,
    Frame,
    H,
    begin_step,
    cv_path,
    fill_record,
    first_hit,
    path_clearance,
    phi_pred,
)
from mjlos.baselines.nav import NavPolicy, nav_begin, nav_finish
from mjlos.core.declare import require, setting, validate
from mjlos.core.jit import njit
from mjlos.core.vec3 import dot, finite, sub, unit
from mjlos.core.viewpoint import near_table

__all__ = ["DWA", "DWAConfig", "DWANav", "arc_step", "rover_window", "uav_window"]


_DWA = functools.partial(setting, group="DWA-LOS")


@dataclass(frozen=True)
class DWAConfig:
    """DWA-LOS parameters: the paper's weights (Section 3.4) and what it leaves open."""

    w_goal: float = _DWA(1.0, "", ">= 0", "Section 3.4", "goal-reaching cost weight")
    w_obs: float = _DWA(1.0, "", ">= 0", "Section 3.4", "obstacle cost weight")
    w_vel: float = _DWA(0.5, "", ">= 0", "Section 3.4", "velocity cost weight")
    w_los: float = _DWA(0.3, "", ">= 0", "Section 3.4", "LOS cost weight")
    accel_v: float = _DWA(2.0, "m/s²", "> 0", "", "rover linear acceleration bound a_v")
    yaw_accel_v: float = _DWA(3.0, "rad/s²", "> 0", "", "rover angular acceleration bound α_v")
    yaw_rate_v: float = _DWA(1.5, "rad/s", "> 0", "", "rover turn-rate limit ω_max")
    n_v: int = _DWA(5, "", "[1, 64]", "", "rover window samples in v")
    n_w: int = _DWA(7, "", "[1, 64]", "", "... and in ω")
    accel_u: float = _DWA(3.0, "m/s²", "> 0", "", "UAV horizontal acceleration bound per axis a_u")
    accel_z: float = _DWA(2.0, "m/s²", "> 0", "", "UAV vertical acceleration bound a_z")
    vz_max: float = _DWA(1.0, "m/s", "> 0", "", "UAV vertical speed limit")
    n_xy: int = _DWA(3, "", "[1, 15]", "", "UAV window samples per horizontal axis (odd)")
    n_z: int = _DWA(3, "", "[1, 15]", "", "... and vertically (odd)")
    horizon: int = _DWA(
        15, "steps", f"[{H}, 200]", "", "rollout length of the goal and obstacle terms"
    )
    obstacle_range: float = _DWA(
        5.0, "m", "> 0", "", "clearance beyond which the obstacle cost is 0"
    )

    def __post_init__(self) -> None:
        validate(self)
        require(self, "n_xy n_z", lambda v: v % 2, "an odd integer in [1, 15]")

    @staticmethod
    def size(c) -> int:
        return c.n_v * c.n_w + c.n_xy * c.n_xy * c.n_z


# --- the windows ----------------------------------------------------------------------------------
@njit
def _grid(lo: float, hi: float, k: int, n: int) -> float:
    """Sample ``k`` of ``n`` uniform samples of ``[lo, hi]``, end points included."""
    return 0.5 * (lo + hi) if n == 1 else lo + (hi - lo) * k / (n - 1)


@njit
def rover_window(v: float, w: float, dt: float, v_max: float, c):
    """``(v_lo, v_hi, w_lo, w_hi)``: the ``(v, ω)`` reachable in one period from ``(v, ω)``."""
    v_lo = max(0.0, v - c.accel_v * dt)
    v_hi = max(v_lo, min(v_max, v + c.accel_v * dt))
    w_lo = max(-c.yaw_rate_v, w - c.yaw_accel_v * dt)
    w_hi = max(w_lo, min(c.yaw_rate_v, w + c.yaw_accel_v * dt))
    return v_lo, v_hi, w_lo, w_hi


@njit
def uav_window(v, dt: float, c):
    """``(lo, hi)`` 3-tuples: the box of UAV velocities reachable in one period from ``v``."""
    a = (c.accel_u * dt, c.accel_u * dt, c.accel_z * dt)
    lo = (v[0] - a[0], v[1] - a[1], max(-c.vz_max, v[2] - a[2]))
    hi = (v[0] + a[0], v[1] + a[1], min(c.vz_max, v[2] + a[2]))
    return lo, (hi[0], hi[1], max(lo[2], hi[2]))


@njit
def arc_step(x, theta: float, v: float, w: float, dt: float):
    """One period of the unicycle holding ``(v, ω)`` from heading ``θ``: ``(x', θ')``, ``x'``
    exactly on the arc (the chord ``2 v/ω sin(ω Δt/2)`` at heading ``θ + ω Δt/2``)."""
    half = 0.5 * w * dt
    chord = v * dt * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
    a = theta + half
    return (x[0] + chord * math.cos(a), x[1] + chord * math.sin(a), x[2]), theta + w * dt


@njit
def _arc_path(x, theta: float, v: float, w: float, dt: float, out) -> None:
    for j in range(out.shape[0]):
        x, theta = arc_step(x, theta, v, w, dt)
        out[j, 0], out[j, 1], out[j, 2] = x[0], x[1], 0.0


@njit
def _towards_zero(v: float, step: float) -> float:
    """``v`` moved towards 0 by at most ``step``."""
    return max(0.0, v - step) if v > 0.0 else min(0.0, v + step)


@njit
def _goal_cost(x, end, g, span: float) -> float:
    """The change of the distance to ``g`` from ``x`` to ``end``, over ``span``, in [0, 1]."""
    d0 = math.sqrt((g[0] - x[0]) ** 2 + (g[1] - x[1]) ** 2 + (g[2] - x[2]) ** 2)
    d1 = math.sqrt((g[0] - end[0]) ** 2 + (g[1] - end[1]) ** 2 + (g[2] - end[2]) ** 2)
    return min(1.0, max(0.0, 0.5 * (1.0 + (d1 - d0) / span)))


@njit
def _score(row, x0, path, speed, g, v_max, accel, near, inflate, planar, c, dt) -> float:
    """Admissibility, clearance and the cost without its LOS term, into the candidate ``row``;
    returns the cost (``inf`` when not admissible). ``speed``: the forward speed (the UAV's
    along its goal direction, so that the velocity term does not reward moving anywhere fast);
    ``planar``: the rover (else the UAV, whose floor is the ground)."""
    hit = first_hit(x0, path, near, inflate, not planar)
    moving = (
        math.sqrt((path[0, 0] - x0[0]) ** 2 + (path[0, 1] - x0[1]) ** 2 + (path[0, 2] - x0[2]) ** 2)
        / dt
    )
    if hit >= 0 and moving * moving > 2.0 * accel * hit * moving * dt:
        row.admissible = False
        row.clearance = -math.inf
        return math.inf
    row.admissible = True
    clr = 0.0 if hit >= 0 else path_clearance(path, near, inflate, planar)
    row.clearance = clr
    k = path.shape[0] - 1
    end = (path[k, 0], path[k, 1], path[k, 2])
    cost = c.w_goal * _goal_cost(x0, end, g, v_max * path.shape[0] * dt)
    cost += c.w_obs * (1.0 - min(max(clr, 0.0), c.obstacle_range) / c.obstacle_range)
    e = (g[0] - x0[0], g[1] - x0[1], g[2] - x0[2])
    d_goal = math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
    v_pref = min(v_max, math.sqrt(2.0 * accel * d_goal))
    cost += c.w_vel * min(1.0, abs(speed - v_pref) / v_max)
    return cost


class RoverPick(NamedTuple):
    """The rover's choice in its window."""

    v: float  # forward speed [m/s]
    w: float  # turn rate [rad/s]
    fell_back: bool  # no sample was admissible: braked


class Scratch(NamedTuple):
    """The work arrays both windows share, allocated once a step: Φ̄_pred's clearances, minima
    and weights, and a candidate's path."""

    clr: np.ndarray  # (n_samples, N)
    dmin: np.ndarray  # (N,)
    wts: np.ndarray  # (N,)
    path: np.ndarray  # (horizon, 3)


@njit
def _rover_choice(x_v, theta, g_v, other, tab, near, p, q, c, s, cand, w: Scratch) -> RoverPick:
    """The rover's window (:func:`rover_window`) sampled on the ``n_v × n_w`` grid into the
    first rows of ``cand``, each arc costed (:func:`_score`, with ``w_los`` Φ̄_pred against the
    UAV's ``other (H, 3)`` positions); the cheapest admissible, else the fallback: brake at the
    bound, keep turning."""
    dt = p.dt
    clr, dmin, wts, path = w.clr, w.dmin, w.wts, w.path
    v_lo, v_hi, w_lo, w_hi = rover_window(s.speed_v, s.turn_v, dt, p.v_max_v, c)
    best = math.inf
    pick = RoverPick(v_lo, min(max(s.turn_v, w_lo), w_hi), True)
    for i in range(c.n_v):
        v = _grid(v_lo, v_hi, i, c.n_v)
        for j in range(c.n_w):
            turn = _grid(w_lo, w_hi, j, c.n_w)
            _arc_path(x_v, theta, v, turn, dt, path)
            row = cand[i * c.n_w + j]
            row.vehicle = 0
            row.command[0], row.command[1], row.command[2] = v, turn, 0.0
            nx, _ = arc_step(x_v, theta, v, turn, dt)
            row.velocity[0], row.velocity[1], row.velocity[2] = (
                (nx[0] - x_v[0]) / dt,
                (nx[1] - x_v[1]) / dt,
                0.0,
            )
            cost = _score(row, x_v, path, v, g_v, p.v_max_v, c.accel_v, near, p.inflate_v,
                          True, c, dt)  # fmt: skip
            row.phi_pred = math.nan
            if row.admissible:
                row.phi_pred = phi_pred(other, path[:H], tab, q, clr, dmin, wts)
                cost += c.w_los * row.phi_pred
            row.objective = cost
            if cost < best:
                best = cost
                pick = RoverPick(v, turn, False)
    return pick


class UAVPick(NamedTuple):
    """The UAV's choice in its window."""

    v: tuple  # velocity [m/s]
    fell_back: bool  # no sample was admissible: braked


@njit
def _uav_choice(x_u, g_u, other, tab, near, p, q, c, s, cand, k: int, w: Scratch) -> UAVPick:
    """The UAV's window (:func:`uav_window`) sampled on the
    ``n_xy × n_xy × n_z`` grid into ``cand[k:]`` (samples faster than ``v_max_u`` left out),
    each line costed (:func:`_score`, the forward speed along its goal direction, with ``w_los``
    Φ̄_pred against the rover's chosen arc ``other (H, 3)``); the cheapest admissible, else the
    fallback: each component towards 0 at the bound."""
    dt = p.dt
    clr, dmin, wts, path = w.clr, w.dmin, w.wts, w.path
    e_u = unit(sub(g_u, x_u), (0.0, 0.0, 0.0))  # its "forward": towards its goal
    lo, hi = uav_window((s.vel_u[0], s.vel_u[1], s.vel_u[2]), dt, c)
    best = math.inf
    a_xy, a_z = c.accel_u * dt, c.accel_z * dt
    pick = (
        _towards_zero(s.vel_u[0], a_xy),
        _towards_zero(s.vel_u[1], a_xy),
        min(max(_towards_zero(s.vel_u[2], a_z), lo[2]), hi[2]),
    )
    fell_back = True
    for ix in range(c.n_xy):
        for iy in range(c.n_xy):
            for iz in range(c.n_z):
                v = (_grid(lo[0], hi[0], ix, c.n_xy), _grid(lo[1], hi[1], iy, c.n_xy),
                     _grid(lo[2], hi[2], iz, c.n_z))  # fmt: skip
                speed = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
                if speed > p.v_max_u * (1.0 + 1e-12):
                    continue
                cv_path(x_u, v, dt, path)
                row = cand[k]
                k += 1
                row.vehicle = 1
                for ax in range(3):
                    row.command[ax] = v[ax]
                    row.velocity[ax] = v[ax]
                cost = _score(row, x_u, path, dot(v, e_u), g_u, p.v_max_u, c.accel_u, near,
                              p.inflate_u, False, c, dt)  # fmt: skip
                row.phi_pred = math.nan
                if row.admissible:
                    row.phi_pred = phi_pred(path[:H], other, tab, q, clr, dmin, wts)
                    cost += c.w_los * row.phi_pred
                row.objective = cost
                if cost < best:
                    best = cost
                    pick = v
                    fell_back = False
    return UAVPick(pick, fell_back)


@njit
def dwa_body(f: Frame, tab, p, q, c, s, cand, out) -> int:
    """DWA-LOS's choices from the frame ``f``: the rover's window, then the UAV's, the candidates
    into ``cand``, the commands into ``out[0]``; returns 3 if one is not finite, else 0."""
    dt = p.dt
    # the first step: the rover faces its goal, both at rest
    theta = s.heading_v if s.started else math.atan2(f.t_hat[1], f.t_hat[0])
    span = c.horizon * dt
    near_v = near_table(f.x_v, tab, p.v_max_v * span + p.inflate_v + c.obstacle_range)
    near_u = near_table(f.x_u, tab, p.v_max_u * span + p.inflate_u + c.obstacle_range)
    other = np.empty((H, 3))
    cv_path(f.x_u, (s.vel_u[0], s.vel_u[1], s.vel_u[2]), dt, other)  # the UAV holding its velocity
    n = tab.shape[1]
    work = Scratch(np.empty((q.n_samples, n)), np.empty(n), np.empty(n), np.empty((c.horizon, 3)))
    rover = _rover_choice(f.x_v, theta, f.g_v, other, tab, near_v, p, q, c, s, cand, work)
    nx, heading = arc_step(f.x_v, theta, rover.v, rover.w, dt)
    v_v = ((nx[0] - f.x_v[0]) / dt, (nx[1] - f.x_v[1]) / dt, 0.0)
    _arc_path(f.x_v, theta, rover.v, rover.w, dt, other)  # the rover's chosen arc
    uav = _uav_choice(f.x_u, f.g_u, other, tab, near_u, p, q, c, s, cand, c.n_v * c.n_w, work)
    v_u = uav.v
    if not (finite(v_u) and finite(v_v)):
        return 3
    s.started = True
    s.heading_v = heading
    s.speed_v = rover.v
    s.turn_v = rover.w
    s.vel_u[0], s.vel_u[1], s.vel_u[2] = v_u
    s.fallback_v = rover.fell_back
    s.fallback_u = uav.fell_back
    zero = (0.0, 0.0, 0.0)
    fill_record(out[0], f.x_u, f.x_v, v_u, v_v, zero, zero, f.g_u, f.t_hat, tab, p)
    return 0


@njit
def dwa_step(x_u_in, x_v_in, tab, params, pp, cfg, state, cand, out) -> int:
    """One DWA-LOS step into ``out[0]`` (:func:`dwa_body`); returns a status (0: ok, see
    :data:`mjlos.core.diagnostics.STATUS`)."""
    status, f = begin_step(x_u_in, x_v_in, params[0], cand)
    if status:
        return status
    return dwa_body(f, tab, params[0], pp[0], cfg[0], state[0], cand, out)


@njit
def dwa_nav_step(x_u_in, x_v_in, tab, route, params, pp, cfg, nav, state, cand, out) -> int:
    """One DWA-LOS step with the navigation stack (:mod:`mjlos.baselines.nav`); the UAV's window
    is next centred on the command the barrier left (the rover keeps its own ``(v, ω)``)."""
    p = params[0]
    status, f, part = nav_begin(x_u_in, x_v_in, tab, route, p, nav[0], cand)
    if status == 0:
        status = dwa_body(f, tab, p, pp[0], cfg[0], state[0], cand, out)
    if status == 0:
        v_u = nav_finish(f, part, tab, p, nav[0], out[0])
        state[0].vel_u[0], state[0].vel_u[1], state[0].vel_u[2] = v_u
    return status


class DWA(BaselinePolicy):
    """DWA-LOS as a policy. Its carried state (``state``): the rover's heading and last
    ``(v, ω)``, the UAV's last velocity, and whether each fell back to braking."""

    kernel = staticmethod(dwa_step)
    STATE = np.dtype(
        [
            ("started", np.bool_),
            ("heading_v", np.float64),  # rover heading θ [rad]
            ("speed_v", np.float64),  # rover's last v [m/s]
            ("turn_v", np.float64),  # rover's last ω [rad/s]
            ("vel_u", np.float64, (3,)),  # UAV's last velocity [m/s]
            ("fallback_v", np.bool_),  # no admissible sample: braked
            ("fallback_u", np.bool_),
        ],
        align=True,
    )
    CONFIG = DWAConfig

    @staticmethod
    def n_candidates(params) -> int:
        return DWAConfig.size(params)


class DWANav(NavPolicy, DWA):
    """DWA-LOS with the proposed method's route, barrier and detour (:mod:`mjlos.baselines.nav`)."""

    kernel = staticmethod(dwa_nav_step)
