"""Lab mill throughput: wall seconds per simulated second, both integrators.

    python benchmarks/bench_mill.py [--repeats 5] [--seconds 1.0]

examples/lab_mill.toml (D = 0.5 m, 8 lifters, J = 0.3, 157 balls of 20 mm, softened
steel E = 2 GPa, dt = 1.54e-5 s), and the same mill with E = 0.35 GPa so that the
automatic step is dt ≈ 3e-5 s (issue 5's case): settle (cached), run the start-up
ramp, then time ``--seconds`` of rotation; cases and integrators alternate, medians
of ``--repeats``.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import os
import statistics
import time
from pathlib import Path

import millsim

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "lab_mill.toml"


SOFT = 0.35 / 2.0  # the E = 0.35 GPa case: Young's moduli scaled by this (dt ≈ 3e-5 s)


def lab_mill(integrator: str, scale: float = 1.0, pkg=millsim):
    """The example mill with every Young's modulus times ``scale``, past its start-up
    ramp (0.2 s; compiles too); ``pkg`` the package to build it with (``ab_compare.py``
    passes a renamed copy)."""
    scn = pkg.load_scenario(EXAMPLE)
    scn.simulation.integrator = integrator
    scn.materials = [
        dataclasses.replace(m, youngs_modulus=m.youngs_modulus * scale) for m in scn.materials
    ]
    try:
        sim = pkg.Simulation(scn, default_observers=False)
    except TypeError:  # (a baseline from before default_observers: observers=[] was it)
        sim = pkg.Simulation(scn, observers=[])
    sim.advance(round(0.3 / sim.dt))
    return sim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=1.0)
    args = ap.parse_args()
    sims = {}
    for case, scale in (("lab mill, 75 % critical", 1.0), ("same, E = 0.35 GPa", SOFT)):
        for integ in ("velocity-verlet", "newmark-iterative"):
            sims[(case, integ)] = lab_mill(integ, scale)
    print(f"load average {os.getloadavg()[0]:.2f}; {next(iter(sims.values())).n_particles} balls")
    print(
        "\n| case | integrator | dt [s] | wall s per simulated s (median) | min–max | "
        "particle-steps/s | force evals/step |"
    )
    print("|---|---|---|---|---|---|---|")
    times: dict[tuple, list[float]] = {k: [] for k in sims}
    evals: dict[tuple, float] = {}
    for _ in range(args.repeats):
        for k, base in sims.items():
            sim = copy.deepcopy(base)
            n = round(args.seconds / sim.dt)
            e0 = sim.books.stats[0]
            t = time.perf_counter()
            sim.advance(n)
            times[k].append((time.perf_counter() - t) / args.seconds)
            evals[k] = (sim.books.stats[0] - e0) / n
    for k, ts in times.items():
        sim = sims[k]
        med = statistics.median(ts)
        rate = sim.n_particles / sim.dt / med
        print(
            f"| {k[0]} | {k[1]} | {sim.dt:.3g} | {med:.3f} | {min(ts):.3f}–{max(ts):.3f} | "
            f"{rate / 1e6:.2f} M | {evals[k]:.2f} |"
        )
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
