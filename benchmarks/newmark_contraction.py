"""Where newmark's force evaluations go: its fixed-point iteration replayed step by step.

    python benchmarks/newmark_contraction.py [--n 10000] [--steps 40]

From a state of the run (the settled bed of bench_engine.py, N particles, or the lab
mill after its start-up), each of ``--steps`` steps is first replayed in Python with
the compiled force evaluation (``forces.compute_forces``) and the iteration of
``integrators._predict`` / ``_correct`` written out: the guess a⁽⁰⁾ = a_n + b_n dt,
x⁽ᵏ⁾ = x_n + v_n dt + dt² (a_n/3 + a⁽ᵏ⁾/6), v⁽ᵏ⁾ = v_n + dt (a_n + a⁽ᵏ⁾)/2, the forces
there, the error e_i = |F_i/m_i − a_i⁽ᵏ⁾| (+ r |Δα|) against the particle's tolerance
atol + rtol max(|a|, g, Σ|F_c|/m), and the relaxed update; then the compiled loop
takes the step itself.  Prints, per iteration k, the median and the 90th percentile
over the steps of max_i e_i/tol_i and of the share of particles still above their
tolerance, and the contraction max e after k+1 / max e after k.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

KMAX = 8


def replay(sim, iters: int = KMAX) -> list[tuple[float, float]]:
    """(max e/tol, share above tol) after each of ``iters`` evaluations of one step."""
    from millsim.contact.forces import N_CACHE_PAIR, N_CACHE_WALL, compute_forces

    s, dt = sim.state, sim.dt
    st = sim.scenario.simulation
    n = sim.n_particles
    g = s.a + dt * s.b
    ga = s.al + dt * s.bb
    h3, h6 = dt * dt / 3.0, dt * dt / 6.0
    gmag = float(np.hypot(*sim.model.gravity))
    pstat = np.zeros((n, 2))
    out = []
    for _ in range(iters):
        dx = dt * s.v + h3 * s.a + h6 * g
        xp, vp = s.x + dx, s.v + 0.5 * dt * (s.a + g)
        dth = dt * s.w + h3 * s.al + h6 * ga
        wp = s.w + 0.5 * dt * (s.al + ga)
        pstat[:] = 0.0
        compute_forces(
            sim.time + dt,
            sim.time,
            *sim.force_args(xp, vp, wp, dx, dth, pstat),
            np.ones(n, np.bool_),
            False,
            np.empty((0, N_CACHE_PAIR)),
            np.empty((0, N_CACHE_WALL)),
        )
        a_new = sim.outputs.force / s.mass[:, None]
        al_new = sim.outputs.torque / s.inertia
        err = np.hypot(*(a_new - g).T) + np.abs(al_new - ga) * s.radius
        scale = np.maximum(np.maximum(np.hypot(*a_new.T), gmag), pstat[:, 1] / s.mass)
        tol = st.atol + st.rtol * (scale + np.abs(al_new) * s.radius)
        ratio = err / tol
        out.append((float(ratio.max()), float(np.mean(ratio > 1.0))))
        relax = 1.0 / (1.0 + pstat[:, 0] / s.mass)
        g = g + (a_new - g) * relax[:, None]
        ga = ga + (al_new - ga) * relax
    return out


def scene(kind: str, n: int):
    from millsim import Scenario, Simulation

    if kind == "bed":
        from bench_engine import packing, settled_bed

        sim = packing(n, "newmark-iterative")
        z = np.load(settled_bed(n))
        sim.state.x[:], sim.state.v[:], sim.state.w[:] = z["x"], z["v"], z["w"]
        return sim, f"settled bed, N = {n}"
    with open(ROOT / "examples" / "lab_mill.toml", "rb") as fh:
        d = tomllib.load(fh)
    d["simulation"]["integrator"] = "newmark-iterative"
    sim = Simulation(Scenario.from_dict(d))
    sim.advance(round(0.5 / sim.dt))  # past the start-up ramp: the charge in motion
    return sim, "lab mill at 75 % of critical (157 balls), from t = 0.5 s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--steps", type=int, default=40)
    args = ap.parse_args()
    from millsim.engine import integrators as integ

    for kind in ("bed", "mill"):
        sim, what = scene(kind, args.n)
        sim.advance(200)  # (newmark's own warm start: b from its own steps)
        e0 = int(sim.books.stats[integ.S_EVALS])
        runs = []
        for _ in range(args.steps):
            runs.append(replay(sim))
            sim.advance(1)
        evals = (int(sim.books.stats[integ.S_EVALS]) - e0) / args.steps
        print(
            f"\n{what}: {args.steps} steps, dt = {sim.dt:.3g} s, the compiled loop took "
            f"{evals:.2f} evaluations a step (rtol {sim.scenario.simulation.rtol:g})\n"
        )
        print(
            "| evaluation k | max e/tol (median, 90 %) | share above tol (median, 90 %) | "
            "contraction (median) |"
        )
        print("|---|---|---|---|")
        for k in range(KMAX):
            r = [run[k][0] for run in runs]
            f = [run[k][1] for run in runs]
            c = [run[k][0] / run[k - 1][0] for run in runs if k and run[k - 1][0] > 0]
            q = lambda v: sorted(v)[min(len(v) - 1, math.ceil(0.9 * len(v)) - 1)]  # noqa: E731
            print(
                f"| {k + 1} | {statistics.median(r):.3g}, {q(r):.3g} | "
                f"{statistics.median(f):.2%}, {q(f):.2%} | "
                f"{statistics.median(c):.3g} |"
                if c
                else f"| {k + 1} | {statistics.median(r):.3g}, {q(r):.3g} | "
                f"{statistics.median(f):.2%}, {q(f):.2%} | – |"
            )


if __name__ == "__main__":
    main()
