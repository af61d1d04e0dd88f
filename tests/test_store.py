"""A particle set that changes mid-run (``Simulation.remove_particles``,
``append_particles``, ``reorder``), the loop's events and the contact accumulators,
against naive references keyed by particle ids."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import INTEGRATORS, box, collide, mass, overlap_pair, scenario, steel
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from naive import all_pairs_within

from millsim import Particle, Simulation
from millsim.contact.models import H_DMAX, H_MR
from millsim.engine.events import ContactEndFilter
from millsim.engine.integrators import S_REBUILDS
from millsim.engine.store import morton_order, row_order

R = 0.01


def crowd(
    n=40, seed=0, integrator="newmark-iterative", gravity=(0.0, -9.81), speed=0.3, **kw
) -> Simulation:
    """``n`` balls of two sizes packed on a hexagonal lattice on the floor of a box (the
    big ones 1 µm apart), random velocities and spins: they collide,
    roll (epsd rolling keeps a rolling spring) and settle."""
    rng = np.random.default_rng(seed)
    per_row = 12
    ps = []
    for k in range(n):
        r = R if k % 3 else 0.7 * R
        row, col = divmod(k, per_row)
        pitch = 2 * R + 1e-6
        pos = (-0.13 + pitch * (col + 0.5 * (row % 2)), -0.16 + R + pitch * math.sqrt(0.75) * row)
        ps.append(
            Particle("steel", r, pos, tuple(rng.normal(0.0, speed, 2)), float(rng.normal(0.0, 5.0)))
        )
    mats = [steel(mu_r=0.002), steel("wall", mu_r=0.002)]
    return Simulation(
        scenario(
            mats,
            ps,
            [box(half=0.16)],
            gravity=gravity,
            rolling="epsd",
            integrator=integrator,
            threads=1,
            **kw,
        )
    )


def oriented_history(sim: Simulation) -> tuple[dict, dict]:
    """The history of every listed contact, keyed by (lower id, higher id) with the
    rolling moment as the lower id's, and of every wall contact by (id, segment)."""
    s, c = sim.state, sim.lists
    pairs, walls = {}, {}
    for i in range(sim.n_particles):
        for k in range(c.nb_start[i], c.nb_start[i + 1]):
            a, b = int(s.ids[i]), int(s.ids[c.nb_j[k]])
            row = c.hist[k].copy()
            if a > b:
                a, b = b, a
                row[H_MR] = -row[H_MR]
            if row[H_DMAX] > 0:
                pairs[(a, b)] = row.tolist()
        for k in range(c.wnb_start[i], c.wnb_start[i + 1]):
            if c.whist[k, H_DMAX] > 0:
                walls[(int(s.ids[i]), int(c.wnb_s[k]))] = c.whist[k].tolist()
    return pairs, walls


def listed_pairs(sim: Simulation) -> set[tuple[int, int]]:
    s, c = sim.state, sim.lists
    out = set()
    for i in range(sim.n_particles):
        for k in range(c.nb_start[i], c.nb_start[i + 1]):
            a, b = int(s.ids[i]), int(s.ids[c.nb_j[k]])
            out.add((min(a, b), max(a, b)))
    return out


def check_lists(sim: Simulation) -> None:
    """The pair list holds exactly the pairs within the skin at the build positions."""
    ids = sim.state.ids
    naive = {
        (min(ids[i], ids[j]), max(ids[i], ids[j]))
        for i, j in all_pairs_within(sim.listing.x_build, sim.state.radius, sim.settings.skin)
    }
    assert listed_pairs(sim) == naive


ops = st.lists(
    st.one_of(
        st.tuples(st.just("advance"), st.integers(1, 60)),
        st.tuples(st.just("remove"), st.lists(st.integers(0, 200), min_size=1, max_size=4)),
        st.tuples(st.just("append"), st.integers(1, 3)),
        st.tuples(st.just("reorder"), st.integers(0, 2**31)),
    ),
    min_size=1,
    max_size=8,
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops)
def test_changes_keep_lists_exact_and_history_of_every_surviving_contact(seq):
    sim = crowd(speed=0.05)
    sim.advance(40)  # some contacts with history
    rng = np.random.default_rng(7)
    for op, arg in seq:
        before_pairs, before_walls = oriented_history(sim)
        if op == "advance":
            sim.advance(arg)
            check_lists(sim)
            continue
        if op == "remove":
            mask = np.zeros(sim.n_particles, bool)
            mask[[q % sim.n_particles for q in arg]] = True
            if mask.all():
                mask[0] = False
            sim.remove_particles(mask)
        elif op == "append":  # in free places of the box's upper part
            for _ in range(arg):
                for _try in range(200):
                    p = rng.uniform([-0.14, 0.0], [0.14, 0.14])
                    d = np.hypot(*(sim.state.x - p).T) - sim.state.radius
                    if d.min(initial=1.0) > 2 * R:
                        sim.append_particles("steel", [p], 0.8 * R)
                        break
        else:
            sim.reorder(np.random.default_rng(arg).permutation(sim.n_particles))
        check_lists(sim)
        alive = set(sim.state.ids.tolist())
        after_pairs, after_walls = oriented_history(sim)
        assert after_pairs == {
            k: v for k, v in before_pairs.items() if k[0] in alive and k[1] in alive
        }
        assert after_walls == {k: v for k, v in before_walls.items() if k[0] in alive}
        assert len(set(sim.state.ids.tolist())) == sim.n_particles
        assert sim.state.next_id > sim.state.ids.max()


def by_id(sim: Simulation) -> np.ndarray:
    order = np.argsort(sim.state.ids)
    return np.column_stack([sim.state.x[order], sim.state.w[order, None]])


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_reordering_every_10_steps_follows_the_same_trajectory(integrator):
    plain, shuffled = crowd(integrator=integrator), crowd(integrator=integrator)
    rng = np.random.default_rng(3)
    for _ in range(200):
        plain.advance(10)
        shuffled.advance(10)
        shuffled.reorder(rng.permutation(shuffled.n_particles))
    assert shuffled.listing.reorders == 200
    assert np.abs(by_id(plain)[:, :2] - by_id(shuffled)[:, :2]).max() < 1e-9 * R
    assert np.allclose(by_id(plain)[:, 2], by_id(shuffled)[:, 2], rtol=0, atol=1e-6)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_removing_a_particle_that_touches_nothing_changes_nothing_else(integrator):
    def scene():
        sim = crowd(integrator=integrator, gravity=(0.0, 0.0), speed=0.3)
        # a slow ball alone in a far corner, listed with nothing
        sim.append_particles("steel", [[0.145, 0.145]], 0.5 * R, v=[[1e-4, 0.0]])
        return sim

    kept, cut = scene(), scene()
    kept.advance(100)
    cut.advance(100)
    lone = cut.state.ids == cut.state.ids.max()
    cut.remove_particles(lone)
    kept.advance(500)
    cut.advance(500)
    rest = ~lone
    for name in ("x", "v", "w", "a", "al", "th", "damage"):
        assert np.array_equal(getattr(kept.state, name)[rest], getattr(cut.state, name)), name


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_events_at_random_steps_change_nothing(integrator):
    ref, stopped = crowd(integrator=integrator), crowd(integrator=integrator)
    ref.advance(1500)
    calls = []
    for k in np.random.default_rng(5).choice(np.arange(1, 1500), 50, replace=False):
        stopped.schedule(k * stopped.dt, lambda sim: calls.append(sim.state.step))
    stopped.advance(1500)
    assert len(calls) == 50 and calls == sorted(calls)
    for name in ("x", "v", "w", "a", "al", "b", "bb", "th"):
        assert np.array_equal(getattr(ref.state, name), getattr(stopped.state, name)), name
    assert np.array_equal(ref.lists.hist, stopped.lists.hist)


@pytest.mark.parametrize("sort", [morton_order, row_order])
def test_spatial_orders_put_neighbours_together(sort):
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, (4000, 2))
    perm = sort(x, 0.02)
    assert sorted(perm.tolist()) == list(range(4000))
    step = np.hypot(*np.diff(x[perm], axis=0).T)
    assert np.median(step) < 0.05 < np.median(np.hypot(*np.diff(x, axis=0).T))


def test_auto_reorder_runs_through_the_events():
    sim = crowd(reorder_every=2)
    sim.advance(1500)
    assert sim.listing.reorders >= 2 and sim.books.stats[S_REBUILDS] >= 4
    check_lists(sim)


# ------------------------------------------------------------------ accumulators
def two_materials(integrator):
    a = steel("soft", e=1.0, mu=0.0, E=1.0e8, nu=0.3)
    b = steel("hard", e=1.0, mu=0.0, E=3.0e8, nu=0.25, rho=3000.0)
    v = 1.0
    ps = [
        Particle("soft", R, (-R - 1e-4, 0.0), (0.5 * v, 0.0)),
        Particle("hard", 0.8 * R, (0.8 * R + 1e-4, 0.0), (-0.5 * v, 0.0)),
    ]
    sim = Simulation(scenario([a, b], ps, integrator=integrator, steps_per_contact=50))
    return sim, a, b, v


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_compression_energies_of_a_head_on_impact_add_up_and_split_by_compliance(integrator):
    sim, a, b, v = two_materials(integrator)
    sim.track_contacts = True
    ended = []
    # the hard ball's contact ends call the handler
    sim.on_contact_end(lambda s, rows: ended.append(rows), ContactEndFilter.every([False, True]))
    collide(sim, overlap_pair)
    ma, mb = mass(a.density, R), mass(b.density, 0.8 * R)
    kinetic = 0.5 * ma * mb / (ma + mb) * v**2
    ea, eb = sim.state.damage
    assert abs(ea + eb - kinetic) < 0.005 * kinetic
    ca = (1 - a.poisson_ratio**2) / a.youngs_modulus
    cb = (1 - b.poisson_ratio**2) / b.youngs_modulus
    assert ea / eb == pytest.approx(ca / cb, rel=1e-12)
    assert len(ended) == 1 and ended[0]["id"].tolist() == [1]
    assert ended[0]["partner_id"].tolist() == [0]
    assert ended[0]["energy_J"][0] == eb


def test_against_a_rigid_wall_the_ball_takes_it_all():
    mats = [steel(e=1.0, mu=0.0), steel("wall", e=1.0, mu=0.0, E=1e13)]
    ps = [Particle("steel", R, (0.0, -0.16 + R + 1e-4), (0.0, -1.0))]
    sim = Simulation(scenario(mats, ps, [box(half=0.16)], steps_per_contact=50))
    sim.track_contacts = True
    ended = []
    sim.on_contact_end(lambda s, rows: ended.append(rows), ContactEndFilter.every([True, False]))
    collide(sim, lambda s: R - (s.state.x[0, 1] + 0.16))
    kinetic = 0.5 * mass(7800.0, R) * 1.0
    assert abs(sim.state.damage[0] - kinetic) < 0.005 * kinetic
    assert len(ended) == 1 and ended[0]["partner"][0] < 0


def test_a_removal_books_the_contacts_it_ends():
    sim = crowd(speed=0.05)
    sim.track_contacts = True
    sim.advance(200)
    pairs, _ = oriented_history(sim)
    (a, b), row = next(iter(pairs.items()))
    before = sim.state.damage.copy()
    ia = int(np.flatnonzero(sim.state.ids == a)[0])
    sim.remove_particles(sim.state.ids == b)
    assert sim.state.damage[ia] > before[ia]


def test_every_change_of_the_set_books_the_energy_it_takes_out():
    """removed_energy gains what a removal takes (kinetic, gravitational, elastic) and
    loses what an append or a growth puts in, so that energy + removed stays put."""
    from millsim.engine.observers import energies

    sim = crowd(speed=0.05)
    sim.advance(200)

    def total():
        return sum(energies(sim)) + sim.removed_energy

    t0 = total()
    sim.remove_particles(np.arange(sim.n_particles) == 3)
    sim.append_particles("steel", [[0.1, 0.1]], 0.008, v=[[1.0, 0.0]], w=[3.0])
    sim.resize(np.arange(5), sim.state.radius[:5] * 1.001)
    assert sim.removed_energy != 0.0
    assert abs(total() - t0) < 1e-12 * max(abs(t0), 1.0)
