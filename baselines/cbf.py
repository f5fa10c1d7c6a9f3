"""CBF-LOS: a control-barrier-function controller that keeps the link clear, one small QP per
step (issue 21; after the LOS barriers of PrLOS-CBC, arXiv 2406.12802, and the compositional
barriers of RELATED.md, written deterministic).

The decision is both velocities at once, ``u = (v_u, v_v)`` (the rover's horizontal), nearest
the nominal ones: ``min ½‖v_u − v̂_u‖² + ½ w_v ‖v_v − v̂_v‖² + ½ ρ δ²`` subject to

- **obstacles** (hard): for each cylinder within ``obstacle_range`` of a vehicle's hull,
  ``h = sdf(x)`` of the cylinder grown by the vehicle's radius + buffer (the rover: its
  horizontal view of the ground-standing ones; the UAV also the ground, ``h = z − r``) and
  ``∇h·v >= −α_obs h``;
- **the link** (soft, one slack ``δ >= 0`` for all): for each cylinder whose clearance from the
  segment ``[x_v, x_u]`` is below ``los_range``, ``h_i = min_s sdf_i(x_v + s (x_u − x_v)) −
  m`` (true radius, margin ``m = los_margin``; :func:`~mjlos.core.geometry.segment_argmin_sdf`)
  and ``s* ∇sdf·v_u + (1 − s*) ∇sdf·v_v + δ >= −α_los h_i``, the gradient at the closest point
  ``s*`` (the envelope theorem: the minimum of a convex function along the segment moves with
  its end points in those shares).

``v̂`` is eq. 1 (gain ``nominal_gain``, the proposed method's μ by default) towards the shared
mission's goals (:func:`~mjlos.baselines.common.begin_step`) saturated at ``v_max``; the
nearest ``max_obstacles`` and ``max_links`` rows are kept. The QP is
:func:`mjlos.core.qp.project_polyhedron` after ``v_v' = √w_v v_v``, ``δ' = √ρ δ``. Each
vehicle's command is then saturated at its speed limit by scaling, which keeps every obstacle
barrier of a safe state (``b <= 0`` there: 0 is feasible and the set is convex). Should the
obstacle rows alone be inconsistent (a hull inside several grown cylinders), each command goes
through the proposed method's barrier (:func:`~mjlos.core.avoidance.barrier_filter`) instead.

A discrete step keeps the continuous barrier's promise when ``α Δt <= 1``: ``sdf`` is convex,
so ``sdf(x + Δt v) >= sdf(x) + Δt ∇sdf·v >= (1 − α Δt) h``. The unified LOS protocol's Φ̄ is
reported as for every baseline (:func:`~mjlos.baselines.common.fill_record`); the controller's
own LOS measure is the barrier, as the CBF literature writes it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from mjlos.baselines.common import BaselinePolicy, Frame, begin_step, fill_record
from mjlos.baselines.nav import NavPolicy, nav_begin, nav_finish
from mjlos.core.avoidance import barrier_filter
from mjlos.core.declare import require, setting, validate
from mjlos.core.fields import nominal_field, saturate
from mjlos.core.geometry import (
    cylinder_normal,
    cylinder_planar_sdf,
    cylinder_sdf,
    horizontal_normal,
    segment_argmin_sdf,
    segment_xy_clearance,
)
from mjlos.core.jit import njit
from mjlos.core.qp import QP_OK, project_polyhedron
from mjlos.core.vec3 import finite
from mjlos.errors import InputError

__all__ = ["CBF", "CBFConfig", "CBFNav", "cbf_step", "link_barriers"]

_CBF = functools.partial(setting, group="CBF-LOS")
N_VARS = 6  # v_u (3), √w_v v_v (2), √ρ δ (1)


@dataclass(frozen=True)
class CBFConfig:
    """CBF-LOS parameters (none is printed by the paper; the defaults are ours)."""

    nominal_gain: float = _CBF(
        1.2, "1/s", "> 0", "", "the nominal commands' gain towards the goals (eq. 1's μ)"
    )
    alpha_obs: float = _CBF(1.0, "1/s", "> 0", "", "class-K gain of the obstacle barriers")
    alpha_los: float = _CBF(1.0, "1/s", "> 0", "", "class-K gain of the link barriers")
    los_margin: float = _CBF(0.7, "m", ">= 0", "", "clearance the link keeps from every cylinder")
    los_range: float = _CBF(10.0, "m", "> 0", "", "link barriers for cylinders this close to it")
    obstacle_range: float = _CBF(8.0, "m", "> 0", "", "obstacle barriers within this clearance")
    slack_weight: float = _CBF(100.0, "", "> 0", "", "ρ: the cost of violating a link barrier")
    rover_weight: float = _CBF(
        4.0, "", "> 0", "", "w_v: the cost of changing the rover's command, relative to the UAV's"
    )
    max_obstacles: int = _CBF(8, "", "[1, 64]", "", "obstacle rows kept per vehicle (the nearest)")
    max_links: int = _CBF(12, "", "[1, 64]", "", "link rows kept (the nearest)")

    def __post_init__(self) -> None:
        validate(self)
        require(
            self, "los_range", lambda v: v > self.los_margin, f"> los_margin = {self.los_margin}"
        )


# --- the barrier rows ------------------------------------------------------------------------------
@njit
def _keep_nearest(h, k: int, cap: int, order) -> int:
    """Insert row ``k`` (value ``h[k]``) into ``order[:count]`` sorted by ``h``, keeping at most
    ``cap``; returns the new count (``order`` holds ``count`` indices before the call)."""
    count = order[cap]
    if count < cap:
        j = count
        count += 1
    elif h[k] >= h[order[cap - 1]]:
        return count
    else:
        j = cap - 1
    while j > 0 and h[order[j - 1]] > h[k]:
        order[j] = order[j - 1]
        j -= 1
    order[j] = k
    order[cap] = count
    return count


@njit
def link_barriers(x_u, x_v, tab, margin: float, reach: float, h, s_at, normal) -> int:
    """The link barriers' values ``h[i]``, closest points ``s_at[i]`` and normals ``normal[i]``
    for every cylinder ``i`` (``+inf`` beyond ``reach``); returns how many are within it.

    The exact search is skipped for a cylinder the horizontal clearance rules out: of the piece
    of the segment within the cylinder's slab grown by ``reach + margin``, the clearance from
    the axis bounds ``sdf`` there from below, and the rest of the segment is farther than that
    from the slab."""
    count = 0
    pad = reach + margin
    for i in range(tab.shape[1]):
        h[i] = math.inf
        if segment_xy_clearance(x_v, x_u, tab, i, pad) - margin >= reach:
            continue
        d, s = segment_argmin_sdf(x_v, x_u, tab, i, 0.0, 80)
        if d - margin >= reach:
            continue
        h[i] = d - margin
        s_at[i] = s
        p = (x_v[0] + s * (x_u[0] - x_v[0]), x_v[1] + s * (x_u[1] - x_v[1]),
             x_v[2] + s * (x_u[2] - x_v[2]))  # fmt: skip
        n = cylinder_normal(p, tab, i, 0.0)
        normal[i, 0], normal[i, 1], normal[i, 2] = n
        count += 1
    return count


@njit
def _row(A, b, r: int, nu, nv, slack: float, rhs: float) -> int:
    A[r, 0], A[r, 1], A[r, 2] = nu
    A[r, 3], A[r, 4] = nv
    A[r, 5] = slack
    b[r] = rhs
    return r + 1


@njit
def _obstacle_rows(x, tab, inflate: float, planar: bool, top: float, c, sv: float, A, b,
                   r: int, h, order) -> int:  # fmt: skip
    """The nearest ``max_obstacles`` obstacle rows of one vehicle from row ``r``; returns the
    next row. ``sv``: the rover's column scale ``1/√w_v`` (the UAV: 0, its columns are 0-2)."""
    order[c.max_obstacles] = 0
    for i in range(tab.shape[1]):
        if planar:
            h[i] = cylinder_planar_sdf(x, tab, i, inflate, top)
        else:
            h[i] = cylinder_sdf(x, tab, i, inflate)
        if h[i] < c.obstacle_range:
            _keep_nearest(h, i, c.max_obstacles, order)
    zero = (0.0, 0.0, 0.0)
    for j in range(order[c.max_obstacles]):
        i = order[j]
        if planar:
            n = horizontal_normal(x, tab, i)
            r = _row(A, b, r, zero, (n[0] * sv, n[1] * sv), 0.0, -c.alpha_obs * h[i])
        else:
            n = cylinder_normal(x, tab, i, inflate)
            r = _row(A, b, r, n, (0.0, 0.0), 0.0, -c.alpha_obs * h[i])
    return r


@njit
def cbf_commands(f: Frame, tab, p, c, state, work):
    """``(v_u, v_v, v̂_u, v̂_v, status)`` of the QP at the frame ``f``; ``work``: the scratch
    arrays ``(A, b, w, lam, h, s_at, normal, order)``."""
    A, b, w, lam, h, s_at, normal, order = work
    x_u, x_v = f.x_u, f.x_v
    nom_u = nominal_field(x_u, f.g_u, c.nominal_gain, p.v_max_u)
    nom_v = nominal_field(x_v, f.g_v, c.nominal_gain, p.v_max_v)
    sv = 1.0 / math.sqrt(c.rover_weight)
    sl = 1.0 / math.sqrt(c.slack_weight)
    r = 0
    r = _obstacle_rows(x_u, tab, p.inflate_u, False, 0.0, c, 0.0, A, b, r, h, order)
    r = _row(A, b, r, (0.0, 0.0, 1.0), (0.0, 0.0), 0.0, -c.alpha_obs * (x_u[2] - p.inflate_u))
    r = _obstacle_rows(x_v, tab, p.inflate_v, True, p.top_v, c, sv, A, b, r, h, order)
    hard = r
    r = _row(A, b, r, (0.0, 0.0, 0.0), (0.0, 0.0), 1.0, 0.0)  # δ >= 0
    link_barriers(x_u, x_v, tab, c.los_margin, c.los_range, h, s_at, normal)
    order[c.max_links] = 0
    for i in range(tab.shape[1]):
        if h[i] < math.inf:
            _keep_nearest(h, i, c.max_links, order)
    for j in range(order[c.max_links]):
        i = order[j]
        s = s_at[i]
        n = (normal[i, 0], normal[i, 1], normal[i, 2])
        gu = (s * n[0], s * n[1], s * n[2])
        gv = ((1.0 - s) * n[0] * sv, (1.0 - s) * n[1] * sv)
        r = _row(A, b, r, gu, gv, sl, -c.alpha_los * h[i])
    w0 = np.array([nom_u[0], nom_u[1], nom_u[2], nom_v[0] / sv, nom_v[1] / sv, 0.0])
    status = project_polyhedron(w0, A, b, r, w, lam)
    if status != QP_OK:  # the link rows cannot make it inconsistent (δ): try the obstacles alone
        status = project_polyhedron(w0, A, b, hard, w, lam)
        w[5] = 0.0
    state.qp_status = status
    state.rows = r
    state.slack = w[5] * sl
    if status != QP_OK:  # inside several grown cylinders: the proposed method's barrier, at α Δt
        k = c.alpha_obs * p.dt
        v_u = barrier_filter(x_u, nom_u, tab, p.inflate_u, k, p.dt, False, 0.0, p.v_max_u)
        v_v = barrier_filter(x_v, nom_v, tab, p.inflate_v, k, p.dt, True, p.top_v, p.v_max_v)
        return v_u, v_v, nom_u, nom_v
    v_u = saturate((w[0], w[1], w[2]), p.v_max_u)
    v_v = saturate((w[3] * sv, w[4] * sv, 0.0), p.v_max_v)
    return v_u, v_v, nom_u, nom_v


@njit
def cbf_body(f: Frame, tab, p, c, state, out) -> int:
    """CBF-LOS's commands from ``f`` into ``out[0]``; returns 3 if one is not finite, else 0."""
    n = tab.shape[1]
    rows = 2 * c.max_obstacles + c.max_links + 2
    work = (np.empty((rows, N_VARS)), np.empty(rows), np.empty(N_VARS), np.empty(rows),
            np.empty(n), np.empty(n), np.empty((n, 3)),
            np.empty(max(c.max_obstacles, c.max_links) + 1, dtype=np.int64))  # fmt: skip
    v_u, v_v, nom_u, nom_v = cbf_commands(f, tab, p, c, state[0], work)
    if not (finite(v_u) and finite(v_v)):
        return 3
    fill_record(out[0], f.x_u, f.x_v, v_u, v_v, nom_u, nom_v, f.g_u, f.t_hat, tab, p)
    return 0


@njit
def cbf_step(x_u_in, x_v_in, tab, params, pp, cfg, state, cand, out) -> int:
    """One CBF-LOS step into ``out[0]``; returns a status (0: ok, see
    :data:`mjlos.core.diagnostics.STATUS`)."""
    status, frame = begin_step(x_u_in, x_v_in, params[0], cand)
    if status:
        return status
    return cbf_body(frame, tab, params[0], cfg[0], state, out)


@njit
def cbf_nav_step(x_u_in, x_v_in, tab, route, params, pp, cfg, nav, state, cand, out) -> int:
    """One CBF-LOS step with the navigation stack (:mod:`mjlos.baselines.nav`)."""
    p = params[0]
    status, frame, part = nav_begin(x_u_in, x_v_in, tab, route, p, nav[0], cand)
    if status == 0:
        status = cbf_body(frame, tab, p, cfg[0], state, out)
    if status == 0:
        nav_finish(frame, part, tab, p, nav[0], out[0])
    return status


class CBF(BaselinePolicy):
    """CBF-LOS as a policy. Its state (``state``): the last QP's status (0: solved; 1: the
    obstacle rows inconsistent, the barrier used), its number of rows and the link slack ``δ``
    [m/s] (> 0: a link barrier gave way)."""

    kernel = staticmethod(cbf_step)
    STATE = np.dtype(
        [("qp_status", np.int64), ("rows", np.int64), ("slack", np.float64)], align=True
    )
    CONFIG = CBFConfig

    def _build(self) -> None:
        params = self.params if self.params is not None else CBFConfig()
        for name in ("alpha_obs", "alpha_los") if isinstance(params, CBFConfig) else ():
            a = getattr(params, name)  # (checked before the kernel is compiled for it)
            if a * self.config.dt > 1.0:
                raise InputError(
                    f"params.{name}: expected at most 1/dt = {1.0 / self.config.dt:g} 1/s (a "
                    f"step must not close more than the whole clearance), got {a!r}"
                )
        super()._build()


class CBFNav(NavPolicy, CBF):
    """CBF-LOS with the proposed method's route, barrier and detour (:mod:`mjlos.baselines.nav`)."""

    kernel = staticmethod(cbf_nav_step)
