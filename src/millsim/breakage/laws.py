"""The breakage laws: the probability that a contact breaks a particle, and the
daughters it breaks into (docs/model.md §6).  Plain NumPy, called at events."""

from __future__ import annotations

import math

import numpy as np

from millsim.breakage.spec import Breakage


def probability(spec: Breakage, energy: np.ndarray) -> np.ndarray:
    """P = 1 − exp(−S (E − E_min)) for E > E_min, else 0 (Vogel & Peukert 2003);
    ``energy`` E in the spec's unit (J/kg or J)."""
    excess = np.maximum(np.asarray(energy, float) - spec.min_energy, 0.0)
    return -np.expm1(-spec.selection * excess)


def vogel_peukert_probability(spec: Breakage, x: float, w: float) -> float:
    """P = 1 − exp(−f_mat x (W − x W_min / x)) for W > x W_min / x, else 0: one stressing
    event of specific energy ``w`` W [J/kg] of a particle of size ``x`` [m] (Vogel &
    Peukert 2003, Powder Technol. 129, 101–110; f_mat [kg/(J m)], x W_min [J m/kg])."""
    excess = w - spec.x_w_min / x
    return -math.expm1(-spec.f_mat * x * excess) if excess > 0.0 else 0.0


def bond_energy(work_index: float, f80: float, p80: float) -> float:
    """Bond's law, W = 10 Wi (1/√P80 − 1/√F80) [kWh/t], ``work_index`` Wi [kWh/t],
    ``f80``, ``p80`` [m] (taken in µm, as the law is written; Bond 1952)."""
    return 10.0 * work_index * (1.0 / math.sqrt(p80 * 1e6) - 1.0 / math.sqrt(f80 * 1e6))


def fragment_count(spec: Breakage, rng: np.random.Generator) -> int:
    """A normal draw (mean, sd) rounded and clipped to [fragments_min, fragments_max]."""
    n = (
        round(rng.normal(spec.fragments_mean, spec.fragments_sd))
        if spec.fragments_sd > 0
        else round(spec.fragments_mean)
    )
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


# ------------------------------------------------------------------ Tavares
def tavares_e50(spec: Breakage, d: float) -> float:
    """Median specific fracture energy E50(d) = E∞ (1 + (d0/d)^φ) [J/kg] of size d [m]
    (Tavares & King 1998)."""
    return spec.e_inf * (1.0 + (spec.d0 / d) ** spec.phi)


def tavares_probability(spec: Breakage, d: float, energy: float) -> float:
    """P(E_m ≤ E): the upper-truncated log-normal of the fracture energy,
    ½ [1 + erf((ln E* − ln E50)/(√2 σ))], E* = E_max E/(E_max − E), 1 from E_max."""
    from math import erf, log, sqrt

    e50 = tavares_e50(spec, d)
    e_max = spec.e_max_ratio * e50
    if energy >= e_max:
        return 1.0
    if energy <= 0.0:
        return 0.0
    star = e_max * energy / (e_max - energy)
    return 0.5 * (1.0 + erf((log(star) - log(e50)) / (sqrt(2.0) * spec.sigma)))


def tavares_strength(spec: Breakage, d: float, rng: np.random.Generator) -> float:
    """A particle's specific fracture energy E_m [J/kg], drawn: E* = E50 exp(σ z),
    E = E* E_max/(E_max + E*) (the inverse of E* = E_max E/(E_max − E))."""
    e50 = tavares_e50(spec, d)
    e_max = spec.e_max_ratio * e50
    star = e50 * float(np.exp(spec.sigma * rng.standard_normal()))
    return star * e_max / (e_max + star)


def tavares_damage(spec: Breakage, e_k: float, e_m: float) -> float:
    """D in [0, 1) of an impact of specific energy e_k below the strength e_m: the root of
    D = [2γ/(5 − 2γ + 5D) · e_k/e_m]^{2γ/5} (Tavares 2009), by bisection: the right
    side falls with D, from ≥ 0 at D = 0 to < 1 at D = 1 (γ < 2.5), so the root is one."""
    g = spec.gamma
    ratio = min(max(e_k / e_m, 0.0), 1.0)
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if mid - (2.0 * g / (5.0 - 2.0 * g + 5.0 * mid) * ratio) ** (2.0 * g / 5.0) < 0.0:
            lo = mid
        else:
            hi = mid
    return min(0.5 * (lo + hi), 1.0 - 1e-12)


def tavares_t10(spec: Breakage, e_k: float, e50: float) -> float:
    """t10 = A (1 − exp(−b′ E_k/E50)): the progeny's mass fraction passing a tenth of the
    parent's size."""
    return spec.t10_a * -float(np.expm1(-spec.t10_b * e_k / e50))


def tavares_fractions(
    spec: Breakage, d: float, t10: float, n: int, rng: np.random.Generator
) -> tuple[float, np.ndarray]:
    """The progeny of a parent of size d [m]: mass passing size x P(x) = (x/d)^α with
    α = log(t10)/log(1/10) (a Gaudin–Schuhmann family through t10).  Returns (the mass
    fraction below ``min_size``, which becomes fines; the volume fractions of ``n``
    daughters above it, sizes drawn from the family above min_size by mass, adding up
    to the rest)."""
    t10 = min(max(t10, 1e-12), 1.0 - 1e-12)
    alpha = np.log(t10) / np.log(0.1)
    fines = min((spec.min_size / d) ** alpha, 1.0) if spec.min_size < d else 1.0
    if fines >= 1.0:
        return 1.0, np.zeros(0)
    u = rng.uniform(fines, 1.0, n)
    x = d * u ** (1.0 / alpha)
    w = x**3
    return fines, (1.0 - fines) * w / w.sum()
