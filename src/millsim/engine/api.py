"""What observers and plug-ins see of a running simulation: the ``Engine`` protocol
(``engine.simulation.Simulation`` is its implementation) and the ``Observer`` protocol.

A plug-in reads the state, the model and the books through these members and changes
the run only through the methods named here (the particle set, subscriptions and
triggers); it never reaches into the engine's other attributes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    from millsim.engine.events import ContactEndFilter
    from millsim.engine.records import Accumulators, Outputs
    from millsim.engine.scene import ContactLists, Listing, Model, State
    from millsim.engine.setup import RunSettings
    from millsim.scenario import Scenario


class Observer(Protocol):
    """Anything with ``sample(sim) -> dict[str, float]``.  An observer that also has
    ``from_rows(rows, sim) -> dict[str, np.ndarray]`` reads rows of
    ``sampling.sample_row`` instead: a run whose observers all do takes its samples
    inside the compiled loop.  One with ``summary(sim, status) -> dict`` adds its keys
    to the run's summary (``runner.summary``)."""

    def sample(self, sim: Engine) -> dict[str, float]: ...


class Trigger(Protocol):
    """Wakes between two whole steps: ``on_step(sim)`` once ``due_step()`` is reached."""

    def due_step(self) -> int:
        """The step after which it is due (-1: none)."""
        ...

    def on_step(self, sim: Engine) -> None: ...


class Engine(Protocol):
    """The simulation as its observers and plug-ins see it (SI units)."""

    scenario: Scenario  # validated
    model: Model  # what does not change in the run
    state: State  # what does
    lists: ContactLists  # the contact lists with their history
    observers: list[Observer]
    plugins: dict[str, Any]  # the plug-ins' handles by name (``engine.plugins``)
    row_observer: Any  # the observer whose occupancy the compiled sampling keeps
    settings: RunSettings  # dt, integrator, threads, skin, speeds, warnings ...
    outputs: Outputs  # the force loop's outputs of its last evaluation
    books: Accumulators  # what the loop adds up since t = 0 (stats, acc, imp_hist, seg_wear)
    listing: Listing  # the lists' build state; seg_world: the walls where last placed [m]
    track_contacts: bool  # every ended contact's energy booked to State.damage
    removed_energy: float  # [J] taken out of the mechanical energy by set changes
    event_time_s: float  # [s] of wall time spent on the loop's events

    @property
    def dt(self) -> float: ...

    @property
    def time(self) -> float: ...

    @property
    def n_particles(self) -> int: ...

    def start(self) -> None: ...

    def restored(self) -> None: ...

    def advance(self, nsteps: int) -> None: ...

    def sample(self) -> dict[str, float]: ...

    def sample_row(self, bins: bool = True) -> np.ndarray: ...

    def elastic_energy(self) -> float: ...

    def remove_particles(self, mask: np.ndarray) -> np.ndarray: ...

    def append_particles(self, material: Any, x: np.ndarray, radius: np.ndarray, **kw) -> Any: ...

    def resize(self, index: np.ndarray, radius: np.ndarray) -> None: ...

    def on_contact_end(
        self, handler: Callable[[Any, dict], None], which: ContactEndFilter
    ) -> None: ...

    def add_trigger(self, trigger: Trigger) -> None: ...

    def schedule(self, time: float, handler: Callable[[Any], None]) -> int: ...

    def force_args(
        self, x: np.ndarray, v: np.ndarray, w: np.ndarray, *a: Any, **kw: Any
    ) -> tuple: ...
