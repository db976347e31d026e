"""``bearing-twin demo``: the main job on an embedded default (no rig needed).

Simulates the paper's run-up of the NTN 6304 (0 -> 5000 rpm in 1 s) at 0.1, 1 and 5 N and
shows a table per load and a plot of the cage slip ratio.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .simulate import summary_table
from ..model import preset, Profile, RPM, simulate, TwinConfig

NAME = 'demo'
HELP = 'run the embedded default: the paper\'s 6304 run-up at 0.1, 1 and 5 N'


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--out', default='out/demo', help='folder for the CSV files and the plot')


def run(args: argparse.Namespace) -> int:
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    params = preset('6304')
    runs = {}
    for W in (0.1, 1.0, 5.0):
        out = simulate(params, Profile.ramp(0.0, 5000 * RPM, 1.0), Profile.constant(W), 1.0,
                       TwinConfig())
        out.to_csv(out_dir / f'runup_{W:g}N.csv')
        runs[W] = out
        print(summary_table(params, out, every_s=0.2))
        print()
    try:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        return 0
    fig, ax = plt.subplots(figsize=(7, 4))
    for W, out in runs.items():
        ax.plot(out.t, out.S_c, label=f'W = {W:g} N')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('cage slip ratio S_c [%]')
    ax.set_title('NTN 6304, 0 -> 5000 rpm in 1 s (Tu et al. 2012, Fig. 13)')
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out_dir / 'cage_slip.png', dpi=110)
    print(f'wrote {out_dir}/cage_slip.png and runup_*.csv')
    return 0
