"""The plug-in API as a user of it sees it (docs/adding_a_model.md, "Adding a plug-in"):
a plug-in of one's own adds a wall and an observer and gets its handle back; a
feature whose plug-in is not registered is refused by name."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import box, scenario, steel

from millsim import Particle, Simulation
from millsim.engine import plugins
from millsim.engine.scene import Addition
from millsim.scenario import Wall


class Counter:
    """An observer that counts its samples (plain data: a checkpoint can hold it)."""

    def __init__(self):
        self.samples = 0

    def sample(self, sim):
        self.samples += 1
        return {"counter_samples": float(self.samples)}

    def summary(self, sim, status):
        return {"counter_samples": self.samples}


class Shelf:
    """Adds a square shelf inside the box and a counting observer."""

    name = "shelf"

    def wants(self, scn):
        return True

    def scene(self, scn):
        shelf = Wall("steel", [(-0.02, -0.14), (0.02, -0.14), (0.02, -0.1), (-0.02, -0.1)])
        return Addition(walls=[shelf], wall_names=["the shelf"], data="shelf data")

    def attach(self, sim, addition, default_observers):
        obs = Counter()
        sim.observers.append(obs)
        return {"data": addition.data, "observer": obs}


@pytest.fixture
def shelf_registered():
    plugins.register(Shelf())
    try:
        yield
    finally:
        plugins.PLUGINS.pop("shelf", None)


def test_a_plugin_of_ones_own_adds_a_wall_and_an_observer(shelf_registered, tmp_path):
    from millsim.runner import run_simulation

    scn = scenario(
        [steel(), steel("wall")], [Particle("steel", 0.01, (0.0, -0.05))], [box(half=0.16)]
    )
    scn.simulation.duration = 0.3
    scn.simulation.gravity = (0.0, -9.81)
    sim = Simulation(scn)
    assert len(sim.model.wall_w) == 2 and sim.settings.wall_names[-1] == "the shelf"
    handle = sim.plugins["shelf"]
    assert handle["data"] == "shelf data" and handle["observer"] in sim.observers
    summary = run_simulation(sim, out=tmp_path / "run")
    assert summary["counter_samples"] == handle["observer"].samples > 1
    # the ball fell 4 cm onto the shelf (its top at y = -0.1 m) and stays on it, above
    # the floor at -0.16 m
    y = sim.state.x[0, 1]
    assert -0.1 < y < -0.08 and abs(sim.state.x[0, 0]) < 0.02


def test_a_feature_without_its_plugin_is_refused_by_name():
    saved = dict(plugins.PLUGINS)
    plugins.PLUGINS.pop("mill")
    try:
        from millsim import Charge, MillSpec, Scenario

        scn = Scenario(
            materials=[steel()],
            mill=MillSpec(diameter=0.3, material="steel", speed_fraction=0.7),
            charge=[Charge("steel", fill_fraction=0.2, diameters=[0.02])],
        )
        with pytest.raises(RuntimeError, match="mill needs the layers above the engine"):
            Simulation(scn)
    finally:  # (in their order: the observers' order follows it)
        plugins.PLUGINS.clear()
        plugins.PLUGINS.update(saved)


def test_the_registered_plugins_follow_the_scenario():
    """A box asks for no plug-in; a breakable material asks for breakage only."""
    import dataclasses

    from millsim.scenario.breakage import Breakage

    plain = scenario(
        [steel(), steel("wall")], [Particle("steel", 0.01, (0.0, 0.0))], [box(half=0.16)]
    )
    assert plugins.needed(plain) == [] and [p.name for p in plugins.for_scenario(plain)] == []
    ore = dataclasses.replace(steel("ore"), breakage=Breakage(min_energy=1.0, selection=1.0))
    breaks = scenario([ore, steel("wall")], [Particle("ore", 0.01, (0.0, 0.0))], [box(half=0.16)])
    assert plugins.needed(breaks) == ["breakage"]
    sim = Simulation(breaks)
    assert set(sim.plugins) == {"breakage"} and np.all(sim.state.strength == 0)
