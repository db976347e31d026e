"""
Model agreement: the measured cage speed against the twin's, live and offline.

A rig that studies skid measures the cage speed (an optical or magnetic pickup on the cage).
The runner hands every accepted measurement to a :class:`CageAgreement`, which keeps a short
history of the twin's cage speed (one point per chunk) and, once the twin has passed the
time of a measurement, compares the two *at that time* (the twin is interpolated linearly
between chunks), so that neither the pickup's window nor the chunk period shows up as a
residual:

- ``cage_speed_residual`` = measured - twin cage speed, rad/s;
- ``cage_slip_residual`` = measured - twin cage slip ratio (Eq. 27), percentage points:
  ``(omega_twin - omega_measured) / omega_cr * 100``; NaN below the twin's
  ``slip_min_speed`` of shaft speed. Positive: the bearing skids more than its twin.

Two alarms follow the slip residual, with the hold time, hysteresis and arming speed of the
skid alarm (:class:`~bearing_twin.engine.alarms.SkidAlarm`, the same state machine):

- *model agreement* from ``|cage_slip_residual|``: OK, WARN at ``agreement.warn_pct``,
  ERROR at ``agreement.error_pct``. It says how far the model is from the bearing.
- *excess skid* from the positive part of ``cage_slip_residual``: WARN at
  ``agreement.excess_skid_pct`` (ERROR at ``agreement.error_pct``). A bearing that skids more
  than its twin points at lubrication, damage or a wrong model; this alarm is its own.

Without a fresh measurement (none yet, or none accepted for ``input_timeout_s``) both have
no verdict: the agreement status is STALE and the alarms start again from OK when
measurements come back. Everything depends only on the events, never on the wall clock.
No rclpy here.
"""

from __future__ import annotations

import collections
import dataclasses
import math

from .alarms import AlarmSettings, ERROR, OK, SkidAlarm, STALE

CAGE_SPEED_TOLERANCE = 1.0
"""A measured cage speed more than this (rad/s) above |shaft speed| is rejected: a cage
cannot turn faster than the shaft that drives it (the margin covers pickup noise at rest)."""

HISTORY = 512
"""Chunks of twin history kept for the comparison at the measurement times."""


@dataclasses.dataclass(frozen=True)
class AgreementState:
    """
    The comparison after one chunk.

    Fields:
        configured: a cage speed measurement is an input of this runner.
        level: agreement level: OK, WARN, ERROR, or STALE (no verdict).
        excess_level: excess skid alarm level (OK, WARN, ERROR).
        excess_changed: the excess skid Bool changed (or is published for the first time).
        no_verdict: why there is no verdict ('' if there is one).
        measured: last compared measured cage speed, rad/s (NaN if none).
        twin: twin cage speed at that time, rad/s.
        measured_t: its time, s (node clock; NaN if none).
        residual: measured - twin cage speed, rad/s (NaN if none).
        slip_residual: measured - twin cage slip ratio, percentage points (NaN if undefined).
        rms_residual: RMS of the residuals compared so far, rad/s.
        compared: measurements compared so far.
        accepted: accepted cage speed samples.
        rejected: rejected cage speed samples.
        age_s: time since the last accepted measurement, s (inf if none).

    """

    configured: bool
    level: int
    excess_level: int
    excess_changed: bool
    no_verdict: str
    measured: float
    twin: float
    measured_t: float
    residual: float
    slip_residual: float
    rms_residual: float
    compared: int
    accepted: int
    rejected: int
    age_s: float

    @property
    def excess_skid(self) -> bool:
        """Tell whether the excess skid alarm is raised (WARN or ERROR)."""
        return self.excess_level >= 1


def agreement_alarm_settings(warn_pct: float, error_pct: float, hysteresis_pct: float,
                             hold_s: float, min_speed: float) -> AlarmSettings:
    """Return the settings of the agreement alarm (``|slip residual|``, percentage points)."""
    return AlarmSettings(warn_pct=warn_pct, error_pct=error_pct, hysteresis_pct=hysteresis_pct,
                         hold_s=hold_s, min_speed=min_speed)


def excess_alarm_settings(excess_pct: float, error_pct: float, hysteresis_pct: float,
                          hold_s: float, min_speed: float) -> AlarmSettings:
    """Return the settings of the excess skid alarm (positive slip residual, percentage points)."""
    return AlarmSettings(warn_pct=excess_pct, error_pct=max(error_pct, excess_pct),
                         hysteresis_pct=min(hysteresis_pct, 0.5 * excess_pct),
                         hold_s=hold_s, min_speed=min_speed)


class CageAgreement:
    """Residuals of the measured cage speed and the two alarms on them (module docstring)."""

    def __init__(self, agreement: AlarmSettings, excess: AlarmSettings,
                 configured: bool = True) -> None:
        self.configured = configured
        self.alarm = SkidAlarm(agreement)
        self.excess = SkidAlarm(excess)
        self._history: collections.deque = collections.deque(maxlen=HISTORY)
        self._pending: collections.deque = collections.deque()
        self._last_excess: bool | None = None
        self._stale = True
        self.compared = 0
        self._sum_sq = 0.0
        self.last = (math.nan, math.nan, math.nan, math.nan, math.nan)
        """(t, measured, twin, residual, slip residual) of the last comparison."""

    def configure(self, agreement: AlarmSettings, excess: AlarmSettings) -> None:
        """Change the thresholds; the levels are re-evaluated at the next chunk."""
        self.alarm.configure(agreement)
        self.excess.configure(excess)

    def reset(self, t: float) -> None:
        """Forget the twin's history and the pending measurements (twin reset at t, s)."""
        self._history.clear()
        self._pending.clear()
        self.alarm.reset(t)
        self.excess.reset(t)

    def measured(self, t: float, value: float) -> None:
        """Take one accepted measurement (t: model time, s; value: rad/s)."""
        self._pending.append((float(t), float(value)))

    def _twin_at(self, t: float) -> tuple[float, float, float]:
        """(cage speed, kinematic cage speed, shaft speed) of the twin at t, interpolated."""
        hist = self._history
        if t <= hist[0][0]:
            return hist[0][1:]
        for k in range(len(hist) - 1, 0, -1):
            t0 = hist[k - 1][0]
            if t0 <= t:
                a, b = hist[k - 1], hist[k]
                span = b[0] - a[0]
                w = (t - a[0]) / span if span > 0.0 else 1.0
                return tuple(a[i] + w * (b[i] - a[i]) for i in (1, 2, 3))
        return hist[0][1:]

    def update(self, t: float, omega_c: float, omega_cr: float, omega_i: float,
               slip_min_speed: float, fresh: bool, blocked: str, accepted: int,
               rejected: int, age_s: float) -> AgreementState:
        """
        Advance to model time t after a chunk; compare every measurement the twin has passed.

        Inputs: the twin's cage, kinematic cage and shaft speeds at t (rad/s), the speed
        below which slip ratios are undefined (rad/s), whether a measurement was accepted
        within the input timeout, why the twin itself has no verdict ('' if it has one),
        the sample counts and the age of the last measurement, s.
        """
        self._history.append((float(t), float(omega_c), float(omega_cr), float(omega_i)))
        while self._pending and self._pending[0][0] <= t + 1e-12:
            t_m, value = self._pending.popleft()
            twin, kin, shaft = self._twin_at(t_m)
            residual = value - twin
            if abs(shaft) >= slip_min_speed and abs(kin) > 0.0:
                slip = (twin - value) / kin * 100.0
            else:
                slip = math.nan
            self.compared += 1
            self._sum_sq += residual * residual
            self.last = (t_m, value, twin, residual, slip)
        no_verdict = ''
        if not self.configured:
            no_verdict = 'no cage speed measurement configured (cage_source none)'
        elif blocked:
            no_verdict = blocked
        elif not fresh:
            no_verdict = ('cage speed measurement stale' if accepted
                          else 'no cage speed measurement received')
        elif self.compared == 0:
            no_verdict = 'no cage speed measurement compared yet'
        if no_verdict:
            if not self._stale:
                self.alarm.reset(t)
                self.excess.reset(t)
            self._stale = True
            level = STALE
        else:
            self._stale = False
            slip = self.last[4]
            self.alarm.update(t, omega_i, abs(slip) if math.isfinite(slip) else math.nan)
            self.excess.update(t, omega_i, max(slip, 0.0) if math.isfinite(slip) else math.nan)
            level = self.alarm.level
        excess_level = self.excess.level if not no_verdict else OK
        raised = excess_level >= 1
        changed = self._last_excess is None or self._last_excess != raised
        self._last_excess = raised
        rms = math.sqrt(self._sum_sq / self.compared) if self.compared else math.nan
        t_m, value, twin, residual, slip = self.last
        return AgreementState(
            configured=self.configured, level=level, excess_level=excess_level,
            excess_changed=changed, no_verdict=no_verdict, measured=value, twin=twin,
            measured_t=t_m, residual=residual, slip_residual=slip, rms_residual=rms,
            compared=self.compared, accepted=accepted, rejected=rejected, age_s=age_s)


__all__ = ['AgreementState', 'CAGE_SPEED_TOLERANCE', 'CageAgreement', 'ERROR', 'OK', 'STALE',
           'agreement_alarm_settings', 'excess_alarm_settings']
