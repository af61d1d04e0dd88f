"""The named records the compiled kernels take instead of positional tuples.

Each is a ``typing.NamedTuple`` of arrays and numbers: Numba compiles one as a tuple
(free to pass, fields read by name at compile time), Python builds one by keyword or
by position.  A kernel reads ``P.radius``, never ``P[5]``: a field added or moved
cannot silently shift another.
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
    tangential and rolling model codes (``models.TANGENTIAL``, ``ROLLING``), the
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
    model_t: int
    model_r: int
    v_reg: float
    eta_r: float
    dt: float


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
