"""
Benchmark of filling a tire's variant store ahead of a drive: one process against several.

``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_fill.py
[--jobs N] [--rounds 2] [--config FILE]``

Each round runs ``tirecav variants --config FILE --controls all --up-to-kmh 0`` (every
variant a node builds: the combinations that do not turn with the wheel and the
rotating-tube grids) twice on an empty store, first with ``--jobs 1`` (the baseline: one
process builds them one after the other), then with ``--jobs N`` (default: the
command's own, ``cmd_variants.default_jobs``), alternating so that both meet the same
hour of the machine. Printed per run: wall time and the CPU time of the command and its
children; per round the wall-time ratio; at the end whether both stores hold the same
files.
"""

import argparse
import os
import shutil
import tempfile

from bench_wheels import fill_store
from timing import parse_args
from tirecav_ros.cli.cmd_variants import default_jobs


def files(store: str) -> set:
    """Return the paths of the variant arrays under ``store``."""
    return {os.path.relpath(os.path.join(folder, f), store)
            for folder, _, names in os.walk(store) for f in names if f.endswith('.npy')}


def main() -> None:
    """Print the timings."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--jobs', type=int, default=default_jobs())
    parser.add_argument('--rounds', type=int, default=2)
    args = parse_args(parser, config=True)
    work = tempfile.mkdtemp(prefix='tirecav-bench-fill-')
    try:
        stores = {j: os.path.join(work, f'store-{j}') for j in (1, args.jobs)}
        for r in range(args.rounds):
            walls = {}
            for jobs, store in stores.items():
                shutil.rmtree(store, ignore_errors=True)
                done = fill_store(store, False, dict(os.environ), jobs, args.config)
                walls[jobs] = done['wall_s']
                print(f'round {r + 1}, --jobs {jobs}: {done["wall_s"]:.1f} s wall, '
                      f'{done["cpu_s"]:.1f} CPU s; {done["summary"].split(";")[0]}',
                      flush=True)
            print(f'round {r + 1}: --jobs {args.jobs} takes {walls[args.jobs] / walls[1]:.2f} '
                  'of the wall time of --jobs 1', flush=True)
        same = files(stores[1]) == files(stores[args.jobs])
        print(f'both stores hold the same {len(files(stores[1]))} arrays: {same}')
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    main()
