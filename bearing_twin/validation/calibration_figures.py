"""Plots of a calibration (matplotlib, Agg): measured against twin, and the residual."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def plot(cal: Any, out: Path, title: str) -> list[str]:
    """Write calibration_speed.png and calibration_residual.png to ``out``; their names."""
    from .calibrate import twin_at
    plt = _plt()
    meas = cal.measurement
    t0 = float(cal.before['t'][0]) if cal.before['t'].size else 0.0
    fig, ax = plt.subplots(figsize=(8.0, 4.2))
    ax.plot(meas.t - t0, meas.value, '.', ms=2.5, color='tab:blue', zorder=1,
            label=f'measured ({meas.topic})')
    ax.plot(cal.before['t'] - t0, cal.before['omega_c'], color='tab:red', lw=1.2,
            label=f'twin before (prior), RMS residual {cal.rms_before:.3g} rad/s')
    ax.plot(cal.after['t'] - t0, cal.after['omega_c'], color='tab:green', lw=1.2,
            label=f'twin after (calibrated), RMS residual {cal.rms_after:.3g} rad/s',
            zorder=3)
    ax.plot(cal.before['t'] - t0, cal.before['omega_cr'], color='0.6', lw=0.8, ls='--',
            label='kinematic cage speed (no slip), Eq. 25')
    ax.set_xlabel('time t [s]')
    ax.set_ylabel('cage speed omega_c [rad/s]')
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc='lower right')
    fig.tight_layout()
    fig.savefig(out / 'calibration_speed.png', dpi=100)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8.0, 3.6))
    for run, color, label in ((cal.before, 'tab:red', 'before'),
                              (cal.after, 'tab:green', 'after')):
        res = meas.value - twin_at(run, meas.t)
        ax.plot(meas.t - t0, res, '.', ms=2.5, color=color,
                label=f'{label}: RMS {np.sqrt(np.mean(res ** 2)):.3g} rad/s')
    ax.axhline(0.0, color='0.3', lw=0.8)
    ax.set_xlabel('time t [s]')
    ax.set_ylabel('measured - twin cage speed [rad/s]')
    ax.set_title('cage speed residual')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / 'calibration_residual.png', dpi=100)
    plt.close(fig)
    return ['calibration_speed.png', 'calibration_residual.png']
