"""
Plots and a Markdown summary of one run of the twin (a recording, a replay or a rig bag).

A :class:`Run` holds the time series, in SI units and percent, at the chunk rate. It is
built from the recorded outputs of a bag (:func:`run_from_bag`) or from the results of an
offline replay (:func:`run_from_results`). :func:`write_report` draws the PNG plots and the
summary.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from .alarms import ERROR, LEVEL_NAMES, OK, WARN
from .model.inputs import RPM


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

    @property
    def t0(self) -> float:
        """Start time, s."""
        return float(self.t[0]) if self.t.size else 0.0

    @property
    def rel_t(self) -> np.ndarray:
        """Time since the start, s."""
        return self.t - self.t0

    def alarm_periods(self, min_level: int = WARN) -> list[tuple[float, float, int]]:
        """(start s, end s, highest level) of each period at ``min_level`` or above."""
        periods = []
        end_t = float(self.t[-1]) if self.t.size else 0.0
        start = None
        top = OK
        for k, (t, lv) in enumerate(zip(self.level_t, self.level)):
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

    def time_at_level(self, min_level: int = WARN) -> float:
        """Total time with the alarm at ``min_level`` or above, s."""
        return sum(b - a for a, b, _ in self.alarm_periods(min_level))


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
               bearing=getattr(bearing, 'name', str(bearing)), source=source)


def _event_series(events: list[tuple[int, dict]], kind: str) -> tuple[np.ndarray, np.ndarray]:
    t, v = [], []
    for _, ev in events:
        if ev.get('kind') == kind:
            value, time_s = float(ev.get('value', math.nan)), float(ev.get('t', math.nan))
            if math.isfinite(value) and math.isfinite(time_s):
                t.append(time_s)
                v.append(value)
    return np.array(t), np.array(v)


def _interp(t: np.ndarray, ts: np.ndarray, vs: np.ndarray) -> np.ndarray:
    if ts.size == 0:
        return np.full(t.shape, np.nan)
    order = np.argsort(ts, kind='stable')
    return np.interp(t, ts[order], vs[order])


def run_from_bag(rec: Any) -> Run:
    """Build a Run from the recorded outputs of a twin recording or replay output bag."""
    from .bag import codec
    from .bag.errors import BagError
    from .bag.replay import recorded_events, topic_map
    from .model.params import params_from_dict
    meta = rec.metadata or {}
    names = topic_map(meta)
    outputs = names.outputs
    cage_topic = outputs['cage_speed'][0]
    rec.require(cage_topic, (outputs['cage_speed'][1],))
    bearing = params_from_dict(meta['bearing'], source='recorded bearing') \
        if meta.get('bearing') else None
    by_name = {name: rel for rel, (name, _) in outputs.items()}
    series: dict[str, list] = {rel: [] for rel in outputs}
    times: dict[str, list] = {rel: [] for rel in outputs}
    for topic, msgtype, t_ns, data in rec.messages([n for n in by_name if n in rec.topics]):
        rel = by_name[topic]
        series[rel].append(codec.values_of(msgtype, data, topic))
        times[rel].append(t_ns * 1e-9)
    n = len(series['cage_speed'])
    t = np.array(times['cage_speed'])

    def scalar(rel: str) -> np.ndarray:
        vals = series[rel]
        if len(vals) != n:
            return np.full(n, np.nan)
        return np.array([v[0] for v in vals])

    def per_element(rel: str) -> np.ndarray:
        vals = series[rel]
        if len(vals) != n or not n:
            return np.full((n, 1), np.nan)
        return np.vstack(vals)

    S_c = scalar('cage_slip')
    omega_c = scalar('cage_speed')
    events = []
    if names.events in rec.topics:
        try:
            events = recorded_events(rec, names)
        except BagError:
            events = []
    ts, vs = _event_series(events, 'speed')
    omega_i = _interp(t, ts, vs)
    if not ts.size and bearing is not None:
        with np.errstate(all='ignore'):
            omega_i = omega_c / (1.0 - S_c / 100.0) / (0.5 * (1.0 - bearing.R_r / bearing.R_m))
    tl, vl = _event_series(events, 'load')
    W = _interp(t, tl, vl)
    omega_cr = bearing.omega_cr(omega_i) if bearing is not None else np.full(n, np.nan)
    power = per_element('friction_power')
    # alarm: the skid Bool is latched and published on change
    skid_t = np.array(times['skid'])
    skid = np.array([v[0] for v in series['skid']]) if series['skid'] else np.zeros(0)
    level_t, level = skid_t, np.where(skid > 0.5, WARN, OK)
    diag = series['diagnostics']
    if diag:
        # /diagnostics is sent on every alarm level change; the skid status comes first,
        # so its level is the first number of each message
        level_t = np.array(times['diagnostics'])
        level = np.array([int(v[0]) if v.size else OK for v in diag])
    return Run(t=t, omega_i=omega_i, W=W, omega_c=omega_c, omega_cr=omega_cr, S_c=S_c,
               omega_r=per_element('element_spin'), S_r=per_element('element_slip'),
               energy=scalar('sliding_energy'), power=np.nansum(power, axis=1),
               level_t=level_t, level=level,
               bearing=bearing.name if bearing is not None else '', source=str(rec.path))


# ----------------------------------------------------------------------------------------
def _nanstat(x: np.ndarray, fn) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(fn(x)) if x.size else math.nan


def summary(run: Run) -> dict[str, float]:
    """Key figures of a run (names carry their units)."""
    k_peak = int(np.nanargmax(np.abs(run.S_c))) if np.any(np.isfinite(run.S_c)) else -1
    return {
        'duration_s': float(run.t[-1] - run.t[0]) if run.t.size else 0.0,
        'chunks': int(run.t.size),
        'shaft_speed_max_rpm': _nanstat(np.abs(run.omega_i), np.max) / RPM,
        'load_mean_N': _nanstat(run.W, np.mean),
        'cage_slip_peak_pct': _nanstat(np.abs(run.S_c), np.max),
        'cage_slip_peak_at_s': float(run.rel_t[k_peak]) if k_peak >= 0 else math.nan,
        'cage_slip_mean_pct': _nanstat(run.S_c, np.mean),
        'element_slip_peak_pct': _nanstat(np.abs(run.S_r), np.max),
        'element_slip_mean_pct': _nanstat(run.S_r, np.mean),
        'time_in_skid_s': run.time_at_level(WARN),
        'time_in_error_s': run.time_at_level(ERROR),
        'alarm_periods': len(run.alarm_periods(WARN)),
        'sliding_energy_J': _nanstat(run.energy[-1:], np.max) if run.energy.size else math.nan,
        'friction_power_peak_W': _nanstat(run.power, np.max),
    }


def _fmt(value: float, spec: str = '.4g') -> str:
    return 'n/a' if not math.isfinite(value) else format(value, spec)


def markdown(run: Run, figures: dict[str, float], images: list[str], title: str) -> str:
    """Write the Markdown summary of a run."""
    f = figures
    lines = [
        f'# {title}', '',
        f'Bearing {run.bearing or "(unknown)"}; source {run.source}; start t0 = '
        f'{run.t0:.6f} s (node clock), {f["chunks"]} chunks over {f["duration_s"]:.3f} s.', '',
        '| figure | value |', '|---|---|',
        f'| peak shaft speed | {_fmt(f["shaft_speed_max_rpm"], ".1f")} rpm |',
        f'| mean radial load | {_fmt(f["load_mean_N"])} N |',
        f'| peak cage slip S_c | {_fmt(f["cage_slip_peak_pct"], ".2f")} % '
        f'(at t0 + {_fmt(f["cage_slip_peak_at_s"], ".3f")} s) |',
        f'| mean cage slip S_c | {_fmt(f["cage_slip_mean_pct"], ".2f")} % |',
        f'| peak element slip S_r | {_fmt(f["element_slip_peak_pct"], ".2f")} % |',
        f'| mean element slip S_r | {_fmt(f["element_slip_mean_pct"], ".2f")} % |',
        f'| time in skid (WARN or ERROR) | {f["time_in_skid_s"]:.3f} s '
        f'({f["alarm_periods"]} period(s)) |',
        f'| time at ERROR | {f["time_in_error_s"]:.3f} s |',
        f'| sliding energy at the end | {_fmt(f["sliding_energy_J"] * 1e3)} mJ |',
        f'| peak friction power | {_fmt(f["friction_power_peak_W"] * 1e3)} mW |',
        '',
    ]
    periods = run.alarm_periods(WARN)
    if periods:
        lines += ['Alarm periods (time since t0):', '']
        lines += [f'- {a - run.t0:.3f} s to {b - run.t0:.3f} s, up to {LEVEL_NAMES[lv]}'
                  for a, b, lv in periods]
        lines.append('')
    lines += [f'![{name}]({name})' for name in images]
    return '\n'.join(lines) + '\n'


def _shade_alarms(ax: Any, run: Run) -> None:
    for a, b, lv in run.alarm_periods(WARN):
        ax.axvspan(a - run.t0, b - run.t0, color='red' if lv >= ERROR else 'orange',
                   alpha=0.15, lw=0)


def write_report(run: Run, out_dir: str | Path, title: str = 'Bearing twin run') -> Path:
    """Write the PNG plots and ``summary.md`` into out_dir; return the summary's path."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = run.rel_t
    images = []

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        images.append(name)

    def axes(ylabel: str) -> tuple[Any, Any]:
        fig, ax = plt.subplots(figsize=(7, 3.6))
        ax.set_xlabel('time since start [s]')
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        _shade_alarms(ax, run)
        return fig, ax

    fig, ax = axes('shaft speed [rpm]')
    ax.plot(t, run.omega_i / RPM, color='k')
    ax2 = ax.twinx()
    ax2.plot(t, run.W, color='tab:blue', lw=0.8, alpha=0.6)
    ax2.set_ylabel('radial load [N]', color='tab:blue')
    ax.set_title('shaft speed and radial load')
    save(fig, 'shaft_speed.png')

    fig, ax = axes('cage speed [rad/s]')
    ax.plot(t, run.omega_c, label='cage speed omega_c')
    ax.plot(t, run.omega_cr, '--', label='kinematic, Eq. 25: 0.5 omega_i (1 - R_r/R_m)')
    ax.legend(loc='best', fontsize=8)
    ax.set_title('cage speed against its kinematic speed')
    save(fig, 'cage_speed.png')

    fig, ax = axes('element spin omega_r [rad/s]')
    for j in range(run.omega_r.shape[1]):
        ax.plot(t, run.omega_r[:, j], lw=0.8, label=f'element {j + 1}')
    if run.omega_r.shape[1] <= 12:
        ax.legend(loc='best', fontsize=7, ncol=2)
    ax.set_title('spin of each element (relative to its orbit)')
    save(fig, 'element_spin.png')

    fig, ax = axes('slip ratio [%]')
    for j in range(run.S_r.shape[1]):
        ax.plot(t, run.S_r[:, j], lw=0.6, alpha=0.5, color='tab:gray',
                label='elements S_r (Eq. 26)' if j == 0 else None)
    ax.plot(t, run.S_c, color='tab:red', label='cage S_c (Eq. 27)')
    ax.legend(loc='best', fontsize=8)
    ax.set_title('slip ratios')
    save(fig, 'slip.png')

    fig, ax = axes('sliding energy [mJ]')
    ax.plot(t, run.energy * 1e3, color='tab:brown')
    ax.set_title('sliding energy since the last reset')
    save(fig, 'sliding_energy.png')

    fig, ax = axes('alarm level')
    if run.level_t.size:
        lt = np.append(run.level_t - run.t0, t[-1] if t.size else 0.0)
        lv = np.append(run.level, run.level[-1])
        ax.step(lt, lv, where='post', color='tab:red')
    ax.set_yticks([OK, WARN, ERROR], ['OK', 'WARN', 'ERROR'])
    ax.set_ylim(-0.2, 2.2)
    ax.set_title('skid alarm')
    save(fig, 'alarm.png')

    figures = summary(run)
    path = out / 'summary.md'
    path.write_text(markdown(run, figures, images, title))
    return path
