"""Simulation: owns the model, the state, the integrator and the observers.

    sim = Simulation(Scenario.from_toml("examples/two_balls.toml"))  # two free balls
    sim.advance(1000)
    summary = millsim.run(sim, out="results/two_balls")  # (``runner``: output, summary)

``advance(nsteps)`` runs the compiled loop, ``sample()`` asks the observers;
``advance_recorded`` lets the loop keep samples and frames for a run's output.
"""

from __future__ import annotations

import math
import os
import time as _time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from millsim.config import PARALLEL_MIN_PARTICLES, compile_lock
from millsim.contact.cells import wall_segment_grid
from millsim.contact.forces import (
    D_OVERLAP,
    D_PAIR_I,
    D_PAIR_J,
    IMP_BINS,
    N_CACHE_PAIR,
    N_CACHE_WALL,
    N_DIAG,
    N_PAIRK,
    compute_forces,
    largest_overlap,
    model_codes,
    n_rates,
    pair_constants,
)
from millsim.contact.models import H_DMAX
from millsim.contact.walls import place_segments
from millsim.engine import integrators as integ
from millsim.engine import plugins
from millsim.engine.api import Observer, Trigger
from millsim.engine.events import ContactEndFilter, gate
from millsim.engine.observers import (
    ContactObserver,
    EnergyObserver,
    elastic_energy_of,
    energies,
    first_row,
    warm_kernels,
)
from millsim.engine.records import (
    Accumulators,
    Control,
    Events,
    ForceModel,
    Frames,
    Lists,
    MillSample,
    Motion,
    Outputs,
    Particles,
    Rebuild,
    Run,
    Samples,
)
from millsim.engine.sampling import ROW_TIME, row_width, sample_row
from millsim.engine.scene import Addition, ContactLists, State, build
from millsim.engine.start_checks import (
    check_motion,
    check_particles_in_scene,
    check_wall_speeds,
    steps_warning,
)
from millsim.engine.store import (
    N_EVENT,
    ended_by_removal,
    map_of,
    remap_pairs,
    remap_walls,
    row_order,
)
from millsim.engine.timestep import (
    HERTZ,
    choose_dt,
    deepest_impact,
    nip_contact,
    nip_overlap,
    shortest_contact,
)
from millsim.errors import ScenarioError, SimulationError
from millsim.scenario import MAX_SPEED, Scenario
from millsim.scenario.choices import NORMAL

MAX_OVERLAP_RATIO = 0.5  # an overlap beyond half the smaller radius means dt is unresolved
# A scene whose fastest impact would press an undamped Hertz overlap deeper than this
# fraction of the radius is refused before it runs (it would end on MAX_OVERLAP_RATIO).
MAX_IMPACT_OVERLAP = 0.25
NEVER = 2**62  # (a step or rebuild count no run reaches)
# simulation.reorder_every = "auto": the store is sorted by the cells of the contact grid
# every this many list rebuilds, in scenes of at least this many particles (below, one
# sort costs more than the order saves; docs/benchmarks.md)
REORDER_REBUILDS = 20
REORDER_MIN_PARTICLES = 20000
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
        self.scenario = scenario.validate()
        scn = self.scenario
        used = plugins.for_scenario(scn)
        # (a plug-in's scene may run a simulation of its own, which takes the lock itself)
        additions = {p.name: p.scene(scn) for p in used}
        # the set-up calls compiled functions: under the lock, as the start
        with compile_lock():
            self._set_up(scn, list(additions.values()), default_observers)
        self.plugins: dict[str, Any] = {}
        for p in used:
            self.plugins[p.name] = p.attach(self, additions[p.name], default_observers)
        self.observers.extend(observers or [])

    def _set_up(self, scn: Scenario, additions: list[Addition], default_observers: bool) -> None:
        """The model, state, time step, checks, buffers and default observers of ``scn``
        with the plug-ins' ``additions``."""
        self.model, self.state = build(scn, additions)
        m, s = self.model, self.state
        n = len(s.radius)
        self.integrator = scn.simulation.integrator
        # newmark: later iterations evaluate only the contacts of unconverged particles
        self.active_set = True
        self.warnings: list[str] = []
        th = scn.simulation.threads
        cores = min(numba.config.NUMBA_NUM_THREADS, os.cpu_count() or 1)
        self.threads = cores if th == "auto" else min(int(th), numba.config.NUMBA_NUM_THREADS)
        if th != "auto" and int(th) > self.threads:
            self.warnings.append(
                f"simulation.threads = {th}: this machine runs at most "
                f"{self.threads}; using {self.threads}"
            )
        self.wall_names = [f"walls[{k}]" for k in range(len(scn.walls))]
        self.wall_names += [name for a in additions for name in a.wall_names]
        check_wall_speeds(m, self.wall_names, MAX_SPEED)
        self.expected_speed = self._expected_speed()
        smallest: dict[int, float] = {}
        for k, r in zip(s.mat.tolist(), s.radius.tolist(), strict=True):
            smallest[k] = min(r, smallest.get(k, math.inf))
        for k, mat in enumerate(scn.materials):  # the smallest daughter a breakage can make
            if mat.breakage is not None and k in smallest:
                smallest[k] = min(smallest[k], 0.5 * mat.breakage.min_size)
        self.shortest = shortest_contact(
            scn.materials,
            smallest,
            set(m.wall_mat.tolist()),
            self.expected_speed,
            *self._normal_law(),
        )
        # a breakage's smallest daughter nipped between two of the heaviest particles
        breaks = {k: r for k, r in smallest.items() if scn.materials[k].breakage is not None}
        deep = None
        if breaks and self._normal_law()[0] == HERTZ:
            largest: dict[int, float] = {}
            for k, r in zip(s.mat.tolist(), s.radius.tolist(), strict=True):
                largest[k] = max(r, largest.get(k, 0.0))
            if self.integrator == "velocity-verlet":
                nip = nip_contact(scn.materials, breaks, largest, self.expected_speed)
                if nip.t_c < self.shortest.t_c:
                    self.shortest = nip
            deep = nip_overlap(scn.materials, breaks, largest, self.expected_speed)
        self._check_impacts(smallest)
        if deep is not None and deep.ratio > MAX_IMPACT_OVERLAP:
            self.warnings.append(
                f"at the estimated highest speed, {self.expected_speed:.3g} m/s, the "
                f"smallest daughter a breakage can make, {deep.what}, would be pressed by "
                f"{deep.ratio:.0%} of its radius (the contact laws hold to about "
                f"{MAX_IMPACT_OVERLAP:.0%}); a run that reaches 50 % stops with an "
                "unresolved overlap: stiffer materials (less softening) or a larger "
                "min_size avoid it"
            )
        self.dt = choose_dt(scn.simulation.dt, self.shortest, scn.simulation.steps_per_contact)
        r_min = float(s.radius.min()) if n else math.inf
        self.dt = check_motion(self.dt, scn.simulation.dt == "auto", self.expected_speed, r_min)
        if scn.simulation.dt != "auto" and self.dt > self.shortest.t_c / 20.0:
            self.warnings.append(
                f"simulation.dt = {self.dt:.3g} s resolves the shortest contact "
                f"({self.shortest.what}, t_c = {self.shortest.t_c:.3g} s) with only "
                f"{self.shortest.t_c / self.dt:.1f} steps; 20 are usual (restitution and "
                "contact times lose accuracy, docs/integrators.md)"
            )
        sk = scn.simulation.skin
        self.skin = (
            0.5 * float(s.radius.mean())
            if sk == "auto" and n
            else float(sk if sk != "auto" else 1e-3)
        )
        self.bounds = self._bounds()
        added = sum(len(a.particles.radius) for a in additions if a.particles is not None)
        enclosing = [self.wall_names.index(a.wall_names[-1]) for a in additions if a.enclosing]
        check_particles_in_scene(
            m, s, added, self.bounds, self.wall_names, enclosing[-1] if enclosing else None
        )
        long_run = steps_warning(scn.simulation.duration / self.dt, n, self.dt)
        if long_run:
            self.warnings.append(long_run)
        self._make_wall_grid()
        # start small (a dense 2D bed lists ~3 pairs per particle); overflow grows them
        self.lists = ContactLists.empty(n, 4 * n + 16, n // 4 + 16)
        self.seg_world = np.zeros_like(m.seg_local)
        self.force = np.zeros((n, 2))
        self.torque = np.zeros(n)
        self.wall_torque = np.zeros(len(m.wall_w))
        self.diag = np.zeros(N_DIAG)
        nw, nseg = len(m.wall_w), len(m.seg_local)
        self.rates = np.zeros(n_rates(nw))
        self.acc = np.zeros(n_rates(nw))  # time integrals of the rates since t = 0
        self.pstat = np.zeros((n, 2))  # contacts and Σ|F| [N] per particle
        self.imp_pend = np.zeros((2, IMP_BINS))
        self.imp_hist = np.zeros((2, IMP_BINS))  # collisions by impact energy since t = 0
        self.seg_rate = np.zeros(nseg)
        self.seg_imp = np.zeros(nseg)
        self.seg_wear = np.zeros((nseg, 2))  # abrasive work, impact energy per segment [J]
        self.stats = np.zeros(integ.N_STATS, np.int64)
        self.x_build = s.x.copy()
        self.phi_build = np.zeros(len(m.wall_w))
        self.observers: list[Observer] = (
            [EnergyObserver(), ContactObserver()] if default_observers else []
        )
        # an observer whose occupancy the compiled sampling keeps (``row_params``), if any
        self.row_observer: Any = None
        # mechanical energy (kinetic, gravitational, elastic) that changes of the set took
        # out, less what they put in [J] (breakage: the parent's contacts, spin energy,
        # fines, the growth of daughters); the mill's energy balance counts it as dissipated
        self.removed_energy = 0.0
        self._started = False
        self._samp: tuple | None = None  # the time loop's samples (``run``), or none
        self._samp_off: tuple | None = None
        self._sbuf: np.ndarray | None = None
        # the frames the time loop keeps (``run``), and where they go at each return
        self._frame_sink: Callable[..., None] | None = None
        self._no_occ = np.zeros((1, 1))
        self._scenario_sha = ""  # of the run's scenario.toml, kept in its checkpoints
        self._run_id = ""  # the run's identity, in provenance.json, results.h5, checkpoints
        self._bufs_key: tuple | None = None  # (``_thread_buffers``)
        self._bufs: tuple = ()
        # events (``advance``): the loop stops between two whole steps for Python
        self.track_contacts = False  # book every ended contact's energy (State.damage)
        # who receives ended contacts (``on_contact_end``) and what wakes at a step
        # (``add_trigger``)
        self._contact_end: list[tuple[Callable[[Simulation, dict], None], ContactEndFilter]] = []
        self._triggers: list[Trigger] = []
        self.event_time_s = 0.0  # wall time spent handling the loop's events [s]
        self._scheduled: list[tuple[int, Callable[[Simulation], None]]] = []
        self._ev_buf = np.zeros((0, N_EVENT))
        self._ev_count = np.zeros(1, np.int64)
        # the force loop's int64 scratch as long as the pair list (``Lists.newk``), kept
        # between calls and made anew only when the list's capacity changes
        self._newk = np.empty(0, np.int64)
        ro = scn.simulation.reorder_every
        # rebuilds between two sorts of the store by the contact grid's cells (0: never)
        self.reorder_every = (
            (REORDER_REBUILDS if n >= REORDER_MIN_PARTICLES else 0) if ro == "auto" else int(ro)
        )
        self._rebuild_stop = NEVER
        self.reorders = 0

    # ------------------------------------------------------------ helpers
    def _normal_law(self) -> tuple[int, float]:
        """The normal law's code (``scenario.choices.NORMAL``) and Hooke's stiffness [N/m]
        (0: none)."""
        c = self.scenario.contact
        return NORMAL[c.normal], float(c.normal_stiffness or 0.0)

    def _known_speeds(self) -> tuple[float, float]:
        """(fastest particle surface |v| + |ω| r, fastest wall tip |Ω| r_max) [m/s] at
        the start: the speeds the scene has for sure."""
        s, m = self.state, self.model
        particle = float(
            np.max(np.hypot(s.v[:, 0], s.v[:, 1]) + np.abs(s.w) * s.radius, initial=0.0)
        )
        return particle, float(np.max(np.abs(m.wall_w) * m.wall_rmax, initial=0.0))

    def _expected_speed(self) -> float:
        """Highest speed a contact may meet [m/s]: given, or from the scene."""
        scn, s, m = self.scenario, self.state, self.model
        particle, tip = self._known_speeds()
        if scn.simulation.max_speed != "auto":
            given = float(scn.simulation.max_speed)
            if given < tip:
                raise ScenarioError(
                    "simulation.max_speed",
                    given,
                    f"is below the walls' tip speed {tip:.3g} m/s (|Ω| times "
                    "the farthest vertex): contacts with them reach it",
                )
            return given
        v = max(0.01, particle)
        pts = [s.x] + [
            m.wall_center[k] + m.seg_local[m.seg_wall == k, :2] for k in range(len(m.wall_w))
        ]
        allp = np.concatenate([p.reshape(-1, 2) for p in pts])
        g = float(np.hypot(*m.gravity))
        if len(allp):
            height = float(np.ptp(allp, axis=0).max())
            v = max(v, math.sqrt(2.0 * g * height))
        return max(v, 2.0 * tip)

    def _check_impacts(self, smallest: dict[int, float]) -> None:
        """Refuse a scene whose fastest impact would press an undamped Hertz overlap of
        more than MAX_IMPACT_OVERLAP of the radius: at the given ``max_speed``, or at
        the speeds the scene has for sure (the particles' starting velocities and
        spins, the walls' tip speeds); at the estimate that adds the fall height, warn."""
        scn, m = self.scenario, self.model
        walls = set(m.wall_mat.tolist())
        if scn.simulation.max_speed != "auto":
            sure = float(scn.simulation.max_speed)
        else:
            particle, tip = self._known_speeds()
            sure = max(particle, 2.0 * tip)
        law = self._normal_law()
        deep = deepest_impact(scn.materials, smallest, walls, sure, *law)
        if deep.ratio > MAX_IMPACT_OVERLAP:
            raise ScenarioError(
                "simulation.max_speed",
                scn.simulation.max_speed,
                f"impacts at {sure:.3g} m/s (the particles' starting speeds and the walls' "
                f"tip speeds, or this key) would press {deep.what} by {deep.ratio:.0%} of "
                f"the smaller radius; the contact laws hold for small overlaps (at most "
                f"{MAX_IMPACT_OVERLAP:.0%} here): lower the speeds or stiffen the "
                f"{'contacts (contact.normal_stiffness)' if law[0] else 'materials'}",
            )
        deep = deepest_impact(scn.materials, smallest, walls, self.expected_speed, *law)
        if deep.ratio > MAX_IMPACT_OVERLAP:
            self.warnings.append(
                f"impacts at the estimated highest speed, {self.expected_speed:.3g} m/s (with "
                f"a fall across the whole scene), would press {deep.what} by {deep.ratio:.0%} "
                "of the smaller radius: a run that reaches it stops with an unresolved "
                "impact; stiffer materials or lower speeds avoid it"
            )

    def _bounds(self) -> np.ndarray:
        """Domain a particle may not leave: the walls' box grown by its size on every side."""
        if not len(self.model.wall_w):
            return np.array([-np.inf, np.inf, -np.inf, np.inf])
        m = self.model
        r = m.wall_rmax
        lo = (m.wall_center - r[:, None]).min(axis=0)
        hi = (m.wall_center + r[:, None]).max(axis=0)
        size = float((hi - lo).max())
        return np.array([lo[0] - size, hi[0] + size, lo[1] - size, hi[1] + size])

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self.state.step * self.dt

    @property
    def n_particles(self) -> int:
        return len(self.state.radius)

    def force_args(
        self,
        x: np.ndarray,
        v: np.ndarray,
        w: np.ndarray,
        dx: np.ndarray,
        dth: np.ndarray,
        pstat: np.ndarray | None = None,
        pk: np.ndarray | None = None,
    ) -> tuple:
        """The records (P, L, M, O) of ``forces.evaluate_forces`` (``engine.records``) for
        a state (x, v, ω) and the displacement (dx, dθ) since the committed one, with this
        simulation's lists, model and output arrays (``pstat`` defaults to the
        simulation's own).  L carries the lists' pair constants ``pk``: made anew by the
        call (a pass over the listed pairs: for one-off evaluations) unless given (the
        time loop's, kept with the lists and made at its rebuilds)."""
        s, m, c = self.state, self.model, self.lists
        if pk is None:
            pk = self._pair_constants(c)  # (made for this call: the lists may change)
        return (
            Particles(
                x=x,
                v=v,
                w=w,
                dx=dx,
                dth=dth,
                radius=s.radius,
                mass=s.mass,
                inertia=s.inertia,
                mat=s.mat,
            ),
            Lists(
                nb_start=c.nb_start,
                nb_j=c.nb_j,
                hist=c.hist,
                hist_t=c.hist_t,
                wnb_start=c.wnb_start,
                wnb_s=c.wnb_s,
                whist=c.whist,
                whist_t=c.whist_t,
                pk=pk,
                newk=self._newk_scratch(),
            ),
            ForceModel(
                pair=m.pair,
                gravity=m.gravity,
                seg_local=m.seg_local,
                seg_wall=m.seg_wall,
                seg_next=m.seg_next,
                seg_world=self.seg_world,
                wall_center=m.wall_center,
                wall_w=m.wall_w,
                wall_ramp=m.wall_ramp,
                wall_mat=m.wall_mat,
                model_n=m.model_n,
                model_t=m.model_t,
                model_r=m.model_r,
                v_reg=float(m.v_reg),
                eta_r=float(m.eta_r),
                dt=float(self.dt),
            ),
            Outputs(
                force=self.force,
                torque=self.torque,
                wall_torque=self.wall_torque,
                diag=self.diag,
                rates=self.rates,
                pstat=self.pstat if pstat is None else pstat,
                imp_pend=self.imp_pend,
                seg_rate=self.seg_rate,
                seg_imp=self.seg_imp,
            ),
        )

    def _newk_scratch(self) -> np.ndarray:
        """``Lists.newk`` for the pair list's capacity now (scratch of each evaluation)."""
        if self._newk.shape[0] != self.lists.nb_j.shape[0]:
            self._newk = np.empty(self.lists.nb_j.shape[0], np.int64)
        return self._newk

    def _kernel(self, nsteps: int, force_build: bool = False) -> tuple[int, int]:
        s, m, c = self.state, self.model, self.lists
        p, lists, model, out = self.force_args(s.x, s.v, s.w, s.a, s.al, self._pstat(), pk=c.pk)
        motion = Motion(
            x=s.x,
            v=s.v,
            a=s.a,
            b=s.b,
            th=s.th,
            w=s.w,
            al=s.al,
            bb=s.bb,
            radius=s.radius,
            mass=s.mass,
            inertia=s.inertia,
            mat=s.mat,
        )
        rebuild = self._rebuild_record()
        if force_build:
            return integ.maybe_rebuild(
                self.time,
                self.dt,
                motion,
                lists,
                model,
                rebuild,
                self.stats,
                True,
                np.zeros(integ.N_WATCH),
                self.kernel_threads(),
            ), 0
        sim = self.scenario.simulation
        return integ.advance_kernel(*model_codes(m))(
            Run(
                control=Control(
                    integrator=integ.INTEGRATORS[self.integrator],
                    nsteps=int(nsteps),
                    step0=int(s.step),
                    max_overlap=MAX_OVERLAP_RATIO,
                    rtol=float(sim.rtol),
                    atol=float(sim.atol),
                    max_iter=int(sim.max_iterations),
                    nthreads=int(self.kernel_threads()),
                    active_set=bool(self.active_set),
                ),
                motion=motion,
                lists=lists,
                model=model,
                rebuild=rebuild,
                outputs=out,
                acc=Accumulators(
                    stats=self.stats, acc=self.acc, imp_hist=self.imp_hist, seg_wear=self.seg_wear
                ),
                bufs=self._thread_buffers(),
                samples=self._samp or self._no_samples(),
                events=self._events(nsteps),
            )
        )

    def _rebuild_record(self) -> Rebuild:
        """The list check's and build's record (``records.Rebuild``) for the state now."""
        return Rebuild(
            float(self.skin),
            self.x_build,
            self.phi_build,
            self.bounds,
            self.model.wall_rmax,
            *self.wall_grid,
        )

    def _events(self, nsteps: int) -> tuple:
        """The time loop's ``ev`` tuple (``integrators.advance``) for a call of
        ``nsteps``: the next scheduled step, the rebuild count of the next reorder, and
        the contact tracking with its record buffer (one row per tracked contact that
        can end in a step)."""
        s, c = self.state, self.lists
        track = bool(self.track_contacts or self._contact_end)
        if track and self._ev_buf.shape[0] < 2 * len(c.nb_j) + len(c.wnb_s):
            self._ev_buf = np.zeros((2 * len(c.nb_j) + len(c.wnb_s), N_EVENT))
        due = [k for k, _ in self._scheduled]
        due += [k for k in (trig.due_step() for trig in self._triggers) if k >= 0]
        stop_at = min(due, default=-1)
        return Events(
            stop_at=int(stop_at),
            rebuild_stop=int(self._rebuild_stop if self.reorder_every else NEVER),
            track=track,
            compliance=self.model.compliance,
            gate=self._gate(),
            energy=s.damage,
            ev_buf=self._ev_buf,
            ev_count=self._ev_count,
        )

    def _gate(self) -> np.ndarray:
        """``engine.store.book_ended``'s gate (nm, N_GATE) of the subscriptions now
        (``events.gate``)."""
        density = [mat.density for mat in self.scenario.materials]
        return gate([f for _, f in self._contact_end], density)

    def _thread_buffers(self) -> tuple:
        """The force loop's per-thread buffers (``integrators.thread_buffers``) for the
        kernel's threads, kept between calls (the evaluations leave them zero): made
        anew, they cost a call at 10⁶ particles 20 ms of page faults and zeroing, more
        than half a two-thread step."""
        key = (
            self.kernel_threads(),
            self.n_particles,
            len(self.wall_torque),
            len(self.rates),
            self.imp_pend.shape[1],
            len(self.seg_rate),
            len(self._pstat()),
        )
        if self._bufs_key != key:
            self._bufs = integ.thread_buffers(*key)
            self._bufs_key = key
        return self._bufs

    def restore_lists(self, lists: ContactLists) -> None:
        """Take ``lists`` (unpickled from a checkpoint: without their pair constants) as
        this simulation's lists, making their pair constants."""
        lists.pk = self._pair_constants(lists)
        self.lists = lists

    def _pair_constants(self, lists: ContactLists) -> np.ndarray:
        """The pair constants (``forces.pair_constants``) of ``lists`` for this state."""
        s = self.state
        pk = np.empty((lists.nb_j.shape[0], N_PAIRK))
        pair_constants(
            lists.nb_start, lists.nb_j, s.radius, s.mass, s.inertia, int(self.model.model_r), pk
        )
        return pk

    def _pstat(self) -> np.ndarray:
        """The per-particle contact statistics, empty unless the integrator needs them."""
        return self.pstat if self.integrator == "newmark-iterative" else self.pstat[:0]

    def kernel_threads(self) -> int:
        """Threads the force loop uses: the setting, or 1 below PARALLEL_MIN_PARTICLES."""
        if self.threads <= 1 or self.n_particles < PARALLEL_MIN_PARTICLES:
            return 1
        numba.set_num_threads(self.threads)
        return self.threads

    def _grow(self, status: int) -> None:
        c = self.lists
        if status == integ.OVERFLOW_PAIRS:
            c.grow(pair_cap=int(max(2 * len(c.nb_j), 1.25 * self.stats[integ.S_PAIRS_NEEDED])))
        else:
            c.grow(wall_cap=int(max(2 * len(c.wnb_s), 1.25 * self.stats[integ.S_WALLS_NEEDED])))

    def _fail(self, status: int) -> None:
        s = self.state
        i = int(self.stats[integ.S_BAD])
        t = self.time
        if status == integ.NOT_FINITE:
            msg = (
                f"particle {s.ids[i]} has a non-finite position at t = {t:.6g} s "
                f"(dt = {self.dt:.3g} s)"
            )
        elif status == integ.ESCAPED:
            b = self.bounds
            msg = (
                f"particle {s.ids[i]} at ({s.x[i, 0]:.4g}, {s.x[i, 1]:.4g}) m left the domain "
                f"x in [{b[0]:.4g}, {b[1]:.4g}], y in [{b[2]:.4g}, {b[3]:.4g}] m around the "
                f"walls at t = {t:.6g} s"
            )
        else:  # (the force loop keeps the largest ratio, not its pair: found here)
            m, c = self.model, self.lists
            place_segments(
                t, m.seg_local, m.seg_wall, m.wall_center, m.wall_w, m.wall_ramp, self.seg_world
            )
            _, i, j = largest_overlap(
                s.x, s.radius, c.nb_start, c.nb_j, c.wnb_start, c.wnb_s, self.seg_world, m.seg_next
            )
            self.diag[D_PAIR_I], self.diag[D_PAIR_J] = i, j
            other = f"particle {s.ids[j]}" if j >= 0 else f"wall segment {-1 - j}"
            msg = (
                f"overlap of {self.diag[D_OVERLAP]:.0%} of the radius between particle "
                f"{s.ids[i]} and {other} at t = {t:.6g} s: dt = {self.dt:.3g} s cannot "
                f"resolve this impact (expected speeds up to {self.expected_speed:.3g} m/s; set "
                "simulation.max_speed higher or dt smaller)"
            )
        raise SimulationError(msg)

    def _build_now(self) -> None:
        """Build the lists at the state now (growing them as needed); the next sort of
        the store is due ``reorder_every`` rebuilds later."""
        while True:
            status, _ = self._kernel(0, force_build=True)
            if status in (integ.OVERFLOW_PAIRS, integ.OVERFLOW_WALLS):
                self._grow(status)
                continue
            if status != integ.OK:
                self._fail(status)
            break
        if self.reorder_every:
            self._rebuild_stop = int(self.stats[integ.S_REBUILDS]) + self.reorder_every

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
            self._set_accelerations(np.arange(self.n_particles))
            self._started = True
            if self.reorder_every:  # a poor order at the start is not left for 20 rebuilds
                perm = row_order(self.state.x, self.wall_grid_cell())
                if self._order_is_poor(perm):
                    self.reorder(perm)
            self._kernel(0)  # loads the time loop's machine code (0 steps do nothing)
            if self.observers:  # and the samples' (without the occupancy: no side effect)
                warm_kernels(self)
                self.sample_row(bins=False)

    def _order_is_poor(self, perm: np.ndarray) -> bool:
        """Whether the store's order is poor: the median index distance of the listed
        pairs above POOR_ORDER of the particle count (a store in random order has it near
        a third; one in rows of the bed, of order √N) and more than twice what it would be
        in the cell rows' order ``perm``."""
        row, key = self.lists.pairs()
        if len(row) == 0:
            return False
        new = map_of(perm, self.n_particles)
        now = float(np.median(np.abs(key - row)))
        ordered = float(np.median(np.abs(new[key] - new[row])))
        return now > POOR_ORDER * self.n_particles and now > 2.0 * max(ordered, 1.0)

    # ------------------------------------------------------------ public API
    def advance(self, nsteps: int) -> None:
        """Advance by ``nsteps`` time steps (compiled loop; grows buffers as needed)."""
        if not self._started:
            self._start()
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
                        frames=self._frame_buffer(fr.every, fr.step.shape[0])
                    )
            elif status != integ.OK:
                self._fail(status)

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
        count = int(self._ev_count[0])
        if count:
            rows = self._ev_buf[:count].copy()
            self._ev_count[0] = 0
            i = rows[:, 0].astype(np.int64)
            partner = rows[:, 1].astype(np.int64)
            ended = {
                "particle": i,
                "id": s.ids[i],
                "partner": partner,
                "partner_id": np.where(partner >= 0, s.ids[np.maximum(partner, 0)], -1),
                "energy_J": rows[:, 2],
                "max_overlap_m": rows[:, 3],
                "impact_J": rows[:, 4],
            }
            for handler, _ in list(self._contact_end):
                handler(self, ended)
        due = [h for k, h in self._scheduled if k <= s.step]
        self._scheduled = [(k, h) for k, h in self._scheduled if k > s.step]
        for handler in due:
            handler(self)
        for trig in list(self._triggers):
            if 0 <= trig.due_step() <= s.step:
                trig.on_step(self)
        if self.reorder_every and self.stats[integ.S_REBUILDS] >= self._rebuild_stop:
            self.reorder(row_order(s.x, self.wall_grid_cell()))

    # ------------------------------------------------------------ the particle set
    def wall_grid_cell(self) -> float:
        """The contact grid's cell width now, 2 r_max + skin [m]."""
        return 2.0 * float(self.state.radius.max(initial=0.0)) + self.skin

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

    def append_particles(
        self,
        material: str | np.ndarray,
        x: np.ndarray,
        radius: np.ndarray,
        v: np.ndarray | None = None,
        w: np.ndarray | None = None,
        damage: np.ndarray | None = None,
        mass: np.ndarray | None = None,
        inertia: np.ndarray | None = None,
    ) -> np.ndarray:
        """Add particles (positions ``x`` (k, 2) [m], radii (k,) [m], velocities [m/s],
        spins [1/s], damage [J]; ``material`` a name or (k,) names) after the others,
        with new ids (returned), between two steps.  The lists are rebuilt and their
        accelerations are those of the forces at once.  ``mass`` [kg] and ``inertia``
        [kg m²] default to the material's sphere, m = 4/3 π ρ r³, I = 2/5 m r² (a
        daughter growing to its size takes its own from the start)."""
        x = np.asarray(x, float).reshape(-1, 2)
        k = len(x)
        radius = np.broadcast_to(np.asarray(radius, float), (k,)).copy()
        names = self.model.material_names
        mats = np.broadcast_to(np.asarray(material), (k,))
        for name in set(mats.tolist()):
            if name not in names:
                raise ValueError(
                    f"append_particles: material {name!r} is not one of {', '.join(names)}"
                )
        mat = np.asarray([names.index(m) for m in mats.tolist()], np.int64)
        b = self.bounds
        bad = ~(
            (radius > 0)
            & np.isfinite(radius)
            & (b[0] <= x[:, 0])
            & (x[:, 0] <= b[1])
            & (b[2] <= x[:, 1])
            & (x[:, 1] <= b[3])
        )
        if bad.any():
            q = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"append_particles: particle {q} (x = {x[q].tolist()} m, "
                f"radius {radius[q]} m) needs a radius > 0 and a place inside "
                f"the domain {b.tolist()}"
            )
        rho = np.asarray([self.scenario.materials[q].density for q in mat], float)
        mass = (
            4.0 / 3.0 * math.pi * rho * radius**3
            if mass is None
            else np.broadcast_to(np.asarray(mass, float), (k,)).copy()
        )
        inertia = (
            0.4 * mass * radius**2
            if inertia is None
            else np.broadcast_to(np.asarray(inertia, float), (k,)).copy()
        )
        zeros2 = np.zeros((k, 2))
        ids = np.arange(self.state.next_id, self.state.next_id + k, dtype=np.int64)
        new = {
            "ids": ids,
            "x": x,
            "v": zeros2 if v is None else np.asarray(v, float).reshape(k, 2),
            "a": zeros2,
            "b": zeros2,
            "th": np.zeros(k),
            "w": np.zeros(k) if w is None else np.broadcast_to(np.asarray(w, float), (k,)),
            "al": np.zeros(k),
            "bb": np.zeros(k),
            "radius": radius,
            "mass": mass,
            "inertia": inertia,
            "mat": mat,
            "damage": np.zeros(k)
            if damage is None
            else np.broadcast_to(np.asarray(damage, float), (k,)),
            "strength": np.zeros(k),
        }
        self.state.next_id += k
        self._change(np.arange(self.n_particles), new)
        return ids

    def reorder(self, perm: np.ndarray) -> np.ndarray:
        """Put the particles in the order ``perm`` (new index → old index, a permutation
        of 0..N-1), contacts and history kept, and rebuild the lists in it.  Returns the
        old→new index map."""
        perm = np.asarray(perm, np.int64)
        if sorted(perm.tolist()) != list(range(self.n_particles)):
            raise ValueError("reorder: perm must be a permutation of 0..N-1")
        self.reorders += 1
        return self._change(perm, None, rebuild=True)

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
        if not self._started:
            self._start()
        if self.stats[integ.S_DRIFTED]:  # (advance always ends on a whole step)
            raise RuntimeError("the particle set changes between two whole steps only")
        s, c, m = self.state, self.lists, self.model
        before = sum(energies(self))
        if resize is not None:
            s.radius[resize[0]] = resize[1]
        n_old = self.n_particles
        old_to_new = map_of(keep, n_old)
        n_new = len(keep) + (len(new["ids"]) if new else 0)
        # survivors in contact with a removed particle: their accelerations change
        row, key = c.pairs()
        gone = old_to_new < 0
        cut = (c.hist[: len(key), H_DMAX] > 0) & (gone[row] != gone[key])
        touched = old_to_new[np.where(gone[row[cut]], key[cut], row[cut])]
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
        start, key, hist = (
            np.zeros(n_new + 1, np.int64),
            np.zeros_like(c.nb_j),
            np.zeros_like(c.hist),
        )
        remap_pairs(old_to_new, n_new, c.nb_start, c.nb_j, c.hist, start, key, hist)
        c.nb_start, c.nb_j, c.hist, c.hist_t = start, key, hist, hist.copy()
        start, seg, hist = (
            np.zeros(n_new + 1, np.int64),
            np.zeros_like(c.wnb_s),
            np.zeros_like(c.whist),
        )
        remap_walls(old_to_new, n_new, c.wnb_start, c.wnb_s, c.whist, start, seg, hist)
        c.wnb_start, c.wnb_s, c.whist, c.whist_t = start, seg, hist, hist.copy()
        for name in State.PER_PARTICLE:
            old = getattr(s, name)[keep]
            setattr(s, name, np.concatenate([old, new[name]]) if new else old)
        for name in ("force", "torque", "pstat", "x_build"):
            old = getattr(self, name)[keep]
            if new:
                extra = (
                    new["x"] if name == "x_build" else np.zeros((len(new["ids"]),) + old.shape[1:])
                )
                old = np.concatenate([old, extra])
            setattr(self, name, old)
        c.pk = self._pair_constants(c)
        if self.wall_grid_cell() > self._grid_cell:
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
            self._set_accelerations(q)
        self.removed_energy += before - sum(energies(self))
        return old_to_new

    def resize(self, index: np.ndarray, radius: np.ndarray) -> None:
        """Give the particles ``index`` new contact radii [m] (their mass and inertia
        stay), between two steps; the lists are rebuilt and their pair constants made
        anew."""
        self._change(
            np.arange(self.n_particles),
            None,
            rebuild=True,
            resize=(np.asarray(index, np.int64), radius),
        )

    def _set_accelerations(self, q: np.ndarray) -> None:
        """a = F/m, α = T/I for the particles ``q`` from the forces at the state now."""
        s = self.state
        zeros2, zeros1 = np.zeros_like(s.x), np.zeros_like(s.w)
        compute_forces(
            self.time,
            self.time,
            *self.force_args(s.x, s.v, s.w, zeros2, zeros1, self.pstat[:0]),
            np.ones(self.n_particles, np.bool_),
            False,
            np.empty((0, N_CACHE_PAIR)),
            np.empty((0, N_CACHE_WALL)),
        )
        s.a[q] = self.force[q] / s.mass[q, None]
        s.al[q] = self.torque[q] / s.inertia[q]

    def _make_wall_grid(self) -> None:
        m = self.model
        self._grid_cell = self.wall_grid_cell()
        self.wall_grid = wall_segment_grid(m.seg_local, m.seg_wall, len(m.wall_w), self._grid_cell)

    def elastic_energy(self) -> float:
        """Normal elastic energy stored in the contacts [J]."""
        return elastic_energy_of(self)

    def sample(self) -> dict[str, float]:
        """All observers' values now, with ``time``."""
        if not self._started:
            self._start()
        return self._values(self.sample_row() if self._row_observers() else None)

    def _values(self, row: np.ndarray | None) -> dict[str, float]:
        """The observers' values of a sample now: from ``row`` (``sampling.sample_row``)
        for those that read rows, from the state for the others."""
        out = {"time": self.time}
        for obs in self.observers:
            if hasattr(obs, "from_rows") and row is not None:
                out.update(first_row(obs.from_rows(row[None, :], self)))
            else:
                out.update(obs.sample(self))
        return out

    def _row_observers(self) -> bool:
        return any(hasattr(o, "from_rows") for o in self.observers)

    def _mill_params(self, bins: bool = True) -> tuple:
        """``sample_row``'s ``mill`` tuple: that of ``row_observer`` (the mill's), or one
        that does nothing (of the same types, so that the loop is compiled once)."""
        if self.row_observer is not None:
            p = self.row_observer.row_params()
            return p if bins else p._replace(t_avg=math.inf)
        return MillSample(False, 0.0, 0.0, 0.0, math.inf, 0.0, 0.0, 1.0, self._no_occ, 0.0)

    def _row_args(self, bins: bool = True) -> tuple:
        """``sampling.sample_row``'s records for the state now: (S, L, M, R, O, acc,
        imp_hist, mill)."""
        s, c = self.state, self.lists
        _, lists, model, out = self.force_args(s.x, s.v, s.w, s.a, s.al, self.pstat[:0], pk=c.pk)
        motion = Motion(
            x=s.x,
            v=s.v,
            a=s.a,
            b=s.b,
            th=s.th,
            w=s.w,
            al=s.al,
            bb=s.bb,
            radius=s.radius,
            mass=s.mass,
            inertia=s.inertia,
            mat=s.mat,
        )
        return (
            motion,
            lists,
            model,
            self._rebuild_record(),
            out,
            self.acc,
            self.imp_hist,
            self._mill_params(bins),
        )

    def sample_row(self, bins: bool = True) -> np.ndarray:
        """One row of ``sampling.sample_row`` for the state now.  With ``bins`` the mill
        observer's occupancy takes this sample (once per sample: ``sample`` does it)."""
        if not self._started:
            self._start()
        row = np.empty(row_width(len(self.acc), len(self.model.wall_w)))
        sample_row(row, self.time, *self._row_args(bins))
        return row

    def _no_samples(self) -> tuple:
        """The time loop's ``samp`` when it takes no samples."""
        if self._samp_off is None:
            self._samp_off = Samples(
                0,
                0,
                0,
                np.zeros((1, 1)),
                np.zeros(1, np.int64),
                self._mill_params(),
                self._frame_buffer(0, 0),
            )
        return self._samp_off

    def _frame_buffer(self, every: int, capacity: int) -> Frames:
        """The time loop's ``Frames`` for a frame every ``every`` steps (0: none), with
        room for ``capacity`` frames of the particle set now."""
        n = self.n_particles if every else 0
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

    def _take_frames(self) -> None:
        """Hand the frames the loop kept to ``_frame_sink`` (before the set can change)."""
        fr = self._samp.frames if self._samp is not None else None
        if fr is not None and fr.count[0] > 0:
            k = int(fr.count[0])
            fr.count[0] = 0
            self._frame_sink(self, fr.step[:k], fr.x, fr.v, fr.w, fr.th, fr.damage)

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

        def due(every: int) -> int:  # after the steps step+1 .. nxt, the end's included
            if not every:
                return 0
            end_extra = nxt == end and (end - start) % every != 0
            return (nxt - start) // every - (step - start) // every + int(end_extra)

        if self._sbuf is None or self._sbuf.shape[0] < due(ssteps):
            self._sbuf = np.empty((due(ssteps), row_width(len(self.acc), len(self.model.wall_w))))
        count = np.zeros(1, np.int64)
        self._samp = Samples(
            int(ssteps),
            int(start),
            int(end),
            self._sbuf,
            count,
            self._mill_params(),
            self._frame_buffer(fsteps, due(fsteps)),
        )
        self._frame_sink = frames
        last = None
        try:
            self.advance(nxt - step)
        finally:
            self._take_frames()  # (kept before an interrupt, say, between two returns)
            self._samp, self._frame_sink = None, None
            rows = self._sbuf[: int(count[0])]
            if len(rows):
                values = {"time": rows[:, ROW_TIME].copy()}
                for obs in self.observers:
                    values.update(obs.from_rows(rows, self))
                if columns is not None:
                    columns(values)
                last = {k: float(v[-1]) for k, v in values.items()}
        return last

    def iteration_stats(self) -> dict[str, float]:
        steps = max(self.state.step, 1)
        st = self.stats
        return {
            "mean_iterations": float(st[integ.S_EVALS]) / steps,
            "max_iterations": int(st[integ.S_MAX_EVALS]),
            "unconverged_steps": int(st[integ.S_UNCONVERGED]),
            "rebuilds": int(st[integ.S_REBUILDS]),
        }
