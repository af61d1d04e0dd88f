"""Plane geometry in NumPy for the checks and the charge placement (not the hot loops):
point-in-polygon and point–segment distances, in blocks so that memory stays
O(block × vertices) however many points are asked."""

from __future__ import annotations

import numpy as np

BLOCK = 2_000_000  # point-vertex pairs per block


def point_segment_distance(x: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """(P, S) distances [m] from points (P, 2) to segments (S, 4) (one block: small P)."""
    a, b = seg[None, :, :2], seg[None, :, 2:]
    e = b - a
    d = x[:, None, :] - a
    den = np.maximum(np.sum(e * e, axis=2), 1e-300)
    u = np.clip(np.sum(d * e, axis=2) / den, 0.0, 1.0)
    return np.linalg.norm(d - u[..., None] * e, axis=2)


def distance_to_polygon(points: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """(P,) distance [m] of each point to the closed polygon ``verts`` (V, 2)."""
    p0 = verts[None, :, :]
    e = np.roll(verts, -1, axis=0)[None, :, :] - p0
    ee = np.sum(e * e, axis=2)
    out = np.empty(len(points))
    block = max(1, BLOCK // max(len(verts), 1))
    for s in range(0, len(points), block):
        x = points[s : s + block, None, :]
        u = np.clip(np.sum((x - p0) * e, axis=2) / ee, 0.0, 1.0)
        near = p0 + u[..., None] * e
        out[s : s + block] = np.min(np.linalg.norm(x - near, axis=2), axis=1)
    return out


def inside_polygon(points: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Point-in-polygon by the crossing rule, in blocks of points (memory O(block × V))."""
    out = np.zeros(len(points), bool)
    q = np.roll(verts, -1, axis=0)
    x0, y0, x1, y1 = verts[:, 0], verts[:, 1], q[:, 0], q[:, 1]
    block = max(1, BLOCK // max(len(verts), 1))
    for s in range(0, len(points), block):
        x, y = points[s : s + block, 0][:, None], points[s : s + block, 1][:, None]
        cond = (y0 > y) != (y1 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        out[s : s + block] = np.sum(cond & (x < xc), axis=1) % 2 == 1
    return out
