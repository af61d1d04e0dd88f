"""The engine's plug-in API: how the layers above it (the mill, breakage) join a run.

A plug-in is one object registered by name (``register``), what LAMMPS's fixes or
HOOMD's writers and triggers are to their engines.  For a scenario it ``wants``, the
engine asks it, before it builds the arrays, for what it adds to the scene
(``scene``: walls after the scenario's, particles before the scenario's), and, once
the simulation is set up, lets it ``attach``: add observers (``Simulation.observers``),
subscribe to ended contacts (``Simulation.on_contact_end``), add triggers
(``Simulation.add_trigger``).  What ``attach`` returns is the plug-in's handle in
``Simulation.plugins[name]``.  The engine imports no plug-in: the package that defines
one registers it when it is imported (``millsim`` imports them all).

Adding one: docs/adding_a_model.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

from millsim.engine.scene import Addition

if TYPE_CHECKING:
    from millsim.engine.api import Engine
    from millsim.scenario import Scenario


class Plugin(Protocol):
    """A plug-in (see the module's docstring)."""

    name: str

    def wants(self, scn: Scenario) -> bool:
        """Whether a run of ``scn`` needs this plug-in."""
        ...

    def scene(self, scn: Scenario) -> Addition:
        """What it adds to the scene of ``scn`` (before the engine builds it)."""
        ...

    def attach(self, sim: Engine, addition: Addition, default_observers: bool) -> Any:
        """Join the set-up simulation; returns its handle (``sim.plugins[name]``)."""
        ...


PLUGINS: dict[str, Plugin] = {}


def register(plugin: Plugin) -> None:
    """Add ``plugin`` to the registry (a second one of the same name replaces the first)."""
    PLUGINS[plugin.name] = plugin


def needed(scn: Scenario) -> list[str]:
    """The plug-ins the features of ``scn`` need: ``mill`` for a [mill], ``breakage`` for
    a breakable material, ``collisions`` for ``[output] record_collisions``."""
    out = ["mill"] if scn.mill is not None else []
    if any(m.breakage is not None for m in scn.materials):
        out.append("breakage")
    if scn.output.record_collisions:
        out.append("collisions")
    return out


def for_scenario(scn: Scenario) -> list[Plugin]:
    """The registered plug-ins a run of ``scn`` uses, in registration order; a feature
    whose plug-in is not registered raises RuntimeError."""
    missing = [name for name in needed(scn) if name not in PLUGINS]
    if missing:
        raise RuntimeError(
            f"a scenario with {' and '.join(missing)} needs the layers above the engine "
            "(their plug-ins register when imported): import millsim"
        )
    return [p for p in PLUGINS.values() if p.wants(scn)]
