"""LOS modulation matrices ``M_k = E_k Λ_k(Φ̄) E_kᵀ`` (eqs. 30–38).

The bases carry one bit of state each (the fallback hysteresis of SPEC §5); it is passed in and
returned explicitly, never hidden.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from mjlos.config import TABLE2_ANCHORS, ControllerConfig

__all__ = [
    "TABLE2_EIGENVALUES",
    "anchor_designs",
    "eq35_designs",
    "interpolate_eigenvalues",
    "kernel_weights",
    "modulation_matrix",
    "table2_designs",
    "uav_basis",
    "ugv_basis",
]

# Table 2 of the paper: rows are the anchors Φ̄ = 0, 0.2, 0.5, 0.8, 0.99;
# columns λ_u1 λ_u2 λ_u3 λ_v1 λ_v2.
TABLE2_EIGENVALUES = np.array(
    [
        [1.27, 1.13, 1.39, 1.15, 1.25],
        [1.56, 0.92, 1.66, 1.41, 1.02],
        [1.48, 0.99, 1.75, 1.34, 1.10],
        [1.36, 1.08, 1.80, 1.23, 1.20],
        [1.31, 1.11, 1.77, 1.18, 1.23],
    ]
)
TABLE2_EIGENVALUES.setflags(write=False)

_Z = np.array([0.0, 0.0, 1.0])


def kernel_weights(phi_bar: float | np.ndarray, anchors: np.ndarray, eta: float) -> np.ndarray:
    """``w_m(Φ̄) = softmax_m(−η (Φ̄ − Φ̄*_m)²)`` (eq. 37); ``(...,) -> (..., M)``."""
    d = np.asarray(phi_bar, dtype=float)[..., None] - np.asarray(anchors, dtype=float)
    a = -eta * d * d
    e = np.exp(a - a.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def interpolate_eigenvalues(
    phi_bar: float | np.ndarray,
    anchors: np.ndarray,
    designs: np.ndarray,
    eta: float,
    delta_lambda: float,
) -> np.ndarray:
    """``λ(Φ̄) = max(Σ_m w_m(Φ̄) λ^(m), δ_λ)`` (eq. 38); designs ``(M, 5)`` -> ``(..., 5)``."""
    return np.maximum(kernel_weights(phi_bar, anchors, eta) @ designs, delta_lambda)


@lru_cache(maxsize=8)
def _table2_designs(eta: float) -> np.ndarray:
    anchors = np.array(TABLE2_ANCHORS)
    w = kernel_weights(anchors, anchors, eta)  # W_mj = w_j(Φ̄*_m)
    a = np.linalg.solve(w, TABLE2_EIGENVALUES)
    a.setflags(write=False)
    return a


def table2_designs(eta: float = 30.0) -> np.ndarray:
    """Anchor designs ``A`` solving ``W A = T`` so eq. 37 returns Table 2 at the anchors (SPEC §6)."""
    return _table2_designs(float(eta))


def eq35_designs(
    anchors: np.ndarray, lambda0: np.ndarray, alpha: np.ndarray, beta: float, gamma: float
) -> np.ndarray:
    """Eq. 35 evaluated at the anchors, ``(M, 5)``: columns λ_u1 λ_u2 λ_u3 λ_v1 λ_v2.

    ``λ_1 = λ⁰(1 + α tanh(βΦ̄))``, ``λ_2 = λ⁰(1 − αΦ̄)``, ``λ_u3 = λ⁰(1 + α tanh(γΦ̄))``.
    """
    p = np.asarray(anchors, dtype=float)
    l0 = np.asarray(lambda0, dtype=float)
    al = np.asarray(alpha, dtype=float)
    cols = [
        1 + al[0] * np.tanh(beta * p),
        1 - al[1] * p,
        1 + al[2] * np.tanh(gamma * p),
        1 + al[3] * np.tanh(beta * p),
        1 - al[4] * p,
    ]
    return np.column_stack(cols) * l0


def anchor_designs(config: ControllerConfig) -> np.ndarray:
    """The ``(M, 5)`` anchor eigenvalues selected by ``config.eigen_design``."""
    if config.eigen_design == "table2":
        return table2_designs(config.eta)
    return eq35_designs(config.anchors, config.lambda0, config.alpha, config.beta, config.gamma)


def _hysteresis(norm: float, fallback: bool, delta_in: float, delta_out: float) -> bool:
    """Enter the fallback below ``δ_in``, leave it only above ``δ_out`` (SPEC §5)."""
    return norm <= delta_out if fallback else norm < delta_in


def uav_basis(
    x_u: np.ndarray,
    x_v: np.ndarray,
    goal_u: np.ndarray,
    fallback: bool,
    delta_in: float,
    delta_out: float,
) -> tuple[np.ndarray, bool]:
    """UAV basis ``E_u = [e_u1 e_u2 e_u3]`` (columns, eqs. 32–33) and the new fallback flag.

    ``e_u1`` points to the goal (``+x`` when the UAV sits on it); ``e_u2`` is ``d̂`` made orthogonal
    to ``e_u1``, or ``e_u1 × ẑ`` in the fallback (``+x`` when ``e_u1`` is vertical).
    """
    g = np.asarray(goal_u, dtype=float) - x_u
    gn = float(np.sqrt(g @ g))
    e1 = g / gn if gn > 1e-12 else np.array([1.0, 0.0, 0.0])
    d = np.asarray(x_v, dtype=float) - x_u
    dn = float(np.sqrt(d @ d))
    if dn == 0.0:
        raise ValueError(f"x_u, x_v: UAV and UGV at the same point {np.asarray(x_u).tolist()}")
    d = d / dn
    p = d - (d @ e1) * e1
    pn = float(np.sqrt(p @ p))
    fallback = _hysteresis(pn, fallback, delta_in, delta_out)
    if not fallback:
        e2 = p / pn
    else:
        c = np.cross(e1, _Z)
        cn = float(np.sqrt(c @ c))
        e2 = c / cn if cn > 1e-9 else np.array([1.0, 0.0, 0.0])
    e3 = np.cross(e1, e2)
    return np.column_stack([e1, e2, e3]), fallback


def ugv_basis(
    x_u: np.ndarray,
    x_v: np.ndarray,
    t_hat: np.ndarray,
    fallback: bool,
    delta_in: float,
    delta_out: float,
) -> tuple[np.ndarray, bool]:
    """UGV basis ``[e_v1 e_v2 ẑ]`` (SPEC §5) and the new fallback flag.

    ``e_v1 = t̂_v`` (eq. 3); ``e_v2`` is ``P d̂`` made orthogonal to ``e_v1``, or ``ẑ × e_v1``.
    """
    e1 = np.asarray(t_hat, dtype=float)
    d = np.asarray(x_v, dtype=float) - x_u
    d = d / float(np.sqrt(d @ d))
    dp = np.array([d[0], d[1], 0.0])
    q = dp - (dp @ e1) * e1
    qn = float(np.hypot(q[0], q[1]))
    fallback = _hysteresis(qn, fallback, delta_in, delta_out)
    e2 = q / qn if not fallback else np.array([-e1[1], e1[0], 0.0])
    return np.column_stack([e1, e2, _Z]), fallback


def modulation_matrix(basis: np.ndarray, eigenvalues: np.ndarray) -> np.ndarray:
    """``M = E Λ Eᵀ`` (eq. 31): symmetric, eigenvalues ``Λ`` on the columns of ``E``."""
    return (basis * eigenvalues) @ basis.T
