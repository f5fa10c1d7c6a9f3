"""Nominal vector fields and their additive terms (eqs. 1, 3–7, 25–29; spec §7.2–7.4).

Compiled scalar functions of 3-tuples (metres, m/s); Python may call them with tuples or
length-3 arrays.
"""

from __future__ import annotations

import math

from mjlos.core.geometry import CX, CY, softmax_neg_into
from mjlos.core.jit import njit
from mjlos.core.vec3 import norm, scale, sub

__all__ = [
    "ahead_push",
    "brake_keep",
    "distance_term",
    "handover_weight",
    "nominal_field",
    "recovery_terms",
    "saturate",
    "ugv_forward",
]


@njit
def saturate(v, v_max: float):
    """``v`` scaled down to ``‖v‖ = v_max`` when longer (``v_max = inf``: unchanged)."""
    n = norm(v)
    if n > v_max:
        return scale(v, v_max / n)
    return (v[0], v[1], v[2])


@njit
def nominal_field(x, goal, mu: float, cruise: float):
    """``f = −μ (x − x^g)`` (eq. 1), saturated at ``cruise`` m/s before modulation (spec §7.3)."""
    return saturate(scale(sub(x, goal), -mu), cruise)


@njit
def ugv_forward(x_v, goal_v):
    """UGV forward unit vector ``t̂_v = P(x_v^g − x_v)/‖·‖``, ``[1, 0, 0]`` at the goal (eq. 3)."""
    dx = goal_v[0] - x_v[0]
    dy = goal_v[1] - x_v[1]
    n = math.sqrt(dx * dx + dy * dy)
    if n > 0.0:
        return (dx / n, dy / n, 0.0)
    return (1.0, 0.0, 0.0)


@njit
def ahead_score(x_u, x_v, t_hat) -> float:
    """``s_f = t̂_v · P(x_u − x_v)`` (eq. 4): the UAV's horizontal lead along the UGV's heading."""
    return t_hat[0] * (x_u[0] - x_v[0]) + t_hat[1] * (x_u[1] - x_v[1])


@njit
def ahead_push(x_u, x_v, t_hat):
    """Push-forward ``σ_f t̂_v`` with ``σ_f = max(0, −s_f)`` (eqs. 5–6): ``(push, σ_f)``."""
    sigma_f = max(0.0, -ahead_score(x_u, x_v, t_hat))
    return scale(t_hat, sigma_f), sigma_f


@njit
def handover_weight(x_v, goal_v, radius: float) -> float:
    """Share of the final UAV goal in the UAV's goal: 0 beyond ``radius`` of the UGV goal,
    rising linearly to 1 at it (spec §7.4), so the goal is continuous in the UGV's position."""
    dist = math.sqrt((goal_v[0] - x_v[0]) ** 2 + (goal_v[1] - x_v[1]) ** 2)
    if radius > 0.0:
        return min(max(1.0 - dist / radius, 0.0), 1.0)
    return 1.0 if dist == 0.0 else 0.0


@njit
def distance_term(x_u, x_v, d_d: float, k_d: float):
    """``−k_d e_d r̂`` with ``e_d = ‖x_u − x_v‖ − d_d``, ``r̂ = (x_u − x_v)/‖·‖`` (eqs. 42, 46):
    ``(term, e_d)``. The vehicles must not coincide."""
    r = sub(x_u, x_v)
    dist = norm(r)
    e_d = dist - d_d
    return scale(r, -k_d * e_d / dist), e_d


@njit
def recovery_terms(delta_min, x_c, tab, sigma_blk: float, kappa: float, mu_u: float, eps_n: float):
    """Blockage recovery (eqs. 25–29): the UAV's escape term and the UGV brake ``ρ``.

    ``π = softmax(−κ Δ^min)``, ``ō = Σ π_i o_i``, ``n̂ = P(x_c − ō)/(‖P(x_c − ō)‖ + ε_n)``;
    returns ``(μ_u σ_blk (n̂ + ẑ)/‖n̂ + ẑ‖, tanh(κ σ_blk))``, zeros when ``σ_blk = 0``.
    """
    n = delta_min.shape[0]
    if sigma_blk <= 0.0 or n == 0:
        return (0.0, 0.0, 0.0), 0.0
    pi = delta_min.copy()
    softmax_neg_into(delta_min, kappa, pi)  # eq. 25
    ox = 0.0
    oy = 0.0
    for i in range(n):  # eq. 26, horizontally (only P(x_c − ō) is used)
        ox += pi[i] * tab[CX, i]
        oy += pi[i] * tab[CY, i]
    dx = x_c[0] - ox
    dy = x_c[1] - oy
    den = math.sqrt(dx * dx + dy * dy) + eps_n
    u = (dx / den, dy / den, 1.0)  # n̂ + ẑ, eq. 27
    return scale(u, mu_u * sigma_blk / norm(u)), math.tanh(kappa * sigma_blk)  # eqs. 28-29


@njit
def brake_keep(kappa_sigma: float) -> float:
    """``1 − tanh(κ σ_blk)``, the share of the UGV field eq. 29 keeps, as ``2/(1 + e^{2κσ})``
    (no cancellation when the brake is nearly full)."""
    x = 2.0 * kappa_sigma
    return 0.0 if x > 700.0 else 2.0 / (1.0 + math.exp(x))
