"""millsim against milldem (PyPI) on the same mills, alternating, medians.

    python -m venv /tmp/mdvenv && /tmp/mdvenv/bin/pip install "milldem[jit]" h5py \\
        matplotlib imageio imageio-ffmpeg && /tmp/mdvenv/bin/pip install --no-deps -e .
    /tmp/mdvenv/bin/python benchmarks/bench_milldem.py [--repeats 5] [--steps 2000]

milldem 0.3.1 needs numpy < 2.3, so it gets a virtual environment of its own (millsim
runs on that numpy too).  Cases: the lab mill (D = 0.5 m, 8 lifters, J = 0.3, 20 mm
balls, 75 % of critical) and the same at D = 2 m.  Each code runs its own model
(milldem: linear or Hertz 2D discs with background damping, first-order Euler;
millsim: examples/lab_mill.toml, velocity Verlet); what is compared is particle-steps
per second at the step each code chooses, and wall seconds per simulated second.
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import time
from pathlib import Path

import milldem

import millsim

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "lab_mill.toml"


def millsim_case(diameter: float) -> millsim.Simulation:
    scn = millsim.load_scenario(EXAMPLE)
    scale = diameter / scn.mill.diameter
    scn.mill.diameter = diameter
    scn.mill.lifters.height *= scale
    scn.mill.lifters.width *= scale
    sim = millsim.Simulation(scn, default_observers=False)
    sim.advance(round(0.25 / sim.dt))  # past the start-up ramp
    return sim


def milldem_case(diameter: float) -> milldem.MillDEM:
    cfg = milldem.MillConfig(
        diameter_m=diameter,
        phi_c=0.75,
        fill=0.30,
        ball_diameter_m=0.02,
        n_lifters=8,
        lifter_height_m=0.03 * diameter / 0.5,
    )
    sim = milldem.MillDEM(cfg)
    for _ in range(50):  # compile and start
        sim.step()
    return sim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--diameters", type=float, nargs="+", default=[0.5, 2.0])
    args = ap.parse_args()
    print(f"milldem {milldem.__version__}, load average {os.getloadavg()[0]:.2f}\n")
    print(
        "| mill D | code | particles | dt [s] | particle-steps/s (median) | min–max | "
        "wall s per simulated s | millsim / milldem |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for d in args.diameters:
        ms, md = millsim_case(d), milldem_case(d)
        rates: dict[str, list[float]] = {"millsim": [], "milldem": []}
        for _ in range(args.repeats):
            sim = copy.deepcopy(ms)
            t = time.perf_counter()
            sim.advance(args.steps)
            rates["millsim"].append(sim.n_particles * args.steps / (time.perf_counter() - t))
            t = time.perf_counter()
            for _ in range(args.steps):
                md.step()
            rates["milldem"].append(md.n * args.steps / (time.perf_counter() - t))
        med = {k: statistics.median(v) for k, v in rates.items()}
        for code, n, dt in (("millsim", ms.n_particles, ms.dt), ("milldem", md.n, md.dt)):
            r = rates[code]
            ratio = f"{med['millsim'] / med['milldem']:.1f}×" if code == "millsim" else ""
            print(
                f"| {d:g} m | {code} | {n} | {dt:.3g} | {med[code] / 1e6:.2f} M | "
                f"{min(r) / 1e6:.2f}–{max(r) / 1e6:.2f} M | {n / dt / med[code]:.2f} | {ratio} |"
            )
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
