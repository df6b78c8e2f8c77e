"""
``tirecav fleet``: many bags or many design points as tasks of a Dask cluster.

``tirecav fleet replay BAG... --out DIR`` replays each bag as one task
(:mod:`tirecav_ros.fleet.replay`): ``DIR/<name>/`` is what ``tirecav replay BAG --out
DIR/<name>`` writes, ``DIR/<name>.json`` the record that marks it complete, and
``DIR/summary.csv`` has one row per bag (and wheel). Bags whose output is complete are
not replayed again; a bag that fails gets a ``failed`` row with its error and the others
go on. Exit status 0 when every bag is ``ok``, 1 when one failed or rejected more than
``--max-rejected`` of its samples, 2 on bad options (and an unreachable scheduler).

``tirecav fleet study --grid NAME=START:STOP:COUNT ... --out DIR`` evaluates the product
of the grids (:mod:`tirecav_core.sweeps`, :mod:`tirecav_ros.fleet.study`) and writes
``DIR/study.csv`` and ``DIR/study.png``. Exit status 1 when a point failed.

Both take ``--workers N`` (an embedded cluster of N processes on 127.0.0.1, default the
CPU count; 0 runs every task in this process, the reference) or ``--scheduler ADDRESS``
(an existing cluster: docs/fleet.md), and show a progress bar of the tasks on standard
error when it is a terminal.
"""

import argparse
import os
import sys
import time

from tirecav_core.errors import InputError, ParameterError
from tirecav_ros.cli.progress import add_quiet_arg, Progress

#: Exit status of a fleet in which a bag or a point failed.
EXIT_FAILED = 1


def register(subparsers) -> None:
    """Add the ``fleet`` subcommand and its ``replay`` and ``study``."""
    from tirecav_ros.cli.cmd_replay import add_replay_options
    from tirecav_ros.cli.common import add_config_args
    parser = subparsers.add_parser(
        'fleet', help='replay many bags or sweep a design on a Dask cluster',
        description='Tasks on an embedded local cluster (default) or an existing Dask '
                    'cluster: many bags replayed, or a grid of design points.')
    sub = parser.add_subparsers(dest='fleet_command', metavar='{replay,study}')
    sub.required = True
    rp = sub.add_parser('replay', help='replay every bag; one output bag and one summary '
                        'row per bag', description='Replay each bag as one task, as '
                        '`tirecav replay` does; write DIR/<name>/ and DIR/summary.csv.')
    rp.add_argument('bags', nargs='+', metavar='BAG',
                    help='input bags (directories or .mcap files), as the workers see them')
    rp.add_argument('--out', required=True, metavar='DIR', help='output directory')
    add_replay_options(rp)
    _add_cluster_args(rp)
    rp.set_defaults(func=run_replay)
    sp = sub.add_parser('study', help='FRF features over the product of parameter grids',
                        description='Each point of the product of the grids: its FRF '
                        'reduced to the cavity peaks of F_z and F_x and their reduction '
                        'against the baseline with the controls off.')
    sp.add_argument('--grid', action='append', required=True, metavar='NAME=START:STOP:COUNT',
                    help='COUNT values of parameter NAME from START to STOP (repeatable; '
                         'the product of the grids is swept)')
    sp.add_argument('--case', choices=('free', 'deformed'), default='deformed')
    sp.add_argument('--fmin', type=float, default=150.0, metavar='HZ')
    sp.add_argument('--fmax', type=float, default=300.0, metavar='HZ')
    sp.add_argument('--df', type=float, default=0.5, metavar='HZ')
    sp.add_argument('--out', required=True, metavar='DIR', help='output directory')
    add_config_args(sp)
    _add_cluster_args(sp)
    sp.set_defaults(func=run_study)


def _add_cluster_args(parser) -> None:
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--scheduler', metavar='ADDRESS', default=None,
                       help='address of a running Dask scheduler (tcp://HOST:8786)')
    where.add_argument('--workers', type=int, default=None, metavar='N',
                       help='worker processes of an embedded cluster on 127.0.0.1 '
                            '(default: the CPU count; 0: every task in this process)')
    add_quiet_arg(parser)


def _runner(args):
    from tirecav_ros.fleet.cluster import TaskRunner
    return TaskRunner(args.scheduler, args.workers)


def _out_dir(path: str) -> str:
    path = os.path.abspath(path)
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise InputError(f'--out {path}: {exc.strerror}') from None
    return path


def _elapsed(t0: float, t_up: float, t_end: float, serial: bool) -> str:
    """Return the time of the tasks, and the cluster's start-up on a cluster [s]."""
    text = f'{t_end - t_up:.1f} s'
    return text if serial else text + f' (+ {t_up - t0:.1f} s to start or reach the cluster)'


def run_replay(args: argparse.Namespace) -> int:
    """Replay every bag; write the summary; return the exit status."""
    from tirecav_ros.cli.common import write_csv
    from tirecav_ros.fleet import replay as fr

    if not 0.0 <= args.max_rejected <= 1.0:
        raise ParameterError('--max-rejected', f'expected a share in [0, 1], got '
                             f'{args.max_rejected}')
    clash = fr.duplicate_names(args.bags)
    if clash:
        raise InputError(clash)
    out_dir = _out_dir(args.out)
    bags = [os.path.abspath(b) for b in args.bags]
    options = {k: getattr(args, k) for k in fr.OPTION_NAMES}
    if options['config']:
        options['config'] = os.path.abspath(options['config'])
    results = [None] * len(bags)
    t0 = time.perf_counter()
    with _runner(args) as runner, Progress('tirecav fleet replay', bags, args.quiet,
                                           unit='bag') as progress:
        t_up = time.perf_counter()
        items = [(bag, out_dir, options) for bag in bags]
        for outcome in runner.run(fr.replay_task, items, prefix='tirecav-replay'):
            name = fr.bag_name(bags[outcome.index])
            results[outcome.index] = outcome.value or {
                'rows': [fr.failed_row(name, outcome.error)], 'skipped': False}
            progress.advance(name)
        t_end = time.perf_counter()
        where = runner.describe()
        elapsed = _elapsed(t0, t_up, t_end, runner.serial)
    rows = [row for r in results for row in r['rows']]
    cols = {c: [row[c] for row in rows] for c in fr.COLUMNS}
    summary = os.path.join(out_dir, 'summary.csv')
    write_csv(summary, cols, atomic=True)
    bad = [row for row in rows if row['status'] != fr.OK]
    for row in bad:
        what = row['error'] or (f'{row["rejected"]} of {row["samples"]} road samples '
                                'rejected, more than --max-rejected')
        print(f'tirecav fleet replay: {row["status"]}: {row["bag"]}: {what}', file=sys.stderr)
    skipped = sum(1 for r in results if r.get('skipped'))
    failed = sum(1 for r in results if any(row['status'] == fr.FAILED for row in r['rows']))
    print(f'{len(bags)} bag{"s" if len(bags) != 1 else ""} on {where} in {elapsed}: '
          f'{len(bags) - failed} with '
          f'output ({skipped} complete already), {failed} failed; '
          f'{sum(1 for row in rows if row["status"] == fr.REJECTED)} rows over '
          '--max-rejected')
    print(f'wrote {summary}')
    return EXIT_FAILED if bad else 0


def run_study(args: argparse.Namespace) -> int:
    """Evaluate every point of the sweep; write the table and the figure."""
    from tirecav_core import sweeps
    from tirecav_ros.cli.common import frequency_grid, load_config, write_csv
    from tirecav_ros.fleet import study as fs

    config = load_config(args)
    freq = frequency_grid(args.fmin, args.fmax, args.df, minimum=3)
    grids = [sweeps.parse_grid(text) for text in args.grid]
    points = sweeps.sweep_points(grids)
    configs = [sweeps.point_config(config, p) for p in points]
    bases = [sweeps.baseline_config(c) for c in configs]
    jobs = {}                                   # key -> config, first appearance first
    for c in configs + bases:
        jobs.setdefault(fs.config_key(c), c)
    keys = list(jobs)
    order = sweeps.order_points([jobs[k] for k in keys], args.case)
    out_dir = _out_dir(args.out)
    features = {}
    errors = {}
    builds = 0
    workers = set()
    t0 = time.perf_counter()
    with _runner(args) as runner, Progress('tirecav fleet study',
                                           [keys[i] for i in order], args.quiet,
                                           unit='model') as progress:
        t_up = time.perf_counter()
        items = [(jobs[keys[i]].values, args.case, freq.tolist()) for i in order]
        for outcome in runner.run(fs.study_task, items, prefix='tirecav-study'):
            key = keys[order[outcome.index]]
            if outcome.error is None:
                features[key] = outcome.value['features']
                builds += outcome.value['builds']
                workers.add(outcome.value['worker'])
            else:
                errors[key] = outcome.error
            progress.advance(f'{len(features) + len(errors)} of {len(keys)}')
        t_end = time.perf_counter()
        where = runner.describe()
        elapsed = _elapsed(t0, t_up, t_end, runner.serial)
    point_keys = [fs.config_key(c) for c in configs]
    base_keys = [fs.config_key(b) for b in bases]
    errs = []
    for k, b in zip(point_keys, base_keys):
        text = errors.get(k) or (f'baseline: {errors[b]}' if b in errors else '')
        errs.append(' '.join(text.split()))
    cols = fs.table(grids, points, [features.get(k) for k in point_keys],
                    [features.get(k) for k in base_keys], errs)
    csv_path = os.path.join(out_dir, 'study.csv')
    png_path = os.path.join(out_dir, 'study.png')
    write_csv(csv_path, cols, atomic=True)
    fs.plot(png_path, grids, cols, args.case)
    distinct = len({sweeps.structure_key(jobs[k], args.case) for k in keys})
    print(f'{len(points)} points ({len(keys)} models with the baselines) on {where} in '
          f'{elapsed}; structural blocks built {builds} times for {distinct} distinct '
          f'on {len(workers)} worker{"s" if len(workers) != 1 else ""}')
    for point, text in zip(points, errs):
        if text:
            where = ', '.join(f'{n}={v:g}' for n, v in point.items())
            print(f'tirecav fleet study: failed: {where}: {text}', file=sys.stderr)
    print(f'wrote {csv_path}, {png_path}')
    return EXIT_FAILED if any(errs) else 0
