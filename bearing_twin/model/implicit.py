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
(6 x 6). It is analytic (:func:`_jacobian`), formed in one pass over the elements beside
the right-hand side itself: closed-form derivatives of the Hertz contacts and their damping,
the traction slope of Eq. 8, the pocket friction's smooth sign, the centrifugal force,
gravity and the rotation of theta_j, and the column of the shaft speed (for f_t). The
structured finite differences of before (:func:`_jacobian_fd`: 12 passes, one state of every
element perturbed at once) are kept to test it. The sliding energies do not act back on
anything, but their rows of J (on the element and hub states) are kept: left zero, which a
W-method allows, the energies were integrated at the first stage's point, which for the
stiff components is not on the slow manifold (the 1 N run-up's sliding energy was 4.5 % off;
with the rows 0.01 %).

**Refused steps.** A contact that closes inside a step has no stiffness in J, and the linear
prediction can overshoot it by orders of magnitude (a roller of the unloaded zone, in a gap of
nanometres, driven microns into the inner race). So a step whose error estimate (ROS2 less
the first-order y + h k1) is beyond its tolerance, and whose prediction y + h k1 closes a race
contact that is open (or clipped at 0 force) at the step's start, or makes it far stiffer
(:func:`_stiffening`), is first taken again, once, at the same length with the blocks A_j,
B_j, C_j, E_j of those elements taken at the prediction, where the contact is closed, by the
analytic Jacobian's pass over those elements alone, and their share of D swapped
(:func:`_contact_blocks`; any J keeps a W-method's order); only their blocks and the Schur
complement are factored again (:func:`_refactor`). Where such re-takes occur
(:data:`HOT_STEPS`), elements near closing (:data:`NEAR`) have their prediction checked
before the second stage, and their blocks re-taken then, with no refused attempt. A step
still beyond tolerance is taken again as 2, 4, ... shorter steps, each with a new Jacobian.

**Anchoring.** A re-take alone gives J a contact's stiffness while f0 still has the open
start's zero force: the step's linear model is a spring anchored in mid-air, and a roller
flying onto its race stopped a few nanometres on at every step (the Harris run-up from rest
at C0: 14 rollers of the unloaded zone hovering 150-540 nm off their outer race, every step
a re-take). So the re-taken elements' rows of f0 are linearised about the point where their
contact is closed, f(sp) + J(sp) (s - sp) (:func:`_anchor`), with the contact at rest there
(:func:`_at_rest`: the Hertz damping's term in the tangent is huge at first touch), and
that point is moved to the new prediction, for those elements alone with the hub held
(:func:`_element_k`), until it stays within a factor 2 (:func:`_unsettled`): a Newton
iteration on the contact (:func:`_relinearise`). A contact that does not settle (a roller
that bounces off inside the step) gets the plain re-take. For a smooth f the anchored f0
differs from f(s) by O(h^2), so the step keeps its order.

**Error estimate.** ROS2 less the first-order y + h k1, on the dynamic states, against an
absolute plus a relative tolerance; an element's spin omega_r is held to the larger of its
own and :data:`SPIN_FLOOR` of the fastest element's (the slip ratio of Eq. 27 is against
the rolling speed), so that a roller spun up from rest as it enters the load zone is not
held to 5 % of its own small speed.

**Step doubling of a few elements.** The estimate overstates the error of a smooth but curved
transient (a roller spun up by traction as it enters the load zone: an estimate 1.4 times
the tolerance for a step 0.035 rad/s off RK4). A step beyond tolerance on the states of at
most :data:`N_CHECK` elements alone (the hub within) has those elements stepped again in two
half steps of their own, the hub moving on the whole step's line (:func:`_doubled`); where
the half steps are within tolerance of the whole step, the step is taken whole with those
elements' half steps, else it is split.

**Linear solve, O(N_b).** W k = f is solved by a Schur complement on the hub states. The
rows of r and eps are kinematic (r' = rd, eps' = psi_dot - omega_c), so k_r and k_eps are
put into the other three rows: per element a 3 x 3 block M_j on (rd, psi_dot, omega_r),
LU-factored without pivoting (its pivots were checked over the envelope grid), and
k_j = M_j^-1 f'_j + G_j k_H with G_j = gamma h M_j^-1 B'_j; then S k_H = f_H + gamma h
sum_j C_j k_j(f) with the 6 x 6 S = I - gamma h D - gamma h sum_j C_j G_j.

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
from .laws import hertz_derivatives, hertz_q, pocket_friction_derivatives

GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
"""ROS2's gamma: L-stable (the other root of gamma^2 - 2 gamma + 1/2 = 0 is not A-stable)."""

N_LOC = 5
"""Dynamic states of one element in J: r, rd, eps, psi_dot, omega_r."""
LOC_BLOCKS = (K.B_R, K.B_RD, K.B_EPS, K.B_PSID, K.B_WR)
B_SPIN = 4
"""Index of omega_r in LOC_BLOCKS."""
SPIN_FLOOR = 0.4
"""The relative tolerance on an element's spin omega_r applies to at least this fraction of the
fastest element's spin (:func:`_error`), -. Harris 1966, run-up from rest at C0, 200 steps,
anchoring without the landing start of :func:`_at_rest`: 48 refused with none (0.327 of the 2
points of element slip off RK4), 25 with 0.4 (0.593), 14 with 1 (1.224: beyond the
criterion); with it, 22 with 0.4 (0.337)."""
N_HUB = K.HEAD
"""Hub states: x, y, xd, yd, psi_c, omega_c."""
N_LU = 15
"""Slots per element of the reduced factors (:func:`_factor`): l10, l20, l21, u01, u02, u12,
1/u00, 1/u11, 1/u22, then gh A_j[a, 0] and gh A_j[a, 2] for the rows a = 1, 3, 4."""
HUB_ROWS = (K.IXD, K.IYD, K.IWC)
"""Hub rows that depend on the elements (the inner race force sums and the cage torque)."""

# Rows of the Jacobian's one buffer (Workspace.jac, rows x N_b: the element last): A_j, B_j,
# C_j and E_j are views of it, then each element's share of D. The analytic Jacobian's
# element pass writes these rows (but for the constant ones, :data:`_CONST_ROWS`) and those
# of d f / d omega_i, f0 and hub0 to a buffer on the stack, rows x JL lanes, and copies them
# out from there (:func:`_jacobian`).
J_A = 0
J_B = J_A + N_LOC * N_LOC
J_C = J_B + N_LOC * N_HUB
J_E = J_C + 3 * N_LOC
J_S = J_E + 3 * (N_LOC + N_HUB)
"""Rows of the element's share of D: d hx and d hy on x, y, xd, yd, psi_c, d hc on omega_c
(the terms that D's hub rows sum, unscaled)."""
N_SHARE = 11
J_W = J_S + N_SHARE
"""Rows of d f / d omega_i of psi_dot, omega_r and the inner race's sliding power."""
J_F = J_W + 3
"""Rows of f0's eight element blocks (r, rd, eps, psi_dot, omega_r, E_i, E_o, E_c)."""
J_H = J_F + 8
"""Rows of hub0 (hx, hy, hc)."""
J_N = J_H + 3
"""Row of the elements near closing (1.0 or 0.0)."""
N_BUF = J_N + 1
"""Rows of the analytic Jacobian's stack buffer."""
J_ROWS = J_W
"""Rows of Workspace.jac (the blocks A, B, C, E and the shares of D)."""
JL = K.LANES
"""Elements per SIMD iteration of the analytic Jacobian (4 doubles: AVX2)."""
_N_INP = 8 * JL
_N_OUT = N_BUF * JL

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
"""state index with the largest error of the last refused step (-1: a NaN in the step)"""
W_RETAKES = 5
"""steps taken again with re-taken blocks of the elements whose contact closes (so far)"""
W_CHECKS = 6
"""steps whose prediction was checked for closing contacts before their second stage (an
element near closing: :func:`_jacobian`)"""
W_AHEAD = 7
"""steps whose closing contacts that check found: their blocks re-taken before the second
stage, with no refused attempt (counted in W_RETAKES too)"""
W_HOT = 8
"""accepted steps left in which an element near closing gets its prediction checked (set to
:data:`HOT_STEPS` by each re-take; 0 after a reset)"""
W_PASSES = 9
"""passes of :func:`_relinearise` over re-taken elements (one per re-take, more where the
prediction moved far from the point of linearisation)"""
W_DOUBLED = 10
"""refused steps checked by step doubling of the elements beyond tolerance (:func:`_doubled`)"""
W_KEPT = 11
"""of those, steps the check took whole"""
N_IWS = 12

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

NEAR = 16.0
"""An open race contact that closes within NEAR steps at its present rate of approach is
near closing (:func:`_jacobian`): the step's prediction is then checked before its second
stage, -. Checking is cheap (those elements alone); Harris 1966 at C0 and 2750 rpm, 200 steps:
with 2, 41 of its 102 re-takes were found ahead, with 16, 86 (32: 88)."""
HOT_STEPS = 100
"""Steps after a re-take (of a refused attempt, or one ahead) in which closing contacts are
looked for ahead (:data:`W_HOT`; 0 after a reset). Where closing contacts never spoil a step
(light loads) no prediction is checked, and no block re-taken that the step did not need."""

# What one call of :func:`_jacobian` does.
JAC_ALL = 0
"""Take the whole Jacobian (and f0, hub0, Jw) at the state."""
JAC_PUT_IN = 1
"""Write the flagged elements' blocks A_j, B_j, C_j, E_j and shares of D at the state and put
those shares in D (the re-take of :func:`_contact_blocks`, once their shares are out)."""

TOUCH = 1e-13
"""A pocket contact exactly at touch (eps_j = 0: the static start gives it to the elements at
theta_j = 0 and pi) gets in J the secant stiffness of the Hertz law over a deflection of
TOUCH R_m (m), rad: n K delta^(n-1) is 0 there but rises steeply (for n = 10/9, 2 % of K
at 1e-15 m). The structured finite differences had it from their perturbation of eps
(1e-13 rad); without it the Harris 1 kN run-up from rest was 1.6 % off RK4's cage speed at
1 ms (0.9 % with it, as before)."""


_CONST_ROWS = (
    # A_j: rows r and eps (r' = rd, eps' = psi_dot - omega_c; the -omega_c is in B_j)
    (J_A + 0, 0.0), (J_A + 1, 1.0), (J_A + 2, 0.0), (J_A + 3, 0.0), (J_A + 4, 0.0),
    (J_A + 10, 0.0), (J_A + 11, 0.0), (J_A + 12, 0.0), (J_A + 13, 1.0), (J_A + 14, 0.0),
    # B_j: rows r and eps
    (J_B + 0, 0.0), (J_B + 1, 0.0), (J_B + 2, 0.0), (J_B + 3, 0.0), (J_B + 4, 0.0),
    (J_B + 5, 0.0), (J_B + 12, 0.0), (J_B + 13, 0.0), (J_B + 14, 0.0), (J_B + 15, 0.0),
    (J_B + 16, 0.0), (J_B + 17, -1.0),
    # C_j: the pocket torque hc does not depend on r
    (J_C + 10, 0.0),
    # E_j: P_i not on the hub's omega_c; P_o not on eps nor the hub; P_c not on r nor x..psi_c
    (J_E + 10, 0.0), (J_E + 13, 0.0), (J_E + 16, 0.0), (J_E + 17, 0.0), (J_E + 18, 0.0),
    (J_E + 19, 0.0), (J_E + 20, 0.0), (J_E + 21, 0.0), (J_E + 22, 0.0), (J_E + 27, 0.0),
    (J_E + 28, 0.0), (J_E + 29, 0.0), (J_E + 30, 0.0), (J_E + 31, 0.0))
"""
Rows of Workspace.jac that hold the same value for every element and state (row, value).

:func:`_put_constants` writes them once, when the workspace is made; :func:`_jacobian` writes
the other rows (:data:`_VAR_ROWS`) alone. Writing the constants on every pass cost 0.6 us
of the 36-roller bearing's 5.3 us Jacobian.
"""
_VAR_ROWS = np.array(sorted(set(range(J_ROWS)) - {r for r, _ in _CONST_ROWS}), dtype=np.uint64)
"""Rows of Workspace.jac that :func:`_jacobian` writes (all but :data:`_CONST_ROWS`)."""
_N_VAR = _VAR_ROWS.shape[0]


def _put_constants(jac, n_b):
    """Write the constant rows of the Jacobian's buffer (the kinematic rows and zeros)."""
    for row, value in _CONST_ROWS:
        jac[row * n_b:(row + 1) * n_b] = value


class Workspace:
    """Jacobian, factors and scratch of the implicit integrator for one twin (N_b elements)."""

    def __init__(self, n_b: int) -> None:
        m = K.state_size(n_b)
        # the element blocks, views of one buffer with the element last (unit strides)
        self.jac = np.zeros(J_ROWS * n_b)
        _put_constants(self.jac, n_b)
        jac = self.jac  # (the same views as _blocks, in numpy)
        self.A = jac[J_A * n_b:J_B * n_b].reshape(N_LOC, N_LOC, n_b)
        self.B = jac[J_B * n_b:J_C * n_b].reshape(N_LOC, N_HUB, n_b)
        self.C = jac[J_C * n_b:J_E * n_b].reshape(3, N_LOC, n_b)
        self.E = jac[J_E * n_b:J_S * n_b].reshape(3, N_LOC + N_HUB, n_b)  # element, hub states
        self.D = np.zeros((N_HUB, N_HUB))
        self.lu = np.zeros((N_LU, n_b))  # reduced factors, one row per slot (_factor)
        # not used since the reduced blocks need no pivoting; kept for _factor's signature
        self.piv = np.zeros((n_b, N_LOC), dtype=np.int64)
        self.G = np.zeros((3 * N_HUB, n_b))  # G_j = gh M_j^-1 B'_j, row (state, hub column)
        self.S = np.zeros((N_HUB, N_HUB))
        self.piv_s = np.zeros(N_HUB, dtype=np.int64)
        # f0, k1, stage state, f1, k2, (perturbed f, base f: not used by the analytic
        # Jacobian), d f / d omega_i, f_t
        self.vec = np.zeros((9, m))
        self.hub = np.zeros((2, 3 * n_b))  # per-element hub contributions: base, perturbed
        self.iws = np.zeros(N_IWS, dtype=np.int64)
        self.invalidate()

    def invalidate(self) -> None:
        """Take a new Jacobian at the next step, look ahead for nothing (a reset, a failure)."""
        self.iws[W_AGE] = STALE
        self.iws[W_STEPS] = 0
        self.iws[W_HOT] = 0

    @property
    def jacobians(self) -> int:
        """Return the number of Jacobians taken so far."""
        return int(self.iws[W_JACS])


_JIT = K._JIT


@nb.njit(inline='always', **_JIT)
def _blocks(jac, n_b):
    """
    Return the views A (5 x 5 x N_b), B (5 x 6 x N_b), C (3 x 5 x N_b) and E (3 x 11 x N_b).

    E_j holds the energy rows on the element, then the hub states.
    """
    return (jac[J_A * n_b:J_B * n_b].reshape((N_LOC, N_LOC, n_b)),
            jac[J_B * n_b:J_C * n_b].reshape((N_LOC, N_HUB, n_b)),
            jac[J_C * n_b:J_E * n_b].reshape((3, N_LOC, n_b)),
            jac[J_E * n_b:J_S * n_b].reshape((3, N_LOC + N_HUB, n_b)))


@nb.njit(inline='always', **_JIT)
def _element_terms(e, rd, psid, omega_c, r_ratio):
    """
    Return element j's eight rates and its three hub terms, from its :func:`~.kernel._element`.

    The rates: r' = rd, rd', eps' = psi_dot - omega_c, psi_dot', omega_r', and the sliding
    powers F V of the inner and outer race contacts and the pockets (W). The hub terms (N):
    hx, hy of the inner race's force sums (Eqs. 22-23) and hc of the cage torque sum (Eq. 20,
    over R_m).
    """
    hx = e.N_i * e.cos_t - e.F_i * e.sin_t
    hy = e.N_i * e.sin_t + e.F_i * e.cos_t
    hc = (e.N_c1 - e.N_c2) - r_ratio * (e.F_c1 - e.F_c2)
    return (rd, e.rdd, psid - omega_c, e.psidd, e.omega_r_dot, e.F_i * e.V_i, e.F_o * e.V_o,
            e.F_c1 * e.v_c1 + e.F_c2 * e.v_c2, hx, hy, hc)


@nb.njit(inline='always', **_JIT)
def _element_rates(ds, hub, o_r, n_b, j, e, rd, psid, omega_c, r_ratio):
    """
    Write element j's rates (:func:`_element_terms`) into ds, its hub terms into ``hub[3 N_b]``.

    ``e`` is its :func:`bearing_twin.model.kernel._element`; ``o_r`` the offset of the r
    block and ``n_b`` the block length (both int64, or both uint64). Returns the hub terms.
    """
    t = _element_terms(e, rd, psid, omega_c, r_ratio)
    o_rd = o_r + n_b
    o_eps = o_rd + n_b
    o_psid = o_eps + n_b
    o_wr = o_psid + n_b
    o_ei = o_wr + n_b
    o_eo = o_ei + n_b
    o_ec = o_eo + n_b
    ds[o_r + j] = t[0]
    ds[o_rd + j] = t[1]
    ds[o_eps + j] = t[2]
    ds[o_psid + j] = t[3]
    ds[o_wr + j] = t[4]
    ds[o_ei + j] = t[5]
    ds[o_eo + j] = t[6]
    ds[o_ec + j] = t[7]
    hub[j] = t[8]
    hub[n_b + j] = t[9]
    hub[n_b + n_b + j] = t[10]
    return t[8], t[9], t[10]


@nb.njit(**_JIT)
def _pass_law(s, omega_i, W, p, ds, hub, law, exact):
    """
    Write the derivative ds of state s and each element's hub contributions ``hub[3 N_b]``.

    hub[j], hub[N_b + j]: the element's terms of the inner race's force sums (Eqs. 22-23), N;
    hub[2 N_b + j]: its term of the cage torque sum (Eq. 20, over R_m), N. The rotation of
    theta_j is referred to the cage angle of s itself. Returns the number of elements beyond
    the series range of the rotation (only with ``exact`` false).
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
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
    o_cos = np.uint64(K.P_TABLE)
    o_sin = o_cos + u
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
        hx, hy, hc = _element_rates(ds, hub, o_r, u, j, e, rd, psid, omega_c, r_ratio)
        sum_x += hx
        sum_y += hy
        sum_cage += hc
        n_far += 1.0 if e.eta_abs >= K.ETA_SERIES else 0.0
    K._shared_rates(s, W, p, ds, sum_x, sum_y, sum_cage)
    return n_far


@nb.njit(**_JIT)
def _pass(s, omega_i, W, p, ds, hub, law):
    """:func:`_pass_law` with the sin/cos fall-back when an element is beyond the series."""
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    if _pass_law(s, omega_i, W, p, ds, hub, law, False) > 0.0:
        _pass_law(s, omega_i, W, p, ds, hub, law, True)


@nb.njit(**_JIT)
def _stage(s, omega_i, W, p, ds, forces, rates, law, wide):
    """
    Write the derivative ds of state s by the kernel's SIMD element pass (the step's stages).

    The same right-hand side as :func:`_pass`, laid out for speed: theta_j is referred to
    the cage angle of s, with the sin/cos fall-back of the kernel.
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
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
def _jacobian_fd(s, omega_i, W, p, f0, hub0, tmp, fp, hubp, A, B, C, D, E, Jw, law):
    """
    Structured finite-difference Jacobian at s (f0, hub0: its pass) into A, B, C, D.

    The integrator takes the analytic one (:func:`_jacobian`); this one is kept to test it.

    A_j (5 x 5) and C_j (3 x 5, the hub contributions of element j) from 5 passes with one
    state of every element perturbed at once; B_j (5 x 6) and D (6 x 6) from 6 passes with
    one hub state perturbed; E_j (the energy rows) from the same passes; Jw (d f / d omega_i,
    all rows) from one pass with the shaft speed perturbed. 12 passes in all.
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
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
                A[a, b, j] = (fp[o_a] - f0[o_a]) * inv
            for a in range(3):
                C[a, b, j] = (hubp[a * n_b + j] - hub0[a * n_b + j]) * inv
                o_e = K.HEAD + (K.B_EI + a) * n_b + j
                E[a, b, j] = (fp[o_e] - f0[o_e]) * inv
            tmp[o_b + j] = s[o_b + j]
    for hcol in range(N_HUB):
        tmp[hcol] = s[hcol] + (_REL * abs(s[hcol]) + _ABS_HUB[hcol])
        inv = 1.0 / (tmp[hcol] - s[hcol])
        _pass(tmp, omega_i, W, p, fp, hubp, law)
        for j in range(n_b):
            for a in range(N_LOC):
                o_a = K.HEAD + LOC_BLOCKS[a] * n_b + j
                B[a, hcol, j] = (fp[o_a] - f0[o_a]) * inv
            for a in range(3):
                o_e = K.HEAD + (K.B_EI + a) * n_b + j
                E[a, N_LOC + hcol, j] = (fp[o_e] - f0[o_e]) * inv
        for a in range(N_HUB):
            D[a, hcol] = (fp[a] - f0[a]) * inv
        tmp[hcol] = s[hcol]
    # the column of the shaft speed, for the time derivative of f along the inputs
    d_w = _REL * abs(omega_i) + _ABS_HUB[K.IWC]
    inv = 1.0 / ((omega_i + d_w) - omega_i)
    _pass(s, omega_i + d_w, W, p, fp, hubp, law)
    for q in range(m):
        Jw[q] = (fp[q] - f0[q]) * inv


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
def _jacobian(s, omega_i, W, p, f0, hub0, jac, D, Jw, law, flags, mode, h_near):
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
    elements' contacts before its second stage (:func:`_stiffening` of them alone).

    Closed-form derivatives of each element's forces (docs/model.md, "Jacobian"): the Hertz
    contacts (:func:`~.laws.hertz_derivatives`), the traction slope of Eq. 8
    (:func:`~.laws.traction_derivative`), the pocket friction's smooth sign
    (:func:`~.laws.pocket_friction_derivatives`), the centrifugal force, gravity and the
    rotation of theta_j (d theta_j / d eps_j = d theta_j / d psi_c = 1). Writes A, B, C, D,
    E and Jw (d f / d omega_i, all rows) as :func:`_jacobian_fd` does, but for the rows that
    are the same for every element and state (:data:`_CONST_ROWS`, written with the workspace).

    The elements run :data:`JL` at a time, each chunk as one SIMD iteration whose stores all
    go to a buffer on the stack (LLVM then needs no run-time overlap checks), and from there
    to the Jacobian's buffer and f0, hub0, Jw; a whole chunk's states come in, and its rows
    go out, as one vector move per row (:func:`~.fastmath.move_lanes`: scalar moves cost
    about 1 us of the 36-roller bearing's 4.6 us pass). theta_j is rotated by the series whatever
    eps_j: returns the number of elements beyond its range; then f0 is not exact, and the
    integrator takes it again (:func:`_stage`; hub0, which it does not use, stays as it
    is). In J the series is as good as exact (its error is eps^8 / 8!, 2.5e-13 at 0.1 rad),
    and a W-method keeps its order with any J.
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    n_b = int(p[K.P_NB])
    psi_c = s[K.IPSIC]
    omega_c = s[K.IWC]
    x = s[K.IX]
    y = s[K.IY]
    xd = s[K.IXD]
    yd = s[K.IYD]
    g = K.shared_of(s, omega_i, psi_c, math.cos(psi_c), math.sin(psi_c))
    c = K.params_of(p)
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
    inp = nb.carray(K.fm.stack_doubles(_N_INP), _N_INP)
    buf = nb.carray(K.fm.stack_doubles(_N_OUT), _N_OUT)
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
                K.fm.move_lanes(inp, np.uint64(q * JL), s, o_r + np.uint64(q) * u + base, JL)
            K.fm.move_lanes(inp, np.uint64(5 * JL), p, o_cos + base, JL)
            K.fm.move_lanes(inp, np.uint64(6 * JL), p, o_sin + base, JL)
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
            e = K._element(r, rd, eps, psid, omega_r, inp[5 * JL + k], inp[6 * JL + k], g, c,
                           law, False, False)
            t = _element_terms(e, rd, psid, omega_c, r_ratio)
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
            n_far += 1.0 if (live and e.eta_abs >= K.ETA_SERIES) else 0.0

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
            # the element's share of D (kept: a re-take swaps it, :func:`_contact_blocks`)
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
                    for i in range(_N_VAR):
                        row = _VAR_ROWS[i]
                        jac[np.uint64(row) * u + j] = buf[row * JL + k]
                    # the element's rates and hub terms at s (for :func:`_anchor`)
                    _rates_out(buf, k, j, u, o_r, f0, hub0)
            continue
        if n_live == JL:
            for i in range(_N_VAR):
                row = _VAR_ROWS[i]
                K.fm.move_lanes(jac, row * u + base, buf, row * np.uint64(JL), JL)
            for q in range(8):
                K.fm.move_lanes(f0, o_r + np.uint64(q) * u + base, buf,
                                np.uint64((J_F + q) * JL), JL)
            for q in range(3):
                K.fm.move_lanes(hub0, np.uint64(q) * u + base, buf,
                                np.uint64((J_H + q) * JL), JL)
        else:
            for i in range(_N_VAR):
                row = _VAR_ROWS[i]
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
    inv_mi = 1.0 / p[K.P_MI]
    if mode != JAC_ALL:
        # the flagged elements' shares of D's hub rows, in
        D[K.IXD, K.IX] -= hx_x * inv_mi
        D[K.IXD, K.IY] -= hx_y * inv_mi
        D[K.IXD, K.IXD] -= hx_xd * inv_mi
        D[K.IXD, K.IYD] -= hx_yd * inv_mi
        D[K.IXD, K.IPSIC] -= hx_pc * inv_mi
        D[K.IYD, K.IX] -= hy_x * inv_mi
        D[K.IYD, K.IY] -= hy_y * inv_mi
        D[K.IYD, K.IXD] -= hy_xd * inv_mi
        D[K.IYD, K.IYD] -= hy_yd * inv_mi
        D[K.IYD, K.IPSIC] -= hy_pc * inv_mi
        D[K.IWC, K.IWC] += R_m * hc_wc / p[K.P_JC]
        return n_far, n_near
    K._shared_rates(s, W, p, f0, sum_x, sum_y, sum_cage)
    # D: the hub rows (Eqs. 20, 22-23) on the hub states
    for a in range(N_HUB):
        for b in range(N_HUB):
            D[a, b] = 0.0
    D[K.IX, K.IXD] = 1.0
    D[K.IY, K.IYD] = 1.0
    D[K.IPSIC, K.IWC] = 1.0
    D[K.IXD, K.IX] = -hx_x * inv_mi
    D[K.IXD, K.IY] = -hx_y * inv_mi
    D[K.IXD, K.IXD] = -hx_xd * inv_mi
    D[K.IXD, K.IYD] = -hx_yd * inv_mi
    D[K.IXD, K.IPSIC] = -hx_pc * inv_mi
    D[K.IYD, K.IX] = -hy_x * inv_mi
    D[K.IYD, K.IY] = -hy_y * inv_mi
    D[K.IYD, K.IXD] = -hy_xd * inv_mi
    D[K.IYD, K.IYD] = -hy_yd * inv_mi
    D[K.IYD, K.IPSIC] = -hy_pc * inv_mi
    D[K.IWC, K.IWC] = (R_m * hc_wc - p[K.P_CCD]) / p[K.P_JC]
    for a in range(N_HUB):
        Jw[a] = 0.0
    Jw[K.IXD] = -hx_wi * inv_mi
    Jw[K.IYD] = -hy_wi * inv_mi
    return n_far, n_near


@nb.njit(**_JIT)
def _lu(a, piv, n):
    """LU factors with partial pivoting of the n x n matrix a, in place (piv: row swaps)."""
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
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
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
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
    wc = 1.0 if hcol == K.IWC else 0.0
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
    wg = gh if hcol == K.IWC else 0.0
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
def _factor_element(gh, g2, A, B, lu, G, j):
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


@nb.njit(inline='always', **_JIT)
def _schur(p, gh, C, D, G, S, piv_s):
    """S = I - gh D - gh sum_j C_j G_j (scaled to the hub rows), LU-factored in place."""
    n_b = int(p[K.P_NB])
    u = np.uint64(n_b)
    sc0 = -gh / p[K.P_MI]
    sc2 = gh * p[K.P_RM] / p[K.P_JC]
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
        S[K.IXD, hcol] -= sc0 * sums[hcol][0]
        S[K.IYD, hcol] -= sc0 * sums[hcol][1]
        S[K.IWC, hcol] -= sc2 * sums[hcol][2]
    _lu(S, piv_s, N_HUB)


_M_ROWS = (1, 3, 4)
"""Rows of A_j and B_j that the reduced factors read (rd, psi_dot, omega_r)."""
_N_AS = N_LOC * N_LOC * JL
_N_BS = N_LOC * N_HUB * JL
_N_LUS = N_LU * JL
_N_GS = 3 * N_HUB * JL
_NO_FLAGS = np.zeros(0, dtype=np.bool_)
"""The flags of :func:`_factor_elements` when it factors every element (not read)."""


@nb.njit(inline='always', **_JIT)
def _factor_elements(p, gh, A, B, lu, G, flags, only):
    """
    Write the reduced factors and G_j of every element (``only``: of those flagged in flags).

    :data:`JL` elements at a time: their rows of A_j, B_j onto the stack, one SIMD iteration
    of :func:`_factor_element` there, and its factors back (each lane's loads and stores
    then on the stack, which LLVM vectorizes without run-time overlap checks; the loop over
    the elements in place stayed scalar, 1.2 us of 36 rollers).
    """
    n_b = int(p[K.P_NB])
    u = np.uint64(n_b)
    g2 = gh * gh
    a_s = nb.carray(K.fm.stack_doubles(_N_AS), (N_LOC, N_LOC, JL))
    b_s = nb.carray(K.fm.stack_doubles(_N_BS), (N_LOC, N_HUB, JL))
    lu_s = nb.carray(K.fm.stack_doubles(_N_LUS), (N_LU, JL))
    g_s = nb.carray(K.fm.stack_doubles(_N_GS), (3 * N_HUB, JL))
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
                    K.fm.move_lanes(a_s, np.uint64((r * N_LOC + c) * JL), A,
                                    np.uint64(r * N_LOC + c) * u + base, JL)
                for c in range(N_HUB):
                    K.fm.move_lanes(b_s, np.uint64((r * N_HUB + c) * JL), B,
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
            _factor_element(gh, g2, a_s, b_s, lu_s, g_s, k)
        if n_live == JL and not only:
            for q in range(N_LU):
                K.fm.move_lanes(lu, np.uint64(q) * u + base, lu_s, np.uint64(q * JL), JL)
            for q in range(3 * N_HUB):
                K.fm.move_lanes(G, np.uint64(q) * u + base, g_s, np.uint64(q * JL), JL)
            continue
        for k in range(n_live):
            if only and not flags[base + k]:
                continue
            for q in range(N_LU):
                lu[q, base + k] = lu_s[q, k]
            for q in range(3 * N_HUB):
                G[q, base + k] = g_s[q, k]


@nb.njit(**_JIT)
def _factor(p, gh, A, B, C, D, lu, piv, G, S, piv_s, col):
    """
    Factors of W = I - gh J for gh = gamma h: the reduced M_j, G_j and the Schur S.

    The rows r and eps of J are kinematic, r' = rd and eps' = psi_dot - omega_c (rows 0 and 2
    of A_j and B_j are constant, written with the workspace: :data:`_CONST_ROWS`), so
    k_r = f_r + gh k_rd and k_eps = f_eps + gh (k_psid - k_omega_c) are put into the other
    three rows. Per element that leaves the 3 x 3 block M_j on (rd, psi_dot, omega_r),
    LU-factored without pivoting (its pivots were checked over the envelope grid:
    docs/performance.md), into ``lu`` (N_LU x N_b: one row per slot, unit strides over the
    elements), and G_j = gh M_j^-1 B'_j into ``G`` (3 N_HUB x N_b). The rows of C act on the
    hub rows IXD, IYD (minus the sums over m_i) and IWC (R_m / J_c times the torque sum).
    The elements run :data:`JL` at a time (:func:`_factor_elements`). ``piv`` and ``col``
    are not used (the 5 x 5 blocks of before needed them).
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    _factor_elements(p, gh, A, B, lu, G, _NO_FLAGS, False)
    _schur(p, gh, C, D, G, S, piv_s)


@nb.njit(**_JIT)
def _refactor(p, gh, A, B, C, D, lu, G, S, piv_s, flags):
    """
    Form the factors of :func:`_factor` again after a re-take of the flagged elements' blocks.

    Only the flagged elements' M_j and G_j are factored again; S, which sums over all
    elements, is formed again from D and every C_j G_j. The flagged elements' factors are
    those :func:`_factor` gives, to the bit (the same SIMD iteration).
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    _factor_elements(p, gh, A, B, lu, G, flags, True)
    _schur(p, gh, C, D, G, S, piv_s)


@nb.njit(inline='always', **_JIT)
def _energy_row(E, a, j, kr, krd, keps, kpsid, kwr, k0, k1, k2, k3, k4, k5):
    """
    Return row ``a`` of E_j times the element's and the hub's k.

    The structural zeros of E_j (:data:`_CONST_ROWS`) are left out: P_i does not depend on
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
    Return element j's (k_rd, k_psi_dot, k_omega_r) of M_j k = f' (factors of :func:`_factor`).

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
def _solve(p, gh, f, k, lu, piv, C, G, S, piv_s, E, kh, y):
    """
    Solve W k = f (factors of :func:`_factor`).

    Per element the reduced 3 x 3 solve and the r and eps parts from the kinematic rows;
    then the hub by S, and each element's share G_j k_H. The energies do not act back: their
    rows of W are (-gh E_j, I), so k_E = f_E + gh E_j k once the dynamic states' k is known.

    kh (N_HUB) is scratch; ``piv`` and ``y`` are not used.
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    n_b = int(p[K.P_NB])
    sc0 = -gh / p[K.P_MI]
    sc2 = gh * p[K.P_RM] / p[K.P_JC]
    u = np.uint64(n_b)
    o_r = np.uint64(K.HEAD + K.B_R * n_b)
    o_rd = np.uint64(K.HEAD + K.B_RD * n_b)
    o_eps = np.uint64(K.HEAD + K.B_EPS * n_b)
    o_psid = np.uint64(K.HEAD + K.B_PSID * n_b)
    o_wr = np.uint64(K.HEAD + K.B_WR * n_b)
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
    kh[K.IXD] += sc0 * h0
    kh[K.IYD] += sc0 * h1
    kh[K.IWC] += sc2 * h2
    _lu_solve(S, piv_s, kh, N_HUB)
    for a in range(N_HUB):
        k[a] = kh[a]
    kwc = kh[K.IWC]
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
        k[o_ei + j] = f[o_ei + j] + gh * _energy_row(E, 0, j, kr, krd, keps, kpsid, kwr, k0,
                                                     k1, k2, k3, k4, k5)
        k[o_eo + j] = f[o_eo + j] + gh * _energy_row(E, 1, j, kr, krd, keps, kpsid, kwr, k0,
                                                     k1, k2, k3, k4, k5)
        k[o_ec + j] = f[o_ec + j] + gh * _energy_row(E, 2, j, kr, krd, keps, kpsid, kwr, k0,
                                                     k1, k2, k3, k4, k5)


ANCHOR_ITERS = 4
"""Passes of :func:`_relinearise` at most (a re-take and its Newton iteration on the contacts)."""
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
    far = abs(eps) >= K.ETA_SERIES
    if exact and far:
        cos_e = math.cos(eps)
        sin_e = math.sin(eps)
    cos_t = cos_b * cos_e - sin_b * sin_e
    sin_t = sin_b * cos_e + cos_b * sin_e
    x = st[K.IX]
    y = st[K.IY]
    delta_i = x * cos_t + y * sin_t - r
    delta_i_dot = st[K.IXD] * cos_t + st[K.IYD] * sin_t + (-x * sin_t + y * cos_t) * psid - rd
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
    q_i = K.hertz_q(delta_i, delta_i_dot, c.K_i, c.cd_i, c.n, law, c.da)[1]
    q_o = K.hertz_q(r, rd, c.K_o, c.cd_o, c.n, law, c.da)[1]
    return q_i * q_i, q_o * q_o, far


@nb.njit(inline='always', **_JIT)
def _stiffening_pass(s, sp, p, flags, law, c, cos_s, sin_s, cos_p, sin_p, exact):
    """:func:`_stiffening`'s loop; returns (flagged, elements beyond the series)."""
    n_b = int(p[K.P_NB])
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
def _stiffening(s, sp, p, flags, law, only):
    """
    Flag the elements with a race contact far stiffer at state sp than at state s.

    ``only``: look at the elements flagged already (those near closing, :func:`_jacobian`)
    alone, and keep the flags of those found.

    sp is the step's first-order prediction y + h k1. A contact open at s (or touching with
    its force clipped at 0) and loaded at sp, or one whose tangent stiffness n K
    delta^(n-1) at sp is beyond :data:`STIFFENING` times that at s, is one that J at s
    does not know. ``law`` is the power law (LAW_ code). Returns the number flagged.
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    c = K.params_of(p)
    cos_s = math.cos(s[K.IPSIC])
    sin_s = math.sin(s[K.IPSIC])
    cos_p = math.cos(sp[K.IPSIC])
    sin_p = math.sin(sp[K.IPSIC])
    if only:
        n_b = int(p[K.P_NB])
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
    n, n_far = _stiffening_pass(s, sp, p, flags, law, c, cos_s, sin_s, cos_p, sin_p, False)
    if n_far > 0:
        n, n_far = _stiffening_pass(s, sp, p, flags, law, c, cos_s, sin_s, cos_p, sin_p, True)
    return n


@nb.njit(inline='always', **_JIT)
def _others(flags, done, n_b):
    """Unflag the elements flagged in ``done``; return the number left flagged."""
    n = 0
    for j in range(n_b):
        flags[j] = flags[j] and not done[j]
        n += 1 if flags[j] else 0
    return n


@nb.njit(inline='always', **_JIT)
def _take_out(p, flags, jac, D):
    """Take the flagged elements' shares of D (kept in jac's rows J_S) out of D."""
    n_b = int(p[K.P_NB])
    inv_mi = 1.0 / p[K.P_MI]
    sc = p[K.P_RM] / p[K.P_JC]
    cols = (K.IX, K.IY, K.IXD, K.IYD, K.IPSIC)
    for j in range(n_b):
        if not flags[j]:
            continue
        for q in range(5):
            D[K.IXD, cols[q]] += jac[(J_S + q) * n_b + j] * inv_mi
            D[K.IYD, cols[q]] += jac[(J_S + 5 + q) * n_b + j] * inv_mi
        D[K.IWC, K.IWC] -= sc * jac[(J_S + 10) * n_b + j]


@nb.njit(inline='always', **_JIT)
def _contact_blocks(sp, omega_p, W_p, p, flags, jac, D, fp, hub_p, Jw, law):
    """
    Re-take the blocks A_j, B_j, C_j, E_j of the flagged elements at state sp; correct D.

    A flagged element's race contact closes (or stiffens) inside the step
    (:func:`_stiffening`): at the step's start it has no stiffness in J (or far too little),
    and the linear prediction overshoots the contact by far. Its blocks are taken again,
    analytically, at sp (the prediction, where the contact is closed), so that J holds the
    stiffness, damping and traction slopes the element will have in the step; its share of
    the hub block D (its hub terms' derivatives on the hub states) is swapped for that at sp:
    the share kept in J (where J was taken, or where the element was re-taken last) out,
    the one at sp in, so D stays exact after any number of re-takes. J stays a valid matrix
    of a W-method (any J keeps order 2). One pass of :func:`_jacobian` over the chunks that
    hold a flagged element (one compiled copy of the element's law for both uses). The
    flagged elements' rates at sp go to fp's element rows, their hub terms to hub_p (for
    :func:`_anchor`); Jw is left as it is. Returns the flagged elements beyond the series of
    the rotation (their rates then not exact: :func:`_jacobian`).
    """
    _take_out(p, flags, jac, D)
    far, _ = _jacobian(sp, omega_p, W_p, p, fp, hub_p, jac, D, Jw, law, flags, JAC_PUT_IN, 0.0)
    return far


@nb.njit(inline='always', **_JIT)
def _anchor(s, sp, p, flags, jac, fp, hub_p, f0, hub0, ft, base_x, base_y, base_c):
    """
    Put in f0 the flagged elements' rates linearised about sp, where their contact is closed.

    After a re-take (:func:`_contact_blocks`) J holds a flagged element's contact stiffness,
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
    passes of :func:`_relinearise` do not add up.
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    n_b = int(p[K.P_NB])
    A, B, C, E = _blocks(jac, n_b)
    dh = (s[0] - sp[0], s[1] - sp[1], s[2] - sp[2], s[3] - sp[3], s[4] - sp[4], s[5] - sp[5])
    cols = (K.IX, K.IY, K.IXD, K.IYD, K.IPSIC)
    gx = 0.0
    gy = 0.0
    gc = 0.0
    o = K.HEAD
    for j in range(n_b):
        if not flags[j]:
            continue
        dl = (s[o + j] - sp[o + j], s[o + n_b + j] - sp[o + n_b + j],
              s[o + 2 * n_b + j] - sp[o + 2 * n_b + j], s[o + 3 * n_b + j] - sp[o + 3 * n_b + j],
              s[o + 4 * n_b + j] - sp[o + 4 * n_b + j])
        for row in range(N_LOC):
            q = K.HEAD + LOC_BLOCKS[row] * n_b + j
            lin = fp[q]
            for a in range(N_LOC):
                lin += A[row, a, j] * dl[a]
            for b in range(N_HUB):
                lin += B[row, b, j] * dh[b]
            f0[q] = lin + ft[q]
        for row in range(3):
            q = K.HEAD + (K.B_EI + row) * n_b + j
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
        hc += jac[(J_S + 10) * n_b + j] * dh[K.IWC]
        gx += hx
        gy += hy
        gc += hc
    f0[K.IXD] = base_x - gx / p[K.P_MI]
    f0[K.IYD] = base_y - gy / p[K.P_MI]
    f0[K.IWC] = base_c + gc * p[K.P_RM] / p[K.P_JC]


@nb.njit(inline='always', **_JIT)
def _unsettled(lin, sp, p, flags):
    """
    Count the flagged elements whose linearisation point ``lin`` is far from the prediction sp.

    A race contact closed at sp whose deflection differs from that at lin by more than
    :data:`SETTLED` times, either way (or that is open at lin), is unsettled: the tangent of
    the Hertz law at lin meets zero force at (1 - 1/n) of lin's deflection, and the step's
    linear model puts the race surface there (:func:`_relinearise`).
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    n_b = int(p[K.P_NB])
    cos_l = math.cos(lin[K.IPSIC])
    sin_l = math.sin(lin[K.IPSIC])
    cos_p = math.cos(sp[K.IPSIC])
    sin_p = math.sin(sp[K.IPSIC])
    n = 0
    for j in range(n_b):
        if flags[j]:
            l_i, _, l_o, _, _ = _race_gaps(lin, j, n_b, cos_l, sin_l, p, True)
            p_i, _, p_o, _, _ = _race_gaps(sp, j, n_b, cos_p, sin_p, p, True)
            far_i = p_i > 0.0 and abs(p_i - l_i) > (SETTLED - 1.0) * min(p_i, l_i) + SETTLED_ABS
            far_o = p_o > 0.0 and abs(p_o - l_o) > (SETTLED - 1.0) * min(p_o, l_o) + SETTLED_ABS
            n += 1 if (far_i or far_o) else 0
    return n


@nb.njit(inline='always', **_JIT)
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
    cos_c = math.cos(sp[K.IPSIC])
    sin_c = math.sin(sp[K.IPSIC])
    o_r = K.HEAD + K.B_R * n_b
    o_rd = K.HEAD + K.B_RD * n_b
    c = K.params_of(p)
    for j in range(n_b):
        if flags[j]:
            d_i, dd_i, d_o, rd, _ = _race_gaps(sp, j, n_b, cos_c, sin_c, p, True)
            sp[o_rd + j] = 0.0 if d_o > 0.0 else dd_i + rd
            if landing and d_i <= 0.0 and d_o > 0.0 and s[o_r + j] <= 0.0:
                # flying onto the outer race: at most the deflection under the force that
                # stops it within the step, m_r 2 delta / h^2
                f_stop = c.m_r * 2.0 * d_o / (h * h)
                sp[o_r + j] = min(d_o, math.exp(math.log(f_stop / c.K_o) / c.n))


@nb.njit(inline='always', **_JIT)
def _element_k(p, gh, f, k, lu, G, kh, j):
    """
    Write element j's part of W k = f with the hub's part k_H (``kh``) held: a local solve.

    The per-element steps of :func:`_solve` (the reduced 3 x 3 solve, its share G_j k_H, the
    kinematic rows r and eps) for one element; the energies are left as they are.
    """
    n_b = int(p[K.P_NB])
    o_r = K.HEAD + K.B_R * n_b
    o_rd = K.HEAD + K.B_RD * n_b
    o_eps = K.HEAD + K.B_EPS * n_b
    o_psid = K.HEAD + K.B_PSID * n_b
    o_wr = K.HEAD + K.B_WR * n_b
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
    k[o_eps + j] = f_e + gh * (a1 - kh[K.IWC])


@nb.njit(inline='always', **_JIT)
def _relinearise(s, tmp, lin, k1, h, gh, omega_0, W_0, p, flags, jac, D, fp, hub_p, Jw, law,
                 f0, hub0, ft, fresh, lu, piv, G, S, piv_s, kh, y, f_keep, first):
    """
    Re-take the flagged elements' blocks at the prediction tmp and solve the first stage again.

    :func:`_contact_blocks` at tmp, then, where hub0 is this step's (``fresh``), a Newton
    iteration on those contacts: each pass puts them at rest at the prediction
    (:func:`_at_rest`), re-takes their blocks there, anchors their rates
    (:func:`_anchor`) and solves for those elements alone, with the hub's part of k1 held
    (:func:`_element_k`), until the new prediction is near the point of linearisation
    (:func:`_unsettled`), :data:`ANCHOR_ITERS` passes at most. A roller whose first
    prediction went 108 um into its outer race (Harris at C0 and 5500 rpm, bouncing onto
    it), where the Hertz law's tangent meets zero at a tenth of that, is at 6.2 um, then
    0.32 um, against 0.30 um by RK4 at 1e-8 s (0.55 um of error left without anchoring).
    A contact that does not settle (a roller that bounces off inside the step, where the
    linearised contact would pull it) gets the plain re-take at the first prediction. Then
    the factors (:func:`_refactor`) and the whole first stage, k1 and tmp = s + h k1.
    Returns the passes.
    """
    m = s.shape[0]
    n_b = int(p[K.P_NB])
    A, B, C, E = _blocks(jac, n_b)
    if not fresh:
        _contact_blocks(tmp, omega_0, W_0, p, flags, jac, D, fp, hub_p, Jw, law)
        _refactor(p, gh, A, B, C, D, lu, G, S, piv_s, flags)
        _solve(p, gh, f0, k1, lu, piv, C, G, S, piv_s, E, kh, y)
        for q in range(m):
            tmp[q] = s[q] + h * k1[q]
        return 1
    base_x = f0[K.IXD]
    base_y = f0[K.IYD]
    base_c = f0[K.IWC]
    g2 = gh * gh
    for q in range(m):
        f_keep[q] = f0[q]
        first[q] = tmp[q]
    for a in range(N_HUB):
        kh[a] = k1[a]  # the hub's part of the first solve, held in the local passes
    n = 0
    settled = False
    while n < ANCHOR_ITERS:
        for q in range(m):
            lin[q] = tmp[q]
        _at_rest(lin, s, h, n == 0, p, flags, n_b)
        _contact_blocks(lin, omega_0, W_0, p, flags, jac, D, fp, hub_p, Jw, law)
        _anchor(s, lin, p, flags, jac, fp, hub_p, f0, hub0, ft, base_x, base_y, base_c)
        for j in range(n_b):
            if flags[j]:
                _factor_element(gh, g2, A, B, lu, G, j)
                _element_k(p, gh, f0, k1, lu, G, kh, j)
                for b in range(N_LOC):
                    q = K.HEAD + LOC_BLOCKS[b] * n_b + j
                    tmp[q] = s[q] + h * k1[q]
        n += 1
        if _unsettled(lin, tmp, p, flags) == 0:
            settled = True
            break
    if not settled:
        # the plain re-take at the first prediction
        for q in range(m):
            f0[q] = f_keep[q]
            tmp[q] = first[q]
        _contact_blocks(tmp, omega_0, W_0, p, flags, jac, D, fp, hub_p, Jw, law)
        n += 1
    _refactor(p, gh, A, B, C, D, lu, G, S, piv_s, flags)
    _solve(p, gh, f0, k1, lu, piv, C, G, S, piv_s, E, kh, y)
    for q in range(m):
        tmp[q] = s[q] + h * k1[q]
    return n


@nb.njit(inline='always', **_JIT)
def _spin_scale(s, n_b):
    """Return the fastest element's spin |omega_r| (rad/s), the scale of :func:`_loc_tol`."""
    o_w = K.HEAD + LOC_BLOCKS[B_SPIN] * n_b
    top = 0
    for j in range(n_b):  # (by the bits, as in :func:`_error`: SIMD code)
        top = max(top, K.fm.bits_of(abs(s[o_w + j])))
    return K.fm.float_of(top)


@nb.njit(inline='always', **_JIT)
def _estimate(k1, k2, h, q):
    """Return state q's error estimate: ROS2's solution less y + h k1, h (k1 + k2) / 2."""
    return 0.5 * h * (k1[q] + k2[q])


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
def _error(s, k1, k2, h, n_b, n_dyn):
    """
    Largest error estimate of a step over its tolerance (> 1: refuse the step), -.

    ROS2's solution less the first-order y + h k1: h (k1 + k2) / 2, on the dynamic states,
    each against ERR_ABS + ERR_REL |y| (the elements' states against :func:`_loc_tol`).
    NaN for a NaN in any state (an inf gives inf). Also returns the state where it is
    largest, beyond tolerance (0 within, -1 for NaN). The first pass, a maximum alone, is
    SIMD code (scalar with the location in it: 0.3 us of the 36-roller bearing's step).
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    # The largest estimate by the bits of each: a non-negative double's bits, as an int64,
    # order as its value does, with NaN above inf (LLVM makes SIMD code of an integer
    # maximum; of a float maximum that must keep NaN, not).
    top = 0
    for q in range(K.HEAD):
        e = abs(_estimate(k1, k2, h, q) / _hub_tol(q, s[q]))
        top = max(top, K.fm.bits_of(e))
    spin = _spin_scale(s, n_b)
    for b in range(N_LOC):
        o_b = K.HEAD + LOC_BLOCKS[b] * n_b
        for j in range(n_b):
            q = o_b + j
            e = abs(_estimate(k1, k2, h, q) / _loc_tol(b, s[q], spin))
            top = max(top, K.fm.bits_of(e))
    worst = K.fm.float_of(top)
    if worst != worst:
        return worst, -1
    if worst <= 1.0:
        return worst, 0
    # beyond tolerance: again, scalar, with the state where it is largest (a split's cause)
    worst = 0.0
    at = 0
    for q in range(K.HEAD):
        e = abs(_estimate(k1, k2, h, q)) / _hub_tol(q, s[q])
        at = q if e > worst else at
        worst = max(worst, e)
    for b in range(N_LOC):
        o_b = K.HEAD + LOC_BLOCKS[b] * n_b
        for j in range(n_b):
            q = o_b + j
            e = abs(_estimate(k1, k2, h, q)) / _loc_tol(b, s[q], spin)
            at = q if e > worst else at
            worst = max(worst, e)
    return worst, at


N_CHECK = 4
"""A refused step whose error estimate is beyond tolerance on at most this many elements'
states alone (the hub's within) has those elements checked by step doubling
(:func:`_doubled`) before it is split."""


@nb.njit(**_JIT)
def _over(s, k1, k2, h, n_b, flags, chk):
    """
    Flag in ``chk`` the elements whose states' error estimate is beyond tolerance; count them.

    The estimate and tolerances of :func:`_error`. Returns -1 where a hub state is beyond
    its tolerance (or the step is not finite), or where such an element is one of ``flags``
    (its blocks re-taken in this step, or its contact near closing: the check's half steps
    would take its contact without the re-take's anchoring), else the count of flagged
    elements.
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    for q in range(K.HEAD):
        if not (abs(_estimate(k1, k2, h, q)) <= _hub_tol(q, s[q])):
            return -1
    spin = _spin_scale(s, n_b)
    n = 0
    for j in range(n_b):
        chk[j] = False
        for b in range(N_LOC):
            q = K.HEAD + LOC_BLOCKS[b] * n_b + j
            if not (abs(_estimate(k1, k2, h, q)) <= _loc_tol(b, s[q], spin)):
                chk[j] = True
        if chk[j] and flags[j]:
            return -1
        n += 1 if chk[j] else 0
    return n


@nb.njit(**_JIT)
def _doubled(s, k1, k2, h, t0, knots_ts, knots_w, knots_tl, knots_W, p, chk, jac, D, lu, G,
             fp, hub_p, Jw, law, z, fz, ka, kb, za):
    """
    Step the flagged elements alone in two half steps; return their error over tolerance, -.

    ROS2's first-order error estimate (:func:`_error`) overstates the error of a smooth but
    curved transient: a roller spun up by traction as it enters the load zone (Harris 1966,
    run-up from rest at C0: omega_r 7 -> 22 rad/s in a step of 1e-4 s, estimate 1.4 times
    its tolerance of 9 rad/s, the step's error against RK4 at 1e-8 s 0.035 rad/s). Each
    flagged element is stepped again as two ROS2 half steps of its own states (and sliding
    energies), the hub moving on the whole step's straight line s_H + t (3/2 k1_H + 1/2
    k2_H), whose rates enter as an input's (G_j times them: :func:`_element_k`). Each half
    step takes the element's blocks at its start (:func:`_contact_blocks`'s pass) and its
    own factors (:func:`_factor_element`). The half steps' result goes to ``z`` (the
    flagged elements' rows). Their error is |y_h - y_h/2| / 3 (Richardson, order 2): the
    ratio returned, |y_h - y_h/2| against :func:`_loc_tol`, keeps it within a third of the
    tolerance. The flagged elements' blocks, factors and shares of D are put back as they
    were.

    ``z``, ``fz``, ``ka``, ``kb``, ``za``: scratch of the state's length. Returns the largest
    ratio (inf where a pass is beyond the series of the rotation, NaN where not finite).
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    n_b = int(p[K.P_NB])
    m = s.shape[0]
    A, B, C, E = _blocks(jac, n_b)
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
        v[a] = 1.5 * k1[a] + 0.5 * k2[a]
        v_neg[a] = -v[a]
    hs = 0.5 * h
    gh = GAMMA * hs
    g2 = gh * gh
    o_e = K.HEAD + K.B_EI * n_b
    for q in range(m):
        z[q] = s[q]
    far = 0.0
    for half in range(2):
        t_a = t0 + half * hs
        w_a = K.input_at(t_a, knots_ts, knots_w)
        W_a = K.input_at(t_a, knots_tl, knots_W)
        w_b = K.input_at(t_a + hs, knots_ts, knots_w)
        W_b = K.input_at(t_a + hs, knots_tl, knots_W)
        w_dot = (w_b - w_a) / hs
        for a in range(N_HUB):
            z[a] = s[a] + half * hs * v[a]
        far += _contact_blocks(z, w_a, W_a, p, chk, jac, D, fp, hub_p, Jw, law)
        for j in range(n_b):
            if not chk[j]:
                continue
            _factor_element(gh, g2, A, B, lu, G, j)
            for b in range(N_LOC):
                q = K.HEAD + LOC_BLOCKS[b] * n_b + j
                fz[q] = fp[q] + gh * Jw[q] * w_dot
            _element_k(p, gh, fz, ka, lu, G, v, j)
            kr, krd, keps, kpsid, kwr = _local_k(ka, n_b, j)
            for r in range(3):
                for c in range(N_LOC + N_HUB):
                    e_1[r, c, j] = E[r, c, j]
                q = o_e + r * n_b + j
                ka[q] = fp[q] + gh * Jw[q] * w_dot + gh * _energy_row(
                    E, r, j, kr, krd, keps, kpsid, kwr, v[0], v[1], v[2], v[3], v[4], v[5])
            for b in range(K.N_BLOCKS):
                q = K.HEAD + b * n_b + j
                za[q] = z[q]
                z[q] += hs * ka[q]
        for a in range(N_HUB):
            z[a] = s[a] + (half + 1) * hs * v[a]
        far += _contact_blocks(z, w_b, W_b, p, chk, jac, D, fp, hub_p, Jw, law)
        for j in range(n_b):
            if not chk[j]:
                continue
            for b in range(N_LOC):
                q = K.HEAD + LOC_BLOCKS[b] * n_b + j
                fz[q] = fp[q] - 2.0 * ka[q] - gh * Jw[q] * w_dot
            _element_k(p, gh, fz, kb, lu, G, v_neg, j)
            kr, krd, keps, kpsid, kwr = _local_k(kb, n_b, j)
            for r in range(3):
                q = o_e + r * n_b + j
                kb[q] = fp[q] - 2.0 * ka[q] - gh * Jw[q] * w_dot + gh * _energy_row(
                    e_1, r, j, kr, krd, keps, kpsid, kwr, v_neg[0], v_neg[1], v_neg[2],
                    v_neg[3], v_neg[4], v_neg[5])
            for b in range(K.N_BLOCKS):
                q = K.HEAD + b * n_b + j
                z[q] = za[q] + hs * (1.5 * ka[q] + 0.5 * kb[q])
    spin = _spin_scale(s, n_b)
    worst = 0.0
    for j in range(n_b):
        if not chk[j]:
            continue
        for b in range(N_LOC):
            q = K.HEAD + LOC_BLOCKS[b] * n_b + j
            whole = s[q] + h * (1.5 * k1[q] + 0.5 * k2[q])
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


@nb.njit(inline='always', **_JIT)
def _local_k(k, n_b, j):
    """Return element j's five k (r, rd, eps, psi_dot, omega_r)."""
    o = K.HEAD
    return (k[o + K.B_R * n_b + j], k[o + K.B_RD * n_b + j], k[o + K.B_EPS * n_b + j],
            k[o + K.B_PSID * n_b + j], k[o + K.B_WR * n_b + j])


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
                 out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, ws.jac,
                 ws.D, ws.lu, ws.piv, ws.G, ws.S, ws.piv_s, ws.vec, ws.hub,
                 ws.iws, ctl)


@nb.njit(inline='always', **_JIT)
def _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
              out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, jac, D, lu,
              piv, G, S, piv_s, vec, hub, iws, ctl, law, wide):
    """
    :func:`implicit_run` for one power law (a literal LAW_ code).

    ``wide``: the stages use the kernel's one-iteration pass for 5 to 8 balls.
    """
    K.fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    K.fm.prefer_wide_vectors(wide)
    m = s.shape[0]
    n_b = int(p[K.P_NB])
    A, B, C, E = _blocks(jac, n_b)
    f0 = vec[0]
    k1 = vec[1]
    tmp = vec[2]
    f1 = vec[3]
    k2 = vec[4]
    Jw = vec[7]
    ft = vec[8]
    fp = vec[5]
    lin = vec[6]
    f_keep = np.empty(m)
    first = np.empty(m)
    hub0 = hub[0]
    hub_p = hub[1]
    kh = np.empty(N_HUB)
    y = np.empty(N_LOC)
    flags = np.zeros(n_b, dtype=np.bool_)
    done = np.zeros(n_b, dtype=np.bool_)
    chk = np.zeros(n_b, dtype=np.bool_)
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
            gh = GAMMA * h
            near = 0.0
            fresh = False
            if not retaken:  # (a step taken again keeps its f0 + gamma h f_t)
                if iws[W_AGE] >= jac_every or (level > 0 and iws[W_AGE] > 0):
                    # the Jacobian's pass is the first stage's f (no _stage of its own,
                    # unless an element is beyond the series of the rotation)
                    far, near = _jacobian(s, omega_0, W_0, p, f0, hub0, jac, D, Jw, law,
                                          flags, JAC_ALL, NEAR * h)
                    if far > 0.0:
                        _stage(s, omega_0, W_0, p, f0, forces, rates, law, wide)
                    iws[W_AGE] = 0
                    iws[W_STEPS] = 0
                    iws[W_JACS] += 1
                    fresh = True
                else:
                    _stage(s, omega_0, W_0, p, f0, forces, rates, law, wide)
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
            # An element near closing: does the prediction y + h k1 close (or stiffen) a race
            # contact? Then those elements' blocks are re-taken now, as a refused step's
            # would be (below), without the refused attempt.
            checked = near > 0.0 and iws[W_HOT] > 0 and not retaken and sub > MIN_TICKS
            if checked:
                iws[W_CHECKS] += 1
            ahead = checked and _stiffening(s, tmp, p, flags, law, True) > 0
            if ahead:
                iws[W_PASSES] += _relinearise(s, tmp, lin, k1, h, gh, omega_0, W_0, p, flags,
                                              jac, D, fp, hub_p, Jw, law, f0, hub0, ft, fresh,
                                              lu, piv, G, S, piv_s, kh, y, f_keep, first)
                for j in range(n_b):
                    done[j] = flags[j]
                iws[W_STEPS] = sub
                iws[W_RETAKES] += 1
                iws[W_AHEAD] += 1
                iws[W_HOT] = HOT_STEPS
            _stage(tmp, omega_1, W_1, p, f1, forces, rates, law, wide)
            for q in range(m):
                f1[q] -= 2.0 * k1[q] + ft[q]
            _solve(p, gh, f1, k2, lu, piv, C, G, S, piv_s, E, kh, y)
            # Error estimate: the difference from the first-order solution y + h k1.
            err, at = _error(s, k1, k2, h, n_b, n_dyn)
            # A refused step whose prediction closes (or stiffens) a race contact is taken
            # again, once, at the same length, with those elements' blocks of J taken where
            # the contact is closed (tmp holds the prediction y + h k1); those re-taken
            # ahead keep theirs.
            if (not (err <= 1.0) and not retaken and sub > MIN_TICKS
                    and _stiffening(s, tmp, p, flags, law, False) > 0
                    and (not ahead or _others(flags, done, n_b) > 0)):
                iws[W_PASSES] += _relinearise(s, tmp, lin, k1, h, gh, omega_0, W_0, p, flags,
                                              jac, D, fp, hub_p, Jw, law, f0, hub0, ft, fresh,
                                              lu, piv, G, S, piv_s, kh, y, f_keep, first)
                iws[W_STEPS] = sub
                iws[W_RETAKES] += 1
                iws[W_HOT] = HOT_STEPS
                retaken = True
                continue
            retaken = False
            kept = False
            # A step beyond tolerance on a few elements' states alone: their error by step
            # doubling of those elements (the hub on the step's line) decides, before a split.
            if (not (err <= 1.0) and sub > MIN_TICKS and level < MAX_LEVEL
                    and 0 < _over(s, k1, k2, h, n_b, flags, chk) <= N_CHECK):
                iws[W_DOUBLED] += 1
                err = _doubled(s, k1, k2, h, t0, knots_ts, knots_w, knots_tl, knots_W, p, chk,
                               jac, D, lu, G, fp, hub_p, Jw, law, tmp, f1, lin, f_keep, first)
                kept = err <= 1.0
                iws[W_KEPT] += 1 if kept else 0
            if not (err <= 1.0) and sub > MIN_TICKS and level < MAX_LEVEL:
                level += 1
                iws[W_SPLITS] += 1
                iws[W_WHY] = at
                continue
            for q in range(m):
                s[q] += h * (1.5 * k1[q] + 0.5 * k2[q])
            if kept:  # those elements' two half steps (:func:`_doubled`)
                for j in range(n_b):
                    if chk[j]:
                        for b in range(K.N_BLOCKS):
                            s[K.HEAD + b * n_b + j] = tmp[K.HEAD + b * n_b + j]
            total = 0.0
            for q in range(m):
                total += s[q]
            if s[K.IPSIC] >= K.TWO_PI:
                s[K.IPSIC] -= K.TWO_PI
            elif s[K.IPSIC] < 0.0:
                s[K.IPSIC] += K.TWO_PI
            iws[W_AGE] += 1
            iws[W_HOT] -= 1 if iws[W_HOT] > 0 else 0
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
                        out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, jac,
                        D, lu, piv, G, S, piv_s, vec, hub, iws, ctl):
    """:func:`_implicit` for 5 to 8 balls (the kernel's ``_elements_wide``)."""
    return _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, jac,
                     D, lu, piv, G, S, piv_s, vec, hub, iws, ctl, K.LAW_BALL, True)


@nb.njit(**_JIT)
def _implicit_ball(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                   out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, jac,
                   D, lu, piv, G, S, piv_s, vec, hub, iws, ctl):
    """:func:`_implicit` for balls."""
    return _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, jac,
                     D, lu, piv, G, S, piv_s, vec, hub, iws, ctl, K.LAW_BALL,
                     False)


@nb.njit(**_JIT)
def _implicit_roller(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, jac,
                     D, lu, piv, G, S, piv_s, vec, hub, iws, ctl):
    """:func:`_implicit` for rollers (n = 10/9)."""
    return _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, jac,
                     D, lu, piv, G, S, piv_s, vec, hub, iws, ctl, K.LAW_ROLLER,
                     False)


@nb.njit(**_JIT)
def _implicit_general(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                      out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, jac,
                      D, lu, piv, G, S, piv_s, vec, hub, iws, ctl):
    """:func:`_implicit` for any other exponent n."""
    return _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, jac,
                     D, lu, piv, G, S, piv_s, vec, hub, iws, ctl, K.LAW_GENERAL,
                     False)


@nb.njit(**_JIT)
def _jacobian_at(s, omega_i, W, p, jac, D, Jw, law):
    """Take the integrator's (analytic) Jacobian at s (scratch of its own; tests, bench)."""
    m = s.shape[0]
    n_b = int(p[K.P_NB])
    _jacobian(s, omega_i, W, p, np.empty(m), np.empty(3 * n_b), jac, D, Jw, law,
              np.zeros(n_b, dtype=np.bool_), JAC_ALL, 0.0)


@nb.njit(**_JIT)
def jacobian_repeat(s, p, jac, D, Jw, n, law):
    """Take the analytic Jacobian at s n times (omega_i 100 rad/s, W 1 N; the bench's timing)."""
    for _ in range(n):
        _jacobian_at(s, 100.0, 1.0, p, jac, D, Jw, law)


@nb.njit(**_JIT)
def _jacobian_fd_at(s, omega_i, W, p, A, B, C, D, E, Jw, law):
    """Take the structured finite-difference Jacobian at s (scratch of its own; for tests)."""
    m = s.shape[0]
    f0 = np.empty(m)
    fp = np.empty(m)
    tmp = np.empty(m)
    hub0 = np.empty(3 * int(p[K.P_NB]))
    hubp = np.empty(3 * int(p[K.P_NB]))
    _pass(s, omega_i, W, p, f0, hub0, law)
    _jacobian_fd(s, omega_i, W, p, f0, hub0, tmp, fp, hubp, A, B, C, D, E, Jw, law)


def jacobian_blocks(s, omega_i, W, p, analytic: bool = True) -> Workspace:
    """
    Return a :class:`Workspace` with the Jacobian's blocks at s (A, B, C, D, E) and d f/d omega_i.

    ``analytic``: the integrator's closed-form Jacobian (:func:`_jacobian`), else the
    structured finite differences (:func:`_jacobian_fd`). d f/d omega_i is in ``vec[7]``.
    """
    ws = Workspace(int(p[K.P_NB]))
    s = np.ascontiguousarray(s, dtype=float)
    if analytic:
        _jacobian_at(s, float(omega_i), float(W), p, ws.jac, ws.D, ws.vec[7], K._law(p))
    else:
        _jacobian_fd_at(s, float(omega_i), float(W), p, ws.A, ws.B, ws.C, ws.D, ws.E,
                        ws.vec[7], K._law(p))
    return ws


def dense_jacobian(ws: Workspace, p) -> np.ndarray:
    """
    Return the dense Jacobian (dynamic states x dynamic states) assembled from ws's blocks.

    Rows and columns are the first ``HEAD + 5 N_b`` states of the kernel's layout (energies
    left out).
    """
    n_b = int(p[K.P_NB])
    n = K.HEAD + N_LOC * n_b
    J = np.zeros((n, n))
    J[:N_HUB, :N_HUB] = ws.D
    scale = (-1.0 / p[K.P_MI], -1.0 / p[K.P_MI], p[K.P_RM] / p[K.P_JC])
    for j in range(n_b):
        rows = [K.HEAD + LOC_BLOCKS[a] * n_b + j for a in range(N_LOC)]
        J[np.ix_(rows, rows)] = ws.A[:, :, j]
        J[np.ix_(rows, range(N_HUB))] = ws.B[:, :, j]
        for r in range(3):
            J[HUB_ROWS[r], rows] = scale[r] * ws.C[r, :, j]
    return J


def structured_jacobian(s, omega_i, W, p):
    """
    Return the dense Jacobian of the structured finite differences (:func:`_jacobian_fd`).

    Assembled from the blocks A_j, B_j, C_j and D, for tests against a plain
    finite-difference Jacobian of the whole right-hand side and against the analytic one
    (:func:`analytic_jacobian`). Rows and columns as :func:`dense_jacobian`.
    """
    return dense_jacobian(jacobian_blocks(s, omega_i, W, p, analytic=False), p)


def analytic_jacobian(s, omega_i, W, p):
    """Return the dense analytic Jacobian that the integrator uses (as :func:`dense_jacobian`)."""
    return dense_jacobian(jacobian_blocks(s, omega_i, W, p), p)


ENTRY_POINTS = (_implicit_ball_wide, _implicit_ball, _implicit_roller, _implicit_general)
"""The compiled functions a twin with the implicit integrator calls."""
