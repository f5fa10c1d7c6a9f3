"""Nominal vector fields and their additive terms (eqs. 1, 3–7, 25–29; SPEC §7 additions).

Every function takes and returns (3,) arrays in metres and m/s.
"""

from __future__ import annotations

import numpy as np

from mjlos.geometry import Cylinders, softmax_neg

__all__ = [
    "ahead_push",
    "brake_keep",
    "derived_uav_goal",
    "distance_term",
    "nominal_field",
    "recovery_terms",
    "ugv_forward",
]

_Z = np.array([0.0, 0.0, 1.0])
_X = np.array([1.0, 0.0, 0.0])


def nominal_field(x: np.ndarray, goal: np.ndarray, mu: float, cruise: float | None) -> np.ndarray:
    """``f = −μ (x − x^g)`` (eq. 1), saturated at ``cruise`` m/s before modulation (SPEC §7)."""
    f = -mu * (np.asarray(x, dtype=float) - goal)
    if cruise is not None:
        n = float(np.sqrt(f @ f))
        if n > cruise:
            f = f * (cruise / n)
    return f


def ugv_forward(x_v: np.ndarray, goal_v: np.ndarray) -> np.ndarray:
    """UGV forward unit vector ``t̂_v = P(x_v^g − x_v)/‖·‖``, ``[1, 0, 0]`` at the goal (eq. 3)."""
    d = np.array([goal_v[0] - x_v[0], goal_v[1] - x_v[1], 0.0])
    n = float(np.hypot(d[0], d[1]))
    return d / n if n > 0 else _X.copy()


def ahead_push(x_u: np.ndarray, x_v: np.ndarray, t_hat: np.ndarray) -> tuple[np.ndarray, float]:
    """Push-forward ``σ_f t̂_v`` with ``σ_f = max(0, −t̂_v·P(x_u − x_v))`` (eqs. 4–6)."""
    s_f = t_hat[0] * (x_u[0] - x_v[0]) + t_hat[1] * (x_u[1] - x_v[1])
    sigma_f = max(0.0, -float(s_f))
    return sigma_f * t_hat, sigma_f


def derived_uav_goal(
    x_v: np.ndarray,
    goal_v: np.ndarray,
    goal_u: np.ndarray,
    t_hat: np.ndarray,
    d_d: float,
    altitude: float,
    handover_radius: float,
) -> np.ndarray:
    """Forward-reconnaissance UAV goal ``P x_v + ℓ t̂_v + z_alt ẑ``, ``ℓ = sqrt(max(d_d² − z_alt², 0))``.

    Blends linearly into the final UAV goal as the UGV comes within ``handover_radius`` of its
    own goal (SPEC §7), so the goal is continuous in the UGV's position.
    """
    ahead = np.sqrt(max(d_d * d_d - altitude * altitude, 0.0))
    g = np.array([x_v[0], x_v[1], altitude]) + ahead * t_hat
    dist = float(np.hypot(goal_v[0] - x_v[0], goal_v[1] - x_v[1]))
    if handover_radius > 0:
        h = min(max(1.0 - dist / handover_radius, 0.0), 1.0)
    else:
        h = 1.0 if dist == 0.0 else 0.0
    return (1.0 - h) * g + h * np.asarray(goal_u, dtype=float)


def distance_term(
    x_u: np.ndarray, x_v: np.ndarray, d_d: float, k_d: float
) -> tuple[np.ndarray, float]:
    """``−k_d e_d r̂`` with ``e_d = ‖x_u − x_v‖ − d_d`` and ``r̂ = (x_u − x_v)/‖·‖`` (eqs. 42, 46)."""
    r = np.asarray(x_u, dtype=float) - x_v
    dist = float(np.sqrt(r @ r))
    if dist == 0.0:
        raise ValueError(f"x_u, x_v: UAV and UGV at the same point {np.asarray(x_u).tolist()}")
    e_d = dist - d_d
    return (-k_d * e_d / dist) * r, e_d


def recovery_terms(
    delta_min: np.ndarray,
    x_c: np.ndarray,
    obstacles: Cylinders,
    sigma_blk: float,
    kappa: float,
    mu_u: float,
    eps_n: float,
) -> tuple[np.ndarray, float]:
    """Blockage recovery (eqs. 25–29): the UAV's escape term and the UGV's brake ``ρ``.

    ``π = softmax(−κ Δ^min)``, ``ō = Σ π_i o_i``, ``n̂ = P(x_c − ō)/(‖P(x_c − ō)‖ + ε_n)``;
    returns ``(μ_u σ_blk (n̂ + ẑ)/‖n̂ + ẑ‖, tanh(κ σ_blk))``, zeros when ``σ_blk = 0``.
    """
    if sigma_blk <= 0.0 or len(obstacles) == 0:
        return np.zeros(3), 0.0
    pi = softmax_neg(delta_min, kappa)  # eq. 25
    o_bar = pi @ obstacles.centers  # eq. 26
    d = np.array([x_c[0] - o_bar[0], x_c[1] - o_bar[1], 0.0])
    n_hat = d / (float(np.hypot(d[0], d[1])) + eps_n)  # eq. 27
    u = n_hat + _Z
    f_add = (mu_u * sigma_blk / float(np.sqrt(u @ u))) * u  # eq. 28
    return f_add, float(np.tanh(kappa * sigma_blk))  # eq. 29


def brake_keep(kappa_sigma: float) -> float:
    """``1 − tanh(κ σ_blk)``, the share of the UGV field that eq. 29 keeps, as ``2/(1 + e^{2κσ})``
    (no cancellation when the brake is nearly full)."""
    x = 2.0 * kappa_sigma
    return 0.0 if x > 700.0 else 2.0 / (1.0 + float(np.exp(x)))
