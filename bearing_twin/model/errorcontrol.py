"""
Error control of the implicit integrator.

The error estimate against its tolerances, the elements beyond them, and step doubling of a
few elements (:func:`doubled`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import fastmath as fm
from . import knots as KN
from . import layout as LY
from .blocksolve import element_k, energy_row, factor_element, local_k
from .fastmath import JIT as _JIT
from .retake import contact_blocks
from .ros2 import (B1, B2, B_SPIN, GAMMA, J_ROWS, jac_blocks, K1_IN_K2, LOC_BLOCKS, N_HUB, N_LOC,
                   N_LU)

SPIN_FLOOR = 0.4
"""The relative tolerance on an element's spin omega_r applies to at least this fraction of the
fastest element's spin (:func:`error_ratio`), -. Harris 1966, run-up from rest at C0, 200 steps,
anchoring without the landing start of :func:`_at_rest`: 48 refused with none (0.327 of the 2
points of element slip off RK4), 25 with 0.4 (0.593), 14 with 1 (1.224: beyond the
criterion); with it, 22 with 0.4 (0.337)."""

MAX_LEVEL = 8
"""A step is split into at most 2^MAX_LEVEL shorter steps."""
MIN_TICKS = 10
"""Steps are not split below this many ticks (1e-7 s)."""
ERR_REL = 5e-2
"""Relative tolerance of the error estimate, -."""
ERR_ABS = (1e-6, 1e-6, 1e-1, 1e-1, 1e-4, 1.0)
"""Absolute tolerances of the error estimate on the hub states (m, m/s, rad, rad/s)."""
ERR_ABS_LOC = (1e-6, 1e-1, 1e-4, 1.0, 1.0)
"""Absolute tolerances on the element states r, rd, eps, psi_dot, omega_r (m, m/s, rad, rad/s)."""


@nb.njit(inline='always', **_JIT)
def _spin_scale(s, n_b):
    """Return the fastest element's spin |omega_r| (rad/s), the scale of :func:`_loc_tol`."""
    o_w = LY.HEAD + LOC_BLOCKS[B_SPIN] * n_b
    top = 0
    for j in range(n_b):  # (by the bits, as in :func:`error_ratio`: SIMD code)
        top = max(top, fm.bits_of(abs(s[o_w + j])))
    return fm.float_of(top)


@nb.njit(inline='always', **_JIT)
def _estimate(k1, k2, h, q):
    """Return state q's error estimate: ROS2's solution less y + h k1, h (k1 + k2) / 2."""
    return B2 * h * (k1[q] + k2[q])


@nb.njit(inline='always', **_JIT)
def _hub_tol(q, s_q):
    """Return the tolerance of hub state q (value ``s_q``): ERR_ABS[q] + ERR_REL |s_q|."""
    return ERR_ABS[q] + ERR_REL * abs(s_q)


@nb.njit(inline='always', **_JIT)
def _loc_tol(b, s_q, spin):
    """
    Return the tolerance of an element state (LOC_BLOCKS[b], value ``s_q``) in the estimates.

    ERR_ABS_LOC[b] + ERR_REL |s_q|; for omega_r (b = :data:`B_SPIN`), |s_q| is at least
    :data:`SPIN_FLOOR` of the fastest element's spin ``spin`` (the slip ratio of Eq. 27 is
    against the rolling speed): a roller spun up from rest as it enters the load zone is not
    held to 5 % of its own small speed.
    """
    floor = SPIN_FLOOR * spin if b == B_SPIN else 0.0
    return ERR_ABS_LOC[b] + ERR_REL * max(abs(s_q), floor)


@nb.njit(**_JIT)
@fm.scalar_loops
def error_ratio(s, k1, k2, h, n_b, n_dyn):
    """
    Largest error estimate of a step over its tolerance (> 1: refuse the step), -.

    ROS2's solution less the first-order y + h k1: h (k1 + k2) / 2, on the dynamic states,
    each against ERR_ABS + ERR_REL |y| (the elements' states against :func:`_loc_tol`).
    NaN for a NaN in any state (an inf gives inf). Also returns the state where it is
    largest, beyond tolerance (0 within, -1 for NaN). The first pass, a maximum alone, is
    SIMD code (scalar with the location in it: 0.3 us of the 36-roller bearing's step).
    """
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    # The largest estimate by the bits of each: a non-negative double's bits, as an int64,
    # order as its value does, with NaN above inf (LLVM makes SIMD code of an integer
    # maximum; of a float maximum that must keep NaN, not).
    top = 0
    for q in range(LY.HEAD):
        e = abs(_estimate(k1, k2, h, q) / _hub_tol(q, s[q]))
        top = max(top, fm.bits_of(e))
    spin = _spin_scale(s, n_b)
    for b in range(N_LOC):
        o_b = LY.HEAD + LOC_BLOCKS[b] * n_b
        for j in range(n_b):
            q = o_b + j
            e = abs(_estimate(k1, k2, h, q) / _loc_tol(b, s[q], spin))
            top = max(top, fm.bits_of(e))
    worst = fm.float_of(top)
    if worst != worst:
        return worst, -1
    if worst <= 1.0:
        return worst, 0
    # beyond tolerance: again, scalar, with the state where it is largest (a split's cause)
    worst = 0.0
    at = 0
    for q in range(LY.HEAD):
        e = abs(_estimate(k1, k2, h, q)) / _hub_tol(q, s[q])
        at = q if e > worst else at
        worst = max(worst, e)
    for b in range(N_LOC):
        o_b = LY.HEAD + LOC_BLOCKS[b] * n_b
        for j in range(n_b):
            q = o_b + j
            e = abs(_estimate(k1, k2, h, q)) / _loc_tol(b, s[q], spin)
            at = q if e > worst else at
            worst = max(worst, e)
    return worst, at


N_CHECK = 4
"""A refused step whose error estimate is beyond tolerance on at most this many elements'
states alone (the hub's within) has those elements checked by step doubling
(:func:`doubled`) before it is split."""


@nb.njit(**_JIT)
@fm.scalar_loops
def over_tolerance(s, k1, k2, h, n_b, flags, chk):
    """
    Flag in ``chk`` the elements whose states' error estimate is beyond tolerance; count them.

    The estimate and tolerances of :func:`error_ratio`. Returns -1 where a hub state is beyond
    its tolerance (or the step is not finite), or where such an element is one of ``flags``
    (its blocks re-taken in this step, or its contact near closing: the check's half steps
    would take its contact without the re-take's anchoring), else the count of flagged
    elements.
    """
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    for q in range(LY.HEAD):
        if not (abs(_estimate(k1, k2, h, q)) <= _hub_tol(q, s[q])):
            return -1
    spin = _spin_scale(s, n_b)
    n = 0
    for j in range(n_b):
        chk[j] = False
        for b in range(N_LOC):
            q = LY.HEAD + LOC_BLOCKS[b] * n_b + j
            if not (abs(_estimate(k1, k2, h, q)) <= _loc_tol(b, s[q], spin)):
                chk[j] = True
        if chk[j] and flags[j]:
            return -1
        n += 1 if chk[j] else 0
    return n


@nb.njit(**_JIT)
@fm.scalar_loops
def doubled(s, k1, k2, h, t0, knots_ts, knots_w, knots_tl, knots_W, p, chk, jac, D, lu, G,
            fp, hub_p, Jw, law, z, fz, ka, kb, za):
    """
    Step the flagged elements alone in two half steps; return their error over tolerance, -.

    ROS2's first-order error estimate (:func:`error_ratio`) overstates the error of a smooth but
    curved transient: a roller spun up by traction as it enters the load zone (Harris 1966,
    run-up from rest at C0: omega_r 7 -> 22 rad/s in a step of 1e-4 s, estimate 1.4 times
    its tolerance of 9 rad/s, the step's error against RK4 at 1e-8 s 0.035 rad/s). Each
    flagged element is stepped again as two ROS2 half steps of its own states (and sliding
    energies), the hub moving on the whole step's straight line s_H + t (3/2 k1_H + 1/2
    k2_H), whose rates enter as an input's (G_j times them: :func:`element_k`). Each half
    step takes the element's blocks at its start (:func:`contact_blocks`'s pass) and its
    own factors (:func:`factor_element`). The half steps' result goes to ``z`` (the
    flagged elements' rows). Their error is |y_h - y_h/2| / 3 (Richardson, order 2): the
    ratio returned, |y_h - y_h/2| against :func:`_loc_tol`, keeps it within a third of the
    tolerance. The flagged elements' blocks, factors and shares of D are put back as they
    were.

    ``z``, ``fz``, ``ka``, ``kb``, ``za``: scratch of the state's length. Returns the largest
    ratio (inf where a pass is beyond the series of the rotation, NaN where not finite).
    """
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    n_b = int(p[LY.P_NB])
    m = s.shape[0]
    A, B, C, E = jac_blocks(jac, n_b)
    keep_jac = np.empty((J_ROWS, n_b))
    keep_lu = np.empty((N_LU, n_b))
    keep_g = np.empty((3 * N_HUB, n_b))
    keep_d = D.copy()
    e_1 = np.empty((3, N_LOC + N_HUB, n_b))  # the half step's E_j (both stages use it)
    for j in range(n_b):
        if chk[j]:
            for r in range(J_ROWS):
                keep_jac[r, j] = jac[r * n_b + j]
            for r in range(N_LU):
                keep_lu[r, j] = lu[r, j]
            for r in range(3 * N_HUB):
                keep_g[r, j] = G[r, j]
    v = np.empty(N_HUB)
    v_neg = np.empty(N_HUB)
    for a in range(N_HUB):
        v[a] = B1 * k1[a] + B2 * k2[a]
        v_neg[a] = -v[a]
    hs = 0.5 * h
    gh = GAMMA * hs
    g2 = gh * gh
    o_e = LY.HEAD + LY.B_EI * n_b
    for q in range(m):
        z[q] = s[q]
    far = 0.0
    # The two stages of the two half steps as one loop: one call site of the blocks' pass
    # (each call site is a copy of the Jacobian's pass, LLVM).
    for stage in range(4):
        half = stage // 2
        second = stage % 2
        t_a = t0 + half * hs
        w_a = KN.input_at(t_a, knots_ts, knots_w)
        w_b = KN.input_at(t_a + hs, knots_ts, knots_w)
        w_dot = (w_b - w_a) / hs
        if second:
            w_c = w_b
            W_c = KN.input_at(t_a + hs, knots_tl, knots_W)
        else:
            w_c = w_a
            W_c = KN.input_at(t_a, knots_tl, knots_W)
        for a in range(N_HUB):
            z[a] = s[a] + (half + second) * hs * v[a]
        far += contact_blocks(z, w_c, W_c, p, chk, jac, D, fp, hub_p, Jw, law)
        for j in range(n_b):
            if not chk[j]:
                continue
            if second:
                for b in range(N_LOC):
                    q = LY.HEAD + LOC_BLOCKS[b] * n_b + j
                    fz[q] = fp[q] - K1_IN_K2 * ka[q] - gh * Jw[q] * w_dot
                element_k(p, gh, fz, kb, lu, G, v_neg, j)
                kr, krd, keps, kpsid, kwr = local_k(kb, n_b, j)
                for r in range(3):
                    q = o_e + r * n_b + j
                    kb[q] = fp[q] - K1_IN_K2 * ka[q] - gh * Jw[q] * w_dot + gh * energy_row(
                        e_1, r, j, kr, krd, keps, kpsid, kwr, v_neg[0], v_neg[1], v_neg[2],
                        v_neg[3], v_neg[4], v_neg[5])
                for b in range(LY.N_BLOCKS):
                    q = LY.HEAD + b * n_b + j
                    z[q] = za[q] + hs * (B1 * ka[q] + B2 * kb[q])
                continue
            factor_element(gh, g2, A, B, lu, G, j)
            for b in range(N_LOC):
                q = LY.HEAD + LOC_BLOCKS[b] * n_b + j
                fz[q] = fp[q] + gh * Jw[q] * w_dot
            element_k(p, gh, fz, ka, lu, G, v, j)
            kr, krd, keps, kpsid, kwr = local_k(ka, n_b, j)
            for r in range(3):
                for c in range(N_LOC + N_HUB):
                    e_1[r, c, j] = E[r, c, j]
                q = o_e + r * n_b + j
                ka[q] = fp[q] + gh * Jw[q] * w_dot + gh * energy_row(
                    E, r, j, kr, krd, keps, kpsid, kwr, v[0], v[1], v[2], v[3], v[4], v[5])
            for b in range(LY.N_BLOCKS):
                q = LY.HEAD + b * n_b + j
                za[q] = z[q]
                z[q] += hs * ka[q]
    spin = _spin_scale(s, n_b)
    worst = 0.0
    for j in range(n_b):
        if not chk[j]:
            continue
        for b in range(N_LOC):
            q = LY.HEAD + LOC_BLOCKS[b] * n_b + j
            whole = s[q] + h * (B1 * k1[q] + B2 * k2[q])
            e = abs(whole - z[q]) / _loc_tol(b, s[q], spin)
            worst = e if (not (e <= worst) and worst == worst) else worst  # NaN stays
        for r in range(J_ROWS):
            jac[r * n_b + j] = keep_jac[r, j]
        for r in range(N_LU):
            lu[r, j] = keep_lu[r, j]
        for r in range(3 * N_HUB):
            G[r, j] = keep_g[r, j]
    for a in range(N_HUB):
        for b in range(N_HUB):
            D[a, b] = keep_d[a, b]
    return worst if far == 0.0 else math.inf
