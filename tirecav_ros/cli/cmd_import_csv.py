"""
``tirecav import-csv``: write an input bag from a measured road profile in CSV.

Two numeric columns, distance-elevation (needs ``--speed-kmh``) or time-elevation; see
:func:`tirecav_core.road.read_profile_csv` for the format. ``--rate-hz`` resamples to a
uniform time grid (linear interpolation). With a speed, the bag also carries
``joint_states`` (rolling without slip at a - h_bar / 3).
"""

import argparse

from tirecav_core.errors import ParameterError
from tirecav_ros.cli.common import add_config_args, load_config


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
                        help='meaning of the two columns (default distance,elevation)')
    parser.add_argument('--distance-unit', default='m', choices=('m', 'km', 'mm'),
                        help='unit of the distance column (default m)')
    parser.add_argument('--elevation-unit', default='m', choices=('m', 'mm'),
                        help='unit of the elevation column (default m)')
    parser.add_argument('--time-unit', default='s', choices=('s', 'ms'),
                        help='unit of the time column (default s)')
    parser.add_argument('--speed-kmh', type=float, default=None, metavar='V',
                        help='travel speed [km/h] (required for distance data)')
    parser.add_argument('--rate-hz', type=float, default=None, metavar='R',
                        help='resample to this uniform rate [Hz] (default: keep rows)')
    parser.add_argument('--hub-zero', action='store_true',
                        help='also write a hub_displacement topic of zeros')
    parser.add_argument('--start-time', type=float, default=0.0, metavar='S',
                        help='stamp of the first sample [s] (default 0)')
    add_config_args(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Read the CSV and write the bag; return the exit status."""
    import numpy as np

    from tirecav_core import road
    from tirecav_ros import bags

    config = load_config(args)
    speed = None
    if args.speed_kmh is not None:
        if not args.speed_kmh > 0.0:
            raise ParameterError('--speed-kmh', f'expected a speed > 0, got '
                                 f'{args.speed_kmh}')
        speed = args.speed_kmh / 3.6
    elif args.columns.startswith('distance'):
        raise ParameterError('--speed-kmh', 'distance-elevation data need a travel speed')
    if not np.isfinite(args.start_time) or args.start_time < 0.0:
        raise ParameterError('--start-time', f'expected a time >= 0, got {args.start_time}')
    prof = road.read_profile_csv(args.file, columns=args.columns,
                                 distance_unit=args.distance_unit,
                                 elevation_unit=args.elevation_unit,
                                 time_unit=args.time_unit, speed_mps=speed)
    if args.rate_hz is not None:
        prof = road.resample(prof, args.rate_hz)
    angle = None
    if speed is not None:
        r_e = road.rolling_radius(config.tire.outer_radius, config.contact.static_depth)
        angle = road.wheel_angle(prof.distance, r_e)
    stamps = bags.seconds_to_ns(prof.t - prof.t[0] + args.start_time)
    counts = bags.write_input_bag(args.out, stamps, prof.z, wheel_angle=angle,
                                  write_hub=args.hub_zero,
                                  wheel_joint=config.values['wheel_joint'])
    print(f'{args.file}: {prof.t.size} samples over {prof.t[-1] - prof.t[0]:.4g} s '
          f'(mean rate {prof.rate_hz:.6g} Hz), elevation {1e3 * prof.z.min():.3f} .. '
          f'{1e3 * prof.z.max():.3f} mm')
    print(f'wrote {args.out}: ' + ', '.join(f'{t} {c}' for t, c in counts.items()))
    return 0
