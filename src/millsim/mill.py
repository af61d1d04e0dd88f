"""The mill: shell and lifter polygon, critical speed, charge placement and settling.

docs/model.md §3 and docs/mill.md.  The shell with its liner is one closed polygon wall rotating
counter-clockwise about the mill axis.  The critical speed is
n_c = (1/2π) sqrt(2 g / (D - d)) rev/s (d the largest charge diameter), so
Ω = φ_c sqrt(2 g / (D - d)) rad/s.  The charge is placed on a hexagonal grid from
the bottom up without overlap and settled under gravity with the mill at rest; the
settled state is cached on disk (``MILLSIM_CACHE``, default ~/.cache/millsim), keyed
by everything that shapes it, so that runs at other speeds start from it.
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

from millsim.errors import ScenarioError
from millsim.geometry import distance_to_polygon, inside_polygon

if TYPE_CHECKING:
    from millsim.scenario import Scenario

PACKING_2D = 0.84  # area fraction of a settled bed of discs (random close packing)
MAX_DEFAULT_SEGMENTS = 20000  # the automatic segment count stops here (tiny balls, big mill)


@dataclass
class Lifters:
    """[mill.lifters]: ``count`` bars of ``height`` [m] and top ``width`` [m]; each face
    is tilted ``face_angle`` [deg] from the bar's centre line (0: rectangular bar)."""

    height: float
    width: float
    count: int = 8
    face_angle: float = 0.0


@dataclass
class MillSpec:
    """[mill]: the drum.  Lengths in m, speeds as a fraction of critical or in rpm."""

    diameter: float
    material: str
    speed_fraction: float | None = None
    rpm: float | None = None
    ramp_time: float = 0.0
    segments: int | str = "auto"
    length: float | str = "auto"
    center: tuple[float, float] = (0.0, 0.0)
    lifters: Lifters | None = None
    liner: list[tuple[float, float]] | None = None
    settle_time: float = 2.0
    average_after: float | str = "auto"


@dataclass
class Charge:
    """[[charge]]: particles of one material, by fill fraction J, count, mass [kg] or
    ore-to-voids ratio U (``voids_filling``: the entry's bed at rest fills U of the voids
    of the other entries' bed), and sizes."""

    material: str
    fill_fraction: float | None = None
    count: int | None = None
    mass: float | None = None
    voids_filling: float | None = None
    diameters: list[float] | None = None
    mass_fractions: list[float] | None = None
    diameter_range: tuple[float, float] | None = None


@dataclass
class MillGeometry:
    vertices: np.ndarray  # (V, 2) relative to the axis, body frame at angle 0 [m]
    kinds: np.ndarray  # (V,) segment kind: 0 shell, 1 lifter (segment from vertex k to k+1)
    radius: float  # inner shell radius D/2 [m]
    inner_radius: float  # radius of the lifter tops (or the liner's innermost point) [m]


# ------------------------------------------------------------------ geometry
def critical_omega(diameter: float, d: float, g: float) -> float:
    """Ω_c = sqrt(2 g / (D - d)) [rad/s]: the outermost ball just centrifuges."""
    return math.sqrt(2.0 * g / (diameter - d))


def default_segments(radius: float, r_min: float) -> int:
    """Smallest segment count whose chord sag R(1 - cos(π/n)) is below 1 % of r_min
    (at most MAX_DEFAULT_SEGMENTS)."""
    n = math.pi / math.acos(1.0 - 0.01 * r_min / radius)
    return min(max(16, math.ceil(n)), MAX_DEFAULT_SEGMENTS)


def _face_base(top: np.ndarray, direction: np.ndarray, radius: float) -> np.ndarray:
    """Where the face line top + s·direction (s > 0) meets the shell circle."""
    b = float(top @ direction)
    c = float(top @ top) - radius * radius
    a = float(direction @ direction)
    s = (-b + math.sqrt(b * b - a * c)) / a
    return top + s * direction


def shell_polygon(spec: MillSpec, r_min: float) -> MillGeometry:
    """The shell (circle of ``segments`` chords) with its lifters, or the given liner."""
    radius = 0.5 * spec.diameter
    if spec.liner is not None:
        v = np.asarray(spec.liner, float)
        return MillGeometry(v, np.zeros(len(v), np.int64), radius,
                            float(np.linalg.norm(v, axis=1).min()))  # fmt: skip
    nseg = default_segments(radius, r_min) if spec.segments == "auto" else int(spec.segments)
    if spec.lifters is None or spec.lifters.count == 0:
        phi = 2 * np.pi * np.arange(nseg) / nseg
        v = radius * np.column_stack([np.cos(phi), np.sin(phi)])
        return MillGeometry(v, np.zeros(nseg, np.int64), radius, radius)
    lf = spec.lifters
    tan = math.tan(math.radians(lf.face_angle))
    verts: list[np.ndarray] = []
    kinds: list[int] = []
    bars = []
    for k in range(lf.count):
        phi = 2 * math.pi * k / lf.count
        u = np.array([math.cos(phi), math.sin(phi)])  # centre line, outwards
        p = np.array([-math.sin(phi), math.cos(phi)])  # counter-clockwise tangent
        top_m = (radius - lf.height) * u - 0.5 * lf.width * p  # trailing top corner
        top_p = (radius - lf.height) * u + 0.5 * lf.width * p  # leading top corner
        base_m = _face_base(top_m, u - tan * p, radius)
        base_p = _face_base(top_p, u + tan * p, radius)
        bars.append((base_m, top_m, top_p, base_p))
    ang = [(math.atan2(b[0][1], b[0][0]), math.atan2(b[3][1], b[3][0])) for b in bars]
    for k, (base_m, top_m, top_p, base_p) in enumerate(bars):
        verts += [base_m, top_m, top_p, base_p]
        kinds += [1, 1, 1, 0]  # the base_p → next arc segment is shell
        # shell arc from this bar's leading base to the next bar's trailing base
        a0 = ang[k][1]
        a1 = ang[(k + 1) % lf.count][0]
        while a1 <= a0:
            a1 += 2 * math.pi
        steps = max(1, math.ceil((a1 - a0) / (2 * math.pi / nseg)))
        for j in range(1, steps):
            a = a0 + (a1 - a0) * j / steps
            verts.append(np.array([radius * math.cos(a), radius * math.sin(a)]))
            kinds.append(0)
    return MillGeometry(np.array(verts), np.array(kinds, np.int64), radius,
                        radius - lf.height)  # fmt: skip


def check_lifters(spec: MillSpec, path: str) -> None:
    """Lifters must be lower than the radius and must not overlap their neighbours."""
    lf = spec.lifters
    if lf is None:
        return
    radius = 0.5 * spec.diameter
    if lf.height >= radius:
        raise ScenarioError(f"{path}.height", lf.height,
                            f"lifters must be lower than the shell radius {radius:g} m")
    base = lf.width + 2 * lf.height * math.tan(math.radians(lf.face_angle))
    if lf.width >= 2 * (radius - lf.height) or base * lf.count >= 2 * math.pi * radius * 0.95:
        raise ScenarioError(f"{path}.width", lf.width,
                            f"{lf.count} lifters this wide do not fit on the shell "
                            f"(base width {base:g} m each, circumference "
                            f"{2 * math.pi * radius:.4g} m)")  # fmt: skip


# ------------------------------------------------------------------ charge
def _mean_cube(charge: Charge) -> float:
    """E[d³] [m³] over the entry's particles (by number)."""
    if charge.diameter_range is not None:
        lo, hi = charge.diameter_range
        if hi == lo:
            return lo**3
        return (hi**4 - lo**4) / (4 * (hi - lo))  # d uniform
    d = np.asarray(charge.diameters, float)
    return float(np.sum(_number_fractions(charge) * d**3))


def charge_count(charge: Charge, area: float, density: float = 0.0,
                 bed_area: float = 0.0) -> int:  # fmt: skip
    """Particles of one charge entry: its count; the fill fraction J of the shell's
    cross-section ``area`` [m²] packed at PACKING_2D with the entry's mean disc area; its
    mass [kg] over the mean sphere's (``density`` [kg/m³]); or with ``voids_filling`` U
    the discs that fill U of the voids of a bed of the other entries' discs (their disc
    area ``bed_area`` [m²], at PACKING_2D: voids (1 - φ)/φ of it, filled by a bed of this
    entry at φ too)."""
    if charge.count is not None:
        return charge.count
    mean_area = _mean_area(charge)
    if charge.mass is not None:
        return max(1, round(charge.mass / (density * math.pi / 6 * _mean_cube(charge))))
    if charge.voids_filling is not None:
        return max(1, round(charge.voids_filling * (1.0 - PACKING_2D) * bed_area / mean_area))
    return max(1, round(PACKING_2D * charge.fill_fraction * area / mean_area))


def _mean_area(charge: Charge) -> float:
    """E[π d²/4] [m²] over the entry's particles (the arithmetic the counts of a given
    fill fraction were always made with: 157.5 balls round to 157 in the lab mill)."""
    if charge.diameter_range is not None:
        lo, hi = charge.diameter_range
        return math.pi / 4 * (lo * lo + lo * hi + hi * hi) / 3  # d uniform
    d = np.asarray(charge.diameters, float)
    return float(np.sum(_number_fractions(charge) * math.pi * d * d / 4))


def charge_counts(scn: Scenario) -> list[int]:
    """The particle count of every [[charge]] entry of a mill scenario (those by
    ``voids_filling`` after the others, whose bed they fill)."""
    area = math.pi * (0.5 * scn.mill.diameter) ** 2
    rho = {m.name: m.density for m in scn.materials}
    counts = [0 if c.voids_filling is not None else charge_count(c, area, rho[c.material])
              for c in scn.charge]  # fmt: skip
    bed = sum(n * _mean_area(c) for n, c in zip(counts, scn.charge, strict=True))
    return [charge_count(c, area, rho[c.material], bed) if c.voids_filling is not None else n
            for n, c in zip(counts, scn.charge, strict=True)]  # fmt: skip


def _number_fractions(charge: Charge) -> np.ndarray:
    """Number fractions of the listed diameters (equal numbers unless mass fractions given)."""
    d = np.asarray(charge.diameters, float)
    f = np.asarray(charge.mass_fractions if charge.mass_fractions else [1.0 / len(d)] * len(d))
    if charge.mass_fractions is None and len(d) > 1:
        f = d**3 / np.sum(d**3)  # equal numbers of each size
    num = f / d**3  # number fractions from mass fractions (same density)
    num /= num.sum()
    return num


def charge_radii(charge: Charge, total: int, rng: np.random.Generator) -> np.ndarray:
    """The radii [m] of ``total`` particles of one charge entry."""
    if charge.diameter_range is not None:
        lo, hi = charge.diameter_range
        return 0.5 * rng.uniform(lo, hi, total)
    d = np.asarray(charge.diameters, float)
    num = _number_fractions(charge)
    counts = np.floor(num * total).astype(int)
    rest = total - counts.sum()
    counts[np.argsort(-(num * total - counts))[:rest]] += 1
    radii = np.repeat(0.5 * d, counts)
    rng.shuffle(radii)
    return radii


def place_charge(radii: np.ndarray, geom: MillGeometry, gravity: np.ndarray,
                 obstacles: list[np.ndarray] = ()) -> np.ndarray:  # fmt: skip
    """Positions (relative to the axis) on a hexagonal grid, lowest first, clear of the
    liner and outside the ``obstacles`` (polygons relative to the axis: the scenario's
    [[walls]] inside the mill)."""
    if len(radii) == 0:
        return np.zeros((0, 2))
    pitch = 2.0 * radii.max() * 1.02
    down = gravity / (np.linalg.norm(gravity) or 1.0)
    if not np.any(gravity):
        down = np.array([0.0, -1.0])
    side = np.array([-down[1], down[0]])
    r = geom.radius
    n_side = int(2 * r / pitch) + 2
    rows = int(2 * r / (pitch * math.sqrt(3) / 2)) + 2
    jj, ii = np.meshgrid(np.arange(rows), np.arange(-n_side, n_side + 1), indexing="ij")
    h = (-r + jj * pitch * math.sqrt(3) / 2).reshape(-1, 1)  # height along -down
    s = ((ii + 0.5 * (jj % 2)) * pitch).reshape(-1, 1)
    pts = -down * h + side * s
    pts = pts[np.linalg.norm(pts, axis=1) < r]
    ok = inside_polygon(pts, geom.vertices)
    pts = pts[ok]
    pts = pts[distance_to_polygon(pts, geom.vertices) > radii.max() * 1.02]
    for poly in obstacles:
        pts = pts[~inside_polygon(pts, poly)]
        pts = pts[distance_to_polygon(pts, poly) > radii.max() * 1.02]
    order = np.lexsort((pts @ side, -(pts @ down)))
    if len(order) < len(radii):
        raise ScenarioError("charge", f"{len(radii)} particles",
                            f"the charge does not fit in the mill: room for {len(order)} on the "
                            "placement grid; lower fill_fraction or count")  # fmt: skip
    return pts[order[: len(radii)]]


# ------------------------------------------------------------------ settling
def cache_dir() -> Path:
    return Path(os.environ.get("MILLSIM_CACHE", Path.home() / ".cache" / "millsim"))


@functools.cache
def _code_fingerprint() -> str:
    """Hash of the sources that shape a settled charge, so that a cache made by other
    physics code is never reused."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for rel in ("mill.py", "integrators.py", "scene.py", "materials.py", "contact/models.py",
                "contact/forces.py", "contact/cells.py", "contact/walls.py"):  # fmt: skip
        h.update((root / rel).read_bytes())
    return h.hexdigest()[:16]


def settle_key(scn: Scenario) -> str:
    """Hash of everything that shapes the settled charge (not the speed)."""
    from millsim import __version__

    m = asdict(scn.mill)
    for k in ("speed_fraction", "rpm", "ramp_time", "average_after", "length"):
        m.pop(k)
    d = {
        "version": __version__,
        "code": _code_fingerprint(),
        "mill": m,
        "charge": [asdict(c) for c in scn.charge],
        **({"walls": [{"vertices": w.vertices, "center": w.center, "material": w.material}
                      for w in scn.walls]} if scn.walls else {}),
        # (breakage is off while settling: it does not shape the settled charge)
        "materials": [{k: v for k, v in asdict(x).items() if k != "breakage"}
                      for x in scn.materials],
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
        return SettledCharge(z["x"], z["v"], z["w"], z["radius"], z["material"].astype(str),
                             float(z["kinetic_energy"]), float(z["settle_time"]),
                             str(path))  # fmt: skip
    settled = settle(scn, geom)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, x=settled.x, v=settled.v, w=settled.w, radius=settled.radius,
             material=settled.material.astype("U"), kinetic_energy=settled.kinetic_energy,
             settle_time=settled.settle_time)  # fmt: skip
    os.replace(tmp, path)
    settled.path = str(path)
    return settled


def settle(scn: Scenario, geom: MillGeometry) -> SettledCharge:
    """Place the charge and let it fall and come to rest in the mill at rest.

    Stops when the kinetic energy is below 1e-6 M g D or after ``mill.settle_time``.
    """
    from millsim.scenario import Particle, Scenario, SimulationSettings, Wall
    from millsim.simulation import Simulation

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
    obstacles = [np.asarray(w.vertices, float) - np.asarray(c) for w in scn.walls]
    pos = place_charge(radii, geom, gravity, obstacles) + np.asarray(c)
    wall = Wall(scn.mill.material, [tuple(map(float, v + np.asarray(c))) for v in geom.vertices],
                c, 0.0)  # fmt: skip
    # the scenario's other walls settle with the charge, at rest
    others = [Wall(w.material, w.vertices, w.center, 0.0) for w in scn.walls]
    sim_settings = SimulationSettings(**{**asdict(scn.simulation), "dt": "auto",
                                         "max_speed": "auto"})  # fmt: skip
    # the charge settles without breaking (its breakage starts with the run)
    unbroken = [dataclasses.replace(m, breakage=None) for m in scn.materials]
    pscn = Scenario(materials=unbroken, interactions=scn.interactions,
                    walls=[*others, wall],
                    particles=[Particle(str(m), float(r), (float(p[0]), float(p[1])))
                               for m, r, p in zip(mats, radii, pos, strict=True)],
                    simulation=sim_settings, contact=scn.contact)  # fmt: skip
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
    return SettledCharge(s.x.copy(), s.v.copy(), s.w.copy(), s.radius.copy(), mats, ekin,
                         sim.time)  # fmt: skip


def mill_omega(scn: Scenario, d_max: float) -> float:
    """Target angular velocity of the shell [rad/s], counter-clockwise."""
    spec = scn.mill
    if spec.rpm is not None:
        return spec.rpm * 2 * math.pi / 60.0
    g = float(np.linalg.norm(scn.simulation.gravity))
    return spec.speed_fraction * critical_omega(spec.diameter, d_max, g)


def particle_diameters(scn: Scenario) -> list[float]:
    """Every diameter [m] a mill scenario's particles can have: the charges' sizes (or
    the ends of their ranges) and the explicit particles'."""
    ds = [2 * p.radius for p in scn.particles]
    for c in scn.charge:
        ds += list(c.diameters) if c.diameters else list(c.diameter_range)
    return ds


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
            charge = SettledCharge(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0),
                                   np.zeros(0, dtype=str))  # fmt: skip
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
            raise ScenarioError(f"particles[{k}].position", list(p.position),
                                "overlaps the settled charge; explicit particles must not "
                                "overlap it")  # fmt: skip
