"""
The node in real time as a user's pipeline meets it: streams from the moment of the match.

Clients here never wait for the node's background work: they wait until the node's
``road_height`` subscription and ``spindle_wrench`` publisher are matched, then stream
at a fixed rate (:class:`ros_harness.PacedClient`), while the node's variant store is
empty (each test has its own), so the control variants are still being built. Every
input must come back once, in order, and every sample that does not must be counted by
the node where the user sees it (``/diagnostics``).
"""

import os
import signal
import sys
import threading
import time

import numpy as np
import pytest

from ros_harness import (CONFIG, node_executable, PacedClient, settled, SMALL,
                         STARTUP_TIMEOUT_S)
from tirecav_ros import conversions as cv

T0_NS = 1_700_000_000_000_000_000


def node_argv(*ros_args):
    """Return the console-script command line with ``--ros-args ros_args``."""
    exe = node_executable()
    if exe is None:
        pytest.skip('the spindle_loads_node console script is not installed')
    return [exe, '--ros-args', *ros_args]


def small_overrides():
    """Return ``-p NAME:=VALUE`` arguments of the coarse SMALL mode set."""
    return [a for k, v in SMALL.items() for a in ('-p', f'{k}:={v}')]


def road(n, rate_hz):
    """Return stamps [ns] and a 30 Hz road [m] of ``n`` samples at ``rate_hz``."""
    period_ns = round(1e9 / rate_hz)
    stamps = [T0_NS + i * period_ns for i in range(n)]
    t = np.arange(n) / rate_hz
    return stamps, 1e-3 * np.sin(2 * np.pi * 30.0 * t)


def statuses(ros, fqn):
    """Return the values of every /diagnostics status of ``fqn`` received so far."""
    return [cv.values_of(st.values) for msg in list(ros.diagnostics)
            for st in msg.status if st.name == fqn]


def final_status(ros, fqn, sent, timeout=30.0):
    """Wait for a settled status of ``fqn`` that has counted ``sent`` inputs; return it."""
    def counted():
        return [v for v in statuses(ros, fqn)
                if int(v['inputs_received']) + int(v['missing_samples']) >= sent
                and settled(v)]
    ros.spin_until(lambda: bool(counted()), timeout, f'diagnostics of {fqn}')
    return counted()[-1]


@pytest.mark.dds
# 5 kHz is measured by bench/bench_node.py --from-match: the node's road loop alone
# takes most of a core there, and the client needs about half of the other one.
@pytest.mark.parametrize('tubes,rate_hz,seconds', [(False, 2000, 3.0), (True, 1000, 3.0)],
                         ids=['default-2kHz', 'tubes-1kHz'])
def test_no_sample_lost_from_the_match_while_the_variants_build(
        ros, start_process, tubes, rate_hz, seconds):
    """
    The default file, an empty variant store, a paced stream from the match: no loss.

    Every one of ``rate_hz * seconds`` samples is answered once, in order, while the
    background still builds (``variants_building`` true in the statuses of the stream:
    the grid of the full model takes tens of seconds); the node counts none missing and
    its level stays OK.
    """
    args = ['--params-file', CONFIG, '-p', 'diagnostics_period_s:=0.25']
    if tubes:
        args += ['-p', 'controls.secondary_cavities.enabled:=true']
    start_process(node_argv(*args))
    client = PacedClient(ros)
    client.wait_matched()
    n = int(rate_hz * seconds)
    stamps, heights = road(n, rate_hz)
    client.stream(rate_hz, stamps, heights)
    client.wait_answers(n)
    assert client.received == stamps, (
        f'{len(client.received)} of {n} answered; first missing at index '
        f'{next((i for i, (a, b) in enumerate(zip(client.received, stamps)) if a != b), None)}')
    values = final_status(ros, '/spindle_loads', n)
    assert values['missing_samples'] == '0' and values['inputs_received'] == str(n)
    assert values['outputs_published'] == str(n)
    during = [v for v in statuses(ros, '/spindle_loads') if int(v['inputs_received']) > 0]
    assert any(v['variants_building'] == 'true' for v in during), \
        'the background had finished before the stream: the claim was not exercised'
    from diagnostic_msgs.msg import DiagnosticStatus
    levels = {st.level for msg in ros.diagnostics for st in msg.status}
    assert levels == {DiagnosticStatus.OK}


@pytest.mark.dds
def test_variants_before_subscribing_are_ready_at_the_match(ros, start_process):
    """
    ``variants_before_subscribing``: the road subscription appears once every variant is.

    The coarse mode set with the tubes on, a 90 degree grid, an empty store: the client
    waits for the match only, as always; by then nothing is building (every status of
    the stream says ``variants_building`` false, with nothing missing), the log says how
    many were built before the subscription, and the stream is answered whole. The
    diagnostics give the wait (``variants_wait_s``): more than nothing, and less than the
    client's own wait for the match, which began as the node's process started and also
    holds its imports and its model's build.
    """
    proc = start_process(node_argv(*small_overrides(), '-p', 'diagnostics_period_s:=0.25',
                                   '-p', 'controls.secondary_cavities.enabled:=true',
                                   '-p', 'variants_before_subscribing:=true'))
    client = PacedClient(ros)
    matched_s = client.wait_matched()
    rate_hz, n = 1000.0, 2000
    stamps, heights = road(n, rate_hz)
    client.stream(rate_hz, stamps, heights)
    client.wait_answers(n)
    assert client.received == stamps
    values = final_status(ros, '/spindle_loads', n)
    assert values['missing_samples'] == '0' and values['variants_failed'] == '0'
    assert 0.0 < float(values['variants_wait_s']) < matched_s
    during = statuses(ros, '/spindle_loads')
    assert during and all(v['variants_building'] == 'false' for v in during), during
    log = proc.log()
    assert 'control variants before subscribing to road_height' in log
    assert 'variants before subscribing: all' in log


@pytest.mark.dds
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_signal_while_the_variants_build_before_subscribing_ends_the_node(
        start_process, signum):
    """
    Ctrl-C (SIGINT) or SIGTERM during ``variants_before_subscribing``'s wait: a clean end.

    The default file on an empty store: the wait lasts most of a minute; the signal comes
    once the node says it builds before subscribing. rclpy's handler shuts the context
    down, and the node must leave its wait instead of building on: it ends within 10 s
    with status 0, and its builder process is gone with it.
    """
    proc = start_process(node_argv('--params-file', CONFIG,
                                   '-p', 'variants_before_subscribing:=true'))
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while 'control variants before subscribing to road_height' not in proc.log():
        assert proc.proc.poll() is None, proc.log()
        assert time.monotonic() < deadline, proc.log()
        time.sleep(0.1)
    children = f'/proc/{proc.proc.pid}/task/{proc.proc.pid}/children'
    with open(children, encoding='ascii') as f:
        builders = [int(pid) for pid in f.read().split()]
    assert builders, 'no builder process'
    proc.proc.send_signal(signum)
    assert proc.wait(10.0) == 0, proc.log()
    deadline = time.monotonic() + 10.0
    for pid in builders:
        while os.path.exists(f'/proc/{pid}') and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not os.path.exists(f'/proc/{pid}'), f'builder {pid} outlived its node'


@pytest.mark.dds
def test_keep_all_takes_a_source_faster_than_real_time_without_loss(ros, start_process):
    """
    RELIABLE + KEEP_ALL: 20000 samples published as fast as possible, all answered.

    ``qos_history:=keep_all`` on the node and on the client: a full reader history holds
    the writer back (backpressure) instead of overwriting, so a bag played at any speed
    loses nothing.
    """
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    start_process(node_argv(*small_overrides(), '-p', 'qos_history:=keep_all'))
    qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_ALL, depth=1000)
    client = PacedClient(ros, qos=qos)
    client.wait_matched()
    n = 20000
    stamps, heights = road(n, 1000.0)
    started = time.monotonic()
    client.stream(0.0, stamps, heights, paced=False)
    sent_s = time.monotonic() - started
    client.wait_answers(n)
    print(f'published {n} in {sent_s:.2f} s ({n / 1000.0 / sent_s:.1f} x real time)')
    assert client.received == stamps


@pytest.mark.dds
def test_a_best_effort_source_is_served_through_a_qos_override(ros, start_process):
    """
    A sensor-data (BEST_EFFORT) publisher and the node's reliability overridden.

    ``qos_overrides./road_height.subscription.reliability:=best_effort`` (rclpy
    QoSOverridingOptions): the node matches the BEST_EFFORT writer and answers it; every
    sample is either answered or counted missing by the node; the diagnostics name the
    reliability in use. The wrenches go out KEEP_ALL (``qos_history``): a KEEP_LAST
    writer overwrites what a slow reader has not taken, which no node can count, so only
    a lossless output path lets every input loss show in the node's count.
    """
    from rclpy.qos import qos_profile_sensor_data

    from tirecav_ros.qos import stream_qos
    start_process(node_argv(*small_overrides(), '-p', 'diagnostics_period_s:=0.25', '-p',
                            'qos_overrides./road_height.subscription.reliability:=best_effort',
                            '-p', 'qos_history:=keep_all'))
    client = PacedClient(ros, qos=stream_qos(1000, 'keep_all'))
    # the road publisher as a sensor driver creates it
    client.pub = ros.probe.create_publisher(type(cv.road_msg(0, 0.0)), '/road_height',
                                            qos_profile_sensor_data)
    client.wait_matched()
    # A lost sample is counted when a later one arrives: the tail of 100 reveals any loss
    # among the first n (a loss within the tail itself may stay unseen).
    n, tail = 1000, 100
    stamps, heights = road(n + tail, 500.0)
    client.stream(500.0, stamps, heights)
    client.wait_answers(n + tail, timeout=5.0)
    assert len(client.received) > 0
    assert client.received == sorted(set(client.received))
    # The status that counted every answer the client got (statuses come every 0.25 s;
    # an earlier one may predate the tail).

    def settled():
        return [v for v in statuses(ros, '/spindle_loads')
                if int(v['outputs_published']) == len(client.received)
                and int(v['inputs_received']) + int(v['missing_samples']) >= n]
    ros.spin_until(lambda: bool(settled()), 30.0, 'a status counting every answer')
    values = settled()[-1]
    assert values['qos.road_height.reliability'] == 'best_effort'
    assert n <= int(values['inputs_received']) + int(values['missing_samples']) <= n + tail


@pytest.mark.dds
def test_a_qos_override_of_no_topic_is_refused(start_process):
    """A misspelt topic in a QoS override stops the node with exit status 2, naming it."""
    bad = 'qos_overrides./road_hieght.subscription.reliability'
    proc = start_process(node_argv(*small_overrides(), '-p', f'{bad}:=best_effort'))
    assert proc.wait(STARTUP_TIMEOUT_S) == 2
    assert bad in proc.log()


WHEELS = ('fl', 'fr', 'rl', 'rr')


@pytest.mark.dds
def test_four_wheels_lose_nothing_for_a_minute_with_every_variant_ready(ros, start_process):
    """
    The launch file's four nodes started together, each fed 1 kHz from its match, 60 s.

    Started as the launch file starts them (namespace per wheel, the default file, its
    wheel side and joint, one /joint_states, ``variants_before_subscribing`` true:
    ``wheels.launch_parameters``) on one empty variant store (left- and right-hand wheels
    share one scope), on a 90 deg wheel-angle grid (4 tube angles instead of 24: the same
    stream and step cost, a sixth of the grid to build first; the suite's time). Every
    wheel answers all of its 60000 samples in order, none counted missing, and has every
    control variant from its match on: no status of the stream says a variant is
    building or failed. How long the start takes on the default grid is measured by
    bench/bench_wheels.py --variants-first, not asserted here.

    A loss is judged against a baseline in the same run: four bare rclpy relays
    (bench_wheels.py --relay: one answer per sample, no physics, the same QoS) fed the
    same way once the nodes are stopped. If the machine cannot carry even those, the
    claim cannot be judged on it; losses the relays do not share are the nodes' own.
    """
    nodes = []
    for wheel in WHEELS:
        side = 'left' if wheel.endswith('l') else 'right'
        nodes.append(start_process(node_argv('-r', f'__ns:=/{wheel}', '--params-file', CONFIG,
                                             '-p', f'output.wheel_side:={side}',
                                             '-p', f'wheel_joint:={wheel}_wheel_joint',
                                             '-p', 'variants_before_subscribing:=true',
                                             '-p', 'reduction.angle_step_deg:=90.0',
                                             '-r', 'joint_states:=/joint_states'), name=wheel))
    seconds, rate_hz = 60.0, 1000.0
    n = int(seconds * rate_hz)
    stamps, heights = road(n, rate_hz)
    clients = {w: PacedClient(ros, f'/{w}') for w in WHEELS}
    errors = []

    def feed(client):
        try:
            client.wait_matched()
            client.stream(rate_hz, stamps, heights)
        except Exception as exc:        # reported by the main thread
            errors.append(exc)
    threads = [threading.Thread(target=feed, args=(c,)) for c in clients.values()]
    for t in threads:
        t.start()
    for t in threads:
        t.join(STARTUP_TIMEOUT_S + seconds + 60.0)
    assert not errors
    for client in clients.values():
        client.wait_answers(n)
    lost = {w: n - len(c.received) for w, c in clients.items() if c.received != stamps}
    if lost:
        # where the answers went missing: the node's own counts of what it took and sent
        keys = ('inputs_received', 'missing_samples', 'outputs_published')
        counts = {w: {k: v for k, v in (statuses(ros, f'/{w}/spindle_loads') or [{}])[-1].items()
                      if k in keys} for w in WHEELS}
        for client in clients.values():
            client.close()          # the baseline below must not share their executor
        for p in nodes:
            p.stop()
        relay_lost = _relay_losses(ros, start_process, rate_hz, 10.0, 'after')
        if relay_lost:
            pytest.skip(f'this machine cannot carry four bare rclpy relays at 1 kHz (they '
                        f'lost {relay_lost}); the nodes lost {lost} of {n} (their counts: '
                        f'{counts}): not judged here (bench/bench_wheels.py measures both)')
    # not the stamp lists themselves: 60000 of them would be the whole failure report
    assert not lost, f'answers lost of {n}: {lost}; the nodes counted {counts}'
    for wheel in WHEELS:
        values = final_status(ros, f'/{wheel}/spindle_loads', n)
        assert values['missing_samples'] == '0', (wheel, values['last_missing'])
        assert values['variants_failed'] == '0', (wheel, values.get('last_variant_failure'))
        during = statuses(ros, f'/{wheel}/spindle_loads')
        assert during and all(v['variants_building'] == 'false' for v in during), wheel


def _relay_losses(ros, start_process, rate_hz, seconds, tag='before'):
    """Return the answers four relays lost (wheel -> count) fed paced from their match."""
    bench = os.path.join(os.path.dirname(CONFIG), '..', 'bench', 'bench_wheels.py')
    relays = [start_process([sys.executable, os.path.abspath(bench), '--relay',
                             f'/relay_{wheel}'], name=f'relay_{wheel}_{tag}')
              for wheel in WHEELS]
    n = int(seconds * rate_hz)
    stamps, heights = road(n, rate_hz)
    clients = {w: PacedClient(ros, f'/relay_{w}') for w in WHEELS}

    def feed(client):
        client.wait_matched()
        client.stream(rate_hz, stamps, heights)
    threads = [threading.Thread(target=feed, args=(c,)) for c in clients.values()]
    for t in threads:
        t.start()
    for t in threads:
        t.join(STARTUP_TIMEOUT_S + seconds + 60.0)
    for client in clients.values():
        client.wait_answers(n, timeout=5.0)
        client.close()
    for relay in relays:
        relay.stop()
    return {w: n - len(c.received) for w, c in clients.items() if len(c.received) < n}


@pytest.mark.dds
def test_a_speed_ramp_from_joint_states_loses_nothing_and_splits_the_cavity(ros,
                                                                            start_process):
    """
    joint_states velocity 0 to 130 km/h over 20 s with the road at 2 kHz, from the match.

    The default file on a 10 km/h speed grid, its store filled beforehand by
    ``tirecav variants`` as a user prepares a test drive (on this 2-core machine a
    2 kHz stream and its client leave the idle-priority builder no core: built on the
    fly, the speeds of a ramp arrive after it, which test_rolling.py's
    ``..._built_in_the_background_and_counted_until_then`` covers). The wheel joint's
    state (position and velocity, 200 Hz, as a wheel-speed source sends it) and the road
    (white, 0.3 mm rms) stream from the match. Every road sample is answered once, in
    order, none missing; the node reports the speed it was given, from joint_states, and
    uses its grid speed throughout; F_z's cavity pair opens with the speed: over a window
    the speed sweeps, so the separation lies between the model's own separations (its
    frequency response at a speed) at the window's ends, widened by half a grid step
    each way and two spectral bins (0.98 Hz each).
    """
    import subprocess

    from scipy import signal
    from sensor_msgs.msg import JointState

    from tirecav_core.model import rolling_radius_of
    from tirecav_core.parameters import ModelConfig
    from tirecav_ros.cdr import decode_records, WRENCH_STAMPED
    from tirecav_ros.qos import stream_qos
    grid = ['-p', 'reduction.speed_step_kmh:=10.0']
    exe = os.path.join(os.path.dirname(sys.executable), 'tirecav')
    done = subprocess.run([exe, 'variants', '--config', CONFIG, *grid, '--up-to-kmh', '130'],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    # KEEP_ALL out: this client decodes 2 kHz of wrenches and sends joint states beside
    # the road; a KEEP_LAST writer would overwrite what it has not taken yet, uncounted
    # (docs/node.md, QoS), and that is not the claim here
    start_process(node_argv('--params-file', CONFIG, *grid, '-p', 'diagnostics_period_s:=0.5',
                            '-p', 'qos_history:=keep_all'))
    client = PacedClient(ros, qos=stream_qos(1000, 'keep_all'), keep_data=True)
    joints = ros.probe.create_publisher(JointState, '/joint_states',
                                        stream_qos(1000, 'keep_all'))
    client.wait_matched()
    ros.spin_until(lambda: joints.get_subscription_count() >= 1, 20.0, 'joint_states')
    rate_hz, seconds, v_max = 2000.0, 20.0, 130.0 / 3.6
    n = int(rate_hz * seconds)
    period_ns = round(1e9 / rate_hz)
    stamps = [T0_NS + i * period_ns for i in range(n)]
    t = np.arange(n) / rate_hz
    heights = 3e-4 * np.random.default_rng(11).standard_normal(n)
    r_e = rolling_radius_of(ModelConfig.from_yaml(CONFIG))
    speed = v_max * t / seconds
    angle = v_max * t ** 2 / (2.0 * seconds * r_e)

    from rclpy._rclpy_pybind11 import RCLError

    def joint(i):
        if i % 10 == 0:
            msg = cv.joint_state_msg(stamps[i], {'wheel_joint': angle[i]},
                                     {'wheel_joint': speed[i] / r_e})
            while True:
                try:
                    joints.publish(msg)
                    return
                except RCLError as exc:         # KEEP_ALL: held back, offered again
                    if 'cannot publish data' not in str(exc):
                        raise
                    client.refused += 1
                    time.sleep(0.001)
    # KEEP_ALL both ways: a stall of this client holds the node back and the node holds
    # the source back (backpressure, counted in client.refused) instead of losing
    client.stream(rate_hz, stamps, heights, before=joint, backpressure=True)
    client.wait_answers(n)
    assert client.received == stamps, f'{len(client.received)} of {n} answered'
    values = final_status(ros, '/spindle_loads', n)
    assert values['missing_samples'] == '0' and values['outputs_published'] == str(n)
    assert values['speed_source'] == 'joint_states'
    # the last joint message, 10 samples before the end: within 0.07 km/h of 130
    assert float(values['speed_requested_mps']) == pytest.approx(v_max, abs=0.1 / 3.6)
    assert float(values['speed_kmh']) == pytest.approx(130.0, abs=1e-6)
    assert values['speed_substitutions'] == '0'
    rows = np.frombuffer(b''.join(client.data), dtype=np.uint8).reshape(n, -1)
    fz = decode_records(WRENCH_STAMPED, rows)[1][:, 2]
    # The model's own pair at a speed (the standing tire's basis at that speed,
    # rolling.SpeedFamily): 2 f_rot plus the static split and the band's pull, which
    # widen it by 2-4 Hz over 50-100 km/h; 2 f_rot alone is a first-order bound only.
    from tirecav_core.rolling import SpeedFamily, SpeedForm
    from tirecav_core.validation import model_pair_separation, pair_separation
    family = SpeedFamily(SpeedForm.build(ModelConfig.from_yaml(CONFIG), 'deformed'), 1000.0)
    ff = np.arange(190.0, 290.0, 0.05)
    half = 10.0 / 3.6 / 2.0                            # half a grid step [m/s]
    seps = []
    for a, b in ((8.0, 12.0), (16.0, 20.0)):
        sl = slice(int(a * rate_hz), int(b * rate_hz))
        f, p = signal.welch(fz[sl], fs=rate_hz, nperseg=2048)
        band = (f > 190.0) & (f < 290.0)
        sep = pair_separation(f[band], p[band])
        low = model_pair_separation(family, speed[sl][0] - half, ff)
        high = model_pair_separation(family, speed[sl][-1] + half, ff)
        assert low - 2.0 < sep < high + 2.0, (a, sep, low, high)
        seps.append(sep)
    print(f'cavity pair {seps[0]:.1f} Hz apart at 8-12 s, {seps[1]:.1f} Hz at 16-20 s; '
          f'{client.refused} offers held back by the node')
    assert seps[0] < seps[1]
