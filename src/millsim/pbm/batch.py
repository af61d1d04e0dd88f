"""The batch grinding equation, solved exactly (docs/model.md §7).

Size classes on a √2 series, class 1 the coarsest, the last a sink (what passes the
finest size: it does not break further).  The mass fractions m_i obey

    dm_i/dt = −S_i m_i + Σ_{j<i} b_ij S_j m_j,

S_i [1/s] the specific breakage rate of class i and b_ij the fraction of what breaks
out of class j that lands in class i (Σ_{i>j} b_ij = 1: mass goes nowhere else).  With
A = (B − I) diag(S), m(t) = exp(A t) m(0) (``BatchGrinding``, by the matrix
exponential); Reid's solution (Reid 1965, Chem. Eng. Sci. 20, 953–963) writes the same as
a sum of exponentials for distinct rates (``reid``), the test of the first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.linalg import expm

SQRT2 = math.sqrt(2.0)


def sqrt2_classes(top_m: float, n: int) -> np.ndarray:
    """Upper sizes [m] of ``n`` classes on a √2 series from ``top_m`` down: x_i =
    top / √2^(i−1) (the last class, the sink, holds everything below x_n / √2 too)."""
    if not (top_m > 0 and math.isfinite(top_m)) or n < 2:
        raise ValueError(f"sqrt2_classes: top_m = {top_m} m > 0 and n = {n} ≥ 2 are needed")
    return top_m / SQRT2 ** np.arange(n)


def _check(upper_sizes_m, rates_per_s, b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.asarray(upper_sizes_m, float)
    s = np.asarray(rates_per_s, float)
    bm = np.asarray(b, float)
    n = len(x)
    if x.ndim != 1 or n < 2 or np.any(~np.isfinite(x)) or np.any(np.diff(x) >= 0) or x[-1] <= 0:
        raise ValueError(
            f"upper_sizes_m: {n} sizes > 0 falling from the coarsest class, at least 2"
        )
    if s.shape != (n,) or np.any(~np.isfinite(s)) or np.any(s < 0):
        raise ValueError(f"rates_per_s: {n} rates ≥ 0 [1/s], one per class, not {s.shape}")
    if s[-1] != 0:
        raise ValueError(f"rates_per_s: the last class is the sink: its rate is 0, not {s[-1]}")
    if bm.shape != (n, n) or np.any(~np.isfinite(bm)) or np.any(bm < 0):
        raise ValueError(f"b: an ({n}, {n}) array of fractions ≥ 0, not {bm.shape}")
    if np.any(np.triu(bm) != 0):
        raise ValueError("b: b_ij > 0 only for i > j (what breaks goes to finer classes)")
    sums = bm.sum(axis=0)
    breaking = s > 0
    if np.any(np.abs(sums[breaking] - 1.0) > 1e-9):
        j = int(np.flatnonzero(breaking & (np.abs(sums - 1.0) > 1e-9))[0])
        raise ValueError(
            f"b: the column of class {j + 1} adds up to {sums[j]:.12g}, not 1 (mass "
            "would be lost or made)"
        )
    return x, s, bm


class BatchGrinding:
    """The batch grinding equation of classes with upper sizes ``upper_sizes_m`` [m]
    (coarsest first, the last the sink), specific rates ``rates_per_s`` [1/s] (the
    sink's 0) and breakage function ``b`` (n, n), b_ij for i > j the fraction of class
    j's broken mass that goes to class i (each breaking column adds up to 1)."""

    def __init__(self, upper_sizes_m: Sequence[float], rates_per_s: Sequence[float], b):
        self.sizes, self.rates, self.b = _check(upper_sizes_m, rates_per_s, b)
        n = len(self.sizes)
        self.matrix = (self.b - np.eye(n)) * self.rates[None, :]  # A = (B − I) diag(S)

    @property
    def n_classes(self) -> int:
        return len(self.sizes)

    def mass_fractions(self, feed: Sequence[float], times_s: Sequence[float]) -> np.ndarray:
        """m(t) = exp(A t) m(0) at each of ``times_s`` [s] ≥ 0 for the feed's mass
        fractions ``feed`` (n,) (normalised to add up to 1): [len(times), n]."""
        m0 = np.asarray(feed, float)
        if m0.shape != (self.n_classes,) or np.any(~np.isfinite(m0)) or np.any(m0 < 0):
            raise ValueError(f"feed: {self.n_classes} mass fractions ≥ 0, not {m0.shape}")
        if m0.sum() <= 0:
            raise ValueError("feed: its mass fractions add up to 0")
        m0 = m0 / m0.sum()
        t = np.asarray(times_s, float).reshape(-1)
        if np.any(~np.isfinite(t)) or np.any(t < 0):
            raise ValueError("times_s: times ≥ 0 [s]")
        out = np.empty((len(t), self.n_classes))
        for k, tk in enumerate(t):
            out[k] = expm(self.matrix * tk) @ m0
        return out


def reid(
    rates_per_s: Sequence[float], b, feed: Sequence[float], times_s: Sequence[float]
) -> np.ndarray:
    """Reid's solution of the batch grinding equation (distinct rates): m_i(t) =
    Σ_{j≤i} a_ij exp(−S_j t) with a_ij = Σ_{k=j}^{i−1} b_ik S_k a_kj / (S_i − S_j) for
    j < i and a_ii = m_i(0) − Σ_{j<i} a_ij; [len(times), n]."""
    s = np.asarray(rates_per_s, float)
    bm = np.asarray(b, float)
    m0 = np.asarray(feed, float) / np.sum(feed)
    n = len(s)
    if len(set(s.tolist())) != n:
        raise ValueError("reid: the rates must be distinct")
    a = np.zeros((n, n))
    for i in range(n):
        for j in range(i):
            a[i, j] = sum(bm[i, k] * s[k] * a[k, j] for k in range(j, i)) / (s[i] - s[j])
        a[i, i] = m0[i] - a[i, :i].sum()
    t = np.asarray(times_s, float).reshape(-1)
    return np.exp(-np.outer(t, s)) @ a.T


def passing(fractions: np.ndarray) -> np.ndarray:
    """The cumulative mass fraction passing each class's upper size (finer than it):
    P(x_i) = Σ_{k≥i} m_k, the sink's upper size included; ``fractions`` (..., n)."""
    f = np.asarray(fractions, float)
    return np.flip(np.cumsum(np.flip(f, axis=-1), axis=-1), axis=-1)


def size_passing(upper_sizes_m: Sequence[float], fractions: np.ndarray, share: float) -> np.ndarray:
    """The size [m] that the mass share ``share`` (0.8: P80) passes, interpolated
    linearly in log size between the classes' upper sizes (below the sink's upper size:
    NaN, the distribution does not say); ``fractions`` (..., n) → (...)."""
    if not 0.0 < share < 1.0:
        raise ValueError(f"share = {share}: a fraction in (0, 1)")
    x = np.log(np.asarray(upper_sizes_m, float))
    p = passing(fractions)
    flat = p.reshape(-1, p.shape[-1])
    out = np.full(len(flat), np.nan)
    for r, row in enumerate(flat):
        row = row / row[0] if row[0] > 0 else row
        # row falls from 1 at the top size; find the first class whose passing ≤ share
        below = np.flatnonzero(row <= share)
        if not len(below):
            continue
        k = int(below[0])
        if k == 0:
            out[r] = math.exp(x[0])
            continue
        p0, p1 = row[k - 1], row[k]
        f = (p0 - share) / (p0 - p1) if p0 > p1 else 0.0
        out[r] = math.exp(x[k - 1] + f * (x[k] - x[k - 1]))
    return out.reshape(p.shape[:-1])


def fraction_below(
    upper_sizes_m: Sequence[float], fractions: np.ndarray, size_m: float
) -> np.ndarray:
    """The mass fraction finer than ``size_m`` [m], one of the classes' upper sizes (the
    fines below a closing screen, say); ``fractions`` (..., n) → (...)."""
    x = np.asarray(upper_sizes_m, float)
    k = np.flatnonzero(np.isclose(x, size_m, rtol=1e-9))
    if not len(k):
        raise ValueError(f"size_m = {size_m} m is not a class's upper size ({x.tolist()})")
    return passing(fractions)[..., int(k[0])]
