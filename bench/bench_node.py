"""
Benchmark of the spindle-loads node: latency, CPU, drops and start-up at 1 kHz input.

``.venv/bin/python bench/bench_node.py [--duration 60] [--rate 1000]``

Two processes answer the same road stream side by side: the node
(``python -m tirecav_ros.spindle_loads_node`` on config/tire_195_65R15.yaml) and a
pass-through relay (this file with ``--relay``: a bare rclpy node that answers each
``PointStamped`` with a ``WrenchStamped`` of the same stamp, same QoS). The driver
publishes each sample to both at the given rate, paced on the monotonic clock, and
measures the time from its publish call to the receipt of the answer. The node's added
latency is its p50 minus the relay's p50 in the same run (this machine's scheduler has a
long latency tail, so only the difference is meaningful). Also measured: CPU use of the
node process over the stream (from /proc/<pid>/stat, in % of one core; split by thread
from /proc/<pid>/task: the main thread, which runs the rclpy executor, the DDS threads
and the other threads, i.e. the node's road loop and background workers), messages lost
(inputs without an answer, and the node's own ``suspected_drops``), and the start-up time
from process start to its first publication (the latched preload) and to the first
answered sample.

With ``--stages`` the node runs with per-stage sums of thread CPU time (``time.thread_time``
around each stage of the road path: parse, simulator step, statistics, serialization,
publish; and the road loop thread's total, i.e. waiting and taking included), printed
per sample at the end; the wrappers add about 1 us per stage.

Targets: added p50 latency < 0.3 ms, CPU < 30 % of a core, zero drops, start-up < 5 s.
DDS stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) in a domain of its
own (``ROS_DOMAIN_ID`` if set, else derived from the process id).
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

from tirecav_ros.demo import stop_process

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(REPO, 'config', 'tire_195_65R15.yaml')
TARGETS = {'added_p50_ms': 0.3, 'cpu_percent': 30.0, 'drops': 0, 'startup_s': 5.0}


def relay_main(namespace: str = 'relay') -> int:
    """Run the pass-through relay node (``road_height`` -> ``spindle_wrench``)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from geometry_msgs.msg import PointStamped, WrenchStamped
    from tirecav_ros import conversions
    from tirecav_ros.spindle_loads_node import stream_qos
    rclpy.init()
    node = rclpy.create_node('relay', namespace=namespace)
    zero = np.zeros(6)
    pub = node.create_publisher(WrenchStamped, 'spindle_wrench', stream_qos(1000))

    def answer(msg: PointStamped) -> None:
        pub.publish(conversions.wrench_to_msg(zero, msg.header.stamp, 'relay'))
    node.create_subscription(PointStamped, 'road_height', answer, stream_qos(1000))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


#: The stages timed by ``--stages``: (label, module, owner, attribute).
STAGES = (
    ('callback total (parse + sample)', 'tirecav_ros.spindle_loads_node', 'SpindleLoadsNode',
     '_on_road_cdr'),
    ('  road_from_cdr (parse)', 'tirecav_ros.conversions', None, 'road_from_cdr'),
    ('  sample (lock, step, statistics, serialize, publish)', 'tirecav_ros.spindle_loads_node',
     'SpindleLoadsNode', '_on_road'),
    ('    Simulator.step', 'tirecav_core.simulation', 'Simulator', 'step'),
    ('    InputStatistics.record', 'tirecav_ros.spindle_loads_node', 'InputStatistics',
     'record'),
    ('    WrenchSerializer.serialize', 'tirecav_ros.conversions', 'WrenchSerializer',
     'serialize'),
    ('    Publisher.publish', 'rclpy.publisher', 'Publisher', 'publish'),
)


def staged_node_main(out_path: str, ros_args: list) -> int:
    """Run the node with per-stage thread-CPU sums; write them to ``out_path`` (JSON)."""
    import functools
    import importlib
    import threading

    from tirecav_ros import spindle_loads_node
    sums = {label: [0, 0] for label, *_ in STAGES}
    loop_cpu = [0]

    def timed(label, f):
        @functools.wraps(f)
        def g(*args, **kwargs):
            t = time.thread_time_ns()
            try:
                return f(*args, **kwargs)
            finally:
                entry = sums[label]
                entry[0] += time.thread_time_ns() - t
                entry[1] += 1
        return g
    for label, module, owner, name in STAGES:
        target = importlib.import_module(module)
        if owner is not None:
            target = getattr(target, owner)
        setattr(target, name, timed(label, getattr(target, name)))
    run_loop = spindle_loads_node.RoadLoop._run

    def run(self):
        try:
            run_loop(self)
        finally:
            loop_cpu[0] = time.thread_time_ns()
    spindle_loads_node.RoadLoop._run = run
    try:
        return spindle_loads_node.main(ros_args)
    finally:
        for t in threading.enumerate():       # the road loop has ended in destroy_node
            if t.name == 'tirecav-road':
                t.join(timeout=5.0)
        n = max(1, sums[STAGES[0][0]][1])
        with open(out_path, 'w', encoding='utf-8') as f:
            json.dump({'samples': n, 'road_loop_total_us': loop_cpu[0] / n / 1e3,
                       'stages_us': {k: v[0] / n / 1e3 for k, v in sums.items()}}, f)


def cpu_seconds(pid: int) -> float:
    """Return user + system CPU time of process ``pid`` [s] (Linux /proc)."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def thread_cpu_seconds(pid: int) -> dict:
    """
    Return user + system CPU time [s] of the threads of ``pid``, grouped.

    Groups: ``main`` (the thread whose id is the pid: the rclpy executor), ``dds`` (the
    middleware's threads, named ``dds.*``) and ``other`` (every other thread).
    """
    out = {'main': 0.0, 'dds': 0.0, 'other': 0.0}
    tick = os.sysconf('SC_CLK_TCK')
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{tid}/stat', encoding='ascii',
                      errors='replace') as f:
                text = f.read()
        except OSError:                     # the thread ended meanwhile
            continue
        name = text[text.index('(') + 1:text.rindex(')')]
        fields = text.rsplit(')', 1)[1].split()
        group = 'main' if int(tid) == pid else 'dds' if name.startswith('dds') else 'other'
        out[group] += (int(fields[11]) + int(fields[12])) / tick
    return out


def run(duration_s: float, rate_hz: float, params=(), settle_timeout: float = 600.0,
        stages: bool = False) -> dict:
    """Run the benchmark; return the figures."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, WrenchStamped
    from tirecav_ros import conversions
    from tirecav_ros.spindle_loads_node import PRELOAD_QOS, stream_qos

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('ROS_HOME', os.path.join(REPO, '.ros'))
    os.makedirs(os.environ['ROS_HOME'], exist_ok=True)
    domain = int(os.environ.get('ROS_DOMAIN_ID') or 1 + os.getpid() % 101)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('bench_driver', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    import threading

    from rclpy.executors import ExternalShutdownException

    def spin() -> None:
        try:
            ex.spin()
        except ExternalShutdownException:
            pass
    spinner = threading.Thread(target=spin, daemon=True, name='bench-spin')
    qos = stream_qos(1000)
    sent = {'node': {}, 'relay': {}}
    lat = {'node': {}, 'relay': {}}
    first = {}
    diags = []

    def receiver(name):
        def on_wrench(msg: WrenchStamped) -> None:
            now = time.perf_counter()
            key = conversions.stamp_to_ns(msg.header.stamp)
            first.setdefault(name, now)
            if key in sent[name]:
                lat[name][key] = now - sent[name][key]
        return on_wrench

    pubs = {'node': node.create_publisher(PointStamped, 'road_height', qos),
            'relay': node.create_publisher(PointStamped, '/relay/road_height', qos)}
    node.create_subscription(WrenchStamped, 'spindle_wrench', receiver('node'), qos)
    node.create_subscription(WrenchStamped, '/relay/spindle_wrench', receiver('relay'), qos)
    node.create_subscription(WrenchStamped, 'spindle_preload',
                             lambda m: first.setdefault('preload', time.perf_counter()),
                             PRELOAD_QOS)
    node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)

    spinner.start()
    start = time.perf_counter()
    stages_path = os.path.join(os.environ['ROS_HOME'], f'bench_node_stages_{os.getpid()}.json')
    node_cmd = ([sys.executable, os.path.abspath(__file__), '--staged-node', stages_path]
                if stages else [sys.executable, '-m', 'tirecav_ros.spindle_loads_node'])
    procs = {
        'node': subprocess.Popen([*node_cmd, '--ros-args', '--params-file', CONFIG,
                                  '-p', 'diagnostics_period_s:=0.5',
                                  *[a for p in params for a in ('-p', p)]],
                                 env=env, cwd=REPO),
        'relay': subprocess.Popen([sys.executable, os.path.abspath(__file__), '--relay'],
                                  env=env, cwd=REPO),
    }
    try:
        deadline = time.monotonic() + 60.0
        while not (pubs['node'].get_subscription_count() and 'preload' in first
                   and pubs['relay'].get_subscription_count()
                   and node.count_publishers('/relay/spindle_wrench')
                   and node.count_publishers('spindle_wrench')):
            for name, p in procs.items():
                if p.poll() is not None:
                    raise RuntimeError(f'{name} exited with status {p.returncode} at start-up')
            if time.monotonic() > deadline:
                raise RuntimeError('node or relay did not come up within 60 s')
            time.sleep(0.001)
        startup_preload = first['preload'] - start
        period = 1.0 / rate_hz
        t0 = time.time_ns()
        # One probe sample just before the stream: start-up to the first answered sample.
        probe_ns = t0 - int(round(period * 1e9))
        sent['node'][probe_ns] = time.perf_counter()
        pubs['node'].publish(conversions.road_msg(probe_ns, 0.0))
        while probe_ns not in lat['node']:
            time.sleep(0.001)
        startup_answer = time.perf_counter() - start
        settle = time.perf_counter()
        if settle_timeout > 0:
            # The simulator assembles the other control variants in the background after
            # start-up; measure the steady state after it finished.
            def building() -> bool:
                for d in reversed(diags):
                    for st in d.status:
                        if st.name.endswith('/spindle_loads'):
                            return conversions.values_of(st.values).get(
                                'variants_building') != 'false'
                return True
            deadline = time.monotonic() + settle_timeout
            while building() and time.monotonic() < deadline:
                time.sleep(0.1)
        settle_s = time.perf_counter() - settle
        lat['node'].clear()
        sent['node'].clear()
        n = int(round(duration_s * rate_hz))
        rng = np.random.default_rng(0)
        z = 1e-3 * rng.standard_normal(n)          # 1 mm rms road [m]
        rcpu0 = cpu_seconds(procs['relay'].pid)
        threads0 = thread_cpu_seconds(procs['node'].pid)
        cpu0, wall0 = cpu_seconds(procs['node'].pid), time.perf_counter()
        for i in range(n):
            due = wall0 + i * period
            left = due - time.perf_counter()
            if left > 0.0002:
                time.sleep(left - 0.0001)
            while time.perf_counter() < due:
                pass
            stamp = t0 + int(round(i * period * 1e9))
            msg = conversions.road_msg(stamp, z[i])
            order = ('node', 'relay') if i % 2 == 0 else ('relay', 'node')
            for name in order:
                sent[name][stamp] = time.perf_counter()
                pubs[name].publish(msg)
        cpu1, wall1 = cpu_seconds(procs['node'].pid), time.perf_counter()
        threads1 = thread_cpu_seconds(procs['node'].pid)
        rcpu1 = cpu_seconds(procs['relay'].pid)
        end = time.monotonic() + 10.0
        while (len(lat['node']) < n or len(lat['relay']) < n) and time.monotonic() < end:
            time.sleep(0.01)
        time.sleep(2.0)                      # the last diagnostics (period 0.5 s)
    finally:
        for p in procs.values():
            stop_process(p)
        ex.shutdown(timeout_sec=1.0)
        spinner.join(timeout=5.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)

    def ms(values, q):
        return float(np.percentile(np.asarray(list(values)) * 1e3, q)) if values else float('nan')
    drops_node = n - len(lat['node'])
    suspected = None
    for d in diags:
        for st in d.status:
            if st.name.endswith('/spindle_loads'):
                suspected = conversions.values_of(st.values).get('suspected_drops', suspected)
    out = {
        'machine': f'{platform.node()} {platform.machine()} {os.cpu_count()} cpus, '
                   f'Python {platform.python_version()}',
        'date_utc': time.strftime('%Y-%m-%d %H:%M', time.gmtime()),
        'rate_hz': rate_hz, 'duration_s': duration_s, 'samples': n,
        'node_p50_ms': ms(lat['node'].values(), 50), 'node_p99_ms': ms(lat['node'].values(), 99),
        'relay_p50_ms': ms(lat['relay'].values(), 50),
        'relay_p99_ms': ms(lat['relay'].values(), 99),
        'cpu_percent': 100.0 * (cpu1 - cpu0) / (wall1 - wall0),
        'relay_cpu_percent': 100.0 * (rcpu1 - rcpu0) / (wall1 - wall0),
        'cpu_percent_by_thread': {k: 100.0 * (threads1[k] - threads0.get(k, 0.0))
                                  / (wall1 - wall0) for k in threads1},
        'stream_wall_s': wall1 - wall0,
        'drops': drops_node, 'relay_drops': n - len(lat['relay']),
        'suspected_drops': None if suspected is None else int(suspected),
        'startup_first_publish_s': startup_preload,
        'startup_first_answer_s': startup_answer,
        'background_assembly_wait_s': settle_s, 'node_params': list(params),
    }
    if stages:
        with open(stages_path, encoding='utf-8') as f:
            out['stages'] = json.load(f)
        os.remove(stages_path)
    out['added_p50_ms'] = out['node_p50_ms'] - out['relay_p50_ms']
    out['added_p99_ms'] = out['node_p99_ms'] - out['relay_p99_ms']
    return out


def main() -> int:
    """Parse the arguments, run the benchmark, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=60.0, help='stream length [s]')
    parser.add_argument('--rate', type=float, default=1000.0, help='input rate [Hz]')
    parser.add_argument('--json', help='also write the figures to this file')
    parser.add_argument('--settle-timeout', type=float, default=600.0,
                        help='longest wait for the background variant assembly [s] (0: none)')
    parser.add_argument('-p', '--param', dest='params', action='append', default=[],
                        metavar='NAME:=VALUE', help='node parameter override (repeatable)')
    parser.add_argument('--stages', action='store_true',
                        help='time the stages of the road path in the node (thread CPU)')
    parser.add_argument('--relay', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--staged-node', help=argparse.SUPPRESS)
    if '--staged-node' in sys.argv:
        i = sys.argv.index('--staged-node')
        return staged_node_main(sys.argv[i + 1], sys.argv[i + 2:])
    args = parser.parse_args()
    if args.relay:
        return relay_main()
    r = run(args.duration, args.rate, args.params, args.settle_timeout, args.stages)
    ok = {
        'added_p50_ms': r['added_p50_ms'] < TARGETS['added_p50_ms'],
        'cpu_percent': r['cpu_percent'] < TARGETS['cpu_percent'],
        'drops': r['drops'] == 0 and not r['suspected_drops'],
        'startup_s': r['startup_first_publish_s'] < TARGETS['startup_s'],
    }
    print(f'bench_node: {r["samples"]} samples at {r["rate_hz"]:g} Hz '
          f'({r["stream_wall_s"]:.1f} s wall), {r["machine"]}, {r["date_utc"]} UTC')
    print(f'  node parameters {r["node_params"] or "default"}; waited '
          f'{r["background_assembly_wait_s"]:.1f} s for the background variant assembly')
    print(f'  latency node  p50 {r["node_p50_ms"]:.3f} ms  p99 {r["node_p99_ms"]:.3f} ms')
    print(f'  latency relay p50 {r["relay_p50_ms"]:.3f} ms  p99 {r["relay_p99_ms"]:.3f} ms')
    print(f'  added latency p50 {r["added_p50_ms"]:.3f} ms (target < '
          f'{TARGETS["added_p50_ms"]} ms: {"met" if ok["added_p50_ms"] else "MISSED"}), '
          f'p99 {r["added_p99_ms"]:.3f} ms')
    print(f'  node CPU {r["cpu_percent"]:.1f} % of a core (target < {TARGETS["cpu_percent"]:g} '
          f'%: {"met" if ok["cpu_percent"] else "MISSED"}); relay '
          f'{r["relay_cpu_percent"]:.1f} %')
    by = r['cpu_percent_by_thread']
    print(f'  node CPU by thread: main (executor) {by["main"]:.1f} %, other (road loop, '
          f'workers) {by["other"]:.1f} %, DDS {by["dds"]:.1f} %')
    print(f'  drops {r["drops"]} (relay {r["relay_drops"]}), suspected by the node '
          f'{r["suspected_drops"]} (target 0: {"met" if ok["drops"] else "MISSED"})')
    print(f'  start-up to first publish {r["startup_first_publish_s"]:.2f} s (target < '
          f'{TARGETS["startup_s"]:g} s: {"met" if ok["startup_s"] else "MISSED"}), to first '
          f'answered sample {r["startup_first_answer_s"]:.2f} s')
    if 'stages' in r:
        st = r['stages']
        print(f'  road loop thread CPU per sample {st["road_loop_total_us"]:.1f} us '
              f'(over {st["samples"]} samples; waiting and taking included):')
        for label, us in st['stages_us'].items():
            print(f'    {us:7.1f} us  {label}')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as f:
            json.dump(r, f, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
