"""``millsim bond``: the virtual Bond ball-mill grindability test of an ore (docs/mill.md,
"The virtual Bond test").

For each seed, the Bond mill's 2D slice runs as a case of a sweep (``pbm.bond.
bond_scenario``: the standard ball charge, every ball collision recorded); the ore's
rates by class come from those collisions and its breakage law (``pbm.capture``); the
locked cycles run on the population balance (``pbm.bond.locked_cycle``) and give Gbp,
the product's P80 and the work index.  The seeds' spread is the test's repeatability;
each seed's interval comes from its rates' intervals.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from millsim.breakage.laws import LAWS
from millsim.errors import ScenarioError, SimulationError
from millsim.io.jsonfile import strict, write_json
from millsim.io.outdir import make_out_dir
from millsim.pbm.batch import BatchGrinding
from millsim.pbm.bond import (
    FEED_POROSITY,
    FEED_VOLUME_M3,
    MILL_DIAMETER,
    MILL_RPM,
    ORE_VOIDS_FILLING,
    SHELL_FRICTION,
    bond_classes,
    bond_scenario,
    gaudin_feed,
    locked_cycle,
    mean_ball_diameter,
    work_index,
)
from millsim.pbm.capture import capture_rates
from millsim.pbm.grind import write_csv
from millsim.pbm.rates import MIN_TURNS
from millsim.scenario import Scenario, read_toml
from millsim.scenario.breakage import Breakage

SCREENS = (20e-6, 1.68e-3)  # m: a screen at least a √2 class below half the feed's top
SOFTENING = (0.01, 1.0)  # the factors on steel's modulus the contact law's range allows


def read_ore(path: str | Path) -> tuple[dict, Breakage]:
    """The one breakable material of ``path`` (a scenario, or a file of
    ``[[materials]]`` alone), checked as a scenario's, and its breakage; ScenarioError
    naming what is wrong."""
    data = read_toml(path, "ORE")
    mats = data.get("materials")
    if not isinstance(mats, list):
        raise ScenarioError("materials", mats, f"{path} needs [[materials]], one with a breakage")
    ore = [m for m in mats if isinstance(m, dict) and "breakage" in m]
    if len(ore) != 1:
        raise ScenarioError(
            "materials",
            [m.get("name") for m in ore],
            f"{path} needs exactly one material with a [materials.breakage]",
        )
    test = bond_scenario(duration=0.1)
    test["materials"].append(ore[0])  # (checked as a scenario's material)
    scn = Scenario.from_dict(test)
    spec = scn.materials[-1].breakage
    if LAWS[spec.model].stress is None:
        with_one = " or ".join(k for k, v in LAWS.items() if v.stress is not None)
        raise ScenarioError(
            "materials.breakage.model",
            spec.model,
            f"the virtual Bond test needs a law of one stress: {with_one} (this one's "
            "probability is of the energy a particle accumulated over every contact)",
        )
    return ore[0], spec


def run_bond(
    ore_path: str | Path,
    out: str | Path,
    screen_m: float = 150e-6,
    duration: float = 5.0,
    seeds: list[int] | tuple[int, ...] = (1, 2, 3, 4),
    softening: float = 1.0,
    workers: int | None = None,
    feed_slope: float = 0.5,
    progress: bool = True,
    shell_friction: float = SHELL_FRICTION,
) -> dict[str, Any]:
    """Run the virtual Bond test of the ore of ``ore_path`` into ``out`` (module
    docstring); returns what ``out/bond.json`` holds."""
    import millsim
    from millsim.sweep.runner import case_dir, completed, run_sweep
    from millsim.sweep.spec import expand

    ore, spec = read_ore(ore_path)
    out = Path(out)
    if not (SCREENS[0] <= screen_m <= SCREENS[1]):
        raise ScenarioError(
            "--screen",
            screen_m,
            f"must lie in [{SCREENS[0]:g}, {SCREENS[1]:g}] m (the test's screens: 45-600 µm; "
            "the feed's top is 3.36 mm)",
        )
    if not (SOFTENING[0] <= softening <= SOFTENING[1]):
        raise ScenarioError(
            "--softening",
            softening,
            f"must lie in [{SOFTENING[0]:g}, {SOFTENING[1]:g}] (a factor on steel's modulus: "
            "softer, the balls' impacts press past the contact law's range)",
        )
    sweep = expand(
        {
            "base": bond_scenario(
                duration=duration, softening=softening, shell_friction=shell_friction
            ),
            "seeds": list(seeds),
        },
        Path("."),
    )
    run_sweep(sweep, out / "dem", workers=workers, progress=progress, figures=False)
    sizes = bond_classes(screen_m)
    feed = gaudin_feed(sizes, slope=feed_slope)
    density = float(ore["density"])
    holdup = FEED_VOLUME_M3 * (1.0 - FEED_POROSITY) * density  # kg
    share = mean_ball_diameter() / MILL_DIAMETER
    rows, cycles, rates_rows = [], [], []
    warnings: list[str] = []
    for case in sweep.cases:
        done = completed(out / "dem", case) or {}
        if done.get("status") != "ok":
            raise SimulationError(
                f"the Bond mill's DEM run of seed {case.seed} failed "
                f"({case_dir(out / 'dem', case)}): {done.get('error', 'it did not finish')}"
            )
        res = millsim.results.load(case_dir(out / "dem", case))
        t0 = float(res.summary.get("average_from_s") or 0.0)
        t1 = float(np.max(res.collisions["event_time"]))
        turns = (t1 - t0) * MILL_RPM / 60.0
        if turns < MIN_TURNS and not warnings:
            warnings.append(
                f"the DEM's window ({t1 - t0:.3g} s from {t0:.3g} s) holds {turns:.2g} "
                f"revolutions, under {MIN_TURNS}: the rates are rough and the charge may "
                "still be starting (a longer --duration, 5 s or more)"
            )
        rates = capture_rates(
            res.collisions,
            spec,
            density,
            sizes,
            holdup,
            share,
            ORE_VOIDS_FILLING,
            span_s=(t0, t1),
            seed=case.seed,
        )
        found = {}
        for which, s in (
            ("", rates.rate_per_s),
            ("_low", rates.ci95_per_s[:, 0]),
            ("_high", rates.ci95_per_s[:, 1]),
        ):
            lc = locked_cycle(BatchGrinding(sizes, s, rates.b), feed, holdup * 1e3, screen_m)
            wi = (
                work_index(screen_m, lc.gbp_g, lc.p80_m, lc.f80_m)
                if lc.converged and lc.gbp_g > 0 and math.isfinite(lc.p80_m)
                else math.inf
            )
            found[which] = (lc, wi)
        lc, wi = found[""]
        # (unconverged: what the last cycle's Gbp would give, a sign of how far off)
        last = (
            work_index(screen_m, lc.net_g_per_rev[-1], lc.p80_m, lc.f80_m)
            if lc.net_g_per_rev[-1] > 0 and math.isfinite(lc.p80_m)
            else math.inf
        )
        rows.append(
            {
                "seed": case.seed,
                "work_index_kWh_per_t": wi,
                # (faster rates, a lower index: the interval's ends swap)
                "work_index_low": found["_high"][1],
                "work_index_high": found["_low"][1],
                "work_index_at_last_cycle": last,
                "gbp_g_per_rev": lc.gbp_g,
                "p80_m": lc.p80_m,
                "f80_m": lc.f80_m,
                "cycles": len(lc.revolutions),
                "converged": lc.converged,
                "collisions": rates.collisions,
                "power_W_per_m": float(res.summary.get("power_W_per_m") or math.nan),
            }
        )
        for k, (n_rev, under, g, cl) in enumerate(
            zip(lc.revolutions, lc.undersize_g, lc.net_g_per_rev, lc.circulating_load, strict=True)
        ):
            cycles.append([case.seed, k + 1, n_rev, under, g, cl])
        for x, r, (lo, hi) in zip(sizes, rates.rate_per_min, 60 * rates.ci95_per_s, strict=True):
            rates_rows.append([case.seed, x, r, lo, hi])
    result = _summary(rows, spec, screen_m, duration, softening, feed_slope)
    result["shell_friction"] = shell_friction
    # (one seed's interval from its rates; several seeds: their spread, each seed's
    # interval in bond.csv)
    ends = [rows[0]["work_index_low"], rows[0]["work_index_high"]]
    one = len(rows) == 1 and all(map(math.isfinite, ends))
    result["work_index_interval"] = ends if one else None
    result["warnings"] = warnings
    make_out_dir(out, "--out")
    write_csv(out / "bond.csv", list(rows[0]), [list(r.values()) for r in rows])
    write_csv(
        out / "cycles.csv",
        ["seed", "cycle", "revolutions", "undersize_g", "net_g_per_rev", "circulating_load"],
        cycles,
    )
    write_csv(
        out / "rates.csv",
        ["seed", "size_m", "rate_per_min", "rate_ci95_low_per_min", "rate_ci95_high_per_min"],
        rates_rows,
    )
    write_json(out / "bond.json", result)
    return result


def _summary(rows, spec: Breakage, screen_m, duration, softening, feed_slope) -> dict:
    wi = np.array([r["work_index_kWh_per_t"] for r in rows], float)
    finite = wi[np.isfinite(wi)]
    given = spec.bond_work_index
    mean = float(finite.mean()) if len(finite) == len(wi) else math.inf
    reasons = {
        "work_index_kWh_per_t": "a seed's locked cycles found no steady state: at these "
        "collision energies the ore's law breaks (next to) nothing (see cycles.csv)",
        "work_index_sd": "fewer than two seeds with a work index (give --seeds 1,2,3,4)",
        "ratio_to_given": "no bond_work_index given with the ore"
        if not given
        else "no finite work index",
        "p80_m": "no product",
    }
    return strict(
        {
            "work_index_kWh_per_t": mean,
            "work_index_sd": float(finite.std(ddof=1)) if len(finite) > 1 else math.nan,
            "seeds": [r["seed"] for r in rows],
            "work_index_per_seed": [v if math.isfinite(v) else None for v in wi.tolist()],
            "work_index_at_last_cycle": float(
                np.mean([r["work_index_at_last_cycle"] for r in rows])
            ),
            "gbp_g_per_rev": float(np.mean([r["gbp_g_per_rev"] for r in rows])),
            "p80_m": float(np.mean([r["p80_m"] for r in rows])),
            "f80_m": rows[0]["f80_m"],
            "screen_m": screen_m,
            "given_work_index_kWh_per_t": given,
            "ratio_to_given": mean / given if given and math.isfinite(mean) else math.nan,
            "dem_duration_s": duration,
            "softening": softening,
            "feed_slope": feed_slope,
            "catch": ORE_VOIDS_FILLING,
            "bed_porosity": FEED_POROSITY,
        },
        reasons,
    )
