"""Simulation: drives the compiled time loop over a few records, and changes the
particle set between two steps.

    sim = Simulation(Scenario.from_toml("examples/two_balls.toml"))  # two free balls
    sim.advance(1000)
    summary = millsim.run(sim, out="results/two_balls")  # (``runner``: output, summary)

The data are records: ``model`` and ``state`` (``scene``), the contact ``lists``, the
resolved ``settings`` (``setup.RunSettings``), the force loop's ``outputs`` and the
run's ``books`` (``records.Outputs``, ``records.Accumulators``); a checkpoint writes
them by their fields (``io.checkpoint``).  ``advance(nsteps)`` runs the loop,
``sample()`` asks the observers, ``advance_recorded`` lets the loop keep samples and
frames for a run's output.  The layers above join through ``engine.plugins``.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from typing import Any

import numpy as np

from millsim.config import compile_lock
from millsim.contact.cells import wall_segment_grid
from millsim.contact.forces import model_codes
from millsim.engine import integrators as integ
from millsim.engine import plugins
from millsim.engine.api import Observer, Trigger
from millsim.engine.events import ContactEndFilter
from millsim.engine.failures import failure_message
from millsim.engine.kernel_args import (
    Scratch,
    mill_params,
    rebuild_record,
    row_args,
    run_record,
    samples_due,
    set_accelerations,
    values_of_rows,
)
from millsim.engine.observers import (
    ContactObserver,
    EnergyObserver,
    elastic_energy_of,
    energies,
    first_row,
    warm_kernels,
)
from millsim.engine.particle_set import kept_rows, new_particles, order_is_poor, touched_by_removal
from millsim.engine.records import Samples
from millsim.engine.sampling import row_width, sample_row
from millsim.engine.scene import ContactLists, Listing, State, build, new_books, new_outputs
from millsim.engine.setup import RunSettings, configure
from millsim.engine.store import ended_by_removal, map_of, row_order
from millsim.errors import SimulationError
from millsim.scenario import Scenario

POOR_ORDER = 0.05  # (of N: the median index distance of the pairs that sorts at the start)


class Simulation:
    """A run of one scenario: the model, the state, the contact lists, the time loop,
    the observers and the plug-ins (``engine.plugins``) the scenario needs."""

    def __init__(
        self,
        scenario: Scenario,
        observers: list[Observer] | None = None,
        default_observers: bool = True,
    ):
        """``observers`` are sampled after the default ones (energies, contacts and those
        of the plug-ins: with a mill, the mill's measurements), which
        ``default_observers=False`` leaves out."""
        self.scenario = scn = scenario.validate()
        used = plugins.for_scenario(scn)
        # (a plug-in's scene may run a simulation of its own, which takes the lock itself)
        additions = {p.name: p.scene(scn) for p in used}
        # the set-up calls compiled functions: under the lock, as the start
        with compile_lock():
            self.model, self.state = build(scn, list(additions.values()))
            names = [f"walls[{k}]" for k in range(len(scn.walls))]
            names += [name for a in additions.values() for name in a.wall_names]
            enclosing = [names.index(a.wall_names[-1]) for a in additions.values() if a.enclosing]
            added = sum(len(a.particles.radius) for a in additions.values() if a.particles)
            self.settings: RunSettings = configure(
                scn, self.model, self.state, names, added, enclosing[-1] if enclosing else None
            )
            self._set_up()
        self.observers: list[Observer] = (
            [EnergyObserver(), ContactObserver()] if default_observers else []
        )
        self.row_observer: Any = None  # (whose occupancy the compiled sampling keeps)
        self.plugins: dict[str, Any] = {}
        for p in used:
            self.plugins[p.name] = p.attach(self, additions[p.name], default_observers)
        self.observers.extend(observers or [])

    def _set_up(self) -> None:
        """The lists, the loop's records and the bookkeeping of a new run."""
        m, n = self.model, len(self.state.radius)
        # start small (a dense 2D bed lists ~3 pairs per particle); overflow grows them
        self.lists = ContactLists.empty(n, 4 * n + 16, n // 4 + 16)
        self.listing = Listing(
            self.state.x.copy(), np.zeros(len(m.wall_w)), np.zeros_like(m.seg_local)
        )
        self.outputs = new_outputs(n, len(m.wall_w), len(m.seg_local))
        self.books = new_books(len(m.wall_w), len(m.seg_local), integ.N_STATS)
        self._make_wall_grid()
        # mechanical energy (kinetic, gravitational, elastic) that changes of the set took
        # out, less what they put in [J] (breakage: the parent's contacts, spin energy,
        # fines, the growth of daughters); the mill's energy balance counts it as dissipated
        self.removed_energy = 0.0
        self.event_time_s = 0.0  # wall time spent handling the loop's events [s]
        self.track_contacts = False  # book every ended contact's energy (State.damage)
        # who receives ended contacts (``on_contact_end``), what wakes at a step
        # (``add_trigger``, ``schedule``)
        self._contact_end: list[tuple[Callable[[Simulation, dict], None], ContactEndFilter]] = []
        self._triggers: list[Trigger] = []
        self._scheduled: list[tuple[int, Callable[[Simulation], None]]] = []
        self._scratch = Scratch()
        self._samp: Samples | None = None  # the time loop's samples (``advance_recorded``)
        self._frame_sink: Callable[..., None] | None = None  # and where its frames go
        self._started = False

    # ------------------------------------------------------------ read-outs
    @property
    def dt(self) -> float:
        """Time step [s]."""
        return self.settings.dt

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self.state.step * self.settings.dt

    @property
    def n_particles(self) -> int:
        return len(self.state.radius)

    def force_args(self, x, v, w, dx, dth, pstat=None, pk=None) -> tuple:
        """The records (P, L, M, O) of ``forces.evaluate_forces`` (``engine.records``) for
        a state (x, v, ω) and the displacement (dx, dθ) since the committed one, with this
        simulation's lists, model and outputs (``pstat`` defaults to the outputs' own).
        L carries the lists' pair constants ``pk``: made anew by the call (a pass over
        the listed pairs: for one-off evaluations) unless given (the time loop's, kept
        with the lists and made at its rebuilds)."""
        c = self.lists
        pk = self._scratch.pair_constants(self, c) if pk is None else pk
        out = self.outputs if pstat is None else self.outputs._replace(pstat=pstat)
        return (
            self.state.particles(x, v, w, dx, dth),
            c.record(pk, self._scratch.newk(len(c.nb_j))),
            self.model.force_model(self.listing.seg_world, self.settings.dt),
            out,
        )

    def kernel_threads(self) -> int:
        """Threads the force loop uses: the setting, or 1 below PARALLEL_MIN_PARTICLES."""
        return self._scratch.kernel_threads(self.settings.threads, self.n_particles)

    def restored(self) -> None:
        """After a checkpoint's records were put in (``io.checkpoint.restore``): the
        lists' pair constants made for the state (a checkpoint holds none), and the
        simulation started (its lists and accelerations are the checkpoint's)."""
        self.lists.pk = self._scratch.pair_constants(self, self.lists)
        self._started = True

    def elastic_energy(self) -> float:
        """Normal elastic energy stored in the contacts [J]."""
        return elastic_energy_of(self)

    def wall_grid_cell(self) -> float:
        """The contact grid's cell width now, 2 r_max + skin [m]."""
        return 2.0 * float(self.state.radius.max(initial=0.0)) + self.settings.skin

    # ------------------------------------------------------------ the loop
    def _kernel(self, nsteps: int, force_build: bool = False) -> tuple[int, int]:
        """Run the compiled loop ``nsteps`` steps (with ``force_build``, only build the
        lists); returns (status, steps done)."""
        if force_build:
            s = self.state
            _, lists, model, _ = self.force_args(s.x, s.v, s.w, s.a, s.al, pk=self.lists.pk)
            status = integ.maybe_rebuild(
                self.time,
                self.dt,
                s.motion(),
                lists,
                model,
                rebuild_record(self),
                self.books.stats,
                True,
                np.zeros(integ.N_WATCH),
                self.kernel_threads(),
            )
            return status, 0
        return integ.advance_kernel(*model_codes(self.model))(run_record(self, nsteps))

    def _events_due(self) -> int:
        """The step at which the loop next stops for Python (-1: none): the first
        scheduled handler's or trigger's."""
        due = [k for k, _ in self._scheduled]
        due += [k for k in (trig.due_step() for trig in self._triggers) if k >= 0]
        return min(due, default=-1)

    def _grow(self, status: int) -> None:
        c, st = self.lists, self.books.stats
        if status == integ.OVERFLOW_PAIRS:
            c.grow(pair_cap=int(max(2 * len(c.nb_j), 1.25 * st[integ.S_PAIRS_NEEDED])))
        else:
            c.grow(wall_cap=int(max(2 * len(c.wnb_s), 1.25 * st[integ.S_WALLS_NEEDED])))

    def _build_now(self) -> None:
        """Build the lists at the state now (growing them as needed); the next sort of
        the store is due ``reorder_every`` rebuilds later."""
        while True:
            status, _ = self._kernel(0, force_build=True)
            if status in (integ.OVERFLOW_PAIRS, integ.OVERFLOW_WALLS):
                self._grow(status)
                continue
            if status != integ.OK:
                raise SimulationError(failure_message(self, status))
            break
        if self.settings.reorder_every:
            rebuilds = int(self.books.stats[integ.S_REBUILDS])
            self.listing.rebuild_stop = rebuilds + self.settings.reorder_every

    def start(self) -> None:
        """Build the lists and the initial accelerations (once; ``advance`` and
        ``sample`` start a simulation that was not)."""
        if not self._started:
            self._start()

    def _start(self) -> None:
        """Build the lists and the initial accelerations a_0 = F(x_0)/m, loading (or
        compiling) the kernels of a run under ``config.compile_lock``."""
        with compile_lock():
            self._build_now()
            set_accelerations(self, np.arange(self.n_particles))
            self._started = True
            if self.settings.reorder_every:  # a poor order is not left for 20 rebuilds
                perm = row_order(self.state.x, self.wall_grid_cell())
                if order_is_poor(self.lists, perm, self.n_particles):
                    self.reorder(perm)
            self._kernel(0)  # loads the time loop's machine code (0 steps do nothing)
            if self.observers:  # and the samples' (without the occupancy: no side effect)
                warm_kernels(self)
                self.sample_row(bins=False)

    def advance(self, nsteps: int) -> None:
        """Advance by ``nsteps`` time steps (compiled loop; grows buffers as needed)."""
        self.start()
        left = int(nsteps)
        while left > 0:
            status, done = self._kernel(left)
            self.state.step += done
            left -= done
            self._take_frames()
            if status in (integ.OVERFLOW_PAIRS, integ.OVERFLOW_WALLS):
                self._grow(status)
            elif status == integ.EVENT:
                t_event = _time.perf_counter()
                self._handle_events()
                self.event_time_s += _time.perf_counter() - t_event
                fr = self._samp.frames if self._samp is not None else None
                if fr is not None and fr.every and fr.x.shape[1] != self.n_particles:
                    self._samp = self._samp._replace(  # (for the set as it is now)
                        frames=self._scratch.frames(self.n_particles, fr.every, fr.step.shape[0])
                    )
            elif status != integ.OK:
                raise SimulationError(failure_message(self, status))

    def advance_recorded(
        self,
        nxt: int,
        start: int,
        end: int,
        ssteps: int,
        fsteps: int,
        frames: Callable[..., None] | None = None,
        columns: Callable[[dict], None] | None = None,
    ) -> dict[str, float] | None:
        """Advance to step ``nxt``, the loop keeping the series samples (every ``ssteps``
        from ``start``, and at ``end``; 0: none) and the frames (every ``fsteps``, and at
        ``end``; 0: none) due up to it: the frames go to ``frames(sim, step, x, v, w, th,
        damage)`` at each return of the loop, the samples' values (the observers'
        ``from_rows``, arrays by key) to ``columns``, in order, also when the stretch
        ends in a failure or an interrupt.  Returns the last sample's values (None if
        none was due)."""
        step = self.state.step

        def due(every: int) -> int:
            return samples_due(step, nxt, start, end, every)

        width = row_width(len(self.books.acc), len(self.model.wall_w))
        sbuf = self._scratch.series(due(ssteps), width)
        count = np.zeros(1, np.int64)
        self._samp = Samples(
            int(ssteps),
            int(start),
            int(end),
            sbuf,
            count,
            mill_params(self),
            self._scratch.frames(self.n_particles, fsteps, due(fsteps)),
        )
        self._frame_sink = frames
        last = None
        try:
            self.advance(nxt - step)
        finally:
            self._take_frames()  # (kept before an interrupt, say, between two returns)
            self._samp, self._frame_sink = None, None
            values = values_of_rows(self, sbuf[: int(count[0])])
            if values is not None:
                if columns is not None:
                    columns(values)
                last = {k: float(v[-1]) for k, v in values.items()}
        return last

    def _take_frames(self) -> None:
        """Hand the frames the loop kept to ``_frame_sink`` (before the set can change)."""
        fr = self._samp.frames if self._samp is not None else None
        if fr is not None and fr.count[0] > 0:
            k = int(fr.count[0])
            fr.count[0] = 0
            self._frame_sink(self, fr.step[:k], fr.x, fr.v, fr.w, fr.th, fr.damage)

    # ------------------------------------------------------------ events
    def schedule(self, time: float, handler: Callable[[Simulation], None]) -> int:
        """Call ``handler(sim)`` between two whole steps, after the step that reaches
        ``time`` [s] (rounded up to a step; at once if past); it may change the
        particle set (``remove_particles``, ``append_particles``).  Returns the step."""
        step = max(self.state.step + 1, math.ceil(time / self.dt - 1e-9))
        self._scheduled.append((step, handler))
        return step

    def on_contact_end(
        self, handler: Callable[[Simulation, dict], None], which: ContactEndFilter
    ) -> None:
        """Call ``handler(sim, ended)`` between two whole steps with the contacts that
        ended in the step before (``ended``: arrays ``particle``, ``id``, ``partner``
        (-1 - segment for a wall), ``partner_id``, ``energy_J`` (the particle's share of
        the compression energy), ``max_overlap_m``, ``impact_J``), at least those
        ``which`` selects (``events.ContactEndFilter``; two subscriptions to one
        material receive all its ends, and each handler filters its own)."""
        self._contact_end.append((handler, which))

    def add_trigger(self, trigger: Trigger) -> None:
        """Wake ``trigger.on_step(sim)`` between two whole steps once the step
        ``trigger.due_step()`` is reached (asked anew before every stretch; -1: not due)."""
        self._triggers.append(trigger)

    def _handle_events(self) -> None:
        """What stopped the loop: tracked contacts that ended, scheduled handlers,
        triggers, a reorder due."""
        s = self.state
        ended = self._scratch.ended_contacts(s.ids)
        if ended is not None:
            for handler, _ in list(self._contact_end):
                handler(self, ended)
        due = [h for k, h in self._scheduled if k <= s.step]
        self._scheduled = [(k, h) for k, h in self._scheduled if k > s.step]
        for handler in due:
            handler(self)
        for trig in list(self._triggers):
            if 0 <= trig.due_step() <= s.step:
                trig.on_step(self)
        if (
            self.settings.reorder_every
            and self.books.stats[integ.S_REBUILDS] >= self.listing.rebuild_stop
        ):
            self.reorder(row_order(s.x, self.wall_grid_cell()))

    # ------------------------------------------------------------ the particle set
    def remove_particles(self, mask: np.ndarray) -> np.ndarray:
        """Remove the particles where ``mask`` (N,) is true, between two steps.  Their
        contacts end: each survivor's share of the compression energy is booked to its
        ``damage`` while ``track_contacts``.  The others keep their order, contacts and
        history: removing a particle that touches nothing changes nothing else.
        Returns the old→new index map (-1: removed)."""
        mask = np.asarray(mask, bool)
        if mask.shape != (self.n_particles,):
            raise ValueError(
                f"remove_particles: a mask of {self.n_particles} entries, not {mask.shape}"
            )
        return self._change(np.flatnonzero(~mask), None)

    def append_particles(self, material: str | np.ndarray, x, radius, **kw) -> np.ndarray:
        """Add particles after the others, with new ids (returned), between two steps
        (``particle_set.new_particles``: positions ``x`` (k, 2) [m], radii [m], and
        ``v`` [m/s], ``w`` [1/s], ``damage`` [J], ``mass`` [kg], ``inertia`` [kg m²];
        ``material`` a name or (k,) names).  The lists are rebuilt and their
        accelerations are those of the forces at once."""
        densities = [mat.density for mat in self.scenario.materials]
        new = new_particles(
            self.model.material_names,
            densities,
            self.settings.bounds,
            self.state.next_id,
            material,
            x,
            radius,
            **kw,
        )
        self.state.next_id += len(new["ids"])
        self._change(np.arange(self.n_particles), new)
        return new["ids"]

    def reorder(self, perm: np.ndarray) -> np.ndarray:
        """Put the particles in the order ``perm`` (new index → old index, a permutation
        of 0..N-1), contacts and history kept, and rebuild the lists in it.  Returns the
        old→new index map."""
        perm = np.asarray(perm, np.int64)
        if sorted(perm.tolist()) != list(range(self.n_particles)):
            raise ValueError("reorder: perm must be a permutation of 0..N-1")
        self.listing.reorders += 1
        return self._change(perm, None, rebuild=True)

    def resize(self, index: np.ndarray, radius: np.ndarray) -> None:
        """Give the particles ``index`` new contact radii [m] (their mass and inertia
        stay), between two steps; the lists are rebuilt and their pair constants made
        anew."""
        index = np.asarray(index, np.int64)
        self._change(np.arange(self.n_particles), None, rebuild=True, resize=(index, radius))

    def _change(
        self, keep: np.ndarray, new: dict | None, rebuild: bool = False, resize: tuple | None = None
    ) -> np.ndarray:
        """Apply a change of the set: the old particles ``keep`` (old indices in their new
        order) first, then ``new`` (arrays of State.PER_PARTICLE).  The lists with their
        history are remapped in one compiled pass each; with ``new`` or ``rebuild`` they
        are then rebuilt.  ``resize`` (index, radius): new contact radii of those
        particles, applied first (old indices).  The particles whose contacts changed get
        the accelerations of the forces at once.  The mechanical energy the change takes
        out (or, if negative, puts in) is added to ``removed_energy``."""
        self.start()
        if self.books.stats[integ.S_DRIFTED]:  # (advance always ends on a whole step)
            raise RuntimeError("the particle set changes between two whole steps only")
        s, c, m = self.state, self.lists, self.model
        before = sum(energies(self))
        if resize is not None:
            s.radius[resize[0]] = resize[1]
        n_old = self.n_particles
        old_to_new = map_of(keep, n_old)
        n_new = len(keep) + (len(new["ids"]) if new else 0)
        touched = touched_by_removal(c, old_to_new)  # (their accelerations change)
        if self.track_contacts and len(keep) < n_old:
            ended_by_removal(
                old_to_new,
                c.nb_start,
                c.nb_j,
                c.hist,
                s.radius,
                s.mat,
                m.pair,
                m.compliance,
                s.damage,
            )
        c.remap(old_to_new, n_new)
        for name in State.PER_PARTICLE:
            old = getattr(s, name)[keep]
            setattr(s, name, np.concatenate([old, new[name]]) if new else old)
        self.outputs, self.listing.x_build = kept_rows(
            self.outputs, self.listing.x_build, keep, new
        )
        c.pk = self._scratch.pair_constants(self, c)
        if self.wall_grid_cell() > self.listing.grid_cell:
            self._make_wall_grid()
        if new or rebuild:
            self._build_now()
        q = [touched, np.arange(len(keep), n_new)]
        if resize is not None:  # the resized particles and their partners, in the new lists
            row, key = c.pairs()
            hit = np.isin(row, resize[0]) | np.isin(key, resize[0])
            q += [old_to_new[resize[0]], row[hit], key[hit]]
        q = np.unique(np.concatenate(q))
        if len(q):
            set_accelerations(self, q)
        self.removed_energy += before - sum(energies(self))
        return old_to_new

    def _make_wall_grid(self) -> None:
        m = self.model
        self.listing.grid_cell = self.wall_grid_cell()
        self.listing.wall_grid = wall_segment_grid(
            m.seg_local, m.seg_wall, len(m.wall_w), self.listing.grid_cell
        )

    # ------------------------------------------------------------ samples
    def sample(self) -> dict[str, float]:
        """All observers' values now, with ``time``: from a row of ``sample_row`` for
        those that read rows, from the state for the others."""
        self.start()
        rows = any(hasattr(o, "from_rows") for o in self.observers)
        row = self.sample_row() if rows else None
        out = {"time": self.time}
        for obs in self.observers:
            if hasattr(obs, "from_rows") and row is not None:
                out.update(first_row(obs.from_rows(row[None, :], self)))
            else:
                out.update(obs.sample(self))
        return out

    def sample_row(self, bins: bool = True) -> np.ndarray:
        """One row of ``sampling.sample_row`` for the state now.  With ``bins`` the mill
        observer's occupancy takes this sample (once per sample: ``sample`` does it)."""
        self.start()
        row = np.empty(row_width(len(self.books.acc), len(self.model.wall_w)))
        sample_row(row, self.time, *row_args(self, bins))
        return row
