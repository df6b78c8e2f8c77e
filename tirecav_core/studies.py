"""
Design studies of the cavity-resonance controls (seed Figures 4.4-4.21 and 4.28-4.31).

Each study sweeps one control setting and compares the spindle response |F_z| and |M_x|
per unit drive (point force of the free tire [N], road height of the deformed tire [m])
with the no-control baseline:

- ``length``: tube length L_j (seed Figs. 4.4-4.5, 4.13-4.14);
- ``radius``: tube radius r_j (Figs. 4.6-4.7, 4.15-4.16);
- ``open-area``: perforate open-area ratio (Figs. 4.8-4.9, 4.17-4.18);
- ``angle``: tube angles 0/90 against 45/135 deg (Figs. 4.11-4.12, 4.20-4.21);
- ``damping``: acoustic loss factor 0, 0.01, 0.03 (Figs. 4.28-4.31; seed 4.16).

Definitions (``docs/controls.md``): f_010 is the (0,1,0) frequency of the rigid cavity
(``cavity.py``); the *cavity peak* is max |F_z| within +-15 % of f_010; the reduction of a
setting is ``20 log10(peak_baseline / peak_setting)`` [dB]; the *split* of a setting is the
pair of the largest local maxima of |F_z| in the window below and above the baseline's
cavity-peak frequency. Every setting is assembled once (``build_model``) and solved with
``AssembledSystem.frf``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tirecav_core.cavity import cavity_modes
from tirecav_core.errors import ParameterError
from tirecav_core.parameters import ModelConfig
from tirecav_core.secondary import FLANGED_END_CORRECTION

STUDIES = ('length', 'radius', 'open-area', 'angle', 'damping')
#: Half-width of the cavity-peak window as a fraction of f_010.
WINDOW = 0.15
#: Structural peaks are the local maxima of |F_z| below this frequency [Hz].
STRUCTURAL_FMAX_HZ = 150.0
#: Default settings (seed Chapter 4).
RADII_M = (0.005, 0.01, 0.015, 0.02, 0.025, 0.03)
OPEN_AREAS = (0.15, 0.20, 0.25)
ANGLE_PAIRS_DEG = ((0.0, 90.0), (45.0, 135.0))
LOSS_FACTORS = (0.0, 0.01, 0.03)
#: Default length sweep: this many lengths from 0.8 to 1.2 times c / (4 f_010).
LENGTH_COUNT = 41
LENGTH_SPAN = (0.8, 1.2)

_SC = 'controls.secondary_cavities.'
_PARAMETER = {
    'length': (_SC + 'length', 'm'),
    'radius': (_SC + 'radius', 'm'),
    'open-area': (_SC + 'screen.open_area', '-'),
    'angle': (_SC + 'angles_deg', 'deg'),
    'damping': ('controls.acoustic_damping.loss_factor', '-'),
}


# --------------------------------------------------------------------------------------
# Figures of merit
# --------------------------------------------------------------------------------------


def cavity_frequency(config: ModelConfig) -> float:
    """
    Return f_010 [Hz]: the (0,1,0) mode of the rigid annular cavity (``cavity.py``).

    Parameters
    ----------
    config : ModelConfig
        Tire geometry and cavity gas.

    """
    modes = cavity_modes(config.tire, config.cavity, 1.2 * _first_guess_hz(config), 1,
                         max_axial_order=0)
    hit = np.flatnonzero((modes.q == 0) & (modes.p == 1) & (modes.l == 0))
    return float(modes.freq_hz[hit[0]])


def _first_guess_hz(config: ModelConfig) -> float:
    """Return an upper estimate of f_010: c / (pi b) (a full wavelength on the rim) [Hz]."""
    return config.cavity.speed_of_sound / (math.pi * config.tire.rim_radius)


def quarter_wave_length(config: ModelConfig) -> float:
    """Return the seed's tuned tube length c / (4 f_010) [m] (seed 4.14, i = 0)."""
    return config.cavity.speed_of_sound / (4.0 * cavity_frequency(config))


def window(f010_hz: float, fraction: float = WINDOW) -> Tuple[float, float]:
    """Return the cavity-peak band from (1 - fraction) f_010 to (1 + fraction) f_010 [Hz]."""
    return (1.0 - fraction) * f010_hz, (1.0 + fraction) * f010_hz


def cavity_peak(freq_hz: NDArray, magnitude: NDArray, f010_hz: float,
                fraction: float = WINDOW) -> Tuple[float, float]:
    """
    Return (frequency [Hz], level) of the largest magnitude within +-fraction of f_010.

    Parameters
    ----------
    freq_hz : ndarray
        Frequency grid [Hz], increasing.
    magnitude : ndarray
        |F_z| (or any magnitude) on the grid.
    f010_hz : float
        Cavity frequency [Hz].
    fraction : float
        Half-width of the window as a fraction of f010_hz.

    """
    lo, hi = window(f010_hz, fraction)
    sel = np.flatnonzero((freq_hz >= lo) & (freq_hz <= hi))
    if sel.size == 0:
        raise ParameterError('freq_hz', f'no frequency in the cavity window [{lo:.1f}, '
                             f'{hi:.1f}] Hz')
    i = sel[int(np.argmax(magnitude[sel]))]
    return float(freq_hz[i]), float(magnitude[i])


def local_maxima(freq_hz: NDArray, magnitude: NDArray, lo: float = -math.inf,
                 hi: float = math.inf) -> List[Tuple[float, float]]:
    """
    Return the interior local maxima ``(frequency [Hz], level)`` with lo <= f <= hi.

    A local maximum is a grid point strictly above its left neighbour and not below its
    right one (plateaus count once).
    """
    m = np.asarray(magnitude, dtype=float)
    inner = np.flatnonzero((m[1:-1] > m[:-2]) & (m[1:-1] >= m[2:])) + 1
    return [(float(freq_hz[i]), float(m[i])) for i in inner if lo <= freq_hz[i] <= hi]


def split_frequencies(freq_hz: NDArray, magnitude: NDArray, f010_hz: float,
                      center_hz: float, fraction: float = WINDOW
                      ) -> Optional[Tuple[float, float]]:
    """
    Return the split: the largest local maxima in the window below and above center_hz.

    Parameters
    ----------
    freq_hz, magnitude : ndarray
        Grid [Hz] and |F_z|.
    f010_hz : float
        Cavity frequency [Hz] (centre of the window).
    center_hz : float
        Frequency the split brackets [Hz] (the baseline's cavity-peak frequency).
    fraction : float
        Window half-width as a fraction of f010_hz.

    Returns
    -------
    tuple of float or None
        (f_low, f_high) [Hz], or None when one side has no local maximum.

    """
    lo, hi = window(f010_hz, fraction)
    peaks = local_maxima(freq_hz, magnitude, lo, hi)
    below = [p for p in peaks if p[0] < center_hz]
    above = [p for p in peaks if p[0] > center_hz]
    if not below or not above:
        return None
    return max(below, key=lambda p: p[1])[0], max(above, key=lambda p: p[1])[0]


def db(ratio: ArrayLike) -> NDArray:
    """Return 20 log10(ratio) [dB]."""
    return 20.0 * np.log10(np.asarray(ratio, dtype=float))


# --------------------------------------------------------------------------------------
# Responses
# --------------------------------------------------------------------------------------


def spindle_response(config: ModelConfig, case: str, freq_hz: NDArray,
                     wheel_angle_rad: float = 0.0, exact: bool = True) -> NDArray:
    """
    Return F_z and M_x per unit drive input at the given frequencies.

    Parameters
    ----------
    config : ModelConfig
        Configuration (controls included).
    case : str
        ``free`` (drive: point force [N]) or ``deformed`` (road height [m]).
    freq_hz : ndarray
        Frequencies [Hz].
    wheel_angle_rad : float
        Wheel angle [rad] (turns the tubes).
    exact : bool
        True: the exact frequency-dependent screen terms; False: the constant
        (tuning-frequency) matrices only, as the time domain uses them.

    Returns
    -------
    ndarray, complex, shape (n_f, 2)
        Columns F_z [N per unit input] and M_x [N m per unit input].

    """
    return SpindleResponse(_system(config, case, wheel_angle_rad, exact))(freq_hz)


def _system(config: ModelConfig, case: str, wheel_angle_rad: float = 0.0,
            exact: bool = True):
    from tirecav_core.model import build_model
    system = build_model(config, case, wheel_angle_rad).system
    return system if exact else replace(system, extra=())


class SpindleResponse:
    """
    Spindle outputs of one assembled system per unit of one input, evaluated on demand.

    Parameters
    ----------
    system : AssembledSystem
        The model.
    input_name : str, optional
        The input (default the drive, ``system.input_names[0]``).
    outputs : sequence of str
        The output channels, in order (default F_z and M_x).

    """

    def __init__(self, system, input_name: Optional[str] = None,
                 outputs: Sequence[str] = ('fz', 'mx')) -> None:
        self.system = system
        self.input_name = input_name or system.input_names[0]
        self.outputs = list(outputs)

    def __call__(self, freq_hz: ArrayLike) -> NDArray:
        return self.system.frf(np.atleast_1d(freq_hz), inputs=[self.input_name],
                               outputs=self.outputs)[:, :, 0]

    def cavity_peak(self, freq_hz: NDArray, f010_hz: float, channel: int = 0,
                    values: Optional[NDArray] = None) -> Tuple[float, float]:
        """
        Return the cavity peak of |channel| (frequency [Hz], level), refined.

        The grid maximum within the window (:func:`cavity_peak`) refined by
        :meth:`refine`, as the studies do it; ``values`` are the channel's values on
        ``freq_hz`` when they are at hand.
        """
        if values is None:
            values = self(freq_hz)[:, channel]
        return self.refine(*_grid_peak(freq_hz, np.abs(values), f010_hz), channel=channel)

    def refine(self, f_hz: float, step_hz: float, channel: int = 0, levels: int = 3,
               points: int = 21) -> Tuple[float, float]:
        """
        Refine a grid maximum of |channel| by nested grids around it.

        Each level evaluates ``points`` frequencies over +-step and shrinks the step by
        (points - 1) / 2: three levels of 21 points resolve the peak to step / 1000.
        """
        best_f, best = f_hz, abs(self(f_hz)[0, channel])
        step = step_hz
        for _ in range(levels):
            grid = best_f + np.linspace(-step, step, points)
            vals = np.abs(self(grid)[:, channel])
            i = int(np.argmax(vals))
            if vals[i] > best:
                best_f, best = float(grid[i]), float(vals[i])
            step = 2.0 * step / (points - 1)
        return best_f, best


def _step(freq_hz: NDArray, f_hz: float) -> float:
    """Return the grid spacing around f_hz [Hz]."""
    i = int(np.clip(np.searchsorted(freq_hz, f_hz), 1, freq_hz.size - 1))
    left = freq_hz[i] - freq_hz[i - 1]
    right = freq_hz[min(i + 1, freq_hz.size - 1)] - freq_hz[i]
    return float(max(left, right))


# --------------------------------------------------------------------------------------
# Studies
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Setting:
    """
    One setting of a study.

    Attributes
    ----------
    label : str
        Short text, e.g. ``L=0.3700 m``.
    value : float or tuple of float
        The swept value (a pair of angles for the angle study).
    config : ModelConfig
        The configuration of this setting.

    """

    label: str
    value: Any
    config: ModelConfig


@dataclass(frozen=True)
class Curve:
    """
    Response of one setting and its figures of merit.

    Attributes
    ----------
    label : str
        Setting label (``baseline`` for the no-control case).
    value : float, tuple or None
        Swept value.
    fz, mx : ndarray, complex
        F_z and M_x per unit input on the study's grid.
    peak_hz, peak_level : float
        Cavity peak of |F_z| (frequency [Hz], level).
    mx_peak_level : float
        Largest |M_x| in the cavity window.
    split_hz : tuple of float or None
        Split frequencies (f_low, f_high) [Hz].
    structural : list of (float, float)
        Local maxima of |F_z| below ``STRUCTURAL_FMAX_HZ``.
    time_domain_fz : ndarray or None
        F_z of the constant (time-domain) matrices when they differ from the exact ones.
    time_domain_peak : float or None
        Cavity peak of |F_z| of those constant matrices.

    """

    label: str
    value: Any
    fz: NDArray
    mx: NDArray
    peak_hz: float
    peak_level: float
    mx_peak_level: float
    split_hz: Optional[Tuple[float, float]]
    structural: List[Tuple[float, float]]
    time_domain_fz: Optional[NDArray] = None
    time_domain_peak: Optional[float] = None


@dataclass(frozen=True)
class StudyResult:
    """
    A finished study: the baseline, every setting, and the figures of merit.

    Attributes
    ----------
    name : str
        One of :data:`STUDIES`.
    case : str
        ``free`` or ``deformed``.
    freq_hz : ndarray
        Frequency grid [Hz].
    f010_hz : float
        (0,1,0) frequency of the rigid cavity [Hz].
    baseline : Curve
        No-control response.
    curves : tuple of Curve
        One per setting, in the order of the settings.
    notes : dict
        Study-specific numbers (tuned lengths, quarter-wave length, ...).

    """

    name: str
    case: str
    freq_hz: NDArray
    f010_hz: float
    baseline: Curve
    curves: Tuple[Curve, ...]
    notes: Dict[str, Any] = field(default_factory=dict)

    @property
    def parameter(self) -> str:
        """Return the dotted name of the swept parameter."""
        return _PARAMETER[self.name][0]

    def reductions_db(self) -> NDArray:
        """Return the cavity-peak reduction of every setting against the baseline [dB]."""
        return db([self.baseline.peak_level / c.peak_level for c in self.curves])

    def mx_reductions_db(self) -> NDArray:
        """Return the reduction of the largest |M_x| in the window [dB]."""
        return db([self.baseline.mx_peak_level / c.mx_peak_level for c in self.curves])

    def structural_change_db(self) -> NDArray:
        """
        Return, per setting, the largest change of a structural peak level [dB].

        Structural peaks are matched to the baseline's by nearest frequency; the change is
        ``20 log10(level / baseline level)``, the largest in magnitude (NaN if none).
        """
        out = []
        for c in self.curves:
            worst = math.nan
            for f_b, level_b in self.baseline.structural:
                if not c.structural:
                    break
                f_c, level_c = min(c.structural, key=lambda p: abs(p[0] - f_b))
                change = float(db(level_c / level_b))
                if math.isnan(worst) or abs(change) > abs(worst):
                    worst = change
            out.append(worst)
        return np.asarray(out)

    def optimum(self) -> Dict[str, Any]:
        """
        Return the setting with the largest reduction, refined by a parabola.

        The parabola through the best grid value and its two neighbours (numeric sweeps
        only) gives ``value`` and ``reduction_db``; ``grid_value`` is the best grid point.
        """
        red = self.reductions_db()
        i = int(np.argmax(red))
        best = {'label': self.curves[i].label, 'grid_value': self.curves[i].value,
                'grid_reduction_db': float(red[i]), 'value': self.curves[i].value,
                'reduction_db': float(red[i])}
        values = [c.value for c in self.curves]
        if 0 < i < len(values) - 1 and all(isinstance(v, float) for v in values):
            x = np.array(values[i - 1:i + 2])
            y = red[i - 1:i + 2]
            a, b, _ = np.polyfit(x - x[1], y, 2)
            if a < 0.0:
                dx = -b / (2.0 * a)
                best['value'] = float(x[1] + dx)
                best['reduction_db'] = float(np.polyval(np.polyfit(x - x[1], y, 2), dx))
        return best

    def summary(self) -> Dict[str, Any]:
        """Return the JSON summary of the study (see ``docs/controls.md``)."""
        lo, hi = window(self.f010_hz)
        unit = 'N/N' if self.case == 'free' else 'N/m'
        red = self.reductions_db()
        red_mx = self.mx_reductions_db()
        struct = self.structural_change_db()
        b = self.baseline
        out: Dict[str, Any] = {
            'study': self.name, 'case': self.case, 'parameter': self.parameter,
            'parameter_unit': _PARAMETER[self.name][1],
            'f010_hz': self.f010_hz, 'window_hz': [lo, hi],
            'fz_unit': unit, 'mx_unit': unit.replace('N/', 'N m/'),
            'frequencies': {'fmin_hz': float(self.freq_hz[0]),
                            'fmax_hz': float(self.freq_hz[-1]), 'count': int(self.freq_hz.size)},
            'baseline': {'peak_hz': b.peak_hz, 'peak_fz': b.peak_level,
                         'peak_mx': b.mx_peak_level,
                         'structural_peaks': [list(p) for p in b.structural]},
            'settings': [],
        }
        out.update(self.notes)
        for c, r, rm, s in zip(self.curves, red, red_mx, struct):
            entry = {'label': c.label, 'value': list(c.value) if isinstance(c.value, tuple)
                     else c.value, 'peak_hz': c.peak_hz, 'peak_fz': c.peak_level,
                     'reduction_db': float(r), 'peak_mx': c.mx_peak_level,
                     'mx_reduction_db': float(rm),
                     'split_hz': list(c.split_hz) if c.split_hz else None,
                     'split_width_hz': (c.split_hz[1] - c.split_hz[0]) if c.split_hz
                     else None,
                     'structural_change_db': None if math.isnan(s) else float(s)}
            if c.time_domain_fz is not None:
                lo_i = (self.freq_hz >= lo) & (self.freq_hz <= hi)
                ratio = np.abs(c.time_domain_fz[lo_i]) / np.abs(c.fz[lo_i])
                change = db(c.time_domain_peak / c.peak_level)
                entry['time_domain_peak_change_db'] = float(change)
                entry['time_domain_max_change_db'] = float(np.max(np.abs(db(ratio))))
            out['settings'].append(entry)
        if self.name == 'length':
            out['optimum'] = self.optimum()
        return out


def study_settings(name: str, config: ModelConfig, values: Optional[Sequence] = None,
                   tuned: bool = False, center_hz: Optional[float] = None
                   ) -> Tuple[ModelConfig, Tuple[Setting, ...], Dict[str, Any]]:
    """
    Return the baseline configuration, the settings and notes of a study.

    Parameters
    ----------
    name : str
        One of :data:`STUDIES`.
    config : ModelConfig
        Starting configuration; the controls not studied keep their values, except that
        the tube studies switch the tubes on (and the baseline off) and the damping study
        switches the tubes off and the acoustic damping on (the baseline off).
    values : sequence, optional
        Settings (lengths [m], radii [m], open areas [-], angle pairs [deg] or loss
        factors [-]); None uses the defaults of this module.
    tuned : bool
        Radius study: give each radius the length whose end-corrected quarter wave
        matches the baseline cavity peak, ``L_j = c / (4 center_hz) - 8 r_j / (3 pi)``.
    center_hz : float, optional
        Baseline cavity-peak frequency [Hz] (needed when ``tuned``).

    """
    if name not in STUDIES:
        raise ParameterError('study', f'expected one of {STUDIES}, got {name!r}')
    notes: Dict[str, Any] = {}
    if name == 'damping':
        base = config.with_values({_SC + 'enabled': False,
                                   'controls.acoustic_damping.enabled': False})
        values = LOSS_FACTORS if values is None else values
        settings = tuple(Setting(f'eta={float(v):g}', float(v), base.with_values(
            {'controls.acoustic_damping.enabled': True,
             'controls.acoustic_damping.loss_factor': float(v)})) for v in values)
        return base, settings, notes
    base = config.with_values({_SC + 'enabled': False})
    on = config.with_values({_SC + 'enabled': True})
    c = config.cavity.speed_of_sound
    if name == 'length':
        if values is None:
            l_qw = quarter_wave_length(config)
            values = np.linspace(LENGTH_SPAN[0] * l_qw, LENGTH_SPAN[1] * l_qw, LENGTH_COUNT)
        settings = tuple(Setting(f'L={float(v):.4f} m', float(v),
                                 on.with_values({_SC + 'length': float(v)}))
                         for v in values)
    elif name == 'radius':
        values = RADII_M if values is None else values
        items = []
        lengths = []
        for v in values:
            change = {_SC + 'radius': float(v)}
            if tuned:
                if center_hz is None:
                    raise ParameterError('center_hz', 'a tuned radius study needs the '
                                         'baseline cavity-peak frequency')
                length = c / (4.0 * center_hz) - FLANGED_END_CORRECTION * float(v)
                change[_SC + 'length'] = length
                lengths.append(length)
            items.append(Setting(f'r={float(v):.4f} m', float(v), on.with_values(change)))
        settings = tuple(items)
        if tuned:
            notes['tuned_lengths_m'] = lengths
    elif name == 'open-area':
        values = OPEN_AREAS if values is None else values
        settings = tuple(Setting(f'POA={100.0 * float(v):g} %', float(v), on.with_values(
            {_SC + 'screen.model': 'perforate', _SC + 'screen.open_area': float(v)}))
            for v in values)
    else:
        values = ANGLE_PAIRS_DEG if values is None else values
        settings = tuple(Setting('/'.join(f'{a:g}' for a in pair), tuple(map(float, pair)),
                                 on.with_values({_SC + 'angles_deg': list(pair)}))
                         for pair in values)
    return base, settings, notes


def _curve(label: str, value: Any, response: SpindleResponse, freq_hz: NDArray,
           f010_hz: float, center_hz: Optional[float],
           time_domain: Optional[SpindleResponse] = None) -> Curve:
    """Evaluate a response on the grid; refine its peaks; return the Curve."""
    H = response(freq_hz)
    fz = np.abs(H[:, 0])
    peak_hz, level = response.cavity_peak(freq_hz, f010_hz, values=H[:, 0])
    f_mx, _ = _grid_peak(freq_hz, np.abs(H[:, 1]), f010_hz)
    _, mx_level = response.refine(f_mx, _step(freq_hz, f_mx), channel=1)
    split = None
    if center_hz is not None:
        grid_split = split_frequencies(freq_hz, fz, f010_hz, center_hz)
        if grid_split is not None:
            split = tuple(response.refine(f, _step(freq_hz, f))[0] for f in grid_split)
    structural = [response.refine(f, _step(freq_hz, f))
                  for f, _ in local_maxima(freq_hz, fz, hi=STRUCTURAL_FMAX_HZ)]
    td = None
    td_peak = None
    if time_domain is not None:
        td = time_domain(freq_hz)[:, 0]
        td_peak = time_domain.refine(*_grid_peak(freq_hz, np.abs(td), f010_hz))[1]
    return Curve(label=label, value=value, fz=H[:, 0].copy(), mx=H[:, 1].copy(),
                 peak_hz=peak_hz, peak_level=level, mx_peak_level=mx_level, split_hz=split,
                 structural=structural, time_domain_fz=td, time_domain_peak=td_peak)


def _grid_peak(freq_hz: NDArray, magnitude: NDArray, f010_hz: float) -> Tuple[float, float]:
    """Return (grid frequency of the cavity peak [Hz], grid spacing there [Hz])."""
    f, _ = cavity_peak(freq_hz, magnitude, f010_hz)
    return f, _step(freq_hz, f)


def run_study(name: str, config: Optional[ModelConfig] = None, case: str = 'free',
              freq_hz: Optional[NDArray] = None, values: Optional[Sequence] = None,
              tuned: bool = False) -> StudyResult:
    """
    Run one design study.

    Parameters
    ----------
    name : str
        One of :data:`STUDIES`.
    config : ModelConfig, optional
        Starting configuration (default: the embedded tire).
    case : str
        ``free`` or ``deformed``.
    freq_hz : ndarray, optional
        Frequency grid [Hz], increasing, covering the cavity window (default 2000 points
        from 1 to 400 Hz).
    values : sequence, optional
        Settings (see :func:`study_settings`).
    tuned : bool
        Radius study with each tube tuned to the baseline cavity peak.

    Returns
    -------
    StudyResult

    """
    config = config or ModelConfig.default()
    freq_hz = np.linspace(1.0, 400.0, 2000) if freq_hz is None else np.asarray(
        freq_hz, dtype=float)
    if freq_hz.ndim != 1 or freq_hz.size < 3 or not np.all(np.isfinite(freq_hz)) \
            or np.any(freq_hz <= 0.0) or np.any(np.diff(freq_hz) <= 0.0):
        raise ParameterError('freq_hz', 'expected at least 3 increasing positive '
                             'frequencies [Hz]')
    f010 = cavity_frequency(config)
    lo, hi = window(f010)
    if freq_hz[0] > lo or freq_hz[-1] < hi:
        raise ParameterError('freq_hz', f'the grid [{freq_hz[0]:g}, {freq_hz[-1]:g}] Hz must '
                             f'cover the cavity window [{lo:.1f}, {hi:.1f}] Hz (+-15 % of '
                             f'f_010 = {f010:.1f} Hz)')
    base_cfg, _, _ = study_settings(name, config, values, False)
    baseline = _curve('baseline', None, SpindleResponse(_system(base_cfg, case)), freq_hz,
                      f010, None)
    # The split brackets the baseline cavity peak (tube studies only).
    center = baseline.peak_hz if name != 'damping' else None
    _, settings, notes = study_settings(name, config, values, tuned, center)
    notes = dict(notes)
    notes['quarter_wave_length_m'] = config.cavity.speed_of_sound / (4.0 * f010)
    curves = []
    for s in settings:
        system = _system(s.config, case)
        td = None
        if system.extra:
            td = SpindleResponse(replace(system, extra=()))
        curves.append(_curve(s.label, s.value, SpindleResponse(system), freq_hz, f010, center,
                             td))
    return StudyResult(name=name, case=case, freq_hz=freq_hz, f010_hz=f010,
                       baseline=baseline, curves=tuple(curves), notes=notes)


# --------------------------------------------------------------------------------------
# Speed study: the peaks of the rolling tire against speed (issue 11, docs/model.md 11).

#: Default speeds of ``tirecav study speed`` [km/h].
SPEEDS_KMH = tuple(float(v) for v in range(0, 131, 10))
#: Band of the structural peaks of the speed study [Hz] (the n = 1 ring modes).
STRUCTURAL_BAND_HZ = (30.0, 150.0)
#: Peaks kept per band and speed: the split pair of the cavity, the ring modes' pairs.
CAVITY_PEAKS = 2
STRUCTURAL_PEAKS = 4
#: A refined peak is located to this tolerance [Hz] (bounded scalar search).
PEAK_XTOL_HZ = 1e-3
#: The speed study's refinement [Hz]: 0.1 % of the 11 Hz split at 40 km/h.
SPEED_PEAK_XTOL_HZ = 0.01


def frf_peaks(system, inp: str, out: str, lo: float, hi: float, count: int,
              df: float = 0.5, xtol: float = PEAK_XTOL_HZ) -> List[Tuple[float, float]]:
    """
    Return the ``count`` largest local maxima of ``|out / inp|`` in [lo, hi], refined.

    Dense solves (``AssembledSystem.frf(method='direct')``) on a grid of step ``df``
    locate the local maxima (:func:`local_maxima`); a bounded scalar search within one
    step either side refines each to ``xtol`` [Hz]. Direct solves, not one
    eigen-decomposition: with the gyroscopic damping the eigen path needs the first-order
    form (twice the size, eight times the cost), more than a few hundred solves.

    Returns
    -------
    list of (float, float)
        (frequency [Hz], |H|) sorted by frequency.

    """
    from scipy.optimize import minimize_scalar
    grid = np.arange(lo, hi + 0.5 * df, df)

    def mag(f):
        f = np.atleast_1d(f)
        return np.abs(system.frf(f, inputs=[inp], outputs=[out], method='direct')[:, 0, 0])

    level = mag(grid)
    peaks = sorted(local_maxima(grid, level), key=lambda p: -p[1])[:count]
    out_peaks = []
    for f0, _ in peaks:
        res = minimize_scalar(lambda f: -mag(f)[0], bounds=(f0 - df, f0 + df),
                              method='bounded', options={'xatol': xtol})
        out_peaks.append((float(res.x), float(-res.fun)))
    return sorted(out_peaks)


@dataclass(frozen=True)
class SpeedPoint:
    """
    The peaks of one speed.

    Attributes
    ----------
    speed_kmh : float
        Speed [km/h].
    rotation_hz : float
        f_rot = Omega / (2 pi) [Hz].
    cavity : tuple of (float, float)
        (frequency [Hz], |H|) of the largest local maxima in the cavity band.
    structural : tuple of (float, float)
        The same in the structural band.

    """

    speed_kmh: float
    rotation_hz: float
    cavity: Tuple[Tuple[float, float], ...]
    structural: Tuple[Tuple[float, float], ...]

    @property
    def cavity_separation_hz(self) -> Optional[float]:
        """Return the spacing of the two cavity peaks [Hz] (None with fewer than two)."""
        if len(self.cavity) < 2:
            return None
        return self.cavity[-1][0] - self.cavity[0][0]


@dataclass(frozen=True)
class SpeedStudy:
    """
    The cavity and structural peaks of one spindle channel against speed.

    Attributes
    ----------
    case, inp, out : str
        Tire case, input and output channel.
    f010_hz : float
        The rigid-wall (0,1,0) frequency of the standing tire [Hz].
    cavity_band_hz, structural_band_hz : tuple of float
        The bands searched [Hz].
    points : tuple of SpeedPoint
        One per speed, in the order given.

    """

    case: str
    inp: str
    out: str
    f010_hz: float
    cavity_band_hz: Tuple[float, float]
    structural_band_hz: Tuple[float, float]
    points: Tuple[SpeedPoint, ...]

    def summary(self) -> Dict[str, Any]:
        """Return a JSON-ready summary."""
        return {
            'case': self.case, 'input': self.inp, 'output': self.out,
            'f010_hz': self.f010_hz, 'cavity_band_hz': list(self.cavity_band_hz),
            'structural_band_hz': list(self.structural_band_hz),
            'points': [{'speed_kmh': p.speed_kmh, 'rotation_hz': p.rotation_hz,
                        'cavity_hz': [f for f, _ in p.cavity],
                        'cavity_abs': [v for _, v in p.cavity],
                        'cavity_separation_hz': p.cavity_separation_hz,
                        'structural_hz': [f for f, _ in p.structural],
                        'structural_abs': [v for _, v in p.structural]}
                       for p in self.points]}


def speed_study(config: Optional[ModelConfig] = None, case: str = 'deformed',
                speeds_kmh: Sequence[float] = SPEEDS_KMH, inp: Optional[str] = None,
                out: str = 'fz', df: float = 1.0,
                structural_band_hz: Tuple[float, float] = STRUCTURAL_BAND_HZ,
                progress=None) -> SpeedStudy:
    """
    Return the peaks of ``|out / inp|`` of the rolling tire at each speed.

    Parameters
    ----------
    config : ModelConfig, optional
        Configuration (its ``rolling.speed`` is replaced by each speed).
    case : str
        ``free`` or ``deformed``.
    speeds_kmh : sequence of float
        Speeds [km/h].
    inp : str, optional
        Input channel (default: ``road`` on the road, ``force`` for the free tire);
        ``hub-x`` builds the fore-aft input.
    out : str
        Output channel (``fz``, ``fx``, ...).
    df : float
        Grid step of the peak search [Hz].
    structural_band_hz : tuple of float
        Band of the structural peaks [Hz].
    progress : callable, optional
        Called with each speed [km/h] before it is built.

    """
    from tirecav_core.model import build_model
    config = config or ModelConfig.default()
    inp = inp or ('force' if case == 'free' else 'road')
    f010 = cavity_frequency(config)
    band = window(f010)
    points = []
    for v in speeds_kmh:
        if progress is not None:
            progress(v)
        cfg = config.with_values({'rolling.speed': float(v) / 3.6})
        tm = build_model(cfg, case, fore_aft=(inp == 'hub-x'))
        system = tm.system
        points.append(SpeedPoint(
            speed_kmh=float(v), rotation_hz=tm.spin_rad_s / (2.0 * math.pi),
            cavity=tuple(frf_peaks(system, inp, out, *band, CAVITY_PEAKS, df,
                                   SPEED_PEAK_XTOL_HZ)),
            structural=tuple(frf_peaks(system, inp, out, *structural_band_hz,
                                       STRUCTURAL_PEAKS, df, SPEED_PEAK_XTOL_HZ))))
    return SpeedStudy(case=case, inp=inp, out=out, f010_hz=f010, cavity_band_hz=band,
                      structural_band_hz=tuple(structural_band_hz), points=tuple(points))
