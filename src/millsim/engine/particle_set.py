"""New particles for ``Simulation.append_particles``: the arguments checked and
completed into the per-particle arrays of ``scene.State`` (``State.PER_PARTICLE``)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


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
