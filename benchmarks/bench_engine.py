"""Engine throughput: particle-steps per second of a settled dense packing.

    python benchmarks/bench_engine.py [--sizes 1000 10000 100000 1000000] [--repeats 5]

A box of polydisperse steel spheres (radii 4–5 mm), placed row by row on those
below (at most 100 rows; from 1e6 particles ten settled 1e5 beds side by side), under
gravity, Hertz + Mindlin + constant rolling
friction, settled for ``--settle`` seconds (cached), then timed over ``--steps``
particle-steps per run; medians of ``--repeats`` runs, integrators and thread counts
alternating in the same run.  Prints a Markdown table for docs/benchmarks.md with
the ratio to Verlet, bytes per particle and the machine's load.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from millsim import Material, Particle, Scenario, Simulation, SimulationSettings, Wall
from millsim.contact.forces import N_CACHE_PAIR, N_CACHE_WALL
from millsim.mill.settling import cache_dir
from millsim.scenario import ContactSettings

ROWS_MAX = 100


R0 = 0.005  # largest radius [m]
# From this many particles the bed is TILES copies side by side of the bed of
# n / TILES (the same rows, 1/TILES of the columns), settled first, every other copy
# mirrored so that the copies meet where each had its wall: a 1e6 bed settled as a whole
# for the others' 0.4 s would take an hour, and for 0.1 s it was still moving (mean
# kinetic energy 1.4e-4 J per particle against 1.2e-6 J at 1e5).
TILED_FROM = 1000000
TILES = 10


def _columns(n: int) -> int:
    return max(int(math.sqrt(n * 2.0)), math.ceil(n / ROWS_MAX))


def box_width(n: int) -> float:
    """Inner width [m] of the bed's box: 2 R0 per column and R0 either side (TILES
    such boxes from TILED_FROM particles)."""
    if n >= TILED_FROM:
        return TILES * box_width(n // TILES)
    return 2 * R0 * _columns(n) + 2 * R0


def tiles(n: int) -> tuple[np.ndarray, np.ndarray]:
    """For every particle of the tiled bed of n (row-major over the whole width): its
    index in the bed of n / TILES and the number of its copy (0 at the left; the odd
    ones mirrored, their columns in reverse)."""
    cols = _columns(n)
    ct = cols // TILES
    assert n == ROWS_MAX * cols and cols % TILES == 0, "a tiled bed is ROWS_MAX full rows"
    assert _columns(n // TILES) == ct, "the copies have 1/TILES of the columns"
    kk = np.arange(n)
    row, col = kk // cols, kk % cols
    t, c = col // ct, col % ct
    return row * ct + np.where(t % 2 == 1, ct - 1 - c, c), t


def place_tiles(
    n: int, x: np.ndarray, v: np.ndarray | None = None, w: np.ndarray | None = None
) -> tuple:
    """Positions (and velocities, spins) of the tiled bed of n from those of the bed of
    n / TILES: copy t shifted by t box widths, the odd copies mirrored about their
    middle (v_x and ω change sign)."""
    k, t = tiles(n)
    wt = box_width(n // TILES)
    odd = t % 2 == 1
    xg = x[k].copy()
    xg[:, 0] = np.where(odd, (t + 1) * wt - xg[:, 0], t * wt + xg[:, 0])
    out = [xg]
    if v is not None:
        vg = v[k].copy()
        vg[:, 0] = np.where(odd, -vg[:, 0], vg[:, 0])
        out += [vg, np.where(odd, -w[k], w[k])]
    return tuple(out)


def layout(n: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 2) [m] and radii (n,) [m] of a bed built row by row, each sphere
    resting on the highest of those below it; about twice as wide as high, at most
    ROWS_MAX rows (a 1e6 bed is 10 000 wide), particles in row-major order.  From
    TILED_FROM particles: ``place_tiles`` of the bed of n / TILES."""
    if n >= TILED_FROM:
        pos_t, radius_t = layout(n // TILES, seed)
        return place_tiles(n, pos_t)[0], radius_t[tiles(n)[0]]
    cols = _columns(n)
    rows = math.ceil(n / cols)
    rng = np.random.default_rng(seed)
    radius = R0 * rng.uniform(0.8, 1.0, rows * cols)
    pos = np.zeros((rows * cols, 2))
    for k in range(rows * cols):
        i, j = k % cols, k // cols
        r = radius[k]
        if j == 0:
            pos[k] = (2 * R0 * i + R0, r)
            continue
        lo = i + (j % 2) - 1  # the two below are lo and lo + 1
        x = 2 * R0 * i + R0 + (R0 if j % 2 else 0.0)
        y = r
        for m in range(max(lo - 1, 0), min(lo + 3, cols)):  # rest on the highest contact
            a = (j - 1) * cols + m
            dx = x - pos[a, 0]
            reach = radius[a] + r
            if abs(dx) < reach:
                y = max(y, pos[a, 1] + math.sqrt(reach * reach - dx * dx))
        pos[k] = (x, y)
    return pos[:n], radius[:n]


def packing(n: int, integrator: str, seed: int = 1) -> Simulation:
    """The bed of ``layout`` in a box, softened steel, Hertz + Mindlin + constant rolling."""
    pos, radius = layout(n, seed)
    w = box_width(n)
    h = float(pos[:, 1].max()) + 4 * R0
    box = Wall("steel", [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)])
    ps = [
        Particle("steel", float(radius[k]), (float(pos[k, 0]), float(pos[k, 1]))) for k in range(n)
    ]
    # Softened steel (E = 1e8 Pa) so that the bed settles in a few thousand steps; the
    # cost of a step does not depend on the stiffness.
    steel = Material("steel", 7800.0, 1.0e8, 0.3, 0.5, 0.3, 5e-4)
    scn = Scenario(
        materials=[steel],
        particles=ps,
        walls=[box],
        simulation=SimulationSettings(integrator=integrator, max_speed=1.0),
        contact=ContactSettings(tangential="mindlin", rolling="constant"),
    )
    return Simulation(scn)


def settled_bed(n: int, settle: float = 0.4) -> Path:
    """The file of the settled bed of n particles (settled for ``settle`` seconds), made
    on first use and kept in $MILLSIM_CACHE.  From TILED_FROM particles: ``place_tiles``
    of the settled bed of n / TILES, settled for ``settle`` / 20 more (the seams)."""
    tiled = n >= TILED_FROM
    tag = f"tiled{TILES}-" if tiled else ""
    cache = cache_dir() / f"bench-bed-{n}-{tag}{settle:g}-rows{ROWS_MAX}-ids.npz"
    if not cache.exists():
        sim = packing(n, "velocity-verlet")
        if tiled:
            z = np.load(settled_bed(n // TILES, settle))
            sim.state.x[:], sim.state.v[:], sim.state.w[:] = place_tiles(n, z["x"], z["v"], z["w"])
            settle /= 20
        sim.advance(round(settle / sim.dt))
        # by particle id, the order ``packing`` makes them in (from 20 000 particles a
        # run sorts its store by the contact grid's cells every 20 rebuilds)
        order = np.argsort(sim.state.ids)
        cache.parent.mkdir(parents=True, exist_ok=True)
        np.savez(cache, x=sim.state.x[order], v=sim.state.v[order], w=sim.state.w[order])
    return cache


def bytes_per_particle(sim: Simulation) -> float:
    """Memory held during a run: state, lists with history, outputs, plus what
    ``integrators.advance`` allocates while it runs (per-particle scratch, the
    per-thread force buffers, newmark's per-contact caches); a rebuild adds a
    transient copy of the lists."""
    arrays = [v for v in vars(sim.state).values() if isinstance(v, np.ndarray)]
    arrays += [v for v in vars(sim.lists).values() if isinstance(v, np.ndarray)]
    arrays += [sim.outputs.force, sim.outputs.torque, sim.listing.x_build, sim.outputs.pstat]
    n = sim.n_particles
    held = sum(a.nbytes for a in arrays)
    held += n * 8 * 2 + n  # 1/m 1/I, moved
    held += len(sim.lists.nb_j) * 8  # new contacts (the pair constants are in the lists)
    if sim.settings.integrator[0] == "n":
        held += n * 8 * (2 * 2 + 2 + 2 * 2 + 1)  # newmark's vp dx, wp dth, xp g, ga
    if sim.kernel_threads() > 1:
        held += (
            (sim.kernel_threads() - 1)
            * n
            * 8
            * (3 + (2 if sim.settings.integrator[0] == "n" else 0))
        )
    if sim.settings.integrator == "newmark-iterative" and sim.settings.active_set:
        held += 8 * (len(sim.lists.nb_j) * N_CACHE_PAIR + len(sim.lists.wnb_s) * N_CACHE_WALL)
    return held / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000, 1000000])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument(
        "--settle",
        type=float,
        default=0.4,
        help="settling time [s] (a quarter of it from 1e6 particles); the settled "
        "bed is cached in $MILLSIM_CACHE",
    )
    ap.add_argument(
        "--steps",
        type=float,
        default=2e6,
        help="particle-steps per timed run (steps = this / N, at least 20)",
    )
    args = ap.parse_args()
    integrators = ["velocity-verlet", "newmark-iterative"]
    packing(50, integrators[0]).advance(5)  # compile (or load the cache) outside the timing
    packing(50, integrators[1]).advance(5)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load average {os.getloadavg()[0]:.2f} (1 min); python {platform.python_version()}"
    )
    print()
    print(
        "| N | integrator | threads | particle-steps/s (median) | min–max | vs Verlet | "
        "force evals/step | contacts/particle | bytes/particle | settled mean KE [J] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in args.sizes:
        steps = max(20, round(args.steps / n))
        settled = packing(n, integrators[0])
        z = np.load(settled_bed(n, args.settle))
        for k in ("x", "v", "w"):
            getattr(settled.state, k)[:] = z[k]
        settled.advance(200)  # the contact springs build up again
        sims = {}
        for k in integrators:  # every integrator starts from the same settled bed
            for th in args.threads:
                sims[(k, th)] = copy.deepcopy(settled)
                sims[(k, th)].settings.integrator = k
                sims[(k, th)].settings.threads = th
        ekin = settled.sample()["kinetic_energy_J"] / n
        rates: dict[tuple, list[float]] = {k: [] for k in sims}
        evals: dict[tuple, float] = {}
        for _ in range(args.repeats):
            for k, sim in sims.items():  # alternate the integrators and thread counts
                e0, s0 = sim.books.stats[0], sim.state.step
                t = time.perf_counter()
                sim.advance(steps)
                el = time.perf_counter() - t
                rates[k].append(n * steps / el)
                evals[k] = (sim.books.stats[0] - e0) / (sim.state.step - s0)
        for k, sim in sims.items():
            r = rates[k]
            med = statistics.median(r)
            ver = statistics.median(rates[(integrators[0], k[1])])
            print(
                f"| {n:,} | {k[0]} | {sim.kernel_threads()} | {med / 1e6:.2f} M | "
                f"{min(r) / 1e6:.2f}–{max(r) / 1e6:.2f} M | {med / ver:.2f} | {evals[k]:.2f} | "
                f"{2 * sim.outputs.diag[0] / n:.2f} | {bytes_per_particle(sim):.0f} | "
                f"{ekin:.1e} |",
                flush=True,
            )
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
