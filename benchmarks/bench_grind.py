"""Grinding over minutes: the population balance against a direct DEM run (issue 34).

    python benchmarks/bench_grind.py [--fit 5] [--direct 60] [--seed 1] [--minutes 10]
                                     [--f-mat 3] [--out /tmp/bench_grind]

``examples/small_ore_mill.toml`` with its ore ten times harder (``--f-mat 3``: its P80
stays above the balance's sink over a minute) runs ``--fit``
seconds, timed as a user runs it (``millsim run``), then ``millsim grind`` fits its
rates and predicts ``--minutes`` minutes, timed too; the same seed runs ``--direct``
seconds, and the prediction at that time is set beside what the direct run measured
(P80 and fines, on the same size classes).  The ratio of the wall times is the
speed-up at the direct run's length; at ``--minutes`` the direct run is extrapolated
from its wall time per simulated second.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def run(seed: int, duration: float, out: Path, f_mat: float) -> float:
    """``millsim run`` of the small mill for ``duration`` s into ``out`` with the ore's
    ``f_mat``; its wall time."""
    with open(ROOT / "examples" / "small_ore_mill.toml", "rb") as fh:
        d = tomllib.load(fh)
    d["simulation"].update(seed=seed, duration=duration)
    d["materials"][1]["breakage"]["f_mat"] = f_mat
    import tomli_w

    scn = out.with_suffix(".toml")
    scn.write_text(tomli_w.dumps(d))
    shutil.rmtree(out, ignore_errors=True)
    t = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "millsim.cli", "run", str(scn), "--out", str(out), "--quiet"],
        check=True,
    )
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fit", type=float, default=5.0)
    ap.add_argument("--direct", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--minutes", type=float, default=10.0)
    # (a tenth of the example's: the ore's P80 stays above the sink over the direct run)
    ap.add_argument("--f-mat", type=float, default=3.0)
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_grind"))
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    import millsim
    from millsim.pbm.batch import size_passing
    from millsim.pbm.grind import predict
    from millsim.pbm.rates import fit, window

    wall_fit = run(a.seed, a.fit, a.out / "fit", a.f_mat)
    grind = a.out / "grind"
    shutil.rmtree(grind, ignore_errors=True)
    t = time.perf_counter()
    cmd = [sys.executable, "-m", "millsim.cli", "grind", str(a.out / "fit")]
    cmd += ["--minutes", str(a.minutes), "--out", str(grind)]
    subprocess.run(cmd, check=True)
    wall_grind = time.perf_counter() - t
    wall_direct = run(a.seed, a.direct, a.out / "direct", a.f_mat)
    rates = fit(millsim.results.load(a.out / "fit"))
    direct = millsim.results.load(a.out / "direct")
    w = window(direct, from_s=rates.span_s[0], sizes=rates.sizes_m)
    out = {"fit_s": a.fit, "direct_s": a.direct, "seed": a.seed, "f_mat": a.f_mat}
    # (the direct run's masses by class include the fines, booked in the sink; a P80 in
    # the sink is below its upper size: null)
    for t_s in np.linspace(a.fit, a.direct, 12):
        k = int(np.argmin(np.abs(w.times_s - t_s)))
        m = w.masses_kg[k] / w.masses_kg[k].sum()
        c = predict(rates, np.array([w.times_s[k] - rates.span_s[0]]))
        p80 = [float(c["p80_m"][0]), float(size_passing(rates.sizes_m, m, 0.8))]
        out[f"at_{w.times_s[k]:.3g}_s"] = {
            "p80_mm_predicted": p80[0] * 1e3 if np.isfinite(p80[0]) else None,
            "p80_mm_direct": p80[1] * 1e3 if np.isfinite(p80[1]) else None,
            "fines_predicted": float(c["fines"][0]),
            "fines_direct": float(m[-1]),
        }
    per_s = wall_direct / a.direct
    out.update(
        wall_fit_run_s=wall_fit,
        wall_grind_s=wall_grind,
        wall_direct_run_s=wall_direct,
        speedup_at_direct=wall_direct / (wall_fit + wall_grind),
        direct_wall_for_minutes_h=per_s * 60.0 * a.minutes / 3600.0,
        speedup_at_minutes=per_s * 60.0 * a.minutes / (wall_fit + wall_grind),
    )
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
