"""
``tirecav study``: design studies of the cavity-resonance controls (seed Chapter 4).

``tirecav study {length,radius,open-area,angle,damping} --out DIR`` writes, for the
chosen case, ``DIR/<study>_<case>.png`` (|F_z| and |M_x| against frequency for every
setting and the no-control baseline, plus the cavity-peak reduction per setting),
``DIR/<study>_<case>.csv`` (the magnitudes) and ``DIR/<study>_<case>.json`` (the summary:
f_010, the cavity peak of each setting, its reduction in dB, the split frequencies, the
optimum length); ``radius --tuned`` writes ``radius-tuned_<case>.*``. The figures of
merit are defined in ``tirecav_core/studies.py``.

``tirecav study speed --out DIR`` (the rolling tire, ``docs/model.md`` 11) writes
``DIR/speed_<case>_<input>_<output>.png`` (a Campbell-style plot: the cavity and
structural peaks of ``|output / input|`` against speed, with the rigid-wall lines
``f_010 -+ f_rot``), ``.csv`` (one row per speed and peak) and ``.json`` (the summary);
``--speeds-kmh START:STOP:STEP`` or a comma list (default 0:130:10), ``--input hub-x
--output fx`` for the fore-aft channel.
"""

import argparse
import os

import numpy as np

from tirecav_core.errors import ParameterError
from tirecav_ros.cli.common import (add_config_args, frequency_grid, load_config, pyplot,
                                    write_csv, write_json)
from tirecav_ros.cli.progress import add_quiet_arg, Progress

#: Largest number of curves drawn in the PNG (the CSV holds every setting).
MAX_PLOTTED = 9


def register(subparsers) -> None:
    """Add the ``study`` subcommand."""
    from tirecav_core.studies import STUDIES
    p = subparsers.add_parser('study', help='control design studies (seed Figs. 4.4-4.31) '
                              'and the peaks of the rolling tire against speed')
    p.add_argument('study', choices=STUDIES + ('speed',))
    add_config_args(p)
    p.add_argument('--case', choices=('free', 'deformed'), default=None,
                   help='tire case (default: free for the control studies, deformed for '
                   'speed)')
    p.add_argument('--fmin', type=float, default=1.0, metavar='HZ')
    p.add_argument('--fmax', type=float, default=400.0, metavar='HZ')
    p.add_argument('--df', type=float, default=0.2, metavar='HZ')
    p.add_argument('--values', metavar='LIST',
                   help='settings, comma separated (angle pairs as 0/90,45/135); '
                   "default: the seed's")
    p.add_argument('--tuned', action='store_true',
                   help='radius study: tune each tube to the baseline cavity peak')
    p.add_argument('--speeds-kmh', default='0:130:10', metavar='LIST',
                   help='speed study: START:STOP:STEP or a comma list [km/h]')
    p.add_argument('--input', default=None, choices=('road', 'hub', 'force', 'hub-x'),
                   help='speed study: input channel (default road, force for the free tire)')
    p.add_argument('--output', default='fz', choices=('fx', 'fy', 'fz', 'mx', 'my', 'mz'),
                   help='speed study: output channel')
    p.add_argument('--peak-df', type=float, default=1.0, metavar='HZ',
                   help='speed study: grid step of the peak search')
    p.add_argument('--out', required=True, metavar='DIR', help='output directory')
    add_quiet_arg(p)
    p.set_defaults(func=run)


def parse_values(study: str, text):
    """Return the settings given by ``--values`` (None when absent)."""
    if text is None:
        return None
    items = [t.strip() for t in text.split(',') if t.strip()]
    if not items:
        raise ParameterError('--values', 'expected at least one setting')
    try:
        if study == 'angle':
            return [tuple(float(a) for a in item.split('/')) for item in items]
        return [float(item) for item in items]
    except ValueError:
        raise ParameterError('--values', f'expected numbers (angle pairs as 0/90), got '
                             f'{text!r}') from None


def _magnitude_columns(result) -> dict:
    cols = {'freq_hz': result.freq_hz, 'baseline_fz_abs': np.abs(result.baseline.fz),
            'baseline_mx_abs': np.abs(result.baseline.mx)}
    for c in result.curves:
        key = c.label.replace(' ', '')
        cols[f'{key}_fz_abs'] = np.abs(c.fz)
        cols[f'{key}_mx_abs'] = np.abs(c.mx)
    return cols


def plot(path: str, result, summary: dict) -> None:
    """Write the PNG: |F_z|, |M_x| against frequency, and the reduction per setting."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 10))
    n = len(result.curves)
    shown = sorted(set(np.linspace(0, n - 1, min(n, MAX_PLOTTED)).round().astype(int))
                   | {int(np.argmax(result.reductions_db()))})
    unit = summary['fz_unit']
    f = result.freq_hz
    for ax, key, label in ((axes[0], 'fz', f'|F_z| [{unit}]'),
                           (axes[1], 'mx', f'|M_x| [{summary["mx_unit"]}]')):
        ax.semilogy(f, np.abs(getattr(result.baseline, key)), 'k', lw=1.5,
                    label='no control')
        for i in shown:
            c = result.curves[i]
            ax.semilogy(f, np.abs(getattr(c, key)), lw=0.9, label=c.label)
        lo, hi = summary['window_hz']
        ax.axvspan(lo, hi, color='0.9', zorder=0)
        ax.set_ylabel(label)
        ax.set_xlabel('frequency [Hz]')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(loc='upper left', fontsize=7, ncol=2)
    axes[0].set_title(f'{result.name} study, {result.case} tire: spindle response; '
                      f'f_010 = {result.f010_hz:.1f} Hz')
    red = result.reductions_db()
    x = np.arange(n)
    axes[2].plot(x, red, 'o-')
    axes[2].set_xticks(x[::max(1, n // 10)])
    axes[2].set_xticklabels([result.curves[i].label for i in x[::max(1, n // 10)]],
                            rotation=30, fontsize=7)
    axes[2].set_ylabel('cavity-peak reduction [dB]')
    axes[2].grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_study(result, out_dir: str, tag: str = ''):
    """Write ``<study><tag>_<case>.{json,csv,png}`` into out_dir; return (stem, summary)."""
    summary = result.summary()
    stem = os.path.join(out_dir, f'{result.name}{tag}_{result.case}')
    write_json(summary, stem + '.json')
    write_csv(stem + '.csv', _magnitude_columns(result))
    plot(stem + '.png', result, summary)
    return stem, summary


def parse_speeds(text: str) -> list:
    """Return the speeds [km/h] of ``--speeds-kmh`` (START:STOP:STEP, STOP included)."""
    try:
        if ':' in text:
            start, stop, step = (float(t) for t in text.split(':'))
            if not step > 0 or stop < start:
                raise ValueError
            return [float(v) for v in np.arange(start, stop + 0.5 * step, step)]
        values = [float(t) for t in text.split(',') if t.strip()]
    except ValueError:
        raise ParameterError('--speeds-kmh', f'expected START:STOP:STEP with STEP > 0 and '
                             f'STOP >= START, or a comma list, got {text!r}') from None
    if not values:
        raise ParameterError('--speeds-kmh', 'expected at least one speed')
    return values


def plot_speed(path: str, result) -> None:
    """Write the Campbell-style PNG: peak frequencies against speed, sized by level."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 9))
    v = np.array([p.speed_kmh for p in result.points])
    f_rot = np.array([p.rotation_hz for p in result.points])
    for ax, key, band, title in (
            (axes[0], 'cavity', result.cavity_band_hz, 'cavity band'),
            (axes[1], 'structural', result.structural_band_hz, 'structural band')):
        pts = [(p.speed_kmh, f, lev) for p in result.points for f, lev in getattr(p, key)]
        if not pts:
            continue
        x, f, lev = (np.array(c, dtype=float) for c in zip(*pts))
        sc = ax.scatter(x, f, c=20.0 * np.log10(np.maximum(lev, 1e-300)), cmap='viridis',
                        s=25)
        if key == 'cavity':
            for sign in (-1.0, 1.0):
                ax.plot(v, result.f010_hz + sign * f_rot, 'k--', lw=0.8)
            ax.text(v[-1], result.f010_hz + f_rot[-1], 'f_010 + f_rot ', fontsize=7,
                    ha='right', va='bottom')
            ax.text(v[-1], result.f010_hz - f_rot[-1], 'f_010 - f_rot ', fontsize=7,
                    ha='right', va='top')
        ax.set_ylim(*band)
        ax.set_xlabel('speed [km/h]')
        ax.set_ylabel('peak frequency [Hz]')
        ax.set_title(f'{title}: peaks of |{result.out} / {result.inp}|, {result.case} tire')
        ax.grid(True, alpha=0.3)
        fig.colorbar(sc, ax=ax, label='level [dB]')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_speed(args: argparse.Namespace, config) -> int:
    """Run the speed study and write the PNG, CSV and JSON."""
    from tirecav_core.studies import speed_study
    speeds = parse_speeds(args.speeds_kmh)
    with Progress('tirecav study speed', ('models and peaks', 'files'),
                  args.quiet) as progress:
        progress.stage('models and peaks')
        result = speed_study(config, args.case, speeds, args.input, args.output,
                             df=args.peak_df)
        progress.stage('files')
        stem = os.path.join(args.out, f'speed_{result.case}_{result.inp}_{result.out}')
        summary = result.summary()
        write_json(summary, stem + '.json')
        rows = [(p.speed_kmh, p.rotation_hz, band, f, lev)
                for p in result.points
                for band, peaks in (('cavity', p.cavity), ('structural', p.structural))
                for f, lev in peaks]
        write_csv(stem + '.csv', {
            'speed_kmh': [r[0] for r in rows], 'rotation_hz': [r[1] for r in rows],
            'band': [r[2] for r in rows], 'peak_hz': [r[3] for r in rows],
            'peak_abs': [r[4] for r in rows]})
        plot_speed(stem + '.png', result)
    print(f'speed study, {result.case} tire, |{result.out} / {result.inp}|: '
          f'f_010 = {result.f010_hz:.2f} Hz')
    for p in result.points:
        cav = ', '.join(f'{f:.2f}' for f, _ in p.cavity)
        sep = p.cavity_separation_hz
        text = (f'  {p.speed_kmh:6.1f} km/h (f_rot {p.rotation_hz:6.2f} Hz): cavity peaks '
                f'{cav} Hz')
        if sep is not None:
            text += f' (apart {sep:.2f} Hz'
            text += f' = {sep / p.rotation_hz:.2f} f_rot)' if p.rotation_hz > 0 else ')'
        text += '; structural ' + ', '.join(f'{f:.1f}' for f, _ in p.structural) + ' Hz'
        print(text)
    print(f'wrote {stem}.png, .csv, .json')
    return 0


def run(args: argparse.Namespace) -> int:
    """Run the study and write the PNG, CSV and JSON."""
    from tirecav_core.studies import run_study
    config = load_config(args)
    if args.study == 'speed':
        args.case = args.case or 'deformed'
        return run_speed(args, config)
    args.case = args.case or 'free'
    freq = frequency_grid(args.fmin, args.fmax, args.df, minimum=3)
    values = parse_values(args.study, args.values)
    if args.tuned and args.study != 'radius':
        raise ParameterError('--tuned', 'applies to the radius study only')
    with Progress(f'tirecav study {args.study}', ('model and sweeps', 'files'),
                  args.quiet) as progress:
        progress.stage('model and sweeps')
        result = run_study(args.study, config, args.case, freq, values, tuned=args.tuned)
        progress.stage('files')
        stem, summary = write_study(result, args.out, '-tuned' if args.tuned else '')
    b = summary['baseline']
    print(f'{args.study} study, {args.case} tire: f_010 = {summary["f010_hz"]:.2f} Hz, '
          f'baseline cavity peak |F_z| = {b["peak_fz"]:.4g} {summary["fz_unit"]} at '
          f'{b["peak_hz"]:.2f} Hz')
    for s in summary['settings']:
        split = s['split_hz']
        text = (f'  {s["label"]:>16}: peak {s["peak_fz"]:.4g} at {s["peak_hz"]:.2f} Hz, '
                f'reduction {s["reduction_db"]:.2f} dB (M_x {s["mx_reduction_db"]:.2f} dB)')
        if split:
            text += f', split {split[0]:.2f} / {split[1]:.2f} Hz'
        if s['structural_change_db'] is not None:
            text += f', structural peaks {s["structural_change_db"]:+.3f} dB'
        if 'time_domain_peak_change_db' in s:
            text += (f', constant-resistance peak {s["time_domain_peak_change_db"]:+.3f} dB'
                     f' (max {s["time_domain_max_change_db"]:.3f} dB in the window)')
        print(text)
    if 'optimum' in summary:
        o = summary['optimum']
        l_qw = summary['quarter_wave_length_m']
        print(f'  optimum length {o["value"]:.4f} m ({o["reduction_db"]:.2f} dB); '
              f'c / (4 f_010) = {l_qw:.4f} m; difference '
              f'{100.0 * (o["value"] / l_qw - 1.0):+.2f} %')
    print(f'wrote {stem}.png, .csv, .json')
    return 0
