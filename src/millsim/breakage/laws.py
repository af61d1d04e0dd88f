"""The breakage laws: the probability that a contact breaks a particle, and the
daughters it breaks into (docs/model.md §6).  Plain NumPy, called at events.

Each law is one row of ``LAWS`` (its decision, its progeny, its gate), named as the
scenario's ``model`` (``scenario.breakage.MODEL_KEYS``, its keys)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from millsim.scenario.breakage import Breakage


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


def tavares_strengths(
    spec: Breakage, d: np.ndarray, rng: np.random.Generator, draws: int
) -> np.ndarray:
    """``tavares_strength`` for many particles at once: (len(d), draws) fracture
    energies [J/kg] of particles of sizes ``d`` [m] (the replay of ``pbm.spectra``)."""
    e50 = tavares_e50(spec, np.asarray(d, float))[:, None]
    e_max = spec.e_max_ratio * e50
    star = e50 * np.exp(spec.sigma * rng.standard_normal((len(e50), draws)))
    return star * e_max / (e_max + star)


def _damage_gap(d, ratio, g):
    """D − [2γ/(2γ − 5D + 5) · e_k/e_m]^{2γ/5}: the damage equation whose root
    ``tavares_damage`` and ``tavares_damages`` bisect (floats or arrays)."""
    return d - (2.0 * g / (2.0 * g + 5.0 - 5.0 * d) * ratio) ** (2.0 * g / 5.0)


def tavares_damages(spec: Breakage, ratio: np.ndarray) -> np.ndarray:
    """``tavares_damage`` of arrays of e_k/e_m at once (the same bisection, elementwise;
    the scalar one stays scalar: it runs at every ended contact of a tavares run)."""
    g = spec.gamma
    r = np.clip(np.asarray(ratio, float), 0.0, 1.0)
    lo, hi = np.zeros_like(r), np.ones_like(r)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        below = _damage_gap(mid, r, g) < 0.0
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return np.minimum(0.5 * (lo + hi), 1.0 - 1e-12)


def tavares_damage(spec: Breakage, e_k: float, e_m: float) -> float:
    """D in [0, 1) of an impact of specific energy e_k below the strength e_m: the root of
    D = [2γ/(2γ − 5D + 5) · e_k/e_m]^{2γ/5} (Tavares & King 2002; Tavares 2009), by
    bisection: D − right side is ≤ 0 at D = 0 and ≥ 0 at D = 1 (e_k ≤ e_m), and changes
    sign once in between (checked on a grid of γ in (0, 20], e_k/e_m in (0, 1)).  At
    γ = 5, impacts of a tenth of the fracture energy break the particle at the 113th
    (a twentieth: the 450th), not the 10th that summing their energies gives."""
    g = spec.gamma
    ratio = min(max(e_k / e_m, 0.0), 1.0)
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _damage_gap(mid, ratio, g) < 0.0:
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


# ------------------------------------------------------------------ one stress, arrays
def vogel_peukert_probabilities(spec: Breakage, e: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``vogel_peukert_probability`` of arrays of stresses ``e`` [J/kg] on sizes ``x`` [m]."""
    e, x = np.broadcast_arrays(np.asarray(e, float), np.asarray(x, float))
    excess = e - spec.x_w_min / x
    return np.where(excess > 0, -np.expm1(-spec.f_mat * x * np.maximum(excess, 0.0)), 0.0)


def tavares_probabilities(spec: Breakage, e: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``tavares_probability`` of arrays: a fresh particle of size ``x`` [m] broken by
    one stress of ``e`` [J/kg] (no damage before)."""
    from scipy import special

    e, x = np.broadcast_arrays(np.asarray(e, float), np.asarray(x, float))
    e50 = tavares_e50(spec, x)
    e_max = spec.e_max_ratio * e50
    with np.errstate(divide="ignore", invalid="ignore"):
        star = e_max * e / (e_max - e)
        p = 0.5 * (1.0 + special.erf(np.log(star / e50) / (math.sqrt(2.0) * spec.sigma)))
    return np.where(e >= e_max, 1.0, np.where(e <= 0, 0.0, p))


def tavares_replay(
    spec: Breakage,
    pid: np.ndarray,
    e_k: np.ndarray,
    size: np.ndarray,
    rng: np.random.Generator,
    draws: int = 64,
) -> np.ndarray:
    """The breakage probability of each of a set of stresses (time order; particle ids
    ``pid``, specific energies ``e_k`` [J/kg], sizes [m]) with the damage of the ones
    before: each particle's stresses replayed for ``draws`` fracture energies, each
    weakened by those below it (``tavares_damages``), a draw that breaks starting again
    with a fresh strength; the share of the draws that break at each stress."""
    e_k, size = np.asarray(e_k, float), np.asarray(size, float)
    ids, first, inverse = np.unique(pid, return_index=True, return_inverse=True)
    strength = tavares_strengths(spec, size[first], rng, draws)
    # the stresses by round: round r holds every particle's r-th stress, so that a
    # round's particles are replayed together and each in its own order
    order = np.argsort(inverse, kind="stable")
    counts = np.bincount(inverse, minlength=len(ids))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.empty(len(pid), np.int64)
    rank[order] = np.arange(len(pid)) - np.repeat(starts, counts)
    h = np.zeros(len(pid))
    for r in range(int(counts.max()) if len(counts) else 0):
        rows = np.flatnonzero(rank == r)
        p = inverse[rows]
        s = strength[p]
        e = e_k[rows, None]
        broke = e >= s
        h[rows] = broke.mean(axis=1)
        fresh = tavares_strengths(spec, size[rows], rng, draws)
        strength[p] = np.where(broke, fresh, s * (1.0 - tavares_damages(spec, e / s)))
    return h


# ------------------------------------------------------------------ the registry
class Stress(NamedTuple):
    """One ended contact of a breakable particle as a law reads it: the contact's
    specific energy ``e_k`` [J/kg] (the particle's share of its compression energy over
    its mass), the particle's ``size`` (diameter by mass) [m], its accumulated
    ``damage`` [J], ``mass`` [kg] and ``strength`` (tavares: its fracture energy
    [J/kg], 0 until drawn)."""

    e_k: float
    size: float
    damage: float
    mass: float
    strength: float


def _decide_exponential(spec: Breakage, st: Stress, rng: np.random.Generator) -> tuple[bool, float]:
    e = st.damage / st.mass if spec.energy == "specific" else st.damage
    p = float(probability(spec, e))
    return p > 0.0 and rng.random() < p, st.strength


def _decide_vogel_peukert(
    spec: Breakage, st: Stress, rng: np.random.Generator
) -> tuple[bool, float]:
    p = vogel_peukert_probability(spec, st.size, st.e_k)
    return p > 0.0 and rng.random() < p, st.strength


def _decide_tavares(spec: Breakage, st: Stress, rng: np.random.Generator) -> tuple[bool, float]:
    strength = st.strength if st.strength > 0.0 else tavares_strength(spec, st.size, rng)
    if st.e_k >= strength:
        return True, strength
    return False, strength * (1.0 - tavares_damage(spec, st.e_k, strength))


def _split(
    spec: Breakage, d: float, e_k: float, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, float]:
    fractions = volume_fractions(spec, n, rng)
    return fractions, np.zeros(len(fractions), bool), math.nan


def _t10_progeny(
    spec: Breakage, d: float, e_k: float, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, float]:
    t10 = tavares_t10(spec, e_k, tavares_e50(spec, d))
    fines, fractions = tavares_fractions(spec, d, t10, n, rng)
    forced = np.concatenate([np.zeros(len(fractions), bool), [True]])
    return np.concatenate([fractions, [fines]]), forced, t10


@dataclass(frozen=True)
class Law:
    """A breakage law's row of ``LAWS`` (docs/adding_a_model.md).

    ``decide(spec, stress, rng) -> (breaks, strength)``: whether the ended contact
    ``stress`` breaks the particle, and its strength after it (kept in
    ``State.strength``); ``progeny(spec, d, e_k, n, rng) -> (fractions, fines, t10)``:
    the volume fractions of the pieces of a parent of diameter d [m] broken by a
    contact of e_k [J/kg] into n daughters (adding up to 1; those marked in ``fines``
    become fines whatever their size) and the progeny's t10 (NaN if the law has none);
    ``gate(spec) -> (min_energy, min_share)``: below an accumulated energy (in the
    spec's unit) or a share of the contact below min_share × mass / size [J m/kg] the
    law never breaks, so the time loop need not stop (``engine.events``).

    For the rates from stresses and collisions (``pbm.spectra``, ``pbm.capture``):
    ``stress(spec, e, x)``, arrays, the probability that one stress of e [J/kg] breaks
    a fresh particle of size x [m] (None: the law has none, its probability being of
    what a particle accumulated); ``replay(spec, pid, e, x, rng)``, where the history
    matters (damage), the probability of each stress of a sequence of several
    particles'."""

    decide: Callable[[Breakage, Stress, np.random.Generator], tuple[bool, float]]
    progeny: Callable[..., tuple[np.ndarray, np.ndarray, float]]
    gate: Callable[[Breakage], tuple[float, float]]
    stress: Callable[[Breakage, np.ndarray, np.ndarray], np.ndarray] | None = None
    replay: Callable[..., np.ndarray] | None = None


LAWS: dict[str, Law] = {
    "exponential": Law(_decide_exponential, _split, lambda spec: (spec.min_energy, 0.0)),
    "vogel-peukert": Law(
        _decide_vogel_peukert,
        _split,
        lambda spec: (0.0, spec.x_w_min),
        stress=vogel_peukert_probabilities,
    ),
    "tavares": Law(
        _decide_tavares,
        _t10_progeny,
        lambda spec: (0.0, 0.0),
        stress=tavares_probabilities,
        replay=tavares_replay,
    ),
}
