"""Observers: measurements taken from the state at sample times.

An observer has ``sample(sim) -> dict[str, float]``; the run stores every key as
a time series (``results.h5`` /series).  Plotting reads results, never the state.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from millsim.config import jit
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


@jit
def state_sums(x, v, w, mass, inertia, gravity, cx, cy):
    """One pass over the particles: (E_kin = Σ ½ m v² + ½ I ω², E_pot = −Σ m g·x,
    p_x, p_y [kg m/s], M [kg], Σ m (x − c)_x, Σ m (x − c)_y [kg m], L_z = Σ m (x − c) × v
    + I ω [kg m²/s] about the point c = (cx, cy))."""
    ek = 0.0
    ep = 0.0
    px = 0.0
    py = 0.0
    ms = 0.0
    mx = 0.0
    my = 0.0
    lz = 0.0
    gx, gy = gravity[0], gravity[1]
    for i in range(x.shape[0]):
        m = mass[i]
        vx, vy = v[i, 0], v[i, 1]
        rx, ry = x[i, 0] - cx, x[i, 1] - cy
        ek += 0.5 * (m * (vx * vx + vy * vy) + inertia[i] * w[i] * w[i])
        ep -= m * (x[i, 0] * gx + x[i, 1] * gy)
        px += m * vx
        py += m * vy
        ms += m
        mx += m * rx
        my += m * ry
        lz += m * (rx * vy - ry * vx) + inertia[i] * w[i]
    return ek, ep, px, py, ms, mx, my, lz


def sums(sim: Simulation, center: tuple[float, float] = (0.0, 0.0)) -> tuple:
    """``state_sums`` of the simulation now about ``center``, computed once per step and
    centre (the observers of one sample share it)."""
    s = sim.state
    key = (s.step, s.x.ctypes.data, center)
    cached = getattr(sim, "_sums", None)
    if cached is None or cached[0] != key:
        cached = (key, state_sums(s.x, s.v, s.w, s.mass, s.inertia, sim.model.gravity,
                                  float(center[0]), float(center[1])))  # fmt: skip
        sim._sums = cached
    return cached[1]


def energies(sim: Simulation) -> tuple[float, float, float]:
    """(kinetic incl. rotation, gravitational -Σ m g·x, Hertz elastic) energy [J] now."""
    ekin, epot = sums(sim)[:2]
    return ekin, epot, sim.elastic_energy()


def warm_kernels() -> None:
    """Load the observers' compiled functions from Numba's cache (or compile them) on
    tiny inputs, so that the first sample of a run does not pay for it."""
    z2, z1 = np.zeros((1, 2)), np.ones(1)
    state_sums(z2, z2, z1, z1, z1, np.zeros(2), 0.0, 0.0)
    from millsim.contact.forces import isolated
    from millsim.observers_mill import bin_occupancy

    bin_occupancy(z2, z1, 0.0, 0.0, 0.0, 1.0, 2.0, np.zeros(180))
    isolated(z2, z1, 0.1, np.zeros((0, 4)), np.zeros(0, np.int64))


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
        m = sim.model
        ekin, epot, px, py = sums(sim)[:4]
        eel = sim.elastic_energy()
        acc = sim.acc
        work = float(sum(acc[R_WALL + 2 * w] for w in range(len(m.wall_w))))
        return {
            "kinetic_energy_J": ekin,
            "potential_energy_J": epot,
            "elastic_energy_J": eel,
            "total_energy_J": ekin + epot + eel,
            "momentum_x": px,
            "momentum_y": py,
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
