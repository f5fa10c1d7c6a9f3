"""LOS modulation matrices ``M_k = E_k Λ_k(Φ̄) E_kᵀ`` (eqs. 30–38).

The compiled pieces: the anchor kernel (eq. 37), the eigenvalue interpolation (eq. 38), the two
bases with their fallback hysteresis (eqs. 32–33, spec §5; the state is passed in and returned),
and the modulation itself. The anchor designs are solved once, in numpy, when a controller is
built (:func:`anchor_table`). Eigenvalues are ordered ``(λ_u1, λ_u2, λ_u3, λ_v1, λ_v2)``.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from mjlos.core.config import TABLE2_ANCHORS, ControllerConfig
from mjlos.core.jit import exp_fast, njit
from mjlos.core.vec3 import cross, dot, scale, sub, unit

__all__ = [
    "TABLE2_EIGENVALUES",
    "anchor_designs",
    "anchor_table",
    "eigenvalues",
    "eq35_designs",
    "interpolate_eigenvalues",
    "kernel_weights",
    "modulate",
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


# --- eqs. 37-38 -----------------------------------------------------------------------------------
@njit
def kernel_weights_into(phi_bar: float, anchors, eta: float, out) -> None:
    """``w_m(Φ̄) = softmax_m(−η (Φ̄ − Φ̄*_m)²)`` into ``out (M,)`` (eq. 37)."""
    m = anchors.shape[0]
    a_max = -math.inf
    for j in range(m):
        d = phi_bar - anchors[j]
        out[j] = -eta * d * d
        a_max = max(a_max, out[j])
    acc = 0.0
    for j in range(m):
        out[j] = exp_fast(out[j] - a_max)
        acc += out[j]
    for j in range(m):
        out[j] /= acc


@njit
def eigenvalues(phi_bar: float, table, eta: float, delta_lambda: float):
    """``λ(Φ̄) = max(Σ_m w_m(Φ̄) λ^(m), δ_λ)`` (eq. 38) from the anchor ``table (M, 6)`` (column 0
    the anchors Φ̄*_m, columns 1–5 the designs): ``(λ_u1, λ_u2, λ_u3, λ_v1, λ_v2)``."""
    m = table.shape[0]
    w = np.empty(m)
    kernel_weights_into(phi_bar, table[:, 0], eta, w)
    l1 = l2 = l3 = l4 = l5 = 0.0
    for j in range(m):
        l1 += w[j] * table[j, 1]
        l2 += w[j] * table[j, 2]
        l3 += w[j] * table[j, 3]
        l4 += w[j] * table[j, 4]
        l5 += w[j] * table[j, 5]
    dl = delta_lambda
    return max(l1, dl), max(l2, dl), max(l3, dl), max(l4, dl), max(l5, dl)


def kernel_weights(phi_bar, anchors, eta: float) -> np.ndarray:
    """Eq. 37 for an array of Φ̄, ``(...,) -> (..., M)``."""
    phi = np.asarray(phi_bar, dtype=float)
    a = np.ascontiguousarray(anchors, dtype=float)
    out = np.empty(phi.shape + a.shape)
    flat = out.reshape(-1, a.shape[0])
    for k, x in enumerate(phi.reshape(-1)):
        kernel_weights_into(float(x), a, float(eta), flat[k])
    return out


def interpolate_eigenvalues(phi_bar, anchors, designs, eta: float, delta_lambda: float):
    """Eq. 38 for an array of Φ̄ with designs ``(M, 5)``: ``(...,) -> (..., 5)``."""
    table = np.ascontiguousarray(np.column_stack([anchors, designs]), dtype=float)
    phi = np.asarray(phi_bar, dtype=float)
    out = np.array(
        [eigenvalues(float(x), table, float(eta), float(delta_lambda)) for x in phi.ravel()]
    )
    return out.reshape(phi.shape + (5,))


# --- anchor designs (numpy, once per controller) --------------------------------------------------
@lru_cache(maxsize=8)
def _table2_designs(eta: float) -> np.ndarray:
    anchors = np.array(TABLE2_ANCHORS)
    w = kernel_weights(anchors, anchors, eta)  # W_mj = w_j(Φ̄*_m)
    a = np.linalg.solve(w, TABLE2_EIGENVALUES)
    a.setflags(write=False)
    return a


def table2_designs(eta: float = 30.0) -> np.ndarray:
    """Anchor designs ``A`` solving ``W A = T``, so eq. 37 returns Table 2 at the anchors (spec §6)."""
    return _table2_designs(float(eta))


def eq35_designs(anchors, lambda0, alpha, beta: float, gamma: float) -> np.ndarray:
    """Eq. 35 evaluated at the anchors, ``(M, 5)``: columns λ_u1 λ_u2 λ_u3 λ_v1 λ_v2.

    ``λ_1 = λ⁰(1 + α tanh(βΦ̄))``, ``λ_2 = λ⁰(1 − αΦ̄)``, ``λ_u3 = λ⁰(1 + α tanh(γΦ̄))``.
    """
    p = np.asarray(anchors, dtype=float)
    al = np.asarray(alpha, dtype=float)
    cols = [
        1 + al[0] * np.tanh(beta * p),
        1 - al[1] * p,
        1 + al[2] * np.tanh(gamma * p),
        1 + al[3] * np.tanh(beta * p),
        1 - al[4] * p,
    ]
    return np.column_stack(cols) * np.asarray(lambda0, dtype=float)


def anchor_designs(config: ControllerConfig) -> np.ndarray:
    """The ``(M, 5)`` anchor eigenvalues selected by ``config.eigen_design``."""
    if config.eigen_design == "table2":
        return table2_designs(config.eta)
    return eq35_designs(config.anchors, config.lambda0, config.alpha, config.beta, config.gamma)


def anchor_table(config: ControllerConfig) -> np.ndarray:
    """The compiled code's ``(M, 6)`` anchor table: column 0 the anchors, 1–5 the designs."""
    return np.ascontiguousarray(np.column_stack([config.anchors, anchor_designs(config)]))


# --- eqs. 30-33 ---------------------------------------------------------------------------------
@njit
def hysteresis(norm_: float, fallback: bool, delta_in: float, delta_out: float) -> bool:
    """Enter the fallback below ``δ_in``, leave it only above ``δ_out`` (spec §5)."""
    return norm_ <= delta_out if fallback else norm_ < delta_in


@njit
def uav_basis(x_u, x_v, goal_u, fallback: bool, delta_in: float, delta_out: float):
    """UAV basis (eqs. 32–33) and the new fallback flag: ``(e_u1, e_u2, e_u3, fallback)``.

    ``e_u1`` points to the goal (``+x`` when the UAV sits on it); ``e_u2`` is ``d̂ = (x_v − x_u)/‖·‖``
    made orthogonal to ``e_u1``, or ``e_u1 × ẑ`` in the fallback (``+x`` when ``e_u1`` is
    vertical); ``e_u3 = e_u1 × e_u2``. The vehicles must not coincide.
    """
    e1 = unit(sub(goal_u, x_u), (1.0, 0.0, 0.0))
    d = unit(sub(x_v, x_u), (1.0, 0.0, 0.0))
    p = sub(d, scale(e1, dot(d, e1)))
    pn = math.sqrt(dot(p, p))
    fallback = hysteresis(pn, fallback, delta_in, delta_out)
    if not fallback:
        e2 = scale(p, 1.0 / pn)
    else:
        e2 = unit(cross(e1, (0.0, 0.0, 1.0)), (1.0, 0.0, 0.0))  # +x when e_u1 is vertical
    return e1, e2, cross(e1, e2), fallback


@njit
def ugv_basis(x_u, x_v, t_hat, fallback: bool, delta_in: float, delta_out: float):
    """UGV basis ``(e_v1, e_v2, ẑ)`` (spec §5) and the new fallback flag.

    ``e_v1 = t̂_v`` (eq. 3); ``e_v2`` is ``P d̂`` made orthogonal to ``e_v1``, or ``ẑ × e_v1``.
    """
    d = unit(sub(x_v, x_u), (1.0, 0.0, 0.0))
    dp = (d[0], d[1], 0.0)
    q = sub(dp, scale(t_hat, dot(dp, t_hat)))
    qn = math.sqrt(q[0] * q[0] + q[1] * q[1])
    fallback = hysteresis(qn, fallback, delta_in, delta_out)
    e2 = scale(q, 1.0 / qn) if not fallback else (-t_hat[1], t_hat[0], 0.0)
    return (t_hat[0], t_hat[1], t_hat[2]), e2, (0.0, 0.0, 1.0), fallback


@njit
def modulate(e1, e2, e3, l1: float, l2: float, l3: float, f):
    """``v = E Λ Eᵀ f = Σ_i λ_i (e_i · f) e_i`` (eqs. 30–31), for an orthonormal basis."""
    a1 = l1 * dot(e1, f)
    a2 = l2 * dot(e2, f)
    a3 = l3 * dot(e3, f)
    return (
        a1 * e1[0] + a2 * e2[0] + a3 * e3[0],
        a1 * e1[1] + a2 * e2[1] + a3 * e3[1],
        a1 * e1[2] + a2 * e2[2] + a3 * e3[2],
    )


@njit
def modulation_matrix_into(e1, e2, e3, l1: float, l2: float, l3: float, out) -> None:
    """``M = E Λ Eᵀ`` (eq. 31) into ``out (3, 3)``: symmetric, eigenvalues Λ on the columns of E."""
    for r in range(3):
        for c in range(3):
            out[r, c] = l1 * e1[r] * e1[c] + l2 * e2[r] * e2[c] + l3 * e3[r] * e3[c]


def modulation_matrix(basis: np.ndarray, eig) -> np.ndarray:
    """``M = E Λ Eᵀ`` for a basis ``(3, 3)`` (columns) and eigenvalues ``(3,)``."""
    e = np.asarray(basis, dtype=float)
    out = np.empty((3, 3))
    cols = [tuple(map(float, e[:, k])) for k in range(3)]
    modulation_matrix_into(*cols, *map(float, eig), out)
    return out
