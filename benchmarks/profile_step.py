"""Where a time step goes: the kernels of one Verlet step timed one by one.

    python benchmarks/profile_step.py [--n 10000] [--repeats 200] [--threads 1]

Uses the settled bed of ``bench_engine.py`` (made on first use and cached in
$MILLSIM_CACHE).  Prints microseconds per call (the least disturbed of the runs) for
the force evaluation, the rebuild check, a forced rebuild of the pair and wall
lists, and a whole step, with ns per listed pair and per contact.
"""

from __future__ import annotations

import argparse
import functools
import time

import numba
import numpy as np
from bench_engine import packing, settled_bed

import millsim.engine.integrators as integ
from millsim.contact.forces import MODE_VERLET, N_CACHE_PAIR, N_CACHE_WALL, SPECIALISED
from millsim.engine.records import Motion, Rebuild


@functools.cache
def _repeat(mt: int, mr: int):
    def run(reps, t_eval, t0, p, lists, model, out, bufs, moved, rd, cache, wcache):
        for _ in range(reps):
            integ.forces_at(
                t_eval,
                t0,
                p,
                lists,
                model,
                out,
                bufs,
                moved,
                rd,
                cache,
                wcache,
                mt,
                mr,
                MODE_VERLET,
            )

    return numba.njit(cache=True)(run)


def repeat_forces_at(reps, t_eval, t0, p, lists, model, out, bufs, moved, rd, cache, wcache):
    """``reps`` force evaluations in compiled code (no Python call overhead), on the
    threads ``bufs`` were made for (``integrators.thread_buffers``; serial for one), as
    velocity Verlet calls them: its mode, and the models as constants (the bed's pair is
    in ``forces.SPECIALISED``)."""
    mt, mr = int(model.model_t), int(model.model_r)
    assert (mt, mr) in SPECIALISED, "the generic loop is not what a run of this bed uses"
    _repeat(mt, mr)(reps, t_eval, t0, p, lists, model, out, bufs, moved, rd, cache, wcache)


def timed(fn, repeats: int) -> float:
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out) * 1e6  # the least disturbed run (the machine is shared)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--settle", type=float, default=0.4)
    ap.add_argument("--threads", type=int, default=1, help="threads of the whole step")
    args = ap.parse_args()
    sim = packing(args.n, "velocity-verlet")
    z = np.load(settled_bed(args.n, args.settle))
    for k in ("x", "v", "w"):
        getattr(sim.state, k)[:] = z[k]
    sim.settings.threads = args.threads
    sim.advance(200)
    s, m, c = sim.state, sim.model, sim.lists
    n = sim.n_particles
    serial = integ.thread_buffers(
        1,
        n,
        sim.outputs.wall_torque.shape[0],
        sim.outputs.rates.shape[0],
        sim.outputs.imp_pend.shape[1],
        sim.outputs.seg_rate.shape[0],
        0,
    )

    # (made once: force_args makes the pair constants, which a run makes at rebuilds only)
    # (in Verlet's mode: its v, ω and a, α, from which the loop forms the rest)
    fargs = sim.force_args(s.x, s.v, s.w, s.a, s.al, sim.outputs.pstat[:0])

    def force(reps=1):
        repeat_forces_at(
            reps,
            sim.time,
            sim.time,
            *fargs,
            serial,
            np.ones(n, np.bool_),
            False,
            np.empty((0, N_CACHE_PAIR)),
            np.empty((0, N_CACHE_WALL)),
        )

    motion = Motion(
        x=s.x,
        v=s.v,
        a=s.a,
        b=s.b,
        th=s.th,
        w=s.w,
        al=s.al,
        bb=s.bb,
        radius=s.radius,
        mass=s.mass,
        inertia=s.inertia,
        mat=s.mat,
    )
    rec_r = Rebuild(
        float(sim.settings.skin),
        sim.listing.x_build,
        sim.listing.phi_build,
        sim.settings.bounds,
        m.wall_rmax,
        *sim.listing.wall_grid,
    )

    def check():
        integ.maybe_rebuild(
            sim.time,
            sim.dt,
            motion,
            fargs[1],
            fargs[2],
            rec_r,
            sim.books.stats,
            False,
            np.zeros(integ.N_WATCH),
            1,
        )

    def rebuild():
        sim._kernel(0, force_build=True)

    force()
    npairs = int(c.nb_start[n])
    ncont = int(sim.outputs.diag[0])
    t_force = timed(lambda: force(10), max(args.repeats // 10, 5)) / 10
    t_check = timed(check, args.repeats)
    t_build = timed(rebuild, max(args.repeats // 10, 5))
    t_step = timed(lambda: sim.advance(20), max(args.repeats // 10, 5)) / 20
    print(
        f"N = {n}, listed pairs {npairs} ({npairs / n:.2f}/particle), "
        f"wall candidates {int(c.wnb_start[n])}, contacts {ncont}"
    )
    print(
        f"force evaluation  {t_force:9.1f} us  ({t_force * 1e3 / npairs:.1f} ns per listed "
        f"pair, {t_force * 1e3 / ncont:.1f} ns per contact)"
    )
    print(f"rebuild check     {t_check:9.1f} us")
    print(f"forced rebuild    {t_build:9.1f} us")
    print(
        f"whole step        {t_step:9.1f} us  ({n / t_step:.2f} M particle-steps/s, "
        f"{sim.kernel_threads()} thread(s); "
        f"{sim.books.stats[integ.S_REBUILDS]:.0f} rebuilds so far)"
    )


if __name__ == "__main__":
    main()
