"""Time integration: a compiled driver that advances the state by many steps, and the
integrators' step functions it calls.

The driver (``advance``) owns the list check and build, the commit of the contact
history, the accumulation, the series samples, the events and the return statuses;
an integrator is a step function and a row of ``INTEGRATORS`` (``_begin``, ``_step``
dispatch on its code).  Two share the force code (``evaluate_forces``):

* ``newmark-iterative`` — the seed's iterative refinement with jerk (docs/model.md §4):
  Newmark linear acceleration (β = 1/6, γ = 1/2) solved by fixed-point iteration
  on the end-of-step acceleration, warm-started from the last step's value,
      x⁽ᵏ⁾ = x_n + v_n dt + dt² (a_n/3 + a⁽ᵏ⁾/6),  v⁽ᵏ⁾ = v_n + dt (a_n + a⁽ᵏ⁾)/2,
  until every particle meets |a⁽ᵏ⁺¹⁾ - a⁽ᵏ⁾| ≤ atol + rtol max(|a⁽ᵏ⁺¹⁾|, |g|, Σ|F_c|/m)
  (translation plus r × angular; Σ|F_c| the magnitudes of its contact forces, so a
  particle deep in a bed is held to the same relative precision as one on top), at
  most ``max_iterations`` force evaluations a step.  With
  jerk b = (a_{n+1} - a_n)/dt this is x_{n+1} = x_n + v_n dt + a_n dt²/2 + b dt³/6.
* ``velocity-verlet`` — the standard explicit reference: forces at x_{n+1}, the
  dashpots fed the predicted velocity v_n + a_n dt (not the half-step velocity,
  whose lag of dt/2 shifts the restitution by several per cent at t_c/20).

Contact history is committed once per step (newmark keeps a trial copy through its
iterations; Verlet, with one evaluation a step, updates it in place: half the
history traffic).  The loop returns to Python only at
output times, on a full buffer (status OVERFLOW_*: Python grows it and calls
again) or on a failure (NaN, escape, an overlap the step cannot resolve).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import prange

from millsim.config import jit, jit_inline, jit_kernel, jit_parallel, jit_update
from millsim.contact.cells import (
    build_pair_list,
    build_pair_list_parallel,
    build_wall_list,
    build_wall_list_parallel,
    chunk,
    transpose_pairs,
    wall_grid,
)
from millsim.contact.forces import (
    D_IMPACTS,
    D_OVERLAP,
    MODE_CACHED,
    MODE_STAT,
    MODE_VERLET,
    N_CACHE_PAIR,
    N_CACHE_WALL,
    N_DIAG,
    evaluate_forces,
    evaluate_forces_parallel,
    evaluate_rows,
    pair_constants,
    pair_constants_rows,
)
from millsim.contact.walls import place_segments, wall_angle
from millsim.engine.records import (
    Incremental,
    ListArrays,
    Lists,
    NewmarkScratch,
    NewmarkTest,
    Particles,
    StepConsts,
    ThreadBuffers,
)
from millsim.engine.sampling import sample_row
from millsim.engine.store import book_ended
from millsim.scenario.choices import INTEGRATORS

NEWMARK = INTEGRATORS["newmark-iterative"]
VERLET = INTEGRATORS["velocity-verlet"]

OK = 0
OVERFLOW_PAIRS = 1
OVERFLOW_WALLS = 2
NOT_FINITE = 3
ESCAPED = 4
OVERLAP = 5
# the loop stopped between two whole steps for Python to act (``advance``'s ``ev``):
# a scheduled step, a rebuild count reached, or a tracked contact ended
EVENT = 6

# Newmark's active set: the contacts between particles whose acceleration changed by
# less than this fraction of their tolerance in the last iteration are not evaluated
# again.
FREEZE = 0.3
# ... and its later evaluations visit only the rows of the moved particles
# (``active_rows``) once fewer than 1/SPARSE_FROM of the particles moved; with more,
# they run over all N.
SPARSE_FROM = 8

# Indices into the ``stats`` array (accumulated over the run).
S_EVALS = 0  # force evaluations
S_MAX_EVALS = 1  # most force evaluations in one step
S_UNCONVERGED = 2  # steps that hit max_iterations
S_REBUILDS = 3  # neighbour-list rebuilds
S_PAIRS_NEEDED = 4  # pair-list entries asked for by the last build
S_WALLS_NEEDED = 5  # wall-list entries asked for by the last build
S_BAD = 6  # particle index of the last failure
S_LAST_EVALS = 7  # force evaluations of the last step (0: none yet); picks the active set
S_DRIFTED = 8  # 1: velocity Verlet's state is mid-step (``advance``), else 0
N_STATS = 9

# newmark's counters kept through a driver call (``NewmarkScratch.ctr``)
NM_STAMP = 0  # the active set's stamp (``active_rows``)
NM_MOVED = 1  # particles still moving after the last evaluation
NM_LAST = 2  # evaluations of the last step
NM_TRANS = 3  # ``stats[S_REBUILDS]`` when the pair list was last transposed (-1: never)


# The ``watch`` array: what the rebuild check needs to know of the state, filled by the
# update loop of the step before (W_VALID = 1) or by ``scan_state``.
W_VALID = 0  # 1: filled for the current state
W_BAD = 1  # first particle outside ``bounds`` or not finite (-1: none)
W_D2 = 2  # largest squared displacement since the last build [m²]
W_V2 = 3  # largest squared speed [m²/s²]
W_A2 = 4  # largest squared acceleration [m²/s⁴]
W_SKIN = 5  # written by ``check_lists``: the skin a build now needs [m]
N_WATCH = 6


@jit_kernel
def scan_state(x, v, a, x_build, bounds, watch):
    """Fill ``watch`` for the current state (one pass over x, v, a)."""
    _watch_range(0, x.shape[0], x, v, a, x_build, bounds, watch[W_BAD:])
    watch[W_VALID] = 1.0


@jit_kernel
def _set_watch(watch, bad, d2max, v2max, a2max):
    watch[W_VALID] = 1.0
    watch[W_BAD] = bad
    watch[W_D2] = d2max
    watch[W_V2] = v2max
    watch[W_A2] = a2max


REBUILD = -1  # ``check_lists``: the lists must be rebuilt
SAMPLE = -2  # ``_steps``: a series sample is due after the step just done


@jit_kernel
def check_lists(t, dt, state, R, wall_w, wall_ramp, stats, watch, exact):
    """Whether the lists are still valid for the step from t to t+dt: OK, REBUILD, or a
    failure (NOT_FINITE, ESCAPED; the particle in ``stats[S_BAD]``).  ``state``: the state
    (``Motion``: x, v, a); ``R``: the ``Rebuild`` record (skin, build positions and
    angles, bounds, the walls' radii); ``wall_w``, ``wall_ramp`` the walls' speeds and
    ramps.

    ``watch`` (N_WATCH,) holds the state's largest displacement, speed and acceleration
    (and any particle out of bounds) if W_VALID is set, else it is filled here;
    ``watch[W_SKIN]`` gets the skin a build needs now.  With ``exact`` the positions x
    are already those at t + dt (velocity Verlet's drift): the lists stay valid while
    twice their largest displacement since the build is below the skin; else this
    step's motion v dt + a dt² is added to it (a bound).
    """
    x, v, a = state.x, state.v, state.a
    x_build, phi_build, skin, wall_rmax = R.x_build, R.phi_build, R.skin, R.wall_rmax
    if watch[W_VALID] == 0.0:
        scan_state(x, v, a, x_build, R.bounds, watch)
    watch[W_VALID] = 0.0
    bad = int(watch[W_BAD])
    if bad >= 0:
        stats[S_BAD] = bad
        if not (math.isfinite(x[bad, 0]) and math.isfinite(x[bad, 1])):
            return NOT_FINITE
        return ESCAPED
    d2max, v2max, a2max = watch[W_D2], watch[W_V2], watch[W_A2]
    # bounds from the largest displacement, speed and acceleration (one sqrt each)
    step_max = math.sqrt(v2max) * dt + math.sqrt(a2max) * dt * dt
    dp = math.sqrt(d2max) + (0.0 if exact else step_max)
    dw = 0.0
    wstep = 0.0
    for wl in range(wall_w.shape[0]):
        phi1 = wall_angle(t + dt, wall_w[wl], wall_ramp[wl])
        dw = max(dw, abs(phi1 - phi_build[wl]) * wall_rmax[wl])
        wstep = max(wstep, abs(phi1 - wall_angle(t, wall_w[wl], wall_ramp[wl])) * wall_rmax[wl])
    # A particle that moves more than skin/2 in one step would be missed: widen the
    # skin of a build now (such a list is rebuilt at every step).
    watch[W_SKIN] = max(skin, 2.5 * (step_max + wstep))
    if 2.0 * dp < skin and dp + dw < skin:
        return OK
    return REBUILD


@jit
def build_lists(t, skin, state, L, M, R, stats, nt):
    """Rebuild the pair and wall lists of ``L`` (``Lists``: their history ``L.hist``,
    ``L.whist`` carried over) with ``skin`` [m] at the positions of ``state`` (``Motion``)
    and time t (the walls of ``M``, ``ForceModel``; the build positions and the wall
    grid of ``R``, ``Rebuild``), and the pair constants ``L.pk`` of the new pair list
    (``forces.pair_constants``), on ``nt`` threads (the same lists as on one); OK or
    OVERFLOW_* (the sizes needed in ``stats``)."""
    x, radius, model_r = state.x, state.radius, M.model_r
    nb_start, nb_j, hist, pk = L.nb_start, L.nb_j, L.hist, L.pk
    wall_center, wall_w, wall_ramp = M.wall_center, M.wall_w, M.wall_ramp
    x_build, phi_build = R.x_build, R.phi_build
    # scratch for the new lists, only while building (not kept: memory per particle)
    lst = ListArrays(nb_start, nb_j, hist)
    scr = ListArrays(np.empty_like(nb_start), np.empty_like(nb_j), np.empty_like(hist))
    if nt > 1:
        ok, k = build_pair_list_parallel(x, radius, skin, lst, scr, nt)
    else:
        ok, k = build_pair_list(x, radius, skin, lst, scr)
    stats[S_PAIRS_NEEDED] = k
    if not ok:
        return OVERFLOW_PAIRS
    if nt > 1:
        _pair_constants_par(nt, nb_start, nb_j, radius, state.mass, state.inertia, model_r, pk)
    else:
        pair_constants(nb_start, nb_j, radius, state.mass, state.inertia, model_r, pk)
    if M.seg_local.shape[0] > 0:
        place_segments(t, M.seg_local, M.seg_wall, wall_center, wall_w, wall_ramp, M.seg_world)
    wlst = ListArrays(L.wnb_start, L.wnb_s, L.whist)
    wscr = ListArrays(np.empty_like(L.wnb_start), np.empty_like(L.wnb_s), np.empty_like(L.whist))
    if nt > 1:
        ok, k = build_wall_list_parallel(x, radius, skin, t, wlst, wscr, wall_grid(M, R), nt)
    else:
        ok, k = build_wall_list(x, radius, skin, t, wlst, wscr, wall_grid(M, R))
    stats[S_WALLS_NEEDED] = k
    if not ok:
        return OVERFLOW_WALLS
    x_build[:, :] = x
    for wl in range(wall_center.shape[0]):
        phi_build[wl] = wall_angle(t, wall_w[wl], wall_ramp[wl])
    stats[S_REBUILDS] += 1
    return OK


@jit_parallel
def _pair_constants_par(nt, nb_start, nb_j, radius, mass, inertia, model_r, pk):
    for c in prange(nt):
        i0, i1 = chunk(c, nt, nb_start.shape[0] - 1)
        pair_constants_rows(i0, i1, nb_start, nb_j, radius, mass, inertia, model_r, pk)


@jit
def maybe_rebuild(t, dt, state, L, M, R, stats, force_build, watch, nt):
    """Check positions and rebuild the lists if anything may have moved ``R.skin``
    (``check_lists`` then ``build_lists``, on ``nt`` threads; always with ``force_build``).
    Returns a status code; on OK the lists are valid for the step from t to t+dt.
    """
    status = check_lists(t, dt, state, R, M.wall_w, M.wall_ramp, stats, watch, False)
    if status == OK and not force_build:
        return OK
    if status != OK and status != REBUILD:
        return status
    return build_lists(t, watch[W_SKIN], state, L, M, R, stats, nt)


@functools.cache
def advance_kernel(t_code: int, r_code: int):
    """``advance`` for the model codes of ``forces.loop_codes`` (``model_codes``), called
    with ``advance``'s ``D``: the codes reach the force loop as compile-time constants (a
    closure's, so kept in Numba's disk cache, one entry per pair)."""

    def run(D):
        return advance(t_code, r_code, D)

    return jit(run)


@jit
def advance(t_code, r_code, D):
    """The driver: ``D`` the call's ``records.Run`` (``Simulation._kernel`` makes it),
    whose records are named below C (``Control``), S (``Motion``), L (``Lists``), M
    (``ForceModel``), R (``Rebuild``), O (``Outputs``), A (``Accumulators``), bufs
    (``ThreadBuffers``), samp (``Samples``) and ev (``Events``); ``t_code``, ``r_code``: the
    model codes as compile-time constants, or -1 (``advance_kernel``).

    Advance the state (x, v, a, jerk b, θ, ω, α, angular jerk; (N,2) or (N,)) by
    ``C.nsteps`` steps of the integrator ``C.integrator`` (``INTEGRATORS``).  The driver
    owns what every integrator shares: the list check and build before each step, the
    commit of the contact history, the accumulation, the samples, the events and the
    return statuses; the integrator is its step function (``newmark_step``,
    ``verlet_step``, dispatched by ``_begin`` and ``_step``).

    Time is ``(step0 + k) * dt`` [s].  After every step the rates of the last force
    evaluation are integrated: ``acc += rates dt`` (dissipation, wall work and
    wall moment; see forces.R_*), ``imp_hist += imp_pend`` (collision spectrum),
    ``seg_wear[:, 0] += seg_rate dt`` (abrasive wear work [J]) and
    ``seg_wear[:, 1] += seg_imp`` (impact energy [J]) per wall segment.
    With ``nthreads`` > 1 the forces and updates are computed on that many threads;
    ``bufs``: the force loop's per-thread buffers for them (``thread_buffers``, zero;
    the evaluations leave them so, and the caller keeps them between calls).
    ``O.pstat`` (N, 2) is needed by newmark only; Verlet may pass an empty (0, 2) one
    (saves 10 %).  Returns (status, steps done): OK, EVENT (stopped after a whole step
    for Python to change the set), OVERFLOW_* (a list to grow; the call can be made
    again as it is, mid-step or not) or a failure.
    """
    C, state, L, M, R, A = D.control, D.motion, D.lists, D.model, D.rebuild, D.acc
    O, samp, ev = D.outputs, D.samples, D.events
    integrator, step0, dt, stats = C.integrator, C.step0, M.dt, A.stats
    nb_start, hist, hist_t = L.nb_start, L.hist, L.hist_t
    wnb_start, whist, whist_t = L.wnb_start, L.whist, L.whist_t
    n = state.x.shape[0]
    nt = max(C.nthreads, 1) if n >= 2 * C.nthreads else 1  # threads of the update loops
    # reciprocals once per call: the update loops multiply instead of dividing
    consts = StepConsts(
        dt,
        1.0 / dt,
        dt * dt / 3.0,
        dt * dt / 6.0,
        math.hypot(M.gravity[0], M.gravity[1]),
        nt,
        1.0 / state.mass,
        1.0 / state.inertia,
        np.zeros(N_WATCH),
        np.zeros((nt, 4)),
        np.ones(n, np.bool_),
        R.x_build,
        R.bounds,
        stats,
        ev.track,
    )
    W = newmark_scratch(C, state, L, consts)
    # Events (``ev``): stop (status EVENT) after the whole step ``stop_at`` (absolute;
    # -1: none), after a step whose list build made ``stats[S_REBUILDS]`` reach
    # ``rebuild_stop``, or, with ``track``, after a step in which a contact ended of a
    # particle whose energy reached its material's ``gate`` (``engine.store.book_ended``:
    # every ended contact's compression energy into ``energy``, the gated ones' rows into
    # ``ev_buf``).  Series samples (``samp``, ``sampling.sample_row``) every ``every``
    # steps counted from ``first``, and at step ``last`` (the run's end), into the rows
    # of ``sbuf`` (``scount[0]`` of them filled); frames (``samp.frames``) likewise.
    # The steps run in ``_steps``, compiled without reference counting (each array read
    # from a record in a function that counts references costs an increment and a
    # decrement, which the step functions would pay at every access if inlined here); it
    # returns for what allocates, a list build or a series sample, done here before
    # going on (the frames it keeps itself).
    step = 0
    swapped = False
    rebuilt = False
    while True:
        status, step, swapped, stop = _steps(step, swapped, rebuilt, D, consts, W, t_code, r_code)
        rebuilt = False
        if status == SAMPLE:  # (after ``step`` steps; then EVENT if ``stop``)
            sample_row(
                samp.sbuf[samp.scount[0]],
                (step0 + step) * dt,
                state,
                L,
                M,
                R,
                O,
                A.acc,
                A.imp_hist,
                samp.mill,
            )
            samp.scount[0] += 1
            if not stop:
                continue
            status = EVENT
        elif status == REBUILD:  # (at step ``step``, after its start and list check)
            t = (step0 + step) * dt
            status = build_lists(
                t + dt if _moves_first(integrator) else t,
                consts.watch[W_SKIN],
                state,
                _history_lists(L, swapped),
                M,
                R,
                stats,
                nt,
            )
            if status == OK:
                rebuilt = True  # (the step goes on from its list check)
                continue
        _settle_history(swapped, hist, hist_t, whist, whist_t, nb_start, wnb_start)
        return status, step


@jit_inline
def _due(s_abs, every, first, last):
    """Whether a series sample or a frame taken every ``every`` steps from ``first``
    (0: none) and at ``last`` is due after the step that reaches ``s_abs``."""
    return every > 0 and ((s_abs - first) % every == 0 or s_abs == last)


@jit_kernel
def keep_frame(fr, s_abs, state, damage):
    """Copy the state at step ``s_abs`` (whole) into the next slot of the frames ``fr``
    (``records.Frames``)."""
    k = fr.count[0]
    fr.step[k] = s_abs
    for i in range(state.x.shape[0]):
        fr.x[k, i, 0] = state.x[i, 0]
        fr.x[k, i, 1] = state.x[i, 1]
        fr.v[k, i, 0] = state.v[i, 0]
        fr.v[k, i, 1] = state.v[i, 1]
        fr.w[k, i] = state.w[i]
        fr.th[k, i] = state.th[i]
        fr.damage[k, i] = damage[i]
    fr.count[0] = k + 1


@jit_inline
def _history_lists(L, swapped):
    """The lists with their (committed, trial) history in the roles ``swapped`` says.
    The two swap roles after every step instead of being copied; ``swapped``: the
    committed one is in the caller's trial array.  (``L.pk``: the pair constants of the
    lists, ``forces.pair_constants``, made by every build: kept with the lists, as at
    10⁶ particles making them anew at every call took 54 ms, more than a step.)"""
    if swapped:
        return Lists(
            L.nb_start,
            L.nb_j,
            L.hist_t,
            L.hist,
            L.wnb_start,
            L.wnb_s,
            L.whist_t,
            L.whist,
            L.pk,
            L.newk,
        )
    return L


@jit_kernel
def _steps(step_from, swapped, rebuilt, D, consts, W, t_code, r_code):
    """The driver's steps from ``step_from`` of the call (``advance``'s records; with
    ``rebuilt`` that step's lists were just built for it).  Returns (status, steps done,
    ``swapped``, stop): OK, EVENT, OVERLAP or a failure; REBUILD at step ``steps done``,
    after its start and its list check, for ``advance`` to build the lists; SAMPLE
    after a step whose series sample ``advance`` takes (then EVENT if ``stop``).  The
    frames due (``samp.frames``) it keeps itself (``keep_frame``)."""
    C, state, L, M, R, O, A = D.control, D.motion, D.lists, D.model, D.rebuild, D.outputs, D.acc
    samp, ev = D.samples, D.events
    integrator, nsteps, step0, dt = C.integrator, C.nsteps, C.step0, consts.dt
    nb_start, nb_j, hist, pk = L.nb_start, L.nb_j, L.hist, L.pk
    wnb_start, wnb_s, whist, newk = L.wnb_start, L.wnb_s, L.whist, L.newk
    rates, seg_rate, seg_imp, imp_pend, diag = O.rates, O.seg_rate, O.seg_imp, O.imp_pend, O.diag
    stats, acc, imp_hist, seg_wear = A.stats, A.acc, A.imp_hist, A.seg_wear
    every, first, last, sbuf, scount = samp.every, samp.first, samp.last, samp.sbuf, samp.scount
    fevery, fcount, fcap = samp.frames.every, samp.frames.count, samp.frames.step.shape[0]
    # An integrator with one evaluation a step (``_in_place``) updates the history in
    # place (half the history traffic), unless ``K.track`` must find the contacts that
    # ended by comparing the committed and the trial one.
    l_inplace = Lists(nb_start, nb_j, hist, hist, wnb_start, wnb_s, whist, whist, pk, newk)
    swaps = not _in_place(integrator) or consts.track
    for step in range(step_from, nsteps):
        t = (step0 + step) * dt
        lc = _history_lists(L, swapped)
        s_abs = step0 + step + 1
        sample_now = _due(s_abs, every, first, last) and scount[0] < sbuf.shape[0]
        frame_now = _due(s_abs, fevery, first, last) and fcount[0] < fcap
        stop_here = s_abs == ev.stop_at
        if rebuilt and step == step_from:  # (its lists were built for it by ``advance``)
            if stats[S_REBUILDS] >= ev.rebuild_stop:
                stop_here = True
        else:
            # the integrator's start of a step: the time its positions x are at now,
            # where the lists are checked and built (t; Verlet's drift: t + dt)
            t_x = _begin(integrator, t, state, consts)
            status = check_lists(
                t, dt, state, R, M.wall_w, M.wall_ramp, stats, consts.watch, t_x > t
            )
            if status != OK:  # REBUILD (``advance`` builds and calls again) or a failure
                return status, step, swapped, False
        # the step: its state whole at t + dt if the call returns or samples after it
        whole = step == nsteps - 1 or sample_now or frame_now or stop_here
        evals, ended = _step(
            integrator, t, lc if swaps else l_inplace, whole, D, consts, W, t_code, r_code
        )
        if ended:
            stop_here = True
        if swaps:  # commit the trial history
            swapped = not swapped
        for k in range(rates.shape[0]):
            acc[k] += rates[k] * dt
        for s in range(seg_rate.shape[0]):
            seg_wear[s, 0] += seg_rate[s] * dt
        if diag[D_IMPACTS] != 0.0:  # (else both are zero)
            for r in range(imp_pend.shape[0]):
                for bn in range(imp_pend.shape[1]):
                    imp_hist[r, bn] += imp_pend[r, bn]
            for s in range(seg_imp.shape[0]):
                seg_wear[s, 1] += seg_imp[s]
        stats[S_EVALS] += evals
        if evals > stats[S_MAX_EVALS]:
            stats[S_MAX_EVALS] = evals
        if diag[D_OVERLAP] > C.max_overlap:
            return OVERLAP, step + 1, swapped, False
        if frame_now:
            keep_frame(samp.frames, s_abs, state, ev.energy)
        if sample_now:  # (sample_row allocates: in advance)
            return SAMPLE, step + 1, swapped, stop_here
        if stop_here:
            return EVENT, step + 1, swapped, False
    return OK, nsteps, swapped, False


# ------------------------------------------------------------------ integrators
# An integrator is a step function and a row of INTEGRATORS; ``_begin``, ``_step``,
# ``_moves_first`` and ``_in_place`` dispatch on its code (inlined into the driver's
# steps, as the contact slots are into the force loop).  A step function advances the
# state from t to t + dt, leaves the forces of its last evaluation in the outputs
# (whose rates the driver integrates) and its trial history in ``lc``, and returns
# (force evaluations, whether a tracked contact ended: ``engine.store.book_ended``).


@jit_inline
def _in_place(integrator):
    """Whether the integrator writes the contact history in place (one evaluation a
    step reads each contact's history before writing it), not into a trial copy."""
    return integrator == VERLET


@jit_inline
def _moves_first(integrator):
    """Whether the integrator's ``_begin`` moves the positions to t + dt (the lists are
    then checked and built there)."""
    return integrator == VERLET


@jit_inline
def _begin(integrator, t, state, consts):
    """The integrator's part before the list check; returns the time its positions
    are at (the lists are checked and built there)."""
    if integrator == VERLET:
        return verlet_begin(t, state, consts)
    return t


@jit_inline
def _step(integrator, t, lc, whole, D, consts, W, t_code, r_code):
    """One step of the integrator (``newmark_step``, ``verlet_step``)."""
    if integrator == VERLET:
        return verlet_step(t, lc, whole, D, consts, W, t_code, r_code)
    return newmark_step(t, lc, whole, D, consts, W, t_code, r_code)


@jit
def newmark_scratch(C, state, L, consts):
    """Newmark's scratch for a driver call (``records.NewmarkScratch``; empty for
    another integrator), with the first guess a⁽⁰⁾ = a_n + b_n dt: the last step's jerk
    carried forward, which saves about one force evaluation a step."""
    n = state.x.shape[0]
    nm = n if C.integrator == NEWMARK else 0
    # newmark's later iterations evaluate only the contacts of particles not yet
    # within their tolerance; the caches hold every contact's last contribution
    active = C.active_set and C.integrator == NEWMARK
    na = n if active else 0
    g = np.empty((nm, 2))
    ga = np.empty(nm)
    dt = consts.dt
    for i in range(nm):
        g[i, 0] = state.a[i, 0] + dt * state.b[i, 0]
        g[i, 1] = state.a[i, 1] + dt * state.b[i, 1]
        ga[i] = state.al[i] + dt * state.bb[i]
    # counters kept through the call: the active set's stamp, the moved count, the
    # last step's evaluations (in ``stats`` too, so that a run does not depend on
    # where it returns to Python) and the rebuild count the transpose was made at
    ctr = np.zeros(4, np.int64)
    last = consts.stats[S_LAST_EVALS]
    ctr[NM_LAST] = int(last) if last > 0 else C.max_iter
    ctr[NM_TRANS] = -1
    cache = np.empty((L.nb_j.shape[0] if active else 0, N_CACHE_PAIR))
    wcache = np.empty((L.wnb_s.shape[0] if active else 0, N_CACHE_WALL))
    return NewmarkScratch(
        g,
        ga,
        np.empty((nm, 2)),
        np.empty((nm, 2)),
        np.empty((nm, 2)),
        np.empty(nm),
        np.empty(nm),
        np.zeros(consts.nt, np.bool_),
        cache,
        wcache,
        cache[:0],
        wcache[:0],
        np.empty(na, np.int64),
        np.empty(na, np.int64),
        np.empty(na, np.int64),
        np.full(na, -1, np.int64),
        np.full(na, -1, np.int64),
        np.zeros(na + 1, np.int64),
        np.empty(L.nb_j.shape[0] if active else 0, np.int64),
        ctr,
        active,
    )


@jit_inline
def newmark_step(t, lc, whole, D, consts, W, t_code, r_code):
    """Newmark linear acceleration by fixed-point iteration (module docstring), with
    the active set: after a step's first force evaluation, a particle within its
    tolerance keeps its guess and only the contacts of the others are evaluated again
    (incremental evaluation; docs/integrators.md).  Every step ends whole (``whole``
    is not needed)."""
    C, state, M, O, bufs, ev = D.control, D.motion, D.model, D.outputs, D.bufs, D.events
    nb_start, nb_j = lc.nb_start, lc.nb_j
    dt, nt, max_iter = consts.dt, consts.nt, C.max_iter
    mlist, rows, touch, ctr, moved, stats = (
        W.mlist,
        W.rows,
        W.touch,
        W.ctr,
        consts.moved,
        consts.stats,
    )
    n = state.x.shape[0]
    t1 = t + dt
    p_newmark = Particles(
        W.xp, W.vp, W.wp, W.dx, W.dth, state.radius, state.mass, state.inertia, state.mat
    )
    # the active set pays for its caches only where steps take several evaluations
    # (a bed at rest converges in one or two)
    use = W.active and ctr[NM_LAST] > 2
    evals = 0
    converged = False
    while evals < max_iter and not converged:
        nmv = ctr[NM_MOVED]
        if use and evals > 0 and SPARSE_FROM * nmv <= n:
            # a later evaluation with few moved: only the contacts of the moved
            # particles (``active_rows``), and the prediction and the test only for the
            # particles whose forces that can change: O(moved), not O(N)
            ctr[NM_STAMP] += 1
            nr, ntc = active_rows(
                mlist[:nmv],
                nb_start,
                nb_j,
                W.tr_start,
                W.tr_i,
                ctr[NM_STAMP],
                W.mark_r,
                W.mark_t,
                rows,
                touch,
            )
            tv = touch[:ntc]
            _predict_list(tv, state, consts, W)
            evaluate_rows(
                t1,
                t,
                p_newmark,
                lc,
                M,
                O,
                Incremental(moved, np.bool_(True), W.cache, W.wcache, rows[:nr]),
                t_code,
                r_code,
            )
            converged, ctr[NM_MOVED] = _correct_list(tv, state, O, consts, W, C)
            evals += 1
            continue
        # over all N: a step's first evaluation, every one without the active set, and
        # a later one while many moved, spread through the charge (passes over all N
        # then cost less than lists of nearly all of them)
        if nt > 1:
            _predict_par(state, consts, W)
        else:
            _predict(0, n, state, consts, W)
        if use:  # (the first writes the caches, the later ones add changes)
            forces_at(
                t1,
                t,
                p_newmark,
                lc,
                M,
                O,
                bufs,
                Incremental(moved, np.bool_(evals > 0), W.cache, W.wcache, rows[:0]),
                t_code,
                r_code,
                MODE_CACHED,
            )
        else:
            forces_at(
                t1, t, p_newmark, lc, M, O, bufs, _whole(consts, W), t_code, r_code, MODE_STAT
            )
        if nt > 1:
            converged = _correct_par(state, O, consts, W, C, use)
        else:
            converged = _correct(0, n, state, O, consts, W, C, use)
        evals += 1
        if use and not converged:
            ctr[NM_MOVED] = moved_list(moved, mlist)
            if ctr[NM_TRANS] != stats[S_REBUILDS]:  # the lists changed: transpose anew
                transpose_pairs(nb_start, nb_j, W.tr_start, W.tr_i)
                ctr[NM_TRANS] = int(stats[S_REBUILDS])
    ctr[NM_LAST] = evals
    stats[S_LAST_EVALS] = evals
    ended = consts.track and book_ended(lc.hist, lc.hist_t, lc.whist, lc.whist_t, lc, state, M, ev)
    if not converged:
        stats[S_UNCONVERGED] += 1
    if nt > 1:
        _commit_par(state, O, consts, W)
    else:
        _commit(0, n, state, O, consts, W, consts.wout[0])
    _merge_watch(consts.watch, consts.wout, nt)
    return evals, ended


@jit_inline
def verlet_begin(t, state, consts):
    """Velocity Verlet drifts each step's positions in the pass that kicks the step
    before (``_kick_drift``), so between them the state is mid-step: x at t + dt, v and
    ω at the half step (``stats[S_DRIFTED]`` = 1).  A call's first step drifts here
    unless the call before returned mid-step (a list to grow, a failure), where the
    state is drifted already.  Returns t + dt, the time of x."""
    if consts.stats[S_DRIFTED] == 0:
        if consts.nt > 1:
            _drift_par(state, consts)
        else:
            _drift(0, state.x.shape[0], state, consts, consts.wout[0])
        _merge_watch(consts.watch, consts.wout, consts.nt)
        consts.stats[S_DRIFTED] = 1
    return t + consts.dt


@jit_inline
def verlet_step(t, lc, whole, D, consts, W, t_code, r_code):
    """Velocity Verlet (module docstring) from the drifted state: the forces at
    x(t + dt), then the kick; with ``whole`` (the driver returns or samples after this
    step), an event, or an overlap the driver will stop for, the state is left whole
    at t + dt (the kick alone: ``stats[S_DRIFTED]`` = 0), else the kick and the next
    step's drift in one pass."""
    C, state, M, O, bufs, ev = D.control, D.motion, D.model, D.outputs, D.bufs, D.events
    dt, nt, n = consts.dt, consts.nt, state.x.shape[0]
    # the force loop's state (MODE_VERLET): the half-step state and a_n, α_n, from
    # which it forms the dashpots' velocities and the displacements (``forces.motion``)
    p_verlet = Particles(
        state.x,
        state.v,
        state.w,
        state.a,
        state.al,
        state.radius,
        state.mass,
        state.inertia,
        state.mat,
    )
    forces_at(t + dt, t, p_verlet, lc, M, O, bufs, _whole(consts, W), t_code, r_code, MODE_VERLET)
    ended = consts.track and book_ended(lc.hist, lc.hist_t, lc.whist, lc.whist_t, lc, state, M, ev)
    if whole or ended or O.diag[D_OVERLAP] > C.max_overlap:
        if nt > 1:
            _kick_par(state, O, consts)
        else:
            _kick(0, n, state, O, consts)
        consts.stats[S_DRIFTED] = 0
    else:
        if nt > 1:
            _kick_drift_par(state, O, consts)
        else:
            _kick_drift(0, n, state, O, consts, consts.wout[0])
        _merge_watch(consts.watch, consts.wout, nt)
    return 1, ended


# ------------------------------------------------------------------ update loops
# Each works on particles i0 ≤ i < i1 of the records S (``Motion``), O (``Outputs``),
# K (``StepConsts``) and W (``NewmarkScratch``); the *_par forms split 0..N into
# ``K.nt`` chunks on as many threads (the loops are independent per particle, so race
# free and equal to the serial ones exactly).
# (A parallel region takes every field of each record it names as an argument of its
# own, Numba's parfor lowering expanding the tuples: no cost measurable against
# passing only the arrays used.  A record made by a call, not passed in, cannot enter
# a parallel region: ``contact.cells.build_pair_list_parallel``.)
# FLAT: the (N, 2) C-ordered arrays through flat views, indexed k = 2 i + c: a loop
# over the 2N entries (drift, prediction) LLVM vectorises, which it did not do over
# [i, c]; the kick loops over particles, reading 1/m once for both entries (both faster
# than over [i, c]: docs/benchmarks_history.md).  The same arithmetic,
# bit for bit.
# FROM0: each loop runs over views cut to its range, from index 0.  A loop from i0
# indexes with a signed i that LLVM cannot prove non-negative, so every access keeps
# Numba's negative-index wraparound (a compare and a select) and nothing vectorises:
# the two-thread drift took 26 µs at 10⁴ against 14.5 for one thread over 0..N (whose
# 0 LLVM sees once the call is inlined); over views, 9 µs.  (``i0 = max(i0, 0)`` does
# not help; a view does.)


@jit_update
def _drift(i0, i1, state, consts, out):
    """Verlet: half kick and drift, v += a dt/2, x += v dt (and the spin); ``out`` as
    ``_watch_range`` for the drifted state.  The force loop forms the dashpots'
    v_n + a_n dt = v + a dt/2 and the displacement v dt itself (MODE_VERLET; writing
    them here into four arrays it then read cost more).  Only a call's first step
    drifts here; the others in ``_kick_drift``.
    The (N, 2) arrays as flat views (``FLAT``), all cut to the range (``FROM0``)."""
    k0, k1 = 2 * i0, 2 * i1
    dt = consts.dt
    xf, vf, af = state.x.reshape(-1)[k0:k1], state.v.reshape(-1)[k0:k1], state.a.reshape(-1)[k0:k1]
    h = 0.5 * dt
    for k in range(xf.shape[0]):
        vk = vf[k] + h * af[k]
        vf[k] = vk
        xf[k] += dt * vk
    wr, alr, thr = state.w[i0:i1], state.al[i0:i1], state.th[i0:i1]
    for i in range(wr.shape[0]):
        wi = wr[i] + h * alr[i]
        wr[i] = wi
        thr[i] += dt * wi
    _watch_range(i0, i1, state.x, state.v, state.a, consts.x_build, consts.bounds, out)


@jit_parallel
def _drift_par(state, consts):
    """``_drift`` on ``K.nt`` threads."""
    nt = consts.nt
    for c in prange(nt):
        i0, i1 = chunk(c, nt, state.x.shape[0])
        _drift(i0, i1, state, consts, consts.wout[c])


@jit_kernel
def _watch_range(i0, i1, x, v, a, x_build, bounds, out):
    """out = (first particle out of bounds or not finite (-1: none), largest squared
    displacement since the build, speed², acceleration²) over i0 ≤ i < i1."""
    d2max = v2max = a2max = 0.0
    bad = -1
    x, v, a, x_build = x[i0:i1], v[i0:i1], a[i0:i1], x_build[i0:i1]  # (``FROM0``)
    for i in range(x.shape[0]):
        xi, yi = x[i, 0], x[i, 1]
        # written so that NaN fails it too
        if bad < 0 and not (bounds[0] <= xi <= bounds[1] and bounds[2] <= yi <= bounds[3]):
            bad = i0 + i
        ddx = xi - x_build[i, 0]
        ddy = yi - x_build[i, 1]
        d2max = max(d2max, ddx * ddx + ddy * ddy)
        v2max = max(v2max, v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1])
        a2max = max(a2max, a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1])
    out[0] = bad
    out[1] = d2max
    out[2] = v2max
    out[3] = a2max


@jit_kernel
def _merge_watch(watch, wout, nt):
    bad = -1
    d2max = v2max = a2max = 0.0
    for c in range(nt):
        if bad < 0 and wout[c, 0] >= 0:
            bad = int(wout[c, 0])
        d2max = max(d2max, wout[c, 1])
        v2max = max(v2max, wout[c, 2])
        a2max = max(a2max, wout[c, 3])
    _set_watch(watch, bad, d2max, v2max, a2max)


@jit_update
def _kick(i0, i1, state, O, consts):
    """Verlet: new accelerations and jerks, second half kick (a call's last step; the
    others kick in ``_kick_drift``).  The (N, 2) arrays as flat views, per particle
    (``FLAT``), cut to the range (``FROM0``)."""
    k0, k1 = 2 * i0, 2 * i1
    dt, inv_dt = consts.dt, consts.inv_dt
    ff, vf = O.force.reshape(-1)[k0:k1], state.v.reshape(-1)[k0:k1]
    af, bf = state.a.reshape(-1)[k0:k1], state.b.reshape(-1)[k0:k1]
    im_ = consts.inv_m[i0:i1]
    h = 0.5 * dt
    for i in range(im_.shape[0]):  # (13 µs at 10⁴ alone; a loop over k with inv_m[k >> 1]: 21.5)
        im = im_[i]
        for c in range(2):
            k = 2 * i + c
            an = ff[k] * im
            bf[k] = (an - af[k]) * inv_dt
            af[k] = an
            vf[k] += h * an
    tq, ii, bb_, al_, w_ = (
        O.torque[i0:i1],
        consts.inv_i[i0:i1],
        state.bb[i0:i1],
        state.al[i0:i1],
        state.w[i0:i1],
    )
    for i in range(tq.shape[0]):
        aa = tq[i] * ii[i]
        bb_[i] = (aa - al_[i]) * inv_dt
        al_[i] = aa
        w_[i] += h * aa


@jit_parallel
def _kick_par(state, O, consts):
    """``_kick`` on ``K.nt`` threads."""
    nt = consts.nt
    for c in prange(nt):
        i0, i1 = chunk(c, nt, state.v.shape[0])
        _kick(i0, i1, state, O, consts)


@jit_update
def _kick_drift(i0, i1, state, O, consts, out):
    """Verlet: ``_kick`` of this step and ``_drift`` of the next in one pass (the same
    arithmetic, bit for bit: v_{n+1} = v + a_{n+1} dt/2, then v_{n+3/2} = v_{n+1} +
    a_{n+1} dt/2 and x += v_{n+3/2} dt); ``out`` as ``_watch_range`` for the drifted
    state.  One pass over v, a, ω, α instead of two.  (The watch's maxima formed in the
    same loop instead of ``_watch_range`` after it, measured with the threaded list
    builds: 0.993x at 10⁴, 1.007x at 10⁶ on two threads; not kept.)  The (N, 2) arrays
    as flat views, per particle (``FLAT``), cut to the range (``FROM0``)."""
    k0, k1 = 2 * i0, 2 * i1
    dt, inv_dt = consts.dt, consts.inv_dt
    ff, vf, xf = O.force.reshape(-1)[k0:k1], state.v.reshape(-1)[k0:k1], state.x.reshape(-1)[k0:k1]
    af, bf = state.a.reshape(-1)[k0:k1], state.b.reshape(-1)[k0:k1]
    im_ = consts.inv_m[i0:i1]
    h = 0.5 * dt
    for i in range(im_.shape[0]):
        im = im_[i]
        for c in range(2):
            k = 2 * i + c
            an = ff[k] * im
            bf[k] = (an - af[k]) * inv_dt
            af[k] = an
            vk = (vf[k] + h * an) + h * an
            vf[k] = vk
            xf[k] += dt * vk
    tq, ii, bb_, al_, w_, th_ = (
        O.torque[i0:i1],
        consts.inv_i[i0:i1],
        state.bb[i0:i1],
        state.al[i0:i1],
        state.w[i0:i1],
        state.th[i0:i1],
    )
    for i in range(tq.shape[0]):
        aa = tq[i] * ii[i]
        bb_[i] = (aa - al_[i]) * inv_dt
        al_[i] = aa
        wi = (w_[i] + h * aa) + h * aa
        w_[i] = wi
        th_[i] += dt * wi
    _watch_range(i0, i1, state.x, state.v, state.a, consts.x_build, consts.bounds, out)


@jit_parallel
def _kick_drift_par(state, O, consts):
    """``_kick_drift`` on ``K.nt`` threads."""
    nt = consts.nt
    for c in prange(nt):
        i0, i1 = chunk(c, nt, state.x.shape[0])
        _kick_drift(i0, i1, state, O, consts, consts.wout[c])


@jit_update
def _predict(i0, i1, state, consts, W):
    """Newmark: the state at t + dt for the guess g (translation) and ga (rotation).
    The (N, 2) arrays as flat views (``FLAT``), cut to the range (``FROM0``)."""
    k0, k1 = 2 * i0, 2 * i1
    dt, h3, h6 = consts.dt, consts.h3, consts.h6
    xf, vf, af, gf = (
        state.x.reshape(-1)[k0:k1],
        state.v.reshape(-1)[k0:k1],
        state.a.reshape(-1)[k0:k1],
        W.g.reshape(-1)[k0:k1],
    )
    dxf, xpf, vpf = W.dx.reshape(-1)[k0:k1], W.xp.reshape(-1)[k0:k1], W.vp.reshape(-1)[k0:k1]
    for k in range(xf.shape[0]):
        dk = dt * vf[k] + h3 * af[k] + h6 * gf[k]
        dxf[k] = dk
        xpf[k] = xf[k] + dk
        vpf[k] = vf[k] + 0.5 * dt * (af[k] + gf[k])
    w, al, ga, dth, wp = state.w[i0:i1], state.al[i0:i1], W.ga[i0:i1], W.dth[i0:i1], W.wp[i0:i1]
    for i in range(w.shape[0]):
        dth[i] = dt * w[i] + h3 * al[i] + h6 * ga[i]
        wp[i] = w[i] + 0.5 * dt * (al[i] + ga[i])


@jit_parallel
def _predict_par(state, consts, W):
    """``_predict`` on ``K.nt`` threads."""
    nt = consts.nt
    for c in prange(nt):
        i0, i1 = chunk(c, nt, state.x.shape[0])
        _predict(i0, i1, state, consts, W)


@jit_update
def _predict_list(idx, state, consts, W):
    """``_predict`` for the particles ``idx`` only (the same arithmetic, bit for bit; per
    particle, where ``_predict``'s flat loop vectorises)."""
    dt, h3, h6 = consts.dt, consts.h3, consts.h6
    x, v, a, g, w, al, ga = state.x, state.v, state.a, W.g, state.w, state.al, W.ga
    dx, xp, vp, dth, wp = W.dx, W.xp, W.vp, W.dth, W.wp
    for q in range(idx.shape[0]):
        i = idx[q]
        for c in range(2):
            dk = dt * v[i, c] + h3 * a[i, c] + h6 * g[i, c]
            dx[i, c] = dk
            xp[i, c] = x[i, c] + dk
            vp[i, c] = v[i, c] + 0.5 * dt * (a[i, c] + g[i, c])
        dth[i] = dt * w[i] + h3 * al[i] + h6 * ga[i]
        wp[i] = w[i] + 0.5 * dt * (al[i] + ga[i])


@jit_kernel
def moved_list(moved, mlist):
    """The indices of the ``moved`` particles into ``mlist``; how many."""
    nm = 0
    for i in range(moved.shape[0]):
        if moved[i]:
            mlist[nm] = i
            nm += 1
    return nm


@jit_kernel
def active_rows(mlist, nb_start, nb_j, tr_start, tr_i, stamp, mark_r, mark_t, rows, touch):
    """What an incremental evaluation needs when the particles ``mlist`` moved: the rows
    to visit (each moved particle's own and those of the particles i < p that list a
    moved p; ``tr_start``/``tr_i`` from ``contact.cells.transpose_pairs``) into ``rows``,
    and every particle whose forces it may change (the moved ones and all their listed
    partners) into ``touch``.  ``mark_r``, ``mark_t`` (N,) int64 hold ``stamp`` for the
    particles already taken (a new stamp each call instead of clearing them).  Returns
    (rows, touched)."""
    nr = 0
    nt = 0
    for q in range(mlist.shape[0]):
        p = mlist[q]
        nt = _take(p, mark_t, stamp, touch, nt)
        nr = _take(p, mark_r, stamp, rows, nr)
        for k in range(nb_start[p], nb_start[p + 1]):
            nt = _take(nb_j[k], mark_t, stamp, touch, nt)
        for k in range(tr_start[p], tr_start[p + 1]):
            nt = _take(tr_i[k], mark_t, stamp, touch, nt)
            nr = _take(tr_i[k], mark_r, stamp, rows, nr)
    return nr, nt


@jit_inline
def _take(p, mark, stamp, out, cnt):
    """Append p to ``out`` (``cnt`` entries so far) unless ``mark[p]`` holds ``stamp``
    already; the new count."""
    if mark[p] == stamp:
        return cnt
    mark[p] = stamp
    out[cnt] = p
    return cnt + 1


@jit_inline
def _test_view(i0, i1, state, O, consts, W):
    """What newmark's test of particles i0 ≤ i < i1 reads and writes, cut to their range
    (``records.NewmarkTest``; ``FROM0``)."""
    return NewmarkTest(
        O.force[i0:i1],
        O.torque[i0:i1],
        O.pstat[i0:i1],
        consts.inv_m[i0:i1],
        consts.inv_i[i0:i1],
        state.radius[i0:i1],
        W.g[i0:i1],
        W.ga[i0:i1],
        consts.moved[i0:i1],
    )


@jit_update
def _correct(i0, i1, state, O, consts, W, C, active):
    """Newmark: compare the guess with F/m; True if every particle i0 ≤ i < i1 met its
    tolerance (``_correct_one``; ``C``: the ``Control`` record's atol, rtol).  Cut to
    the range (``FROM0``)."""
    converged = True
    T = _test_view(i0, i1, state, O, consts, W)
    gmag, atol, rtol = consts.gmag, C.atol, C.rtol
    for i in range(T.g.shape[0]):
        if not _correct_one(i, T, gmag, atol, rtol, active):
            converged = False
    return converged


@jit_update
def _correct_list(idx, state, O, consts, W, C):
    """``_correct`` (with the active set) over the particles ``idx`` only; the moved ones
    into ``W.mlist``.  Returns (converged, how many moved)."""
    converged = True
    nm = 0
    T = _test_view(0, state.x.shape[0], state, O, consts, W)
    gmag, atol, rtol, moved, mlist = consts.gmag, C.atol, C.rtol, consts.moved, W.mlist
    for q in range(idx.shape[0]):
        i = idx[q]
        if not _correct_one(i, T, gmag, atol, rtol, True):
            converged = False
        if moved[i]:
            mlist[nm] = i
            nm += 1
    return converged, nm


@jit_inline
def _correct_one(i, T, gmag, atol, rtol, active):
    """Newmark: compare particle i's guess with F/m (``T``: ``records.NewmarkTest``);
    True if it met its tolerance |Δa| + |Δα| r ≤ atol + rtol (max(|a|, |g|, Σ|F_c|/m) +
    |α| r) (|g| = ``gmag`` [m/s²]).  ``moved[i]`` says whether its contacts must be
    evaluated again: always, unless ``active``, where a particle whose guess moved by
    less than FREEZE of its tolerance keeps the forces of its contacts with other such
    particles."""
    force, torque, pstat, inv_m, inv_i = T.force, T.torque, T.pstat, T.inv_m, T.inv_i
    radius, g, ga, moved = T.radius, T.g, T.ga, T.moved
    ax = force[i, 0] * inv_m[i]
    ay = force[i, 1] * inv_m[i]
    aa = torque[i] * inv_i[i]
    # (square roots of sums of squares, not math.hypot: a library call that guards
    # against an overflow these values cannot reach, and is slow for it)
    ex, ey = ax - g[i, 0], ay - g[i, 1]
    err = math.sqrt(ex * ex + ey * ey) + abs(aa - ga[i]) * radius[i]
    # relative to the larger of g and the contact forces the particle feels
    scale = max(math.sqrt(ax * ax + ay * ay), gmag, pstat[i, 1] * inv_m[i])
    scale += abs(aa) * radius[i]
    tol = atol + rtol * scale
    # Every guess takes the new value, but the contacts of a particle whose guess
    # changed by less than FREEZE of its tolerance are not evaluated again: their
    # forces are those at its position and velocity of the iteration before, off by
    # about D Δa ≤ D FREEZE tol (D = pstat[i, 0] below; D/m ~ 0.1 in a dense bed),
    # a few per cent of the tolerance.
    # (Keeping such guesses unchanged instead made the next step's warm start worse:
    # 1 000 bed at rest, 3.2 evaluations a step against 1.4 without an active set.)
    moved[i] = err > FREEZE * tol or not active
    # Jacobi-relaxed update: a particle's own guess moves its contact forces by
    # about -D Δg (D = pstat[i, 0] = Σ S_n dt²/6 + c_n dt/2 over its contacts), so
    # the fixed point of g = F(g)/m is approached by Δg = (F/m - g)/(1 + D/m): the
    # contraction factor of a dense bed drops from ~2D/m to ~D/(m + D).
    relax = 1.0 / (1.0 + pstat[i, 0] * inv_m[i])
    g[i, 0] += (ax - g[i, 0]) * relax
    g[i, 1] += (ay - g[i, 1]) * relax
    ga[i] += (aa - ga[i]) * relax
    return err <= tol


@jit_parallel
def _correct_par(state, O, consts, W, C, active):
    """``_correct`` on ``K.nt`` threads (each range's result in ``W.conv``)."""
    nt, conv = consts.nt, W.conv
    for c in prange(nt):
        i0, i1 = chunk(c, nt, state.x.shape[0])
        conv[c] = _correct(i0, i1, state, O, consts, W, C, active)
    return conv.all()


@jit_kernel
def _commit(i0, i1, state, O, consts, W, out):
    """Newmark: take the step with a_{n+1} = F/m of the last evaluation (for a particle
    frozen by the active set too, so that pair forces still cancel: momentum is kept to
    round-off), set the jerk, and make the next step's first guess a_{n+1} + b dt;
    ``out`` as ``_watch_range``.  Cut to the range (``FROM0``)."""
    dt, inv_dt, h3, h6 = consts.dt, consts.inv_dt, consts.h3, consts.h6
    fo, to, im_, ii_ = O.force[i0:i1], O.torque[i0:i1], consts.inv_m[i0:i1], consts.inv_i[i0:i1]
    xr, vr, ar, br, gr = state.x[i0:i1], state.v[i0:i1], state.a[i0:i1], state.b[i0:i1], W.g[i0:i1]
    thr, wr, alr, bbr, gar = (
        state.th[i0:i1],
        state.w[i0:i1],
        state.al[i0:i1],
        state.bb[i0:i1],
        W.ga[i0:i1],
    )
    for i in range(gr.shape[0]):
        gr[i, 0] = fo[i, 0] * im_[i]
        gr[i, 1] = fo[i, 1] * im_[i]
        gar[i] = to[i] * ii_[i]
        for c in range(2):
            xr[i, c] += dt * vr[i, c] + h3 * ar[i, c] + h6 * gr[i, c]
            vr[i, c] += 0.5 * dt * (ar[i, c] + gr[i, c])
            br[i, c] = (gr[i, c] - ar[i, c]) * inv_dt
            ar[i, c] = gr[i, c]
            gr[i, c] = ar[i, c] + dt * br[i, c]
        thr[i] += dt * wr[i] + h3 * alr[i] + h6 * gar[i]
        wr[i] += 0.5 * dt * (alr[i] + gar[i])
        bbr[i] = (gar[i] - alr[i]) * inv_dt
        alr[i] = gar[i]
        gar[i] = alr[i] + dt * bbr[i]
    _watch_range(i0, i1, state.x, state.v, state.a, consts.x_build, consts.bounds, out)


@jit_parallel
def _commit_par(state, O, consts, W):
    """``_commit`` on ``K.nt`` threads."""
    nt = consts.nt
    for c in prange(nt):
        i0, i1 = chunk(c, nt, state.x.shape[0])
        _commit(i0, i1, state, O, consts, W, consts.wout[c])


@jit
def thread_buffers(nt, n, nw, nr, nb, ns, nstat):
    """Per-thread output buffers of ``evaluate_forces_parallel`` (``ThreadBuffers``; empty
    for one thread)."""
    m = nt if nt > 1 else 0
    ms = max(m - 1, 0)  # spill buffers: none for the last range
    return ThreadBuffers(
        np.zeros((ms, n, 2)),
        np.zeros((ms, n)),
        np.zeros((m, nw)),
        np.zeros((m, N_DIAG)),
        np.zeros((m, nr)),
        np.zeros((ms, nstat, 2)),
        np.zeros((m, 2, nb)),
        np.zeros((m, ns)),
        np.zeros((m, ns)),
        np.zeros((m, 2), np.int64),
    )


@jit_kernel
def forces_at(t_eval, t0, parts, L, M, O, bufs, I, t_code, r_code, mode):
    """One force evaluation (the records of ``forces.evaluate_forces``), on the threads
    ``bufs`` were made for (serial if none); incremental (``I``, ``Incremental``), models
    and mode (compile-time constants) as ``evaluate_forces``."""
    if bufs.wtb.shape[0] > 1:
        evaluate_forces_parallel(t_eval, t0, parts, L, M, O, I, bufs, t_code, r_code, mode)
    else:
        evaluate_forces(t_eval, t0, parts, L, M, O, I, t_code, r_code, mode)


@jit_inline
def _whole(consts, W):
    """The ``Incremental`` of an evaluation that is not incremental (no caches read or
    written).  (np.bool_: a literal False would compile the force loop once more.)"""
    return Incremental(consts.moved, np.bool_(False), W.cache0, W.wcache0, W.rows[:0])


@jit
def _settle_history(swapped, hist, hist_t, whist, whist_t, nb_start, wnb_start):
    """Leave the committed history in the caller's ``hist``/``whist`` arrays (it is in
    ``hist_t``/``whist_t`` when ``swapped``)."""
    if swapped:
        n = nb_start.shape[0] - 1
        hist[: nb_start[n]] = hist_t[: nb_start[n]]
        whist[: wnb_start[n]] = whist_t[: wnb_start[n]]
