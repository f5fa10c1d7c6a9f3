"""VO-LOS (Section 3.4): sampled candidate velocities around the goal direction at several speed
levels; those whose H = 3-step rollout collides are rejected; the best score wins.

For each vehicle, with its desired direction ``d̂`` (towards its goal; the rover's horizontal)
and desired speed ``v_des = min(v_max, approach_gain ‖g − x‖)``:

- **Candidates**: ``directions`` headings, ``d̂`` turned about ẑ by ``0, ±δ, ±2δ, …``
  (``δ = fan / (directions // 2)``; the default 16 over ``fan = π`` covers the circle in 22.5°
  steps), times ``speed_levels`` fractions of ``v_des`` — 16 × 4 = 64 (Section 3.4). The UAV's
  turn keeps its climb angle.
- **Rejection**: a candidate is rejected when a move of its constant-velocity rollout, H = 3
  steps, meets a cylinder grown by the vehicle's radius + buffer (the exact segment test;
  for the UAV the ground too). This sampled test is the velocity obstacle of the static
  cylinders over the horizon ``H Δt``.
- **Score** (maximised), each term in [0, 1]: ``w_align (1 + cos ∠(v, d̂))/2`` +
  ``w_safety min(c, safety_range)/safety_range`` (``c`` the least hull clearance at the
  rollout's positions) + ``w_speed ‖v‖/v_max`` + ``w_los (1 − Φ̄_pred)``; the paper gives no
  weights, so DWA-LOS's 1.0/1.0/0.5/0.3 are used.
- **Order**: the rover first, its LOS judged against the UAV holding its last velocity; then the
  UAV against the rover's chosen velocity.
- **Fallback** when every candidate is rejected: stop (``v = 0``), or, when the vehicle already
  stands inside a grown cylinder (where stopping cannot be safe), the candidate whose rollout
  ends with the most clearance.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from mjlos.baselines.common import (
    BaselinePolicy,
    Frame,
    H,
    begin_step,
    cv_path,
    fill_record,
    first_hit,
    hull_clearance,
    path_clearance,
    phi_pred,
)
from mjlos.baselines.nav import NavPolicy, nav_begin, nav_finish
from mjlos.core.declare import Items, setting, validate
from mjlos.core.jit import njit
from mjlos.core.vec3 import dot, finite, norm, scale, sub
from mjlos.core.viewpoint import near_table

__all__ = ["VO", "VOConfig", "VONav", "candidate_direction"]


_VO = functools.partial(setting, group="VO-LOS")


@dataclass(frozen=True)
class VOConfig:
    """VO-LOS parameters: the candidate set of Section 3.4 (64 velocities) and what the paper
    leaves open."""

    directions: int = _VO(16, "", "[2, 256]", "Section 3.4", "headings around the goal direction")
    speed_levels: tuple[float, ...] = _VO(
        (0.25, 0.5, 0.75, 1.0),
        "",
        Items((1, 16), "(0, 1]"),
        "Section 3.4",
        "fractions of v_des (16 × 4 = 64 candidates)",
        compiled="read in VO.__init__",
    )
    fan: float = _VO(
        math.pi,
        "rad",
        "(0, 3.141592653589793]",
        "",
        "the headings span ±fan about the goal direction",
    )
    approach_gain: float = _VO(
        1.2, "1/s", "> 0", "eq. 1", "v_des = min(v_max, gain · distance to the goal)"
    )
    safety_range: float = _VO(3.0, "m", "> 0", "", "clearance beyond which the safety term is full")
    w_align: float = _VO(1.0, "", ">= 0", "", "direction alignment weight (DWA-LOS's goal weight)")
    w_safety: float = _VO(1.0, "", ">= 0", "", "safety margin weight (DWA-LOS's obstacle weight)")
    w_speed: float = _VO(0.5, "", ">= 0", "", "speed preference weight (DWA-LOS's velocity weight)")
    w_los: float = _VO(0.3, "", ">= 0", "", "LOS score weight (DWA-LOS's LOS weight)")

    def __post_init__(self) -> None:
        validate(self)

    @property
    def size(self) -> int:
        return self.directions * len(self.speed_levels)


@njit
def candidate_direction(d, m: int, n: int, fan: float):
    """Heading ``m`` of ``n``: ``d`` turned about ẑ by ``0, +δ, −δ, +2δ, …``, ``δ = fan/(n//2)``;
    returns ``(direction, angle)``."""
    k = (m + 1) // 2
    angle = (k if m % 2 else -k) * fan / (n // 2)
    ca, sa = math.cos(angle), math.sin(angle)
    return (ca * d[0] - sa * d[1], sa * d[0] + ca * d[1], d[2]), angle


@njit
def _choose(x, g, v_max, inflate, planar, x_other, v_other, levels, tab, near, q, c, cand, k0):
    """Score one vehicle's candidates into ``cand[k0:]``: ``(velocity, desired, fell_back, k)``
    with ``k`` the next free row. ``planar``: the rover (else the UAV, floored by the ground)."""
    e = sub(g, x)
    if planar:
        e = (e[0], e[1], 0.0)
    dist = norm(e)
    d = scale(e, 1.0 / dist) if dist > 0.0 else (1.0, 0.0, 0.0)
    v_des = min(v_max, c.approach_gain * dist)
    n = tab.shape[1]
    clr = np.empty((q.n_samples, n))
    dmin = np.empty(n)
    wts = np.empty(n)
    path = np.empty((H, 3))
    other = np.empty((H, 3))
    cv_path(x_other, v_other, q.dt, other)
    best = -math.inf
    pick = (0.0, 0.0, 0.0)
    escape = (0.0, 0.0, 0.0)
    escape_clr = -math.inf
    k = k0
    for m in range(c.directions):
        u, _ = candidate_direction(d, m, c.directions, c.fan)
        align = 0.5 * (1.0 + dot(u, d))
        for lv in range(levels.shape[0]):
            v = scale(u, levels[lv] * v_des)
            cv_path(x, v, q.dt, path)
            row = cand[k]
            k += 1
            row.vehicle = 0 if planar else 1
            for a in range(3):
                row.command[a] = v[a]
                row.velocity[a] = v[a]
            hit = first_hit(x, path, near, inflate, not planar)
            clear = path_clearance(path, near, inflate, planar)
            row.clearance = clear
            row.admissible = hit < 0
            row.phi_pred = math.nan
            row.objective = -math.inf
            last = hull_clearance((path[H - 1, 0], path[H - 1, 1], path[H - 1, 2]), near,
                                  inflate, planar)  # fmt: skip
            if last > escape_clr:
                escape_clr = last
                escape = v
            if hit >= 0:
                continue
            if planar:
                row.phi_pred = phi_pred(other, path, tab, q, clr, dmin, wts)
            else:
                row.phi_pred = phi_pred(path, other, tab, q, clr, dmin, wts)
            score = c.w_align * align
            score += c.w_safety * min(clear, c.safety_range) / c.safety_range
            score += c.w_speed * norm(v) / v_max
            score += c.w_los * (1.0 - row.phi_pred)
            row.objective = score
            if score > best:
                best = score
                pick = v
    fell_back = best == -math.inf
    if fell_back and hull_clearance(x, near, inflate, planar) <= 0.0:
        pick = escape  # standing inside a grown cylinder: get out
    return pick, scale(d, v_des), fell_back, k


@njit
def vo_body(f: Frame, tab, p, q, c, levels, s, cand, out) -> int:
    """VO-LOS's choices from the frame ``f``: the rover's candidates, then the UAV's, into
    ``cand``, the commands into ``out[0]``; returns 3 if one is not finite, else 0."""
    reach = H * p.dt
    near_v = near_table(f.x_v, tab, p.v_max_v * reach + p.inflate_v + c.safety_range)
    near_u = near_table(f.x_u, tab, p.v_max_u * reach + p.inflate_u + c.safety_range)
    last_u = (s.vel_u[0], s.vel_u[1], s.vel_u[2])
    v_v, f_v, fb_v, k = _choose(f.x_v, f.g_v, p.v_max_v, p.inflate_v, True, f.x_u, last_u,
                                levels, tab, near_v, q, c, cand, 0)  # fmt: skip
    v_v = (v_v[0], v_v[1], 0.0)
    v_u, f_u, fb_u, k = _choose(f.x_u, f.g_u, p.v_max_u, p.inflate_u, False, f.x_v, v_v,
                                levels, tab, near_u, q, c, cand, k)  # fmt: skip
    if not (finite(v_u) and finite(v_v)):
        return 3
    s.vel_u[0], s.vel_u[1], s.vel_u[2] = v_u
    s.fallback_v = fb_v
    s.fallback_u = fb_u
    fill_record(out[0], f.x_u, f.x_v, v_u, v_v, f_u, f_v, f.g_u, f.t_hat, tab, p)
    return 0


@njit
def vo_step(x_u_in, x_v_in, tab, params, pp, cfg, levels, state, cand, out) -> int:
    """One VO-LOS step into ``out[0]`` (:func:`vo_body`); returns a status (0: ok, see
    :data:`mjlos.core.diagnostics.STATUS`)."""
    status, f = begin_step(x_u_in, x_v_in, params[0], cand)
    if status:
        return status
    return vo_body(f, tab, params[0], pp[0], cfg[0], levels, state[0], cand, out)


@njit
def vo_nav_step(x_u_in, x_v_in, tab, route, params, pp, cfg, levels, nav, state, cand, out) -> int:
    """One VO-LOS step with the navigation stack (:mod:`mjlos.baselines.nav`); the rover's next
    prediction holds the UAV command the barrier left."""
    p = params[0]
    status, f, part = nav_begin(x_u_in, x_v_in, tab, route, p, nav[0], cand)
    if status == 0:
        status = vo_body(f, tab, p, pp[0], cfg[0], levels, state[0], cand, out)
    if status == 0:
        v_u = nav_finish(f, part, tab, p, nav[0], out[0])
        state[0].vel_u[0], state[0].vel_u[1], state[0].vel_u[2] = v_u
    return status


class VO(BaselinePolicy):
    """VO-LOS as a policy. Its carried state (``state``): the UAV's last velocity (the rover's
    LOS prediction holds it) and whether each vehicle fell back."""

    kernel = staticmethod(vo_step)
    STATE = np.dtype(
        [
            ("vel_u", np.float64, (3,)),
            ("fallback_v", np.bool_),  # every candidate rejected: stopped (or escaped)
            ("fallback_u", np.bool_),
        ],
        align=True,
    )
    CONFIG = VOConfig

    @staticmethod
    def n_candidates(params) -> int:
        return 2 * params.size

    def _extra_args(self) -> tuple:
        return (np.array(self.params.speed_levels, dtype=float),)


class VONav(NavPolicy, VO):
    """VO-LOS with the proposed method's route, barrier and detour (:mod:`mjlos.baselines.nav`)."""

    kernel = staticmethod(vo_nav_step)
