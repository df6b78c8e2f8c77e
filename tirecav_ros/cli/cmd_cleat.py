"""
``tirecav cleat``: the cleat run, the standard validation run of tire models.

A rectangular cleat (``--height H``, ``--length L`` along the road) on a flat road,
driven over at ``--speed-kmh V`` with the hub held (a drum or a fixed-axle test rig).
The profile (flat run-in, cleat, flat run-out) is enveloped by the tire's tandem cams
(:mod:`tirecav_core.enveloping`; ``--enveloping`` as ``tirecav road``), sampled in time at
``--rate-hz`` and written to ``DIR``:

- ``input_bag/``: ``road_height`` (the effective height w), ``road_slope`` (beta, the
  cams only), ``hub_displacement`` (zeros) and ``joint_states`` (rolling without slip),
  as ``tirecav road`` writes them;
- ``output_bag/`` and ``replay.csv``: the bag replayed by ``tirecav replay`` (the same
  code: :func:`tirecav_ros.cli.cmd_replay.run`), the six wrench components;
- ``effective_road.csv``: t, distance, raw profile, effective height w and slope beta;
- ``spindle.csv``: the replayed wrench plus ``fx_slope``, ``my_slope``, ``mz_slope``, the
  response of the linear model to the effective slope (input ``road-slope`` of
  :func:`tirecav_core.model.build_model`, by its frequency response with the complex
  stiffness, superposed on the height-only replay; ``tirecav replay input_bag -p
  contact.slope_input:=true`` gives it in the time domain instead);
- ``spectra.csv`` and ``spindle.png``: time histories and amplitude spectra
  ``|X(f)| = |sum x_i e^(-2 pi i f t_i)| dt`` [N/Hz, N m/Hz] of F_z, of F_x and of M_y
  (both with their slope part), the cavity band 190-260 Hz marked.
"""

import argparse
import os

from tirecav_core.errors import InputError, ParameterError
from tirecav_ros.cli.common import (add_config_args, add_drive_args, add_enveloping_args,
                                    describe_enveloping, enveloping_choice, load_config)
from tirecav_ros.cli.progress import add_quiet_arg

#: The cavity band marked on the spectra [Hz] (docs/cavity.md: about 200-240 Hz).
CAVITY_BAND_HZ = (190.0, 260.0)


def register(subparsers) -> None:
    """Add the ``cleat`` subcommand."""
    parser = subparsers.add_parser(
        'cleat', help='drive over a rectangular cleat: input bag, spindle loads, spectra',
        description='A rectangular cleat on a flat road at constant speed, hub held: '
                    'writes the input bag, replays it and writes the spindle time '
                    'histories and their spectra (CSV and PNG).')
    parser.add_argument('--height', required=True, type=float, metavar='H',
                        help='cleat height [m], e.g. 0.01')
    parser.add_argument('--length', required=True, type=float, metavar='L',
                        help='cleat length along the road [m], e.g. 0.02')
    add_drive_args(parser, duration=2.0, rate_hz=5000.0,
                   duration_help='length of the run [s] (default 2; the cavity ring-down '
                                 'lasts about a second)')
    parser.add_argument('--out', default='cleat', metavar='DIR',
                        help='output directory, created; must not hold a previous run '
                             '(default ./cleat)')
    parser.add_argument('--run-in', type=float, default=0.5, metavar='M',
                        help='flat road before the cleat [m] (default 0.5, beyond the '
                             "cams' reach)")
    add_enveloping_args(parser)
    add_config_args(parser)
    add_quiet_arg(parser)
    parser.set_defaults(func=run)


def _check(name: str, value: float, low: float = 0.0, high: float = float('inf')) -> float:
    import math
    if not (math.isfinite(value) and low < value <= high):
        raise ParameterError(name, f'expected a value in ({low:g}, {high:g}], got {value}')
    return float(value)


def cleat_profile(height: float, length: float, run_in: float, total: float, dx: float):
    """
    Return (distance, elevation) of a flat road with a rectangular cleat [m].

    The cleat occupies ``run_in <= s < run_in + length``; samples every ``dx`` from 0 to
    ``total`` (exclusive).
    """
    import numpy as np
    s = dx * np.arange(int(round(total / dx)))
    z = np.where((s >= run_in) & (s < run_in + length), height, 0.0)
    return s, z


def slope_response(config, t, slope):
    """
    Return the wrench [N, N m] of the effective slope, shape (N, 6).

    The linear model's response to ``road-slope``: ``irfft(H(f) B(f))`` with the model's
    FRF (complex-modulus damping, ``AssembledSystem.frf``) on a grid padded to twice the
    record, so that the response does not wrap round into it (the small non-causal part
    of hysteretic damping lands in the discarded half).
    """
    import numpy as np

    from tirecav_core.model import build_model
    n = t.size
    if not np.any(slope):
        return np.zeros((n, 6))             # rectangular or no enveloping: no slope
    dt = float(t[1] - t[0])
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    freq = np.fft.rfftfreq(nfft, dt)
    freq[0] = 1e-3 * freq[1]        # the static limit, without the 0 Hz singularity
    system = build_model(config, 'deformed', road_slope=True).system
    H = system.frf(freq, inputs=['road-slope'])[:, :, 0]          # (nf, 6)
    B = np.fft.rfft(slope, nfft)
    return np.fft.irfft(H * B[:, None], nfft, axis=0)[:n]


def amplitude_spectrum(x, dt):
    """Return (freq [Hz], |X(f)| dt) of a record: the transient's Fourier transform."""
    import numpy as np
    return np.fft.rfftfreq(x.size, dt), np.abs(np.fft.rfft(x)) * dt


def run(args: argparse.Namespace) -> int:
    """Build the profile, write the bag, replay it, write the spectra."""
    import numpy as np

    from tirecav_core import road
    from tirecav_core.enveloping import envelope_profile
    from tirecav_ros import bags
    from tirecav_ros.cli import build_parser
    from tirecav_ros.cli import cmd_replay
    from tirecav_ros.cli.common import write_csv

    config = load_config(args)
    h = _check('--height', args.height, high=0.1)
    length = _check('--length', args.length, high=2.0)
    speed = _check('--speed-kmh', args.speed_kmh, high=400.0) / 3.6
    rate = _check('--rate-hz', args.rate_hz, high=1e6)
    duration = _check('--duration', args.duration, high=600.0)
    run_in = _check('--run-in', args.run_in, low=-1e-300, high=1e4)
    model, cams, win = enveloping_choice(args, config)
    if cams is not None and not h < cams.semi_height:
        raise ParameterError('--height', f'must be below the cam height b_e '
                             f'{cams.semi_height:g} m, got {h:g} m')
    total = duration * speed
    if not run_in + length < total:
        raise ParameterError('--duration', f'{duration:g} s at {args.speed_kmh:g} km/h '
                             f'cover {total:.3g} m: the run-in and the cleat need more')
    n = int(round(duration * rate))
    if n < 64 or n > 50_000_000:
        raise ParameterError('--rate-hz', f'duration x rate gives {n} samples; expected '
                             '64 to 5e7')
    out = os.path.abspath(args.out)
    names = ('input_bag', 'output_bag', 'replay.csv', 'effective_road.csv', 'spindle.csv',
             'spectra.csv', 'spindle.png')
    clash = [p for p in names if os.path.exists(os.path.join(out, p))]
    if clash:
        raise InputError(f'{out}: holds a previous run ({", ".join(clash)}); choose '
                         'another --out')
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        raise InputError(f'cannot create {out}: {exc.strerror}') from None

    t = np.arange(n) / rate
    s, z = cleat_profile(h, length, run_in, total, speed / rate)
    s, z = s[:n], z[:n]
    raw = road.RoadProfile(t=t, z=z, distance=s, speed_mps=speed)
    prof, eff = envelope_profile(raw, model, cams, win)
    from tirecav_core.model import rolling_radius_of
    r_e = rolling_radius_of(config)             # the node's: the static contact's depth
    angle = road.wheel_angle(prof.distance, r_e)
    in_bag = os.path.join(out, 'input_bag')
    # the joint velocity sets the replay's speed: the tire turns at speed / r_e
    bags.write_input_bag(in_bag, bags.seconds_to_ns(t), prof.z, wheel_angle=angle,
                         wheel_rate=road.wheel_rate(t, prof.distance, r_e),
                         write_hub=True, wheel_joint=config.values['wheel_joint'],
                         slope=eff.slope if np.any(eff.slope) else None)
    print(f'cleat {1e3 * h:g} mm x {1e3 * length:g} mm at {args.speed_kmh:g} km/h: '
          f'{n} samples at {rate:g} Hz over {total:.3f} m')
    print(describe_enveloping(model, cams, win, prof.z, eff.slope))
    write_csv(os.path.join(out, 'effective_road.csv'),
              {'t_s': t, 'distance_m': s, 'z_raw_m': z, 'height_m': eff.height,
               'slope_rad': eff.slope})

    replay_argv = ['replay', in_bag, '--out', os.path.join(out, 'output_bag'),
                   '--csv', os.path.join(out, 'replay.csv')]
    if args.config:
        replay_argv += ['--config', args.config]
    for p in args.params:
        replay_argv += ['-p', p]
    if args.quiet:
        replay_argv.append('--quiet')
    status = cmd_replay.run(build_parser().parse_args(replay_argv))
    data = np.genfromtxt(os.path.join(out, 'replay.csv'), delimiter=',', names=True,
                         dtype=None, encoding='utf-8')
    keys = ('fx_n', 'fy_n', 'fz_n', 'mx_nm', 'my_nm', 'mz_nm')
    wrench = np.column_stack([np.asarray(data[k], dtype=float) for k in keys])
    if wrench.shape[0] != n:
        raise InputError(f'the replay published {wrench.shape[0]} of {n} samples')
    extra = slope_response(config, t, eff.slope)
    cols = {'t_s': t}
    cols.update({k: wrench[:, i] for i, k in enumerate(keys)})
    cols.update({'fx_slope_n': extra[:, 0], 'my_slope_nm': extra[:, 4],
                 'mz_slope_nm': extra[:, 5]})
    write_csv(os.path.join(out, 'spindle.csv'), cols)

    dt = 1.0 / rate
    series = {'fz_n': wrench[:, 2], 'fx_n': wrench[:, 0] + extra[:, 0],
              'my_nm': wrench[:, 4] + extra[:, 4]}
    spectra = {}
    for k, x in series.items():
        freq, spectra[k] = amplitude_spectrum(x, dt)
    write_csv(os.path.join(out, 'spectra.csv'),
              {'freq_hz': freq, **{f'{k}_per_hz': v for k, v in spectra.items()}})
    _plot(os.path.join(out, 'spindle.png'), t, series, freq, spectra, args)
    band = (freq >= CAVITY_BAND_HZ[0]) & (freq <= CAVITY_BAND_HZ[1])
    for k in ('fz_n', 'fx_n'):
        i = np.flatnonzero(band)[np.argmax(spectra[k][band])]
        print(f'{k[:2].upper()}: peak {np.max(np.abs(series[k])):.4g} N; largest spectral '
              f'line in {CAVITY_BAND_HZ[0]:g}-{CAVITY_BAND_HZ[1]:g} Hz at {freq[i]:.2f} Hz')
    print(f'wrote {out}: ' + ', '.join(names))
    return status


def _plot(path, t, series, freq, spectra, args) -> None:
    import numpy as np

    from tirecav_ros.cli.common import pyplot
    plt = pyplot()
    labels = {'fz_n': ('F_z', 'N'), 'fx_n': ('F_x (with the slope part)', 'N'),
              'my_nm': ('M_y (with the slope part)', 'N m')}
    fig, axes = plt.subplots(len(series), 2, figsize=(11, 3.2 * len(series)))
    sel = freq <= 500.0
    for row, (k, x) in zip(axes, series.items()):
        name, unit = labels[k]
        row[0].plot(t, x, lw=0.7)
        row[0].set(xlabel='time [s]', ylabel=f'{name} [{unit}]')
        row[1].semilogy(freq[sel], np.maximum(spectra[k][sel], 1e-30), lw=0.7)
        row[1].axvspan(*CAVITY_BAND_HZ, color='0.9', zorder=0)
        row[1].set(xlabel='frequency [Hz]', ylabel=f'|{name.split()[0]}(f)| [{unit}/Hz]')
    fig.suptitle(f'cleat {1e3 * args.height:g} mm x {1e3 * args.length:g} mm at '
                 f'{args.speed_kmh:g} km/h, hub held (cavity band shaded)')
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=110)
    except OSError as exc:
        raise InputError(f'cannot write {path}: {exc.strerror}') from None
    finally:
        plt.close(fig)
