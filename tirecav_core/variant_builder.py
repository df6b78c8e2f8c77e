"""
The builder process of :class:`tirecav_core.variants.VariantFactory` (``builder='process'``).

``python -m tirecav_core.variant_builder`` reads JSON lines on standard input: first
``{"config": values, "case": case, "store": root, "slots": n, "basis_min_states": n,
"now": [key, ...]}``, then any number of ``{"keys": [key, ...]}`` (or ``{"first": [key,
...]}``: those before everything queued; ``{"slots": n}``: the store's build slots it may
take from now on, :attr:`~tirecav_core.variants.VariantStore.slots`); it builds each key
into the store and answers ``{"done": key}`` or ``{"error": key, "message": text}`` on
standard output, one line each, in the order it finishes them.

The ``now`` keys (a node's start: it waits for them, nothing streams yet) are built
first, at the priority the process started with and without a slot, so that the
start-up keys of every builder on the store are built at once. Then the process lowers
itself to idle CPU (SCHED_IDLE, nice 19) for good and builds the queue on
:data:`WORKERS` threads, the builds of one store sharing its slots
(:data:`~tirecav_core.variants.BUILD_SLOTS` while a stream runs, one per core before any
exists) across processes
(:meth:`VariantStore.build_turn`). A key that another process is building (its store
lock is taken) is put back at the end of the queue; the last keys are waited for. It
ends when its standard input closes (the factory closed, or the process that started it
ended).
"""

from __future__ import annotations

from collections import deque
import json
import os
import signal
import sys
import threading
from typing import Deque, Optional

from tirecav_core.parameters import ModelConfig
from tirecav_core.variants import (BASIS_MIN_STATES, BUILD_SLOTS, VariantBuildError,
                                   VariantFactory, VariantKey, VariantStore)

#: Threads that build the queue. One: an assembly is mostly interpreter work, and two
#: builds in one process share its interpreter lock (measured 2026-12-18, one node on an
#: empty store, every variant of the default tire: 107 s and 123 CPU s with a thread per
#: core, 97 s and 94 CPU s with one; four nodes 69 s and 67 s); the builders of the other
#: wheels of a car take the other build slots of the store (``variants.BUILD_SLOTS``).
#: Which way a grid variant is made (decomposed or reflected) does not depend on timing
#: (``VariantFactory._mirrored``).
WORKERS = 1


def _idle_priority() -> None:
    """Lower the calling thread (and the threads it starts from now on) to idle CPU."""
    try:
        os.nice(19)
        # only when a core would otherwise idle (Linux), below any nice level
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (OSError, AttributeError):
        pass


def main() -> int:
    """Run the builder loop (see the module docstring); return the exit status."""
    # Ctrl-C in a terminal reaches the whole process group: the node shuts down and
    # closes our standard input, which ends this process; no traceback of our own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stdin, stdout = sys.stdin, sys.stdout
    first = stdin.readline()
    if not first:
        return 0
    init = json.loads(first)
    if not init.get('now'):
        _idle_priority()
    factory = VariantFactory(ModelConfig.from_params(init['config']), init['case'],
                             store=VariantStore(init['store'],
                                                init.get('slots', BUILD_SLOTS)),
                             basis_min_states=init.get('basis_min_states',
                                                       BASIS_MIN_STATES))
    # Another version of the code than the node's (tirecav updated while it runs): its
    # variants would land in a scope the node never reads. Every key fails, saying so.
    mismatch = None
    if init.get('scope') not in (None, factory.scope):
        mismatch = ('the code of the builder differs from that of the node (store scope '
                    f'{factory.scope}, the node: {init["scope"]}): tirecav was changed '
                    'while the node ran; restart the node')
    queue: Deque[VariantKey] = deque()
    ready = threading.Condition()
    closed = [False]

    def read() -> None:
        for line in stdin:
            try:
                message = json.loads(line)
                if 'slots' in message:
                    factory.store.slots = max(1, int(message['slots']))
                    continue
                first = 'first' in message
                keys = [VariantKey.from_json(k) for k in message['first' if first else 'keys']]
            except (ValueError, KeyError, TypeError):
                continue
            with ready:
                if first:               # a control switch waits for these: before the rest
                    for key in reversed(keys):
                        if key in queue:
                            queue.remove(key)
                        queue.appendleft(key)
                else:
                    queue.extend(keys)
                ready.notify_all()
        with ready:
            closed[0] = True
            ready.notify_all()

    threading.Thread(target=read, daemon=True).start()
    out_lock = threading.Lock()
    deferred = [0]
    deferred_now = [0]

    def emit(line: dict) -> bool:
        with out_lock:
            try:
                stdout.write(json.dumps(line) + '\n')
                stdout.flush()
            except (BrokenPipeError, OSError, ValueError):
                return False
        return True

    now = [VariantKey.from_json(k) for k in init.get('now', ())]
    now_set = set(now)
    if now:
        with ready:
            for key in reversed(now):
                if key in queue:
                    queue.remove(key)
                queue.appendleft(key)

    def work() -> None:
        # A thread starts at the process's priority and lowers itself for good with the
        # first key it takes that is not a start-up key (one the node waits for).
        lowered = not now
        while True:
            with ready:
                while not queue and not closed[0]:
                    ready.wait()
                if closed[0]:
                    return
                key = queue.popleft()
                # the other combinations at the same wheel angle follow on this thread:
                # they share one undamped decomposition (assembly._undamped_modes)
                same = []
                while (queue and queue[0].angle_index == key.angle_index is not None
                       and queue[0].speed_mm_s == key.speed_mm_s):
                    same.append(queue.popleft())
                # a key another builder holds goes to the back while there is other work
                # (a start-up key: behind the other start-up keys)
                if key in now_set:
                    wait = deferred_now[0] >= sum(1 for k in queue if k in now_set)
                else:
                    wait = deferred[0] >= len(queue)
            if key not in now_set and not lowered:
                _idle_priority()
                lowered = True
            if key in now_set:
                if answer_start_up(key, wait) is False:
                    return
                group = same
            else:
                group = [key] + same
            if group and answer_group(group, wait) is False:
                return

    def failed(key: VariantKey, exc: Exception) -> dict:
        return {'error': key.to_json(), 'message': f'{type(exc).__name__}: {exc}'}

    def answer_start_up(key: VariantKey, wait: bool) -> Optional[bool]:
        """
        Build or load a start-up key and answer; None: put back (another builder has it).

        The node waits for it while nothing streams yet: built at this thread's (normal)
        priority and without a slot, so that the start-up keys of every builder on the
        store are built at once and take the cores from the grid builds, which run at
        idle priority.
        """
        try:
            if mismatch is not None:
                raise VariantBuildError(mismatch)
            variant = factory.get(key) if wait else factory.try_get(key)
        except Exception as exc:        # report and go on with the rest of the queue
            line = failed(key, exc)
        else:
            if variant is None:
                with ready:
                    queue.insert(sum(1 for k in queue if k in now_set), key)
                    deferred_now[0] += 1
                return None
            line = {'done': key.to_json()}
        with ready:
            deferred_now[0] = 0
        return emit(line)

    def answer_group(group, wait: bool) -> Optional[bool]:
        """
        Build or load the keys of one wheel angle (or one key) and answer each.

        One build per slot and store: the builders of the four wheels take turns instead
        of four eigen-decompositions at once thrashing the caches the streams run in.
        Under the slot the store locks of the whole group are taken at once, so that the
        combinations of one angle, which share its undamped decomposition, are built by
        one thread (another builder that finds one locked leaves the angle to it). Keys
        another builder holds are waited for without a slot, or put back while there is
        other work. None: some were put back.
        """
        lines, held = [], []
        try:
            if mismatch is not None:
                raise VariantBuildError(mismatch)
            todo = []
            for key in group:
                if factory.store.contains(factory.scope, key):
                    factory.get(key)
                    lines.append({'done': key.to_json()})
                else:
                    todo.append(key)
            if todo:
                with factory.store.build_turn():
                    locks = [factory.store.lock(factory.scope, k, blocking=False)
                             for k in todo]
                    try:
                        for key, lock in zip(todo, locks):
                            if lock is None:
                                held.append(key)
                                continue
                            try:
                                factory.build_held(key)
                            except Exception as exc:    # the group goes on
                                lines.append(failed(key, exc))
                            else:
                                lines.append({'done': key.to_json()})
                            finally:
                                lock.release()
                    finally:
                        for lock in locks:
                            if lock is not None:
                                lock.release()
            if held and wait:
                for key in held:
                    try:
                        factory.get(key)
                    except Exception as exc:
                        lines.append(failed(key, exc))
                    else:
                        lines.append({'done': key.to_json()})
                held = []
        except Exception as exc:        # report and go on with the rest of the queue
            done = {tuple(line.get('done') or line['error']) for line in lines}
            lines += [failed(k, exc) for k in group if tuple(k.to_json()) not in done]
            held = []
        with ready:
            if held:
                queue.extend(held)
                deferred[0] += len(held)
            if lines:
                deferred[0] = 0 if not held else deferred[0]
        for line in lines:
            if not emit(line):
                return False
        return None if held else True

    workers = [threading.Thread(target=work, daemon=True) for _ in range(WORKERS)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    return 0


if __name__ == '__main__':
    sys.exit(main())
