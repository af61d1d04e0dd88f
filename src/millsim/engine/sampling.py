"""Series samples as rows of numbers, computed by one compiled function.

A sample of the default observers (``observers.EnergyObserver``, ``ContactObserver``,
``mill.observers.MillObserver``) needs a few passes over the state: sums of energy,
momentum and mass moments, the elastic energy of the contacts, the particles in
flight and the occupancy of the shell band.  ``sample_row`` computes them into one
row of ``ROW_*`` columns; the observers turn a row into their named values.  The time
loop calls it at every sample step (``integrators.advance``, its ``samp`` argument),
so that a run returns to Python at frames only; ``Simulation.sample`` calls it on the
state now.  One function for both: the series do not depend on which took them.
"""

from __future__ import annotations

import math

import numpy as np

from millsim.config import jit
from millsim.contact.forces import D_CONTACTS, D_OVERLAP, elastic_energy, isolated
from millsim.contact.walls import place_segments

ROW_TIME = 0
ROW_EKIN = 1  # Σ ½ m v² + ½ I ω² [J]
ROW_EPOT = 2  # −Σ m g·x [J]
ROW_PX = 3  # Σ m v [kg m/s]
ROW_PY = 4
ROW_MASS = 5  # Σ m [kg]
ROW_MX = 6  # Σ m (x − c) [kg m], c the mill axis (or the origin)
ROW_MY = 7
ROW_LZ = 8  # Σ m (x − c) × v + I ω about c [kg m²/s]
ROW_EEL = 9  # Σ 8/15 E* √R* δ^{5/2} [J]
ROW_FLIGHT = 10  # fraction of particles farther than ``gap`` from everything
ROW_CONTACTS = 11
ROW_OVERLAP = 12
ROW_HITS_PP = 13  # collisions so far (the collision spectrum's counts): particle–particle
ROW_HITS_PW = 14  # and particle–wall
ROW_ACC = 15  # then the accumulators (``Simulation.acc``), then the wall moments


def row_width(n_rates: int, n_walls: int) -> int:
    return ROW_ACC + n_rates + n_walls


@jit
def state_sums(x, v, w, mass, inertia, gravity, cx, cy):
    """One pass over the particles: (E_kin = Σ ½ m v² + ½ I ω², E_pot = −Σ m g·x,
    p_x, p_y [kg m/s], M [kg], Σ m (x − c)_x, Σ m (x − c)_y [kg m], L_z = Σ m (x − c) × v
    + I ω [kg m²/s] about the point c = (cx, cy))."""
    ek = 0.0
    ep = 0.0
    px = 0.0
    py = 0.0
    ms = 0.0
    mx = 0.0
    my = 0.0
    lz = 0.0
    gx, gy = gravity[0], gravity[1]
    for i in range(x.shape[0]):
        m = mass[i]
        vx, vy = v[i, 0], v[i, 1]
        rx, ry = x[i, 0] - cx, x[i, 1] - cy
        ek += 0.5 * (m * (vx * vx + vy * vy) + inertia[i] * w[i] * w[i])
        ep -= m * (x[i, 0] * gx + x[i, 1] * gy)
        px += m * vx
        py += m * vy
        ms += m
        mx += m * rx
        my += m * ry
        lz += m * (rx * vy - ry * vx) + inertia[i] * w[i]
    return ek, ep, px, py, ms, mx, my, lz


@jit
def bin_occupancy(x, radius, cx, cy, r_band, r_shell, bin_deg, occ):
    """Add to ``occ`` (one entry per ``bin_deg`` [deg] of angle about (cx, cy), a row of
    the blocks' occupancy) the area fraction the discs whose centres lie in the band
    r_band ≤ r ≤ r_shell [m] cover: π r² / bin area, bin area = ½ Δφ (r_shell² − r_band²)."""
    nb = occ.shape[0]
    area = np.zeros(nb)
    for i in range(x.shape[0]):
        rx, ry = x[i, 0] - cx, x[i, 1] - cy
        r = math.hypot(rx, ry)
        if r_band <= r <= r_shell:
            ang = math.degrees(math.atan2(ry, rx)) % 360.0
            area[min(int(ang / bin_deg), nb - 1)] += math.pi * radius[i] ** 2
    bin_area = 0.5 * math.radians(bin_deg) * (r_shell**2 - r_band**2)
    for k in range(nb):
        occ[k] += area[k] / bin_area


@jit
def sample_row(row, t, state, L, M, R, O, acc, imp_hist, mill):
    """Fill ``row`` with the sample at time ``t`` [s] of the state ``state`` (``Motion``: x,
    v, ω and the particles' constants), the lists ``L`` (``Lists``), the walls and model
    ``M`` (``ForceModel``; ``seg_world`` placed at t here) with their segment grid in
    ``R`` (``Rebuild``), the last evaluation's ``O`` (``Outputs``: diag, wall torques)
    the integrated rates ``acc`` [J] and the collision spectrum ``imp_hist`` (2, bins);
    ``mill`` (``MillSample``): with ``on`` the flight fraction (``gap`` [m]) and, from
    ``t_avg`` on, the occupancy of the band r_band..r_shell about (cx, cy) added into
    the row of ``occ`` of its block (``block_dt`` [s] from ``t_avg``)."""
    x, v, w, radius, mass, inertia = (
        state.x,
        state.v,
        state.w,
        state.radius,
        state.mass,
        state.inertia,
    )
    seg_local, seg_wall, seg_world = M.seg_local, M.seg_wall, M.seg_world
    wall_center, wall_w, wall_ramp, gravity = M.wall_center, M.wall_w, M.wall_ramp, M.gravity
    diag, wall_torque = O.diag, O.wall_torque
    on, cx, cy, gap, t_avg = mill.on, mill.cx, mill.cy, mill.gap, mill.t_avg
    r_band, r_shell, bin_deg, occ = mill.r_band, mill.r_shell, mill.bin_deg, mill.occ
    block_dt = mill.block_dt
    ek, ep, px, py, ms, mx, my, lz = state_sums(x, v, w, mass, inertia, gravity, cx, cy)
    place_segments(t, seg_local, seg_wall, wall_center, wall_w, wall_ramp, seg_world)
    row[ROW_TIME] = t
    row[ROW_EKIN] = ek
    row[ROW_EPOT] = ep
    row[ROW_PX] = px
    row[ROW_PY] = py
    row[ROW_MASS] = ms
    row[ROW_MX] = mx
    row[ROW_MY] = my
    row[ROW_LZ] = lz
    row[ROW_EEL] = elastic_energy(state, L, M)
    flight = 0.0
    n = x.shape[0]
    if on and n > 0:
        free = isolated(t, x, radius, gap, M, R)
        count = 0
        for i in range(n):
            if free[i]:
                count += 1
        flight = count / n
        if t >= t_avg:
            kb = min(int((t - t_avg) / block_dt), occ.shape[0] - 1) if block_dt > 0 else 0
            bin_occupancy(x, radius, cx, cy, r_band, r_shell, bin_deg, occ[kb])
    row[ROW_FLIGHT] = flight
    row[ROW_CONTACTS] = diag[D_CONTACTS]
    row[ROW_OVERLAP] = diag[D_OVERLAP]
    row[ROW_HITS_PP] = imp_hist[0].sum()
    row[ROW_HITS_PW] = imp_hist[1].sum()
    na = acc.shape[0]
    for k in range(na):
        row[ROW_ACC + k] = acc[k]
    for k in range(wall_torque.shape[0]):
        row[ROW_ACC + na + k] = wall_torque[k]
