"""Newmark-iterative against velocity Verlet: error against cost, and the largest stable dt.

    python benchmarks/integrator_study.py

Prints the Markdown tables of docs/integrators.md.  Uses the small scenes of the
test suite (tests/helpers.py).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from helpers import collide, head_on, mass, overlap_pair, steel  # noqa: E402
from test_conservation import energy_error, gas  # noqa: E402

from millsim.contact.pairs import effective_young  # noqa: E402
from millsim.engine.timestep import hertz_contact_time  # noqa: E402

INTEGRATORS = ["newmark-iterative", "velocity-verlet"]


def evals_per_step(sim) -> float:
    return sim.books.stats[0] / max(sim.state.step, 1)


def impact_table() -> None:
    print("### Head-on impact, e = 0.5 (rebound error) and e = 1 (contact-time error)\n")
    print(
        "| steps per contact | integrator | force evals/step in contact | "
        "restitution error | contact time error |"
    )
    print("|---|---|---|---|---|")
    es = effective_young(steel(), steel())
    tc = hertz_contact_time(mass(7800, 0.01) / 2, 0.005, es, 1.0)
    from helpers import contact_duration

    for spc in (10, 20, 40, 80):
        for integ in INTEGRATORS:
            sim = head_on(e=0.5, integrator=integ, steps_per_contact=spc)
            ev0, st0 = sim.books.stats[0], sim.state.step
            collide(sim, overlap_pair)
            ev = (sim.books.stats[0] - ev0) / (sim.state.step - st0)
            err_e = (sim.state.v[1, 0] - sim.state.v[0, 0]) / 0.5 - 1
            sim = head_on(e=1.0, integrator=integ, steps_per_contact=spc)
            ts, ds = collide(sim, overlap_pair)
            err_t = contact_duration(ts, ds) / tc - 1
            print(f"| {spc} | {integ} | {ev:.2f} | {err_e:+.2%} | {err_t:+.3%} |")
    print()


def energy_table() -> None:
    print("### Energy error, 30 undamped frictionless spheres in a box under gravity, 1 s\n")
    print(
        "| steps per contact | integrator | force evals/step | max abs(ΔE)/E | "
        "force evals per simulated s |"
    )
    print("|---|---|---|---|---|")
    for spc in (10, 20, 40, 80):
        for integ in INTEGRATORS:
            sim = gas(integ, spc)
            worst, _ = energy_error(sim, 1.0)
            ev = evals_per_step(sim)
            print(f"| {spc} | {integ} | {ev:.2f} | {worst:.2e} | {ev / sim.dt:,.0f} |")
    print()


def stability_table() -> None:
    """Largest dt (in units of t_c at 1 m/s) for which the undamped gas keeps its energy."""
    print("### Largest stable step\n")
    print(
        "Undamped gas as above, run 0.3 s with dt = t_c / k (the scenario check that refuses "
        "dt > t_c/10 bypassed); stable = energy error below 5 % and no failure.\n"
    )
    print("| k = t_c/dt | " + " | ".join(INTEGRATORS) + " |")
    print("|---|---|---|")
    for k in (2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0):
        cells = []
        for integ in INTEGRATORS:
            sim = gas(integ, 20)
            sim.settings.dt = sim.settings.shortest.t_c / k
            try:
                err, _ = energy_error(sim, 0.3, samples=30)
                cell = f"{err:.1e}" + ("" if err < 0.05 else " (unstable)")
                if integ == "newmark-iterative":
                    cell += f", {evals_per_step(sim):.1f} evals, {sim.books.stats[2]} unconverged"
            except Exception as exc:  # noqa: BLE001 - report the failure as the result
                cell = "fails: " + str(exc).split(":")[0][:40]
            cells.append(cell)
        print(f"| {k:g} | " + " | ".join(cells) + " |")
    print()


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    impact_table()
    energy_table()
    stability_table()
