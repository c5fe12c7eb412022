"""The study statistics: Welch comparison, CI, Hedges' g, power and seeds needed, paired runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from phirl.common.stats import compare, paired, power_two_sample, seeds_needed

A = [1.0, 2.0, 3.0, 4.0]  # the variant
B = [2.0, 4.0, 6.0, 8.0, 10.0]  # the reference


def test_compare_by_hand() -> None:
    # means 10/4 = 2.5 and 30/5 = 6; diff = 2.5 - 6 = -3.5
    # ddof-1 variances: a (2.25 + 0.25 + 0.25 + 2.25) / 3 = 5/3; b (16 + 4 + 0 + 4 + 16) / 4 = 10
    var_a, var_b = 5 / 3, 10.0
    # Welch: se^2 = 5/3/4 + 10/5 = 5/12 + 2 = 29/12; t = -3.5 / sqrt(29/12) = -2.2514
    se2 = var_a / 4 + var_b / 5
    assert se2 == pytest.approx(29 / 12)
    t = -3.5 / math.sqrt(se2)
    assert t == pytest.approx(-2.2514, abs=1e-4)
    # Welch-Satterthwaite: df = (29/12)^2 / ((5/12)^2 / 3 + 2^2 / 4) = 5.8403 / 1.0579 = 5.5208
    df = se2**2 / ((var_a / 4) ** 2 / 3 + (var_b / 5) ** 2 / 4)
    assert df == pytest.approx(5.5208, abs=1e-4)
    # CI: -3.5 +- t_{0.975, df} * sqrt(29/12)
    half = stats.t.ppf(0.975, df) * math.sqrt(se2)
    # Hedges: pooled var (3 * 5/3 + 4 * 10) / 7 = 45/7, d = -3.5 / sqrt(45/7) = -1.3804,
    # J = 1 - 3 / (4 * 9 - 9) = 8/9, g = -1.2270
    g = -3.5 / math.sqrt(45 / 7) * 8 / 9
    assert g == pytest.approx(-1.2270, abs=1e-4)

    r = compare(A, B)
    assert (r["n_a"], r["n_b"], r["mean_a"], r["mean_b"], r["diff"]) == (4, 5, 2.5, 6.0, -3.5)
    assert r["std_a"] == pytest.approx(math.sqrt(var_a)) and r["std_b"] == pytest.approx(math.sqrt(10))
    assert r["t"] == pytest.approx(t) and r["df"] == pytest.approx(df)
    assert r["p"] == pytest.approx(2 * stats.t.sf(abs(t), df))
    assert r["p"] == pytest.approx(stats.ttest_ind(A, B, equal_var=False).pvalue)  # scipy agrees
    assert (r["ci_low"], r["ci_high"]) == (pytest.approx(-3.5 - half), pytest.approx(-3.5 + half))
    # p = 0.069 and the CI (-7.39, 0.39) holds 0: the test and the interval tell the same story
    assert r["p"] == pytest.approx(0.0691, abs=1e-4) and r["ci_low"] < 0 < r["ci_high"]
    assert r["hedges_g"] == pytest.approx(g)
    # |g| = 1.227: 12 per arm is the first n with 80% power
    n = r["seeds_needed"]
    assert n == 12
    assert power_two_sample(g, n) >= 0.8 > power_two_sample(g, n - 1)
    # the reference first: the signs turn, nothing else changes
    back = compare(B, A)
    assert back["diff"] == 3.5 and back["t"] == pytest.approx(-t) and back["p"] == pytest.approx(r["p"])
    assert back["ci_low"] == pytest.approx(-r["ci_high"]) and back["hedges_g"] == pytest.approx(-g)
    assert back["seeds_needed"] == n


def test_power_of_the_two_sample_t_test_against_known_values() -> None:
    # Cohen's table: d = 0.5 needs 64 per arm for 80% (two-sided alpha 0.05), d = 0.8 about 26
    assert power_two_sample(0.5, 64, 0.05) == pytest.approx(0.8015, abs=1e-3)
    assert power_two_sample(1.0, 17) == pytest.approx(0.807, abs=1e-3)
    assert power_two_sample(1.0, 16) < 0.8
    assert seeds_needed(1.0) == 17 and seeds_needed(-1.0) == 17 and seeds_needed(0.5) == 64
    assert seeds_needed(0.8) == 26
    # no effect: power is alpha, and no number of seeds is enough
    assert power_two_sample(0.0, 10) == pytest.approx(0.05)
    assert seeds_needed(0.0) is None and seeds_needed(None) is None and seeds_needed(float("nan")) is None
    assert seeds_needed(0.001) is None  # needs millions: past the cap
    powers = power_two_sample(0.5, np.array([10, 64, 200]))
    assert isinstance(powers, np.ndarray) and list(powers) == sorted(powers)


def test_compare_with_too_few_runs_says_none_and_does_not_raise() -> None:
    keys = ("t", "p", "df", "ci_low", "ci_high", "hedges_g", "seeds_needed")
    one = compare([3.0], B)
    assert one["n_a"] == 1 and one["mean_a"] == 3.0 and one["std_a"] is None and one["diff"] == -3.0
    assert all(one[k] is None for k in keys)
    empty = compare([], [])
    assert empty["n_a"] == 0 and empty["mean_a"] is None and empty["diff"] is None
    assert all(empty[k] is None for k in keys)
    # NaN is a missing value: [1, nan] is one run
    assert compare([1.0, float("nan")], B)["n_a"] == 1 and compare([1.0, float("nan")], B)["p"] is None
    # both constant: no test and no g (zero sd), the difference is still there
    flat = compare([1.0, 1.0], [2.0, 2.0])
    assert flat["diff"] == -1.0 and flat["std_a"] == 0.0 and all(flat[k] is None for k in keys)
    # the same numbers: g = 0, no seeds can detect it, p = 1
    same = compare(A, A)
    assert same["diff"] == 0.0 and same["hedges_g"] == 0.0 and same["seeds_needed"] is None
    assert same["p"] == pytest.approx(1.0) and same["ci_low"] == pytest.approx(-same["ci_high"])


def test_paired_by_hand() -> None:
    a, b = [1.0, 2.0, 3.0, 4.0], [2.0, 4.0, 6.0, 8.0]
    # differences -1, -2, -3, -4: mean -2.5, sd sqrt((2.25 + 0.25 + 0.25 + 2.25) / 3) = sqrt(5/3),
    # se = sqrt(5/3) / 2, t = -2.5 / se = -3.873 with 3 df
    sd = math.sqrt(5 / 3)
    t = -2.5 / (sd / 2)
    assert t == pytest.approx(-3.873, abs=1e-3)
    half = stats.t.ppf(0.975, 3) * sd / 2
    r = paired(a, b)
    assert (r["n"], r["diff"], r["df"]) == (4, -2.5, 3) and r["sd"] == pytest.approx(sd)
    assert r["t"] == pytest.approx(t) and r["p"] == pytest.approx(2 * stats.t.sf(abs(t), 3))
    assert r["p"] == pytest.approx(stats.ttest_rel(a, b).pvalue)  # scipy agrees
    assert (r["ci_low"], r["ci_high"]) == (pytest.approx(-2.5 - half), pytest.approx(-2.5 + half))
    # a pair with a missing value drops out; one pair, or identical differences, test nothing
    assert paired([1.0, float("nan"), 3.0], [0.0, 1.0, 1.0])["n"] == 2
    one = paired([1.0], [2.0])
    assert one["n"] == 1 and one["diff"] == -1.0 and one["sd"] is None and one["p"] is None
    shifted = paired([1.0, 2.0], [0.0, 1.0])
    assert shifted["diff"] == 1.0 and shifted["sd"] == 0.0 and shifted["t"] is None
    assert paired([], [])["n"] == 0 and paired([], [])["diff"] is None
    with pytest.raises(ValueError, match="same length"):
        paired([1.0, 2.0], [1.0])


def test_describe_against_hand_computed_values() -> None:
    from phirl.common.stats import describe

    got = describe([0.69, 0.75, 0.5])
    mean = (0.69 + 0.75 + 0.5) / 3  # 0.6467
    sd = math.sqrt(sum((v - mean) ** 2 for v in (0.69, 0.75, 0.5)) / 2)  # 0.1305
    half = 4.302652729911275 * sd / math.sqrt(3)  # t_{0.975, 2}
    assert got["n"] == 3 and math.isclose(got["mean"], mean) and math.isclose(got["std"], sd)
    assert math.isclose(got["ci_low"], mean - half) and math.isclose(got["ci_high"], mean + half)
    assert describe([1.0]) == {"n": 1, "mean": 1.0, "std": None, "ci_low": None, "ci_high": None}
