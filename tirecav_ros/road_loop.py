"""
The road loop: a thread that takes every message of one subscription, in order.

Jazzy's executors rebuild their wait set over every entity of a node on each wake-up,
and rmw_fastrtps wakes every wait set holding a subscription's QoS events on each of
its messages; at kHz rates that costs more than the model step. The road loop waits on
a wait set of its own (docs/node.md, "Threads").
"""

from __future__ import annotations

from contextlib import ExitStack
import threading
from typing import Any, Callable, Optional

from rclpy.callback_groups import CallbackGroup
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription

#: Longest blocking wait of the road loop before it checks whether to stop [ns].
ROAD_WAIT_NS = 100_000_000


class RoadLoopGroup(CallbackGroup):
    """
    Callback group of a subscription that only its :class:`RoadLoop` takes from.

    An executor leaves an entity out of its wait set when the entity's group says it
    cannot execute it. This group refuses every entity: the subscription, so no executor
    thread ever takes from it, and its QoS event handlers, which the road loop serves
    too (rmw_fastrtps wakes every wait set that holds an event of a subscription on each
    message of that subscription, so an executor holding them would wake once or more per
    road sample for nothing).
    """

    def can_execute(self, entity: Any) -> bool:
        """Return False: only the road loop takes from the entities of this group."""
        return False

    def beginning_execution(self, entity: Any) -> bool:
        """Return False (see :meth:`can_execute`)."""
        return False

    def ending_execution(self, entity: Any) -> None:
        """Nothing to release: the group holds no lock."""


class RoadLoop:
    """
    A thread that takes every message of one subscription, in order, and handles it.

    It waits on a wait set of its own that holds only that subscription, its QoS event
    handlers and a guard condition (the same rclpy calls the executor makes, without
    rebuilding a wait set over every entity of the node per message), takes every queued
    message after each wake-up and passes it to ``callback`` (bytes for a raw
    subscription); a ready QoS event (e.g. a publisher with incompatible QoS) goes to the
    event handler's callback, as the executor would do. It is the only taker of the
    subscription: create the subscription with a :class:`RoadLoopGroup`.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the subscription (its context and logger).
    subscription : rclpy.subscription.Subscription
        The subscription, created with ``callback_group=RoadLoopGroup()``.
    callback : callable
        Called with each message, in the order taken, on the loop's thread.
    name : str
        Thread name.
    companion : rclpy.subscription.Subscription, optional
        A second subscription taken on the same thread (also with a
        :class:`RoadLoopGroup`): after each wake-up its messages are taken first, each
        passed to ``companion_callback``, then those of ``subscription``. For a stream
        paired with the first by stamp (:mod:`tirecav_ros.slope_pairing`).
    companion_callback : callable, optional
        Called with each message of ``companion``.
    after : callable, optional
        Called after the messages of each wake-up (or a timeout); returns the longest
        time [ns] to wait for the next (None: :data:`ROAD_WAIT_NS`).

    """

    def __init__(self, node: Node, subscription: Subscription, callback: Any,
                 name: str, companion: Optional[Subscription] = None,
                 companion_callback: Any = None,
                 after: Optional[Callable[[], Optional[int]]] = None) -> None:
        self._sub = subscription
        self._callback = callback
        self._companion = companion
        self._companion_callback = companion_callback
        self._after = after
        self._context = node.context
        self._logger = node.get_logger()
        self._stop = False
        self._wake = GuardCondition(None, None, context=node.context)
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._context.on_shutdown(self._on_shutdown)

    def start(self) -> None:
        """Start taking messages."""
        self._thread.start()

    def stop(self, timeout: Optional[float] = 5.0) -> None:
        """Stop the loop after the message in hand; wait up to ``timeout`` [s] for it."""
        self._on_shutdown()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)
        if not self._thread.is_alive():
            self._wake.destroy()

    def _on_shutdown(self) -> None:
        self._stop = True
        try:
            self._wake.trigger()
        except Exception:       # destroyed already: the loop is gone
            pass

    def _run(self) -> None:
        sub, after = self._sub, self._after
        pairs = [(sub, self._callback)]
        if self._companion is not None:
            pairs.insert(0, (self._companion, self._companion_callback))
        subs = [s for s, _ in pairs]
        events = [e for s in subs for e in s.event_handlers]
        timeout = ROAD_WAIT_NS
        try:
            with ExitStack() as held:
                for entity in (*(s.handle for s in subs), self._wake.handle,
                               self._context.handle, *events):
                    held.enter_context(entity)
                wait_set = _rclpy.WaitSet(len(subs), 1, 0, 0, 0, len(events),
                                          self._context.handle)
                while not self._stop:
                    wait_set.clear_entities()
                    for s in subs:
                        wait_set.add_subscription(s.handle)
                    wait_set.add_guard_condition(self._wake.handle)
                    for event in events:
                        event.add_to_wait_set(wait_set)
                    wait_set.wait(timeout)
                    for event in events:
                        if event.is_ready(wait_set):
                            self._handle_event(event)
                    for s, callback in pairs:
                        self._take_all(s, callback)
                    timeout = ROAD_WAIT_NS
                    if after is not None:
                        try:
                            wanted = after()
                        except Exception as exc:
                            wanted = None
                            self._logger.error(f'{sub.topic_name}: {exc!r}',
                                               throttle_duration_sec=1.0)
                        if wanted is not None:
                            timeout = min(ROAD_WAIT_NS, max(int(wanted), 0))
        except Exception as exc:
            if not self._stop and self._context.ok():
                self._logger.error(f'{sub.topic_name}: stopped taking messages: {exc!r}')

    def _take_all(self, sub: Subscription, callback: Any) -> None:
        while not self._stop:
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                return
            try:
                callback(taken[0])
            except Exception as exc:
                self._logger.error(f'{sub.topic_name}: message not handled: {exc!r}',
                                   throttle_duration_sec=1.0)

    def _handle_event(self, event: Any) -> None:
        try:
            taken = event.take_data()
            if taken:
                event.callback(taken)
        except Exception as exc:
            self._logger.error(f'{self._sub.topic_name}: QoS event not handled: {exc!r}',
                               throttle_duration_sec=1.0)
