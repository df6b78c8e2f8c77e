"""
Benchmark of filling a tire's variant store ahead of a drive: one process against several.

``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_fill.py
[--jobs N] [--rounds 2] [--config FILE]``

Each round runs ``tirecav variants --config FILE --controls all --up-to-kmh 0`` (every
variant a node builds: the combinations that do not turn with the wheel and the
rotating-tube grids) twice on an empty store, first with ``--jobs 1`` (the baseline: one
process builds them one after the other), then with ``--jobs N`` (default: one process
per core), alternating so that both meet the same hour of the machine. Printed per run:
wall time and the CPU time of the command and its children; per round the wall-time
ratio; at the end whether both stores hold the same files.
"""

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time

from timing import parse_args, REPO


def children_cpu_s() -> float:
    """Return the user + system CPU time of the ended children of this process [s]."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def fill(config: str, store: str, jobs: int) -> tuple:
    """Run the command on an empty ``store``; return (wall [s], CPU [s], last line)."""
    shutil.rmtree(store, ignore_errors=True)
    exe = os.path.join(os.path.dirname(sys.executable), 'tirecav')
    cpu0, t0 = children_cpu_s(), time.perf_counter()
    done = subprocess.run([exe, 'variants', '--config', config, '--controls', 'all',
                           '--up-to-kmh', '0', '--store', store, '--jobs', str(jobs)],
                          capture_output=True, text=True, cwd=REPO)
    wall, cpu = time.perf_counter() - t0, children_cpu_s() - cpu0
    if done.returncode != 0:
        raise SystemExit(f'tirecav variants --jobs {jobs} failed: {done.stderr}')
    return wall, cpu, done.stdout.strip().splitlines()[-1]


def files(store: str) -> set:
    """Return the paths of the variant arrays under ``store``."""
    return {os.path.relpath(os.path.join(folder, f), store)
            for folder, _, names in os.walk(store) for f in names if f.endswith('.npy')}


def main() -> None:
    """Print the timings."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1)
    parser.add_argument('--rounds', type=int, default=2)
    args = parse_args(parser, config=True)
    work = tempfile.mkdtemp(prefix='tirecav-bench-fill-')
    try:
        stores = {j: os.path.join(work, f'store-{j}') for j in (1, args.jobs)}
        for r in range(args.rounds):
            walls = {}
            for jobs, store in stores.items():
                wall, cpu, last = fill(args.config, store, jobs)
                walls[jobs] = wall
                print(f'round {r + 1}, --jobs {jobs}: {wall:.1f} s wall, {cpu:.1f} CPU s; '
                      f'{last.split(";")[0]}', flush=True)
            print(f'round {r + 1}: --jobs {args.jobs} takes {walls[args.jobs] / walls[1]:.2f} '
                  'of the wall time of --jobs 1', flush=True)
        same = files(stores[1]) == files(stores[args.jobs])
        print(f'both stores hold the same {len(files(stores[1]))} arrays: {same}')
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    main()
