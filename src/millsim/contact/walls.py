"""Wall kinematics and point–segment geometry (docs/model.md §3).

Walls are closed polygons rotating rigidly about a centre c with a prescribed
angular velocity Ω(t): constant, or a linear ramp from 0 reaching Ω at
``ramp_time``.  Segment endpoints are kept in the wall's body frame relative to
c; world coordinates at time t are c + R(φ(t)) p.
"""

from __future__ import annotations

import math

from millsim.config import jit_kernel


@jit_kernel
def wall_angle(t, omega, ramp):
    """Rotation angle φ(t) [rad] of a wall whose speed ramps linearly to ``omega``."""
    if ramp <= 0.0:
        return omega * t
    if t < ramp:
        return 0.5 * omega * t * t / ramp
    return omega * (t - 0.5 * ramp)


@jit_kernel
def wall_omega(t, omega, ramp):
    """Angular velocity Ω(t) [rad/s] of a ramped wall."""
    if ramp <= 0.0 or t >= ramp:
        return omega
    return omega * t / ramp


@jit_kernel
def place_segments(t, seg_local, seg_wall, wall_center, wall_w, wall_ramp, seg_world):
    """World coordinates of every segment at time t into ``seg_world[s] = (x0,y0,x1,y1)``."""
    prev = -1
    c = si = cx = cy = 0.0
    for s in range(seg_local.shape[0]):
        w = seg_wall[s]
        if w != prev:  # one cos/sin per run of a wall's (contiguous) segments
            phi = wall_angle(t, wall_w[w], wall_ramp[w])
            c = math.cos(phi)
            si = math.sin(phi)
            cx, cy = wall_center[w, 0], wall_center[w, 1]
            prev = w
        for e in range(2):
            lx, ly = seg_local[s, 2 * e], seg_local[s, 2 * e + 1]
            seg_world[s, 2 * e] = cx + c * lx - si * ly
            seg_world[s, 2 * e + 1] = cy + si * lx + c * ly


@jit_kernel
def segment_parameter(px, py, seg_world, s):
    """Projection parameter of point p on segment s (0 at its start, 1 at its end)."""
    x0, y0 = seg_world[s, 0], seg_world[s, 1]
    ex, ey = seg_world[s, 2] - x0, seg_world[s, 3] - y0
    return ((px - x0) * ex + (py - y0) * ey) / (ex * ex + ey * ey)


@jit_kernel
def contact_point(px, py, seg_world, s, seg_next):
    """Contact point of a particle at p with segment s, or ok=False.

    The nearest point of the segment is its interior point or its end vertex.  A
    vertex is shared by two segments: it belongs to the segment it ends, and only
    when p lies in the vertex's own region (beyond the end of s and before the
    start of the next segment), so that a convex corner is counted once and a
    concave corner never adds a spurious vertex contact.  Returns (ok, qx, qy).
    """
    u = segment_parameter(px, py, seg_world, s)
    if u <= 0.0:
        return False, 0.0, 0.0
    if u < 1.0:
        x0, y0 = seg_world[s, 0], seg_world[s, 1]
        return True, x0 + u * (seg_world[s, 2] - x0), y0 + u * (seg_world[s, 3] - y0)
    if segment_parameter(px, py, seg_world, seg_next[s]) > 0.0:
        return False, 0.0, 0.0
    return True, seg_world[s, 2], seg_world[s, 3]


@jit_kernel
def segment_distance2(px, py, seg_world, s):
    """Squared distance from p to segment s (endpoints included) [m²]."""
    u = min(max(segment_parameter(px, py, seg_world, s), 0.0), 1.0)
    x0, y0 = seg_world[s, 0], seg_world[s, 1]
    qx = x0 + u * (seg_world[s, 2] - x0)
    qy = y0 + u * (seg_world[s, 3] - y0)
    return (px - qx) ** 2 + (py - qy) ** 2
