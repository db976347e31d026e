"""
Initial states: static equilibrium at rest, or steady rolling at a given shaft speed.

The paper starts its run-ups from rest but does not say in which state. Starting with every
contact unloaded drops the inner race and the elements onto each other and sets the contacts
ringing, so the twin starts from the static equilibrium of Eqs. 15, 16, 22 and 23 under the
load W and gravity, with all speeds zero (docs/model.md, "Initial state").
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import kernel as K
from .params import BearingParams, G


def _radial_solve(pr: BearingParams, x: float, y: float, cos_t: np.ndarray, sin_t: np.ndarray,
                  f_out: np.ndarray) -> np.ndarray:
    """
    Solve N_i(r) - N_o(r) + f_out = 0 for every element's r (bisection), m.

    g(r) = K_i [x cos + y sin - r]+^n - K_o [r]+^n + f_out falls monotonically in r.
    """
    push = x * cos_t + y * sin_t
    span = 0.05 * pr.R_r + abs(x) + abs(y)
    r = np.empty_like(cos_t)
    _bisect(float(pr.K_i), float(pr.K_o), float(pr.n), push, float(span),
            np.ascontiguousarray(f_out, dtype=float), r)
    return r


@nb.njit(cache=True)
def _bisect(K_i, K_o, n, push, span, f_out, r):
    """
    Bisect g_j(r) of :func:`_radial_solve` for all j in lock-step, into r.

    Every element halves its bracket until all brackets are below 1e-18 m (at most 200
    times), as a vectorised bisection would; compiled, as the static equilibrium calls it
    some 50 times (70 ms in numpy, about 1 ms compiled).
    """
    m = push.shape[0]
    lo = np.full(m, -span)
    hi = np.full(m, span)
    for _ in range(200):
        done = True
        for j in range(m):
            mid = 0.5 * (lo[j] + hi[j])
            inner = push[j] - mid
            outer = mid
            g = K_i * (inner if inner > 0.0 else 0.0) ** n \
                - K_o * (outer if outer > 0.0 else 0.0) ** n + f_out[j]
            if g > 0.0:
                lo[j] = mid
            else:
                hi[j] = mid
            done = done and hi[j] - lo[j] < 1e-18
        if done:
            break
    for j in range(m):
        r[j] = 0.5 * (lo[j] + hi[j])


def initial_state(pr: BearingParams, omega_i: float = 0.0, W: float = 0.0) -> np.ndarray:
    """
    State vector in equilibrium under load W (N) at shaft speed omega_i (rad/s).

    At omega_i = 0 this is the exact static equilibrium: the pockets hold each element's
    tangential weight, each element is in radial equilibrium between the races, and the inner
    race is in equilibrium under W (plus its weight if ``inner_race_weight``).

    At omega_i != 0 the elements roll without slip (V_i = V_o = 0, so omega_c =
    omega_i R_i / (R_i + R_o)) and the radial equilibrium includes the centrifugal force of
    Eq. 19; the twin settles from there within a few milliseconds.
    """
    n_b = pr.N_b
    s = np.zeros(K.state_size(n_b))
    theta0 = 2.0 * math.pi * np.arange(n_b) / n_b
    omega_c = omega_i * pr.R_i / (pr.R_i + pr.R_o)
    omega_r = omega_c * pr.R_o / pr.R_r
    G_r = pr.m_r * G
    F_c = pr.m_r * omega_c ** 2 * pr.R_m
    W_total = W + (pr.m_i * G if pr.inner_race_weight else 0.0)

    # Pocket deflections: N_c2 - N_c1 = G_r sin(theta) + c_rd psi_dot R_m (Eq. 16, no traction).
    eps = np.zeros(n_b)
    for _ in range(3):
        theta = theta0 + eps
        tangential = G_r * np.sin(theta) + pr.c_rd * omega_c * pr.R_m
        eps = -np.sign(tangential) * (np.abs(tangential) / pr.K_c) ** (1.0 / pr.n) / pr.R_m
    theta = theta0 + eps
    cos_t = np.cos(theta)
    sin_t = np.sin(theta)
    f_out = F_c + G_r * cos_t

    def residual(x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
        r = _radial_solve(pr, x, y, cos_t, sin_t, f_out)
        N_i = pr.K_i * np.clip(x * cos_t + y * sin_t - r, 0.0, None) ** pr.n
        return np.array([W_total - np.sum(N_i * cos_t), -np.sum(N_i * sin_t)]), r

    # Bracketed secant (Illinois) on x with y = 0: the residual falls monotonically in x.
    # Then Newton on (x, y) for the small asymmetry left by eps.
    lo, hi = -0.05 * pr.R_r, 0.05 * pr.R_r
    f_lo, f_hi = residual(lo, 0.0)[0][0], residual(hi, 0.0)[0][0]
    x = 0.5 * (lo + hi)
    side = 0
    for _ in range(200):
        x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        f_x = residual(x, 0.0)[0][0]
        if f_x == 0.0 or hi - lo < 1e-18:
            break
        if f_x > 0.0:
            lo, f_lo = x, f_x
            if side == -1:
                f_hi *= 0.5
            side = -1
        else:
            hi, f_hi = x, f_x
            if side == 1:
                f_lo *= 0.5
            side = 1
        if abs(f_x) < 1e-13 * max(W_total, pr.m_r * G):
            break
    y = 0.0
    res, r = residual(x, y)
    scale = max(W_total, G_r)
    for _ in range(20):
        if np.max(np.abs(res)) < 1e-12 * scale:
            break
        h = 1e-12
        jac = np.empty((2, 2))
        jac[:, 0] = (residual(x + h, y)[0] - res) / h
        jac[:, 1] = (residual(x, y + h)[0] - res) / h
        try:
            step = np.linalg.solve(jac, -res)
        except np.linalg.LinAlgError:
            break
        trial, r_trial = residual(x + step[0], y + step[1])
        if np.max(np.abs(trial)) >= np.max(np.abs(res)):
            break
        x, y, res, r = x + step[0], y + step[1], trial, r_trial

    s[K.IX] = x
    s[K.IY] = y
    s[K.IWC] = omega_c
    K.block(s, 'r', n_b)[:] = r
    K.block(s, 'eps', n_b)[:] = eps
    K.block(s, 'psid', n_b)[:] = omega_c
    K.block(s, 'omega_r', n_b)[:] = omega_r
    return s
