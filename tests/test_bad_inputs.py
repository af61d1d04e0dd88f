"""Bad and edge inputs (issue 17): each either runs right or is refused in one line.

A refusal is: exit status 2, exactly one line on stderr, ``millsim: error: KEY = VALUE:
what is allowed``, no traceback, and ``--out`` not created (or left as it was).  The
commands run in this process (``millsim.cli.main``), so a defect shows as an exception
or as ``internal error`` (exit 3), which every helper here refuses.
"""

from __future__ import annotations

import copy
import math
import os
import re
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest
import tomli_w
from conftest import BROKEN_ON_PURPOSE, strict_json
from helpers import ONE_LINE, assert_refused, box_example, cli, run_dict
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import millsim
from millsim import Scenario, ScenarioError, Simulation
from millsim.errors import ResultsError
from millsim.io import checkpoint
from millsim.runner import run_simulation

EXAMPLES = Path(__file__).parent.parent / "examples"


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("MILLSIM_CACHE", str(tmp_path_factory.getbasetemp() / "millsim-cache"))
    monkeypatch.delenv("MILLSIM_DEBUG", raising=False)


def box(duration: float = 0.02) -> dict:
    """examples/box.toml (four balls in a turning square box), run briefly."""
    return box_example(duration)


def small_mill() -> dict:
    """A 0.3 m mill with 6 lifters and ~25 balls, for 0.3 s."""
    return {
        "simulation": {"duration": 0.3, "integrator": "velocity-verlet"},
        "materials": [
            {
                "name": "steel",
                "density": 7800.0,
                "youngs_modulus": 1e8,
                "poisson_ratio": 0.3,
                "restitution": 0.5,
                "sliding_friction": 0.3,
                "rolling_friction": 5e-4,
            }
        ],
        "mill": {
            "diameter": 0.3,
            "material": "steel",
            "speed_fraction": 0.8,
            "ramp_time": 0.1,
            "settle_time": 0.5,
            "lifters": {"count": 6, "height": 0.02, "width": 0.02},
        },
        "charge": [{"material": "steel", "fill_fraction": 0.2, "diameters": [0.02]}],
        "output": {"frame_interval": 0.05},
    }


def write(tmp: Path, d: dict, name: str = "scn.toml") -> Path:
    path = tmp / name
    path.write_text(tomli_w.dumps(d))
    return path


def refuse_run(tmp_path, capsys, d: dict, key: str, *words: str) -> None:
    """``millsim run`` on ``d`` is refused naming ``key``, and --out is not made."""
    out = tmp_path / "out"
    rc, err = cli(capsys, "run", write(tmp_path, d), "--out", out, "--quiet")
    assert_refused(rc, err, key, *words)
    assert not out.exists()


def set_path(d: dict, path: str, value) -> dict:
    d = copy.deepcopy(d)
    keys = path.split(".")
    node = d
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node.setdefault(k, {})
    node[int(keys[-1]) if keys[-1].isdigit() else keys[-1]] = value
    return d


# ------------------------------------------------------------------ 1: scenes that must run
def two_ball_scene(kind: str, e: float = 1.0, v: float = 1.0, r: float = 0.01) -> Scenario:
    """Two equal balls approaching head-on at relative speed v, in a scene of ``kind``:
    no walls, two walls (a box and a turning triangle far from the balls), or a mill
    with an obstacle wall (gravity on: the balls fall together, the impact is
    horizontal)."""
    mat = {
        "name": "steel",
        "density": 7800.0,
        "youngs_modulus": 1e8,
        "poisson_ratio": 0.3,
        "restitution": e,
        "sliding_friction": 0.0,
    }
    y = 0.05 if kind == "mill with a wall" else 0.0
    d = {
        "simulation": {"duration": 0.004, "gravity": [0.0, 0.0], "steps_per_contact": 400},
        "materials": [mat],
        "particles": [
            {
                "material": "steel",
                "radius": r,
                "position": [-r - 1e-4, y],
                "velocity": [0.5 * v, 0.0],
            },
            {
                "material": "steel",
                "radius": r,
                "position": [r + 1e-4, y],
                "velocity": [-0.5 * v, 0.0],
            },
        ],
    }
    triangle = {
        "material": "steel",
        "vertices": [[0.1, -0.15], [0.15, -0.15], [0.12, -0.1]],
        "center": [0.12, -0.13],
        "angular_velocity": 3.0,
    }
    if kind == "two walls":
        d["walls"] = [
            {"material": "steel", "vertices": [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]},
            triangle,
        ]
    elif kind == "mill with a wall":
        d["simulation"]["gravity"] = [0.0, -9.81]
        d["mill"] = {"diameter": 0.5, "material": "steel", "speed_fraction": 0.5}
        d["walls"] = [triangle]
    return Scenario.from_dict(d)


KINDS = ["no walls", "two walls", "mill with a wall"]


@pytest.mark.parametrize("kind", KINDS)
def test_head_on_impact_in_any_scene_follows_hertz(kind, tmp_path):
    """Contact time within 2 % of 2.87 (m*²/(R* E*² v))^{1/5} and an elastic rebound
    within 0.5 %, as in the engine tests (test_collisions), in every kind of scene; and
    the scene runs through ``millsim.run`` with its outputs, giving the same rebound."""
    from helpers import collide, contact_duration, mass, overlap_pair

    from millsim.contact.pairs import effective_young
    from millsim.engine.timestep import hertz_contact_time
    from millsim.scenario.materials import Material

    v, r = 1.0, 0.01
    sim = Simulation(two_ball_scene(kind))
    ts, ds = collide(sim, overlap_pair)
    steel = Material("steel", 7800.0, 1e8, 0.3, 1.0, 0.0)
    tc = hertz_contact_time(mass(7800.0, r) / 2, r / 2, effective_young(steel, steel), v)
    assert contact_duration(ts, ds) == pytest.approx(tc, rel=0.02)
    rebound = sim.state.v[1, 0] - sim.state.v[0, 0]
    assert rebound == pytest.approx(v, rel=0.005)
    summary = millsim.run(two_ball_scene(kind), out=tmp_path / "run")
    assert summary["status"] == "ok"
    last = millsim.results.load(tmp_path / "run").frames[-1]
    assert last.velocities[1, 0] - last.velocities[0, 0] == pytest.approx(v, rel=0.005)
    assert strict_json(tmp_path / "run" / "summary.json")["status"] == "ok"


def test_walls_far_away_change_nothing():
    """Walls nowhere near the balls leave the impact bit for bit as without walls."""
    a, b = Simulation(two_ball_scene("no walls")), Simulation(two_ball_scene("two walls"))
    a.advance(300)
    b.advance(300)
    assert np.array_equal(a.state.x, b.state.x) and np.array_equal(a.state.v, b.state.v)


def test_a_mill_charge_is_placed_and_settled_around_an_obstacle_wall(tmp_path):
    """[[walls]] inside a [mill] are obstacles: the charge settles around them (it used
    to be placed through them) and the run measures the mill."""
    d = small_mill()
    # (clear of the lifters' path, r > 0.13 m: the walls do not meet each other)
    d["walls"] = [
        {"material": "steel", "vertices": [[-0.03, -0.095], [0.03, -0.095], [0.0, -0.055]]}
    ]
    sim = Simulation(Scenario.from_dict(d))
    from millsim.geometry import distance_to_polygon, inside_polygon

    tri = np.asarray(sim.scenario.walls[0].vertices)
    s = sim.state
    assert not inside_polygon(s.x, tri).any()
    assert np.all(distance_to_polygon(s.x, tri) > 0.99 * s.radius)
    summary = run_simulation(sim, out=tmp_path / "run")
    assert summary["status"] == "ok" and summary["power_W"] > 0


# ------------------------------------------------------------------ 2: bad starts
def test_particle_pressed_into_a_wall_is_refused(tmp_path, capsys):
    d = box()
    d["particles"][3]["position"] = [-0.05, -0.095]  # r = 0.01, floor at y = -0.1
    refuse_run(
        tmp_path,
        capsys,
        d,
        "particles[3].position",
        "overlaps walls[0]",
        "start it clear of the wall",
    )


def test_particle_resting_on_a_floor_may_start_at_its_equilibrium_overlap():
    """A ball put down on a floor at its Hertz overlap under its weight is not refused."""
    from helpers import box as box_wall
    from helpers import scenario, steel
    from test_friction import resting_height

    from millsim import Particle

    mat = steel()
    ps = [Particle("steel", 0.01, (0.0, resting_height(mat)))]
    Simulation(
        scenario(
            [mat, steel("wall")],
            ps,
            [box_wall("wall", half=2.0, center=(0, 2.0))],
            gravity=(0.0, -9.81),
        )
    )


def test_particle_outside_the_domain_is_refused(tmp_path, capsys):
    d = set_path(box(), "particles.0.position", [5.0, 0.0])
    refuse_run(tmp_path, capsys, d, "particles[0].position", "outside the domain")


def test_particle_outside_the_mill_shell_is_refused(tmp_path, capsys):
    d = small_mill()
    d["particles"] = [{"material": "steel", "radius": 0.01, "position": [0.2, 0.0]}]
    refuse_run(tmp_path, capsys, d, "particles[0].position", "outside the mill shell")


def test_a_crowd_of_coincident_particles_is_refused_in_one_line(tmp_path, capsys):
    d = box()
    d["particles"] = [{"material": "steel", "radius": 0.01, "position": [0.0, 0.0]}] * 200
    out = tmp_path / "out"
    rc, err = cli(capsys, "run", write(tmp_path, d), "--out", out, "--quiet")
    assert rc == 2 and len(err) == 1 and ONE_LINE.match(err[0]), err
    assert re.match(
        r"millsim: error: particles\[\d+\]\.position = .*overlaps particles\[\d+\]", err[0]
    ), err[0]
    assert not out.exists()


# ------------------------------------------------------------------ 3: walls that jump
def fast_box(omega: float, dt, youngs: float = 2e11) -> dict:
    d = box()
    for m in d["materials"]:
        m["youngs_modulus"] = youngs
    d["walls"][0]["angular_velocity"] = omega
    d["simulation"]["dt"] = dt
    return d


def test_a_wall_too_fast_for_its_contacts_is_refused(tmp_path, capsys):
    """Ω = 3000 rad/s on soft balls: the wall's tip (420 m/s) would press them far past
    any Hertz overlap."""
    refuse_run(
        tmp_path,
        capsys,
        fast_box(3000.0, 1e-4, 1e4),
        "simulation.max_speed",
        "would press",
        "of the smaller radius",
    )


def test_a_max_speed_below_a_walls_tip_speed_is_refused(tmp_path, capsys):
    d = fast_box(300.0, "auto")
    d["simulation"]["max_speed"] = 1.0
    refuse_run(tmp_path, capsys, d, "simulation.max_speed", "tip speed")


def test_check_motion_shortens_an_automatic_step_and_refuses_a_given_one():
    from millsim.engine.start_checks import check_motion

    assert check_motion(1e-3, True, 100.0, 0.01) == pytest.approx(1e-5)
    assert check_motion(1e-6, False, 100.0, 0.01) == 1e-6
    with pytest.raises(ScenarioError, match="dt must be at most 1e-05 s"):
        check_motion(1e-3, False, 100.0, 0.01)


def test_the_step_follows_a_fast_wall_and_the_wall_holds_the_balls():
    """Ω = 300 rad/s (tip 42 m/s): no wall point moves more than 0.1 r_min per step, and
    after five turns every ball is still inside the box."""
    from millsim.engine.start_checks import MAX_MOTION_PER_STEP

    sim = Simulation(Scenario.from_dict(fast_box(300.0, "auto")))
    tip = 300.0 * float(sim.model.wall_rmax[0])
    assert tip * sim.dt <= MAX_MOTION_PER_STEP * 0.008
    sim.advance(round(0.1 / sim.dt))
    assert np.all(np.abs(sim.state.x) < 0.1 * math.sqrt(2))


def test_a_wall_turning_a_million_radians_per_second_is_refused(tmp_path, capsys):
    refuse_run(
        tmp_path,
        capsys,
        set_path(box(), "walls.0.angular_velocity", 1e6),
        "walls[0].angular_velocity",
        "[-10000, 10000]",
    )


# ------------------------------------------------------------------ 4: physical ranges
RANGES = [
    ("materials.0.youngs_modulus", 1e300, "materials[0].youngs_modulus", "[1000, 1e13]"),
    ("materials.0.youngs_modulus", 1e-300, "materials[0].youngs_modulus", "[1000, 1e13]"),
    ("materials.0.density", 1e300, "materials[0].density", "[1, 100000]"),
    ("materials.0.density", 1e-300, "materials[0].density", "[1, 100000]"),
    ("particles.0.radius", 1e-9, "particles[0].radius", "[1e-06, 10]"),
    ("particles.0.radius", math.inf, "particles[0].radius", "[1e-06, 10]"),
    ("particles.0.spin", 1e300, "particles[0].spin", "surface speed"),
    ("particles.0.velocity", [1e300, 0.0], "particles[0].velocity", "±1000 m/s"),
    ("particles.0.position", [math.nan, 0.0], "particles[0].position", "finite"),
    ("simulation.gravity", [0.0, -1e9], "simulation.gravity", "m/s²"),
    ("simulation.duration", math.inf, "simulation.duration", "(0, 1e6]"),
    ("simulation.max_iterations", 10**9, "simulation.max_iterations", "[1, 1000]"),
    ("walls.0.vertices", [[0, 0], [1e9, 0], [0, 1]], "walls[0].vertices[1]", "±1000 m"),
    ("output.frame_interval", -1.0, "output.frame_interval", "(0, 1e6]"),
]


@pytest.mark.parametrize(
    ("path", "value", "key", "words"), RANGES, ids=[f"{r[0]}={r[1]!r}"[:40] for r in RANGES]
)
def test_values_outside_their_physical_range_are_refused(path, value, key, words, tmp_path, capsys):
    refuse_run(tmp_path, capsys, set_path(box(), path, value), key, words)


MILL_RANGES = [
    ("charge.0.diameters", [math.inf], "charge[0].diameters", "[2e-06, 20] m"),
    ("mill.diameter", 1e-5, "mill.diameter", "[0.001, 100]"),
    ("mill.segments", 100000, "mill.segments", "[8, 20000]"),
    (
        "charge.0",
        {"material": "steel", "count": 10**12, "diameters": [0.02]},
        "charge[0].count",
        "[1, 1e8]",
    ),
    (
        "charge.0",
        {"material": "steel", "count": 90_000_000, "diameters": [0.0001]},
        "charge[0].count",
        "of memory",
    ),
    (
        "charge.0",
        {"material": "steel", "fill_fraction": 0.3, "diameters": [2e-6]},
        "charge[0].fill_fraction",
        "particles",
    ),
    ("mill.average_after", 5.0, "mill.average_after", "below simulation.duration"),
    ("simulation.gravity", [0.0, 0.0], "simulation.gravity", "needs gravity"),
    ("charge.0.diameters", [0.4], "mill.diameter", "largest particle diameter"),
]


@pytest.mark.parametrize(
    ("path", "value", "key", "words"),
    MILL_RANGES,
    ids=[f"{r[0]}={r[1]!r}"[:40] for r in MILL_RANGES],
)
def test_mill_values_outside_their_range_are_refused(path, value, key, words, tmp_path, capsys):
    refuse_run(tmp_path, capsys, set_path(small_mill(), path, value), key, words)


def test_a_long_run_is_warned_about_with_its_estimated_time():
    d = set_path(box(), "simulation.duration", 1e5)
    sim = Simulation(Scenario.from_dict(d))
    assert any("steps of dt" in w and " h at " in w for w in sim.settings.warnings), (
        sim.settings.warnings
    )


def test_a_polygon_of_many_vertices_is_checked_in_little_memory():
    """20 000 vertices: the crossing check compares only edges whose x-ranges meet, in
    blocks (it held V² pairs at once)."""
    n = 20000
    phi = 2 * np.pi * np.arange(n) / n
    verts = np.column_stack([np.cos(phi), np.sin(phi)]).tolist()
    from millsim.scenario import check_polygon

    check_polygon([tuple(v) for v in verts], "walls[0].vertices")
    verts[5], verts[6] = verts[6], verts[5]
    with pytest.raises(ScenarioError, match="self-intersecting"):
        check_polygon([tuple(v) for v in verts], "walls[0].vertices")


def brute_crossing(p: np.ndarray, q: np.ndarray):
    """The obvious O(V²) search: every pair of non-adjacent edges (i < j)."""
    n = len(p)

    def orient(u, v, w):
        return (v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0])

    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue
            boxes = all(
                min(p[i][k], q[i][k]) <= max(p[j][k], q[j][k])
                and min(p[j][k], q[j][k]) <= max(p[i][k], q[i][k])
                for k in (0, 1)
            )
            if (
                boxes
                and orient(p[i], q[i], p[j]) * orient(p[i], q[i], q[j]) <= 0
                and orient(p[j], q[j], p[i]) * orient(p[j], q[j], q[i]) <= 0
            ):
                return (i, j)
    return None


@settings(max_examples=300, deadline=None)
@given(
    pts=st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4)), min_size=3, max_size=12),
    block=st.integers(1, 30),
)
def test_the_sweep_finds_the_crossing_the_obvious_search_finds(pts, block):
    """On small integer polygons (many collinear and touching edges) the sweep of
    ``first_crossing`` gives the pair of the all-pairs search, for any block size."""
    from millsim.scenario import first_crossing

    p = np.asarray(pts, float)
    q = np.roll(p, -1, axis=0)
    assert first_crossing(p, q, block) == brute_crossing(p.tolist(), q.tolist())


# ------------------------------------------------------------------ 5: no NaN in JSON
def test_an_undefined_result_is_null_with_its_reason(tmp_path):
    """A mill at rest does no work: the energy-balance error is undefined.  summary.json
    holds null and says why under "undefined"; a strict parser reads it."""
    d = set_path(small_mill(), "mill.speed_fraction", 0.0)
    d["simulation"]["duration"] = 0.1
    summary = millsim.run(Scenario.from_dict(d), out=tmp_path / "run")
    assert summary["energy_balance_error"] is None
    assert "did no work" in summary["undefined"]["energy_balance_error"]
    on_disk = strict_json(tmp_path / "run" / "summary.json")
    assert on_disk["energy_balance_error"] is None and on_disk["undefined"]


def test_strict_replaces_every_non_finite_value():
    from millsim.io.jsonfile import strict

    s = strict({"a": math.nan, "b": math.inf, "c": 1.0, "d": None}, {"a": "why a"})
    assert s["a"] is None and s["b"] is None and s["c"] == 1.0
    assert s["undefined"] == {"a": "why a", "b": "not defined for this run"}


# ------------------------------------------------------------------ 6: options
@pytest.mark.parametrize("threads", ["0", "-1", "two"])
def test_bad_thread_counts_are_refused(threads, tmp_path, capsys):
    out = tmp_path / "out"
    rc, err = cli(capsys, "run", EXAMPLES / "box.toml", "--out", out, "--threads", threads)
    assert rc == 2 and len(err) == 1 and "--threads" in err[0] and "integer ≥ 1" in err[0], err
    assert not out.exists()


def test_thread_counts_are_honoured_and_recorded(tmp_path, capsys):
    path = write(tmp_path, box())
    rc, err = cli(capsys, "run", path, "--out", tmp_path / "one", "--threads", "1", "--quiet")
    assert rc == 0, err
    with open(tmp_path / "one" / "scenario.toml", "rb") as fh:
        assert tomllib.load(fh)["simulation"]["threads"] == 1
    rc, err = cli(capsys, "run", path, "--out", tmp_path / "many", "--threads", "999", "--quiet")
    assert rc == 0, err
    assert any("threads = 999" in ln and "warning" in ln for ln in err), err
    with open(tmp_path / "many" / "scenario.toml", "rb") as fh:
        assert tomllib.load(fh)["simulation"]["threads"] < 999


@pytest.fixture(scope="module")
def stopped_run(tmp_path_factory):
    """A box run with checkpoints whose summary says it was interrupted: resumable."""
    d = box(0.05)
    d["output"]["checkpoint_interval"] = 0.0125
    out = run_dict(d, tmp_path_factory.mktemp("stopped"))
    summary = strict_json(out / "summary.json")
    summary["status"] = "interrupted"
    (out / "summary.json").write_text(__import__("json").dumps(summary))
    return out


def copy_run(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def files_of(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def test_resume_continues_a_stopped_run(stopped_run, tmp_path, capsys):
    run = copy_run(stopped_run, tmp_path / "run")
    rc, err = cli(capsys, "run", "--resume", run, "--quiet", "--threads", "1")
    assert rc == 0, err
    assert strict_json(run / "summary.json")["status"] == "ok"
    rc, err = cli(capsys, "run", "--resume", run, "--quiet")  # complete: nothing to do
    assert rc == 0 and "nothing to resume" in err[-1], err


@pytest.mark.parametrize("extra", [["SCENARIO"], ["--out", "OTHER"]])
def test_resume_refuses_a_scenario_or_out_beside_it(extra, stopped_run, tmp_path, capsys):
    run = copy_run(stopped_run, tmp_path / "run")
    before = files_of(run)
    args = [
        str(EXAMPLES / "box.toml")
        if a == "SCENARIO"
        else str(tmp_path / "o")
        if a == "OTHER"
        else a
        for a in extra
    ]
    rc, err = cli(capsys, "run", *args, "--resume", run, "--quiet")
    assert_refused(rc, err, "--resume", "do not give")
    assert files_of(run) == before and not (tmp_path / "o").exists()


def test_resume_refuses_an_edited_scenario(stopped_run, tmp_path, capsys):
    run = copy_run(stopped_run, tmp_path / "run")
    text = (run / "scenario.toml").read_text()
    (run / "scenario.toml").write_text(text.replace("restitution = 0.5", "restitution = 0.6", 1))
    before = files_of(run)
    rc, err = cli(capsys, "run", "--resume", run, "--quiet")
    assert_refused(rc, err, "--resume", "was edited after the run started")
    assert files_of(run) == before


# ------------------------------------------------------------------ 7: broken run folders
def break_run(kind: str, good: Path, tmp: Path) -> Path:
    """A copy of the run ``good`` broken in one way (or a path that is not a run)."""
    if kind == "missing folder":
        return tmp / "nowhere"
    if kind == "a file, not a folder":
        (tmp / "file").write_text("x")
        return tmp / "file"
    run = copy_run(good, tmp / "run")
    (run / BROKEN_ON_PURPOSE).write_text("")
    res = run / "results.h5"
    if kind == "garbage results.h5":
        res.write_bytes(np.random.default_rng(0).bytes(5000))
    elif kind == "empty results.h5":
        res.write_bytes(b"")
    elif kind == "truncated results.h5":
        res.write_bytes(res.read_bytes()[: res.stat().st_size // 3])
    elif kind == "deleted results.h5":
        res.unlink()
    elif kind == "corrupt summary.json":
        (run / "summary.json").write_text('{"status": "ok", "power_W": ')
    elif kind == "foreign results.h5":
        with h5py.File(res, "w") as f:
            f["x"] = 1
    elif kind == "no frames":
        with h5py.File(res, "a") as f:
            for name in ("time", "step", "wall_angle"):
                f["frames"][name].resize(0, axis=0)
            f["frames"]["offset"].resize(1, axis=0)
    return run


BROKEN = [
    "missing folder",
    "a file, not a folder",
    "garbage results.h5",
    "empty results.h5",
    "truncated results.h5",
    "deleted results.h5",
    "corrupt summary.json",
    "foreign results.h5",
    "no frames",
]
COMMANDS = [
    ["plot"],
    ["animate", "--quiet"],
    ["export-vtk", "--quiet"],
    ["report", "--no-animation"],
    ["run", "--resume"],
]


@pytest.mark.parametrize("kind", BROKEN)
@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: c[0])
def test_every_command_on_a_broken_run_says_so_in_one_line(
    kind, command, stopped_run, tmp_path, capsys
):
    run = break_run(kind, stopped_run, tmp_path)
    if command[0] == "run" and kind in ("corrupt summary.json", "no frames"):
        pytest.skip("resume reads neither summary.json nor the frames")
    before = files_of(run) if run.is_dir() else None
    rc, err = cli(capsys, command[0], *command[1:], run)
    assert rc != 0, err
    assert len(err) == 1 and err[0].startswith("millsim: error: "), err
    if before is not None:
        assert files_of(run) == before  # nothing written
    assert not (tmp_path / "nowhere").exists()


@pytest.mark.parametrize(
    "kind", [k for k in BROKEN if k not in ("corrupt summary.json", "no frames")]
)
def test_results_load_names_the_broken_file(kind, stopped_run, tmp_path):
    run = break_run(kind, stopped_run, tmp_path)
    with pytest.raises(ResultsError) as err:
        millsim.results.load(run)
    assert str(run) in str(err.value) and "\n" not in str(err.value)


def test_a_results_file_being_written_is_reported_as_locked(stopped_run, tmp_path, capsys):
    run = copy_run(stopped_run, tmp_path / "run")
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import h5py, sys, time; "
            "f = h5py.File(sys.argv[1], 'a'); print('open', flush=True); "
            "time.sleep(60)",
            str(run / "results.h5"),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "open"
        rc, err = cli(capsys, "plot", run)
        assert rc == 2 and len(err) == 1 and "locked" in err[0], err
        assert not (run / "snapshot.png").exists()
    finally:
        holder.kill()
        holder.wait()


def test_a_frame_out_of_range_is_refused(stopped_run, tmp_path, capsys):
    run = copy_run(stopped_run, tmp_path / "run")
    rc, err = cli(capsys, "plot", run, "--frame", "999")
    assert rc == 2 and len(err) == 1 and "frame 999" in err[0] and "0 to" in err[0], err
    assert not (run / "snapshot.png").exists()


def test_a_corrupt_checkpoint_is_named_as_such(stopped_run, tmp_path, capsys):
    run = copy_run(stopped_run, tmp_path / "run")
    (run / "checkpoint.h5").write_bytes(b"\x89HDF\r\n\x1a\ngarbage")
    rc, err = cli(capsys, "run", "--resume", run, "--quiet")
    assert_refused(rc, err, "--resume", "not a millsim checkpoint")
    assert "format None" not in err[0]


def test_a_pickle_checkpoint_is_refused_without_running_it(stopped_run, tmp_path, capsys):
    """A checkpoint.pkl (formats 1-5, or one crafted to run code when unpickled) is
    refused by its name, unread: the code in it never runs."""
    import pickle

    run = copy_run(stopped_run, tmp_path / "run")
    (run / "checkpoint.h5").unlink()
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (marker.write_text, ("it ran",))

    (run / "checkpoint.pkl").write_bytes(
        pickle.dumps({"format": "millsim-checkpoint-5", "body": Payload()})
    )
    rc, err = cli(capsys, "run", "--resume", run, "--quiet")
    assert_refused(rc, err, "--resume", "pickle checkpoint of an older millsim")
    with pytest.raises(ValueError, match="not a millsim checkpoint"):
        checkpoint.restore(
            Simulation(Scenario.from_toml(run / "scenario.toml")), run / "checkpoint.pkl"
        )
    assert not marker.exists()


def test_a_checkpoint_with_an_unknown_entry_is_refused(stopped_run, tmp_path):
    """A checkpoint.h5 whose observers' state holds a kind the schema does not know is
    refused with its name; one of another format by its format."""
    import h5py

    run = copy_run(stopped_run, tmp_path / "run")
    sim = Simulation(Scenario.from_toml(run / "scenario.toml"))
    with h5py.File(run / "checkpoint.h5", "a") as f:
        f["observers/0"].create_group("x").attrs["kind"] = "pickle"
    with pytest.raises(ValueError, match="does not match its digest"):
        checkpoint.restore(sim, run / "checkpoint.h5")
    with h5py.File(run / "checkpoint.h5", "a") as f:  # (crafted: without its digest)
        del f.attrs[checkpoint.DIGEST]
    with pytest.raises(ValueError, match="unknown entry"):
        checkpoint.restore(sim, run / "checkpoint.h5")
    with h5py.File(run / "checkpoint.h5", "a") as f:
        f.attrs["format"] = "millsim-checkpoint-9"
    with pytest.raises(ScenarioError, match="format millsim-checkpoint-9"):
        checkpoint.check_resumable(run)


# ------------------------------------------------------------------ 8: files and arguments
def test_out_that_is_a_file_or_under_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("keep")
    for out, words in ((f, "is a file"), (f / "sub", "no folder can be made")):
        rc, err = cli(capsys, "run", EXAMPLES / "box.toml", "--out", out, "--quiet")
        assert_refused(rc, err, "--out", words)
    assert f.read_text() == "keep"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_out_in_a_read_only_folder_is_refused(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        rc, err = cli(capsys, "run", EXAMPLES / "box.toml", "--out", ro / "out", "--quiet")
        assert_refused(rc, err, "--out", "not writable")
    finally:
        ro.chmod(0o700)


def test_a_scenario_path_that_is_a_folder_or_binary_is_refused(tmp_path, capsys):
    binary = tmp_path / "b.toml"
    binary.write_bytes(bytes(range(256)))
    for path, words in ((tmp_path, "is a folder"), (binary, "not a text file")):
        rc, err = cli(capsys, "run", path, "--out", tmp_path / "out")
        assert_refused(rc, err, "scenario", words)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("option", ["--stride", "--fps", "--size"])
def test_animate_options_must_be_positive(option, stopped_run, tmp_path, capsys):
    rc, err = cli(capsys, "animate", stopped_run, option, "0")
    assert rc == 2 and len(err) == 1 and option in err[0] and "≥ 1" in err[0], err


def test_regimes_out_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("")
    rc, err = cli(capsys, "regimes", "--out", f, "--quiet")
    assert_refused(rc, err, "--out", "is a file")


@pytest.mark.parametrize("speeds", ["nan", "inf", "0.3:nan:0.1", "-1", "0.3:1.3:0", ""])
def test_bad_speeds_are_named_as_the_option(speeds, tmp_path, capsys):
    rc, err = cli(
        capsys, "scan", EXAMPLES / "lab_mill.toml", "--speeds", speeds, "--out", tmp_path / "scan"
    )
    assert_refused(rc, err, "--speeds")
    assert not (tmp_path / "scan").exists()


# ------------------------------------------------------------------ 9: smaller
@pytest.mark.parametrize("pair", [["steel", "liner"], ["liner", "steel"]])
def test_a_pair_given_twice_in_interactions_is_refused(pair, tmp_path, capsys):
    d = box()
    d["interactions"].append({"materials": pair, "restitution": 0.9})
    refuse_run(tmp_path, capsys, d, "interactions[1].materials", "already set by interactions[0]")


def test_a_material_name_with_control_characters_is_refused(tmp_path, capsys):
    d = box()
    d["materials"][0]["name"] = "st\x7feel"
    refuse_run(tmp_path, capsys, d, "materials[0].name", "printable")


def test_unicode_names_survive_the_resolved_scenario(tmp_path):
    """A printable non-ASCII name (and quotes) reads back from the resolved scenario."""
    d = box()
    name = 'Stahl "Ø20" – ß'
    d["materials"][0]["name"] = name
    for p in d["particles"]:
        p["material"] = name
    d["interactions"][0]["materials"][0] = name
    millsim.run(Scenario.from_dict(d), out=tmp_path / "run")
    again = Scenario.from_toml(tmp_path / "run" / "scenario.toml")
    assert again.materials[0].name == name


def test_an_open_range_is_written_without_contradiction():
    with pytest.raises(ScenarioError) as err:
        Scenario.from_dict(set_path(box(), "particles.0.radius", math.inf))
    assert "inf]" not in str(err.value) and "(0.0, inf" not in str(err.value)


# ------------------------------------------------------------------ fuzzing
def leaves(d, prefix=()):
    """Every key path of a scenario dict, tables and list items included."""
    if isinstance(d, dict):
        for k, v in d.items():
            yield (*prefix, k)
            yield from leaves(v, (*prefix, k))
    elif isinstance(d, list):
        for k, v in enumerate(d):
            yield (*prefix, k)
            yield from leaves(v, (*prefix, k))


BASE = box(0.01)
PATHS = list(leaves(BASE))
ODD = [
    None,
    "x",
    "auto",
    True,
    0,
    -1,
    1e300,
    -1e300,
    1e-300,
    math.inf,
    -math.inf,
    math.nan,
    [],
    [1.0],
    [0.0, 0.0],
    {},
    {"a": 1},
    10**19,
]
SCALE = [0.5, 2.0, 1e-3, 1e3, -1.0]  # plausible edits: the value found times a factor


def mutate(d: dict, path: tuple, value) -> dict:
    d = copy.deepcopy(d)
    node = d
    for k in path[:-1]:
        node = node[k]
    if value is None:
        del node[path[-1]]
    elif isinstance(value, tuple):  # ("scale", factor)
        old = node[path[-1]]
        if isinstance(old, list):
            node[path[-1]] = [x * value[1] if isinstance(x, float) else x for x in old]
        elif isinstance(old, float):
            node[path[-1]] = old * value[1]
    else:
        node[path[-1]] = value
    return d


@settings(
    max_examples=80,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    edits=st.lists(
        st.tuples(
            st.sampled_from(PATHS),
            st.sampled_from(ODD) | st.tuples(st.just("scale"), st.sampled_from(SCALE)),
        ),
        min_size=1,
        max_size=3,
    )
)
def test_random_scenario_edits_run_right_or_are_refused_in_one_line(edits, tmp_path, capsys):
    """Random deletions, wrong types, extreme values and plausible rescalings (up to
    three at once) in the box scenario: ``millsim run`` either refuses it (exit 2, one
    line naming key, value and what is allowed, --out not made) or runs it to a strict
    summary.json with status ok.
    A scene accepted but long (over 10⁵ steps) is not run; it must carry a warning when
    it is longer than the warning's threshold."""
    from millsim.engine.start_checks import STEPS_WARNING

    d = BASE
    for path, value in edits:
        try:
            d = mutate(d, path, value)
        except (KeyError, IndexError, TypeError):
            pass  # the path is gone after an earlier edit
    try:
        text = tomli_w.dumps(d)
    except (TypeError, ValueError):
        return  # not expressible in TOML (e.g. a None inside a list)
    tag = f"{time.perf_counter_ns()}"
    path = tmp_path / f"{tag}.toml"
    path.write_text(text)
    out = tmp_path / f"out-{tag}"
    try:
        sim = Simulation(Scenario.from_toml(path))
        steps = sim.scenario.simulation.duration / sim.dt
    except ScenarioError:
        steps = 0.0
    if steps > 1e5:
        assert steps <= STEPS_WARNING or any("steps of dt" in w for w in sim.settings.warnings)
        return
    rc, err = cli(capsys, "run", path, "--out", out, "--quiet")
    if rc == 2:
        assert len(err) == 1 and ONE_LINE.match(err[0]), err
        assert not out.exists()
    else:
        assert rc == 0, err
        assert strict_json(out / "summary.json")["status"] == "ok"
