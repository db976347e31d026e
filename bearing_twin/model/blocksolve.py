"""
The linear algebra of the implicit integrator: W = I - gamma h J factored and solved in O(N_b).

The rows of r and eps are kinematic, so per element a 3 x 3 block M_j on (rd, psi_dot,
omega_r), LU-factored without pivoting, and G_j = gamma h M_j^-1 B'_j; the hub by the Schur
complement S = I - gamma h D - gamma h sum_j C_j G_j (6 x 6, partial pivoting).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from . import fastmath as fm
from . import layout as LY
from .fastmath import JIT as _JIT
from .ros2 import JL, N_HUB, N_LOC, N_LU


@nb.njit(**_JIT)
@fm.scalar_loops
def _lu(a, piv, n):
    """LU factors with partial pivoting of the n x n matrix a, in place (piv: row swaps)."""
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    for col in range(n):
        best = col
        big = abs(a[col, col])
        for r in range(col + 1, n):
            v = abs(a[r, col])
            if v > big:
                big = v
                best = r
        piv[col] = best
        if best != col:
            for q in range(n):
                t = a[col, q]
                a[col, q] = a[best, q]
                a[best, q] = t
        inv = 1.0 / a[col, col]
        for r in range(col + 1, n):
            f = a[r, col] * inv
            a[r, col] = f
            for q in range(col + 1, n):
                a[r, q] -= f * a[col, q]


@nb.njit(**_JIT)
@fm.scalar_loops
def _lu_solve(a, piv, x, n):
    """Solve (factors of :func:`_lu`) a x = x in place for one vector x of length n."""
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    for col in range(n):
        r = piv[col]
        if r != col:
            t = x[col]
            x[col] = x[r]
            x[r] = t
    for r in range(1, n):
        acc = x[r]
        for q in range(r):
            acc -= a[r, q] * x[q]
        x[r] = acc
    for r in range(n - 1, -1, -1):
        acc = x[r]
        for q in range(r + 1, n):
            acc -= a[r, q] * x[q]
        x[r] = acc / a[r, r]


@nb.njit(inline='always', **_JIT)
def _g_column(B, A, G, j, hcol, gh, l10, l20, l21, m01, m02, u12, d0, d1, d2):
    """
    Write hub column ``hcol`` (a literal) of G_j = gh M_j^-1 B'_j.

    gh B'_j: the hub columns of rows 1, 3, 4, with k_eps's -gh k_omega_c put in.
    """
    wc = 1.0 if hcol == LY.IWC else 0.0
    y0 = gh * (B[1, hcol, j] - gh * A[1, 2, j] * wc)
    y1 = gh * (B[3, hcol, j] - gh * A[3, 2, j] * wc)
    y2 = gh * (B[4, hcol, j] - gh * A[4, 2, j] * wc)
    y1 -= l10 * y0
    y2 -= l20 * y0 + l21 * y1
    x2 = y2 * d2
    x1 = (y1 - u12 * x2) * d1
    G[hcol, j] = (y0 - m01 * x1 - m02 * x2) * d0
    G[N_HUB + hcol, j] = x1
    G[2 * N_HUB + hcol, j] = x2


@nb.njit(inline='always', **_JIT)
def _cg_column(C, G, j, hcol, gh):
    """Return the C_j G_j terms of hub column ``hcol`` for the rows IXD, IYD, IWC of S."""
    wg = gh if hcol == LY.IWC else 0.0
    x0 = G[hcol, j]
    x1 = G[N_HUB + hcol, j]
    x2 = G[2 * N_HUB + hcol, j]
    # C_j on the reduced states (r and eps put in), G_j's eps row being gh (x1 - [omega_c])
    return (((C[0, 1, j] + gh * C[0, 0, j]) * x0 + (C[0, 3, j] + gh * C[0, 2, j]) * x1
             + C[0, 4, j] * x2 - C[0, 2, j] * wg),
            ((C[1, 1, j] + gh * C[1, 0, j]) * x0 + (C[1, 3, j] + gh * C[1, 2, j]) * x1
             + C[1, 4, j] * x2 - C[1, 2, j] * wg),
            ((C[2, 1, j] + gh * C[2, 0, j]) * x0 + (C[2, 3, j] + gh * C[2, 2, j]) * x1
             + C[2, 4, j] * x2 - C[2, 2, j] * wg))


@nb.njit(inline='always', **_JIT)
def factor_element(gh, g2, A, B, lu, G, j):
    """Write element j's reduced factors (M_j's LU and the slots of ``lu``) and its G_j."""
    # M_j on (rd, psid, omega_r): rows 1, 3, 4 of I - gh A with r and eps put in
    m00 = 1.0 - gh * A[1, 1, j] - g2 * A[1, 0, j]
    m01 = -gh * A[1, 3, j] - g2 * A[1, 2, j]
    m02 = -gh * A[1, 4, j]
    m10 = -gh * A[3, 1, j] - g2 * A[3, 0, j]
    m11 = 1.0 - gh * A[3, 3, j] - g2 * A[3, 2, j]
    m12 = -gh * A[3, 4, j]
    m20 = -gh * A[4, 1, j] - g2 * A[4, 0, j]
    m21 = -gh * A[4, 3, j] - g2 * A[4, 2, j]
    m22 = 1.0 - gh * A[4, 4, j]
    d0 = 1.0 / m00
    l10 = m10 * d0
    l20 = m20 * d0
    u12 = m12 - l10 * m02
    d1 = 1.0 / (m11 - l10 * m01)
    l21 = (m21 - l20 * m01) * d1
    d2 = 1.0 / (m22 - l20 * m02 - l21 * u12)
    lu[0, j] = l10
    lu[1, j] = l20
    lu[2, j] = l21
    lu[3, j] = m01
    lu[4, j] = m02
    lu[5, j] = u12
    lu[6, j] = d0
    lu[7, j] = d1
    lu[8, j] = d2
    lu[9, j] = gh * A[1, 0, j]
    lu[10, j] = gh * A[3, 0, j]
    lu[11, j] = gh * A[4, 0, j]
    lu[12, j] = gh * A[1, 2, j]
    lu[13, j] = gh * A[3, 2, j]
    lu[14, j] = gh * A[4, 2, j]
    # G_j per hub column, written out (a loop inside would keep the element loop
    # from compiling to SIMD code)
    _g_column(B, A, G, j, 0, gh, l10, l20, l21, m01, m02, u12, d0, d1, d2)
    _g_column(B, A, G, j, 1, gh, l10, l20, l21, m01, m02, u12, d0, d1, d2)
    _g_column(B, A, G, j, 2, gh, l10, l20, l21, m01, m02, u12, d0, d1, d2)
    _g_column(B, A, G, j, 3, gh, l10, l20, l21, m01, m02, u12, d0, d1, d2)
    _g_column(B, A, G, j, 4, gh, l10, l20, l21, m01, m02, u12, d0, d1, d2)
    _g_column(B, A, G, j, 5, gh, l10, l20, l21, m01, m02, u12, d0, d1, d2)


@nb.njit(**_JIT)
def _schur(p, gh, C, D, G, S, piv_s):
    """S = I - gh D - gh sum_j C_j G_j (scaled to the hub rows), LU-factored in place."""
    fm.inline_into_callers()
    n_b = int(p[LY.P_NB])
    u = np.uint64(n_b)
    sc0 = -gh / p[LY.P_MI]
    sc2 = gh * p[LY.P_RM] / p[LY.P_JC]
    for a in range(N_HUB):
        for b in range(N_HUB):
            S[a, b] = (1.0 if a == b else 0.0) - gh * D[a, b]
    sx0 = sx1 = sx2 = sx3 = sx4 = sx5 = 0.0
    sy0 = sy1 = sy2 = sy3 = sy4 = sy5 = 0.0
    sc0_ = sc1_ = sc2_ = sc3_ = sc4_ = sc5_ = 0.0
    # S -= sum_j C_j G_j (scaled), as sums in registers: a loop of its own
    for j in range(u):
        a0 = _cg_column(C, G, j, 0, gh)
        a1 = _cg_column(C, G, j, 1, gh)
        a2 = _cg_column(C, G, j, 2, gh)
        a3 = _cg_column(C, G, j, 3, gh)
        a4 = _cg_column(C, G, j, 4, gh)
        a5 = _cg_column(C, G, j, 5, gh)
        sx0 += a0[0]
        sy0 += a0[1]
        sc0_ += a0[2]
        sx1 += a1[0]
        sy1 += a1[1]
        sc1_ += a1[2]
        sx2 += a2[0]
        sy2 += a2[1]
        sc2_ += a2[2]
        sx3 += a3[0]
        sy3 += a3[1]
        sc3_ += a3[2]
        sx4 += a4[0]
        sy4 += a4[1]
        sc4_ += a4[2]
        sx5 += a5[0]
        sy5 += a5[1]
        sc5_ += a5[2]
    sums = ((sx0, sy0, sc0_), (sx1, sy1, sc1_), (sx2, sy2, sc2_), (sx3, sy3, sc3_),
            (sx4, sy4, sc4_), (sx5, sy5, sc5_))
    for hcol in range(N_HUB):
        S[LY.IXD, hcol] -= sc0 * sums[hcol][0]
        S[LY.IYD, hcol] -= sc0 * sums[hcol][1]
        S[LY.IWC, hcol] -= sc2 * sums[hcol][2]
    _lu(S, piv_s, N_HUB)


_M_ROWS = (1, 3, 4)
"""Rows of A_j and B_j that the reduced factors read (rd, psi_dot, omega_r)."""
_N_AS = N_LOC * N_LOC * JL
_N_BS = N_LOC * N_HUB * JL
_N_LUS = N_LU * JL
_N_GS = 3 * N_HUB * JL


@nb.njit(**_JIT)
def _factor_elements(p, gh, A, B, lu, G, flags, only):
    """
    Write the reduced factors and G_j of every element (``only``: of those flagged in flags).

    :data:`JL` elements at a time: their rows of A_j, B_j onto the stack, one SIMD iteration
    of :func:`factor_element` there, and its factors back (each lane's loads and stores
    then on the stack, which LLVM vectorizes without run-time overlap checks; the loop over
    the elements in place stayed scalar, 1.2 us of 36 rollers).
    """
    fm.inline_into_callers()
    n_b = int(p[LY.P_NB])
    u = np.uint64(n_b)
    g2 = gh * gh
    a_s = nb.carray(fm.stack_doubles(_N_AS), (N_LOC, N_LOC, JL))
    b_s = nb.carray(fm.stack_doubles(_N_BS), (N_LOC, N_HUB, JL))
    lu_s = nb.carray(fm.stack_doubles(_N_LUS), (N_LU, JL))
    g_s = nb.carray(fm.stack_doubles(_N_GS), (3 * N_HUB, JL))
    for base in range(np.uint64(0), u, np.uint64(JL)):
        n_live = min(u - base, np.uint64(JL))
        if only:
            n_on = 0
            for k in range(n_live):
                n_on += 1 if flags[base + k] else 0
            if n_on == 0:
                continue
        if n_live == JL:
            for r in _M_ROWS:
                for c in range(N_LOC):
                    fm.move_lanes(a_s, np.uint64((r * N_LOC + c) * JL), A,
                                  np.uint64(r * N_LOC + c) * u + base, JL)
                for c in range(N_HUB):
                    fm.move_lanes(b_s, np.uint64((r * N_HUB + c) * JL), B,
                                  np.uint64(r * N_HUB + c) * u + base, JL)
        else:
            for r in _M_ROWS:
                for c in range(N_LOC):
                    for k in range(JL):
                        a_s[r, c, k] = A[r, c, min(base + np.uint64(k), u - np.uint64(1))]
                for c in range(N_HUB):
                    for k in range(JL):
                        b_s[r, c, k] = B[r, c, min(base + np.uint64(k), u - np.uint64(1))]
        for k in range(JL):  # one SIMD iteration
            factor_element(gh, g2, a_s, b_s, lu_s, g_s, k)
        if n_live == JL and not only:
            for q in range(N_LU):
                fm.move_lanes(lu, np.uint64(q) * u + base, lu_s, np.uint64(q * JL), JL)
            for q in range(3 * N_HUB):
                fm.move_lanes(G, np.uint64(q) * u + base, g_s, np.uint64(q * JL), JL)
            continue
        for k in range(n_live):
            if only and not flags[base + k]:
                continue
            for q in range(N_LU):
                lu[q, base + k] = lu_s[q, k]
            for q in range(3 * N_HUB):
                G[q, base + k] = g_s[q, k]


@nb.njit(**_JIT)
@fm.scalar_loops
def factor(p, gh, A, B, C, D, lu, G, S, piv_s):
    """
    Factors of W = I - gh J for gh = gamma h: the reduced M_j, G_j and the Schur S.

    The rows r and eps of J are kinematic, r' = rd and eps' = psi_dot - omega_c (rows 0 and 2
    of A_j and B_j are constant, written with the workspace: :data:`CONST_ROWS`), so
    k_r = f_r + gh k_rd and k_eps = f_eps + gh (k_psid - k_omega_c) are put into the other
    three rows. Per element that leaves the 3 x 3 block M_j on (rd, psi_dot, omega_r),
    LU-factored without pivoting (its pivots were checked over the envelope grid:
    docs/performance.md), into ``lu`` (N_LU x N_b: one row per slot, unit strides over the
    elements), and G_j = gh M_j^-1 B'_j into ``G`` (3 N_HUB x N_b). The rows of C act on the
    hub rows IXD, IYD (minus the sums over m_i) and IWC (R_m / J_c times the torque sum).
    The elements run :data:`JL` at a time (:func:`_factor_elements`).
    """
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    # (an empty flags array of refactor's type: one compiled _factor_elements for both)
    _factor_elements(p, gh, A, B, lu, G, np.empty(0, dtype=np.bool_), fm.runtime(False))
    _schur(p, gh, C, D, G, S, piv_s)


@nb.njit(**_JIT)
@fm.scalar_loops
def refactor(p, gh, A, B, C, D, lu, G, S, piv_s, flags):
    """
    Form the factors of :func:`factor` again after a re-take of the flagged elements' blocks.

    Only the flagged elements' M_j and G_j are factored again; S, which sums over all
    elements, is formed again from D and every C_j G_j. The flagged elements' factors are
    those :func:`factor` gives, to the bit (the same SIMD iteration).
    """
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    _factor_elements(p, gh, A, B, lu, G, flags, fm.runtime(True))
    _schur(p, gh, C, D, G, S, piv_s)


@nb.njit(inline='always', **_JIT)
def energy_row(E, a, j, kr, krd, keps, kpsid, kwr, k0, k1, k2, k3, k4, k5):
    """
    Return row ``a`` of E_j times the element's and the hub's k.

    The structural zeros of E_j (:data:`CONST_ROWS`) are left out: P_i does not depend on
    omega_c, P_o on eps nor on the hub, P_c on r nor on x, y, xd, yd, psi_c.
    """
    if a == 0:
        return (E[0, 0, j] * kr + E[0, 1, j] * krd + E[0, 2, j] * keps + E[0, 3, j] * kpsid
                + E[0, 4, j] * kwr + E[0, 5, j] * k0 + E[0, 6, j] * k1 + E[0, 7, j] * k2
                + E[0, 8, j] * k3 + E[0, 9, j] * k4)
    if a == 1:
        return E[1, 0, j] * kr + E[1, 1, j] * krd + E[1, 3, j] * kpsid + E[1, 4, j] * kwr
    return (E[2, 1, j] * krd + E[2, 2, j] * keps + E[2, 3, j] * kpsid + E[2, 4, j] * kwr
            + E[2, 10, j] * k5)


@nb.njit(inline='always', **_JIT)
def _reduced_solve(lu, j, f_r, f_rd, f_e, f_psid, f_wr):
    """
    Return element j's (k_rd, k_psi_dot, k_omega_r) of M_j k = f' (factors of :func:`factor`).

    f' is the element's right-hand side on (rd, psi_dot, omega_r) with its rows r and eps
    (``f_r``, ``f_e``) put in; the hub's part G_j k_H is not in it.
    """
    y0 = f_rd + lu[9, j] * f_r + lu[12, j] * f_e
    y1 = f_psid + lu[10, j] * f_r + lu[13, j] * f_e
    y2 = f_wr + lu[11, j] * f_r + lu[14, j] * f_e
    y1 -= lu[0, j] * y0
    y2 -= lu[1, j] * y0 + lu[2, j] * y1
    x2 = y2 * lu[8, j]
    x1 = (y1 - lu[5, j] * x2) * lu[7, j]
    x0 = (y0 - lu[3, j] * x1 - lu[4, j] * x2) * lu[6, j]
    return x0, x1, x2


@nb.njit(**_JIT)
@fm.scalar_loops
def solve(p, gh, f, k, lu, C, G, S, piv_s, E, kh):
    """
    Solve W k = f (factors of :func:`factor`).

    Per element the reduced 3 x 3 solve and the r and eps parts from the kinematic rows;
    then the hub by S, and each element's share G_j k_H. The energies do not act back: their
    rows of W are (-gh E_j, I), so k_E = f_E + gh E_j k once the dynamic states' k is known.

    kh (N_HUB) is scratch.
    """
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    n_b = int(p[LY.P_NB])
    sc0 = -gh / p[LY.P_MI]
    sc2 = gh * p[LY.P_RM] / p[LY.P_JC]
    u = np.uint64(n_b)
    o_r = np.uint64(LY.HEAD + LY.B_R * n_b)
    o_rd = np.uint64(LY.HEAD + LY.B_RD * n_b)
    o_eps = np.uint64(LY.HEAD + LY.B_EPS * n_b)
    o_psid = np.uint64(LY.HEAD + LY.B_PSID * n_b)
    o_wr = np.uint64(LY.HEAD + LY.B_WR * n_b)
    h0 = 0.0
    h1 = 0.0
    h2 = 0.0
    for j in range(u):
        f_r = f[o_r + j]
        f_e = f[o_eps + j]
        x0, x1, x2 = _reduced_solve(lu, j, f_r, f[o_rd + j], f_e, f[o_psid + j], f[o_wr + j])
        u_r = f_r + gh * x0
        u_e = f_e + gh * x1
        k[o_rd + j] = x0
        k[o_psid + j] = x1
        k[o_wr + j] = x2
        h0 += (C[0, 0, j] * u_r + C[0, 1, j] * x0 + C[0, 2, j] * u_e + C[0, 3, j] * x1
               + C[0, 4, j] * x2)
        h1 += (C[1, 0, j] * u_r + C[1, 1, j] * x0 + C[1, 2, j] * u_e + C[1, 3, j] * x1
               + C[1, 4, j] * x2)
        h2 += (C[2, 0, j] * u_r + C[2, 1, j] * x0 + C[2, 2, j] * u_e + C[2, 3, j] * x1
               + C[2, 4, j] * x2)
    for a in range(N_HUB):
        kh[a] = f[a]
    kh[LY.IXD] += sc0 * h0
    kh[LY.IYD] += sc0 * h1
    kh[LY.IWC] += sc2 * h2
    _lu_solve(S, piv_s, kh, N_HUB)
    for a in range(N_HUB):
        k[a] = kh[a]
    kwc = kh[LY.IWC]
    k0, k1, k2, k3, k4, k5 = kh[0], kh[1], kh[2], kh[3], kh[4], kh[5]
    # (the sums over the hub columns written out: a loop inside would keep the element
    # loops from compiling to SIMD code)
    for j in range(u):
        a0 = (k[o_rd + j] + G[0, j] * k0 + G[1, j] * k1 + G[2, j] * k2 + G[3, j] * k3
              + G[4, j] * k4 + G[5, j] * k5)
        a1 = (k[o_psid + j] + G[6, j] * k0 + G[7, j] * k1 + G[8, j] * k2 + G[9, j] * k3
              + G[10, j] * k4 + G[11, j] * k5)
        a2 = (k[o_wr + j] + G[12, j] * k0 + G[13, j] * k1 + G[14, j] * k2 + G[15, j] * k3
              + G[16, j] * k4 + G[17, j] * k5)
        k[o_rd + j] = a0
        k[o_psid + j] = a1
        k[o_wr + j] = a2
        k[o_r + j] = f[o_r + j] + gh * a0
        k[o_eps + j] = f[o_eps + j] + gh * (a1 - kwc)
    o_ei = o_wr + u
    o_eo = o_ei + u
    o_ec = o_eo + u
    for j in range(u):
        kr = k[o_r + j]
        krd = k[o_rd + j]
        keps = k[o_eps + j]
        kpsid = k[o_psid + j]
        kwr = k[o_wr + j]
        k[o_ei + j] = f[o_ei + j] + gh * energy_row(E, 0, j, kr, krd, keps, kpsid, kwr, k0,
                                                    k1, k2, k3, k4, k5)
        k[o_eo + j] = f[o_eo + j] + gh * energy_row(E, 1, j, kr, krd, keps, kpsid, kwr, k0,
                                                    k1, k2, k3, k4, k5)
        k[o_ec + j] = f[o_ec + j] + gh * energy_row(E, 2, j, kr, krd, keps, kpsid, kwr, k0,
                                                    k1, k2, k3, k4, k5)


@nb.njit(inline='always', **_JIT)
def element_k(p, gh, f, k, lu, G, kh, j):
    """
    Write element j's part of W k = f with the hub's part k_H (``kh``) held: a local solve.

    The per-element steps of :func:`solve` (the reduced 3 x 3 solve, its share G_j k_H, the
    kinematic rows r and eps) for one element; the energies are left as they are.
    """
    n_b = int(p[LY.P_NB])
    o_r = LY.HEAD + LY.B_R * n_b
    o_rd = LY.HEAD + LY.B_RD * n_b
    o_eps = LY.HEAD + LY.B_EPS * n_b
    o_psid = LY.HEAD + LY.B_PSID * n_b
    o_wr = LY.HEAD + LY.B_WR * n_b
    f_r = f[o_r + j]
    f_e = f[o_eps + j]
    x0, x1, x2 = _reduced_solve(lu, j, f_r, f[o_rd + j], f_e, f[o_psid + j], f[o_wr + j])
    a0 = x0
    a1 = x1
    a2 = x2
    for b in range(N_HUB):
        a0 += G[b, j] * kh[b]
        a1 += G[6 + b, j] * kh[b]
        a2 += G[12 + b, j] * kh[b]
    k[o_rd + j] = a0
    k[o_psid + j] = a1
    k[o_wr + j] = a2
    k[o_r + j] = f_r + gh * a0
    k[o_eps + j] = f_e + gh * (a1 - kh[LY.IWC])


@nb.njit(inline='always', **_JIT)
def local_k(k, n_b, j):
    """Return element j's five k (r, rd, eps, psi_dot, omega_r)."""
    o = LY.HEAD
    return (k[o + LY.B_R * n_b + j], k[o + LY.B_RD * n_b + j], k[o + LY.B_EPS * n_b + j],
            k[o + LY.B_PSID * n_b + j], k[o + LY.B_WR * n_b + j])
