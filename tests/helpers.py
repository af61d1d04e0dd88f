"""Small scenes for the physics tests (softened stiffness where the check allows it)."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np

from millsim import Material, Particle, Scenario, Simulation, SimulationSettings, Wall
from millsim.scenario import ContactSettings
from millsim.scenario.choices import INTEGRATORS as _INTEGRATORS

# every integrator by name: the tests parametrised over them pick up a new one
INTEGRATORS = list(_INTEGRATORS)

E_SOFT = 1.0e8  # Pa: 2000x softer than steel, 4.6x longer contacts


def steel(name="steel", e=0.5, mu=0.3, mu_r=0.0, E=E_SOFT, nu=0.3, rho=7800.0) -> Material:
    return Material(
        name=name,
        density=rho,
        youngs_modulus=E,
        poisson_ratio=nu,
        restitution=e,
        sliding_friction=mu,
        rolling_friction=mu_r,
    )


def box(material="wall", half=0.2, center=(0.0, 0.0), omega=0.0) -> Wall:
    cx, cy = center
    v = [
        (cx - half, cy - half),
        (cx + half, cy - half),
        (cx + half, cy + half),
        (cx - half, cy + half),
    ]
    return Wall(material=material, vertices=v, center=center, angular_velocity=omega)


def scenario(
    materials,
    particles,
    walls=(),
    *,
    gravity=(0.0, 0.0),
    dt="auto",
    integrator="newmark-iterative",
    tangential="mindlin",
    rolling="constant",
    duration=1.0,
    normal="hertz",
    damping="auto",
    normal_stiffness=None,
    **sim,
) -> Scenario:
    return Scenario(
        materials=list(materials),
        particles=list(particles),
        walls=list(walls),
        simulation=SimulationSettings(
            duration=duration, dt=dt, integrator=integrator, gravity=gravity, **sim
        ),
        contact=ContactSettings(
            normal=normal,
            damping=damping,
            tangential=tangential,
            rolling=rolling,
            normal_stiffness=normal_stiffness,
        ),
    )


def mass(rho: float, r: float) -> float:
    return 4.0 / 3.0 * math.pi * rho * r**3


def head_on(e=1.0, v=1.0, r=0.01, dt="auto", integrator="newmark-iterative", **kw) -> Simulation:
    """Two equal spheres approaching head-on at relative speed v, no gravity."""
    gap = 1e-4
    ps = [
        Particle("steel", r, (-r - gap, 0.0), (0.5 * v, 0.0)),
        Particle("steel", r, (r + gap, 0.0), (-0.5 * v, 0.0)),
    ]
    return Simulation(scenario([steel(e=e, mu=0.0)], ps, dt=dt, integrator=integrator, **kw))


def on_wall(
    e=1.0, v=1.0, r=0.01, dt="auto", integrator="newmark-iterative", vt=0.0, mu=0.0, **kw
) -> Simulation:
    """One sphere moving towards the floor of a box at speed v (and vt along it)."""
    gap = 1e-4
    mats = [steel(e=e, mu=mu), steel("wall", e=e, mu=mu)]
    ps = [Particle("steel", r, (0.0, -0.2 + r + gap), (vt, -v))]
    return Simulation(scenario(mats, ps, [box()], dt=dt, integrator=integrator, **kw))


def overlap_pair(sim: Simulation) -> float:
    s = sim.state
    return float(s.radius[0] + s.radius[1] - np.linalg.norm(s.x[1] - s.x[0]))


def collide(sim: Simulation, gap_of, max_steps=200000):
    """Step one at a time through one contact; returns (times, overlaps) of the contact."""
    ts, ds = [sim.time], [gap_of(sim)]
    started = False
    for _ in range(max_steps):
        sim.advance(1)
        ts.append(sim.time)
        ds.append(gap_of(sim))
        if ds[-1] > 0:
            started = True
        elif started:
            return np.array(ts), np.array(ds)
    raise AssertionError("contact did not end")


def contact_duration(ts: np.ndarray, ds: np.ndarray) -> float:
    """Time between the zero crossings of the overlap, linearly interpolated."""
    k0 = int(np.argmax(ds > 0))
    k1 = len(ds) - 1
    t0 = ts[k0 - 1] + (ts[k0] - ts[k0 - 1]) * (-ds[k0 - 1]) / (ds[k0] - ds[k0 - 1])
    t1 = ts[k1 - 1] + (ts[k1] - ts[k1 - 1]) * ds[k1 - 1] / (ds[k1 - 1] - ds[k1])
    return t1 - t0


# ------------------------------------------------------------------ the command line
ONE_LINE = re.compile(r"^millsim: error: \S.* = .+: .+$")


def cli(capsys, *args) -> tuple[int, list[str]]:
    """Run ``millsim ARGS`` here; returns (exit status, non-empty stderr lines).  Never
    an internal error."""
    from millsim.cli import main

    capsys.readouterr()
    try:
        rc = main([str(a) for a in args])
    except SystemExit as exc:  # argparse
        rc = exc.code
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc != 3 and not any("internal error" in ln for ln in err), err
    return rc, err


def assert_refused(rc: int, err: list[str], key: str, *words: str) -> None:
    """A refusal: exit 2, one line ``millsim: error: KEY = VALUE: why`` with ``words``."""
    assert rc == 2, err
    assert len(err) == 1, err
    assert ONE_LINE.match(err[0]), err[0]
    assert err[0].startswith(f"millsim: error: {key} = "), err[0]
    for w in words:
        assert w in err[0], (w, err[0])


EXAMPLES = Path(__file__).parent.parent / "examples"


def box_example(duration: float = 0.02, checkpoints: bool = False) -> dict:
    """examples/box.toml (four balls in a turning square box), run briefly: four frames
    (and four checkpoints)."""
    with open(EXAMPLES / "box.toml", "rb") as fh:
        d = tomllib.load(fh)
    d["simulation"]["duration"] = duration
    d["output"]["frame_interval"] = duration / 4
    if checkpoints:
        d["output"]["checkpoint_interval"] = duration / 4
    return d


def run_dict(d: dict, base: Path, name: str = "run") -> Path:
    """Write the scenario ``d`` to ``base/<name>.toml`` and run it there with ``millsim
    run --quiet`` into ``base/<name>``; returns the run folder."""
    import tomli_w

    from millsim.cli import main

    path = base / f"{name}.toml"
    path.write_text(tomli_w.dumps(d))
    assert main(["run", str(path), "--out", str(base / name), "--quiet"]) == 0
    return base / name
