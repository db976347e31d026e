"""
Re-taken contacts and anchoring of the implicit integrator.

The blocks of J of the elements whose race contact closes inside a step are taken again
where it is closed, and their rates are linearised there.

See :mod:`.implicit` ("Refused steps", "Anchoring") for the method and its figures.
"""

from __future__ import annotations

import math

import numba as nb

from . import elements as EP
from . import fastmath as fm
from . import laws
from . import layout as LY
from .blocksolve import element_k, factor_element, refactor, solve
from .fastmath import JIT as _JIT
from .jacobian import JAC_PUT_IN, take_jacobian
from .ros2 import J_S, jac_blocks, LOC_BLOCKS, N_HUB, N_LOC

NEAR = 16.0
"""An open race contact that closes within NEAR steps at its present rate of approach is
near closing (:func:`take_jacobian`): the step's prediction is then checked before its second
stage, -. Checking is cheap (those elements alone); Harris 1966 at C0 and 2750 rpm, 200 steps:
with 2, 41 of its 102 re-takes were found ahead, with 16, 86 (32: 88)."""
HOT_STEPS = 100
"""Steps after a re-take (of a refused attempt, or one ahead) in which closing contacts are
looked for ahead (:data:`W_HOT`; 0 after a reset). Where closing contacts never spoil a step
(light loads) no prediction is checked, and no block re-taken that the step did not need."""


ANCHOR_ITERS = 4
"""Passes of :func:`relinearise` at most (a re-take and its Newton iteration on the contacts)."""
SETTLED = 2.0
"""A re-taken contact whose predicted deflection is within this factor of that at its point of
linearisation (or within :data:`SETTLED_ABS` of it) is settled (:func:`_unsettled`), -."""
SETTLED_ABS = 5e-7
"""m: half the error estimate's tolerance on r (:data:`ERR_ABS_LOC`)."""
STIFFENING = 2.0
"""A race contact whose tangent stiffness at the step's prediction is beyond this many times
that at its start (0 when open or clipped) gets its element's blocks re-taken, -."""


@nb.njit(inline='always', **_JIT)
def _race_gaps(st, j, n_b, cos_c, sin_c, p, exact):
    """
    Return (delta_i, delta_i_dot, delta_o, delta_o_dot) of element j at state st (m, m/s).

    The deflections of its inner and outer race contacts (negative: open) and their rates;
    cos_c, sin_c are those of st's cage angle, theta_j rotated from it by eps_j as in the
    kernel (a series below :data:`~.kernel.ETA_SERIES`; beyond it sin and cos if ``exact``,
    else the series; the fifth value says whether eps_j is beyond it).
    """
    r = st[LY.HEAD + LY.B_R * n_b + j]
    rd = st[LY.HEAD + LY.B_RD * n_b + j]
    eps = st[LY.HEAD + LY.B_EPS * n_b + j]
    psid = st[LY.HEAD + LY.B_PSID * n_b + j]
    cos_0 = p[LY.P_TABLE + j]
    sin_0 = p[LY.P_TABLE + n_b + j]
    cos_b = cos_0 * cos_c - sin_0 * sin_c
    sin_b = sin_0 * cos_c + cos_0 * sin_c
    e2 = eps * eps
    cos_e = 1.0 - 0.5 * e2 + e2 * e2 / 24.0
    sin_e = eps * (1.0 - e2 / 6.0 + e2 * e2 / 120.0)
    far = abs(eps) >= EP.ETA_SERIES
    if exact and far:
        cos_e = math.cos(eps)
        sin_e = math.sin(eps)
    cos_t = cos_b * cos_e - sin_b * sin_e
    sin_t = sin_b * cos_e + cos_b * sin_e
    x = st[LY.IX]
    y = st[LY.IY]
    delta_i = x * cos_t + y * sin_t - r
    delta_i_dot = st[LY.IXD] * cos_t + st[LY.IYD] * sin_t + (-x * sin_t + y * cos_t) * psid - rd
    return delta_i, delta_i_dot, r, rd, far


@nb.njit(inline='always', **_JIT)
def _race_q2(st, j, n_b, cos_c, sin_c, p, c, law, exact):
    """
    Return q^2 of the inner and the outer race contact of element j at state st (0: open).

    The tangent stiffness of a contact is n K q^2 (:func:`~.laws.hertz_q`); cos_c, sin_c
    are those of st's cage angle, and theta_j is rotated from it by eps_j as in the kernel
    (a series below :data:`~.kernel.ETA_SERIES`; beyond it sin and cos if ``exact``, else
    the series, to be redone: the third value says so).
    """
    delta_i, delta_i_dot, r, rd, far = _race_gaps(st, j, n_b, cos_c, sin_c, p, exact)
    q_i = laws.hertz_q(delta_i, delta_i_dot, c.K_i, c.cd_i, c.n, law, c.da)[1]
    q_o = laws.hertz_q(r, rd, c.K_o, c.cd_o, c.n, law, c.da)[1]
    return q_i * q_i, q_o * q_o, far


@nb.njit(**_JIT)
def _stiffening_pass(s, sp, p, flags, law, c, cos_s, sin_s, cos_p, sin_p, exact):
    """:func:`stiffening`'s loop; returns (flagged, elements beyond the series)."""
    fm.inline_into_callers()
    n_b = int(p[LY.P_NB])
    n = 0
    n_far = 0
    for j in range(n_b):
        q2_i, q2_o, far_s = _race_q2(s, j, n_b, cos_s, sin_s, p, c, law, exact)
        p2_i, p2_o, far_p = _race_q2(sp, j, n_b, cos_p, sin_p, p, c, law, exact)
        stiffer = (p2_i > STIFFENING * q2_i) | (p2_o > STIFFENING * q2_o)
        flags[j] = stiffer
        n += 1 if stiffer else 0
        n_far += 1 if (far_s | far_p) else 0
    return n, n_far


@nb.njit(**_JIT)
@fm.scalar_loops
def stiffening(s, sp, p, flags, law, only):
    """
    Flag the elements with a race contact far stiffer at state sp than at state s.

    ``only``: look at the elements flagged already (those near closing, :func:`take_jacobian`)
    alone, and keep the flags of those found.

    sp is the step's first-order prediction y + h k1. A contact open at s (or touching with
    its force clipped at 0) and loaded at sp, or one whose tangent stiffness n K
    delta^(n-1) at sp is beyond :data:`STIFFENING` times that at s, is one that J at s
    does not know. ``law`` is the power law (LAW_ code). Returns the number flagged.
    """
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    c = LY.params_of(p)
    cos_s = math.cos(s[LY.IPSIC])
    sin_s = math.sin(s[LY.IPSIC])
    cos_p = math.cos(sp[LY.IPSIC])
    sin_p = math.sin(sp[LY.IPSIC])
    if only:
        n_b = int(p[LY.P_NB])
        n = 0
        for j in range(n_b):
            if flags[j]:
                q2_i, q2_o, _ = _race_q2(s, j, n_b, cos_s, sin_s, p, c, law, True)
                p2_i, p2_o, _ = _race_q2(sp, j, n_b, cos_p, sin_p, p, c, law, True)
                stiffer = (p2_i > STIFFENING * q2_i) | (p2_o > STIFFENING * q2_o)
                flags[j] = stiffer
                n += 1 if stiffer else 0
        return n
    # The series of the rotation first (a loop that compiles to SIMD code), sin and cos only
    # if an element is beyond it.
    n, n_far = _stiffening_pass(s, sp, p, flags, law, c, cos_s, sin_s, cos_p, sin_p,
                                fm.runtime(False))
    if n_far > 0:
        n, n_far = _stiffening_pass(s, sp, p, flags, law, c, cos_s, sin_s, cos_p, sin_p,
                                    fm.runtime(True))
    return n


@nb.njit(**_JIT)
@fm.scalar_loops
def others(flags, done, n_b):
    """Unflag the elements flagged in ``done``; return the number left flagged."""
    fm.inline_into_callers()
    n = 0
    for j in range(n_b):
        flags[j] = flags[j] and not done[j]
        n += 1 if flags[j] else 0
    return n


@nb.njit(**_JIT)
@fm.scalar_loops
def _take_out(p, flags, jac, D):
    """Take the flagged elements' shares of D (kept in jac's rows J_S) out of D."""
    fm.inline_into_callers()
    n_b = int(p[LY.P_NB])
    inv_mi = 1.0 / p[LY.P_MI]
    sc = p[LY.P_RM] / p[LY.P_JC]
    cols = (LY.IX, LY.IY, LY.IXD, LY.IYD, LY.IPSIC)
    for j in range(n_b):
        if not flags[j]:
            continue
        for q in range(5):
            D[LY.IXD, cols[q]] += jac[(J_S + q) * n_b + j] * inv_mi
            D[LY.IYD, cols[q]] += jac[(J_S + 5 + q) * n_b + j] * inv_mi
        D[LY.IWC, LY.IWC] -= sc * jac[(J_S + 10) * n_b + j]


@nb.njit(**_JIT)
def contact_blocks(sp, omega_p, W_p, p, flags, jac, D, fp, hub_p, Jw, law):
    """
    Re-take the blocks A_j, B_j, C_j, E_j of the flagged elements at state sp; correct D.

    A flagged element's race contact closes (or stiffens) inside the step
    (:func:`stiffening`): at the step's start it has no stiffness in J (or far too little),
    and the linear prediction overshoots the contact by far. Its blocks are taken again,
    analytically, at sp (the prediction, where the contact is closed), so that J holds the
    stiffness, damping and traction slopes the element will have in the step; its share of
    the hub block D (its hub terms' derivatives on the hub states) is swapped for that at sp:
    the share kept in J (where J was taken, or where the element was re-taken last) out,
    the one at sp in, so D stays exact after any number of re-takes. J stays a valid matrix
    of a W-method (any J keeps order 2). One pass of :func:`take_jacobian` over the chunks that
    hold a flagged element (one compiled copy of the element's law for both uses). The
    flagged elements' rates at sp go to fp's element rows, their hub terms to hub_p (for
    :func:`_anchor`); Jw is left as it is. Returns the flagged elements beyond the series of
    the rotation (their rates then not exact: :func:`take_jacobian`).
    """
    fm.inline_into_callers()
    _take_out(p, flags, jac, D)
    far, _ = take_jacobian(sp, omega_p, W_p, p, fp, hub_p, jac, D, Jw, law, flags,
                           fm.runtime(JAC_PUT_IN), 0.0)
    return far


@nb.njit(**_JIT)
@fm.scalar_loops
def _anchor(s, sp, p, flags, jac, fp, hub_p, f0, hub0, ft, base_x, base_y, base_c):
    """
    Put in f0 the flagged elements' rates linearised about sp, where their contact is closed.

    After a re-take (:func:`contact_blocks`) J holds a flagged element's contact stiffness,
    but f0 (its rates at the step's start s, where the contact is open) has no contact
    force: the step's linear model is then a spring anchored at the open position, and a
    roller flying onto its race stops a few nanometres on, in mid-air, at every step (the
    unloaded zone of the Harris run-up from rest at C0: 14 rollers 100-240 nm off the outer
    race, closing by 5 nm a step). Here the flagged elements' rows of f0 (rates, sliding
    powers) and their shares of f0's hub rows become f(sp) + J (s - sp), with J's blocks at
    sp: the contact's force law linearised where it acts. For a smooth f this differs from
    f(s) by O(|sp - s|^2) = O(h^2), so the step keeps its order 2; the re-take's J is taken
    with the inputs at the step's start, so no input term enters. ``fp`` and ``hub_p`` hold
    f and the hub terms at sp, ``hub0`` those at s (a Jacobian of this step), ``ft`` the
    step's gamma h f_t (kept in f0). f0's hub rows become ``base_x``, ``base_y``, ``base_c``
    (their values before the first pass) plus the flagged elements' changes, so that the
    passes of :func:`relinearise` do not add up.
    """
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    n_b = int(p[LY.P_NB])
    A, B, C, E = jac_blocks(jac, n_b)
    dh = (s[0] - sp[0], s[1] - sp[1], s[2] - sp[2], s[3] - sp[3], s[4] - sp[4], s[5] - sp[5])
    cols = (LY.IX, LY.IY, LY.IXD, LY.IYD, LY.IPSIC)
    gx = 0.0
    gy = 0.0
    gc = 0.0
    o = LY.HEAD
    for j in range(n_b):
        if not flags[j]:
            continue
        dl = (s[o + j] - sp[o + j], s[o + n_b + j] - sp[o + n_b + j],
              s[o + 2 * n_b + j] - sp[o + 2 * n_b + j], s[o + 3 * n_b + j] - sp[o + 3 * n_b + j],
              s[o + 4 * n_b + j] - sp[o + 4 * n_b + j])
        for row in range(N_LOC):
            q = LY.HEAD + LOC_BLOCKS[row] * n_b + j
            lin = fp[q]
            for a in range(N_LOC):
                lin += A[row, a, j] * dl[a]
            for b in range(N_HUB):
                lin += B[row, b, j] * dh[b]
            f0[q] = lin + ft[q]
        for row in range(3):
            q = LY.HEAD + (LY.B_EI + row) * n_b + j
            lin = fp[q]
            for a in range(N_LOC):
                lin += E[row, a, j] * dl[a]
            for b in range(N_HUB):
                lin += E[row, N_LOC + b, j] * dh[b]
            f0[q] = lin + ft[q]
        hx = hub_p[j] - hub0[j]
        hy = hub_p[n_b + j] - hub0[n_b + j]
        hc = hub_p[2 * n_b + j] - hub0[2 * n_b + j]
        for a in range(N_LOC):
            hx += C[0, a, j] * dl[a]
            hy += C[1, a, j] * dl[a]
            hc += C[2, a, j] * dl[a]
        for q in range(5):
            hx += jac[(J_S + q) * n_b + j] * dh[cols[q]]
            hy += jac[(J_S + 5 + q) * n_b + j] * dh[cols[q]]
        hc += jac[(J_S + 10) * n_b + j] * dh[LY.IWC]
        gx += hx
        gy += hy
        gc += hc
    f0[LY.IXD] = base_x - gx / p[LY.P_MI]
    f0[LY.IYD] = base_y - gy / p[LY.P_MI]
    f0[LY.IWC] = base_c + gc * p[LY.P_RM] / p[LY.P_JC]


@nb.njit(**_JIT)
@fm.scalar_loops
def _unsettled(lin, sp, p, flags):
    """
    Count the flagged elements whose linearisation point ``lin`` is far from the prediction sp.

    A race contact closed at sp whose deflection differs from that at lin by more than
    :data:`SETTLED` times, either way (or that is open at lin), is unsettled: the tangent of
    the Hertz law at lin meets zero force at (1 - 1/n) of lin's deflection, and the step's
    linear model puts the race surface there (:func:`relinearise`).
    """
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    n_b = int(p[LY.P_NB])
    cos_l = math.cos(lin[LY.IPSIC])
    sin_l = math.sin(lin[LY.IPSIC])
    cos_p = math.cos(sp[LY.IPSIC])
    sin_p = math.sin(sp[LY.IPSIC])
    n = 0
    for j in range(n_b):
        if flags[j]:
            l_i, _, l_o, _, _ = _race_gaps(lin, j, n_b, cos_l, sin_l, p, True)
            p_i, _, p_o, _, _ = _race_gaps(sp, j, n_b, cos_p, sin_p, p, True)
            far_i = p_i > 0.0 and abs(p_i - l_i) > (SETTLED - 1.0) * min(p_i, l_i) + SETTLED_ABS
            far_o = p_o > 0.0 and abs(p_o - l_o) > (SETTLED - 1.0) * min(p_o, l_o) + SETTLED_ABS
            n += 1 if (far_i or far_o) else 0
    return n


@nb.njit(**_JIT)
@fm.scalar_loops
def _at_rest(sp, s, h, landing, p, flags, n_b):
    """
    Set the flagged elements' radial speed in sp so that their closed race contact is at rest.

    The outer contact's rate is rd_j, the inner's the inner race's velocity along theta_j
    less rd_j: rd_j is set to 0 where the outer contact is closed, else to that velocity.
    The Hertz law's damping, c_fac delta^((n-1)/2) delta_dot, then adds nothing to the
    tangent stiffness: at the deflections of first touch with a speed of impact, the term
    (n-1)/2 c_fac delta_dot delta^((n-3)/2) is orders of magnitude beyond n K delta^(n-1),
    and a linearisation there puts the race anywhere (:func:`_anchor`).

    ``landing`` (the first prediction, with no contact in J): an element whose outer contact
    was open at s and is closed at sp, its inner one open, has flown onto its outer race in
    free flight, and sp can be far inside it (108 um for a roller lifted 400 nm at C0 and
    5500 rpm, which settles at 0.30 um). Its deflection at sp is then cut to that of the
    Hertz law under the force that would stop it within the step, m_r 2 delta / h^2 (0.96 um
    there), so that the Newton iteration starts near where it lands.
    """
    fm.inline_into_callers()
    cos_c = math.cos(sp[LY.IPSIC])
    sin_c = math.sin(sp[LY.IPSIC])
    o_r = LY.HEAD + LY.B_R * n_b
    o_rd = LY.HEAD + LY.B_RD * n_b
    c = LY.params_of(p)
    for j in range(n_b):
        if flags[j]:
            d_i, dd_i, d_o, rd, _ = _race_gaps(sp, j, n_b, cos_c, sin_c, p, True)
            sp[o_rd + j] = 0.0 if d_o > 0.0 else dd_i + rd
            if landing and d_i <= 0.0 and d_o > 0.0 and s[o_r + j] <= 0.0:
                # flying onto the outer race: at most the deflection under the force that
                # stops it within the step, m_r 2 delta / h^2
                f_stop = c.m_r * 2.0 * d_o / (h * h)
                sp[o_r + j] = min(d_o, math.exp(math.log(f_stop / c.K_o) / c.n))


@nb.njit(**_JIT)
@fm.scalar_loops
def relinearise(s, tmp, lin, k1, h, gh, omega_0, W_0, p, flags, jac, D, fp, hub_p, Jw, law,
                f0, hub0, ft, fresh, lu, G, S, piv_s, kh, f_keep, first):
    """
    Re-take the flagged elements' blocks at the prediction tmp and solve the first stage again.

    :func:`contact_blocks` at tmp, then, where hub0 is this step's (``fresh``), a Newton
    iteration on those contacts: each pass puts them at rest at the prediction
    (:func:`_at_rest`), re-takes their blocks there, anchors their rates
    (:func:`_anchor`) and solves for those elements alone, with the hub's part of k1 held
    (:func:`element_k`), until the new prediction is near the point of linearisation
    (:func:`_unsettled`), :data:`ANCHOR_ITERS` passes at most. A roller whose first
    prediction went 108 um into its outer race (Harris at C0 and 5500 rpm, bouncing onto
    it), where the Hertz law's tangent meets zero at a tenth of that, is at 6.2 um, then
    0.32 um, against 0.30 um by RK4 at 1e-8 s (0.55 um of error left without anchoring).
    A contact that does not settle (a roller that bounces off inside the step, where the
    linearised contact would pull it) gets the plain re-take at the first prediction. Then
    the factors (:func:`refactor`) and the whole first stage, k1 and tmp = s + h k1.
    Returns the passes.
    """
    fm.inline_into_callers()
    m = s.shape[0]
    n_b = int(p[LY.P_NB])
    A, B, C, E = jac_blocks(jac, n_b)
    base_x = f0[LY.IXD]
    base_y = f0[LY.IYD]
    base_c = f0[LY.IWC]
    g2 = gh * gh
    if fresh:
        for q in range(m):
            f_keep[q] = f0[q]
            first[q] = tmp[q]
        for a in range(N_HUB):
            kh[a] = k1[a]  # the hub's part of the first solve, held in the local passes
    # One loop, one call site of the blocks' pass (each call site is a copy of the Jacobian's
    # pass, LLVM): the anchored passes, then, if they do not settle (or hub0 is not this
    # step's), the plain re-take at the first prediction.
    n = 0
    while True:
        plain = not fresh or n == ANCHOR_ITERS
        if plain and fresh:
            for q in range(m):
                f0[q] = f_keep[q]
                tmp[q] = first[q]
        for q in range(m):
            lin[q] = tmp[q]
        if not plain:
            _at_rest(lin, s, h, n == 0, p, flags, n_b)
        contact_blocks(lin, omega_0, W_0, p, flags, jac, D, fp, hub_p, Jw, law)
        n += 1
        if plain:
            break
        _anchor(s, lin, p, flags, jac, fp, hub_p, f0, hub0, ft, base_x, base_y, base_c)
        for j in range(n_b):
            if flags[j]:
                factor_element(gh, g2, A, B, lu, G, j)
                element_k(p, gh, f0, k1, lu, G, kh, j)
                for b in range(N_LOC):
                    q = LY.HEAD + LOC_BLOCKS[b] * n_b + j
                    tmp[q] = s[q] + h * k1[q]
        if _unsettled(lin, tmp, p, flags) == 0:
            break
    refactor(p, gh, A, B, C, D, lu, G, S, piv_s, flags)
    solve(p, gh, f0, k1, lu, C, G, S, piv_s, E, kh)
    for q in range(m):
        tmp[q] = s[q] + h * k1[q]
    return n
