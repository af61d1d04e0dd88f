"""The mill: geometry, charge, one ball on a lifter (Davis), regimes, torque and energy."""

import math

import numpy as np
import pytest

import millsim
from millsim import Material, Particle, Scenario, ScenarioError, Simulation, SimulationSettings
from millsim.mill.geometry import charge_radii, default_segments, shell_polygon
from millsim.runner import run_simulation
from millsim.scenario import check_polygon
from millsim.scenario.mill import Charge, Lifters, MillSpec, charge_count

G = 9.81
STEEL = Material("steel", 7800.0, 1e8, 0.3, 0.5, 0.3, 5e-4)


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("MILLSIM_CACHE", str(tmp_path_factory.getbasetemp() / "millsim-cache"))


# ------------------------------------------------------------------ geometry
@pytest.mark.parametrize("face_angle", [0.0, 20.0])
def test_shell_with_lifters_is_a_valid_polygon_with_the_given_bars(face_angle):
    spec = MillSpec(
        0.5, "steel", 0.75, lifters=Lifters(count=8, height=0.04, width=0.03, face_angle=face_angle)
    )
    g = shell_polygon(spec, 0.01)
    check_polygon([tuple(v) for v in g.vertices], "shell")  # closed, no crossings
    r = np.linalg.norm(g.vertices, axis=1)
    assert r.max() == pytest.approx(0.25, rel=1e-12)
    assert r.min() == pytest.approx(math.hypot(0.25 - 0.04, 0.015), rel=1e-9)
    tops = g.vertices[np.isclose(r, r.min())]
    assert len(tops) == 16  # two top corners per bar
    widths = np.linalg.norm(tops[0::2] - tops[1::2], axis=1)
    np.testing.assert_allclose(widths, 0.03, rtol=1e-9)
    # face angle: the base is wider than the top by 2 h tan(angle)
    base = g.vertices[np.roll(np.isclose(r, r.min()), -1)]  # vertex before each top corner
    assert len(base) == 16
    if face_angle == 0:
        d = np.linalg.norm(g.vertices[0] - g.vertices[3])  # base chord of bar 0
        assert d == pytest.approx(0.03, rel=1e-6)


def test_default_segments_keep_the_chord_sag_below_one_percent_of_the_radius():
    n = default_segments(0.25, 0.01)
    assert 0.25 * (1 - math.cos(math.pi / n)) < 0.01 * 0.01
    assert 0.25 * (1 - math.cos(math.pi / (n - 1))) >= 0.01 * 0.01 or n == 16


def test_charge_sizes_follow_mass_fractions():
    rng = np.random.default_rng(0)
    c = Charge("steel", fill_fraction=0.3, diameters=[0.02, 0.03], mass_fractions=[0.25, 0.75])
    r = charge_radii(c, charge_count(c, math.pi * 0.5**2), rng)
    m = r**3
    frac_small = m[np.isclose(r, 0.01)].sum() / m.sum()
    assert frac_small == pytest.approx(0.25, abs=0.02)
    area = np.sum(np.pi * r**2)
    assert area == pytest.approx(0.84 * 0.3 * math.pi * 0.25, rel=0.02)


# ------------------------------------------------------------------ scenes
def mill_scenario(
    phi,
    duration,
    *,
    fill=0.3,
    integrator="velocity-verlet",
    lifters=True,
    average_after="auto",
    d=0.02,
):
    return Scenario(
        materials=[STEEL, Material("liner", 7800.0, 1e8, 0.3, 0.5, 0.5, 5e-4)],
        simulation=SimulationSettings(duration=duration, integrator=integrator),
        mill=MillSpec(
            0.5,
            "liner",
            phi,
            ramp_time=0.2,
            average_after=average_after,
            lifters=Lifters(count=8, height=0.03, width=0.03, face_angle=10.0) if lifters else None,
        ),
        charge=[Charge("steel", fill_fraction=fill, diameters=[d])],
    )


def test_settled_charge_rests_at_the_bottom_and_is_reused():
    scn = mill_scenario(0.75, 0.1)
    a = Simulation(scn)
    b = Simulation(scn)
    assert a.plugins["mill"].charge.path == b.plugins["mill"].charge.path
    np.testing.assert_array_equal(a.state.x, b.state.x)
    s = a.state
    assert np.all(np.hypot(*s.x.T) < 0.25)
    assert np.mean(s.x[:, 1]) < -0.1  # a bed at the bottom
    ekin = 0.5 * np.sum(s.mass * np.sum(s.v**2, axis=1))
    assert ekin < 1e-6 * s.mass.sum() * G * 0.5
    # another speed starts from the same settled charge
    c = Simulation(mill_scenario(1.2, 0.1))
    np.testing.assert_array_equal(c.state.x, a.state.x)


# ------------------------------------------------------------------ one ball
D, DB, W, H = 0.5, 0.01, 0.004, 0.008  # drum, ball, lifter width and height [m]


def one_ball(phi):
    mat = Material("steel", 7800.0, 1e8, 0.3, 0.5, 0.0, 0.0)  # frictionless
    rc = (D - DB) / 2
    omega = phi * math.sqrt(2 * G / (D - DB))
    ang = math.radians(-90) + (W / 2 + DB / 2 + 5e-4) / rc  # just ahead of the bottom lifter
    pos = (0.999 * rc * math.cos(ang), 0.999 * rc * math.sin(ang))
    scn = Scenario(
        materials=[mat],
        particles=[Particle("steel", DB / 2, pos, (-omega * pos[1], omega * pos[0]), omega)],
        simulation=SimulationSettings(duration=3.0, integrator="newmark-iterative"),
        mill=MillSpec(D, "steel", phi, lifters=Lifters(count=8, height=H, width=W)),
    )
    return Simulation(scn), rc, omega


def touches_shell(sim):
    """Whether the ball overlaps a shell (not lifter) segment."""
    m = sim.model
    m.place_walls(sim.time, sim.listing.seg_world)
    segs = sim.listing.seg_world[sim.plugins["mill"].geometry.kinds == 0]
    p0, e = segs[:, :2], segs[:, 2:] - segs[:, :2]
    x = sim.state.x[0]
    u = np.clip(np.sum((x - p0) * e, axis=1) / np.sum(e * e, axis=1), 0, 1)
    dist = np.linalg.norm(x - (p0 + u[:, None] * e), axis=1)
    return bool(np.any(dist < sim.state.radius[0]))


def psi(x):
    """Angle from the top, positive on the rising (right) side [rad]."""
    return math.atan2(x[0], x[1])


def parabola_landing(x0, v0, rc):
    """Where free flight from (x0, v0) meets the circle of radius rc again (angle from top)."""

    def f(t):
        p = x0 + v0 * t + 0.5 * np.array([0.0, -G]) * t * t
        return float(p @ p) - rc * rc

    t = 1e-3
    while f(t) < 0:
        t += 1e-4
    lo, hi = t - 1e-4, t
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return psi(x0 + v0 * lo + 0.5 * np.array([0.0, -G]) * lo * lo)


@pytest.mark.parametrize("phi", [0.6, 0.75, 0.9])
def test_one_ball_leaves_the_shell_at_the_lifter_davis_angle_and_flies_a_parabola(phi):
    """Release where cos(ψ + δ) = φ² cos δ (MODEL.md §5; δ = asin((w/2 + r)/R) = 1.6°
    here, so also within 2° of Davis's cos ψ = φ²); free flight lands on the parabola."""
    sim, rc, omega = one_ball(phi)
    chunk = max(1, round(2e-4 / sim.dt))
    release = launch = land = None
    was_on_shell = True
    while sim.time < 2.0 and land is None:
        sim.advance(chunk)
        on = touches_shell(sim)
        if release is None and was_on_shell and not on and sim.state.x[0, 1] > 0:
            release = psi(sim.state.x[0])
        elif release is not None and launch is None and sim.outputs.pstat[0, 0] == 0:
            launch = (sim.state.x[0].copy(), sim.state.v[0].copy())
        elif launch is not None and sim.outputs.pstat[0, 0] > 0:
            land = psi(sim.state.x[0])
        was_on_shell = on
    delta = math.asin((W / 2 + DB / 2) / rc)
    expected = math.acos(phi**2 * math.cos(delta)) - delta
    assert release is not None and land is not None
    assert abs(math.degrees(release - expected)) < 2.0
    assert abs(math.degrees(release - math.acos(phi**2))) < 2.0
    predicted = parabola_landing(launch[0], launch[1], rc)
    assert abs(math.degrees((land - predicted + math.pi) % (2 * math.pi) - math.pi)) < 2.0


def test_one_ball_above_critical_never_leaves():
    """At 1.1 × critical the ball stays on the shell for two turns: it is never thrown
    (it may slide along the frictionless shell between two lifters on the way down)."""
    sim, rc, omega = one_ball(1.1)
    chunk = max(1, round(2e-4 / sim.dt))
    lowest = np.inf
    while sim.time * omega / (2 * math.pi) < 2.0:
        sim.advance(chunk)
        lowest = min(lowest, float(np.hypot(*sim.state.x[0])))
    # never more than 0.2 r off the shell (below critical it flies across the drum)
    assert rc - lowest < 0.2 * DB / 2


# ------------------------------------------------------------------ full charge
def test_energy_balance_closes_for_a_full_charge():
    summary = run_simulation(Simulation(mill_scenario(0.75, 2.0)))
    assert summary["shell_work_J"] > 10.0
    assert abs(summary["energy_balance_error"]) < 0.02


def test_mean_torque_equals_charge_weight_times_offset():
    """Steady window: T = M g x̄ within 2 %; and exactly T = M g x̄ + dL/dt (0.5 %)."""
    s = run_simulation(Simulation(mill_scenario(0.6, 6.0, average_after=1.5)))
    assert s["torque_Nm"] == pytest.approx(s["mgx_Nm"], rel=0.02)
    assert s["torque_Nm"] == pytest.approx(s["mgx_Nm"] + s["angular_momentum_rate_Nm"], rel=0.005)
    assert s["power_W"] == pytest.approx(s["torque_Nm"] * s["omega_rad_s"], rel=1e-9)


def test_regimes_and_shoulder_rise_with_speed():
    # 4 s (averaged over the last ~2): with 2.5 s the shoulder at 0.6 of critical
    # fluctuated by ±3° with round-off, as much as its rise from 0.3
    res = {
        phi: run_simulation(Simulation(mill_scenario(phi, 4.0))) for phi in (0.3, 0.6, 0.85, 1.5)
    }
    assert res[0.3]["regime"] == "cascading"
    assert res[0.85]["regime"] == "cataracting"
    assert res[1.5]["regime"] == "centrifuging"
    assert (
        res[0.3]["shoulder_angle_deg"]
        < res[0.6]["shoulder_angle_deg"]
        < res[0.85]["shoulder_angle_deg"]
    )
    for phi in (0.3, 0.6, 0.85):
        assert 180.0 < res[phi]["toe_angle_deg"] < 270.0
        assert res[phi]["power_W"] > 0


# ------------------------------------------------------------------ bad input
BASE = {
    "materials": [
        {
            "name": "steel",
            "density": 7800.0,
            "youngs_modulus": 1e8,
            "poisson_ratio": 0.3,
            "restitution": 0.5,
        }
    ],
    "mill": {
        "diameter": 0.5,
        "speed_fraction": 0.75,
        "material": "steel",
        "lifters": {"count": 8, "height": 0.03, "width": 0.03},
    },
    "charge": [{"material": "steel", "fill_fraction": 0.3, "diameters": [0.02]}],
}


def edit(path, value):
    import copy

    d = copy.deepcopy(BASE)
    node = d
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    node[keys[-1]] = value
    return d


@pytest.mark.parametrize(
    ("path", "value", "key", "words"),
    [
        ("charge.0.fill_fraction", 1.2, "charge[0].fill_fraction", "(0, 1]"),
        ("mill.lifters.height", 0.3, "mill.lifters.height", "lower than the shell radius"),
        ("mill.speed_fraction", -0.5, "mill.speed_fraction", "[0, 10]"),
        ("mill.liner", {"vertex": [[0, 0]]}, "mill.liner.vertex", "unknown key"),
        ("mill.lifters.width", 0.2, "mill.lifters.width", "do not fit"),
        ("mill.rpm", 30.0, "mill", "exactly one of speed_fraction"),
        ("charge.0.mass_fractions", [0.5, 0.5], "charge[0].mass_fractions", "one per diameter"),
        ("charge.0.count", 100, "charge[0]", "exactly one of fill_fraction, count, mass or"),
        ("mill.diameter", 0.0, "mill.diameter", "[0.001, 100]"),
    ],
)
def test_bad_mill_input_is_rejected(path, value, key, words):
    with pytest.raises(ScenarioError) as err:
        Scenario.from_dict(edit(path, value))
    assert str(err.value).startswith(key + " = ") and words in str(err.value), str(err.value)


def test_charge_that_does_not_fit_is_rejected():
    with pytest.raises(ScenarioError, match="does not fit"):
        Simulation(Scenario.from_dict(edit("charge.0.fill_fraction", 0.95)))


def test_mill_example_file_loads():
    scn = millsim.load_scenario("examples/lab_mill.toml")
    assert scn.mill.lifters.count == 8 and scn.charge[0].fill_fraction == 0.3


def test_scan_command_writes_table_and_plot(tmp_path):
    import csv
    import subprocess
    import sys

    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "millsim.cli",
            "scan",
            "examples/lab_mill.toml",
            "--speeds",
            "0.4,1.4",
            "--duration",
            "0.4",
            "--out",
            str(tmp_path),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.DictReader((tmp_path / "scan.csv").open()))
    assert [float(r["speed_fraction"]) for r in rows] == pytest.approx([0.4, 1.4])
    assert all(float(r["power_W"]) > 0 for r in rows)
    import matplotlib.image as mpimg

    img = mpimg.imread(tmp_path / "scan.png")
    assert img.shape[0] > 300 and img.shape[1] > 300
    res = millsim.results.load(tmp_path / "speed_0.400")
    assert res.summary["speed_fraction"] == pytest.approx(0.4)
    assert res.mill["diameter"] == 0.5 and len(res.wear["abrasive_J"]) == len(res.walls["seg_wall"])
    assert res.collisions["particle_wall"].sum() == res.summary["collisions_particle_wall"]


def test_speeds_parser():
    from millsim.cli import parse_speeds

    assert parse_speeds("0.3:1.3:0.1") == pytest.approx([0.3 + 0.1 * k for k in range(11)])
    assert parse_speeds("0.3,0.8") == [0.3, 0.8]
    with pytest.raises(ScenarioError, match="--speeds"):
        parse_speeds("fast")


def test_mill_scenarios_round_trip_through_the_resolved_file():
    """A liner given as vertices and lifters survive scenario → TOML → scenario."""
    import tomllib

    from tomli_w import dumps

    for name in ("smooth_liner", "mixed_charge", "lab_mill"):
        scn = millsim.load_scenario(f"examples/{name}.toml")
        again = Scenario.from_dict(tomllib.loads(dumps(scn.to_dict())))
        assert again == scn, name


def test_long_values_are_cut_in_messages():
    with pytest.raises(ScenarioError) as err:
        Scenario.from_dict(edit("mill.liner", {"vertices": [[0.0, 0.0]] * 200}))
    assert len(str(err.value)) < 300 and "…" in str(err.value)


@pytest.mark.parametrize(
    ("arc", "expected"),
    [
        ((230, 400), (40.0, 230.0)),  # through the bottom, up to 40° on the rising side
        ((280, 330), (-30.0, 280.0)),  # a thin charge carried off the bottom
        ((0, 360), (math.nan, math.nan)),  # the whole shell lined: centrifuging
    ],
)
def test_shoulder_and_toe_from_band_occupancy(arc, expected):
    from millsim.mill.observers import BIN_DEG, OCC_BLOCKS, MillObserver

    obs = MillObserver.__new__(MillObserver)
    obs.nbins = int(360 / BIN_DEG)
    ang = (np.arange(obs.nbins) + 0.5) * BIN_DEG
    inside = ((ang - arc[0]) % 360) < (arc[1] - arc[0])
    obs.occ = np.zeros((OCC_BLOCKS, obs.nbins))
    obs.occ[:10] = np.where(inside, 0.8, 0.05)  # (ten blocks with samples, the rest none)
    obs.n_occ = 10
    shoulder, toe, _ = obs.shape()
    np.testing.assert_allclose([shoulder, toe], expected, atol=BIN_DEG)
    shapes = obs.block_shapes()
    assert shapes.shape == (10, 3)
    np.testing.assert_allclose(shapes[:, :2], np.tile([shoulder, toe], (10, 1)))


@pytest.mark.parametrize("edge", [40.0, 41.3, 42.9, -17.7])
def test_the_shoulder_is_interpolated_between_bins_not_quantised(edge):
    """An occupancy that falls linearly from 0.8 to 0 over 6° about the true edge: the
    half-occupancy crossing is found to a small fraction of the 2° bins (the bin edge
    it replaced was off by up to a whole bin)."""
    from millsim.mill.observers import BIN_DEG, charge_edges

    ang = (np.arange(int(360 / BIN_DEG)) + 0.5) * BIN_DEG
    rel = (ang - edge + 180.0) % 360.0 - 180.0  # (degrees past the shoulder, signed)
    occ = np.clip(0.4 - 0.4 * rel / 3.0, 0.0, 0.8) * (((ang - 180.0) % 360.0) < 250.0)
    shoulder, _, _ = charge_edges(occ)
    assert abs(shoulder - edge) < 0.05 * BIN_DEG
