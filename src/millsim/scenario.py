"""Scenario: a TOML file (or a dict, or dataclasses built in code) → validated dataclasses.

Every key is checked before anything runs; a bad value raises ``ScenarioError``
naming the key (dotted path), the value and what is allowed.  ``Scenario.to_dict``
gives the fully resolved scenario that a run writes next to its results, and
``Scenario.from_dict(s.to_dict())`` gives ``s`` back.  Units: SI (m, kg, s, Pa,
rad); see docs/scenario.md for every key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from millsim.contact.models import ROLLING, TANGENTIAL
from millsim.errors import ScenarioError
from millsim.integrators import INTEGRATORS
from millsim.materials import Interaction, Material
from millsim.mill import Charge, Lifters, MillSpec, check_lifters

_REQUIRED = object()


# ------------------------------------------------------------------ dataclasses
@dataclass
class SimulationSettings:
    """[simulation]: duration [s], dt [s] or "auto", integrator, seed, gravity [m/s²]."""

    duration: float = 1.0
    dt: float | str = "auto"
    integrator: str = "newmark-iterative"
    seed: int = 0
    gravity: tuple[float, float] = (0.0, -9.81)
    steps_per_contact: float = 20.0
    max_speed: float | str = "auto"
    rtol: float = 1e-4
    atol: float = 1e-6
    max_iterations: int = 20
    skin: float | str = "auto"
    threads: int | str = "auto"


@dataclass
class ContactSettings:
    """[contact]: model per slot, regularisations."""

    normal: str = "hertz"
    tangential: str = "mindlin"
    rolling: str = "constant"
    coulomb_regularization: float = 1e-4
    rolling_damping: float = 0.3


@dataclass
class Wall:
    """[[walls]]: a closed polygon (vertices [m]) rotating about ``center`` [m].

    ``angular_velocity`` Ω [rad/s], counter-clockwise positive; with ``ramp_time``
    [s] > 0 the speed grows linearly from 0 to Ω over that time.
    """

    material: str
    vertices: list[tuple[float, float]]
    center: tuple[float, float] = (0.0, 0.0)
    angular_velocity: float = 0.0
    ramp_time: float = 0.0


@dataclass
class Particle:
    """[[particles]]: one sphere: radius [m], position [m], velocity [m/s], spin [rad/s]."""

    material: str
    radius: float
    position: tuple[float, float]
    velocity: tuple[float, float] = (0.0, 0.0)
    spin: float = 0.0


@dataclass
class OutputSettings:
    """[output]: frame_interval, series_interval and checkpoint_interval [s]."""

    frame_interval: float | str = "auto"
    series_interval: float | str = "auto"
    checkpoint_interval: float | str = "auto"


@dataclass
class Scenario:
    """A whole scene and how to run it."""

    materials: list[Material]
    particles: list[Particle] = field(default_factory=list)
    walls: list[Wall] = field(default_factory=list)
    interactions: list[Interaction] = field(default_factory=list)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    contact: ContactSettings = field(default_factory=ContactSettings)
    output: OutputSettings = field(default_factory=OutputSettings)
    mill: MillSpec | None = None
    charge: list[Charge] = field(default_factory=list)

    # -------------------------------------------------------------- loading
    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Read and validate a scenario file."""
        path = Path(path)
        try:
            with path.open("rb") as fh:
                data = tomllib.load(fh)
        except FileNotFoundError:
            raise ScenarioError("scenario", str(path), "file not found") from None
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError("scenario", str(path), f"not valid TOML ({exc})") from None
        return cls.from_dict(data)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scenario:
        """Validate a scenario given as nested dicts and lists (the TOML layout)."""
        _check_keys(data, "", _TOP_KEYS)
        materials = [_material(m, f"materials[{k}]") for k, m in
                     enumerate(_list_of_tables(data, "materials", required=True))]  # fmt: skip
        names = [m.name for m in materials]
        for k, name in enumerate(names):
            if names.index(name) != k:
                raise ScenarioError(f"materials[{k}].name", name, "material names must be unique")
        scn = cls(
            materials=materials,
            interactions=[_interaction(d, f"interactions[{k}]", names) for k, d in
                          enumerate(_list_of_tables(data, "interactions"))],  # fmt: skip
            walls=[_wall(d, f"walls[{k}]", names) for k, d in
                   enumerate(_list_of_tables(data, "walls"))],  # fmt: skip
            particles=[_particle(d, f"particles[{k}]", names) for k, d in
                       enumerate(_list_of_tables(data, "particles"))],  # fmt: skip
            simulation=_simulation(_table(data, "simulation")),
            contact=_contact(_table(data, "contact")),
            output=_output(_table(data, "output")),
            mill=_mill(data["mill"], names) if "mill" in data else None,
            charge=[_charge(d, f"charge[{k}]", names) for k, d in
                    enumerate(_list_of_tables(data, "charge"))],  # fmt: skip
        )
        if scn.charge and scn.mill is None:
            raise ScenarioError("charge", data["charge"], "a [[charge]] needs a [mill]")
        _check_overlaps(scn.particles)
        return scn

    def validate(self) -> Scenario:
        """Validate a scenario built in code (returns the validated copy)."""
        return Scenario.from_dict(self.to_dict())

    def to_dict(self) -> dict[str, Any]:
        """The scenario as plain dicts and lists, every default filled in."""

        def clean(obj: Any) -> Any:
            if isinstance(obj, dict):
                return {k: clean(v) for k, v in obj.items() if v is not None}
            if isinstance(obj, list | tuple):
                return [clean(v) for v in obj]
            if isinstance(obj, np.generic):
                return obj.item()
            return obj

        out = clean(
            {
                "simulation": asdict(self.simulation),
                "contact": asdict(self.contact),
                "output": asdict(self.output),
                "materials": [asdict(m) for m in self.materials],
                "interactions": [asdict(i) for i in self.interactions],
                "walls": [asdict(w) for w in self.walls],
                "particles": [asdict(p) for p in self.particles],
            }
        )
        if self.mill is not None:
            out["mill"] = clean(asdict(self.mill))
            if self.mill.liner is not None:  # the file's layout: [mill.liner] vertices = [...]
                out["mill"]["liner"] = {"vertices": clean(self.mill.liner)}
            out["charge"] = [clean(asdict(c)) for c in self.charge]
        return out

    def material_index(self) -> dict[str, int]:
        return {m.name: k for k, m in enumerate(self.materials)}


_TOP_KEYS = ("simulation", "contact", "materials", "interactions", "walls", "particles", "output",
             "mill", "charge")


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file."""
    return Scenario.from_toml(path)


# ------------------------------------------------------------------ validators
def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _check_keys(d: Any, path: str, allowed: tuple[str, ...]) -> None:
    if not isinstance(d, dict):
        raise ScenarioError(path or "scenario", d, "must be a table")
    for key in d:
        if key not in allowed:
            raise ScenarioError(_join(path, key), d[key],
                                "unknown key; allowed: " + ", ".join(allowed))  # fmt: skip


def _table(data: dict, key: str) -> dict:
    d = data.get(key, {})
    if not isinstance(d, dict):
        raise ScenarioError(key, d, "must be a table [" + key + "]")
    return d


def _list_of_tables(data: dict, key: str, required: bool = False) -> list[dict]:
    if key not in data:
        if required:
            raise ScenarioError(key, None, f"at least one [[{key}]] entry is required")
        return []
    d = data[key]
    if not isinstance(d, list) or not all(isinstance(x, dict) for x in d):
        raise ScenarioError(key, d, f"must be an array of tables [[{key}]]")
    if required and not d:
        raise ScenarioError(key, d, f"at least one [[{key}]] entry is required")
    return d


def _number(d: dict, key: str, path: str, default: Any = _REQUIRED, *, lo: float | None = None,
            hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
            allow: tuple[str, ...] = ()) -> Any:  # fmt: skip
    """A finite number within [lo, hi] (open ends if asked), or one of the strings ``allow``."""
    name = _join(path, key)
    if key not in d:
        if default is _REQUIRED:
            raise ScenarioError(name, None, "required key is missing")
        return default
    val = d[key]
    if isinstance(val, str) and val in allow:
        return val
    what = "a number"
    if lo is not None or hi is not None:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        what += f" in {left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{right}"
    if allow:
        what += " or " + " or ".join(repr(a) for a in allow)
    if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
        raise ScenarioError(name, val, f"must be {what}")
    if lo is not None and (val < lo or (lo_open and val == lo)):
        raise ScenarioError(name, val, f"must be {what}")
    if hi is not None and (val > hi or (hi_open and val == hi)):
        raise ScenarioError(name, val, f"must be {what}")
    return float(val)


def _integer(d: dict, key: str, path: str, default: int, lo: int) -> int:
    name = _join(path, key)
    val = d.get(key, default)
    if isinstance(val, bool) or not isinstance(val, int) or val < lo:
        raise ScenarioError(name, val, f"must be an integer ≥ {lo}")
    return int(val)


def _choice(d: dict, key: str, path: str, choices: Any, default: str) -> str:
    val = d.get(key, default)
    if val not in choices:
        allowed = ", ".join(map(repr, choices))
        raise ScenarioError(_join(path, key), val, "must be one of " + allowed)
    return val


def _name(d: dict, key: str, path: str, names: list[str] | None = None) -> str:
    name = _join(path, key)
    if key not in d:
        raise ScenarioError(name, None, "required key is missing")
    val = d[key]
    if not isinstance(val, str) or not val:
        raise ScenarioError(name, val, "must be a non-empty string")
    if names is not None and val not in names:
        raise ScenarioError(name, val, "unknown material; defined: " + ", ".join(names))
    return val


def _pair(val: Any, name: str) -> tuple[float, float]:
    if (not isinstance(val, list | tuple) or len(val) != 2 or
            any(isinstance(c, bool) or not isinstance(c, int | float) or not math.isfinite(c)
                for c in val)):  # fmt: skip
        raise ScenarioError(name, val, "must be a pair of finite numbers [x, y]")
    return (float(val[0]), float(val[1]))


def _vec2(d: dict, key: str, path: str, default: Any = _REQUIRED) -> tuple[float, float]:
    name = _join(path, key)
    if key not in d:
        if default is _REQUIRED:
            raise ScenarioError(name, None, "required key is missing")
        return default
    return _pair(d[key], name)


_MATERIAL_KEYS = tuple(f.name for f in fields(Material))
_INTERACTION_KEYS = tuple(f.name for f in fields(Interaction))


def _material(d: dict, path: str) -> Material:
    _check_keys(d, path, _MATERIAL_KEYS)
    return Material(
        name=_name(d, "name", path),
        density=_number(d, "density", path, lo=0.0, lo_open=True),
        youngs_modulus=_number(d, "youngs_modulus", path, lo=0.0, lo_open=True),
        poisson_ratio=_number(d, "poisson_ratio", path, lo=-1.0, hi=0.5, lo_open=True,
                              hi_open=True),  # fmt: skip
        restitution=_number(d, "restitution", path, lo=0.0, hi=1.0, lo_open=True),
        sliding_friction=_number(d, "sliding_friction", path, 0.0, lo=0.0),
        rolling_friction=_number(d, "rolling_friction", path, 0.0, lo=0.0),
    )


def _interaction(d: dict, path: str, names: list[str]) -> Interaction:
    _check_keys(d, path, _INTERACTION_KEYS)
    pair = d.get("materials")
    if not isinstance(pair, list) or len(pair) != 2:
        raise ScenarioError(_join(path, "materials"), pair, "must be a list of two material names")
    for k in range(2):
        if pair[k] not in names:
            raise ScenarioError(_join(path, "materials"), pair,
                                "unknown material; defined: " + ", ".join(names))  # fmt: skip
    return Interaction(
        materials=(pair[0], pair[1]),
        restitution=_number(d, "restitution", path, None, lo=0.0, hi=1.0, lo_open=True),
        sliding_friction=_number(d, "sliding_friction", path, None, lo=0.0),
        rolling_friction=_number(d, "rolling_friction", path, None, lo=0.0),
    )


def _wall(d: dict, path: str, names: list[str]) -> Wall:
    _check_keys(d, path, tuple(f.name for f in fields(Wall)))
    name = _join(path, "vertices")
    raw = d.get("vertices")
    if not isinstance(raw, list):
        raise ScenarioError(name, raw, "must be a list of [x, y] vertices of a closed polygon")
    verts = [_pair(v, f"{name}[{k}]") for k, v in enumerate(raw)]
    if len(verts) > 1 and verts[0] == verts[-1]:
        verts = verts[:-1]  # the closing vertex repeated: accepted
    check_polygon(verts, name)
    return Wall(
        material=_name(d, "material", path, names),
        vertices=verts,
        center=_vec2(d, "center", path, (0.0, 0.0)),
        angular_velocity=_number(d, "angular_velocity", path, 0.0),
        ramp_time=_number(d, "ramp_time", path, 0.0, lo=0.0),
    )


def check_polygon(verts: list[tuple[float, float]], name: str) -> None:
    """Reject a polygon with < 3 vertices, a zero-length edge, no area, or crossing edges."""
    n = len(verts)
    shown = [list(v) for v in verts]
    if n < 3:
        raise ScenarioError(name, shown, "a closed polygon needs at least 3 distinct vertices")
    p = np.asarray(verts, float)
    q = np.roll(p, -1, axis=0)
    edge = np.linalg.norm(q - p, axis=1)
    scale = float(np.ptp(p, axis=0).max())
    if scale == 0.0 or np.any(edge <= 1e-12 * scale):
        k = int(np.argmin(edge))
        raise ScenarioError(name, shown,
                            f"edge {k} has zero length (repeated vertex {p[k].tolist()})")
    # Proper or touching crossings of non-adjacent edges.
    a, b = p[:, None, :], q[:, None, :]
    c, d = p[None, :, :], q[None, :, :]

    def orient(u, v, w):
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (
            v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0])  # fmt: skip

    o1, o2 = orient(a, b, c), orient(a, b, d)
    o3, o4 = orient(c, d, a), orient(c, d, b)
    cross = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    adjacent = (ii == jj) | ((ii + 1) % n == jj) | ((jj + 1) % n == ii)
    # Collinear non-touching edges give o = 0 everywhere: require bounding boxes to meet.
    boxes = (np.minimum(a[..., 0], b[..., 0]) <= np.maximum(c[..., 0], d[..., 0])) & (
        np.minimum(c[..., 0], d[..., 0]) <= np.maximum(a[..., 0], b[..., 0])) & (
        np.minimum(a[..., 1], b[..., 1]) <= np.maximum(c[..., 1], d[..., 1])) & (
        np.minimum(c[..., 1], d[..., 1]) <= np.maximum(a[..., 1], b[..., 1]))  # fmt: skip
    bad = cross & boxes & ~adjacent
    if np.any(bad):
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise ScenarioError(name, shown, f"self-intersecting polygon: edge {i} crosses edge {j}")
    area = 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))
    if abs(area) <= 1e-12 * scale * scale:
        raise ScenarioError(name, shown, "the polygon has no area (all vertices on a line)")


def _particle(d: dict, path: str, names: list[str]) -> Particle:
    _check_keys(d, path, tuple(f.name for f in fields(Particle)))
    return Particle(
        material=_name(d, "material", path, names),
        radius=_number(d, "radius", path, lo=0.0, lo_open=True),
        position=_vec2(d, "position", path),
        velocity=_vec2(d, "velocity", path, (0.0, 0.0)),
        spin=_number(d, "spin", path, 0.0),
    )


def _check_overlaps(particles: list[Particle]) -> None:
    if len(particles) < 2:
        return
    from millsim.contact.cells import build_pair_list
    from millsim.contact.models import N_HIST

    x = np.array([p.position for p in particles], float)
    r = np.array([p.radius for p in particles], float)
    n = len(r)
    cap = 8 * n + 16
    start, s_start = np.zeros(n + 1, np.int64), np.zeros(n + 1, np.int64)
    nbr, s_nbr = np.zeros(cap, np.int64), np.zeros(cap, np.int64)
    hist, s_hist = np.zeros((cap, N_HIST)), np.zeros((cap, N_HIST))
    # Pairs with a gap below -1e-9 r_min overlap (touching is allowed).
    ok, _ = build_pair_list(x, r, -1e-9 * r.min(), start, nbr, hist, s_start, s_nbr, s_hist)
    if not ok or start[-1] > 0:
        i = int(np.searchsorted(start, 1, side="left") - 1)
        j = int(nbr[0])
        gap = float(np.linalg.norm(x[i] - x[j]) - r[i] - r[j])
        raise ScenarioError(f"particles[{j}].position", list(particles[j].position),
                            f"overlaps particles[{i}] by {-gap:.3g} m; "
                            "explicit particles must not overlap")  # fmt: skip


def _simulation(d: dict) -> SimulationSettings:
    path = "simulation"
    _check_keys(d, path, tuple(f.name for f in fields(SimulationSettings)))
    dflt = SimulationSettings()
    return SimulationSettings(
        duration=_number(d, "duration", path, dflt.duration, lo=0.0, lo_open=True),
        dt=_number(d, "dt", path, "auto", lo=0.0, lo_open=True, allow=("auto",)),
        integrator=_choice(d, "integrator", path, tuple(INTEGRATORS), dflt.integrator),
        seed=_integer(d, "seed", path, 0, 0),
        gravity=_vec2(d, "gravity", path, dflt.gravity),
        steps_per_contact=_number(d, "steps_per_contact", path, 20.0, lo=10.0),
        max_speed=_number(d, "max_speed", path, "auto", lo=0.0, lo_open=True, allow=("auto",)),
        rtol=_number(d, "rtol", path, dflt.rtol, lo=0.0, lo_open=True, hi=0.1),
        atol=_number(d, "atol", path, dflt.atol, lo=0.0),
        max_iterations=_integer(d, "max_iterations", path, dflt.max_iterations, 1),
        skin=_number(d, "skin", path, "auto", lo=0.0, lo_open=True, allow=("auto",)),
        threads="auto" if d.get("threads", "auto") == "auto" else _integer(d, "threads", path,
                                                                            1, 1),  # fmt: skip
    )


def _contact(d: dict) -> ContactSettings:
    path = "contact"
    _check_keys(d, path, tuple(f.name for f in fields(ContactSettings)))
    return ContactSettings(
        normal=_choice(d, "normal", path, ("hertz",), "hertz"),
        tangential=_choice(d, "tangential", path, tuple(TANGENTIAL), "mindlin"),
        rolling=_choice(d, "rolling", path, tuple(ROLLING), "constant"),
        coulomb_regularization=_number(d, "coulomb_regularization", path, 1e-4, lo=0.0,
                                       lo_open=True),  # fmt: skip
        rolling_damping=_number(d, "rolling_damping", path, 0.3, lo=0.0),
    )


def _output(d: dict) -> OutputSettings:
    path = "output"
    _check_keys(d, path, tuple(f.name for f in fields(OutputSettings)))
    return OutputSettings(
        frame_interval=_number(d, "frame_interval", path, "auto", lo=0.0, lo_open=True,
                               allow=("auto",)),  # fmt: skip
        series_interval=_number(d, "series_interval", path, "auto", lo=0.0, lo_open=True,
                                allow=("auto",)),  # fmt: skip
        checkpoint_interval=_number(d, "checkpoint_interval", path, "auto", lo=0.0,
                                    lo_open=True, allow=("auto",)),  # fmt: skip
    )


_MILL_KEYS = tuple(f.name for f in fields(MillSpec))


def _mill(d: dict, names: list[str]) -> MillSpec:
    path = "mill"
    _check_keys(d, path, _MILL_KEYS)
    diameter = _number(d, "diameter", path, lo=0.0, lo_open=True)
    if ("speed_fraction" in d) == ("rpm" in d):
        raise ScenarioError(path, {k: d.get(k) for k in ("speed_fraction", "rpm")},
                            "give exactly one of speed_fraction (of critical) or rpm")  # fmt: skip
    lifters = None
    if "lifters" in d:
        lp = "mill.lifters"
        ld = d["lifters"]
        _check_keys(ld, lp, tuple(f.name for f in fields(Lifters)))
        lifters = Lifters(
            count=_integer(ld, "count", lp, 8, 1),
            height=_number(ld, "height", lp, lo=0.0, lo_open=True),
            width=_number(ld, "width", lp, lo=0.0, lo_open=True),
            face_angle=_number(ld, "face_angle", lp, 0.0, lo=0.0, hi=80.0),
        )
    liner = None
    if "liner" in d:
        lp = "mill.liner"
        _check_keys(d["liner"], lp, ("vertices",))
        raw = d["liner"].get("vertices")
        if not isinstance(raw, list):
            raise ScenarioError(f"{lp}.vertices", raw, "must be a list of [x, y] vertices")
        liner = [_pair(v, f"{lp}.vertices[{k}]") for k, v in enumerate(raw)]
        if len(liner) > 1 and liner[0] == liner[-1]:
            liner = liner[:-1]
        check_polygon(liner, f"{lp}.vertices")
        far = max(math.hypot(*v) for v in liner)
        if far > 0.5 * diameter * (1 + 1e-9):
            raise ScenarioError(f"{lp}.vertices", [list(v) for v in liner],
                                f"the liner reaches {far:g} m from the axis, outside the shell "
                                f"radius {0.5 * diameter:g} m")  # fmt: skip
    if lifters is not None and liner is not None:
        raise ScenarioError("mill.liner", d["liner"],
                            "give [mill.lifters] or [mill.liner], not both")
    spec = MillSpec(
        diameter=diameter,
        material=_name(d, "material", path, names),
        speed_fraction=_number(d, "speed_fraction", path, None, lo=0.0),
        rpm=_number(d, "rpm", path, None, lo=0.0),
        ramp_time=_number(d, "ramp_time", path, 0.0, lo=0.0),
        segments="auto" if d.get("segments", "auto") == "auto" else _integer(d, "segments", path,
                                                                             0, 8),  # fmt: skip
        length=_number(d, "length", path, "auto", lo=0.0, lo_open=True, allow=("auto",)),
        center=_vec2(d, "center", path, (0.0, 0.0)),
        lifters=lifters,
        liner=liner,
        settle_time=_number(d, "settle_time", path, 2.0, lo=0.0, lo_open=True),
        average_after=_number(d, "average_after", path, "auto", lo=0.0, allow=("auto",)),
    )
    check_lifters(spec, "mill.lifters")
    return spec


def _charge(d: dict, path: str, names: list[str]) -> Charge:
    _check_keys(d, path, tuple(f.name for f in fields(Charge)))
    if ("fill_fraction" in d) == ("count" in d):
        raise ScenarioError(path, {k: d.get(k) for k in ("fill_fraction", "count")},
                            "give exactly one of fill_fraction or count")  # fmt: skip
    if ("diameters" in d) == ("diameter_range" in d):
        raise ScenarioError(path, {k: d.get(k) for k in ("diameters", "diameter_range")},
                            "give exactly one of diameters or diameter_range")  # fmt: skip
    diameters = fractions = drange = None
    if "diameters" in d:
        raw = d["diameters"]
        if (not isinstance(raw, list) or not raw or
                any(isinstance(x, bool) or not isinstance(x, int | float) or not x > 0
                    for x in raw)):  # fmt: skip
            raise ScenarioError(f"{path}.diameters", raw, "must be a list of diameters > 0 in m")
        diameters = [float(x) for x in raw]
        if "mass_fractions" in d:
            fr = d["mass_fractions"]
            if (not isinstance(fr, list) or len(fr) != len(raw) or
                    any(isinstance(x, bool) or not isinstance(x, int | float) or not x > 0
                        for x in fr) or abs(sum(fr) - 1.0) > 1e-6):  # fmt: skip
                raise ScenarioError(f"{path}.mass_fractions", fr,
                                    f"must be {len(raw)} positive numbers adding up to 1, one "
                                    "per diameter")  # fmt: skip
            fractions = [float(x) for x in fr]
    else:
        if "mass_fractions" in d:
            raise ScenarioError(f"{path}.mass_fractions", d["mass_fractions"],
                                "only with a list of diameters")  # fmt: skip
        drange = _pair(d["diameter_range"], f"{path}.diameter_range")
        if not 0 < drange[0] <= drange[1]:
            raise ScenarioError(f"{path}.diameter_range", list(drange),
                                "must be [smallest, largest] with 0 < smallest <= largest")
    return Charge(
        material=_name(d, "material", path, names),
        fill_fraction=_number(d, "fill_fraction", path, None, lo=0.0, hi=1.0, lo_open=True),
        count=_integer(d, "count", path, 1, 1) if "count" in d else None,
        diameters=diameters,
        mass_fractions=fractions,
        diameter_range=drange,
    )
