"""A run's settings as the engine resolves them before it starts: the threads, the
highest speed a contact may meet, the shortest contact and the time step, the skin, the
domain, the store's sorting, with the checks that refuse a scene that cannot run and
the warnings of one that runs poorly (docs/integrators.md)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numba
import numpy as np

from millsim.engine.scene import Model, State
from millsim.engine.start_checks import (
    check_motion,
    check_particles_in_scene,
    check_wall_speeds,
    steps_warning,
)
from millsim.engine.timestep import (
    HERTZ,
    ShortestContact,
    choose_dt,
    deepest_impact,
    nip_contact,
    nip_overlap,
    shortest_contact,
)
from millsim.errors import ScenarioError
from millsim.scenario import MAX_SPEED, Scenario
from millsim.scenario.choices import NORMAL

# A scene whose fastest impact would press an undamped Hertz overlap deeper than this
# fraction of the radius is refused before it runs (it would end on an unresolved
# overlap, ``integrators`` MAX_OVERLAP_RATIO).
MAX_IMPACT_OVERLAP = 0.25
# simulation.reorder_every = "auto": the store is sorted by the cells of the contact grid
# every this many list rebuilds, in scenes of at least this many particles (below, one
# sort costs more than the order saves; docs/benchmarks.md)
REORDER_REBUILDS = 20
REORDER_MIN_PARTICLES = 20000


@dataclass
class RunSettings:
    """What the engine resolved of ``[simulation]`` for a scene (SI units)."""

    integrator: str  # "velocity-verlet" or "newmark-iterative"
    dt: float  # time step [s]
    threads: int  # the force loop's threads (1 below config.PARALLEL_MIN_PARTICLES)
    expected_speed: float  # highest speed a contact may meet [m/s]
    shortest: ShortestContact  # the shortest contact dt resolves
    skin: float  # Verlet-list skin [m]
    bounds: np.ndarray  # (x0, x1, y0, y1) [m]: a particle that leaves it has escaped
    reorder_every: int  # list rebuilds between two sorts of the store (0: never)
    wall_names: list[str]  # each wall as messages name it
    warnings: list[str] = field(default_factory=list)
    active_set: bool = True  # newmark: later iterations only for unconverged particles


def normal_law(scn: Scenario) -> tuple[int, float]:
    """The normal law's code (``scenario.choices.NORMAL``) and Hooke's stiffness [N/m]
    (0: none)."""
    c = scn.contact
    return NORMAL[c.normal], float(c.normal_stiffness or 0.0)


def known_speeds(model: Model, state: State) -> tuple[float, float]:
    """(fastest particle surface |v| + |ω| r, fastest wall tip |Ω| r_max) [m/s] at
    the start: the speeds the scene has for sure."""
    s, m = state, model
    particle = float(np.max(np.hypot(s.v[:, 0], s.v[:, 1]) + np.abs(s.w) * s.radius, initial=0.0))
    return particle, float(np.max(np.abs(m.wall_w) * m.wall_rmax, initial=0.0))


def expected_speed(scn: Scenario, model: Model, state: State) -> float:
    """Highest speed a contact may meet [m/s]: given, or from the scene (the starting
    speeds, a fall across the whole scene, twice the walls' tip speed)."""
    m = model
    particle, tip = known_speeds(model, state)
    if scn.simulation.max_speed != "auto":
        given = float(scn.simulation.max_speed)
        if given < tip:
            raise ScenarioError(
                "simulation.max_speed",
                given,
                f"is below the walls' tip speed {tip:.3g} m/s (|Ω| times "
                "the farthest vertex): contacts with them reach it",
            )
        return given
    v = max(0.01, particle)
    pts = [state.x] + [
        m.wall_center[k] + m.seg_local[m.seg_wall == k, :2] for k in range(len(m.wall_w))
    ]
    allp = np.concatenate([p.reshape(-1, 2) for p in pts])
    g = float(np.hypot(*m.gravity))
    if len(allp):
        height = float(np.ptp(allp, axis=0).max())
        v = max(v, math.sqrt(2.0 * g * height))
    return max(v, 2.0 * tip)


def check_impacts(
    scn: Scenario, model: Model, state: State, smallest: dict[int, float], speed: float
) -> list[str]:
    """Refuse a scene whose fastest impact would press an undamped Hertz overlap of
    more than MAX_IMPACT_OVERLAP of the radius: at the given ``max_speed``, or at
    the speeds the scene has for sure (the particles' starting velocities and
    spins, the walls' tip speeds); at the estimate ``speed`` that adds the fall height,
    warn (the warnings are returned)."""
    walls = set(model.wall_mat.tolist())
    if scn.simulation.max_speed != "auto":
        sure = float(scn.simulation.max_speed)
    else:
        particle, tip = known_speeds(model, state)
        sure = max(particle, 2.0 * tip)
    law = normal_law(scn)
    deep = deepest_impact(scn.materials, smallest, walls, sure, *law)
    if deep.ratio > MAX_IMPACT_OVERLAP:
        raise ScenarioError(
            "simulation.max_speed",
            scn.simulation.max_speed,
            f"impacts at {sure:.3g} m/s (the particles' starting speeds and the walls' "
            f"tip speeds, or this key) would press {deep.what} by {deep.ratio:.0%} of "
            f"the smaller radius; the contact laws hold for small overlaps (at most "
            f"{MAX_IMPACT_OVERLAP:.0%} here): lower the speeds or stiffen the "
            f"{'contacts (contact.normal_stiffness)' if law[0] else 'materials'}",
        )
    deep = deepest_impact(scn.materials, smallest, walls, speed, *law)
    if deep.ratio > MAX_IMPACT_OVERLAP:
        return [
            f"impacts at the estimated highest speed, {speed:.3g} m/s (with "
            f"a fall across the whole scene), would press {deep.what} by {deep.ratio:.0%} "
            "of the smaller radius: a run that reaches it stops with an unresolved "
            "impact; stiffer materials or lower speeds avoid it"
        ]
    return []


def domain(model: Model) -> np.ndarray:
    """Domain a particle may not leave: the walls' box grown by its size on every side."""
    if not len(model.wall_w):
        return np.array([-np.inf, np.inf, -np.inf, np.inf])
    m = model
    r = m.wall_rmax
    lo = (m.wall_center - r[:, None]).min(axis=0)
    hi = (m.wall_center + r[:, None]).max(axis=0)
    size = float((hi - lo).max())
    return np.array([lo[0] - size, hi[0] + size, lo[1] - size, hi[1] + size])


def _threads(scn: Scenario, warnings: list[str]) -> int:
    """``simulation.threads`` on this machine: "auto" its cores, a number at most the
    threads Numba runs (with a warning if fewer than asked)."""
    th = scn.simulation.threads
    cores = min(numba.config.NUMBA_NUM_THREADS, os.cpu_count() or 1)
    threads = cores if th == "auto" else min(int(th), numba.config.NUMBA_NUM_THREADS)
    if th != "auto" and int(th) > threads:
        warnings.append(
            f"simulation.threads = {th}: this machine runs at most {threads}; using {threads}"
        )
    return threads


def _contact_scales(
    scn: Scenario, model: Model, state: State, speed: float, warnings: list[str]
) -> ShortestContact:
    """The shortest contact the time step must resolve (with velocity Verlet and
    breakage, the smallest daughter nipped between two of the heaviest particles), the
    impact checks, and a warning when that daughter would be pressed too deep."""
    s = state
    smallest: dict[int, float] = {}
    for k, r in zip(s.mat.tolist(), s.radius.tolist(), strict=True):
        smallest[k] = min(r, smallest.get(k, math.inf))
    for k, mat in enumerate(scn.materials):  # the smallest daughter a breakage can make
        if mat.breakage is not None and mat.breakage.breaks and k in smallest:
            smallest[k] = min(smallest[k], 0.5 * mat.breakage.min_size)
    walls = set(model.wall_mat.tolist())
    shortest = shortest_contact(scn.materials, smallest, walls, speed, *normal_law(scn))
    breaks = {k: r for k, r in smallest.items() if scn.materials[k].breakage is not None}
    deep = None
    if breaks and normal_law(scn)[0] == HERTZ:
        largest: dict[int, float] = {}
        for k, r in zip(s.mat.tolist(), s.radius.tolist(), strict=True):
            largest[k] = max(r, largest.get(k, 0.0))
        if scn.simulation.integrator == "velocity-verlet":
            nip = nip_contact(scn.materials, breaks, largest, speed)
            if nip.t_c < shortest.t_c:
                shortest = nip
        deep = nip_overlap(scn.materials, breaks, largest, speed)
    warnings += check_impacts(scn, model, state, smallest, speed)
    if deep is not None and deep.ratio > MAX_IMPACT_OVERLAP:
        warnings.append(
            f"at the estimated highest speed, {speed:.3g} m/s, the "
            f"smallest daughter a breakage can make, {deep.what}, would be pressed by "
            f"{deep.ratio:.0%} of its radius (the contact laws hold to about "
            f"{MAX_IMPACT_OVERLAP:.0%}); a run that reaches 50 % stops with an "
            "unresolved overlap: stiffer materials (less softening) or a larger "
            "min_size avoid it"
        )
    return shortest


def configure(
    scn: Scenario,
    model: Model,
    state: State,
    wall_names: list[str],
    added: int,
    enclosing: int | None,
) -> RunSettings:
    """The settings of a run of ``scn`` on the built ``model`` and ``state``, after the
    checks that refuse what cannot run (``ScenarioError``): wall speeds, impacts, the
    motion per step, the explicit particles (the rows from ``added`` on) inside the
    domain, clear of the walls and inside wall ``enclosing`` (a mill's shell, or
    None)."""
    sim = scn.simulation
    warnings: list[str] = []
    threads = _threads(scn, warnings)
    check_wall_speeds(model, wall_names, MAX_SPEED)
    speed = expected_speed(scn, model, state)
    shortest = _contact_scales(scn, model, state, speed, warnings)
    dt = choose_dt(sim.dt, shortest, sim.steps_per_contact)
    n = len(state.radius)
    r_min = float(state.radius.min()) if n else math.inf
    dt = check_motion(dt, sim.dt == "auto", speed, r_min)
    if sim.dt != "auto" and dt > shortest.t_c / 20.0:
        warnings.append(
            f"simulation.dt = {dt:.3g} s resolves the shortest contact "
            f"({shortest.what}, t_c = {shortest.t_c:.3g} s) with only "
            f"{shortest.t_c / dt:.1f} steps; 20 are usual (restitution and "
            "contact times lose accuracy, docs/integrators.md)"
        )
    sk = sim.skin
    skin = (
        0.5 * float(state.radius.mean())
        if sk == "auto" and n
        else float(sk if sk != "auto" else 1e-3)
    )
    bounds = domain(model)
    check_particles_in_scene(model, state, added, bounds, wall_names, enclosing)
    long_run = steps_warning(sim.duration / dt, n, dt)
    if long_run:
        warnings.append(long_run)
    ro = sim.reorder_every
    reorder = (REORDER_REBUILDS if n >= REORDER_MIN_PARTICLES else 0) if ro == "auto" else int(ro)
    return RunSettings(
        sim.integrator, dt, threads, speed, shortest, skin, bounds, reorder, wall_names, warnings
    )
