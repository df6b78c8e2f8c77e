"""Tests of tirecav_core.studies and ``tirecav study``: the seed's Chapter 4 findings."""

import csv
import json
import math

from conftest import SEED, SEED_PRESET_PATH
import numpy as np
import pytest

from tirecav_cli import run_tirecav
from tirecav_core.cavity import cavity_modes, speed_of_sound_for_frequency
from tirecav_core.errors import ParameterError
from tirecav_core.secondary import FLANGED_END_CORRECTION
from tirecav_core.studies import (cavity_frequency, cavity_peak, local_maxima,
                                  quarter_wave_length, run_study, split_frequencies,
                                  STRUCTURAL_FMAX_HZ)

BASE = SEED
#: Seed Chapter 4: the cavity resonance 232.6 Hz and its quarter-wave length 0.368 m.
SEED_F010_HZ = 232.6
SEED_LENGTH_M = 0.368
#: Grids of the tests: with the structural peaks, and the cavity window alone (+-15 % of
#: f_010 = 216.6 Hz is 184.1-249.0 Hz).
GRID = np.arange(1.0, 300.0, 0.25)
WINDOW_GRID = np.arange(180.0, 255.0, 0.25)


def _seed_gas():
    c = speed_of_sound_for_frequency(SEED_F010_HZ, BASE.tire)
    return BASE.with_values({'cavity.speed_of_sound': c})


# --------------------------------------------------------------------------------------
# Figures of merit on known curves
# --------------------------------------------------------------------------------------


def test_figures_of_merit_on_two_resonances():
    """Peak, local maxima and split of |H| for two known hysteretic resonances."""
    from scipy.optimize import minimize_scalar

    def H(f):
        w = 2 * math.pi * np.asarray(f)
        total = 0.0
        for f_n, gain in ((205.0, 1.0), (238.0, 0.7)):
            wn = 2 * math.pi * f_n
            total = total + gain * wn ** 2 / (wn ** 2 * (1 + 0.02j) - w ** 2)
        return np.abs(total)

    # The true maxima of the analytic curve (each mode's tail pulls the other's peak).
    true = [minimize_scalar(lambda f: -H(f), bounds=(f_n - 2, f_n + 2), method='bounded',
                            options={'xatol': 1e-6}).x for f_n in (205.0, 238.0)]
    f = np.linspace(150.0, 300.0, 15001)                    # 0.01 Hz grid
    mag = H(f)
    f_pk, level = cavity_peak(f, mag, 220.0)
    # On the grid: within one step (0.01 Hz) and the level to (step / bandwidth)^2.
    assert f_pk == pytest.approx(true[0], abs=0.01)
    assert level == pytest.approx(float(H(true[0])), rel=1e-3)
    peaks = local_maxima(f, mag, 184.0, 253.0)
    assert np.allclose([p[0] for p in peaks], true, atol=0.01)
    assert split_frequencies(f, mag, 220.0, 221.0) == pytest.approx(tuple(true), abs=0.01)
    # One side empty: no split; a window without grid points is an error.
    assert split_frequencies(f, mag, 220.0, 250.0) is None
    with pytest.raises(ParameterError, match='cavity window'):
        cavity_peak(f, mag, 100.0)


def test_cavity_frequency_and_quarter_wave_length():
    """
    f_010 is the cavity-modes value; c / (4 f_010) is a property of the geometry alone.

    f_010 = c k_010 / (2 pi) (seed D.14), so c / (4 f_010) = pi / (2 k_010) = 0.396 m for
    the Table 2.1 cavity whatever the gas: the seed's 0.368 m = 343 / (4 x 232.6) (its
    wavelength 1.475 m) belongs to a cavity of other dimensions, not to a warmer gas.
    """
    modes = cavity_modes(BASE.tire, BASE.cavity, 400.0, 2)
    hit = (modes.q == 0) & (modes.p == 1) & (modes.l == 0)
    f_ref = modes.freq_hz[hit][0]
    assert cavity_frequency(BASE) == pytest.approx(f_ref, rel=1e-13)
    seed = _seed_gas()
    assert cavity_frequency(seed) == pytest.approx(SEED_F010_HZ, rel=1e-9)
    k010 = modes.k_radial[hit][0]
    for config in (BASE, seed):
        assert quarter_wave_length(config) == pytest.approx(math.pi / (2 * k010), rel=1e-9)
    # The seed's own numbers agree with each other (343 m/s, 232.6 Hz, 1.475 m / 4).
    assert 343.0 / (4 * SEED_F010_HZ) == pytest.approx(SEED_LENGTH_M, rel=3e-3)
    assert 1.475 / 4 == pytest.approx(SEED_LENGTH_M, rel=3e-3)
    print(f'\nc / (4 f_010) = {quarter_wave_length(BASE):.4f} m for c = 343 and '
          f'{quarter_wave_length(seed):.4f} m for c = {seed.cavity.speed_of_sound:.2f} m/s '
          f'(f_010 = 232.6 Hz); the seed: {SEED_LENGTH_M} m')


# --------------------------------------------------------------------------------------
# Length: the optimum
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize('gas', ['default', 'warm'], ids=['c343', 'c-for-232.6Hz'])
def test_length_optimum_is_the_end_corrected_quarter_wave_of_the_coupled_peak(gas):
    """
    The length of largest cavity-peak reduction is c / (4 f_b) - delta.

    f_b is the baseline's coupled cavity peak (above the rigid-cavity f_010: the shell
    stiffens the (0,1,0) mode) and delta = 8 r / (3 pi) the mouth's end correction; the
    seed's c / (4 f_010) (4.14) has neither, so the optimum lies below it (printed).
    """
    config = BASE if gas == 'default' else _seed_gas()
    l_qw = quarter_wave_length(config)
    values = l_qw * np.linspace(0.90, 0.98, 5)
    grid = WINDOW_GRID * cavity_frequency(config) / cavity_frequency(BASE)
    result = run_study('length', config, 'free', grid, values)
    best = result.optimum()
    c = config.cavity.speed_of_sound
    delta = FLANGED_END_CORRECTION * config.secondary_cavities.radius
    l_star = c / (4.0 * result.baseline.peak_hz) - delta
    red = result.reductions_db()
    print(f'\n{gas} gas: f_010 = {result.f010_hz:.2f} Hz, baseline peak '
          f'{result.baseline.peak_hz:.2f} Hz; optimum L = {best["value"]:.4f} m '
          f'({best["reduction_db"]:.2f} dB); c / (4 f_010) = {l_qw:.4f} m '
          f'({100 * (best["value"] / l_qw - 1):+.2f} %); c / (4 f_b) - delta = '
          f'{l_star:.4f} m ({100 * (best["value"] / l_star - 1):+.2f} %); reductions '
          f'{np.round(red, 2)} dB at {np.round(values, 4)} m')
    # A tuned absorber of mass ratio mu is best tuned to f_b / (1 + mu) (Den Hartog,
    # *Mechanical Vibrations*, 1956, sec. 3.3); mu ~ 1 % here, and the parabola through a
    # 2 % grid locates the optimum to a fraction of the grid: 1.5 %.
    assert best['value'] == pytest.approx(l_star, rel=0.015)
    # The sweep brackets the optimum (interior maximum) and every length helps.
    assert 0 < int(np.argmax(red)) < len(values) - 1
    assert np.all(red > 10.0)


# --------------------------------------------------------------------------------------
# Radius: the split
# --------------------------------------------------------------------------------------


def test_split_brackets_the_cavity_peak_and_grows_with_radius():
    """
    Tuned tubes split the cavity peak in two; the split grows like r (DVA: sqrt(mu)).

    Each tube is tuned to the baseline peak (L = c / (4 f_b) - delta(r)). The absorber
    mass ratio is proportional to the mouth area, so the split of a tuned absorber,
    ``f_b sqrt(mu)`` to first order (Den Hartog, sec. 3.2), grows like r.
    """
    radii = (0.005, 0.01, 0.02, 0.03)
    result = run_study('radius', BASE, 'free', WINDOW_GRID, radii, tuned=True)
    f_b = result.baseline.peak_hz
    widths = []
    for r, curve in zip(radii, result.curves):
        lo, hi = curve.split_hz
        assert lo < f_b < hi
        if r >= 0.01:
            assert lo < result.f010_hz < hi
        widths.append(hi - lo)
    widths = np.array(widths)
    print(f'\nbaseline peak {f_b:.2f} Hz, f_010 {result.f010_hz:.2f} Hz; splits '
          f'{[tuple(round(x, 2) for x in c.split_hz) for c in result.curves]} Hz; widths '
          f'{np.round(widths, 2)} Hz; width / r {np.round(widths / np.array(radii), 0)} '
          f'Hz/m; reductions {np.round(result.reductions_db(), 2)} dB')
    assert np.all(np.diff(widths) > 0.0)
    # Linear in r to 10 %: the first-order split ignores the damping and the higher
    # cavity modes (measured spread 6 %).
    ratio = widths / np.array(radii)
    assert ratio.max() / ratio.min() < 1.10


# --------------------------------------------------------------------------------------
# Screens and angles
# --------------------------------------------------------------------------------------


def test_open_area_barely_matters():
    """Perforate POA 15, 20, 25 %: cavity-region peak levels within 1.5 dB (seed 4.8)."""
    result = run_study('open-area', BASE, 'free', WINDOW_GRID)
    levels = np.array([c.peak_level for c in result.curves])
    spread = 20 * np.log10(levels.max() / levels.min())
    summary = result.summary()
    td = [s['time_domain_peak_change_db'] for s in summary['settings']]
    td_max = [s['time_domain_max_change_db'] for s in summary['settings']]
    print(f'\nPOA {[c.value for c in result.curves]}: reductions '
          f'{np.round(result.reductions_db(), 2)} dB, spread {spread:.2f} dB; constant '
          f'(tuning-frequency) resistance changes the peak by {np.round(td, 3)} dB, '
          f'|F_z| in the window by at most {np.round(td_max, 3)} dB')
    assert spread < 1.5
    assert np.all(result.reductions_db() > 10.0)
    # The time-domain form (R at c / (4 L)) is a small approximation at the peak.
    assert np.all(np.abs(td) < 0.5)


def test_tubes_at_45_135_still_work():
    """
    Tubes at 45/135 deg lower the cavity peak by >= 6 dB; 0/90 is printed beside it.

    Both pairs have ``sum_j cos^2(th_j) = 1``: the (0,1,0) cos mode sees the same total
    absorber, so the two reductions differ only through the other modes (< 1 dB).
    """
    result = run_study('angle', BASE, 'free', WINDOW_GRID)
    red = dict(zip([c.label for c in result.curves], result.reductions_db()))
    print(f'\ncavity-peak reduction: 0/90 {red["0/90"]:.2f} dB, 45/135 {red["45/135"]:.2f} '
          'dB')
    assert red['45/135'] >= 6.0
    assert abs(red['0/90'] - red['45/135']) < 1.0


# --------------------------------------------------------------------------------------
# Acoustic damping
# --------------------------------------------------------------------------------------


def test_acoustic_damping_lowers_the_cavity_peak_only():
    """
    Loss factors 0, 0.01, 0.03 lower the cavity peak monotonically; structural peaks stay.

    Structural peaks: the local maxima of |F_z| below 150 Hz. At eta_A = 0.01 they move
    less than 0.5 dB. The acoustic loss reaches them through the quasi-static cavity
    stiffness, to first order in eta_A: the 0.03 change is three times the 0.01 one.
    """
    result = run_study('damping', BASE, 'free', GRID)
    red = result.reductions_db()
    change = result.structural_change_db()
    print(f'\ncavity-peak reduction {np.round(red, 2)} dB at eta_A '
          f'{[c.value for c in result.curves]}; structural peaks below '
          f'{STRUCTURAL_FMAX_HZ:g} Hz at {[round(p[0], 1) for p in result.baseline.structural]}'
          f' Hz change by {np.round(change, 3)} dB')
    assert red[0] == pytest.approx(0.0, abs=1e-9)    # eta 0 is the baseline
    assert 0.0 < red[1] < red[2]
    assert result.baseline.structural
    assert abs(change[1]) < 0.5
    # First order in eta: 10 % covers the second-order term (eta^2 ~ 1e-3 relative).
    assert change[2] / change[1] == pytest.approx(3.0, rel=0.1)


def test_uncoupled_viscous_form_of_the_acoustic_loss_lowers_the_cavity_peak():
    """
    The per-coordinate viscous form of eta_A = 0.03 lowers the cavity peak by f_pk / f_010.

    ``viscous_equivalent('uncoupled')`` puts ``c = eta K / omega_k`` on each coordinate:
    equal dissipation at the coordinate's own (uncoupled) frequency. The coupled peak sits
    at f_pk > f_010, where the viscous loss is ``eta f_pk / f_010``: the peak falls by
    ``20 log10(f_pk / f_010)``
    (model-notes item 8: the difference from the hysteretic form at the resonance).
    """
    from dataclasses import replace as dc_replace

    from tirecav_core.model import build_model
    from tirecav_core.studies import SpindleResponse
    cfg = BASE.with_values({'controls.acoustic_damping.enabled': True,
                            'controls.acoustic_damping.loss_factor': 0.03})
    system = build_model(cfg, 'free').system
    f010 = cavity_frequency(cfg)
    peaks = []
    for s in (system, system.viscous_equivalent('uncoupled')):
        r = SpindleResponse(dc_replace(s))
        mag = np.abs(r(GRID)[:, 0])
        f_pk, _ = cavity_peak(GRID, mag, f010)
        peaks.append(r.refine(f_pk, 0.25))
    change = 20 * np.log10(peaks[1][1] / peaks[0][1])
    predicted = -20 * np.log10(peaks[0][0] / f010)
    print(f'\neta_A = 0.03: viscous-equivalent cavity peak {change:+.4f} dB against the '
          f'hysteretic one; -20 log10(f_pk / f_010) = {predicted:+.4f} dB')
    # 0.05 dB: the structural modes' own viscous conversion and O(eta^2) terms.
    assert change == pytest.approx(predicted, abs=0.05)


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------


def _tirecav(*args):
    return run_tirecav('study', *args[:1], '--config', SEED_PRESET_PATH, *args[1:])


def test_cli_study_writes_png_csv_json(tmp_path):
    """``tirecav study damping`` writes the three files; the JSON matches run_study."""
    proc = _tirecav('damping', '--fmin', '100', '--fmax', '300', '--df', '0.5', '--out',
                    str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    for ext in ('.png', '.csv', '.json'):
        assert (tmp_path / ('damping_free' + ext)).stat().st_size > 0
    data = json.loads((tmp_path / 'damping_free.json').read_text())
    assert data['study'] == 'damping' and len(data['settings']) == 3
    assert [s['value'] for s in data['settings']] == [0.0, 0.01, 0.03]
    grid = 100.0 + 0.5 * np.arange(401)
    ref = run_study('damping', BASE, 'free', grid).summary()
    for got, want in zip(data['settings'], ref['settings']):
        # Same computation in another process: equal to round-off.
        assert got['reduction_db'] == pytest.approx(want['reduction_db'], rel=1e-9,
                                                    abs=1e-12)
    with open(tmp_path / 'damping_free.csv', newline='') as f:
        rows = list(csv.reader(f))
    assert rows[0][:3] == ['freq_hz', 'baseline_fz_abs', 'baseline_mx_abs']
    assert len(rows) == 402
    assert 'reduction' in proc.stdout


@pytest.mark.parametrize('args,name', [
    (['length', '--values', '0.3,abc'], '--values'),
    (['length', '--fmax', '200'], 'freq_hz'),
    (['length', '--tuned'], '--tuned'),
    (['radius', '-p', 'controls.secondary_cavities.length:=0'],
     'controls.secondary_cavities.length'),
    (['open-area', '--values', '0.2,1.5'], 'controls.secondary_cavities.screen.open_area'),
], ids=['values-not-numbers', 'window-not-covered', 'tuned-not-radius', 'length-0',
        'poa-above-1'])
def test_cli_study_bad_input_exits_2(args, name, tmp_path):
    """Bad settings: exit status 2, one line on stderr naming what was wrong."""
    proc = _tirecav(*args, '--out', str(tmp_path))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and name in lines[0], proc.stderr
