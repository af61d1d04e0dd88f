"""Slow, obvious references for the fast code: all pairs, all wall features, plain Python.

They call the same contact laws (as plain Python through ``py_func``) so that a
difference points at detection, geometry, bookkeeping or the compiled loop.
"""

from __future__ import annotations

import math

import numpy as np

from millsim.contact import models
from millsim.contact.pairs import P_CN, P_CT, P_DF, P_ESTAR, P_GSTAR, P_KN, P_MD, P_MU_R, P_MU_S
from millsim.engine.records import Contact


def all_pairs_within(x: np.ndarray, radius: np.ndarray, gap: float) -> set[tuple[int, int]]:
    """Every pair (i < j) whose surface gap is below ``gap``."""
    out = set()
    for i in range(len(x)):
        for j in range(i + 1, len(x)):
            if math.dist(x[i], x[j]) - radius[i] - radius[j] < gap:
                out.add((i, j))
    return out


def wall_points(px, py, segs):
    """Contact features of a closed polygon (rows x0,y0,x1,y1): segment interiors and the
    vertices whose region holds p (beyond the end of one edge, before the next)."""
    n = len(segs)
    pts = []
    for s in range(n):
        x0, y0, x1, y1 = segs[s]
        ex, ey = x1 - x0, y1 - y0
        u = ((px - x0) * ex + (py - y0) * ey) / (ex * ex + ey * ey)
        if 0.0 < u < 1.0:
            pts.append((x0 + u * ex, y0 + u * ey))
    for s in range(n):  # vertex s+1: end of edge s, start of edge s+1
        a, b = segs[s], segs[(s + 1) % n]
        ua = ((px - a[0]) * (a[2] - a[0]) + (py - a[1]) * (a[3] - a[1])) / (
            (a[2] - a[0]) ** 2 + (a[3] - a[1]) ** 2
        )
        ub = ((px - b[0]) * (b[2] - b[0]) + (py - b[1]) * (b[3] - b[1])) / (
            (b[2] - b[0]) ** 2 + (b[3] - b[1]) ** 2
        )
        if ua >= 1.0 and ub <= 0.0:
            pts.append((a[2], a[3]))
    return pts


def tparams(p):
    """The tangential slot's parameters of a pair-table row (``models.tangential_force``)."""
    return p[P_GSTAR], p[P_CT], p[P_DF], p[P_MU_S], p[P_MD]


def forces(sim, t=0.0):
    """Force (N,2), torque (N,) and wall torques at the current state, fresh contacts
    (no spring history, no displacement in the step), walls at angle φ(t)."""
    s, m = sim.state, sim.model
    n = len(s.radius)
    f = s.mass[:, None] * m.gravity[None, :]
    tq = np.zeros(n)
    wt = np.zeros(len(m.wall_w))
    tf, rf = models.tangential_force.py_func, models.rolling_moment.py_func
    nf = models.normal_force.py_func
    dt = sim.dt
    for i in range(n):
        for j in range(i + 1, n):
            e = s.x[j] - s.x[i]
            d = float(np.hypot(*e))
            delta = s.radius[i] + s.radius[j] - d
            if delta <= 0:
                continue
            nn = e / d
            tt = np.array([-nn[1], nn[0]])
            li, lj = s.radius[i] - delta / 2, s.radius[j] - delta / 2
            vrel = s.v[i] - s.v[j]
            vn = vrel @ nn
            vt = vrel @ tt + s.w[i] * li + s.w[j] * lj
            rstar = s.radius[i] * s.radius[j] / (s.radius[i] + s.radius[j])
            mstar = s.mass[i] * s.mass[j] / (s.mass[i] + s.mass[j])
            p = m.pair[s.mat[i], s.mat[j]]
            ca = math.sqrt(rstar * delta)
            fn, _, sn, _ = nf(
                m.model_n, delta, vn, ca, math.sqrt(ca * mstar), mstar, p[P_ESTAR], p[P_KN], p[P_CN]
            )
            mt = 1 / (
                1 / s.mass[i]
                + 1 / s.mass[j]
                + s.radius[i] ** 2 / s.inertia[i]
                + s.radius[j] ** 2 / s.inertia[j]
            )
            ieff = 1 / (1 / s.inertia[i] + 1 / s.inertia[j])
            ai = s.inertia[i] + s.mass[i] * s.radius[i] ** 2
            aj = s.inertia[j] + s.mass[j] * s.radius[j] ** 2
            cc = Contact(
                delta,
                vn,
                vt,
                0.0,
                0.0,
                s.w[i] - s.w[j],
                rstar,
                mstar,
                mt,
                ieff,
                1 / (1 / ai + 1 / aj),
                0.0,
                0.0,
            )
            ft, _ = tf(m.model_t, cc, fn, ca, math.sqrt(ca * mstar), tparams(p), m.v_reg, dt)
            mr, _ = rf(m.model_r, cc, fn, sn, p[P_MU_R], m.eta_r, dt)
            fi = -fn * nn + ft * tt
            f[i] += fi
            f[j] -= fi
            tq[i] += li * ft + mr
            tq[j] += lj * ft - mr
    from millsim.contact.walls import wall_angle, wall_omega

    for w in range(len(m.wall_w)):
        phi = wall_angle.py_func(t, m.wall_w[w], m.wall_ramp[w])
        om = wall_omega.py_func(t, m.wall_w[w], m.wall_ramp[w])
        rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
        c = m.wall_center[w]
        local = m.seg_local[m.seg_wall == w]
        segs = np.hstack([c + local[:, :2] @ rot.T, c + local[:, 2:] @ rot.T])
        for i in range(n):
            for q in wall_points(s.x[i, 0], s.x[i, 1], segs):
                e = np.array(q) - s.x[i]
                d = float(np.hypot(*e))
                delta = s.radius[i] - d
                if delta <= 0 or d == 0:
                    continue
                nn = e / d
                tt = np.array([-nn[1], nn[0]])
                lv = np.array(q) - c
                vwall = om * np.array([-lv[1], lv[0]])
                vrel = s.v[i] - vwall
                vn = vrel @ nn
                vt = vrel @ tt + s.w[i] * d
                p = m.pair[s.mat[i], m.wall_mat[w]]
                r, mi, ii = s.radius[i], s.mass[i], s.inertia[i]
                ca = math.sqrt(r * delta)
                fn, _, sn, _ = nf(
                    m.model_n, delta, vn, ca, math.sqrt(ca * mi), mi, p[P_ESTAR], p[P_KN], p[P_CN]
                )
                cc = Contact(
                    delta,
                    vn,
                    vt,
                    0.0,
                    0.0,
                    s.w[i] - om,
                    r,
                    mi,
                    1 / (1 / mi + r * r / ii),
                    ii,
                    ii + mi * r * r,
                    0.0,
                    0.0,
                )
                ft, _ = tf(m.model_t, cc, fn, ca, math.sqrt(ca * mi), tparams(p), m.v_reg, dt)
                mr, _ = rf(m.model_r, cc, fn, sn, p[P_MU_R], m.eta_r, dt)
                fi = -fn * nn + ft * tt
                f[i] += fi
                tq[i] += d * ft + mr
                wt[w] -= lv[0] * fi[1] - lv[1] * fi[0] + mr
    return f, tq, wt
