"""
Tests of tirecav_core.enveloping: the tandem cams against closed forms and spectra.

Issue 11 ("The rolling tire"): the rectangular window put zeros on the cavity band; the
cams must not, and a step and a cleat must give the smooth effective inputs of the model.
"""

import numpy as np
import pytest
from scipy import signal

from tirecav_core.enveloping import (cam_height, CamParameters, cams, envelope,
                                     envelope_profile, fourier_upsample, rectangular)
from tirecav_core.errors import InputError, ParameterError
from tirecav_core.road import contact_length, iso8608_profile

A0, H0 = 0.318, 0.01                       # the tire's radius and static depth [m]
L_C = contact_length(A0, H0)               # 0.158 m
CAMS = CamParameters.for_tire(A0, L_C)     # a_e = b_e = 0.318 m, c_e = 1.8, l_s = 0.127 m
BAND = (190.0, 260.0)                      # the cavity band of the issue [Hz]
RATE = 2000.0


def notch_depth_db(freq, gain_db, band=BAND):
    """
    Return the deepest dip of a gain [dB] below both of its shoulders inside a band.

    For each frequency the dip is the lower of the highest gains to its left and to its
    right (within the band) minus the gain there: a monotone gain has none, a zero of the
    transfer function between two lobes has the depth of the zero below the lower lobe.
    """
    g = gain_db[(freq >= band[0]) & (freq <= band[1])]
    left = np.maximum.accumulate(g)
    right = np.maximum.accumulate(g[::-1])[::-1]
    return float(np.max(np.minimum(left, right) - g))


def _gains(speed_kmh, duration=16.0):
    """Return the Welch gains [dB] of cams (pair and height alone) and rectangle."""
    speed = speed_kmh / 3.6
    prof = iso8608_profile('C', speed, duration, RATE, seed=11)
    eff = cams(prof.distance, prof.z, CAMS, upsample=fourier_upsample)
    rect = rectangular(prof.distance, prof.z, L_C)
    # Hann, 1024 samples: 2 Hz bins, 62 averages (per-bin scatter ~ 13 %, 0.6 dB, on
    # each PSD; the ratios of spectra of one road scatter less). A zero of the
    # rectangular window stays more than 15 dB deep at this resolution.
    kw = {'fs': RATE, 'window': 'hann', 'nperseg': 1024}
    f, s_z = signal.welch(prof.z, **kw)
    s = {k: signal.welch(x, **kw)[1] for k, x in
         (('w', eff.height), ('beta', eff.slope), ('front', eff.front), ('rear', eff.rear),
          ('rect', rect.height))}
    half = 0.5 * CAMS.tandem_base
    pair = s['w'] + half ** 2 * s['beta']
    # eq. 5: |W|^2 + (l_s/2)^2 |B|^2 = (|F|^2 + |R|^2) / 2 per segment, hence for Welch
    np.testing.assert_allclose(pair, 0.5 * (s['front'] + s['rear']), rtol=1e-10)
    db = {k: 10.0 * np.log10(v / s_z) for k, v in
          (('pair', pair), ('w', s['w']), ('rect', s['rect']))}
    return f, db


SPEEDS = sorted(set(np.arange(30.0, 131.0, 5.0)) | {31.3, 41.8, 62.7, 125.4})


@pytest.mark.parametrize('speed_kmh', SPEEDS, ids=[f'{v:g}kmh' for v in SPEEDS])
def test_cams_leave_no_notch_in_the_cavity_band(speed_kmh):
    """
    The tandem's effective road has no notch deeper than 6 dB in 190-260 Hz, 30-130 km/h.

    The effective road is the pair (w, beta) the tire model is driven by; its content at
    each frequency is ``|W|^2 + (l_s / 2)^2 |B|^2``, the two cams' heights (eq. 5). The
    effective height alone has the tandem's zeros at (2 k + 1) V / (2 l_s), where the
    slope carries the road instead (checked in the next test).
    """
    f, db = _gains(speed_kmh)
    assert notch_depth_db(f, db['pair']) < 6.0


def test_rectangular_window_notches_where_its_zero_falls():
    """
    The contrast: the moving average over l_c has a zero at 2 V / l_c = 220 Hz at 62.7 km/h.

    And the tandem's height alone has its zero at 3 V / (2 l_s) = 206 Hz there, while the
    pair (height and slope) keeps the band.
    """
    speed = 62.7 / 3.6
    f, db = _gains(62.7)
    assert notch_depth_db(f, db['rect']) > 6.0
    band = (f >= BAND[0]) & (f <= BAND[1])
    bin_hz = f[1] - f[0]
    assert abs(f[band][np.argmin(db['rect'][band])] - 2.0 * speed / L_C) <= bin_hz
    assert notch_depth_db(f, db['w']) > 6.0
    f_w = 3.0 * speed / (2.0 * CAMS.tandem_base)
    assert abs(f[band][np.argmin(db['w'][band])] - f_w) <= bin_hz
    assert notch_depth_db(f, db['pair']) < 6.0


def _step_grid(n_before=400, n_after=400):
    """Return a grid with l_s / dx = 128 exactly and the step's edge on a sample."""
    dx = CAMS.tandem_base / 128.0
    s = dx * np.arange(-n_before, n_after)
    return s, dx


def test_step_effective_height_and_slope():
    """
    A 10 mm step: eq. 2-4 in closed form, monotone rise over x_h + l_s, slope integrates.

    Closed form (independent of the sampled maximum): ahead of the edge s_0 the cam
    meets it with its flank, ``h(X) = H - z_cam(s_0 - X)`` for ``s_0 - x_h < X < s_0``
    (eq. 1 and its inverse, :meth:`CamParameters.reach`), 0 before and H after. The
    effective height therefore rises monotonically from ``s_0 - x_h - l_s / 2`` to
    ``s_0 + l_s / 2`` (Schmeitz 2004, ch. 4: the step response of the tandem) and
    rises by H in total. The slope is the tandem's chord (eq. 4): summed over the
    samples it telescopes to the cam height's moving average over l_s (the discrete
    fundamental theorem), whose total is H.
    """
    H = 0.01
    s, dx = _step_grid()
    z = np.where(s >= 0.0, H, 0.0)
    eff = cams(s, z, CAMS)
    half = 0.5 * CAMS.tandem_base
    x_h = CAMS.reach(H)

    def closed(X):
        d = -X
        return np.where(X >= 0.0, H, np.where(d < x_h, H - CAMS.lift(np.minimum(d, x_h)),
                                              0.0))

    # the edge and the cams' bottoms lie on samples: exact to round-off
    np.testing.assert_allclose(eff.front, closed(s + half), rtol=0, atol=1e-15)
    np.testing.assert_allclose(eff.rear, closed(s - half), rtol=0, atol=1e-15)
    assert np.all(np.diff(eff.height) >= -1e-15) and np.all(eff.slope >= -1e-15)
    assert eff.height[0] == 0.0 and eff.height[-1] == pytest.approx(H, abs=1e-15)
    first = s[np.flatnonzero(eff.height > 0.0)[0]]          # x_h is not on the grid
    full = s[np.flatnonzero(eff.height >= H - 1e-15)[0]]    # the rear cam on the edge
    assert -x_h - half <= first < -x_h - half + dx
    assert full == pytest.approx(half, abs=1e-12)
    assert full - first == pytest.approx(x_h + CAMS.tandem_base, abs=dx)
    # smooth: no jump anywhere, the largest step of w between samples is far below H
    assert np.max(np.diff(eff.height)) < 0.05 * H
    h = np.concatenate([closed(s), np.full(64, H)])       # the road stays up beyond
    moving = np.convolve(h, np.ones(128) / 128.0)[64:64 + s.size]
    np.testing.assert_allclose(np.cumsum(eff.slope) * dx, moving, rtol=0, atol=1e-15)
    assert np.sum(eff.slope) * dx == pytest.approx(H, abs=1e-15)


def test_cleat_effective_height_shape():
    """
    A 10 mm x 20 mm cleat: closed form, symmetry, the tandem's two humps, peak below H.

    The single cam's height over the cleat [c_0, c_1] is H on top and
    ``H - z_cam(distance to the nearer edge)`` within x_h of it. The tandem averages two
    such bumps l_s apart (eq. 3). They overlap here (L + 2 x_h = 0.148 m > l_s =
    0.127 m): w has two humps of H / 2, where one cam is on the cleat and the other
    clear of it, with a saddle between, the response to short obstacles the tandem was
    introduced for (Schmeitz 2004, ch. 4).
    The cleat is symmetric: w is even and beta odd about its centre; beta sums to zero
    and w has the cam height's integral.
    """
    H, L = 0.01, 0.02
    s, dx = _step_grid(600, 600)
    n_l = int(round(L / dx))
    c0, c1 = 0.0, (n_l - 1) * dx                 # first and last sample on the cleat
    z = np.where((s >= c0 - 1e-12) & (s <= c1 + 1e-12), H, 0.0)
    eff = cams(s, z, CAMS)
    x_h = CAMS.reach(H)
    half = 0.5 * CAMS.tandem_base

    def closed(X):
        d = np.maximum(c0 - X, X - c1)
        return np.where(d <= 0.0, H, np.where(d < x_h, H - CAMS.lift(np.minimum(d, x_h)),
                                              0.0))

    np.testing.assert_allclose(eff.front, closed(s + half), rtol=0, atol=1e-15)
    np.testing.assert_allclose(eff.height, 0.5 * (closed(s + half) + closed(s - half)),
                               rtol=0, atol=1e-15)
    centre = 0.5 * (c0 + c1)
    mirror = np.interp(2 * centre - s, s, eff.height)
    inner = np.abs(s - centre) < 0.4
    np.testing.assert_allclose(eff.height[inner], mirror[inner], rtol=0, atol=1e-12)
    np.testing.assert_allclose(eff.slope[inner],
                               -np.interp(2 * centre - s, s, eff.slope)[inner],
                               rtol=0, atol=1e-10)
    assert abs(np.sum(eff.slope) * dx) < 1e-15
    assert np.sum(eff.height) == pytest.approx(np.sum(closed(s)), rel=1e-12)
    # two humps of H / 2 (one cam on top, the other clear of the cleat) and a saddle
    assert eff.height.max() == pytest.approx(0.5 * H, rel=1e-12)
    at_centre = eff.height[np.argmin(np.abs(s - centre))]
    assert at_centre == pytest.approx(float(closed(np.array([centre + half]))[0]),
                                      abs=1e-4 * H)
    assert at_centre < 0.5 * H


@pytest.mark.parametrize('ratio', [10.0, 30.0, 100.0, 1000.0],
                         ids=['10', '30', '100', '1000'])
def test_long_wavelength_passes(ratio):
    """
    A harmonic of wavelength lambda >> l_s passes with gain cos(pi l_s / lambda) -> 1.

    Derivation: the cam follows a gentle road (h = z) up to the excess
    ``h - z <= max_x [s x + kappa x^2 / 2 - z_cam(x)]``; with
    ``z_cam(x) >= (b_e / c_e) (x / a_e)^c_e`` the Legendre transform gives
    ``E = (1 - 1 / c) b (s a / b)^(c / (c - 1))`` at ``x* = a (s a / b)^(1 / (c - 1))``,
    plus ``kappa x*^2 / 2``, for the largest slope s = A k and curvature kappa = A k^2.
    The tandem's average of h keeps ``cos(pi l_s / lambda)`` of the fundamental (eq. 3),
    and an excess bounded by E moves the fundamental's amplitude by at most 2 E / A. Both
    vanish as lambda / l_s grows: the gain tends to 1.
    """
    A = 0.005
    lam = ratio * CAMS.tandem_base
    k = 2.0 * np.pi / lam
    n_per = 2048
    dx = lam / n_per
    s = dx * np.arange(4 * n_per)
    z = A * np.cos(k * s)
    a, b, c = CAMS.semi_length, CAMS.semi_height, CAMS.order
    slope = A * k
    x_star = a * (slope * a / b) ** (1.0 / (c - 1.0))
    bound = (1.0 - 1.0 / c) * b * (slope * a / b) ** (c / (c - 1.0)) \
        + 0.5 * A * k * k * x_star ** 2
    h = cam_height(z, dx, CAMS)
    assert np.all(h >= z - 1e-15) and np.max(h - z) <= bound
    eff = cams(s, z, CAMS, upsample=fourier_upsample)
    mid = slice(n_per, 3 * n_per)                # two whole periods away from the ends
    gain = 2.0 * np.mean(eff.height[mid] * np.cos(k * s[mid])) / A
    tandem = np.cos(np.pi * CAMS.tandem_base / lam)
    assert abs(gain - tandem) <= 2.0 * bound / A + 1e-12
    assert 1.0 - gain <= 0.5 * (np.pi / ratio) ** 2 + 2.0 * bound / A + 1e-12


def test_flat_road_and_models():
    """A flat road is its own effective road; none passes; bad input is refused."""
    s = 0.001 * np.arange(500)
    z = np.full(s.size, 0.003)
    for model, kw in (('cams', {'cams_params': CAMS}), ('rectangular', {'length': L_C}),
                      ('none', {})):
        eff = envelope(s, z, model, **kw)
        np.testing.assert_allclose(eff.height, z, rtol=0, atol=1e-15)
        np.testing.assert_allclose(eff.slope, 0.0, atol=1e-15)
    with pytest.raises(ParameterError, match='enveloping'):
        envelope(s, z, 'gaussian')
    with pytest.raises(InputError, match='increase'):
        cams(np.zeros(4), np.zeros(4), CAMS)
    with pytest.raises(ParameterError, match='order'):
        CamParameters(0.3, 0.3, 1.0, 0.1)
    with pytest.raises(ParameterError, match='tandem_base'):
        CamParameters(0.05, 0.3, 1.8, 0.2)
    prof = iso8608_profile('B', 10.0, 0.1, 1000.0)
    with pytest.raises(ParameterError, match='speed'):
        from tirecav_core.road import RoadProfile
        envelope_profile(RoadProfile(t=prof.t, z=prof.z, distance=np.zeros(prof.t.size),
                                     speed_mps=0.0), 'cams', CAMS)


def test_nonuniform_profile_is_refined_and_read_back():
    """A non-uniform profile: enveloped on a uniform grid, read back at its positions."""
    rng = np.random.default_rng(4)
    s = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 800))
    z = np.where((s > 0.3) & (s < 0.32), 0.01, 0.0)
    eff = cams(s, z, CAMS)
    assert eff.height.shape == s.shape
    # the same profile linearly resampled on the finest spacing, enveloped directly
    dx = np.min(np.diff(s))
    grid = s[0] + dx * np.arange(int((s[-1] - s[0]) / dx) + 1)
    ref = cams(grid, np.interp(grid, s, z), CAMS)
    np.testing.assert_allclose(eff.height, np.interp(s, grid, ref.height), rtol=0,
                               atol=1e-4 * 0.01)
