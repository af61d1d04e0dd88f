"""Rates from collision spectra (the mechanistic route, docs/model.md §7): the stresses
the ore took in a run, without counting its breakage events.

A run whose ore records its stresses (``[materials.breakage] record_stresses``, the
default with ``breaks = false``) holds every ended contact the breakage law decides
on: its time, particle, specific energy e_k [J/kg] and size.  Each stress is given its
breakage probability h_k by the material's law:

* ``vogel-peukert``: h = 1 − exp(−f_mat x (e_k − x W_min / x)), independent of the
  particle's history;
* ``tavares``: the particle's stresses are replayed in order for ``draws`` fracture
  energies drawn from its distribution, each weakened by the impacts below it
  (Tavares 2009); h_k is the share of the draws that break at stress k, and a draw
  that breaks starts again with a fresh strength (a particle of the class renewed, as
  the population balance's first-order rate assumes);
* ``exponential`` depends on the energy a particle accumulated over every contact,
  not on a contact's own: it has no spectrum and is refused.

S_i = Σ_k h_k m_k f_i / ∫ m_i dt over the stresses of class i's particles, f_i the
share of a broken parent's mass that leaves its class, and b_ij where it goes: both
from the law's own progeny (``breakage.laws.LAWS``), drawn for the stresses in
proportion to h_k m_k.  The 95 % interval of S_i is Student's over ``blocks`` equal
time blocks of the window (the stresses of a block are correlated; blocks much longer
than a collision are not).
"""

from __future__ import annotations

import numpy as np
from scipy import integrate

from millsim.breakage.laws import LAWS, fragment_count
from millsim.io.results import Results
from millsim.pbm.rates import Rates, Window, class_of, fit, rates_record, window
from millsim.scenario.breakage import Breakage
from millsim.scenario.spec import read_breakage
from millsim.stats import over_replicas

ROUTES = ("events", "spectra")
DRAWS = 64  # fracture energies replayed per particle (tavares)
PROGENIES = 400  # progenies drawn per class for f_i and b_ij
BLOCKS = 10  # time blocks of the interval
STREAM = 0x5BEC  # the replay's and the progenies' random stream


def _spec(res: Results, name: str) -> Breakage:
    mat = next(m for m in res.scenario["materials"] if m["name"] == name)
    return read_breakage(mat["breakage"], f"materials[{name}].breakage")


def hazards(spec: Breakage, pid: np.ndarray, e_k: np.ndarray, size: np.ndarray, seed: int = 0):
    """The breakage probability h_k of each stress (arrays in time order: the particles'
    ids, specific energies [J/kg] and sizes [m]) under the law of ``spec``: its
    ``replay`` where its history matters (tavares, DRAWS strengths a particle), else its
    probability of one ``stress`` (``breakage.laws.Law``)."""
    law = LAWS[spec.model]
    if law.replay is not None:
        return law.replay(spec, pid, e_k, size, np.random.default_rng([seed, STREAM]), DRAWS)
    if law.stress is not None:
        return law.stress(spec, e_k, size)
    raise ValueError(
        f"the {spec.model} law's probability depends on the energy a particle "
        "accumulated over all its contacts, not on one contact's: it has no collision "
        "spectrum (use the events route)"
    )


def _progeny(spec: Breakage, sizes: np.ndarray, j: int, d: np.ndarray, e: np.ndarray, rng):
    """The mean share of class j's broken parents' mass that goes into each class of
    ``sizes`` (the sink's entry: the fines), from draws of the law's progeny of parents
    of sizes ``d`` [m] broken by stresses ``e`` [J/kg]."""
    n = len(sizes)
    moved = np.zeros(n)
    law = LAWS[spec.model]
    for x, ek in zip(d.tolist(), e.tolist(), strict=True):
        frac, forced, _ = law.progeny(spec, x, ek, fragment_count(spec, rng), rng)
        dd = x * np.cbrt(frac)
        fine = forced | (dd < spec.min_size)
        cls = np.where(fine, n - 1, class_of(sizes, dd))
        np.add.at(moved, cls, frac)
    moved[j] = 0.0  # (what stays in the class has not left it)
    return moved / len(d)


def _stresses(res: Results, w: Window) -> dict[str, np.ndarray]:
    """The run's recorded stresses in the window's (t0, t1]."""
    ev = res.breakage
    if "stress_time" not in ev or not len(ev["stress_time"]):
        raise ValueError(
            f"{res.path}: it recorded no stresses: run its ore with "
            "[materials.breakage] record_stresses = true (or breaks = false)"
        )
    t0, t1 = w.span_s
    t = np.asarray(ev["stress_time"], float)
    sel = (t > t0) & (t <= t1)
    return {
        "t": t[sel],
        "pid": np.asarray(ev["stress_particle_id"])[sel],
        "e": np.asarray(ev["stress_energy_J_per_kg"], float)[sel],
        "size": np.asarray(ev["stress_size_m"], float)[sel],
        "mass": np.asarray(ev["stress_mass_kg"], float)[sel],
    }


def _spectra_rates(
    res: Results, w: Window, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(S, its interval, stresses counted, broken mass, b) by class of ``w``, each class
    from its own particles' stresses and exposure, the law's hazards and progeny."""
    spec = _spec(res, w.material)
    sizes, n = w.sizes_m, len(w.sizes_m)
    st = _stresses(res, w)
    cls = class_of(sizes, st["size"])
    exposure = w.exposure_kg_s
    rate, broken, count = np.zeros(n), np.zeros(n), np.zeros(n)
    ci, b = np.zeros((n, 2)), np.zeros((n, n))
    rng = np.random.default_rng([seed, STREAM, 1])
    for j in range(n - 1):
        mine = np.flatnonzero(cls == j)
        if not len(mine) or exposure[j] <= 0:
            continue
        size = st["size"][mine]
        h = hazards(spec, st["pid"][mine], st["e"][mine], size, seed)
        weight = h * st["mass"][mine]  # the mass that breaks, expected [kg]
        count[j] = float((h > 0).sum())
        if weight.sum() <= 0:
            continue
        pick = rng.choice(len(mine), PROGENIES, p=weight / weight.sum())
        moved = _progeny(spec, sizes, j, size[pick], st["e"][mine][pick], rng)
        f_out = moved.sum()
        if f_out <= 0:
            continue
        b[:, j] = moved / f_out
        broken[j] = float(weight.sum()) * f_out
        rate[j] = broken[j] / exposure[j]
        ci[j] = _block_interval(w, j, st["t"][mine], weight * f_out, rate[j])
    return rate, ci, count, broken, b


def fit_spectra(
    res: Results, until_s: float | None = None, from_s: float | None = None, seed: int = 0
) -> Rates:
    """The rates and breakage function of the ore of ``res`` from its recorded stresses
    over the window [``from_s``, ``until_s``] [s], each class from its own (module
    docstring); ValueError for a run that recorded none or whose law has no spectrum."""
    w = window(res, until_s, from_s)
    rate, ci, count, broken, b = _spectra_rates(res, w, seed)
    return rates_record(res, w, rate, ci, count, broken, b, "spectra")


def _block_interval(w: Window, src: int, t: np.ndarray, broken: np.ndarray, rate: float):
    """Student's 95 % interval of a rate over BLOCKS equal time blocks of the window:
    each block's broken mass over class ``src``'s exposure in it."""
    t0, t1 = w.span_s
    edges = np.linspace(t0, t1, BLOCKS + 1)
    cum = integrate.cumulative_trapezoid(w.masses_kg[:, src], w.times_s, initial=0.0)
    block_exp = np.diff(np.interp(edges, w.times_s, cum))
    blk = np.clip(np.searchsorted(edges, t, side="left") - 1, 0, BLOCKS - 1)
    mass = np.bincount(blk, weights=broken, minlength=BLOCKS)
    per = mass[block_exp > 0] / block_exp[block_exp > 0]
    if len(per) < 2:
        return rate, rate
    half = over_replicas(per).ci95
    return max(rate - half, 0.0), rate + half


def fit_route(
    res: Results, route: str, until_s: float | None = None, from_s: float | None = None
) -> Rates:
    """``rates.fit`` (``route = "events"``) or ``fit_spectra`` (``"spectra"``)."""
    if route == "events":
        return fit(res, until_s, from_s)
    if route == "spectra":
        return fit_spectra(res, until_s, from_s)
    raise ValueError(f"route {route!r}: one of {', '.join(ROUTES)}")
