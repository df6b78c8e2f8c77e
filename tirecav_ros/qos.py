"""
Named QoS profiles of the node's topics (REP 2003 where it applies).

The streams are RELIABLE by default because every sample matters: a RELIABLE reader
matches RELIABLE writers only, so a BEST_EFFORT source (the sensor-data profile) needs
``qos_overrides./<ns>/road_height.subscription.reliability:=best_effort`` (docs/node.md,
"QoS").
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions

#: Input and output streams: RELIABLE and a deep KEEP_LAST history (the depth and the
#: history kind are replaced by the ``qos_depth`` and ``qos_history`` parameters).
STREAM_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST, depth=1000,
                        durability=DurabilityPolicy.VOLATILE)

#: The preload: one latched message for late subscribers.
PRELOAD_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST, depth=1,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: /diagnostics as diagnostic_updater publishes it.
DIAGNOSTICS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST, depth=10,
                             durability=DurabilityPolicy.VOLATILE)

#: The policies a user may override on the streams (``qos_overrides.<topic>.<entity>.*``).
OVERRIDES = QoSOverridingOptions.with_default_policies


def stream_qos(depth: int, history: str = 'keep_last') -> QoSProfile:
    """
    Return :data:`STREAM_QOS` with history depth ``depth`` [messages] and ``history``.

    ``history`` is ``keep_last`` (the oldest of ``depth`` unread samples is overwritten)
    or ``keep_all`` (a reliable writer waits while the reader's history is full:
    backpressure instead of loss, for a source faster than real time).
    """
    kind = {'keep_last': HistoryPolicy.KEEP_LAST, 'keep_all': HistoryPolicy.KEEP_ALL}[history]
    return QoSProfile(reliability=STREAM_QOS.reliability, history=kind, depth=int(depth),
                      durability=STREAM_QOS.durability)
