"""The breakage laws: the probability that a contact breaks a particle, and the
daughters it breaks into (docs/model.md §6).  Plain NumPy, called at events."""

from __future__ import annotations

import numpy as np

from millsim.breakage.spec import Breakage


def probability(spec: Breakage, energy: np.ndarray) -> np.ndarray:
    """P = 1 − exp(−S (E − E_min)) for E > E_min, else 0 (Vogel & Peukert 2003);
    ``energy`` E in the spec's unit (J/kg or J)."""
    excess = np.maximum(np.asarray(energy, float) - spec.min_energy, 0.0)
    return -np.expm1(-spec.selection * excess)


def fragment_count(spec: Breakage, rng: np.random.Generator) -> int:
    """A normal draw (mean, sd) rounded and clipped to [fragments_min, fragments_max]."""
    n = round(rng.normal(spec.fragments_mean, spec.fragments_sd)) if spec.fragments_sd > 0 \
        else round(spec.fragments_mean)  # fmt: skip
    return int(min(max(n, spec.fragments_min), spec.fragments_max))


def count_distribution(spec: Breakage) -> np.ndarray:
    """The probabilities of 0 … fragments_max daughters that ``fragment_count`` draws
    from (a normal rounded to the nearest integer, the tails piled on the ends)."""
    from math import erf, sqrt

    def cdf(x: float) -> float:
        if spec.fragments_sd == 0:
            return 1.0 if x >= spec.fragments_mean else 0.0
        return 0.5 * (1.0 + erf((x - spec.fragments_mean) / (spec.fragments_sd * sqrt(2.0))))

    p = np.zeros(spec.fragments_max + 1)
    for k in range(spec.fragments_min, spec.fragments_max + 1):
        lo = -np.inf if k == spec.fragments_min else k - 0.5
        hi = np.inf if k == spec.fragments_max else k + 0.5
        p[k] = (cdf(hi) if np.isfinite(hi) else 1.0) - (cdf(lo) if np.isfinite(lo) else 0.0)
    return p


def volume_fractions(spec: Breakage, n: int, rng: np.random.Generator) -> np.ndarray:
    """The daughters' shares of the parent's volume (add up to 1): ``equal`` 1/n each;
    ``random`` uniform on the simplex (Dirichlet(1, …, 1)), largest first."""
    if spec.split == "equal":
        return np.full(n, 1.0 / n)
    f = rng.dirichlet(np.ones(n))
    return np.sort(f)[::-1]
