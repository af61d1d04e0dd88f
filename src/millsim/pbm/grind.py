"""Grinding over minutes from seconds of DEM: a breakage run's rates (``rates.fit``)
carried by the batch grinding equation (``batch.BatchGrinding``), and the tables
``millsim grind`` writes (docs/mill.md, "Grinding over minutes")."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from millsim.pbm.batch import BatchGrinding, fraction_below, size_passing
from millsim.pbm.rates import Rates


def grinding(rates: Rates) -> BatchGrinding:
    """The batch grinding equation of the measured rates and breakage function."""
    return BatchGrinding(rates.sizes_m, rates.rate_per_s, rates.b)


def predict(rates: Rates, times_s: np.ndarray, feed: np.ndarray | None = None) -> dict:
    """The grinding curve at ``times_s`` [s] from ``feed`` (default: the run's ore at the
    window's start): time, P80, P50 [m], the fines fraction (the sink: below the
    breakage's min_size) and the mass fractions by class [len(times), n]."""
    g = grinding(rates)
    t = np.asarray(times_s, float)
    m = g.mass_fractions(rates.feed if feed is None else feed, t)
    return {
        "time_s": t,
        "p80_m": size_passing(g.sizes, m, 0.8),
        "p50_m": size_passing(g.sizes, m, 0.5),
        "fines": fraction_below(g.sizes, m, g.sizes[-1]),
        "fractions": m,
    }


def write_csv(path: Path, header: list[str], rows) -> None:
    """``rows`` under ``header`` into ``path``, whole or not at all (a rename)."""
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    tmp.replace(path)


def write_tables(rates: Rates, curve: dict, out: Path) -> list[Path]:
    """``grind.csv`` (time_s, time_min, p80_m, p50_m, fines, the mass fraction of each
    class by its upper size), ``rates.csv`` (size_m, rate_per_min, its 95 % interval,
    events, rate_t_per_kWh, Austin's rate) and ``breakage_function.csv`` (b_ij: a row
    per class i, a column per parent class j) into ``out``."""
    sizes = rates.sizes_m
    names = [f"m_{x * 1e3:.4g}mm" for x in sizes]
    paths = [out / "grind.csv", out / "rates.csv", out / "breakage_function.csv"]
    write_csv(
        paths[0],
        ["time_s", "time_min", "p80_m", "p50_m", "fines", *names],
        (
            [t, t / 60.0, p80, p50, f, *row]
            for t, p80, p50, f, row in zip(
                curve["time_s"],
                curve["p80_m"],
                curve["p50_m"],
                curve["fines"],
                curve["fractions"],
                strict=True,
            )
        ),
    )
    rpm, ci = rates.rate_per_min, rates.ci95_per_min
    austin = 60.0 * rates.austin_rate(sizes / np.sqrt(np.sqrt(2.0)))
    write_csv(
        paths[1],
        [
            "size_m",
            "rate_per_min",
            "rate_ci95_low_per_min",
            "rate_ci95_high_per_min",
            "events",
            "rate_t_per_kWh",
            "austin_rate_per_min",
        ],
        (
            [x, r, lo, hi, int(e), re, a]
            for x, r, (lo, hi), e, re, a in zip(
                sizes, rpm, ci, rates.events, rates.rate_t_per_kwh, austin, strict=True
            )
        ),
    )
    write_csv(
        paths[2],
        ["size_m", *[f"from_{x * 1e3:.4g}mm" for x in sizes]],
        ([x, *row] for x, row in zip(sizes, rates.b, strict=True)),
    )
    return paths
