"""APF-LOS (Section 3.4): attraction + finite-range repulsion + a deadband LOS term.

For each vehicle ``k`` (``x_k``, goal ``g_k`` from the shared mission):

- attraction ``F_att = k_att (g_k − x_k) / max(‖g_k − x_k‖, d_att)``: the combined
  conic/quadratic potential, unit strength beyond ``d_att`` and vanishing at the goal;
- repulsion (Khatib's FIRAS) ``F_rep = Σ_i k_rep (1/ρ_i − 1/ρ0) ∇ρ_i / ρ_i²`` over the cylinders
  with ``ρ_i < ρ0``, exactly 0 beyond; ``ρ_i`` the hull clearance (cylinder grown by the
  vehicle's radius + buffer; the rover: horizontal, ground-standing cylinders only), floored at
  ``rho_min``; ``∇ρ_i`` its outward unit normal;
- LOS term on the distance ``d = ‖x_u − x_v‖``, ``r̂ = (x_u − x_v)/d``: ``s = +1`` (attract)
  when ``d > d_d + band``, ``s = −1`` (repel) when ``d < d_d − band``, ``s = 0`` in the
  deadband; ``F_LOS,u = −s g r̂`` (the UAV towards / away from the rover) and
  ``F_LOS,v = s g P r̂`` (the rover alike, horizontally), with the gain
  ``g = k_LOS (1 + risk_gain Φ̄_pred)`` where Φ̄_pred (the unified protocol) is evaluated on the
  command synthesised without the LOS term — the paper's "scale the LOS-induced component".

The command is the total force normalised to the speed limit and saturated there,
``v_k = v_max,k F_k / max(‖F_k‖, 1)`` (a unit force is full speed), the rover's z set to 0.
Nothing is carried between steps.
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
    phi_pred,
)
from mjlos.baselines.nav import NavPolicy, nav_begin, nav_finish
from mjlos.core.declare import require, setting, validate
from mjlos.core.geometry import (
    cylinder_normal,
    cylinder_planar_sdf,
    cylinder_sdf,
    horizontal_normal,
)
from mjlos.core.jit import njit
from mjlos.core.vec3 import add, finite, norm, scale, sub

__all__ = [
    "APF",
    "APFConfig",
    "APFNav",
    "attraction",
    "los_term",
    "repulsion",
    "synthesise",
]


_APF = functools.partial(setting, group="APF-LOS")


@dataclass(frozen=True)
class APFConfig:
    """APF-LOS parameters: the paper's gains (Section 3.4) and what it leaves open."""

    k_att: float = _APF(1.0, "", ">= 0", "Section 3.4", "attractive gain")
    k_rep: float = _APF(2.0, "m³", ">= 0", "Section 3.4", "repulsive gain")
    k_los: float = _APF(0.5, "", ">= 0", "Section 3.4", "LOS-term gain")
    rho0: float = _APF(8.0, "m", "> 0", "Section 3.4", "repulsion range ρ0")
    band: float = _APF(5.0, "m", ">= 0", "Section 3.4", "LOS deadband half-width around d_d")
    d_att: float = _APF(
        1.0, "m", "> 0", "", "attraction is conic beyond, quadratic within this distance"
    )
    rho_min: float = _APF(
        0.05,
        "m",
        "> 0",
        "",
        "clearance floor of the repulsion (no division by 0 on a boundary); < rho0",
    )
    risk_gain: float = _APF(
        1.0, "", ">= 0", "", "the LOS term's gain is k_los (1 + risk_gain Φ̄_pred)"
    )

    def __post_init__(self) -> None:
        validate(self)
        require(self, "rho_min", lambda v: v < self.rho0, f"a number < rho0 = {self.rho0}")


@njit
def attraction(x, g, k_att: float, d_att: float):
    """``k_att (g − x) / max(‖g − x‖, d_att)``."""
    e = sub(g, x)
    return scale(e, k_att / max(norm(e), d_att))


@njit
def repulsion(x, tab, inflate: float, planar: bool, k_rep: float, rho0: float, rho_min: float):
    """``Σ_{i: ρ_i < ρ0} k_rep (1/ρ_i − 1/ρ0) n_i / ρ_i²`` (FIRAS), ``ρ_i`` the clearance from
    the cylinder grown by ``inflate`` (floored at ``rho_min``), ``n_i`` its outward normal;
    ``planar``: the rover's horizontal view of ground-standing cylinders."""
    f = (0.0, 0.0, 0.0)
    for i in range(tab.shape[1]):
        if planar:
            rho = cylinder_planar_sdf(x, tab, i, inflate)
        else:
            rho = cylinder_sdf(x, tab, i, inflate)
        if not rho < rho0:
            continue
        n = horizontal_normal(x, tab, i) if planar else cylinder_normal(x, tab, i, inflate)
        r = max(rho, rho_min)
        f = add(f, scale(n, k_rep * (1.0 / r - 1.0 / rho0) / (r * r)))
    return f


@njit
def los_term(x_u, x_v, d_d: float, band: float):
    """``(F_u, F_v, s)`` for unit gain: ``s = +1`` beyond ``d_d + band`` (the vehicles attract),
    ``−1`` within ``d_d − band`` (they repel), 0 in the deadband; ``F_u = −s r̂``,
    ``F_v = s P r̂``, ``r̂ = (x_u − x_v)/‖x_u − x_v‖``."""
    r = sub(x_u, x_v)
    d = norm(r)
    if d > d_d + band:
        s = 1.0
    elif d < d_d - band:
        s = -1.0
    else:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0
    u = scale(r, 1.0 / d)
    return scale(u, -s), (s * u[0], s * u[1], 0.0), s


@njit
def synthesise(f, v_max: float):
    """``v_max f / max(‖f‖, 1)``: the force normalised to the speed limit, saturated there."""
    return scale(f, v_max / max(norm(f), 1.0))


@njit
def apf_body(frame: Frame, tab, p, pp, c, state, out) -> int:
    """APF-LOS's commands from ``frame`` into ``out[0]``; returns 3 if one is not finite, else 0."""
    x_u, x_v, g_u, g_v = frame.x_u, frame.x_v, frame.g_u, frame.g_v
    f_u = add(
        attraction(x_u, g_u, c.k_att, c.d_att),
        repulsion(x_u, tab, p.inflate_u, False, c.k_rep, c.rho0, c.rho_min),
    )
    f_v = add(
        attraction(x_v, g_v, c.k_att, c.d_att),
        repulsion(x_v, tab, p.inflate_v, True, c.k_rep, c.rho0, c.rho_min),
    )
    f_v = (f_v[0], f_v[1], 0.0)
    los_u, los_v, s = los_term(x_u, x_v, p.d_d, c.band)
    phi = math.nan
    if s != 0.0:  # Φ̄_pred of the command without the LOS term scales the LOS term
        n = tab.shape[1]
        path_u = np.empty((H, 3))
        path_v = np.empty((H, 3))
        cv_path(x_u, synthesise(f_u, p.v_max_u), p.dt, path_u)
        cv_path(x_v, synthesise(f_v, p.v_max_v), p.dt, path_v)
        clr = np.empty((pp[0].n_samples, n))
        phi = phi_pred(path_u, path_v, tab, pp[0], clr, np.empty(n), np.empty(n))
        gain = c.k_los * (1.0 + c.risk_gain * phi)
        f_u = add(f_u, scale(los_u, gain))
        f_v = add(f_v, scale(los_v, gain))
    v_u = synthesise(f_u, p.v_max_u)
    v_v = synthesise(f_v, p.v_max_v)
    v_v = (v_v[0], v_v[1], 0.0)
    if not (finite(v_u) and finite(v_v)):
        return 3
    state[0].phi_pred = phi
    fill_record(out[0], x_u, x_v, v_u, v_v, f_u, f_v, g_u, frame.t_hat, tab, p)
    return 0


@njit
def apf_step(x_u_in, x_v_in, tab, params, pp, cfg, state, cand, out) -> int:
    """One APF-LOS step into ``out[0]``; returns a status (0: ok, see
    :data:`mjlos.core.diagnostics.STATUS`)."""
    status, frame = begin_step(x_u_in, x_v_in, params[0], cand)
    if status:
        return status
    return apf_body(frame, tab, params[0], pp, cfg[0], state, out)


@njit
def apf_nav_step(x_u_in, x_v_in, tab, route, params, pp, cfg, nav, state, cand, out) -> int:
    """One APF-LOS step with the navigation stack (:mod:`mjlos.baselines.nav`)."""
    p = params[0]
    status, frame, part = nav_begin(x_u_in, x_v_in, tab, route, p, nav[0], cand)
    if status == 0:
        status = apf_body(frame, tab, p, pp, cfg[0], state, out)
    if status == 0:
        nav_finish(frame, part, tab, p, nav[0], out[0])
    return status


class APF(BaselinePolicy):
    """APF-LOS as a policy; ``state["phi_pred"]`` is the last step's Φ̄_pred (NaN in the
    deadband, where the LOS term is 0 and nothing is predicted)."""

    kernel = staticmethod(apf_step)
    STATE = np.dtype([("phi_pred", np.float64)])
    CONFIG = APFConfig


class APFNav(NavPolicy, APF):
    """APF-LOS with the proposed method's route, barrier and detour (:mod:`mjlos.baselines.nav`)."""

    kernel = staticmethod(apf_nav_step)
