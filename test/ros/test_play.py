"""Tests of `tirecav play`: a real player over DDS, alone and driving the node."""

import os
import sys
import time

import numpy as np
import pytest

from tirecav_ros import bags
from tirecav_ros.cli import main

pytestmark = pytest.mark.dds

TIMEOUT_S = 60.0      # discovery (1-3 s), node start-up (model build) and playback


def _tirecav():
    return os.path.join(sys.prefix, 'bin', 'tirecav')


def _qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=1000, durability=DurabilityPolicy.VOLATILE)


def _raw_messages(path):
    store = bags.typestore()
    from rosbags.highlevel import AnyReader
    from pathlib import Path
    with AnyReader([Path(path)], default_typestore=store) as r:
        # Bags carry absolute names; the tests key by the node-relative ones.
        return [(c.topic.lstrip('/'), t, bytes(d)) for c, t, d in r.messages()]


def _wait(ros, predicate, what, proc=None):
    end = time.monotonic() + TIMEOUT_S
    while not predicate():
        if proc is not None and proc.proc.poll() not in (None, 0):
            raise AssertionError(f'{what}: player exited {proc.proc.returncode}:\n'
                                 f'{proc.log()}')
        if time.monotonic() > end:
            raise AssertionError(f'timed out after {TIMEOUT_S:g} s waiting for {what}')
        ros.spin_once(0.01)


def test_player_publishes_every_message_and_clock(ros, start_process, tmp_path):
    """Every message of the bag arrives once, in order, equal to the bag's; /clock runs."""
    from geometry_msgs.msg import PointStamped, Vector3Stamped
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    n = 300
    stamps = 5 * 10 ** 9 + np.arange(n, dtype=np.int64) * 10 ** 6      # 1 kHz
    path = tmp_path / 'bag'
    bags.write_input_bag(str(path), stamps, 1e-3 * np.cos(np.arange(n) * 0.1),
                         wheel_angle=np.arange(n) * 0.05)
    types = {'road_height': PointStamped, 'hub_displacement': Vector3Stamped,
             'joint_states': JointState}
    got = {t: [] for t in types}
    clocks = []
    ns = f'/play{os.getpid()}'          # away from other nodes that may share the domain
    for topic, cls in types.items():
        ros.probe.create_subscription(cls, f'{ns}/{topic}', got[topic].append, _qos())
    ros.probe.create_subscription(Clock, '/clock', clocks.append, _qos())
    player = start_process([_tirecav(), 'play', str(path), '--clock', '100',
                            '--rate', '2', '--namespace', ns,
                            '--wait-subscribers', str(TIMEOUT_S)], name='player')
    _wait(ros, lambda: all(len(v) >= n for v in got.values()), 'all messages', player)
    assert player.wait(TIMEOUT_S) == 0
    ros.spin_for(0.2)
    expected = {t: [] for t in types}
    for topic, _, raw in _raw_messages(path):
        expected[topic].append(deserialize_message(raw, types[topic]))
    for topic in types:
        assert got[topic] == expected[topic]        # rclpy messages compare by field
    ns = [c.clock.sec * 10 ** 9 + c.clock.nanosec for c in clocks]
    assert len(ns) >= 2 and ns == sorted(ns)
    assert ns[0] == stamps[0] and ns[-1] == stamps[-1]


def test_play_rejects_bad_bags(tmp_path, capsys):
    """A missing bag or an unknown topic: exit 2 with one line, before any DDS traffic."""
    assert main(['play', str(tmp_path / 'none')]) == 2
    path = tmp_path / 'bag'
    bags.write_input_bag(str(path), [1, 2], [0.0, 0.0])
    capsys.readouterr()
    assert main(['play', str(path), '--topics', 'tf']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'no /tf topic' in err[0]
    assert main(['play', str(path), '--rate', '0']) == 2


@pytest.mark.parametrize('slope', [False, True], ids=['height', 'height-and-slope'])
def test_node_driven_replay_equals_offline_replay(ros, start_process, tmp_path, slope):
    """
    Player + node (sim time) + recorder give the offline replay's wrenches.

    The bag carries the cams' slope (/road_slope). Without ``contact.slope_input`` the node
    does not read it (the player plays it unread); with it the player's bag order (each
    sample's slope before its height) reaches the node over DDS, which pairs them by
    stamp, and the offline replay with the same input gives the same wrenches.
    """
    from geometry_msgs.msg import WrenchStamped
    from ros_harness import node_executable
    exe = node_executable()
    if exe is None:
        pytest.skip('spindle_loads_node is not installed')
    road = tmp_path / 'road'
    assert main(['road', '--iso-class', 'C', '--speed-kmh', '60', '--duration', '0.4',
                 '--rate-hz', '1000', '--seed', '4', '--hub-zero', '--start-time', '1',
                 '--out', str(road)]) == 0
    from test_replay import write_small_config
    config = write_small_config(tmp_path / 'small.yaml')
    offline = tmp_path / 'offline'
    # The bag rolls at 60 km/h (its joint velocity). Topics are not ordered against each
    # other over DDS: the node may take the first road sample before the first
    # joint_states. Configured at the bag's speed, both run it from the first sample.
    speed = ['-p', f'rolling.speed:={60.0 / 3.6!r}']
    if slope:
        speed += ['-p', 'contact.slope_input:=true']
    assert main(['replay', str(road), '--out', str(offline), '--config', config,
                 *speed]) == 0
    stamps, wrench, _ = bags.read_wrenches(str(offline))
    # A namespace of its own keeps other nodes that may share the domain out of the way.
    ns = f'/replay{os.getpid()}'
    received = []
    ros.probe.create_subscription(WrenchStamped, f'{ns}/spindle_wrench', received.append,
                                  _qos())
    start_process([exe, '--ros-args', '-r', f'__ns:={ns}', '--params-file', config,
                   '-p', 'use_sim_time:=true', *speed], name='node')
    _wait(ros, lambda: ros.probe.count_publishers(f'{ns}/spindle_wrench') >= 1,
          'the spindle_wrench publisher of the node')
    ros.spin_for(0.2)
    player = start_process([_tirecav(), 'play', str(road), '--clock', '--namespace', ns,
                            '--wait-subscribers', str(TIMEOUT_S)], name='player')
    _wait(ros, lambda: len(received) >= stamps.size, 'one wrench per road sample', player)
    ros.spin_for(0.3)
    assert player.wait(TIMEOUT_S) == 0
    assert len(received) == stamps.size == 400
    got_stamps = np.array([m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec
                           for m in received])
    got = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
                     m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z]
                    for m in received])
    np.testing.assert_array_equal(got_stamps, stamps)
    assert {m.header.frame_id for m in received} == {'wheel_hub'}
    # Same engine stepped sample by sample vs run over the array: equal to round-off.
    # Components that vanish by symmetry are compared against 1e-9 of the largest.
    scale = np.max(np.abs(wrench))
    print(f'node vs offline: max |difference| / max |wrench| = '
          f'{np.max(np.abs(got - wrench)) / scale:.3g}')
    np.testing.assert_allclose(got, wrench, rtol=1e-9, atol=1e-9 * scale)
