"""A small dense QP, compiled: the point nearest ``w0`` in a polyhedron, by the dual active-set
method of Goldfarb and Idnani (Math. Programming 27, 1983) for the identity Hessian.

``min ½‖w − w0‖²  s.t.  A w >= b`` (``m`` rows, ``n`` unknowns, both small: a control step's
barrier QP). A weighted objective ``½ (w − w0)ᵀ D (w − w0)``, ``D`` diagonal, reduces to it by
``w' = D^½ w`` (the caller scales ``A``'s columns by ``D^−½``).

The method starts from the unconstrained minimum ``w0`` and adds one violated constraint at a
time, keeping the multipliers of the active set non-negative (dropping one that would turn
negative), so each iterate is the optimum of a subset of the constraints; it ends at the optimum
or proves the constraints inconsistent. Rows are normalised first; the active rows' Gram matrix
is solved by Cholesky (its size is at most ``n``).
"""

from __future__ import annotations

import math

import numpy as np

from mjlos.core.jit import njit
from mjlos.errors import InputError

__all__ = ["QP_INFEASIBLE", "QP_ITERATIONS", "QP_OK", "project_polyhedron", "solve_projection"]

QP_OK = 0  # solved
QP_INFEASIBLE = 1  # the constraints are inconsistent (w is the last iterate)
QP_ITERATIONS = 2  # the iteration limit was reached (not seen in the tests; w is the last iterate)

_TOL = 1e-10  # a normalised row is violated below −_TOL
_TINY = 1e-13  # a direction or multiplier step shorter than this is zero


@njit
def _cholesky_solve(g, rhs, q: int, out) -> bool:
    """``out[:q] = g[:q, :q]⁻¹ rhs[:q]`` by Cholesky, in place in ``g``; False when ``g`` is not
    positive definite (numerically)."""
    for j in range(q):
        d = g[j, j]
        for k in range(j):
            d -= g[j, k] * g[j, k]
        if d <= _TINY:
            return False
        d = math.sqrt(d)
        g[j, j] = d
        for i in range(j + 1, q):
            v = g[i, j]
            for k in range(j):
                v -= g[i, k] * g[j, k]
            g[i, j] = v / d
    for i in range(q):  # L y = rhs
        v = rhs[i]
        for k in range(i):
            v -= g[i, k] * out[k]
        out[i] = v / g[i, i]
    for i in range(q - 1, -1, -1):  # Lᵀ x = y
        v = out[i]
        for k in range(i + 1, q):
            v -= g[k, i] * out[k]
        out[i] = v / g[i, i]
    return True


@njit
def _directions(a, act, q: int, p: int, z, r, g, rhs) -> bool:
    """For the new row ``p``: ``r = (N Nᵀ)⁻¹ N a_p`` (the active rows ``N``) and the primal
    direction ``z = a_p − Nᵀ r`` (``a_p`` projected off their span)."""
    n = a.shape[1]
    for i in range(q):
        rhs[i] = 0.0
        for k in range(n):
            rhs[i] += a[act[i], k] * a[p, k]
        for j in range(q):
            v = 0.0
            for k in range(n):
                v += a[act[i], k] * a[act[j], k]
            g[i, j] = v
    if q and not _cholesky_solve(g, rhs, q, r):
        return False
    for k in range(n):
        v = a[p, k]
        for i in range(q):
            v -= a[act[i], k] * r[i]
        z[k] = v
    return True


@njit
def _slack(a, c, p: int, w) -> float:
    v = -c[p]
    for k in range(w.shape[0]):
        v += a[p, k] * w[k]
    return v


@njit
def project_polyhedron(w0, A, b, m: int, w, lam) -> int:
    """The point ``w`` nearest ``w0`` with ``A[:m] w >= b[:m]``, and the constraints'
    multipliers ``lam[:m]`` (``w − w0 = A[:m]ᵀ lam``, ``lam >= 0``, 0 on the inactive rows);
    returns :data:`QP_OK`, :data:`QP_INFEASIBLE` or :data:`QP_ITERATIONS`. ``w`` and ``lam``
    are filled; ``A`` and ``b`` are not changed."""
    n = w0.shape[0]
    a = np.empty((m, n))
    c = np.empty(m)
    scale = np.empty(m)
    usable = np.zeros(m, dtype=np.bool_)
    for i in range(m):
        lam[i] = 0.0
        s = 0.0
        for k in range(n):
            s += A[i, k] * A[i, k]
        s = math.sqrt(s)
        scale[i] = s
        if s > _TINY:
            usable[i] = True
            for k in range(n):
                a[i, k] = A[i, k] / s
            c[i] = b[i] / s
        elif b[i] > _TOL:
            w[:] = w0
            return QP_INFEASIBLE  # 0 >= b with b > 0
    w[:] = w0
    mu = np.zeros(m)  # the normalised rows' multipliers
    act = np.empty(n, dtype=np.int64)
    active = np.zeros(m, dtype=np.bool_)
    q = 0
    z, r = np.empty(n), np.empty(n)
    g, rhs = np.empty((n, n)), np.empty(n)
    status = QP_ITERATIONS
    for _ in range(10 * (m + n) + 10):
        p, worst = -1, -_TOL
        for i in range(m):  # the most violated row not yet active
            if usable[i] and not active[i]:
                s = _slack(a, c, i, w)
                if s < worst:
                    p, worst = i, s
        if p < 0:
            status = QP_OK
            break
        while True:  # add row p, dropping the rows whose multipliers would turn negative
            if not _directions(a, act, q, p, z, r, g, rhs):
                return QP_ITERATIONS  # (the active rows turned dependent: not seen)
            zz = 0.0
            for k in range(n):
                zz += z[k] * z[k]
            t_dual, drop = math.inf, -1
            for j in range(q):
                if r[j] > _TINY:
                    t = mu[act[j]] / r[j]
                    if t < t_dual:
                        t_dual, drop = t, j
            full = zz > _TINY and q < n  # (with n rows active, a_p is in their span)
            t_full = -_slack(a, c, p, w) / zz if full else math.inf
            t = min(t_full, t_dual)
            if t == math.inf:
                status = QP_INFEASIBLE
                break
            if t_full < math.inf:
                for k in range(n):
                    w[k] += t * z[k]
            for j in range(q):
                mu[act[j]] -= t * r[j]
            mu[p] += t
            if t_full <= t_dual:
                act[q] = p
                active[p] = True
                q += 1
                break
            k_drop = act[drop]
            mu[k_drop] = 0.0
            active[k_drop] = False
            for j in range(drop, q - 1):
                act[j] = act[j + 1]
            q -= 1
        if status == QP_INFEASIBLE:
            break
    for i in range(m):
        lam[i] = mu[i] / scale[i] if usable[i] else 0.0
    return status


def solve_projection(w0, A, b) -> tuple[np.ndarray, np.ndarray, int]:
    """``(w, lam, status)`` of :func:`project_polyhedron` from Python (for tests and analysis)."""
    w0 = np.ascontiguousarray(w0, dtype=float)
    A = np.ascontiguousarray(A, dtype=float).reshape(-1, len(w0))
    b = np.ascontiguousarray(b, dtype=float).reshape(-1)
    if len(b) != len(A):
        raise InputError(f"A, b: expected as many rows as entries, got {A.shape} and {b.shape}")
    w, lam = np.empty(len(w0)), np.empty(len(b))
    status = project_polyhedron(w0, A, b, len(b), w, lam)
    return w, lam, int(status)
