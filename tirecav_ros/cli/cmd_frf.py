"""
``tirecav frf``: spindle wrench frequency responses of the free or deformed tire.

Frequencies: the grid ``--fmin``, ``--fmin + --df``, ... up to ``--fmax`` (one frequency
when ``--fmin`` equals ``--fmax``), or the list ``--freqs 150,220.5,238``. Outputs: a
one-line summary, ``--json``, ``--csv FILE``, ``--plot FILE`` and the exchange files
``--uff FILE`` (UFF dataset 58) and ``--mat FILE`` (MATLAB), see
:mod:`tirecav_ros.cli.frf_files`. ``--input`` takes one input or a comma-separated list
(``all``: every input of the case); with several, the JSON nests them under ``inputs``
and the CSV names its columns ``<output>_<input>_re`` / ``_im``.
"""

import argparse

import numpy as np

from tirecav_core.assembly import WRENCH
from tirecav_core.errors import ParameterError
from tirecav_core.model import build_model
from tirecav_ros.cli import frf_files
from tirecav_ros.cli.common import (add_config_args, complex_pairs, frequency_grid,
                                    frequency_list, load_config, pyplot, write_csv,
                                    write_json)

UNITS = frf_files.INPUT_UNITS
#: The default frequency grid [Hz].
GRID = {'fmin': 1.0, 'fmax': 400.0, 'df': 0.5}


def register(subparsers) -> None:
    """Add the ``frf`` subcommand."""
    p = subparsers.add_parser('frf', help='spindle wrench per unit input')
    add_config_args(p)
    p.add_argument('--case', choices=('free', 'deformed'), default='free')
    p.add_argument('--input', default=None, metavar='NAME[,NAME]',
                   help='input: force, road, hub (vertical hub displacement), hub-x '
                   '(fore-aft hub displacement), road-slope (effective forward slope of '
                   'the road [rad], deformed), a comma-separated list or all (every '
                   'input but hub-x and road-slope, which are built only when named)'
                   '(default: force for free, road for deformed)')
    p.add_argument('--no-cavity', action='store_true', help='in vacuo tire')
    p.add_argument('--fmin', type=float, default=None, metavar='HZ',
                   help=f'lowest frequency (default {GRID["fmin"]:g})')
    p.add_argument('--fmax', type=float, default=None, metavar='HZ',
                   help=f'highest frequency (default {GRID["fmax"]:g}; equal to --fmin '
                   'for one frequency)')
    p.add_argument('--df', type=float, default=None, metavar='HZ',
                   help=f'frequency step (default {GRID["df"]:g})')
    p.add_argument('--freqs', metavar='LIST', default=None,
                   help='comma-separated frequencies [Hz] instead of the grid')
    out = p.add_mutually_exclusive_group()
    out.add_argument('--json', action='store_true', help='print JSON')
    out.add_argument('--csv', metavar='FILE', help='write magnitude/phase/re/im columns')
    p.add_argument('--plot', metavar='FILE',
                   help='PNG of magnitude and phase of F and M (first input)')
    p.add_argument('--uff', metavar='FILE', help='write UFF dataset 58 records')
    p.add_argument('--mat', metavar='FILE', help='write a MATLAB (.mat) file')
    p.set_defaults(func=run)


def compute(config, case: str, input_name, no_cavity: bool, freq_hz: np.ndarray):
    """Return (input name, FRF array (n_f, 6)) for the configuration (one input)."""
    names, H = compute_inputs(config, case, input_name, no_cavity, freq_hz)
    if len(names) != 1:
        raise ParameterError('--input', f'expected one input, got {",".join(names)}')
    return names[0], H[:, :, 0]


def compute_inputs(config, case: str, input_text, no_cavity: bool, freq_hz: np.ndarray):
    """Return (input names, FRF array (n_f, 6, n_in)) for the configuration."""
    if no_cavity:
        config = config.replace(cavity__enabled=False)
    text = input_text or ('force' if case == 'free' else 'road')
    asked = [t.strip() for t in text.split(',')]
    # the fore-aft hub input and the road slope keep the antisymmetric family, so they are
    # built only on request (the slope only on the road: deformed)
    model = build_model(config, case, fore_aft='hub-x' in asked,
                        road_slope='road-slope' in asked and case == 'deformed')
    have = list(model.system.input_names)
    names = have if text == 'all' else asked
    for name in names:
        if name not in have:
            raise ParameterError('--input', f'expected one of {have} or all for --case '
                                 f'{case}, got {name!r}')
    if len(set(names)) != len(names):
        raise ParameterError('--input', f'an input is given twice in {text!r}')
    return names, model.system.frf(freq_hz, inputs=names)


def plot(path: str, freq_hz, H, title: str, unit: str = 'unit') -> None:
    """
    Write a PNG of the FRF: magnitude and phase of the forces and of the moments.

    Phase in degrees, wrapped to (-180, 180], convention exp(+i omega t); components
    that vanish (below 1e-12 of the largest) are left out; a few frequencies are drawn
    as markers.
    """
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True,
                             gridspec_kw={'height_ratios': [3, 2, 3, 2]})
    style = {'marker': 'o', 'ls': 'none'} if freq_hz.size < 12 else {}
    scale = np.max(np.abs(H)) or 1.0
    for i, name in enumerate(WRENCH):
        mag_ax, ph_ax = (axes[0], axes[1]) if i < 3 else (axes[2], axes[3])
        if np.any(np.abs(H[:, i]) > 1e-12 * scale):
            mag_ax.semilogy(freq_hz, np.abs(H[:, i]), label=name, **style)
            ph_ax.plot(freq_hz, np.degrees(np.angle(H[:, i])), label=name, **style)
    axes[0].set_ylabel(f'|F| [N/{unit}]')
    axes[1].set_ylabel('phase of F [deg]')
    axes[2].set_ylabel(f'|M| [N m/{unit}]')
    axes[3].set_ylabel('phase of M [deg]')
    axes[3].set_xlabel('frequency [Hz]')
    for ax in axes[1::2]:
        ax.set_ylim(-185, 185)
        ax.set_yticks([-180, -90, 0, 90, 180])
    for ax in axes:
        ax.grid(True, which='both', alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc='upper right', fontsize=8)
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def frequencies(args: argparse.Namespace) -> np.ndarray:
    """Return the frequencies asked for: ``--freqs`` or the ``--fmin/--fmax/--df`` grid."""
    grid = {k: getattr(args, k) for k in GRID}
    if args.freqs is not None:
        given = [k for k, v in grid.items() if v is not None]
        if given:
            raise ParameterError('--freqs', f'give either a list or the grid, not both '
                                 f'(--{given[0]} also given)')
        return frequency_list(args.freqs)
    grid = {k: GRID[k] if v is None else v for k, v in grid.items()}
    return frequency_grid(grid['fmin'], grid['fmax'], grid['df'])


def _json(freq, names, H, args) -> dict:
    def one(k):
        unit = UNITS[names[k]]
        part = {'input': names[k], 'units': {'force': f'N/{unit}', 'moment': f'N m/{unit}'}}
        part.update({name: complex_pairs(H[:, i, k]) for i, name in enumerate(WRENCH)})
        return part
    data = {'freq_hz': freq.tolist(), 'case': args.case, 'cavity': not args.no_cavity}
    if len(names) == 1:
        data.update(one(0))
    else:
        data['inputs'] = {names[k]: one(k) for k in range(len(names))}
    return data


def run(args: argparse.Namespace) -> int:
    """Compute and write the FRF."""
    config = load_config(args)
    freq = frequencies(args)
    names, H = compute_inputs(config, args.case, args.input, args.no_cavity, freq)
    cavity = not args.no_cavity
    if args.json:
        write_json(_json(freq, names, H, args))
    elif args.csv:
        cols = {'freq_hz': freq}
        for k, input_name in enumerate(names):
            tag = '' if len(names) == 1 else f'_{input_name}'
            for i, name in enumerate(WRENCH):
                cols[f'{name}{tag}_re'] = H[:, i, k].real
                cols[f'{name}{tag}_im'] = H[:, i, k].imag
        write_csv(args.csv, cols)
        print(f'wrote {args.csv}')
    if args.uff:
        count = frf_files.write_uff(args.uff, freq, H, names, args.case, cavity)
        print(f'wrote {args.uff} ({count} UFF dataset 58 records)')
    if args.mat:
        frf_files.write_mat(args.mat, freq, H, names, args.case, cavity)
        print(f'wrote {args.mat}')
    if args.plot:
        cav = 'coupled' if cavity else 'in vacuo'
        unit = UNITS[names[0]]
        plot(args.plot, freq, H[:, :, 0], f'{args.case} tire, {cav}: spindle wrench per '
             f'{unit} of {names[0]}', unit)
        print(f'wrote {args.plot}')
    if not (args.json or args.csv or args.plot or args.uff or args.mat):
        for k, input_name in enumerate(names):
            unit = UNITS[input_name]
            h = H[:, :, k]
            i = int(np.argmax(np.abs(h[:, 2]) + np.abs(h[:, 0])))
            print(f'{args.case} tire, input {input_name}: peak |F| '
                  f'{np.hypot(abs(h[i, 0]), abs(h[i, 2])):.4g} N/{unit} at {freq[i]:.1f} Hz')
    return 0
