"""Every figure with its uncertainty: seeds that give replicas, standard errors of the
time averages, sweeps that aggregate seeds, ``millsim compare`` (issue 31)."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from millsim import Scenario, Simulation
from millsim.cli import main
from millsim.runner import run_simulation
from millsim.stats import blocking_stderr, over_replicas, time_average

EXAMPLES = Path(__file__).parent.parent / "examples"
TIMINGS = {"wall_time_s", "particle_steps_per_s", "event_time_s"}


pytestmark = pytest.mark.usefixtures("millsim_cache")


def ar1(phi: float, n: int, rng) -> np.ndarray:
    e = rng.normal(size=n)
    x = np.empty(n)
    x[0] = e[0] / math.sqrt(1 - phi**2)
    for k in range(1, n):
        x[k] = phi * x[k - 1] + e[k]
    return x


# ------------------------------------------------------------------ the estimators
@pytest.mark.parametrize("phi", [0.0, 0.5, 0.9])
def test_the_standard_error_of_an_ar1_mean_is_the_analytic_one(phi):
    """AR(1), x_k = φ x_{k−1} + e_k: τ = (1 + φ)/(1 − φ) and the error of the mean of N
    is √(τ/N)/√(1 − φ²).  The median over 30 series of 4000 is within 20 % of it (the
    largest of the blocking levels is taken, so it leans high, never far low)."""
    rng = np.random.default_rng(7)
    n = 4000
    exact = math.sqrt((1 + phi) / (1 - phi) / n) / math.sqrt(1 - phi**2)
    est = [time_average(ar1(phi, n, rng)) for _ in range(30)]
    ratio = np.median([e.stderr for e in est]) / exact
    assert 0.95 < ratio < 1.2, ratio
    tau = np.median([e.tau for e in est])
    assert abs(tau / ((1 + phi) / (1 - phi)) - 1) < 0.3, tau


def test_the_error_agrees_with_flyvbjerg_petersen_blocking():
    """The slow obvious check: the pairwise blocking of Flyvbjerg & Petersen with Lee's
    criterion gives the same error on AR(1) series: the medians of 10 within 15 %, each
    within a factor 1.6 (a coarse level's upward fluctuation is sometimes taken: the
    estimate errs on the safe side)."""
    rng = np.random.default_rng(3)
    pairs = []
    for _ in range(10):
        x = ar1(0.9, 20000, rng)
        pairs.append((time_average(x).stderr, blocking_stderr(x)))
    a, b = np.array(pairs).T
    assert abs(np.median(a) / np.median(b) - 1) < 0.15, pairs
    assert np.all((a / b > 1 / 1.6) & (a / b < 1.6)), pairs


def test_a_slow_mode_under_fast_noise_is_not_missed():
    """A mill's torque: white noise (impacts) over a slow wander (the load on the
    lifters).  The exact error of the mean, √((σ_w² + σ_s² τ_s)/N), within 25 %
    (median of 10); the autocorrelation of the raw samples alone, whose window closes
    on the noise, gives far less."""
    rng = np.random.default_rng(5)
    n, phi, noise = 16000, 0.995, 10.0  # (the slow part: τ = 399 samples, variance 1)
    exact = math.sqrt((noise**2 + (1 + phi) / (1 - phi)) / n)
    ours, raw = [], []
    for _ in range(10):
        x = ar1(phi, n, rng) * math.sqrt(1 - phi**2) + noise * rng.normal(size=n)
        ours.append(time_average(x).stderr)
        from millsim.stats import integrated_time

        raw.append(float(np.std(x, ddof=1)) * math.sqrt(integrated_time(x) / n))
    assert abs(np.median(ours) / exact - 1) < 0.25, (np.median(ours), exact)
    assert np.median(raw) < 0.6 * exact


def test_the_replicas_interval_is_students():
    r = over_replicas([1.0, 2.0, 3.0, 4.0, None, math.nan])
    assert r.n == 4 and r.mean == 2.5
    assert math.isclose(r.sd, math.sqrt(5 / 3))
    assert math.isclose(r.ci95, 3.182446305284263 * math.sqrt(5 / 3) / 2, rel_tol=1e-9)
    assert math.isnan(over_replicas([2.0]).ci95) and over_replicas([]).n == 0


# ------------------------------------------------------------------ seeds and replicas
def mill_a(seed: int, duration: float = 3.0) -> Scenario:
    """Mill-A: the lab mill (0.5 m, 8 lifters, softened steel) with 150 balls of 20 mm
    at 90 % of critical."""
    with open(EXAMPLES / "lab_mill.toml", "rb") as fh:
        d = tomllib.load(fh)
    d["charge"][0] = {"material": "steel", "count": 150, "diameters": [0.02]}
    d["mill"]["speed_fraction"] = 0.9
    d["simulation"].update(duration=duration, seed=seed, threads=1)
    d["output"] = {"frame_interval": duration}
    return Scenario.from_dict(d)


@pytest.fixture(scope="module")
def replicas():
    """Mill-A over 3 s with seeds 1 to 4, and seed 1 again."""
    runs = {s: run_simulation(Simulation(mill_a(s))) for s in (1, 2, 3, 4)}
    again = run_simulation(Simulation(mill_a(1)))
    return runs, again


def test_seeds_give_different_runs_and_a_seed_the_same_run(replicas):
    runs, again = replicas
    torques = [runs[s]["torque_Nm"] for s in (1, 2, 3, 4)]
    assert len(set(torques)) == 4, torques
    assert len({runs[s]["settled_charge"] for s in runs}) == 4  # (a settled charge per seed)
    same = {k: v for k, v in runs[1].items() if k not in TIMINGS}
    assert same == {k: v for k, v in again.items() if k not in TIMINGS}


def test_the_seeds_spread_agrees_with_the_reported_errors(replicas):
    """The spread (sd) of the four seeds' torques and the standard error each run
    reports of its own within a factor of 3 (docs/mill.md has the numbers)."""
    runs, _ = replicas
    torque = np.array([runs[s]["torque_Nm"] for s in runs])
    se = np.array([runs[s]["torque_Nm_stderr"] for s in runs])
    ratio = float(np.std(torque, ddof=1) / np.sqrt(np.mean(se**2)))
    assert 1 / 3 < ratio < 3, (torque, se, ratio)
    for s, r in runs.items():
        for key in (
            "torque_Nm",
            "power_W",
            "power_W_per_m",
            "mgx_Nm",
            "shoulder_angle_deg",
            "toe_angle_deg",
            "fraction_in_flight",
            "collision_rate_particle_wall_per_s",
            "collision_rate_particle_particle_per_s",
        ):
            assert r[f"{key}_stderr"] > 0, (s, key)
        window = r["time_s"] - r["average_from_s"]
        assert (
            0 < r["collision_rate_particle_wall_per_s"] * window <= r["collisions_particle_wall"]
        )  # (the window's share of the run's)
        assert math.isclose(r["power_W_stderr"] / r["slice_length_m"], r["power_W_per_m_stderr"])
        assert any("errors are rough" in w for w in r["warnings"])  # (1.6 revolutions)
        assert "/" not in r["settled_charge"]  # (the cache's name, not a machine's path)


def test_a_charge_is_placed_inside_a_wall_around_the_mill(tmp_path):
    """A wall enclosing the whole shell is a container, not an obstacle: the charge is
    placed in the shell (it was refused, "room for 0")."""
    scn = mill_a(1, duration=0.05).to_dict()
    scn["materials"].append(dict(scn["materials"][0], name="casing"))
    h = 0.4
    scn["walls"] = [
        {
            "material": "casing",
            "vertices": [[-h, -h], [h, -h], [h, h], [-h, h]],
            "center": [0.0, 0.0],
            "angular_velocity": 0.0,
        }
    ]
    s = run_simulation(Simulation(Scenario.from_dict(scn)))
    assert s["n_particles"] == 150


# ------------------------------------------------------------------ sweeps and comparisons
def test_a_sweep_with_seeds_writes_its_stats(tmp_path):
    from test_bad_inputs import small_mill

    import millsim.sweep

    base = small_mill()
    base["simulation"]["duration"] = 0.3
    base["mill"].update(ramp_time=0.05, settle_time=0.3, average_after=0.1)
    base["charge"][0]["fill_fraction"] = 0.25
    base["output"] = {"frame_interval": 0.1}
    path = tmp_path / "sweep.toml"
    path.write_text(
        tomli_w.dumps(
            {"base": base, "seeds": [1, 2, 3], "grid": {"mill.speed_fraction": [0.5, 0.8]}}
        )
    )
    out = tmp_path / "out"
    table = millsim.sweep.run_sweep(path, out, workers=2, progress=False)
    assert len(table) == 6 and (table["status"] == "ok").all()
    stats = millsim.sweep.load_stats(out)
    assert (out / "sweep_stats.csv").is_file()
    assert len(stats) == 2 and list(stats["n_seeds"]) == [3, 3]
    for m in ("power_W", "torque_Nm", "shoulder_angle_deg"):
        assert (stats[f"{m}_ci95"] > 0).all() and (stats[f"{m}_sd"] > 0).all(), m
    fast = table[table["mill.speed_fraction"] == 0.8]
    r = over_replicas(fast["power_W"].tolist())
    row = stats[stats["mill.speed_fraction"] == 0.8].iloc[0]
    assert math.isclose(row["power_W_mean"], r.mean) and math.isclose(row["power_W_ci95"], r.ci95)


def fake_run(d: Path, **figures) -> Path:
    d.mkdir()
    (d / "summary.json").write_text(json.dumps({"status": "ok", **figures}))
    return d


def test_compare_marks_differences_beyond_the_combined_uncertainty(tmp_path, capsys):
    a = fake_run(
        tmp_path / "a",
        power_W=10.0,
        power_W_stderr=0.1,
        torque_Nm=2.0,
        torque_Nm_stderr=0.05,
        rpm=54.9,
        regime="cascading",
    )
    b = fake_run(
        tmp_path / "b",
        power_W=10.5,
        power_W_stderr=0.1,
        torque_Nm=2.05,
        torque_Nm_stderr=0.05,
        rpm=54.9,
        regime="cataracting",
    )
    from millsim.compare import compare

    rows = {r.name: r for r in compare(a, b)}
    assert set(rows) == {"power_W", "torque_Nm", "rpm"}
    assert rows["power_W"].significant is True  # 0.5 > 1.96 √2 0.1 = 0.28
    assert rows["torque_Nm"].significant is False  # 0.05 < 0.139
    assert rows["rpm"].significant is None and math.isnan(rows["rpm"].ci95)
    assert main(["compare", str(a), str(b), "--out", str(tmp_path / "c.csv")]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("power_W "))
    assert "DIFFERENT" in line and "+5.0 %" in line
    assert (tmp_path / "c.csv").read_text().count("\n") == 4
    assert main(["compare", str(a), str(tmp_path / "nowhere")]) == 2


# ------------------------------------------------------------------ the store's order
@pytest.mark.parametrize("shuffle", [False, True])
def test_a_scene_given_in_a_poor_order_is_sorted_at_the_start(shuffle):
    """A bed in random order is sorted by the cell rows when the run starts (with
    reorder_every on); one in row order is left alone."""
    from helpers import scenario, steel

    from millsim import Particle

    n_side = 24
    pts = [((k % n_side) * 0.0205, (k // n_side) * 0.0205) for k in range(n_side * n_side)]
    if shuffle:
        pts = [pts[k] for k in np.random.default_rng(0).permutation(len(pts))]
    ps = [Particle("steel", 0.01, p) for p in pts]
    sim = Simulation(scenario([steel()], ps, reorder_every=20))
    sim.advance(1)
    assert sim.listing.reorders == int(shuffle)
    if shuffle:  # (now in rows: neighbours near in memory)
        row, key = sim.lists.pairs()
        assert np.median(np.abs(key - row)) <= n_side + 1
