"""What the time loop stops for: subscriptions to ended contacts and triggers (``api.Trigger``).

A plug-in subscribes to the contacts that end (``Simulation.on_contact_end``) with a
``ContactEndFilter``: the compiled loop (``engine.store.book_ended``) keeps only the
ends that pass it and returns to Python after a step that had one.  A ``Trigger`` wakes
at a step it names (breakage's growth of daughters).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from millsim.engine.store import G_ABS, G_EVENT, G_RHO, G_SPEC, N_GATE


@dataclass
class ContactEndFilter:
    """The ended contacts a subscription receives, per material (arrays (nm,)): those
    of a particle of a material in ``materials`` whose accumulated energy (its
    ``State.damage``) is at least ``min_energy`` [J] (with ``per_kg``: [J/kg], times
    its mass) and whose share of the contact is at least ``min_share`` × mass / x
    [J m/kg × kg / m], x the particle's size by mass (Vogel & Peukert's threshold
    x W_min per event; 0: any)."""

    materials: np.ndarray
    min_energy: np.ndarray
    per_kg: np.ndarray
    min_share: np.ndarray

    @classmethod
    def every(cls, materials: Sequence[bool]) -> ContactEndFilter:
        """Every end of the particles of the ``materials`` (nm,) marked true."""
        sel = np.asarray(materials, np.bool_)
        return cls(sel, np.zeros(len(sel)), np.zeros(len(sel), np.bool_), np.zeros(len(sel)))

    @classmethod
    def none(cls, n_materials: int) -> ContactEndFilter:
        """A filter that selects nothing yet (fill in the materials it should)."""
        return cls(
            np.zeros(n_materials, np.bool_),
            np.zeros(n_materials),
            np.zeros(n_materials, np.bool_),
            np.zeros(n_materials),
        )


def gate(filters: Sequence[ContactEndFilter], density: Sequence[float]) -> np.ndarray:
    """``engine.store.book_ended``'s gate (nm, N_GATE) of ``filters``: a material that no
    filter selects records nothing (G_ABS = inf); one that exactly one selects, that
    filter's thresholds; one that several select, every end (each handler filters its
    own).  ``density`` [kg/m³] per material gives the size by mass."""
    nm = len(density)
    out = np.zeros((nm, N_GATE))
    out[:, G_ABS] = np.inf
    out[:, G_RHO] = density
    count = np.zeros(nm, np.int64)
    for f in filters:
        count += f.materials
    for f in filters:
        one = f.materials & (count == 1)
        out[one, G_ABS] = np.where(f.per_kg, 0.0, f.min_energy)[one]
        out[one, G_SPEC] = np.where(f.per_kg, f.min_energy, 0.0)[one]
        out[one, G_EVENT] = f.min_share[one]
    out[count > 1, G_ABS] = 0.0
    return out
