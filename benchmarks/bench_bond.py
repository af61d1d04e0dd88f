"""The virtual Bond test's repeatability and how far its work index moves (issue 34).

    python benchmarks/bench_bond.py [--ore examples/ores/generic_tavares.toml]
                                    [--seeds 1,2,3,4] [--workers 2] [--out /tmp/bench_bond]

Runs ``millsim bond`` as a user does, with ``--seeds``, at the defaults (5 s of DEM,
real moduli, shell friction 1.0) and with one change each: the DEM 2.5 s and 10 s,
steel's modulus × 0.1, shell friction 0.3 (steel's own) and 0.6; then evaluates the
defaults' DEM runs again with the capture model's catch probability 0.2 and 1.0, a bed
porosity of 0.3 (``pbm.capture``) and the ore's damage coefficient γ at 1, 2, 3 and 7,
and prints per variant Wi's mean ± sd over the seeds and
each seed's, with the wall time of each ``millsim bond``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

VARIANTS = {
    "defaults": [],
    "dem 2.5 s": ["--duration", "2.5"],
    "dem 10 s": ["--duration", "10"],
    "steel modulus x0.1": ["--softening", "0.1"],
    "shell friction 0.3": ["--shell-friction", "0.3"],
    "shell friction 0.6": ["--shell-friction", "0.6"],
}


def capture_variants(ore: str, dem: Path) -> dict[str, list[float]]:
    """Wi per seed of the defaults' DEM runs under other capture assumptions."""
    import millsim
    from millsim.pbm.batch import BatchGrinding
    from millsim.pbm.bond import (
        FEED_POROSITY,
        FEED_VOLUME_M3,
        MILL_DIAMETER,
        ORE_VOIDS_FILLING,
        bond_classes,
        gaudin_feed,
        locked_cycle,
        mean_ball_diameter,
        work_index,
    )
    from millsim.pbm.capture import capture_rates
    from millsim.sweep.bond import read_ore

    mat, spec = read_ore(ore)
    x = bond_classes(150e-6)
    feed = gaudin_feed(x)
    holdup = FEED_VOLUME_M3 * (1 - FEED_POROSITY) * mat["density"]
    out: dict[str, list[float | None]] = {}
    variants = [
        ("catch 0.2", 0.2, 0.4, spec.gamma),
        ("catch 1.0", 1.0, 0.4, spec.gamma),
        ("bed porosity 0.3", ORE_VOIDS_FILLING, 0.3, spec.gamma),
    ] + [(f"damage gamma {g:g}", ORE_VOIDS_FILLING, 0.4, g) for g in (1.0, 2.0, 3.0, 7.0)]
    runs = [millsim.results.load(c) for c in sorted((dem / "cases").glob("case-*"))]
    share = mean_ball_diameter() / MILL_DIAMETER
    for name, catch, por, gamma in variants:
        law = dataclasses.replace(spec, gamma=gamma)
        out[name] = []
        for k, res in enumerate(runs):
            t0 = float(res.summary["average_from_s"])
            t1 = float(res.collisions["event_time"].max())
            r = capture_rates(
                res.collisions, law, mat["density"], x, holdup, share, catch, por, (t0, t1), k
            )
            lc = locked_cycle(BatchGrinding(x, r.rate_per_s, r.b), feed, holdup * 1e3, 150e-6)
            wi = work_index(150e-6, lc.gbp_g, lc.p80_m, lc.f80_m) if lc.converged else None
            out[name].append(wi)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ore", default="examples/ores/generic_tavares.toml")
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--workers", default="2")
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_bond"))
    a = ap.parse_args()
    table = {}
    for name, extra in VARIANTS.items():
        out = a.out / name.replace(" ", "_")
        cmd = [sys.executable, "-m", "millsim.cli", "bond", a.ore, "--out", str(out)]
        cmd += ["--seeds", a.seeds, "--workers", a.workers, "--quiet", *extra]
        t = time.perf_counter()
        subprocess.run(cmd, check=True)
        r = json.loads((out / "bond.json").read_text())
        table[name] = (r["work_index_per_seed"], time.perf_counter() - t)
    for name, wis in capture_variants(a.ore, a.out / "defaults" / "dem").items():
        table[name] = (wis, float("nan"))
    for name, (wis, wall) in table.items():
        w = np.array([np.inf if v is None else v for v in wis], float)
        print(
            f"{name:22s} Wi {w.mean():6.2f} ± {w.std(ddof=1):5.2f}  per seed "
            f"{np.round(w, 2).tolist()}  wall {wall:6.1f} s"
        )


if __name__ == "__main__":
    main()
