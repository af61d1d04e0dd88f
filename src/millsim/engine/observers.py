"""Observers: measurements taken from the state at sample times.

An observer has ``sample(sim) -> dict[str, float]``; the run stores every key as
a time series (``results.h5`` /series).  Plotting reads results, never the state.
The default observers read their values from rows of ``sampling.sample_row``
(``from_rows``), which the compiled loop fills at every sample step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from millsim.contact.forces import (
    R_DAMP_N,
    R_ROLL,
    R_TANG,
    R_WALL,
    elastic_energy,
)
from millsim.contact.walls import wall_angle
from millsim.engine.sampling import (
    ROW_ACC,
    ROW_CONTACTS,
    ROW_EEL,
    ROW_EKIN,
    ROW_EPOT,
    ROW_OVERLAP,
    ROW_PX,
    ROW_PY,
    state_sums,
)

if TYPE_CHECKING:
    from millsim.engine.api import Engine


def first_row(values: dict[str, np.ndarray]) -> dict[str, float]:
    """The values of a one-row ``from_rows`` as floats."""
    return {k: float(v[0]) for k, v in values.items()}


def sums(sim: Engine, center: tuple[float, float] = (0.0, 0.0)) -> tuple:
    """``sampling.state_sums`` of the simulation now about ``center``."""
    s = sim.state
    return state_sums(
        s.x, s.v, s.w, s.mass, s.inertia, sim.model.gravity, float(center[0]), float(center[1])
    )


def energies(sim: Engine) -> tuple[float, float, float]:
    """(kinetic incl. rotation, gravitational -Σ m g·x, elastic (the normal springs)) energy
    [J] now."""
    ekin, epot = sums(sim)[:2]
    return ekin, epot, sim.elastic_energy()


def warm_kernels(sim: Engine) -> None:
    """Load from Numba's cache (or compile) what a run calls from Python after its
    first step, so that its loop does not pay for it: ``sampling.state_sums`` on tiny
    inputs, the elastic energy of ``sim``'s contacts now (the mill's summary) and the
    wall angle (the frames).  ``sample_row`` is loaded by the simulation's first
    sample, before the first step."""
    z2, z1 = np.zeros((1, 2)), np.ones(1)
    state_sums(z2, z2, z1, z1, z1, np.zeros(2), 0.0, 0.0)
    elastic_energy_of(sim)
    wall_angle(0.0, 0.0, 0.0)


class EnergyObserver:
    """Kinetic (translation + rotation), gravitational and elastic energy [J], momentum [kg m/s].

    E_kin = Σ ½ m v² + ½ I ω²;  E_pot = -Σ m g·x;  E_el = Σ 8/15 E* sqrt(R*) δ^{5/2}
    over the normal springs; E_total = E_kin + E_pot + E_el.  Since t = 0: the work
    the walls did on the particles and the energy taken by the normal dashpots, the
    tangential forces (sliding, tangential dashpot and spring) and the rolling moments;
    the balance is  wall_work = ΔE_total + dissipated (tangential spring energy, tiny,
    counted as dissipated).
    """

    def sample(self, sim: Engine) -> dict[str, float]:
        return first_row(self.from_rows(sim.sample_row(bins=False)[None, :], sim))

    def from_rows(self, rows: np.ndarray, sim: Engine) -> dict[str, np.ndarray]:
        """The values of the samples ``rows`` (K, ``sampling.row_width``), one array each."""
        nw = len(sim.model.wall_w)
        ekin, epot, eel = rows[:, ROW_EKIN], rows[:, ROW_EPOT], rows[:, ROW_EEL]
        acc = rows[:, ROW_ACC:]
        work = np.zeros(len(rows))
        for w in range(nw):  # (in the order of the sum it replaces)
            work = work + acc[:, R_WALL + 2 * w]
        return {
            "kinetic_energy_J": ekin,
            "potential_energy_J": epot,
            "elastic_energy_J": eel,
            "total_energy_J": ekin + epot + eel,
            "momentum_x": rows[:, ROW_PX],
            "momentum_y": rows[:, ROW_PY],
            "wall_work_J": work,
            "dissipated_normal_J": acc[:, R_DAMP_N],
            "dissipated_tangential_J": acc[:, R_TANG],
            "dissipated_rolling_J": acc[:, R_ROLL],
        }


class ContactObserver:
    """Number of contacts, largest overlap / radius, and the moment on each wall [N m]."""

    def sample(self, sim: Engine) -> dict[str, float]:
        return first_row(self.from_rows(sim.sample_row(bins=False)[None, :], sim))

    def from_rows(self, rows: np.ndarray, sim: Engine) -> dict[str, np.ndarray]:
        out = {"contacts": rows[:, ROW_CONTACTS], "max_overlap_ratio": rows[:, ROW_OVERLAP]}
        first = ROW_ACC + len(sim.books.acc)
        for w in range(len(sim.model.wall_w)):
            out[f"wall_torque_Nm_{w}"] = rows[:, first + w]
        return out


def elastic_energy_of(sim: Engine) -> float:
    """Normal elastic energy of the current contacts [J]."""
    s, m, c = sim.state, sim.model, sim.lists
    m.place_walls(sim.time, sim.listing.seg_world)
    P, L, M, _ = sim.force_args(s.x, s.v, s.w, s.a, s.al, sim.outputs.pstat[:0], pk=c.pk)
    return float(elastic_energy(P, L, M))
