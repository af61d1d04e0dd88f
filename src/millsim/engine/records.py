"""The named records the time loop takes instead of positional tuples (the force
loop's own are ``contact.records``, imported here for the engine's modules).

Each is a ``typing.NamedTuple`` of arrays and numbers: Numba compiles one as a tuple
(free to pass, fields read by name at compile time), Python builds one by keyword or
by position.  A kernel reads ``P.radius``, never ``P[5]``: a field added or moved
cannot silently shift another.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# the force loop's records (``contact.records``), which the time loop's hold
from millsim.contact.records import (  # noqa: F401
    CellGrid,
    Contact,
    ForceModel,
    Incremental,
    ListArrays,
    Lists,
    Outputs,
    Particles,
    Spill,
    ThreadBuffers,
    WallGrid,
)


class Control(NamedTuple):
    """What a call of the time loop does (``integrators.advance``): the integrator
    (``scenario.choices.INTEGRATORS`` code), how many steps from step ``step0``, the largest
    overlap / smaller radius it accepts, newmark's rtol, atol [m/s²] and iteration
    limit, the threads and whether newmark uses its active set."""

    integrator: int
    nsteps: int
    step0: int
    max_overlap: float
    rtol: float
    atol: float
    max_iter: int
    nthreads: int
    active_set: bool


class Motion(NamedTuple):
    """The particles' state and constants as the time loop advances them: position x,
    velocity v, acceleration a, jerk b ((N,2) [m, m/s, m/s², m/s³]), angle th, spin w,
    angular acceleration al, angular jerk bb ((N,) [rad, 1/s, 1/s², 1/s³]), radius [m],
    mass [kg], inertia [kg m²], material index."""

    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    b: np.ndarray
    th: np.ndarray
    w: np.ndarray
    al: np.ndarray
    bb: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    mat: np.ndarray


class Rebuild(NamedTuple):
    """What the list check and build need: the skin [m], the positions and wall angles
    of the last build, the bounds (xmin, xmax, ymin, ymax) [m] a particle must stay in,
    each wall's largest radius about its centre [m] and the wall-segment grid
    (``contact.cells.wall_segment_grid``)."""

    skin: float
    x_build: np.ndarray
    phi_build: np.ndarray
    bounds: np.ndarray
    wall_rmax: np.ndarray
    wgrid_f: np.ndarray
    wgrid_i: np.ndarray
    cell_start: np.ndarray
    cell_seg: np.ndarray


class Accumulators(NamedTuple):
    """What the time loop adds up over the run: ``stats`` (``integrators.S_*``), the
    integrated rates ``acc`` [J] (``forces.R_*``), the collision spectrum ``imp_hist``
    (2, bins) and each wall segment's wear work and impact energy ``seg_wear`` (S,2)
    [J]."""

    stats: np.ndarray
    acc: np.ndarray
    imp_hist: np.ndarray
    seg_wear: np.ndarray


class MillSample(NamedTuple):
    """The mill's part of a series sample (``sampling.sample_row``): whether to take it,
    the axis (cx, cy) [m], the flight gap [m], the time the occupancy starts [s], the
    shell band r_band..r_shell [m], its bin width [deg], the occupancy it adds to, (B,
    bins): one row per block of ``block_dt`` [s] of the averaging window (the last row
    takes what comes after), so that the charge's shape has a standard error."""

    on: bool
    cx: float
    cy: float
    gap: float
    t_avg: float
    r_band: float
    r_shell: float
    bin_deg: float
    occ: np.ndarray
    block_dt: float


class Frames(NamedTuple):
    """The frames the time loop keeps itself: the state after every ``every`` steps
    counted from ``Samples.first`` and at ``Samples.last`` (0: none), into the slots of
    the buffers (``count[0]`` of them filled; ``step`` (F,) the absolute step of each,
    ``x``, ``v`` (F, N, 2), ``w``, ``th``, ``damage`` (F, N)).  Python takes them out at
    every return of the loop, before the particle set can change."""

    every: int
    step: np.ndarray
    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    th: np.ndarray
    damage: np.ndarray
    count: np.ndarray


class Samples(NamedTuple):
    """What the time loop records without returning to Python: series samples every
    ``every`` steps counted from step ``first`` and at step ``last`` (0: none), into the
    rows of ``sbuf`` (``scount[0]`` of them filled), with the mill's part ``mill``; and
    the ``frames``."""

    every: int
    first: int
    last: int
    sbuf: np.ndarray
    scount: np.ndarray
    mill: MillSample
    frames: Frames


class Events(NamedTuple):
    """When the time loop stops for Python (status EVENT): after the whole step
    ``stop_at`` (-1: none), when the rebuild count reaches ``rebuild_stop``, or, with
    ``track``, after a step in which a contact of a particle at or above its
    material's ``gate`` ended (``engine.store.book_ended``: every ended contact's
    compression energy, split by ``compliance``, into ``energy``; the gated ones' rows
    into ``ev_buf``, ``ev_count`` of them)."""

    stop_at: int
    rebuild_stop: int
    track: bool
    compliance: np.ndarray
    gate: np.ndarray
    energy: np.ndarray
    ev_buf: np.ndarray
    ev_count: np.ndarray


class Run(NamedTuple):
    """One call of the time loop (``integrators.advance``), as ``Simulation._kernel``
    makes it: its ``Control``, the state ``Motion``, the ``Lists``, the ``ForceModel``,
    the ``Rebuild`` record, the ``Outputs`` of the force loop, the ``Accumulators``, the
    ``ThreadBuffers``, the ``Samples`` and the ``Events``."""

    control: Control
    motion: Motion
    lists: Lists
    model: ForceModel
    rebuild: Rebuild
    outputs: Outputs
    acc: Accumulators
    bufs: ThreadBuffers
    samples: Samples
    events: Events


class StepConsts(NamedTuple):
    """What a call of the driver (``integrators.advance``) makes once for its steps:
    dt [s], 1/dt, dt²/3, dt²/6, |g| [m/s²], the threads of the update loops, 1/m,
    1/I, the list check's ``watch`` (``integrators.W_*``), the update loops' per-chunk
    watch ``wout`` (nt, 4), newmark's ``moved`` (N,) bool, the build positions and the
    bounds (``Rebuild``), ``stats`` and whether ended contacts are booked (``track``)."""

    dt: float
    inv_dt: float
    h3: float
    h6: float
    gmag: float
    nt: int
    inv_m: np.ndarray
    inv_i: np.ndarray
    watch: np.ndarray
    wout: np.ndarray
    moved: np.ndarray
    x_build: np.ndarray
    bounds: np.ndarray
    stats: np.ndarray
    track: bool


class NewmarkScratch(NamedTuple):
    """Newmark's scratch for a driver call (``integrators.newmark_scratch``; no rows for
    another integrator): the guesses g (N,2), ga (N,), the predicted state xp, vp, the
    displacements dx, dth and the spin wp, per-thread convergence ``conv``, the
    active set's caches (``forces.N_CACHE_*`` columns; ``cache0``, ``wcache0``: views
    of no rows, made once), its index scratch (moved list, rows, touched particles,
    their marks, the pair list by its second particle ``tr_start``, ``tr_i``), the
    counters ``ctr`` (``integrators.NM_*``) and whether the active set is on."""

    g: np.ndarray
    ga: np.ndarray
    xp: np.ndarray
    vp: np.ndarray
    dx: np.ndarray
    dth: np.ndarray
    wp: np.ndarray
    conv: np.ndarray
    cache: np.ndarray
    wcache: np.ndarray
    cache0: np.ndarray
    wcache0: np.ndarray
    mlist: np.ndarray
    rows: np.ndarray
    touch: np.ndarray
    mark_r: np.ndarray
    mark_t: np.ndarray
    tr_start: np.ndarray
    tr_i: np.ndarray
    ctr: np.ndarray
    active: bool


class NewmarkTest(NamedTuple):
    """What newmark's per-particle convergence test (``integrators._correct_one``) reads
    and writes, as views of the time loop's records over a range of particles: force
    (N,2) [N], torque [N m], pstat (N,2), 1/m, 1/I, radius [m], the guesses g (N,2)
    [m/s²] and ga [1/s²], and ``moved``."""

    force: np.ndarray
    torque: np.ndarray
    pstat: np.ndarray
    inv_m: np.ndarray
    inv_i: np.ndarray
    radius: np.ndarray
    g: np.ndarray
    ga: np.ndarray
    moved: np.ndarray
