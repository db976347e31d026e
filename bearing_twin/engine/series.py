"""
The time series of one run of the twin and its key figures (no plotting, no bag reading).

A :class:`Run` holds the time series, in SI units and percent, at the chunk rate. It is
built from the results of an offline replay (:func:`run_from_results`) or from the recorded
outputs of a bag (:func:`bearing_twin.bag.series.run_from_bag`); :func:`summary` gives its
key figures, :mod:`bearing_twin.reporting.run_plots` plots it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from .alarms import ERROR, OK, STALE, WARN
from ..model import RPM


@dataclasses.dataclass
class Run:
    """
    Time series of one run (one row per published chunk).

    Fields:
        t: time, s (node clock; ``t0`` is subtracted in plots).
        omega_i: shaft speed, rad/s.
        W: radial load, N (NaN where unknown).
        omega_c: cage speed, rad/s.
        omega_cr: kinematic cage speed of Eq. 25, rad/s.
        S_c: cage slip ratio, % (NaN below the minimum shaft speed).
        omega_r: spin of each element, rad/s, shape (n, N_b).
        S_r: slip ratio of each element, %, shape (n, N_b).
        energy: sliding energy of the bearing since the last reset, J.
        power: friction power of the bearing, W.
        level_t: times of the alarm level samples, s.
        level: skid alarm level (0 OK, 1 WARN, 2 ERROR) from level_t on.
        bearing: bearing name.
        source: where the data come from.
        p0: peak Hertz pressure per contact and element, Pa, shape (n, 2 N_b): the inner
            race contacts, then the outer (NaN where not recorded).
        q: peak frictional power intensity, W/m^2, the same shape.
        theta: orbit angle of each element, rad, 0 at the load line, shape (n, N_b) (NaN
            where unknown: a recording holds no angles, a replay does).

    """

    t: np.ndarray
    omega_i: np.ndarray
    W: np.ndarray
    omega_c: np.ndarray
    omega_cr: np.ndarray
    S_c: np.ndarray
    omega_r: np.ndarray
    S_r: np.ndarray
    energy: np.ndarray
    power: np.ndarray
    level_t: np.ndarray
    level: np.ndarray
    bearing: str = ''
    source: str = ''
    p0: np.ndarray | None = None
    q: np.ndarray | None = None
    theta: np.ndarray | None = None

    @property
    def t0(self) -> float:
        """Start time, s."""
        return float(self.t[0]) if self.t.size else 0.0

    @property
    def rel_t(self) -> np.ndarray:
        """Time since the start, s."""
        return self.t - self.t0

    def alarm_periods(self, min_level: int = WARN, max_level: int = ERROR
                      ) -> list[tuple[float, float, int]]:
        """
        (start s, end s, highest level) of each period with the level in [min, max].

        STALE (no verdict: a model failure, a reset, an input stale) is above ERROR in
        number, not in skid: it counts only when asked for (``min_level=STALE``).
        """
        periods = []
        end_t = float(self.t[-1]) if self.t.size else 0.0
        start = None
        top = OK
        for k, (t, lv) in enumerate(zip(self.level_t, self.level)):
            lv = int(lv)
            if not min_level <= lv <= max_level:
                lv = OK
            if lv >= min_level and start is None:
                start, top = float(t), int(lv)
            elif lv >= min_level:
                top = max(top, int(lv))
            elif start is not None:
                periods.append((start, float(t), top))
                start = None
        if start is not None:
            periods.append((start, max(end_t, start), top))
        return periods

    def time_at_level(self, min_level: int = WARN, max_level: int = ERROR) -> float:
        """Total time with the alarm level in [``min_level``, ``max_level``], s."""
        return sum(b - a for a, b, _ in self.alarm_periods(min_level, max_level))


def run_from_results(results: list, bearing: Any, source: str = 'replay') -> Run:
    """Build a Run from the StepResults of a replay (each holds one Outputs row)."""
    if not results:
        raise ValueError('the replay produced no outputs')
    rows = [r.outputs for r in results]

    def col(name: str) -> np.ndarray:
        return np.concatenate([getattr(o, name) for o in rows])

    t = np.array([r.t for r in results])
    return Run(t=t, omega_i=col('omega_i'), W=col('W'), omega_c=col('omega_c'),
               omega_cr=col('omega_cr'), S_c=col('S_c'), omega_r=col('omega_r'),
               S_r=col('S_r'), energy=np.concatenate([o.energy_total for o in rows]),
               power=np.concatenate([np.sum(o.power, axis=1) for o in rows]),
               level_t=t, level=np.array([r.alarm.level for r in results]),
               bearing=getattr(bearing, 'name', str(bearing)), source=source,
               p0=col('contact_pressure'), q=col('friction_intensity'), theta=col('theta'))


def nanstat(x: np.ndarray, fn) -> float:
    """Return fn of the finite values of x (NaN if there is none)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(fn(x)) if x.size else math.nan


def summary(run: Run) -> dict[str, float]:
    """Key figures of a run (names carry their units)."""
    k_peak = int(np.nanargmax(np.abs(run.S_c))) if np.any(np.isfinite(run.S_c)) else -1
    return {
        'duration_s': float(run.t[-1] - run.t[0]) if run.t.size else 0.0,
        'chunks': int(run.t.size),
        'shaft_speed_max_rpm': nanstat(np.abs(run.omega_i), np.max) / RPM,
        'load_mean_N': nanstat(run.W, np.mean),
        'cage_slip_peak_pct': nanstat(np.abs(run.S_c), np.max),
        'cage_slip_peak_at_s': float(run.rel_t[k_peak]) if k_peak >= 0 else math.nan,
        'cage_slip_mean_pct': nanstat(run.S_c, np.mean),
        'element_slip_peak_pct': nanstat(np.abs(run.S_r), np.max),
        'element_slip_mean_pct': nanstat(run.S_r, np.mean),
        'time_in_skid_s': run.time_at_level(WARN),
        'time_in_error_s': run.time_at_level(ERROR),
        'alarm_periods': len(run.alarm_periods(WARN)),
        'time_no_verdict_s': run.time_at_level(STALE, STALE),
        'sliding_energy_J': nanstat(run.energy[-1:], np.max) if run.energy.size else math.nan,
        'friction_power_peak_W': nanstat(run.power, np.max),
    }
