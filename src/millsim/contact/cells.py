"""Contact detection: Verlet lists with a skin, built from a cell grid in O(N).

Particle pairs (i < j) whose gap is below ``skin`` are listed in CSR form
(``start[i]:start[i+1]`` indexes ``nbr``); particle–segment candidates likewise.
The grid is laid over the particles' bounding box with cells at least
2 r_max + skin wide, so any size ratio is found (small particles share a cell).
Lists are rebuilt when particles (plus walls) may have moved skin/2; each
contact's history moves with it to the new list, and each row lists the pairs in
contact at the build before the others.  Capacities are fixed: a build
that would overflow writes nothing and returns False; Python grows the buffers.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from millsim.config import jit, jit_inline, jit_kernel, jit_parallel
from millsim.contact.models import N_HIST
from millsim.contact.records import CellGrid, WallGrid
from millsim.contact.walls import segment_distance2, wall_angle

# The builds take the lists as ``engine.records.ListArrays`` (the list ``lst`` and the
# scratch ``scr`` of the same shapes), the grids as ``CellGrid`` and ``WallGrid``.


@jit_kernel
def _row_history(i, q0, q1, scr, lst, slot):
    """History rows q0 ≤ q < q1 of the new list in the scratch ``scr`` (row i, keys
    ``scr.key[q]``): each contact's row of the old list ``lst``, zero for a pair new to
    it.  ``slot`` (one entry per possible key, all -1) finds a key's old entry at once
    and is left all -1.  (A search of the old row per pair, copying by slices, with the
    history rows swapped along by the partition, took 1.1 ms of a 10⁴ build's 1.85; the
    search for pairs alone takes 0.72, the whole build now ~1.3.)"""
    new_key, new_hist = scr.key, scr.hist
    old_start, old_key, old_hist = lst.start, lst.key, lst.hist
    for m in range(old_start[i], old_start[i + 1]):
        slot[old_key[m]] = m
    for q in range(q0, q1):
        m = slot[new_key[q]]
        if m >= 0:
            for c in range(N_HIST):  # (the width as a constant: unrolled)
                new_hist[q, c] = old_hist[m, c]
        else:
            for c in range(N_HIST):
                new_hist[q, c] = 0.0
    for m in range(old_start[i], old_start[i + 1]):
        slot[old_key[m]] = -1


@jit
def cell_grid(x, radius, gap):
    """Linked-cell grid over the particles' bounding box: cells at least 2 r_max + gap
    wide and at most ~4N of them (memory linear in N).  Returns the ``CellGrid``."""
    n = x.shape[0]
    rmax = radius.max()
    xmin, xmax = x[:, 0].min(), x[:, 0].max()
    ymin, ymax = x[:, 1].min(), x[:, 1].max()
    h = 2.0 * rmax + gap
    area = (xmax - xmin + h) * (ymax - ymin + h)
    h = max(h, math.sqrt(area / (4.0 * n + 16.0)))
    nx = int((xmax - xmin) / h) + 1
    ny = int((ymax - ymin) / h) + 1
    head = np.full(nx * ny, -1, np.int64)
    nxt = np.empty(n, np.int64)
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    for i in range(n):
        ix = min(int((x[i, 0] - xmin) / h), nx - 1)
        iy = min(int((x[i, 1] - ymin) / h), ny - 1)
        cx[i] = ix
        cy[i] = iy
        c = iy * nx + ix
        nxt[i] = head[c]
        head[c] = i
    return CellGrid(nx, ny, head, nxt, cx, cy)


@jit_kernel
def _search_rows(i0, i1, x, radius, skin, G, scr, k0, k1):
    """The pairs (i, j > i) closer than ``skin`` of rows i0 ≤ i < i1 (grid ``G``), into
    the scratch's keys ``scr.key[k0:k1]`` from k0 (a row's pairs in contact first:
    ``_swap_keys``); ``scr.start[i]`` gets the end of row i.  Returns the entries the
    rows need (counting on past k1)."""
    nx, ny, head, nxt, cx, cy = G.nx, G.ny, G.head, G.nxt, G.cx, G.cy
    row_end, s_nbr = scr.start, scr.key
    k = k0
    for i in range(i0, i1):
        xi, yi, ri = x[i, 0], x[i, 1], radius[i]
        p = k  # the row's pairs in contact go first (``_swap_keys``)
        for jy in range(max(cy[i] - 1, 0), min(cy[i] + 2, ny)):
            for jx in range(max(cx[i] - 1, 0), min(cx[i] + 2, nx)):
                j = head[jy * nx + jx]
                while j >= 0:
                    if j > i:
                        rs = ri + radius[j]
                        cut = rs + skin
                        dx = x[j, 0] - xi
                        dy = x[j, 1] - yi
                        d2 = dx * dx + dy * dy
                        if d2 < cut * cut:
                            if k < k1:
                                s_nbr[k] = j
                                if d2 < rs * rs:
                                    if k != p:
                                        _swap_keys(s_nbr, k, p)
                                    p += 1
                            k += 1
                    j = nxt[j]
        row_end[i] = k
    return k - k0


# A build in ranges of rows (``build_pair_list``, ``build_wall_list`` and their parallel
# forms, one range per thread): range c of nt takes the rows ``chunk(c, nt, n)``,
# writes what it finds into its own part ``_room(c, nt, cap)`` of the scratch (the
# ends of its rows in ``row_end``), fills their history there from the old list, and
# the ranges are then placed one after the other (``_place_rows``): the same list as
# one range would give, entry for entry.  A range that outgrows its part makes the
# build ask for nt times its entries (``_fits``), so that every part fits once grown.


@jit_kernel
def chunk(c, nt, n):
    """Range c of nt equal ranges of 0..n: [i0, i1) (also the update loops' split)."""
    size = (n + nt - 1) // nt
    return min(n, c * size), min(n, (c + 1) * size)


@jit_kernel
def _room(c, nt, cap):
    return c * cap // nt, (c + 1) * cap // nt


@jit_kernel
def _history_rows(i0, i1, k0, scr, lst, slot):
    """The history of rows i0 ≤ i < i1 of a new list in the scratch (row i0 from k0,
    row i up to ``scr.start[i]``): each entry's row of the old list ``lst``, or zero."""
    q0 = k0
    for i in range(i0, i1):
        _row_history(i, q0, scr.start[i], scr, lst, slot)
        q0 = scr.start[i]


@jit_kernel
def _fits(nt, cap, cnt):
    """(ok, entries to ask for): ok if each range's ``cnt`` fits its part of the
    scratch; if not, nt times the largest range's, so that each part fits once grown."""
    total = 0
    worst = 0
    ok = True
    for c in range(nt):
        k0, k1 = _room(c, nt, cap)
        total += cnt[c]
        worst = max(worst, cnt[c])
        if cnt[c] > k1 - k0:
            ok = False
    return ok, total if ok else max(total, nt * worst)


@jit_kernel
def _place_rows(i0, i1, k0, kc, scr, lst):
    """Rows i0 ≤ i < i1 of a new list, found from k0 in the scratch ``scr``, into the
    list ``lst`` from entry kc: keys, history and the CSR starts."""
    row_end, s_key, s_hist = scr.start, scr.key, scr.hist
    start, key, hist = lst.start, lst.key, lst.hist
    m = row_end[i1 - 1] - k0 if i1 > i0 else 0
    for q in range(m):
        key[kc + q] = s_key[k0 + q]
        for c in range(N_HIST):
            hist[kc + q, c] = s_hist[k0 + q, c]
    if i1 > i0:
        start[i0] = kc
    for i in range(i0 + 1, i1):
        start[i] = row_end[i - 1] - k0 + kc


@jit
def _finish(n, cnt, scr, lst, nkeys):
    """The end of a build in one range (``cnt`` (1,) entries found in the scratch
    ``scr``): (ok, entries needed); on ok the history is filled (keys below ``nkeys``)
    and the list ``lst`` placed."""
    ok, need = _fits(1, lst.key.shape[0], cnt)
    if not ok:
        return False, need
    _history_rows(0, n, 0, scr, lst, np.full(nkeys, -1, np.int64))  # (the slot table)
    _place_rows(0, n, 0, 0, scr, lst)
    lst.start[n] = cnt[0]
    return True, need


@jit_parallel
def _finish_parallel(n, nt, cnt, scr, lst, nkeys):
    """``_finish`` for nt ranges, on as many threads."""
    cap = lst.key.shape[0]
    ok, need = _fits(nt, cap, cnt)
    if not ok:
        return False, need
    slot = np.full((nt, nkeys), -1, np.int64)
    for c in prange(nt):
        i0, i1 = chunk(c, nt, n)
        _history_rows(i0, i1, _room(c, nt, cap)[0], scr, lst, slot[c])
    kc = np.zeros(nt + 1, np.int64)
    for c in range(nt):
        kc[c + 1] = kc[c] + cnt[c]
    for c in prange(nt):  # (after every range's history: it reads the old list)
        i0, i1 = chunk(c, nt, n)
        _place_rows(i0, i1, _room(c, nt, cap)[0], kc[c], scr, lst)
    lst.start[n] = kc[nt]
    return True, need


@jit
def build_pair_list(x, radius, skin, lst, scr):
    """Rebuild the pair list into the scratch, then copy it back.

    x (N,2) [m], radius (N,) [m], skin [m]; ``lst`` (``ListArrays``: start (N+1,),
    keys (cap,), history (cap,H)) holds the current list and is replaced; ``scr`` is
    scratch of the same shapes (its start takes the rows' ends).  Returns (ok, number
    of entries needed).  ``build_pair_list_parallel``: the same list, on threads.
    """
    n = x.shape[0]
    if n == 0:
        lst.start[:] = 0
        return True, 0
    G = cell_grid(x, radius, skin)
    cnt = np.zeros(1, np.int64)
    cnt[0] = _search_rows(0, n, x, radius, skin, G, scr, 0, lst.key.shape[0])
    return _finish(n, cnt, scr, lst, n)


@jit_parallel
def build_pair_list_parallel(x, radius, skin, lst, scr, nt):
    """``build_pair_list`` in ``nt`` ranges of rows on as many threads (see ``chunk``)."""
    n = x.shape[0]
    cap = lst.key.shape[0]
    if n == 0:
        lst.start[:] = 0
        return True, 0
    G = cell_grid(x, radius, skin)
    nx, ny, head, nxt, cx, cy = G.nx, G.ny, G.head, G.nxt, G.cx, G.cy
    cnt = np.zeros(nt, np.int64)
    for c in prange(nt):
        i0, i1 = chunk(c, nt, n)
        k0, k1 = _room(c, nt, cap)
        # (the grid's arrays, not the record made by ``cell_grid``, enter the parallel
        # region: Numba's parfor lowering cannot rebuild a record returned by a call)
        cnt[c] = _search_rows(
            i0, i1, x, radius, skin, CellGrid(nx, ny, head, nxt, cx, cy), scr, k0, k1
        )
    return _finish_parallel(n, nt, cnt, scr, lst, n)


@jit_kernel
def transpose_pairs(nb_start, nb_j, tr_start, tr_i):
    """The pair list by its second particle: for every particle p, the rows i < p whose
    list holds p, in ``tr_i[tr_start[p]:tr_start[p + 1]]`` (ascending i; ``tr_start``
    (N+1,), ``tr_i`` at least as long as the listed pairs).  A counting sort: O(N + K),
    in place (``tr_start[p]`` is p's fill cursor, then shifted back to its start)."""
    n = nb_start.shape[0] - 1
    tr_start[:] = 0
    for k in range(nb_start[n]):
        tr_start[nb_j[k] + 1] += 1
    for p in range(n):
        tr_start[p + 1] += tr_start[p]
    for i in range(n):
        for k in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[k]
            tr_i[tr_start[j]] = i
            tr_start[j] += 1
    for p in range(n, 0, -1):  # (each cursor ended at the next one's start)
        tr_start[p] = tr_start[p - 1]
    tr_start[0] = 0


@jit_kernel
def _swap_keys(key, m, p):
    """Swap list entries m and p (before their history is filled).  The pair list's
    build swaps each pair in contact to the front of its row (the contacts keep their
    order, the others may not): the force loop then meets a row's contacts first and
    its pairs apart after them, a pattern the branch predictor follows better than the
    cell order (bed 1.01x at 10⁴, 1.14x at 10⁵, 1.07x at 10⁶; lab mill 0.99-1.02x; the
    same for the wall candidates cost the lab mill 4.5 %: docs/benchmarks.md, round 7)."""
    t = key[m]
    key[m] = key[p]
    key[p] = t


@jit_inline
def _body_cells(px, py, cut, w, frames, WG):
    """The cells of wall ``w``'s segment grid (``WG``) within ``cut`` [m] of the point
    (px, py), the point moved into the wall's body frame (at angle φ:
    ``frames[w]`` = (cos φ, sin φ)): (jx0, jx1, jy0, jy1, nx, first cell), the cells
    jx0 ≤ jx < jx1, jy0 ≤ jy < jy1 numbered first + jy nx + jx."""
    wgrid_f, wgrid_i = WG.wgrid_f, WG.wgrid_i
    c, sn = frames[w, 0], frames[w, 1]
    rx = px - WG.wall_center[w, 0]
    ry = py - WG.wall_center[w, 1]
    bx = c * rx + sn * ry  # rotate by -phi into the body frame
    by = -sn * rx + c * ry
    h = wgrid_f[w, 2]
    nx, ny, off = wgrid_i[w, 0], wgrid_i[w, 1], wgrid_i[w, 2]
    m = int(math.ceil(cut / h))
    cx = int(math.floor((bx - wgrid_f[w, 0]) / h))
    cy = int(math.floor((by - wgrid_f[w, 1]) / h))
    return max(cx - m, 0), min(cx + m + 1, nx), max(cy - m, 0), min(cy + m + 1, ny), nx, off


@jit_kernel
def _search_wall_rows(i0, i1, x, radius, skin, WG, frames, seen, scr, k0, k1):
    """The segments of ``WG`` (at the angles ``frames``, ``wall_frames``) closer than
    ``skin`` to particles i0 ≤ i < i1, into the scratch's keys from k0 as
    ``_search_rows``; ``seen`` (S,) marks the segments met for the current particle."""
    seg_world, cell_start, cell_seg = WG.seg_world, WG.cell_start, WG.cell_seg
    row_end, s_seg = scr.start, scr.key
    k = k0
    for i in range(i0, i1):
        cut = radius[i] + skin
        for w in range(WG.wall_center.shape[0]):
            jx0, jx1, jy0, jy1, nx, off = _body_cells(x[i, 0], x[i, 1], cut, w, frames, WG)
            for jy in range(jy0, jy1):
                for jx in range(jx0, jx1):
                    cell = off + jy * nx + jx
                    for q in range(cell_start[cell], cell_start[cell + 1]):
                        sg = cell_seg[q]
                        if seen[sg] == i:
                            continue
                        seen[sg] = i
                        if segment_distance2(x[i, 0], x[i, 1], seg_world, sg) < cut * cut:
                            if k < k1:
                                s_seg[k] = sg
                            k += 1
        row_end[i] = k
    return k - k0


@jit_kernel
def near_segment(px, py, cut, w, frames, WG):
    """Whether a segment of wall ``w`` of ``WG`` (at the angle of ``frames[w]``,
    ``wall_frames``) lies closer than ``cut`` [m] to the point (px, py): the cells of
    the wall's segment grid within ``cut`` of the point, moved into the body frame."""
    jx0, jx1, jy0, jy1, nx, off = _body_cells(px, py, cut, w, frames, WG)
    for jy in range(jy0, jy1):
        for jx in range(jx0, jx1):
            cell = off + jy * nx + jx
            for q in range(WG.cell_start[cell], WG.cell_start[cell + 1]):
                if segment_distance2(px, py, WG.seg_world, WG.cell_seg[q]) < cut * cut:
                    return True
    return False


@jit_inline
def wall_grid(M, R):
    """The ``WallGrid`` of the walls of ``M`` (``ForceModel``) and the segment grid of
    ``R`` (``Rebuild``)."""
    return WallGrid(
        M.seg_world,
        M.wall_center,
        M.wall_w,
        M.wall_ramp,
        R.wgrid_f,
        R.wgrid_i,
        R.cell_start,
        R.cell_seg,
    )


@jit
def wall_frames(t, WG):
    """(cos φ, sin φ) of every wall's angle φ at time ``t`` [s]: (W, 2)."""
    frames = np.empty((WG.wall_w.shape[0], 2))
    for w in range(WG.wall_w.shape[0]):
        phi = wall_angle(t, WG.wall_w[w], WG.wall_ramp[w])
        frames[w, 0], frames[w, 1] = math.cos(phi), math.sin(phi)
    return frames


@jit
def build_wall_list(x, radius, skin, t, lst, scr, WG):
    """Rebuild the particle–segment candidate list (gap below ``skin``) of the walls
    ``WG`` (``WallGrid``, its segments placed at time ``t`` [s]).

    Segments are binned once in a grid fixed in each wall's body frame
    (``wall_segment_grid``); a particle is moved into that frame and tested only
    against the segments of the cells within r + skin.  Same conventions as
    ``build_pair_list``; ``build_wall_list_parallel``: the same list, on threads.
    """
    n = x.shape[0]
    nseg = WG.seg_world.shape[0]
    frames = wall_frames(t, WG)
    cnt = np.zeros(1, np.int64)
    cnt[0] = _search_wall_rows(
        0, n, x, radius, skin, WG, frames, np.full(nseg, -1, np.int64), scr, 0, lst.key.shape[0]
    )
    return _finish(n, cnt, scr, lst, nseg)


@jit_parallel
def build_wall_list_parallel(x, radius, skin, t, lst, scr, WG, nt):
    """``build_wall_list`` in ``nt`` ranges of rows on as many threads (``chunk``)."""
    n = x.shape[0]
    cap = lst.key.shape[0]
    nseg = WG.seg_world.shape[0]
    frames = wall_frames(t, WG)
    cnt = np.zeros(nt, np.int64)
    seen = np.full((nt, nseg), -1, np.int64)
    for c in prange(nt):
        i0, i1 = chunk(c, nt, n)
        k0, k1 = _room(c, nt, cap)
        cnt[c] = _search_wall_rows(i0, i1, x, radius, skin, WG, frames, seen[c], scr, k0, k1)
    return _finish_parallel(n, nt, cnt, scr, lst, nseg)


def wall_segment_grid(
    seg_local: np.ndarray, seg_wall: np.ndarray, n_walls: int, h_min: float
) -> tuple[np.ndarray, ...]:
    """Bin every wall's segments in a grid fixed in its body frame (done once).

    Cells are at least ``h_min`` wide (and at most ~64 per side); a segment is
    registered in every cell whose centre lies within half a cell diagonal of it,
    which includes every cell it passes through.  Returns (wgrid_f (W,3): origin x,
    origin y, cell size; wgrid_i (W,3): nx, ny, first cell; cell_start; cell_seg).
    """
    wf = np.zeros((n_walls, 3))
    wi = np.zeros((n_walls, 3), np.int64)
    starts: list[np.ndarray] = []
    entries: list[np.ndarray] = []
    total = 0
    for w in range(n_walls):
        idx = np.nonzero(seg_wall == w)[0]
        pts = np.vstack([seg_local[idx, :2], seg_local[idx, 2:]])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        size = float((hi - lo).max())
        h = max(h_min, size / 64.0, 1e-12)
        nx = int((hi[0] - lo[0]) / h) + 1
        ny = int((hi[1] - lo[1]) / h) + 1
        wf[w] = (lo[0], lo[1], h)
        wi[w] = (nx, ny, total)
        centres = np.stack(
            np.meshgrid(lo[0] + (np.arange(nx) + 0.5) * h, lo[1] + (np.arange(ny) + 0.5) * h),
            axis=-1,
        ).reshape(-1, 2)
        p0 = seg_local[idx, :2]
        e = seg_local[idx, 2:] - p0
        d = centres[:, None, :] - p0[None, :, :]
        u = np.clip(np.sum(d * e, axis=2) / np.sum(e * e, axis=1), 0.0, 1.0)
        dist = np.linalg.norm(d - u[..., None] * e[None, :, :], axis=2)
        hit = dist <= 0.5 * math.sqrt(2.0) * h * (1 + 1e-9)
        counts = hit.sum(axis=1)
        starts.append(counts)
        entries.append(
            np.concatenate([idx[np.nonzero(row)[0]] for row in hit])
            if len(hit)
            else np.zeros(0, np.int64)
        )
        total += nx * ny
    counts = np.concatenate(starts) if starts else np.zeros(0, np.int64)
    cell_start = np.zeros(len(counts) + 1, np.int64)
    cell_start[1:] = np.cumsum(counts)
    cell_seg = np.concatenate(entries).astype(np.int64) if entries else np.zeros(0, np.int64)
    return wf, wi, cell_start, cell_seg
