"""`tirecav cleat`: the cleat run's bag, replayed loads and spectra, against the model."""

import os

import numpy as np
import pytest

from tirecav_core.enveloping import CamParameters, cams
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


@pytest.fixture(scope='module')
def rolling_system(run):
    """
    Return the frequency-domain system of the replay's model: the seed at 60 km/h.

    The bag's joint velocity times the rolling radius is the cleat's speed, on the speed
    grid (60 km/h is a multiple of 5 km/h): the replay runs the rolling tire. Its damping
    is the time domain's: the loss factors mapped onto viscous damping at the standing
    tire's modes, on the material's rate (``SpeedFamily``, docs/time-domain.md 4b), plus
    the gyroscopic and centrifugal terms (``SpeedForm.viscous_at_speed``), solved
    directly per frequency.
    """
    from tirecav_core.rolling import SpeedForm
    form = SpeedForm.build(ModelConfig.from_yaml(SEED_YAML), 'deformed')
    speed = round(KMH / 3.6 * 1000.0) / 1000.0                         # mm/s grid key
    inp = bags.read_inputs(str(run / 'input_bag'))
    # (differences of the distance: its round-off, 1e-15 of 16.7 m over 3.3 mm a sample)
    np.testing.assert_allclose(inp.wheel_rate * form.rolling_radius, KMH / 3.6, rtol=1e-9)
    return form.viscous_at_speed(speed)


def _predict(system, output, w):
    """Return ``irfft(H_output,road W)`` of the road record w (8 records of padding)."""
    n = w.size
    nfft = 8 * n
    freq = np.fft.rfftfreq(nfft, 1.0 / RATE)
    freq[0] = 1e-3 * freq[1]
    H = system.frf(freq, inputs=['road'], outputs=[output])[:, 0, 0]
    return np.fft.irfft(H * np.fft.rfft(w, nfft), nfft)[:n]


def _below(x, f_cut=500.0):
    """Return x with its spectrum above f_cut removed (zero phase)."""
    n = x.size
    X = np.fft.rfft(x, 2 * n)
    X[np.fft.rfftfreq(2 * n, 1.0 / RATE) > f_cut] = 0.0
    return np.fft.irfft(X, 2 * n)[:n]


def test_replayed_fz_matches_the_frequency_domain_model_and_its_cavity_peak(
        run, rolling_system):
    """
    The replay (time-domain state-space) against the FRF of the same model.

    Independent solver: ``F_z = irfft(H_fz,road W)`` with the FRF of the rolling tire
    and the time domain's damping (``rolling_system``) on a grid padded to 8 records (the
    cavity ring-down, tau = 0.85 s, has decayed to e^-9 before it could wrap round).
    Both are compared below
    500 Hz (the same zero-phase spectral cut applied to both records): above, the replay
    replaces the modes beyond reduction.fmax_hz by their static correction and the FRF
    does not, and the cleat's edges excite them. Measured 0.3 %; 1 % is the bound (the
    cubic hold's error at 500 Hz and 5 kHz is (f / f_s)^4 ~ 1e-4 and the reduction's band
    error BAND_RTOL = 1e-5 of the scale, so 1 % leaves the cut's leakage of the differing
    content above 1 kHz; the standing tire's basis at speed adds 1e-3 of the frequencies at
    most, test_rolling.py). The largest line of the F_z spectrum in 190-260 Hz is a
    cavity resonance (the pair at f_c -+ f_rot): within one frequency bin (1 / T = 1 Hz)
    of the peak of |H_fz,road|.
    """
    spindle = _csv(run / 'spindle.csv')
    road = _csv(run / 'effective_road.csv')
    fz = spindle['fz_n']
    pred = _predict(rolling_system, 'fz', road['height_m'])
    err = np.max(np.abs(_below(fz) - _below(pred))) / np.max(np.abs(_below(pred)))
    assert err < 0.01, err
    spec = _csv(run / 'spectra.csv')
    f, a = spec['freq_hz'], spec['fz_n_per_hz']
    _spectrum_close(a, fz)
    band = (f >= 190.0) & (f <= 260.0)
    f_line = f[band][np.argmax(a[band])]
    fine = np.arange(190.0, 260.0, 0.05)
    f_res = fine[np.argmax(np.abs(rolling_system.frf(fine, inputs=['road'],
                                                     outputs=['fz'])))]
    assert abs(f_line - f_res) <= 1.0 / DURATION
    assert (run / 'spindle.png').stat().st_size > 10_000


def test_fore_aft_force_includes_the_slope(run, rolling_system):
    """
    F_x in the spectra is the replay's plus the slope's part; the slope part is real.

    Standing, the vertical inputs give no F_x (symmetric patch); rolling, the gyroscopic
    coupling of the band's vertical and fore-aft motion does: the replay's F_x is the
    rolling tire's ``H_fx,road`` (the same solver and bound as F_z, on the scale of the
    force group, as the reduction's errors are stated: F_x is a fraction of F_z here,
    and the standing tire's basis at speed errs by 2e-3 of that scale at most).
    """
    spindle = _csv(run / 'spindle.csv')
    spec = _csv(run / 'spectra.csv')
    fx = spindle['fx_n'] + spindle['fx_slope_n']
    _spectrum_close(spec['fx_n_per_hz'], fx)
    w = _csv(run / 'effective_road.csv')['height_m']
    pred = _predict(rolling_system, 'fx', w)
    scale = np.max(np.abs(_below(_predict(rolling_system, 'fz', w))))
    err = np.max(np.abs(_below(spindle['fx_n']) - _below(pred))) / scale
    assert err < 0.01, err
    assert np.max(np.abs(pred)) > 0.01 * scale         # rolling: F_x from the height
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


def test_the_replay_with_the_slope_input_is_the_frequency_domain_slope_response(run, tmp_path):
    """
    The time-domain slope input (``-p contact.slope_input:=true``) against the FRF.

    The cleat's input bag carries the cams' slope as /road_slope; a bag of that slope on
    a flat road (the same joints and stamps, heights zero) replayed with the slope input
    is the engine's response to beta alone. Independent solver: ``irfft(H B)`` with the
    FRF of the rolling tire built with ``road_slope=True`` and the time domain's damping
    (``SpeedForm.viscous_at_speed``), as for F_z: below 500 Hz, on the scale of each
    channel, 1 % (the bound of the F_z test and its reasons; measured 8e-5). The
    difference of two replays, with and without the slope, is not used: the two variants
    are reduced apart, and their height responses' differences would enter the slope
    part. The cleat's own
    ``fx_slope_n`` (the complex-stiffness FRF) differs from both by the damping models
    (the time domain's viscous equivalent against the complex stiffness: 1.4-3 % of a
    channel group on the default, ``validation.speed_time_domain_errors``), not checked
    here.
    """
    from tirecav_core.rolling import SpeedForm
    inp = bags.read_inputs(str(run / 'input_bag'))
    beta = inp.slope
    # (the CSV's 10 significant digits)
    np.testing.assert_allclose(beta, _csv(run / 'effective_road.csv')['slope_rad'],
                               rtol=0, atol=1e-9 * np.abs(beta).max())
    flat = tmp_path / 'flat'
    bags.write_input_bag(str(flat), inp.stamp_ns, np.zeros(beta.size),
                         wheel_angle=inp.wheel_angle, wheel_rate=inp.wheel_rate,
                         slope=beta)
    out = tmp_path / 'sloped'
    assert main(['replay', str(flat), '--out', str(out / 'bag'), '--csv',
                 str(out / 'w.csv'), '--config', SEED_YAML, '-p',
                 'contact.slope_input:=true', '--quiet']) == 0
    sloped = _csv(out / 'w.csv')
    form = SpeedForm.build(ModelConfig.from_yaml(SEED_YAML), 'deformed', road_slope=True)
    system = form.viscous_at_speed(round(KMH / 3.6 * 1000.0) / 1000.0)
    n = beta.size
    freq = np.fft.rfftfreq(8 * n, 1.0 / RATE)
    freq[0] = 1e-3 * freq[1]
    H = system.frf(freq, inputs=['road-slope'], outputs=['fx', 'my'])[:, :, 0]
    B = np.fft.rfft(beta, 8 * n)
    for k, name in enumerate(('fx_n', 'my_nm')):
        pred = _below(np.fft.irfft(H[:, k] * B, 8 * n)[:n])
        err = np.max(np.abs(_below(sloped[name]) - pred)) / np.max(np.abs(pred))
        assert err < 0.01, (name, err)
