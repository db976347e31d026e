"""
Contact and traction laws of the skid model (Tu, Shao, Mechefske 2012, Eqs. 2-8, 13-14).

Each law is one compiled function of the local kinematics and the kernel constants ``c``
(:class:`~bearing_twin.model.kernel.Params`, fields named in :data:`~.kernel.P_NAMES`);
:func:`~bearing_twin.model.kernel._element` calls them once per element and contact. To change
a law, change its function here; a law with other parameters also names them in its
``*_PARAMETERS`` tuple (they join the kernel's parameter vector) and gets them from
:mod:`.params` (for traction: :meth:`~.params.Traction.kernel_parameters`).

Units are SI: m, m/s, N, N s/m; traction coefficients are dimensionless.
"""

from __future__ import annotations

from collections import namedtuple
import math

import numba as nb
import numpy as np

from . import fastmath as fm
from .fastmath import JIT

# ---- power law of the Hertz contacts ------------------------------------------------------
LAW_GENERAL = 0
"""Power law of any n: delta^((n-1)/2) = exp((n-1)/2 log delta)."""
LAW_BALL = 1
"""n = 3/2: delta^(1/4), two square roots."""
LAW_ROLLER = 2
"""n = 10/9: delta^(1/18) by :func:`~.fastmath.root18`."""

CONTACT_PARAMETERS = ('n', 'da')
"""Kernel constants of the contact power law: the exponent n and da = (n - 1)/2 - 1/18."""


@nb.njit(**JIT)
def power_law(n, ball):
    """Return the LAW_ code of the power delta^((n-1)/2) for exponent n (ball: n = 3/2)."""
    if ball:
        return LAW_BALL
    return LAW_ROLLER if abs(fm.root18_excess(n)) < 1e-12 else LAW_GENERAL


@nb.njit(inline='always', **JIT)
def hertz_q(delta, delta_dot, k, c_fac, n, law, da):
    """
    Return (force, q) of :func:`hertz` with its power law given (N, -).

    law and da come from :func:`power_law` and :func:`~.fastmath.root18_excess`;
    q = delta^((n-1)/2) in contact, 0 out of it.

    The linearised contact has stiffness n k q^2 (N/m) and damping c_fac q (N s/m):
    the step-size control of :func:`~.kernel._element` uses them.
    """
    # q = delta^((n-1)/2); then delta^n = delta q^2: one root (ball) or one power (roller).
    if law == LAW_BALL:
        q = math.sqrt(math.sqrt(delta))
    elif law == LAW_ROLLER:
        q = fm.root18(delta, da)
    else:
        q = fm.exp(0.5 * (n - 1.0) * fm.log(delta))
    f = (k * delta * q + c_fac * delta_dot) * q
    out = delta <= 0.0 or f < 0.0
    return (0.0 if out else f), (0.0 if out else q)


@nb.njit(inline='always', **JIT)
def hertz(delta, delta_dot, k, c_fac, n, ball):
    """
    Contact force K delta^n + c(delta) delta_dot, clipped at 0; zero out of contact, N.

    c(delta) = 2 zeta sqrt(n K delta^(n-1) m_eff) = c_fac delta^((n-1)/2): the damping of a
    linearised contact with damping ratio zeta, so it vanishes at first touch.
    Branch-free: computed for any delta, then zeroed out of contact (NaN passes through).
    """
    return hertz_q(delta, delta_dot, k, c_fac, n, power_law(n, ball),
                   fm.root18_excess(n))[0]


@nb.njit(inline='always', **JIT)
def hertz_derivatives(delta, delta_dot, q, k, c_fac, n):
    """
    Return (dF/d delta, dF/d delta_dot) of :func:`hertz_q`'s force, N/m and N s/m.

    q is hertz_q's (delta^((n-1)/2) in contact, 0 out of it or clipped): with
    F = k delta q^2 + c_fac delta_dot q and dq/d delta = (n-1)/2 q / delta,
    dF/d delta = n k q^2 + (n-1)/2 c_fac delta_dot q / delta and dF/d delta_dot = c_fac q;
    both 0 where the force is 0.
    """
    inside = q > 0.0
    ratio = q / delta if inside else 0.0
    return (n * k * q * q + 0.5 * (n - 1.0) * c_fac * delta_dot * ratio), c_fac * q


# ---- race traction (Eq. 8) ------------------------------------------------------------------
TRACTION_PARAMETERS = ('mu_A', 'mu_B', 'mu_C', 'mu_D')
"""Kernel constants of the race traction law: A, B (s/m), C (s/m), D of Gupta's form."""

TractionConstants = namedtuple('TractionConstants', TRACTION_PARAMETERS)
"""The traction law's constants alone (for :func:`traction_curve`)."""


@nb.njit(inline='always', **JIT)
def traction_derivative(v, c):
    """
    Return (mu(V), d mu / dV) of the race traction curve of Eq. 8; mu is -, the slope s/m.

    mu(V) = sign(V) [(A + B|V|) exp(-C|V|) + D] at slip velocity V (m/s); the slope is that
    of kappa(u) = (A + B u) exp(-C u) + D at u = |V|, d kappa / du = exp(-C u) (B - C (A + B u))
    (mu is odd, its slope even; the jump of mu at V = 0 is left out). ``c`` has the fields
    of TRACTION_PARAMETERS.
    """
    u = abs(v)
    e = fm.exp(-c.mu_C * u)
    kappa = (c.mu_A + c.mu_B * u) * e + c.mu_D
    slope = e * (c.mu_B - c.mu_C * (c.mu_A + c.mu_B * u))
    return (-kappa if v < 0.0 else kappa), slope


@nb.njit(inline='always', **JIT)
def traction_slope(v, c):
    """
    Return (mu(V), |d mu / dV|) of the race traction curve of Eq. 8; mu is -, the slope s/m.

    :func:`traction_derivative` with the slope's magnitude: the slope times the normal load
    sets the traction mode of the step-size control.
    """
    mu, slope = traction_derivative(v, c)
    return mu, abs(slope)


@nb.njit(**JIT)
def _traction_of(v, c):
    out = np.empty_like(v)
    for k in range(v.shape[0]):
        out[k] = traction_slope(v[k], c)[0]
    return out


def traction_curve(v, constants: TractionConstants):
    """Return mu(V) of Eq. 8 for slip velocities V (m/s, scalar or array), by the kernel's law."""
    arr = np.asarray(v, dtype=float)
    mu = _traction_of(np.ascontiguousarray(arr.ravel()), constants).reshape(arr.shape)
    return float(mu) if mu.ndim == 0 else mu


# ---- pocket friction (Eqs. 13-14) ---------------------------------------------------------
POCKET_PARAMETERS = ('mu_c', 'v_reg')
"""Kernel constants of the pocket friction: coefficient (-) and regularising speed (m/s)."""


@nb.njit(inline='always', **JIT)
def smooth_sign(v, v_reg):
    """sign(v), smoothed over |v| < v_reg (m/s) so that pocket friction has no jump at rest."""
    return v / math.sqrt(v * v + v_reg * v_reg)


@nb.njit(inline='always', **JIT)
def pocket_friction(N_c, v, c):
    """
    Return the friction force (N) of a pocket contact with normal load N_c (N), sliding v (m/s).

    F = mu_c N_c sign(v) (Eqs. 13-14), the sign smoothed by :func:`smooth_sign`.
    """
    return c.mu_c * N_c * smooth_sign(v, c.v_reg)


@nb.njit(inline='always', **JIT)
def pocket_friction_slope(N_c, v, c):
    """Return |dF/dv| (N s/m) of :func:`pocket_friction`: it enters the traction mode."""
    w2 = v * v + c.v_reg * c.v_reg
    return c.mu_c * N_c * c.v_reg * c.v_reg / (w2 * math.sqrt(w2))


@nb.njit(inline='always', **JIT)
def pocket_friction_derivatives(N_c, v, c):
    """
    Return (dF/d N_c, dF/dv) of :func:`pocket_friction`, - and N s/m.

    dF/d N_c = mu_c sign_s(v) (the smoothed sign); dF/dv is :func:`pocket_friction_slope`
    (without its magnitude: it is positive).
    """
    return c.mu_c * smooth_sign(v, c.v_reg), pocket_friction_slope(N_c, v, c)
