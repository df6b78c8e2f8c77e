"""``tirecav frf``: spindle wrench frequency responses of the free or deformed tire."""

import argparse

import numpy as np

from tirecav_core.assembly import WRENCH
from tirecav_core.errors import ParameterError
from tirecav_core.model import build_model
from tirecav_ros.cli.common import (add_config_args, complex_pairs, frequency_grid,
                                    load_config, pyplot, write_csv, write_json)

UNITS = {'force': 'N', 'road': 'm', 'hub': 'm', 'hub-x': 'm'}


def register(subparsers) -> None:
    """Add the ``frf`` subcommand."""
    p = subparsers.add_parser('frf', help='spindle wrench per unit input')
    add_config_args(p)
    p.add_argument('--case', choices=('free', 'deformed'), default='free')
    p.add_argument('--input', choices=('force', 'road', 'hub', 'hub-x'), default=None,
                   help='input (default: force for free, road for deformed); hub is the '
                        'vertical hub displacement, hub-x the fore-aft one')
    p.add_argument('--no-cavity', action='store_true', help='in vacuo tire')
    p.add_argument('--fmin', type=float, default=1.0, metavar='HZ')
    p.add_argument('--fmax', type=float, default=400.0, metavar='HZ')
    p.add_argument('--df', type=float, default=0.5, metavar='HZ')
    out = p.add_mutually_exclusive_group()
    out.add_argument('--json', action='store_true', help='print JSON')
    out.add_argument('--csv', metavar='FILE', help='write magnitude/phase/re/im columns')
    p.add_argument('--plot', metavar='FILE', help='PNG of |F| and |M|')
    p.set_defaults(func=run)


def compute(config, case: str, input_name, no_cavity: bool, freq_hz: np.ndarray):
    """Return (input name, FRF array (n_f, 6)) for the configuration."""
    if no_cavity:
        config = config.replace(cavity__enabled=False)
    input_name = input_name or ('force' if case == 'free' else 'road')
    model = build_model(config, case, fore_aft=input_name == 'hub-x')
    if input_name not in model.system.input_names:
        raise ParameterError('--input', f'expected one of {list(model.system.input_names)} '
                             f'for --case {case}, got {input_name!r}')
    H = model.system.frf(freq_hz, inputs=[input_name])[:, :, 0]
    return input_name, H


def plot(path: str, freq_hz, H, title: str) -> None:
    """Write a PNG of the force and moment magnitudes."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for i, name in enumerate(WRENCH):
        ax = axes[0] if i < 3 else axes[1]
        if np.any(np.abs(H[:, i]) > 1e-12 * np.max(np.abs(H))):
            ax.semilogy(freq_hz, np.abs(H[:, i]), label=name)
    axes[0].set_ylabel('|F| per unit input')
    axes[1].set_ylabel('|M| per unit input')
    axes[1].set_xlabel('frequency [Hz]')
    for ax in axes:
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(loc='upper right')
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Compute and write the FRF."""
    config = load_config(args)
    freq = frequency_grid(args.fmin, args.fmax, args.df)
    input_name, H = compute(config, args.case, args.input, args.no_cavity, freq)
    unit = UNITS[input_name]
    if args.json:
        data = {'freq_hz': freq.tolist(), 'case': args.case, 'input': input_name,
                'units': {'force': f'N/{unit}', 'moment': f'N m/{unit}'},
                'cavity': not args.no_cavity}
        data.update({name: complex_pairs(H[:, i]) for i, name in enumerate(WRENCH)})
        write_json(data)
    elif args.csv:
        cols = {'freq_hz': freq}
        for i, name in enumerate(WRENCH):
            cols[f'{name}_re'] = H[:, i].real
            cols[f'{name}_im'] = H[:, i].imag
        write_csv(args.csv, cols)
        print(f'wrote {args.csv}')
    if args.plot:
        cav = 'in vacuo' if args.no_cavity else 'coupled'
        plot(args.plot, freq, H, f'{args.case} tire, {cav}: spindle wrench per {unit} of '
             f'{input_name}')
        print(f'wrote {args.plot}')
    if not (args.json or args.csv or args.plot):
        i = int(np.argmax(np.abs(H[:, 2]) + np.abs(H[:, 0])))
        print(f'{args.case} tire, input {input_name}: peak |F| '
              f'{np.hypot(abs(H[i, 0]), abs(H[i, 2])):.4g} N/{unit} at {freq[i]:.1f} Hz')
    return 0
