"""
Benchmark: ``tirecav fleet replay`` on 1 against 2 workers of an embedded cluster.

Writes ``--bags`` ISO 8608 class C input bags (``--duration`` s at ``--rate-hz``, 72 km/h,
hub following below 12 Hz, distinct seeds), then runs the same command,
``tirecav fleet replay BAGS --out DIR --config config/seed_molisani_2004.yaml --workers
N --quiet``, as a user runs it, for N = 0 (every bag in the command's own process: the
serial reference), 1 and 2, into fresh output directories, and prints for each the wall
time of the command, the cluster start-up the command reports, the time of the tasks and
bags per second (per worker) and the CPU time of all the command's processes (the
workers are its children), which on a shared machine says more than the wall time. It
then measures the per-task overhead of the cluster: the round trip of tasks that do
nothing (``os.getpid``) submitted as the fleet submits bags, on one warm worker.

The model is the seed's preset (its simulator sets up in about a second; the default
tire's takes minutes and would measure the set-up alone). Each task sets up its own
simulator, as ``tirecav replay`` does: the set-up is part of the per-bag cost.

Run: ``.venv/bin/python bench/bench_fleet.py [--bags N] [--duration S] [--rate-hz R]``.
"""

import argparse
import contextlib
import io
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEED = os.path.join(ROOT, 'config', 'seed_molisani_2004.yaml')
EXE = os.path.join(os.path.dirname(sys.executable), 'tirecav')


def _children_cpu_s() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def _fleet(bags, out, workers):
    """Run the fleet command; return (wall [s], tasks [s], start-up [s], CPU [s])."""
    t0 = time.perf_counter()
    cpu0 = _children_cpu_s()
    r = subprocess.run([EXE, 'fleet', 'replay', *bags, '--out', out, '--config', SEED,
                        '--workers', str(workers), '--quiet'], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    cpu = _children_cpu_s() - cpu0
    if r.returncode != 0:
        raise SystemExit(f'fleet replay --workers {workers} failed: {r.stderr}')
    m = re.search(r' in ([0-9.]+) s(?: \(\+ ([0-9.]+) s to start)?', r.stdout)
    return wall, float(m.group(1)), float(m.group(2) or 0.0), cpu


def _task_overhead(count: int) -> float:
    """Return the mean round trip of a no-op task on one warm worker [s]."""
    from tirecav_ros.fleet.cluster import TaskRunner
    with TaskRunner(workers=1) as runner:
        list(runner.run(os.getpid, [()] * 4))           # warm: connections, the worker
        t0 = time.perf_counter()
        list(runner.run(os.getpid, [()] * count))
        return (time.perf_counter() - t0) / count


def main(argv=None) -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--bags', type=int, default=10, help='number of bags')
    parser.add_argument('--duration', type=float, default=5.0, help='bag duration [s]')
    parser.add_argument('--rate-hz', type=float, default=2000.0, help='road rate [Hz]')
    parser.add_argument('--noop-tasks', type=int, default=200,
                        help='no-op tasks for the per-task overhead')
    args = parser.parse_args(argv)

    from tirecav_ros.cli import main as tirecav
    work = tempfile.mkdtemp(prefix='bench_fleet.')
    try:
        bags = []
        for seed in range(1, args.bags + 1):
            path = os.path.join(work, 'in', f'road{seed:03d}')
            with contextlib.redirect_stdout(io.StringIO()):
                tirecav(['road', '--iso-class', 'C', '--speed-kmh', '72', '--duration',
                         str(args.duration), '--rate-hz', str(args.rate_hz), '--seed',
                         str(seed), '--hub-follow-hz', '12', '--quiet', '--out', path])
            bags.append(path)
        samples = int(round(args.duration * args.rate_hz))
        print(f'{args.bags} bags of {samples} road samples ({args.duration:g} s at '
              f'{args.rate_hz:g} Hz), seed preset, {os.cpu_count()} CPUs')
        print(f'load average before: {os.getloadavg()[0]:.1f}')
        print('| workers | command wall | cluster start | tasks | bags/s | bags/s per worker '
              '| CPU of the command (all processes) | CPU per bag |')
        print('|---|---|---|---|---|---|---|---|')
        tasks = {}
        cpus = {}
        for workers in (0, 1, 2):
            wall, run, start, cpu = _fleet(bags, os.path.join(work, f'out{workers}'), workers)
            tasks[workers] = run
            cpus[workers] = cpu
            per = args.bags / run / max(1, workers)
            label = '0 (serial)' if workers == 0 else str(workers)
            print(f'| {label} | {wall:.1f} s | {start:.1f} s | {run:.1f} s | '
                  f'{args.bags / run:.2f} | {per:.2f} | {cpu:.1f} s | '
                  f'{cpu / args.bags:.2f} s |')
        print(f'speed-up of the tasks, 2 workers against 1: {tasks[1] / tasks[2]:.2f} x; '
              f'1 worker against serial: {tasks[0] / tasks[1]:.2f} x')
        print(f'per bag: serial {tasks[0] / args.bags:.2f} s, 1 worker '
              f'{tasks[1] / args.bags:.2f} s (cluster cost per bag '
              f'{(tasks[1] - tasks[0]) / args.bags:+.2f} s, first tasks import the package)')
        print(f'CPU beyond the serial run: 1 worker {cpus[1] - cpus[0]:+.1f} s, 2 workers '
              f'{cpus[2] - cpus[0]:+.1f} s ({(cpus[2] - cpus[0]) / 2:.1f} s per worker: its '
              'process, imports and first model, the scheduler and nannies)')
        overhead = _task_overhead(args.noop_tasks)
        print(f'per-task overhead (no-op round trip, 1 warm worker, {args.noop_tasks} tasks): '
              f'{1e3 * overhead:.1f} ms')
        print(f'load average after: {os.getloadavg()[0]:.1f}')
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
