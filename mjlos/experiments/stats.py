"""Confidence intervals for sweeps over seeds (pure numpy and ``math``; no scipy needed).

- :func:`mean_ci`: the Student t-interval of a mean over seeds.
- :func:`paired_mean_ci`: the t-interval of the mean of per-seed differences (paired design:
  both methods ran the same worlds).
- :func:`wilson_ci`: the Wilson score interval of a rate (k successes in n runs).
- :func:`paired_rate_ci`: Newcombe's hybrid score interval for the difference of two paired
  rates (Newcombe 1998, "method 10"), built from the two Wilson intervals and the correlation
  of the pairs.

The quantiles come from :func:`t_quantile` and :func:`normal_quantile`, which invert the
Student t and normal distribution functions numerically (the t CDF by the regularised incomplete
beta function, evaluated by its continued fraction).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from mjlos.errors import InputError

__all__ = [
    "Interval",
    "mean_ci",
    "normal_quantile",
    "paired_mean_ci",
    "paired_rate_ci",
    "t_cdf",
    "t_quantile",
    "wilson_ci",
]


class Interval(NamedTuple):
    """A point estimate with its confidence interval; ``lo``/``hi`` are None when undefined
    (fewer than two values for a t-interval, no runs for a rate)."""

    value: float | None
    lo: float | None
    hi: float | None
    n: int


def _check_level(level: float) -> None:
    if not 0 < level < 1:
        raise InputError(f"level: expected a confidence level in (0, 1), got {level!r}")


def _betacf(a: float, b: float, x: float) -> float:
    """The continued fraction of the regularised incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    f = d
    for m in range(1, 1000):
        for num in (
            m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1)),
        ):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            f *= c * d
        if abs(c * d - 1.0) < 1e-15:
            break
    return f


def _betainc(a: float, b: float, x: float, y: float) -> float:
    """``I_x(a, b)``, the regularised incomplete beta function, for ``0 <= x <= 1``; ``y = 1 − x``
    is passed in so that an ``x`` near 1 keeps its precision."""
    if x <= 0.0:
        return 0.0
    if y <= 0.0:
        return 1.0
    log_front = (
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log(y)
    )
    if x < (a + 1.0) / (a + b + 2.0):  # the fraction converges fast on this side
        return math.exp(log_front) * _betacf(a, b, x) / a
    return 1.0 - math.exp(log_front) * _betacf(b, a, y) / b


def t_cdf(t: float, df: float) -> float:
    """The Student t distribution function with ``df`` degrees of freedom."""
    if df <= 0:
        raise InputError(f"df: expected degrees of freedom > 0, got {df!r}")
    tail = 0.5 * _betainc(0.5 * df, 0.5, df / (df + t * t), t * t / (df + t * t))
    return 1.0 - tail if t > 0 else tail


def _invert(cdf, p: float) -> float:
    """The ``x`` with ``cdf(x) = p`` for an increasing, symmetric ``cdf`` (bisection)."""
    if p == 0.5:
        return 0.0
    if p < 0.5:
        return -_invert(cdf, 1.0 - p)
    hi = 1.0
    while cdf(hi) < p:
        hi *= 2.0
    lo = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if cdf(mid) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-13 * hi:
            break
    return 0.5 * (lo + hi)


def t_quantile(p: float, df: float) -> float:
    """The ``p`` quantile of the Student t distribution with ``df`` degrees of freedom."""
    if not 0 < p < 1:
        raise InputError(f"p: expected a probability in (0, 1), got {p!r}")
    return _invert(lambda t: t_cdf(t, df), p)


def normal_quantile(p: float) -> float:
    """The ``p`` quantile of the standard normal distribution."""
    if not 0 < p < 1:
        raise InputError(f"p: expected a probability in (0, 1), got {p!r}")
    return _invert(lambda z: 0.5 * math.erfc(-z / math.sqrt(2.0)), p)


def _values(x: Sequence[float]) -> np.ndarray:
    a = np.asarray(x, dtype=float).ravel()
    return a[np.isfinite(a)]


def mean_ci(x: Sequence[float], level: float = 0.95) -> Interval:
    """The mean of ``x`` (non-finite values dropped) and its t-interval."""
    _check_level(level)
    a = _values(x)
    n = len(a)
    if n == 0:
        return Interval(None, None, None, 0)
    m = float(np.mean(a))
    if n == 1:
        return Interval(m, None, None, 1)
    half = t_quantile(0.5 + level / 2, n - 1) * float(np.std(a, ddof=1)) / math.sqrt(n)
    return Interval(m, m - half, m + half, n)


def paired_mean_ci(x: Sequence[float], y: Sequence[float], level: float = 0.95) -> Interval:
    """Mean of ``x − y`` over the pairs where both are finite, with its t-interval."""
    a, b = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if a.shape != b.shape:
        raise InputError(f"x, y: expected paired values of one shape, got {a.shape} and {b.shape}")
    return mean_ci(a - b, level)


def wilson_ci(k: int, n: int, level: float = 0.95) -> Interval:
    """The rate ``k / n`` and its Wilson score interval."""
    _check_level(level)
    if not 0 <= k <= n:
        raise InputError(f"k, n: expected 0 <= k <= n, got k={k!r}, n={n!r}")
    if n == 0:
        return Interval(None, None, None, 0)
    z = normal_quantile(0.5 + level / 2)
    p = k / n
    z2n = z * z / n
    centre = (p + z2n / 2) / (1 + z2n)
    half = z / (1 + z2n) * math.sqrt(p * (1 - p) / n + z2n / (4 * n))
    return Interval(p, max(0.0, centre - half), min(1.0, centre + half), n)


def paired_rate_ci(x: Sequence[bool], y: Sequence[bool], level: float = 0.95) -> Interval:
    """The difference of two paired rates ``mean(x) − mean(y)`` with Newcombe's hybrid score
    interval (method 10 of Newcombe, Stat. Med. 17, 1998): the two Wilson intervals combined
    with the phi correlation of the pairs."""
    a, b = np.asarray(x, dtype=bool), np.asarray(y, dtype=bool)
    if a.shape != b.shape:
        raise InputError(f"x, y: expected paired values of one shape, got {a.shape} and {b.shape}")
    n = int(a.size)
    if n == 0:
        return Interval(None, None, None, 0)
    both, only_x = int(np.sum(a & b)), int(np.sum(a & ~b))
    only_y, neither = int(np.sum(~a & b)), int(np.sum(~a & ~b))
    p1, l1, u1, _ = wilson_ci(both + only_x, n, level)
    p2, l2, u2, _ = wilson_ci(both + only_y, n, level)
    den = (both + only_x) * (only_y + neither) * (both + only_y) * (only_x + neither)
    phi = (both * neither - only_x * only_y) / math.sqrt(den) if den > 0 else 0.0
    d = p1 - p2
    lower = math.sqrt(max((p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2, 0.0))
    upper = math.sqrt(max((u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2, 0.0))
    return Interval(d, max(-1.0, d - lower), min(1.0, d + upper), n)
