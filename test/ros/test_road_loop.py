"""
The node's road loop over real DDS: sole taker of road_height, its QoS events, its stop.

``road_height`` is taken by a thread of the node's own (``RoadLoop``), not by the
executor; these tests check what that must keep: the executor never sees the
subscription, a publisher with incompatible QoS is still reported, the stream is answered
whether or not an executor spins the node, and ``destroy_node`` ends the thread.
"""

import time

import numpy as np
import pytest

from ros_harness import CONFIG, node_executable, TIMEOUT_S
from tirecav_ros import conversions as cv

T0_NS = 1_700_000_000_000_000_000


def make_node(ros, small_params, *overrides):
    """Build the node in the test's Context without adding it to an executor."""
    from tirecav_ros.spindle_loads_node import SpindleLoadsNode
    args = ['--ros-args', '--params-file', CONFIG, '--params-file', small_params]
    for text in overrides:
        args += ['-p', text]
    return SpindleLoadsNode(context=ros.context, cli_args=args, use_global_arguments=False)


def test_road_loop_group_keeps_every_executor_away():
    """The group refuses every entity, so no executor waits on or takes from it."""
    from tirecav_ros.spindle_loads_node import RoadLoopGroup
    group = RoadLoopGroup()
    for entity in (object(), 'subscription', None):
        assert not group.can_execute(entity)
        assert not group.beginning_execution(entity)


@pytest.mark.dds
def test_executor_never_takes_road_height_and_stream_needs_no_spin(ros, small_params):
    """
    Unspun, the node answers the stream; spun, the executor's wait set never holds it.

    The node is first left out of every executor: road samples are still answered, in
    order (the road loop takes them). Then it is added to one: its executor's wait set
    (what ``Executor.can_execute`` lets through) holds no road_height entity, and the
    samples sent then are answered too. ``destroy_node`` ends the road loop thread.
    """
    from rclpy.executors import SingleThreadedExecutor
    node = make_node(ros, small_params)
    wheel = ros.wheel('')
    ros.spin_until(lambda: wheel.road_pub.get_subscription_count() >= 1, TIMEOUT_S,
                   'discovery of road_height')
    ros.spin_for(0.2)
    stamps = [T0_NS + k * 1_000_000 for k in range(200)]
    for s in stamps[:100]:
        wheel.send_road(s, 1e-4)
    ros.spin_until(lambda: len(wheel.wrenches) >= 100, TIMEOUT_S, 'answers, node not spun')
    probe = SingleThreadedExecutor(context=ros.context)
    subs = [s for s in node.subscriptions if probe.can_execute(s)]
    events = [w for w in node.waitables if probe.can_execute(w)]
    road = [s for s in node.subscriptions if s.topic_name == '/road_height']
    assert len(road) == 1 and road[0] not in subs
    assert not set(road[0].event_handlers) & set(events)
    assert {s.topic_name for s in subs} == {'/hub_displacement', '/joint_states'}
    ros.add_node(node)
    for s in stamps[100:]:
        wheel.send_road(s, 1e-4)
    ros.spin_until(lambda: len(wheel.wrenches) >= 200, TIMEOUT_S, 'answers, node spun')
    assert [cv.stamp_to_ns(m.header.stamp) for m in wheel.wrenches] == stamps
    thread = node._road_loop._thread
    assert thread.is_alive()
    started = time.monotonic()
    node.destroy_node()
    assert not thread.is_alive()
    assert time.monotonic() - started < TIMEOUT_S


@pytest.mark.dds
def test_incompatible_qos_publisher_is_reported_by_the_road_loop(ros, start_process,
                                                                 small_params):
    """A best-effort road_height publisher gets rclpy's incompatible-QoS warning."""
    from geometry_msgs.msg import PointStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    exe = node_executable()
    if exe is None:
        pytest.skip('the spindle_loads_node console script is not installed')
    proc = start_process([exe, '--ros-args', '--params-file', CONFIG,
                          '--params-file', small_params])
    wheel = ros.wheel('')
    wheel.handshake()
    ros.probe.create_publisher(PointStamped, 'road_height',
                               QoSProfile(depth=10,
                                          reliability=ReliabilityPolicy.BEST_EFFORT))
    ros.spin_until(lambda: 'offering incompatible QoS' in proc.log(), TIMEOUT_S,
                   'the incompatible-QoS warning')
    warning = [line for line in proc.log().splitlines() if 'incompatible QoS' in line]
    assert 'road_height' in warning[0] and 'RELIABILITY' in warning[0]
    out = wheel.stream([T0_NS + k * 1_000_000 for k in range(50)], np.zeros(50))
    assert len(out) == 50                      # the reliable publisher is still answered
