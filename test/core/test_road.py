"""Tests of tirecav_core.road: ISO 8608 profiles, enveloping, CSV import."""

import math

import numpy as np
import pytest
from scipy import signal

from tirecav_core.errors import InputError, ParameterError
from tirecav_core.road import (contact_length, hub_following, iso8608_band, ISO8608_GD0,
                               iso8608_profile, iso8608_psd, read_profile_csv, resample,
                               RoadProfile, rolling_radius, wheel_angle)


def test_class_reference_values():
    """G_d(n0) of ISO 8608:2016 Table 1: A = 16e-6 m^3, each class four times the last."""
    assert ISO8608_GD0['A'] == pytest.approx(16e-6, rel=1e-15)
    assert ISO8608_GD0['H'] == pytest.approx(262144e-6, rel=1e-15)
    for lo, hi in zip('ABCDEFG', 'BCDEFGH'):
        assert ISO8608_GD0[hi] / ISO8608_GD0[lo] == pytest.approx(4.0, rel=1e-15)
    # Waviness 2: one decade up in n lowers G_d by exactly 100.
    assert iso8608_psd('c', [0.1, 1.0]) == pytest.approx([256e-6, 2.56e-6], rel=1e-14)


@pytest.mark.parametrize('iso_class', ['A', 'C', 'E'], ids=['A', 'C', 'E'])
def test_welch_psd_matches_class_over_band(iso_class):
    """The spatial Welch PSD of a generated profile follows G_d(n) in every band."""
    speed, rate, duration = 20.0, 1000.0, 60.0
    prof = iso8608_profile(iso_class, speed, duration, rate, seed=7)
    dx = speed / rate
    nperseg = 4096
    n, psd = signal.welch(prof.z, fs=1.0 / dx, window='hann', nperseg=nperseg)
    n_low, n_nyq = iso8608_band(speed, duration, rate)
    assert n_low == pytest.approx(1.0 / (duration * speed), rel=1e-12)
    assert n_nyq == pytest.approx(rate / (2.0 * speed), rel=1e-12)
    # Third-octave-wide bands from 4 bins above 0 (Hann leakage of the steep n^-2
    # spectrum stays below 0.1 dB there) to 0.9 Nyquist. Welch with 50 % overlap and
    # 292 segments: per-bin normalised std ~ 1/sqrt(0.9 * 292) = 6 %, a band average of
    # >= 3 bins <= 3.6 %, so 3 sigma is about 0.5 dB; the brief's 2 dB is generous
    # and 1 dB is used.
    edges = 4.0 / (nperseg * dx) * 2.0 ** (np.arange(0, 40) / 3.0)
    edges = edges[edges < 0.9 * n_nyq]
    checked = 0
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (n >= lo) & (n < hi)
        if sel.sum() < 3:
            continue
        ratio_db = 10.0 * np.log10(psd[sel].mean() / iso8608_psd(iso_class, n[sel]).mean())
        assert abs(ratio_db) < 1.0, (lo, hi, ratio_db)
        checked += 1
    assert checked >= 15


def test_variance_equals_band_integral():
    """Parseval: the profile variance is the PSD summed over the harmonics k / L."""
    speed, rate, duration = 15.0, 500.0, 8.0
    prof = iso8608_profile('D', speed, duration, rate, seed=1)
    n_samples = prof.t.size
    length = n_samples * speed / rate
    k = np.arange(1, (n_samples - 1) // 2 + 1)
    expected = np.sum(iso8608_psd('D', k / length)) / length
    # Exact identity up to FFT round-off (~1e-15 relative per term).
    assert np.mean(prof.z ** 2) == pytest.approx(expected, rel=1e-10)
    assert abs(np.mean(prof.z)) < 1e-15


def test_sampling_grid_and_determinism():
    """Samples lie at t = i / rate, distance V t; the same seed gives the same profile."""
    a = iso8608_profile('B', 25.0, 2.0, 2000.0, seed=11)
    b = iso8608_profile('B', 25.0, 2.0, 2000.0, seed=11)
    c = iso8608_profile('B', 25.0, 2.0, 2000.0, seed=12)
    assert a.t.size == 4000
    np.testing.assert_array_equal(a.t, np.arange(4000) / 2000.0)
    np.testing.assert_array_equal(a.distance, 25.0 * a.t)
    np.testing.assert_array_equal(a.z, b.z)
    assert not np.array_equal(a.z, c.z)
    assert a.speed_mps == 25.0
    assert a.rate_hz == pytest.approx(2000.0, rel=1e-12)


def test_envelope_is_moving_average_over_contact_length():
    """With enveloping, z is the centred moving average of the raw profile over l_c."""
    speed, rate, duration, ell = 10.0, 200.0, 4.0, 0.15
    raw = iso8608_profile('C', speed, duration, rate, seed=5)
    env = iso8608_profile('C', speed, duration, rate, seed=5, envelope_length_m=ell)
    # Independent computation: the raw profile is a periodic trigonometric polynomial,
    # so band-limited interpolation (FFT zero padding x8) gives it exactly between
    # samples; the window (0.15 m = 24 fine steps of 6.25 mm) is then integrated by the
    # trapezoid rule with wrap-around.
    n = raw.z.size
    up = 8
    spec = np.fft.rfft(raw.z)
    fine = np.fft.irfft(spec, n * up) * up
    half = 12
    padded = np.concatenate([fine[-half:], fine, fine[:half]])
    csum = np.concatenate([[0.0], np.cumsum(0.5 * (padded[1:] + padded[:-1]))])
    centre = np.arange(n) * up + half
    avg = (csum[centre + half] - csum[centre - half]) / (2 * half)
    # Trapezoid error on the highest harmonic (n h = 1/16): (pi n h)^2 / 6 = 0.6 % of
    # a component carrying well under 1 % of the variance: 1e-3 of the std is ample.
    np.testing.assert_allclose(env.z, avg, rtol=0, atol=1e-3 * raw.z.std())
    assert env.z.std() < raw.z.std()


def test_contact_length_matches_seed_patch_angle():
    """Seed 2.24: theta_p = 165.6 deg for h_bar = 10 mm, i.e. 14.4 deg from the centre."""
    a, h = 0.318, 0.01
    ell = contact_length(a, h)
    theta_c = math.degrees(math.asin(ell / (2 * a)))
    # The seed prints the angle to 0.1 deg.
    assert theta_c == pytest.approx(180.0 - 165.6, abs=0.05)
    # Chord from Pythagoras: (l/2)^2 + (a - h)^2 = a^2.
    assert ell == pytest.approx(2 * math.sqrt(a ** 2 - (a - h) ** 2), rel=1e-12)


def test_wheel_angle_one_turn():
    """Rolling one circumference 2 pi r_e turns the wheel by 2 pi."""
    r = rolling_radius(0.318, 0.01)
    assert r == pytest.approx(0.318 - 0.01 / 3, rel=1e-15)
    phi = wheel_angle(np.array([0.0, 2 * math.pi * r]), r)
    np.testing.assert_allclose(phi, [0.0, 2 * math.pi], rtol=1e-15, atol=0)
    with pytest.raises(ParameterError, match='rolling_radius'):
        wheel_angle([0.0], 0.0)


@pytest.mark.parametrize('kwargs, match', [
    ({'iso_class': 'Z'}, 'iso_class'),
    ({'speed_mps': -1.0}, 'speed_mps'),
    ({'rate_hz': float('nan')}, 'rate_hz'),
    ({'duration_s': 0.001}, 'duration_s'),
    ({'envelope_length_m': -0.1}, 'envelope_length_m'),
    ({'seed': -3}, 'seed'),
], ids=['class', 'speed', 'rate', 'too-short', 'envelope', 'seed'])
def test_profile_rejects_bad_arguments(kwargs, match):
    """Each bad argument raises ParameterError naming it."""
    args = {'iso_class': 'A', 'speed_mps': 10.0, 'duration_s': 1.0, 'rate_hz': 100.0}
    args.update(kwargs)
    with pytest.raises(ParameterError, match=match):
        iso8608_profile(**args)


def test_road_profile_validation():
    """A RoadProfile rejects NaN, unequal lengths and non-increasing times."""
    with pytest.raises(InputError, match='non-finite'):
        RoadProfile(t=[0.0, 1.0], z=[0.0, np.nan], distance=[0.0, 1.0], speed_mps=1.0)
    with pytest.raises(InputError, match='expected 2 samples'):
        RoadProfile(t=[0.0, 1.0], z=[0.0], distance=[0.0, 1.0], speed_mps=1.0)
    with pytest.raises(InputError, match='increase strictly'):
        RoadProfile(t=[0.0, 0.0], z=[0.0, 0.0], distance=[0.0, 0.0], speed_mps=1.0)


def _write(tmp_path, text, name='p.csv'):
    path = tmp_path / name
    path.write_text(text, encoding='utf-8')
    return str(path)


def test_csv_distance_elevation_with_units(tmp_path):
    """Distance in km and elevation in mm become SI; t = s / V."""
    path = _write(tmp_path, '# measured profile\ndistance_km,z_mm\n0.000,1.0\n'
                            '0.001,-2.0\n\n0.002,3.5\n')
    prof = read_profile_csv(path, columns='distance,elevation', distance_unit='km',
                            elevation_unit='mm', speed_mps=2.0)
    # 1 m steps at 2 m/s are 0.5 s apart; unit factors are exact decimal scalings.
    np.testing.assert_allclose(prof.distance, [0.0, 1.0, 2.0], rtol=1e-15)
    np.testing.assert_allclose(prof.t, [0.0, 0.5, 1.0], rtol=1e-15)
    np.testing.assert_allclose(prof.z, [1e-3, -2e-3, 3.5e-3], rtol=1e-15)


def test_csv_time_elevation(tmp_path):
    """Time-elevation rows, semicolon separated, time in ms; no speed: distance 0."""
    path = _write(tmp_path, 't;z\n0;0.01\n10;0.02\n20;0.0\n')
    prof = read_profile_csv(path, columns='time,elevation', time_unit='ms')
    np.testing.assert_allclose(prof.t, [0.0, 0.01, 0.02], rtol=1e-15)
    assert prof.speed_mps == 0.0
    np.testing.assert_array_equal(prof.distance, 0.0)
    fast = resample(prof, 200.0)
    # Linear interpolation of a piecewise-linear signal at 5 ms steps is exact.
    np.testing.assert_allclose(fast.z, [0.01, 0.015, 0.02, 0.01, 0.0], rtol=1e-12)


@pytest.mark.parametrize('text, match', [
    ('d,z\n0,0\n1,abc\n2,0\n', 'line 3: not a number'),
    ('0,0\n1,0,5\n', 'line 2: expected 2 fields'),
    ('0,0\n1,0\n1,0\n', 'line 3: distance 1 does not increase'),
    ('0,0\n# c\n1,nan\n', 'line 3: non-finite'),
    ('d,z\n', 'need at least 2 data rows'),
    ('0,0\nfoo,1\n', 'line 2: not a number'),
], ids=['text', 'fields', 'repeat', 'nan', 'empty', 'late-header'])
def test_csv_errors_name_the_line(tmp_path, text, match):
    """Malformed rows raise InputError with the line number."""
    path = _write(tmp_path, text)
    with pytest.raises(InputError, match=match):
        read_profile_csv(path, columns='distance,elevation', speed_mps=10.0)


def test_csv_argument_errors(tmp_path):
    """Distance data need a speed; unknown units and missing files are named."""
    path = _write(tmp_path, '0,0\n1,0\n')
    with pytest.raises(ParameterError, match='speed_mps'):
        read_profile_csv(path, columns='distance,elevation')
    with pytest.raises(ParameterError, match='distance_unit'):
        read_profile_csv(path, distance_unit='ft', speed_mps=1.0)
    with pytest.raises(ParameterError, match='columns'):
        read_profile_csv(path, columns='x,y', speed_mps=1.0)
    with pytest.raises(InputError, match='cannot read'):
        read_profile_csv(str(tmp_path / 'missing.csv'), speed_mps=1.0)


def test_hub_follows_road_below_cutoff():
    """Zero-phase Butterworth: |H|^2 = 1 / (1 + (f / fc)^4); no phase shift."""
    rate, fc = 1000.0, 10.0
    t = np.arange(20000) / rate
    for f in (1.0, 10.0, 100.0):
        z = np.sin(2 * np.pi * f * t)
        hub = hub_following(z, rate, fc)
        mid = slice(5000, 15000)          # away from the filtfilt end transients
        gain = np.dot(hub[mid], z[mid]) / np.dot(z[mid], z[mid])
        # Forward-backward squares the 2nd-order magnitude: 1 / (1 + (f/fc)^4) for the
        # analog prototype; the bilinear warping at f <= fs/10 moves it by < 1e-2.
        assert gain == pytest.approx(1.0 / (1.0 + (f / fc) ** 4), abs=1e-2)
        quad = np.dot(hub[mid], np.cos(2 * np.pi * f * t[mid])) / np.dot(z[mid], z[mid])
        assert abs(quad) < 1e-3            # zero phase: no quadrature component
    with pytest.raises(ParameterError, match='cutoff_hz'):
        hub_following(np.zeros(100), 100.0, 60.0)
