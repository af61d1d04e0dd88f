"""Breakage results against the artificial contact stiffness (issue 29).

    python benchmarks/bench_breakage_stiffness.py [--seeds 4] [--duration 5] [--workers 2]

Runs ``examples/ore_grinding.toml`` with every Young's modulus at the real value
(×1: steel 200 GPa, limestone 50 GPa: the example's own), ×0.1 and ×0.01, each with
``--seeds`` seeds, and prints per stiffness the mean ± standard deviation over the
seeds of: breakage events, P80, fines (% of the feed), the energy the ore absorbed
(kWh/t), the shell's work (kWh/t), the growth energy over the shell's work, the
energy balance error, the run's wall time and the share of it spent outside the time
loop on its events (``event_time_s``).

The absorbed energy is then split by its stiffness scaling: impacts store about
½ m* v² whatever the modulus, resting (quasi-static) contacts store 2/5 F δ ∝ E^(-2/3)
under a given load, so absorbed(f) = A + B f^(-2/3) over the factors f (least
squares on the means); B f^(-2/3) / absorbed(f) is the quasi-static share at f.
"""

from __future__ import annotations

import argparse
import statistics
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from millsim.runner import run_simulation

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE_FACTOR = 1.0  # the example's moduli are the real ones × this


def one(args: tuple[float, int, float]) -> dict:
    factor, seed, duration = args
    from millsim import Scenario, Simulation
    from millsim.errors import SimulationError

    with open(ROOT / "examples" / "ore_grinding.toml", "rb") as fh:
        d = tomllib.load(fh)
    d["simulation"].update(seed=seed, duration=duration, threads=1)
    for m in d["materials"]:
        m["youngs_modulus"] *= factor / EXAMPLE_FACTOR
    sim = Simulation(Scenario.from_dict(d))
    try:
        s = run_simulation(sim)
    except SimulationError as exc:  # (an unresolved overlap: reported, not averaged)
        return {"factor": factor, "seed": seed, "failed": str(exc)[:120], "dt": sim.dt}
    feed = s["ore_feed_mass_kg"]
    return {
        "factor": factor,
        "seed": seed,
        "events": s["breakage_events"],
        "p80_mm": 1e3 * s["p80_m"],
        "fines_pct": 100 * s["fines_mass_kg"] / feed,
        "absorbed_kwh_t": s["ore_absorbed_kWh_per_t"],
        "work_kwh_t": s["specific_energy_kWh_per_t"],
        "growth_share": s["breakage_growth_energy_J"] / s["shell_work_J"],
        "balance_pct": 100 * s["energy_balance_error"],
        "wall_s": s["wall_time_s"],
        "events_share": s.get("event_time_s", float("nan")) / s["wall_time_s"],
        "dt": s["dt"],
        "warnings": len(s["warnings"]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--factors", default="1,0.1,0.01")
    a = ap.parse_args()
    factors = [float(f) for f in a.factors.split(",")]
    jobs = [(f, seed, a.duration) for f in factors for seed in range(1, a.seeds + 1)]
    with ProcessPoolExecutor(a.workers) as pool:
        rows = list(pool.map(one, jobs))
    for r in rows:
        print(
            " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items())
        )
    keys = (
        "events",
        "p80_mm",
        "fines_pct",
        "absorbed_kwh_t",
        "work_kwh_t",
        "growth_share",
        "balance_pct",
        "wall_s",
        "events_share",
    )
    print("\n| moduli | dt [s] | " + " | ".join(keys) + " |")
    print("|---|---|" + "---|" * len(keys))
    for f in factors:
        every = [r for r in rows if r["factor"] == f]
        sel = [r for r in every if "failed" not in r]
        cells = " | ".join(mean_sd([r[k] for r in sel]) for k in keys) if sel else "–"
        failed = len(every) - len(sel)
        note = f" ({failed} of {len(every)} runs stopped)" if failed else ""
        print(f"| ×{f:g}{note} | {every[0]['dt']:.3g} | {cells} |")
    quasi_static_split(rows, factors)


def quasi_static_split(rows: list[dict], factors: list[float]) -> None:
    """Fit absorbed(f) = A + B f^(-2/3) to the means and print the quasi-static share."""
    import numpy as np

    fs, ab = [], []
    for f in factors:
        sel = [r["absorbed_kwh_t"] for r in rows if r["factor"] == f and "failed" not in r]
        if sel:
            fs.append(f)
            ab.append(statistics.mean(sel))
    if len(fs) < 2:
        return
    m = np.column_stack([np.ones(len(fs)), np.asarray(fs) ** (-2.0 / 3.0)])
    (a, b), *_ = np.linalg.lstsq(m, np.asarray(ab), rcond=None)
    print(
        f"\nabsorbed = {a:.4g} + {b:.3g} f^(-2/3) kWh/t; quasi-static share: "
        + ", ".join(f"×{f:g} {b * f ** (-2 / 3) / (a + b * f ** (-2 / 3)):.1%}" for f in fs)
    )


def mean_sd(v: list[float]) -> str:
    sd = statistics.stdev(v) if len(v) > 1 else 0.0
    return f"{statistics.mean(v):.3g} ± {sd:.2g}"


if __name__ == "__main__":
    main()
