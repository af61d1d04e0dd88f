"""The growth of daughters to their own radii (docs/model.md §6): the daughters of one
event that lie together grow as one cluster, radii and offsets from its centre of mass
scaled by one factor, a step taken only where it makes or deepens no contact."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Protocol

import numpy as np

from millsim.engine.observers import energies

if TYPE_CHECKING:
    from millsim.engine.simulation import Simulation

GROWTH_STEP = 0.01  # a daughter's radius grows by at most this fraction at a time
GROWTH_TRIES = 4  # a family's growth step is halved this many times before it waits
# daughters of one cluster that overlap by more than this fraction of a radius (more
# than the round-off of their placement, side by side) wait: scaling would press them
SIBLING_TOUCH = 1e-9


class Growing(Protocol):
    """What the growth reads and books of its observer (``replace.BreakageObserver``):
    the growing daughters (id, target and first radius [m], start and end [s], family),
    the steps between two increments, the next increment's step (-1: none) and the
    elastic energy the growth stored [J]."""

    growing: dict[str, list[float]]
    grow_every: int
    next_growth: int
    growth_energy_J: float


def grow(obs: Growing, sim: Simulation) -> None:
    """Grow the growing daughters, each cluster (``_clusters``: the daughters of one
    event that lie together) as one: radii and the offsets from the cluster's
    centre of mass scaled by one factor g ≤ 1 + GROWTH_STEP / (r / r_own), so that
    its own gaps scale with it and its centre of mass stays (gravity's energy is
    unchanged).  A g is taken only if no daughter's new disc makes or deepens a
    contact with a particle outside the cluster or a wall segment (``fits``; g
    halved up to GROWTH_TRIES times, else the cluster waits); clusters are grown
    one after the other, each against those grown before it.  The elastic energy
    the growth adds (zero to round-off) is measured and booked."""
    g = obs.growing
    s = sim.state
    where = {int(q): k for k, q in enumerate(s.ids.tolist())}
    alive = [k for k, q in enumerate(g["id"]) if int(q) in where]
    families: dict[int, list[int]] = {}
    for k in alive:
        families.setdefault(int(g["family"][k]), []).append(k)
    groups = [
        c
        for members in families.values()
        for c in _clusters(sim, [where[int(g["id"][k])] for k in members], members)
    ]
    new_r, rows_all = [], []
    before = math.nan  # (the energy before the first step taken)
    r0 = s.radius.copy()
    sim.model.place_walls(sim.time, sim.listing.seg_world)
    for members in groups:  # (each sees the clusters grown before it)
        rows = np.asarray([where[int(g["id"][k])] for k in members], np.int64)
        target = np.asarray([g["target"][k] for k in members])
        r = s.radius[rows]
        cap = float(np.min(target / r))
        if cap <= 1.0:
            continue
        m = s.mass[rows]
        com = (m @ s.x[rows]) / m.sum()
        step = GROWTH_STEP * float(np.max(target / r))
        for tries in range(GROWTH_TRIES):
            f = min(1.0 + step / 2**tries, cap)
            x = com + f * (s.x[rows] - com)
            if fits(sim, rows, x, f * r):
                if not rows_all:
                    before = sum(energies(sim))
                s.x[rows] = x
                s.radius[rows] = np.minimum(f * r, target)
                new_r.append(s.radius[rows].copy())
                rows_all.append(rows)
                break
    if rows_all:
        rows = np.concatenate(rows_all)
        s.radius[:] = r0  # (the resize applies them, with the lists' constants)
        booked = sim.removed_energy
        sim.resize(rows, np.concatenate(new_r))
        added = sum(energies(sim)) - before  # (the moves' and the resize's together)
        sim.removed_energy = booked - added
        obs.growth_energy_J += added
    keep = [k for k in alive if s.radius[where[int(g["id"][k])]] < g["target"][k]]
    for key in g:
        g[key] = [g[key][k] for k in keep]
    obs.next_growth = s.step + obs.grow_every if g["id"] else -1


def _clusters(sim: Simulation, rows: list[int], members: list[int]) -> list[list[int]]:
    """``members`` (of one family, at particles ``rows``) in clusters that grow as
    one: two belong together when their gap is below GROWTH_STEP of their radii
    (growing alone, they would close it); a member far from its siblings grows
    about its own centre."""
    r = sim.state.radius[rows]
    near = _gaps(sim, rows) < 2.0 * GROWTH_STEP * (r[:, None] + r[None, :])
    label = list(range(len(rows)))
    for a in range(len(rows)):  # (a handful of members: plain label spreading)
        for b in range(a + 1, len(rows)):
            if near[a, b] and label[a] != label[b]:
                old, new = label[b], label[a]
                label = [new if q == old else q for q in label]
    out: dict[int, list[int]] = {}
    for q, k in zip(label, members, strict=True):
        out.setdefault(q, []).append(k)
    return list(out.values())


def fits(sim: Simulation, rows: np.ndarray, x: np.ndarray, radius: np.ndarray) -> bool:
    """Whether the particles ``rows`` (a cluster that touches itself nowhere) moved
    to ``x`` (k, 2) [m] at contact radii ``radius`` [m] deepen no contact with a
    particle outside ``rows`` or a wall segment (``sim.listing.seg_world`` placed at the
    time now): each gap to them is ≥ 0 or, where they touch already, no smaller.
    Every particle and segment is looked at, not only the listed ones, so that no
    growth outruns the lists."""
    s = sim.state
    others = np.ones(sim.n_particles, bool)
    others[rows] = False
    xo, ro = s.x[others], s.radius[others]
    sw = sim.listing.seg_world
    a, e = sw[:, :2], sw[:, 2:] - sw[:, :2]
    ee = np.maximum(np.einsum("ij,ij->i", e, e), 1e-300)

    def wall_distance(p: np.ndarray) -> np.ndarray:
        u = np.clip(np.einsum("ij,ij->i", p - a, e) / ee, 0.0, 1.0)
        return np.hypot(*(p - a - u[:, None] * e).T)

    if len(rows) > 1:  # scaled about their centre, touching members press deeper
        gap = _gaps(sim, rows)
        np.fill_diagonal(gap, math.inf)
        if gap.min() < -SIBLING_TOUCH * s.radius[rows].min():
            return False
    for q, i in enumerate(rows.tolist()):
        old = np.hypot(*(xo - s.x[i]).T) - ro - s.radius[i]
        new = np.hypot(*(xo - x[q]).T) - ro - radius[q]
        if np.any(new < np.minimum(old, 0.0)):
            return False
        if len(sw):
            old = wall_distance(s.x[i]) - s.radius[i]
            new = wall_distance(x[q]) - radius[q]
            if np.any(new < np.minimum(old, 0.0)):
                return False
    return True


def _gaps(sim: Simulation, rows: np.ndarray | list[int]) -> np.ndarray:
    """The gaps d_ij − r_i − r_j [m] between the particles ``rows``, (k, k)."""
    x, r = sim.state.x[rows], sim.state.radius[rows]
    d = np.hypot(*(x[:, None, :] - x[None, :, :]).transpose(2, 0, 1))
    return d - (r[:, None] + r[None, :])
