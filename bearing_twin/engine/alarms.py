"""
Skid alarm of one bearing: slip thresholds with hold time, hysteresis and an arming speed.

The alarm watches the cage slip ratio S_c (Eq. 27, percent) and, optionally, the largest
element slip ratio S_r (Eq. 26). Its level follows the usual diagnostics levels:

- OK (0): slip below the warning threshold, or the alarm is not armed;
- WARN (1): slip at or above ``warn_pct``;
- ERROR (2): slip at or above ``error_pct``.

A level is raised only after the slip has stayed above its threshold for ``hold_s`` seconds,
and lowered only after the slip has stayed below the threshold minus ``hysteresis_pct`` for
``hold_s`` seconds, so a slip signal hovering about a threshold does not make the alarm
flicker. The alarm is armed only while the shaft turns at ``min_speed`` or faster (disarmed
again below 95 % of it): at low speed the slip ratio is ill-defined and a standing shaft
is no skid.

Everything depends only on the model time passed to :meth:`SkidAlarm.update`, never on wall
time, so an offline replay reproduces the live alarm exactly.
"""

from __future__ import annotations

import dataclasses
import math

OK = 0
WARN = 1
ERROR = 2
STALE = 3
"""No verdict: the model failed or was reset, or an input is stale (diagnostic_msgs STALE)."""
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}

DISARM_FRACTION = 0.95
"""The alarm disarms below this fraction of ``min_speed`` (hysteresis of the arming)."""


@dataclasses.dataclass(frozen=True)
class AlarmSettings:
    """
    Thresholds of the skid alarm.

    Fields:
        warn_pct: slip ratio that raises WARN, %.
        error_pct: slip ratio that raises ERROR, % (>= warn_pct).
        hysteresis_pct: a level clears only below its threshold minus this, %.
        hold_s: a level change must be called for this long before it happens, s.
        min_speed: the alarm is armed only at |shaft speed| >= this, rad/s.
        include_element_slip: also watch the largest |element slip ratio|.

    """

    warn_pct: float = 10.0
    error_pct: float = 30.0
    hysteresis_pct: float = 2.0
    hold_s: float = 0.2
    min_speed: float = 50.0
    include_element_slip: bool = False

    def __post_init__(self) -> None:
        reason = self.check()
        if reason:
            raise ValueError(reason)

    def check(self) -> str | None:
        """Return None if the settings are consistent, else the reason they are not."""
        for name in ('warn_pct', 'error_pct', 'hysteresis_pct', 'hold_s', 'min_speed'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                return f'alarm.{name} must be a finite number, got {value!r}'
            if value < 0.0:
                return f'alarm.{name} must be >= 0, got {value}'
        if not self.warn_pct > 0.0:
            return f'alarm.warn_pct must be > 0 %, got {self.warn_pct}'
        if self.error_pct < self.warn_pct:
            return (f'alarm.error_pct ({self.error_pct} %) must be >= alarm.warn_pct '
                    f'({self.warn_pct} %)')
        if self.hysteresis_pct >= self.warn_pct:
            return (f'alarm.hysteresis_pct ({self.hysteresis_pct} %) must be below '
                    f'alarm.warn_pct ({self.warn_pct} %), or the warning could never clear')
        return None


@dataclasses.dataclass(frozen=True)
class AlarmState:
    """
    The alarm after one update.

    Fields:
        level: OK, WARN or ERROR.
        armed: the shaft turns fast enough for the alarm to be armed.
        slip_pct: the watched slip signal, % (NaN when not armed or not defined).
        source: what the signal is ('cage' or 'element N').
        since: model time of the last level change, s.
        changed: the level changed in this update.

    """

    level: int
    armed: bool
    slip_pct: float
    source: str
    since: float
    changed: bool

    @property
    def name(self) -> str:
        """Return the name of the level (OK, WARN, ERROR)."""
        return LEVEL_NAMES[self.level]

    @property
    def skid(self) -> bool:
        """Tell whether the skid alarm is raised (WARN or ERROR)."""
        return self.level >= WARN


class SkidAlarm:
    """Level state machine of the skid alarm (see the module docstring)."""

    def __init__(self, settings: AlarmSettings | None = None) -> None:
        self.settings = settings or AlarmSettings()
        self.reset()

    def reset(self, t: float = 0.0) -> None:
        """Return to OK and disarmed at model time t, s."""
        self.level = OK
        self.armed = False
        self.since = float(t)
        self._pending_dir = 0
        self._pending_since = float(t)
        self.state = AlarmState(OK, False, math.nan, 'cage', float(t), False)

    def configure(self, settings: AlarmSettings) -> None:
        """Change the thresholds; the level is re-evaluated at the next update."""
        self.settings = settings

    def _signal(self, cage_slip: float, element_slip) -> tuple[float, str]:
        slip = abs(cage_slip) if math.isfinite(cage_slip) else math.nan
        source = 'cage'
        if self.settings.include_element_slip and element_slip is not None:
            for j, value in enumerate(element_slip):
                value = abs(float(value))
                if math.isfinite(value) and not value <= slip:
                    slip = value
                    source = f'element {j + 1}'
        return slip, source

    def _called_for(self, slip: float) -> int:
        """Level the slip calls for, with hysteresis relative to the current level."""
        s = self.settings
        called = OK
        for level, threshold in ((WARN, s.warn_pct), (ERROR, s.error_pct)):
            if level <= self.level:
                threshold -= s.hysteresis_pct
            if slip >= threshold:
                called = level
        return called

    def update(self, t: float, shaft_speed: float, cage_slip: float,
               element_slip=None) -> AlarmState:
        """
        Advance the alarm to model time t.

        Inputs:
            t: model time, s (non-decreasing between resets).
            shaft_speed: inner race speed, rad/s.
            cage_slip: cage slip ratio S_c, % (NaN below the twin's slip speed).
            element_slip: element slip ratios S_r, % (optional).

        """
        s = self.settings
        speed = abs(shaft_speed) if math.isfinite(shaft_speed) else 0.0
        if self.armed:
            self.armed = speed >= DISARM_FRACTION * s.min_speed
        else:
            self.armed = speed >= s.min_speed
        slip, source = self._signal(cage_slip, element_slip)
        before = self.level
        if not self.armed:
            called = OK
            slip = math.nan
        elif not math.isfinite(slip):
            called = self.level
        else:
            called = self._called_for(slip)
        if not self.armed:
            self.level = OK  # a standing shaft is no skid: clear at once
            self._pending_dir = 0
        else:
            direction = (called > self.level) - (called < self.level)
            if direction != self._pending_dir:
                # a change is called for from now on (or no longer called for)
                self._pending_dir = direction
                self._pending_since = t
            if direction and t - self._pending_since >= s.hold_s - 1e-9:
                self.level = called
                self._pending_dir = 0
        changed = self.level != before
        if changed:
            self.since = float(t)
        self.state = AlarmState(self.level, self.armed, slip, source, self.since, changed)
        return self.state
