"""Contact detection: Verlet lists with a skin, built from a cell grid in O(N).

Particle pairs (i < j) whose gap is below ``skin`` are listed in CSR form
(``start[i]:start[i+1]`` indexes ``nbr``); particle–segment candidates likewise.
The grid is laid over the particles' bounding box with cells at least
2 r_max + skin wide, so any size ratio is found (small particles share a cell).
Lists are rebuilt when particles (plus walls) may have moved skin/2; each
contact's history moves with it to the new list.  Capacities are fixed: a build
that would overflow writes nothing and returns False; Python grows the buffers.
"""

from __future__ import annotations

import math

import numpy as np

from millsim.config import jit
from millsim.contact.walls import segment_distance2


@jit
def _copy_history(i, key, old_start, old_key, old_hist, new_hist, k):
    """Copy the history row of contact (i, key) from the old list, or zero it."""
    for m in range(old_start[i], old_start[i + 1]):
        if old_key[m] == key:
            new_hist[k, :] = old_hist[m, :]
            return
    new_hist[k, :] = 0.0


@jit
def build_pair_list(x, radius, skin, start, nbr, hist, s_start, s_nbr, s_hist):
    """Rebuild the pair list into the scratch arrays, then copy it back.

    x (N,2) [m], radius (N,) [m], skin [m]; start (N+1,), nbr (cap,), hist (cap,H)
    hold the current list and are replaced; s_* are scratch of the same shapes.
    Returns (ok, number of pairs needed so far).
    """
    n = x.shape[0]
    cap = nbr.shape[0]
    if n == 0:
        start[:] = 0
        return True, 0
    rmax = radius.max()
    xmin, xmax = x[:, 0].min(), x[:, 0].max()
    ymin, ymax = x[:, 1].min(), x[:, 1].max()
    h = 2.0 * rmax + skin
    # Bound the number of cells by ~4N so that memory stays linear in N.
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
    k = 0
    s_start[0] = 0
    for i in range(n):
        xi, yi, ri = x[i, 0], x[i, 1], radius[i]
        for jy in range(max(cy[i] - 1, 0), min(cy[i] + 2, ny)):
            for jx in range(max(cx[i] - 1, 0), min(cx[i] + 2, nx)):
                j = head[jy * nx + jx]
                while j >= 0:
                    if j > i:
                        cut = ri + radius[j] + skin
                        dx = x[j, 0] - xi
                        dy = x[j, 1] - yi
                        if dx * dx + dy * dy < cut * cut:
                            if k < cap:
                                s_nbr[k] = j
                                _copy_history(i, j, start, nbr, hist, s_hist, k)
                            k += 1
                    j = nxt[j]
        s_start[i + 1] = k
    if k > cap:
        return False, k
    start[:] = s_start[:]
    nbr[:k] = s_nbr[:k]
    hist[:k] = s_hist[:k]
    return True, k


@jit
def build_wall_list(x, radius, skin, seg_world, start, seg, hist, s_start, s_seg, s_hist):
    """Rebuild the particle–segment candidate list (gap below ``skin``).

    Every particle is tested against every segment; see docs for the planned
    binning of segments in the grid.  Same conventions as ``build_pair_list``.
    """
    n = x.shape[0]
    cap = seg.shape[0]
    k = 0
    s_start[0] = 0
    for i in range(n):
        cut = radius[i] + skin
        for s in range(seg_world.shape[0]):
            if segment_distance2(x[i, 0], x[i, 1], seg_world, s) < cut * cut:
                if k < cap:
                    s_seg[k] = s
                    _copy_history(i, s, start, seg, hist, s_hist, k)
                k += 1
        s_start[i + 1] = k
    if k > cap:
        return False, k
    start[:] = s_start[:]
    seg[:k] = s_seg[:k]
    hist[:k] = s_hist[:k]
    return True, k
