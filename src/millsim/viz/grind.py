"""Figures of ``millsim grind``: the size distribution over time, the rates with their
intervals and Austin's curve, the top class on a log scale (with the run's own)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from millsim.pbm.batch import SQRT2, passing  # noqa: E402
from millsim.pbm.rates import Rates  # noqa: E402
from millsim.viz.plot import _mm_ticks, _save  # noqa: E402


def grind_figures(
    rates: Rates, curve: dict, out: str | Path, measured: dict | None = None
) -> list[Path]:
    """``grind_psd.png`` (cumulative passing at six times), ``grind_rates.png`` (S_i per
    minute with 95 % intervals, Austin's fit), ``grind_top_class.png`` (ln m_1 against
    time: a line for first order; ``measured`` (time_s, top) the run's own) in ``out``."""
    out = Path(out)
    sizes_mm = rates.sizes_m * 1e3
    paths = []
    fig, ax = plt.subplots(figsize=(6, 4))
    t = curve["time_s"]
    for k in np.unique(np.linspace(0, len(t) - 1, 6).round().astype(int)):
        ax.semilogx(
            sizes_mm,
            passing(curve["fractions"][k]),
            "o-",
            ms=3,
            label=f"{t[k] / 60.0:.3g} min",
        )
    ax.set_xlabel("size [mm]")
    ax.set_ylabel("cumulative mass passing")
    ax.set_ylim(0, 1.02)
    _mm_ticks(ax)
    ax.legend(fontsize=8)
    ax.set_title("population balance from the DEM's rates")
    paths.append(_save(fig, out / "grind_psd.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    mid = sizes_mm[:-1] / np.sqrt(SQRT2)
    r, ci = rates.rate_per_min[:-1], rates.ci95_per_min[:-1]
    has = rates.events[:-1] > 0
    ax.errorbar(
        mid[has],
        r[has],
        yerr=[r[has] - ci[has, 0], ci[has, 1] - r[has]],
        fmt="o",
        capsize=3,
        label="measured (95 %)",
    )
    if (~has).any():
        ax.plot(mid[~has], ci[~has, 1], "v", color="grey", label="no event: upper bound")
    if rates.austin is not None:
        xs = np.geomspace(mid.min(), mid.max(), 100)
        ax.plot(xs, 60.0 * rates.austin_rate(xs * 1e-3), "-", label="Austin's fit")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("size [mm]")
    ax.set_ylabel("specific breakage rate [1/min]")
    _mm_ticks(ax)
    ax.legend(fontsize=8)
    paths.append(_save(fig, out / "grind_rates.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    top = curve["fractions"][:, 0]
    ax.semilogy(t / 60.0, np.maximum(top / top[0], 1e-12), "-", label="population balance")
    if measured is not None and len(measured["time_s"]):
        m = np.asarray(measured["top"])
        ax.semilogy(
            np.asarray(measured["time_s"]) / 60.0,
            np.maximum(m / m[0], 1e-12),
            "o",
            ms=3,
            label="DEM run",
        )
    ax.set_xlabel("time [min]")
    ax.set_ylabel(f"top class ({sizes_mm[1]:.3g}-{sizes_mm[0]:.3g} mm) / its start")
    ax.legend(fontsize=8)
    paths.append(_save(fig, out / "grind_top_class.png"))
    return paths
