"""
The analytic Jacobian of the skid model, in one element pass beside the right-hand side.

Each element couples only to itself and to the six hub states, so J is an arrow matrix of
blocks A_j (5 x 5), B_j (5 x 6), C_j (3 x 5), E_j (the energy rows) and the hub block D
(6 x 6): :mod:`.ros2` lays them out. :func:`take_jacobian` forms them (docs/model.md,
"Jacobian").
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import elements as EP
from . import fastmath as fm
from . import layout as LY
from . import rhs as RH
from .fastmath import JIT as _JIT
from .laws import hertz_derivatives, hertz_q, pocket_friction_derivatives
from .ros2 import J_A, J_B, J_C, J_E, J_F, J_H, J_N, J_S, J_W, JL, N_BUF, N_HUB, N_VAR, VAR_ROWS
from .ros2_rhs import element_terms

N_INP = 8 * JL
N_OUT = N_BUF * JL

# What one call of :func:`take_jacobian` does.
JAC_ALL = 0
"""Take the whole Jacobian (and f0, hub0, Jw) at the state."""
JAC_PUT_IN = 1
"""Write the flagged elements' blocks A_j, B_j, C_j, E_j and shares of D at the state and put
those shares in D (the re-take of :func:`contact_blocks`, once their shares are out)."""

TOUCH = 1e-13
"""A pocket contact exactly at touch (eps_j = 0: the static start gives it to the elements at
theta_j = 0 and pi) gets in J the secant stiffness of the Hertz law over a deflection of
TOUCH R_m (m), rad: n K delta^(n-1) is 0 there but rises steeply (for n = 10/9, 2 % of K
at 1e-15 m). The structured finite differences had it from their perturbation of eps
(1e-13 rad); without it the Harris 1 kN run-up from rest was 1.6 % off RK4's cage speed at
1 ms (0.9 % with it, as before)."""


@nb.njit(inline='always', **_JIT)
def _rates_out(buf, k, j, u, o_r, f0, hub0):
    """
    Copy lane k of the Jacobian pass's stack buffer into element j's rates and hub terms.

    The eight rates (rows J_F: r, rd, eps, psi_dot, omega_r, E_i, E_o, E_c) go to f0's
    element blocks from ``o_r`` on, ``u`` apart; the three hub terms (rows J_H) to hub0.
    """
    for q in range(8):
        f0[o_r + np.uint64(q) * u + j] = buf[(J_F + q) * JL + k]
    for q in range(3):
        hub0[np.uint64(q) * u + j] = buf[(J_H + q) * JL + k]


@nb.njit(**_JIT)
def take_jacobian(s, omega_i, W, p, f0, hub0, jac, D, Jw, law, flags, mode, h_near):
    """
    Take the analytic Jacobian at s in one element pass; write f0, hub0 (series rotation).

    ``mode`` :data:`JAC_ALL` takes all of it (and writes ``flags``, below);
    :data:`JAC_PUT_IN` runs only the chunks that hold an element flagged in ``flags`` (bool,
    N_b) and acts on those elements alone: their blocks and shares of D written, and those
    shares added to D, their rates and hub terms at s written to f0's element rows and hub0
    (f0's hub rows and Jw untouched). Each element's share of D is kept in
    Workspace.jac (rows J_S), so that D always equals its constant part plus the shares kept.

    Returns (elements beyond the series of the rotation, elements near closing): an element
    is near closing if a race contact of its is open (no force) at s and closes within
    ``h_near`` s at its present rate and radial acceleration (the gap's second-order
    extrapolation; 0: none counted); :data:`JAC_ALL`
    flags them in ``flags``. The integrator then checks the step's prediction for those
    elements' contacts before its second stage (:func:`stiffening` of them alone).

    Closed-form derivatives of each element's forces (docs/model.md, "Jacobian"): the Hertz
    contacts (:func:`~.laws.hertz_derivatives`), the traction slope of Eq. 8
    (:func:`~.laws.traction_derivative`), the pocket friction's smooth sign
    (:func:`~.laws.pocket_friction_derivatives`), the centrifugal force, gravity and the
    rotation of theta_j (d theta_j / d eps_j = d theta_j / d psi_c = 1). Writes A, B, C, D,
    E and Jw (d f / d omega_i, all rows) as :func:`jacobian_fd` does, but for the rows that
    are the same for every element and state (:data:`CONST_ROWS`, written with the workspace).

    The elements run :data:`JL` at a time, each chunk as one SIMD iteration whose stores all
    go to a buffer on the stack (LLVM then needs no run-time overlap checks), and from there
    to the Jacobian's buffer and f0, hub0, Jw; a whole chunk's states come in, and its rows
    go out, as one vector move per row (:func:`~.fastmath.move_lanes`: scalar moves cost
    about 1 us of the 36-roller bearing's 4.6 us pass). theta_j is rotated by the series whatever
    eps_j: returns the number of elements beyond its range; then f0 is not exact, and the
    integrator takes it again (:func:`stage_rates`; hub0, which it does not use, stays as it
    is). In J the series is as good as exact (its error is eps^8 / 8!, 2.5e-13 at 0.1 rad),
    and a W-method keeps its order with any J.
    """
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    n_b = int(p[LY.P_NB])
    psi_c = s[LY.IPSIC]
    omega_c = s[LY.IWC]
    x = s[LY.IX]
    y = s[LY.IY]
    xd = s[LY.IXD]
    yd = s[LY.IYD]
    g = LY.shared_of(s, omega_i, psi_c, math.cos(psi_c), math.sin(psi_c))
    c = LY.params_of(p)
    n = c.n
    R_i, R_o, R_m, R_r = c.R_i, c.R_o, c.R_m, c.R_r
    m_r = c.m_r
    mR = m_r * R_m
    Rj = R_r / c.J_r
    fr = c.frame_term
    G_r = c.G_r
    r_ratio = R_r / R_m
    # Unsigned offsets and index, as in the kernel's element pass.
    u = np.uint64(n_b)
    o_r = np.uint64(LY.HEAD + LY.B_R * n_b)
    o_rd = o_r + u
    o_eps = o_rd + u
    o_psid = o_eps + u
    o_wr = o_psid + u
    o_ei = o_wr + u
    o_eo = o_ei + u
    o_ec = o_eo + u
    o_cos = np.uint64(LY.P_TABLE)
    o_sin = o_cos + u
    d_t = TOUCH * R_m
    kn_touch = hertz_q(d_t, 0.0, c.K_c, c.cd_c, n, law, c.da)[0] / d_t
    sum_x = 0.0
    sum_y = 0.0
    sum_cage = 0.0
    n_far = 0.0
    n_near = 0.0
    # sums over the elements of d hx, d hy (hub columns x, y, xd, yd, psi_c; omega_i) and
    # d hc / d omega_c
    hx_x = hx_y = hx_xd = hx_yd = hx_pc = hx_wi = 0.0
    hy_x = hy_y = hy_xd = hy_yd = hy_pc = hy_wi = 0.0
    hc_wc = 0.0
    inp = nb.carray(fm.stack_doubles(N_INP), N_INP)
    buf = nb.carray(fm.stack_doubles(N_OUT), N_OUT)
    for base in range(np.uint64(0), u, np.uint64(JL)):
        # The chunk's element states and cos, sin of theta_j0 on the stack; lanes past the
        # last element repeat it (and are left out of the sums and of the copy out).
        if mode != JAC_ALL:
            n_on = 0
            for k in range(min(u - base, np.uint64(JL))):
                n_on += 1 if flags[base + k] else 0
            if n_on == 0:
                continue
        for k in range(JL):
            jk = min(base + np.uint64(k), u - np.uint64(1))
            on = base + np.uint64(k) < u and (mode == JAC_ALL or flags[jk])
            inp[7 * JL + k] = 1.0 if on else 0.0
        if base + np.uint64(JL) <= u:  # (a whole chunk: vector moves)
            for q in range(5):
                fm.move_lanes(inp, np.uint64(q * JL), s, o_r + np.uint64(q) * u + base, JL)
            fm.move_lanes(inp, np.uint64(5 * JL), p, o_cos + base, JL)
            fm.move_lanes(inp, np.uint64(6 * JL), p, o_sin + base, JL)
        else:
            for k in range(JL):
                jk = min(base + np.uint64(k), u - np.uint64(1))
                inp[k] = s[o_r + jk]
                inp[JL + k] = s[o_rd + jk]
                inp[2 * JL + k] = s[o_eps + jk]
                inp[3 * JL + k] = s[o_psid + jk]
                inp[4 * JL + k] = s[o_wr + jk]
                inp[5 * JL + k] = p[o_cos + jk]
                inp[6 * JL + k] = p[o_sin + jk]
        for k in range(JL):  # one SIMD iteration: every store goes to the stack
            live = inp[7 * JL + k] != 0.0  # (in the sums: a live lane, flagged if not JAC_ALL)
            r = inp[k]
            rd = inp[JL + k]
            eps = inp[2 * JL + k]
            psid = inp[3 * JL + k]
            omega_r = inp[4 * JL + k]
            e = EP.element_motion(r, rd, eps, psid, omega_r, inp[5 * JL + k], inp[6 * JL + k], g,
                                  c, law, False, False)
            t = element_terms(e, rd, psid, omega_c, r_ratio)
            for q in range(8):  # (unrolled: a constant count)
                buf[(J_F + q) * JL + k] = t[q]
            hx = t[8]
            hy = t[9]
            hc = t[10]
            buf[J_H * JL + k] = hx
            buf[(J_H + 1) * JL + k] = hy
            buf[(J_H + 2) * JL + k] = hc
            ct = e.cos_t
            st = e.sin_t
            sum_x += hx if live else 0.0
            sum_y += hy if live else 0.0
            sum_cage += hc if live else 0.0
            n_far += 1.0 if (live and e.eta_abs >= EP.ETA_SERIES) else 0.0

            # Inner race contact: delta_i, its rate and their derivatives (theta: T1, T2).
            t1 = -x * st + y * ct
            delta_i = x * ct + y * st - r
            ddot_i = xd * ct + yd * st + t1 * psid - rd
            t2 = -xd * st + yd * ct - (x * ct + y * st) * psid
            kn_i, cn_i = hertz_derivatives(delta_i, ddot_i, e.q_i, c.K_i, c.cd_i, n)
            Ni_r = -kn_i
            Ni_rd = -cn_i
            Ni_th = kn_i * t1 + cn_i * t2
            Ni_p = cn_i * t1
            Ni_x = kn_i * ct - cn_i * st * psid
            Ni_y = kn_i * st + cn_i * ct * psid
            Ni_xd = cn_i * ct
            Ni_yd = cn_i * st
            # Outer race contact.
            kn_o, cn_o = hertz_derivatives(r, rd, e.q_o, c.K_o, c.cd_o, n)
            # (at its present rate and radial acceleration rdd: a roller pressed into a race
            # by the forces on it closes the contact before its rate would say)
            rdd_h = 0.5 * h_near * h_near * t[1]
            near = (((e.N_i <= 0.0) & (delta_i + h_near * ddot_i - rdd_h > 0.0))
                    | ((e.N_o <= 0.0) & (r + h_near * rd + rdd_h > 0.0)))
            n_near += 1.0 if (live & near) else 0.0
            buf[J_N * JL + k] = 1.0 if near else 0.0
            # Pocket contact (front: sg = 1, N_c1; rear: sg = -1, N_c2).
            touch = eps == 0.0  # at touch: as a front contact, with TOUCH's secant (below)
            front = eps * R_m > 0.0 or touch
            sg = 1.0 if front else -1.0
            d_c = abs(eps * R_m)
            dd_c = sg * (psid - omega_c) * R_m
            kn_c, cn_c = hertz_derivatives(d_c, dd_c, e.q_c, c.K_c, c.cd_c, n)
            kn_c = kn_touch if touch else kn_c
            N_c = e.N_c1 + e.N_c2
            Nc_e = kn_c * sg * R_m
            Nc_p = cn_c * sg * R_m
            Nc_wc = -Nc_p
            # Race traction (Eq. 8 slopes), F = mu N.
            mp_i = e.dmu_i
            mp_o = e.dmu_o
            mu_i = e.mu_i if e.N_i > 0.0 else 0.0
            mu_o = e.mu_o if e.N_o > 0.0 else 0.0
            s_i = e.N_i * mp_i
            s_o = e.N_o * mp_o
            Fi_r = mu_i * Ni_r
            Fi_rd = mu_i * Ni_rd
            Fi_th = mu_i * Ni_th
            Fi_p = mu_i * Ni_p - R_i * s_i
            Fi_w = -R_r * s_i
            Fi_wi = R_i * s_i
            Fi_x = mu_i * Ni_x
            Fi_y = mu_i * Ni_y
            Fi_xd = mu_i * Ni_xd
            Fi_yd = mu_i * Ni_yd
            Fo_r = mu_o * kn_o
            Fo_rd = mu_o * cn_o
            Fo_p = R_o * s_o
            Fo_w = -R_r * s_o
            # Pocket friction F_cp = mu_c N_c sign_s(v_c), v_c = rd - sg Omega_c R_r.
            v_c = e.v_c1 if front else e.v_c2
            F_cp = e.F_c1 + e.F_c2
            g_N, g_v = pocket_friction_derivatives(N_c, v_c, c)
            g_N = g_N if (N_c > 0.0 or touch) else 0.0
            g_v = g_v if N_c > 0.0 else 0.0
            sR = sg * R_r
            Fc_e = g_N * Nc_e
            Fc_p = g_N * Nc_p - sR * g_v
            Fc_wc = g_N * Nc_wc + sR * g_v
            Fc_rd = g_v
            Fc_w = sR * g_v

            # Eq. 15: rdd = (N_i - N_o - F_cp + m_r psid^2 R_m + G_r cos_t) / m_r
            buf[(J_A + 5) * JL + k] = (Ni_r - kn_o) / m_r
            buf[(J_A + 6) * JL + k] = (Ni_rd - cn_o - Fc_rd) / m_r
            buf[(J_A + 7) * JL + k] = (Ni_th - Fc_e - G_r * st) / m_r
            buf[(J_A + 8) * JL + k] = (Ni_p - Fc_p) / m_r + 2.0 * psid * R_m
            buf[(J_A + 9) * JL + k] = -Fc_w / m_r
            # Eq. 16: psidd = (F_i - F_o - sg N_c - G_r sin_t - c_rd psid R_m) / (m_r R_m)
            p_r = (Fi_r - Fo_r) / mR
            p_rd = (Fi_rd - Fo_rd) / mR
            p_e = (Fi_th - sg * Nc_e - G_r * ct) / mR
            p_p = (Fi_p - Fo_p - sg * Nc_p - c.c_rd * R_m) / mR
            p_w = (Fi_w - Fo_w) / mR
            buf[(J_A + 15) * JL + k] = p_r
            buf[(J_A + 16) * JL + k] = p_rd
            buf[(J_A + 17) * JL + k] = p_e
            buf[(J_A + 18) * JL + k] = p_p
            buf[(J_A + 19) * JL + k] = p_w
            # Eq. 17: omega_r_dot = ((F_i + F_o) - sg F_cp) R_r / J_r + frame psidd
            buf[(J_A + 20) * JL + k] = (Fi_r + Fo_r) * Rj + fr * p_r
            buf[(J_A + 21) * JL + k] = (Fi_rd + Fo_rd - sg * Fc_rd) * Rj + fr * p_rd
            buf[(J_A + 22) * JL + k] = (Fi_th - sg * Fc_e) * Rj + fr * p_e
            buf[(J_A + 23) * JL + k] = (Fi_p + Fo_p - sg * Fc_p) * Rj + fr * p_p
            buf[(J_A + 24) * JL + k] = (Fi_w + Fo_w - sg * Fc_w) * Rj + fr * p_w
            # B: on the hub states x, y, xd, yd, psi_c (theta), omega_c
            buf[(J_B + 6) * JL + k] = Ni_x / m_r
            buf[(J_B + 7) * JL + k] = Ni_y / m_r
            buf[(J_B + 8) * JL + k] = Ni_xd / m_r
            buf[(J_B + 9) * JL + k] = Ni_yd / m_r
            buf[(J_B + 10) * JL + k] = (Ni_th - G_r * st) / m_r
            buf[(J_B + 11) * JL + k] = -Fc_wc / m_r
            b_x = Fi_x / mR
            b_y = Fi_y / mR
            b_xd = Fi_xd / mR
            b_yd = Fi_yd / mR
            b_pc = (Fi_th - G_r * ct) / mR
            b_wc = -sg * Nc_wc / mR
            buf[(J_B + 18) * JL + k] = b_x
            buf[(J_B + 19) * JL + k] = b_y
            buf[(J_B + 20) * JL + k] = b_xd
            buf[(J_B + 21) * JL + k] = b_yd
            buf[(J_B + 22) * JL + k] = b_pc
            buf[(J_B + 23) * JL + k] = b_wc
            buf[(J_B + 24) * JL + k] = Fi_x * Rj + fr * b_x
            buf[(J_B + 25) * JL + k] = Fi_y * Rj + fr * b_y
            buf[(J_B + 26) * JL + k] = Fi_xd * Rj + fr * b_xd
            buf[(J_B + 27) * JL + k] = Fi_yd * Rj + fr * b_yd
            buf[(J_B + 28) * JL + k] = Fi_th * Rj + fr * b_pc
            buf[(J_B + 29) * JL + k] = -sg * Fc_wc * Rj + fr * b_wc
            # C: hx = N_i cos_t - F_i sin_t, hy = N_i sin_t + F_i cos_t, hc = sg (N_c - r F_cp)
            buf[(J_C + 0) * JL + k] = ct * Ni_r - st * Fi_r
            buf[(J_C + 1) * JL + k] = ct * Ni_rd - st * Fi_rd
            d_hx_pc = ct * Ni_th - st * Fi_th - hy  # (theta = psi_c + eps: also D's psi_c)
            d_hy_pc = st * Ni_th + ct * Fi_th + hx
            buf[(J_C + 2) * JL + k] = d_hx_pc
            buf[(J_C + 3) * JL + k] = ct * Ni_p - st * Fi_p
            buf[(J_C + 4) * JL + k] = -st * Fi_w
            buf[(J_C + 5) * JL + k] = st * Ni_r + ct * Fi_r
            buf[(J_C + 6) * JL + k] = st * Ni_rd + ct * Fi_rd
            buf[(J_C + 7) * JL + k] = d_hy_pc
            buf[(J_C + 8) * JL + k] = st * Ni_p + ct * Fi_p
            buf[(J_C + 9) * JL + k] = ct * Fi_w
            buf[(J_C + 11) * JL + k] = -sg * r_ratio * Fc_rd
            buf[(J_C + 12) * JL + k] = sg * (Nc_e - r_ratio * Fc_e)
            buf[(J_C + 13) * JL + k] = sg * (Nc_p - r_ratio * Fc_p)
            buf[(J_C + 14) * JL + k] = -sg * r_ratio * Fc_w
            # the element's share of D (kept: a re-take swaps it, :func:`contact_blocks`)
            d_hx_x = ct * Ni_x - st * Fi_x
            d_hx_y = ct * Ni_y - st * Fi_y
            d_hx_xd = ct * Ni_xd - st * Fi_xd
            d_hx_yd = ct * Ni_yd - st * Fi_yd
            d_hy_x = st * Ni_x + ct * Fi_x
            d_hy_y = st * Ni_y + ct * Fi_y
            d_hy_xd = st * Ni_xd + ct * Fi_xd
            d_hy_yd = st * Ni_yd + ct * Fi_yd
            d_hc_wc = sg * (Nc_wc - r_ratio * Fc_wc)
            buf[J_S * JL + k] = d_hx_x
            buf[(J_S + 1) * JL + k] = d_hx_y
            buf[(J_S + 2) * JL + k] = d_hx_xd
            buf[(J_S + 3) * JL + k] = d_hx_yd
            buf[(J_S + 4) * JL + k] = d_hx_pc
            buf[(J_S + 5) * JL + k] = d_hy_x
            buf[(J_S + 6) * JL + k] = d_hy_y
            buf[(J_S + 7) * JL + k] = d_hy_xd
            buf[(J_S + 8) * JL + k] = d_hy_yd
            buf[(J_S + 9) * JL + k] = d_hy_pc
            buf[(J_S + 10) * JL + k] = d_hc_wc
            hx_x += d_hx_x if live else 0.0
            hx_y += d_hx_y if live else 0.0
            hx_xd += d_hx_xd if live else 0.0
            hx_yd += d_hx_yd if live else 0.0
            hx_pc += d_hx_pc if live else 0.0
            hx_wi += -st * Fi_wi if live else 0.0
            hy_x += d_hy_x if live else 0.0
            hy_y += d_hy_y if live else 0.0
            hy_xd += d_hy_xd if live else 0.0
            hy_yd += d_hy_yd if live else 0.0
            hy_pc += d_hy_pc if live else 0.0
            hy_wi += ct * Fi_wi if live else 0.0
            hc_wc += d_hc_wc if live else 0.0
            # E: P_i = F_i V_i, P_o = F_o V_o, P_c = F_cp v_c on the element, then hub states
            V_i = e.V_i
            V_o = e.V_o
            F_i = e.F_i
            F_o = e.F_o
            buf[(J_E + 0) * JL + k] = V_i * Fi_r
            buf[(J_E + 1) * JL + k] = V_i * Fi_rd
            buf[(J_E + 2) * JL + k] = V_i * Fi_th
            buf[(J_E + 3) * JL + k] = V_i * Fi_p - F_i * R_i
            buf[(J_E + 4) * JL + k] = V_i * Fi_w - F_i * R_r
            buf[(J_E + 5) * JL + k] = V_i * Fi_x
            buf[(J_E + 6) * JL + k] = V_i * Fi_y
            buf[(J_E + 7) * JL + k] = V_i * Fi_xd
            buf[(J_E + 8) * JL + k] = V_i * Fi_yd
            buf[(J_E + 9) * JL + k] = V_i * Fi_th
            buf[(J_E + 11) * JL + k] = V_o * Fo_r
            buf[(J_E + 12) * JL + k] = V_o * Fo_rd
            buf[(J_E + 14) * JL + k] = V_o * Fo_p + F_o * R_o
            buf[(J_E + 15) * JL + k] = V_o * Fo_w - F_o * R_r
            buf[(J_E + 23) * JL + k] = v_c * Fc_rd + F_cp
            buf[(J_E + 24) * JL + k] = v_c * Fc_e
            buf[(J_E + 25) * JL + k] = v_c * Fc_p - sR * F_cp
            buf[(J_E + 26) * JL + k] = v_c * Fc_w + sR * F_cp
            buf[(J_E + 32) * JL + k] = v_c * Fc_wc + sR * F_cp
            # d f / d omega_i (through V_i)
            w_p = Fi_wi / mR
            buf[(J_W) * JL + k] = w_p
            buf[(J_W + 1) * JL + k] = Fi_wi * Rj + fr * w_p
            buf[(J_W + 2) * JL + k] = V_i * Fi_wi + F_i * R_i
        # out of the stack: the blocks to the Jacobian's buffer, f0, hub0 and Jw's element
        # blocks to theirs (whole vectors for a whole chunk)
        n_live = min(u - base, np.uint64(JL))
        if mode == JAC_PUT_IN:
            for k in range(n_live):
                if flags[base + k]:
                    j = base + k
                    for i in range(N_VAR):
                        row = VAR_ROWS[i]
                        jac[np.uint64(row) * u + j] = buf[row * JL + k]
                    # the element's rates and hub terms at s (for :func:`_anchor`)
                    _rates_out(buf, k, j, u, o_r, f0, hub0)
            continue
        if n_live == JL:
            for i in range(N_VAR):
                row = VAR_ROWS[i]
                fm.move_lanes(jac, row * u + base, buf, row * np.uint64(JL), JL)
            for q in range(8):
                fm.move_lanes(f0, o_r + np.uint64(q) * u + base, buf,
                              np.uint64((J_F + q) * JL), JL)
            for q in range(3):
                fm.move_lanes(hub0, np.uint64(q) * u + base, buf,
                              np.uint64((J_H + q) * JL), JL)
        else:
            for i in range(N_VAR):
                row = VAR_ROWS[i]
                for k in range(n_live):
                    jac[np.uint64(row) * u + base + k] = buf[row * JL + k]
            for k in range(n_live):
                _rates_out(buf, k, base + k, u, o_r, f0, hub0)
        for k in range(n_live):
            j = base + k
            flags[j] = buf[J_N * JL + k] != 0.0
            Jw[o_r + j] = 0.0
            Jw[o_rd + j] = 0.0
            Jw[o_eps + j] = 0.0
            Jw[o_psid + j] = buf[J_W * JL + k]
            Jw[o_wr + j] = buf[(J_W + 1) * JL + k]
            Jw[o_ei + j] = buf[(J_W + 2) * JL + k]
            Jw[o_eo + j] = 0.0
            Jw[o_ec + j] = 0.0
    inv_mi = 1.0 / p[LY.P_MI]
    if mode != JAC_ALL:
        # the flagged elements' shares of D's hub rows, in
        D[LY.IXD, LY.IX] -= hx_x * inv_mi
        D[LY.IXD, LY.IY] -= hx_y * inv_mi
        D[LY.IXD, LY.IXD] -= hx_xd * inv_mi
        D[LY.IXD, LY.IYD] -= hx_yd * inv_mi
        D[LY.IXD, LY.IPSIC] -= hx_pc * inv_mi
        D[LY.IYD, LY.IX] -= hy_x * inv_mi
        D[LY.IYD, LY.IY] -= hy_y * inv_mi
        D[LY.IYD, LY.IXD] -= hy_xd * inv_mi
        D[LY.IYD, LY.IYD] -= hy_yd * inv_mi
        D[LY.IYD, LY.IPSIC] -= hy_pc * inv_mi
        D[LY.IWC, LY.IWC] += R_m * hc_wc / p[LY.P_JC]
        return n_far, n_near
    RH.hub_rates(s, W, p, f0, sum_x, sum_y, sum_cage)
    # D: the hub rows (Eqs. 20, 22-23) on the hub states
    for a in range(N_HUB):
        for b in range(N_HUB):
            D[a, b] = 0.0
    D[LY.IX, LY.IXD] = 1.0
    D[LY.IY, LY.IYD] = 1.0
    D[LY.IPSIC, LY.IWC] = 1.0
    D[LY.IXD, LY.IX] = -hx_x * inv_mi
    D[LY.IXD, LY.IY] = -hx_y * inv_mi
    D[LY.IXD, LY.IXD] = -hx_xd * inv_mi
    D[LY.IXD, LY.IYD] = -hx_yd * inv_mi
    D[LY.IXD, LY.IPSIC] = -hx_pc * inv_mi
    D[LY.IYD, LY.IX] = -hy_x * inv_mi
    D[LY.IYD, LY.IY] = -hy_y * inv_mi
    D[LY.IYD, LY.IXD] = -hy_xd * inv_mi
    D[LY.IYD, LY.IYD] = -hy_yd * inv_mi
    D[LY.IYD, LY.IPSIC] = -hy_pc * inv_mi
    D[LY.IWC, LY.IWC] = (R_m * hc_wc - p[LY.P_CCD]) / p[LY.P_JC]
    for a in range(N_HUB):
        Jw[a] = 0.0
    Jw[LY.IXD] = -hx_wi * inv_mi
    Jw[LY.IYD] = -hy_wi * inv_mi
    return n_far, n_near


@nb.njit(**_JIT)
def jacobian_at(s, omega_i, W, p, jac, D, Jw, law):
    """Take the integrator's (analytic) Jacobian at s (scratch of its own; tests, bench)."""
    m = s.shape[0]
    n_b = int(p[LY.P_NB])
    take_jacobian(s, omega_i, W, p, np.empty(m), np.empty(3 * n_b), jac, D, Jw, law,
                  np.zeros(n_b, dtype=np.bool_), fm.runtime(JAC_ALL), 0.0)


@nb.njit(**_JIT)
def jacobian_repeat(s, p, jac, D, Jw, n, law):
    """Take the analytic Jacobian at s n times (omega_i 100 rad/s, W 1 N; the bench's timing)."""
    for _ in range(n):
        jacobian_at(s, 100.0, 1.0, p, jac, D, Jw, law)
