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
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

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
    'N_b', 'R_i', 'R_o', 'R_m', 'R_r', 'm_i', 'm_r', 'J_r', 'J_c', 'K_i', 'K_o', 'K_c', 'n',
    'G_r', 'mu_A', 'mu_B', 'mu_C', 'mu_D', 'mu_c', 'v_reg', 'cd_i', 'cd_o', 'cd_c',
    'is_ball', 'W_extra', 'frame_term', 'c_rd', 'c_cd')
(P_NB, P_RI, P_RO, P_RM, P_RR, P_MI, P_MR, P_JR, P_JC, P_KI, P_KO, P_KC, P_N,
 P_GR, P_MUA, P_MUB, P_MUC, P_MUD, P_MUCP, P_VREG, P_CDI, P_CDO, P_CDC,
 P_BALL, P_WEXTRA, P_FRAME, P_CRD, P_CCD) = range(len(P_NAMES))

P_TABLE = len(P_NAMES)
"""p[P_TABLE + j] = cos((j-1) 2 pi / N_b), p[P_TABLE + N_b + j] = sin(...) follow the names."""

TWO_PI = 2.0 * math.pi

# Error codes returned by the integrator.
OK = 0
NONFINITE = 1
RUNAWAY = 2

# fastmath without 'nnan'/'ninf': the divergence check relies on NaN and inf propagating.
_JIT = {'cache': True, 'error_model': 'numpy',
        'fastmath': {'nsz', 'arcp', 'contract', 'afn', 'reassoc'}}


@nb.njit(**_JIT)
def hertz(delta, delta_dot, k, c_fac, n, ball):
    """
    Contact force K delta^n + c(delta) delta_dot, clipped at 0; zero out of contact, N.

    c(delta) = 2 zeta sqrt(n K delta^(n-1) m_eff) = c_fac delta^((n-1)/2): the damping of a
    linearised contact with damping ratio zeta, so it vanishes at first touch.
    """
    if delta <= 0.0:
        return 0.0
    # q = delta^((n-1)/2); then delta^n = delta q^2: one root (ball) or one power (roller).
    if ball:
        q = math.sqrt(math.sqrt(delta))
    else:
        q = math.exp(0.5 * (n - 1.0) * math.log(delta))
    f = (k * delta * q + c_fac * delta_dot) * q
    if f < 0.0:
        return 0.0
    return f


@nb.njit(**_JIT)
def traction(v, a, b, c, d):
    """Race traction coefficient mu(V) = sign(V) [(A + B|V|) exp(-C|V|) + D] (Eq. 8), -."""
    u = abs(v)
    kappa = (a + b * u) * math.exp(-c * u) + d
    if v < 0.0:
        return -kappa
    return kappa


@nb.njit(**_JIT)
def smooth_sign(v, v_reg):
    """sign(v), smoothed over |v| < v_reg so that pocket friction has no jump at rest."""
    return v / math.sqrt(v * v + v_reg * v_reg)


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


@nb.njit(**_JIT)
def rhs(s, omega_i, W, p, ds, forces, want_forces, psi_ref, cos_ref, sin_ref):
    """
    Time derivative ds of state s at shaft speed omega_i (rad/s) and radial load W (N).

    ``cos_ref, sin_ref`` are cos and sin of an angle ``psi_ref`` near the cage angle (within
    about 0.01 rad); theta_j is formed from them and a series in the small remainder, so
    that the four stages of a step share one sin/cos.

    With ``want_forces`` it also fills ``forces[9, N_b]`` with, per element: N_i, N_o, N_c1,
    N_c2 (N), F_i, F_o (N), V_i, V_o (m/s), and the pocket friction power P_c (W).
    """
    n_b = int(p[P_NB])
    R_i = p[P_RI]
    R_o = p[P_RO]
    R_m = p[P_RM]
    R_r = p[P_RR]
    m_i = p[P_MI]
    m_r = p[P_MR]
    J_r = p[P_JR]
    J_c = p[P_JC]
    K_i = p[P_KI]
    K_o = p[P_KO]
    K_c = p[P_KC]
    n = p[P_N]
    G_r = p[P_GR]
    mu_A = p[P_MUA]
    mu_B = p[P_MUB]
    mu_C = p[P_MUC]
    mu_D = p[P_MUD]
    mu_c = p[P_MUCP]
    v_reg = p[P_VREG]
    cd_i = p[P_CDI]
    cd_o = p[P_CDO]
    cd_c = p[P_CDC]
    ball = p[P_BALL] > 0.5
    frame = p[P_FRAME]
    c_rd = p[P_CRD]

    x = s[IX]
    y = s[IY]
    xd = s[IXD]
    yd = s[IYD]
    psi_c = s[IPSIC]
    omega_c = s[IWC]

    sum_x = 0.0
    sum_y = 0.0
    sum_cage = 0.0
    o_r = HEAD + B_R * n_b
    o_rd = HEAD + B_RD * n_b
    o_eps = HEAD + B_EPS * n_b
    o_psid = HEAD + B_PSID * n_b
    o_wr = HEAD + B_WR * n_b
    o_ei = HEAD + B_EI * n_b
    o_eo = HEAD + B_EO * n_b
    o_ec = HEAD + B_EC * n_b
    for j in range(n_b):
        r = s[o_r + j]
        rd = s[o_rd + j]
        eps = s[o_eps + j]
        psid = s[o_psid + j]
        omega_r = s[o_wr + j]

        # Eq. 18: theta_j = (j-1) 2 pi / N_b + psi_j, psi_j = psi_c + eps_j = psi_ref + eta.
        cos_0 = p[P_TABLE + j]
        sin_0 = p[P_TABLE + n_b + j]
        cos_b = cos_0 * cos_ref - sin_0 * sin_ref
        sin_b = sin_0 * cos_ref + cos_0 * sin_ref
        eta = psi_c - psi_ref + eps
        if abs(eta) < 1e-2:
            e2 = eta * eta
            cos_e = 1.0 - e2 * (0.5 - e2 * (1.0 / 24.0 - e2 / 720.0))
            sin_e = eta * (1.0 - e2 * (1.0 / 6.0 - e2 * (1.0 / 120.0 - e2 / 5040.0)))
        else:
            cos_e = math.cos(eta)
            sin_e = math.sin(eta)
        cos_t = cos_b * cos_e - sin_b * sin_e
        sin_t = sin_b * cos_e + cos_b * sin_e

        # Eqs. 2-5: Hertz contacts with the inner and the outer race (+ viscous damping).
        delta_i = x * cos_t + y * sin_t - r
        delta_i_dot = xd * cos_t + yd * sin_t + (-x * sin_t + y * cos_t) * psid - rd
        N_i = hertz(delta_i, delta_i_dot, K_i, cd_i, n, ball)
        N_o = hertz(r, rd, K_o, cd_o, n, ball)

        # Eqs. 6-7: front (N_c1) and rear (N_c2) pocket contact.
        d_c = eps * R_m
        d_c_dot = (psid - omega_c) * R_m
        if d_c > 0.0:
            N_c1 = hertz(d_c, d_c_dot, K_c, cd_c, n, ball)
            N_c2 = 0.0
        else:
            N_c1 = 0.0
            N_c2 = hertz(-d_c, -d_c_dot, K_c, cd_c, n, ball)

        # Eqs. 9-10: slip velocities, with the element's own orbital speed psi_dot_j.
        V_i = (omega_i - psid) * R_i - omega_r * R_r
        V_o = psid * R_o - omega_r * R_r

        # Eqs. 11-12: race friction, traction curve of Eq. 8 (zero out of contact).
        F_i = traction(V_i, mu_A, mu_B, mu_C, mu_D) * N_i if N_i > 0.0 else 0.0
        F_o = traction(V_o, mu_A, mu_B, mu_C, mu_D) * N_o if N_o > 0.0 else 0.0

        # Eqs. 13-14: pocket friction opposes the radial sliding of the element surface on
        # the pocket wall; its direction follows the sign of that sliding.
        Omega = psid - omega_r  # absolute spin of the element, counter-clockwise
        v_c1 = rd - Omega * R_r
        v_c2 = rd + Omega * R_r
        F_c1 = mu_c * N_c1 * smooth_sign(v_c1, v_reg) if N_c1 > 0.0 else 0.0
        F_c2 = mu_c * N_c2 * smooth_sign(v_c2, v_reg) if N_c2 > 0.0 else 0.0

        # Eq. 19: centrifugal force.
        F_c = m_r * psid * psid * R_m

        # Eq. 15 (radial), Eq. 16 (tangential), Eq. 17 (spin).
        rdd = (N_i - N_o - F_c1 - F_c2 + F_c + G_r * cos_t) / m_r
        psidd = (F_i - F_o - N_c1 + N_c2 - G_r * sin_t - c_rd * psid * R_m) / (m_r * R_m)
        omega_r_dot = ((F_i + F_o) * R_r - (F_c1 - F_c2) * R_r) / J_r + frame * psidd

        ds[o_r + j] = rd
        ds[o_rd + j] = rdd
        ds[o_eps + j] = psid - omega_c
        ds[o_psid + j] = psidd
        ds[o_wr + j] = omega_r_dot
        P_c = F_c1 * v_c1 + F_c2 * v_c2
        ds[o_ei + j] = F_i * V_i
        ds[o_eo + j] = F_o * V_o
        ds[o_ec + j] = P_c

        # Eq. 20 (cage) and Eqs. 22-23 (inner race) sums.
        sum_cage += N_c1 - N_c2
        sum_x += N_i * cos_t - F_i * sin_t
        sum_y += N_i * sin_t + F_i * cos_t

        if want_forces:
            forces[0, j] = N_i
            forces[1, j] = N_o
            forces[2, j] = N_c1
            forces[3, j] = N_c2
            forces[4, j] = F_i
            forces[5, j] = F_o
            forces[6, j] = V_i
            forces[7, j] = V_o
            forces[8, j] = P_c

    ds[IX] = xd
    ds[IY] = yd
    ds[IXD] = (W + p[P_WEXTRA] - sum_x) / m_i
    ds[IYD] = -sum_y / m_i
    ds[IPSIC] = omega_c
    ds[IWC] = (R_m * sum_cage - p[P_CCD] * omega_c) / J_c


@nb.njit(**_JIT)
def _runaway(s, n_b, limit_disp, limit_speed):
    """Error code for a state that is non-finite or has left the physical range."""
    total = 0.0
    for k in range(s.shape[0]):
        total += s[k]
    if not math.isfinite(total):
        return NONFINITE
    if abs(s[IX]) > limit_disp or abs(s[IY]) > limit_disp or abs(s[IWC]) > limit_speed:
        return RUNAWAY
    o_r = HEAD + B_R * n_b
    o_psid = HEAD + B_PSID * n_b
    for j in range(n_b):
        if abs(s[o_r + j]) > limit_disp or abs(s[o_psid + j]) > limit_speed:
            return RUNAWAY
    return OK


@nb.njit(**_JIT)
def rk4_run(s, k0, n_steps, dt, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
            out_states, out_inputs, limit_disp, limit_speed):
    """
    Advance state ``s`` in place by ``n_steps`` fixed RK4 steps of ``dt`` seconds.

    The model time of step k is ``k * dt`` (integer step counter, no drift); the shaft speed
    (knots_ts, knots_w) and the load (knots_tl, knots_W) are evaluated at every RK4 stage from
    their piecewise linear knots. After each step whose global
    index is a multiple of ``out_every`` the state is copied into ``out_states`` and
    (omega_i, W) into ``out_inputs``.

    Returns (error code, steps done, outputs written).
    """
    m = s.shape[0]
    n_b = int(p[P_NB])
    k1 = np.empty(m)
    k2 = np.empty(m)
    k3 = np.empty(m)
    k4 = np.empty(m)
    tmp = np.empty(m)
    forces = np.empty((9, 1))
    n_out = 0
    half = 0.5 * dt
    sixth = dt / 6.0
    for step in range(n_steps):
        k = k0 + step
        t = k * dt
        th = t + half
        t1 = (k + 1) * dt
        w0 = input_at(t, knots_ts, knots_w)
        wh = input_at(th, knots_ts, knots_w)
        w1 = input_at(t1, knots_ts, knots_w)
        W0 = input_at(t, knots_tl, knots_W)
        Wh = input_at(th, knots_tl, knots_W)
        W1 = input_at(t1, knots_tl, knots_W)
        psi_ref = s[IPSIC]
        cos_ref = math.cos(psi_ref)
        sin_ref = math.sin(psi_ref)
        rhs(s, w0, W0, p, k1, forces, False, psi_ref, cos_ref, sin_ref)
        for q in range(m):
            tmp[q] = s[q] + half * k1[q]
        rhs(tmp, wh, Wh, p, k2, forces, False, psi_ref, cos_ref, sin_ref)
        for q in range(m):
            tmp[q] = s[q] + half * k2[q]
        rhs(tmp, wh, Wh, p, k3, forces, False, psi_ref, cos_ref, sin_ref)
        for q in range(m):
            tmp[q] = s[q] + dt * k3[q]
        rhs(tmp, w1, W1, p, k4, forces, False, psi_ref, cos_ref, sin_ref)
        for q in range(m):
            s[q] += sixth * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
        if s[IPSIC] >= TWO_PI:
            s[IPSIC] -= TWO_PI
        elif s[IPSIC] < 0.0:
            s[IPSIC] += TWO_PI
        code = _runaway(s, n_b, limit_disp, limit_speed)
        if code != OK:
            return code, step + 1, n_out
        if (k + 1) % out_every == 0 and n_out < out_states.shape[0]:
            for q in range(m):
                out_states[n_out, q] = s[q]
            out_inputs[n_out, 0] = w1
            out_inputs[n_out, 1] = W1
            n_out += 1
    return OK, n_steps, n_out


@nb.njit(**_JIT)
def evaluate(states, inputs, p, forces_out, derivs_out):
    """
    Contact forces and state derivatives for a batch of recorded states.

    ``forces_out[k]`` gets the 9 x N_b table of :func:`rhs`; ``derivs_out[k]`` the derivative.
    """
    for k in range(states.shape[0]):
        psi_c = states[k, IPSIC]
        rhs(states[k], inputs[k, 0], inputs[k, 1], p, derivs_out[k], forces_out[k], True,
            psi_c, math.cos(psi_c), math.sin(psi_c))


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
    a, b, c, d = pr.traction.coefficients()
    m_eff_i = 1.0 / (1.0 / pr.m_r + pr.N_b / pr.m_i)
    m_eff_o = pr.m_r
    m_eff_c = 1.0 / (1.0 / pr.m_r + pr.N_b * pr.R_m ** 2 / pr.J_c)
    values = {
        'N_b': pr.N_b, 'R_i': pr.R_i, 'R_o': pr.R_o, 'R_m': pr.R_m, 'R_r': pr.R_r,
        'm_i': pr.m_i, 'm_r': pr.m_r, 'J_r': pr.J_r, 'J_c': pr.J_c,
        'K_i': pr.K_i, 'K_o': pr.K_o, 'K_c': pr.K_c, 'n': pr.n, 'G_r': pr.m_r * G,
        'mu_A': a, 'mu_B': b, 'mu_C': c, 'mu_D': d, 'mu_c': pr.mu_c, 'v_reg': pr.v_reg,
        'cd_i': 2.0 * pr.zeta * math.sqrt(pr.n * pr.K_i * m_eff_i),
        'cd_o': 2.0 * pr.zeta * math.sqrt(pr.n * pr.K_o * m_eff_o),
        'cd_c': 2.0 * pr.zeta * math.sqrt(pr.n * pr.K_c * m_eff_c),
        'is_ball': 1.0 if pr.is_ball else 0.0,
        'W_extra': pr.m_i * G if pr.inner_race_weight else 0.0,
        'frame_term': 1.0 if pr.frame_spin_term else 0.0,
        'c_rd': pr.c_rd, 'c_cd': pr.c_cd,
    }
    p = np.empty(P_TABLE + 2 * pr.N_b)
    for k, name in enumerate(P_NAMES):
        p[k] = values[name]
    angles = TWO_PI * np.arange(pr.N_b) / pr.N_b
    p[P_TABLE:P_TABLE + pr.N_b] = np.cos(angles)
    p[P_TABLE + pr.N_b:] = np.sin(angles)
    return p
