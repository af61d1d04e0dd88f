"""Uncertainties: of a time average from its correlated series, of a mean over replicas.

A DEM run of a mill is one draw of a chaotic flow: its time averages (torque, power,
the charge's shoulder) carry a statistical error that the run's length sets.  The
samples of a series are correlated over the integrated autocorrelation time τ, so a
series of N samples holds about N/τ independent ones and the standard error of its
mean is s √(τ/N) (s the sample standard deviation).  τ is estimated by Sokal's
automatic window (the smallest M ≥ c τ(M), c = 5) over the normalised autocorrelation
function, as in emcee's ``autocorr.integrated_time`` (Foreman-Mackey et al. 2013;
Sokal 1997; Goodman & Weare 2010), whose functions this module uses.  A series of
fewer than about ten independent samples gives a rough error: ``independent`` says
how many it had.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

WINDOW_C = 5.0  # Sokal's window constant (emcee's default)
FEW_INDEPENDENT = 10  # fewer independent samples than this: the error is rough
MIN_BLOCKS = 32  # the coarsest blocking level keeps at least this many blocks


class Estimate(NamedTuple):
    """A time average with its standard error, its statistical inefficiency ``tau``
    [samples] and the number of independent blocks behind the error."""

    mean: float
    stderr: float
    tau: float
    independent: float


def integrated_time(x: np.ndarray) -> float:
    """τ_int [samples] of the series ``x`` (≥ 1): 1 + 2 Σ_{t=1}^{M} ρ(t), M by Sokal's
    window with c = 5 (emcee.autocorr).  A constant series gives 1."""
    from emcee.autocorr import auto_window, function_1d

    x = np.asarray(x, float)
    if len(x) < 2 or not np.ptp(x) > 0:
        return 1.0
    rho = function_1d(x)
    taus = 2.0 * np.cumsum(rho) - 1.0
    tau = float(taus[auto_window(taus, WINDOW_C)])
    return max(tau, 1.0)


def time_average(x) -> Estimate:
    """The mean of the series ``x`` (equally spaced samples) with its standard error.

    The series is averaged in blocks of 1, 2, 4, … samples (Flyvbjerg & Petersen's
    blocking) as long as at least MIN_BLOCKS blocks remain; on each level the error is
    s_B √(τ_B / n_B) with τ_B the blocks' integrated autocorrelation time, known to a
    relative 1/√(2(k − 1)) with k = n_B/τ_B independent blocks.  The level taken is
    the one whose error is largest at that lower bound: a real rise on coarse levels
    wins, the noise of the coarsest does not.  The blocking matters where fast noise hides a slow
    mode: the torque of a mill sampled every 2 ms is nearly white at its own spacing
    (impacts), while the charge's load on the lifters wanders over seconds; the
    autocorrelation of the raw samples sees only the first.  ``tau`` is the statistical
    inefficiency N (se/s)² [samples]; ``independent`` the number of independent blocks
    behind the error (the level's blocks over their τ_B), the count a slow mode is seen
    with.  NaN errors for fewer than two samples."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0.0)
    if n < 2:
        return Estimate(float(x[0]), math.nan, math.nan, 1.0)
    sd = float(np.std(x, ddof=1))
    se, independent, best = math.nan, 0.0, -math.inf
    size = 1
    while size == 1 or n // size >= MIN_BLOCKS:
        m = n // size
        blocks = x[: m * size].reshape(m, size).mean(axis=1)
        tau_b = integrated_time(blocks)
        se_b = float(np.std(blocks, ddof=1)) * math.sqrt(tau_b / m)
        k = m / tau_b  # (independent blocks: se_b is known to 1/√(2(k − 1)) of itself)
        low = se_b * (1.0 - 1.0 / math.sqrt(2.0 * max(k - 1.0, 1.0)))
        if low > best:  # the level whose error is largest even at its own lower bound
            se, independent, best = se_b, k, low
        size *= 2
    tau = n * (se / sd) ** 2 if sd > 0 else 1.0
    return Estimate(float(np.mean(x)), se, max(tau, 1.0), independent)


def blocking_stderr(x) -> float:
    """The standard error of the mean of ``x`` by Flyvbjerg & Petersen's blocking
    (J. Chem. Phys. 91, 461, 1989): the samples averaged in pairs, again and again,
    the error s_B/√(n_B) of each level, taken at the smallest block size B with
    B³ > 2 N (σ_B/σ_1)⁴ (Lee, Drummond & Needs 2011, as pyblock).  The slow obvious
    check of ``time_average``."""
    x = np.asarray(x, float)
    n0 = len(x)
    if n0 < 4:
        return math.nan
    errs, sizes = [], []
    block = x.copy()
    size = 1
    while len(block) >= 2:
        errs.append(float(np.std(block, ddof=1)) / math.sqrt(len(block)))
        sizes.append(size)
        m = len(block) // 2
        block = 0.5 * (block[: 2 * m : 2] + block[1 : 2 * m : 2])
        size *= 2
    base = errs[0] or 1.0
    for err, b in zip(errs, sizes, strict=True):
        if b**3 > 2 * n0 * (err / base) ** 4:
            return err
    return errs[-1]


class Replicas(NamedTuple):
    """A mean over independent replicas (seeds): their number, mean, sample standard
    deviation and the half-width of the 95 % interval of the mean (Student t)."""

    n: int
    mean: float
    sd: float
    ci95: float


def over_replicas(values) -> Replicas:
    """Mean, sd and 95 % half-width t_{0.975, n−1} sd/√n of ``values`` (NaN and None
    left out); sd and interval NaN for fewer than two."""
    from scipy.stats import t as student_t

    v = np.asarray([a for a in values if a is not None], float)
    v = v[np.isfinite(v)]
    n = len(v)
    if n == 0:
        return Replicas(0, math.nan, math.nan, math.nan)
    if n < 2:
        return Replicas(1, float(v[0]), math.nan, math.nan)
    sd = float(np.std(v, ddof=1))
    half = float(student_t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
    return Replicas(n, float(np.mean(v)), sd, half)
