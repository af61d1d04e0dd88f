"""Fast against naive: contact detection and the force loop (hypothesis property tests)."""

import math
from unittest import mock

import naive
import numpy as np
from helpers import box, scenario, steel
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import millsim.engine.integrators as integ
from millsim import Particle, Simulation, Wall
from millsim.contact.cells import build_pair_list
from millsim.contact.forces import N_CACHE_PAIR, N_CACHE_WALL, compute_forces
from millsim.contact.models import N_HIST
from millsim.engine.records import Incremental, ListArrays, WallGrid

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def random_scene(seed, n, size_ratio, density=0.6):
    """Random polydisperse disc positions (overlaps allowed) in a unit-ish square."""
    rng = np.random.default_rng(seed)
    rmax = 0.01
    r = rmax * np.exp(rng.uniform(math.log(1 / size_ratio), 0.0, n))
    side = math.sqrt(np.sum(math.pi * r**2) / density)
    x = rng.uniform(0, side, (n, 2))
    return x, r


def pair_set(x, r, skin, cap=None):
    n = len(r)
    cap = cap or 40 * n + 16
    start, s_start = np.zeros(n + 1, np.int64), np.zeros(n + 1, np.int64)
    nbr, s_nbr = np.zeros(cap, np.int64), np.zeros(cap, np.int64)
    hist, s_hist = np.zeros((cap, N_HIST)), np.zeros((cap, N_HIST))
    ok, k = build_pair_list(
        x, r, skin, ListArrays(start, nbr, hist), ListArrays(s_start, s_nbr, s_hist)
    )
    if not ok:
        return None, k
    return {(i, int(nbr[m])) for i in range(n) for m in range(start[i], start[i + 1])}, k


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(2, 120),
    ratio=st.sampled_from([1.0, 3.0, 10.0]),
    skin=st.floats(0.0, 0.01),
)
def test_cell_list_equals_all_pairs(seed, n, ratio, skin):
    x, r = random_scene(seed, n, ratio)
    fast, _ = pair_set(x, r, skin)
    assert fast == naive.all_pairs_within(x, r, skin)


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(2, 120),
    ratio=st.sampled_from([1.0, 3.0, 10.0]),
    skin=st.floats(0.0, 0.01),
)
def test_rows_list_their_contacts_first_and_keep_each_history(seed, n, ratio, skin):
    """A rebuild puts every row's pairs in contact before its pairs apart (the force
    loop's branch pattern), and each pair's history row still follows it."""
    x, r = random_scene(seed, n, ratio)
    cap = 40 * n + 16
    start, s_start = np.zeros(n + 1, np.int64), np.zeros(n + 1, np.int64)
    nbr, s_nbr = np.zeros(cap, np.int64), np.zeros(cap, np.int64)
    hist, s_hist = np.zeros((cap, N_HIST)), np.zeros((cap, N_HIST))
    lst, scr = ListArrays(start, nbr, hist), ListArrays(s_start, s_nbr, s_hist)
    assert build_pair_list(x, r, skin, lst, scr)[0]
    before = set()
    for i in range(n):
        for m in range(start[i], start[i + 1]):
            hist[m] = (i, nbr[m], i * nbr[m] + 0.5, 1.0)  # a row that names its pair
            before.add((i, int(nbr[m])))
    x2 = x + np.random.default_rng(seed).normal(0.0, 0.2 * r.min(), x.shape)
    assert build_pair_list(x2, r, skin, lst, scr)[0]
    for i in range(n):
        js = nbr[start[i] : start[i + 1]]
        e = x2[js] - x2[i]
        touching = e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] < (r[i] + r[js]) ** 2
        assert not np.any(~touching[:-1] & touching[1:]), (i, touching)  # no contact after a gap
        for m, j in zip(range(start[i], start[i + 1]), js, strict=True):
            want = (i, j, i * j + 0.5, 1.0) if (i, int(j)) in before else (0.0,) * 4
            assert tuple(hist[m]) == want
    assert {
        (i, int(nbr[m])) for i in range(n) for m in range(start[i], start[i + 1])
    } == naive.all_pairs_within(x2, r, skin)


def test_pair_list_overflow_writes_nothing_and_reports_need():
    x, r = random_scene(3, 200, 3.0)
    full, need = pair_set(x, r, 0.005)
    small, asked = pair_set(x, r, 0.005, cap=need - 1)
    assert small is None and asked == need


def scene_sim(seed, n, tangential, rolling, with_wall, omega=0.0, normal="hertz"):
    rng = np.random.default_rng(seed)
    x, r = random_scene(seed, n, 3.0, density=0.9)
    x -= x.mean(axis=0)
    mats = [steel(e=0.6, mu=0.4, mu_r=1e-3), steel("wall", e=0.5, mu=0.3, mu_r=5e-4)]
    ps = [
        Particle(
            "steel",
            float(r[k]),
            (float(k), 0.0),
            tuple(rng.normal(0, 0.5, 2)),
            float(rng.normal(0, 20)),
        )
        for k in range(n)
    ]
    walls = []
    if with_wall:
        half = max(float(np.abs(x).max()) * 0.9, 0.03)  # particles poke through the walls
        walls = [
            Wall(
                "wall",
                [
                    (-half, -half),
                    (half, -half * 0.8),
                    (half, half),
                    (0.0, half * 0.5),
                    (-half, half),
                ],
                (0.1 * half, 0.0),
                omega,
            )
        ]
    # The scene is built from placeholders and then overlapped on purpose, particles
    # poking through the walls: the start checks, which refuse such a scene from a
    # user, are skipped for the placeholders.
    with mock.patch("millsim.engine.setup.check_particles_in_scene"):
        sim = Simulation(
            scenario(
                mats,
                ps,
                walls,
                gravity=(0.3, -9.81),
                tangential=tangential,
                rolling=rolling,
                normal=normal,
                normal_stiffness=3e4 if normal == "hooke" else None,
            )
        )
    sim.state.x[:] = x
    return sim


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(2, 40),
    tangential=st.sampled_from(["mindlin", "coulomb", "mindlin-deresiewicz"]),
    rolling=st.sampled_from(["none", "constant", "epsd"]),
    with_wall=st.booleans(),
    omega=st.floats(-5, 5),
    normal=st.sampled_from(["hertz", "hooke"]),
)
def test_force_loop_equals_naive(seed, n, tangential, rolling, with_wall, omega, normal):
    sim = scene_sim(seed, n, tangential, rolling, with_wall, omega, normal)
    sim.sample()  # builds lists, evaluates forces at t = 0 with fresh history
    f, tq, wt = naive.forces(sim)
    scale = float(np.abs(f).max()) + 1e-30
    np.testing.assert_allclose(sim.outputs.force, f, rtol=1e-9, atol=1e-11 * scale)
    np.testing.assert_allclose(sim.outputs.torque, tq, rtol=1e-9, atol=1e-11 * scale * 0.01)
    np.testing.assert_allclose(sim.outputs.wall_torque, wt, rtol=1e-9, atol=1e-11 * scale * 0.1)


@SETTINGS
@given(seed=st.integers(0, 2**31), n=st.integers(2, 40), angle=st.floats(0, 2 * math.pi))
def test_newton_third_law_and_rotation_invariance(seed, n, angle):
    sim = scene_sim(seed, n, "mindlin", "constant", False)
    sim.model.gravity[:] = 0.0
    sim.sample()
    f, tq = sim.outputs.force.copy(), sim.outputs.torque.copy()
    s = sim.state
    scale = float(np.abs(f).max()) + 1e-30
    assert np.abs(f.sum(axis=0)).max() < 1e-10 * scale
    moment = np.sum(s.x[:, 0] * f[:, 1] - s.x[:, 1] * f[:, 0]) + tq.sum()
    assert abs(moment) < 1e-10 * scale * 0.1
    # rotate the whole scene: forces rotate with it, torques stay
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    sim2 = scene_sim(seed, n, "mindlin", "constant", False)
    sim2.model.gravity[:] = 0.0
    sim2.state.x[:] = s.x @ rot.T
    sim2.state.v[:] = s.v @ rot.T
    sim2.sample()
    np.testing.assert_allclose(sim2.outputs.force, f @ rot.T, atol=1e-9 * scale)
    np.testing.assert_allclose(sim2.outputs.torque, tq, atol=1e-9 * scale * 0.01)


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(1, 60),
    skin=st.floats(0.0, 0.02),
    t=st.floats(0.0, 10.0),
    omega=st.floats(-5, 5),
)
def test_wall_candidates_equal_brute_force(seed, n, skin, t, omega):
    """Segments binned in the wall's body frame give the same candidates as all segments."""
    from millsim.contact.cells import build_wall_list, wall_segment_grid
    from millsim.contact.walls import segment_distance2

    sim = scene_sim(seed, n, "mindlin", "constant", True, omega)
    s, m = sim.state, sim.model
    rng = np.random.default_rng(seed)
    s.x[:] += rng.normal(0, 0.02, s.x.shape)
    world = np.zeros_like(m.seg_local)
    m.place_walls(t, world)
    grid = wall_segment_grid(m.seg_local, m.seg_wall, len(m.wall_w), 2 * s.radius.max() + skin)
    cap = n * len(m.seg_local) + 1
    z = [np.zeros(n + 1, np.int64), np.zeros(cap, np.int64), np.zeros((cap, N_HIST))]
    zs = [np.zeros(n + 1, np.int64), np.zeros(cap, np.int64), np.zeros((cap, N_HIST))]
    wg = WallGrid(world, m.wall_center, m.wall_w, m.wall_ramp, *grid)
    ok, k = build_wall_list(s.x, s.radius, skin, t, ListArrays(*z), ListArrays(*zs), wg)
    assert ok
    start, segs = z[0], z[1]
    fast = {(i, int(segs[q])) for i in range(n) for q in range(start[i], start[i + 1])}
    slow = {
        (i, sg)
        for i in range(n)
        for sg in range(len(world))
        if segment_distance2.py_func(s.x[i, 0], s.x[i, 1], world, sg) < (s.radius[i] + skin) ** 2
    }
    assert fast == slow


@SETTINGS
@given(seed=st.integers(0, 2**31), n=st.integers(1, 60), skin=st.floats(0.0, 0.02))
def test_wall_candidates_keep_each_history_through_a_rebuild(seed, n, skin):
    """A wall-list rebuild carries each (particle, segment) history row to the
    candidate's new place and zeroes the rows of candidates new to the list."""
    from millsim.contact.cells import build_wall_list, wall_segment_grid

    sim = scene_sim(seed, n, "mindlin", "constant", True, 0.0)
    s, m = sim.state, sim.model
    rng = np.random.default_rng(seed)
    x = s.x + rng.normal(0, 0.02, s.x.shape)
    world = np.zeros_like(m.seg_local)
    m.place_walls(0.0, world)
    grid = wall_segment_grid(m.seg_local, m.seg_wall, len(m.wall_w), 2 * s.radius.max() + skin)
    cap = n * len(m.seg_local) + 1
    z = [np.zeros(n + 1, np.int64), np.zeros(cap, np.int64), np.zeros((cap, N_HIST))]
    zs = [np.zeros(n + 1, np.int64), np.zeros(cap, np.int64), np.zeros((cap, N_HIST))]

    def build(x):
        wg = WallGrid(world, m.wall_center, m.wall_w, m.wall_ramp, *grid)
        ok, _ = build_wall_list(x, s.radius, skin, 0.0, ListArrays(*z), ListArrays(*zs), wg)
        assert ok
        start, segs = z[0], z[1]
        return [(i, int(segs[q]), q) for i in range(n) for q in range(start[i], start[i + 1])]

    before = set()
    for i, sg, q in build(x):
        z[2][q] = (i, sg, i * sg + 0.5, 1.0)  # a row that names its candidate
        before.add((i, sg))
    after = build(x + rng.normal(0, 0.5 * s.radius.min(), x.shape))
    for i, sg, q in after:
        want = (i, sg, i * sg + 0.5, 1.0) if (i, sg) in before else (0.0,) * 4
        assert tuple(z[2][q]) == want


def test_pair_constants_follow_the_lists_through_rebuilds():
    """The force loop reads R*, m* and the rolling inertia of each listed pair from
    what ``forces.pair_constants`` made at the last build.  After a run of a
    polydisperse gas with many rebuilds, the run's last evaluation equals a fresh one
    (constants made now) at the same state, to round-off; with constants left from an
    earlier build, pairs would get another pair's R* and m* (errors of order one)."""
    rng = np.random.default_rng(7)
    ps = []
    for k in range(64):  # on a grid 12.5 mm apart, radii 2-6 mm, random velocities
        gx, gy = (k % 8 - 3.5) * 0.0125, (k // 8 - 3.5) * 0.0125
        ps.append(
            Particle(
                "steel",
                float(rng.uniform(0.002, 0.006)),
                (gx, gy),
                tuple(rng.normal(0.0, 1.0, 2)),
                float(rng.normal(0.0, 50.0)),
            )
        )
    mats = [steel(e=0.8, mu=0.3, mu_r=1e-3), steel("wall", e=0.8, mu=0.3, mu_r=1e-3)]
    sim = Simulation(
        scenario(
            mats,
            ps,
            [box(half=0.06)],
            gravity=(0.0, -9.81),
            integrator="velocity-verlet",
            tangential="coulomb",
            rolling="constant",
        )
    )
    sim.advance(20000)  # 0.2 s: falling, colliding, settling into a heap
    assert sim.books.stats[integ.S_REBUILDS] > 5
    assert sim.outputs.diag[0] > 5  # contacts in this state
    s, dt = sim.state, sim.dt
    # velocity Verlet evaluated the forces at x_{n+1} and v_n + a_n dt
    # = v_{n+1} - (a_{n+1} - a_n) dt/2 = v_{n+1} - b dt²/2 (b: the step's jerk)
    v, w = s.v - 0.5 * dt * dt * s.b, s.w - 0.5 * dt * dt * s.bb
    # (coulomb and constant rolling keep no spring: the state alone sets the forces)
    force, torque = sim.outputs.force.copy(), sim.outputs.torque.copy()
    compute_forces(
        sim.time,
        sim.time,
        *sim.force_args(s.x, v, w, np.zeros_like(s.x), np.zeros_like(s.w), sim.outputs.pstat[:0]),
        np.ones(sim.n_particles, np.bool_),
        False,
        np.empty((0, N_CACHE_PAIR)),
        np.empty((0, N_CACHE_WALL)),
    )
    scale = float(np.abs(force).max())
    np.testing.assert_allclose(sim.outputs.force, force, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(sim.outputs.torque, torque, rtol=0, atol=1e-9 * scale * 0.006)


def test_lists_keep_their_pair_constants_valid(tmp_path):
    """``ContactLists.pk`` is kept with the lists (made by every build of the pair
    list, not at every call of the time loop): after the first build, after buffers
    grown from a capacity of one pair, after a run with rebuilds, and after a
    checkpoint (written without it) is restored, it equals the constants made anew
    from the lists, for every listed pair."""
    from millsim.contact.forces import N_PAIRK, pair_constants
    from millsim.engine.scene import ContactLists
    from millsim.io import checkpoint

    def fresh(sim):
        c, s = sim.lists, sim.state
        pk = np.full((len(c.nb_j), N_PAIRK), np.nan)
        pair_constants(c.nb_start, c.nb_j, s.radius, s.mass, s.inertia, int(sim.model.model_r), pk)
        return pk[: c.nb_start[-1]]

    rng = np.random.default_rng(3)
    ps = [
        Particle(
            "steel",
            float(rng.uniform(0.002, 0.006)),
            ((k % 8 - 3.5) * 0.0125, (k // 8 - 3.5) * 0.0125),
            tuple(rng.normal(0.0, 1.0, 2)),
        )
        for k in range(64)
    ]
    mats = [steel(e=0.8, mu=0.3, mu_r=1e-3), steel("wall", e=0.8, mu=0.3, mu_r=1e-3)]
    sim = Simulation(
        scenario(
            mats,
            ps,
            [box(half=0.06)],
            gravity=(0.0, -9.81),
            integrator="velocity-verlet",
            rolling="epsd",
        )
    )
    sim.lists = ContactLists.empty(sim.n_particles, 1, 1)  # grown at the first build
    sim.advance(1)
    assert len(sim.lists.nb_j) > 1 and sim.lists.nb_start[-1] > 0
    np.testing.assert_array_equal(sim.lists.pk[: sim.lists.nb_start[-1]], fresh(sim))
    sim.advance(5000)
    assert sim.books.stats[integ.S_REBUILDS] > 3
    np.testing.assert_array_equal(sim.lists.pk[: sim.lists.nb_start[-1]], fresh(sim))
    checkpoint.save(sim, tmp_path / "ck.h5", {})
    other = Simulation(sim.scenario)
    checkpoint.restore(other, tmp_path / "ck.h5")
    assert other.lists.pk is not sim.lists.pk
    np.testing.assert_array_equal(other.lists.pk[: other.lists.nb_start[-1]], fresh(sim))


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(1, 150),
    ratio=st.sampled_from([1.0, 3.0, 10.0]),
    skin=st.floats(0.0, 0.01),
    nt=st.integers(2, 4),
    tight=st.booleans(),
)
def test_threaded_builds_equal_the_serial_ones(seed, n, ratio, skin, nt, tight):
    """``build_pair_list_parallel`` / ``build_wall_list_parallel`` (ranges of rows, each
    into its part of the scratch, then placed in order) give the serial build's lists,
    history and starts entry for entry, rebuilding over tagged history; with too little
    room they write nothing and ask for enough that the same build fits once grown."""
    from millsim.contact.cells import (
        build_pair_list_parallel,
        build_wall_list,
        build_wall_list_parallel,
        wall_segment_grid,
    )

    x, r = random_scene(seed, n, ratio)
    x2 = x + np.random.default_rng(seed).normal(0.0, 0.2 * r.min(), x.shape)

    def lists(cap, width):  # (start, keys, history), or the scratch of the same shapes
        return ListArrays(
            np.zeros(n + 1, np.int64), np.zeros(cap, np.int64), np.zeros((cap, width))
        )

    def tag(z):  # history rows that name their entry
        start, key, hist = z
        for i in range(n):
            for q in range(start[i], start[i + 1]):
                hist[q] = (i, key[q], i * key[q] + 0.5, 1.0)

    need = build_pair_list(x, r, skin, lists(1, N_HIST), lists(1, N_HIST))[1]
    if tight:  # room for exactly the list: a range may outgrow its part
        threaded = lists(max(need, 1), N_HIST)
        ok_t, k_t = build_pair_list_parallel(x, r, skin, threaded, lists(max(need, 1), N_HIST), nt)
        if ok_t:
            assert k_t == need
        else:  # nothing written, and enough asked for: the build fits once grown
            assert k_t >= need and not threaded[1].any()
            grown = lists(int(1.25 * k_t), N_HIST)
            assert build_pair_list_parallel(
                x, r, skin, grown, lists(int(1.25 * k_t), N_HIST), nt
            ) == (True, need)
    cap = nt * (40 * n + 16)  # (room in every part for the builds below)
    serial, threaded = lists(cap, N_HIST), lists(cap, N_HIST)
    assert build_pair_list(x, r, skin, serial, lists(cap, N_HIST)) == (True, need)
    assert build_pair_list_parallel(x, r, skin, threaded, lists(cap, N_HIST), nt) == (True, need)
    tag(serial)
    tag(threaded)
    assert build_pair_list(x2, r, skin, serial, lists(cap, N_HIST))[0]
    assert build_pair_list_parallel(x2, r, skin, threaded, lists(cap, N_HIST), nt)[0]
    k = serial[0][n]
    assert np.array_equal(serial[0], threaded[0])
    assert np.array_equal(serial[1][:k], threaded[1][:k])
    assert np.array_equal(serial[2][:k], threaded[2][:k])

    # walls: the scene of the wall tests, rotated walls
    sim = scene_sim(seed, min(n, 60), "mindlin", "constant", True, 2.0)
    s, m = sim.state, sim.model
    nw = sim.n_particles
    xw = s.x + np.random.default_rng(seed).normal(0, 0.02, s.x.shape)
    world = np.zeros_like(m.seg_local)
    m.place_walls(0.3, world)
    grid = wall_segment_grid(m.seg_local, m.seg_wall, len(m.wall_w), 2 * s.radius.max() + skin)
    wcap = nt * nw * len(m.seg_local) + 1  # (room for every candidate in each range's part)

    def wl(cap):
        return ListArrays(
            np.zeros(nw + 1, np.int64), np.zeros(cap, np.int64), np.zeros((cap, N_HIST))
        )

    ws, wt = wl(wcap), wl(wcap)
    wg = WallGrid(world, m.wall_center, m.wall_w, m.wall_ramp, *grid)
    assert build_wall_list(xw, s.radius, skin, 0.3, ws, wl(wcap), wg)[0]
    assert build_wall_list_parallel(xw, s.radius, skin, 0.3, wt, wl(wcap), wg, nt)[0]
    for z in (ws, wt):
        start, key, hist = z
        for i in range(nw):
            for q in range(start[i], start[i + 1]):
                hist[q] = (i, key[q], i * key[q] + 0.5, 1.0)
    xw2 = xw + np.random.default_rng(seed + 1).normal(0, 0.005, xw.shape)
    assert build_wall_list(xw2, s.radius, skin, 0.3, ws, wl(wcap), wg)[0]
    assert build_wall_list_parallel(xw2, s.radius, skin, 0.3, wt, wl(wcap), wg, nt)[0]
    kw = ws[0][nw]
    assert np.array_equal(ws[0], wt[0])
    assert np.array_equal(ws[1][:kw], wt[1][:kw]) and np.array_equal(ws[2][:kw], wt[2][:kw])


@SETTINGS
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(8, 30),
    tangential=st.sampled_from(["mindlin", "mindlin-deresiewicz"]),
    rolling=st.sampled_from(["constant", "epsd"]),
)
def test_verlet_mode_forms_the_motion_the_plain_loop_is_given(seed, n, tangential, rolling):
    """In MODE_VERLET the force loop gets the half-step v, ω and a_n, α_n and forms the
    dashpots' velocity v + a dt/2 (ω likewise) and the displacement v dt itself
    (``forces.motion``): its forces, moments, wall moments and trial history equal
    those of the plain loop given these, to round-off (walls turning, springs loaded)."""
    from millsim.contact.forces import MODE_PLAIN, MODE_VERLET, _forces_kernel, model_codes

    sim = scene_sim(seed, n, tangential, rolling, True, 2.0)
    sim.sample()  # builds the lists
    s, c = sim.state, sim.lists
    rng = np.random.default_rng(seed)
    c.hist[:] = rng.normal(0.0, 1e-6, c.hist.shape)  # springs from an earlier step
    c.hist[:, 2] = np.abs(c.hist[:, 2]) + 1e-6  # (H_DMAX > 0: in contact before)
    v, a = rng.normal(0.0, 0.5, (n, 2)), rng.normal(0.0, 1e3, (n, 2))
    w, al = rng.normal(0.0, 50.0, n), rng.normal(0.0, 1e5, n)
    h, dt = 0.5 * sim.dt, sim.dt
    t = 0.01
    out = []
    for mode, motion in (
        (MODE_PLAIN, (v + h * a, w + h * al, dt * v, dt * w)),
        (MODE_VERLET, (v, w, a, al)),
    ):
        args = sim.force_args(s.x, *motion, sim.outputs.pstat[:0])
        _forces_kernel(*model_codes(sim.model), mode)(
            t + dt,
            t,
            *args,
            Incremental(
                np.ones(n, np.bool_),
                False,
                np.empty((0, N_CACHE_PAIR)),
                np.empty((0, N_CACHE_WALL)),
                np.zeros(0, np.int64),
            ),
        )
        out.append(
            (
                sim.outputs.force.copy(),
                sim.outputs.torque.copy(),
                sim.outputs.wall_torque.copy(),
                c.hist_t.copy(),
                c.whist_t.copy(),
            )
        )
    scale = float(np.abs(out[0][0]).max()) + 1e-30
    assume(sim.outputs.diag[0] > 0)  # (a scene with contacts)
    for k, (p, q) in enumerate(zip(*out, strict=True)):
        tol = 1e-9 * (float(np.abs(p).max()) + 1e-30) if k > 2 else 1e-9 * scale
        np.testing.assert_allclose(q, p, rtol=1e-9, atol=tol, err_msg=str(k))
