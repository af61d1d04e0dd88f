"""Changing the particle set mid-run: remove, append and reorder particles.

Every operation is an old→new index map (``old_to_new[i]`` the new index of old
particle i, -1 for a removed one) applied in one pass to every per-particle array
and, compiled, to the contact lists and their history (``remap_pairs``,
``remap_walls``): a pair listed between two surviving particles keeps its history
row exactly; a pair whose two particles swap order (i < j is the list's
convention) keeps it too, with the rolling spring's moment negated (it is the
moment on the first particle; the tangential elongation is the same seen from
either side).  Ids are stable: a new particle gets the next id, never one used.

The spatial orders sort particles by the cells of a grid laid over them, row by row
(``row_order``, what ``simulation.reorder_every`` uses) or along a Morton (Z) curve
(``morton_order``, measured slower: docs/benchmarks.md): neighbours in space become
neighbours in memory, and the threads' equal index ranges compact regions of space.
"""

from __future__ import annotations

import math

import numpy as np

from millsim.config import jit, jit_kernel
from millsim.contact.forces import K_MSTAR, K_RSTAR, contact_energy
from millsim.contact.models import H_DMAX, H_MR, H_VIMP, N_HIST

# the columns of ``Events.gate`` (one row a material): a contact end is recorded for a
# particle whose accumulated energy is at least G_ABS + G_SPEC × its mass [J] (inf: not
# tracked), and whose share of that contact is at least G_EVENT × mass / x [J], x its
# size by mass (diameter of a sphere of density G_RHO): Vogel & Peukert's threshold
# x W_min [J m/kg] per stressing event
G_ABS, G_SPEC, G_EVENT, G_RHO = 0, 1, 2, 3
N_GATE = 4
# the columns of ``Events.ev_buf``: the particle, its partner (j, or -1 - segment), its
# share of the compression energy [J], δ_max [m], its share of ½ m* v_n² at first touch [J]
N_EVENT = 5


@jit
def remap_pairs(old_to_new, n_new, start, key, hist, new_start, new_key, new_hist):
    """The pair list (CSR rows i, keys j > i, ``hist`` rows) in the new indices: every
    pair of two survivors in row min(a, b) with key max(a, b), its history copied (the
    rolling moment H_MR negated where the two swap order), rows in the order of the
    old list.  ``new_start`` (n_new + 1,), ``new_key``, ``new_hist`` as long as the
    old ones.  Returns the number of pairs kept."""
    n_old = start.shape[0] - 1
    new_start[:] = 0
    for i in range(n_old):
        a = old_to_new[i]
        if a < 0:
            continue
        for k in range(start[i], start[i + 1]):
            b = old_to_new[key[k]]
            if b >= 0:
                new_start[min(a, b) + 1] += 1
    for r in range(n_new):
        new_start[r + 1] += new_start[r]
    pos = new_start[:n_new].copy()
    for i in range(n_old):
        a = old_to_new[i]
        if a < 0:
            continue
        for k in range(start[i], start[i + 1]):
            b = old_to_new[key[k]]
            if b < 0:
                continue
            r = min(a, b)
            q = pos[r]
            pos[r] += 1
            new_key[q] = max(a, b)
            for c in range(N_HIST):
                new_hist[q, c] = hist[k, c]
            if a > b:
                new_hist[q, H_MR] = -hist[k, H_MR]
    return new_start[n_new]


@jit
def remap_walls(old_to_new, n_new, start, seg, hist, new_start, new_seg, new_hist):
    """The particle–segment list (CSR rows i) in the new indices: row a gets old row i's
    entries and history unchanged.  Returns the number of entries kept."""
    n_old = start.shape[0] - 1
    new_start[:] = 0
    for i in range(n_old):
        a = old_to_new[i]
        if a >= 0:
            new_start[a + 1] = start[i + 1] - start[i]
    for r in range(n_new):
        new_start[r + 1] += new_start[r]
    for i in range(n_old):
        a = old_to_new[i]
        if a < 0:
            continue
        q = new_start[a]
        for k in range(start[i], start[i + 1]):
            new_seg[q] = seg[k]
            for c in range(N_HIST):
                new_hist[q, c] = hist[k, c]
            q += 1
    return new_start[n_new]


@jit
def ended_by_removal(old_to_new, start, key, hist, radius, mat, pair, compliance, energy):
    """Book the compression energy of the contacts that a removal ends (one particle
    removed, the other kept) to the survivor, in the old indices (``energy`` (N,) [J],
    ``contact_shares``; ``pair`` the pair-parameter table)."""
    for i in range(start.shape[0] - 1):
        for k in range(start[i], start[i + 1]):
            j = key[k]
            dm = hist[k, H_DMAX]
            if dm <= 0.0 or (old_to_new[i] < 0) == (old_to_new[j] < 0):
                continue
            ri, rj = radius[i], radius[j]
            ei, ej = contact_shares(
                pair,
                mat[i],
                mat[j],
                dm,
                ri * rj / (ri + rj),
                compliance[mat[i]],
                compliance[mat[j]],
            )
            if old_to_new[i] >= 0:
                energy[i] += ei
            else:
                energy[j] += ej


@jit_kernel
def contact_shares(pair, mi, mj, dmax, rstar, ci, cj):
    """The compression energy a contact between materials mi, mj has taken up: the
    elastic energy at its largest overlap δ_max [m] (``forces.contact_energy``; Hertz
    8/15 E* sqrt(R*) δ_max^{5/2}) [J], split between the two bodies in proportion to
    their compliances c = (1 - ν²)/E [1/Pa] (each body's share of the overlap,
    docs/model.md §5).  Returns (E_i, E_j) [J]."""
    e = contact_energy(pair, mi, mj, dmax, rstar)
    if ci + cj <= 0.0:
        return 0.5 * e, 0.5 * e
    ei = e * (ci / (ci + cj))
    return ei, e - ei


def morton_order(x: np.ndarray, cell: float) -> np.ndarray:
    """The permutation (new index → old index) that sorts the particles at ``x`` (N, 2)
    [m] along a Morton (Z) curve of square cells ``cell`` [m] wide (the contact
    grid's), stable within a cell."""
    n = len(x)
    if n == 0:
        return np.zeros(0, np.int64)
    lo = x.min(axis=0)
    span = float((x.max(axis=0) - lo).max())
    cell = max(cell, span / 65535.0, 1e-300)
    q = np.minimum(((x - lo) / cell).astype(np.int64), 65535).astype(np.uint64)
    code = np.zeros(n, np.uint64)
    for b in range(16):
        bit = np.uint64(1 << b)
        code |= ((q[:, 0] & bit) << np.uint64(b)) | ((q[:, 1] & bit) << np.uint64(b + 1))
    return np.argsort(code, kind="stable").astype(np.int64)


def row_order(x: np.ndarray, cell: float) -> np.ndarray:
    """The permutation (new index → old index) that sorts the particles at ``x`` (N, 2)
    [m] by the cells ``cell`` [m] wide of a grid over them, row by row (y, then x),
    stable within a cell: the order LAMMPS's spatial sort and a bed built row by row
    have."""
    n = len(x)
    if n == 0:
        return np.zeros(0, np.int64)
    q = np.floor((x - x.min(axis=0)) / max(cell, 1e-300)).astype(np.int64)
    return np.lexsort((q[:, 0], q[:, 1])).astype(np.int64)


def map_of(perm: np.ndarray, n_old: int) -> np.ndarray:
    """The old→new map of a permutation or selection ``perm`` (new index → old index):
    -1 for old indices it leaves out."""
    old_to_new = np.full(n_old, -1, np.int64)
    old_to_new[perm] = np.arange(len(perm), dtype=np.int64)
    return old_to_new


@jit_kernel
def book_ended(committed, trial, wcommitted, wtrial, L, state, M, ev):
    """The records ``L`` (``Lists``: the pair and wall lists and the pair constants),
    ``state`` (``Motion``: radius, mass, material), ``M`` (``ForceModel``: the pair table, the
    walls' materials and segments) and ``ev`` (``Events``: compliance, gate, energy,
    ev_buf, ev_count).  At the end of a step, book every contact that ended in it
    (largest overlap H_DMAX > 0 in the ``committed`` history, 0 in the ``trial`` one):
    each body's share of its compression energy (``contact_shares``) is added to
    ``energy`` (N,) [J]; for a particle whose energy at the end of the step is at
    least its material's gate (``G_ABS``, ``G_SPEC``) and whose share of the contact
    passes the per-event gate (``G_EVENT``), a row (``N_EVENT`` columns) is added to
    ``ev_buf`` for each of its contacts that ended (``ev_count[0]`` rows filled; rows
    beyond its length are counted, not kept).  Returns whether a row was added."""
    nb_start, nb_j, pk, wnb_start, wnb_s = L.nb_start, L.nb_j, L.pk, L.wnb_start, L.wnb_s
    radius, mass, mat = state.radius, state.mass, state.mat
    pair, wall_mat, seg_wall = M.pair, M.wall_mat, M.seg_wall
    compliance, gate, energy, ev_buf, ev_count = (
        ev.compliance,
        ev.gate,
        ev.energy,
        ev.ev_buf,
        ev.ev_count,
    )
    q0 = ev_count[0]
    for i in range(nb_start.shape[0] - 1):
        mi = mat[i]
        for k in range(nb_start[i], nb_start[i + 1]):
            dm = committed[k, H_DMAX]
            if dm > 0.0 and trial[k, H_DMAX] == 0.0:
                j = nb_j[k]
                mj = mat[j]
                ei, ej = contact_shares(
                    pair, mi, mj, dm, pk[k, K_RSTAR], compliance[mi], compliance[mj]
                )
                energy[i] += ei
                energy[j] += ej
                imp = 0.5 * pk[k, K_MSTAR] * committed[k, H_VIMP] ** 2
                share = ei / (ei + ej) if ei + ej > 0.0 else 0.5
                if _passes(gate, mi, mass[i], ei):
                    _record(ev_buf, ev_count, i, j, ei, dm, share * imp)
                if _passes(gate, mj, mass[j], ej):
                    _record(ev_buf, ev_count, j, i, ej, dm, (1.0 - share) * imp)
        for k in range(wnb_start[i], wnb_start[i + 1]):
            dm = wcommitted[k, H_DMAX]
            if dm > 0.0 and wtrial[k, H_DMAX] == 0.0:
                s = wnb_s[k]
                mw = wall_mat[seg_wall[s]]
                ei, ew = contact_shares(pair, mi, mw, dm, radius[i], compliance[mi], compliance[mw])
                energy[i] += ei
                if _passes(gate, mi, mass[i], ei):
                    share = ei / (ei + ew) if ei + ew > 0.0 else 1.0
                    imp = 0.5 * mass[i] * wcommitted[k, H_VIMP] ** 2
                    _record(ev_buf, ev_count, i, -1 - s, ei, dm, share * imp)
    # keep the rows of particles whose energy, now that every ended contact of the
    # step is booked, has reached the gate (a breakage law decides nothing below it)
    q = q0
    for r in range(q0, min(ev_count[0], ev_buf.shape[0])):
        i = int(ev_buf[r, 0])
        if energy[i] >= gate[mat[i], G_ABS] + gate[mat[i], G_SPEC] * mass[i]:
            for c in range(N_EVENT):
                ev_buf[q, c] = ev_buf[r, c]
            q += 1
    if ev_count[0] <= ev_buf.shape[0]:
        ev_count[0] = q
    return ev_count[0] > q0


@jit_kernel
def _passes(gate, m, mass, e):
    """Whether a contact end whose share is ``e`` [J] of a particle of material m and
    ``mass`` [kg] passes the per-event gate: tracked, and e ≥ G_EVENT m / x."""
    if gate[m, G_ABS] == math.inf:
        return False
    if gate[m, G_EVENT] <= 0.0:
        return True
    x = (6.0 * mass / (math.pi * gate[m, G_RHO])) ** (1.0 / 3.0)
    return e >= gate[m, G_EVENT] * mass / x


@jit_kernel
def _record(ev_buf, ev_count, i, partner, e, dm, imp):
    q = ev_count[0]
    if q < ev_buf.shape[0]:
        ev_buf[q, 0] = i
        ev_buf[q, 1] = partner
        ev_buf[q, 2] = e
        ev_buf[q, 3] = dm
        ev_buf[q, 4] = imp
    ev_count[0] = q + 1
