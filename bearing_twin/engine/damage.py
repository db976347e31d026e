"""
The minimum load and smearing risk statuses of the twin, from one output row.

**Minimum load.** Below a minimum radial load the elements are not driven hard enough to
roll, and skid. Deep groove ball bearings: SKF's rule (SKF rolling bearings catalogue,
"Minimum load"), Frm = kr (nu n / 1000)^(2/3) (dm / 100)^2 kN with kr the series factor
(0.025 for series 63), nu the operating viscosity (mm^2/s), n the speed (rpm) and dm the
mean diameter (mm, here the pitch diameter 2 R_m). Cylindrical roller bearings: SKF's rule
there, kr (6 + 4 n / nr) (dm / 100)^2 kN, needs the series factor and the bearing's reference
speed nr, which the model does not have; the twin uses the rule of thumb 0.02 C instead, with
the static rating C0 for the dynamic rating C (the model has no C; for cylindrical roller
bearings the two are of the same size), and says so.

**Smearing risk.** No generally valid smearing limit exists (Stuhler and Nagler, Tribologie
und Schmierungstechnik 67(1), 2020): the critical frictional power intensity (Matveevsky,
Wear 155, 1992) is a property of the material and lubricant pair. The status is OFF (OK,
"off") until a threshold is given; then it is WARN or ERROR while the peak frictional power
intensity q of the row, or the largest frictional energy per contact area since the reset,
reaches its threshold. docs/node.md says how to set one from a calibration run.

No rclpy here.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from .alarms import ERROR, OK, WARN
from ..model import RPM
from ..model.damage import CONTACTS, peak_row, zone, ZONES

SKF_KR_63 = 0.025
"""SKF minimum load factor kr for deep groove ball bearings of series 63."""
ROLLER_C_SHARE = 0.02
"""Rule of thumb for roller bearings: the minimum radial load is 0.02 C."""


def minimum_load_N(is_ball: bool, pitch_radius: float, C0: float, omega_i: float,
                   nu_mm2_s: float, kr: float = SKF_KR_63) -> float:
    """Return the minimum radial load Frm, N, of :func:`minimum_load` (without its words)."""
    if is_ball:
        n_rpm = abs(omega_i) / RPM
        dm_mm = 2e3 * pitch_radius
        return 1e3 * kr * (nu_mm2_s * n_rpm / 1000.0) ** (2.0 / 3.0) * (dm_mm / 100.0) ** 2
    return ROLLER_C_SHARE * C0


def minimum_load(is_ball: bool, pitch_radius: float, C0: float, omega_i: float,
                 nu_mm2_s: float, kr: float = SKF_KR_63) -> tuple[float, str]:
    """
    Return (Frm in N, the rule in words) at shaft speed omega_i (rad/s).

    ``pitch_radius`` R_m (m), ``C0`` the static rating (N), ``nu_mm2_s`` the operating
    viscosity (mm^2/s), ``kr`` SKF's factor of the series (balls).
    """
    frm = minimum_load_N(is_ball, pitch_radius, C0, omega_i, nu_mm2_s, kr)
    if is_ball:
        rule = (f'SKF deep groove ball bearings: Frm = kr (nu n/1000)^(2/3) (dm/100)^2 kN, '
                f'kr {kr:g}, nu {nu_mm2_s:g} mm^2/s, n {abs(omega_i) / RPM:.5g} rpm, '
                f'dm {2e3 * pitch_radius:.4g} mm')
        return frm, rule
    rule = (f'roller bearings, rule of thumb Frm = {ROLLER_C_SHARE:g} C with C0 = {C0:.5g} N '
            "for C (the model has no dynamic rating C; SKF's rule for cylindrical roller "
            'bearings needs the reference speed and the series factor)')
    return frm, rule


@dataclasses.dataclass(frozen=True)
class DamageState:
    """
    The damage figures of one output row (a snapshot).

    Fields: min_load_N (Frm, N), min_load_rule (words), load_N (W, N), below_min_load;
    q_peak_W_m2 (the row's highest peak frictional power intensity, W/m^2), q_contact
    ('inner' or 'outer'), q_element (1..N_b), q_zone (model/damage.py ZONES), q_theta_rad;
    p0_max_Pa (the highest peak pressure, Pa); energy_density_J_m2 (the largest frictional
    energy per contact area since the reset, J/m^2), e_contact, e_element.
    """

    min_load_N: float
    min_load_rule: str
    load_N: float
    below_min_load: bool
    q_peak_W_m2: float
    q_contact: str
    q_element: int
    q_zone: str
    q_theta_rad: float
    p0_max_Pa: float
    energy_density_J_m2: float
    e_contact: str
    e_element: int


def damage_state(row: Any, params: Any, settings: Any) -> DamageState:
    """
    Return the :class:`DamageState` of an Outputs row (its first sample).

    ``params``: the bearing (BearingParams); ``settings``: the runner's (RunnerSettings: the
    viscosity, kr and the envelope's C0).
    """
    omega_i = float(row.omega_i[0])
    load = float(row.W[0])
    frm, rule = minimum_load(params.is_ball, params.R_m, settings.envelope_load, omega_i,
                             settings.min_load_viscosity, settings.min_load_kr)
    q, c, j = peak_row(row, 0)
    theta = float(row.theta[0, j])
    e = np.stack([row.e_i[0], row.e_o[0]])
    ec, ej = np.unravel_index(int(np.argmax(e)), e.shape)
    p0 = float(max(np.max(row.p0_i[0]), np.max(row.p0_o[0])))
    return DamageState(
        min_load_N=frm, min_load_rule=rule, load_N=load, below_min_load=load < frm,
        q_peak_W_m2=q, q_contact=CONTACTS[c], q_element=j + 1,
        q_zone=ZONES[int(zone(theta, float(row.omega_c[0])))], q_theta_rad=theta,
        p0_max_Pa=p0, energy_density_J_m2=float(e[ec, ej]), e_contact=CONTACTS[int(ec)],
        e_element=int(ej) + 1)


def min_load_task(stat: Any, result: Any) -> None:
    """Fill the minimum load status: WARN while the radial load is below the maker's Frm."""
    d = result.damage
    if d.below_min_load:
        stat.summary(WARN, f'radial load {d.load_N:.4g} N below the minimum load '
                     f'{d.min_load_N:.4g} N: the elements may skid ({d.min_load_rule})')
    else:
        stat.summary(OK, f'radial load {d.load_N:.4g} N at or above the minimum load '
                     f'{d.min_load_N:.4g} N ({d.min_load_rule})')
    s = result.settings
    stat.add('radial_load_N', d.load_N)
    stat.add('minimum_load_N', d.min_load_N)
    stat.add('viscosity_mm2_s', s.min_load_viscosity)
    stat.add('kr', s.min_load_kr)
    stat.add('rule', d.min_load_rule)


def smearing_level(q: float, e: float, s: Any) -> tuple[int, str]:
    """Return (level, what reached its threshold) for peak q (W/m^2) and energy e (J/m^2)."""
    checks = ((ERROR, q, s.smearing_q_error, 'peak q', 'W/m^2'),
              (ERROR, e, s.smearing_energy_error, 'energy density', 'J/m^2'),
              (WARN, q, s.smearing_q_warn, 'peak q', 'W/m^2'),
              (WARN, e, s.smearing_energy_warn, 'energy density', 'J/m^2'))
    for level, value, limit, name, unit in checks:
        if limit > 0.0 and value >= limit:
            return level, f'{name} {value:.4g} {unit} >= {limit:.4g} {unit}'
    return OK, ''


def smearing_configured(s: Any) -> bool:
    """Say whether any smearing threshold is set (> 0)."""
    return any(v > 0.0 for v in (s.smearing_q_warn, s.smearing_q_error,
                                 s.smearing_energy_warn, s.smearing_energy_error))


def smearing_task(stat: Any, result: Any) -> None:
    """Fill the smearing risk status: OFF without a threshold, else OK, WARN or ERROR."""
    d = result.damage
    s = result.settings
    where = (f'peak q {d.q_peak_W_m2:.4g} W/m^2 at the {d.q_contact} race of element '
             f'{d.q_element} ({d.q_zone}), energy density {d.energy_density_J_m2:.4g} J/m^2 '
             f'({d.e_contact} race of element {d.e_element})')
    if not smearing_configured(s):
        stat.summary(OK, f'off: no threshold set (no general smearing limit exists; set '
                     f'smearing.q_warn_W_m2 from a calibration run); {where}')
    else:
        level, why = smearing_level(d.q_peak_W_m2, d.energy_density_J_m2, s)
        if level == OK:
            stat.summary(OK, f'no smearing risk: {where}')
        else:
            stat.summary(level, f'smearing risk: {why}; {where}')
    stat.add('smearing_check', 'on' if smearing_configured(s) else 'off')
    stat.add('q_peak_W_m2', d.q_peak_W_m2)
    stat.add('q_peak_contact', d.q_contact)
    stat.add('q_peak_element', d.q_element)
    stat.add('q_peak_zone', d.q_zone)
    stat.add('q_peak_orbit_angle_deg', math.degrees(d.q_theta_rad))
    stat.add('p0_max_Pa', d.p0_max_Pa)
    stat.add('energy_density_J_m2', d.energy_density_J_m2)
    stat.add('energy_density_contact', d.e_contact)
    stat.add('energy_density_element', d.e_element)
    stat.add('q_warn_W_m2', s.smearing_q_warn)
    stat.add('q_error_W_m2', s.smearing_q_error)
    stat.add('energy_warn_J_m2', s.smearing_energy_warn)
    stat.add('energy_error_J_m2', s.smearing_energy_error)
