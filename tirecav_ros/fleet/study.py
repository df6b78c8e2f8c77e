"""
``tirecav fleet study``: the tasks of a design sweep, its table and its figure.

Every distinct configuration of the sweep, the points and their baselines
(:mod:`tirecav_core.sweeps`), is one task that builds its model and returns its features
(a few numbers); the tasks are submitted grouped by the shared parts of their models
(:func:`tirecav_core.sweeps.order_points`). The tasks write nothing: the client writes
``DIR/study.csv`` (one row per point: the grid values, the features, the reductions, and
``error`` for a point whose task failed) and ``DIR/study.png``, each to a temporary file
renamed into place, once every task is done.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from typing import Any, Dict, List, Sequence

import numpy as np

from tirecav_core.sweeps import FEATURES, REDUCTIONS

#: Most lines per panel of the figure (one per combination of the other grids).
MAX_LINES = 9


def study_task(values: Dict[str, Any], case: str, freq_hz: List[float]) -> dict:
    """
    Return the features of one configuration (a task).

    Parameters
    ----------
    values : dict
        The configuration's parameters by dotted name (``ModelConfig.values``).
    case : str
        ``free`` or ``deformed``.
    freq_hz : list of float
        Frequency grid [Hz].

    Returns
    -------
    dict
        ``features`` (:data:`tirecav_core.sweeps.FEATURES`), ``worker`` (the worker's
        address) and ``builds`` (structural blocks this task built: 0 when the worker's
        cache had it).

    """
    from tirecav_core.parameters import ModelConfig
    from tirecav_core.sweeps import point_features, structure_builds
    from tirecav_ros.fleet.cluster import worker_name
    before = structure_builds()
    features = point_features(ModelConfig.from_params(values), case, freq_hz)
    return {'features': features, 'worker': worker_name(),
            'builds': structure_builds() - before}


def config_key(config) -> str:
    """Return a text that identifies a configuration (equal configurations, equal keys)."""
    return json.dumps(config.values, sort_keys=True, default=str)


def table(grids, points: Sequence[dict], features: Sequence[dict],
          baselines: Sequence[dict], errors: Sequence[str]) -> Dict[str, list]:
    """Return the columns of ``study.csv`` (see the module text)."""
    cols: Dict[str, list] = {g.name: [p[g.name] for p in points] for g in grids}
    for name in FEATURES + REDUCTIONS:
        cols[name] = []
    from tirecav_core.sweeps import reductions
    for f, b in zip(features, baselines):
        red = reductions(f, b) if f and b else {}
        for name in FEATURES:
            cols[name].append(f[name] if f else math.nan)
        for name in REDUCTIONS:
            cols[name].append(red.get(name, math.nan))
    cols['error'] = list(errors)
    return cols


def plot(path: str, grids, cols: Dict[str, list], case: str) -> None:
    """
    Write the figure: the reductions and peak frequencies against the first grid.

    One line per combination of the other grids (the first :data:`MAX_LINES`), written to
    a temporary file renamed into place.
    """
    from tirecav_ros.cli.common import pyplot
    plt = pyplot()
    x_name = grids[0].name
    x = np.asarray(cols[x_name], dtype=float)
    others = [g.name for g in grids[1:]]
    combos = []
    for i in range(x.size):
        combo = tuple(cols[n][i] for n in others)
        if combo not in combos:
            combos.append(combo)
    unit = 'm' if case == 'deformed' else 'N'
    panels = (('fz_reduction_db', f'F_z cavity-peak reduction [dB] (per {unit} drive)'),
              ('fx_reduction_db', 'F_x cavity-peak reduction [dB] (per m hub-x)'),
              ('fz_peak_hz', 'F_z cavity-peak frequency [Hz]'),
              ('fx_peak_hz', 'F_x cavity-peak frequency [Hz]'))
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
    style = {'marker': 'o'} if len(grids[0].values) < 12 else {}
    for ax, (name, label) in zip(axes.ravel(), panels):
        y = np.asarray(cols[name], dtype=float)
        for combo in combos[:MAX_LINES]:
            sel = [i for i in range(x.size) if tuple(cols[n][i] for n in others) == combo]
            text = ', '.join(f'{n.rsplit(".", 1)[-1]}={v:g}' for n, v in zip(others, combo))
            ax.plot(x[sel], y[sel], label=text or None, **style)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
        if others:
            ax.legend(fontsize=6)
    for ax in axes[1]:
        ax.set_xlabel(x_name)
    shown = f' (first {MAX_LINES} of {len(combos)} combinations)' \
        if len(combos) > MAX_LINES else ''
    fig.suptitle(f'Design sweep, {case} tire: cavity peaks against the baseline with the '
                 f'controls off{shown}', fontsize=10)
    fig.tight_layout()
    fd, tmp = tempfile.mkstemp(prefix='.study.', suffix='.png', dir=os.path.dirname(path))
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=100)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    finally:
        plt.close(fig)
