"""
The element passes of the right-hand side (numba, nopython).

The equations of one element, named after the paper (Tu, Shao, Mechefske 2012, Eqs. 2-19),
and the loops over the elements.

Speed (docs/performance.md): the element loop is written branch-free (compute, then select)
with plain-arithmetic exp and log so that LLVM compiles it to SIMD code, 4 elements per
instruction (8 in one iteration for 5 to 8 balls on AVX-512: :func:`element_pass_wide`).
The integrators call the element pass directly; numba compiles each pass once, with its
flags and power law as run-time values, and LLVM specialises every inlined copy on its
caller's constants. ``bearing-twin bench`` measures it.
"""

from __future__ import annotations

from collections import namedtuple
import math

import numba as nb
import numpy as np

from . import fastmath as fm
from .fastmath import JIT as _JIT
from .laws import hertz_q, pocket_friction, pocket_friction_slope, traction_derivative
from .layout import B_R, HEAD, IWC, N_BLOCKS, P_NB, P_RM, P_RR, P_TABLE, params_of, shared_of
from .rk4_stability import oscillator_rate_sq, RK4_RADII, rk4_radius_sq

Element = namedtuple('Element', (
    'rdd', 'psidd', 'omega_r_dot', 'N_i', 'N_o', 'N_c1', 'N_c2', 'F_i', 'F_o', 'V_i', 'V_o',
    'F_c1', 'F_c2', 'v_c1', 'v_c2', 'cos_t', 'sin_t', 'eta_abs', 'lam', 'lam_n', 'k_i', 'c_i',
    'k_c', 'c_c', 'q_i', 'q_o', 'q_c', 'mu_i', 'mu_o', 'dmu_i', 'dmu_o'))
"""What :func:`element_motion` returns for one element: its accelerations (m/s^2, rad/s^2),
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


# ---- right-hand side -----------------------------------------------------------------------
LANES = 4
"""Elements per SIMD instruction the element loop is laid out for (4 doubles: AVX2)."""

ETA_SERIES = 1e-2
"""Below this |eta| (rad) theta_j is rotated by a series in eta instead of a sin/cos."""


@nb.njit(inline='always', **_JIT)
def element_motion(r, rd, eps, psid, omega_r, cos_0, sin_0, g, c, law, exact, est):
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
        # (squares of the rates: the square roots are left to the one largest, in step_rate)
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
def element_pass(s, omega_i, p, ds, forces, rates, psi_ref, cos_ref, sin_ref, want_forces, exact,
                 law, est):
    """
    Run :func:`element_motion` over all elements, writing the element blocks of ds.

    Returns the sums of Eqs. 20 and 22-23 and the number of elements whose |eta| is beyond
    the series range.

    Called with ``want_forces`` and ``exact`` false it compiles to SIMD code, with only the
    power of ``law``; with either true (evaluate(), or the rare fall-back to sin/cos) it runs
    element by element. The callers pass constants: the pass is compiled once
    (:func:`~.fastmath.runtime`), and LLVM makes each inlined copy of its caller's constants.
    """
    fm.inline_into_callers()
    return _element_pass(s, omega_i, p, ds, forces, rates, psi_ref, cos_ref, sin_ref,
                         fm.runtime(want_forces), fm.runtime(exact), fm.runtime(law),
                         fm.runtime(est))


@nb.njit(**_JIT)
def _element_pass(s, omega_i, p, ds, forces, rates, psi_ref, cos_ref, sin_ref, want_forces,
                  exact, law, est):
    """:func:`element_pass`, with its flags as run-time values."""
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
            e = element_motion(s[o_r + j], rd, s[o_eps + j], psid, s[o_wr + j], p[o_cos + j],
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
def element_pass_wide(s, omega_i, p, ds, rates, psi_ref, cos_ref, sin_ref, law, est):
    """
    :func:`element_pass` (series rotation, no forces) for 5 to 8 balls, as one SIMD iteration.

    On AVX-512 one iteration of WIDE = 8 lanes in zmm registers, instead of the two 4-lane
    iterations of :func:`element_pass` ([0, 4) and [3, 7) for 7 balls), whose chains of dependent
    operations would run one after the other. Lane k holds element k - (WIDE - N_b): the
    lanes before element 0 read the ends of the preceding blocks (in bounds), compute on zeros
    instead and are left out of the sums. The results go to a buffer on the stack (stores
    straight to ds would not vectorise: the blocks of ds are N_b < WIDE apart) and from there
    to ds a whole vector per block, which writes the dead lanes over the end of the block
    before, or over ds[:HEAD]; see the last loop. The caller must write ds[:HEAD] after
    (:func:`hub_rates`). ``law`` is LAW_BALL (other laws compile, but are not used). Compiled
    once, as :func:`element_pass` is.
    """
    fm.inline_into_callers()
    return _element_pass_wide(s, omega_i, p, ds, rates, psi_ref, cos_ref, sin_ref,
                              fm.runtime(law), fm.runtime(est))


@nb.njit(**_JIT)
def _element_pass_wide(s, omega_i, p, ds, rates, psi_ref, cos_ref, sin_ref, law, est):
    """:func:`element_pass_wide`, with its flags as run-time values."""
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
        e = element_motion(r, rd, eps, psid, omega_r, cos_0, sin_0, g, c, law, False, est)
        buf[k] = rd
        buf[WIDE + k] = e.rdd
        buf[2 * WIDE + k] = psid - omega_c
        buf[3 * WIDE + k] = e.psidd
        buf[4 * WIDE + k] = e.omega_r_dot
        buf[5 * WIDE + k] = e.F_i * e.V_i
        buf[6 * WIDE + k] = e.F_o * e.V_o
        buf[7 * WIDE + k] = e.F_c1 * e.v_c1 + e.F_c2 * e.v_c2
        # As in element_pass: Eq. 20 (cage) and Eqs. 22-23 (inner race).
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
def new_rates(n_b):
    """
    Return the rate buffer of the element passes (zeros).

    Per element lambda^2 (1/s^2), then (lambda / R)^2 (1/s^2, R: RK4's stability radius in
    the mode's direction); each half WIDE long at least.
    """
    fm.inline_into_callers()
    return np.zeros(2 * max(n_b, WIDE))
