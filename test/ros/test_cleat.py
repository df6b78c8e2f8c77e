"""`tirecav cleat`: the cleat run's bag, replayed loads and spectra, against the model."""

import os

import numpy as np
import pytest

from tirecav_core.enveloping import CamParameters, cams
from tirecav_core.model import build_model
from tirecav_core.parameters import ModelConfig
from tirecav_ros import bags
from tirecav_ros.cli import main
from tirecav_ros.cli.cmd_cleat import cleat_profile

#: The seed's tire: its simulator builds in about a second; cavity peak near 220 Hz.
SEED_YAML = os.path.join(os.path.dirname(__file__), '..', '..', 'config',
                         'seed_molisani_2004.yaml')
RATE, DURATION, KMH = 5000.0, 1.0, 60.0


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    """Run the cleat 10 mm x 20 mm at 60 km/h once; return its output directory."""
    out = tmp_path_factory.mktemp('cleat') / 'run'
    assert main(['cleat', '--height', '0.01', '--length', '0.02', '--speed-kmh', str(KMH),
                 '--duration', str(DURATION), '--rate-hz', str(RATE), '--config',
                 SEED_YAML, '--out', str(out), '--quiet']) == 0
    return out


def _csv(path):
    return np.genfromtxt(path, delimiter=',', names=True, dtype=None, encoding='utf-8')


def _spectrum_close(got, x):
    """Check a CSV spectrum against |rfft(x)| dt to the CSV's 10 significant digits."""
    # each written value is within 5e-10 of itself (relative), so a line of the sum
    # sum x_i e^(-i ...) dt moves by at most n 5e-10 max|x| dt, plus its own rounding
    bound = x.size * 5e-10 * np.max(np.abs(x)) / RATE
    want = np.abs(np.fft.rfft(x)) / RATE
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=bound)


def test_input_bag_holds_the_cams_effective_height(run):
    """road_height is the cams' height over the cleat profile; the hub is held."""
    inp = bags.read_inputs(str(run / 'input_bag'))
    speed = KMH / 3.6
    s, z = cleat_profile(0.01, 0.02, 0.5, DURATION * speed, speed / RATE)
    cfg = ModelConfig.from_yaml(SEED_YAML)
    want = cams(s, z, CamParameters.from_config(cfg)).height
    np.testing.assert_allclose(inp.road, want, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(inp.hub, 0.0)
    np.testing.assert_array_equal(inp.stamp_ns, np.arange(want.size) * 200_000)  # 5 kHz
    # the cams' total rise: the cleat's height is not reached by the average of two cams
    assert 0.0 < want.max() < 0.01


def test_replayed_fz_matches_the_frequency_domain_model_and_its_cavity_peak(run):
    """
    The replay (time-domain state-space) against the FRF of the same model.

    Independent solver: ``F_z = irfft(H_fz,road W)`` with the viscous-equivalent FRF (the
    damping the time domain uses) on a grid padded to 8 records (the cavity ring-down,
    tau = 0.85 s, has decayed to e^-9 before it could wrap round). Both are compared below
    500 Hz (the same zero-phase spectral cut applied to both records): above, the replay
    replaces the modes beyond reduction.fmax_hz by their static correction and the FRF
    does not, and the cleat's edges excite them. Measured 0.3 %; 1 % is the bound (the
    cubic hold's error at 500 Hz and 5 kHz is (f / f_s)^4 ~ 1e-4 and the reduction's band
    error BAND_RTOL = 1e-5 of the scale, so 1 % leaves the cut's leakage of the differing
    content above 1 kHz). The largest line of the F_z spectrum in 190-260 Hz is the
    cavity resonance: within one frequency bin (1 / T = 1 Hz) of the peak of |H_fz,road|.
    """
    spindle = _csv(run / 'spindle.csv')
    road = _csv(run / 'effective_road.csv')
    fz = spindle['fz_n']
    w = road['height_m']
    system = build_model(ModelConfig.from_yaml(SEED_YAML), 'deformed').system
    visc = system.viscous_equivalent()
    n = w.size
    nfft = 8 * n
    freq = np.fft.rfftfreq(nfft, 1.0 / RATE)
    freq[0] = 1e-3 * freq[1]
    H = visc.frf(freq, inputs=['road'], outputs=['fz'])[:, 0, 0]
    pred = np.fft.irfft(H * np.fft.rfft(w, nfft), nfft)[:n]

    def below(x, f_cut=500.0):
        X = np.fft.rfft(x, 2 * n)
        X[np.fft.rfftfreq(2 * n, 1.0 / RATE) > f_cut] = 0.0
        return np.fft.irfft(X, 2 * n)[:n]

    err = np.max(np.abs(below(fz) - below(pred))) / np.max(np.abs(below(pred)))
    assert err < 0.01, err
    spec = _csv(run / 'spectra.csv')
    f, a = spec['freq_hz'], spec['fz_n_per_hz']
    _spectrum_close(a, fz)
    band = (f >= 190.0) & (f <= 260.0)
    f_line = f[band][np.argmax(a[band])]
    fine = np.arange(190.0, 260.0, 0.05)
    f_res = fine[np.argmax(np.abs(system.frf(fine, inputs=['road'], outputs=['fz'])))]
    assert abs(f_line - f_res) <= 1.0 / DURATION
    assert (run / 'spindle.png').stat().st_size > 10_000


def test_fore_aft_force_includes_the_slope(run):
    """F_x in the spectra is the replay's plus the slope's part; the slope part is real."""
    spindle = _csv(run / 'spindle.csv')
    spec = _csv(run / 'spectra.csv')
    fx = spindle['fx_n'] + spindle['fx_slope_n']
    _spectrum_close(spec['fx_n_per_hz'], fx)
    # the vertical inputs give no F_x (symmetric patch); the slope does
    assert np.max(np.abs(spindle['fx_n'])) < 1e-6 * np.max(np.abs(spindle['fx_slope_n']))
    assert np.max(np.abs(spindle['fx_slope_n'])) > 100.0


@pytest.mark.parametrize('extra, match', [
    (['--height', '-0.01'], '--height'),
    (['--height', '0.01', '--length', '0'], '--length'),
    (['--height', '0.01', '--duration', '0.01'], '--duration'),
], ids=['negative-height', 'zero-length', 'too-short'])
def test_bad_input_is_one_line(tmp_path, capsys, extra, match):
    """Bad values: exit 2 and one line naming the option; nothing written."""
    args = ['cleat', '--length', '0.02', '--speed-kmh', '60', '--out', str(tmp_path / 'o')]
    capsys.readouterr()
    assert main(args + extra) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert not (tmp_path / 'o').exists()


def test_previous_run_is_not_overwritten(run, capsys):
    """An --out that holds a run is refused."""
    capsys.readouterr()
    assert main(['cleat', '--height', '0.01', '--length', '0.02', '--speed-kmh', '60',
                 '--out', str(run), '--config', SEED_YAML]) == 2
    assert 'previous run' in capsys.readouterr().err
