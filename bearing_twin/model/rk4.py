"""
RK4 with a fixed or an automatic step, the paper's integrator (numba, nopython).

The step is chosen before every step from the rates of :mod:`.rk4_stability`, and the
stiffness detector of the chatter guard runs on the third and fourth stages; the stages call
the element passes of :mod:`.elements` themselves (:func:`_rk4`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import fastmath as fm
from .controller import (C_BASE, C_CHATTER, C_H_MAX, C_H_MIN, C_LAMBDA, C_MARGIN, C_QUIET, C_RHO,
                         C_STEPS, C_SUSPECT)
from .elements import element_pass, element_pass_wide, new_rates, WIDE
from .fastmath import JIT as _JIT
from .knots import input_from
from .laws import LAW_BALL, LAW_GENERAL, LAW_ROLLER
from .layout import B_EI, HEAD, IPSIC, OK, P_NB, TWO_PI
from .rhs import hub_rates, law_of, rhs_sums, runaway
from .rk4_stability import (CHATTER_STEPS, GUARD_RECOVER_STEPS, GUARD_SHRINK, MARGIN_MIN,
                            RK4_DETECT, step_rate)

# RK4 tableau: stage k is evaluated at t + C_STAGE[k] h on s + A_NEXT[k - 1] h k_(k-1);
# the step adds h/6 sum_k B_STAGE[k] k_k.
C_STAGE = (0.0, 0.5, 0.5, 1.0)
A_NEXT = (0.5, 0.5, 1.0)
B_STAGE = (1.0, 2.0, 2.0, 1.0)


def rk4_run(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
            out_states, out_inputs, limit_disp, limit_speed, m_max, ctl):
    """
    Advance state ``s`` in place by RK4 steps of whole ``tick`` s from tick k0 towards k_end.

    Model time is ``k * tick`` with an integer tick counter k (no drift). With ``m_max`` = 1
    every step is one tick (the fixed step of the paper). With ``m_max`` > 1 the step is
    automatic: before each step the largest eigenvalue lambda of the linearised model is
    estimated at the step's start (:func:`step_rate`) and the step is the largest whole number of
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
    law = law_of(p)
    if law == LAW_BALL:
        entry = _rk4_ball_wide if 5 <= int(p[P_NB]) <= WIDE else _rk4_ball
    else:
        entry = _rk4_roller if law == LAW_ROLLER else _rk4_general
    return entry(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                 out_states, out_inputs, limit_disp, limit_speed, m_max, ctl)


@nb.njit(**_JIT)
def _rk4_ball_wide(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
                   out_states, out_inputs, limit_disp, limit_speed, m_max, ctl):
    """:func:`_rk4` for 5 to 8 balls (:func:`element_pass_wide`)."""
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


@nb.njit(inline='always', **_JIT)
def _rk4(s, k0, k_end, tick, p, knots_ts, knots_w, knots_tl, knots_W, out_every,
         out_states, out_inputs, limit_disp, limit_speed, m_max, ctl, law, wide):
    """
    Run :func:`rk4_run` for one power law (LAW_ code), stages calling :func:`rhs`'s parts.

    ``law``, ``wide`` (the element pass of :func:`element_pass_wide`) and the ``est`` flag of the
    element passes are constants at their call sites: ``wide`` a literal that numba's
    pruning removes the other pass for, the flags of the element passes run-time values
    that LLVM folds into each inlined copy (:func:`~.fastmath.runtime`).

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
            omega_i, i_w = input_from(t_stage, knots_ts, knots_w, i_w)
            W, i_W = input_from(t_stage, knots_tl, knots_W, i_W)
            if stage == 0:  # with the rates of the step-size control
                if wide:
                    sums = element_pass_wide(tmp, omega_i, p, k, rates, psi_ref, cos_ref, sin_ref,
                                             law, True)
                else:
                    sums = element_pass(tmp, omega_i, p, k, forces, rates, psi_ref, cos_ref,
                                        sin_ref, False, False, law, True)
                if sums.n_far > 0.0:
                    sums = element_pass(tmp, omega_i, p, k, forces, rates, psi_ref, cos_ref,
                                        sin_ref, False, True, law, True)
            else:
                if wide:
                    sums = element_pass_wide(tmp, omega_i, p, k, rates, psi_ref, cos_ref, sin_ref,
                                             law, False)
                else:
                    sums = element_pass(tmp, omega_i, p, k, forces, rates, psi_ref, cos_ref,
                                        sin_ref, False, False, law, False)
                if sums.n_far > 0.0:
                    sums = element_pass(tmp, omega_i, p, k, forces, rates, psi_ref, cos_ref,
                                        sin_ref, False, True, law, True)
            hub_rates(tmp, W, p, k, sums.x, sums.y, sums.cage)
            if stage == 0:
                lam, lam_n = step_rate(sums, rates, p)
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
        code = runaway(s, total, n_b, limit_disp, limit_speed)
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
    sums = rhs_sums(s, omega_i, W, p, np.empty_like(s), np.empty((9, int(p[P_NB]))), rates, False,
                    psi, math.cos(psi), math.sin(psi))
    return step_rate(sums, rates, p)[0]


ENTRY_POINTS = (_rk4_ball_wide, _rk4_ball, _rk4_roller, _rk4_general)
"""The compiled RK4 integrators a twin calls (each compiled on first use, then cached)."""
