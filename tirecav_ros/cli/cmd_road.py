"""
``tirecav road``: write an input bag with a random ISO 8608 road profile.

The profile (:func:`tirecav_core.road.iso8608_profile`) is sampled in time at the given
speed and enveloped (``--enveloping``: Schmeitz's tandem cams by default,
:mod:`tirecav_core.enveloping`; the bag carries the effective height); the bag
(:func:`tirecav_ros.bags.write_input_bag`) holds ``road_height``,
``joint_states`` (the wheel angle and wheel speed of rolling without slip at the
effective rolling radius a - h_bar / 3, h_bar the depth of the static contact: the
velocity sets the speed of the replay and the node) and, with ``--hub-zero``, a
``hub_displacement`` topic of zeros or, with ``--hub-follow-hz F``, one that follows
the road below F (:func:`tirecav_core.road.hub_following`).
The tire geometry (a, h_bar) and the joint name come from ``--config`` / ``-p``.
"""

import argparse

from tirecav_core.errors import ParameterError
from tirecav_ros.cli.common import (add_config_args, add_drive_args, add_enveloping_args,
                                    add_hub_args, describe_enveloping, enveloping_choice,
                                    load_config)
from tirecav_ros.cli.progress import add_quiet_arg, Progress

CLASSES = tuple('ABCDEFGH')


def register(subparsers) -> None:
    """Add the ``road`` subcommand."""
    parser = subparsers.add_parser(
        'road', help='write an input bag with an ISO 8608 random road profile',
        description='Random road of an ISO 8608 class (G_d(n0) geometric means, '
                    'waviness 2) sampled in time at a constant speed, written as an MCAP '
                    'bag with road_height, joint_states and optionally hub_displacement.')
    parser.add_argument('--iso-class', required=True, type=str.upper, choices=CLASSES,
                        help='road class A (very good) .. H (very poor)')
    add_drive_args(parser)
    parser.add_argument('--seed', type=int, default=0, metavar='N',
                        help='random seed of the phases (default 0)')
    add_enveloping_args(parser)
    add_hub_args(parser)
    parser.add_argument('--start-time', type=float, default=0.0, metavar='S',
                        help='stamp of the first sample [s] (default 0)')
    parser.add_argument('--out', required=True, metavar='BAG',
                        help='bag directory to create (must not exist)')
    add_config_args(parser)
    add_quiet_arg(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Generate the profile and write the bag; return the exit status."""
    import numpy as np

    from tirecav_core import road
    from tirecav_ros import bags

    config = load_config(args)
    if not args.speed_kmh > 0.0:
        raise ParameterError('--speed-kmh', f'expected a speed > 0, got {args.speed_kmh}')
    if not np.isfinite(args.start_time) or args.start_time < 0.0:
        raise ParameterError('--start-time', f'expected a time >= 0, got {args.start_time}')
    from tirecav_core.enveloping import envelope_profile
    from tirecav_core.model import rolling_radius_of

    model, cams, length = enveloping_choice(args, config)
    speed = args.speed_kmh / 3.6
    with Progress('tirecav road', ('profile', 'hub', 'bag'), args.quiet) as progress:
        progress.stage('profile')
        # The rectangular window is exact on the harmonic sum (a sinc per harmonic); the
        # cams roll over its Fourier interpolation.
        prof = road.iso8608_profile(args.iso_class, speed, args.duration, args.rate_hz,
                                    seed=args.seed,
                                    envelope_length_m=length if model == 'rectangular'
                                    else 0.0)
        raw_std = float(np.std(prof.z))
        slope = None
        if model == 'cams':
            prof, eff = envelope_profile(prof, 'cams', cams, band_limited=True)
            slope = eff.slope
        r_e = rolling_radius_of(config)         # the node's: the static contact's depth
        angle = road.wheel_angle(prof.distance, r_e)
        rate = road.wheel_rate(prof.t, prof.distance, r_e)
        stamps = bags.seconds_to_ns(prof.t + args.start_time)
        hub = None
        progress.stage('hub')
        if args.hub_follow_hz is not None:
            hub = road.hub_following(prof.z, args.rate_hz, args.hub_follow_hz)
        progress.stage('bag')
        counts = bags.write_input_bag(args.out, stamps, prof.z, hub=hub, wheel_angle=angle,
                                      wheel_rate=rate, write_hub=args.hub_zero,
                                      wheel_joint=config.values['wheel_joint'], slope=slope)
    n_low, n_nyq = road.iso8608_band(speed, args.duration, args.rate_hz)
    print(f'ISO 8608 class {args.iso_class}: {prof.t.size} samples at {args.rate_hz:g} Hz, '
          f'{speed:.3f} m/s over {prof.distance[-1]:.1f} m')
    print(f'band {n_low:.4g} .. {n_nyq:.4g} cycles/m, rms elevation '
          f'{1e3 * raw_std:.3f} mm, rolling radius {r_e:.4f} m')
    print(describe_enveloping(model, cams, length, prof.z, slope))
    if hub is not None:
        print(f'hub follows the road below {args.hub_follow_hz:g} Hz: rms compression '
              f'{1e3 * float(np.std(prof.z - hub)):.3f} mm')
    print(f'wrote {args.out}: ' + ', '.join(f'{t} {c}' for t, c in counts.items()))
    return 0
