"""Simulation: owns the model, the state, the integrator and the observers.

    sim = Simulation(Scenario.from_toml("examples/two_balls.toml"))  # two free balls
    summary = sim.run(out="results/two_balls")

``advance(nsteps)`` runs the compiled loop; ``run`` adds output, observers and
the summary.  A failed run raises ``SimulationError`` after writing what it has.
"""

from __future__ import annotations

import math
import os
import time as _time
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np

from millsim import integrators as integ
from millsim.config import PARALLEL_MIN_PARTICLES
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
    n_rates,
    pair_constants,
)
from millsim.contact.walls import place_segments
from millsim.errors import ScenarioError, SimulationError
from millsim.io.jsonfile import UNDEFINED, strict, write_json
from millsim.io.outdir import check_free_space, check_out_dir, make_out_dir
from millsim.mill import MillRun
from millsim.observers import (
    ContactObserver,
    EnergyObserver,
    Observer,
    elastic_energy_of,
    first_row,
    warm_kernels,
)
from millsim.sampling import ROW_TIME, row_width, sample_row
from millsim.scenario import MAX_SPEED, Scenario
from millsim.scene import ContactLists, build
from millsim.start_checks import (
    check_motion,
    check_particles_in_scene,
    check_wall_speeds,
    steps_warning,
)
from millsim.timestep import choose_dt, deepest_impact, shortest_contact

MAX_OVERLAP_RATIO = 0.5  # an overlap beyond half the smaller radius means dt is unresolved
# With checkpoint_interval = "auto" a checkpoint (a pickle and an fsync, a few ms) is
# written at most once in this many seconds of wall time: a short run writes none.
CHECKPOINT_WALL_S = 60.0
# A scene whose fastest impact would press an undamped Hertz overlap deeper than this
# fraction of the radius is refused before it runs (it would end on MAX_OVERLAP_RATIO).
MAX_IMPACT_OVERLAP = 0.25


class Simulation:
    """A run of one scenario."""

    def __init__(self, scenario: Scenario, observers: list[Observer] | None = None):
        self.scenario = scenario.validate()
        scn = self.scenario
        self.mill = MillRun.from_scenario(scn) if scn.mill is not None else None
        self.model, self.state = build(scn, self.mill)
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
            self.warnings.append(f"simulation.threads = {th}: this machine runs at most "
                                 f"{self.threads}; using {self.threads}")  # fmt: skip
        self.wall_names = [f"walls[{k}]" for k in range(len(scn.walls))] + (
            ["the mill shell"] if self.mill is not None else [])  # fmt: skip
        check_wall_speeds(m, self.wall_names, MAX_SPEED)
        self.expected_speed = self._expected_speed()
        smallest: dict[int, float] = {}
        for k, r in zip(s.mat.tolist(), s.radius.tolist(), strict=True):
            smallest[k] = min(r, smallest.get(k, math.inf))
        self.shortest = shortest_contact(scn.materials, smallest, set(m.wall_mat.tolist()),
                                         self.expected_speed)  # fmt: skip
        self._check_impacts(smallest)
        self.dt = choose_dt(scn.simulation.dt, self.shortest, scn.simulation.steps_per_contact)
        r_min = float(s.radius.min()) if n else math.inf
        self.dt = check_motion(self.dt, scn.simulation.dt == "auto", self.expected_speed, r_min)
        if scn.simulation.dt != "auto" and self.dt > self.shortest.t_c / 20.0:
            self.warnings.append(
                f"simulation.dt = {self.dt:.3g} s resolves the shortest contact "
                f"({self.shortest.what}, t_c = {self.shortest.t_c:.3g} s) with only "
                f"{self.shortest.t_c / self.dt:.1f} steps; 20 are usual (restitution and "
                "contact times lose accuracy, docs/integrators.md)")  # fmt: skip
        sk = scn.simulation.skin
        self.skin = 0.5 * float(s.radius.mean()) if sk == "auto" and n else float(
            sk if sk != "auto" else 1e-3)  # fmt: skip
        self.bounds = self._bounds()
        n_charge = len(self.mill.charge.radius) if self.mill is not None else 0
        check_particles_in_scene(m, s, n_charge, self.bounds, self.wall_names,
                                 len(m.wall_w) - 1 if self.mill is not None else None)
        long_run = steps_warning(scn.simulation.duration / self.dt, n, self.dt)
        if long_run:
            self.warnings.append(long_run)
        rmax = float(s.radius.max()) if n else 0.0
        self.wall_grid = wall_segment_grid(m.seg_local, m.seg_wall, len(m.wall_w),
                                           2.0 * rmax + self.skin)  # fmt: skip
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
        self.observers: list[Observer] = observers if observers is not None else [
            EnergyObserver(), ContactObserver()]  # fmt: skip
        self.mill_observer = None
        if self.mill is not None and observers is None:
            from millsim.observers_mill import MillObserver

            self.mill_observer = MillObserver(self)
            self.observers.append(self.mill_observer)
        self._started = False
        self._samp: tuple | None = None  # the time loop's samples (``run``), or none
        self._samp_off: tuple | None = None
        self._sbuf: np.ndarray | None = None
        self._no_occ = np.zeros(1)
        self._scenario_sha = ""  # of the run's scenario.toml, kept in its checkpoints
        self._bufs_key: tuple | None = None  # (``_thread_buffers``)
        self._bufs: tuple = ()

    # ------------------------------------------------------------ helpers
    def _known_speeds(self) -> tuple[float, float]:
        """(fastest particle surface |v| + |ω| r, fastest wall tip |Ω| r_max) [m/s] at
        the start: the speeds the scene has for sure."""
        s, m = self.state, self.model
        particle = float(np.max(np.hypot(s.v[:, 0], s.v[:, 1]) + np.abs(s.w) * s.radius,
                                initial=0.0))  # fmt: skip
        return particle, float(np.max(np.abs(m.wall_w) * m.wall_rmax, initial=0.0))

    def _expected_speed(self) -> float:
        """Highest speed a contact may meet [m/s]: given, or from the scene."""
        scn, s, m = self.scenario, self.state, self.model
        particle, tip = self._known_speeds()
        if scn.simulation.max_speed != "auto":
            given = float(scn.simulation.max_speed)
            if given < tip:
                raise ScenarioError("simulation.max_speed", given,
                                    f"is below the walls' tip speed {tip:.3g} m/s (|Ω| times "
                                    "the farthest vertex): contacts with them reach it")
            return given
        v = max(0.01, particle)
        pts = [s.x] + [m.wall_center[k] + m.seg_local[m.seg_wall == k, :2] for k in
                       range(len(m.wall_w))]  # fmt: skip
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
        deep = deepest_impact(scn.materials, smallest, walls, sure)
        if deep.ratio > MAX_IMPACT_OVERLAP:
            raise ScenarioError(
                "simulation.max_speed", scn.simulation.max_speed,
                f"impacts at {sure:.3g} m/s (the particles' starting speeds and the walls' "
                f"tip speeds, or this key) would press {deep.what} by {deep.ratio:.0%} of "
                f"the smaller radius; Hertz contact holds for small overlaps (at most "
                f"{MAX_IMPACT_OVERLAP:.0%} here): lower the speeds or stiffen the materials")
        deep = deepest_impact(scn.materials, smallest, walls, self.expected_speed)
        if deep.ratio > MAX_IMPACT_OVERLAP:
            self.warnings.append(
                f"impacts at the estimated highest speed, {self.expected_speed:.3g} m/s (with "
                f"a fall across the whole scene), would press {deep.what} by {deep.ratio:.0%} "
                "of the smaller radius: a run that reaches it stops with an unresolved "
                "impact; stiffer materials or lower speeds avoid it")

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

    def force_args(self, x: np.ndarray, v: np.ndarray, w: np.ndarray, dx: np.ndarray,
                   dth: np.ndarray, pstat: np.ndarray | None = None) -> tuple:
        """The tuples (P, L, M, O) of ``forces.evaluate_forces`` for a state (x, v, ω) and
        the displacement (dx, dθ) since the committed one, with this simulation's lists,
        model and output arrays (``pstat`` defaults to the simulation's own).  L carries
        the lists' pair constants, made anew by each call (a pass over the listed pairs:
        for one-off evaluations; a run makes them at its rebuilds)."""
        s, m, c = self.state, self.model, self.lists
        pk = self._pair_constants(c)  # (made for this call: the lists may change)
        return (
            (x, v, w, dx, dth, s.radius, s.mass, s.inertia, s.mat),
            (c.nb_start, c.nb_j, c.hist, c.hist_t, c.wnb_start, c.wnb_s, c.whist, c.whist_t,
             pk, np.empty(c.nb_j.shape[0], np.int64)),
            (m.pair, m.gravity, m.seg_local, m.seg_wall, m.seg_next, self.seg_world,
             m.wall_center, m.wall_w, m.wall_ramp, m.wall_mat, m.model_t, m.model_r,
             float(m.v_reg), float(m.eta_r), float(self.dt)),
            (self.force, self.torque, self.wall_torque, self.diag, self.rates,
             self.pstat if pstat is None else pstat, self.imp_pend, self.seg_rate,
             self.seg_imp),
        )  # fmt: skip

    def _kernel(self, nsteps: int, force_build: bool = False) -> tuple[int, int]:
        s, m, c = self.state, self.model, self.lists
        if force_build:
            return integ.maybe_rebuild(
                self.time, self.dt, s.x, s.v, s.a, s.radius, s.mass, s.inertia, m.model_r,
                self.skin, self.x_build, self.phi_build, self.bounds, c.nb_start, c.nb_j,
                c.hist, c.pk, c.wnb_start, c.wnb_s, c.whist,
                m.seg_local, m.seg_wall, self.seg_world, m.wall_center, m.wall_w, m.wall_ramp,
                m.wall_rmax, *self.wall_grid, self.stats, True,
                np.zeros(integ.N_WATCH), self.kernel_threads()), 0  # fmt: skip
        sim = self.scenario.simulation
        return integ.advance_kernel(int(m.model_t), int(m.model_r))(
            integ.INTEGRATORS[self.integrator], nsteps, s.step, self.dt,
            s.x, s.v, s.a, s.b, s.th, s.w, s.al, s.bb, s.radius, s.mass, s.inertia, s.mat, m.pair,
            m.gravity, c.nb_start, c.nb_j, c.hist, c.hist_t, c.pk,
            c.wnb_start, c.wnb_s, c.whist, c.whist_t,
            m.seg_local, m.seg_wall, m.seg_next, self.seg_world, m.wall_center, m.wall_w,
            m.wall_ramp, m.wall_mat, m.wall_rmax, *self.wall_grid, m.model_t, m.model_r, m.v_reg,
            m.eta_r,
            self.skin, self.x_build, self.phi_build, self.bounds, MAX_OVERLAP_RATIO,
            sim.rtol, sim.atol, sim.max_iterations,
            self.force, self.torque, self.wall_torque, self.diag, self.stats,
            self.rates, self.acc, self._pstat(), self.imp_pend, self.imp_hist, self.seg_rate,
            self.seg_imp, self.seg_wear, self.kernel_threads(), self.active_set,
            self._thread_buffers(), self._samp or self._no_samples(),
        )  # fmt: skip

    def _thread_buffers(self) -> tuple:
        """The force loop's per-thread buffers (``integrators.thread_buffers``) for the
        kernel's threads, kept between calls (the evaluations leave them zero): made
        anew, they cost a call at 10⁶ particles 20 ms of page faults and zeroing, more
        than half a two-thread step."""
        key = (self.kernel_threads(), self.n_particles, len(self.wall_torque), len(self.rates),
               self.imp_pend.shape[1], len(self.seg_rate), len(self._pstat()))  # fmt: skip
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
        pair_constants(lists.nb_start, lists.nb_j, s.radius, s.mass, s.inertia,
                       int(self.model.model_r), pk)  # fmt: skip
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
            msg = (f"particle {s.ids[i]} has a non-finite position at t = {t:.6g} s "
                   f"(dt = {self.dt:.3g} s)")  # fmt: skip
        elif status == integ.ESCAPED:
            b = self.bounds
            msg = (f"particle {s.ids[i]} at ({s.x[i, 0]:.4g}, {s.x[i, 1]:.4g}) m left the domain "
                   f"x in [{b[0]:.4g}, {b[1]:.4g}], y in [{b[2]:.4g}, {b[3]:.4g}] m around the "
                   f"walls at t = {t:.6g} s")  # fmt: skip
        else:  # (the force loop keeps the largest ratio, not its pair: found here)
            m, c = self.model, self.lists
            place_segments(t, m.seg_local, m.seg_wall, m.wall_center, m.wall_w, m.wall_ramp,
                           self.seg_world)  # fmt: skip
            _, i, j = largest_overlap(s.x, s.radius, c.nb_start, c.nb_j, c.wnb_start, c.wnb_s,
                                      self.seg_world, m.seg_next)  # fmt: skip
            self.diag[D_PAIR_I], self.diag[D_PAIR_J] = i, j
            other = f"particle {s.ids[j]}" if j >= 0 else f"wall segment {-1 - j}"
            msg = (f"overlap of {self.diag[D_OVERLAP]:.0%} of the radius between particle "
                   f"{s.ids[i]} and {other} at t = {t:.6g} s: dt = {self.dt:.3g} s cannot "
                   f"resolve this impact (expected speeds up to {self.expected_speed:.3g} m/s; set "
                   "simulation.max_speed higher or dt smaller)")  # fmt: skip
        raise SimulationError(msg)

    def _start(self) -> None:
        """Build the lists and the initial accelerations a_0 = F(x_0)/m."""
        while True:
            status, _ = self._kernel(0, force_build=True)
            if status in (integ.OVERFLOW_PAIRS, integ.OVERFLOW_WALLS):
                self._grow(status)
                continue
            if status != integ.OK:
                self._fail(status)
            break
        s = self.state
        zeros2, zeros1 = np.zeros_like(s.x), np.zeros_like(s.w)
        compute_forces(self.time, self.time,
                       *self.force_args(s.x, s.v, s.w, zeros2, zeros1, self.pstat[:0]),
                       np.ones(self.n_particles, np.bool_), False, np.empty((0, N_CACHE_PAIR)),
                       np.empty((0, N_CACHE_WALL)))  # fmt: skip
        if self.n_particles:
            s.a[:] = self.force / s.mass[:, None]
            s.al[:] = self.torque / s.inertia
        self._started = True
        self._kernel(0)  # loads the time loop's machine code (a call of 0 steps does nothing)
        if self.observers:  # and the samples' (without the occupancy: no side effect)
            warm_kernels()
            self.sample_row(bins=False)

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
            if status in (integ.OVERFLOW_PAIRS, integ.OVERFLOW_WALLS):
                self._grow(status)
            elif status != integ.OK:
                self._fail(status)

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
        """``sample_row``'s ``mill`` tuple: the mill observer's, or one that does nothing
        (of the same types, so that the loop is compiled once)."""
        if self.mill_observer is not None:
            p = self.mill_observer.row_params()
            return p if bins else (*p[:4], math.inf, *p[5:])
        return (False, 0.0, 0.0, 0.0, math.inf, 0.0, 0.0, 1.0, self._no_occ)

    def _row_args(self, bins: bool = True) -> tuple:
        m, c = self.model, self.lists
        return ((m.seg_local, m.seg_wall, m.seg_next, self.seg_world, m.wall_center, m.wall_w,
                 m.wall_ramp, m.wall_mat), (c.nb_start, c.nb_j, c.wnb_start, c.wnb_s),
                (m.pair, m.gravity), (self.acc, self.diag, self.wall_torque),
                self._mill_params(bins))  # fmt: skip

    def sample_row(self, bins: bool = True) -> np.ndarray:
        """One row of ``sampling.sample_row`` for the state now.  With ``bins`` the mill
        observer's occupancy takes this sample (once per sample: ``sample`` does it)."""
        if not self._started:
            self._start()
        s = self.state
        row = np.empty(row_width(len(self.acc), len(self.model.wall_w)))
        sample_row(row, self.time, s.x, s.v, s.w, s.radius, s.mass, s.inertia, s.mat,
                   *self._row_args(bins))  # fmt: skip
        return row

    def _no_samples(self) -> tuple:
        """The time loop's ``samp`` when it takes no samples."""
        if self._samp_off is None:
            self._samp_off = (0, 0, 0, np.zeros((1, 1)), np.zeros(1, np.int64),
                              self._mill_params())  # fmt: skip
        return self._samp_off

    def iteration_stats(self) -> dict[str, float]:
        steps = max(self.state.step, 1)
        st = self.stats
        return {
            "mean_iterations": float(st[integ.S_EVALS]) / steps,
            "max_iterations": int(st[integ.S_MAX_EVALS]),
            "unconverged_steps": int(st[integ.S_UNCONVERGED]),
            "rebuilds": int(st[integ.S_REBUILDS]),
        }

    def _schedule(self, duration: float) -> tuple[int, int, int, int]:
        """Steps of the run and between series samples, frames and checkpoints."""
        out = self.scenario.output
        total = max(1, math.ceil(duration / self.dt - 1e-9))
        frame_dt = duration / 100.0 if out.frame_interval == "auto" else out.frame_interval
        series_dt = frame_dt / 10.0 if out.series_interval == "auto" else out.series_interval
        fsteps = max(1, round(frame_dt / self.dt))
        ssteps = max(1, round(series_dt / self.dt))
        ck = out.checkpoint_interval
        ck = max(frame_dt, duration / 10.0) if ck == "auto" else ck
        csteps = fsteps * max(1, round(ck / (fsteps * self.dt)))  # at frames only
        return total, ssteps, fsteps, csteps

    def _check_output_size(self, out: Path, total: int, ssteps: int, fsteps: int) -> None:
        """Refuse a run whose frames and series would not fit on the disk under ``out``:
        a frame holds 68 B per particle (docs/file_formats.md), a series sample 8 B per
        observed quantity (~40)."""
        frames, samples = total / fsteps + 2, total / ssteps + 2
        need = frames * (68.0 * self.n_particles + 40.0) + samples * 8.0 * 40
        key = "output.frame_interval" if frames * 68 * self.n_particles > samples * 320 \
            else "output.series_interval"  # fmt: skip
        check_free_space(out, need, key, getattr(self.scenario.output, key.split(".")[1]),
                         f"{frames:.3g} frames and {samples:.3g} series samples")

    def run(self, out: str | Path | None = None, duration: float | None = None,
            progress: Callable[[float, float, float], None] | None = None,
            resume: bool = False) -> dict:  # fmt: skip
        """Run for ``duration`` [s] (default: the scenario's), writing into ``out`` if given.

        Returns the summary (also written to ``out/summary.json``).  ``progress(t, t_end,
        steps_per_s)`` is called after every stretch of steps.  With ``out``, checkpoints
        are written to ``out/checkpoint.pkl`` at ``[output] checkpoint_interval``;
        ``resume=True`` continues the run of ``out`` from its last checkpoint, giving
        the same results bit for bit as a run that never stopped.
        """
        from millsim.io import checkpoint
        from millsim.io.hdf5 import ResultsWriter, write_run_files

        scn = self.scenario
        duration = scn.simulation.duration if duration is None else duration
        total, ssteps, fsteps, csteps = self._schedule(duration)
        writer = None
        wall_before = 0.0
        start = self.state.step
        if resume:
            if out is None:
                raise ScenarioError("resume", None, "resuming needs the run directory (out)")
            out = Path(out)
            checkpoint.check_resumable(out)
            extra = checkpoint.restore(self, out / "checkpoint.pkl")
            start, total, wall_before = extra["start"], extra["total"], extra["wall"]
            writer = ResultsWriter.reopen(out / "results.h5", self, extra["counts"])
            if "pending" in extra:  # what the checkpoint kept of the next batch
                writer.restore_pending(extra["pending"])
            self._scenario_sha = checkpoint.file_sha256(out / "scenario.toml")
        else:
            if not self._started:
                self._start()  # a scene that fails at once fails before anything is written
            if out is not None:
                out = Path(out)
                check_out_dir(out, "out")
                self._check_output_size(out, total, ssteps, fsteps)
                make_out_dir(out, "out")
                self._scenario_sha = write_run_files(out, self)
                writer = ResultsWriter(out / "results.h5", self)
                stale = out / "checkpoint.pkl"
                if stale.exists():
                    stale.unlink()
        t_wall = _time.perf_counter()
        step_in = self.state.step
        end = start + total
        status, error = "ok", None
        values: dict[str, float] = {}
        skip = resume  # the checkpoint's own step was sampled and written before it
        # observers that all read rows are sampled inside the compiled loop
        inloop = bool(self.observers) and all(hasattr(o, "from_rows") for o in self.observers)
        ck_auto = self.scenario.output.checkpoint_interval == "auto"
        last_ck = t_wall
        try:
            while True:
                k = self.state.step - start
                if not skip:
                    # (in the loop's mode it took the samples after the first itself)
                    if (k % ssteps == 0 or self.state.step == end) and (not inloop or k == 0):
                        values = self.sample()  # observers sample with or without output
                        if writer is not None:
                            writer.write_series(values)
                    if writer is not None and (k % fsteps == 0 or self.state.step == end):
                        writer.write_frame(self)
                        now = _time.perf_counter()
                        if (k % csteps == 0 and self.state.step < end
                                and (not ck_auto or now - last_ck >= CHECKPOINT_WALL_S)):
                            last_ck = now
                            wall = wall_before + now - t_wall
                            checkpoint.save(self, out / "checkpoint.pkl", {
                                "start": start, "total": total, "wall": wall,
                                "counts": writer.counts(), "pending": writer.pending()},
                                self._scenario_sha)  # fmt: skip
                skip = False
                if self.state.step >= end:
                    break
                if inloop:  # to the next frame, the samples up to it taken in the loop
                    nxt = min(end, start + (k // fsteps + 1) * fsteps)
                    values = self._advance_sampling(nxt, start, end, ssteps, writer) or values
                else:  # to the next sample or frame
                    nxt = min(end, start + (k // ssteps + 1) * ssteps,
                              start + (k // fsteps + 1) * fsteps)  # fmt: skip
                    self.advance(nxt - self.state.step)
                if progress is not None:
                    el = _time.perf_counter() - t_wall
                    progress(self.time, end * self.dt, (self.state.step - step_in) / max(el, 1e-9))
        except SimulationError as exc:
            status, error = "failed", str(exc)
            values = self.sample()
            if writer is not None:
                writer.write_series(values)
                writer.write_frame(self)
        except KeyboardInterrupt:
            status, error = "interrupted", "interrupted; resume with millsim run --resume DIR"
            raise
        finally:
            if writer is not None:
                writer.write_totals(self)
                writer.close()
            if status == "interrupted" and out is not None:
                summary = self._summary(status, error, values, start, wall_before, t_wall)
                write_json(out / "summary.json", summary)
        summary = self._summary(status, error, values, start, wall_before, t_wall)
        if out is not None:
            write_json(out / "summary.json", summary)
        if error is not None:
            raise SimulationError(error)
        return summary

    def _advance_sampling(self, nxt: int, start: int, end: int, ssteps: int,
                          writer) -> dict[str, float] | None:  # fmt: skip
        """Advance to step ``nxt``, the loop taking the samples due up to it (every
        ``ssteps`` from ``start``, and at ``end``) into a buffer; their values go to
        ``writer`` in order, also when the stretch ends in a failure or an interrupt.
        Returns the last sample's values (None if none was due)."""
        step = self.state.step
        due = (nxt - start) // ssteps - (step - start) // ssteps + 1  # (at most; the end too)
        if self._sbuf is None or self._sbuf.shape[0] < due:
            self._sbuf = np.empty((due, row_width(len(self.acc), len(self.model.wall_w))))
        count = np.zeros(1, np.int64)
        self._samp = (ssteps, start, end, self._sbuf, count, self._mill_params())
        last = None
        try:
            self.advance(nxt - step)
        finally:
            self._samp = None
            rows = self._sbuf[: int(count[0])]
            if len(rows):
                values = {"time": rows[:, ROW_TIME].copy()}
                for obs in self.observers:
                    values.update(obs.from_rows(rows, self))
                if writer is not None:
                    writer.write_columns(values)
                last = {k: float(v[-1]) for k, v in values.items()}
        return last

    def _summary(self, status: str, error: str | None, values: dict, start: int,
                 wall_before: float, t_wall: float) -> dict:  # fmt: skip
        wall = wall_before + _time.perf_counter() - t_wall
        steps = self.state.step - start
        summary = {
            "status": status,
            "error": error,
            "integrator": self.integrator,
            "dt": self.dt,
            "steps": steps,
            "time_s": self.time,
            "n_particles": self.n_particles,
            **self.iteration_stats(),
            "wall_time_s": wall,
            "particle_steps_per_s": self.n_particles * steps / max(wall, 1e-12),
            "kinetic_energy_J": values.get("kinetic_energy_J", 0.0),
            "contact_time_s": self.shortest.t_c,
            "shortest_contact": self.shortest.what,
            "expected_speed_m_s": self.expected_speed,
            "skin_m": self.skin,
            "warnings": list(self.warnings),
        }
        reasons: dict[str, str] = {}
        if self.mill_observer is not None and status != "interrupted":
            mill = self.mill_observer.summary(self)
            reasons = mill.pop(UNDEFINED, {})
            summary.update(mill)
        return strict(summary, reasons)


def run(scenario: Scenario | str | Path, out: str | Path | None = None, **kw) -> dict:
    """Run a scenario (object or TOML path); returns the summary."""
    if not isinstance(scenario, Scenario):
        scenario = Scenario.from_toml(scenario)
    return Simulation(scenario).run(out=out, **kw)
