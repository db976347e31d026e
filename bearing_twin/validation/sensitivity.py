"""
Sensitivity of the skid results to numerical and tribological inputs.

The paper's run-up (6304, 0 -> 5000 rpm in 1 s) at 0.1, 1 and 5 N is repeated with one input
changed at a time from the preset: the time step dt, the contact damping ratio zeta, the
traction peak km and the slip of the peak um, the pocket friction mu_c, and the inner race
weight in Eq. 22. The measures are the cage slip ratio at 1 s and its mean over 0.5-1 s,
the mean element slip ratio at 1 s, and the sliding energy of the run-up.
"""

from __future__ import annotations

from typing import Any

from .parallel import run_points
from .runs import PAPER_LOADS, runup_point

VARIATIONS: tuple[tuple[str, str, str, tuple[Any, ...]], ...] = (
    # (input, label for the axis, how it is applied, values; preset value first)
    ('dt', 'time step dt [s]', 'dt', (1e-5, 2e-5, 5e-6, 2.5e-6)),
    ('zeta', 'contact damping ratio zeta [-]', 'field', (0.2, 0.05, 0.1, 0.4)),
    ('km', 'traction peak km [-] (kinf = 0.04)', 'traction', (0.08, 0.06, 0.10, 0.12)),
    ('um', 'slip velocity of the peak um [m/s]', 'traction', (1.0, 0.5, 2.0)),
    ('mu_c', 'pocket friction mu_c [-]', 'field', (0.08, 0.05, 0.10)),
    ('inner_race_weight', 'inner race weight in Eq. 22', 'field', (False, True)),
)
QUICK_VARIATIONS = (
    ('dt', 'time step dt [s]', 'dt', (1e-5, 5e-6)),
    ('zeta', 'contact damping ratio zeta [-]', 'field', (0.2, 0.1)),
)


def _label(value: Any) -> str:
    if isinstance(value, bool):
        return 'on' if value else 'off'
    return f'{value:g}'


def points(variations=VARIATIONS, loads=PAPER_LOADS) -> list[dict]:
    """One run-up point per (input, value, load)."""
    pts = []
    for name, label, how, values in variations:
        for k, value in enumerate(values):
            for W in loads:
                p: dict[str, Any] = {'W': W, 'input': name, 'input_label': label,
                                     'value': value, 'value_label': _label(value),
                                     'is_preset': k == 0}
                if how == 'dt':
                    p['dt'] = value
                elif how == 'traction':
                    p['overrides'] = {'traction': {name: value}}
                else:
                    p['overrides'] = {name: value}
                pts.append(p)
    return pts


def run(variations=VARIATIONS, loads=PAPER_LOADS, workers: int | None = None,
        cluster: str | None = None) -> list[dict]:
    """Run every point (in parallel); returns the rows with their measures."""
    pts = points(variations, loads)
    # the smallest time steps first: they take longest
    order = sorted(range(len(pts)), key=lambda k: pts[k].get('dt', 1e-5))
    done = run_points(runup_point, [pts[k] for k in order], workers, cluster)
    rows: list[dict] = [{}] * len(pts)
    for k, r in zip(order, done):
        rows[k] = r
    return rows


def ranking(rows: list[dict]) -> list[dict]:
    """Per input and load: the spread (max - min) of S_c at 1 s over its values, points."""
    out = []
    names = []
    for r in rows:
        if r['input'] not in names:
            names.append(r['input'])
    for name in names:
        for W in sorted({r['W'] for r in rows}):
            vals = [r['S_c_end_pct'] for r in rows if r['input'] == name and r['W'] == W]
            out.append({'input': name, 'W': W, 'spread_pct': max(vals) - min(vals)})
    return out
