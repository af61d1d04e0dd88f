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

from millsim.errors import ScenarioError
from millsim.resources import BYTES_PER_PARTICLE, available_memory, gib
from millsim.scenario.breakage import (
    BREAKAGE_MODELS,
    ENERGY_UNITS,
    MODEL_KEYS,
    SPLITS,
    UNUSED_BY,
    Breakage,
)
from millsim.scenario.choices import (
    DAMPING,
    EXACT_DAMPING,
    INTEGRATORS,
    NORMAL,
    ROLLING,
    TANGENTIAL,
)
from millsim.scenario.materials import Interaction, Material
from millsim.scenario.mill import (
    Charge,
    Lifters,
    MillSpec,
    charge_counts,
    check_lifters,
    particle_diameters,
)
from millsim.scenario.overlap import first_overlap

_REQUIRED = object()

# Physical ranges.  Finite is not enough: E = 1e300 overflows the pair constants, a
# 1e-9 m ball needs 1e-12 s steps.  The bounds are wide (a factor of 100 or more past
# any mill a user would simulate) and stated in docs/scenario.md.
MAX_COORD = 1.0e3  # m: |x|, |y| of any point
MAX_SPEED = 1.0e3  # m/s: particle velocity, spin times radius, wall tip speed
MAX_TIME = 1.0e6  # s: durations, intervals and ramps
DENSITY = (1.0, 1.0e5)  # kg/m³ (foams to osmium)
YOUNGS = (1.0e3, 1.0e13)  # Pa (soft gels to diamond)
RADIUS = (1.0e-6, 10.0)  # m
MAX_FRICTION = 10.0  # sliding friction coefficient
MAX_ROLLING = 1.0  # m: rolling friction length
MAX_STIFFNESS = 1e12  # N/m: Hooke's normal stiffness
MAX_GRAVITY = 1.0e4  # m/s² per component
MAX_OMEGA = 1.0e4  # rad/s: wall angular velocity (the tip speed is checked too)
MAX_VERTICES = 20000  # per polygon (the crossing check is quadratic in time)
MAX_SEGMENTS = 20000  # mill.segments
MAX_PARTICLES = 10**8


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
    reorder_every: int | str = "auto"


@dataclass
class ContactSettings:
    """[contact]: model per slot (``choices.NORMAL``, ``DAMPING``, ``TANGENTIAL``,
    ``ROLLING``), Hooke's stiffness [N/m], regularisations."""

    normal: str = "hertz"
    damping: str = "auto"  # "auto": the law that gives ``normal`` its restitution exactly
    tangential: str = "mindlin"
    rolling: str = "constant"
    normal_stiffness: float | None = None  # k_n [N/m] of normal = "hooke" (required there)
    coulomb_regularization: float = 1e-4
    rolling_damping: float = 0.3

    def resolved_damping(self) -> str:
        """The damping law in use: ``damping``, or for "auto" ``EXACT_DAMPING[normal]``."""
        return EXACT_DAMPING[self.normal] if self.damping == "auto" else self.damping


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
    """[output]: frame_interval, series_interval and checkpoint_interval [s], and the
    materials whose particles' collisions are recorded one by one
    (``record_collisions``: ``mill.collisions``)."""

    frame_interval: float | str = "auto"
    series_interval: float | str = "auto"
    checkpoint_interval: float | str = "auto"
    record_collisions: list[str] = field(default_factory=list)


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
        return cls.from_dict(read_toml(path, "scenario"))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scenario:
        """Validate a scenario given as nested dicts and lists (the TOML layout)."""
        _check_keys(data, "", _TOP_KEYS)
        materials = [
            _material(m, f"materials[{k}]")
            for k, m in enumerate(_list_of_tables(data, "materials", required=True))
        ]
        names = [m.name for m in materials]
        for k, name in enumerate(names):
            if names.index(name) != k:
                raise ScenarioError(f"materials[{k}].name", name, "material names must be unique")
        scn = cls(
            materials=materials,
            interactions=_interactions(_list_of_tables(data, "interactions"), names),
            walls=[
                _wall(d, f"walls[{k}]", names) for k, d in enumerate(_list_of_tables(data, "walls"))
            ],
            particles=[
                _particle(d, f"particles[{k}]", names)
                for k, d in enumerate(_list_of_tables(data, "particles"))
            ],
            simulation=_simulation(_table(data, "simulation")),
            contact=_contact(_table(data, "contact")),
            output=_output(_table(data, "output"), names),
            mill=_mill(data["mill"], names) if "mill" in data else None,
            charge=[
                _charge(d, f"charge[{k}]", names)
                for k, d in enumerate(_list_of_tables(data, "charge"))
            ],
        )
        if scn.charge and scn.mill is None:
            raise ScenarioError("charge", data["charge"], "a [[charge]] needs a [mill]")
        _check_overlaps(scn.particles)
        _check_run(scn, data)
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
        for m in out["materials"]:  # (the keys its law does not use are not its keys)
            bk = m.get("breakage")
            for key in UNUSED_BY.get(bk["model"], ()) if bk else ():
                bk.pop(key, None)
        if self.mill is not None:
            out["mill"] = clean(asdict(self.mill))
            if self.mill.liner is not None:  # the file's layout: [mill.liner] vertices = [...]
                out["mill"]["liner"] = {"vertices": clean(self.mill.liner)}
            out["charge"] = [clean(asdict(c)) for c in self.charge]
        return out

    def material_index(self) -> dict[str, int]:
        return {m.name: k for k, m in enumerate(self.materials)}


def read_toml(path: str | Path, key: str) -> dict:
    """The TOML file ``path`` as a dict; what stops it is refused naming ``key`` (the
    file's role: "scenario", "sweep") in one line."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError(key, str(path), "file not found") from None
    except IsADirectoryError:
        raise ScenarioError(key, str(path), "is a folder; give a file (.toml)") from None
    except UnicodeDecodeError:
        raise ScenarioError(key, str(path), "not a text file (TOML is UTF-8 text)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(key, str(path), f"not valid TOML ({exc})") from None
    except OSError as exc:
        raise ScenarioError(key, str(path), f"cannot be read ({exc.strerror})") from None


_TOP_KEYS = (
    "simulation",
    "contact",
    "materials",
    "interactions",
    "walls",
    "particles",
    "output",
    "mill",
    "charge",
)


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
            raise ScenarioError(
                _join(path, key), d[key], "unknown key; allowed: " + ", ".join(allowed)
            )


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


def _bound(v: float) -> str:
    """A bound as people write it: 0, 0.5, 1e6, 1e-06."""
    return f"{v:g}".replace("e+0", "e").replace("e+", "e")


def _range_text(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    """ "a number in (0, 1]", "a number > 0", "a number ≤ 10" or "a finite number"."""
    if lo is not None and hi is not None:
        return (
            f"a number in {'(' if lo_open else '['}{_bound(lo)}, {_bound(hi)}"
            f"{')' if hi_open else ']'}"
        )
    if lo is not None:
        return f"a finite number {'>' if lo_open else '≥'} {_bound(lo)}"
    if hi is not None:
        return f"a finite number {'<' if hi_open else '≤'} {_bound(hi)}"
    return "a finite number"


def _number(
    d: dict,
    key: str,
    path: str,
    default: Any = _REQUIRED,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    allow: tuple[str, ...] = (),
) -> Any:
    """A finite number within [lo, hi] (open ends if asked), or one of the strings ``allow``."""
    name = _join(path, key)
    if key not in d:
        if default is _REQUIRED:
            raise ScenarioError(name, None, "required key is missing")
        return default
    val = d[key]
    if isinstance(val, str) and val in allow:
        return val
    what = _range_text(lo, hi, lo_open, hi_open)
    if allow:
        what += " or " + " or ".join(repr(a) for a in allow)
    if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
        raise ScenarioError(name, val, f"must be {what}")
    if lo is not None and (val < lo or (lo_open and val == lo)):
        raise ScenarioError(name, val, f"must be {what}")
    if hi is not None and (val > hi or (hi_open and val == hi)):
        raise ScenarioError(name, val, f"must be {what}")
    return float(val)


def _integer(d: dict, key: str, path: str, default: int, lo: int, hi: int) -> int:
    name = _join(path, key)
    val = d.get(key, default)
    if isinstance(val, bool) or not isinstance(val, int) or not lo <= val <= hi:
        top = str(hi) if hi < 10**6 else _bound(hi)
        raise ScenarioError(name, val, f"must be an integer in [{lo}, {top}]")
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
    if not isinstance(val, str) or not val or not val.isprintable():
        raise ScenarioError(name, val, "must be a non-empty string of printable characters")
    if names is not None and val not in names:
        raise ScenarioError(name, val, "unknown material; defined: " + ", ".join(names))
    return val


def _pair(val: Any, name: str, limit: float = MAX_COORD, unit: str = "m") -> tuple[float, float]:
    """[x, y] with |x|, |y| ≤ ``limit``."""
    if (
        not isinstance(val, list | tuple)
        or len(val) != 2
        or any(
            isinstance(c, bool)
            or not isinstance(c, int | float)
            or not math.isfinite(c)
            or abs(c) > limit
            for c in val
        )
    ):
        raise ScenarioError(
            name, val, f"must be a pair of finite numbers [x, y] within ±{_bound(limit)} {unit}"
        )
    return (float(val[0]), float(val[1]))


def _vec2(
    d: dict,
    key: str,
    path: str,
    default: Any = _REQUIRED,
    limit: float = MAX_COORD,
    unit: str = "m",
) -> tuple[float, float]:
    name = _join(path, key)
    if key not in d:
        if default is _REQUIRED:
            raise ScenarioError(name, None, "required key is missing")
        return default
    return _pair(d[key], name, limit, unit)


_MATERIAL_KEYS = tuple(f.name for f in fields(Material))
_INTERACTION_KEYS = tuple(f.name for f in fields(Interaction))


def _dflt(cls: type, key: str) -> Any:
    """The default of field ``key`` of the dataclass ``cls``: the one source of defaults
    for the Python API and the TOML reader (tests/test_scenario.py checks them against
    each other and against docs/scenario.md)."""
    f = next(f for f in fields(cls) if f.name == key)
    return f.default


def _material(d: dict, path: str) -> Material:
    _check_keys(d, path, _MATERIAL_KEYS)
    return Material(
        name=_name(d, "name", path),
        density=_number(d, "density", path, lo=DENSITY[0], hi=DENSITY[1]),
        youngs_modulus=_number(d, "youngs_modulus", path, lo=YOUNGS[0], hi=YOUNGS[1]),
        poisson_ratio=_number(
            d, "poisson_ratio", path, lo=-1.0, hi=0.5, lo_open=True, hi_open=True
        ),
        restitution=_number(d, "restitution", path, lo=0.0, hi=1.0, lo_open=True),
        sliding_friction=_number(
            d,
            "sliding_friction",
            path,
            _dflt(Material, "sliding_friction"),
            lo=0.0,
            hi=MAX_FRICTION,
        ),
        rolling_friction=_number(
            d, "rolling_friction", path, _dflt(Material, "rolling_friction"), lo=0.0, hi=MAX_ROLLING
        ),
        breakage=_breakage(d["breakage"], _join(path, "breakage")) if "breakage" in d else None,
    )


def read_breakage(d: Any, path: str = "breakage") -> Breakage:
    """A ``[materials.breakage]`` table checked as a scenario's (ScenarioError naming
    ``path``'s key where it is not)."""
    return _breakage(d, path)


def _breakage(d: Any, path: str) -> Breakage:
    if not isinstance(d, dict):
        raise ScenarioError(path, d, "must be a table of breakage parameters")
    _check_keys(d, path, tuple(f.name for f in fields(Breakage)))

    def dflt(key: str) -> Any:
        return _dflt(Breakage, key)

    fmin = _integer(d, "fragments_min", path, dflt("fragments_min"), 2, 7)
    fmax = _integer(d, "fragments_max", path, dflt("fragments_max"), 2, 7)
    if fmin > fmax:
        raise ScenarioError(
            _join(path, "fragments_min"), fmin, f"must not exceed fragments_max = {fmax}"
        )
    model = _choice(d, "model", path, BREAKAGE_MODELS, dflt("model"))
    own = MODEL_KEYS[model]
    every = tuple(key for keys in MODEL_KEYS.values() for key in keys)
    for key in (k for k in every if k not in own):
        if key in d:
            raise ScenarioError(
                _join(path, key),
                d[key],
                f"is not a key of model {model!r} (its keys: {', '.join(own)})",
            )
    for key in UNUSED_BY.get(model, ()):
        if key in d:
            raise ScenarioError(
                _join(path, key),
                d[key],
                f"is not used by model {model!r} ({UNUSED_BY[model][key]}); leave it out",
            )
    if model != "exponential" and d.get("energy", "specific") != "specific":
        raise ScenarioError(
            _join(path, "energy"), d["energy"], f"the {model} model's energies are specific (J/kg)"
        )

    def num(key: str, **kw: Any) -> float | None:
        return _number(d, key, path, **kw) if key in own else None

    flags = {}
    for key, default in (
        ("inherit_damage", dflt("inherit_damage")),
        ("breaks", True),
        ("record_stresses", False),
    ):
        flags[key] = d.get(key, default)
        if not isinstance(flags[key], bool):
            raise ScenarioError(_join(path, key), flags[key], "must be true or false")
    return Breakage(
        model=model,
        energy=_choice(d, "energy", path, ENERGY_UNITS, dflt("energy")),
        min_energy=num("min_energy", lo=0.0, hi=1e12),
        selection=num("selection", lo=0.0, lo_open=True, hi=1e12),
        f_mat=num("f_mat", lo=0.0, lo_open=True, hi=1e12),
        x_w_min=num("x_w_min", lo=0.0, hi=1e12),
        bond_work_index=_number(d, "bond_work_index", path, None, lo=0.0, lo_open=True, hi=1e4),
        e_inf=num("e_inf", lo=0.0, lo_open=True, hi=1e12),
        d0=num("d0", lo=0.0, hi=100.0),
        phi=num("phi", lo=0.0, hi=10.0),
        sigma=num("sigma", lo=0.0, lo_open=True, hi=10.0),
        e_max_ratio=num("e_max_ratio", lo=1.0, lo_open=True, hi=1e6),
        gamma=num("gamma", lo=0.0, lo_open=True, hi=20.0),
        t10_a=num("t10_a", lo=0.0, lo_open=True, hi=1.0),
        t10_b=num("t10_b", lo=0.0, lo_open=True, hi=1e6),
        fragments_mean=_number(d, "fragments_mean", path, dflt("fragments_mean"), lo=fmin, hi=fmax),
        fragments_sd=_number(d, "fragments_sd", path, dflt("fragments_sd"), lo=0.0, hi=10.0),
        fragments_min=fmin,
        fragments_max=fmax,
        min_size=_number(d, "min_size", path, dflt("min_size"), lo=2 * RADIUS[0], hi=2 * RADIUS[1]),
        split=_choice(d, "split", path, SPLITS, dflt("split")),
        **flags,
        growth_speed=_number(
            d,
            "growth_speed",
            path,
            dflt("growth_speed"),
            lo=0.0,
            lo_open=True,
            hi=MAX_SPEED,
            allow=("auto",),
        ),
    )


def _interactions(items: list[dict], names: list[str]) -> list[Interaction]:
    """The [[interactions]], each pair of materials at most once (in either order)."""
    out: list[Interaction] = []
    seen: dict[frozenset, int] = {}
    for k, d in enumerate(items):
        it = _interaction(d, f"interactions[{k}]", names)
        key = frozenset(it.materials)
        if key in seen:
            raise ScenarioError(
                f"interactions[{k}].materials",
                list(it.materials),
                f"this pair is already set by interactions[{seen[key]}]; "
                "give each pair of materials once",
            )
        seen[key] = k
        out.append(it)
    return out


def _interaction(d: dict, path: str, names: list[str]) -> Interaction:
    _check_keys(d, path, _INTERACTION_KEYS)
    pair = d.get("materials")
    if not isinstance(pair, list) or len(pair) != 2 or not all(isinstance(x, str) for x in pair):
        raise ScenarioError(_join(path, "materials"), pair, "must be a list of two material names")
    for k in range(2):
        if pair[k] not in names:
            raise ScenarioError(
                _join(path, "materials"), pair, "unknown material; defined: " + ", ".join(names)
            )
    return Interaction(
        materials=(pair[0], pair[1]),
        restitution=_number(d, "restitution", path, None, lo=0.0, hi=1.0, lo_open=True),
        sliding_friction=_number(d, "sliding_friction", path, None, lo=0.0, hi=MAX_FRICTION),
        rolling_friction=_number(d, "rolling_friction", path, None, lo=0.0, hi=MAX_ROLLING),
    )


def _wall(d: dict, path: str, names: list[str]) -> Wall:
    _check_keys(d, path, tuple(f.name for f in fields(Wall)))
    name = _join(path, "vertices")
    raw = d.get("vertices")
    if not isinstance(raw, list):
        raise ScenarioError(name, raw, "must be a list of [x, y] vertices of a closed polygon")
    if len(raw) > MAX_VERTICES:
        raise ScenarioError(
            name, f"{len(raw)} vertices", f"a wall may have at most {MAX_VERTICES} vertices"
        )
    verts = [_pair(v, f"{name}[{k}]") for k, v in enumerate(raw)]
    if len(verts) > 1 and verts[0] == verts[-1]:
        verts = verts[:-1]  # the closing vertex repeated: accepted
    check_polygon(verts, name)
    return Wall(
        material=_name(d, "material", path, names),
        vertices=verts,
        center=_vec2(d, "center", path, _dflt(Wall, "center")),
        angular_velocity=_number(
            d,
            "angular_velocity",
            path,
            _dflt(Wall, "angular_velocity"),
            lo=-MAX_OMEGA,
            hi=MAX_OMEGA,
        ),
        ramp_time=_number(d, "ramp_time", path, _dflt(Wall, "ramp_time"), lo=0.0, hi=MAX_TIME),
    )


def first_crossing(p: np.ndarray, q: np.ndarray, block: int = 1_000_000) -> tuple | None:
    """The first pair (i < j) of non-adjacent edges p[k] → q[k] of a closed polygon that
    cross or touch, or None.  Only edges whose x-ranges overlap are compared (a sweep
    over the edges sorted by their left end), in blocks of ``block`` pairs: O(V) pairs
    and memory for a polygon of short edges, where all pairs at once held V² (an
    ArrayMemoryError at 10⁵ vertices)."""
    n = len(p)
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    order = np.argsort(lo[:, 0], kind="stable")
    left = lo[order, 0]
    last = np.searchsorted(left, hi[order, 0], side="right")  # candidates: (k, last[k])
    counts = np.maximum(last - np.arange(n) - 1, 0)
    ends = np.cumsum(counts)

    def orient(u, v, w):
        return (v[:, 0] - u[:, 0]) * (w[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (w[:, 0] - u[:, 0])

    best = None
    k0 = 0
    while k0 < n:
        base = ends[k0 - 1] if k0 else 0
        k1 = max(k0 + 1, int(np.searchsorted(ends, base + block, side="right")))
        c = counts[k0:k1]
        if c.sum():
            rows = np.repeat(np.arange(k0, k1), c)
            cols = rows + 1 + np.arange(c.sum()) - np.repeat(np.cumsum(c) - c, c)
            a, b = order[rows], order[cols]
            i, j = np.minimum(a, b), np.maximum(a, b)
            ok = (j - i != 1) & ~((i == 0) & (j == n - 1))  # not adjacent
            ok &= (lo[i, 1] <= hi[j, 1]) & (lo[j, 1] <= hi[i, 1])  # y-ranges meet
            i, j = i[ok], j[ok]
            pi, qi, pj, qj = p[i], q[i], p[j], q[j]
            bad = (orient(pi, qi, pj) * orient(pi, qi, qj) <= 0) & (
                orient(pj, qj, pi) * orient(pj, qj, qi) <= 0
            )
            if np.any(bad):
                cand = min(zip(i[bad].tolist(), j[bad].tolist(), strict=True))
                best = cand if best is None else min(best, cand)
        k0 = k1
    return best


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
        raise ScenarioError(
            name, shown, f"edge {k} has zero length (repeated vertex {p[k].tolist()})"
        )
    crossing = first_crossing(p, q)
    if crossing is not None:
        i, j = crossing
        raise ScenarioError(name, shown, f"self-intersecting polygon: edge {i} crosses edge {j}")
    area = 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))
    if abs(area) <= 1e-12 * scale * scale:
        raise ScenarioError(name, shown, "the polygon has no area (all vertices on a line)")


def _particle(d: dict, path: str, names: list[str]) -> Particle:
    _check_keys(d, path, tuple(f.name for f in fields(Particle)))
    radius = _number(d, "radius", path, lo=RADIUS[0], hi=RADIUS[1])
    spin = _number(d, "spin", path, _dflt(Particle, "spin"))
    if abs(spin) * radius > MAX_SPEED:
        raise ScenarioError(
            _join(path, "spin"),
            spin,
            f"the surface speed |spin| × radius must be at most "
            f"{_bound(MAX_SPEED)} m/s: |spin| ≤ {MAX_SPEED / radius:.4g} rad/s "
            f"for radius {radius:g} m",
        )
    return Particle(
        material=_name(d, "material", path, names),
        radius=radius,
        position=_vec2(d, "position", path),
        velocity=_vec2(d, "velocity", path, _dflt(Particle, "velocity"), MAX_SPEED, "m/s"),
        spin=spin,
    )


def _check_overlaps(particles: list[Particle]) -> None:
    """Explicit particles may touch but not overlap (by more than 1e-9 of the smallest
    radius); the search (``overlap.first_overlap``) is NumPy's, no kernel is loaded."""
    if len(particles) < 2:
        return
    x = np.array([p.position for p in particles], float)
    r = np.array([p.radius for p in particles], float)
    i, j = first_overlap(x, r, -1e-9 * float(r.min()))
    if i >= 0:
        gap = float(np.linalg.norm(x[i] - x[j]) - r[i] - r[j])
        raise ScenarioError(
            f"particles[{j}].position",
            list(particles[j].position),
            f"overlaps particles[{i}] by {-gap:.3g} m; explicit particles must not overlap",
        )


def _check_run(scn: Scenario, data: dict) -> None:
    """What no single key shows: a mill needs gravity, its averages need time after
    ``average_after``, and the scene must fit in memory."""
    g = scn.simulation.gravity
    if scn.mill is not None and not any(g):
        raise ScenarioError(
            "simulation.gravity",
            list(g),
            "a [mill] needs gravity: its critical speed and the settling of "
            "its charge are defined by it",
        )
    if (
        scn.mill is not None
        and scn.mill.average_after != "auto"
        and (scn.mill.average_after >= scn.simulation.duration)
    ):
        raise ScenarioError(
            "mill.average_after",
            scn.mill.average_after,
            f"must be below simulation.duration = {scn.simulation.duration:g} s "
            "(power, torque and the charge angles are averaged after it)",
        )
    if scn.mill is not None:
        ds = particle_diameters(scn)
        if not ds:
            raise ScenarioError(
                "charge", data.get("charge", []), "a [mill] needs a [[charge]] or [[particles]]"
            )
        if max(ds) >= scn.mill.diameter:
            raise ScenarioError(
                "mill.diameter",
                scn.mill.diameter,
                f"must exceed the largest particle diameter {max(ds):g} m",
            )
    for k, mat in enumerate(scn.materials):
        if mat.breakage is None:
            continue
        own = [2 * p.radius for p in scn.particles if p.material == mat.name]
        for c in scn.charge:
            if c.material == mat.name:
                own += list(c.diameters) if c.diameters else [c.diameter_range[0]]
        if own and min(own) <= mat.breakage.min_size:
            raise ScenarioError(
                f"materials[{k}].breakage.min_size",
                mat.breakage.min_size,
                f"must be below the smallest {mat.name} particle's diameter, "
                f"{min(own):g} m (smaller daughters become fines)",
            )
    counts = [len(scn.particles)]
    if scn.mill is not None:
        if scn.charge and all(c.voids_filling is not None for c in scn.charge):
            raise ScenarioError(
                "charge[0].voids_filling",
                scn.charge[0].voids_filling,
                "fills the voids of the other [[charge]] entries' bed: give "
                "one entry by fill_fraction, count or mass",
            )
        counts += charge_counts(scn)
    n = sum(counts)
    key, value = "particles", f"{len(scn.particles)} particles"
    if len(counts) > 1:
        k = int(np.argmax(counts[1:]))
        c = scn.charge[k]
        by = next(
            a
            for a in ("count", "fill_fraction", "mass", "voids_filling")
            if getattr(c, a) is not None
        )
        key, value = f"charge[{k}].{by}", getattr(c, by)
    if n > MAX_PARTICLES:
        raise ScenarioError(
            key,
            value,
            f"the scene would hold {n:.3g} particles; at most {MAX_PARTICLES:.0e} are allowed",
        )
    need, have = n * BYTES_PER_PARTICLE, available_memory()
    if need > 0.8 * have:
        raise ScenarioError(
            key,
            value,
            f"the scene would hold {n:.3g} particles, about "
            f"{gib(need)} of memory; this machine has {gib(have)} "
            "available",
        )


def _simulation(d: dict) -> SimulationSettings:
    path = "simulation"
    _check_keys(d, path, tuple(f.name for f in fields(SimulationSettings)))
    dflt = SimulationSettings()
    return SimulationSettings(
        duration=_number(d, "duration", path, dflt.duration, lo=0.0, lo_open=True, hi=MAX_TIME),
        dt=_number(d, "dt", path, dflt.dt, lo=0.0, lo_open=True, hi=1.0, allow=("auto",)),
        integrator=_choice(d, "integrator", path, tuple(INTEGRATORS), dflt.integrator),
        seed=_integer(d, "seed", path, dflt.seed, 0, 2**63 - 1),
        gravity=_vec2(d, "gravity", path, dflt.gravity, MAX_GRAVITY, "m/s²"),
        steps_per_contact=_number(
            d, "steps_per_contact", path, dflt.steps_per_contact, lo=10.0, hi=1e4
        ),
        max_speed=_number(
            d,
            "max_speed",
            path,
            dflt.max_speed,
            lo=0.0,
            lo_open=True,
            hi=MAX_SPEED,
            allow=("auto",),
        ),
        rtol=_number(d, "rtol", path, dflt.rtol, lo=0.0, lo_open=True, hi=0.1),
        atol=_number(d, "atol", path, dflt.atol, lo=0.0, hi=1.0),
        max_iterations=_integer(d, "max_iterations", path, dflt.max_iterations, 1, 1000),
        skin=_number(
            d, "skin", path, dflt.skin, lo=0.0, lo_open=True, hi=RADIUS[1], allow=("auto",)
        ),
        threads="auto"
        if d.get("threads", dflt.threads) == "auto"
        else _integer(d, "threads", path, 1, 1, 4096),
        reorder_every="auto"
        if d.get("reorder_every", dflt.reorder_every) == "auto"
        else _integer(d, "reorder_every", path, 0, 0, 10**6),
    )


def _contact(d: dict) -> ContactSettings:
    path = "contact"
    _check_keys(d, path, tuple(f.name for f in fields(ContactSettings)))
    dflt = ContactSettings()
    normal = _choice(d, "normal", path, tuple(NORMAL), dflt.normal)
    stiffness = _number(
        d, "normal_stiffness", path, dflt.normal_stiffness, lo=0.0, lo_open=True, hi=MAX_STIFFNESS
    )
    if normal == "hooke" and stiffness is None:
        raise ScenarioError(
            "contact.normal_stiffness",
            None,
            'required with normal = "hooke": the spring constant k_n in N/m',
        )
    if normal != "hooke" and stiffness is not None:
        raise ScenarioError(
            "contact.normal_stiffness",
            stiffness,
            f'is the stiffness of normal = "hooke"; normal = "{normal}" takes '
            "its stiffness from the materials: leave it out",
        )
    return ContactSettings(
        normal=normal,
        damping=_choice(d, "damping", path, ("auto", *DAMPING), dflt.damping),
        normal_stiffness=stiffness,
        tangential=_choice(d, "tangential", path, tuple(TANGENTIAL), dflt.tangential),
        rolling=_choice(d, "rolling", path, tuple(ROLLING), dflt.rolling),
        coulomb_regularization=_number(
            d,
            "coulomb_regularization",
            path,
            dflt.coulomb_regularization,
            lo=0.0,
            lo_open=True,
            hi=10.0,
        ),
        rolling_damping=_number(d, "rolling_damping", path, dflt.rolling_damping, lo=0.0, hi=10.0),
    )


def _output(d: dict, materials: list[str]) -> OutputSettings:
    path = "output"
    _check_keys(d, path, tuple(f.name for f in fields(OutputSettings)))
    dflt = OutputSettings()
    names = d.get("record_collisions", [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ScenarioError(
            _join(path, "record_collisions"), names, "must be a list of material names"
        )
    for n in names:
        if n not in materials:
            raise ScenarioError(
                _join(path, "record_collisions"),
                n,
                f"is not a material; the materials: {', '.join(materials)}",
            )
    return OutputSettings(
        **{
            key: _number(
                d, key, path, getattr(dflt, key), lo=0.0, lo_open=True, hi=MAX_TIME, allow=("auto",)
            )
            for key in ("frame_interval", "series_interval", "checkpoint_interval")
        },
        record_collisions=list(dict.fromkeys(names)),
    )


_MILL_KEYS = tuple(f.name for f in fields(MillSpec))


def _mill(d: dict, names: list[str]) -> MillSpec:
    path = "mill"
    _check_keys(d, path, _MILL_KEYS)
    diameter = _number(d, "diameter", path, lo=1e-3, hi=100.0)
    if ("speed_fraction" in d) == ("rpm" in d):
        raise ScenarioError(
            path,
            {k: d.get(k) for k in ("speed_fraction", "rpm")},
            "give exactly one of speed_fraction (of critical) or rpm",
        )
    lifters = None
    if "lifters" in d:
        lp = "mill.lifters"
        ld = d["lifters"]
        _check_keys(ld, lp, tuple(f.name for f in fields(Lifters)))
        lifters = Lifters(
            count=_integer(ld, "count", lp, _dflt(Lifters, "count"), 1, 1000),
            height=_number(ld, "height", lp, lo=0.0, lo_open=True, hi=diameter),
            width=_number(ld, "width", lp, lo=0.0, lo_open=True, hi=diameter),
            face_angle=_number(ld, "face_angle", lp, _dflt(Lifters, "face_angle"), lo=0.0, hi=80.0),
        )
    liner = None
    if "liner" in d:
        lp = "mill.liner"
        _check_keys(d["liner"], lp, ("vertices",))
        raw = d["liner"].get("vertices")
        if not isinstance(raw, list):
            raise ScenarioError(f"{lp}.vertices", raw, "must be a list of [x, y] vertices")
        if len(raw) > MAX_VERTICES:
            raise ScenarioError(
                f"{lp}.vertices",
                f"{len(raw)} vertices",
                f"a liner may have at most {MAX_VERTICES} vertices",
            )
        liner = [_pair(v, f"{lp}.vertices[{k}]") for k, v in enumerate(raw)]
        if len(liner) > 1 and liner[0] == liner[-1]:
            liner = liner[:-1]
        check_polygon(liner, f"{lp}.vertices")
        far = max(math.hypot(*v) for v in liner)
        if far > 0.5 * diameter * (1 + 1e-9):
            raise ScenarioError(
                f"{lp}.vertices",
                [list(v) for v in liner],
                f"the liner reaches {far:g} m from the axis, outside the shell "
                f"radius {0.5 * diameter:g} m",
            )
    if lifters is not None and liner is not None:
        raise ScenarioError(
            "mill.liner", d["liner"], "give [mill.lifters] or [mill.liner], not both"
        )
    spec = MillSpec(
        diameter=diameter,
        material=_name(d, "material", path, names),
        speed_fraction=_number(d, "speed_fraction", path, None, lo=0.0, hi=10.0),
        rpm=_number(d, "rpm", path, None, lo=0.0, hi=1e5),
        ramp_time=_number(d, "ramp_time", path, _dflt(MillSpec, "ramp_time"), lo=0.0, hi=MAX_TIME),
        segments="auto"
        if d.get("segments", _dflt(MillSpec, "segments")) == "auto"
        else _integer(d, "segments", path, 0, 8, MAX_SEGMENTS),
        length=_number(
            d,
            "length",
            path,
            _dflt(MillSpec, "length"),
            lo=0.0,
            lo_open=True,
            hi=100.0,
            allow=("auto",),
        ),
        center=_vec2(d, "center", path, _dflt(MillSpec, "center")),
        lifters=lifters,
        liner=liner,
        settle_time=_number(
            d, "settle_time", path, _dflt(MillSpec, "settle_time"), lo=0.0, lo_open=True, hi=1e3
        ),
        average_after=_number(
            d,
            "average_after",
            path,
            _dflt(MillSpec, "average_after"),
            lo=0.0,
            hi=MAX_TIME,
            allow=("auto",),
        ),
    )
    check_lifters(spec, "mill.lifters")
    return spec


def _charge(d: dict, path: str, names: list[str]) -> Charge:
    _check_keys(d, path, tuple(f.name for f in fields(Charge)))
    how = ("fill_fraction", "count", "mass", "voids_filling")
    if sum(k in d for k in how) != 1:
        raise ScenarioError(
            path,
            {k: d.get(k) for k in how},
            "give exactly one of fill_fraction, count, mass or voids_filling",
        )
    if ("diameters" in d) == ("diameter_range" in d):
        raise ScenarioError(
            path,
            {k: d.get(k) for k in ("diameters", "diameter_range")},
            "give exactly one of diameters or diameter_range",
        )
    diameters = fractions = drange = None
    if "diameters" in d:
        raw = d["diameters"]
        if (
            not isinstance(raw, list)
            or not raw
            or any(
                isinstance(x, bool)
                or not isinstance(x, int | float)
                or not 2 * RADIUS[0] <= x <= 2 * RADIUS[1]
                for x in raw
            )
        ):
            raise ScenarioError(
                f"{path}.diameters",
                raw,
                f"must be a list of diameters in [{_bound(2 * RADIUS[0])}, "
                f"{_bound(2 * RADIUS[1])}] m",
            )
        diameters = [float(x) for x in raw]
        if "mass_fractions" in d:
            fr = d["mass_fractions"]
            if (
                not isinstance(fr, list)
                or len(fr) != len(raw)
                or any(
                    isinstance(x, bool) or not isinstance(x, int | float) or not x > 0 for x in fr
                )
                or abs(sum(fr) - 1.0) > 1e-6
            ):
                raise ScenarioError(
                    f"{path}.mass_fractions",
                    fr,
                    f"must be {len(raw)} positive numbers adding up to 1, one per diameter",
                )
            fractions = [float(x) for x in fr]
    else:
        if "mass_fractions" in d:
            raise ScenarioError(
                f"{path}.mass_fractions", d["mass_fractions"], "only with a list of diameters"
            )
        drange = _pair(d["diameter_range"], f"{path}.diameter_range", 2 * RADIUS[1])
        if not 2 * RADIUS[0] <= drange[0] <= drange[1]:
            raise ScenarioError(
                f"{path}.diameter_range",
                list(drange),
                f"must be [smallest, largest] in m with {_bound(2 * RADIUS[0])}"
                " ≤ smallest ≤ largest",
            )
    return Charge(
        material=_name(d, "material", path, names),
        fill_fraction=_number(d, "fill_fraction", path, None, lo=0.0, hi=1.0, lo_open=True),
        count=_integer(d, "count", path, 1, 1, MAX_PARTICLES) if "count" in d else None,
        mass=_number(d, "mass", path, None, lo=0.0, lo_open=True, hi=1e9),
        voids_filling=_number(d, "voids_filling", path, None, lo=0.0, lo_open=True, hi=10.0),
        diameters=diameters,
        mass_fractions=fractions,
        diameter_range=drange,
    )
