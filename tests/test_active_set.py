"""Newmark's active set (issue 5): the incremental force evaluation equals a full one,
and iterating only the unconverged particles gives the full iteration's answer."""

import copy
import dataclasses
import math

import numpy as np
from helpers import box, scenario, steel
from test_threads import crowd

from millsim import Particle, Simulation
from millsim.contact.cells import transpose_pairs
from millsim.contact.forces import N_CACHE_PAIR, N_CACHE_WALL, compute_forces, compute_rows
from millsim.engine.integrators import S_EVALS, S_MAX_EVALS, active_rows, moved_list
from millsim.engine.records import Outputs


def evaluate(sim, x, v, w, dx, dth, moved, rd, cache, wcache):
    """One evaluation at (x, v, w) into fresh copies of the simulation's outputs."""
    out = {
        k: np.array(getattr(sim.outputs, k))
        for k in (
            "force",
            "torque",
            "wall_torque",
            "diag",
            "rates",
            "pstat",
            "imp_pend",
            "seg_rate",
            "seg_imp",
        )
    }
    p, lists, model, _ = sim.force_args(x, v, w, dx, dth)
    return out, (sim.time, sim.time, p, lists, model, Outputs(**out), moved, rd, cache, wcache)


def test_incremental_evaluation_equals_full_one():
    """Move a third of the particles (some out of contact, some into new contacts with
    each other and the walls); the incremental update of the outputs from the cached
    contributions equals a full evaluation at the new state to round-off."""
    sim = crowd("newmark-iterative", n=2500)
    sim.advance(round(0.01 / sim.dt))
    s, c = sim.state, sim.lists
    n = sim.n_particles
    rng = np.random.default_rng(5)
    dx = rng.normal(0.0, 1e-5, s.x.shape)
    dth = rng.normal(0.0, 1e-3, s.w.shape)
    cache = np.zeros((len(c.nb_j), N_CACHE_PAIR))
    wcache = np.zeros((len(c.wnb_s), N_CACHE_WALL))
    moved = np.ones(n, np.bool_)
    first, args = evaluate(sim, s.x, s.v, s.w, dx, dth, moved, False, cache, wcache)
    compute_forces(*args)
    # move a third of them by up to 0.4 mm (radius 3.2-4 mm): contacts open and close
    moved = rng.random(n) < 1 / 3
    x2, v2, w2 = s.x.copy(), s.v.copy(), s.w.copy()
    x2[moved] += rng.normal(0.0, 4e-4, (moved.sum(), 2))
    v2[moved] += rng.normal(0.0, 0.5, (moved.sum(), 2))
    w2[moved] += rng.normal(0.0, 50.0, moved.sum())
    dx2 = dx.copy()
    dx2[moved] += x2[moved] - s.x[moved]
    cache_rows, wcache_rows = cache.copy(), wcache.copy()
    inc, args = evaluate(sim, x2, v2, w2, dx2, dth, moved, True, cache, wcache)
    for k, val in first.items():  # the incremental call starts from the first's outputs
        inc[k][...] = val
    compute_forces(*args)
    # the same over the rows the moved particles need only (newmark's later iterations)
    rows, touch = visited_rows(sim, moved)
    assert len(rows) < n and len(touch) < n
    sparse, args = evaluate(sim, x2, v2, w2, dx2, dth, moved, True, cache_rows, wcache_rows)
    for k, val in first.items():
        sparse[k][...] = val
    compute_rows(*args[:7], rows, *args[8:])
    # what it changed lies in the particles it says it touched
    untouched = np.ones(n, np.bool_)
    untouched[touch] = False
    np.testing.assert_array_equal(sparse["force"][untouched], first["force"][untouched])
    np.testing.assert_array_equal(sparse["torque"][untouched], first["torque"][untouched])
    full, args = evaluate(
        sim,
        x2,
        v2,
        w2,
        dx2,
        dth,
        moved,
        False,
        np.zeros((0, N_CACHE_PAIR)),
        np.zeros((0, N_CACHE_WALL)),
    )
    compute_forces(*args)
    assert abs(full["diag"][0] - first["diag"][0]) > 10  # contacts did open or close
    assert full["imp_pend"].sum() > 0  # and new ones began
    fscale = float(np.abs(full["force"]).max())
    wscale = float(full["pstat"][:, 0].max())  # Σ coupling S_n dt²/6 + c_n dt/2 [kg]
    assert wscale > 0.0
    pscale = float(np.abs(full["rates"]).max())
    for got in (inc, sparse):
        for k in ("force", "torque", "wall_torque"):
            np.testing.assert_allclose(got[k], full[k], rtol=0, atol=1e-11 * fscale, err_msg=k)
        np.testing.assert_allclose(
            got["pstat"][:, 1], full["pstat"][:, 1], rtol=0, atol=1e-11 * fscale
        )  # Σ|F|
        np.testing.assert_allclose(
            got["pstat"][:, 0], full["pstat"][:, 0], rtol=0, atol=1e-11 * wscale
        )
        np.testing.assert_allclose(got["rates"], full["rates"], rtol=0, atol=1e-11 * pscale)
        np.testing.assert_allclose(got["seg_rate"], full["seg_rate"], rtol=0, atol=1e-11 * pscale)
        np.testing.assert_allclose(got["seg_imp"], full["seg_imp"], rtol=1e-12, atol=1e-20)
        np.testing.assert_array_equal(got["imp_pend"], full["imp_pend"])
        assert got["diag"][0] == full["diag"][0]


def visited_rows(sim, moved):
    """``integrators.active_rows`` of the ``moved`` particles, checked against its
    definition: the rows are the moved particles and those listing one, the touched
    particles the moved ones and every listed partner of one."""
    c, n = sim.lists, sim.n_particles
    tr_start, tr_i = np.zeros(n + 1, np.int64), np.empty(len(c.nb_j), np.int64)
    transpose_pairs(c.nb_start, c.nb_j, tr_start, tr_i)
    mlist = np.empty(n, np.int64)
    nm = moved_list(moved, mlist)
    assert list(mlist[:nm]) == list(np.flatnonzero(moved))
    rows, touch = np.empty(n, np.int64), np.empty(n, np.int64)
    marks = np.full(n, -1, np.int64), np.full(n, -1, np.int64)
    nr, nt = active_rows(mlist[:nm], c.nb_start, c.nb_j, tr_start, tr_i, 7, *marks, rows, touch)
    want_rows, want_touch = set(np.flatnonzero(moved)), set(np.flatnonzero(moved))
    for i in range(n):
        for j in c.nb_j[c.nb_start[i] : c.nb_start[i + 1]]:
            if moved[i] or moved[j]:
                want_rows.add(i)
                want_touch.update((i, int(j)))
    assert sorted(rows[:nr]) == sorted(want_rows)  # each once
    assert sorted(touch[:nt]) == sorted(want_touch)
    return rows[:nr], touch[:nt]


def with_rtol(sim, rtol):
    sim.scenario = dataclasses.replace(
        sim.scenario,
        simulation=dataclasses.replace(sim.scenario.simulation, rtol=rtol, max_iterations=50),
    )
    return sim


def test_active_set_converges_to_the_full_iteration():
    """A colliding crowd under gravity, 300 steps.  Against a tight solution (rtol 1e-10):
    at the default rtol 1e-4 the active set's error is within 5x the full iteration's
    (measured 0.99x, 3e-7 of a radius), both are below 2e-6 of a radius, and the active
    set's error falls with rtol (1e-6: 100x smaller, asserted 10x), taking no more force
    evaluations than the full iteration (measured: the same)."""
    base = crowd("newmark-iterative", n=2500)
    base.advance(round(0.01 / base.dt))
    full, act = copy.deepcopy(base), copy.deepcopy(base)
    tight, act6 = with_rtol(copy.deepcopy(base), 1e-10), with_rtol(copy.deepcopy(base), 1e-6)
    full.settings.active_set = tight.settings.active_set = False
    e0 = base.books.stats[0]
    for sim in (full, act, tight, act6):
        sim.advance(300)
    assert act.books.stats[0] - e0 <= 1.05 * (full.books.stats[0] - e0)
    r = float(base.state.radius.min())

    def err(sim):
        return float(np.abs(sim.state.x - tight.state.x).max())

    assert 0.0 < err(full) < 2e-6 * r and err(act) < 2e-6 * r
    assert err(act) <= 5.0 * err(full), (err(act), err(full))
    assert err(act6) < 0.1 * err(act), (err(act6), err(act))


def resting_layers(rows=6, cols=30, r=0.004):
    """Hexagonally stacked layers of touching spheres on the floor of a box, at rest."""
    ps = []
    for j in range(rows):
        for i in range(cols - (j % 2)):
            x = -0.19 + r + 2 * r * i + (r if j % 2 else 0.0)
            ps.append(Particle("steel", r, (x, -0.2 + r + j * r * math.sqrt(3.0))))
    mats = [steel(e=0.5, mu=0.3, mu_r=5e-4), steel("wall", e=0.5, mu=0.3, mu_r=5e-4)]
    return Simulation(
        scenario(mats, ps, [box(half=0.2)], gravity=(0.0, -9.81), integrator="newmark-iterative")
    )


def test_run_does_not_depend_on_where_it_returns_to_python():
    """Whether a step uses the active set depends on the last step's number of force
    evaluations, kept in ``stats``: settling layers (steps of 1 to 7 evaluations, 2.2 on
    average, so both kinds of step occur) run 300 steps in one call or in 300 calls bit
    for bit."""
    base = resting_layers()
    base.advance(1200)  # by now 2.2 evaluations a step on average
    one, many = copy.deepcopy(base), copy.deepcopy(base)
    one.advance(300)
    for _ in range(300):
        many.advance(1)
    assert one.books.stats[S_MAX_EVALS] > 2  # the active set was used in some steps
    assert (one.books.stats[S_EVALS] - base.books.stats[S_EVALS]) < 2.7 * 300  # and not in others
    np.testing.assert_array_equal(many.state.x, one.state.x)
    np.testing.assert_array_equal(many.state.w, one.state.w)
    assert many.books.stats[S_EVALS] == one.books.stats[S_EVALS]
