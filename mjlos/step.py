"""The controller step, compiled: the equations of :mod:`mjlos.fields`, :mod:`mjlos.los`,
:mod:`mjlos.modulation` and :mod:`mjlos.avoidance`, composed in the order of Algorithm 1.

Arguments cross the compiled boundary as typed arrays: the positions ``(3,)``, the cylinder
table (:func:`mjlos.los.controller_table`), the anchor table (:func:`mjlos.modulation.anchor_table`)
and one-element records of :data:`mjlos.params.PARAMS`, :data:`STATE` and
:data:`mjlos.diagnostics.DIAGNOSTICS`.
"""

from __future__ import annotations

import math

import numpy as np

from mjlos.avoidance import obstacle_modulation
from mjlos.fields import (
    ahead_push,
    ahead_score,
    brake_keep,
    derived_uav_goal,
    distance_term,
    nominal_field,
    recovery_terms,
    saturate,
    ugv_forward,
)
from mjlos.jit import njit
from mjlos.los import assess
from mjlos.modulation import eigenvalues, modulate, modulation_matrix_into, uav_basis, ugv_basis
from mjlos.vec3 import add, dot, scale, sub

__all__ = ["STATE", "controller_step"]

# What the controller carries from one step to the next.
STATE = np.dtype([("fallback_u", np.bool_), ("fallback_v", np.bool_)], align=True)


@njit
def _put(arr, v) -> None:
    arr[0], arr[1], arr[2] = v[0], v[1], v[2]


@njit
def _put_basis(arr, e1, e2, e3) -> None:
    for r in range(3):
        arr[r, 0], arr[r, 1], arr[r, 2] = e1[r], e2[r], e3[r]


@njit
def _finite(v) -> bool:
    return math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])


@njit
def controller_step(x_u_in, x_v_in, tab, anchors, params, state, out) -> int:
    """One step of the proposed controller into ``out[0]``; returns a status (0: ok, see
    :data:`mjlos.diagnostics.STATUS`). ``state[0]`` is read and, on success, updated."""
    p = params[0]
    s = state[0]
    d = out[0]
    x_u = (x_u_in[0], x_u_in[1], x_u_in[2])
    x_v = (x_v_in[0], x_v_in[1], 0.0)  # the UGV lives on z = 0
    if not (_finite(x_u) and _finite(x_v)):
        return 1
    if x_u[0] == x_v[0] and x_u[1] == x_v[1] and x_u[2] == x_v[2]:
        return 2
    goal_u = (p.goal_u[0], p.goal_u[1], p.goal_u[2])
    goal_v = (p.goal_v[0], p.goal_v[1], p.goal_v[2])
    t_hat = ugv_forward(x_v, goal_v)  # eq. 3
    if p.fixed_uav_goal:
        g_u = goal_u
    else:
        g_u = derived_uav_goal(x_v, goal_v, goal_u, t_hat, p.lead, p.altitude, p.handover_radius)

    n = tab.shape[1]
    clr = np.empty((p.n_samples, n))
    delta_min = np.empty(n)
    los = assess(x_u, x_v, tab, p, clr, delta_min, np.empty(n))  # eqs. 10-24, 36

    f_u = nominal_field(x_u, g_u, p.mu_u, p.cruise_u)  # eq. 1
    push, sigma_f = ahead_push(x_u, x_v, t_hat)  # eqs. 4-6
    f_dist, e_d = distance_term(x_u, x_v, p.d_d, p.k_d)  # spec §7
    f_u = add(add(f_u, push), f_dist)  # eq. 7
    f_v = nominal_field(x_v, goal_v, p.mu_v, p.cruise_v)
    f_rec, rho = recovery_terms(
        delta_min, los.x_c, tab, los.sigma_blk, p.kappa, p.mu_u, p.eps_n
    )  # eqs. 25-29
    f_u = add(f_u, f_rec)
    f_v = scale(f_v, brake_keep(p.kappa * los.sigma_blk))  # (1 − ρ) f_v, eq. 29

    lam = eigenvalues(los.phi_bar, anchors, p.eta, p.delta_lambda)  # eqs. 37-38
    e_u1, e_u2, e_u3, fb_u = uav_basis(x_u, x_v, g_u, s.fallback_u, p.delta_in, p.delta_out)
    e_v1, e_v2, e_v3, fb_v = ugv_basis(x_u, x_v, t_hat, s.fallback_v, p.delta_in, p.delta_out)
    v_u = modulate(e_u1, e_u2, e_u3, lam[0], lam[1], lam[2], f_u)  # eqs. 30-31
    v_v = modulate(e_v1, e_v2, e_v3, lam[3], lam[4], 1.0, f_v)
    if p.avoidance:  # spec §7
        v_u = obstacle_modulation(
            x_u, v_u, tab, p.inflate_u, p.gamma_scale, p.tangent_bias, p.away_taper, False
        )
        v_v = obstacle_modulation(
            x_v, v_v, tab, p.inflate_v, p.gamma_scale, p.tangent_bias, p.away_taper, True
        )
    v_u = saturate(v_u, p.v_max_u)
    v_v = saturate(v_v, p.v_max_v)
    v_v = (v_v[0], v_v[1], 0.0)
    if not (_finite(v_u) and _finite(v_v)):
        return 3

    s.fallback_u = fb_u
    s.fallback_v = fb_v
    e_u = sub(x_u, g_u)
    e_v = sub(x_v, goal_v)
    d.lyapunov = 0.5 * (
        dot(e_u, e_u) + dot(e_v, e_v) + p.k_l * e_d * e_d + p.k_o * los.sigma_blk**2
    )  # eq. 43
    _put(d.v_u, v_u)
    _put(d.v_v, v_v)
    _put(d.f_u, f_u)
    _put(d.f_v, f_v)
    _put(d.goal_u, g_u)
    d.phi_los = los.phi_los
    d.phi_bar = los.phi_bar
    d.delta_los_min = los.delta_los_min
    d.sigma_blk = los.sigma_blk
    d.d_min_u = los.d_min_u
    d.d_min_v = los.d_min_v
    d.rho = rho
    d.sigma_f = sigma_f
    d.lead = ahead_score(x_u, x_v, t_hat)
    d.e_d = e_d
    _put(d.eig_u, (lam[0], lam[1], lam[2]))
    _put(d.eig_v, (lam[3], lam[4], 1.0))
    _put_basis(d.basis_u, e_u1, e_u2, e_u3)
    _put_basis(d.basis_v, e_v1, e_v2, e_v3)
    modulation_matrix_into(e_u1, e_u2, e_u3, lam[0], lam[1], lam[2], d.m_u)
    modulation_matrix_into(e_v1, e_v2, e_v3, lam[3], lam[4], 1.0, d.m_v)
    d.fallback_u = fb_u
    d.fallback_v = fb_v
    d.status = 0
    return 0
