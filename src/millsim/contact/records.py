"""The named records the force loop and the contact detection take.

Each is a ``typing.NamedTuple`` of arrays and numbers: Numba compiles one as a tuple
(free to pass, fields read by name at compile time), Python builds one by keyword or
by position.  A kernel reads ``P.radius``, never ``P[5]``: a field added or moved
cannot silently shift another.  The time loop's records are ``engine.records``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Particles(NamedTuple):
    """What the force loop sees of the particles: positions x (N,2) [m], the state's
    velocities v (N,2) [m/s] and spins w (N,) [1/s] as the contact laws take them, the
    displacement dx (N,2) [m] and rotation dth (N,) [rad] since the committed state,
    and the particles' constants.  In velocity Verlet's mode (``forces.MODE_VERLET``)
    v, w are the half-step velocity and spin and dx, dth the accelerations a_n, α_n
    (``forces.motion``)."""

    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    dx: np.ndarray
    dth: np.ndarray
    radius: np.ndarray  # [m]
    mass: np.ndarray  # [kg]
    inertia: np.ndarray  # [kg m²]
    mat: np.ndarray  # material index


class ListArrays(NamedTuple):
    """One contact list in CSR form, as its build takes it: the rows' starts ``start``
    (N+1,) int64, the ``key`` of each entry (the partner particle or the wall segment)
    and its ``hist`` (``models.H_*`` columns).  A build's scratch of the same shapes
    holds the rows' ends in ``start``."""

    start: np.ndarray
    key: np.ndarray
    hist: np.ndarray


class CellGrid(NamedTuple):
    """A linked-cell grid over the particles (``contact.cells.cell_grid``): nx × ny
    cells, ``head[c]`` the first particle of cell c = iy nx + ix, ``nxt[i]`` the one
    after i (-1 ends a cell), each particle's cell ``cx``, ``cy``."""

    nx: int
    ny: int
    head: np.ndarray
    nxt: np.ndarray
    cx: np.ndarray
    cy: np.ndarray


class WallGrid(NamedTuple):
    """The walls as the wall-list search sees them: the segments in world coordinates
    ``seg_world`` (S, 4) [m], each wall's centre [m], speed [rad/s] and ramp [s], and
    the segment grid fixed in each wall's body frame (``contact.cells.wall_segment_grid``:
    ``wgrid_f``, ``wgrid_i``, ``cell_start``, ``cell_seg``)."""

    seg_world: np.ndarray
    wall_center: np.ndarray
    wall_w: np.ndarray
    wall_ramp: np.ndarray
    wgrid_f: np.ndarray
    wgrid_i: np.ndarray
    cell_start: np.ndarray
    cell_seg: np.ndarray


class Lists(NamedTuple):
    """The pair list (CSR rows ``nb_start`` (N+1,), partners ``nb_j``), the wall list
    (``wnb_start``, segments ``wnb_s``), each with its committed and trial history
    (``hist``/``hist_t``, ``whist``/``whist_t``: ``models.H_*`` columns), the pair
    constants ``pk`` of the list (``forces.pair_constants``) and ``newk``, int64 scratch
    as long as ``nb_j``."""

    nb_start: np.ndarray
    nb_j: np.ndarray
    hist: np.ndarray
    hist_t: np.ndarray
    wnb_start: np.ndarray
    wnb_s: np.ndarray
    whist: np.ndarray
    whist_t: np.ndarray
    pk: np.ndarray
    newk: np.ndarray


class ForceModel(NamedTuple):
    """The contact model and the walls: the pair table ``pair`` (M, M, P_*), gravity
    (2,) [m/s²], the wall segments (local and world coordinates, owning wall, next
    vertex), each wall's centre [m], speed [rad/s], ramp [s] and material, the
    normal, tangential and rolling model codes (``scenario.choices.NORMAL``, ``TANGENTIAL``,
    ``ROLLING``; the damping law is in the pair table's dashpot factors), the
    regularisation speed v_reg [m/s], the rolling damping ratio eta_r and dt [s]."""

    pair: np.ndarray
    gravity: np.ndarray
    seg_local: np.ndarray
    seg_wall: np.ndarray
    seg_next: np.ndarray
    seg_world: np.ndarray
    wall_center: np.ndarray
    wall_w: np.ndarray
    wall_ramp: np.ndarray
    wall_mat: np.ndarray
    model_n: int
    model_t: int
    model_r: int
    v_reg: float
    eta_r: float
    dt: float


class Contact(NamedTuple):
    """One contact as the contact law takes it (``forces.contact_law``), pair or wall
    alike: the overlap δ [m], the normal and tangential relative speeds v_n, v_t [m/s],
    the tangential displacement Δu_t [m] and relative rotation Δθ_rel [rad] since the
    committed state, the relative spin ω_rel [rad/s]; the effective radius R* [m] and
    mass m* [kg], the tangential mass m_t [kg] (``tangential_coulomb``), the rolling
    inertias I_eff, I_r [kg m²] (``rolling_constant``, ``rolling_epsd``); the committed
    spring u_t [m] and rolling moment [N m] (a wall: R* = r_i, m* = m_i)."""

    delta: float
    vn: float
    vt: float
    dut: float
    dthr: float
    wrel: float
    rstar: float
    mstar: float
    mt: float
    ieff: float
    irol: float
    ut_old: float
    mr_old: float


class Outputs(NamedTuple):
    """What a force evaluation writes (``forces.evaluate_forces``): force (N,2) [N],
    torque (N,) [N m], wall_torque (W,) [N m], diag (``forces.D_*``), rates
    (``forces.R_*``) [W], pstat (N,2) (newmark's coupling [kg] and Σ|F_c| [N]; may be
    empty), imp_pend (2, bins), seg_rate (S,) [W], seg_imp (S,) [J]."""

    force: np.ndarray
    torque: np.ndarray
    wall_torque: np.ndarray
    diag: np.ndarray
    rates: np.ndarray
    pstat: np.ndarray
    imp_pend: np.ndarray
    seg_rate: np.ndarray
    seg_imp: np.ndarray


class Incremental(NamedTuple):
    """Newmark's incremental force evaluation (``forces.MODE_CACHED``, ``MODE_SPARSE``):
    the particles whose contacts are evaluated again ``moved`` (N,) bool, whether the
    caches are read ``rd`` (else the evaluation is whole and only writes them), every
    contact's last contribution ``cache`` (K, N_CACHE_PAIR) and ``wcache`` (KW,
    N_CACHE_WALL), and in MODE_SPARSE the rows visited ``rows`` (int64).  An evaluation
    that is not incremental passes empty caches and rows."""

    moved: np.ndarray
    rd: bool
    cache: np.ndarray
    wcache: np.ndarray
    rows: np.ndarray


class Spill(NamedTuple):
    """Where one range of the threaded force loop (``forces.contact_range``) writes the
    shares of the particles j ≥ ``split``: force (N,2) [N], torque (N,) [N m] and pstat
    (as ``Outputs.pstat``), its thread's spill buffers (none: ``split`` = N)."""

    split: int
    force: np.ndarray
    torque: np.ndarray
    pstat: np.ndarray


class ThreadBuffers(NamedTuple):
    """The threaded force loop's per-thread buffers (``integrators.thread_buffers``):
    spill buffers for forces ``fb`` (T-1,N,2), torques ``tb`` (T-1,N) and ``pstat``
    ``cb`` (T-1,N or 0,2), and per thread its wall torques ``wtb``, diagnostics ``db``,
    rates ``rb``, impacts ``ib``, wear rates ``srb``, impact energies ``sib``, and the
    span of rows it spilled to ``span`` (T,2) int64.  None of them rows for one thread."""

    fb: np.ndarray
    tb: np.ndarray
    wtb: np.ndarray
    db: np.ndarray
    rb: np.ndarray
    cb: np.ndarray
    ib: np.ndarray
    srb: np.ndarray
    sib: np.ndarray
    span: np.ndarray
