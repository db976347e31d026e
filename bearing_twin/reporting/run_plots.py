"""
The plots of runs: PNG plots and the Markdown summary of a run, run-ups, the picture, a fleet.

The data come from :mod:`bearing_twin.engine.series` (a :class:`Run`, built from a replay's
results or, by :func:`bearing_twin.bag.series.run_from_bag`, from a bag). Every plot of a
run is drawn here: :func:`write_report` (a recorded or replayed run) and
:func:`plot_runups` (the offline demo's run-ups).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..engine.alarms import ERROR, LEVEL_NAMES, OK, WARN
from ..engine.series import Run, summary
from ..model import RPM


def _pyplot() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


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
        f'| time without a verdict (STALE: input stale, model failure) | '
        f'{f["time_no_verdict_s"]:.3f} s |',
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
    plt = _pyplot()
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

    _damage_plots(run, axes, save, plt)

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


def _damage_plots(run: Run, axes: Any, save: Any, plt: Any) -> None:
    """Plot the peak contact pressure and frictional power intensity against time and orbit."""
    if run.p0 is None or run.q is None or not np.any(np.isfinite(run.q)):
        return  # a recording made without the damage outputs
    t = run.rel_t
    n_b = run.p0.shape[1] // 2
    with np.errstate(all='ignore'):
        for data, ylabel, scale, name, title in (
                (run.p0, 'p0 [MPa]', 1e-6, 'contact_pressure.png', 'peak Hertz pressure p0'),
                (run.q, 'q [W/m^2]', 1.0, 'friction_power_intensity.png',
                 'peak frictional power intensity mu p0 |V|')):
            fig, ax = axes(ylabel)
            for c, label in enumerate(('inner race', 'outer race')):
                ax.plot(t, np.nanmax(data[:, c * n_b:(c + 1) * n_b], axis=1) * scale,
                        label=f'{label}, largest over the elements')
            ax.legend(loc='best', fontsize=8)
            ax.set_title(title)
            save(fig, name)
    if run.theta is None or not np.any(np.isfinite(run.theta)):
        return  # the orbit angles come with a replay, not with a recording
    fig, ax = plt.subplots(figsize=(7, 3.6))
    deg = np.degrees(run.theta)
    for c, (label, colour) in enumerate((('inner race', 'tab:blue'),
                                         ('outer race', 'tab:orange'))):
        ax.scatter(deg.ravel(), run.q[:, c * n_b:(c + 1) * n_b].ravel(), s=3, alpha=0.4,
                   color=colour, label=label)
    ax.axvspan(-90.0, 0.0, color='tab:red', alpha=0.08, lw=0, label='load-zone entry')
    ax.set_xlim(-180.0, 180.0)
    ax.set_xlabel('orbit angle theta [deg] (0: load line; entry at -90 for positive speed)')
    ax.set_ylabel('q [W/m^2]')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    ax.set_title('peak frictional power intensity against orbit position')
    save(fig, 'friction_power_intensity_orbit.png')


def plot_runups(runs: dict[float, Any], path: str | Path, title: str) -> Path:
    """Plot the cage slip ratio of run-ups ``{load N: Outputs}`` into one PNG; return it."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for W, out in runs.items():
        ax.plot(out.t, out.S_c, label=f'W = {W:g} N')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('cage slip ratio S_c [%]')
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def picture_png(pic: Any, path: str | Path, title: str = '') -> Path:
    """
    Draw a :class:`~bearing_twin.engine.picture.Picture` as a PNG: the ``~/markers`` picture.

    The same geometry and colours as the node's markers (frame x right, y up, in mm): races,
    the cage ring (coloured by S_c) and its webs, each element (coloured by its S_r, numbered
    1..N_b), the load arrow and the alarm text, with a colour bar of the slip map.
    """
    from matplotlib.colors import LinearSegmentedColormap
    from matplotlib.patches import Circle, FancyArrow
    from ..engine.picture import slip_colour
    plt = _pyplot()
    mm = 1e3
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    ax.add_patch(Circle((0.0, 0.0), pic.outer_radius * mm, fill=False, lw=2.0, color='0.45'))
    cx, cy = pic.inner_centre
    ax.add_patch(Circle((cx * mm, cy * mm), pic.inner_radius * mm, fill=False, lw=2.0,
                        color='0.45'))
    ax.add_patch(Circle((0.0, 0.0), pic.pitch_radius * mm, fill=False, lw=2.5,
                        color=pic.cage_colour[:3]))
    rr = pic.element_radius
    for a in pic.web_angles:
        lo, hi = pic.pitch_radius - 0.45 * rr, pic.pitch_radius + 0.45 * rr
        ax.plot([lo * math.cos(a) * mm, hi * math.cos(a) * mm],
                [lo * math.sin(a) * mm, hi * math.sin(a) * mm], color=(0.75, 0.55, 0.2), lw=4)
    for j, ((x, y), rgba) in enumerate(zip(pic.element_centres, pic.element_colours), 1):
        ax.add_patch(Circle((x * mm, y * mm), rr * mm, color=tuple(rgba[:3]), ec='0.2'))
        ax.text(x * mm, y * mm, str(j), ha='center', va='center', fontsize=9)
    (x0, y0), (x1, y1) = pic.load_start, pic.load_end
    if math.hypot(x1 - x0, y1 - y0) > 1e-9:
        ax.add_patch(FancyArrow(x0 * mm, y0 * mm, (x1 - x0) * mm, (y1 - y0) * mm,
                                width=0.15 * rr * mm, head_width=0.35 * rr * mm,
                                head_length=0.5 * rr * mm, length_includes_head=True,
                                color=(0.2, 0.4, 1.0)))
    lim = (pic.outer_radius + 2.5 * rr) * mm
    ax.text(0.0, -(pic.outer_radius + 1.5 * rr) * mm, pic.alarm_text, ha='center',
            va='center', fontsize=9, color=pic.alarm_colour[:3],
            bbox={'facecolor': '0.15', 'edgecolor': 'none'})
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect('equal')
    ax.set_xlabel('x [mm] (model Y)')
    ax.set_ylabel('y [mm] (model -X: the load points down)')
    e_um = math.hypot(cx, cy) * 1e6
    ax.set_title(title or f't = {pic.t:.3f} s', fontsize=10)
    ax.text(-lim * 0.97, lim * 0.93, f'inner race displaced {e_um:.3g} um (true scale)\n'
            f'load arrow {pic.load_N:.3g} N at {pic.load_scale:.3g} N/m', fontsize=8, va='top')
    steps = np.linspace(0.0, 1.0, 65)
    cmap = LinearSegmentedColormap.from_list(
        'slip', [slip_colour(f * pic.full_pct, pic.full_pct)[:3] for f in steps])
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0.0, pic.full_pct))
    fig.colorbar(sm, ax=ax, shrink=0.7, label='|slip ratio| [%] (red: the ERROR threshold)')
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_fleet_report(rows: list[dict[str, Any]], out_dir: str | Path) -> list[Path]:
    """
    Plot a fleet table (rows of :mod:`bearing_twin.bag.fleet`) into out_dir; return the PNGs.

    Peak cage slip, sliding energy and peak frictional power intensity q (the smearing
    measure) against the run's start date, and peak cage slip
    against the largest radial load, coloured by the highest shaft speed. Failed rows are
    left out.
    """
    import datetime
    plt = _pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    good = [r for r in rows if not r.get('error') and math.isfinite(r.get('start_s', math.nan))]
    dates = [datetime.datetime.fromtimestamp(r['start_s'], datetime.timezone.utc) for r in good]
    paths = []

    def save(fig: Any, name: str) -> None:
        if name != 'fleet_slip_load.png':
            fig.autofmt_xdate()
        fig.tight_layout()
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        paths.append(out / name)

    for key, scale, label, name in (
            ('cage_slip_peak_pct', 1.0, 'peak cage slip S_c [%]', 'fleet_slip_date.png'),
            ('sliding_energy_J', 1e3, 'sliding energy [mJ]', 'fleet_energy_date.png'),
            ('q_peak_W_m2', 1e-6, 'peak frictional power intensity q [MW/m^2]',
             'fleet_q_date.png')):
        fig, ax = plt.subplots(figsize=(7, 3.6))
        ax.plot(dates, [r.get(key, math.nan) * scale for r in good], 'o',
                color={'cage_slip_peak_pct': 'tab:red', 'sliding_energy_J': 'tab:brown'}.get(
                    key, 'tab:purple'))
        ax.set_xlabel('start of the run (UTC)')
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.set_title(f'{label.split(" [")[0]} of {len(good)} run(s)')
        save(fig, name)

    fig, ax = plt.subplots(figsize=(7, 4))
    sc = ax.scatter([r['load_max_N'] for r in good], [r['cage_slip_peak_pct'] for r in good],
                    c=[r['speed_max_rpm'] for r in good], cmap='viridis')
    bar = fig.colorbar(sc, ax=ax, label='highest shaft speed [rpm]')
    bar.formatter.set_useOffset(False)
    bar.update_ticks()
    ax.set_xlabel('largest radial load [N]')
    ax.set_ylabel('peak cage slip S_c [%]')
    ax.grid(True, alpha=0.3)
    ax.set_title('peak cage slip against load (colour: shaft speed)')
    save(fig, 'fleet_slip_load.png')
    return paths
