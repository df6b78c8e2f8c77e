"""``tirecav modes``: the shell modal table, sorted by frequency."""

import argparse

from tirecav_core.shell import FAMILIES, shell_modes
from tirecav_ros.cli.common import add_config_args, load_config, write_json


def register(subparsers) -> None:
    """Add the ``modes`` subcommand."""
    p = subparsers.add_parser('modes', help='Donnell-Mushtari modes of the tread band')
    add_config_args(p)
    p.add_argument('--fmax', type=float, default=None, metavar='HZ',
                   help='highest frequency listed [Hz] (default model.structure_fmax_hz)')
    p.add_argument('--json', action='store_true', help='print JSON instead of a table')
    p.set_defaults(func=run)


def mode_table(config, fmax_hz=None) -> list:
    """Return the modal table as a list of dicts (m, n, family, type, freq_hz)."""
    modes = shell_modes(config.tire, config.model, fmax_hz)
    return [{'m': int(m), 'n': int(n), 'family': FAMILIES[f], 'type': t,
             'freq_hz': float(fr)}
            for m, n, f, t, fr in zip(modes.m, modes.n, modes.family, modes.mode_type,
                                      modes.freq_hz)]


def run(args: argparse.Namespace) -> int:
    """Print the modal table."""
    config = load_config(args)
    if args.fmax is not None and not args.fmax > 0:
        from tirecav_core.errors import ParameterError
        raise ParameterError('--fmax', f'expected a positive frequency [Hz], got {args.fmax}')
    table = mode_table(config, args.fmax)
    if args.json:
        write_json(table)
        return 0
    print(f'{"m":>3} {"n":>3} {"family":>6} {"type":>10} {"freq_hz":>10}')
    for row in table:
        print(f'{row["m"]:>3} {row["n"]:>3} {row["family"]:>6} {row["type"]:>10} '
              f'{row["freq_hz"]:>10.1f}')
    return 0
