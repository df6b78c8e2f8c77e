"""
Design sweeps: the product of parameter grids, each point's FRF reduced to features.

A grid ``NAME=START:STOP:COUNT`` gives COUNT values of the parameter NAME (a dotted name
of the registry, ``parameters.py``) evenly spaced from START to STOP, both included
(``numpy.linspace``; COUNT 1 gives START). The points of a sweep are the product of the
grids, the first grid varying slowest; each point is the starting configuration with the
point's values, validated as any parameter is. A grid over
``controls.secondary_cavities.*`` switches the tubes on and one over
``controls.acoustic_damping.*`` the damping screens, as ``tirecav study`` does; otherwise
the controls are as configured.

**Features of a point** (:func:`point_features`). The model is built with the fore-aft hub
input (``build_model(..., fore_aft=True)``, the input ``hub-x`` of ``tirecav frf``) and
solved on the frequency grid (``AssembledSystem.frf``):

- F_z per unit drive (road height [m] for the deformed tire, point force [N] for the free
  one): its cavity peak, the largest |F_z| within +-15 % of f_010 (the studies' window,
  :func:`tirecav_core.studies.cavity_peak`), refined by nested grids to a thousandth of
  the grid step (:meth:`tirecav_core.studies.SpindleResponse.refine`);
- F_x per unit fore-aft hub displacement [N/m]: its cavity peak, found the same way.

f_010 is the (0,1,0) frequency of the rigid cavity of the point's configuration. Levels
are given in dB re 1 unit (``20 log10 |H|``). **Reduction** against the baseline: the
baseline of a point is the same configuration with both controls off (the tubes and the
damping screens), so a load or a tire change moves the baseline with it; the reduction is
``20 log10(peak_baseline / peak_point)`` [dB], positive when the control lowers the peak.

**Shared parts.** The structural block and the static contact depend only on the tire,
the truncation and the contact (:func:`structure_key`); ``build_model`` keeps them (and
the cavity coupling they give) in a per-process cache. :func:`order_points` puts the
points that share them next to each other, so a worker taking points in order builds each
of them once; :func:`structure_builds` counts the builds of a process.
"""

from __future__ import annotations

import itertools
import math
from typing import Any, Dict, List, NamedTuple, Sequence, Tuple

import numpy as np

from tirecav_core.errors import ParameterError
from tirecav_core.parameters import ModelConfig

#: Parameter groups whose grid switches a control on.
CONTROL_SWITCHES = {'controls.secondary_cavities.': 'controls.secondary_cavities.enabled',
                    'controls.acoustic_damping.': 'controls.acoustic_damping.enabled'}
#: Most points a sweep may have (a typo in COUNT should not queue a million tasks).
MAX_POINTS = 100000
#: Feature columns of a point, in order (see the module text); units in FEATURE_UNITS.
FEATURES = ('f010_hz', 'fz_peak_hz', 'fz_peak_db', 'fx_peak_hz', 'fx_peak_db')
#: Feature columns that compare a point with its baseline.
REDUCTIONS = ('fz_reduction_db', 'fx_reduction_db')


class Grid(NamedTuple):
    """
    One grid of a sweep.

    Attributes
    ----------
    name : str
        Dotted parameter name.
    values : tuple of float
        The values, in order.

    """

    name: str
    values: Tuple[float, ...]


def parse_grid(text: str) -> Grid:
    """
    Return the grid of ``NAME=START:STOP:COUNT`` (see the module text).

    Raises
    ------
    ParameterError
        Malformed text, an unknown or non-numeric parameter, a COUNT below 1.

    """
    from tirecav_core.parameters import REGISTRY
    name, sep, spec = text.partition('=')
    name = name.strip()
    parts = spec.split(':')
    if not sep or not name or len(parts) != 3:
        raise ParameterError('--grid', f'expected NAME=START:STOP:COUNT, got {text!r}')
    if name not in REGISTRY:
        raise ParameterError('--grid', f'{name!r} is not a parameter (the parameter table '
                             'is in docs/node.md)')
    if REGISTRY[name].kind not in ('float', 'int'):
        raise ParameterError('--grid', f'{name} is a {REGISTRY[name].kind} parameter; a '
                             'grid needs a number')
    try:
        start, stop = float(parts[0]), float(parts[1])
        count = int(parts[2])
    except ValueError:
        raise ParameterError('--grid', f'expected numbers START:STOP and an integer COUNT, '
                             f'got {spec!r}') from None
    if not (math.isfinite(start) and math.isfinite(stop)) or count < 1:
        raise ParameterError('--grid', f'expected finite START, STOP and COUNT >= 1, got '
                             f'{spec!r}')
    values = np.linspace(start, stop, count) if count > 1 else np.array([start])
    if REGISTRY[name].kind == 'int':
        values = np.round(values)
    return Grid(name, tuple(float(v) for v in values))


def sweep_points(grids: Sequence[Grid]) -> List[Dict[str, float]]:
    """Return the points of the product of the grids, the first grid varying slowest."""
    names = [g.name for g in grids]
    if len(set(names)) != len(names):
        raise ParameterError('--grid', f'a parameter has two grids: {names}')
    count = int(np.prod([len(g.values) for g in grids])) if grids else 0
    if not 1 <= count <= MAX_POINTS:
        raise ParameterError('--grid', f'{count} points; expected 1 to {MAX_POINTS}')
    return [dict(zip(names, combo)) for combo in itertools.product(*(g.values for g in grids))]


def _typed(name: str, value: float) -> Any:
    from tirecav_core.parameters import REGISTRY
    return int(value) if REGISTRY[name].kind == 'int' else float(value)


def point_config(config: ModelConfig, point: Dict[str, float]) -> ModelConfig:
    """Return the configuration of a point: its values, and its controls switched on."""
    values: Dict[str, Any] = {name: _typed(name, v) for name, v in point.items()}
    for prefix, switch in CONTROL_SWITCHES.items():
        if any(name.startswith(prefix) for name in point):
            values[switch] = True
    return config.with_values(values)


def baseline_config(config: ModelConfig) -> ModelConfig:
    """Return the baseline of a point's configuration: both controls off."""
    return config.with_values(dict.fromkeys(CONTROL_SWITCHES.values(), False))


def structure_key(config: ModelConfig, case: str) -> tuple:
    """Return what the shared parts of a model depend on: tire, truncation, contact."""
    return (config.tire, config.model, config.contact if case == 'deformed' else None)


def order_points(configs: Sequence[ModelConfig], case: str) -> List[int]:
    """
    Return the indices of the configurations grouped by :func:`structure_key`.

    Groups keep the order of their first member, and members their order within a group.
    """
    first: Dict[tuple, int] = {}
    for i, c in enumerate(configs):
        first.setdefault(structure_key(c, case), i)
    return sorted(range(len(configs)), key=lambda i: (first[structure_key(configs[i], case)],
                                                      i))


def structure_builds() -> int:
    """Return how many structural blocks this process has built (cache misses)."""
    from tirecav_core.model import structure_cache_info
    return structure_cache_info().misses


def point_features(config: ModelConfig, case: str, freq_hz: Sequence[float]
                   ) -> Dict[str, float]:
    """
    Return the features of one configuration (:data:`FEATURES`, see the module text).

    Parameters
    ----------
    config : ModelConfig
        The point's configuration.
    case : str
        ``free`` or ``deformed``.
    freq_hz : sequence of float
        Frequency grid [Hz], increasing, covering +-15 % of f_010.

    """
    from tirecav_core.model import build_model
    from tirecav_core.studies import cavity_frequency, SpindleResponse, window
    freq_hz = np.asarray(freq_hz, dtype=float)
    f010 = cavity_frequency(config)
    lo, hi = window(f010)
    if freq_hz[0] > lo or freq_hz[-1] < hi:
        raise ParameterError('--fmin/--fmax', f'the grid [{freq_hz[0]:g}, {freq_hz[-1]:g}] '
                             f'Hz must cover the cavity window [{lo:.1f}, {hi:.1f}] Hz')
    system = build_model(config, case, fore_aft=True).system
    fz_hz, fz = SpindleResponse(system, outputs=('fz',)).cavity_peak(freq_hz, f010)
    fx_hz, fx = SpindleResponse(system, 'hub-x', outputs=('fx',)).cavity_peak(freq_hz, f010)
    return {'f010_hz': f010, 'fz_peak_hz': fz_hz, 'fz_peak_db': _db(fz),
            'fx_peak_hz': fx_hz, 'fx_peak_db': _db(fx)}


def _db(level: float) -> float:
    return 20.0 * math.log10(level) if level > 0.0 else -math.inf


def reductions(point: Dict[str, float], baseline: Dict[str, float]) -> Dict[str, float]:
    """Return the reductions of a point's peaks against its baseline's [dB]."""
    return {'fz_reduction_db': baseline['fz_peak_db'] - point['fz_peak_db'],
            'fx_reduction_db': baseline['fx_peak_db'] - point['fx_peak_db']}
