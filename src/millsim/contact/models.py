"""Contact laws: one small pure function per model, one registry row per name.

Every law takes scalars in the contact's local frame (n from particle i towards
j or the wall, t = ẑ × n) and returns scalars; the compiled force loop, the slow
reference loop in ``tests/naive.py`` and the tests call the same functions.
Sign conventions (docs/model.md §2): ``vn > 0`` approaching; ``vt`` is the tangential
velocity of i's surface against j's; ``fn > 0`` is repulsive; ``ft`` is the
tangential force on i along t; ``m`` is the rolling moment on i (about ẑ).

Four slots, each a registry of names and a dispatcher: normal (``NORMAL``,
``normal_force``; each law also gives its elastic energy, ``normal_energy``, and its
contact time and deepest overlap, ``contact_time``, ``max_overlap``), damping
(``DAMPING``, ``damping_factor``: how a dashpot's coefficient follows from a spring's
stiffness and the restitution), tangential (``TANGENTIAL``, ``tangential_force``) and
rolling (``ROLLING``, ``rolling_moment``).  ``forces.contact_law`` calls the four for
one contact; pair and wall contacts both go through it.

To add a model: write its kernel here, add a branch to the slot's dispatcher, one row
to the slot's registry (``scenario/choices.py``, where a scenario's names are checked
without loading any kernel) and its analytic test (docs/adding_a_model.md).
"""

from __future__ import annotations

import math

from millsim.config import jit, jit_inline
from millsim.scenario.choices import DAMPING, NORMAL, ROLLING, TANGENTIAL

SQRT_5_6 = math.sqrt(5.0 / 6.0)
# The registries' codes the dispatchers branch on, by name (module constants: Numba
# compiles them in, so a branch costs what a literal's does).
HOOKE = NORMAL["hooke"]
MINDLIN = TANGENTIAL["mindlin"]
COULOMB = TANGENTIAL["coulomb"]
ROLLING_CONSTANT = ROLLING["constant"]
ROLLING_EPSD = ROLLING["epsd"]

# History columns kept per contact (committed once per step).
H_UT = 0  # tangential spring elongation [m]
H_MR = 1  # rolling spring moment [N m] (epsd)
H_DMAX = 2  # largest overlap reached in this contact [m] (0: not in contact)
H_VIMP = 3  # normal approach speed when the contact began [m/s]
N_HIST = 4


# ----------------------------------------------------------------- damping slot
# How the dashpot of a spring of tangent stiffness S follows from the restitution:
# c = f(β) sqrt(S m*), f the law's factor, β = ln e / sqrt(ln² e + π²) ≤ 0.


def damping_factor(law: int, beta: float) -> float:
    """f(β) [-] of the damping law ``law`` (a ``DAMPING`` code), c = f sqrt(S m*):

    - tsuji: f = -2 sqrt(5/6) β (Tsuji et al. 1992): restitution e exactly for a Hertz
      spring (Antypov & Elliott 2011), at any impact speed;
    - viscous: f = -2 β, the damping ratio ζ = -β of a linear oscillator: e exactly for
      a linear (Hooke) spring, e = exp(-π ζ / sqrt(1 - ζ²));
    - none: f = 0, elastic contacts (e = 1 whatever the materials say).
    """
    if law == DAMPING["tsuji"]:
        return -2.0 * SQRT_5_6 * beta
    if law == DAMPING["viscous"]:
        return -2.0 * beta
    return 0.0


@jit
def dashpot(factor: float, stiffness: float, mstar: float) -> float:
    """Dashpot coefficient c = f sqrt(S m*) [N s/m] (``damping_factor``: f [-]),
    ``stiffness`` S the contact's tangent stiffness [N/m], ``mstar`` m* [kg]. The
    damping force is -c v."""
    return factor * math.sqrt(stiffness * mstar)


# ------------------------------------------------------------------ normal slot
@jit
def normal_hertz(delta, vn, a, sam, estar, cn):
    """Hertz spring with its dashpot (docs/model.md §2).

    F_el = 4/3 E* sqrt(R*) δ^{3/2} = 4/3 E* a δ, S_n = 2 E* sqrt(R* δ) = 2 E* a,
    F_n  = F_el + c_n v_n (repulsive > 0; not clamped, so the contact ends at
    δ = 0 and the restitution equals e at any impact speed; Antypov & Elliott 2011).
    δ [m], v_n [m/s], a = sqrt(R* δ) [m], sam = sqrt(a m*) [(m kg)^½], E* [Pa],
    cn = f sqrt(2E*) (``damping_factor`` f), so that c_n = f sqrt(S_n m*) = cn sam.
    Returns (F_n, F_el, S_n, c_n).
    """
    sn = 2.0 * estar * a
    fel = (4.0 / 3.0) * estar * a * delta
    c = cn * sam
    # (cn v_n before sam, which comes last: one multiply-add after it)
    return fel + (cn * vn) * sam, fel, sn, c


@jit
def normal_hooke(delta, vn, sqm, kn, cn):
    """Linear (Hooke) spring with its dashpot (Cundall & Strack 1979).

    F_el = k_n δ, S_n = k_n, F_n = F_el + c_n v_n with c_n = f sqrt(k_n m*) = cn sqm
    (cn = f sqrt(k_n), sqm = sqrt(m*)).  k_n [N/m] is ``contact.normal_stiffness``.
    Not clamped (as ``normal_hertz``): with the viscous damping law the restitution is
    e exactly and the contact lasts π / sqrt(k_n/m* (1 - ζ²)).
    Returns (F_n, F_el, S_n, c_n).
    """
    fel = kn * delta
    c = cn * sqm
    return fel + c * vn, fel, kn, c


@jit_inline
def normal_force(model, delta, vn, a, sam, mstar, estar, kn, cn):
    """Dispatch on the normal model code of ``NORMAL`` (inlined into the loop):
    (F_n [N], F_el [N], S_n [N/m], c_n [N s/m])."""
    if model == HOOKE:
        return normal_hooke(delta, vn, math.sqrt(mstar), kn, cn)
    return normal_hertz(delta, vn, a, sam, estar, cn)


@jit
def hertz_energy(delta, rstar, estar):
    """Elastic energy stored in a Hertz contact, 8/15 E* sqrt(R*) δ^{5/2} [J]."""
    return (8.0 / 15.0) * estar * math.sqrt(rstar) * delta**2.5


@jit
def normal_energy(model, delta, rstar, estar, kn):
    """Elastic energy of the normal spring of law ``model`` at overlap δ [m] [J]:
    Hertz 8/15 E* sqrt(R*) δ^{5/2}, Hooke ½ k_n δ²."""
    if model == HOOKE:
        return 0.5 * kn * delta * delta
    return hertz_energy(delta, rstar, estar)


def contact_time(
    model: int, mstar: float, rstar: float, estar: float, kn: float, v: float
) -> float:
    """Duration [s] of an undamped impact at speed v [m/s] under law ``model``: Hertz
    2.87 (m*²/(R* E*² v))^{1/5} (Johnson 1985, §11.4), Hooke π sqrt(m*/k_n)."""
    if model == NORMAL["hooke"]:
        return math.pi * math.sqrt(mstar / kn)
    return 2.87 * (mstar**2 / (rstar * estar**2 * v)) ** 0.2


def max_overlap(model: int, mstar: float, rstar: float, estar: float, kn: float, v: float) -> float:
    """Deepest overlap [m] of an undamped impact at speed v [m/s] under law ``model``:
    Hertz (15 m* v² / (16 E* sqrt(R*)))^{2/5}, Hooke v sqrt(m*/k_n)."""
    if model == NORMAL["hooke"]:
        return v * math.sqrt(mstar / kn)
    return (15.0 * mstar * v**2 / (16.0 * estar * math.sqrt(rstar))) ** 0.4


# -------------------------------------------------------------- tangential slot
@jit
def tangential_mindlin(ut, dut, vt, fn, a, sam, gstar, ct, mu):
    """Mindlin spring with history, dashpot and Coulomb cap (docs/model.md §2).

    S_t = 8 G* sqrt(R* δ) = 8 G* a; u = u_old + Δu; F_t = -S_t u - c(S_t) v_t with
    c(S_t) = ct sam (ct = ``dashpot_factor``(β, 8G*), sam = sqrt(a m*));
    |F_t| ≤ μ max(F_n, 0); while sliding the spring alone carries the capped force,
    u = -F_t/S_t (as MercuryDPM).  Rescaling so that spring plus dashpot carry it
    (LAMMPS) makes u grow like δ^{-1/4} at the start of a contact, where the
    dashpot exceeds the cap, and the result then depends on dt.
    Returns (F_t [N], new u [m]).
    """
    st = 8.0 * gstar * a
    u = ut + dut
    ft = -st * u - (ct * vt) * sam  # (as in normal_hertz)
    cap = mu * max(fn, 0.0)
    if abs(ft) > cap:
        ft = math.copysign(cap, ft)
        u = -ft / st if st > 0.0 else 0.0
    return ft, u


@jit
def tangential_coulomb(vt, fn, mu, v_reg, mt, dt):
    """Kinetic Coulomb friction, F_t = -μ max(F_n,0) v_t / max(|v_t|, v_0) (the seed's law).

    Regularised below v_0 = max(v_reg, 5 μ F_n dt / m_t) [m/s]: a viscous zone no
    stiffer than one step can follow (the Newmark iteration contracts by ≤ 0.1 and
    Verlet stays stable).  m_t [kg] is the contact's tangential mass,
    1/m_t = 1/m_i + 1/m_j + r_i²/I_i + r_j²/I_j.  Returns (F_t [N], 0): no history.
    """
    fnp = max(fn, 0.0)
    v0 = max(v_reg, 5.0 * mu * fnp * dt / mt)
    return -mu * fnp * vt / max(abs(vt), v0), 0.0


@jit
def tangential_mindlin_deresiewicz(ut, dut, vt, fn, delta, mstar, df, mu, md):
    """Mindlin–Deresiewicz as simplified by Zhou et al. (1999), Zhu et al. (2007) table 1.

    δ_t,max = μ E*/(4G*) δ_n (equal to μ (2-ν)/(2(1-ν)) δ_n for one material),
    F_t = -μ F_n (1 - (1 - |u|/δ_t,max)^{3/2}) sign(u) - c(S_t) v_t with
    S_t = 3/2 μ F_n sqrt(1 - |u|/δ_t,max) / δ_t,max the tangent stiffness, which
    equals the Mindlin stiffness 8 G* sqrt(R* δ) at u = 0, and c(S_t) = ``dashpot``(df,
    S_t, m*) (df the damping law's factor).  |u| ≤ δ_t,max.
    Returns (F_t [N], new u [m]).
    """
    fnp = max(fn, 0.0)
    dmax = mu * md * delta
    if dmax <= 0.0 or fnp <= 0.0:
        return 0.0, 0.0
    u = ut + dut
    ua = min(abs(u), dmax)
    ratio = 1.0 - ua / dmax
    fel = -math.copysign(mu * fnp * (1.0 - ratio**1.5), u)
    st = 1.5 * mu * fnp * math.sqrt(ratio) / dmax
    ft = fel - dashpot(df, st, mstar) * vt
    cap = mu * fnp
    if abs(ft) > cap:
        ft = math.copysign(cap, ft)
    return ft, math.copysign(ua, u)


@jit_inline
def tangential_force(model, c, fn, a, sam, prm, v_reg, dt):
    """Dispatch on the tangential model code of ``TANGENTIAL`` (inlined into the loop):
    the contact ``c`` (``engine.records.Contact``: u_t, Δu_t, v_t, δ, m*, m_t), F_n [N],
    the contact radius a [m], sam = sqrt(a m*), the pair's parameters ``prm`` = (G*,
    the Mindlin dashpot factor, the damping law's factor, μ, δ_t,max/(μ δ_n)), v_reg
    [m/s] and dt [s]."""
    gstar, ct, df, mu, md = prm
    if model == MINDLIN:
        return tangential_mindlin(c.ut_old, c.dut, c.vt, fn, a, sam, gstar, ct, mu)
    if model == COULOMB:
        return tangential_coulomb(c.vt, fn, mu, v_reg, c.mt, dt)
    return tangential_mindlin_deresiewicz(c.ut_old, c.dut, c.vt, fn, c.delta, c.mstar, df, mu, md)


@jit_inline
def tangential_stiffness(model, a, sam, gstar, ct):
    """(S_t [N/m], c_t [N s/m]) of the tangential law ``model`` for newmark's coupling
    weight: the Mindlin spring 8 G* a and its dashpot ct sam.  Mindlin–Deresiewicz's
    stiffness is at most that (equal at u = 0); Coulomb's viscous zone is no stiffer
    than one step can follow, and the Mindlin values stand for it."""
    return 8.0 * gstar * a, ct * sam


# ----------------------------------------------------------------- rolling slot
@jit
def rolling_constant(wr, fn, mu_r, ieff, dt):
    """Constant rolling resistance, M = -μ_r max(F_n,0) ω_rel / max(|ω_rel|, ω_0).

    Zhou et al. (1999): a moment μ_r F_n against the relative rolling ω_rel =
    ω_i - ω_j (ω_i - Ω for a wall) [rad/s]; μ_r [m] is a length.  Below
    ω_0 = 5 μ_r F_n dt / I_eff the law is viscous, no stiffer than one step can
    follow, so that a particle at rest does not chatter; I_eff [kg m²] is
    (1/I_i + 1/I_j)⁻¹ (I_i for a wall).  Written without a division: the viscous
    moment -I_eff ω_rel/(5 dt) clamped to ±μ_r F_n.  Returns (M [N m], 0).
    """
    mmax = mu_r * max(fn, 0.0)
    mv = -wr * ieff * (0.2 / dt)
    return min(max(mv, -mmax), mmax), 0.0


@jit
def rolling_epsd(mr, dthr, wr, fn, sn, mu_r, irol, eta_r):
    """Elastic–plastic spring–dashpot rolling resistance (Ai et al. 2011, model C).

    k_r = 2.25 S_n μ_r² [N m/rad]; M_k = M_k,old - k_r Δθ_rel, |M_k| ≤ μ_r F_n;
    M_d = -2 η_r sqrt(I_r k_r) ω_rel while the spring is below its limit, else 0.
    I_r = (1/(I_i + m_i r_i²) + 1/(I_j + m_j r_j²))⁻¹ [kg m²].
    Returns (M [N m], new M_k [N m]).
    """
    kr = 2.25 * sn * mu_r * mu_r
    mmax = mu_r * max(fn, 0.0)
    mk = mr - kr * dthr
    if abs(mk) >= mmax:
        return math.copysign(mmax, mk), math.copysign(mmax, mk)
    return mk - 2.0 * eta_r * math.sqrt(irol * kr) * wr, mk


@jit_inline
def rolling_moment(model, c, fn, sn, mu_r, eta_r, dt):
    """Dispatch on the rolling model code of ``ROLLING`` (inlined into the loop): the
    contact ``c`` (``engine.records.Contact``: the committed moment, Δθ_rel, ω_rel,
    I_eff, I_r), F_n [N], S_n [N/m], μ_r [m], η_r and dt [s]."""
    if model == ROLLING_CONSTANT:
        return rolling_constant(c.wrel, fn, mu_r, c.ieff, dt)
    if model == ROLLING_EPSD:
        return rolling_epsd(c.mr_old, c.dthr, c.wrel, fn, sn, mu_r, c.irol, eta_r)
    return 0.0, 0.0
