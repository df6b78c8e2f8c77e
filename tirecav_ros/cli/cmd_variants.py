"""
``tirecav variants``: fill the node's variant store ahead of a run, speeds included.

A node builds what it has not met before in a separate process at the lowest CPU
priority; on a machine whose cores the streams keep busy that can take longer than a
speed ramp. This command builds the variants of every grid speed from 0 up to a speed
(``reduction.speed_step_kmh`` apart, and ``rolling.speed`` itself) into the same store
the nodes read (``variant_cache_dir``, else ``$TIRECAV_VARIANT_CACHE``, else
``$ROS_HOME/tirecav/variants``), so that a later node finds them built. Variants already
stored are left alone. ``--controls all`` also builds the rotating-tube grids a node's
background builder would make, so that nodes started on a filled store have every
control variant from their first sample. ``--jobs N`` builds on N processes at once (by
default one per core, at most one per GB of available memory: :func:`default_jobs`),
each variant once: they share the store's lock per variant, as the builders of a car's
four nodes do.
"""

import math
import os
import time
from typing import List, Optional

from tirecav_ros.cli.common import add_config_args, load_config

#: This process's factory in a ``--jobs`` worker (:func:`_worker_start`).
_WORKER_FACTORY = None

#: Memory a build process may take [bytes]: the default tire's grid peaked at 0.7 GB
#: anonymous, 1.0 GB resident, in a worker (2026-12-18).
WORKER_BYTES = 1 << 30


def default_jobs(cpus: Optional[int] = None, available_bytes: Optional[int] = None) -> int:
    """
    Return one build process per core, at most one per :data:`WORKER_BYTES` available.

    ``cpus`` and ``available_bytes`` default to this machine's (``os.cpu_count``, and
    ``MemAvailable`` of ``/proc/meminfo``; no cap where that cannot be read).
    """
    jobs = (os.cpu_count() or 1) if cpus is None else cpus
    if available_bytes is None:
        try:
            with open('/proc/meminfo', encoding='ascii') as f:
                available_bytes = next(int(line.split()[1]) * 1024 for line in f
                                       if line.startswith('MemAvailable:'))
        except (OSError, StopIteration, ValueError, IndexError):
            return max(1, jobs)
    return max(1, min(jobs, available_bytes // WORKER_BYTES))


def register(subparsers) -> None:
    """Add the ``variants`` subcommand."""
    p = subparsers.add_parser(
        'variants', help='build the control variants of a speed range into the store')
    add_config_args(p)
    p.add_argument('--up-to-kmh', type=float, default=130.0, metavar='V',
                   help='highest speed [km/h] (default 130; negative: reversing)')
    p.add_argument('--controls', choices=('current', 'all'), default='current',
                   help='current: the configured control combination (default); all: '
                        'every combination a node prepares, at every speed for those '
                        'that do not turn with the wheel, and the rotating-tube grids '
                        '(both acoustic-damping states) at the configured speed, which '
                        "a node's background builder makes after its start")
    p.add_argument('--store', metavar='DIR',
                   help="store folder (default: the node's, see the description)")
    p.add_argument('--jobs', type=int, default=None, metavar='N',
                   help='build processes at once (default: one per core, at most one per '
                        'GB of available memory; 1: in this process)')
    p.set_defaults(func=run)


def speed_points(factory, up_to: float):
    """Return the grid speeds [mm/s] from 0 to ``up_to`` [m/s] (and the configured one)."""
    step = factory.speed_step
    count = int(abs(up_to) / step + 1e-9)
    sign = 1.0 if up_to >= 0.0 else -1.0
    keys = [factory.speed_key(sign * k * step) for k in range(count + 1)]
    keys.append(factory.speed_key())
    return sorted(set(keys), key=abs)


def run(args) -> int:
    """Build the variants; print one line per variant."""
    from tirecav_core.errors import ParameterError
    from tirecav_core.simulation import combo_of
    from tirecav_core.variants import Combo, default_store_root, VariantFactory, VariantStore
    config = load_config(args)
    if not math.isfinite(args.up_to_kmh) or abs(args.up_to_kmh) > 360.0:
        raise ParameterError('--up-to-kmh', f'expected a finite speed within +-360 km/h, '
                             f'got {args.up_to_kmh!r}')
    jobs = default_jobs() if args.jobs is None else args.jobs
    if jobs < 1:
        raise ParameterError('--jobs', f'expected at least 1 process, got {jobs}')
    root = args.store or config.values['variant_cache_dir'] or default_store_root()
    factory = VariantFactory(config, 'deformed', store=VariantStore(root))
    current = combo_of({
        'cavity.enabled': config.cavity.enabled,
        'controls.secondary_cavities.enabled': config.secondary_cavities.enabled,
        'controls.acoustic_damping.enabled': config.acoustic_damping.enabled,
        'controls.acoustic_damping.loss_factor': config.acoustic_damping.loss_factor})
    grids = []
    if args.controls == 'all':
        loss = float(config.acoustic_damping.loss_factor)
        combos = [Combo(c, t, d, loss if d else None)
                  for c in (True, False) for t in (True, False) for d in (True, False)]
        grids = [c for c in combos if factory.dependent(c)]
        combos = [c for c in combos if not factory.dependent(c)]
        combos.sort(key=lambda c: c != current)
        grids.sort(key=lambda c: c != current)
    else:
        combos = [current]
    speeds = speed_points(factory, args.up_to_kmh / 3.6)
    print(f'store {root}; {len(combos)} control combinations x {len(speeds)} speeds '
          f'({factory.speed_step * 3.6:g} km/h apart)'
          + (f'; {len(grids)} rotating-tube grids of {factory.n_angles} wheel angles at '
             f'{factory.configured_speed * 3.6:g} km/h' if grids else ''))
    groups = [[key] for combo in combos for mm in speeds
              for key in factory.grid_keys(combo, mm)]
    # the combinations of one wheel angle together: they differ in their loss factors
    # only and share one undamped decomposition when built one after the other
    by_angle = list(zip(*(factory.grid_keys(combo) for combo in grids)))
    groups += [list(group) for group in by_angle]
    built = total = 0
    missing = sum(not factory.store.contains(factory.scope, key)
                  for group in groups for key in group)
    for key, took in _build(factory, groups, min(jobs, missing), root):
        built += took is not None
        total += 1
        what = 'stored already' if took is None else f'built in {took:.2f} s'
        print(f'{_describe(key)}: {what}', flush=True)
    factory.close()
    size = _folder_bytes(os.path.join(root, factory.scope))
    print(f'{built} built, {total - built} stored already; the store of this tire holds '
          f'{size / 1e6:.0f} MB (a speed variant of the default tire about 34 MB: a '
          'coarser reduction.speed_step_kmh or a lower --up-to-kmh makes it smaller)')
    return 0


def _build(factory, groups, jobs: int, root: str):
    """
    Yield ``(key, seconds)`` for each key of ``groups`` in order once it is in the store.

    ``seconds`` is the time its build took, None if it was stored already. With
    ``jobs`` > 1 the groups are built by that many new processes, a group by one of
    them (each process its own factory on the same store; a key locked by one is loaded
    by another once built; a wheel angle that is a reflection of another waits for that
    one's build).
    """
    if jobs <= 1:
        for group in groups:
            for key in group:
                yield key, _get(factory, key)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    from tirecav_core.errors import TirecavError
    from tirecav_core.variants import jsonable_values
    # one BLAS thread per process: the processes take the cores (read at their start)
    for name in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ.setdefault(name, '1')
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context('spawn'),
                               initializer=_worker_start,
                               initargs=(jsonable_values(factory.config.values), factory.case,
                                         root, factory.basis_min_states))
    try:
        futures = [pool.submit(_worker_get, group) for group in groups]
        for group, future in zip(groups, futures):
            try:
                done = future.result()
            except BrokenProcessPool:
                raise TirecavError('a build process ended before its variants were stored '
                                   '(killed, or out of memory?); what is stored stays: run '
                                   'the command again for the rest') from None
            yield from zip(group, done)
    finally:
        # Ctrl-C or a failed build: nothing queued starts; the builds under way end and
        # are stored whole (each is renamed into place), then the workers go
        pool.shutdown(wait=True, cancel_futures=True)


def _get(factory, key) -> Optional[float]:
    """Have ``key`` in the store; return its build time [s], None if it was there."""
    if factory.store.contains(factory.scope, key):
        factory.get(key)
        return None
    started = time.perf_counter()
    factory.get(key)
    return time.perf_counter() - started


def _worker_start(values: dict, case: str, root: str, basis_min_states: int) -> None:
    """Make this worker process's factory (the ``--jobs`` pool's initializer)."""
    global _WORKER_FACTORY
    import signal
    # Ctrl-C reaches the whole process group: the command stops the pool, the worker
    # finishes the build it is in
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from tirecav_core.parameters import ModelConfig
    from tirecav_core.variants import VariantFactory, VariantStore
    _WORKER_FACTORY = VariantFactory(ModelConfig.from_params(values), case,
                                     store=VariantStore(root),
                                     basis_min_states=basis_min_states)


def _worker_get(group) -> List[Optional[float]]:
    """Have the keys of ``group`` in the store in a worker process (:func:`_get`)."""
    return [_get(_WORKER_FACTORY, key) for key in group]


def _folder_bytes(path: str) -> int:
    """Return the bytes of the files under ``path`` (0 if it does not exist)."""
    total = 0
    for folder, _, files in os.walk(path):
        for name in files:
            try:
                total += os.path.getsize(os.path.join(folder, name))
            except OSError:
                pass
    return total


def _describe(key) -> str:
    """Return a line's description of a variant key."""
    flags = ', '.join(f'{name} {"on" if on else "off"}' for name, on in
                      (('cavity', key.cavity), ('tubes', key.tubes), ('damping', key.damping)))
    angle = '' if key.angle_index is None else f', grid angle {key.angle_index}'
    return f'{key.speed * 3.6:6.1f} km/h ({flags}{angle})'
