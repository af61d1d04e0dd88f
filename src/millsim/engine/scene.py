"""Model (what does not change in a run) and State (what does), as arrays.

``build(scenario)`` turns a validated scenario into a ``Model`` and a ``State``:
struct-of-arrays particle data, the pair-parameter table, and the walls' segments
in their body frames.  Sphere mass m = 4/3 π ρ r³, moment of inertia I = 2/5 m r²
(docs/model.md §1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from millsim.contact.forces import IMP_BINS, N_DIAG, N_PAIRK, n_rates
from millsim.contact.models import N_HIST
from millsim.contact.pairs import pair_table
from millsim.contact.walls import place_segments
from millsim.engine.records import (
    Accumulators,
    ForceModel,
    Lists,
    Motion,
    Outputs,
    Particles,
)
from millsim.engine.store import remap_pairs, remap_walls
from millsim.scenario import Scenario, Wall
from millsim.scenario.choices import NORMAL, ROLLING, TANGENTIAL


@dataclass
class Model:
    """Static data: materials, walls and model choices."""

    material_names: list[str]
    pair: np.ndarray  # (nm, nm, N_PAIR)
    gravity: np.ndarray  # (2,) m/s²
    seg_local: np.ndarray  # (S, 4) segment endpoints relative to the wall centre, body frame [m]
    seg_wall: np.ndarray  # (S,) wall index of each segment
    seg_next: np.ndarray  # (S,) index of the next segment of the same polygon
    wall_center: np.ndarray  # (W, 2) m
    wall_w: np.ndarray  # (W,) target angular velocity [rad/s]
    wall_ramp: np.ndarray  # (W,) ramp time [s]
    wall_mat: np.ndarray  # (W,) material index
    wall_rmax: np.ndarray  # (W,) farthest vertex from the centre [m]
    model_n: int
    model_t: int
    model_r: int
    v_reg: float
    eta_r: float
    compliance: np.ndarray  # (nm,) (1 - ν²)/E per material [1/Pa]

    def place_walls(self, t: float, seg_world: np.ndarray) -> np.ndarray:
        """The wall segments in the world at time ``t`` [s], written into ``seg_world``
        (S, 4) [m] and returned (``walls.place_segments``: each wall turned by its angle
        at t about its centre)."""
        place_segments(
            t,
            self.seg_local,
            self.seg_wall,
            self.wall_center,
            self.wall_w,
            self.wall_ramp,
            seg_world,
        )
        return seg_world

    def force_model(self, seg_world: np.ndarray, dt: float) -> ForceModel:
        """The force loop's ``ForceModel`` with the segments' world positions
        ``seg_world`` (S, 4) [m] (placed by the loop) and the step ``dt`` [s]."""
        return ForceModel(
            pair=self.pair,
            gravity=self.gravity,
            seg_local=self.seg_local,
            seg_wall=self.seg_wall,
            seg_next=self.seg_next,
            seg_world=seg_world,
            wall_center=self.wall_center,
            wall_w=self.wall_w,
            wall_ramp=self.wall_ramp,
            wall_mat=self.wall_mat,
            model_n=self.model_n,
            model_t=self.model_t,
            model_r=self.model_r,
            v_reg=float(self.v_reg),
            eta_r=float(self.eta_r),
            dt=float(dt),
        )


@dataclass
class State:
    """Changing data: particles (SoA) and contact lists with their history."""

    ids: np.ndarray  # (N,) int64, stable particle identifiers
    x: np.ndarray  # (N, 2) position [m]
    v: np.ndarray  # (N, 2) velocity [m/s]
    a: np.ndarray  # (N, 2) acceleration [m/s²]
    b: np.ndarray  # (N, 2) jerk of the last step [m/s³]
    th: np.ndarray  # (N,) rotation angle [rad]
    w: np.ndarray  # (N,) spin [rad/s]
    al: np.ndarray  # (N,) angular acceleration [rad/s²]
    bb: np.ndarray  # (N,) angular jerk of the last step [rad/s³]
    radius: np.ndarray  # (N,) m
    mass: np.ndarray  # (N,) kg
    inertia: np.ndarray  # (N,) kg m²
    mat: np.ndarray  # (N,) material index
    # (N,) compression energy taken up in the contacts that ended [J]
    # (``engine.store.book_ended``; booked while ``Simulation.track_contacts``)
    damage: np.ndarray | None = None
    # (N,) specific fracture energy [J/kg] of the tavares breakage law (0: not drawn yet)
    strength: np.ndarray | None = None
    step: int = 0
    next_id: int = -1  # the id the next particle gets (ids are never reused)

    def motion(self) -> Motion:
        """The time loop's ``Motion`` of this state (its arrays, not copies)."""
        return Motion(
            x=self.x,
            v=self.v,
            a=self.a,
            b=self.b,
            th=self.th,
            w=self.w,
            al=self.al,
            bb=self.bb,
            radius=self.radius,
            mass=self.mass,
            inertia=self.inertia,
            mat=self.mat,
        )

    def particles(self, x: np.ndarray, v: np.ndarray, w: np.ndarray, dx, dth) -> Particles:
        """The force loop's ``Particles`` at positions ``x``, velocities ``v`` and spins
        ``w`` displaced by (``dx``, ``dth``) since this state, with its constants."""
        return Particles(x, v, w, dx, dth, self.radius, self.mass, self.inertia, self.mat)

    def __post_init__(self) -> None:
        if self.damage is None:
            self.damage = np.zeros(len(self.radius))
        if self.strength is None:
            self.strength = np.zeros(len(self.radius))
        if self.next_id < 0:
            self.next_id = int(self.ids.max()) + 1 if len(self.ids) else 0

    # the per-particle arrays, in the order a change of the set applies its map to them
    PER_PARTICLE = (
        "ids",
        "x",
        "v",
        "a",
        "b",
        "th",
        "w",
        "al",
        "bb",
        "radius",
        "mass",
        "inertia",
        "mat",
        "damage",
        "strength",
    )


class ParticleBlock(Protocol):
    """Particles a plug-in adds: positions (k, 2) [m], velocities (k, 2) [m/s], spins (k,)
    [1/s], radii (k,) [m] and material names (k,)."""

    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    radius: np.ndarray
    material: np.ndarray


@dataclass
class Addition:
    """What a plug-in adds to a scene: ``walls`` (appended to the scenario's, named
    ``wall_names`` in messages; with ``enclosing`` the last one is a container every
    particle starts inside), ``particles`` (before the scenario's, ids from 0) and
    ``data``, the plug-in's own, handed back to its ``attach``."""

    walls: list[Wall] = field(default_factory=list)
    wall_names: list[str] = field(default_factory=list)
    enclosing: bool = False
    particles: ParticleBlock | None = None
    data: Any = None


def build(scn: Scenario, additions: Sequence[Addition] = ()) -> tuple[Model, State]:
    """Arrays of a validated scenario with the plug-ins' ``additions``
    (``engine.plugins``): their walls after the scenario's (a mill's shell, the last
    wall), their particles before the scenario's (a mill's charge: the first
    particles, ids from 0)."""
    index = scn.material_index()
    walls = list(scn.walls) + [w for a in additions for w in a.walls]
    segs, seg_wall, seg_next, rmax = [], [], [], []
    for w, wall in enumerate(walls):
        c = np.asarray(wall.center, float)
        p = np.asarray(wall.vertices, float) - c
        q = np.roll(p, -1, axis=0)
        first = len(segs)
        nseg = len(p)
        for k in range(nseg):
            segs.append([p[k, 0], p[k, 1], q[k, 0], q[k, 1]])
            seg_wall.append(w)
            seg_next.append(first + (k + 1) % nseg)
        rmax.append(float(np.linalg.norm(p, axis=1).max()))
    model = Model(
        material_names=[m.name for m in scn.materials],
        pair=pair_table(
            scn.materials,
            scn.interactions,
            scn.contact.normal,
            scn.contact.resolved_damping(),
            scn.contact.normal_stiffness,
        ),
        gravity=np.asarray(scn.simulation.gravity, float),
        seg_local=np.asarray(segs, float).reshape(-1, 4),
        seg_wall=np.asarray(seg_wall, np.int64),
        seg_next=np.asarray(seg_next, np.int64),
        wall_center=np.asarray([w.center for w in walls], float).reshape(-1, 2),
        wall_w=np.asarray([w.angular_velocity for w in walls], float),
        wall_ramp=np.asarray([w.ramp_time for w in walls], float),
        wall_mat=np.asarray([index[w.material] for w in walls], np.int64),
        wall_rmax=np.asarray(rmax, float),
        model_n=NORMAL[scn.contact.normal],
        model_t=TANGENTIAL[scn.contact.tangential],
        model_r=ROLLING[scn.contact.rolling],
        v_reg=scn.contact.coulomb_regularization,
        eta_r=scn.contact.rolling_damping,
        compliance=np.asarray(
            [(1.0 - m.poisson_ratio**2) / m.youngs_modulus for m in scn.materials], float
        ),
    )
    ps = scn.particles
    blocks = [a.particles for a in additions if a.particles is not None]
    radius = np.concatenate([b.radius for b in blocks] + [[p.radius for p in ps]]).astype(float)
    n = len(radius)
    names = [m for b in blocks for m in b.material] + [p.material for p in ps]
    mat = np.asarray([index[m] for m in names], np.int64)
    rho = np.asarray([scn.materials[k].density for k in mat], float)
    mass = 4.0 / 3.0 * math.pi * rho * radius**3
    x = np.concatenate(
        [b.x for b in blocks] + [np.asarray([p.position for p in ps], float).reshape(-1, 2)]
    )
    v = np.concatenate(
        [b.v for b in blocks] + [np.asarray([p.velocity for p in ps], float).reshape(-1, 2)]
    )
    w = np.concatenate([b.w for b in blocks] + [[p.spin for p in ps]]).astype(float)
    state = State(
        ids=np.arange(n, dtype=np.int64),
        x=x,
        v=v,
        a=np.zeros((n, 2)),
        b=np.zeros((n, 2)),
        th=np.zeros(n),
        w=w,
        al=np.zeros(n),
        bb=np.zeros(n),
        radius=radius,
        mass=mass,
        inertia=0.4 * mass * radius**2,
        mat=mat,
    )
    return model, state


@dataclass
class ContactLists:
    """Verlet lists (CSR) of pairs and particle–segment candidates, with their history,
    and the pair constants ``pk`` of the listed pairs (``forces.pair_constants``, made
    by every build of the pair list: valid whenever the list is; a checkpoint is
    written without it and ``Simulation.restored`` makes it again)."""

    nb_start: np.ndarray
    nb_j: np.ndarray
    hist: np.ndarray
    hist_t: np.ndarray
    wnb_start: np.ndarray
    wnb_s: np.ndarray
    whist: np.ndarray
    whist_t: np.ndarray
    pk: np.ndarray | None = None

    @classmethod
    def empty(cls, n: int, pair_cap: int, wall_cap: int) -> ContactLists:
        z = np.zeros
        return cls(
            z(n + 1, np.int64),
            z(pair_cap, np.int64),
            z((pair_cap, N_HIST)),
            z((pair_cap, N_HIST)),
            z(n + 1, np.int64),
            z(wall_cap, np.int64),
            z((wall_cap, N_HIST)),
            z((wall_cap, N_HIST)),
            z((pair_cap, N_PAIRK)),
        )

    def record(self, pk: np.ndarray, newk: np.ndarray) -> Lists:
        """The force loop's ``Lists`` of these lists with the pair constants ``pk`` and
        the int64 scratch ``newk`` (as long as the pair list)."""
        return Lists(
            nb_start=self.nb_start,
            nb_j=self.nb_j,
            hist=self.hist,
            hist_t=self.hist_t,
            wnb_start=self.wnb_start,
            wnb_s=self.wnb_s,
            whist=self.whist,
            whist_t=self.whist_t,
            pk=pk,
            newk=newk,
        )

    def remap(self, old_to_new: np.ndarray, n_new: int) -> None:
        """Renumber the particles by ``old_to_new`` (-1: removed) for a set of ``n_new``
        particles, keeping the history of the pairs and wall contacts that stay
        (``store.remap_pairs``, ``store.remap_walls``: one compiled pass each)."""
        start, key, hist = (
            np.zeros(n_new + 1, np.int64),
            np.zeros_like(self.nb_j),
            np.zeros_like(self.hist),
        )
        remap_pairs(old_to_new, n_new, self.nb_start, self.nb_j, self.hist, start, key, hist)
        self.nb_start, self.nb_j, self.hist, self.hist_t = start, key, hist, hist.copy()
        start, seg, hist = (
            np.zeros(n_new + 1, np.int64),
            np.zeros_like(self.wnb_s),
            np.zeros_like(self.whist),
        )
        remap_walls(old_to_new, n_new, self.wnb_start, self.wnb_s, self.whist, start, seg, hist)
        self.wnb_start, self.wnb_s, self.whist, self.whist_t = start, seg, hist, hist.copy()

    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """(row, key) of every listed pair: particle i of row i and its partner j > i."""
        return np.repeat(np.arange(len(self.nb_start) - 1), np.diff(self.nb_start)), self.nb_j[
            : self.nb_start[-1]
        ]

    def grow(self, pair_cap: int | None = None, wall_cap: int | None = None) -> None:
        """Enlarge the capacities, keeping the current lists and their history."""

        def bigger(a: np.ndarray, cap: int) -> np.ndarray:
            b = np.zeros((cap,) + a.shape[1:], a.dtype)
            b[: len(a)] = a
            return b

        if pair_cap is not None:
            for name in ("nb_j", "hist", "hist_t", "pk"):
                setattr(self, name, bigger(getattr(self, name), pair_cap))
        if wall_cap is not None:
            for name in ("wnb_s", "whist", "whist_t"):
                setattr(self, name, bigger(getattr(self, name), wall_cap))


NEVER = 2**62  # a step or rebuild count no run reaches


@dataclass
class Listing:
    """The contact lists' build state: the positions ``x_build`` (N, 2) [m] and wall
    angles ``phi_build`` (W,) [rad] at the last build, the wall segments in the world
    ``seg_world`` (S, 4) [m] where they were last placed, the wall-segment grid
    (``cells.wall_segment_grid``) of cell width ``grid_cell`` [m], the rebuild count at
    which the store is next sorted, and the sorts so far."""

    x_build: np.ndarray
    phi_build: np.ndarray
    seg_world: np.ndarray
    wall_grid: tuple = ()
    grid_cell: float = 0.0
    rebuild_stop: int = NEVER
    reorders: int = 0


def new_outputs(n: int, n_walls: int, n_segments: int) -> Outputs:
    """Zeroed force-loop outputs (``records.Outputs``) for ``n`` particles, walls and
    segments."""
    return Outputs(
        force=np.zeros((n, 2)),
        torque=np.zeros(n),
        wall_torque=np.zeros(n_walls),
        diag=np.zeros(N_DIAG),
        rates=np.zeros(n_rates(n_walls)),
        pstat=np.zeros((n, 2)),  # contacts and Σ|F| [N] per particle
        imp_pend=np.zeros((2, IMP_BINS)),
        seg_rate=np.zeros(n_segments),
        seg_imp=np.zeros(n_segments),
    )


def new_books(n_walls: int, n_segments: int, n_stats: int) -> Accumulators:
    """Zeroed books of the run (``records.Accumulators``): the loop's ``n_stats``
    counters, the rates' time integrals since t = 0, collisions by impact energy since
    t = 0, abrasive work and impact energy per segment [J]."""
    return Accumulators(
        stats=np.zeros(n_stats, np.int64),
        acc=np.zeros(n_rates(n_walls)),
        imp_hist=np.zeros((2, IMP_BINS)),
        seg_wear=np.zeros((n_segments, 2)),
    )
