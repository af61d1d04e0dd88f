"""Contact detection at the size ratios breakage makes: list-build time per particle.

    python benchmarks/bench_ratio.py [--sizes 10000 100000] [--ratios 1 10] [--repeats 7]

A square grid of cells 2.1 large radii wide in a box: a fraction ``--large`` of the
cells holds one particle of radius 5 mm, the others a sub-grid of particles
``ratio`` times smaller that fill them (as daughters fill a bed's gaps), jittered.
Times a full build of the pair and wall lists (``Simulation`` forced rebuild, one
thread) and prints µs per particle: O(N) holds if it does not grow with N.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from millsim import Material, Particle, Scenario, Simulation, SimulationSettings, Wall


def scene(n: int, ratio: float, large: float, seed: int = 0) -> Simulation:
    """About n particles: a square grid of cells 2.1 large radii wide, a fraction
    ``large`` of them holding one large particle, the others filled with a sub-grid of
    small ones ``ratio`` times smaller (as daughters fill the gaps of a bed), jittered."""
    rng = np.random.default_rng(seed)
    r_big = 0.005
    r_small = r_big / ratio
    sub = max(1, int(ratio))  # small particles per cell side
    per_cell = large + (1.0 - large) * sub * sub
    cells = int(np.ceil(n / per_cell))
    side = int(np.ceil(np.sqrt(cells)))
    pitch = 2.1 * r_big
    pos, radius = [], []
    for c in range(cells):
        x0, y0 = (c % side) * pitch, (c // side) * pitch
        if rng.random() < large or sub == 1:
            pos.append((x0 + 0.5 * pitch, y0 + 0.5 * pitch))
            radius.append(r_big)
        else:
            q = (np.arange(sub) + 0.5) * pitch / sub
            for a in q:
                for b in q:
                    pos.append((x0 + a, y0 + b))
                    radius.append(r_small)
    pos = np.asarray(pos) + rng.uniform(-0.02, 0.02, (len(pos), 2)) * np.asarray(radius)[:, None]
    w = side * pitch
    box = Wall(
        "steel",
        [(-pitch, -pitch), (w + pitch, -pitch), (w + pitch, w + pitch), (-pitch, w + pitch)],
    )
    steel = Material("steel", 7800.0, 1.0e8, 0.3, 0.5, 0.3, 5e-4)
    ps = [
        Particle("steel", float(radius[q]), (float(pos[q, 0]), float(pos[q, 1])))
        for q in range(len(pos))
    ]
    scn = Scenario(
        materials=[steel],
        particles=ps,
        walls=[box],
        simulation=SimulationSettings(
            gravity=(0.0, 0.0), max_speed=1.0, skin=0.5 * r_small, threads=1
        ),
    )
    sim = Simulation(scn)
    sim.advance(1)
    return sim


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[10000, 100000])
    ap.add_argument("--ratios", type=float, nargs="+", default=[1.0, 10.0])
    ap.add_argument("--large", type=float, default=0.1, help="fraction of large particles")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    print("| N | size ratio | listed pairs per particle | list build [µs per particle] |")
    print("|---|---|---|---|")
    for ratio in args.ratios:
        for n in args.sizes:
            sim = scene(n, ratio, args.large)
            n = sim.n_particles
            times = []
            for _ in range(args.repeats):
                t = time.perf_counter()
                sim._kernel(0, force_build=True)
                times.append(time.perf_counter() - t)
            per = 1e6 * statistics.median(times) / n
            pairs = sim.lists.nb_start[-1] / n
            print(f"| {n:.0e} | {ratio:g} | {pairs:.2f} | {per:.3f} |", flush=True)


if __name__ == "__main__":
    main()
