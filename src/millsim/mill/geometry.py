"""The mill's shell: the shell and lifter polygon, the critical speed, and the charge
placed in it (docs/model.md §3, docs/mill.md).

The shell with its liner is one closed polygon wall rotating counter-clockwise about
the mill axis.  The critical speed is n_c = (1/2π) sqrt(2 g / (D - d)) rev/s (d the
largest charge diameter), so Ω = φ_c sqrt(2 g / (D - d)) rad/s.  The charge is placed
on a hexagonal grid from the bottom up without overlap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from millsim.errors import ScenarioError
from millsim.geometry import distance_to_polygon, inside_polygon
from millsim.scenario.mill import Charge, MillSpec, _number_fractions

if TYPE_CHECKING:
    from millsim.scenario.spec import Scenario

MAX_DEFAULT_SEGMENTS = 20000  # the automatic segment count stops here (tiny balls, big mill)


@dataclass
class MillGeometry:
    vertices: np.ndarray  # (V, 2) relative to the axis, body frame at angle 0 [m]
    kinds: np.ndarray  # (V,) segment kind: 0 shell, 1 lifter (segment from vertex k to k+1)
    radius: float  # inner shell radius D/2 [m]
    inner_radius: float  # radius of the lifter tops (or the liner's innermost point) [m]


# ------------------------------------------------------------------ geometry
def critical_omega(diameter: float, d: float, g: float) -> float:
    """Ω_c = sqrt(2 g / (D - d)) [rad/s]: the outermost ball just centrifuges."""
    return math.sqrt(2.0 * g / (diameter - d))


def default_segments(radius: float, r_min: float) -> int:
    """Smallest segment count whose chord sag R(1 - cos(π/n)) is below 1 % of r_min
    (at most MAX_DEFAULT_SEGMENTS)."""
    n = math.pi / math.acos(1.0 - 0.01 * r_min / radius)
    return min(max(16, math.ceil(n)), MAX_DEFAULT_SEGMENTS)


def _face_base(top: np.ndarray, direction: np.ndarray, radius: float) -> np.ndarray:
    """Where the face line top + s·direction (s > 0) meets the shell circle."""
    b = float(top @ direction)
    c = float(top @ top) - radius * radius
    a = float(direction @ direction)
    s = (-b + math.sqrt(b * b - a * c)) / a
    return top + s * direction


def shell_polygon(spec: MillSpec, r_min: float) -> MillGeometry:
    """The shell (circle of ``segments`` chords) with its lifters, or the given liner."""
    radius = 0.5 * spec.diameter
    if spec.liner is not None:
        v = np.asarray(spec.liner, float)
        return MillGeometry(
            v, np.zeros(len(v), np.int64), radius, float(np.linalg.norm(v, axis=1).min())
        )
    nseg = default_segments(radius, r_min) if spec.segments == "auto" else int(spec.segments)
    if spec.lifters is None or spec.lifters.count == 0:
        phi = 2 * np.pi * np.arange(nseg) / nseg
        v = radius * np.column_stack([np.cos(phi), np.sin(phi)])
        return MillGeometry(v, np.zeros(nseg, np.int64), radius, radius)
    lf = spec.lifters
    tan = math.tan(math.radians(lf.face_angle))
    verts: list[np.ndarray] = []
    kinds: list[int] = []
    bars = []
    for k in range(lf.count):
        phi = 2 * math.pi * k / lf.count
        u = np.array([math.cos(phi), math.sin(phi)])  # centre line, outwards
        p = np.array([-math.sin(phi), math.cos(phi)])  # counter-clockwise tangent
        top_m = (radius - lf.height) * u - 0.5 * lf.width * p  # trailing top corner
        top_p = (radius - lf.height) * u + 0.5 * lf.width * p  # leading top corner
        base_m = _face_base(top_m, u - tan * p, radius)
        base_p = _face_base(top_p, u + tan * p, radius)
        bars.append((base_m, top_m, top_p, base_p))
    ang = [(math.atan2(b[0][1], b[0][0]), math.atan2(b[3][1], b[3][0])) for b in bars]
    for k, (base_m, top_m, top_p, base_p) in enumerate(bars):
        verts += [base_m, top_m, top_p, base_p]
        kinds += [1, 1, 1, 0]  # the base_p → next arc segment is shell
        # shell arc from this bar's leading base to the next bar's trailing base
        a0 = ang[k][1]
        a1 = ang[(k + 1) % lf.count][0]
        while a1 <= a0:
            a1 += 2 * math.pi
        steps = max(1, math.ceil((a1 - a0) / (2 * math.pi / nseg)))
        for j in range(1, steps):
            a = a0 + (a1 - a0) * j / steps
            verts.append(np.array([radius * math.cos(a), radius * math.sin(a)]))
            kinds.append(0)
    return MillGeometry(np.array(verts), np.array(kinds, np.int64), radius, radius - lf.height)


def charge_radii(charge: Charge, total: int, rng: np.random.Generator) -> np.ndarray:
    """The radii [m] of ``total`` particles of one charge entry."""
    if charge.diameter_range is not None:
        lo, hi = charge.diameter_range
        return 0.5 * rng.uniform(lo, hi, total)
    d = np.asarray(charge.diameters, float)
    num = _number_fractions(charge)
    counts = np.floor(num * total).astype(int)
    rest = total - counts.sum()
    counts[np.argsort(-(num * total - counts))[:rest]] += 1
    radii = np.repeat(0.5 * d, counts)
    rng.shuffle(radii)
    return radii


def place_charge(
    radii: np.ndarray,
    geom: MillGeometry,
    gravity: np.ndarray,
    obstacles: list[np.ndarray] = (),
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Positions (relative to the axis) on a hexagonal grid, lowest first, clear of the
    liner and outside the ``obstacles`` (polygons relative to the axis: the scenario's
    [[walls]] inside the mill).

    With ``rng`` (the run's seed) the placement is a draw, so that seeds give
    independent replicas of one charge however many sizes it has: the grid is shifted
    sideways by a uniform fraction of its pitch (kept only if the charge still fits;
    the room on the grid changes with the shift) and every particle is moved by a
    uniform draw within its grid cell's slack, 0.45 (pitch − 2 r_max), which keeps every
    pair and every wall clear."""
    if len(radii) == 0:
        return np.zeros((0, 2))
    pitch = 2.0 * radii.max() * 1.02
    down = gravity / (np.linalg.norm(gravity) or 1.0)
    if not np.any(gravity):
        down = np.array([0.0, -1.0])
    side = np.array([-down[1], down[0]])
    shifts = [0.0] if rng is None else [float(rng.uniform(0.0, pitch)), 0.0]
    for shift in shifts:
        pts = _grid_points(geom, obstacles, radii.max(), pitch, down, side, shift)
        if len(pts) >= len(radii):
            break
    if len(pts) < len(radii) and radii.min() < TIER * radii.max():
        return _place_tiers(radii, geom, obstacles, down, side, rng)
    order = np.lexsort((pts @ side, -(pts @ down)))
    if len(order) < len(radii):
        raise ScenarioError(
            "charge",
            f"{len(radii)} particles",
            f"the charge does not fit in the mill: room for {len(order)} on the "
            "placement grid; lower fill_fraction or count",
        )
    pos = pts[order[: len(radii)]]
    return _jitter(pos, pitch, radii.max(), rng)


TIER = 0.5  # a charge with sizes this far apart may be placed size tier by size tier


def _jitter(pos: np.ndarray, pitch: float, r_max: float, rng) -> np.ndarray:
    """Each point moved by a uniform draw within its grid cell's slack (none without
    ``rng``)."""
    if rng is None:
        return pos
    slack = 0.45 * (pitch - 2.0 * r_max)
    ang = rng.uniform(0.0, 2.0 * math.pi, len(pos))
    rad = slack * np.sqrt(rng.uniform(0.0, 1.0, len(pos)))
    return pos + rad[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])


def _place_tiers(radii, geom, obstacles, down, side, rng) -> np.ndarray:
    """A charge of sizes far apart that does not fit on the grid of its largest (balls
    and fine ore): the sizes in tiers, each within a factor 1/TIER of its largest, the
    coarsest first on a grid of its own pitch, lowest first; each finer tier on its own
    finer grid, clear of the particles already placed (the charge then settles, the
    fine ones into the voids of the coarse)."""
    order = np.argsort(-radii, kind="stable")
    pos = np.zeros((len(radii), 2))
    placed_x, placed_r = np.zeros((0, 2)), np.zeros(0)
    k = 0
    while k < len(order):
        r_top = radii[order[k]]
        tier = order[k:][radii[order[k:]] >= TIER * r_top]
        pitch = 2.0 * r_top * 1.02
        shift = 0.0 if rng is None else float(rng.uniform(0.0, pitch))
        pts = _grid_points(geom, obstacles, r_top, pitch, down, side, shift)
        if len(placed_r):
            d = np.linalg.norm(pts[:, None, :] - placed_x[None, :, :], axis=2)
            pts = pts[np.all(d > (placed_r[None, :] + r_top) * 1.02 + pitch, axis=1)]
        if len(pts) < len(tier):
            raise ScenarioError(
                "charge",
                f"{len(radii)} particles",
                f"the charge does not fit in the mill: room for {len(pts)} of its "
                f"{len(tier)} particles of {2 * TIER * r_top:.3g}-{2 * r_top:.3g} m on "
                "their placement grid above the larger ones; lower fill_fraction or count",
            )
        sel = pts[np.lexsort((pts @ side, -(pts @ down)))[: len(tier)]]
        pos[tier] = _jitter(sel, pitch, r_top, rng)
        placed_x = np.vstack([placed_x, pos[tier]])
        placed_r = np.concatenate([placed_r, radii[tier]])
        k += len(tier)
    return pos


def _grid_points(
    geom: MillGeometry,
    obstacles: list[np.ndarray],
    r_max: float,
    pitch: float,
    down: np.ndarray,
    side: np.ndarray,
    shift: float,
) -> np.ndarray:
    """The hexagonal grid's points (pitch [m], shifted by ``shift`` [m] sideways) inside
    the shell, clear of the liner and the obstacles by 1.02 r_max."""
    r = geom.radius
    n_side = int(2 * r / pitch) + 2
    rows = int(2 * r / (pitch * math.sqrt(3) / 2)) + 2
    jj, ii = np.meshgrid(np.arange(rows), np.arange(-n_side, n_side + 1), indexing="ij")
    h = (-r + jj * pitch * math.sqrt(3) / 2).reshape(-1, 1)  # height along -down
    s = ((ii + 0.5 * (jj % 2)) * pitch + shift).reshape(-1, 1)
    pts = -down * h + side * s
    pts = pts[np.linalg.norm(pts, axis=1) < r]
    ok = inside_polygon(pts, geom.vertices)
    pts = pts[ok]
    pts = pts[distance_to_polygon(pts, geom.vertices) > r_max * 1.02]
    for poly in obstacles:
        pts = pts[~inside_polygon(pts, poly)]
        pts = pts[distance_to_polygon(pts, poly) > r_max * 1.02]
    return pts


def mill_omega(scn: Scenario, d_max: float) -> float:
    """Target angular velocity of the shell [rad/s], counter-clockwise."""
    spec = scn.mill
    if spec.rpm is not None:
        return spec.rpm * 2 * math.pi / 60.0
    g = float(np.linalg.norm(scn.simulation.gravity))
    return spec.speed_fraction * critical_omega(spec.diameter, d_max, g)
