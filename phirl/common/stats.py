"""Statistics shared by evaluation and experiment reports (numpy and scipy only).

:func:`compare` sets two independent samples side by side (a variant's runs against the
reference's): means, sample standard deviations (ddof 1), Welch's t-test, the confidence
interval of the difference of means, Hedges' g and the seeds per arm a study would need to detect
the effect it saw. :func:`paired` does the same for runs paired by seed, and
:func:`describe` gives one sample's mean, sd and t-interval; :func:`power_two_sample` is the
power of the two-sample t-test behind ``seeds_needed``.

Nothing here raises on a sample too small to say anything: those fields are None.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats

#: Power :func:`compare`'s ``seeds_needed`` aims at.
TARGET_POWER = 0.8
#: The most seeds per arm ``seeds_needed`` looks at; an effect that needs more gets None.
MAX_SEEDS = 10_000


def welch_t_test(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """Welch's t statistic and two-sided p-value for ``mean(a) != mean(b)``."""
    res = stats.ttest_ind(np.asarray(a, dtype=float), np.asarray(b, dtype=float), equal_var=False)
    return float(res.statistic), float(res.pvalue)


def _finite(values: Sequence[float]) -> np.ndarray:
    """The values as floats, NaN and infinities (a run without a figure) left out."""
    x = np.asarray(list(values), dtype=float).reshape(-1)
    return x[np.isfinite(x)]


def _number(x: float) -> float | None:
    """A float, or None where it is NaN or infinite."""
    x = float(x)
    return x if math.isfinite(x) else None


def power_two_sample(d: float, n: int | np.ndarray, alpha: float = 0.05) -> float | np.ndarray:
    """Power of the two-sided two-sample t-test (equal variances) with ``n`` runs per arm.

    The exact power for a true standardized difference ``d`` (Cohen's d): with ``df = 2n - 2``
    and noncentrality ``d * sqrt(n / 2)``, the chance that ``|T|`` passes the ``1 - alpha/2``
    quantile of Student's t, from the noncentral t distribution. ``n`` may be an array (one power
    per entry). d = 0.5 with 64 per arm at alpha 0.05 gives 0.80.
    """
    n_arr = np.asarray(n, dtype=float)
    df = 2 * n_arr - 2
    ncp = abs(float(d)) * np.sqrt(n_arr / 2)
    crit = stats.t.ppf(1 - alpha / 2, df)
    power = stats.nct.sf(crit, df, ncp) + stats.nct.cdf(-crit, df, ncp)
    return float(power) if np.ndim(power) == 0 else np.asarray(power, dtype=float)


def seeds_needed(
    d: float | None, alpha: float = 0.05, power: float = TARGET_POWER, cap: int = MAX_SEEDS
) -> int | None:
    """The fewest runs per arm (from 2 up) for ``power`` to detect ``d`` with :func:`power_two_sample`.

    None when ``d`` is None, 0 or not finite, or when even ``cap`` runs per arm fall short.
    """
    if d is None or not math.isfinite(d) or d == 0:
        return None
    ns = np.arange(2, cap + 1)
    enough = np.nonzero(np.asarray(power_two_sample(d, ns, alpha)) >= power)[0]
    return int(ns[enough[0]]) if enough.size else None


def describe(a: Sequence[float], alpha: float = 0.05) -> dict[str, Any]:
    """One sample: ``n``, ``mean``, ``std`` (ddof 1) and the ``1 - alpha`` t-interval of the mean.

    ``ci_low``/``ci_high`` are ``mean +- t_{1-alpha/2, n-1} * std / sqrt(n)``; None below two values.
    """
    x = _finite(a)
    n = int(x.size)
    out: dict[str, Any] = {
        "n": n,
        "mean": float(x.mean()) if n else None,
        "std": float(x.std(ddof=1)) if n > 1 else None,
        "ci_low": None,
        "ci_high": None,
    }
    if n > 1:
        half = float(stats.t.ppf(1 - alpha / 2, n - 1)) * float(x.std(ddof=1)) / math.sqrt(n)
        out.update(ci_low=float(x.mean()) - half, ci_high=float(x.mean()) + half)
    return out


def compare(a: Sequence[float], b: Sequence[float], alpha: float = 0.05) -> dict[str, Any]:
    """Two independent samples compared: ``a`` the variant, ``b`` the reference.

    Returns ``n_a``, ``n_b``, ``mean_a``, ``mean_b``, ``std_a``, ``std_b`` (ddof 1),
    ``diff = mean_a - mean_b``; Welch's ``t`` (its sign that of ``diff``), two-sided ``p`` and
    the Welch-Satterthwaite ``df``; ``ci_low``/``ci_high``, the ``1 - alpha`` (95%) confidence
    interval of ``diff`` (``diff +- t_{1-alpha/2, df} * se``); ``hedges_g``, the difference over
    the pooled ddof-1 sd times ``J = 1 - 3 / (4 (n_a + n_b) - 9)``; and ``seeds_needed``, the runs
    per arm for 80% power at two-sided ``alpha`` to detect an effect of ``|hedges_g|``
    (:func:`seeds_needed`).

    Non-finite values are left out (``n_a``/``n_b`` count the rest). Fields that cannot be
    computed are None, never an error: a mean needs one value, a sd two, the test and the CI two
    in each arm and a non-zero standard error, g a non-zero pooled sd.
    """
    x, y = _finite(a), _finite(b)
    n_a, n_b = int(x.size), int(y.size)
    out: dict[str, Any] = {
        "n_a": n_a,
        "n_b": n_b,
        "mean_a": float(x.mean()) if n_a else None,
        "mean_b": float(y.mean()) if n_b else None,
        "std_a": float(x.std(ddof=1)) if n_a > 1 else None,
        "std_b": float(y.std(ddof=1)) if n_b > 1 else None,
        "diff": float(x.mean() - y.mean()) if n_a and n_b else None,
        "t": None,
        "p": None,
        "df": None,
        "ci_low": None,
        "ci_high": None,
        "hedges_g": None,
        "seeds_needed": None,
    }
    if n_a < 2 or n_b < 2:
        return out
    diff = out["diff"]
    va, vb = x.var(ddof=1) / n_a, y.var(ddof=1) / n_b
    se = math.sqrt(va + vb)
    if se > 0:
        df = (va + vb) ** 2 / (va**2 / (n_a - 1) + vb**2 / (n_b - 1))
        t = diff / se
        half = float(stats.t.ppf(1 - alpha / 2, df)) * se
        out.update(
            t=_number(t),
            p=_number(2 * stats.t.sf(abs(t), df)),
            df=_number(df),
            ci_low=_number(diff - half),
            ci_high=_number(diff + half),
        )
    pooled = math.sqrt(((n_a - 1) * x.var(ddof=1) + (n_b - 1) * y.var(ddof=1)) / (n_a + n_b - 2))
    if pooled > 0:
        g = diff / pooled * (1 - 3 / (4 * (n_a + n_b) - 9))
        out["hedges_g"] = _number(g)
        out["seeds_needed"] = seeds_needed(out["hedges_g"], alpha)
    return out


def paired(a: Sequence[float], b: Sequence[float], alpha: float = 0.05) -> dict[str, Any]:
    """Runs paired by seed: ``a[i]`` and ``b[i]`` share a seed (``a`` the variant).

    Returns ``n`` (pairs with both values finite), ``diff`` (mean of ``a - b``), ``sd`` (ddof 1)
    of the differences, the paired ``t`` (df ``n - 1``), two-sided ``p`` and the ``1 - alpha``
    (95%) confidence interval ``ci_low``/``ci_high``. None where it cannot be computed (fewer
    than two pairs; t, p and the CI also when every difference is the same). ``a`` and ``b`` of
    different lengths are a ValueError: they are not pairs.
    """
    x = np.asarray(list(a), dtype=float).reshape(-1)
    y = np.asarray(list(b), dtype=float).reshape(-1)
    if x.shape != y.shape:
        raise ValueError(f"paired samples need the same length, got {x.size} and {y.size}")
    d = (x - y)[np.isfinite(x) & np.isfinite(y)]
    n = int(d.size)
    out: dict[str, Any] = {
        "n": n,
        "diff": float(d.mean()) if n else None,
        "sd": float(d.std(ddof=1)) if n > 1 else None,
        "t": None,
        "p": None,
        "df": n - 1 if n > 1 else None,
        "ci_low": None,
        "ci_high": None,
    }
    if n < 2:
        return out
    se = float(d.std(ddof=1)) / math.sqrt(n)
    if se > 0:
        t = float(d.mean()) / se
        half = float(stats.t.ppf(1 - alpha / 2, n - 1)) * se
        out.update(
            t=_number(t),
            p=_number(2 * stats.t.sf(abs(t), n - 1)),
            ci_low=_number(out["diff"] - half),
            ci_high=_number(out["diff"] + half),
        )
    return out
