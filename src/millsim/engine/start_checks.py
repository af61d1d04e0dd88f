"""Checks of a built scene before its first step: what a scenario's keys cannot show
one by one.  Each raises ``ScenarioError`` naming the key to change."""

from __future__ import annotations

import math

import numpy as np

from millsim.contact.forces import contact_energy
from millsim.engine.scene import Model, State
from millsim.errors import ScenarioError
from millsim.geometry import BLOCK, inside_polygon, point_segment_distance

# No point of the scene may move more than this fraction of the smallest radius in one
# step: a wall turning faster would pass through particles between two steps.
MAX_MOTION_PER_STEP = 0.1
# A particle may start pressed into a wall by an overlap storing at most this fraction
# of its own energy scale (``check_particles_in_scene``).
MAX_START_ENERGY = 0.01
# Above this many steps a run gets a warning with its estimated wall time.
STEPS_WARNING = 1e8
# Particle-steps per second on one thread used for that estimate (docs/benchmarks.md).
RATE_ESTIMATE = 2e7


def world_segments(model: Model) -> np.ndarray:
    """(S, 4) segment endpoints at t = 0 (every wall at angle 0) [m]."""
    c = model.wall_center[model.seg_wall]
    return model.seg_local + np.hstack([c, c])


def start_energy_scale(
    model: Model, mass: float, radius: float, v: np.ndarray, spin: float
) -> float:
    """E_ref = ½ m v² + ½ I ω² + m |g| r [J]: the energy scale of a particle's own motion
    and weight, against which an overlap it starts with is judged."""
    g = float(np.hypot(*model.gravity))
    return 0.5 * mass * float(v @ v) + 0.2 * mass * radius**2 * spin**2 + mass * g * radius


def check_particles_in_scene(
    model: Model,
    state: State,
    first: int,
    bounds: np.ndarray,
    wall_names: list[str],
    shell: int | None,
) -> None:
    """The explicit particles (rows ``first``: of the state, ``[[particles]]`` in order)
    start inside the domain ``bounds`` (x0, x1, y0, y1), inside the mill shell (wall
    ``shell``) if any, and clear of every wall segment.  Touching is allowed, and so is a
    start pressed into a wall whose spring energy (Hertz: U = 8/15 E* √r δ^{5/2}) is at most
    MAX_START_ENERGY of the particle's own energy scale (``start_energy_scale``): a ball
    put down at its resting overlap under gravity, or carried round a drum at its
    centripetal overlap, stores ~1e-4 of it; an overlap that would throw the particle
    off is refused."""
    x, radius, mass, mat, v, w = state.x, state.radius, state.mass, state.mat, state.v, state.w
    xs, rs, ms, mats = x[first:], radius[first:], mass[first:], mat[first:]
    vs, ws = v[first:], w[first:]
    if not len(rs):
        return
    out = (
        (xs[:, 0] < bounds[0])
        | (xs[:, 0] > bounds[1])
        | (xs[:, 1] < bounds[2])
        | (xs[:, 1] > bounds[3])
    )
    if np.any(out):
        k = int(np.argmax(out))
        b = bounds
        raise ScenarioError(
            f"particles[{k}].position",
            xs[k].tolist(),
            f"outside the domain around the walls, x in [{b[0]:.4g}, "
            f"{b[1]:.4g}] m, y in [{b[2]:.4g}, {b[3]:.4g}] m: it would leave at "
            "once",
        )
    seg = world_segments(model)
    if len(seg):
        block = max(1, BLOCK // len(seg))
        for s in range(0, len(rs), block):
            dist = point_segment_distance(xs[s : s + block], seg)
            gap = dist - rs[s : s + block, None]
            for i, j in np.argwhere(gap < -1e-9 * rs[s : s + block, None]):
                k = s + int(i)
                w = int(model.seg_wall[j])
                u = contact_energy(
                    model.pair,
                    int(mats[k]),
                    int(model.wall_mat[w]),
                    float(-gap[i, j]),
                    float(rs[k]),
                )
                ref = start_energy_scale(model, ms[k], rs[k], vs[k], ws[k])
                if u > MAX_START_ENERGY * ref:
                    raise ScenarioError(
                        f"particles[{k}].position",
                        xs[k].tolist(),
                        f"overlaps {wall_names[w]} by {-gap[i, j]:.3g} m at "
                        f"t = 0, storing {u:.3g} J that would be released at "
                        f"once (more than {MAX_START_ENERGY:.0%} of the "
                        f"particle's own energy scale, {ref:.3g} J); start it "
                        "clear of the wall",
                    )
    if shell is not None:
        sel = model.seg_wall == shell
        verts = model.seg_local[sel, :2] + model.wall_center[shell]
        ok = inside_polygon(xs, verts)
        if not np.all(ok):
            k = int(np.argmin(ok))
            raise ScenarioError(
                f"particles[{k}].position",
                xs[k].tolist(),
                "outside the mill shell; particles of a mill start inside it",
            )


def check_motion(dt: float, auto: bool, speed: float, r_min: float) -> float:
    """The step [s] bounded so that no point moving at ``speed`` [m/s] goes further than
    MAX_MOTION_PER_STEP × ``r_min`` [m] in one step: an automatic step is shortened, a
    given one that breaks the bound is refused."""
    if speed <= 0 or not math.isfinite(r_min):
        return dt
    limit = MAX_MOTION_PER_STEP * r_min / speed
    if dt <= limit:
        return dt
    if auto:
        return limit
    raise ScenarioError(
        "simulation.dt",
        dt,
        f"points of the scene move at up to {speed:.3g} m/s (walls' tips and "
        f"particles), {speed * dt:.3g} m per step, more than "
        f"{MAX_MOTION_PER_STEP:g} of the smallest radius {r_min:g} m: dt must "
        f"be at most {limit:.3g} s",
    )


def check_wall_speeds(model: Model, wall_names: list[str], max_speed: float) -> None:
    """A wall's tip speed |Ω| r_max [m/s] may not exceed ``max_speed``."""
    for k in range(len(model.wall_w)):
        tip = abs(float(model.wall_w[k])) * float(model.wall_rmax[k])
        if tip > max_speed:
            key = (
                f"{wall_names[k]}.angular_velocity"
                if wall_names[k].startswith("walls[")
                else "mill.speed_fraction"
            )
            raise ScenarioError(
                key,
                float(model.wall_w[k]),
                f"its tip {float(model.wall_rmax[k]):.3g} m from the centre "
                f"would move at {tip:.3g} m/s; at most {max_speed:g} m/s "
                "is allowed",
            )


def steps_warning(steps: float, n: int, dt: float) -> str | None:
    """A warning for a run of more than STEPS_WARNING steps, with its estimated time."""
    if steps <= STEPS_WARNING:
        return None
    hours = steps * max(n, 1) / RATE_ESTIMATE / 3600.0
    return (
        f"the run takes {steps:.3g} steps of dt = {dt:.3g} s (about {hours:.3g} h at "
        f"{RATE_ESTIMATE:.0e} particle-steps/s): check the smallest particle and "
        "simulation.duration"
    )
