"""
Where the tasks of ``tirecav fleet`` run: in this process, an embedded cluster, or a cluster.

A :class:`TaskRunner` runs one function over a list of items and yields each outcome as
it completes, in completion order, with the index of its item:

- ``workers=0``: in this process, one item after the other (the serial reference);
- ``workers=N`` (default: the CPU count): an embedded ``distributed.LocalCluster`` of N
  worker processes with one thread each, its scheduler and workers (and their HTTP
  servers of health and metrics routes) listening on the loopback interface only
  (127.0.0.1), no dashboard;
- ``scheduler=ADDRESS``: an existing Dask cluster (``tcp://host:8786``), started with
  ``dask scheduler`` and ``dask worker ADDRESS`` (docs/fleet.md).

On a cluster the scheduler reschedules the tasks of a worker that dies (up to
``distributed.scheduler.allowed-failures`` times, 3 by default); a task that raised is
reported as an :class:`Outcome` with its error and the others go on. Tasks must
therefore be idempotent and must write their files atomically (temporary + rename), so
that a task run twice, or cut short and run again, leaves what one run leaves.
"""

from __future__ import annotations

import logging
import os
from typing import Any, Callable, Iterator, NamedTuple, Optional, Sequence
import uuid

from tirecav_core.errors import InputError, ParameterError

#: Loopback only: an embedded cluster never listens beyond this machine.
LOCAL_HOST = '127.0.0.1'
#: Address schemes of a scheduler in another process.
NETWORK_SCHEMES = ('tcp', 'tls', 'ws', 'wss')
#: Dask configuration of the embedded cluster's workers: no sampling profiler.
PROFILER_OFF = {'distributed.worker.profile.enabled': False}
#: How long connecting to ``--scheduler`` may take before the run is refused [s].
CONNECT_TIMEOUT_S = 10.0


class Outcome(NamedTuple):
    """
    The outcome of one task.

    Attributes
    ----------
    index : int
        Position of the task's item in the list given to :meth:`TaskRunner.run`.
    value : object
        What the task returned (None when it raised).
    error : str or None
        ``Type: message`` of the exception the task raised, or None.

    """

    index: int
    value: Any
    error: Optional[str]


def default_workers() -> int:
    """Return the default number of workers of an embedded cluster: the CPU count."""
    return max(1, os.cpu_count() or 1)


def worker_name() -> str:
    """Return the address of the Dask worker running the caller, or ``local``."""
    try:
        from distributed import get_worker
        return str(get_worker().address)
    except (ImportError, ValueError):
        return 'local'


def check_address(address: str) -> None:
    """
    Refuse a scheduler address that is not ``tcp://HOST:PORT`` (or tls, ws, wss).

    A malformed address is refused before a client is made: a client that fails to parse
    it lingers and waits 20 s at exit.
    """
    from distributed.comm.addressing import parse_address, parse_host_port
    try:
        scheme, location = parse_address(address)
        if scheme not in NETWORK_SCHEMES:
            raise ValueError(f'scheme {scheme}:// is not one of '
                             f'{", ".join(s + "://" for s in NETWORK_SCHEMES)}')
        parse_host_port(location)
    except ValueError as exc:
        raise ParameterError('--scheduler', f'expected tcp://HOST:PORT, got {address!r} '
                             f'({exc})') from None


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f'{type(exc).__name__}: {text[0] if text else ""}'.rstrip(': ')


class TaskRunner:
    """
    Run tasks in this process, on an embedded local cluster, or on an existing cluster.

    Use as a context manager; the embedded cluster is shut down on exit.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://10.0.0.5:8786``).
    workers : int, optional
        Number of worker processes of the embedded cluster (0: run in this process;
        default :func:`default_workers`). Ignored with ``scheduler``.

    """

    def __init__(self, scheduler: Optional[str] = None,
                 workers: Optional[int] = None) -> None:
        if scheduler is not None and workers is not None:
            raise ParameterError('--workers', 'give --scheduler or --workers, not both')
        if workers is not None and workers < 0:
            raise ParameterError('--workers', f'expected 0 (this process) or more, got '
                                 f'{workers}')
        self.scheduler = scheduler
        self.workers = default_workers() if scheduler is None and workers is None \
            else workers
        self.client = None
        self._cluster = None

    @property
    def serial(self) -> bool:
        """Return whether the tasks run in this process."""
        return self.scheduler is None and self.workers == 0

    def describe(self) -> str:
        """Return one line saying where the tasks run."""
        if self.serial:
            return 'this process'
        n = len(self.client.scheduler_info().get('workers', {})) if self.client else 0
        where = self.scheduler or f'an embedded cluster on {LOCAL_HOST}'
        return f'{n} worker{"s" if n != 1 else ""} of {where}'

    def __enter__(self) -> 'TaskRunner':
        if self.serial:
            return self
        from distributed import Client, LocalCluster
        if self.scheduler is not None:
            check_address(self.scheduler)
            try:
                self.client = Client(self.scheduler, timeout=CONNECT_TIMEOUT_S,
                                     set_as_default=False)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                raise InputError(f'--scheduler {self.scheduler}: cannot connect '
                                 f'({_describe(exc)})') from None
            return self
        # Every server on the loopback interface, the HTTP ones (health, metrics) too: on
        # their own they bind every interface. The workers' logs are silenced: what goes
        # wrong in a task reaches the caller as its Outcome.
        loopback = f'{LOCAL_HOST}:0'
        import dask
        # The workers' sampling profiler (every 10 ms) cost about 0.3 s of CPU per bag
        # (bench_fleet); nothing here reads its profiles. The nannies pass the setting on.
        with dask.config.set(PROFILER_OFF):
            self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                         processes=True, host=LOCAL_HOST,
                                         dashboard_address=loopback,
                                         worker_dashboard_address=loopback,
                                         scheduler_kwargs={'dashboard': False},
                                         silence_logs=logging.CRITICAL)
        self.client = Client(self._cluster, set_as_default=False)
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()
        self.client = self._cluster = None

    def run(self, func: Callable, items: Sequence, prefix: str = 'tirecav'
            ) -> Iterator[Outcome]:
        """
        Run ``func(*item)`` for every item; yield an :class:`Outcome` as each completes.

        Parameters
        ----------
        func : callable
            A module-level function (workers import it by name).
        items : sequence of tuple
            The positional arguments of each task.
        prefix : str
            Start of the task keys (they name the tasks in the scheduler's logs).

        """
        if self.serial:
            for i, item in enumerate(items):
                try:
                    yield Outcome(i, func(*item), None)
                except Exception as exc:        # reported as on a cluster; the rest go on
                    yield Outcome(i, None, _describe(exc))
            return
        from distributed import as_completed
        run_id = uuid.uuid4().hex[:8]
        futures = [self.client.submit(func, *item, key=f'{prefix}-{run_id}-{i}', pure=False)
                   for i, item in enumerate(items)]
        index = {f.key: i for i, f in enumerate(futures)}
        for future in as_completed(futures, loop=self.client.loop):
            i = index[future.key]
            if future.status == 'finished':
                yield Outcome(i, future.result(), None)
            elif future.status == 'error':
                yield Outcome(i, None, _describe(future.exception()))
            else:                               # cancelled: the scheduler went away
                yield Outcome(i, None, f'task {future.status}')
            future.release()
