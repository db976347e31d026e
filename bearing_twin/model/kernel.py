"""
Compiled right-hand side and fixed-step RK4 integrator of the skid model (numba, nopython).

One equation per line, named after the paper (Tu, Shao, Mechefske 2012, Eqs. 1-23).
Units are SI throughout: m, m/s, rad, rad/s, N, N m, J, kg.

State vector (float64, length ``6 + 8 N_b``), see :data:`LAYOUT`:

==========================  ===================================================  =======
slot                        meaning                                              unit
==========================  ===================================================  =======
``x, y``                    inner race displacement along X (load, down) and Y   m
``xd, yd``                  their rates                                          m/s
``psi_c``                   cage angle, kept in [0, 2 pi)                        rad
``omega_c``                 cage speed                                           rad/s
``r[j]``                    radial displacement of element j, outwards           m
``rd[j]``                   its rate                                             m/s
``eps[j]``                  psi_j - psi_c, element angle relative to the cage    rad
``psid[j]``                 psi_dot_j, orbital speed of element j                rad/s
``omega_r[j]``              spin of element j relative to its orbiting frame,    rad/s
                            positive in the rolling sense (Eqs. 9, 10, 17)
``E_i[j], E_o[j], E_c[j]``  sliding energy dissipated at the inner race, the     J
                            outer race and the pocket contacts of element j
==========================  ===================================================  =======

Keeping ``eps`` instead of ``psi_j`` avoids the cancellation of two large angles in the
pocket deflection (psi_j - psi_c) R_m on long runs, and lets theta_j be formed from one
sin/cos of psi_c plus a series in the small eps.

Speed (docs/performance.md): the element loop is written branch-free (compute, then select)
with plain-arithmetic exp and log so that LLVM compiles it to SIMD code, 4 elements per
instruction (8 in one iteration for 5 to 8 balls on AVX-512: :func:`_elements_wide`);
``rk4_run`` calls the element pass directly, one compiled version for balls and one for
rollers. ``bearing-twin bench`` measures it.
"""

from __future__ import annotations

from collections import namedtuple
import math

import numba as nb
import numpy as np

from . import fastmath as fm
from .fastmath import JIT as _JIT
from .laws import (CONTACT_PARAMETERS, hertz_q, LAW_BALL, LAW_GENERAL, LAW_ROLLER,
                   pocket_friction, pocket_friction_slope, POCKET_PARAMETERS, power_law,
                   traction_derivative, TRACTION_PARAMETERS)

# ---- state layout ------------------------------------------------------------------------
IX, IY, IXD, IYD, IPSIC, IWC = 0, 1, 2, 3, 4, 5
HEAD = 6
BLOCKS = ('r', 'rd', 'eps', 'psid', 'omega_r', 'E_i', 'E_o', 'E_c')
N_BLOCKS = len(BLOCKS)
B_R, B_RD, B_EPS, B_PSID, B_WR, B_EI, B_EO, B_EC = range(N_BLOCKS)
LAYOUT = {'x': IX, 'y': IY, 'xd': IXD, 'yd': IYD, 'psi_c': IPSIC, 'omega_c': IWC}


def state_size(n_b: int) -> int:
    """Length of the state vector for N_b elements."""
    return HEAD + N_BLOCKS * n_b


def block(state: np.ndarray, name: str, n_b: int) -> np.ndarray:
    """View of one per-element block of a state vector (or of the last axis of an array)."""
    k = BLOCKS.index(name)
    return state[..., HEAD + k * n_b: HEAD + (k + 1) * n_b]


# ---- parameter vector --------------------------------------------------------------------
P_NAMES = (
    ('N_b', 'R_i', 'R_o', 'R_m', 'R_r', 'm_i', 'm_r', 'J_r', 'J_c', 'K_i', 'K_o', 'K_c', 'G_r',
     'cd_i', 'cd_o', 'cd_c', 'is_ball', 'W_extra', 'frame_term', 'c_rd', 'c_cd')
    + CONTACT_PARAMETERS + TRACTION_PARAMETERS + POCKET_PARAMETERS)
"""Names of the kernel constants, in the order of the parameter vector (:func:`pack`).

The laws' own constants come from :mod:`.laws`; a compiled function reads them by name from
:class:`Params` (``c.R_i``), never by position."""

Params = namedtuple('Params', P_NAMES)
"""The kernel constants by name, as a compiled function sees them (:func:`params_of`)."""

P_TABLE = len(P_NAMES)
"""p[P_TABLE + j] = cos((j-1) 2 pi / N_b), p[P_TABLE + N_b + j] = sin(...) follow the names."""

# The slots the integrator reads outside the element pass.
P_NB = P_NAMES.index('N_b')
P_RM = P_NAMES.index('R_m')
P_RR = P_NAMES.index('R_r')
P_MI = P_NAMES.index('m_i')
P_JC = P_NAMES.index('J_c')
P_N = P_NAMES.index('n')
P_BALL = P_NAMES.index('is_ball')
P_WEXTRA = P_NAMES.index('W_extra')
P_CCD = P_NAMES.index('c_cd')


@nb.njit(inline='always', **_JIT)
def params_of(p):
    """Return the kernel constants of parameter vector p by name (:class:`Params`)."""
    return Params(*fm.leading_values(p, P_TABLE))


Shared = namedtuple('Shared', ('x', 'y', 'xd', 'yd', 'psi_c', 'omega_c', 'omega_i',
                               'psi_ref', 'cos_ref', 'sin_ref'))
"""What every element sees of the others: the inner race (m, m/s), the cage (rad, rad/s),
the shaft speed omega_i (rad/s) and the reference angle of the rotation (rad; its cos, sin)."""


@nb.njit(inline='always', **_JIT)
def shared_of(s, omega_i, psi_ref, cos_ref, sin_ref):
    """Return the :class:`Shared` state of state vector s at shaft speed omega_i."""
    return Shared(x=s[IX], y=s[IY], xd=s[IXD], yd=s[IYD], psi_c=s[IPSIC], omega_c=s[IWC],
                  omega_i=omega_i, psi_ref=psi_ref, cos_ref=cos_ref, sin_ref=sin_ref)


Element = namedtuple('Element', (
    'rdd', 'psidd', 'omega_r_dot', 'N_i', 'N_o', 'N_c1', 'N_c2', 'F_i', 'F_o', 'V_i', 'V_o',
    'F_c1', 'F_c2', 'v_c1', 'v_c2', 'cos_t', 'sin_t', 'eta_abs', 'lam', 'lam_n', 'k_i', 'c_i',
    'k_c', 'c_c', 'q_i', 'q_o', 'q_c', 'mu_i', 'mu_o', 'dmu_i', 'dmu_o'))
"""What :func:`_element` returns for one element: its accelerations (m/s^2, rad/s^2),
contact loads N (N), friction forces F (N), slip velocities V and pocket sliding v (m/s),
cos and sin of its angle theta_j, |eta| (rad), and for the step-size control its rates
lam, lam_n (squares, 1/s^2) and the inner-race and pocket stiffness k (N/m) and damping c
(N s/m) it adds to the hub modes; for the implicit integrator's Jacobian the powers q of its
three contacts (:func:`~.laws.hertz_q`, -), the traction coefficients mu at V_i, V_o (-) and
their slopes d mu / dV (s/m)."""

Sums = namedtuple('Sums', ('x', 'y', 'cage', 'n_far', 'k_i', 'c_i', 'k_c', 'c_c'))
"""What an element pass returns: the force sums on the inner race (Eqs. 22-23, N) and the
cage (Eq. 20, N), the number of elements beyond the series range, and the summed inner-race
and pocket stiffness (N/m) and damping (N s/m) of the hub modes."""

TWO_PI = 2.0 * math.pi

# Error codes returned by the integrator.
OK = 0
NONFINITE = 1
RUNAWAY = 2

RK4_RADII = (2.82, 2.89, 2.83, 2.78, 2.6)
"""RK4's stability radius h |lambda| taken from below (see :func:`rk4_radius_sq`): damping
ratio 0 to 0.04, to 0.25, to 0.3, overdamped (real), and any other direction (0.3 to 1), -."""


@nb.njit(inline='always', **_JIT)
def oscillator_rate_sq(m, c, k):
    """
    Square of the largest |root| of m s^2 + c s + k = 0 (m in kg, c in N s/m, k in N/m), 1/s^2.

    k/m when underdamped, ((c + sqrt(c^2 - 4 m k)) / 2m)^2 when overdamped: one square root.
    """
    h = 0.5 * c / m
    w = k / m
    disc = h * h - w
    r = h + math.sqrt(disc if disc > 0.0 else 0.0)
    return r * r if disc > 0.0 else w


@nb.njit(inline='always', **_JIT)
def rk4_radius_sq(m, c, k):
    """
    Square of RK4's stability radius in the direction of the roots of m s^2 + c s + k, -.

    The boundary of RK4's region |R(h lambda)| = 1 lies at h |lambda| = 2.83 on the
    imaginary axis, 2.91-2.96 for damping ratios zeta 0.05-0.25, 2.62 at its nearest
    (zeta 0.5) and 2.785 on the negative real axis (overdamped). Taken from below, by
    zeta^2 = c^2 / (4 m k), without a division or a root: :data:`RK4_RADII`.
    """
    c2 = c * c
    q4 = 4.0 * m * k
    r = RK4_RADII[4]
    r = RK4_RADII[2] if c2 <= 0.09 * q4 else r
    r = RK4_RADII[1] if c2 <= 0.0625 * q4 else r
    r = RK4_RADII[0] if c2 <= 0.0016 * q4 else r
    r = RK4_RADII[3] if c2 >= q4 else r
    return r * r


@nb.njit(**_JIT)
def input_at(t, knots_t, knots_v):
    """Piecewise linear input at time t (held constant outside the knots)."""
    m = knots_t.shape[0]
    if t <= knots_t[0]:
        return knots_v[0]
    if t >= knots_t[m - 1]:
        return knots_v[m - 1]
    lo = 0
    hi = m - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if knots_t[mid] <= t:
            lo = mid
        else:
            hi = mid
    w = (t - knots_t[lo]) / (knots_t[hi] - knots_t[lo])
    return knots_v[lo] + w * (knots_v[hi] - knots_v[lo])


@nb.njit(inline='always', **_JIT)
def _input_from(t, knots_t, knots_v, lo):
    """
    Return (input at t, knot index) as :func:`input_at`, searching forward from knot lo.

    Inside a run t never decreases, so the search moves on by at most a knot or two per
    stage instead of bisecting all the knots at each of the four stages of every step.
    """
    m = knots_t.shape[0]
    while lo + 1 < m and knots_t[lo + 1] <= t:
        lo += 1
    if t <= knots_t[0]:
        return knots_v[0], lo
    if lo + 1 >= m:
        return knots_v[m - 1], lo
    w = (t - knots_t[lo]) / (knots_t[lo + 1] - knots_t[lo])
    return knots_v[lo] + w * (knots_v[lo + 1] - knots_v[lo]), lo


# ---- right-hand side -----------------------------------------------------------------------
LANES = 4
"""Elements per SIMD instruction the element loop is laid out for (4 doubles: AVX2)."""

ETA_SERIES = 1e-2
"""Below this |eta| (rad) theta_j is rotated by a series in eta instead of a sin/cos."""


@nb.njit(inline='always', **_JIT)
def _element(r, rd, eps, psid, omega_r, cos_0, sin_0, g, c, law, exact, est):
    """
    Equations of motion of one rolling element (Eqs. 2-19); see :func:`rhs`.

    ``g`` is the :class:`Shared` state and inputs, ``c`` the :class:`Params`, ``law`` the
    power law of the contacts (LAW_ codes). With ``exact`` false the series rotation by eta
    is used whatever |eta| (the caller checks the range); with ``est`` the rates of the
    step-size control are estimated too. Returns an :class:`Element`.
    """
    R_i, R_o, R_m, R_r = c.R_i, c.R_o, c.R_m, c.R_r
    m_r, J_r, n, da = c.m_r, c.J_r, c.n, c.da

    # Eq. 18: theta_j = (j-1) 2 pi / N_b + psi_j, psi_j = psi_c + eps_j = psi_ref + eta.
    cos_b = cos_0 * g.cos_ref - sin_0 * g.sin_ref
    sin_b = sin_0 * g.cos_ref + cos_0 * g.sin_ref
    eta = g.psi_c - g.psi_ref + eps
    e2 = eta * eta
    e4 = e2 * e2
    cos_e = (1.0 - 0.5 * e2) + (1.0 / 24.0 - e2 / 720.0) * e4
    sin_e = eta * ((1.0 - e2 / 6.0) + (1.0 / 120.0 - e2 / 5040.0) * e4)
    if exact and abs(eta) >= ETA_SERIES:
        cos_e = math.cos(eta)
        sin_e = math.sin(eta)
    cos_t = cos_b * cos_e - sin_b * sin_e
    sin_t = sin_b * cos_e + cos_b * sin_e

    # Eqs. 2-5: Hertz contacts with the inner and the outer race (+ viscous damping).
    delta_i = g.x * cos_t + g.y * sin_t - r
    delta_i_dot = g.xd * cos_t + g.yd * sin_t + (-g.x * sin_t + g.y * cos_t) * psid - rd
    N_i, q_i = hertz_q(delta_i, delta_i_dot, c.K_i, c.cd_i, n, law, da)
    N_o, q_o = hertz_q(r, rd, c.K_o, c.cd_o, n, law, da)

    # Eqs. 6-7: front (N_c1, d_c > 0) or rear (N_c2, d_c < 0) pocket contact.
    d_c = eps * R_m
    d_c_dot = (psid - g.omega_c) * R_m
    N_c, q_c = hertz_q(abs(d_c), d_c_dot if d_c > 0.0 else -d_c_dot, c.K_c, c.cd_c, n, law, da)
    N_c1 = N_c if d_c > 0.0 else 0.0
    N_c2 = 0.0 if d_c > 0.0 else N_c

    # Eqs. 9-10: slip velocities, with the element's own orbital speed psi_dot_j.
    V_i = (g.omega_i - psid) * R_i - omega_r * R_r
    V_o = psid * R_o - omega_r * R_r

    # Eqs. 11-12: race friction, traction curve of Eq. 8 (zero out of contact).
    mu_i, dmu_i = traction_derivative(V_i, c)
    mu_o, dmu_o = traction_derivative(V_o, c)
    F_i = mu_i * N_i if N_i > 0.0 else 0.0
    F_o = mu_o * N_o if N_o > 0.0 else 0.0

    # Eqs. 13-14: pocket friction opposes the radial sliding of the element surface on
    # the pocket wall; its direction follows the sign of that sliding. The wall turns with
    # the cage, so the sliding comes from the spin relative to the cage. Only the pocket in
    # contact (front or rear) has friction, so it is computed once.
    Omega_c = psid - omega_r - g.omega_c  # spin relative to the cage, counter-clockwise
    v_c1 = rd - Omega_c * R_r
    v_c2 = rd + Omega_c * R_r
    v_c = v_c1 if d_c > 0.0 else v_c2
    F_cp = pocket_friction(N_c, v_c, c) if N_c > 0.0 else 0.0
    F_c1 = F_cp if d_c > 0.0 else 0.0
    F_c2 = 0.0 if d_c > 0.0 else F_cp

    # Eq. 19: centrifugal force.
    F_c = m_r * psid * psid * R_m

    # Eq. 15 (radial), Eq. 16 (tangential), Eq. 17 (spin).
    rdd = (N_i - N_o - F_c1 - F_c2 + F_c + c.G_r * cos_t) / m_r
    psidd = (F_i - F_o - N_c1 + N_c2 - c.G_r * sin_t - c.c_rd * psid * R_m) / (m_r * R_m)
    omega_r_dot = ((F_i + F_o) * R_r - (F_c1 - F_c2) * R_r) / J_r + c.frame_term * psidd

    # Step-size control (docs/model.md, "Automatic step"): the fastest local modes of the
    # linearised element. Contacts: stiffness n K q^2, damping c_fac q (see hertz_q).
    lam = 0.0
    lam_n = 0.0
    k_i = 0.0
    c_i = 0.0
    k_c = 0.0
    c_c = 0.0
    if est:
        k_i = n * c.K_i * q_i * q_i
        k_o = n * c.K_o * q_o * q_o
        k_c = n * c.K_c * q_c * q_c
        c_i = c.cd_i * q_i
        c_c = c.cd_c * q_c
        # (squares of the rates: the square roots are left to the one largest, in _rate)
        c_r = c_i + c.cd_o * q_o
        lam_rad = oscillator_rate_sq(m_r, c_r, k_i + k_o)
        lam_tan = oscillator_rate_sq(m_r, c_c, k_c)
        # and each over the square of RK4's stability radius in its direction
        rad_n = lam_rad / rk4_radius_sq(m_r, c_r, k_i + k_o)
        tan_n = lam_tan / rk4_radius_sq(m_r, c_c, k_c)
        # Traction mode: the Jacobian of (psi_dot_j, omega_r_j) through the slopes of Eq. 8
        # (dV_i = -R_i dpsid - R_r domega_r, dV_o = R_o dpsid - R_r domega_r), the pocket
        # friction's slope on the spin, and the frame term of Eq. 17.
        s_i = abs(dmu_i) * N_i  # traction_slope's |d mu / dV|
        s_o = abs(dmu_o) * N_o
        s_c = pocket_friction_slope(N_c, v_c, c)
        frame = c.frame_term
        a11 = -(s_i * R_i + s_o * R_o) / (m_r * R_m)
        a12 = (s_o - s_i) * R_r / (m_r * R_m)
        a21 = (s_o * R_o - s_i * R_i) * R_r / J_r + frame * a11
        a22 = -(s_i + s_o + s_c) * R_r * R_r / J_r + frame * a12
        half_tr = 0.5 * (a11 + a22)
        det = a11 * a22 - a12 * a21
        disc = half_tr * half_tr - det
        r_trac = abs(half_tr) + math.sqrt(disc if disc > 0.0 else 0.0)
        lam_trac = r_trac * r_trac if disc >= 0.0 else abs(det)
        r_t = RK4_RADII[3] if disc >= 0.0 else RK4_RADII[4]  # real or complex pair
        lam = max(lam_rad, max(lam_tan, lam_trac))
        lam_n = max(rad_n, max(tan_n, lam_trac / (r_t * r_t)))
    return Element(rdd=rdd, psidd=psidd, omega_r_dot=omega_r_dot, N_i=N_i, N_o=N_o, N_c1=N_c1,
                   N_c2=N_c2, F_i=F_i, F_o=F_o, V_i=V_i, V_o=V_o, F_c1=F_c1, F_c2=F_c2,
                   v_c1=v_c1, v_c2=v_c2, cos_t=cos_t, sin_t=sin_t, eta_abs=abs(eta), lam=lam,
                   lam_n=lam_n, k_i=k_i, c_i=c_i, k_c=k_c, c_c=c_c, q_i=q_i, q_o=q_o, q_c=q_c,
                   mu_i=mu_i, mu_o=mu_o, dmu_i=dmu_i, dmu_o=dmu_o)


@nb.njit(**_JIT)
def _elements(s, omega_i, p, ds, forces, rates, psi_ref, cos_ref, sin_ref, want_forces, exact,
              law, est):
    """
    Run :func:`_element` over all elements, writing the element blocks of ds.

    Returns the sums of Eqs. 20 and 22-23 and the number of elements whose |eta| is beyond
    the series range.

    Called with ``want_forces`` and ``exact`` false it compiles to SIMD code (one version per
    power law ``law``, each with only its own power); with either true
    (evaluate(), or the rare fall-back to sin/cos) it runs element by element.
    """
    fm.inline_into_callers()
    n_b = int(p[P_NB])
    omega_c = s[IWC]
    g = shared_of(s, omega_i, psi_ref, cos_ref, sin_ref)
    c = params_of(p)
    # Unsigned offsets and index: no negative-index wrap-around, so that the compiler sees
    # plain unit-stride accesses to each block and vectorises the loop.
    u = np.uint64(n_b)
    o_r = np.uint64(HEAD + B_R * n_b)
    o_rd = o_r + u
    o_eps = o_rd + u
    o_psid = o_eps + u
    o_wr = o_psid + u
    o_ei = o_wr + u
    o_eo = o_ei + u
    o_ec = o_eo + u
    o_cos = np.uint64(P_TABLE)
    o_sin = o_cos + u
    # The compiler runs the loop LANES elements at a time and any remainder one by one,
    # which is slow. So the elements run as two segments: [0, n_vec) with n_vec a multiple
    # of LANES, then the last LANES elements [n_b - LANES, n_b); the elements that the second
    # segment repeats are written again with the same values but not summed again.
    n_vec = n_b - n_b % LANES
    o_n = np.uint64(rates.shape[0] // 2)
    r_ratio = p[P_RR] / p[P_RM]
    sum_x = 0.0
    sum_y = 0.0
    sum_cage = 0.0
    n_far = 0.0
    sk_i = 0.0
    sc_i = 0.0
    sk_c = 0.0
    sc_c = 0.0
    for segment in range(2):
        if segment == 0:
            lo, hi, new_from = 0, n_vec, 0
        else:
            lo, hi, new_from = max(n_b - LANES, 0), n_b if n_vec < n_b else 0, n_vec
        new_from = np.uint64(new_from)
        for j in range(np.uint64(lo), np.uint64(hi)):
            rd = s[o_rd + j]
            psid = s[o_psid + j]
            e = _element(s[o_r + j], rd, s[o_eps + j], psid, s[o_wr + j], p[o_cos + j],
                         p[o_sin + j], g, c, law, exact, est)
            P_c = e.F_c1 * e.v_c1 + e.F_c2 * e.v_c2
            ds[o_r + j] = rd
            ds[o_rd + j] = e.rdd
            ds[o_eps + j] = psid - omega_c
            ds[o_psid + j] = e.psidd
            ds[o_wr + j] = e.omega_r_dot
            ds[o_ei + j] = e.F_i * e.V_i
            ds[o_eo + j] = e.F_o * e.V_o
            ds[o_ec + j] = P_c
            # Eq. 20 (cage) and Eqs. 22-23 (inner race) sums, each element once. The pocket
            # friction acts on the wall R_r off the element's radial line: it adds
            # -R_r (F_c1 - F_c2) to the cage torque (left out by Eq. 20), which keeps the
            # angular momentum of element spin plus cage balanced.
            new = j >= new_from
            sum_cage += (e.N_c1 - e.N_c2) - r_ratio * (e.F_c1 - e.F_c2) if new else 0.0
            sum_x += e.N_i * e.cos_t - e.F_i * e.sin_t if new else 0.0
            sum_y += e.N_i * e.sin_t + e.F_i * e.cos_t if new else 0.0
            n_far += 1.0 if e.eta_abs >= ETA_SERIES else 0.0
            rates[j] = e.lam  # stores, not max(): a max reduction does not vectorise
            rates[o_n + j] = e.lam_n
            sk_i += e.k_i if new else 0.0
            sc_i += e.c_i if new else 0.0
            sk_c += e.k_c if new else 0.0
            sc_c += e.c_c if new else 0.0
            if want_forces:
                forces[0, j] = e.N_i
                forces[1, j] = e.N_o
                forces[2, j] = e.N_c1
                forces[3, j] = e.N_c2
                forces[4, j] = e.F_i
                forces[5, j] = e.F_o
                forces[6, j] = e.V_i
                forces[7, j] = e.V_o
                forces[8, j] = P_c
    return Sums(x=sum_x, y=sum_y, cage=sum_cage, n_far=n_far, k_i=sk_i, c_i=sc_i, k_c=sk_c,
                c_c=sc_c)


WIDE = 8
"""Lanes of the one-iteration element loop of a ball bearing with 5 to 8 balls (AVX-512)."""
N_WIDE_BUF = (N_BLOCKS + 2) * WIDE  # the blocks of ds, then the two rate blocks


@nb.njit(**_JIT)
def _elements_wide(s, omega_i, p, ds, rates, psi_ref, cos_ref, sin_ref, law, est):
    """
    :func:`_elements` (series rotation, no forces) for 5 to 8 balls, as one SIMD iteration.

    On AVX-512 one iteration of WIDE = 8 lanes in zmm registers, instead of the two 4-lane
    iterations of :func:`_elements` ([0, 4) and [3, 7) for 7 balls), whose chains of dependent
    operations would run one after the other. Lane k holds element k - (WIDE - N_b): the
    lanes before element 0 read the ends of the preceding blocks (in bounds), compute on zeros
    instead and are left out of the sums. The results go to a buffer on the stack (stores
    straight to ds would not vectorise: the blocks of ds are N_b < WIDE apart) and from there
    to ds a whole vector per block, which writes the dead lanes over the end of the block
    before, or over ds[:HEAD]; see the last loop. The caller must write ds[:HEAD] after
    (:func:`_shared_rates`). ``law`` is LAW_BALL (other laws compile, but are not used).
    """
    fm.inline_into_callers()
    n_b = int(p[P_NB])
    omega_c = s[IWC]
    g = shared_of(s, omega_i, psi_ref, cos_ref, sin_ref)
    c = params_of(p)
    u = np.uint64(n_b)
    first = np.uint64(WIDE - n_b)  # lane of element 0
    o_r = np.uint64(HEAD + B_R * n_b) - first
    o_rd = o_r + u
    o_eps = o_rd + u
    o_psid = o_eps + u
    o_wr = o_psid + u
    o_cos = np.uint64(P_TABLE) - first
    o_sin = o_cos + u
    r_ratio = p[P_RR] / p[P_RM]
    sum_x = 0.0
    sum_y = 0.0
    sum_cage = 0.0
    n_far = 0.0
    sk_i = 0.0
    sc_i = 0.0
    sk_c = 0.0
    sc_c = 0.0
    buf = nb.carray(fm.stack_doubles(N_WIDE_BUF), N_WIDE_BUF)
    for k in range(np.uint64(WIDE)):
        live = k >= first
        r = s[o_r + k]
        rd = s[o_rd + k]
        eps = s[o_eps + k]
        psid = s[o_psid + k]
        omega_r = s[o_wr + k]
        cos_0 = p[o_cos + k]
        sin_0 = p[o_sin + k]
        r = r if live else 0.0
        rd = rd if live else 0.0
        eps = eps if live else 0.0
        psid = psid if live else 0.0
        omega_r = omega_r if live else 0.0
        cos_0 = cos_0 if live else 1.0
        sin_0 = sin_0 if live else 0.0
        e = _element(r, rd, eps, psid, omega_r, cos_0, sin_0, g, c, law, False, est)
        buf[k] = rd
        buf[WIDE + k] = e.rdd
        buf[2 * WIDE + k] = psid - omega_c
        buf[3 * WIDE + k] = e.psidd
        buf[4 * WIDE + k] = e.omega_r_dot
        buf[5 * WIDE + k] = e.F_i * e.V_i
        buf[6 * WIDE + k] = e.F_o * e.V_o
        buf[7 * WIDE + k] = e.F_c1 * e.v_c1 + e.F_c2 * e.v_c2
        # As in _elements: Eq. 20 (cage) and Eqs. 22-23 (inner race).
        sum_cage += (e.N_c1 - e.N_c2) - r_ratio * (e.F_c1 - e.F_c2) if live else 0.0
        sum_x += e.N_i * e.cos_t - e.F_i * e.sin_t if live else 0.0
        sum_y += e.N_i * e.sin_t + e.F_i * e.cos_t if live else 0.0
        n_far += 1.0 if (live and e.eta_abs >= ETA_SERIES) else 0.0
        buf[N_BLOCKS * WIDE + k] = e.lam if live else 0.0
        buf[(N_BLOCKS + 1) * WIDE + k] = e.lam_n if live else 0.0
        sk_i += e.k_i if live else 0.0
        sc_i += e.c_i if live else 0.0
        sk_c += e.k_c if live else 0.0
        sc_c += e.c_c if live else 0.0
    # Whole vectors to ds, last block first: the dead lanes of a block land on the end of the
    # block before, which is written after, those of the first block on ds[:HEAD].
    for b in range(N_BLOCKS):
        o_b = o_r + np.uint64((N_BLOCKS - 1 - b) * n_b)
        o_buf = np.uint64((N_BLOCKS - 1 - b) * WIDE)
        for k in range(np.uint64(WIDE)):
            ds[o_b + k] = buf[o_buf + k]
    o_n = np.uint64(rates.shape[0] // 2)
    for k in range(np.uint64(WIDE)):
        rates[k] = buf[np.uint64(N_BLOCKS * WIDE) + k]
        rates[o_n + k] = buf[np.uint64((N_BLOCKS + 1) * WIDE) + k]
    return Sums(x=sum_x, y=sum_y, cage=sum_cage, n_far=n_far, k_i=sk_i, c_i=sc_i, k_c=sk_c,
                c_c=sc_c)


@nb.njit(**_JIT)
def _shared_rates(s, W, p, ds, sum_x, sum_y, sum_cage):
    """Rates of the inner race (Eqs. 22-23) and the cage (Eq. 20) from the element sums."""
    fm.inline_into_callers()
    omega_c = s[IWC]
    ds[IX] = s[IXD]
    ds[IY] = s[IYD]
    ds[IXD] = (W + p[P_WEXTRA] - sum_x) / p[P_MI]
    ds[IYD] = -sum_y / p[P_MI]
    ds[IPSIC] = omega_c
    ds[IWC] = (p[P_RM] * sum_cage - p[P_CCD] * omega_c) / p[P_JC]


@nb.njit(**_JIT)
def _law(p):
    """Power law (LAW_ code) of the contacts of parameter vector p."""
    fm.inline_into_callers()
    return power_law(p[P_N], p[P_BALL] > 0.5)


@nb.njit(**_JIT)
def _element_sums(s, omega_i, p, ds, forces, rates, psi_ref, cos_ref, sin_ref, want_forces,
                  law):
    """:func:`_elements` for :func:`rhs`: the SIMD pass, with the sin/cos fall-back if needed."""
    fm.inline_into_callers()
    if want_forces:
        return _elements(s, omega_i, p, ds, forces, rates, psi_ref, cos_ref, sin_ref, True,
                         True, law, False)
    sums = _elements(s, omega_i, p, ds, forces, rates, psi_ref, cos_ref, sin_ref, False, False,
                     law, True)
    if sums.n_far > 0.0:
        sums = _elements(s, omega_i, p, ds, forces, rates, psi_ref, cos_ref, sin_ref, False,
                         True, law, True)
    return sums


@nb.njit(**_JIT)
def new_rates(n_b):
    """
    Return the rate buffer of the element passes (zeros).

    Per element lambda^2 (1/s^2), then (lambda / R)^2 (1/s^2, R: RK4's stability radius in
    the mode's direction); each half WIDE long at least.
    """
    fm.inline_into_callers()
    return np.zeros(2 * max(n_b, WIDE))


@nb.njit(**_JIT)
def _rhs_law(s, omega_i, W, p, ds, forces, rates, want_forces, psi_ref, cos_ref, sin_ref, law):
    """:func:`rhs` for one power law, with a rate buffer (:func:`new_rates`); element sums."""
    fm.inline_into_callers()
    sums = _element_sums(s, omega_i, p, ds, forces, rates, psi_ref, cos_ref, sin_ref,
                         want_forces, law)
    _shared_rates(s, W, p, ds, sums.x, sums.y, sums.cage)
    return sums


@nb.njit(**_JIT)
def _rhs(s, omega_i, W, p, ds, forces, rates, want_forces, psi_ref, cos_ref, sin_ref):
    """:func:`rhs` with a rate buffer (:func:`new_rates`); returns the element sums."""
    fm.inline_into_callers()
    law = _law(p)
    if law == LAW_BALL:
        return _rhs_law(s, omega_i, W, p, ds, forces, rates, want_forces, psi_ref, cos_ref,
                        sin_ref, LAW_BALL)
    if law == LAW_ROLLER:
        return _rhs_law(s, omega_i, W, p, ds, forces, rates, want_forces, psi_ref, cos_ref,
                        sin_ref, LAW_ROLLER)
    return _rhs_law(s, omega_i, W, p, ds, forces, rates, want_forces, psi_ref, cos_ref,
                    sin_ref, LAW_GENERAL)


@nb.njit(**_JIT)
def rhs(s, omega_i, W, p, ds, forces, want_forces, psi_ref, cos_ref, sin_ref):
    """
    Time derivative ds of state s at shaft speed omega_i (rad/s) and radial load W (N).

    ``cos_ref, sin_ref`` are cos and sin of an angle ``psi_ref`` near the cage angle (within
    about 0.01 rad); theta_j is formed from them and a series in the small remainder, so
    that the four stages of a step share one sin/cos.

    With ``want_forces`` it also fills ``forces[9, N_b]`` with, per element: N_i, N_o, N_c1,
    N_c2 (N), F_i, F_o (N), V_i, V_o (m/s), and the pocket friction power P_c (W).
    (:func:`rk4_run` does the same as this function, with its calls laid out for speed.)
    """
    _rhs(s, omega_i, W, p, ds, forces, new_rates(int(p[P_NB])), want_forces,
         psi_ref, cos_ref, sin_ref)


@nb.njit(**_JIT)
def _runaway(s, total, n_b, limit_disp, limit_speed):
    """Error code for a state that is non-finite (``total``: the sum of s) or out of range."""
    fm.inline_into_callers()
    if not math.isfinite(total):
        return NONFINITE
    if abs(s[IX]) > limit_disp or abs(s[IY]) > limit_disp or abs(s[IWC]) > limit_speed:
        return RUNAWAY
    u = np.uint64(n_b)
    o_r = np.uint64(HEAD + B_R * n_b)
    o_psid = np.uint64(HEAD + B_PSID * n_b)
    n_out = 0.0  # a count rather than an early exit, so that the loop is vectorised
    for j in range(u):
        n_out += 1.0 if abs(s[o_r + j]) > limit_disp else 0.0
        n_out += 1.0 if abs(s[o_psid + j]) > limit_speed else 0.0
    return RUNAWAY if n_out > 0.0 else OK


# RK4 tableau: stage k is evaluated at t + C_STAGE[k] h on s + A_NEXT[k - 1] h k_(k-1);
# the step adds h/6 sum_k B_STAGE[k] k_k.
C_STAGE = (0.0, 0.5, 0.5, 1.0)
A_NEXT = (0.5, 0.5, 1.0)
B_STAGE = (1.0, 2.0, 2.0, 1.0)

RK4_DETECT = 3.0
"""h rho above which the stiffness detector calls a step unstable (rho: Hairer's ratio), -.

Beyond the largest radius of RK4's stability region in any direction (2.96)."""

# Layout of the controller array ``ctl`` of the automatic step (persistent, owned by the Twin;
# see :func:`new_controller`). Slots 0-3 persist, 4-9 are the figures of the last call.
C_MARGIN = 0
"""fraction of RK4's stability radius the step may use (stability_margin, lowered by the
guard), -"""
C_BASE = 1
"""the margin the guard returns to, -"""
C_CHATTER = 2
"""number of chatter events so far"""
C_SUSPECT = 3
"""consecutive steps with h rho > RK4_DETECT"""
C_STEPS = 4
"""steps taken by the last call"""
C_H_MIN = 5
"""smallest step of the last call, ticks"""
C_H_MAX = 6
"""largest step of the last call, ticks"""
C_LAMBDA = 7
"""largest eigenvalue estimate of the last call, 1/s"""
C_RHO = 8
"""largest h rho of the last call, -"""
C_QUIET = 9
"""steps since the last chatter event"""
N_CTL = 10

CHATTER_STEPS = 3
"""Consecutive steps beyond RK4_DETECT that make a chatter event."""
GUARD_SHRINK = 0.7
"""Factor on the margin at each chatter event."""
GUARD_RECOVER_STEPS = 20000
"""Quiet steps after which the margin moves back towards its base (by 1/GUARD_SHRINK)."""
MARGIN_MIN = 0.05


def new_controller(margin: float) -> np.ndarray:
    """Return the controller array of the automatic step at stability margin (0, 1]."""
    ctl = np.zeros(N_CTL)
    ctl[C_MARGIN] = margin
    ctl[C_BASE] = margin
    return ctl


@nb.njit(**_JIT)
def _rate(sums, rates, p):
    """
    Return (lambda, lambda / R) of the linearised model from an element pass, 1/s.

    lambda is the estimate of its largest |eigenvalue|: the largest local rate of any element
    (``rates``, :func:`new_rates`: radial contact mode, pocket mode, traction mode;
    :func:`_element`) and the two hub modes from the element sums, the inner race on the sum
    of its contacts and the cage (effective mass J_c / R_m^2) on the sum of its pockets.
    lambda / R, the largest over the modes of the rate over RK4's stability radius in its
    direction (:func:`rk4_radius_sq`), sets the step: h lambda / R <= margin.
    """
    fm.inline_into_callers()
    half = rates.shape[0] // 2
    lam_sq = 0.0
    lam_n_sq = 0.0
    for j in range(half):
        lam_sq = max(lam_sq, rates[j])
        lam_n_sq = max(lam_n_sq, rates[half + j])
    m_c = p[P_JC] / (p[P_RM] * p[P_RM])
    hub = oscillator_rate_sq(p[P_MI], sums.c_i, sums.k_i)
    cage = oscillator_rate_sq(m_c, sums.c_c, sums.k_c)
    lam_sq = max(lam_sq, max(hub, cage))
    lam_n_sq = max(lam_n_sq, max(hub / rk4_radius_sq(p[P_MI], sums.c_i, sums.k_i),
                                 cage / rk4_radius_sq(m_c, sums.c_c, sums.k_c)))
    return math.sqrt(lam_sq), math.sqrt(lam_n_sq)


def rk4_run(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
            out_states, out_inputs, limit_disp, limit_speed, m_max, ctl):
    """
    Advance state ``s`` in place by RK4 steps of whole ``tick`` s from tick k0 towards k_end.

    Model time is ``k * tick`` with an integer tick counter k (no drift). With ``m_max`` = 1
    every step is one tick (the fixed step of the paper). With ``m_max`` > 1 the step is
    automatic: before each step the largest eigenvalue lambda of the linearised model is
    estimated at the step's start (:func:`_rate`) and the step is the largest whole number of
    ticks, up to m_max, with h lambda / R <= ctl[C_MARGIN], R the stability radius of RK4 in
    the direction of each mode's eigenvalues (:func:`rk4_radius_sq`); a step never crosses an
    output time, and a step that would cross k_end is not taken (the next call takes it), so
    that the steps do not depend on how a run is cut into calls. A stiffness detector
    (Hairer, Norsett, Wanner, Solving ODEs I, sec. IV.2: rho = |k4 - k3| / |g4 - g3|) flags
    steps beyond RK4's stability; CHATTER_STEPS of them in a row are a chatter event, which
    lowers the margin. ``ctl`` is the controller array (:func:`new_controller`).

    The shaft speed (knots_ts, knots_w) and the load (knots_tl, knots_W) are evaluated at every
    stage from their piecewise linear knots (times in s from the origin of k). After each step
    that ends on a multiple of ``out_every`` ticks the state is copied into ``out_states`` and
    (omega_i, W) into ``out_inputs``.

    Returns (error code, ticks advanced, outputs written).
    """
    # One compiled integrator per power law (each with only its own power), and one for
    # 5 to 8 balls in a single wide iteration. Chosen here, in Python, so that numba compiles
    # only the ones a run uses (a cold compile of all of them takes minutes).
    law = _law(p)
    if law == LAW_BALL:
        entry = _rk4_ball_wide if 5 <= int(p[P_NB]) <= WIDE else _rk4_ball
    else:
        entry = _rk4_roller if law == LAW_ROLLER else _rk4_general
    return entry(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                 out_states, out_inputs, limit_disp, limit_speed, m_max, ctl)


@nb.njit(**_JIT)
def _rk4_ball_wide(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                   out_states, out_inputs, limit_disp, limit_speed, m_max, ctl):
    """:func:`_rk4` for 5 to 8 balls (:func:`_elements_wide`)."""
    return _rk4(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                out_states, out_inputs, limit_disp, limit_speed, m_max, ctl, LAW_BALL, True)


@nb.njit(**_JIT)
def _rk4_ball(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
              out_states, out_inputs, limit_disp, limit_speed, m_max, ctl):
    """:func:`_rk4` for balls."""
    return _rk4(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                out_states, out_inputs, limit_disp, limit_speed, m_max, ctl, LAW_BALL, False)


@nb.njit(**_JIT)
def _rk4_roller(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                out_states, out_inputs, limit_disp, limit_speed, m_max, ctl):
    """:func:`_rk4` for rollers (n = 10/9)."""
    return _rk4(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                out_states, out_inputs, limit_disp, limit_speed, m_max, ctl, LAW_ROLLER, False)


@nb.njit(**_JIT)
def _rk4_general(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                 out_states, out_inputs, limit_disp, limit_speed, m_max, ctl):
    """:func:`_rk4` for any other exponent n."""
    return _rk4(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                out_states, out_inputs, limit_disp, limit_speed, m_max, ctl, LAW_GENERAL,
                False)


@nb.njit(**_JIT)
def _rk4(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
         out_states, out_inputs, limit_disp, limit_speed, m_max, ctl, law, wide):
    """
    Run :func:`rk4_run` for one power law (LAW_ code), stages calling :func:`rhs`'s parts.

    ``law``, ``wide`` (the element pass of :func:`_elements_wide`) and the ``est`` flag of the
    element passes are literal constants at their call sites, so that numba compiles one
    version of each with the branches on them removed.

    Calls that pass arrays from inside a compiled function cost reference counting
    (atomic operations, some 10 ns each), so the stages call the element pass themselves.
    """
    fm.inline_into_callers()
    fm.prefer_wide_vectors(wide)
    m = s.shape[0]
    n_b = int(p[P_NB])
    n_dyn = HEAD + B_EI * n_b  # the dynamic states; the energies follow them
    auto = m_max > 1
    k = np.empty(m)  # derivative of the current stage
    acc = np.empty(m)  # sum of B_STAGE[k] k_k
    tmp = np.empty(m)  # state of the current stage
    k3 = np.empty(n_dyn)  # k and g of the third stage, for the stiffness detector
    g3 = np.empty(n_dyn)
    forces = np.empty((9, 1))
    rates = new_rates(n_b)  # per-element rates of the step-size control
    n_out = 0
    for q in range(m):
        tmp[q] = s[q]
        acc[q] = 0.0
    i_w = 0  # knot cursors of the shaft speed and the load
    i_W = 0
    kk = k0
    n_steps = 0
    h_min = m_max
    h_max = 0
    lam_max = 0.0
    rho_max = 0.0
    code = OK
    while kk < k_end:
        t = kk * tick
        psi_ref = s[IPSIC]
        cos_ref = math.cos(psi_ref)
        sin_ref = math.sin(psi_ref)
        steps = 1
        h = tick
        crossed = False
        # Here tmp = s and acc = 0 (set up by the previous step's last loop).
        for stage in range(4):
            if stage == 0:
                t_stage = t
            elif stage == 3:
                t_stage = (kk + steps) * tick
            else:
                t_stage = t + C_STAGE[stage] * h
            omega_i, i_w = _input_from(t_stage, knots_ts, knots_w, i_w)
            W, i_W = _input_from(t_stage, knots_tl, knots_W, i_W)
            if stage == 0:  # with the rates of the step-size control
                if wide:
                    sums = _elements_wide(tmp, omega_i, p, k, rates, psi_ref, cos_ref, sin_ref,
                                          law, True)
                else:
                    sums = _elements(tmp, omega_i, p, k, forces, rates, psi_ref, cos_ref,
                                     sin_ref, False, False, law, True)
                if sums.n_far > 0.0:
                    sums = _elements(tmp, omega_i, p, k, forces, rates, psi_ref, cos_ref,
                                     sin_ref, False, True, law, True)
            else:
                if wide:
                    sums = _elements_wide(tmp, omega_i, p, k, rates, psi_ref, cos_ref, sin_ref,
                                          law, False)
                else:
                    sums = _elements(tmp, omega_i, p, k, forces, rates, psi_ref, cos_ref,
                                     sin_ref, False, False, law, False)
                if sums.n_far > 0.0:
                    sums = _elements(tmp, omega_i, p, k, forces, rates, psi_ref, cos_ref,
                                     sin_ref, False, True, law, True)
            _shared_rates(tmp, W, p, k, sums.x, sums.y, sums.cage)
            if stage == 0:
                lam, lam_n = _rate(sums, rates, p)
                lam_max = max(lam_max, lam)
                if auto:
                    # the largest stable step, in whole ticks, on no output time
                    room = (kk // out_every + 1) * out_every - kk
                    want = ctl[C_MARGIN] / (lam_n * tick) if lam_n > 0.0 else 1e18
                    steps = int(min(want, float(m_max))) if want >= 1.0 else 1
                    steps = min(steps, room)
                    if kk + steps > k_end:
                        crossed = True
                        break
                    h = steps * tick
            elif stage == 2:
                for q in range(n_dyn):
                    k3[q] = k[q]
                    g3[q] = tmp[q]
            b = B_STAGE[stage]
            if stage < 3:
                a = A_NEXT[stage] * h
                for q in range(m):
                    acc[q] += b * k[q]
                    tmp[q] = s[q] + a * k[q]
        if crossed:
            # the step that would cross k_end is left to the next call (tmp = s, acc = 0)
            for q in range(m):
                tmp[q] = s[q]
                acc[q] = 0.0
            break
        # Stiffness detector on the dynamic states: rho = |k4 - k3| / |g4 - g3|.
        dk = 0.0
        dg = 0.0
        for q in range(n_dyn):
            dk += (k[q] - k3[q]) * (k[q] - k3[q])
            dg += (tmp[q] - g3[q]) * (tmp[q] - g3[q])
        h_rho = h * math.sqrt(dk / dg) if dg > 0.0 else 0.0
        rho_max = max(rho_max, h_rho)
        sixth = h / 6.0
        total = 0.0
        for q in range(m):
            s[q] += sixth * (acc[q] + k[q])
            total += s[q]
            tmp[q] = s[q]
            acc[q] = 0.0
        if s[IPSIC] >= TWO_PI:
            s[IPSIC] -= TWO_PI
        elif s[IPSIC] < 0.0:
            s[IPSIC] += TWO_PI
        tmp[IPSIC] = s[IPSIC]
        kk += steps
        n_steps += 1
        h_min = min(h_min, steps)
        h_max = max(h_max, steps)
        # The guard: a run of unstable steps is a chatter event; it lowers the margin.
        if h_rho > RK4_DETECT:
            ctl[C_SUSPECT] += 1.0
        else:
            ctl[C_SUSPECT] = 0.0
        ctl[C_QUIET] += 1.0
        if ctl[C_SUSPECT] >= CHATTER_STEPS:
            ctl[C_CHATTER] += 1.0
            ctl[C_SUSPECT] = 0.0
            ctl[C_QUIET] = 0.0
            ctl[C_MARGIN] = max(ctl[C_MARGIN] * GUARD_SHRINK, MARGIN_MIN)
        elif ctl[C_QUIET] >= GUARD_RECOVER_STEPS and ctl[C_MARGIN] < ctl[C_BASE]:
            ctl[C_QUIET] = 0.0
            ctl[C_MARGIN] = min(ctl[C_MARGIN] / GUARD_SHRINK, ctl[C_BASE])
        code = _runaway(s, total, n_b, limit_disp, limit_speed)
        if code != OK:
            break
        if kk % out_every == 0 and n_out < out_states.shape[0]:
            for q in range(m):
                out_states[n_out, q] = s[q]
            out_inputs[n_out, 0] = omega_i
            out_inputs[n_out, 1] = W
            n_out += 1
    ctl[C_STEPS] = n_steps
    ctl[C_H_MIN] = h_min if n_steps else 0
    ctl[C_H_MAX] = h_max
    ctl[C_LAMBDA] = lam_max
    ctl[C_RHO] = rho_max
    return code, kk - k0, n_out


@nb.njit(**_JIT)
def stability_rate(s, omega_i, W, p):
    """Estimated largest |eigenvalue| (1/s) of the linearised model at state s, inputs."""
    rates = new_rates(int(p[P_NB]))
    psi = s[IPSIC]
    sums = _rhs(s, omega_i, W, p, np.empty_like(s), np.empty((9, int(p[P_NB]))), rates, False,
                psi, math.cos(psi), math.sin(psi))
    return _rate(sums, rates, p)[0]


def evaluate(states, inputs, p, forces_out, derivs_out):
    """
    Contact forces and state derivatives for a batch of recorded states.

    ``forces_out[k]`` gets the 9 x N_b table of :func:`rhs`; ``derivs_out[k]`` the derivative.
    The compiled pass of the bearing's power law only is used (and compiled).
    """
    law = _law(p)
    entry = {LAW_BALL: _evaluate_ball, LAW_ROLLER: _evaluate_roller}.get(law, _evaluate_general)
    entry(states, inputs, p, forces_out, derivs_out)


@nb.njit(**_JIT)
def _evaluate(states, inputs, p, forces_out, derivs_out, law):
    fm.inline_into_callers()
    rates = new_rates(int(p[P_NB]))
    for k in range(states.shape[0]):
        psi_c = states[k, IPSIC]
        _rhs_law(states[k], inputs[k, 0], inputs[k, 1], p, derivs_out[k], forces_out[k], rates,
                 True, psi_c, math.cos(psi_c), math.sin(psi_c), law)


@nb.njit(**_JIT)
def _evaluate_ball(states, inputs, p, forces_out, derivs_out):
    _evaluate(states, inputs, p, forces_out, derivs_out, LAW_BALL)


@nb.njit(**_JIT)
def _evaluate_roller(states, inputs, p, forces_out, derivs_out):
    _evaluate(states, inputs, p, forces_out, derivs_out, LAW_ROLLER)


@nb.njit(**_JIT)
def _evaluate_general(states, inputs, p, forces_out, derivs_out):
    _evaluate(states, inputs, p, forces_out, derivs_out, LAW_GENERAL)


ENTRY_POINTS = (_rk4_ball_wide, _rk4_ball, _rk4_roller, _rk4_general, _evaluate_ball,
                _evaluate_roller, _evaluate_general)
"""The compiled functions a twin calls (each compiled on first use, then cached)."""


def pack(params) -> np.ndarray:
    """
    Parameter vector of the kernel for a :class:`~bearing_twin.model.params.BearingParams`.

    The damping factors are c_fac = 2 zeta sqrt(n K m_eff) per contact type, with the
    effective masses m_eff of the contact: 1 / (1/m_r + N_b/m_i) at the inner race (all
    elements share the inner race), m_r at the fixed outer race, and
    1 / (1/m_r + N_b R_m^2 / J_c) at the pockets (all pockets share the cage).
    """
    from .params import G
    pr = params
    m_eff_i = 1.0 / (1.0 / pr.m_r + pr.N_b / pr.m_i)
    m_eff_o = pr.m_r
    m_eff_c = 1.0 / (1.0 / pr.m_r + pr.N_b * pr.R_m ** 2 / pr.J_c)
    values = {
        'N_b': pr.N_b, 'R_i': pr.R_i, 'R_o': pr.R_o, 'R_m': pr.R_m, 'R_r': pr.R_r,
        'm_i': pr.m_i, 'm_r': pr.m_r, 'J_r': pr.J_r, 'J_c': pr.J_c,
        'K_i': pr.K_i, 'K_o': pr.K_o, 'K_c': pr.K_c, 'G_r': pr.m_r * G,
        'n': pr.n, 'da': float(fm.root18_excess(pr.n)),
        'mu_c': pr.mu_c, 'v_reg': pr.v_reg,
        'cd_i': 2.0 * pr.zeta * math.sqrt(pr.n * pr.K_i * m_eff_i),
        'cd_o': 2.0 * pr.zeta * math.sqrt(pr.n * pr.K_o * m_eff_o),
        'cd_c': 2.0 * pr.zeta * math.sqrt(pr.n * pr.K_c * m_eff_c),
        'is_ball': 1.0 if pr.is_ball else 0.0,
        'W_extra': pr.m_i * G if pr.inner_race_weight else 0.0,
        'frame_term': 1.0 if pr.frame_spin_term else 0.0,
        'c_rd': pr.c_rd, 'c_cd': pr.c_cd,
    }
    values.update(pr.traction.kernel_parameters())
    missing = set(P_NAMES) - set(values)
    if missing:
        raise KeyError(f'pack: no value for kernel constant(s) {sorted(missing)}')
    p = np.empty(P_TABLE + 2 * pr.N_b)
    for k, name in enumerate(P_NAMES):
        p[k] = values[name]
    angles = TWO_PI * np.arange(pr.N_b) / pr.N_b
    p[P_TABLE:P_TABLE + pr.N_b] = np.cos(angles)
    p[P_TABLE + pr.N_b:] = np.sin(angles)
    return p


@nb.njit(**_JIT)
def rhs_repeat(s, p, ds, forces, n):
    """Evaluate :func:`rhs` at s n times (omega_i 100 rad/s, W 1 N; the bench's timing)."""
    for _ in range(n):
        rhs(s, 100.0, 1.0, p, ds, forces, False, s[IPSIC], 1.0, 0.0)
