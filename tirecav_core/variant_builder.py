"""
The builder process of :class:`tirecav_core.variants.VariantFactory` (``builder='process'``).

``python -m tirecav_core.variant_builder`` reads JSON lines on standard input: first
``{"config": values, "case": case, "store": root, "slots": n, "basis_min_states": n}``,
then any number of ``{"keys": [key, ...]}`` (or ``{"first": [key, ...]}``: those before
everything queued; ``{"slots": n}``: the store's build slots it may take from now on,
:attr:`~tirecav_core.variants.VariantStore.slots`); it builds each key into the store
and answers ``{"done": key}`` or ``{"error": key, "message": text}`` on standard output,
one line each, in the order it finishes them, on :data:`WORKERS` threads. It runs only
on idle CPU (SCHED_IDLE, nice 19), and the builds of one store share its slots
(:data:`~tirecav_core.variants.BUILD_SLOTS` while a stream runs, one per core before)
across processes (:meth:`VariantStore.build_turn`). A key that another
process is building (its store lock is taken) is put back at the end of the queue; the
last keys are waited for. It ends when its standard input closes (the factory closed,
or the process that started it ended).
"""

from __future__ import annotations

from collections import deque
import json
import os
import signal
import sys
import threading
from typing import Deque

from tirecav_core.parameters import ModelConfig
from tirecav_core.variants import (BASIS_MIN_STATES, BUILD_SLOTS, VariantFactory,
                                   VariantKey, VariantStore)

#: Threads that build at once. One: the builders of the other wheels of a car take the
#: other build slots of the store (``variants.BUILD_SLOTS``). Which way a grid variant is
#: made (decomposed or reflected) does not depend on timing (``VariantFactory._mirrored``).
WORKERS = 1


def main() -> int:
    """Run the builder loop (see the module docstring); return the exit status."""
    try:
        os.nice(19)
        # only when a core would otherwise idle (Linux), below any nice level
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (OSError, AttributeError):
        pass
    # Ctrl-C in a terminal reaches the whole process group: the node shuts down and
    # closes our standard input, which ends this process; no traceback of our own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stdin, stdout = sys.stdin, sys.stdout
    first = stdin.readline()
    if not first:
        return 0
    init = json.loads(first)
    factory = VariantFactory(ModelConfig.from_params(init['config']), init['case'],
                             store=VariantStore(init['store'],
                                                init.get('slots', BUILD_SLOTS)),
                             basis_min_states=init.get('basis_min_states',
                                                       BASIS_MIN_STATES))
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

    def work() -> None:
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
                wait = deferred[0] >= len(queue)
            for k in [key] + same:
                if not answer(k, wait):
                    return

    def answer(key: VariantKey, wait: bool) -> bool:
        try:
            if factory.store.contains(factory.scope, key):
                variant = factory.get(key)
            else:
                # one build per core and store: the builders of the four wheels take
                # turns instead of four eigen-decompositions at once thrashing the
                # caches the streams run in
                with factory.store.build_turn():
                    variant = factory.get(key) if wait else factory.try_get(key)
        except Exception as exc:        # report and go on with the rest of the queue
            line = {'error': key.to_json(), 'message': f'{type(exc).__name__}: {exc}'}
        else:
            if variant is None:
                with ready:
                    queue.append(key)
                    deferred[0] += 1
                return True
            line = {'done': key.to_json()}
        with ready:
            deferred[0] = 0
        with out_lock:
            try:
                stdout.write(json.dumps(line) + '\n')
                stdout.flush()
            except (BrokenPipeError, OSError, ValueError):
                return False
        return True

    # At the lowest priority the workers only take what the stream leaves.
    workers = [threading.Thread(target=work, daemon=True) for _ in range(WORKERS)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    return 0


if __name__ == '__main__':
    sys.exit(main())
