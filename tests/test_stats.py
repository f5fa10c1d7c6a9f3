"""The confidence intervals of mjlos.experiments.stats against published values and their defining properties."""

import math

import numpy as np
import pytest

from mjlos.errors import InputError
from mjlos.experiments.stats import (
    mean_ci,
    normal_quantile,
    paired_mean_ci,
    paired_rate_ci,
    t_cdf,
    t_quantile,
    wilson_ci,
)

# Two-sided 95 % critical values t_{0.975, df} (standard statistical tables, 8 places).
T975 = {1: 12.70620474, 2: 4.30265273, 3: 3.18244631, 5: 2.57058184, 10: 2.22813885,
        19: 2.09302405, 30: 2.04227246, 99: 1.98421695}  # fmt: skip


@pytest.mark.parametrize("df,want", sorted(T975.items()))
def test_t_quantile_matches_the_table(df, want):
    assert t_quantile(0.975, df) == pytest.approx(want, abs=1e-7)
    assert t_quantile(0.025, df) == pytest.approx(-want, abs=1e-7)


def test_other_quantiles_and_the_cdf():
    assert t_quantile(0.995, 4) == pytest.approx(4.60409487, abs=1e-7)
    assert t_quantile(0.95, 12) == pytest.approx(1.78228756, abs=1e-7)
    assert t_quantile(0.5, 7) == 0.0
    assert t_cdf(0.0, 3) == pytest.approx(0.5)
    assert t_cdf(1.0, 1) == pytest.approx(0.75)  # Cauchy: 1/2 + atan(1)/π
    assert t_cdf(2.0, 2) == pytest.approx(0.5 + 1 / math.sqrt(6))  # df 2: 1/2 + t/(2√(2+t²))
    assert normal_quantile(0.975) == pytest.approx(1.959963985, abs=1e-9)
    assert t_quantile(0.975, 1e6) == pytest.approx(normal_quantile(0.975), abs=1e-5)


def test_mean_ci_is_the_t_interval():
    x = [2.0, 4.0, 6.0, 8.0]  # mean 5, sd √(20/3)
    iv = mean_ci(x)
    half = T975[3] * math.sqrt(20 / 3) / 2
    assert iv.value == 5.0 and iv.n == 4
    assert iv.lo == pytest.approx(5 - half) and iv.hi == pytest.approx(5 + half)
    assert mean_ci([3.0]).lo is None and mean_ci([]).value is None
    assert mean_ci([1.0, float("nan"), 3.0]).n == 2  # non-finite values are dropped
    with pytest.raises(InputError, match="level"):
        mean_ci(x, level=1.5)


def test_paired_mean_ci_uses_the_differences():
    rng = np.random.default_rng(3)
    base = rng.normal(10, 5, 30)  # a large seed-to-seed spread ...
    y = base + rng.normal(0, 0.1, 30)
    iv = paired_mean_ci(base + 1.0, y)  # ... that the pairing removes
    assert iv.lo > 0.9 and iv.hi < 1.1
    assert paired_mean_ci(base + 1.0, y).n == 30
    with pytest.raises(InputError, match="paired"):
        paired_mean_ci([1.0, 2.0], [1.0])


@pytest.mark.parametrize(
    "k,n,lo,hi",
    [(5, 10, 0.2365931, 0.7634069), (0, 10, 0.0, 0.2775328), (10, 10, 0.7224672, 1.0),
     (1, 20, 0.0088814, 0.2361312)],
)  # fmt: skip
def test_wilson_known_values(k, n, lo, hi):
    iv = wilson_ci(k, n)
    assert iv.value == k / n
    assert iv.lo == pytest.approx(lo, abs=1e-6) and iv.hi == pytest.approx(hi, abs=1e-6)


def test_wilson_bad_counts():
    assert wilson_ci(0, 0).value is None
    with pytest.raises(InputError, match="k, n"):
        wilson_ci(3, 2)


def test_paired_rate_without_correlation_is_square_and_add():
    """With phi = 0 Newcombe's paired interval is the square-and-add of the two Wilson
    intervals (his method 10 for independent proportions)."""
    x = np.array([1, 1, 0, 0] * 5, dtype=bool)  # p1 = 0.5
    y = np.array([1, 0, 1, 0] * 5, dtype=bool)  # p2 = 0.5, independent of x: phi = 0
    p1, l1, u1, _ = wilson_ci(10, 20)
    iv = paired_rate_ci(x, y)
    assert iv.value == 0.0
    assert iv.lo == pytest.approx(-math.hypot(p1 - l1, u1 - p1))
    assert iv.hi == pytest.approx(math.hypot(u1 - p1, p1 - l1))


def test_paired_rate_properties():
    x = np.array([1] * 15 + [0] * 5, dtype=bool)
    y = np.array([1] * 10 + [0] * 10, dtype=bool)
    iv = paired_rate_ci(x, y)
    assert iv.value == pytest.approx(0.25) and iv.lo < 0.25 < iv.hi
    assert iv.lo > 0  # 5 discordant pairs, all one way
    mirror = paired_rate_ci(y, x)
    assert mirror.lo == pytest.approx(-iv.hi) and mirror.hi == pytest.approx(-iv.lo)
    same = paired_rate_ci(x, x)
    assert same.value == 0 and same.lo <= 0 <= same.hi and same.hi - same.lo < 0.2
    assert paired_rate_ci([], []).value is None


def test_paired_rate_coverage():
    """Seeded simulation: the interval covers the true difference about 95 % of the time."""
    rng = np.random.default_rng(11)
    n, p1, p2, rho_draw = 20, 0.7, 0.5, 0.5
    covered = 0
    trials = 1500
    for _ in range(trials):
        shared = rng.random(n) < rho_draw
        u = rng.random(n)
        x = u < p1
        y = np.where(shared, u < p2, rng.random(n) < p2)  # correlated pairs, margins p1, p2
        iv = paired_rate_ci(x, y)
        covered += iv.lo <= p1 - p2 <= iv.hi
    assert 0.92 <= covered / trials <= 0.99
