"""The mill's run: its shell, speed and settled charge (``MillRun``).

The charge placed in the shell (``mill.geometry``) is settled under gravity with the
mill at rest, by a Simulation of it (so this module sits above the engine, and the
mill plug-in, ``mill.plugin``, hands ``MillRun.from_scenario``'s shell and charge to
it); the settled state is
cached on disk (``MILLSIM_CACHE``, default ~/.cache/millsim), keyed by everything that
shapes it, so that runs at other speeds start from it.  docs/mill.md.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from millsim.engine.simulation import Simulation
from millsim.errors import ScenarioError
from millsim.geometry import inside_polygon
from millsim.mill.geometry import (
    MillGeometry,
    charge_radii,
    critical_omega,
    mill_omega,
    place_charge,
    shell_polygon,
)
from millsim.scenario import Particle, Scenario, SimulationSettings, Wall
from millsim.scenario.mill import charge_counts, particle_diameters

if TYPE_CHECKING:
    import h5py


# ------------------------------------------------------------------ settling
def cache_dir() -> Path:
    return Path(os.environ.get("MILLSIM_CACHE", Path.home() / ".cache" / "millsim"))


@functools.cache
def _code_fingerprint() -> str:
    """Hash of the sources that shape a settled charge, so that a cache made by other
    physics code is never reused."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for rel in (
        "mill/settling.py",
        "mill/geometry.py",
        "scenario/mill.py",
        "engine/integrators.py",
        "engine/scene.py",
        "contact/pairs.py",
        "contact/models.py",
        "contact/forces.py",
        "contact/cells.py",
        "contact/walls.py",
    ):
        h.update((root / rel).read_bytes())
    return h.hexdigest()[:16]


def settle_key(scn: Scenario) -> str:
    """Hash of everything that shapes the settled charge (not the speed)."""
    from millsim.version import __version__

    m = asdict(scn.mill)
    for k in ("speed_fraction", "rpm", "ramp_time", "average_after", "length"):
        m.pop(k)
    d = {
        "version": __version__,
        "code": _code_fingerprint(),
        "mill": m,
        "charge": [asdict(c) for c in scn.charge],
        **(
            {
                "walls": [
                    {"vertices": w.vertices, "center": w.center, "material": w.material}
                    for w in scn.walls
                ]
            }
            if scn.walls
            else {}
        ),
        # (breakage is off while settling: it does not shape the settled charge)
        "materials": [
            {k: v for k, v in asdict(x).items() if k != "breakage"} for x in scn.materials
        ],
        "interactions": [asdict(x) for x in scn.interactions],
        "contact": asdict(scn.contact),
        "gravity": scn.simulation.gravity,
        "seed": scn.simulation.seed,
        "integrator": scn.simulation.integrator,
        "steps_per_contact": scn.simulation.steps_per_contact,
    }
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=list).encode()).hexdigest()[:20]


@dataclass
class SettledCharge:
    """A settled charge: arrays relative to the world (mill axis at ``center``)."""

    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    radius: np.ndarray
    material: np.ndarray  # names
    kinetic_energy: float = 0.0
    settle_time: float = 0.0
    path: str = ""
    info: dict = field(default_factory=dict)


def settled_charge(scn: Scenario, geom: MillGeometry) -> SettledCharge:
    """The settled charge of a mill scenario, from the cache or by settling it now."""
    key = settle_key(scn)
    path = cache_dir() / f"settled-{key}.npz"
    if path.exists():
        z = np.load(path, allow_pickle=False)
        return SettledCharge(
            z["x"],
            z["v"],
            z["w"],
            z["radius"],
            z["material"].astype(str),
            float(z["kinetic_energy"]),
            float(z["settle_time"]),
            str(path),
        )
    settled = settle(scn, geom)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(
        tmp,
        x=settled.x,
        v=settled.v,
        w=settled.w,
        radius=settled.radius,
        material=settled.material.astype("U"),
        kinetic_energy=settled.kinetic_energy,
        settle_time=settled.settle_time,
    )
    os.replace(tmp, path)
    settled.path = str(path)
    return settled


def settle(scn: Scenario, geom: MillGeometry) -> SettledCharge:
    """Place the charge and let it fall and come to rest in the mill at rest.

    Stops when the kinetic energy is below 1e-6 M g D or after ``mill.settle_time``.
    """
    from millsim.scenario import Scenario

    rng = np.random.default_rng(scn.simulation.seed)
    radii, mats = [], []
    for c, total in zip(scn.charge, charge_counts(scn), strict=True):
        r = charge_radii(c, total, rng)
        radii.append(r)
        mats += [c.material] * len(r)
    radii = np.concatenate(radii) if radii else np.zeros(0)
    mats = np.array(mats, dtype=str)
    # mix the entries so that the bed is not layered by entry
    perm = rng.permutation(len(radii))
    radii, mats = radii[perm], mats[perm]
    gravity = np.asarray(scn.simulation.gravity, float)
    c = scn.mill.center
    # walls inside the mill are obstacles; a wall around the whole shell is a container
    obstacles = [
        poly
        for poly in (np.asarray(w.vertices, float) - np.asarray(c) for w in scn.walls)
        if not inside_polygon(geom.vertices, poly).all()
    ]
    pos = place_charge(radii, geom, gravity, obstacles, rng) + np.asarray(c)
    wall = Wall(
        scn.mill.material, [tuple(map(float, v + np.asarray(c))) for v in geom.vertices], c, 0.0
    )
    # the scenario's other walls settle with the charge, at rest
    others = [Wall(w.material, w.vertices, w.center, 0.0) for w in scn.walls]
    sim_settings = SimulationSettings(
        **{**asdict(scn.simulation), "dt": "auto", "max_speed": "auto"}
    )
    # the charge settles without breaking (its breakage starts with the run)
    unbroken = [dataclasses.replace(m, breakage=None) for m in scn.materials]
    pscn = Scenario(
        materials=unbroken,
        interactions=scn.interactions,
        walls=[*others, wall],
        particles=[
            Particle(str(m), float(r), (float(p[0]), float(p[1])))
            for m, r, p in zip(mats, radii, pos, strict=True)
        ],
        simulation=sim_settings,
        contact=scn.contact,
    )
    sim = Simulation(pscn, default_observers=False)
    mass = float(np.sum(sim.state.mass))
    tol = 1e-6 * mass * float(np.linalg.norm(gravity) or 9.81) * scn.mill.diameter
    chunk = max(1, round(0.02 / sim.dt))
    ekin = math.inf
    while sim.time < scn.mill.settle_time:
        sim.advance(chunk)
        s = sim.state
        ekin = 0.5 * float(np.sum(s.mass * np.sum(s.v**2, axis=1)) + np.sum(s.inertia * s.w**2))
        if ekin < tol and sim.time > 0.1:
            break
    s = sim.state
    return SettledCharge(s.x.copy(), s.v.copy(), s.w.copy(), s.radius.copy(), mats, ekin, sim.time)


@dataclass
class MillRun:
    """What a run needs of its mill: the shell wall, the speed and the settled charge."""

    geometry: MillGeometry
    omega: float  # target shell angular velocity [rad/s]
    critical_omega: float  # [rad/s]
    d_max: float  # diameter used for the critical speed [m]
    length: float  # slice length for power per metre [m]
    charge: SettledCharge
    wall_vertices: list[tuple[float, float]]  # world, at angle 0

    def write_results(self, f: h5py.File, sim: Simulation) -> None:
        """results.h5's ``/mill``: the shell segments' kinds, the shell's first segment
        and wall, its diameter [m], speed and critical speed [rad/s]."""
        g = f.create_group("mill")
        nshell = len(self.geometry.kinds)
        g["segment_kind"] = self.geometry.kinds
        g["first_segment"] = len(sim.model.seg_local) - nshell
        g.attrs["diameter"] = sim.scenario.mill.diameter
        g.attrs["omega"] = self.omega
        g.attrs["critical_omega"] = self.critical_omega
        g.attrs["wall"] = len(sim.model.wall_w) - 1

    @classmethod
    def from_scenario(cls, scn: Scenario) -> MillRun:
        spec = scn.mill
        ds = particle_diameters(scn)  # (validated: some, all below the shell's diameter)
        d_max, d_min = max(ds), min(ds)
        geom = shell_polygon(spec, 0.5 * d_min)
        g = float(np.linalg.norm(scn.simulation.gravity))
        wc = critical_omega(spec.diameter, d_max, g) if g > 0 else math.inf
        omega = mill_omega(scn, d_max) if g > 0 or spec.rpm is not None else 0.0
        if scn.charge:
            charge = settled_charge(scn, geom)
        else:
            charge = SettledCharge(
                np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0, dtype=str)
            )
        if spec.length == "auto":
            all_d = np.concatenate([2 * charge.radius, [2 * p.radius for p in scn.particles]])
            length = float(np.mean(all_d))
        else:
            length = float(spec.length)
        c = np.asarray(spec.center)
        verts = [tuple(map(float, v + c)) for v in geom.vertices]
        _check_explicit_against_charge(scn, charge)
        return cls(geom, omega, wc, d_max, length, charge, verts)


def _check_explicit_against_charge(scn: Scenario, charge: SettledCharge) -> None:
    if not len(charge.radius):
        return
    for k, p in enumerate(scn.particles):
        gap = np.linalg.norm(charge.x - np.asarray(p.position), axis=1) - charge.radius - p.radius
        if np.any(gap < 0):
            raise ScenarioError(
                f"particles[{k}].position",
                list(p.position),
                "overlaps the settled charge; explicit particles must not overlap it",
            )
