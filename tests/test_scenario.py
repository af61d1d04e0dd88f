"""Scenario files: every bad input gives one clear message naming key and value (check 8)."""

import copy
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from tomli_w import dumps

from millsim import Material, Particle, Scenario, ScenarioError, Simulation, SimulationSettings
from millsim.scenario import overlap

EXAMPLES = Path(__file__).parent.parent / "examples"


def base() -> dict:
    with open(EXAMPLES / "box.toml", "rb") as fh:
        return tomllib.load(fh)


def edit(path, value):
    d = base()
    keys = path.split(".")
    node = d
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node.setdefault(k, {})
    last = keys[-1]
    if value is DELETE:
        del node[last]
    else:
        node[int(last) if last.isdigit() else last] = value
    return d


DELETE = object()

BAD = [
    # (path to change, new value, key named in the message, words in the message)
    ("simulation.duraton", 1.0, "simulation.duraton", "unknown key"),
    ("simulation.duration", -1.0, "simulation.duration", "in (0, 1e6]"),
    ("simulation.duration", "long", "simulation.duration", "must be a number"),
    ("simulation.dt", "small", "simulation.dt", "'auto'"),
    ("simulation.dt", 0.01, "simulation.dt", "cannot resolve contacts"),
    ("simulation.integrator", "euler", "simulation.integrator", "newmark-iterative"),
    ("simulation.gravity", [0.0], "simulation.gravity", "pair of finite numbers"),
    ("simulation.seed", -3, "simulation.seed", "integer"),
    ("contact.tangential", "hooke", "contact.tangential", "mindlin-deresiewicz"),
    ("contact.rolling", "sticky", "contact.rolling", "epsd"),
    ("materials.0.poisson_ratio", 0.5, "materials[0].poisson_ratio", "(-1, 0.5)"),
    ("materials.0.poisson_ratio", 0.7, "materials[0].poisson_ratio", "(-1, 0.5)"),
    ("materials.0.restitution", 0.0, "materials[0].restitution", "(0, 1]"),
    ("materials.0.restitution", 1.2, "materials[0].restitution", "(0, 1]"),
    ("materials.0.density", -7800.0, "materials[0].density", "[1, 100000]"),
    ("materials.0.youngs_modulus", 0, "materials[0].youngs_modulus", "[1000, 1e13]"),
    ("materials.0.sliding_friction", -0.1, "materials[0].sliding_friction", "[0, 10]"),
    ("materials.0.colour", "red", "materials[0].colour", "unknown key"),
    ("materials.1.name", "steel", "materials[1].name", "unique"),
    (
        "interactions.0.materials",
        ["steel", "rubber"],
        "interactions[0].materials",
        "unknown material",
    ),
    ("walls.0.material", "wood", "walls[0].material", "unknown material"),
    ("walls.0.vertices", [[0, 0], [1, 0]], "walls[0].vertices", "at least 3"),
    ("walls.0.vertices", [[0, 0], [1, 0], [2, 0]], "walls[0].vertices", "no area"),
    (
        "walls.0.vertices",
        [[0, 0], [1, 1], [1, 0], [0, 1]],
        "walls[0].vertices",
        "self-intersecting",
    ),
    ("walls.0.vertices", [[0, 0], [1, 0], [1, 0], [0, 1]], "walls[0].vertices", "zero length"),
    ("walls.0.vertices", [[0, 0], [1, "a"], [0, 1]], "walls[0].vertices[1]", "pair"),
    ("walls.0.ramp_time", -1.0, "walls[0].ramp_time", "[0, 1e6]"),
    ("particles.0.radius", -0.01, "particles[0].radius", "[1e-06, 10]"),
    ("particles.0.radius", DELETE, "particles[0].radius", "required"),
    ("particles.0.position", [0.03, 0.05], "particles[1].position", "overlaps particles[0]"),
    ("particles.0.material", "gold", "particles[0].material", "unknown material"),
    ("output.frame_interval", 0.0, "output.frame_interval", "(0, 1e6]"),
    ("mil", {"diameter": 1.0}, "mil", "unknown key"),
]


@pytest.mark.parametrize(
    ("path", "value", "key", "words"), BAD, ids=[f"{b[0]}={b[1]!r}"[:40] for b in BAD]
)
def test_bad_input_is_rejected_with_clear_message(path, value, key, words):
    d = edit(path, value)
    with pytest.raises(ScenarioError) as err:
        Simulation(Scenario.from_dict(d))
    msg = str(err.value)
    assert msg.startswith(key + " = "), msg
    assert words in msg, msg


def test_missing_materials():
    d = base()
    del d["materials"]
    with pytest.raises(ScenarioError, match="materials"):
        Scenario.from_dict(d)


def test_defaults_filled_and_resolved_round_trip(tmp_path):
    """Keys with an obvious default may be left out; the resolved scenario reads back equal."""
    d = {
        "materials": [
            {
                "name": "steel",
                "density": 7800.0,
                "youngs_modulus": 1e8,
                "poisson_ratio": 0.3,
                "restitution": 0.5,
            }
        ],
        "particles": [{"material": "steel", "radius": 0.01, "position": [0.0, 0.0]}],
    }
    scn = Scenario.from_dict(d)
    assert scn.particles[0].velocity == (0.0, 0.0) and scn.contact.tangential == "mindlin"
    text = dumps(scn.to_dict())
    again = Scenario.from_dict(tomllib.loads(text))
    assert again == scn


def test_closing_vertex_may_be_repeated():
    d = edit("walls.0.vertices", [[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1]])
    assert len(Scenario.from_dict(d).walls[0].vertices) == 4


def test_cli_reports_bad_input_without_traceback_and_keeps_results(tmp_path):
    """A rejected scenario writes nothing: results already in --out stay as they were."""
    bad = copy.deepcopy(base())
    bad["materials"][0]["poisson_ratio"] = 0.5
    path = tmp_path / "bad.toml"
    path.write_text(dumps(bad))
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text('{"keep": true}')
    proc = subprocess.run(
        [sys.executable, "-m", "millsim.cli", "run", str(path), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "millsim: error: materials[0].poisson_ratio = 0.5: must be a number in (-1, 0.5)"
    ]
    assert (out / "summary.json").read_text() == '{"keep": true}'


def test_cli_reports_missing_file(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "millsim.cli", "run", str(tmp_path / "no.toml")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "file not found" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_coarse_dt_is_accepted_with_a_warning():
    d = edit("simulation.dt", 2e-5)  # between t_c/20 and t_c/10 for the box example
    sim = Simulation(Scenario.from_dict(d))
    assert len(sim.settings.warnings) == 1 and "steps; 20 are usual" in sim.settings.warnings[0]
    assert not Simulation(Scenario.from_dict(base())).settings.warnings


# ------------------------------------------------------------------ one source of defaults
def _defaults_base() -> dict:
    """A scenario with every section, each key given only where the section needs it."""
    return {
        "materials": [
            {
                "name": "steel",
                "density": 7800.0,
                "youngs_modulus": 1e8,
                "poisson_ratio": 0.3,
                "restitution": 0.5,
            },
            {
                "name": "liner",
                "density": 7800.0,
                "youngs_modulus": 1e8,
                "poisson_ratio": 0.3,
                "restitution": 0.5,
                "breakage": {"min_energy": 2.0, "selection": 0.5},
            },
        ],
        "mill": {
            "diameter": 0.3,
            "material": "liner",
            "speed_fraction": 0.7,
            "lifters": {"height": 0.01, "width": 0.01},
        },
        "charge": [{"material": "steel", "count": 20, "diameters": [0.02]}],
        "interactions": [{"materials": ["steel", "liner"]}],
        "walls": [{"material": "liner", "vertices": [[0.5, 0.5], [0.6, 0.5], [0.6, 0.6]]}],
        "particles": [{"material": "steel", "radius": 0.01, "position": [0.8, 0.8]}],
        "simulation": {},
        "contact": {},
        "output": {},
    }


def _sections():
    from millsim.scenario import ContactSettings, OutputSettings, Wall
    from millsim.scenario.breakage import Breakage
    from millsim.scenario.materials import Interaction
    from millsim.scenario.mill import Charge, Lifters, MillSpec

    return {  # (table in the TOML layout, dataclass, how to reach the object)
        "simulation": (lambda d: d["simulation"], SimulationSettings, lambda s: s.simulation),
        "contact": (lambda d: d["contact"], ContactSettings, lambda s: s.contact),
        "output": (lambda d: d["output"], OutputSettings, lambda s: s.output),
        "mill": (lambda d: d["mill"], MillSpec, lambda s: s.mill),
        "mill.lifters": (lambda d: d["mill"]["lifters"], Lifters, lambda s: s.mill.lifters),
        "charge": (lambda d: d["charge"][0], Charge, lambda s: s.charge[0]),
        "materials": (lambda d: d["materials"][0], Material, lambda s: s.materials[0]),
        "materials.breakage": (
            lambda d: d["materials"][1]["breakage"],
            Breakage,
            lambda s: s.materials[1].breakage,
        ),
        "interactions": (lambda d: d["interactions"][0], Interaction, lambda s: s.interactions[0]),
        "walls": (lambda d: d["walls"][0], Wall, lambda s: s.walls[0]),
        "particles": (lambda d: d["particles"][0], Particle, lambda s: s.particles[0]),
    }


def _plain(v):
    return [_plain(x) for x in v] if isinstance(v, (list, tuple)) else v


def test_api_and_toml_agree_on_every_default():
    """For every optional key of every section, a TOML table without it resolves to the
    Python API's default, and the API's objects with their defaults resolve to the same
    scenario as the TOML file (validate() goes through the same reader)."""
    import copy
    import dataclasses

    from millsim.scenario import Wall
    from millsim.scenario.materials import Interaction
    from millsim.scenario.mill import Charge, Lifters, MillSpec

    checked = 0
    for name, (table, cls, obj) in _sections().items():
        for f in dataclasses.fields(cls):
            if f.default is dataclasses.MISSING or dataclasses.is_dataclass(f.default):
                continue
            d = copy.deepcopy(_defaults_base())
            table(d).pop(f.name, None)
            try:
                scn = Scenario.from_dict(d)
            except ScenarioError:  # one of an exclusive group ("give exactly one of")
                assert f.default is None, (name, f.name)
                continue
            got = getattr(obj(scn), f.name)
            if dataclasses.is_dataclass(got):
                continue
            assert _plain(got) == _plain(f.default), f"{name}.{f.name}"
            checked += 1
    assert checked >= 35
    from millsim.scenario.breakage import Breakage

    mats = [
        Material("steel", 7800.0, 1e8, 0.3, 0.5),
        Material("liner", 7800.0, 1e8, 0.3, 0.5, breakage=Breakage(2.0, 0.5)),
    ]
    api = Scenario(
        materials=mats,
        interactions=[Interaction(("steel", "liner"))],
        walls=[Wall("liner", [(0.5, 0.5), (0.6, 0.5), (0.6, 0.6)])],
        particles=[Particle("steel", 0.01, (0.8, 0.8))],
        mill=MillSpec(0.3, "liner", 0.7, lifters=Lifters(height=0.01, width=0.01)),
        charge=[Charge("steel", count=20, diameters=[0.02])],
    ).validate()
    assert api.to_dict() == Scenario.from_dict(_defaults_base()).to_dict()


def _doc_tables() -> dict[str, dict[str, str]]:
    """docs/scenario.md's key tables: section → key → the default text of its row."""
    import re

    text = (Path(__file__).parent.parent / "docs" / "scenario.md").read_text()
    out: dict[str, dict[str, str]] = {}
    section = None
    header: list[str] = []
    for line in text.splitlines():
        m = re.match(r"#+ `\[+([a-z.]+)\]+`", line)
        if m:
            section, header = m.group(1), []
            out.setdefault(section, {})
            continue
        if section is None or not line.startswith("|") or set(line) <= set("|- "):
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if not header:
            header = cells
            continue
        keys = re.findall(r"`([a-z_][a-z_0-9]*)`", cells[0])
        col = header.index("default") if "default" in header else None
        cell = cells[col] if col is not None else " ".join(cells[1:])
        parts = [p.strip() for p in cell.split(",")] if len(keys) > 1 else [cell]
        for k, key in enumerate(keys):
            out[section][key] = parts[k] if k < len(parts) else cell
    return out


def _doc_value(text: str):
    """The default a docs cell states: *required*, a number, a "string" or [x, y];
    None if it states none."""
    import re

    if "*required*" in text:
        return "*required*"
    m = re.search(r"default (\S+?)[,)]?(?:\s|$)", text)
    lead = m.group(1) if m else text.split(";")[0].split(":")[0].strip()
    if lead.startswith("["):
        lead = lead[: lead.index("]") + 1]
    lead = lead.strip("`")
    if lead and not lead.startswith("["):
        lead = lead.split()[0].strip("`")
    if lead.startswith('"'):
        return lead.strip('"')
    if lead in ("true", "false"):
        return lead == "true"
    if lead == "[]":
        return []
    if lead.startswith("["):
        return [float(v.replace("−", "-")) for v in lead.strip("[]").split(",")]
    try:
        return float(lead.replace("−", "-"))
    except ValueError:
        return None


def test_docs_scenario_tables_state_the_code_defaults():
    """Every key of every section is in docs/scenario.md, its default (or *required*)
    as the dataclass has it."""
    import dataclasses

    docs = _doc_tables()
    for name, (_, cls, _) in _sections().items():
        if name == "interactions":  # (documented in prose: the materials' keys)
            continue
        rows = docs[name]
        for f in dataclasses.fields(cls):
            if dataclasses.is_dataclass(f.default) or f.name in ("lifters", "liner"):
                continue
            assert f.name in rows, f"{name}.{f.name} is not in docs/scenario.md"
            stated = _doc_value(rows[f.name])
            if f.default_factory is not dataclasses.MISSING:
                assert _plain(stated) == _plain(f.default_factory()), (name, f.name)
            elif f.default is dataclasses.MISSING:
                assert stated == "*required*", (name, f.name, rows[f.name])
            elif f.default is None:
                assert stated in (None,), (name, f.name, rows[f.name])
            else:
                assert _plain(stated) == _plain(f.default), (name, f.name, rows[f.name])


def _brute_overlaps(x, r, gap):
    n = len(r)
    return [
        (i, j)
        for i in range(n)
        for j in range(i + 1, n)
        if math.hypot(*(x[i] - x[j])) - r[i] - r[j] < gap
    ]


@settings(max_examples=150, deadline=None)
@given(
    st.integers(2, 40),
    st.sampled_from([0.01, 0.1, 1.0]),
    st.sampled_from([1.0, 0.1]),
    st.booleans(),
    st.sampled_from([3, 50, 1 << 20]),
    st.integers(0, 2**32 - 1),
)
def test_validator_overlap_search_equals_all_pairs(n, box, scale, crowd, block, seed):
    """The validator's NumPy search (cells of side 2 r_max, half stencil, candidate
    blocks) against testing every pair: it finds an overlap exactly when one exists,
    and what it reports is one; at blocks of 3 and 50 candidates too."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, box, (n, 2))
    r = rng.uniform(0.001, 0.02, n) * scale
    if crowd:
        x[: n // 2] = x[0]
    gap = -1e-9 * r.min()
    old, overlap.BLOCK = overlap.BLOCK, block
    try:
        i, j = overlap.first_overlap(x, r, gap)
    finally:
        overlap.BLOCK = old
    pairs = _brute_overlaps(x, r, gap)
    assert (i >= 0) == bool(pairs)
    if pairs:
        assert (i, j) in pairs


def test_validator_overlap_search_visits_every_pair_of_a_cell():
    """In one cell of c small discs (a large one far off sets the cells' side) exactly
    one pair overlaps, for every pair in turn: the search's enumeration of a cell's
    c (c − 1) / 2 pairs misses none."""
    for c in (2, 3, 7, 12):
        ang = np.linspace(0.0, 2 * np.pi, c, endpoint=False)
        ring = 1.0 + 0.5 * np.stack([np.cos(ang), np.sin(ang)], 1)
        x0 = np.vstack([ring, [[10.0, 10.0]]])
        r = np.append(np.full(c, 0.2 * np.sin(np.pi / c)), 1.0)  # cells of side 2
        for a in range(c):
            for b in range(a + 1, c):
                x = x0.copy()
                x[b] = x[a] + [1e-3, 0.0]
                assert overlap.first_overlap(x, r, 0.0) == (a, b)
