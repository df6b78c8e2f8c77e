"""
``tirecav import-csv``: write an input bag from a measured road profile in a text file.

Distance-elevation (needs ``--speed-kmh``) or time-elevation columns, read by
:func:`tirecav_ros.profile_csv.read_profile`: delimiter and decimal mark detected or
given, columns by header name or index, units from the header or the options (an
elevation unit stated nowhere is refused), any text encoding. Implausible elevations and
a sampling too coarse for the cavity band are reported as warnings. ``--rate-hz``
resamples to a uniform time grid (linear interpolation). With a speed, the bag also
carries ``joint_states`` (rolling without slip at a - h_bar / 3). The road is enveloped
as ``tirecav road`` does (``--enveloping``: the tandem cams by default, which need the
speed; ``none`` writes the file's elevations as they are). ``--hub-zero`` writes a
hub displacement of zeros, ``--hub-follow-hz F`` one that follows the road below F, as
``tirecav road`` does (the samples must be uniform: give ``--rate-hz`` otherwise).
"""

import argparse
import sys

from tirecav_core.errors import ParameterError
from tirecav_ros.cli.common import (add_config_args, add_enveloping_args, add_hub_args,
                                    describe_enveloping, enveloping_choice, load_config)


def register(subparsers) -> None:
    """Add the ``import-csv`` subcommand."""
    parser = subparsers.add_parser(
        'import-csv', help='write an input bag from a measured profile (CSV)',
        description='Read distance-elevation or time-elevation rows and write an MCAP '
                    'bag with road_height (and joint_states when the speed is known).')
    parser.add_argument('file', metavar='FILE', help='CSV file')
    parser.add_argument('--out', required=True, metavar='BAG',
                        help='bag directory to create (must not exist)')
    parser.add_argument('--columns', default='distance,elevation',
                        choices=('distance,elevation', 'time,elevation'),
                        help='what the x column holds (default distance,elevation)')
    parser.add_argument('--x-column', default=None, metavar='NAME|INDEX',
                        help='the distance or time column: header name or 1-based index')
    parser.add_argument('--z-column', default=None, metavar='NAME|INDEX',
                        help='the elevation column: header name or 1-based index')
    parser.add_argument('--delimiter', default='auto',
                        choices=('auto', 'comma', 'semicolon', 'tab', 'space'),
                        help='field separator (default: detected; space = runs of white '
                             'space)')
    parser.add_argument('--decimal', default=None, choices=('.', ','),
                        help='decimal mark (default: detected)')
    parser.add_argument('--encoding', default='utf-8', metavar='NAME',
                        help='text encoding of the file (default utf-8; e.g. latin-1)')
    parser.add_argument('--distance-unit', default=None, choices=('m', 'km', 'mm'),
                        help='unit of the distance column when the header states none '
                             '(default m)')
    parser.add_argument('--elevation-unit', default=None, choices=('m', 'mm', 'um'),
                        help='unit of the elevation column when the header states none')
    parser.add_argument('--time-unit', default=None, choices=('s', 'ms'),
                        help='unit of the time column when the header states none '
                             '(default s)')
    parser.add_argument('--speed-kmh', type=float, default=None, metavar='V',
                        help='travel speed [km/h] (required for distance data)')
    parser.add_argument('--rate-hz', type=float, default=None, metavar='R',
                        help='resample to this uniform rate [Hz] (default: keep rows)')
    add_enveloping_args(parser)
    add_hub_args(parser)
    parser.add_argument('--start-time', type=float, default=0.0, metavar='S',
                        help='stamp of the first sample [s] (default 0)')
    add_config_args(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Read the CSV and write the bag; return the exit status."""
    import numpy as np

    from tirecav_core import road
    from tirecav_ros import bags
    from tirecav_ros.profile_csv import profile_warnings, read_profile

    config = load_config(args)
    speed = None
    kind = args.columns.split(',')[0]
    if args.speed_kmh is not None:
        if not args.speed_kmh > 0.0:
            raise ParameterError('--speed-kmh', f'expected a speed > 0, got '
                                 f'{args.speed_kmh}')
        speed = args.speed_kmh / 3.6
    elif kind == 'distance':
        raise ParameterError('--speed-kmh', 'distance-elevation data need a travel speed')
    if not np.isfinite(args.start_time) or args.start_time < 0.0:
        raise ParameterError('--start-time', f'expected a time >= 0, got {args.start_time}')
    model, cams, length = enveloping_choice(args, config)
    if model != 'none' and speed is None:
        raise ParameterError('--enveloping', f'{model} envelopes over distance: a '
                             'time-elevation file needs --speed-kmh (or --enveloping none)')
    got = read_profile(args.file, kind=kind, x_column=args.x_column,
                       z_column=args.z_column, delimiter=args.delimiter,
                       decimal=args.decimal, encoding=args.encoding,
                       distance_unit=args.distance_unit,
                       elevation_unit=args.elevation_unit, time_unit=args.time_unit,
                       speed_mps=speed)
    prof = got.profile
    warnings = list(got.warnings)
    if args.rate_hz is not None:
        prof = road.resample(prof, args.rate_hz)
    raw = prof
    slope = None
    if model != 'none':
        from tirecav_core.enveloping import envelope_profile
        prof, eff = envelope_profile(prof, model, cams, length)
        slope = eff.slope
    hub = None
    if args.hub_follow_hz is not None:
        dt = np.diff(prof.t)
        # Uniform to round-off of the time grid (t0 + i / R in double precision).
        if dt.size and np.ptp(dt) > 1e-9 * float(np.mean(dt)):
            raise ParameterError('--hub-follow-hz', 'needs uniformly spaced samples; add '
                                 '--rate-hz R to resample first')
        hub = road.hub_following(prof.z, prof.rate_hz, args.hub_follow_hz)
    angle = rate = None
    if speed is not None:
        from tirecav_core.model import rolling_radius_of
        r_e = rolling_radius_of(config)             # the node's: the static contact's depth
        angle = road.wheel_angle(prof.distance, r_e)
        rate = road.wheel_rate(prof.t, prof.distance, r_e)
    stamps = bags.seconds_to_ns(prof.t - prof.t[0] + args.start_time)
    counts = bags.write_input_bag(args.out, stamps, prof.z, hub=hub, wheel_angle=angle,
                                  wheel_rate=rate, write_hub=args.hub_zero,
                                  wheel_joint=config.values['wheel_joint'], slope=slope)
    print(f'{args.file}: {got.delimiter}-separated, decimal {got.decimal!r}, columns '
          f'{got.columns[0]!r} [{got.units[0]}] and {got.columns[1]!r} [{got.units[1]}]')
    print(f'{prof.t.size} samples over {prof.t[-1] - prof.t[0]:.4g} s '
          f'(mean rate {prof.rate_hz:.6g} Hz), elevation {1e3 * raw.z.min():.3f} .. '
          f'{1e3 * raw.z.max():.3f} mm')
    print(describe_enveloping(model, cams, length, prof.z, slope))
    if hub is not None:
        print(f'hub follows the road below {args.hub_follow_hz:g} Hz: rms compression '
              f'{1e3 * float(np.std(prof.z - hub)):.3f} mm')
    if args.rate_hz is not None:
        # The resampled grid's rate says nothing about the content: keep the file's own
        # warnings and add the elevation checks of the resampled profile only.
        warnings += [w for w in profile_warnings(raw) if w not in warnings
                     and not w.startswith('sample rate')]
    for text in warnings:
        print(f'tirecav import-csv: warning: {text}', file=sys.stderr)
    print(f'wrote {args.out}: ' + ', '.join(f'{t} {c}' for t, c in counts.items()))
    return 0
