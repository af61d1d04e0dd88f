"""Observers: measurements taken from the state at sample times.

An observer has ``sample(sim) -> dict[str, float]``; the run stores every key as
a time series (``results.h5`` /series).  Plotting reads results, never the state.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from millsim.contact.forces import (
    D_CONTACTS,
    D_OVERLAP,
    R_DAMP_N,
    R_ROLL,
    R_TANG,
    R_WALL,
    elastic_energy,
)
from millsim.contact.walls import place_segments

if TYPE_CHECKING:
    from millsim.simulation import Simulation


class Observer(Protocol):
    def sample(self, sim: Simulation) -> dict[str, float]: ...


def energies(sim: Simulation) -> tuple[float, float, float]:
    """(kinetic incl. rotation, gravitational -Σ m g·x, Hertz elastic) energy [J] now."""
    s = sim.state
    ekin = 0.5 * float(np.sum(s.mass * np.sum(s.v**2, axis=1)) + np.sum(s.inertia * s.w**2))
    epot = -float(np.sum(s.mass * (s.x @ sim.model.gravity)))
    return ekin, epot, sim.elastic_energy()


class EnergyObserver:
    """Kinetic (translation + rotation), gravitational and elastic energy [J], momentum [kg m/s].

    E_kin = Σ ½ m v² + ½ I ω²;  E_pot = -Σ m g·x;  E_el = Σ 8/15 E* sqrt(R*) δ^{5/2}
    over the normal springs; E_total = E_kin + E_pot + E_el.  Since t = 0: the work
    the walls did on the particles and the energy taken by the normal dashpots, the
    tangential forces (sliding, tangential dashpot and spring) and the rolling moments;
    the balance is  wall_work = ΔE_total + dissipated (tangential spring energy, tiny,
    counted as dissipated).
    """

    def sample(self, sim: Simulation) -> dict[str, float]:
        s, m = sim.state, sim.model
        ekin, epot, eel = energies(sim)
        p = (s.mass[:, None] * s.v).sum(axis=0) if len(s.mass) else np.zeros(2)
        acc = sim.acc
        work = float(sum(acc[R_WALL + 2 * w] for w in range(len(m.wall_w))))
        return {
            "kinetic_energy_J": ekin,
            "potential_energy_J": epot,
            "elastic_energy_J": eel,
            "total_energy_J": ekin + epot + eel,
            "momentum_x": float(p[0]),
            "momentum_y": float(p[1]),
            "wall_work_J": work,
            "dissipated_normal_J": float(acc[R_DAMP_N]),
            "dissipated_tangential_J": float(acc[R_TANG]),
            "dissipated_rolling_J": float(acc[R_ROLL]),
        }


class ContactObserver:
    """Number of contacts, largest overlap / radius, and the moment on each wall [N m]."""

    def sample(self, sim: Simulation) -> dict[str, float]:
        out = {
            "contacts": float(sim.diag[D_CONTACTS]),
            "max_overlap_ratio": float(sim.diag[D_OVERLAP]),
        }
        for w, tq in enumerate(sim.wall_torque):
            out[f"wall_torque_Nm_{w}"] = float(tq)
        return out


def elastic_energy_of(sim: Simulation) -> float:
    """Normal elastic energy of the current contacts [J]."""
    s, m, c = sim.state, sim.model, sim.lists
    place_segments(sim.time, m.seg_local, m.seg_wall, m.wall_center, m.wall_w, m.wall_ramp,
                   sim.seg_world)  # fmt: skip
    return float(elastic_energy(s.x, s.radius, s.mat, m.pair, c.nb_start, c.nb_j, c.wnb_start,
                                c.wnb_s, sim.seg_world, m.seg_next, m.wall_mat, m.seg_wall))
