"""The force loop: every contact force and moment at one evaluation state.

Both integrators call ``evaluate_forces``; the contact laws come from
``millsim.contact.models``.  Inputs are the state at which forces are evaluated
(x, v, ω), the displacement (dx, dθ) of every particle since the last committed
state (it drives the tangential and rolling springs), and the committed contact
history; the trial history is written to ``hist_t``/``whist_t`` and committed by
the integrator once per step (velocity Verlet, one evaluation a step, passes the
same arrays for both: every contact reads its history before writing it).

Tangential forces act at the contact point: lever arms r_i - δ/2 for a pair
(they add up to the centre distance) and r_i - δ for a wall (as LAMMPS), so a
charge rotating rigidly with the drum has exactly zero tangential velocity.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import prange

from millsim.config import jit, jit_inline, jit_kernel, jit_parallel
from millsim.contact.cells import cell_grid, near_segment, wall_frames, wall_grid
from millsim.contact.models import (
    H_DMAX,
    H_MR,
    H_UT,
    H_VIMP,
    ROLLING_CONSTANT,
    ROLLING_EPSD,
    normal_energy,
    normal_force,
    rolling_moment,
    tangential_force,
    tangential_stiffness,
)
from millsim.contact.pairs import (
    P_CN,
    P_CT,
    P_DF,
    P_ESTAR,
    P_GSTAR,
    P_KN,
    P_LAW,
    P_MD,
    P_MU_R,
    P_MU_S,
)
from millsim.contact.records import Contact, Incremental, Outputs, Spill
from millsim.contact.walls import (
    contact_point,
    place_segments,
    wall_angle,
    wall_omega,
)
from millsim.scenario.choices import NORMAL, ROLLING, TANGENTIAL

# Rates written by every evaluation (``rates``); the integrator integrates them over
# the step into its accumulators.
R_DAMP_N = 0  # power dissipated by the normal dashpots [W]
R_TANG = 1  # power taken by the tangential forces from the relative sliding [W]
R_ROLL = 2  # power taken by the rolling moments [W]
R_WALL = 3  # from here, per wall w: R_WALL + 2w power delivered by wall w [W],
#             R_WALL + 2w + 1 moment of the particles' forces on wall w [N m]

# Collision-energy histogram: bins of log10(E / J), 10 per decade, from 1e-12 J.
IMP_LOG_MIN = -12.0
IMP_PER_DECADE = 10.0
IMP_BINS = 140


def impact_bin_edges() -> np.ndarray:
    """Edges [J] of the collision-energy histogram bins."""
    return 10.0 ** (IMP_LOG_MIN + np.arange(IMP_BINS + 1) / IMP_PER_DECADE)


def n_rates(n_walls: int) -> int:
    return R_WALL + 2 * n_walls


@jit_kernel
def impact_bin(e):
    """Histogram bin of an impact energy e [J]."""
    if e <= 0.0:
        return 0
    b = int(math.floor((math.log10(e) - IMP_LOG_MIN) * IMP_PER_DECADE))
    return min(max(b, 0), IMP_BINS - 1)


# Tangential mass of a contact between spheres (I = 2/5 m r²):
# 1/m_t = 1/m_i + 1/m_j + r_i²/I_i + r_j²/I_j = 3.5/m*, and m_t = 2/7 m for a wall.
TANGENTIAL_MASS = 1.0 / 3.5

DMAX_MIN = 5e-324  # H_DMAX of a contact is at least this: H_DMAX = 0 marks a zero row


@jit_kernel
def trial_history(hist, hist_t, k, ut, mk, delta, vn):
    """Write contact k's trial history (springs, largest overlap, impact speed);
    True when the contact begins in this step."""
    hist_t[k, H_UT] = ut
    hist_t[k, H_MR] = mk
    if hist[k, H_DMAX] > 0.0:
        hist_t[k, H_DMAX] = max(hist[k, H_DMAX], delta)
        hist_t[k, H_VIMP] = hist[k, H_VIMP]
        return False
    hist_t[k, H_DMAX] = max(delta, DMAX_MIN)  # (> 0 even if d rounds to r_i + r_j)
    hist_t[k, H_VIMP] = vn
    return True


# Columns of the per-pair constants (``pair_constants``): what a listed pair's contact
# law needs of the two particles and that only changes with their radius, mass or
# inertia, computed when the lists are built instead of at every evaluation.
K_RSTAR = 0  # R* = r_i r_j / (r_i + r_j) [m]
K_MSTAR = 1  # m* = m_i m_j / (m_i + m_j) [kg]
K_IROLL = 2  # the rolling model's inertia [kg m²]: (1/I_i + 1/I_j)⁻¹ (constant),
#             (1/(I_i + m_i r_i²) + 1/(I_j + m_j r_j²))⁻¹ (epsd), 0 (none)
K_INVRMIN = 3  # 1 / min(r_i, r_j) [1/m] (the overlap ratio δ / min(r_i, r_j) without a division)
N_PAIRK = 4


@jit_kernel
def pair_constants(nb_start, nb_j, radius, mass, inertia, model_r, pk):
    """Fill ``pk[k]`` (K_*) for every listed pair k of the lists (nb_start, nb_j).

    Must run after every list build and whenever a radius, mass or inertia changes
    (the force loop reads these instead of the particles' own).  ``model_r``: the
    rolling model's code (``scenario.choices.ROLLING``).  ``pair_constants_rows``: of some rows.
    """
    pair_constants_rows(
        0, nb_start.shape[0] - 1, nb_start, nb_j, radius, mass, inertia, model_r, pk
    )


@jit_kernel
def pair_constants_rows(i0, i1, nb_start, nb_j, radius, mass, inertia, model_r, pk):
    """``pair_constants`` for the pairs of rows i0 ≤ i < i1."""
    for i in range(i0, i1):
        ri, mi, ii = radius[i], mass[i], inertia[i]
        ir = ii + mi * ri * ri
        for k in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[k]
            rj, mj, ij = radius[j], mass[j], inertia[j]
            pk[k, K_RSTAR] = ri * rj / (ri + rj)
            pk[k, K_MSTAR] = mi * mj / (mi + mj)
            pk[k, K_INVRMIN] = 1.0 / min(ri, rj)
            if model_r == ROLLING_CONSTANT:
                pk[k, K_IROLL] = ii * ij / (ii + ij)
            elif model_r == ROLLING_EPSD:
                jr = ij + mj * rj * rj
                pk[k, K_IROLL] = ir * jr / (ir + jr)
            else:
                pk[k, K_IROLL] = 0.0


# Columns of the per-contact caches of an incremental evaluation (newmark's later
# iterations): what each contact added to the outputs the last time it was evaluated.
# columns 0-7 (``_store8``, in this order): force on i (x, y) [N], moment on i [N m],
# moment on j [N m] (walls: on the wall about its centre), the rates R_DAMP_N, R_TANG,
# R_ROLL [W], abs(F_n) + abs(F_t) [N]; then
C_BIN = 8  # in contact: impact-energy bin if it began now, else -1; -2: not in contact
C_WGT = 9  # S_n dt²/6 + c_n dt/2 [kg] (pstat column 0)
C_WPOW = 10  # walls: power of the wall on the particle [W]
C_WEAR = 11  # walls: abrasive wear rate [W]
C_EIMP = 12  # walls: impact energy of a contact beginning now [J]
N_CACHE_PAIR = 10
N_CACHE_WALL = 13


# Indices of the per-evaluation diagnostics returned in ``diag``.
D_CONTACTS = 0  # number of contacts (pairs + walls)
D_OVERLAP = 1  # largest overlap / smaller radius
# Particles of the largest overlap (j = -1 - wall segment index): not kept by the force
# loop (tracking them cost it 5 %), found by ``largest_overlap`` when a run stops on it
# (-1 otherwise; the entries stay for the checkpoints' layout).
D_PAIR_I = 2
D_PAIR_J = 3
D_IMPACTS = 4  # writes into imp_pend and seg_imp (contacts that began; none: both are zero)
N_DIAG = 5

# What an evaluation computes besides forces and moments (the ``mode`` argument of the
# force loop, a compile-time constant like the model codes: each combination is its own
# compiled loop, with no branches for what it does not need).
MODE_PLAIN = 0  # forces only: no per-particle sums, no caches (pstat may be empty)
MODE_STAT = 1  # newmark: also ``pstat``
MODE_CACHED = 2  # newmark's active set: also every contact's contribution in the caches
MODE_VERLET = 3  # as MODE_PLAIN, P holding (x, v, ω, a, α) of velocity Verlet's half step
# (v = v_n + a_n dt/2, x = x_n + v dt): the loop forms the dashpots' velocity v + a dt/2
# and the displacement v dt of each particle from them, instead of reading them from
# four arrays a separate pass would write (``motion``)
MODE_SPARSE = 4  # an incremental MODE_CACHED evaluation over the listed rows only
# (``evaluate_rows``): newmark's later iterations, where few particles still move

NORMAL_HERTZ = NORMAL["hertz"]

# The (tangential, rolling) model pairs whose codes the force loop gets as compile-time
# constants, with the Hertz normal law: its own compiled loops, faster than the generic
# loop that reads the codes at run time and that every other pair runs (the branches on
# the codes fold away; docs/benchmarks.md).  Each pair listed costs a run
# that uses it about 50 s more compilation the first time (cached after).
SPECIALISED = frozenset({(TANGENTIAL["mindlin"], ROLLING["constant"])})


GENERIC = -1  # the loop code of the generic loop


def loop_codes(model_t: int, model_r: int, model_n: int = NORMAL_HERTZ) -> tuple[int, int]:
    """The (tangential, rolling) codes the force loop is compiled for: the pair itself if
    it is in SPECIALISED and the normal law is Hertz's (the specialised loops run Hertz
    only), else (GENERIC, GENERIC), the generic loop (which reads all three codes at
    run time)."""
    if model_n == NORMAL_HERTZ and (model_t, model_r) in SPECIALISED:
        return model_t, model_r
    return GENERIC, GENERIC


def model_codes(model) -> tuple[int, int]:
    """``loop_codes`` of a ``ForceModel`` (or ``scene.Model``)."""
    return loop_codes(int(model.model_t), int(model.model_r), int(model.model_n))


@jit_inline
def tangential_params(pair, mi, mj):
    """The tangential slot's parameters of the pair (mi, mj) (``models.tangential_force``):
    (G*, the Mindlin dashpot factor, the damping law's factor, μ_s, the M–D limit factor)."""
    return (
        pair[mi, mj, P_GSTAR],
        pair[mi, mj, P_CT],
        pair[mi, mj, P_DF],
        pair[mi, mj, P_MU_S],
        pair[mi, mj, P_MD],
    )


@jit_inline
def contact_law(model_n, model_t, model_r, pair, mi, mj, c, M, stat):
    """The four slots for one contact ``c`` (``records.Contact``), pair or wall alike.

    ``pair[mi, mj]`` the pair parameters (``contact.pairs.P_*``); ``M`` the
    ``ForceModel`` (v_reg, eta_r, dt).  With ``stat``, also the contact's coupling
    weight D = (S_n + S_t) dt²/6 + (c_n + c_t) dt/2 [kg] (newmark's relaxation and
    tolerance; else 0).  Returns (F_n, F_el [N], F_t [N], u_t [m], M [N m], M_k [N m], D).
    """
    delta, mstar, dt = c.delta, c.mstar, M.dt
    ca = math.sqrt(c.rstar * delta)  # Hertz contact radius a
    sam = math.sqrt(ca * mstar)  # the dashpots of Hertz and Mindlin go with sqrt(a m*)
    fn, fel, sn, cn = normal_force(
        model_n,
        delta,
        c.vn,
        ca,
        sam,
        mstar,
        pair[mi, mj, P_ESTAR],
        pair[mi, mj, P_KN],
        pair[mi, mj, P_CN],
    )
    ft, ut = tangential_force(model_t, c, fn, ca, sam, tangential_params(pair, mi, mj), M.v_reg, dt)
    mr, mk = rolling_moment(model_r, c, fn, sn, pair[mi, mj, P_MU_R], M.eta_r, dt)
    wgt = 0.0
    if stat:  # how strongly the contact ties the particles' accelerations
        st, ctc = tangential_stiffness(model_t, ca, sam, pair[mi, mj, P_GSTAR], pair[mi, mj, P_CT])
        wgt = (sn + st) * (dt * dt / 6.0) + (cn + ctc) * (0.5 * dt)
    return fn, fel, ft, ut, mr, mk, wgt


@jit_inline
def motion(verlet, v, w, dx, dth, i, dt):
    """Particle i's velocity, spin [m/s, 1/s] and displacement, rotation since the
    committed state [m, rad] as the contact laws take them: (v, ω, dx, dθ) as given,
    or with ``verlet`` (MODE_VERLET: v, w the half-step velocity and spin, dx, dth the
    accelerations a_n, α_n) v + a dt/2, ω + α dt/2, v dt, ω dt."""
    if verlet:
        h = 0.5 * dt
        return (
            v[i, 0] + h * dx[i, 0],
            v[i, 1] + h * dx[i, 1],
            w[i] + h * dth[i],
            dt * v[i, 0],
            dt * v[i, 1],
            dt * w[i],
        )
    return v[i, 0], v[i, 1], w[i], dx[i, 0], dx[i, 1], dth[i]


# The force loop's arguments travel in four named records (``engine.records``; free to
# pass: Numba compiles them as tuples, and the kernels run without reference
# counting): particles P (``Particles``; in MODE_VERLET see ``motion``), lists L
# (``Lists``), model M (``ForceModel``), outputs O (``Outputs``).


@jit_kernel
def evaluate_forces(t_eval, t0, parts, L, M, O, I, t_code, r_code, mode):
    """Fill ``force`` (N,2) [N], ``torque`` (N,) [N m] and ``wall_torque`` (W,) [N m].

    ``wall_torque[w]`` is the moment about the wall's centre of the forces and
    rolling moments the particles exert on wall w.  Wall positions are those at
    ``t_eval``; the wall rotation since ``t0`` drives the springs of wall contacts.
    Also written, for this evaluation only: ``rates`` (R_* above), ``pstat`` (N, 2)
    per particle: Σ (S_n dt²/6 + c_n dt/2) [kg] (how much its acceleration moves its
    contact forces within newmark's step, for the Jacobi-relaxed update) and
    Σ (abs(F_n) + abs(F_t)) [N] over its contacts (in MODE_STAT and MODE_CACHED only: the
    Verlet loop passes an empty one),
    ``imp_pend`` (2, IMP_BINS) contacts that begin now by
    impact energy ½ m* v_n² (row 0 particle–particle, row 1 particle–wall),
    ``seg_rate`` (S,) abrasive wear rate μ F_n abs(v_t) [W] and ``seg_imp`` (S,)
    impact energy [J] of the contacts beginning now, per wall segment.

    Incremental evaluation (``mode`` MODE_CACHED; ``I``, ``records.Incremental``): with
    caches ``I.cache`` (K, N_CACHE_PAIR) and ``I.wcache`` (KW, N_CACHE_WALL) every
    contact's contribution is stored; with ``I.rd`` set the outputs are not cleared and
    only the contacts of particles flagged in ``I.moved`` (N,) bool are evaluated again,
    their change added (the others' inputs are the same as at the last evaluation).
    The arguments P, L, M, O are the records above.  ``t_code``, ``r_code``: the tangential and
    rolling model codes (``scenario.choices.TANGENTIAL``, ``ROLLING``; -1: read
    ``M.model_t``, ``M.model_r`` and ``M.model_n`` at run time) and ``mode`` (MODE_*):
    passed as literals they are compile-time constants, each combination its own
    compiled loop (see SPECIALISED); from Python call ``compute_forces``.
    """
    x, mass = parts.x, parts.mass
    gravity, seg_local, seg_wall, seg_world = M.gravity, M.seg_local, M.seg_wall, M.seg_world
    wall_center, wall_w, wall_ramp = M.wall_center, M.wall_w, M.wall_ramp
    force, torque, wall_torque, diag, rates = O.force, O.torque, O.wall_torque, O.diag, O.rates
    pstat, imp_pend, seg_rate, seg_imp = O.pstat, O.imp_pend, O.seg_rate, O.seg_imp
    n = x.shape[0]
    if not I.rd:
        _start_sums(force, torque, mass, gravity)
        _clear(wall_torque, rates, pstat, imp_pend, seg_rate, seg_imp, diag)
        _clear_diag(diag)
    if seg_local.shape[0] > 0:
        place_segments(t_eval, seg_local, seg_wall, wall_center, wall_w, wall_ramp, seg_world)
    contact_range(
        np.int64(0), n, t_eval, t0, parts, L, M, O, _no_spill(n, O), I, t_code, r_code, mode
    )
    for wl in range(wall_torque.shape[0]):
        rates[R_WALL + 2 * wl + 1] = wall_torque[wl]


@jit_kernel
def evaluate_rows(t_eval, t0, parts, L, M, O, I, t_code, r_code):
    """The incremental evaluation of ``evaluate_forces`` (MODE_CACHED with ``rd``) over
    the rows ``I.rows`` (int64) only, on one thread: every contact of a row's particle i
    with a particle j > i where i or j is ``moved``, and the wall contacts of the moved
    ones.  Gives the outputs of the incremental evaluation over all rows when ``rows``
    holds every moved particle and every particle whose row lists one
    (``integrators.active_rows``); costs O(rows) instead of O(N)."""
    seg_local, seg_wall, seg_world = M.seg_local, M.seg_wall, M.seg_world
    if seg_local.shape[0] > 0:
        place_segments(t_eval, seg_local, seg_wall, M.wall_center, M.wall_w, M.wall_ramp, seg_world)
    n = O.force.shape[0]
    contact_range(
        np.int64(0), n, t_eval, t0, parts, L, M, O, _no_spill(n, O), I, t_code, r_code, MODE_SPARSE
    )
    rates, wall_torque = O.rates, O.wall_torque
    for wl in range(wall_torque.shape[0]):
        rates[R_WALL + 2 * wl + 1] = wall_torque[wl]


@jit_inline
def _no_spill(n, O):
    """The ``Spill`` of a force loop over all N particles on one thread: none."""
    return Spill(n, O.force[:0], O.torque[:0], O.pstat[:0])


@jit_kernel
def _clear_diag(diag):
    diag[D_CONTACTS] = 0.0
    diag[D_OVERLAP] = 0.0
    diag[D_PAIR_I] = -1.0
    diag[D_PAIR_J] = -1.0
    diag[D_IMPACTS] = 0.0


@jit_kernel
def _start_sums(force, torque, mass, gravity):
    """Start an evaluation's sums: force = m g [N], torque = 0 (for the particles of the
    arrays given: the parallel loop passes its range as views from index 0)."""
    # (g in locals: read in the loop, it might alias force, and the loop did not
    # vectorise: 6.5 against 2.8 µs at 10⁴)
    g0, g1 = gravity[0], gravity[1]
    for i in range(force.shape[0]):
        force[i, 0] = mass[i] * g0
        force[i, 1] = mass[i] * g1
    torque[:] = 0.0


@jit_kernel
def _clear(wall_torque, rates, pstat, imp_pend, seg_rate, seg_imp, diag):
    """Zero the outputs of an evaluation; ``imp_pend`` and ``seg_imp`` only if the last
    one wrote into them (``diag[D_IMPACTS]``, read before ``_clear_diag``): clearing and
    adding 280 impact bins that are zero in almost every step cost a small mill 4 %."""
    wall_torque[:] = 0.0
    rates[:] = 0.0
    pstat[:, :] = 0.0
    seg_rate[:] = 0.0
    if diag[D_IMPACTS] != 0.0:
        imp_pend[:, :] = 0.0
        seg_imp[:] = 0.0


@jit_parallel
def evaluate_forces_parallel(t_eval, t0, parts, L, M, O, I, bufs, t_code, r_code, mode):
    """``evaluate_forces`` on ``wtb.shape[0]`` threads, race free: thread c takes a
    contiguous range of particles i (with their pairs i < j and their wall contacts;
    ``range_start``) and writes the forces on its own particles directly; a pair's share for a j
    beyond its range goes to its spill buffers (fb (T-1,N,2), tb (T-1,N), cb (T-1,N,2)
    or (T-1,0,2) as ``pstat``: the last range has none; zero outside the range
    ``span[c]`` it touched, which is added in and zeroed again afterwards: with
    particles stored in spatial order only the rows near the range boundaries).  The
    small per-thread outputs (wtb (T,W), db (T,N_DIAG), rb (T,R), ib (T,2,B), srb (T,S),
    sib (T,S)) are summed in a fixed order; ``span`` (T,2) int64 is scratch.  Allocates
    nothing (the per-step kernels are compiled without reference counting).
    Results equal the serial ones to round-off.  ``I``, ``t_code``, ``r_code``, ``mode`` as in
    ``evaluate_forces``; ``bufs``: the ``ThreadBuffers`` (fb, tb, wtb, db, rb, cb, ib,
    srb, sib, span) from ``integrators.thread_buffers``."""
    x, mass = parts.x, parts.mass
    gravity, seg_local, seg_wall, seg_world = M.gravity, M.seg_local, M.seg_wall, M.seg_world
    wall_center, wall_w, wall_ramp = M.wall_center, M.wall_w, M.wall_ramp
    force, torque, wall_torque, diag, rates = O.force, O.torque, O.wall_torque, O.diag, O.rates
    pstat, imp_pend, seg_rate, seg_imp = O.pstat, O.imp_pend, O.seg_rate, O.seg_imp
    fb, tb, wtb, db, rb = bufs.fb, bufs.tb, bufs.wtb, bufs.db, bufs.rb
    cb, ib, srb, sib, span = bufs.cb, bufs.ib, bufs.srb, bufs.sib, bufs.span
    n = x.shape[0]
    nt = wtb.shape[0]
    if seg_local.shape[0] > 0:
        place_segments(t_eval, seg_local, seg_wall, wall_center, wall_w, wall_ramp, seg_world)
    nb_start, wnb_start = L.nb_start, L.wnb_start
    stat = pstat.shape[0] > 0
    rd = I.rd
    for c in prange(nt):
        i0, i1 = (
            range_start(nb_start, wnb_start, c, nt),
            range_start(nb_start, wnb_start, c + 1, nt),
        )
        if not rd:  # (views from index 0: integrators.FROM0)
            _start_sums(force[i0:i1], torque[i0:i1], mass[i0:i1], gravity)
            if stat:
                pstat[i0:i1] = 0.0
        _clear(wtb[c], rb[c], cb[0, :0], ib[c], srb[c], sib[c], db[c])
        # spill buffers: the last range spills nowhere (j > i), it is given the first's
        cs = min(np.int64(c), np.int64(nt - 2))
        _clear_diag(db[c])
        oc = Outputs(force, torque, wtb[c], db[c], rb[c], pstat, ib[c], srb[c], sib[c])  # its own
        span[c, 0], span[c, 1] = contact_range(
            i0,
            i1,
            t_eval,
            t0,
            parts,
            L,
            M,
            oc,
            Spill(i1, fb[cs], tb[cs], cb[cs]),
            I,
            t_code,
            r_code,
            mode,
        )
    lo, hi = n, 0
    for c in range(nt):
        if span[c, 0] < span[c, 1]:  # (an empty span is (split, split): the last one's
            lo = min(lo, span[c, 0])  # (N, N) made every add-in run to N, half the rows)
            hi = max(hi, span[c, 1])
    if hi - lo < SPILL_SERIAL:  # (the rows near the range boundaries: a parallel region
        for j in range(lo, hi):  # costs more than they do)
            _add_spill(j, nt, force, torque, pstat, fb, tb, cb, stat)
    else:
        for j in prange(lo, hi):
            _add_spill(j, nt, force, torque, pstat, fb, tb, cb, stat)
    if not rd:
        _clear(wall_torque, rates, pstat[:0], imp_pend, seg_rate, seg_imp, diag)
        _clear_diag(diag)
    for c in range(nt):
        wall_torque += wtb[c]
        rates += rb[c]
        seg_rate += srb[c]
        if db[c, D_IMPACTS] != 0.0:
            imp_pend += ib[c]
            seg_imp += sib[c]
            diag[D_IMPACTS] += db[c, D_IMPACTS]
        diag[D_CONTACTS] += db[c, D_CONTACTS]
        diag[D_OVERLAP] = max(diag[D_OVERLAP], db[c, D_OVERLAP])
    for wl in range(wall_torque.shape[0]):
        rates[R_WALL + 2 * wl + 1] = wall_torque[wl]


# Spill spans of fewer rows than this are added in on the calling thread.
SPILL_SERIAL = 4096


@jit_inline
def _add_spill(j, nt, force, torque, pstat, fb, tb, cb, stat):
    """Add row j of the spill buffers into the outputs (in a fixed order) and zero it."""
    fx = 0.0
    fy = 0.0
    tq = 0.0
    for c in range(nt - 1):
        fx += fb[c, j, 0]
        fy += fb[c, j, 1]
        tq += tb[c, j]
        fb[c, j, 0] = 0.0
        fb[c, j, 1] = 0.0
        tb[c, j] = 0.0
    force[j, 0] += fx
    force[j, 1] += fy
    torque[j] += tq
    if stat:
        for c in range(nt - 1):
            pstat[j, 0] += cb[c, j, 0]
            pstat[j, 1] += cb[c, j, 1]
            cb[c, j, 0] = 0.0
            cb[c, j, 1] = 0.0


@jit_kernel
def range_start(nb_start, wnb_start, c, nt):
    """First particle of range c of ``nt`` (the last: N) that split the particles into
    contiguous ranges with about as many listed pairs plus wall candidates each (equal
    numbers of particles left the first range of a settled bed 3 % more contacts and
    all the floor's wall contacts)."""
    n = nb_start.shape[0] - 1
    if c >= nt:
        return n
    target = c * (nb_start[n] + wnb_start[n]) // nt
    lo, hi = 0, n  # the smallest i with nb_start[i] + wnb_start[i] >= target
    while lo < hi:
        mid = (lo + hi) // 2
        if nb_start[mid] + wnb_start[mid] < target:
            lo = mid + 1
        else:
            hi = mid
    return lo


@jit_inline
def _pair_contacts(i0, i1, parts, L, M, O, sp, I, t_code, r_code, mode, acc):
    """``contact_range``'s pairs: rows i0 ≤ ir < i1 with their partners j > i, into ``O``
    (a j ≥ ``sp.split`` into the spill arrays); returns ``acc`` (slo, shi, ncont, worst,
    r_damp, r_tang, r_roll, nimp) updated and the end of the contacts begun in ``newk``."""
    specialised = t_code != GENERIC  # (a constant: LLVM keeps one branch of each below)
    model_t = t_code if specialised else M.model_t
    model_r = r_code if specialised else M.model_r
    model_n = NORMAL_HERTZ if specialised else M.model_n
    sparse = mode == MODE_SPARSE  # the rows in ``rows`` only
    stat = mode == MODE_STAT or mode == MODE_CACHED or sparse  # the per-particle sums in pstat
    wr = mode == MODE_CACHED or sparse  # store every contact's contribution
    verlet = mode == MODE_VERLET  # (P as ``motion`` says)
    rd = (I.rd and wr) or sparse  # and evaluate only what moved
    slo, shi, ncont, worst, r_damp, r_tang, r_roll, nimp = acc
    # (each half forms its constants from the compile-time codes, as the unsplit loop did)
    split, sf, st, sc = sp.split, sp.force, sp.torque, sp.pstat
    moved, cache, rows = I.moved, I.cache, I.rows
    x, v, w, dx, dth = parts.x, parts.v, parts.w, parts.dx, parts.dth
    radius, mat = parts.radius, parts.mat
    nb_start, nb_j, hist, hist_t, pk, newk = L.nb_start, L.nb_j, L.hist, L.hist_t, L.pk, L.newk
    pair, dt = M.pair, M.dt
    force, torque, pstat, imp_pend = O.force, O.torque, O.pstat, O.imp_pend
    nq = nb_start[i0]  # contacts begun now: newk[nb_start[i0]:nq] (a part per row range)
    usplit = np.uint64(split)  # (j < split with j unsigned and split signed compares as floats)
    # (unsigned rows, as the pairs below: no wraparound on the row's ~15 accesses)
    for ir in range(np.uint64(i0), np.uint64(i1)):
        i = np.uint64(rows[ir]) if sparse else ir
        # (unsigned material indices: no negative-index wraparound in pair[...])
        ri, mati = radius[i], np.uint64(mat[i])
        xi, yi = x[i, 0], x[i, 1]
        vxi, vyi, wri, dxi, dyi, dthi = motion(verlet, v, w, dx, dth, i, dt)
        still_i = rd and not moved[i]
        # particle i's sums stay in registers; j > i gets its share at once
        fxi = 0.0
        fyi = 0.0
        tqi = 0.0
        nci = 0.0
        fsi = 0.0
        # unsigned indices: Numba then skips the negative-index wraparound
        for k in range(np.uint64(nb_start[i]), np.uint64(nb_start[i + np.uint64(1)])):
            j = np.uint64(nb_j[k])
            if still_i and not moved[j]:
                continue  # same inputs as at the last evaluation
            ex = x[j, 0] - xi
            ey = x[j, 1] - yi
            rj = radius[j]
            rsum = ri + rj
            d2 = ex * ex + ey * ey
            if d2 >= rsum * rsum:
                if _out_of_contact(hist_t, cache, k, wr, rd, N_CACHE_PAIR):
                    continue
                # in contact at the last evaluation, no longer: take its share back
                fx = fy = ti = tj = pd = pt = pr = fmag = on = wgt = 0.0
                b = -1
            else:
                d = math.sqrt(d2)
                delta = rsum - d
                mj_ = np.uint64(mat[j])
                # R*, m* and the rolling inertia of the pair from the build (``pair_constants``:
                # three loads instead of six and a division every evaluation)
                rstar, mstar, iroll = pk[k, K_RSTAR], pk[k, K_MSTAR], pk[k, K_IROLL]
                inv_d = 1.0 / d
                nx, ny = ex * inv_d, ey * inv_d
                tx, ty = -ny, nx
                vxj, vyj, wrj, dxj, dyj, dthj = motion(verlet, v, w, dx, dth, j, dt)
                rvx = vxi - vxj
                rvy = vyi - vyj
                vn = rvx * nx + rvy * ny
                # lever arms to the contact point: rigid co-rotation gives v_t = 0 exactly
                li = ri - 0.5 * delta
                lj = rj - 0.5 * delta
                vt = rvx * tx + rvy * ty + wri * li + wrj * lj
                cp = Contact(
                    delta,
                    vn,
                    vt,
                    (dxi - dxj) * tx + (dyi - dyj) * ty + (dthi * li + dthj * lj),
                    dthi - dthj,
                    wri - wrj,
                    rstar,
                    mstar,
                    mstar * TANGENTIAL_MASS,
                    iroll,
                    iroll,  # (the inertia the rolling model in use takes)
                    hist[k, H_UT],
                    hist[k, H_MR],
                )
                fn, fel, ft, ut, mr, mk, wgt = contact_law(
                    model_n, model_t, model_r, pair, mati, mj_, cp, M, stat
                )
                b = -1
                if trial_history(hist, hist_t, k, ut, mk, delta, vn):
                    if wr:  # (the cache keeps each contact's bin)
                        b = impact_bin(0.5 * mstar * vn * vn)
                    else:  # binned after the loop (a log10 call here cost the loop 3 %)
                        newk[nq] = k
                        nq += 1
                fx = -fn * nx + ft * tx
                fy = -fn * ny + ft * ty
                ti = li * ft + mr
                tj = lj * ft - mr
                pd = (fn - fel) * vn
                pt = -ft * vt
                pr = -mr * (wri - wrj)
                fmag = abs(fn) + abs(ft)
                on = 1.0
                # (a multiply and a max: the division LLVM hoisted out of the former
                # `if delta > worst * min(ri, rj)` cost the loop 3 %, the indices 5 %)
                worst = max(worst, delta * pk[k, K_INVRMIN])
            if b >= 0:
                imp_pend[0, b] += 1.0
                nimp += 1.0
            if wr:  # keep this contribution; add only its change
                on, wgt = _store_bin_weight(cache, k, rd, b, on, wgt, imp_pend[0])
                fx, fy, ti, tj, pd, pt, pr, fmag = _store8(
                    cache, k, rd, (fx, fy, ti, tj, pd, pt, pr, fmag)
                )
            fxi += fx
            fyi += fy
            tqi += ti
            if j < usplit:
                force[j, 0] -= fx
                force[j, 1] -= fy
                torque[j] += tj
                if stat:
                    pstat[j, 0] += wgt
                    pstat[j, 1] += fmag
            else:  # another thread's particle
                sf[j, 0] -= fx
                sf[j, 1] -= fy
                st[j] += tj
                if stat:
                    sc[j, 0] += wgt
                    sc[j, 1] += fmag
                slo = min(slo, np.int64(j))
                shi = max(shi, np.int64(j) + 1)
            if stat:
                nci += wgt
                fsi += fmag
            r_damp += pd
            r_tang += pt
            r_roll += pr
            ncont += on
        force[i, 0] += fxi
        force[i, 1] += fyi
        torque[i] += tqi
        if stat:
            pstat[i, 0] += nci
            pstat[i, 1] += fsi
    return slo, shi, ncont, worst, r_damp, r_tang, r_roll, nimp, nq


@jit_inline
def _wall_contacts(i0, i1, t_eval, t0, parts, L, M, O, I, t_code, r_code, mode, acc):
    """The wall half of ``contact_range``: the contacts of rows i0 ≤ ir < i1 with their
    listed wall segments (at ``t_eval``, the walls turned since ``t0``), added into
    ``O``: forces, moments on particle and wall, the walls' power, wear and impacts per
    segment.  ``acc`` (ncont, worst, r_damp, r_tang, r_roll, nimp) as in
    ``_pair_contacts``; returns it updated."""
    specialised = t_code != GENERIC  # (a constant: LLVM keeps one branch of each below)
    model_t = t_code if specialised else M.model_t
    model_r = r_code if specialised else M.model_r
    model_n = NORMAL_HERTZ if specialised else M.model_n
    sparse = mode == MODE_SPARSE  # the rows in ``rows`` only
    stat = mode == MODE_STAT or mode == MODE_CACHED or sparse  # the per-particle sums in pstat
    wr = mode == MODE_CACHED or sparse  # store every contact's contribution
    verlet = mode == MODE_VERLET  # (P as ``motion`` says)
    rd = (I.rd and wr) or sparse  # and evaluate only what moved
    ncont, worst, r_damp, r_tang, r_roll, nimp = acc
    moved, wcache, rows = I.moved, I.wcache, I.rows
    x, v, w, dx, dth = parts.x, parts.v, parts.w, parts.dx, parts.dth
    radius, mass, inertia, mat = parts.radius, parts.mass, parts.inertia, parts.mat
    wnb_start, wnb_s, whist, whist_t = L.wnb_start, L.wnb_s, L.whist, L.whist_t
    pair = M.pair
    seg_wall, seg_next, seg_world, wall_center = M.seg_wall, M.seg_next, M.seg_world, M.wall_center
    wall_w, wall_ramp, wall_mat = M.wall_w, M.wall_ramp, M.wall_mat
    dt = M.dt
    force, torque, wall_torque, rates = O.force, O.torque, O.wall_torque, O.rates
    pstat, imp_pend, seg_rate, seg_imp = O.pstat, O.imp_pend, O.seg_rate, O.seg_imp
    wl_last = -1
    om = dphi = 0.0
    for ir in range(np.uint64(i0), np.uint64(i1)):  # (unsigned: as the pairs)
        i = np.uint64(rows[ir]) if sparse else ir
        k0, k1 = np.uint64(wnb_start[i]), np.uint64(wnb_start[i + np.uint64(1)])
        if k0 == k1 or (rd and not moved[i]):  # (most rows have no wall candidate)
            continue
        mati = np.uint64(mat[i])
        ri, mi = radius[i], mass[i]
        px, py = x[i, 0], x[i, 1]
        vxi, vyi, wri, dxi, dyi, dthi = motion(verlet, v, w, dx, dth, i, dt)
        for k in range(k0, k1):
            s = np.uint64(wnb_s[k])  # (unsigned: no wraparound on its segment rows)
            wl = seg_wall[s]
            ok, qx, qy = contact_point(px, py, seg_world, s, seg_next)
            ex = qx - px
            ey = qy - py
            d2 = ex * ex + ey * ey
            if not ok or d2 >= ri * ri or d2 == 0.0:
                if _out_of_contact(whist_t, wcache, k, wr, rd, N_CACHE_WALL):
                    continue
                fx = fy = ti = tw = pd = pt = pr = fmag = on = pw = wear = eimp = wgt = 0.0
                b = -1
            else:
                d = math.sqrt(d2)
                delta = ri - d
                inv_d = 1.0 / d
                nx, ny = ex * inv_d, ey * inv_d
                tx, ty = -ny, nx
                wm = np.uint64(wall_mat[wl])
                if wl != wl_last:  # Ω(t_eval) and the rotation since t0, once per wall run
                    om = wall_omega(t_eval, wall_w[wl], wall_ramp[wl])
                    dphi = wall_angle(t_eval, wall_w[wl], wall_ramp[wl]) - wall_angle(
                        t0, wall_w[wl], wall_ramp[wl]
                    )
                    wl_last = wl
                lx = qx - wall_center[wl, 0]
                ly = qy - wall_center[wl, 1]
                rvx = vxi + om * ly  # v_i - Ω ẑ×(q - c)
                rvy = vyi - om * lx
                vn = rvx * nx + rvy * ny
                vt = rvx * tx + rvy * ty + wri * d
                cw = Contact(
                    delta,
                    vn,
                    vt,
                    (dxi + dphi * ly) * tx + (dyi - dphi * lx) * ty + dthi * d,
                    dthi - dphi,
                    wri - om,
                    ri,
                    mi,
                    mi * 2.0 / 7.0,
                    inertia[i],
                    inertia[i] + mi * ri * ri,
                    whist[k, H_UT],
                    whist[k, H_MR],
                )
                fn, fel, ft, ut, mr, mk, wgt = contact_law(
                    model_n, model_t, model_r, pair, mati, wm, cw, M, stat
                )
                b = -1
                eimp = 0.0
                if trial_history(whist, whist_t, k, ut, mk, delta, vn):
                    eimp = 0.5 * mi * vn * vn
                    b = impact_bin(eimp)
                fx = -fn * nx + ft * tx
                fy = -fn * ny + ft * ty
                ti = d * ft + mr
                tw = -(lx * fy - ly * fx + mr)
                pd = (fn - fel) * vn
                pt = -ft * vt
                pr = -mr * (wri - om)
                # power of the wall on the particle: force times wall velocity, plus the
                # rolling moment's reaction turning with the wall
                pw = -fx * om * ly + fy * om * lx + mr * om
                wear = pair[mati, wm, P_MU_S] * max(fn, 0.0) * abs(vt)
                fmag = abs(fn) + abs(ft)
                on = 1.0
                worst = max(worst, delta / ri)
            if b >= 0:
                imp_pend[1, b] += 1.0
                nimp += 1.0
            if wr:
                if rd:
                    pw_old, wear_old, e_old = (
                        wcache[k, C_WPOW],
                        wcache[k, C_WEAR],
                        wcache[k, C_EIMP],
                    )
                else:
                    pw_old = wear_old = e_old = 0.0
                on, wgt = _store_bin_weight(wcache, k, rd, b, on, wgt, imp_pend[1])
                wcache[k, C_WPOW] = pw
                wcache[k, C_WEAR] = wear
                wcache[k, C_EIMP] = eimp
                fx, fy, ti, tw, pd, pt, pr, fmag = _store8(
                    wcache, k, rd, (fx, fy, ti, tw, pd, pt, pr, fmag)
                )
                pw -= pw_old
                wear -= wear_old
                eimp -= e_old
            seg_imp[s] += eimp
            force[i, 0] += fx
            force[i, 1] += fy
            torque[i] += ti
            wall_torque[wl] += tw
            r_damp += pd
            r_tang += pt
            r_roll += pr
            rates[R_WALL + 2 * wl] += pw
            seg_rate[s] += wear
            if stat:
                pstat[i, 0] += wgt
                pstat[i, 1] += fmag
            ncont += on
    return ncont, worst, r_damp, r_tang, r_roll, nimp


@jit_kernel
def contact_range(i0, i1, t_eval, t0, parts, L, M, O, sp, I, t_code, r_code, mode):
    """Add the contacts of particles i0 ≤ i < i1 (their pairs with j > i and their wall
    contacts) into the output arrays; ``seg_world`` holds the walls at ``t_eval``.
    ``pstat`` is filled in MODE_STAT and MODE_CACHED only (the newmark tolerance needs it).
    The share of a particle j ≥ ``sp.split`` goes to the spill arrays of ``sp``
    (``records.Spill``) instead of force, torque, pstat.  Returns the range [lo, hi) of
    the j spilled to (lo = hi = split if none).  Incremental evaluation (``I``,
    ``records.Incremental``) as in ``evaluate_forces``: every output gets the
    change of a contact's contribution, ``diag`` the change of the count and the
    largest overlap seen.  ``t_code``, ``r_code`` (``loop_codes``) and ``mode`` are
    compile-time constants, so LLVM drops every branch of the other models and modes
    from the loop (the generic loop, with the codes read at run time, was 1.2x slower
    on a settled bed): a specialised loop runs Hertz's normal law with the tangential
    and rolling laws ``t_code``, ``r_code``; GENERIC for both reads the three laws'
    codes from ``M``.  In MODE_SPARSE the rows visited are those in
    ``I.rows`` (int64; i0, i1 unused), incrementally as with ``rd``."""
    split, rows = sp.split, I.rows
    diag, rates = O.diag, O.rates
    sparse = mode == MODE_SPARSE
    wr = mode == MODE_CACHED or sparse
    if sparse:  # (the loops below run over ir in i0..i1, the row i = rows[ir])
        i0, i1 = np.int64(0), np.int64(rows.shape[0])
    slo = split
    shi = split
    ncont = 0.0
    worst = 0.0  # the largest overlap ratio
    r_damp = 0.0  # the rates, summed in registers
    r_tang = 0.0
    r_roll = 0.0
    nimp = 1.0 if wr else 0.0  # (an incremental evaluation may take impacts back)
    slo, shi, ncont, worst, r_damp, r_tang, r_roll, nimp, nq = _pair_contacts(
        i0,
        i1,
        parts,
        L,
        M,
        O,
        sp,
        I,
        t_code,
        r_code,
        mode,
        (slo, shi, ncont, worst, r_damp, r_tang, r_roll, nimp),
    )
    nb_start, newk, pk, hist_t, imp_pend = L.nb_start, L.newk, L.pk, L.hist_t, O.imp_pend
    for q in range(nb_start[i0], nq):  # the impact energies ½ m* v_n² of contacts begun now
        k = newk[q]
        imp_pend[0, impact_bin(0.5 * pk[k, K_MSTAR] * hist_t[k, H_VIMP] ** 2)] += 1.0
        nimp += 1.0
    ncont, worst, r_damp, r_tang, r_roll, nimp = _wall_contacts(
        i0,
        i1,
        t_eval,
        t0,
        parts,
        L,
        M,
        O,
        I,
        t_code,
        r_code,
        mode,
        (ncont, worst, r_damp, r_tang, r_roll, nimp),
    )
    rates[R_DAMP_N] += r_damp
    rates[R_TANG] += r_tang
    rates[R_ROLL] += r_roll
    diag[D_CONTACTS] += ncont
    diag[D_IMPACTS] += nimp
    diag[D_OVERLAP] = max(diag[D_OVERLAP], worst)
    return slo, shi


@jit_inline
def _out_of_contact(hist_t, cache, k, wr, rd, ncols):
    """Listed entry k is not in contact: clear its trial history and, when contributions
    are cached (``wr``), mark it so.  True when nothing more is to be done: no cache,
    not in contact at the last evaluation either, or a full evaluation (its cache row,
    ``ncols`` wide, is cleared); False when an incremental evaluation must take its old
    share back.  Inlined, with constant widths: a loop over the arrays' widths instead
    cost newmark 3-5 %."""
    # Stored only where not zero already (a pair apart for many steps then leaves its
    # cache line clean): every row the loop writes is zero or has H_DMAX > 0
    # (``trial_history``), so H_DMAX = 0 means the whole row is.
    if hist_t[k, H_DMAX] != 0.0:
        hist_t[k, H_UT] = 0.0
        hist_t[k, H_MR] = 0.0
        hist_t[k, H_DMAX] = 0.0
        hist_t[k, H_VIMP] = 0.0
    if not wr or (rd and cache[k, C_BIN] == -2.0):
        return True
    if not rd:
        for q in range(ncols):
            cache[k, q] = 0.0
        cache[k, C_BIN] = -2.0
        return True
    return False


@jit_inline
def _store_bin_weight(cache, k, rd, b, on, wgt, imp_row):
    """Store a contact's impact bin (-2 when not in contact) and coupling weight in
    ``cache[k]``; with ``rd`` take back the impact counted in ``imp_row`` at the last
    evaluation and return the changes of the contact count ``on`` and of ``wgt``."""
    if rd:
        ob = cache[k, C_BIN]
        if ob >= 0.0:
            imp_row[int(ob)] -= 1.0
        on_old = 1.0 if ob > -2.0 else 0.0
        wgt_old = cache[k, C_WGT]
    else:
        on_old = wgt_old = 0.0
    cache[k, C_BIN] = b if on > 0.0 else -2.0
    cache[k, C_WGT] = wgt
    return on - on_old, wgt - wgt_old


@jit_kernel
def _store8(cache, k, rd, vals):
    """Store a contact's contributions ``vals`` (8 floats) in columns 0-7 of ``cache[k]``;
    return them less the values stored there before if ``rd`` (else as they are)."""
    a0, a1, a2, a3, a4, a5, a6, a7 = vals
    if rd:
        o0, o1, o2, o3 = cache[k, 0], cache[k, 1], cache[k, 2], cache[k, 3]
        o4, o5, o6, o7 = cache[k, 4], cache[k, 5], cache[k, 6], cache[k, 7]
    else:
        o0 = o1 = o2 = o3 = o4 = o5 = o6 = o7 = 0.0
    cache[k, 0] = a0
    cache[k, 1] = a1
    cache[k, 2] = a2
    cache[k, 3] = a3
    cache[k, 4] = a4
    cache[k, 5] = a5
    cache[k, 6] = a6
    cache[k, 7] = a7
    return a0 - o0, a1 - o1, a2 - o2, a3 - o3, a4 - o4, a5 - o5, a6 - o6, a7 - o7


@functools.cache
def _forces_kernel(t_code: int, r_code: int, mode: int):
    """``evaluate_forces`` for the codes of ``loop_codes`` (constants if in SPECIALISED,
    else -1: read at run time) and mode, callable from Python; kept in Numba's disk
    cache."""

    def run(t_eval, t0, parts, L, M, O, I):
        evaluate_forces(t_eval, t0, parts, L, M, O, I, t_code, r_code, mode)

    return jit_kernel(run)


def compute_forces(t_eval, t0, parts, L, M, O, moved, rd, cache, wcache) -> None:
    """``evaluate_forces`` from Python, in the mode the arrays ask for: caches with rows
    (an incremental evaluation; ``pstat`` must have rows too), else ``pstat`` with rows
    (its sums), else neither."""
    stat, cached = O.pstat.shape[0] > 0, cache.shape[0] > 0 or wcache.shape[0] > 0
    if cached and not (
        stat and cache.shape[0] == L.nb_j.shape[0] and wcache.shape[0] == L.wnb_s.shape[0]
    ):
        raise ValueError(
            "an incremental evaluation needs pstat rows and a cache row for "
            "every listed pair and wall candidate"
        )
    mode = MODE_CACHED if cached else (MODE_STAT if stat else MODE_PLAIN)
    I = Incremental(moved, bool(rd), cache, wcache, np.zeros(0, np.int64))
    _forces_kernel(*model_codes(M), mode)(t_eval, t0, parts, L, M, O, I)


@functools.cache
def _rows_kernel(t_code: int, r_code: int):
    """``evaluate_rows`` for the codes of ``loop_codes`` (as ``_forces_kernel``)."""

    def run(t_eval, t0, parts, L, M, O, I):
        evaluate_rows(t_eval, t0, parts, L, M, O, I, t_code, r_code)

    return jit_kernel(run)


def compute_rows(t_eval, t0, parts, L, M, O, moved, rows, cache, wcache) -> None:
    """``evaluate_rows`` from Python (the caches as ``compute_forces`` with ``rd``)."""
    I = Incremental(moved, True, cache, wcache, rows)
    _rows_kernel(*model_codes(M))(t_eval, t0, parts, L, M, O, I)


@jit
def contact_energy(pair, mi, mj, delta, rstar):
    """Elastic energy [J] of the normal spring of a contact between materials mi, mj at
    overlap δ [m] (R* [m]; a wall: r_i) under the pair's law (``models.normal_energy``)."""
    return normal_energy(
        int(pair[mi, mj, P_LAW]), delta, rstar, pair[mi, mj, P_ESTAR], pair[mi, mj, P_KN]
    )


@jit
def elastic_energy(parts, L, M):
    """Σ of the normal springs' energy (``contact_energy``; Hertz 8/15 E* sqrt(R*) δ^{5/2})
    over all current contacts [J]: the particles' x, radius and material of ``parts``, the
    lists of ``L``, the pair table and the walls of ``M`` (``ForceModel``, ``seg_world``
    placed at this time)."""
    x, radius, mat, pair = parts.x, parts.radius, parts.mat, M.pair
    nb_start, nb_j, wnb_start, wnb_s = L.nb_start, L.nb_j, L.wnb_start, L.wnb_s
    seg_world, seg_next, wall_mat, seg_wall = M.seg_world, M.seg_next, M.wall_mat, M.seg_wall
    e = 0.0
    for i in range(x.shape[0]):
        for k in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[k]
            d = math.hypot(x[j, 0] - x[i, 0], x[j, 1] - x[i, 1])
            rsum = radius[i] + radius[j]
            if d < rsum:
                rstar = radius[i] * radius[j] / rsum
                e += contact_energy(pair, mat[i], mat[j], rsum - d, rstar)
        for k in range(wnb_start[i], wnb_start[i + 1]):
            s = wnb_s[k]
            ok, qx, qy = contact_point(x[i, 0], x[i, 1], seg_world, s, seg_next)
            if ok:
                d = math.hypot(qx - x[i, 0], qy - x[i, 1])
                if d < radius[i]:
                    e += contact_energy(
                        pair, mat[i], wall_mat[seg_wall[s]], radius[i] - d, radius[i]
                    )
    return e


@jit
def largest_overlap(x, radius, nb_start, nb_j, wnb_start, wnb_s, seg_world, seg_next):
    """The largest overlap ratio δ / min(r_i, r_j) of the current contacts (pairs and
    wall contacts, δ / r_i), with its particle i and partner j (-1 - segment index for
    a wall); (0, -1, -1) without contacts.  ``seg_world`` as placed at this time."""
    worst, wi, wj = 0.0, -1, -1
    for i in range(x.shape[0]):
        for k in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[k]
            d = math.hypot(x[j, 0] - x[i, 0], x[j, 1] - x[i, 1])
            q = (radius[i] + radius[j] - d) / min(radius[i], radius[j])
            if q > worst:
                worst, wi, wj = q, i, j
        for k in range(wnb_start[i], wnb_start[i + 1]):
            s = wnb_s[k]
            ok, qx, qy = contact_point(x[i, 0], x[i, 1], seg_world, s, seg_next)
            if ok:
                q = (radius[i] - math.hypot(qx - x[i, 0], qy - x[i, 1])) / radius[i]
                if q > worst:
                    worst, wi, wj = q, i, -1 - s
    return worst, wi, wj


@jit
def isolated(t, x, radius, gap, M, R):
    """True for particles farther than ``gap`` [m] from every other particle and segment
    at time ``t`` [s] (``M``: ``ForceModel``, its ``seg_world`` placed at t; ``R``:
    ``Rebuild``, its wall-segment grid).

    Pairs via a cell grid (cells at least 2 r_max + gap wide), a particle found near
    another marking both; segments via each wall's segment grid in its body frame
    (``cells.near_segment``), for the particles no other particle is near.
    """
    n = x.shape[0]
    out = np.ones(n, np.bool_)
    if n == 0:
        return out
    G = cell_grid(x, radius, gap)
    nx, ny, head, nxt, cxs, cys = G.nx, G.ny, G.head, G.nxt, G.cx, G.cy
    nw = M.wall_center.shape[0]
    WG = wall_grid(M, R)
    frames = wall_frames(t, WG)
    for i in range(n):
        if not out[i]:  # (found near an earlier particle: the test is symmetric)
            continue
        cx, cy = cxs[i], cys[i]
        for jy in range(max(cy - 1, 0), min(cy + 2, ny)):
            for jx in range(max(cx - 1, 0), min(cx + 2, nx)):
                j = head[jy * nx + jx]
                while j >= 0 and out[i]:
                    if j != i:
                        cut = radius[i] + radius[j] + gap
                        if (x[j, 0] - x[i, 0]) ** 2 + (x[j, 1] - x[i, 1]) ** 2 < cut * cut:
                            out[i] = False
                            out[j] = False
                    j = nxt[j]
        for w in range(nw):
            if not out[i]:
                break
            if near_segment(x[i, 0], x[i, 1], radius[i] + gap, w, frames, WG):
                out[i] = False
    return out
