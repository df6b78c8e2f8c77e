"""``tirecav_ros.analysis``: Welch PSDs, band powers, IEC 61260-1 third-octave bands."""

import numpy as np
import pytest

from tirecav_core.errors import InputError
from tirecav_ros import analysis


def test_bands_are_the_iec_61260_base_ten_ones():
    """Exact mid-band 1000 * 10^(x/10) Hz, edges f_m 10^(+-1/20) (IEC 61260-1, 5.2-5.4)."""
    nominal, exact, lower, upper = analysis.third_octave_bands(17.7, 5000.0)
    x = np.arange(-17, 7)          # 20 Hz .. 3981 Hz: the bands whose edges fit
    want = 1000.0 * 10.0 ** (x / 10.0)
    # pyfar computes 1000 G^(x/3) with G = 10^(3/10): the same number up to round-off.
    np.testing.assert_allclose(exact, want, rtol=1e-12)
    np.testing.assert_allclose(lower, want * 10 ** -0.05, rtol=1e-12)
    np.testing.assert_allclose(upper, want * 10 ** 0.05, rtol=1e-12)
    assert nominal[:4].tolist() == [20.0, 25.0, 31.5, 40.0]
    assert nominal[-1] == 4000.0
    # The nominal labels of the exact mid-band frequencies (pyfar's IEC 61260-1 table).
    labels = analysis.nominal_frequencies(exact[[0, 5, 10, 23]])
    assert labels.tolist() == [20.0, 63.0, 200.0, 4000.0]


def test_flat_psd_gives_the_bandwidth_law():
    """A flat PSD S0: level 10 log10(S0 (f_u - f_l)) in every band."""
    f = np.linspace(0.0, 2000.0, 2001)
    s0 = 4e-2
    centres, levels = analysis.third_octave_levels(f, np.full(f.size, s0), 2000.0)
    width = centres * (10 ** 0.05 - 10 ** -0.05)
    # Trapezoid integration of a constant is exact up to round-off.
    np.testing.assert_allclose(levels, 10 * np.log10(s0 * width), rtol=0, atol=1e-9)
    # Bands narrower than two 1 Hz bins are left out: the first kept is 12.6 Hz wide.
    assert centres[0] * (10 ** 0.05 - 10 ** -0.05) >= 2.0 > centres[0] * 10 ** -0.1 * (
        10 ** 0.05 - 10 ** -0.05)


def test_welch_of_a_sine_holds_its_power():
    """Parseval: the PSD of A sin(2 pi f t) integrates to A^2 / 2 around f."""
    fs, f0, amp = 2000.0, 220.5, 3.0
    t = np.arange(20000) / fs
    x = amp * np.sin(2 * np.pi * f0 * t)
    f, p, s = analysis.welch_psd(x, fs)
    assert (s.nperseg, s.noverlap, s.window) == (4096, 2048, 'hann')
    assert s.resolution_hz == pytest.approx(fs / 4096)
    # averages of 50 % overlapping segments in 20000 samples: 1 + (20000 - 4096) // 2048
    assert s.averages == 8
    power = analysis.band_power(f, p, f0 - 20.0, f0 + 20.0)
    # Density scaling keeps each segment's mean square (Parseval); what is left out is
    # the Hann window's leakage beyond +-20 Hz (40 bins), whose sidelobes fall as the
    # third power of the distance: 2e-10 measured, bounded here by 1e-6.
    np.testing.assert_allclose(power, amp ** 2 / 2, rtol=1e-6)
    assert 'hann window, 4096 samples per segment' in s.describe()
    assert s.as_dict()['fs_hz'] == fs


def test_band_power_db_is_ten_log_of_the_power():
    """``band_power_db`` = 10 log10 of ``band_power`` (dB re 1 unit^2)."""
    f = np.linspace(0, 100, 101)
    p = np.linspace(1.0, 2.0, 101)
    # Linear PSD: trapezoid is exact, integral over [10, 30] = 20 * (1.1 + 1.3) / 2.
    assert analysis.band_power_db(f, p, (10.0, 30.0)) == pytest.approx(10 * np.log10(24.0),
                                                                       abs=1e-12)


def test_bad_signals_are_refused():
    """A PSD of a non-finite or too short signal is an InputError."""
    with pytest.raises(InputError, match='finite'):
        analysis.welch_psd([0.0, np.nan] * 10, 100.0)
    with pytest.raises(InputError, match='at least 8 samples'):
        analysis.welch_psd([0.0] * 5, 100.0)
