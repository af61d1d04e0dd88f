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
from scipy import integrate, stats

from millsim.breakage.laws import (
    LAWS,
    fragment_count,
    tavares_damages,
    tavares_strengths,
)
from millsim.io.results import Results
from millsim.pbm.rates import Rates, Window, class_of, fit, rates_record, window
from millsim.scenario.breakage import Breakage
from millsim.scenario.spec import read_breakage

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
    ids, specific energies [J/kg] and sizes [m]) under the law of ``spec``."""
    e_k, size = np.asarray(e_k, float), np.asarray(size, float)
    if spec.model == "vogel-peukert":
        excess = e_k - spec.x_w_min / size
        return np.where(excess > 0.0, -np.expm1(-spec.f_mat * size * np.maximum(excess, 0)), 0.0)
    if spec.model != "tavares":
        raise ValueError(
            f"the {spec.model} law's probability depends on the energy a particle "
            "accumulated over all its contacts, not on one contact's: it has no collision "
            "spectrum (use the events route)"
        )
    rng = np.random.default_rng([seed, STREAM])
    ids, first, inverse = np.unique(pid, return_index=True, return_inverse=True)
    strength = tavares_strengths(spec, size[first], rng, DRAWS)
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
        fresh = tavares_strengths(spec, size[rows], rng, DRAWS)
        strength[p] = np.where(broke, fresh, s * (1.0 - tavares_damages(spec, e / s)))
    return h


def _progeny(spec: Breakage, w: Window, j: int, d: np.ndarray, e: np.ndarray, rng) -> np.ndarray:
    """The mean share of class j's broken parents' mass that goes into each class (the
    sink's entry: the fines), from PROGENIES draws of the law's progeny of parents of
    sizes ``d`` and stresses ``e`` (drawn in proportion to their weight before)."""
    n = len(w.sizes_m)
    moved = np.zeros(n)
    law = LAWS[spec.model]
    for x, ek in zip(d.tolist(), e.tolist(), strict=True):
        frac, forced, _ = law.progeny(spec, x, ek, fragment_count(spec, rng), rng)
        dd = x * np.cbrt(frac)
        fine = forced | (dd < spec.min_size)
        cls = np.where(fine, n - 1, class_of(w.sizes_m, dd))
        np.add.at(moved, cls, frac)
    moved[j] = 0.0  # (what stays in the class has not left it)
    return moved / len(d)


def fit_spectra(
    res: Results, until_s: float | None = None, from_s: float | None = None, seed: int = 0
) -> Rates:
    """The rates and breakage function of the ore of ``res`` from its recorded stresses
    over the window [``from_s``, ``until_s``] [s] (module docstring); ValueError for a
    run that recorded none or whose law has no spectrum."""
    ev = res.breakage
    if "stress_time" not in ev or not len(ev["stress_time"]):
        raise ValueError(
            f"{res.path}: it recorded no stresses: run its ore with "
            "[materials.breakage] record_stresses = true (or breaks = false)"
        )
    w = window(res, until_s, from_s)
    spec = _spec(res, w.material)
    (t0, t1), n = w.span_s, len(w.sizes_m)
    t = np.asarray(ev["stress_time"], float)
    sel = (t > t0) & (t <= t1)
    t = t[sel]
    pid = np.asarray(ev["stress_particle_id"])[sel]
    e_k = np.asarray(ev["stress_energy_J_per_kg"], float)[sel]
    size = np.asarray(ev["stress_size_m"], float)[sel]
    mass = np.asarray(ev["stress_mass_kg"], float)[sel]
    h = hazards(spec, pid, e_k, size, seed)
    cls = class_of(w.sizes_m, size)
    weight = h * mass  # the mass that breaks, expected [kg]
    rng = np.random.default_rng([seed, STREAM, 1])
    b = np.zeros((n, n))
    out = np.zeros(n)  # f_j: the share of a broken parent's mass that leaves class j
    for j in range(n - 1):
        mine = np.flatnonzero((cls == j) & (weight > 0))
        if not len(mine):
            continue
        pick = rng.choice(mine, PROGENIES, p=weight[mine] / weight[mine].sum())
        moved = _progeny(spec, w, j, size[pick], e_k[pick], rng)
        out[j] = moved.sum()
        b[:, j] = moved / out[j] if out[j] > 0 else 0.0
    exposure = w.exposure_kg_s
    broken = np.bincount(cls, weights=weight, minlength=n) * out
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(exposure > 0, broken / exposure, 0.0)
    ci = _block_interval(w, t, cls, weight * out[cls], rate)
    count = np.bincount(cls, weights=(h > 0).astype(float), minlength=n)
    return rates_record(res, w, rate, ci, count, broken, b, "spectra")


def _block_interval(
    w: Window, t: np.ndarray, cls: np.ndarray, broken: np.ndarray, rate: np.ndarray
) -> np.ndarray:
    """Student's 95 % interval (n, 2) of S_i over BLOCKS equal time blocks: each block's
    broken mass over its own exposure."""
    n = len(w.sizes_m)
    t0, t1 = w.span_s
    edges = np.linspace(t0, t1, BLOCKS + 1)
    cum = integrate.cumulative_trapezoid(w.masses_kg, w.times_s, axis=0, initial=0.0)
    at = np.column_stack([np.interp(edges, w.times_s, cum[:, i]) for i in range(n)])
    block_exp = np.diff(at, axis=0)  # (BLOCKS, n)
    blk = np.clip(np.searchsorted(edges, t, side="left") - 1, 0, BLOCKS - 1)
    mass = np.zeros((BLOCKS, n))
    np.add.at(mass, (blk, cls), broken)
    with np.errstate(divide="ignore", invalid="ignore"):
        per = np.where(block_exp > 0, mass / block_exp, np.nan)
    ok = np.isfinite(per).sum(axis=0)
    sd = np.array([np.nanstd(per[:, i], ddof=1) if ok[i] > 1 else 0.0 for i in range(n)])
    half = np.where(
        ok > 1, stats.t.ppf(0.975, np.maximum(ok - 1, 1)) * sd / np.sqrt(np.maximum(ok, 1)), 0.0
    )
    return np.column_stack([np.maximum(rate - half, 0.0), rate + half])


def fit_route(
    res: Results, route: str, until_s: float | None = None, from_s: float | None = None
) -> Rates:
    """``rates.fit`` (``route = "events"``) or ``fit_spectra`` (``"spectra"``)."""
    if route == "events":
        return fit(res, until_s, from_s)
    if route == "spectra":
        return fit_spectra(res, until_s, from_s)
    raise ValueError(f"route {route!r}: one of {', '.join(ROUTES)}")
