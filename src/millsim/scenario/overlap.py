"""The validator's overlap search for explicit particles, in NumPy.

A scenario is checked before any compiled kernel is loaded, so this search does not
use the engine's cell lists: it bins the centres into square cells of side 2 r_max
(any two overlapping discs then lie in the same or in adjacent cells), pairs each
occupied cell with itself and with four of its eight neighbours (every neighbouring
pair once), and tests the candidate pairs in blocks of at most ``BLOCK``, stopping at
the first block that holds an overlap.  Memory stays O(N + BLOCK) however many
particles share a cell (a crowd of coincident particles is found in the first block);
time is O(N · occupancy).
"""

from __future__ import annotations

import numpy as np

BLOCK = 1 << 20  # candidate pairs tested at once
# (dx, dy) of the neighbour cells that pair with a cell: itself and a half of the eight
_HALF_STENCIL = ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1))


def first_overlap(x: np.ndarray, radius: np.ndarray, gap: float) -> tuple[int, int]:
    """A pair (i, j), i < j, of discs with |x_i − x_j| − r_i − r_j < ``gap`` [m]
    (negative: overlapping by more than −gap), or (-1, -1) if there is none.  Of the
    first block of candidates that holds such pairs, the one with the smallest (i, j)."""
    x = np.asarray(x, float).reshape(-1, 2)
    r = np.asarray(radius, float).reshape(-1)
    n = len(r)
    if n < 2:
        return -1, -1
    side = max(2.0 * float(r.max()) + max(gap, 0.0), 1e-300)
    cell = np.floor((x - x.min(axis=0)) / side).astype(np.int64)
    ny = int(cell[:, 1].max()) + 3  # (a margin row: the stencil's dy = ±1 never wraps)
    key = cell[:, 0] * ny + cell[:, 1] + 1
    order = np.argsort(key, kind="stable")
    cells, start, count = np.unique(key[order], return_index=True, return_counts=True)
    for dx, dy in _HALF_STENCIL:
        want = cells + dx * ny + dy
        at = np.minimum(np.searchsorted(cells, want), len(cells) - 1)
        a = np.flatnonzero(cells[at] == want)  # cells whose neighbour (dx, dy) is occupied
        b = at[a]
        found = _test_cell_pairs(x, r, gap, order, start, count, a, b, same=(dx, dy) == (0, 0))
        if found is not None:
            return found
    return -1, -1


def _test_cell_pairs(x, r, gap, order, start, count, a, b, same: bool):
    """Test every particle of cell a[k] against every particle of cell b[k] (within one
    cell, each pair once), ``BLOCK`` candidates at a time; the smallest overlapping
    (i, j) of the first block that holds one, or None."""
    ca, cb = count[a], count[b]
    per = ca * (ca - 1) // 2 if same else ca * cb
    ends = np.cumsum(per)
    total = int(ends[-1]) if len(ends) else 0
    for lo in range(0, total, BLOCK):
        t = np.arange(lo, min(total, lo + BLOCK), dtype=np.int64)
        k = np.searchsorted(ends, t, "right")  # the cell pair of each candidate
        u = t - (ends - per)[k]  # its rank within that cell pair
        if same:
            # the u-th pair (s, q > s) of a cell of c particles; row s holds c − 1 − s
            c = ca[k]
            s = ((2 * c - 1 - np.sqrt((2 * c - 1) ** 2 - 8.0 * u)) // 2).astype(np.int64)
            s -= s * (2 * c - s - 1) // 2 > u  # (round-off of the square root)
            s += (s + 1) * (2 * c - s - 2) // 2 <= u
            p = start[a[k]] + s
            q = start[a[k]] + u - s * (2 * c - s - 1) // 2 + s + 1
        else:
            p, q = start[a[k]] + u // cb[k], start[b[k]] + u % cb[k]
        i, j = order[p], order[q]
        d = x[i] - x[j]
        hit = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) - r[i] - r[j] < gap)
        if len(hit):
            lo_ij, hi_ij = np.minimum(i[hit], j[hit]), np.maximum(i[hit], j[hit])
            m = np.lexsort((hi_ij, lo_ij))[0]
            return int(lo_ij[m]), int(hi_ij[m])
    return None
