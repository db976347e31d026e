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
(:func:`~.elements.element_motion` and :func:`~.rhs.hub_rates`).

**Jacobian.** Each element couples only to itself and to the six hub states (inner race x,
y and their rates; cage angle and speed), so J is an arrow matrix: a 5 x 5 block A_j per
element (r, rd, eps, psi_dot, omega_r), its columns B_j (5 x 6) on the hub states, rows
C_j (3 x 5: the inner race's two force sums and the cage torque) and the hub block D
(6 x 6). It is analytic (:func:`take_jacobian`), formed in one pass over the elements beside
the right-hand side itself: closed-form derivatives of the Hertz contacts and their damping,
the traction slope of Eq. 8, the pocket friction's smooth sign, the centrifugal force,
gravity and the rotation of theta_j, and the column of the shaft speed (for f_t). The
structured finite differences of before (:func:`jacobian_fd`: 12 passes, one state of every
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
(:func:`stiffening`), is first taken again, once, at the same length with the blocks A_j,
B_j, C_j, E_j of those elements taken at the prediction, where the contact is closed, by the
analytic Jacobian's pass over those elements alone, and their share of D swapped
(:func:`contact_blocks`; any J keeps a W-method's order); only their blocks and the Schur
complement are factored again (:func:`refactor`). Where such re-takes occur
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
(:func:`element_k`), until it stays within a factor 2 (:func:`_unsettled`): a Newton
iteration on the contact (:func:`relinearise`). A contact that does not settle (a roller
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
half steps of their own, the hub moving on the whole step's line (:func:`doubled`); where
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

import numba as nb
import numpy as np

from . import controller as CT
from . import elements as EP
from . import fastmath as fm
from . import knots as KN
from . import laws
from . import layout as LY
from . import rhs as RH
from .blocksolve import factor, refactor, solve
from .errorcontrol import (doubled, ERR_ABS, ERR_ABS_LOC, ERR_REL, error_ratio, MAX_LEVEL,
                           MIN_TICKS, N_CHECK, over_tolerance, SPIN_FLOOR)
from .fastmath import JIT as _JIT
from .jacobian import JAC_ALL, jacobian_repeat, take_jacobian, TOUCH
from .jacobian_check import analytic_jacobian, dense_jacobian, jacobian_blocks, structured_jacobian
from .retake import contact_blocks, HOT_STEPS, NEAR, others, relinearise, stiffening
from .ros2 import (B1, B2, GAMMA, jac_blocks, K1_IN_K2, LOC_BLOCKS, N_HUB, N_LOC, W_AGE, W_AHEAD,
                   W_CHECKS, W_DOUBLED, W_HOT, W_JACS, W_KEPT, W_PASSES, W_RETAKES, W_SPLITS,
                   W_STEPS, W_WHY, Workspace)
from .ros2_rhs import stage_rates

__all__ = [
    'analytic_jacobian', 'contact_blocks', 'dense_jacobian', 'doubled', 'ENTRY_POINTS', 'ERR_ABS',
    'ERR_ABS_LOC', 'ERR_REL', 'error_ratio', 'factor', 'GAMMA', 'HOT_STEPS', 'implicit_run',
    'JAC_ALL', 'jac_blocks', 'jacobian_blocks', 'jacobian_repeat', 'LOC_BLOCKS', 'N_HUB',
    'N_LOC', 'NEAR', 'over_tolerance', 'refactor', 'solve', 'SPIN_FLOOR', 'stage_rates',
    'structured_jacobian', 'take_jacobian', 'TOUCH', 'W_AHEAD', 'W_CHECKS', 'W_DOUBLED',
    'W_HOT', 'W_JACS', 'W_KEPT', 'W_PASSES', 'W_RETAKES', 'W_SPLITS', 'W_WHY', 'Workspace']
"""The integrator's entry and the names the engine, the commands and the tests read as
``IM.name`` (each defined in the module of its concept)."""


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
    law = RH.law_of(p)
    if law == laws.LAW_BALL:
        entry = _implicit_ball_wide if 5 <= int(p[LY.P_NB]) <= EP.WIDE else _implicit_ball
    else:
        entry = _implicit_roller if law == laws.LAW_ROLLER else _implicit_general
    return entry(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                 out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, ws.arrays,
                 ctl)


@nb.njit(inline='always', **_JIT)
def _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
              out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, ws, ctl, law,
              wide):
    """
    :func:`implicit_run` for one power law (a literal LAW_ code).

    ``ws`` is the workspace's :class:`~.ros2.Arrays`; ``wide``: the stages use the kernel's
    one-iteration pass for 5 to 8 balls.
    """
    fm.inline_into_callers()  # the same bits compiled or cached (fastmath.py)
    fm.prefer_wide_vectors(wide)
    jac, D, lu, G, S, piv_s, vec, hub, iws = ws
    m = s.shape[0]
    n_b = int(p[LY.P_NB])
    A, B, C, E = jac_blocks(jac, n_b)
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
    flags = np.zeros(n_b, dtype=np.bool_)
    done = np.zeros(n_b, dtype=np.bool_)
    chk = np.zeros(n_b, dtype=np.bool_)
    forces = np.empty((9, 1))
    rates = EP.new_rates(n_b)
    i_w = 0
    i_W = 0
    kk = k0
    n_steps = 0
    h_min = h_ticks
    h_max = 0
    n_out = 0
    code = LY.OK
    n_dyn = LY.HEAD + LY.B_EI * n_b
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
        while rem > 0:
            parts = 1 << level
            sub = (rem + parts - 1) // parts
            h = sub * tick
            t0 = kk * tick
            t1 = (kk + sub) * tick
            omega_0, i_w = KN.input_from(t0, knots_ts, knots_w, i_w)
            W_0, i_W = KN.input_from(t0, knots_tl, knots_W, i_W)
            gh = GAMMA * h
            near = 0.0
            fresh = False
            f0_wanted = True
            if iws[W_AGE] >= jac_every or (level > 0 and iws[W_AGE] > 0):
                # the Jacobian's pass is the first stage's f (no stage_rates of its own,
                # unless an element is beyond the series of the rotation)
                far, near = take_jacobian(s, omega_0, W_0, p, f0, hub0, jac, D, Jw, law,
                                          flags, fm.runtime(JAC_ALL), NEAR * h)
                f0_wanted = far > 0.0
                iws[W_AGE] = 0
                iws[W_STEPS] = 0
                iws[W_JACS] += 1
                fresh = True
            if iws[W_STEPS] != sub:
                factor(p, gh, A, B, C, D, lu, G, S, piv_s)
                iws[W_STEPS] = sub
            # The inputs' time derivative over the step (their secant; exact for the
            # piecewise linear inputs inside a segment): ROS2's gamma h f_t terms.
            # (cursors of their own: a refused step is taken again from t0)
            omega_1, i_w1 = KN.input_from(t1, knots_ts, knots_w, i_w)
            W_1, i_W1 = KN.input_from(t1, knots_tl, knots_W, i_W)
            w_dot = (omega_1 - omega_0) / h
            for q in range(m):
                ft[q] = gh * Jw[q] * w_dot
            ft[LY.IXD] += gh * (W_1 - W_0) / (h * p[LY.P_MI])
            # The two stages in one loop, the second once, or twice where the step is taken
            # again: one call site each of the stage pass, the solve and the re-take (each
            # call site is a copy, LLVM).
            second = False
            ahead = False
            retake = False
            retaken = False
            while True:
                if retake:
                    iws[W_PASSES] += relinearise(s, tmp, lin, k1, h, gh, omega_0, W_0, p, flags,
                                                 jac, D, fp, hub_p, Jw, law, f0, hub0, ft,
                                                 fresh, lu, G, S, piv_s, kh, f_keep, first)
                    iws[W_STEPS] = sub
                    iws[W_RETAKES] += 1
                    iws[W_HOT] = HOT_STEPS
                    if not retaken:  # ahead of the second stage
                        for j in range(n_b):
                            done[j] = flags[j]
                        iws[W_AHEAD] += 1
                if second:
                    x, omega_x, W_x, f, k = tmp, omega_1, W_1, f1, k2
                else:
                    x, omega_x, W_x, f, k = s, omega_0, W_0, f0, k1
                if second or f0_wanted:
                    stage_rates(x, omega_x, W_x, p, f, forces, rates, law, wide)
                if second:
                    for q in range(m):
                        f1[q] -= K1_IN_K2 * k1[q] + ft[q]
                else:
                    for q in range(m):
                        f0[q] += ft[q]
                solve(p, gh, f, k, lu, C, G, S, piv_s, E, kh)
                if not second:
                    for q in range(m):
                        tmp[q] = s[q] + h * k1[q]
                    # An element near closing: does the prediction y + h k1 close (or stiffen)
                    # a race contact? Then those elements' blocks are re-taken now, as a
                    # refused step's would be (below), without the refused attempt.
                    checked = near > 0.0 and iws[W_HOT] > 0 and sub > MIN_TICKS
                    if checked:
                        iws[W_CHECKS] += 1
                    ahead = checked and stiffening(s, tmp, p, flags, law, fm.runtime(True)) > 0
                    retake = ahead
                    second = True
                    continue
                # Error estimate: the difference from the first-order solution y + h k1.
                err, at = error_ratio(s, k1, k2, h, n_b, n_dyn)
                # A refused step whose prediction closes (or stiffens) a race contact is taken
                # again, once, at the same length, with those elements' blocks of J taken
                # where the contact is closed (tmp holds the prediction y + h k1); those
                # re-taken ahead keep theirs.
                if (retaken or err <= 1.0 or sub <= MIN_TICKS
                        or stiffening(s, tmp, p, flags, law, fm.runtime(False)) == 0
                        or (ahead and others(flags, done, n_b) == 0)):
                    break
                retake = True
                retaken = True
            kept = False
            # A step beyond tolerance on a few elements' states alone: their error by step
            # doubling of those elements (the hub on the step's line) decides, before a split.
            if (not (err <= 1.0) and sub > MIN_TICKS and level < MAX_LEVEL
                    and 0 < over_tolerance(s, k1, k2, h, n_b, flags, chk) <= N_CHECK):
                iws[W_DOUBLED] += 1
                err = doubled(s, k1, k2, h, t0, knots_ts, knots_w, knots_tl, knots_W, p, chk,
                              jac, D, lu, G, fp, hub_p, Jw, law, tmp, f1, lin, f_keep, first)
                kept = err <= 1.0
                iws[W_KEPT] += 1 if kept else 0
            if not (err <= 1.0) and sub > MIN_TICKS and level < MAX_LEVEL:
                level += 1
                iws[W_SPLITS] += 1
                iws[W_WHY] = at
                continue
            for q in range(m):
                s[q] += h * (B1 * k1[q] + B2 * k2[q])
            if kept:  # those elements' two half steps (:func:`doubled`)
                for j in range(n_b):
                    if chk[j]:
                        for b in range(LY.N_BLOCKS):
                            s[LY.HEAD + b * n_b + j] = tmp[LY.HEAD + b * n_b + j]
            total = 0.0
            for q in range(m):
                total += s[q]
            if s[LY.IPSIC] >= LY.TWO_PI:
                s[LY.IPSIC] -= LY.TWO_PI
            elif s[LY.IPSIC] < 0.0:
                s[LY.IPSIC] += LY.TWO_PI
            iws[W_AGE] += 1
            iws[W_HOT] -= 1 if iws[W_HOT] > 0 else 0
            kk += sub
            i_w = i_w1
            i_W = i_W1
            rem -= sub
            n_steps += 1
            h_min = min(h_min, sub)
            h_max = max(h_max, sub)
            level = level - 1 if level > 0 else 0
            code = RH.runaway(s, total, n_b, limit_disp, limit_speed)
            if code != LY.OK:
                break
        if code != LY.OK:
            break
        if kk % out_every == 0 and n_out < out_states.shape[0]:
            for q in range(m):
                out_states[n_out, q] = s[q]
            out_inputs[n_out, 0] = omega_1
            out_inputs[n_out, 1] = W_1
            n_out += 1
    ctl[CT.C_STEPS] = n_steps
    ctl[CT.C_H_MIN] = h_min if n_steps else 0
    ctl[CT.C_H_MAX] = h_max
    ctl[CT.C_LAMBDA] = 0.0
    ctl[CT.C_RHO] = 0.0
    return code, kk - k0, n_out


@nb.njit(**_JIT)
@fm.scalar_loops
def _implicit_ball_wide(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                        out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every,
                        ws, ctl):
    """:func:`_implicit` for 5 to 8 balls (the kernel's ``element_pass_wide``)."""
    return _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, ws,
                     ctl, laws.LAW_BALL, True)


@nb.njit(**_JIT)
@fm.scalar_loops
def _implicit_ball(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                   out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, ws, ctl):
    """:func:`_implicit` for balls."""
    return _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, ws,
                     ctl, laws.LAW_BALL, False)


@nb.njit(**_JIT)
@fm.scalar_loops
def _implicit_roller(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, ws, ctl):
    """:func:`_implicit` for rollers (n = 10/9)."""
    return _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, ws,
                     ctl, laws.LAW_ROLLER, False)


@nb.njit(**_JIT)
@fm.scalar_loops
def _implicit_general(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                      out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every,
                      ws, ctl):
    """:func:`_implicit` for any other exponent n."""
    return _implicit(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                     out_states, out_inputs, limit_disp, limit_speed, h_ticks, jac_every, ws,
                     ctl, laws.LAW_GENERAL, False)


ENTRY_POINTS = (_implicit_ball_wide, _implicit_ball, _implicit_roller, _implicit_general)
"""The compiled functions a twin with the implicit integrator calls."""
