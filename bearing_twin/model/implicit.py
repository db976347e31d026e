"""
The stiff integrator of the skid model: ROS2, a two-stage Rosenbrock-W method (numba).

ROS2 (Verwer, Spee, Blom, Hundsdorfer, SIAM J. Sci. Comput. 20(4), 1999, 1456-1480) is
linearly implicit, of order 2 for any matrix J in place of the Jacobian (a W-method) and
L-stable with gamma = 1 + 1/sqrt(2) when J is the Jacobian. One step of h:

    W = I - gamma h J
    W k1 = f(t, y) + gamma h f_t
    W k2 = f(t + h, y + h k1) - 2 k1 - gamma h f_t
    y(t + h) = y + h (3/2 k1 + 1/2 k2)

f_t is the time derivative of f through the inputs (the shaft speed and the load, piecewise
linear): without it the stiff components lag a ramp of the inputs by an error that grows
with their stiffness.

Its step is set by the skid dynamics (1e-4 s by default), not by the contact or traction
stiffness: the contact vibration and the traction mode (up to 3e6 1/s) are damped, not
resolved. The right-hand side is the kernel's own, element by element
(:func:`bearing_twin.model.kernel._element` and :func:`~bearing_twin.model.kernel._shared_rates`).

**Jacobian.** Each element couples only to itself and to the six hub states (inner race x,
y and their rates; cage angle and speed), so J is an arrow matrix: a 5 x 5 block A_j per
element (r, rd, eps, psi_dot, omega_r), its columns B_j (5 x 6) on the hub states, rows
C_j (3 x 5: the inner race's two force sums and the cage torque) and the hub block D
(6 x 6). It is taken by structured finite differences: one pass over all elements with the
same state of every element perturbed at once (elements do not couple to each other, and
each element's hub contributions are kept apart), 5 passes, then one pass per hub state, 6
passes, and one with the shaft speed perturbed (for f_t): 12 evaluations of the
right-hand side per Jacobian. The sliding energies do not act back on anything, but their
rows of J (on the element and hub states) are kept: left zero, which a W-method allows, the
energies were integrated at the first stage's point, which for the stiff components is not
on the slow manifold (the 1 N run-up's sliding energy was 4.5 % off; with the rows 0.01 %).

**Refused steps.** A contact that closes inside a step has no stiffness in J, and the linear
prediction can overshoot it by orders of magnitude (a roller of the unloaded zone, in a gap of
nanometres, driven microns into the inner race). So a step whose error estimate (ROS2 less
the first-order y + h k1) is beyond its tolerance, and whose prediction y + h k1 closes a race
contact that is open (or clipped at 0 force) at the step's start, or makes it far stiffer
(:func:`_stiffening`), is first taken again, once, at the same length with the blocks A_j,
B_j, C_j, E_j of those elements taken at the prediction, where the contact is closed, by
finite differences of those elements alone, and their share of D swapped
(:func:`_contact_blocks`; any J keeps a W-method's order). A step still beyond tolerance is
taken again as 2, 4, ... shorter steps, each with a new Jacobian.

**Linear solve, O(N_b).** W k = f is solved by a Schur complement on the hub states:
k_j = M_j^-1 f_j + G_j k_H with M_j = I - gamma h A_j (5 x 5, LU with partial pivoting) and
G_j = gamma h M_j^-1 B_j; then S k_H = f_H + gamma h sum_j C_j M_j^-1 f_j with the 6 x 6
S = I - gamma h D - gamma h sum_j C_j G_j.

**Time.** Model time is a count of the kernel's ticks (1e-8 s) as with RK4; the step is a
whole number of ticks, shortened to land on each output time, and a step that would cross
the end of a call is left to the next call: the steps do not depend on how a run is cut
into calls. The Jacobian and its factors live in a :class:`Workspace` that the twin keeps
between calls, refreshed every ``jac_every`` steps counted from the last reset (and at every
shorter step of a refused one), so they do not depend on the cut either.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import kernel as K

GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
"""ROS2's gamma: L-stable (the other root of gamma^2 - 2 gamma + 1/2 = 0 is not A-stable)."""

N_LOC = 5
"""Dynamic states of one element in J: r, rd, eps, psi_dot, omega_r."""
LOC_BLOCKS = (K.B_R, K.B_RD, K.B_EPS, K.B_PSID, K.B_WR)
N_HUB = K.HEAD
"""Hub states: x, y, xd, yd, psi_c, omega_c."""
HUB_ROWS = (K.IXD, K.IYD, K.IWC)
"""Hub rows that depend on the elements (the inner race force sums and the cage torque)."""

# Relative and absolute perturbations of the finite differences, per element state and per
# hub state (m, m/s, rad, rad/s). The absolute parts are far below the smallest contact
# deflections (2e-8 m at 0.1 N on the 6304) and slip velocities that matter.
_REL = 1e-7
_ABS_LOC = (1e-14, 1e-10, 1e-13, 1e-7, 1e-7)
_ABS_HUB = (1e-14, 1e-14, 1e-10, 1e-10, 1e-10, 1e-7)

# Slots of the integer workspace.
W_AGE = 0
"""steps since the Jacobian was taken (a large number: take it at the next step)"""
W_STEPS = 1
"""the step, ticks, the factors were made for"""
W_JACS = 2
"""Jacobians taken since the workspace was made"""
W_SPLITS = 3
"""steps refused by the error estimate (each taken again as shorter steps) so far"""
W_WHY = 4
"""state index with the largest error of the last refused step"""
W_RETAKES = 5
"""steps taken again with re-taken blocks of the elements whose contact closes (so far)"""
N_IWS = 6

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

STALE = 1 << 60


class Workspace:
    """Jacobian, factors and scratch of the implicit integrator for one twin (N_b elements)."""

    def __init__(self, n_b: int) -> None:
        m = K.state_size(n_b)
        self.A = np.zeros((n_b, N_LOC, N_LOC))
        self.B = np.zeros((n_b, N_LOC, N_HUB))
        self.C = np.zeros((n_b, 3, N_LOC))
        self.D = np.zeros((N_HUB, N_HUB))
        self.E = np.zeros((n_b, 3, N_LOC + N_HUB))  # energy rows on the element, hub states
        self.lu = np.zeros((n_b, N_LOC, N_LOC))
        self.piv = np.zeros((n_b, N_LOC), dtype=np.int64)
        self.G = np.zeros((n_b, N_LOC, N_HUB))
        self.S = np.zeros((N_HUB, N_HUB))
        self.piv_s = np.zeros(N_HUB, dtype=np.int64)
        # f0, k1, stage state, f1, k2, perturbed f, base f, d f / d omega_i, f_t
        self.vec = np.zeros((9, m))
        self.hub = np.zeros((2, 3 * n_b))  # per-element hub contributions: base, perturbed
        self.iws = np.zeros(N_IWS, dtype=np.int64)
        self.invalidate()

    def invalidate(self) -> None:
        """Take a new Jacobian at the next step (after a reset or a failure)."""
        self.iws[W_AGE] = STALE
        self.iws[W_STEPS] = 0

    @property
    def jacobians(self) -> int:
        """Return the number of Jacobians taken so far."""
        return int(self.iws[W_JACS])


_JIT = K._JIT


@nb.njit(**_JIT)
def _pass_law(s, omega_i, W, p, ds, hub, law, exact):
    """
    Write the derivative ds of state s and each element's hub contributions ``hub[3 N_b]``.

    hub[j], hub[N_b + j]: the element's terms of the inner race's force sums (Eqs. 22-23), N;
    hub[2 N_b + j]: its term of the cage torque sum (Eq. 20, over R_m), N. The rotation of
    theta_j is referred to the cage angle of s itself. Returns the number of elements beyond
    the series range of the rotation (only with ``exact`` false).
    """
    n_b = int(p[K.P_NB])
    psi_c = s[K.IPSIC]
    omega_c = s[K.IWC]
    cos_ref = math.cos(psi_c)
    sin_ref = math.sin(psi_c)
    g = K.shared_of(s, omega_i, psi_c, cos_ref, sin_ref)
    c = K.params_of(p)
    # Unsigned offsets and index, as in the kernel's element pass, so that the loop is
    # compiled to SIMD code.
    u = np.uint64(n_b)
    o_r = np.uint64(K.HEAD + K.B_R * n_b)
    o_rd = o_r + u
    o_eps = o_rd + u
    o_psid = o_eps + u
    o_wr = o_psid + u
    o_ei = o_wr + u
    o_eo = o_ei + u
    o_ec = o_eo + u
    o_cos = np.uint64(K.P_TABLE)
    o_sin = o_cos + u
    o_hy = u
    o_hc = u + u
    r_ratio = p[K.P_RR] / p[K.P_RM]
    sum_x = 0.0
    sum_y = 0.0
    sum_cage = 0.0
    n_far = 0.0
    for j in range(u):
        rd = s[o_rd + j]
        psid = s[o_psid + j]
        e = K._element(s[o_r + j], rd, s[o_eps + j], psid, s[o_wr + j], p[o_cos + j],
                       p[o_sin + j], g, c, law, exact, False)
        ds[o_r + j] = rd
        ds[o_rd + j] = e.rdd
        ds[o_eps + j] = psid - omega_c
        ds[o_psid + j] = e.psidd
        ds[o_wr + j] = e.omega_r_dot
        ds[o_ei + j] = e.F_i * e.V_i
        ds[o_eo + j] = e.F_o * e.V_o
        ds[o_ec + j] = e.F_c1 * e.v_c1 + e.F_c2 * e.v_c2
        hx = e.N_i * e.cos_t - e.F_i * e.sin_t
        hy = e.N_i * e.sin_t + e.F_i * e.cos_t
        hc = (e.N_c1 - e.N_c2) - r_ratio * (e.F_c1 - e.F_c2)
        hub[j] = hx
        hub[o_hy + j] = hy
        hub[o_hc + j] = hc
        sum_x += hx
        sum_y += hy
        sum_cage += hc
        n_far += 1.0 if e.eta_abs >= K.ETA_SERIES else 0.0
    K._shared_rates(s, W, p, ds, sum_x, sum_y, sum_cage)
    return n_far


@nb.njit(**_JIT)
def _pass(s, omega_i, W, p, ds, hub, law):
    """:func:`_pass_law` with the sin/cos fall-back when an element is beyond the series."""
    if _pass_law(s, omega_i, W, p, ds, hub, law, False) > 0.0:
        _pass_law(s, omega_i, W, p, ds, hub, law, True)


@nb.njit(**_JIT)
def _stage(s, omega_i, W, p, ds, forces, rates, law, wide):
    """
    Write the derivative ds of state s by the kernel's SIMD element pass (the step's stages).

    The same right-hand side as :func:`_pass`, laid out for speed: theta_j is referred to
    the cage angle of s, with the sin/cos fall-back of the kernel.
    """
    psi = s[K.IPSIC]
    c = math.cos(psi)
    sn = math.sin(psi)
    if wide:
        sums = K._elements_wide(s, omega_i, p, ds, rates, psi, c, sn, law, False)
    else:
        sums = K._elements(s, omega_i, p, ds, forces, rates, psi, c, sn, False, False, law,
                           False)
    if sums.n_far > 0.0:
        sums = K._elements(s, omega_i, p, ds, forces, rates, psi, c, sn, False, True, law,
                           False)
    K._shared_rates(s, W, p, ds, sums.x, sums.y, sums.cage)


@nb.njit(**_JIT)
def _jacobian(s, omega_i, W, p, f0, hub0, tmp, fp, hubp, A, B, C, D, E, Jw, law):
    """
    Structured finite-difference Jacobian at s (f0, hub0: its pass) into A, B, C, D.

    A[j] (5 x 5) and C[j] (3 x 5, the hub contributions of element j) from 5 passes with one
    state of every element perturbed at once; B[j] (5 x 6) and D (6 x 6) from 6 passes with
    one hub state perturbed; E[j] (the energy rows) from the same passes; Jw (d f / d omega_i,
    all rows) from one pass with the shaft speed perturbed. 12 passes in all.
    """
    n_b = int(p[K.P_NB])
    m = s.shape[0]
    for q in range(m):
        tmp[q] = s[q]
    for b in range(N_LOC):
        o_b = K.HEAD + LOC_BLOCKS[b] * n_b
        for j in range(n_b):
            tmp[o_b + j] = s[o_b + j] + (_REL * abs(s[o_b + j]) + _ABS_LOC[b])
        _pass(tmp, omega_i, W, p, fp, hubp, law)
        for j in range(n_b):
            inv = 1.0 / (tmp[o_b + j] - s[o_b + j])  # the perturbation as represented
            for a in range(N_LOC):
                o_a = K.HEAD + LOC_BLOCKS[a] * n_b + j
                A[j, a, b] = (fp[o_a] - f0[o_a]) * inv
            for a in range(3):
                C[j, a, b] = (hubp[a * n_b + j] - hub0[a * n_b + j]) * inv
                o_e = K.HEAD + (K.B_EI + a) * n_b + j
                E[j, a, b] = (fp[o_e] - f0[o_e]) * inv
            tmp[o_b + j] = s[o_b + j]
    for hcol in range(N_HUB):
        tmp[hcol] = s[hcol] + (_REL * abs(s[hcol]) + _ABS_HUB[hcol])
        inv = 1.0 / (tmp[hcol] - s[hcol])
        _pass(tmp, omega_i, W, p, fp, hubp, law)
        for j in range(n_b):
            for a in range(N_LOC):
                o_a = K.HEAD + LOC_BLOCKS[a] * n_b + j
                B[j, a, hcol] = (fp[o_a] - f0[o_a]) * inv
            for a in range(3):
                o_e = K.HEAD + (K.B_EI + a) * n_b + j
                E[j, a, N_LOC + hcol] = (fp[o_e] - f0[o_e]) * inv
        for a in range(N_HUB):
            D[a, hcol] = (fp[a] - f0[a]) * inv
        tmp[hcol] = s[hcol]
    # the column of the shaft speed, for the time derivative of f along the inputs
    d_w = _REL * abs(omega_i) + _ABS_HUB[K.IWC]
    inv = 1.0 / ((omega_i + d_w) - omega_i)
    _pass(s, omega_i + d_w, W, p, fp, hubp, law)
    for q in range(m):
        Jw[q] = (fp[q] - f0[q]) * inv


@nb.njit(**_JIT)
def _lu(a, piv, n):
    """LU factors with partial pivoting of the n x n matrix a, in place (piv: row swaps)."""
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
def _lu_solve(a, piv, x, n):
    """Solve (factors of :func:`_lu`) a x = x in place for one vector x of length n."""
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
def _lu_j(a, j, piv):
    """:func:`_lu` of block a[j] (N_LOC x N_LOC) in place, without a view of it."""
    for col in range(N_LOC):
        best = col
        big = abs(a[j, col, col])
        for r in range(col + 1, N_LOC):
            v = abs(a[j, r, col])
            if v > big:
                big = v
                best = r
        piv[j, col] = best
        if best != col:
            for q in range(N_LOC):
                t = a[j, col, q]
                a[j, col, q] = a[j, best, q]
                a[j, best, q] = t
        inv = 1.0 / a[j, col, col]
        for r in range(col + 1, N_LOC):
            f = a[j, r, col] * inv
            a[j, r, col] = f
            for q in range(col + 1, N_LOC):
                a[j, r, q] -= f * a[j, col, q]


@nb.njit(inline='always', **_JIT)
def _lu_solve_j(a, j, piv, x):
    """:func:`_lu_solve` with the factors of block a[j] (:func:`_lu_j`)."""
    for col in range(N_LOC):
        r = piv[j, col]
        if r != col:
            t = x[col]
            x[col] = x[r]
            x[r] = t
    for r in range(1, N_LOC):
        acc = x[r]
        for q in range(r):
            acc -= a[j, r, q] * x[q]
        x[r] = acc
    for r in range(N_LOC - 1, -1, -1):
        acc = x[r]
        for q in range(r + 1, N_LOC):
            acc -= a[j, r, q] * x[q]
        x[r] = acc / a[j, r, r]


@nb.njit(**_JIT)
def _factor(p, gh, A, B, C, D, lu, piv, G, S, piv_s, col):
    """
    Factors of W = I - gh J for gh = gamma h: the M_j, G_j = gh M_j^-1 B_j and the Schur S.

    The rows of C act on the hub rows IXD, IYD (minus the sums over m_i) and IWC (R_m / J_c
    times the torque sum).
    """
    n_b = int(p[K.P_NB])
    hub_scale = (-1.0 / p[K.P_MI], -1.0 / p[K.P_MI], p[K.P_RM] / p[K.P_JC])
    for a in range(N_HUB):
        for b in range(N_HUB):
            S[a, b] = (1.0 if a == b else 0.0) - gh * D[a, b]
    for j in range(n_b):
        for a in range(N_LOC):
            for b in range(N_LOC):
                lu[j, a, b] = (1.0 if a == b else 0.0) - gh * A[j, a, b]
        _lu_j(lu, j, piv)
        for hcol in range(N_HUB):
            for a in range(N_LOC):
                col[a] = gh * B[j, a, hcol]
            _lu_solve_j(lu, j, piv, col)
            for a in range(N_LOC):
                G[j, a, hcol] = col[a]
            for r in range(3):
                acc = 0.0
                for a in range(N_LOC):
                    acc += C[j, r, a] * col[a]
                S[HUB_ROWS[r], hcol] -= gh * hub_scale[r] * acc
    _lu(S, piv_s, N_HUB)


@nb.njit(**_JIT)
def _solve(p, gh, f, k, lu, piv, C, G, S, piv_s, E, kh, y):
    """
    Solve W k = f (factors of :func:`_factor`).

    The energies do not act back: their rows of W are (-gh E_j, I), so k_E = f_E + gh E_j k
    once the dynamic states' k is known.

    kh (N_HUB) and y (N_LOC) are scratch.
    """
    n_b = int(p[K.P_NB])
    hub_scale = (-1.0 / p[K.P_MI], -1.0 / p[K.P_MI], p[K.P_RM] / p[K.P_JC])
    for a in range(N_HUB):
        kh[a] = f[a]
    for j in range(n_b):
        for a in range(N_LOC):
            y[a] = f[K.HEAD + LOC_BLOCKS[a] * n_b + j]
        _lu_solve_j(lu, j, piv, y)
        for a in range(N_LOC):
            k[K.HEAD + LOC_BLOCKS[a] * n_b + j] = y[a]
        for r in range(3):
            acc = 0.0
            for a in range(N_LOC):
                acc += C[j, r, a] * y[a]
            kh[HUB_ROWS[r]] += gh * hub_scale[r] * acc
    _lu_solve(S, piv_s, kh, N_HUB)
    for a in range(N_HUB):
        k[a] = kh[a]
    for j in range(n_b):
        for a in range(N_LOC):
            acc = 0.0
            for hcol in range(N_HUB):
                acc += G[j, a, hcol] * kh[hcol]
            k[K.HEAD + LOC_BLOCKS[a] * n_b + j] += acc
    for j in range(n_b):
        for a in range(3):
            o_e = K.HEAD + (K.B_EI + a) * n_b + j
            acc = 0.0
            for b in range(N_LOC):
                acc += E[j, a, b] * k[K.HEAD + LOC_BLOCKS[b] * n_b + j]
            for hcol in range(N_HUB):
                acc += E[j, a, N_LOC + hcol] * k[hcol]
            k[o_e] = f[o_e] + gh * acc


@nb.njit(inline='always', **_JIT)
def _element_row(hub, loc, j, omega_i, p, c, law, out):
    """
    One element's rates, hub contributions and energy rates at hub and local states, in out.

    out[0:5]: the rates of r, rd, eps, psi_dot, omega_r; out[5:8]: its terms of the inner
    race's force sums and the cage torque sum (as :func:`_pass_law`); out[8:11]: the rates of
    its sliding energies. theta_j is referred to the cage angle of ``hub``.
    """
    n_b = int(p[K.P_NB])
    psi_c = hub[K.IPSIC]
    g = K.shared_of(hub, omega_i, psi_c, math.cos(psi_c), math.sin(psi_c))
    e = K._element(loc[0], loc[1], loc[2], loc[3], loc[4], p[K.P_TABLE + j],
                   p[K.P_TABLE + n_b + j], g, c, law, True, False)
    out[0] = loc[1]
    out[1] = e.rdd
    out[2] = loc[3] - hub[K.IWC]
    out[3] = e.psidd
    out[4] = e.omega_r_dot
    out[5] = e.N_i * e.cos_t - e.F_i * e.sin_t
    out[6] = e.N_i * e.sin_t + e.F_i * e.cos_t
    out[7] = (e.N_c1 - e.N_c2) - p[K.P_RR] / p[K.P_RM] * (e.F_c1 - e.F_c2)
    out[8] = e.F_i * e.V_i
    out[9] = e.F_o * e.V_o
    out[10] = e.F_c1 * e.v_c1 + e.F_c2 * e.v_c2


N_ROW = 11
"""Length of :func:`_element_row`'s output."""


STIFFENING = 2.0
"""A race contact whose tangent stiffness at the step's prediction is beyond this many times
that at its start (0 when open or clipped) gets its element's blocks re-taken, -."""


@nb.njit(inline='always', **_JIT)
def _race_q2(st, j, n_b, cos_c, sin_c, p, c, law):
    """
    Return q^2 of the inner and the outer race contact of element j at state st (0: open).

    The tangent stiffness of a contact is n K q^2 (:func:`~.laws.hertz_q`); cos_c, sin_c
    are those of st's cage angle, and theta_j is rotated from it by eps_j as in the kernel
    (a series below :data:`~.kernel.ETA_SERIES`).
    """
    r = st[K.HEAD + K.B_R * n_b + j]
    rd = st[K.HEAD + K.B_RD * n_b + j]
    eps = st[K.HEAD + K.B_EPS * n_b + j]
    psid = st[K.HEAD + K.B_PSID * n_b + j]
    cos_0 = p[K.P_TABLE + j]
    sin_0 = p[K.P_TABLE + n_b + j]
    cos_b = cos_0 * cos_c - sin_0 * sin_c
    sin_b = sin_0 * cos_c + cos_0 * sin_c
    e2 = eps * eps
    cos_e = 1.0 - 0.5 * e2 + e2 * e2 / 24.0
    sin_e = eps * (1.0 - e2 / 6.0 + e2 * e2 / 120.0)
    if abs(eps) >= K.ETA_SERIES:
        cos_e = math.cos(eps)
        sin_e = math.sin(eps)
    cos_t = cos_b * cos_e - sin_b * sin_e
    sin_t = sin_b * cos_e + cos_b * sin_e
    x = st[K.IX]
    y = st[K.IY]
    delta_i = x * cos_t + y * sin_t - r
    delta_i_dot = st[K.IXD] * cos_t + st[K.IYD] * sin_t + (-x * sin_t + y * cos_t) * psid - rd
    q_i = K.hertz_q(delta_i, delta_i_dot, c.K_i, c.cd_i, c.n, law, c.da)[1]
    q_o = K.hertz_q(r, rd, c.K_o, c.cd_o, c.n, law, c.da)[1]
    return q_i * q_i, q_o * q_o


@nb.njit(**_JIT)
def _stiffening(s, sp, p, flags, law):
    """
    Flag the elements with a race contact far stiffer at state sp than at state s.

    sp is the step's first-order prediction y + h k1. A contact open at s (or touching with
    its force clipped at 0) and loaded at sp, or one whose tangent stiffness n K
    delta^(n-1) at sp is beyond :data:`STIFFENING` times that at s, is one that J at s
    does not know. ``law`` is the power law (LAW_ code). Returns the number flagged.
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    n_b = int(p[K.P_NB])
    c = K.params_of(p)
    cos_s = math.cos(s[K.IPSIC])
    sin_s = math.sin(s[K.IPSIC])
    cos_p = math.cos(sp[K.IPSIC])
    sin_p = math.sin(sp[K.IPSIC])
    n = 0
    for j in range(n_b):
        q2_i, q2_o = _race_q2(s, j, n_b, cos_s, sin_s, p, c, law)
        p2_i, p2_o = _race_q2(sp, j, n_b, cos_p, sin_p, p, c, law)
        stiffer = (p2_i > STIFFENING * q2_i) or (p2_o > STIFFENING * q2_o)
        flags[j] = stiffer
        n += 1 if stiffer else 0
    return n


@nb.njit(**_JIT)
def _contact_blocks(s, omega_s, sp, omega_p, p, flags, A, B, C, D, E, law):
    """
    Re-take the blocks A_j, B_j, C_j, E_j of the flagged elements at state sp; correct D.

    A flagged element's race contact closes (or stiffens) inside the step
    (:func:`_stiffening`): at the step's start it has no stiffness in J (or far too little),
    and the linear prediction overshoots the contact by far.
    Its blocks are taken again, by finite differences of that element alone, at sp (the
    prediction, where the contact is closed), so that J holds the stiffness, damping and
    traction slopes the element will have in the step; its share of the hub block D (its
    hub contributions' derivatives on the hub states) is swapped from s to sp. J stays a
    valid matrix of a W-method (any J keeps order 2). Returns nothing.
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    n_b = int(p[K.P_NB])
    c = K.params_of(p)
    hub = np.empty(N_HUB)
    loc = np.empty(N_LOC)
    f0 = np.empty(N_ROW)
    fp = np.empty(N_ROW)
    old = np.empty((3, N_HUB))
    hub_scale = (-1.0 / p[K.P_MI], -1.0 / p[K.P_MI], p[K.P_RM] / p[K.P_JC])
    for j in range(n_b):
        if not flags[j]:
            continue
        # the element's share of D at s, to take out
        for q in range(N_HUB):
            hub[q] = s[q]
        for b in range(N_LOC):
            loc[b] = s[K.HEAD + LOC_BLOCKS[b] * n_b + j]
        _element_row(hub, loc, j, omega_s, p, c, law, f0)
        for hcol in range(N_HUB):
            hub[hcol] = s[hcol] + (_REL * abs(s[hcol]) + _ABS_HUB[hcol])
            inv = 1.0 / (hub[hcol] - s[hcol])
            _element_row(hub, loc, j, omega_s, p, c, law, fp)
            for a in range(3):
                old[a, hcol] = (fp[5 + a] - f0[5 + a]) * inv
            hub[hcol] = s[hcol]
        # its blocks at sp
        for q in range(N_HUB):
            hub[q] = sp[q]
        for b in range(N_LOC):
            loc[b] = sp[K.HEAD + LOC_BLOCKS[b] * n_b + j]
        _element_row(hub, loc, j, omega_p, p, c, law, f0)
        for b in range(N_LOC):
            x0 = loc[b]
            loc[b] = x0 + (_REL * abs(x0) + _ABS_LOC[b])
            inv = 1.0 / (loc[b] - x0)
            _element_row(hub, loc, j, omega_p, p, c, law, fp)
            for a in range(N_LOC):
                A[j, a, b] = (fp[a] - f0[a]) * inv
            for a in range(3):
                C[j, a, b] = (fp[5 + a] - f0[5 + a]) * inv
                E[j, a, b] = (fp[8 + a] - f0[8 + a]) * inv
            loc[b] = x0
        for hcol in range(N_HUB):
            x0 = hub[hcol]
            hub[hcol] = x0 + (_REL * abs(x0) + _ABS_HUB[hcol])
            inv = 1.0 / (hub[hcol] - x0)
            _element_row(hub, loc, j, omega_p, p, c, law, fp)
            for a in range(N_LOC):
                B[j, a, hcol] = (fp[a] - f0[a]) * inv
            for a in range(3):
                E[j, a, N_LOC + hcol] = (fp[8 + a] - f0[8 + a]) * inv
                D[HUB_ROWS[a], hcol] += hub_scale[a] * ((fp[5 + a] - f0[5 + a]) * inv
                                                        - old[a, hcol])
            hub[hcol] = x0


@nb.njit(**_JIT)
def _error(s, k1, k2, h, n_b, n_dyn):
    """
    Largest error estimate of a step over its tolerance (> 1: refuse the step), -.

    ROS2's solution less the first-order y + h k1: h (k1 + k2) / 2, on the dynamic states,
    each against ERR_ABS (or ERR_ABS_LOC) + ERR_REL |y|. NaN for a non-finite step.
    """
    worst = 0.0
    at = 0
    for q in range(K.HEAD):
        e = abs(0.5 * h * (k1[q] + k2[q])) / (ERR_ABS[q] + ERR_REL * abs(s[q]))
        at = q if not (e <= worst) else at
        worst = e if not (e <= worst) else worst
    for b in range(N_LOC):
        o_b = K.HEAD + LOC_BLOCKS[b] * n_b
        tol = ERR_ABS_LOC[b]
        for j in range(n_b):
            q = o_b + j
            e = abs(0.5 * h * (k1[q] + k2[q])) / (tol + ERR_REL * abs(s[q]))
            at = q if not (e <= worst) else at
            worst = e if not (e <= worst) else worst
    return worst, at


def implicit_run(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                 out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, ws, ctl):
    """
    Advance state ``s`` in place by ROS2 steps of ``h_ticks`` ticks from tick k0 towards k_end.

    The arguments are those of :func:`bearing_twin.model.kernel.rk4_run`, with the step
    ``h_ticks`` (ticks of ``tick`` s), the Jacobian's period ``jac_every`` (steps) and the
    :class:`Workspace` ``ws`` in place of the automatic step's settings. A step is shortened
    to land on an output time; the step that would cross k_end is left to the next call.
    ``ctl`` (:func:`~bearing_twin.model.kernel.new_controller`) gets the figures of the call
    (steps, smallest and largest step; no eigenvalue, no detector).

    Returns (error code, ticks advanced, outputs written).
    """
    law = K._law(p)
    if law == K.LAW_BALL:
        entry = _implicit_ball_wide if 5 <= int(p[K.P_NB]) <= K.WIDE else _implicit_ball
    else:
        entry = _implicit_roller if law == K.LAW_ROLLER else _implicit_general
    return entry(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                 out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, ws.A,
                 ws.B, ws.C, ws.D, ws.E, ws.lu, ws.piv, ws.G, ws.S, ws.piv_s, ws.vec, ws.hub,
                 ws.iws, ctl)


@nb.njit(**_JIT)
def _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
              out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, A, B, C, D,
              E, lu, piv, G, S, piv_s, vec, hub, iws, ctl, law, wide):
    """
    :func:`implicit_run` for one power law (a literal LAW_ code).

    ``wide``: the stages use the kernel's one-iteration pass for 5 to 8 balls.
    """
    m = s.shape[0]
    n_b = int(p[K.P_NB])
    f0 = vec[0]
    k1 = vec[1]
    tmp = vec[2]
    f1 = vec[3]
    k2 = vec[4]
    fp = vec[5]
    fb = vec[6]
    Jw = vec[7]
    ft = vec[8]
    hub0 = hub[0]
    hubp = hub[1]
    kh = np.empty(N_HUB)
    y = np.empty(N_LOC)
    flags = np.zeros(n_b, dtype=np.bool_)
    forces = np.empty((9, 1))
    rates = K.new_rates(n_b)
    i_w = 0
    i_W = 0
    kk = k0
    n_steps = 0
    h_min = h_ticks
    h_max = 0
    n_out = 0
    code = K.OK
    n_dyn = K.HEAD + K.B_EI * n_b
    while kk < k_end:
        room = (kk // out_every + 1) * out_every - kk
        steps = min(h_ticks, room)
        if kk + steps > k_end:
            break
        # One step of `steps` ticks, taken whole or, where its error estimate is beyond
        # tolerance, as a sequence of shorter steps (the state alone decides: no dependence
        # on how the run is cut into calls, since a step never crosses k_end).
        rem = steps
        level = 0
        retaken = False
        while rem > 0:
            parts = 1 << level
            sub = (rem + parts - 1) // parts
            h = sub * tick
            t0 = kk * tick
            t1 = (kk + sub) * tick
            omega_0, i_w = K._input_from(t0, knots_ts, knots_w, i_w)
            W_0, i_W = K._input_from(t0, knots_tl, knots_W, i_W)
            if not retaken:  # (a step taken again keeps its f0 + gamma h f_t)
                _stage(s, omega_0, W_0, p, f0, forces, rates, law, wide)
            gh = GAMMA * h
            if not retaken and (iws[W_AGE] >= jac_every or (level > 0 and iws[W_AGE] > 0)):
                _pass(s, omega_0, W_0, p, fb, hub0, law)
                _jacobian(s, omega_0, W_0, p, fb, hub0, tmp, fp, hubp, A, B, C, D, E, Jw,
                          law)
                iws[W_AGE] = 0
                iws[W_STEPS] = 0
                iws[W_JACS] += 1
            if iws[W_STEPS] != sub:
                _factor(p, gh, A, B, C, D, lu, piv, G, S, piv_s, y)
                iws[W_STEPS] = sub
            # The inputs' time derivative over the step (their secant; exact for the
            # piecewise linear inputs inside a segment): ROS2's gamma h f_t terms.
            omega_1, i_w = K._input_from(t1, knots_ts, knots_w, i_w)
            W_1, i_W = K._input_from(t1, knots_tl, knots_W, i_W)
            if not retaken:
                w_dot = (omega_1 - omega_0) / h
                for q in range(m):
                    ft[q] = gh * Jw[q] * w_dot
                ft[K.IXD] += gh * (W_1 - W_0) / (h * p[K.P_MI])
                for q in range(m):
                    f0[q] += ft[q]
            _solve(p, gh, f0, k1, lu, piv, C, G, S, piv_s, E, kh, y)
            for q in range(m):
                tmp[q] = s[q] + h * k1[q]
            _stage(tmp, omega_1, W_1, p, f1, forces, rates, law, wide)
            for q in range(m):
                f1[q] -= 2.0 * k1[q] + ft[q]
            _solve(p, gh, f1, k2, lu, piv, C, G, S, piv_s, E, kh, y)
            # Error estimate: the difference from the first-order solution y + h k1.
            err, at = _error(s, k1, k2, h, n_b, n_dyn)
            # A refused step whose prediction closes (or stiffens) a race contact is taken
            # again, once, at the same length, with those elements' blocks of J taken where
            # the contact is closed (tmp holds the prediction y + h k1).
            if (not (err <= 1.0) and not retaken and sub > MIN_TICKS
                    and _stiffening(s, tmp, p, flags, law) > 0):
                _contact_blocks(s, omega_0, tmp, omega_1, p, flags, A, B, C, D, E, law)
                iws[W_STEPS] = 0
                iws[W_RETAKES] += 1
                retaken = True
                continue
            retaken = False
            if not (err <= 1.0) and sub > MIN_TICKS and level < MAX_LEVEL:
                level += 1
                iws[W_SPLITS] += 1
                iws[W_WHY] = at
                continue
            total = 0.0
            for q in range(m):
                s[q] += h * (1.5 * k1[q] + 0.5 * k2[q])
                total += s[q]
            if s[K.IPSIC] >= K.TWO_PI:
                s[K.IPSIC] -= K.TWO_PI
            elif s[K.IPSIC] < 0.0:
                s[K.IPSIC] += K.TWO_PI
            iws[W_AGE] += 1
            kk += sub
            rem -= sub
            n_steps += 1
            h_min = min(h_min, sub)
            h_max = max(h_max, sub)
            level = level - 1 if level > 0 else 0
            code = K._runaway(s, total, n_b, limit_disp, limit_speed)
            if code != K.OK:
                break
        if code != K.OK:
            break
        if kk % out_every == 0 and n_out < out_states.shape[0]:
            for q in range(m):
                out_states[n_out, q] = s[q]
            out_inputs[n_out, 0] = omega_1
            out_inputs[n_out, 1] = W_1
            n_out += 1
    ctl[K.C_STEPS] = n_steps
    ctl[K.C_H_MIN] = h_min if n_steps else 0
    ctl[K.C_H_MAX] = h_max
    ctl[K.C_LAMBDA] = 0.0
    ctl[K.C_RHO] = 0.0
    return code, kk - k0, n_out


@nb.njit(**_JIT)
def _implicit_ball_wide(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                        out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, A,
                        B, C, D, E, lu, piv, G, S, piv_s, vec, hub, iws, ctl):
    """:func:`_implicit` for 5 to 8 balls (the kernel's ``_elements_wide``)."""
    return _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, A, B,
                     C, D, E, lu, piv, G, S, piv_s, vec, hub, iws, ctl, K.LAW_BALL, True)


@nb.njit(**_JIT)
def _implicit_ball(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                   out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, A, B,
                   C, D, E, lu, piv, G, S, piv_s, vec, hub, iws, ctl):
    """:func:`_implicit` for balls."""
    return _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, A, B,
                     C, D, E, lu, piv, G, S, piv_s, vec, hub, iws, ctl, K.LAW_BALL,
                     False)


@nb.njit(**_JIT)
def _implicit_roller(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, A, B,
                     C, D, E, lu, piv, G, S, piv_s, vec, hub, iws, ctl):
    """:func:`_implicit` for rollers (n = 10/9)."""
    return _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, A, B,
                     C, D, E, lu, piv, G, S, piv_s, vec, hub, iws, ctl, K.LAW_ROLLER,
                     False)


@nb.njit(**_JIT)
def _implicit_general(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                      out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, A,
                      B, C, D, E, lu, piv, G, S, piv_s, vec, hub, iws, ctl):
    """:func:`_implicit` for any other exponent n."""
    return _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, A, B,
                     C, D, E, lu, piv, G, S, piv_s, vec, hub, iws, ctl, K.LAW_GENERAL,
                     False)


@nb.njit(**_JIT)
def _jacobian_at(s, omega_i, W, p, A, B, C, D, E, law):
    """Take the structured Jacobian at s (scratch of its own; for tests and the bench)."""
    m = s.shape[0]
    f0 = np.empty(m)
    fp = np.empty(m)
    tmp = np.empty(m)
    hub0 = np.empty(3 * int(p[K.P_NB]))
    hubp = np.empty(3 * int(p[K.P_NB]))
    _pass(s, omega_i, W, p, f0, hub0, law)
    _jacobian(s, omega_i, W, p, f0, hub0, tmp, fp, hubp, A, B, C, D, E, np.empty(m), law)


def structured_jacobian(s, omega_i, W, p):
    """
    Return the dense Jacobian (dynamic states x dynamic states) that the integrator uses.

    Assembled from the blocks A_j, B_j, C_j and D of its structured finite differences, for
    tests against a plain finite-difference Jacobian of the whole right-hand side. Rows and
    columns are the first ``HEAD + 5 N_b`` states of the kernel's layout (energies left out).
    """
    n_b = int(p[K.P_NB])
    ws = Workspace(n_b)
    _jacobian_at(s, float(omega_i), float(W), p, ws.A, ws.B, ws.C, ws.D, ws.E,
                 K._law(p))
    n = K.HEAD + N_LOC * n_b
    J = np.zeros((n, n))
    J[:N_HUB, :N_HUB] = ws.D
    scale = (-1.0 / p[K.P_MI], -1.0 / p[K.P_MI], p[K.P_RM] / p[K.P_JC])
    for j in range(n_b):
        rows = [K.HEAD + LOC_BLOCKS[a] * n_b + j for a in range(N_LOC)]
        J[np.ix_(rows, rows)] = ws.A[j]
        J[np.ix_(rows, range(N_HUB))] = ws.B[j]
        for r in range(3):
            J[HUB_ROWS[r], rows] = scale[r] * ws.C[j, r]
    return J


ENTRY_POINTS = (_implicit_ball_wide, _implicit_ball, _implicit_roller, _implicit_general)
"""The compiled functions a twin with the implicit integrator calls."""
