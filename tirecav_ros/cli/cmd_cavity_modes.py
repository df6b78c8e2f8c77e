"""
``tirecav cavity-modes``: natural frequencies of the rigid annular air cavity.

Prints the modes of :func:`tirecav_core.cavity.cavity_modes` sorted by frequency, as a
table or (``--json``) as a list of ``{q, p, l, orientation, freq_hz}`` objects. The gas
can be given by temperature and inflation pressure instead of c and rho (ideal gas,
:func:`tirecav_core.cavity.gas_properties`).
"""

import argparse
import sys

from tirecav_core.errors import ParameterError
from tirecav_ros.cli.common import add_config_args, load_config, write_csv, write_json

ORIENTATIONS = ('cos', 'sin')
#: Argument names of gas_properties -> the options that set them.
FLAGS = {'temperature_c': '--gas-temperature', 'gauge_pressure_pa': '--inflation-pressure'}


def register(subparsers) -> None:
    """Add the ``cavity-modes`` subcommand."""
    parser = subparsers.add_parser(
        'cavity-modes', help='natural frequencies of the rigid annular air cavity',
        description='Exact modes (q, p, l, orientation) of the rigid-walled annular '
                    'cavity, sorted by frequency; the (0,0,0) row is the static gas '
                    'spring (0 Hz).')
    parser.add_argument('--fmax', type=float, default=None, metavar='HZ',
                        help='largest frequency [Hz] (default: model.cavity_fmax_hz)')
    parser.add_argument('--max-circ-order', type=int, default=None, metavar='P',
                        help='largest circumferential order (default: '
                             'model.cavity_max_circ_order)')
    parser.add_argument('--gas-temperature', type=float, default=None, metavar='C',
                        help='gas temperature [degC]: sets cavity.speed_of_sound and '
                             'cavity.density (ideal air)')
    parser.add_argument('--inflation-pressure', type=float, default=None, metavar='PA',
                        help='inflation (gauge) pressure [Pa]: sets cavity.density '
                             '(default 0 with --gas-temperature)')
    parser.add_argument('--json', action='store_true', help='print JSON instead of a table')
    parser.add_argument('--csv', metavar='FILE', default=None,
                        help='also write the table to a CSV file')
    add_config_args(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Compute and print the cavity modes; return the exit status."""
    from tirecav_core.cavity import cavity_modes, gas_properties, gas_temperature_c

    config = load_config(args)
    gas_note = 'from the configuration'
    if args.gas_temperature is not None or args.inflation_pressure is not None:
        if args.gas_temperature is not None:
            temperature = args.gas_temperature
        else:
            temperature = gas_temperature_c(config.cavity.speed_of_sound)
        gauge = 0.0 if args.inflation_pressure is None else args.inflation_pressure
        try:
            c, rho = gas_properties(temperature, gauge)
        except ParameterError as exc:
            flag = FLAGS.get(exc.name, exc.name)
            raise ParameterError(flag, str(exc).split(': ', 1)[-1]) from None
        config = config.replace(cavity__speed_of_sound=c, cavity__density=rho)
        gas_note = f'ideal air at {temperature:.2f} degC, gauge {gauge:g} Pa'
    if args.fmax is not None and not args.fmax > 0.0:
        raise ParameterError('--fmax', f'expected a frequency > 0 [Hz], got {args.fmax:g}')
    if args.max_circ_order is not None and args.max_circ_order < 0:
        raise ParameterError('--max-circ-order',
                             f'expected a whole number >= 0, got {args.max_circ_order}')
    fmax = config.model.cavity_fmax_hz if args.fmax is None else args.fmax
    pmax = (config.model.cavity_max_circ_order if args.max_circ_order is None
            else args.max_circ_order)
    modes = cavity_modes(config.tire, config.cavity, fmax, pmax)
    gas_line = (f'c = {modes.speed_of_sound:.6g} m/s, rho = {modes.density:.6g} kg/m^3 '
                f'({gas_note})')
    rows = [{'q': int(q), 'p': int(p), 'l': int(l_index), 'orientation': ORIENTATIONS[o],
             'freq_hz': float(f)}
            for q, p, l_index, o, f in zip(modes.q, modes.p, modes.l, modes.orientation,
                                           modes.freq_hz)]
    if args.csv:
        write_csv(args.csv, {key: [row[key] for row in rows]
                             for key in ('q', 'p', 'l', 'orientation', 'freq_hz')})
    if args.json:
        print(gas_line, file=sys.stderr)
        write_json(rows)
        return 0
    print(f'# {gas_line}')
    print(f'# {len(rows)} modes up to {fmax:g} Hz, p <= {pmax}')
    print(f'{"q":>3} {"p":>3} {"l":>3} {"orientation":>11} {"freq_hz":>12}')
    for row in rows:
        print(f'{row["q"]:>3} {row["p"]:>3} {row["l"]:>3} {row["orientation"]:>11} '
              f'{row["freq_hz"]:>12.3f}')
    return 0
