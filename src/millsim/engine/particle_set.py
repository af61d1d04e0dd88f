"""Changes of the particle set (``Simulation.append_particles``, ``remove_particles``,
``reorder``): new particles checked and completed into the per-particle arrays of
``scene.State`` (``State.PER_PARTICLE``), the rows kept of the other records, who is
touched, whether the store's order is poor."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from millsim.contact.models import H_DMAX
from millsim.engine.records import Outputs
from millsim.engine.scene import ContactLists
from millsim.engine.store import map_of

POOR_ORDER = 0.05  # (of N: the median index distance of the pairs that sorts at the start)


def _per_particle(value, k: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, float), (k,)).copy()


def new_particles(
    names: Sequence[str],
    densities: Sequence[float],
    bounds: np.ndarray,
    first_id: int,
    material: str | np.ndarray,
    x: np.ndarray,
    radius: np.ndarray,
    v: np.ndarray | None = None,
    w: np.ndarray | None = None,
    damage: np.ndarray | None = None,
    mass: np.ndarray | None = None,
    inertia: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The arrays of ``State.PER_PARTICLE`` of k new particles with ids from
    ``first_id``: positions ``x`` (k, 2) [m] inside ``bounds``, radii (k,) > 0 [m],
    velocities [m/s], spins [1/s], damage [J]; ``material`` a name of ``names`` or (k,)
    of them.  ``mass`` [kg] and ``inertia`` [kg m²] default to the material's sphere,
    m = 4/3 π ρ r³ (ρ of ``densities``), I = 2/5 m r².  A bad argument raises
    ValueError naming it."""
    x = np.asarray(x, float).reshape(-1, 2)
    k = len(x)
    radius = _per_particle(radius, k)
    mats = np.broadcast_to(np.asarray(material), (k,))
    for name in set(mats.tolist()):
        if name not in names:
            raise ValueError(
                f"append_particles: material {name!r} is not one of {', '.join(names)}"
            )
    mat = np.asarray([list(names).index(m) for m in mats.tolist()], np.int64)
    b = bounds
    bad = ~(
        (radius > 0)
        & np.isfinite(radius)
        & (b[0] <= x[:, 0])
        & (x[:, 0] <= b[1])
        & (b[2] <= x[:, 1])
        & (x[:, 1] <= b[3])
    )
    if bad.any():
        q = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"append_particles: particle {q} (x = {x[q].tolist()} m, "
            f"radius {radius[q]} m) needs a radius > 0 and a place inside "
            f"the domain {b.tolist()}"
        )
    rho = np.asarray([densities[q] for q in mat], float)
    mass = 4.0 / 3.0 * math.pi * rho * radius**3 if mass is None else _per_particle(mass, k)
    inertia = 0.4 * mass * radius**2 if inertia is None else _per_particle(inertia, k)
    zeros2 = np.zeros((k, 2))
    return {
        "ids": np.arange(first_id, first_id + k, dtype=np.int64),
        "x": x,
        "v": zeros2 if v is None else np.asarray(v, float).reshape(k, 2),
        "a": zeros2,
        "b": zeros2,
        "th": np.zeros(k),
        "w": np.zeros(k) if w is None else np.broadcast_to(np.asarray(w, float), (k,)),
        "al": np.zeros(k),
        "bb": np.zeros(k),
        "radius": radius,
        "mass": mass,
        "inertia": inertia,
        "mat": mat,
        "damage": np.zeros(k)
        if damage is None
        else np.broadcast_to(np.asarray(damage, float), (k,)),
        "strength": np.zeros(k),
    }


def kept_rows(
    outputs: Outputs, x_build: np.ndarray, keep: np.ndarray, new: dict | None
) -> tuple[Outputs, np.ndarray]:
    """The outputs' per-particle arrays (force, torque, pstat) and the build positions
    for the new set: the kept particles' rows, then zeros (the new particles' positions
    for ``x_build``)."""
    k = len(new["ids"]) if new else 0

    def taken(a: np.ndarray, extra: np.ndarray | None = None) -> np.ndarray:
        old = a[keep]
        if not new:
            return old
        return np.concatenate([old, np.zeros((k,) + old.shape[1:]) if extra is None else extra])

    o = outputs
    o = o._replace(force=taken(o.force), torque=taken(o.torque), pstat=taken(o.pstat))
    return o, taken(x_build, new["x"] if new else None)


def touched_by_removal(lists: ContactLists, old_to_new: np.ndarray) -> np.ndarray:
    """The survivors (new indices) in contact with a particle that ``old_to_new``
    removes (-1)."""
    row, key = lists.pairs()
    gone = old_to_new < 0
    cut = (lists.hist[: len(key), H_DMAX] > 0) & (gone[row] != gone[key])
    return old_to_new[np.where(gone[row[cut]], key[cut], row[cut])]


def order_is_poor(lists: ContactLists, perm: np.ndarray, n: int) -> bool:
    """Whether the store's order is poor: the median index distance of the listed
    pairs above POOR_ORDER of the particle count ``n`` (a store in random order has it
    near a third; one in rows of the bed, of order √N) and more than twice what it
    would be in the cell rows' order ``perm``."""
    row, key = lists.pairs()
    if len(row) == 0:
        return False
    new = map_of(perm, n)
    now = float(np.median(np.abs(key - row)))
    ordered = float(np.median(np.abs(new[key] - new[row])))
    return now > POOR_ORDER * n and now > 2.0 * max(ordered, 1.0)
