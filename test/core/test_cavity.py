"""Tests of tirecav_core.cavity: exact annular-cavity modes, gas properties, the CLI."""

from dataclasses import replace
import json
import math
import warnings

from conftest import SEED, SEED_PRESET_PATH
import numpy as np
import pytest
from scipy.special import jvp, yvp

from tirecav_cli import run_tirecav
from tirecav_core.cavity import (blevins_frequency, cavity_modes, cross_product_residual,
                                 cross_product_roots, gas_properties, gas_temperature_c,
                                 SCAN_POINTS_PER_SPACING, speed_of_sound_for_frequency)
from tirecav_core.errors import InputError, ParameterError
from tirecav_core.parameters import CavityParameters, TireParameters

TIRE = SEED.tire                 # seed Table 2.1: a = 0.318 m, b = 0.191 m, L_T = 0.195 m
GAS = SEED.cavity                # c = 343 m/s, rho = 1.21 kg/m^3, liner at a
A, B, L = TIRE.outer_radius, TIRE.rim_radius, TIRE.width
#: The seed's cavity resonance (Chapter 4, "232.6 Hz (see Table 3.3)").
SEED_F010_HZ = 232.6


@pytest.fixture(scope='module')
def default_modes():
    """Modes of the default tire and gas up to 1500 Hz, p <= 12 (the model defaults)."""
    return cavity_modes(TIRE, GAS, 1500.0, 12)


def _find(modes, q, p, l_index, orientation=0):
    hits = np.nonzero((modes.q == q) & (modes.p == p) & (modes.l == l_index)
                      & (modes.orientation == orientation))[0]
    assert len(hits) == 1, f'mode ({q},{p},{l_index},{orientation}) missing'
    return int(hits[0])


def _d11_raw(k, p, b, a):
    """D.11 exactly as printed, from scipy's own Bessel derivatives (independent)."""
    return jvp(p, k * a) * yvp(p, k * b) - yvp(p, k * a) * jvp(p, k * b)


# --------------------------------------------------------------------------------------
# Roots of the cross-product
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize('p', [0, 1, 2, 5, 12], ids=lambda p: f'p{p}')
def test_roots_satisfy_d11(p):
    """Every root satisfies D.11 to 1e-10 relative; p = 0 starts with the k = 0 mode."""
    roots = cross_product_roots(p, B, A, 8)
    assert roots.shape == (8,)
    if p == 0:
        assert roots[0] == 0.0
    # brentq converges to a few ulp of k; D.11 scaled by max(|J'|, |Y'|) at each wall
    # has slope O(a) per unit k there, so the residual is ~1e-15; 1e-10 is the brief.
    assert np.all(cross_product_residual(roots, p, B, A) < 1e-10)
    # The same roots zero the unscaled products to the same relative accuracy.
    k = roots[roots > 0]
    t1 = jvp(p, k * A) * yvp(p, k * B)
    t2 = yvp(p, k * A) * jvp(p, k * B)
    assert np.all(np.abs(t1 - t2) <= 1e-10 * (np.abs(t1) + np.abs(t2)))


@pytest.mark.parametrize('b_over_a', [0.1, 0.6006, 0.95], ids=['wide', 'table2.1', 'thin'])
@pytest.mark.parametrize('p', [0, 1, 3, 12], ids=lambda p: f'p{p}')
def test_no_root_missed(p, b_over_a):
    """A 10x finer sign-change scan of the raw D.11 finds exactly the same roots."""
    a = A
    b = b_over_a * a
    roots = cross_product_roots(p, b, a, 12)
    k_top = roots[-1] * (1.0 + 1e-9)
    # Roots increase strictly with l.
    assert np.all(np.diff(roots) > 0.0)
    step = math.pi / (a - b) / (10 * SCAN_POINTS_PER_SPACING)
    # Rayleigh quotient of the radial problem: every root exceeds p / a.
    k0 = p / a if p > 0 else 1e-6
    ks = np.arange(k0, k_top + step, step)
    f = _d11_raw(ks, p, b, a)
    assert np.all(np.isfinite(f))
    changes = int(np.count_nonzero(np.sign(f[:-1]) != np.sign(f[1:])))
    expected = len(roots) - (1 if p == 0 else 0)     # k = 0 of p = 0 is not in D.11
    assert changes == expected
    # Each fine-grid sign change brackets one computed root.
    idx = np.nonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0]
    k_roots = roots[roots > 0]
    assert np.all((ks[idx] <= k_roots) & (k_roots <= ks[idx + 1]))


@pytest.mark.parametrize('p', [1, 2, 6, 12], ids=lambda p: f'p{p}')
def test_circumferential_root_bounds(p):
    """The l = 0 root lies between p / a and the Rayleigh bound of the uniform trial R."""
    k0 = cross_product_roots(p, B, A, 1)[0]
    # Rayleigh-Ritz: k^2 <= int (R'^2 + p^2 R^2 / r^2) r dr / int R^2 r dr; with R = 1
    # that is 2 p^2 ln(a/b) / (a^2 - b^2). The strict lower bound is p^2 / a^2.
    upper = math.sqrt(2.0 * p * p * math.log(A / B) / (A * A - B * B))
    assert p / A < k0 <= upper
    # The Blevins estimate 2p/(a+b) holds for low p only: as p grows the mode hugs the
    # tread (r = a, "whispering gallery") and k falls below it (-2.4 % at p = 6, -7.5 %
    # at p = 12 for this tire; docs/cavity.md), while p / a bounds it from below.
    if p <= 2:
        assert k0 == pytest.approx(2.0 * p / (A + B), rel=0.02)
    else:
        assert k0 < 2.0 * p / (A + B)


def test_extreme_orders_stay_finite():
    """Order p = 200 with a tiny rim (Y' overflows at k b) still gives clean roots, shapes."""
    a, b = 2.0, 0.01
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        roots = cross_product_roots(200, b, a, 3)
        assert np.all(cross_product_residual(roots, 200, b, a) < 1e-10)
        tire = TireParameters(outer_radius=a, rim_radius=b, thickness=0.015)
        modes = cavity_modes(tire, replace(GAS, outer_radius=a), 300.0, 200)
        r = np.linspace(b, a, 401)
        vals = modes.radial(r)
    assert np.all(np.isfinite(vals)) and np.all(np.isfinite(modes.norm))
    assert np.all(modes.norm > 0.0)
    # With the rim far inside the evanescent zone the roots tend to the zeros of J'_p(k a)
    # (the rigid disc); the inner wall only matters through Y'_p(k b) ~ 1e300.
    assert np.all(np.abs(jvp(200, roots * a)) < 1e-12 * np.max(np.abs(jvp(200, r * roots[0]))))


# --------------------------------------------------------------------------------------
# Frequencies
# --------------------------------------------------------------------------------------


def test_blevins_within_two_percent(default_modes):
    """D.12 (Blevins' thin-annulus estimate) vs the exact (0,1,0) mode, Table 2.1 tire."""
    exact = default_modes.freq_hz[_find(default_modes, 0, 1, 0)]
    approx = blevins_frequency(0, 1, 0, TIRE, GAS.speed_of_sound)
    # The exact mode is 216.56 Hz, D.12 gives 214.50 Hz (-0.95 %); the brief asks 2 %.
    assert approx == pytest.approx(exact, rel=0.02)
    # D.12 is exact for the axial part and the (0,0,0) mode.
    assert blevins_frequency(1, 0, 0, TIRE, 343.0) == pytest.approx(343.0 / (2 * L),
                                                                    rel=1e-14)
    assert blevins_frequency(0, 0, 0, TIRE, 343.0) == 0.0


def test_frequency_scales_with_speed_of_sound():
    """The (0,1,0) frequency is proportional to c: omega = c sqrt(k^2 + (q pi/L)^2)."""
    f1 = cavity_modes(TIRE, replace(GAS, speed_of_sound=343.0), 300.0, 2)
    f2 = cavity_modes(TIRE, replace(GAS, speed_of_sound=371.7), 300.0, 2)
    i1, i2 = _find(f1, 0, 1, 0), _find(f2, 0, 1, 0)
    # The roots k_pl do not depend on c: only rounding of one product (1e-16) remains.
    assert f2.freq_hz[i2] / f1.freq_hz[i1] == pytest.approx(371.7 / 343.0, rel=1e-12)


def test_sorted_and_complete(default_modes):
    """Static mode first, frequencies increasing, both orientations, orders in range."""
    m = default_modes
    assert m.is_static[0] and np.count_nonzero(m.is_static) == 1
    assert m.omega[0] == 0.0 and m.k_radial[0] == 0.0
    assert np.all(np.diff(m.freq_hz) >= 0.0)
    assert np.all(m.freq_hz <= 1500.0) and np.all(m.p <= 12)
    assert np.all(m.orientation[m.p == 0] == 0)
    # Every p >= 1 mode comes as a cos/sin pair of identical frequency.
    for i in np.nonzero((m.p > 0) & (m.orientation == 0))[0]:
        j = _find(m, m.q[i], m.p[i], m.l[i], 1)
        assert m.omega[j] == m.omega[i]
    assert m.labels()[:3] == ['a:q0:p0:l0:cos', 'a:q0:p1:l0:cos', 'a:q0:p1:l0:sin']
    # Independent completeness: 1500 Hz holds (0,p,0) for p <= 7, the first axial mode
    # q = 1 at c / (2 L) = 879.5 Hz, the first radial l = 1 near c / (2 (a - b)) ~ 1350 Hz.
    assert set(m.p[(m.q == 0) & (m.l == 0)]) == set(range(8))
    assert m.freq_hz[_find(m, 1, 0, 0)] == pytest.approx(343.0 / (2 * L), rel=1e-14)
    limited = cavity_modes(TIRE, GAS, 1500.0, 3, max_axial_order=0)
    assert np.all(limited.q == 0) and np.all(limited.p <= 3)


def test_thin_annulus_ring_limit():
    """As b -> a the (0,p,0) frequency tends to p c / (2 pi r_mean) (plane wave on a ring)."""
    a = A
    dev = {}
    for eps in (1e-2, 1e-3):
        b = a * (1.0 - eps)
        tire = TireParameters(outer_radius=a, rim_radius=b, thickness=0.1 * (a - b))
        modes = cavity_modes(tire, replace(GAS, outer_radius=a), 700.0, 3)
        r_mean = 0.5 * (a + b)
        for p in (1, 3):
            ring = p * GAS.speed_of_sound / (2.0 * math.pi * r_mean)
            dev[eps, p] = modes.freq_hz[_find(modes, 0, p, 0)] / ring - 1.0
    for p in (1, 3):
        # The mean radius is the symmetric point, so the error is second order in
        # eps = (a - b)/a: it shrinks by 100 for a tenfold thinner annulus (10 %:
        # the next term is O(eps^3) relative) and is below 1e-6 at eps = 1e-3.
        assert 0.0 < dev[1e-3, p] < 1e-6
        assert dev[1e-2, p] / dev[1e-3, p] == pytest.approx(100.0, rel=0.1)


# --------------------------------------------------------------------------------------
# Shapes
# --------------------------------------------------------------------------------------


def test_radial_scaling(default_modes):
    """Every mode has max |R| = 1 on [b, a] and R(a) > 0 (the stated normalisation)."""
    r = np.linspace(B, A, 4001)
    vals = default_modes.radial(r)
    peak = np.max(np.abs(vals), axis=0)
    # The maximum is located by a root of R' to ~1e-15; a 4001-point grid sees it to
    # O((dr k)^2) ~ 1e-6.
    assert np.all(peak <= 1.0 + 1e-12)
    assert np.all(peak >= 1.0 - 1e-5)
    assert np.all(default_modes.radial(A)[0] > 0.0)
    # Seed 3.2: the (0,1,0) pressure is "almost constant" over the radius (it quotes
    # 2.5 %): here R(b) / R(a) = 0.979, a 2.1 % variation.
    i = _find(default_modes, 0, 1, 0)
    assert 0.97 < default_modes.radial(B)[0, i] < 0.99


def _quadrature_gram(modes, idx, n_r=48, n_th=32, n_x=16):
    r_n, r_w = np.polynomial.legendre.leggauss(n_r)
    r = B + 0.5 * (A - B) * (r_n + 1.0)
    r_w = 0.5 * (A - B) * r_w
    x_n, x_w = np.polynomial.legendre.leggauss(n_x)
    x = 0.5 * L * (x_n + 1.0)
    x_w = 0.5 * L * x_w
    th = 2.0 * math.pi * np.arange(n_th) / n_th
    th_w = np.full(n_th, 2.0 * math.pi / n_th)
    rr, xx, tt = np.meshgrid(r, x, th, indexing='ij')
    w = (r_w * r)[:, None, None] * x_w[None, :, None] * th_w[None, None, :]
    psi = modes.shape(rr, xx, tt)[:, idx]
    return psi.T @ (psi * w.ravel()[:, None])


def test_orthogonality_and_norm(default_modes):
    """Volume quadrature of psi_i psi_j: off-diagonal ~0, diagonal equal to ``norm``."""
    m = default_modes
    idx = [_find(m, 0, 0, 0), _find(m, 0, 1, 0, 0), _find(m, 0, 1, 0, 1), _find(m, 0, 2, 0),
           _find(m, 1, 0, 0), _find(m, 1, 1, 0, 1), _find(m, 0, 0, 1), _find(m, 0, 1, 1),
           _find(m, 0, 6, 0, 1), _find(m, 1, 5, 0)]
    gram = _quadrature_gram(m, idx)
    norm = m.norm[idx]
    # Gauss-Legendre with 48 points in r and 16 in x is exact to rounding for these
    # smooth shapes (R has at most one node), the 32-point trapezoid rule is exact for
    # the periodic products (p_i + p_j <= 12 < 32): only rounding (~1e-15) remains.
    np.testing.assert_allclose(np.diag(gram), norm, rtol=1e-8)
    off = gram - np.diag(np.diag(gram))
    assert np.max(np.abs(off) / np.sqrt(np.outer(norm, norm))) < 1e-10
    # The uniform mode's norm is the cavity volume.
    assert m.norm[0] == pytest.approx(math.pi * (A * A - B * B) * L, rel=1e-14)


def test_helmholtz_and_rigid_walls(default_modes):
    """Each shape satisfies lap(psi) + (omega/c)^2 psi = 0 and dpsi/dr = 0 at r = a, b."""
    m = default_modes
    k2 = (m.omega / m.speed_of_sound) ** 2
    rng = np.random.default_rng(3)
    n = 12
    r = rng.uniform(B + 0.05 * (A - B), A - 0.05 * (A - B), n)
    x = rng.uniform(0.0, L, n)
    th = rng.uniform(0.0, 2.0 * math.pi, n)
    h_r, h_x, h_t = 1e-3 * (A - B), 1e-3 * L, 1e-3

    def d2(f, h):
        # Fourth-order central second difference; truncation h^4 k^6 / 90 < 1e-12 here.
        return (-f(-2) + 16 * f(-1) - 30 * f(0) + 16 * f(1) - f(2)) / (12 * h * h)

    psi = m.shape(r, x, th)
    d_rr = d2(lambda s: m.shape(r + s * h_r, x, th), h_r)
    d_r = (m.shape(r - 2 * h_r, x, th) - 8 * m.shape(r - h_r, x, th)
           + 8 * m.shape(r + h_r, x, th) - m.shape(r + 2 * h_r, x, th)) / (12 * h_r)
    d_xx = d2(lambda s: m.shape(r, x + s * h_x, th), h_x)
    d_tt = d2(lambda s: m.shape(r, x, th + s * h_t), h_t)
    lap = d_rr + d_r / r[:, None] + d_tt / (r[:, None] ** 2) + d_xx
    resid = lap + k2 * psi
    # Rounding of the second differences: ~5 eps |psi| / h^2 ~ 1e-7 (|psi| <= 1), against
    # (omega/c)^2 up to 755 1/m^2: a 1e-6 relative error in k would leave 1.5e-3.
    assert np.max(np.abs(resid)) < 1e-6
    # Rigid walls: dR/dr from the Bessel recurrences at r = a and r = b, scaled by k.
    k = np.maximum(m.k_radial, 1.0)
    wall = m.radial_derivative([B, A]) / k
    assert np.max(np.abs(wall)) < 1e-10
    # ... and the same by a central difference across each wall (analytic continuation).
    for r_w in (B, A):
        fd = (m.radial(r_w + h_r) - m.radial(r_w - h_r))[0] / (2 * h_r) / k
        # Truncation (h k)^2 R''' / 6 vanishes with R' at the wall only to O(h^2 k^3).
        assert np.max(np.abs(fd)) < 1e-6
    # radial_derivative agrees with the finite difference inside the cavity.
    np.testing.assert_allclose(m.radial_derivative(r),
                               (m.radial(r + h_r) - m.radial(r - h_r)) / (2 * h_r),
                               atol=1e-5 * float(np.max(m.k_radial)))


def test_axial_factor_closed_form(default_modes):
    """The closed form equals Gauss-Legendre quadrature; only m + q odd couples."""
    m = default_modes.select(default_modes.l == 0)
    orders = np.arange(1, 8)
    x_n, x_w = np.polynomial.legendre.leggauss(40)
    x = 0.5 * L * (x_n + 1.0)
    quad = (np.sin(np.outer(orders, x) * math.pi / L) * (0.5 * L * x_w)) \
        @ np.cos(np.outer(x, m.q) * math.pi / L)
    closed = m.axial_factor(orders)
    # 40-point Gauss-Legendre integrates trig products of order <= 8 to rounding.
    np.testing.assert_allclose(closed, quad, atol=1e-14)
    even = (orders[:, None] + m.q[None, :]) % 2 == 0
    assert np.all(closed[even] == 0.0)
    assert closed[0, 0] == pytest.approx(2.0 * L / math.pi, rel=1e-14)


# --------------------------------------------------------------------------------------
# Gas
# --------------------------------------------------------------------------------------


def test_gas_properties_air():
    """Dry air at 20 degC: c = 343.2 m/s, rho = 1.204 kg/m^3 (standard tables)."""
    c, rho = gas_properties(20.0)
    assert c == pytest.approx(343.2, rel=1e-3)
    assert rho == pytest.approx(1.204, rel=5e-3)
    c2, rho2 = gas_properties(20.0, gauge_pressure_pa=220000.0)
    # Ideal gas: c depends on T only, rho on p_abs / T.
    assert c2 == c
    assert rho2 / rho == pytest.approx((101325.0 + 220000.0) / 101325.0, rel=1e-14)
    assert gas_temperature_c(c) == pytest.approx(20.0, abs=1e-10)


def test_seed_cavity_frequency_round_trip():
    """The c (and gas temperature) that puts the exact (0,1,0) mode at the seed's 232.6 Hz."""
    c = speed_of_sound_for_frequency(SEED_F010_HZ, TIRE)
    modes = cavity_modes(TIRE, replace(GAS, speed_of_sound=c), 300.0, 2)
    assert modes.freq_hz[_find(modes, 0, 1, 0)] == pytest.approx(SEED_F010_HZ, rel=1e-9)
    # Independent: scale the c = 343 m/s result (frequency proportional to c).
    f343 = cavity_modes(TIRE, GAS, 300.0, 2).freq_hz[1]
    assert c == pytest.approx(343.0 * SEED_F010_HZ / f343, rel=1e-12)
    # docs/cavity.md quotes c = 368.40 m/s, air at 64.6 degC.
    assert c == pytest.approx(368.40, abs=0.005)
    assert gas_temperature_c(c) == pytest.approx(64.6, abs=0.05)


# --------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize('value', [-1.0, float('nan')], ids=['neg', 'nan'])
def test_bad_gas_parameters(value):
    """Negative or NaN c and rho raise ParameterError naming the parameter (0: derived)."""
    with pytest.raises(ParameterError, match='cavity.speed_of_sound'):
        CavityParameters(speed_of_sound=value)
    with pytest.raises(ParameterError, match='cavity.density'):
        CavityParameters(density=value)
    with pytest.raises(ParameterError, match='cavity.speed_of_sound'):
        blevins_frequency(0, 1, 0, TIRE, value)
    # Temperatures of -1 and 0 degC are valid: test NaN and below absolute zero.
    with pytest.raises(ParameterError, match='temperature_c'):
        gas_properties(value if math.isnan(value) else -300.0)
    with pytest.raises(ParameterError, match='ambient_pressure_pa'):
        gas_properties(20.0, ambient_pressure_pa=value)
    with pytest.raises(ParameterError, match='gamma'):
        gas_properties(20.0, gamma=value)


def test_bad_arguments():
    """Bad frequencies, orders and radii raise the package's errors with the name."""
    for fmax in (0.0, -5.0, float('nan'), float('inf')):
        with pytest.raises(ParameterError, match='model.cavity_fmax_hz'):
            cavity_modes(TIRE, GAS, fmax, 3)
    with pytest.raises(ParameterError, match='model.cavity_max_circ_order'):
        cavity_modes(TIRE, GAS, 500.0, -1)
    with pytest.raises(ParameterError, match='model.cavity_fmax_hz'):
        cavity_modes(TIRE, GAS, 20000.0, 200)          # would be ~1e5 modes: refused
    with pytest.raises(ParameterError, match='gauge_pressure_pa'):
        gas_properties(20.0, gauge_pressure_pa=-2e5)
    with pytest.raises(ParameterError, match='tire.rim_radius'):
        cross_product_roots(1, 0.3, 0.2, 3)
    with pytest.raises(ParameterError, match='p'):
        cross_product_roots(1.5, B, A, 3)
    with pytest.raises(ParameterError, match='l'):
        speed_of_sound_for_frequency(100.0, TIRE, 0, 0, 0)
    with pytest.raises(InputError, match='r'):
        cavity_modes(TIRE, GAS, 300.0, 1).radial([0.2, -1.0])
    with pytest.raises(InputError, match='k'):
        cross_product_residual([float('nan')], 1, B, A)
    with pytest.raises(InputError, match='axial orders'):
        cavity_modes(TIRE, GAS, 300.0, 1).axial_factor([1.5])


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------


def _tirecav(*args):
    return run_tirecav('cavity-modes', '--config', SEED_PRESET_PATH, *args)


@pytest.mark.parametrize('override,name', [
    ('cavity.speed_of_sound:=-1', 'cavity.speed_of_sound'),
    ('cavity.density:=-1', 'cavity.density'),
    ('cavity.speed_of_sound:=.nan', 'cavity.speed_of_sound'),
], ids=['c-negative', 'rho-zero', 'c-nan'])
def test_cli_bad_parameter_exits_2(override, name):
    """Bad gas parameters: exit status 2 and one line on stderr naming the parameter."""
    proc = _tirecav('-p', override)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and name in lines[0]
    assert proc.stdout == ''


def test_cli_json():
    """--json prints a parseable list sorted by frequency that matches cavity_modes."""
    proc = _tirecav('--fmax', '700', '--json')
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout)
    modes = cavity_modes(TIRE, GAS, 700.0, 12)
    assert len(rows) == len(modes)
    assert all(set(row) == {'q', 'p', 'l', 'orientation', 'freq_hz'} for row in rows)
    assert rows[0] == {'q': 0, 'p': 0, 'l': 0, 'orientation': 'cos', 'freq_hz': 0.0}
    freqs = [row['freq_hz'] for row in rows]
    assert freqs == sorted(freqs)
    # JSON carries the float exactly (repr round trip).
    np.testing.assert_array_equal(freqs, modes.freq_hz)
    assert [row['orientation'] for row in rows[1:3]] == ['cos', 'sin']


def test_cli_gas_temperature():
    """--gas-temperature sets c and rho through the ideal gas and says which were used."""
    proc = _tirecav('--fmax', '300', '--json', '--gas-temperature', '64.6',
                    '--inflation-pressure', '200000')
    assert proc.returncode == 0, proc.stderr
    c, rho = gas_properties(64.6, 200000.0)
    assert f'c = {c:.6g} m/s' in proc.stderr and f'rho = {rho:.6g}' in proc.stderr
    row = [r for r in json.loads(proc.stdout) if r['p'] == 1][0]
    # 64.6 degC is the temperature that reproduces the seed's 232.6 Hz (to 0.05 degC,
    # i.e. 0.007 % in c).
    assert row['freq_hz'] == pytest.approx(SEED_F010_HZ, rel=1e-4)
    bad = _tirecav('--gas-temperature', '-300')
    assert bad.returncode == 2 and '--gas-temperature' in bad.stderr
