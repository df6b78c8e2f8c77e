"""
Spectral analysis of spindle loads: Welch PSDs, band powers, one-third-octave levels.

One place for what ``tirecav replay --plot`` and the demo compute from a wrench time
series:

- :func:`welch_psd`: one-sided PSD by Welch's method (``scipy.signal.welch``) with the
  settings returned as a :class:`WelchSettings` that the outputs state (window, segment
  length, overlap, detrending, resolution, number of averages);
- :func:`band_power_db`: the PSD integrated over a band, in dB re 1 unit^2
  (``10 log10(P / 1 N^2)`` for a force: dB re 1 N);
- :func:`third_octave_bands` and :func:`third_octave_levels`: one-third-octave bands,
  base ten, after IEC 61260-1:2014 (exact mid-band frequencies ``1000 G^(x/3)`` Hz with
  ``G = 10^(3/10)``, edges ``f_m G^(+-1/6)``), from pyfar
  (``pyfar.constants.fractional_octave_frequencies_exact``) with pyfar's nominal
  labels, and the PSD integrated over each band.

The band power is the integral over the band of the PSD interpolated linearly between
the bins of its grid: the trapezoid rule on the bins inside the band plus the band edges
(exact for a PSD linear between bins); bands narrower than two bins of the grid are left
out, since their level would be an interpolation rather than a measurement.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Optional, Sequence, Tuple

import numpy as np
from numpy.typing import NDArray

from tirecav_core.errors import InputError

#: A band is kept when it spans at least this many bins of the PSD grid.
MIN_BINS_PER_BAND = 2.0
#: Lowest mid-band frequency considered for third-octave levels [Hz].
THIRD_OCTAVE_FMIN_HZ = 10.0


@dataclass(frozen=True)
class WelchSettings:
    """
    The settings of a Welch PSD, as the outputs state them.

    Attributes
    ----------
    fs_hz : float
        Sampling rate [Hz].
    nperseg, noverlap : int
        Segment length and overlap [samples].
    window, detrend, scaling : str
        Window (``hann``), detrending per segment (``constant``), ``density``.
    resolution_hz : float
        Bin spacing fs / nperseg [Hz].
    averages : int
        Number of segments averaged.

    """

    fs_hz: float
    nperseg: int
    noverlap: int
    window: str
    detrend: str
    scaling: str
    resolution_hz: float
    averages: int

    def as_dict(self) -> dict:
        """Return the settings as a JSON-ready dict."""
        return asdict(self)

    def describe(self) -> str:
        """Return the settings as one line (for figure captions and logs)."""
        return (f'Welch: {self.window} window, {self.nperseg} samples per segment '
                f'({self.resolution_hz:.3g} Hz bins), {self.noverlap} overlap, '
                f'{self.averages} averages, {self.detrend} detrend, fs {self.fs_hz:g} Hz')


def default_nperseg(n: int, longest: int = 4096) -> int:
    """Return a power of two <= n / 4 and <= ``longest``: at least 7 averages at 50 %."""
    if n < 8:
        raise InputError(f'a PSD needs at least 8 samples, got {n}')
    return int(min(longest, 2 ** np.floor(np.log2(n / 4))))


def welch_psd(x, fs_hz: float, nperseg: Optional[int] = None
              ) -> Tuple[NDArray, NDArray, WelchSettings]:
    """
    Return the one-sided PSD of ``x`` by Welch's method, and its settings.

    Parameters
    ----------
    x : array_like, shape (N,)
        Signal [unit].
    fs_hz : float
        Sampling rate [Hz].
    nperseg : int, optional
        Segment length [samples] (default :func:`default_nperseg`); 50 % overlap, Hann
        window, mean removed per segment.

    Returns
    -------
    freq_hz : ndarray
        Frequencies [Hz].
    psd : ndarray
        PSD [unit^2/Hz].
    settings : WelchSettings

    """
    from scipy import signal
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or not np.all(np.isfinite(x)):
        raise InputError('a PSD needs a 1-D finite signal')
    nper = default_nperseg(x.size) if nperseg is None else int(min(nperseg, x.size))
    nover = nper // 2
    f, p = signal.welch(x, fs=fs_hz, window='hann', nperseg=nper, noverlap=nover,
                        detrend='constant', scaling='density')
    averages = 1 + (x.size - nper) // (nper - nover)
    return f, p, WelchSettings(float(fs_hz), nper, nover, 'hann', 'constant', 'density',
                               float(fs_hz) / nper, int(averages))


def band_power(freq_hz: NDArray, psd: NDArray, lo_hz: float, hi_hz: float) -> float:
    """Return the PSD integrated over [lo, hi] [unit^2] (see the module text)."""
    inside = freq_hz[(freq_hz > lo_hz) & (freq_hz < hi_hz)]
    grid = np.concatenate(([lo_hz], inside, [hi_hz]))
    return float(np.trapezoid(np.interp(grid, freq_hz, psd), grid))


def band_power_db(freq_hz: NDArray, psd: NDArray, band: Sequence[float]) -> float:
    """Return ``10 log10`` of the PSD integrated over ``band`` [dB re 1 unit^2]."""
    power = band_power(np.asarray(freq_hz), np.asarray(psd), float(band[0]), float(band[1]))
    return 10.0 * float(np.log10(max(power, 1e-300)))


def third_octave_bands(f_lo_hz: float, f_hi_hz: float
                       ) -> Tuple[NDArray, NDArray, NDArray, NDArray]:
    """
    Return the one-third-octave bands (IEC 61260-1, base ten) inside [f_lo, f_hi].

    Returns
    -------
    nominal, exact, lower, upper : ndarray
        Nominal and exact mid-band frequencies and the band edges [Hz] of every band
        whose edges lie inside the range.

    """
    import warnings

    import pyfar.constants as pc
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', DeprecationWarning)
        exact, lower, upper = pc.fractional_octave_frequencies_exact(3, (f_lo_hz, f_hi_hz))
        nominal = pc.fractional_octave_frequencies_nominal(3, (f_lo_hz, f_hi_hz))
    exact, lower, upper = (np.atleast_1d(np.asarray(a, dtype=float))
                           for a in (exact, lower, upper))
    nominal = np.atleast_1d(np.asarray(nominal, dtype=float))
    if nominal.size != exact.size:          # nominal labels exist for 25 Hz .. 20 kHz
        nominal = exact.copy()
    keep = (lower >= f_lo_hz * (1 - 1e-12)) & (upper <= f_hi_hz * (1 + 1e-12))
    return nominal[keep], exact[keep], lower[keep], upper[keep]


def nominal_frequencies(exact_hz) -> NDArray:
    """Return the IEC 61260-1 nominal mid-band frequencies (pyfar's) of exact ones [Hz]."""
    exact_hz = np.atleast_1d(np.asarray(exact_hz, dtype=float))
    if not exact_hz.size:
        return exact_hz
    nominal, exact, _, _ = third_octave_bands(exact_hz.min() * 10 ** -0.05 * (1 - 1e-9),
                                              exact_hz.max() * 10 ** 0.05 * (1 + 1e-9))
    return np.array([nominal[np.argmin(np.abs(exact / f - 1.0))] for f in exact_hz])


def third_octave_levels(freq_hz, psd, f_max_hz: float,
                        f_min_hz: float = THIRD_OCTAVE_FMIN_HZ) -> Tuple[NDArray, NDArray]:
    """
    Return the one-third-octave band levels of a one-sided PSD, in dB re 1 unit.

    Parameters
    ----------
    freq_hz, psd : ndarray
        Frequencies [Hz] (a uniform grid) and one-sided PSD [unit^2/Hz].
    f_max_hz : float
        Highest upper band edge allowed [Hz].
    f_min_hz : float
        Lowest band edge considered [Hz].

    Returns
    -------
    centres : ndarray
        Exact mid-band frequencies [Hz] (IEC 61260-1 base ten).
    level_db : ndarray
        ``10 log10(P_band / 1 unit^2)`` [dB re 1 unit]: for a force, dB re 1 N.

    """
    freq_hz = np.asarray(freq_hz, dtype=float)
    psd = np.asarray(psd, dtype=float)
    df = freq_hz[1] - freq_hz[0]
    lo = f_min_hz * 10.0 ** -0.05
    _, exact, lower, upper = third_octave_bands(lo, f_max_hz)
    keep = (upper - lower) >= MIN_BINS_PER_BAND * df
    levels = [10.0 * np.log10(max(band_power(freq_hz, psd, a, b), 1e-300))
              for a, b in zip(lower[keep], upper[keep])]
    return exact[keep], np.array(levels)
