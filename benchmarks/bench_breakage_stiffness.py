"""Breakage results against the artificial contact stiffness (issue 29).

    python benchmarks/bench_breakage_stiffness.py [--seeds 4] [--duration 5] [--workers 2]

Runs ``examples/ore_grinding.toml`` with every Young's modulus at the real value
(×1: steel 200 GPa, limestone 50 GPa), ×0.1 (the example's own) and ×0.01, each with
``--seeds`` seeds, and prints per stiffness the mean ± standard deviation over the
seeds of: breakage events, P80, fines (% of the feed), the energy the ore absorbed
(kWh/t), the shell's work (kWh/t), the growth energy over the shell's work, and the
share of the ore's absorbed energy that came from quasi-static contacts (contacts
whose compression energy exceeds twice their share of ½ m* v_n² at first touch: their
energy comes from a sustained load, not from the impact, and grows as E^(-2/3) when
the modulus is softened).  Every ore contact end is recorded for that last figure
(the per-event gate lifted; the law still decides only above its threshold).  Wall
times are the runs' own (``wall_time_s``), on this machine, one thread each.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE_FACTOR = 0.1  # the example's moduli are the real ones × this


def one(args: tuple[float, int, float]) -> dict:
    factor, seed, duration = args
    from millsim import Scenario, Simulation

    with open(ROOT / "examples" / "ore_grinding.toml", "rb") as fh:
        d = tomllib.load(fh)
    d = copy.deepcopy(d)
    d["simulation"].update(seed=seed, duration=duration, threads=1)
    for m in d["materials"]:
        m["youngs_modulus"] *= factor / EXAMPLE_FACTOR
    sim = Simulation(Scenario.from_dict(d))
    ore = [k for k, m in enumerate(sim.scenario.materials) if m.breakage is not None]
    books = {"all": 0.0, "static": 0.0, "ends": 0, "static_ends": 0}

    def on_end(sim_, ended):
        e, imp = ended["energy_J"], ended["impact_J"]
        static = e > 2.0 * imp
        books["all"] += float(e.sum())
        books["static"] += float(e[static].sum())
        books["ends"] += len(e)
        books["static_ends"] += int(static.sum())

    sim.contact_end_handlers.insert(0, on_end)
    sim.track_event[ore] = 0.0  # every ore contact end comes to Python
    s = sim.run()
    feed = s["ore_feed_mass_kg"]
    return {
        "factor": factor, "seed": seed, "events": s["breakage_events"],
        "p80_mm": 1e3 * s["p80_m"], "fines_pct": 100 * s["fines_mass_kg"] / feed,
        "absorbed_kwh_t": s["ore_absorbed_kWh_per_t"],
        "work_kwh_t": s["specific_energy_kWh_per_t"],
        "growth_share": s["breakage_growth_energy_J"] / s["shell_work_J"],
        "static_share": books["static"] / books["all"] if books["all"] else float("nan"),
        "balance_pct": 100 * s["energy_balance_error"], "wall_s": s["wall_time_s"],
        "dt": s["dt"], "warnings": len(s["warnings"]),
    }  # fmt: skip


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
        print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                       for k, v in r.items()))  # fmt: skip
    keys = ("events", "p80_mm", "fines_pct", "absorbed_kwh_t", "work_kwh_t", "growth_share",
            "static_share", "balance_pct", "wall_s")  # fmt: skip
    print("\n| moduli | dt [s] | " + " | ".join(keys) + " |")
    print("|---|---|" + "---|" * len(keys))
    for f in factors:
        sel = [r for r in rows if r["factor"] == f]
        cells = " | ".join(mean_sd([r[k] for r in sel]) for k in keys)
        print(f"| ×{f:g} | {sel[0]['dt']:.3g} | {cells} |")


def mean_sd(v: list[float]) -> str:
    sd = statistics.stdev(v) if len(v) > 1 else 0.0
    return f"{statistics.mean(v):.3g} ± {sd:.2g}"


if __name__ == "__main__":
    main()
