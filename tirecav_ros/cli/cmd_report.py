"""
``tirecav report``: regenerate the seed's results as plots, CSV and markdown tables.

``--out DIR`` receives the figures (PNG, data beside them in CSV), ``README.md`` with
the validation tables and ``report.html``: one self-contained page (figures embedded as
PNG data, no external file, style or script) with the same tables and every figure,
the design studies' included.
"""

import argparse
import base64
import glob
import html
import os

import numpy as np

from tirecav_core import validation
from tirecav_ros.cli.common import add_config_args, ensure_parent, load_config, pyplot, \
    write_csv
from tirecav_ros.cli.progress import add_quiet_arg, Progress


def register(subparsers) -> None:
    """Add the ``report`` subcommand."""
    p = subparsers.add_parser('report', help="the seed's Chapter 2-4 results, recomputed")
    add_config_args(p)
    p.add_argument('--out', required=True, metavar='DIR', help='output directory')
    p.add_argument('--fmax', type=float, default=400.0, metavar='HZ')
    p.add_argument('--no-studies', action='store_true',
                   help='skip the Chapter 4 design studies (free tire)')
    add_quiet_arg(p)
    p.set_defaults(func=run)


def _fmt(value) -> str:
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def _marks(case: str) -> list:
    """Return the measured peak frequencies of ``case`` (structural and cavity) [Hz]."""
    return [f for f, _ in validation.MEASURED_PEAKS[case]] + [
        validation.MEASURED_CAVITY[case]]


def _plot(path, freq, curves: dict, ylabel: str, title: str, marks=()) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for label, values in curves.items():
        ax.semilogy(freq, values, label=label)
    for i, f_mark in enumerate(marks):
        ax.axvline(f_mark, color='0.35', linestyle='--', linewidth=0.9,
                   label='measured peaks' if i == 0 else None)
    ax.set_xlabel('frequency [Hz]')
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    write_csv(os.path.splitext(path)[0] + '.csv',
              {'freq_hz': freq, **{k.replace(' ', '_'): v for k, v in curves.items()}})


def run(args: argparse.Namespace) -> int:
    """Write the report into ``--out``."""
    from tirecav_core.studies import STUDIES
    config = load_config(args)
    stages = ['spindle curves', 'point accelerance', 'loaded accelerance', 'modal amplitudes',
              'tables']
    if not args.no_studies:
        stages += [f'{name} study' for name in STUDIES]
    with Progress('tirecav report', stages, args.quiet) as progress:
        path = _report(args, config, progress)
    print(f'wrote {path}, report.html and the figures beside them')
    return 0


def _report(args, config, progress) -> str:
    """Write the figures, the studies and README.md; return the README's path."""
    out = args.out
    ensure_parent(os.path.join(out, 'x'))
    freq = np.arange(1.0, args.fmax + 1e-9, 0.25)
    progress.stage('spindle curves')
    sp = validation.spindle_curves(config, freq)
    for case, unit in (('free', 'N/N'), ('deformed', 'N/m')):
        for comp, name in (('fz', 'F_z'), ('mx', 'M_x')):
            u = unit if comp == 'fz' else unit.replace('N/', 'N m/')
            _plot(os.path.join(out, f'{case}_{comp}.png'), freq,
                  {'in vacuo': sp[f'{case}_vacuo_{comp}'],
                   'coupled': sp[f'{case}_coupled_{comp}']},
                  f'|{name}| [{u}]', f'{case} tire: spindle {name}')
    progress.stage('point accelerance')
    acc = validation.point_accelerance(config, freq)
    _plot(os.path.join(out, 'free_point_accelerance.png'), freq,
          {'in vacuo': acc['vacuo'], 'coupled': acc['coupled']},
          '|a / F| [1/kg]', 'free tire: radial point accelerance at the drive point',
          marks=_marks('free'))
    progress.stage('loaded accelerance')
    top = validation.loaded_point_accelerance(config, freq)
    hub = validation.hub_accelerance(config, freq)
    cav = validation.cavity_peaks(config)
    _plot(os.path.join(out, 'loaded_point_accelerance.png'), freq,
          {'in vacuo': top['vacuo'], 'coupled': top['coupled']},
          '|a / F| [1/kg]', 'loaded tire: radial point accelerance at the top, hub held',
          marks=_marks('loaded'))
    _plot(os.path.join(out, 'loaded_hub_accelerance.png'), freq,
          {'in vacuo': hub['vacuo'], 'coupled': hub['coupled']},
          '|a / F| [1/kg]', 'loaded tire: vertical hub accelerance, hub free, road held',
          marks=_marks('loaded'))
    peaks = (validation.measured_peak_rows(freq, acc['coupled'], 'free')
             + validation.measured_peak_rows(freq, hub['coupled'], 'loaded'))
    for case in ('free', 'loaded'):
        f_meas = validation.MEASURED_CAVITY[case]
        peaks.append({'case': case, 'peak': 'cavity: (0,1,0) peak of the spindle F_z',
                      'measured_hz': f_meas, 'model_hz': cav[case],
                      'residual': cav[case] / f_meas - 1.0})
    progress.stage('modal amplitudes')
    amps = validation.modal_amplitudes(config, freq)
    _plot(os.path.join(out, 'free_modal_amplitudes.png'), freq, amps,
          '|q| per N [kg^-0.5 m]', 'free tire in vacuo: modal amplitudes')
    progress.stage('tables')
    lines = ['# Seed Chapters 2-3 recomputed', '',
             f'Generated by `tirecav report --out {out}` for the configured tire.', '',
             '## Table 2.2: shell natural frequencies', '',
             '| m | n | type | seed [Hz] | computed [Hz] | deviation |',
             '|---|---|---|---|---|---|']
    for row in validation.table_2_2(config):
        lines.append(f'| {row["m"]} | {row["n"]} | {row["type"]} | {row["freq_hz"]:.1f} | '
                     f'{row["computed_hz"]:.1f} | {100 * row["deviation"]:+.1f} % |')
    lines += ['', '## Quantitative claims', '',
              '| claim | seed | computed | unit | note |', '|---|---|---|---|---|']
    for row in validation.claims(config):
        lines.append(f'| {row["claim"]} | {_fmt(row["seed"])} | {_fmt(row["computed"])} | '
                     f'{row["unit"]} | {row["note"]} |')
    lines += ['', '## Accelerance peaks against the measured ones', '',
              'Structural peaks: the local maximum of the coupled curve nearest the '
              'measured peak, within 25 % of it (`validation.measured_peak_rows`): the '
              'free point accelerance, and for the loaded tire the hub accelerance with '
              'the hub free (`loaded_hub_accelerance.png`; the point accelerance at the '
              'top with the hub held, the setting of the seed, is `loaded_point_accelerance'
              '.png`). Cavity: the (0,1,0) peak of the spindle F_z '
              '(`validation.cavity_peaks`). Measured (dashed lines in the figures): '
              'Yamauchi and Akiyoshi 2002 (195/65 R15) as the seed reports them.', '',
              '| tire | measured peak | measured [Hz] | model [Hz] | residual |',
              '|---|---|---|---|---|']
    for row in peaks:
        model = '-' if row['model_hz'] is None else f'{row["model_hz"]:.1f}'
        res = '-' if row['residual'] is None else f'{100 * row["residual"]:+.1f} %'
        lines.append(f'| {row["case"]} | {row["peak"]} | {row["measured_hz"]:.0f} | '
                     f'{model} | {res} |')
    lines += ['', '## Figures', ''] + [
        f'- `{name}.png` (data in `{name}.csv`)' for name in (
            'free_fz', 'free_mx', 'deformed_fz', 'deformed_mx', 'free_point_accelerance',
            'loaded_point_accelerance', 'loaded_hub_accelerance', 'free_modal_amplitudes')]
    if not args.no_studies:
        lines += _chapter_4(config, out, progress)
    path = os.path.join(out, 'README.md')
    with open(path, 'w', encoding='utf-8') as f:
        f.write('\n'.join(lines) + '\n')
    write_html(os.path.join(out, 'report.html'), lines, out)
    return path


def _inline(text: str) -> str:
    """Escape a markdown line for HTML, with `code` spans."""
    parts = html.escape(text).split('`')
    return ''.join(f'<code>{p}</code>' if i % 2 else p for i, p in enumerate(parts))


def markdown_to_html(lines) -> str:
    """Convert the report's markdown (headings, tables, lists, paragraphs) to HTML."""
    body, table, items = [], [], []

    def flush():
        if table:
            rows = [r for r in table if not set(r.replace('|', '').strip()) <= set('-: ')]
            cells = [[c.strip() for c in r.strip().strip('|').split('|')] for r in rows]
            head = ''.join(f'<th>{_inline(c)}</th>' for c in cells[0])
            rest = ''.join('<tr>' + ''.join(f'<td>{_inline(c)}</td>' for c in row) + '</tr>'
                           for row in cells[1:])
            body.append(f'<table><thead><tr>{head}</tr></thead><tbody>{rest}</tbody>'
                        '</table>')
            table.clear()
        if items:
            body.append('<ul>' + ''.join(f'<li>{_inline(i)}</li>' for i in items) + '</ul>')
            items.clear()
    for line in lines:
        if line.startswith('|'):
            table.append(line)
            continue
        if line.startswith('- '):
            items.append(line[2:])
            continue
        flush()
        if line.startswith('#'):
            level = min(6, len(line) - len(line.lstrip('#')))
            body.append(f'<h{level}>{_inline(line.lstrip("#").strip())}</h{level}>')
        elif line.strip():
            body.append(f'<p>{_inline(line)}</p>')
    flush()
    return '\n'.join(body)


def write_html(path: str, lines, out: str) -> None:
    """Write one self-contained HTML page: the tables of ``lines`` and every PNG of out."""
    figures = []
    for png in sorted(glob.glob(os.path.join(out, '*.png'))) + sorted(
            glob.glob(os.path.join(out, 'studies', '*.png'))):
        with open(png, 'rb') as f:
            data = base64.b64encode(f.read()).decode('ascii')
        name = os.path.relpath(png, out)
        figures.append(f'<figure><img alt="{html.escape(name)}" '
                       f'src="data:image/png;base64,{data}"><figcaption>'
                       f'{html.escape(name)}</figcaption></figure>')
    page = ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            '<title>tirecav report</title><style>'
            'body{font-family:sans-serif;max-width:60em;margin:auto;padding:1em}'
            'table{border-collapse:collapse;margin:1em 0}'
            'td,th{border:1px solid #bbb;padding:.2em .5em;text-align:left}'
            'img{max-width:100%}figure{margin:1.5em 0}</style></head><body>\n'
            + markdown_to_html(lines) + '\n<h2>Figures</h2>\n' + '\n'.join(figures)
            + '\n</body></html>\n')
    with open(path, 'w', encoding='utf-8') as f:
        f.write(page)


def _chapter_4(config, out, progress) -> list:
    """Run the Chapter 4 design studies (free tire) into ``out/studies``; summarise them."""
    from tirecav_core import studies
    from tirecav_ros.cli import cmd_study
    lines = ['', '## Chapter 4: cavity controls (free tire, `tirecav study`)', '',
             '| study | setting | cavity peak [Hz] | reduction of the cavity peak [dB] | '
             'split [Hz] |', '|---|---|---|---|---|']
    sub = os.path.join(out, 'studies')
    for name in studies.STUDIES:
        progress.stage(f'{name} study')
        result = studies.run_study(name, config, 'free')
        _, summary = cmd_study.write_study(result, sub)
        for s in summary['settings']:
            split = s['split_hz']
            text = f'{split[0]:.1f} / {split[1]:.1f}' if split else '-'
            lines.append(f'| {name} | {s["label"]} | {s["peak_hz"]:.1f} | '
                         f'{s["reduction_db"]:.2f} | {text} |')
        if 'optimum' in summary:
            o = summary['optimum']
            lines.append(f'| {name} | optimum {o["value"]:.4f} m | | {o["reduction_db"]:.2f} |'
                         f' c/(4 f_010) = {summary["quarter_wave_length_m"]:.4f} m |')
    lines += ['', 'Figures, CSV and JSON per study: `studies/`.']
    return lines
