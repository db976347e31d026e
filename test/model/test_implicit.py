"""
The implicit integrator (ROS2, model/implicit.py) against converged RK4, on short spans.

Independent expectations: a plain central-difference Jacobian of the kernel's whole
right-hand side (numpy), RK4 at a quarter of its automatic step (the envelope's converged
reference), the order of the method (error ratio 4 per halving of the step) and the
tolerances of the issue (cage speed 1 %, cage slip 1 point, element slip 2 points, sliding
energy 5 %).
"""

from __future__ import annotations

import json
import math

from bearing_twin.bag.recording import recording_metadata, runner_from_metadata
from bearing_twin.engine.runner import runner_from_parameters
from bearing_twin.engine.settings import default_parameters
from bearing_twin.model import implicit as IM
from bearing_twin.model import kernel as K
from bearing_twin.model import preset, Profile, RPM, simulate, Twin, TwinConfig
from bearing_twin.validation import envelope as E
import numpy as np
import pytest

IMPLICIT = TwinConfig(integrator='implicit')


def test_structured_jacobian_matches_a_plain_finite_difference_jacobian():
    """The arrow-structured Jacobian equals a dense central-difference one of rhs()."""
    params = preset('6304')
    twin = Twin(params, TwinConfig(dt=1e-6), omega_i=5000 * RPM, W=1000.0)
    twin.advance(2e-3, Profile.constant(5000 * RPM), Profile.constant(1000.0), record=False)
    s0 = twin.state.copy()
    n_b = params.N_b
    n = K.HEAD + IM.N_LOC * n_b
    forces = np.empty((9, n_b))

    def f(s):
        ds = np.zeros_like(s)
        psi = s[K.IPSIC]
        K.rhs(s, 5000 * RPM, 1000.0, twin._p, ds, forces, False, psi, math.cos(psi),
              math.sin(psi))
        return ds[:n]

    dense = np.empty((n, n))
    for i in range(n):
        h = 1e-7 * max(abs(s0[i]), 1e-6 if i >= K.HEAD + n_b else 1e-9)
        sp, sm = s0.copy(), s0.copy()
        sp[i] += h
        sm[i] -= h
        dense[:, i] = (f(sp) - f(sm)) / (2 * h)
    ours = IM.structured_jacobian(s0, 5000 * RPM, 1000.0, twin._p)
    # column by column against the column's own size (entries span 15 decades)
    scale = np.maximum(np.max(np.abs(dense), axis=0), 1e-30)
    assert np.max(np.abs(ours - dense) / scale) < 1e-3
    # elements do not couple to each other: the element-element blocks off the diagonal are 0
    r_rows = [K.HEAD + j for j in range(n_b)]
    assert dense[r_rows[0] + n_b, r_rows[1]] == 0.0  # rdd of element 1 on r of element 2


def test_second_order_at_light_load():
    """
    Halving the step divides the error (against a tiny step) by about 4.

    At 1 N, 0 -> 5000 rpm in 0.1 s, where the skid is not stiff; under heavy load the stiff
    components reduce the order, as for any Rosenbrock method of stage order 1.
    """
    speed = Profile.ramp(0.0, 5000 * RPM, 0.1)
    load = Profile.constant(1.0)
    out = {dt: simulate(preset('6304'), speed, load, 0.05,
                        TwinConfig(integrator='implicit', dt=dt))
           for dt in (5e-5, 2.5e-5, 2e-6)}
    err = {dt: abs(out[dt].omega_c[-1] - out[2e-6].omega_c[-1]) for dt in (5e-5, 2.5e-5)}
    assert 2.8 < err[5e-5] / err[2.5e-5] < 5.5, err


def _check(point: E.Point) -> E.IntegratorResult:
    result = E.check_integrators(point)
    assert not result.error, result.error
    assert result.passed, (point.label, result.worst)
    return result


@pytest.mark.parametrize('bearing', ['6304', 'harris1966'])
def test_heavy_load_matches_converged_rk4_without_chatter(bearing):
    """At C0 and half the limiting speed: the traction mode is damped, not chattering."""
    env = preset(bearing).limits
    result = _check(E.Point(bearing, 'constant', env.C0, 0.5 * env.speed_limit_rpm, 0.01))
    # the element slip velocities stay those of converged RK4 (no traction chatter)
    assert (np.max(np.abs(result.implicit.V_i))
            == pytest.approx(np.max(np.abs(result.rk4.V_i)), rel=0.05, abs=2e-4))


@pytest.mark.parametrize('bearing', ['6304', 'harris1966'])
def test_load_step_and_run_up_match_converged_rk4(bearing):
    env = preset(bearing).limits
    _check(E.Point(bearing, 'step', env.C0, 0.5 * env.speed_limit_rpm, 0.02))
    _check(E.Point(bearing, 'runup', 0.5 * env.C0, 0.0, 0.01))


def test_paper_run_up_matches_rk4():
    """The 6304's 1 N run-up (paper, Section 4) over its first 0.25 s: the skid builds up."""
    speed = Profile.ramp(0.0, 5000 * RPM, 1.0)
    load = Profile.constant(1.0)
    a = simulate(preset('6304'), speed, load, 0.25, IMPLICIT)
    b = simulate(preset('6304'), speed, load, 0.25, E.REFERENCE)
    worst = E.compare_integrators(a, b)
    assert max(worst.values()) <= 1.0, worst
    assert np.nanmax(b.S_c) > 10.0  # a real skid to follow, not a rolling bearing


def _refusals_and_accuracy(bearing, speed, load, w0, W, span):
    """Run a span with both integrators: (refused steps per step, worst criterion, twin)."""
    params = preset(bearing)
    twin = Twin(params, IMPLICIT, omega_i=w0, W=W)
    a = twin.advance(span, speed, load)
    b = Twin(params, E.REFERENCE, omega_i=w0, W=W).advance(span, speed, load)
    worst = E.compare_integrators(a, b)
    steps = span / IMPLICIT.implicit_step
    return twin.workspace.iws[IM.W_SPLITS] / steps, worst, twin


def test_roller_run_up_from_rest_refuses_few_steps_and_matches_rk4():
    """
    Harris 1966 at 1 kN, 0 -> 5000 rpm in 1 s (the bench's run-up), first 0.03 s.

    At low speed the rollers of the unloaded zone rattle in gaps of nanometres between the
    races: a contact that closes inside a step has no stiffness in J, and the linear
    prediction overshoots it by microns (a roller driven into the inner race with 700 N).
    Before the closing elements' blocks were re-taken, 0.77 of the steps of this span were
    refused (measured with this test) and the element slip ratios were 4.6 times their 2
    points off RK4 at 5e-6 s (the same loop in a script); the bound of 0.1 per step leaves
    room for a few refusals of other kinds, an eighth of that rate.
    """
    rate, worst, twin = _refusals_and_accuracy(
        'harris1966', Profile.ramp(0.0, 5000 * RPM, 1.0), Profile.constant(1e3), 0.0, 1e3,
        0.03)
    assert rate <= 0.1, rate
    assert twin.workspace.iws[IM.W_RETAKES] > 0  # the case exercises the re-taken blocks
    assert max(worst.values()) <= 1.0, worst


def test_roller_bearing_at_c0_refuses_few_steps_and_matches_rk4():
    """
    Harris 1966 at C0 (409.6 kN) and its limiting speed 5500 rpm, 0.01 s.

    Rollers entering the load zone closed their contacts inside a step: 1.18 refusals per
    step before the re-taken blocks (measured with this test), none after.
    """
    env = preset('harris1966').limits
    w = env.speed_limit
    rate, worst, twin = _refusals_and_accuracy('harris1966', Profile.constant(w),
                                               Profile.constant(env.C0), w, env.C0, 0.01)
    assert rate <= 0.1, rate
    assert max(worst.values()) <= 1.0, worst
    # rollers entering the load zone are seen ahead: blocks re-taken before a refusal
    assert twin.workspace.iws[IM.W_AHEAD] > 0


def _outer_contact(twin, omega_i, W):
    """Per element: outer race contact force N_o, inner N_i (N), and r (m), at the twin's state."""
    s = twin.state.copy()
    n_b = int(twin._p[K.P_NB])
    forces = np.zeros((9, n_b))
    K.rhs(s, omega_i, W, twin._p, np.empty_like(s), forces, True, s[K.IPSIC],
          math.cos(s[K.IPSIC]), math.sin(s[K.IPSIC]))
    return forces[1], forces[0], s[K.HEAD + K.B_R * n_b:K.HEAD + (K.B_R + 1) * n_b]


def test_rollers_flying_onto_their_outer_race_land_on_it():
    """
    Harris 1966, run-up from rest at C0: at 12 ms the unloaded rollers ride on the race.

    Pressed on their outer race by their centrifugal force. As the cage speeds up, they fly out
    onto the outer race (RK4 at 5e-7 s: bouncing at 8 ms, all at 6 nm of deflection at 12 ms).
    A re-take put their contact's stiffness in J with f0 at the open start, a spring anchored
    in mid-air: before anchoring (_anchor) they hovered 150-540 nm off the race at 12 ms,
    closing by 5 nm a step, and every step re-took 14 of them. The independent expectation:
    each roller's outer contact force balances its centrifugal force m_r psi_dot^2 R_m, give or
    take its weight (the pockets add little).
    """
    params = preset('harris1966')
    env = params.limits
    speed, load = Profile.ramp(0.0, env.accel_max * 0.02, 0.02), Profile.constant(env.C0)
    twin = Twin(params, IMPLICIT, omega_i=0.0, W=env.C0)
    twin.advance(0.012, speed, load, record=False)
    N_o, N_i, r = _outer_contact(twin, float(speed.at(0.012)), env.C0)
    n_b = params.N_b
    psid = twin.state[K.HEAD + K.B_PSID * n_b:K.HEAD + (K.B_PSID + 1) * n_b]
    free = N_i == 0.0  # the unloaded zone
    assert free.sum() >= 10
    F_c = params.m_r * psid[free] ** 2 * params.R_m
    G = params.G_r
    assert np.all(r[free] > 0.0), r[free]
    assert np.all(N_o[free] >= 0.95 * (F_c - G)), (N_o[free], F_c)
    assert np.all(N_o[free] <= 1.05 * (F_c + G)), (N_o[free], F_c)


def test_a_roller_bouncing_onto_its_race_lands_where_rk4_puts_it():
    """
    A roller lifted off its outer race lands in one step where RK4 puts it.

    Lifted 400 nm, moving away at 14 mm/s, in Harris 1966 at C0 and 5500 rpm: its
    centrifugal force (6.5 km/s^2) brings it back within 11 us. The first prediction, with no
    contact in J, puts it 108 um into the race. Anchored there (the Hertz law's tangent meets
    zero at a tenth of that) it would land 8 um deep; from there the Newton iteration of
    _relinearise goes to 6.2 um, then 0.32 um (three passes). Started at the deflection under
    the force that stops it within the step (0.96 um, _at_rest), two passes: 0.354 um.
    Independent expectation: RK4 at 1e-8 s over the same 1e-4 s, 0.303 um; the plain re-take
    (no anchoring) leaves it 0.25 um off the race (0.55 um of error).
    """
    params = preset('harris1966')
    env = params.limits
    w, W = env.speed_limit, env.C0
    speed, load = Profile.constant(w), Profile.constant(W)
    base = Twin(params, TwinConfig(dt=1e-6), omega_i=w, W=W)
    base.advance(1e-3, speed, load, record=False)
    N_o, N_i, r = _outer_contact(base, w, W)
    n_b = params.N_b
    j = int(np.flatnonzero(N_i == 0.0)[len(np.flatnonzero(N_i == 0.0)) // 2])  # mid unloaded
    s = base.state.copy()
    s[K.HEAD + K.B_R * n_b + j] = -4e-7
    s[K.HEAD + K.B_RD * n_b + j] = -0.014
    imp = Twin(params, IMPLICIT, omega_i=w, W=W)
    imp.state[:] = s
    imp.workspace.iws[IM.W_HOT] = IM.HOT_STEPS  # looking ahead, as after a re-take
    imp.advance(1e-4, speed, load, record=False)
    ref = Twin(params, TwinConfig(dt=1e-8), omega_i=w, W=W)
    ref.state[:] = s
    ref.advance(1e-4, speed, load, record=False)
    q = K.HEAD + K.B_R * n_b + j
    assert imp.workspace.iws[IM.W_RETAKES] == 1
    # the case exercises the iteration, which starts near where the roller lands (three
    # passes from the free-flight prediction itself)
    assert imp.workspace.iws[IM.W_PASSES] == 2
    assert ref.state[q] > 0.0  # it landed
    assert abs(imp.state[q] - ref.state[q]) < 0.15e-6, (imp.state[q], ref.state[q])


def test_a_spin_is_held_to_the_scale_of_the_fastest():
    """
    The error estimate holds a spin to 5 % of the larger of its own and a share of the top.

    The share is SPIN_FLOOR of the fastest element's spin, plus 1 rad/s. A roller spun up from
    20 rad/s as it enters the load zone, with an estimate of 5 rad/s, beside rollers at 440
    rad/s: 5 / (1 + 0.05 * 0.4 * 440) = 0.51, accepted; alone at 20 rad/s, 5 / (1 + 0.05 * 20)
    = 2.5, refused.
    """
    n_b = 36
    h = 1e-4
    m = K.state_size(n_b)
    n_dyn = K.HEAD + K.B_EI * n_b
    o_w = K.HEAD + K.B_WR * n_b
    s = np.zeros(m)
    k1 = np.zeros(m)
    s[o_w:o_w + n_b] = 20.0
    k1[o_w + 3] = 5.0 / h  # h (k1 + k2) / 2 = 5 rad/s with k2 = k1
    err, at = IM.error_ratio(s, k1, k1.copy(), h, n_b, n_dyn)
    assert at == o_w + 3
    assert err == pytest.approx(5.0 / (1.0 + 0.05 * 20.0))
    s[o_w + 10] = 440.0
    err, at = IM.error_ratio(s, k1, k1.copy(), h, n_b, n_dyn)
    assert at == 0  # (within tolerance: no location)
    assert err == pytest.approx(5.0 / (1.0 + 0.05 * IM.SPIN_FLOOR * 440.0))
    assert err < 1.0


def _spin_up_step(t_start):
    """
    Take one implicit step of 1e-4 s of Harris 1966's run-up from rest at C0 from t_start (s).

    Returns (the twin's counters before and after, its state after, RK4's at 1e-8 s from the
    same state, the element whose spin changes most).
    """
    params, speed, load, w0, W0, _ = _run_up_from_rest_at_c0('harris1966')
    imp = Twin(params, IMPLICIT, omega_i=w0, W=W0)
    imp.advance(t_start, speed, load, record=False)
    s = imp.state.copy()
    before = imp.workspace.iws.copy()
    imp.advance(t_start + 1e-4, speed, load, record=False)
    ref = Twin(params, TwinConfig(dt=1e-8), omega_i=w0, W=W0)
    ref.state[:] = s
    ref.advance(1e-4, speed.shifted(t_start), load.shifted(t_start), record=False)
    n_b = params.N_b
    o_w = K.HEAD + K.B_WR * n_b
    j = int(np.argmax(np.abs(ref.state[o_w:o_w + n_b] - s[o_w:o_w + n_b])))
    return before, imp.workspace.iws.copy(), imp.state.copy(), ref.state.copy(), j, s


@pytest.mark.parametrize('t_start,spin,whole,bound', [(12.4e-3, 10.0, 0.035, 0.1),
                                                      (12.7e-3, 50.0, 2.34, 1.0)])
def test_a_roller_spun_up_by_traction_is_checked_by_step_doubling(t_start, spin, whole, bound):
    """
    A spin-up the first-order error estimate refuses is checked on the roller alone.

    Harris 1966, run-up from rest at C0: a roller entering the load zone spins up by
    traction, at 12.4 ms from 7 to 22 rad/s in the step of 1e-4 s, at 12.7 ms from 89 to
    148. ROS2 less its first-order solution is 1.4 and 3.1 times the tolerance on that spin
    (9 rad/s), though the whole step's error against RK4 at 1e-8 s is 0.035 and 2.34 rad/s
    (``whole``): the estimate refused both steps and split them. Now the roller alone is
    stepped again in two half steps, the hub on the step's line (_doubled): 0.012 and 1.6
    rad/s from the whole step, within tolerance, and the step is taken whole with the
    roller's half steps: 0.05 and 0.72 rad/s off RK4, as the split steps' halves (at 12.7
    ms ``bound`` lies between those and the whole step's error, so the half steps must have
    been kept). Independent expectation: RK4 at 1e-8 s over the same 1e-4 s from the same
    state.
    """
    before, after, s_imp, s_ref, j, s = _spin_up_step(t_start)
    n_b = preset('harris1966').N_b
    assert after[IM.W_DOUBLED] - before[IM.W_DOUBLED] == 1  # the estimate refused
    assert after[IM.W_KEPT] - before[IM.W_KEPT] == 1  # the check kept it
    assert after[IM.W_SPLITS] == before[IM.W_SPLITS]  # not split
    q = K.HEAD + K.B_WR * n_b + j
    assert s_ref[q] - s[q] > spin  # a spin-up
    assert abs(s_imp[q] - s_ref[q]) < bound, (s_imp[q], s_ref[q])
    for b in (K.B_R, K.B_PSID):  # its position and orbital speed as RK4's (its radial
        r = K.HEAD + b * n_b + j  # speed is a contact vibration, which the step damps)
        assert abs(s_imp[r] - s_ref[r]) <= 0.01 * abs(s_ref[r] - s[r]), b
    e = K.HEAD + K.B_EO * n_b + j  # its sliding energy at the outer race
    assert abs(s_imp[e] - s_ref[e]) < 0.01 * (s_ref[e] - s[e])
    assert abs(s_imp[K.IWC] - s_ref[K.IWC]) < 1e-4 * s_ref[K.IWC]


def test_a_spin_up_the_check_cannot_keep_is_split():
    """
    At the end of the spin-up (12.9 ms: 229 -> 337 rad/s), the whole step is 53 rad/s off RK4.

    The roller's two half steps differ from it by 49 rad/s, beyond tolerance (12 rad/s):
    the check refuses, and the step is split, as before the check (its first half is
    refused by the estimate in turn, and kept by the check), into steps whose result is
    within 4 rad/s of RK4 at 1e-8 s.
    """
    before, after, s_imp, s_ref, j, s = _spin_up_step(12.9e-3)
    d = after - before
    assert d[IM.W_DOUBLED] - d[IM.W_KEPT] >= 1  # a check refused (the whole step's)
    assert d[IM.W_SPLITS] >= 1  # and the step was split
    q = K.HEAD + K.B_WR * preset('harris1966').N_b + j
    assert s_ref[q] - s[q] > 100.0
    assert abs(s_imp[q] - s_ref[q]) < 4.0, (s_imp[q], s_ref[q], s[q])


def test_the_check_steps_the_element_alone_and_puts_the_workspace_back():
    """
    _doubled called by hand on the spin-up at 12.7 ms, after the whole step's two stages.

    Its half steps of the roller alone are within 1 rad/s of RK4 at 1e-8 s (0.72), where the
    whole step is 2.34 off; the ratio it returns is their difference from the whole step
    over the tolerance; the blocks, factors and D of the workspace are as they were, to the
    bit.
    """
    params, speed, load, w0, W0, _ = _run_up_from_rest_at_c0('harris1966')
    n_b = params.N_b
    t0, h = 12.7e-3, 1e-4
    twin = Twin(params, IMPLICIT, omega_i=w0, W=W0)
    twin.advance(t0, speed, load, record=False)
    s = twin.state.copy()
    p = twin._p
    m = s.shape[0]
    law = K.law_of(p)
    # the whole step's two stages, as the main loop takes them (no re-take: none is needed)
    ws = IM.Workspace(n_b)
    A, B, C, E_ = IM.jac_blocks(ws.jac, n_b)
    flags = np.zeros(n_b, dtype=np.bool_)
    f0, Jw, k1, k2, f1 = (np.empty(m) for _ in range(5))
    hub0 = np.empty(3 * n_b)
    kh = np.empty(6)
    w_0, w_1 = float(speed.at(t0)), float(speed.at(t0 + h))
    W_0 = float(load.at(t0))
    gh = IM.GAMMA * h
    IM.take_jacobian(s, w_0, W_0, p, f0, hub0, ws.jac, ws.D, Jw, law, flags, IM.JAC_ALL, 0.0)
    ft = gh * Jw * (w_1 - w_0) / h
    f0 += ft
    IM.factor(p, gh, A, B, C, ws.D, ws.lu, ws.G, ws.S, ws.piv_s)
    IM.solve(p, gh, f0, k1, ws.lu, C, ws.G, ws.S, ws.piv_s, E_, kh)
    IM.stage_rates(s + h * k1, w_1, W_0, p, f1, np.empty((9, 1)), K.new_rates(n_b), law, False)
    f1 -= 2.0 * k1 + ft
    IM.solve(p, gh, f1, k2, ws.lu, C, ws.G, ws.S, ws.piv_s, E_, kh)
    err, at = IM.error_ratio(s, k1, k2, h, n_b, K.HEAD + K.B_EI * n_b)
    chk = np.zeros(n_b, dtype=np.bool_)
    assert err > 1.0 and IM.over_tolerance(s, k1, k2, h, n_b, flags, chk) == 1
    j = int(np.flatnonzero(chk)[0])
    assert at == K.HEAD + K.B_WR * n_b + j  # refused on that roller's spin
    kept = [a.copy() for a in (ws.jac, ws.lu, ws.G, ws.D, ws.S, Jw)]
    z = np.empty(m)
    knots = (speed.times, speed.values, load.times, load.values)
    ratio = IM.doubled(s, k1, k2, h, t0, *knots, p, chk, ws.jac, ws.D, ws.lu, ws.G,
                       np.empty(m), np.empty(3 * n_b), Jw, law, z, np.empty(m), np.empty(m),
                       np.empty(m), np.empty(m))
    for before, now in zip(kept, (ws.jac, ws.lu, ws.G, ws.D, ws.S, Jw)):
        np.testing.assert_array_equal(before, now)
    ref = Twin(params, TwinConfig(dt=1e-8), omega_i=w0, W=W0)
    ref.state[:] = s
    ref.advance(h, speed.shifted(t0), load.shifted(t0), record=False)
    q = K.HEAD + K.B_WR * n_b + j
    whole = s + h * (1.5 * k1 + 0.5 * k2)
    assert abs(whole[q] - ref.state[q]) > 2.0  # the whole step's error
    assert abs(z[q] - ref.state[q]) < 1.0, (z[q], ref.state[q])  # the half steps'
    spin = np.max(np.abs(s[K.HEAD + K.B_WR * n_b:K.HEAD + (K.B_WR + 1) * n_b]))
    tol = 1.0 + 0.05 * max(abs(s[q]), IM.SPIN_FLOOR * spin)
    assert ratio >= abs(whole[q] - z[q]) / tol * (1 - 1e-12)
    assert ratio <= 1.0


def test_only_a_few_elements_beyond_tolerance_are_checked():
    """
    _over: the elements beyond tolerance alone, not the hub, not an element re-taken.

    The estimates and tolerances of _error: a spin 5 rad/s off at 20 rad/s is beyond
    (5 / (1 + 0.05 * 20) = 2.5), a cage speed 2 rad/s off beyond (2 / (1 + 0.05 * 10)).
    """
    n_b = 36
    h = 1e-4
    m = K.state_size(n_b)
    o_w = K.HEAD + K.B_WR * n_b
    s = np.zeros(m)
    s[o_w:o_w + n_b] = 20.0
    s[K.IWC] = 10.0
    k1 = np.zeros(m)
    k1[o_w + 3] = 5.0 / h
    k1[o_w + 7] = 5.0 / h
    flags = np.zeros(n_b, dtype=np.bool_)
    chk = np.ones(n_b, dtype=np.bool_)
    assert IM.over_tolerance(s, k1, k1, h, n_b, flags, chk) == 2
    assert list(np.flatnonzero(chk)) == [3, 7]
    flags[7] = True  # its blocks re-taken in this step
    assert IM.over_tolerance(s, k1, k1, h, n_b, flags, chk) == -1
    flags[7] = False
    k1[K.IWC] = 2.0 / h
    assert IM.error_ratio(s, k1, k1, h, n_b, K.HEAD + K.B_EI * n_b)[0] > 1.0
    assert IM.over_tolerance(s, k1, k1, h, n_b, flags, chk) == -1
    k1[:] = 0.0
    assert IM.over_tolerance(s, k1, k1, h, n_b, flags, chk) == 0


def test_a_reset_twin_runs_as_a_fresh_one():
    """
    A twin reset after a run at C0 (re-takes, looking ahead) gives a fresh twin's run to the bit.

    The workspace keeps nothing that changes the steps across a reset (W_HOT included).
    """
    env = preset('harris1966').limits
    w = env.speed_limit
    speed, load = Profile.constant(w), Profile.constant(env.C0)
    used = Twin(preset('harris1966'), IMPLICIT, omega_i=w, W=env.C0)
    used.advance(0.005, speed, load, record=False)
    assert used.workspace.iws[IM.W_HOT] > 0  # it was looking ahead when reset
    used.reset(omega_i=w, W=env.C0)
    fresh = Twin(preset('harris1966'), IMPLICIT, omega_i=w, W=env.C0)
    a = used.advance(0.005, speed, load)
    b = fresh.advance(0.005, speed, load)
    np.testing.assert_array_equal(used.state, fresh.state)
    np.testing.assert_array_equal(a.omega_c, b.omega_c)


def test_light_load_looks_ahead_for_nothing():
    """
    Harris 1966 at 100 N and 2750 rpm: closing contacts never spoil a step there.

    No step is refused, so none looks ahead for closing contacts (``W_CHECKS``), and no
    block is re-taken that a step did not need.
    """
    w = 2750 * RPM
    twin = Twin(preset('harris1966'), IMPLICIT, omega_i=w, W=100.0)
    p = twin._p
    n_b = int(p[K.P_NB])
    near = 0.0
    for i in range(10):  # elements near closing there are (the look-ahead would run)
        twin.advance(1e-3 * (i + 1), Profile.constant(w), Profile.constant(100.0),
                     record=False)
        ws = IM.Workspace(n_b)
        s = twin.state.copy()
        near += IM.take_jacobian(s, w, 100.0, p, np.empty(s.shape[0]), np.empty(3 * n_b), ws.jac,
                                 ws.D, ws.vec[7], K.law_of(p), np.zeros(n_b, dtype=bool),
                                 IM.JAC_ALL, IM.NEAR * IMPLICIT.implicit_step)[1]
    assert near > 0
    iws = twin.workspace.iws
    assert iws[IM.W_JACS] >= 100  # the span ran (a Jacobian per step)
    assert iws[IM.W_RETAKES] == 0 and iws[IM.W_CHECKS] == 0 and iws[IM.W_SPLITS] == 0


def _run_up_from_rest_at_c0(bearing):
    """Return the envelope's run-up from rest under C0 (its largest acceleration)."""
    params = preset(bearing)
    point = [p for p in E.grid(bearing, full=True)
             if p.kind == 'runup' and p.W == params.limits.C0][0]
    speed, load, w0, W0 = E.inputs(point, params)
    return params, speed, load, w0, W0, point.span


@pytest.mark.parametrize('bearing', ['6304', 'harris1966'])
def test_chunking_invariance_and_refused_steps(bearing):
    """
    One call and 41 uneven calls give the same state to the bit, refused steps included.

    The run-up from rest under C0 at the envelope's largest acceleration: elements enter
    the load zone, so the span holds steps taken again with re-taken blocks and steps
    checked by step doubling of a few elements; on Harris 1966 also checks that refuse,
    and refused steps taken as shorter ones.
    """
    params, speed, load, w0, W0, span = _run_up_from_rest_at_c0(bearing)
    one = Twin(params, IMPLICIT, omega_i=w0, W=W0)
    out_one = one.advance(span, speed, load)
    many = Twin(params, IMPLICIT, omega_i=w0, W=W0)
    parts = []
    for t in np.cumsum(np.r_[np.full(40, span / 47), span - 40 * span / 47]):
        parts.append(many.advance(float(t), speed, load))
    assert many.k == one.k
    assert np.array_equal(many.state, one.state)
    iws = one.workspace.iws
    assert iws[IM.W_RETAKES] > 0  # the case exercises re-taken blocks
    assert iws[IM.W_AHEAD] > 0  # also those seen ahead
    assert iws[IM.W_KEPT] > 0  # and steps kept whole by the check of a few elements
    if bearing == 'harris1966':
        assert iws[IM.W_DOUBLED] > iws[IM.W_KEPT]  # checks that refuse
        assert iws[IM.W_SPLITS] > 0  # and refused steps taken as shorter ones
    np.testing.assert_array_equal(many.workspace.iws, one.workspace.iws)
    joined = type(out_one).concat(parts)
    np.testing.assert_array_equal(joined.omega_c, out_one.omega_c)
    np.testing.assert_array_equal(joined.E_i, out_one.E_i)
    np.testing.assert_array_equal(joined.S_r, out_one.S_r)


@pytest.mark.parametrize('t_knot', [2.00003e-3, 6.00002e-3])
def test_a_split_step_takes_its_inputs_at_its_own_times(t_knot):
    """
    A refused step taken again as shorter ones evaluates the inputs at the shorter steps' times.

    Harris 1966 at C0 and half its limiting speed, the shaft speed falling to 0.3 of it in
    10 us from ``t_knot``, a knot inside a step of 1e-4 s that the cliff makes refuse. The
    inner race's sliding energy after 0.01 s: 39.8 J (implicit), 42.5 J (RK4). Taken again
    from knot cursors already at the end of the refused step, the shorter steps before the
    cliff ran at its bottom (an input extrapolated from the later segment, there 0.3 of the
    speed): 61.3 J.
    """
    params = preset('harris1966')
    env = params.limits
    w0 = 0.5 * env.speed_limit
    speed = Profile(np.array([0.0, t_knot, t_knot + 1e-5, 1.0]),
                    np.array([w0, w0, 0.3 * w0, 0.3 * w0]))
    load = Profile.constant(env.C0)
    energy = {}
    for name, config in (('implicit', IMPLICIT), ('rk4', TwinConfig())):
        twin = Twin(params, config, omega_i=w0, W=env.C0)
        energy[name] = float(twin.advance(0.01, speed, load).E_i[-1].sum())
        if name == 'implicit':
            assert twin.workspace.iws[IM.W_SPLITS] > 0  # refused steps taken as shorter ones
    assert abs(energy['implicit'] / energy['rk4'] - 1.0) < 0.1, energy


def test_static_equilibrium_start_stays_at_rest():
    params = preset('harris1966')
    twin = Twin(params, IMPLICIT, omega_i=0.0, W=1e4)
    start = twin.state.copy()
    out = twin.advance(0.02, Profile.constant(0.0), Profile.constant(1e4))
    assert np.max(np.abs(out.omega_c)) < 1e-6
    assert np.max(np.abs(twin.state[K.IX] - start[K.IX])) < 1e-3 * abs(start[K.IX])


def test_sliding_energy_is_the_integral_of_the_friction_power():
    speed = Profile.ramp(0.0, 5000 * RPM, 1.0)
    out = simulate(preset('6304'), speed, Profile.constant(1.0), 0.1,
                   TwinConfig(integrator='implicit', output_rate=10000.0))
    power = np.sum(out.power, axis=1)
    integral = np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(out.t))
    assert out.energy_total[-1] > 0.0
    assert integral == pytest.approx(out.energy_total[-1], rel=0.02)


def test_replay_of_a_recording_with_the_implicit_integrator_is_exact():
    """The integrator is recorded with the parameters, and the same events give equal bits."""
    values = dict(default_parameters(), node_name='/bench/twin_node', integrator='implicit')
    events = [{'kind': 'load', 't': 100.0, 'value': 2000.0}]
    for k in range(81):
        t = 100.0 + k * 0.005
        events.append({'kind': 'speed', 't': t, 'value': 400.0 * min(1.0, k / 40)})
        if k % 2 == 0:
            events.append({'kind': 'chunk', 't': t + 0.0013 * (k % 3)})
    events = json.loads(json.dumps(events))
    live = runner_from_parameters(values)
    assert live.twin.config.implicit
    first = [r for r in (live.apply(e) for e in events) if r is not None]
    metadata = json.loads(json.dumps(recording_metadata(values, live.params)))
    again = runner_from_metadata(metadata)
    assert again.twin.config.integrator == 'implicit'
    second = [r for r in (again.apply(e) for e in events) if r is not None]
    assert len(first) == len(second) > 30
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a.outputs.omega_c, b.outputs.omega_c)
        np.testing.assert_array_equal(a.outputs.S_r, b.outputs.S_r)
        np.testing.assert_array_equal(a.outputs.energy_total, b.outputs.energy_total)
    assert first[-1].outputs.omega_c[-1] > 100.0
