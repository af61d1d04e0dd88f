"""Rates from the ball charge's collisions and the ore's law (the capture model of the
virtual Bond test, docs/model.md §7).

Where the ore is far finer than the balls (the Bond test: 3.36 mm down to 38 µm among
15–44 mm balls), it cannot be resolved as particles beside them.  Each recorded
collision (``mill.collisions``: normal impact energy E [J] and effective radius R*
[m]) then stresses a bed of ore caught between the two surfaces, after Datta &
Rajamani (2002) and the UFRJ model (Tavares & de Carvalho 2009):

* the bed a collision catches is a single layer of particles of one size x, drawn
  from the ore by mass, in the zone where the gap between the surfaces is below x:
  gap r²/(2R*) ≤ x, an area 2π R* x, so the caught mass is
  m_c(x) = 2π R* x² (1 − ε) ρ (ε the bed's porosity);
* a collision catches ore at all with the probability ``catch`` (the ore fills that
  share of the voids of the ball bed: the test's ore-to-voids ratio);
* the caught particles take the collision's energy, a specific energy e = E / m_c,
  and break with the law's probability P(e, x), into the law's progeny: Vogel &
  Peukert's per stress; Tavares's with the damage of the captures before, the share
  of captures that break in the steady state of particles caught again and again
  (each broken one renewed by a fresh one of its class).

The rate of class i of a mill of ore hold-up H in a slice as deep as a fraction
``slice_share`` of the mill's length:
S_i = catch Σ_c m_c(x_i) P(E_c / m_c(x_i), x_i) / (T H slice_share), T the window.
Its 95 % interval: Student's over time blocks (``spectra.BLOCKS``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from millsim.breakage.laws import LAWS
from millsim.pbm.spectra import BLOCKS, PROGENIES, STREAM, _progeny, hazards
from millsim.scenario.breakage import Breakage
from millsim.stats import over_replicas

SIZE_DRAWS = 8  # sizes drawn per class (log-uniform between its edges) per collision
REPLAYED, CAPTURES = 128, 200  # tavares: particles replayed per class, captures each


def law_probability(spec: Breakage, e: np.ndarray, x: np.ndarray) -> np.ndarray:
    """P of one stress of specific energy ``e`` [J/kg] on a particle of size ``x`` [m]
    that has taken none before, by the law's ``stress`` (``breakage.laws.Law``); a law
    without one (the exponential law, which accumulates) is refused."""
    law = LAWS[spec.model]
    if law.stress is None:
        with_one = ", ".join(k for k, v in LAWS.items() if v.stress is not None)
        raise ValueError(
            f"the {spec.model} law's probability depends on the energy a particle "
            f"accumulated, not on one stress: it has no capture rates (use {with_one})"
        )
    return law.stress(spec, e, x)


def _renewal_probability(
    spec: Breakage, e: np.ndarray, m_c: np.ndarray, x: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Tavares with damage: the share of captures that break, in steady state, of
    REPLAYED particles of the class each caught CAPTURES times, the captures' specific
    energies drawn from ``e`` in proportion to the mass ``m_c`` they catch (a particle is
    more often in a larger bed) and replayed with damage and renewal
    (``spectra.hazards``), the first half of each sequence left out (the fresh feed's
    transient); as an array shaped like ``e`` (each capture's expected probability
    equal, the class's mean)."""
    w = (m_c / m_c.sum()).ravel()
    pick = rng.choice(w.size, REPLAYED * CAPTURES, p=w)
    pid = np.repeat(np.arange(REPLAYED), CAPTURES)
    size = np.repeat(x.ravel()[rng.choice(w.size, REPLAYED)], CAPTURES)
    h = hazards(spec, pid, e.ravel()[pick], size, int(rng.integers(1 << 31)))
    steady = h.reshape(REPLAYED, CAPTURES)[:, CAPTURES // 2 :].mean()
    return np.full(e.shape, steady)


@dataclasses.dataclass
class CaptureRates:
    """Rates by class from collisions (SI; per minute alongside)."""

    sizes_m: np.ndarray  # upper sizes, the last the sink
    rate_per_s: np.ndarray
    ci95_per_s: np.ndarray  # (n, 2)
    b: np.ndarray  # (n, n)
    collisions: int  # in the window
    span_s: tuple[float, float]
    catch: float
    porosity: float

    @property
    def rate_per_min(self) -> np.ndarray:
        return 60.0 * self.rate_per_s


def capture_rates(
    collisions: dict[str, np.ndarray],
    spec: Breakage,
    density: float,
    sizes_m: np.ndarray,
    holdup_kg: float,
    slice_share: float,
    catch: float,
    porosity: float = 0.4,
    span_s: tuple[float, float] | None = None,
    seed: int = 0,
) -> CaptureRates:
    """The rates and breakage function of classes ``sizes_m`` (module docstring) from
    ``collisions`` (``Results.collisions``: event_time, event_impact_J, event_r_star_m)
    in ``span_s`` [s] (default: all of them)."""
    t = np.asarray(collisions["event_time"], float)
    t0, t1 = span_s if span_s is not None else (float(t.min()), float(t.max()))
    sel = (t > t0) & (t <= t1)
    t, energy = t[sel], np.asarray(collisions["event_impact_J"], float)[sel]
    r_star = np.asarray(collisions["event_r_star_m"], float)[sel]
    sizes = np.asarray(sizes_m, float)
    n = len(sizes)
    span = t1 - t0
    spec = dataclasses.replace(spec, min_size=float(sizes[-1]))  # (fines: the sink)
    rng = np.random.default_rng([seed, STREAM, 2])
    rate, ci, b = np.zeros(n), np.zeros((n, 2)), np.zeros((n, n))
    scale = catch / (span * holdup_kg * slice_share)
    edges = np.linspace(t0, t1, BLOCKS + 1)
    blk = np.clip(np.searchsorted(edges, t, side="left") - 1, 0, BLOCKS - 1)
    for j in range(n - 1):
        x = np.exp(rng.uniform(math.log(sizes[j + 1]), math.log(sizes[j]), (len(t), SIZE_DRAWS)))
        m_c = 2.0 * math.pi * r_star[:, None] * x**2 * (1.0 - porosity) * density
        e = energy[:, None] / m_c
        if LAWS[spec.model].replay is not None:  # (damage: sequences of captures)
            broken = m_c * _renewal_probability(spec, e, m_c, x, rng)
        else:
            broken = m_c * law_probability(spec, e, x)  # [kg] per collision and draw
        per = broken.mean(axis=1)
        if per.sum() <= 0:
            continue
        flat = broken.ravel()
        pick = rng.choice(len(flat), PROGENIES, p=flat / flat.sum())
        moved = _progeny(spec, sizes, j, x.ravel()[pick], e.ravel()[pick], rng)
        f_out = moved.sum()
        if f_out <= 0:
            continue
        b[:, j] = moved / f_out
        rate[j] = scale * float(per.sum()) * f_out
        blocks = np.bincount(blk, weights=per, minlength=BLOCKS) * f_out * scale * BLOCKS
        half = over_replicas(blocks).ci95
        ci[j] = (max(rate[j] - half, 0.0), rate[j] + half)
    return CaptureRates(sizes, rate, ci, b, int(len(t)), (t0, t1), catch, porosity)
