"""Scenario files: every bad input gives one clear message naming key and value (check 8)."""

import copy
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from tomli_w import dumps

from millsim import Scenario, ScenarioError, Simulation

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
    ("interactions.0.materials", ["steel", "rubber"], "interactions[0].materials",
     "unknown material"),
    ("walls.0.material", "wood", "walls[0].material", "unknown material"),
    ("walls.0.vertices", [[0, 0], [1, 0]], "walls[0].vertices", "at least 3"),
    ("walls.0.vertices", [[0, 0], [1, 0], [2, 0]], "walls[0].vertices", "no area"),
    ("walls.0.vertices", [[0, 0], [1, 1], [1, 0], [0, 1]], "walls[0].vertices",
     "self-intersecting"),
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


@pytest.mark.parametrize(("path", "value", "key", "words"), BAD,
                         ids=[f"{b[0]}={b[1]!r}"[:40] for b in BAD])  # fmt: skip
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
    d = {"materials": [{"name": "steel", "density": 7800.0, "youngs_modulus": 1e8,
                        "poisson_ratio": 0.3, "restitution": 0.5}],
         "particles": [{"material": "steel", "radius": 0.01, "position": [0.0, 0.0]}]}  # fmt: skip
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
    (out / "summary.json").write_text("{\"keep\": true}")
    proc = subprocess.run([sys.executable, "-m", "millsim.cli", "run", str(path), "--out",
                           str(out)], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "millsim: error: materials[0].poisson_ratio = 0.5: must be a number in (-1, 0.5)"]
    assert (out / "summary.json").read_text() == "{\"keep\": true}"


def test_cli_reports_missing_file(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "millsim.cli", "run", str(tmp_path / "no.toml")],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 2 and "file not found" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_coarse_dt_is_accepted_with_a_warning():
    d = edit("simulation.dt", 2e-5)  # between t_c/20 and t_c/10 for the box example
    sim = Simulation(Scenario.from_dict(d))
    assert len(sim.warnings) == 1 and "steps; 20 are usual" in sim.warnings[0]
    assert not Simulation(Scenario.from_dict(base())).warnings
