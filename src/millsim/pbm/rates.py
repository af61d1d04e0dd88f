"""Breakage rates and the breakage function measured from a breakage run's events
(docs/model.md §7): what a few seconds of DEM give a population balance.

    rates = fit(millsim.results.load("results/ore"), until_s=5.0)
    rates.rate_per_min, rates.ci95_per_min, rates.b, rates.austin

Per size class i of the ore (√2 classes from its largest size down, the last the
sink below the breakage's ``min_size``): the mass that breakage takes out of class i
in the window (each event's parent, less its daughters that stay in the class), over
the class's exposure ∫ m_i dt [kg s] (from the frames, trapezoids), is S_i [1/s].  Its
95 % interval is the Poisson (Garwood) interval of the events' count, scaled by the
mass an event takes out.  b_ij is where that mass went: each daughter by its size, the
fines into the sink.  The energy-normalised rate S_i^E = S_i H / P [t/kWh]
(Herbst & Fuerstenau 1980; H the ore's mass, P the mill's power, both of the slice)
and, where at least five classes had events, Austin's S_i = a x^α / (1 + (x/μ)^Λ)
fitted to them.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy import integrate, optimize, stats

from millsim.io.results import Results
from millsim.pbm.batch import SQRT2, sqrt2_classes

MIN_AUSTIN_CLASSES = 5  # Austin's law has four parameters: more classes than that
MIN_TURNS = 3  # revolutions of a mill's fitting window below which the rates are rough


@dataclass
class Rates:
    """A breakage run's rates by size class (SI units; per minute alongside)."""

    sizes_m: np.ndarray  # (n,) upper sizes, coarsest first, the last the sink
    rate_per_s: np.ndarray  # (n,) S_i (the sink's 0)
    ci95_per_s: np.ndarray  # (n, 2) the 95 % interval of S_i
    events: np.ndarray  # (n,) events: breakage events that took mass out of class i;
    # spectra: the recorded stresses of class i with a breakage probability above 0
    exposure_kg_s: np.ndarray  # (n,) ∫ m_i dt over the window
    broken_kg: np.ndarray  # (n,) mass taken out of class i
    b: np.ndarray  # (n, n) b_ij, i > j: where class j's broken mass went
    rate_t_per_kwh: np.ndarray  # (n,) S_i^E = S_i H / P
    feed: np.ndarray  # (n,) the ore's mass fractions at the window's start
    span_s: tuple[float, float]  # the window [s]
    material: str
    density: float  # the ore's [kg/m³]
    min_size_m: float  # the breakage's: smaller daughters are fines
    power_W: float
    holdup_kg: float
    austin: dict | None = None  # a [1/s], alpha, mu [m], lam; None: too few classes
    route: str = "events"  # how S_i was measured: "events" or "spectra"
    warnings: list[str] = field(default_factory=list)  # what the user should know of the fit

    @property
    def rate_per_min(self) -> np.ndarray:
        return 60.0 * self.rate_per_s

    @property
    def ci95_per_min(self) -> np.ndarray:
        return 60.0 * self.ci95_per_s

    def austin_rate(self, x: np.ndarray) -> np.ndarray:
        """Austin's S(x) [1/s] at sizes ``x`` [m] (NaN without a fit)."""
        x = np.asarray(x, float)
        if self.austin is None:
            return np.full(x.shape, np.nan)
        a = self.austin
        return a["a"] * x ** a["alpha"] / (1.0 + (x / a["mu"]) ** a["lam"])


def _ore(res: Results) -> tuple[str, float, float]:
    """(name, density [kg/m³], min_size [m]) of the run's breakable material (one)."""
    mats = [m for m in res.scenario.get("materials", []) if m.get("breakage")]
    if len(mats) != 1:
        raise ValueError(
            f"{res.path}: a run with one breakable material is needed, it has {len(mats)}"
        )
    m = mats[0]
    return m["name"], float(m["density"]), float(m["breakage"].get("min_size", 0.002))


def size_classes(top_m: float, min_size_m: float) -> np.ndarray:
    """√2 classes from ``top_m`` (a hair above the largest size) down to min_size, the
    sink's upper size (what breaks below min_size leaves the run as fines: the sink
    holds everything below it); the class above the sink is the narrower where
    min_size is not on the series."""
    # the sink is class k, the first with top / √2^k ≤ min_size (to 1e-6 of a class)
    k = max(1, math.ceil(math.log(top_m / min_size_m) / math.log(SQRT2) - 1e-6))
    sizes = sqrt2_classes(top_m, k + 1)
    sizes[-1] = min(min_size_m, 0.999 * sizes[-2])
    return sizes


def class_of(sizes_m: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The class index of each size ``d`` [m] (class i: sizes_m[i+1] ≤ d < sizes_m[i];
    the sink below its upper size)."""
    n = len(sizes_m)
    k = np.searchsorted(-sizes_m, -np.asarray(d, float), side="right") - 1
    return np.clip(k, 0, n - 1)


def _class_masses(res: Results, sizes, name, rho, t0, t1):
    """Times [s] and (frames, n) masses [kg] by class of the ore in the frames in
    [t0, t1], the fines booked so far in the sink."""
    ev = res.breakage
    ev_t = np.asarray(ev.get("time", []), float)
    fines = np.asarray(ev.get("fines_kg", []), float)
    times, masses = [], []
    window = (res.frames.times >= t0 - 1e-12) & (res.frames.times <= t1 + 1e-12)
    for k in np.flatnonzero(window).tolist():  # (only the window's frames are read)
        fr = res.frames[k]
        mass, _ = fr.mass_and_damage({name: rho})
        ore = fr.materials == name
        d = np.cbrt(6.0 * mass[ore] / (math.pi * rho))
        # (float: with no ore left bincount gives integers, and the fines would round off)
        m = np.bincount(class_of(sizes, d), weights=mass[ore], minlength=len(sizes)).astype(float)
        m[-1] += float(fines[ev_t <= fr.time].sum())
        times.append(fr.time)
        masses.append(m)
    if len(times) < 2:
        raise ValueError(
            f"{res.path}: {len(times)} frame(s) in [{t0:g}, {t1:g}] s: at least two are "
            "needed (a longer window or more frames, output.frame_interval)"
        )
    return np.asarray(times), np.asarray(masses)


def _poisson_ci(count: np.ndarray) -> np.ndarray:
    """Garwood's exact 95 % interval (n, 2) of Poisson counts."""
    lo = np.where(count > 0, stats.chi2.ppf(0.025, 2 * count) / 2.0, 0.0)
    hi = stats.chi2.ppf(0.975, 2 * count + 2) / 2.0
    return np.column_stack([lo, hi])


def _austin(sizes, rate, ci, events) -> dict | None:
    """Austin's law fitted to the classes with events, in log rate, each weighted by its
    interval; None with fewer than MIN_AUSTIN_CLASSES such classes or no convergence."""
    ok = events > 0
    if ok.sum() < MIN_AUSTIN_CLASSES:
        return None
    # the class's representative size: the geometric mean of its edges
    x = sizes[ok] / math.sqrt(SQRT2)
    y = np.log(rate[ok])
    sigma = np.maximum(np.log(ci[ok, 1]) - np.log(np.maximum(ci[ok, 0], 1e-300)), 1e-6) / 3.92

    def model(xx, log_a, alpha, log_mu, lam):
        return log_a + alpha * np.log(xx) - np.log1p((xx / np.exp(log_mu)) ** lam)

    p0 = (float(y.max() - np.log(x[np.argmax(y)])), 1.0, float(np.log(np.median(x))), 2.5)
    try:
        with warnings.catch_warnings():  # (its covariance is not used)
            warnings.simplefilter("ignore", optimize.OptimizeWarning)
            p, _ = optimize.curve_fit(
                model,
                x,
                y,
                p0=p0,
                sigma=sigma,
                bounds=(
                    [-np.inf, 0.0, np.log(x.min() / 100), 0.5],
                    [np.inf, 3.0, np.log(x.max() * 100), 8.0],
                ),
                maxfev=20000,
            )
    except (RuntimeError, ValueError):
        return None
    return {
        "a": float(np.exp(p[0])),
        "alpha": float(p[1]),
        "mu": float(np.exp(p[2])),
        "lam": float(p[3]),
    }


@dataclass(frozen=True)
class Window:
    """A run's ore over a fitting window: its material, the √2 classes from its largest
    particle at the window's start, and the frames' class masses (``_class_masses``)."""

    material: str
    density: float
    min_size_m: float
    sizes_m: np.ndarray
    times_s: np.ndarray
    masses_kg: np.ndarray
    span_s: tuple[float, float]

    @cached_property
    def exposure_kg_s(self) -> np.ndarray:
        """∫ m_i dt over the window [kg s] (trapezoids between the frames)."""
        return integrate.trapezoid(self.masses_kg, self.times_s, axis=0)


def window(
    res: Results,
    until_s: float | None = None,
    from_s: float | None = None,
    sizes: np.ndarray | None = None,
) -> Window:
    """The ore of ``res`` from ``from_s`` (default: a mill's ``average_from_s``, the
    start of its steady window, else the first frame) to ``until_s`` (default: the
    last) [s] by the classes ``sizes`` (default: √2 classes from its largest particle
    at ``from_s`` down to its min_size); ValueError with fewer than two frames."""
    name, rho, min_size = _ore(res)
    frames_t = np.asarray(res.frames.times, float)
    t_last = float(frames_t[-1]) if len(frames_t) else 0.0
    if from_s is None:  # (a mill's steady window: its start-up breaks at other rates)
        steady = res.summary.get("average_from_s")
        t_first = float(frames_t[0]) if len(frames_t) else 0.0
        from_s = max(t_first, float(steady)) if steady is not None else t_first
    t0 = float(from_s)
    t1 = t_last if until_s is None else min(float(until_s), t_last)
    first = res.frames[min(int(np.searchsorted(frames_t, t0 - 1e-12)), len(frames_t) - 1)]
    mass0, _ = first.mass_and_damage({name: rho})
    ore0 = first.materials == name
    if not ore0.any():
        raise ValueError(f"{res.path}: no {name} particles at {first.time:g} s")
    if sizes is None:
        top = float(np.cbrt(6.0 * mass0[ore0].max() / (math.pi * rho))) * (1.0 + 1e-9)
        sizes = size_classes(top, min_size)
    times, masses = _class_masses(res, sizes, name, rho, t0, t1)
    return Window(name, rho, min_size, sizes, times, masses, (t0, t1))


def _fit_warnings(res: Results, w: Window, ci: np.ndarray, count: np.ndarray, route: str):
    """What a user should know before trusting a fit: a mill's window of under
    ``MIN_TURNS`` revolutions, and classes that held ore but had no event (their rate
    is 0 in the prediction, though their interval's upper end is not)."""
    out = []
    t0, t1 = w.span_s
    rpm = res.summary.get("rpm")
    if rpm:
        turns = (t1 - t0) * float(rpm) / 60.0
        if turns < MIN_TURNS:
            out.append(
                f"the fitting window ({t1 - t0:.3g} s from {t0:.3g} s) holds {turns:.2g} "
                f"revolutions of the mill, under {MIN_TURNS}: the rates are rough "
                "(a longer run or window)"
            )
    held = w.exposure_kg_s[:-1] > 0
    none = np.flatnonzero(held & (np.asarray(count)[:-1] == 0))
    if len(none):
        what = "breakage event" if route == "events" else "stress that could break a particle"
        classes = ", ".join(
            f"{w.sizes_m[i] * 1e3:.3g} mm (up to {60.0 * ci[i, 1]:.2g} /min)" for i in none
        )
        out.append(
            f"{len(none)} class(es) held ore but had no {what} in the window, so the "
            f"prediction grinds them at a rate of 0 (the 95 % upper bounds in brackets): "
            f"{classes}"
        )
    return out


def rates_record(
    res: Results,
    w: Window,
    rate: np.ndarray,
    ci: np.ndarray,
    count: np.ndarray,
    broken: np.ndarray,
    b: np.ndarray,
    route: str,
) -> Rates:
    """The ``Rates`` of window ``w`` with its measured S_i [1/s], their intervals, counts,
    broken masses and b_ij: the sink's rate set to 0, S_i^E from the run's power and the
    ore's hold-up, Austin's fit where enough classes have events."""
    rate, ci = rate.copy(), ci.copy()
    rate[-1] = 0.0
    ci[-1] = 0.0
    power = float(res.summary.get("power_W") or math.nan)
    holdup = float(w.masses_kg[0].sum())
    rate_e = (
        rate * 3600.0 * holdup / power
        if power and math.isfinite(power) and power > 0
        else np.full(len(rate), np.nan)
    )
    return Rates(
        warnings=_fit_warnings(res, w, ci, count, route),
        sizes_m=w.sizes_m,
        rate_per_s=rate,
        ci95_per_s=ci,
        events=np.asarray(count).astype(np.int64),
        exposure_kg_s=w.exposure_kg_s,
        broken_kg=broken,
        b=b,
        rate_t_per_kwh=rate_e,
        feed=w.masses_kg[0] / w.masses_kg[0].sum(),
        span_s=w.span_s,
        material=w.material,
        density=w.density,
        min_size_m=w.min_size_m,
        power_W=power,
        holdup_kg=holdup,
        austin=_austin(w.sizes_m, rate, ci, count),
        route=route,
    )


def fit(res: Results, until_s: float | None = None, from_s: float | None = None) -> Rates:
    """The rates, breakage function and energy-normalised rates of the breakage run
    ``res`` (``millsim.results.load``) over the window from ``from_s`` to ``until_s``
    [s] (``window``'s defaults: a mill's steady window), from its breakage events.
    A run without breakage, without daughter masses (written before they were recorded)
    or with fewer than two frames in the window raises ValueError."""
    ev = res.breakage
    if "daughter_mass_kg" not in ev:
        raise ValueError(
            f"{res.path}: its /breakage has no daughter_mass_kg (written by an older "
            "millsim): rerun it"
        )
    w = window(res, until_s, from_s)
    mat = next(m for m in res.scenario["materials"] if m["name"] == w.material)
    if not mat["breakage"].get("breaks", True):
        raise ValueError(
            f"{res.path}: its ore does not break (breaks = false): its rates come from "
            "its stresses (the spectra route)"
        )
    sizes, rho = w.sizes_m, w.density
    (t0, t1), n = w.span_s, len(sizes)
    exposure = w.exposure_kg_s
    # the events in (t0, t1]: parent class, the mass out of it and where it went
    ev_t = np.asarray(ev["time"], float)
    sel = np.flatnonzero((ev_t > t0) & (ev_t <= t1))
    start = np.asarray(ev["daughter_start"], np.int64)
    dmass = np.asarray(ev["daughter_mass_kg"], float)
    parent_d = np.asarray(ev["parent_diameter_m"], float)
    fines = np.asarray(ev["fines_kg"], float)
    count = np.zeros(n)
    broken = np.zeros(n)
    moved = np.zeros((n, n))  # moved[i, j]: kg from class j into class i
    for k in sel.tolist():
        j = int(class_of(sizes, parent_d[k : k + 1])[0])
        if j == n - 1:
            continue  # (a parent already in the sink: the population balance's sink)
        md = dmass[start[k] : start[k + 1]]
        dd = np.cbrt(6.0 * md / (math.pi * rho))
        cls = class_of(sizes, dd)
        out = md[cls != j]
        if not len(out) and fines[k] <= 0:
            continue  # (all its daughters stayed in its class: nothing left it)
        count[j] += 1
        broken[j] += float(out.sum()) + float(fines[k])
        np.add.at(moved[:, j], cls[cls != j], out)
        moved[n - 1, j] += float(fines[k])
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(exposure > 0, broken / exposure, 0.0)
        per_event = np.where(count > 0, broken / np.maximum(count, 1), 0.0)
        b = np.where(broken[None, :] > 0, moved / np.maximum(broken[None, :], 1e-300), 0.0)
    # an event of a class without any takes out about a particle at its mid size
    typical = math.pi / 6.0 * rho * (sizes / math.sqrt(SQRT2)) ** 3
    per_event = np.where(count > 0, per_event, typical)
    ci = (
        _poisson_ci(count)
        * np.where(exposure > 0, per_event / np.maximum(exposure, 1e-300), 0.0)[:, None]
    )
    return rates_record(res, w, rate, ci, count, broken, b, "events")


def class_history(res: Results, rates: Rates) -> tuple[np.ndarray, np.ndarray]:
    """The run's own ore by the classes of ``rates``: the frames' times [s] from the
    window's start to the run's end, and (frames, n) masses [kg] (fines in the sink)."""
    t_end = float(np.max(res.frames.times))
    return _class_masses(res, rates.sizes_m, rates.material, rates.density, rates.span_s[0], t_end)
