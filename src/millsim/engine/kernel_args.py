"""The compiled loop's records made from a simulation's records (``records.Run`` and
``sampling.sample_row``'s arguments), and the scratch buffers kept between its calls.

The kernels see named records of arrays only (``engine.records``); what they write
into is kept here between calls, so that a call allocates nothing of the size of the
scene unless the scene changed.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Protocol

import numba
import numpy as np

from millsim.config import PARALLEL_MIN_PARTICLES
from millsim.contact.forces import (
    N_CACHE_PAIR,
    N_CACHE_WALL,
    N_PAIRK,
    compute_forces,
    pair_constants,
)
from millsim.engine import integrators as integ
from millsim.engine.events import gate
from millsim.engine.records import Control, Events, Frames, MillSample, Rebuild, Run, Samples
from millsim.engine.sampling import ROW_TIME
from millsim.engine.scene import NEVER
from millsim.engine.store import N_EVENT

if TYPE_CHECKING:
    from millsim.engine.records import Accumulators, Outputs
    from millsim.engine.scene import ContactLists, Listing, Model, State
    from millsim.engine.setup import RunSettings
    from millsim.scenario import Scenario

MAX_OVERLAP_RATIO = 0.5  # an overlap beyond half the smaller radius means dt is unresolved


class Simulation(Protocol):
    """What these records are made of (``simulation.Simulation``, which imports this
    module: its loop's own members included)."""

    scenario: Scenario
    model: Model
    state: State
    lists: ContactLists
    settings: RunSettings
    outputs: Outputs
    books: Accumulators
    track_contacts: bool
    n_particles: int
    _scratch: Scratch
    _contact_end: list
    _samp: Samples | None
    listing: Listing
    row_observer: Any
    observers: list
    time: float

    def force_args(
        self, x: Any, v: Any, w: Any, dx: Any, dth: Any, *a: Any, **kw: Any
    ) -> tuple: ...

    def kernel_threads(self) -> int: ...

    def _events_due(self) -> int: ...


class Scratch:
    """The loop's buffers that outlive a call: the pair list's int64 scratch, the
    per-thread force buffers, the ended-contact records, the series rows, and the
    records of a loop that takes no samples."""

    def __init__(self) -> None:
        self._newk = np.empty(0, np.int64)
        self._bufs_key: tuple | None = None
        self._bufs: tuple = ()
        self.ev_buf = np.zeros((0, N_EVENT))
        self.ev_count = np.zeros(1, np.int64)
        self._sbuf = np.empty((0, 0))
        self._no_samples: Samples | None = None
        self._no_occ = np.zeros((1, 1))

    def newk(self, capacity: int) -> np.ndarray:
        """``Lists.newk`` for a pair list of ``capacity`` (made anew only when it changes)."""
        if self._newk.shape[0] != capacity:
            self._newk = np.empty(capacity, np.int64)
        return self._newk

    def thread_buffers(self, key: tuple) -> tuple:
        """The force loop's per-thread buffers (``integrators.thread_buffers(*key)``),
        kept between calls (the evaluations leave them zero): made anew, they cost a call
        at 10⁶ particles 20 ms of page faults and zeroing, more than half a two-thread
        step."""
        if self._bufs_key != key:
            self._bufs = integ.thread_buffers(*key)
            self._bufs_key = key
        return self._bufs

    def series(self, rows: int, width: int) -> np.ndarray:
        """Room for ``rows`` series rows of ``width`` (grown, never shrunk)."""
        if self._sbuf.shape[0] < rows or self._sbuf.shape[1] != width:
            self._sbuf = np.empty((max(rows, self._sbuf.shape[0]), width))
        return self._sbuf

    def events(self, rows: int) -> np.ndarray:
        """The ended-contact record buffer, with room for ``rows`` rows."""
        if self.ev_buf.shape[0] < rows:
            self.ev_buf = np.zeros((rows, N_EVENT))
        return self.ev_buf

    def ended_contacts(self, ids: np.ndarray) -> dict | None:
        """The contacts the loop recorded as ended (``Simulation.on_contact_end``'s
        ``ended``), emptying the record; None if none."""
        count = int(self.ev_count[0])
        if not count:
            return None
        rows = self.ev_buf[:count].copy()
        self.ev_count[0] = 0
        i = rows[:, 0].astype(np.int64)
        partner = rows[:, 1].astype(np.int64)
        return {
            "particle": i,
            "id": ids[i],
            "partner": partner,
            "partner_id": np.where(partner >= 0, ids[np.maximum(partner, 0)], -1),
            "energy_J": rows[:, 2],
            "max_overlap_m": rows[:, 3],
            "impact_J": rows[:, 4],
        }

    @staticmethod
    def frames(n: int, every: int, capacity: int) -> Frames:
        """The time loop's ``Frames`` for a frame every ``every`` steps (0: none), with
        room for ``capacity`` frames of ``n`` particles."""
        n = n if every else 0
        return Frames(
            int(every),
            np.zeros(capacity, np.int64),
            np.empty((capacity, n, 2)),
            np.empty((capacity, n, 2)),
            np.empty((capacity, n)),
            np.empty((capacity, n)),
            np.empty((capacity, n)),
            np.zeros(1, np.int64),
        )

    def no_mill(self) -> MillSample:
        """A ``MillSample`` that samples nothing (of the types of a mill's)."""
        return MillSample(False, 0.0, 0.0, 0.0, math.inf, 0.0, 0.0, 1.0, self._no_occ, 0.0)

    def no_samples(self, sim: Simulation) -> Samples:
        """The time loop's ``samp`` when it takes no samples."""
        if self._no_samples is None:
            self._no_samples = Samples(
                0,
                0,
                0,
                np.zeros((1, 1)),
                np.zeros(1, np.int64),
                mill_params(sim),
                self.frames(0, 0, 0),
            )
        return self._no_samples

    @staticmethod
    def pair_constants(sim: Simulation, lists: ContactLists) -> np.ndarray:
        """The pair constants (``forces.pair_constants``) of ``lists`` for ``sim``'s state."""
        s = sim.state
        pk = np.empty((lists.nb_j.shape[0], N_PAIRK))
        pair_constants(
            lists.nb_start, lists.nb_j, s.radius, s.mass, s.inertia, int(sim.model.model_r), pk
        )
        return pk

    @staticmethod
    def kernel_threads(threads: int, n: int) -> int:
        """Threads the force loop uses: ``threads``, or 1 below PARALLEL_MIN_PARTICLES."""
        if threads <= 1 or n < PARALLEL_MIN_PARTICLES:
            return 1
        numba.set_num_threads(threads)
        return threads


def _events(sim: Simulation, nsteps: int) -> Events:
    """The time loop's ``Events`` for a call of ``nsteps``: the next step due to Python,
    the rebuild count of the next reorder, and the contact tracking with its record
    buffer (one row per tracked contact that can end in a step)."""
    sc, c = sim._scratch, sim.lists
    track = bool(sim.track_contacts or sim._contact_end)
    ev_buf = sc.events(2 * len(c.nb_j) + len(c.wnb_s)) if track else sc.ev_buf
    density = [mat.density for mat in sim.scenario.materials]
    return Events(
        stop_at=int(sim._events_due()),
        rebuild_stop=int(sim.listing.rebuild_stop if sim.settings.reorder_every else NEVER),
        track=track,
        compliance=sim.model.compliance,
        gate=gate([f for _, f in sim._contact_end], density),
        energy=sim.state.damage,
        ev_buf=ev_buf,
        ev_count=sc.ev_count,
    )


def run_record(sim: Simulation, nsteps: int) -> Run:
    """The time loop's ``Run`` for a call of ``nsteps`` from the state now."""
    s, st, out = sim.state, sim.settings, sim.outputs
    # (the per-particle contact statistics only for the integrator that needs them)
    pstat = out.pstat if st.integrator == "newmark-iterative" else out.pstat[:0]
    _, lists, model, outputs = sim.force_args(s.x, s.v, s.w, s.a, s.al, pstat, pk=sim.lists.pk)
    threads = sim.kernel_threads()
    scn = sim.scenario.simulation
    key = (
        threads,
        sim.n_particles,
        len(out.wall_torque),
        len(out.rates),
        out.imp_pend.shape[1],
        len(out.seg_rate),
        len(pstat),
    )
    return Run(
        control=Control(
            integrator=integ.INTEGRATORS[st.integrator],
            nsteps=int(nsteps),
            step0=int(s.step),
            max_overlap=MAX_OVERLAP_RATIO,
            rtol=float(scn.rtol),
            atol=float(scn.atol),
            max_iter=int(scn.max_iterations),
            nthreads=int(threads),
            active_set=bool(st.active_set),
        ),
        motion=s.motion(),
        lists=lists,
        model=model,
        rebuild=rebuild_record(sim),
        outputs=outputs,
        acc=sim.books,
        bufs=sim._scratch.thread_buffers(key),
        samples=sim._samp or sim._scratch.no_samples(sim),
        events=_events(sim, nsteps),
    )


def row_args(sim: Simulation, bins: bool = True) -> tuple:
    """``sampling.sample_row``'s records for the state now: (S, L, M, R, O, acc,
    imp_hist, mill)."""
    s, out = sim.state, sim.outputs
    _, lists, model, outputs = sim.force_args(
        s.x, s.v, s.w, s.a, s.al, out.pstat[:0], pk=sim.lists.pk
    )
    return (
        s.motion(),
        lists,
        model,
        rebuild_record(sim),
        outputs,
        sim.books.acc,
        sim.books.imp_hist,
        mill_params(sim, bins),
    )


def rebuild_record(sim: Simulation) -> Rebuild:
    """The list check's and build's record (``records.Rebuild``) for the state now."""
    st = sim.settings
    return Rebuild(
        float(st.skin),
        sim.listing.x_build,
        sim.listing.phi_build,
        st.bounds,
        sim.model.wall_rmax,
        *sim.listing.wall_grid,
    )


def mill_params(sim: Simulation, bins: bool = True) -> MillSample:
    """``sample_row``'s ``mill`` tuple: that of ``sim.row_observer`` (the mill's), or
    one that does nothing (of the same types, so that the loop is compiled once);
    without ``bins`` the occupancy takes no sample."""
    if sim.row_observer is not None:
        p = sim.row_observer.row_params()
        return p if bins else p._replace(t_avg=math.inf)
    return sim._scratch.no_mill()


def samples_due(step: int, nxt: int, start: int, end: int, every: int) -> int:
    """Samples (or frames) due after the steps step+1 .. nxt, one every ``every`` steps
    from ``start`` and one at ``end`` (0: none)."""
    if not every:
        return 0
    end_extra = nxt == end and (end - start) % every != 0
    return (nxt - start) // every - (step - start) // every + int(end_extra)


def values_of_rows(sim: Simulation, rows: np.ndarray) -> dict[str, np.ndarray] | None:
    """The observers' values (``from_rows``) of the series rows the loop kept, with
    their ``time``; None for no row."""
    if not len(rows):
        return None
    values = {"time": rows[:, ROW_TIME].copy()}
    for obs in sim.observers:
        values.update(obs.from_rows(rows, sim))
    return values


def set_accelerations(sim: Simulation, q: np.ndarray) -> None:
    """a = F/m, α = T/I for the particles ``q`` from the forces at the state now."""
    s, out = sim.state, sim.outputs
    zeros2, zeros1 = np.zeros_like(s.x), np.zeros_like(s.w)
    compute_forces(
        sim.time,
        sim.time,
        *sim.force_args(s.x, s.v, s.w, zeros2, zeros1, out.pstat[:0]),
        np.ones(len(s.radius), np.bool_),
        False,
        np.empty((0, N_CACHE_PAIR)),
        np.empty((0, N_CACHE_WALL)),
    )
    s.a[q] = out.force[q] / s.mass[q, None]
    s.al[q] = out.torque[q] / s.inertia[q]
