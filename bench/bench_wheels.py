"""
Benchmark of one and four spindle-loads nodes fed from the moment they match.

``.venv/bin/python bench/bench_wheels.py [--nodes 1 4] [--rates 1000 2000 5000]
[--duration 20] [--tubes]``

For each number of nodes and each rate, two phases run one after the other, each with
one client process per wheel (``--client``: it waits for the match of its wheel's
``road_height`` subscription and ``spindle_wrench`` publisher, then streams paced
samples at the rate, never waiting for answers, and counts the answers on a raw
subscription):

1. the pass-through relay of ``bench_node.py`` (a bare rclpy node answering each sample
   with a zero wrench of the same stamp, same QoS), one per wheel: the baseline of what any
   rclpy node costs;
2. the nodes (``spindle_loads_node`` with config/tire_195_65R15.yaml, namespaces
   /fl /fr /rl /rr, the left and right sides), all started together on an empty
   variant store of their own, so their background builders run during the stream
   (``--filled-store``: on a store filled first by ``tirecav variants --controls all``,
   timed, as a user prepares a tire once).

Printed per configuration: CPU of each node process and of each relay over the stream
[% of one core] and their ratio, the CPU of the nodes' builder processes, answers
missing at the clients, and each node's memory at the end of the stream (resident set,
its anonymous part, and the proportional set size that counts pages shared by several
processes, such as the memory-mapped variant store, once in total).
"""

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(REPO, 'config', 'tire_195_65R15.yaml')
WHEELS = ('fl', 'fr', 'rl', 'rr')
T0_NS = 1_700_000_000_000_000_000


def client_main(namespace: str, rate_hz: float, duration_s: float, out: str,
                wait_ready: bool) -> int:
    """
    Stream to one wheel from its match; write the counts as JSON to ``out``.

    With ``wait_ready``, also wait (up to 600 s) for the node's first status with no
    variant pending and give its time from this client's start [s].
    """
    import math

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from geometry_msgs.msg import PointStamped, WrenchStamped
    from tirecav_ros.conversions import road_msg
    from tirecav_ros.qos import stream_qos
    from diagnostic_msgs.msg import DiagnosticArray
    from tirecav_ros.conversions import values_of
    born = time.monotonic()
    rclpy.init()
    node = rclpy.create_node('bench_client')
    received = [0]
    ready_at = []

    def on_status(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if (not ready_at and st.name == f'{namespace}/spindle_loads'
                    and values_of(st.values).get('variants_pending') == '0'):
                ready_at.append(time.monotonic() - born)
    if wait_ready:
        node.create_subscription(DiagnosticArray, '/diagnostics', on_status, 10)

    def count(_data: bytes) -> None:
        received[0] += 1
    qos = stream_qos(1000)
    pub = node.create_publisher(PointStamped, f'{namespace}/road_height', qos)
    sub = node.create_subscription(WrenchStamped, f'{namespace}/spindle_wrench', count, qos,
                                   raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    import threading
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    started = time.monotonic()
    while not (pub.get_subscription_count() and sub.get_publisher_count()):
        if time.monotonic() - started > 300.0:
            raise SystemExit('no match within 300 s')
        time.sleep(0.001)
    matched_s = time.monotonic() - started
    open(out + '.matched', 'w').close()
    n = int(rate_hz * duration_s)
    period_ns = round(1e9 / rate_hz)
    t0 = time.monotonic()
    for i in range(n):
        if time.monotonic() - t0 > 3.0 * duration_s + 10.0:
            n = i                   # the middleware held the publisher back: stop, report
            break
        wait = t0 + i / rate_hz - time.monotonic()
        if wait > 0.0005:
            time.sleep(wait)
        pub.publish(road_msg(T0_NS + i * period_ns, 1e-3 * math.sin(2e-3 * math.pi * 30 * i)))
    sent_s = time.monotonic() - t0
    open(out + '.sent', 'w').close()
    last, quiet = -1, time.monotonic()
    while received[0] < n and time.monotonic() - quiet < 5.0:
        if received[0] != last:
            last, quiet = received[0], time.monotonic()
        time.sleep(0.01)
    while wait_ready and not ready_at and time.monotonic() - born < 600.0:
        time.sleep(0.1)
    with open(out, 'w', encoding='utf-8') as f:
        json.dump({'sent': n, 'received': received[0], 'matched_s': matched_s,
                   'sent_s': sent_s, 'ready_s': ready_at[0] if ready_at else None}, f)
    executor.shutdown(timeout_sec=1.0)
    spinner.join(timeout=5.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def cpu_seconds(pid: int) -> float:
    """Return user + system CPU time of process ``pid`` [s] (Linux /proc)."""
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as f:
            fields = f.read().rsplit(')', 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def children(pid: int) -> list:
    """Return the pids of the children of ``pid``."""
    try:
        with open(f'/proc/{pid}/task/{pid}/children', encoding='ascii') as f:
            return [int(p) for p in f.read().split()]
    except OSError:
        return []


def memory_mb(pid: int) -> dict:
    """Return ``rss``, ``anon`` and ``pss`` of ``pid`` [MB] (Linux /proc)."""
    out = {}
    with open(f'/proc/{pid}/status', encoding='ascii') as f:
        for line in f:
            if line.startswith(('VmRSS:', 'RssAnon:')):
                key, value = line.split(':')
                out['rss' if key == 'VmRSS' else 'anon'] = int(value.split()[0]) / 1024.0
    with open(f'/proc/{pid}/smaps_rollup', encoding='ascii') as f:
        for line in f:
            if line.startswith('Pss:'):
                out['pss'] = int(line.split()[1]) / 1024.0
    return out


def fill_store(store: str, tubes: bool, env: dict, jobs=None, config: str = CONFIG) -> dict:
    """
    Fill ``store`` with ``tirecav variants --controls all`` as a user would; time it.

    ``jobs``: its ``--jobs`` (default: the command's own).
    """
    argv = [os.path.join(os.path.dirname(sys.executable), 'tirecav'), 'variants',
            '--config', config, '--controls', 'all', '--up-to-kmh', '0', '--store', store]
    if tubes:
        argv += ['-p', 'controls.secondary_cavities.enabled:=true']
    if jobs is not None:
        argv += ['--jobs', str(jobs)]
    started = time.monotonic()
    cpu0 = os.times()
    proc = subprocess.run(argv, env=env, cwd=REPO, capture_output=True, text=True)
    cpu1 = os.times()
    if proc.returncode != 0:
        raise RuntimeError(f'tirecav variants failed: {proc.stderr}')
    return {'wall_s': time.monotonic() - started,
            'cpu_s': (cpu1.children_user + cpu1.children_system
                      - cpu0.children_user - cpu0.children_system),
            'summary': proc.stdout.strip().splitlines()[-1]}


def phase(kind: str, n_nodes: int, rate_hz: float, duration_s: float, tubes: bool,
          env: dict, work: str, wait_ready: bool = False, filled: bool = False,
          variants_first: bool = False) -> dict:
    """Run the relays or the nodes of one configuration with their clients."""
    from tirecav_ros.demo import stop_process
    wheels = WHEELS[:n_nodes]
    store = os.path.join(work, f'store-{kind}-{n_nodes}-{rate_hz:g}')
    fill = fill_store(store, tubes, env) if filled and kind == 'node' else None
    procs = {}
    started = time.monotonic()
    for w in wheels:
        if kind == 'relay':
            argv = [sys.executable, os.path.abspath(__file__), '--relay', f'/{w}']
        else:
            argv = [sys.executable, '-m', 'tirecav_ros.spindle_loads_node', '--ros-args',
                    '-r', f'__ns:=/{w}', '--params-file', CONFIG,
                    '-p', f'output.wheel_side:={"left" if w.endswith("l") else "right"}',
                    '-p', f'variant_cache_dir:={store}', '-p', 'diagnostics_period_s:=0.5']
            if tubes:
                argv += ['-p', 'controls.secondary_cavities.enabled:=true']
            if variants_first:
                argv += ['-p', 'variants_before_subscribing:=true']
        procs[w] = subprocess.Popen(argv, env=env, cwd=REPO, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
    outs = {w: os.path.join(work, f'{kind}-{n_nodes}-{rate_hz:g}-{w}.json') for w in wheels}
    clients = [subprocess.Popen([sys.executable, os.path.abspath(__file__), '--client',
                                 f'/{w}', str(rate_hz), str(duration_s), outs[w],
                                 'ready' if kind == 'node' and wait_ready else 'stream'],
                                env=env, cwd=REPO) for w in wheels]
    # CPU over the stream: from the match of every client to the end of sending
    while not all(os.path.exists(o + '.matched') for o in outs.values()):
        time.sleep(0.01)
    cpu0 = {w: cpu_seconds(p.pid) for w, p in procs.items()}
    wall0 = time.monotonic()
    while not all(os.path.exists(o + '.sent') for o in outs.values()):
        if any(c.poll() not in (None, 0) for c in clients):
            raise RuntimeError('a client failed')
        time.sleep(0.01)
    wall1 = time.monotonic()
    cpu1 = {w: cpu_seconds(p.pid) for w, p in procs.items()}
    builders = {w: sum(cpu_seconds(c) for c in children(p.pid)) for w, p in procs.items()}
    mem = {w: memory_mb(p.pid) for w, p in procs.items()}
    for c in clients:
        c.wait(timeout=700.0)
    mem_ready = {w: memory_mb(p.pid) for w, p in procs.items()}
    builders_ready = {w: sum(cpu_seconds(c) for c in children(p.pid))
                      for w, p in procs.items()}
    nodes_total = {w: cpu_seconds(p.pid) for w, p in procs.items()}
    results = {w: json.load(open(outs[w], encoding='utf-8')) for w in wheels}
    stream_s = wall1 - wall0
    for p in procs.values():
        stop_process(p)
    shutil.rmtree(store, ignore_errors=True)
    return {'cpu_percent': {w: 100.0 * (cpu1[w] - cpu0[w]) / stream_s for w in wheels},
            'builder_cpu_s': builders, 'memory_mb': mem, 'memory_ready_mb': mem_ready,
            'builder_cpu_at_end_s': builders_ready, 'node_cpu_at_end_s': nodes_total,
            'clients': results, 'fill': fill,
            'elapsed_s': time.monotonic() - started}


def main() -> int:
    """Parse the arguments, run every configuration, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--nodes', type=int, nargs='+', default=[1, 4])
    parser.add_argument('--rates', type=float, nargs='+', default=[1000.0, 2000.0, 5000.0])
    parser.add_argument('--duration', type=float, default=20.0, help='stream length [s]')
    parser.add_argument('--tubes', action='store_true',
                        help='the secondary cavities on in the configuration')
    parser.add_argument('--wait-ready', action='store_true',
                        help='after each node stream, wait (up to 600 s) until every control '
                             'variant is built; report the time and the memory then')
    parser.add_argument('--filled-store', action='store_true',
                        help="fill the nodes' store first with `tirecav variants --controls "
                             'all --up-to-kmh 0` (timed), so the nodes start on every variant '
                             'built; default: an empty store')
    parser.add_argument('--variants-first', action='store_true',
                        help='start the nodes with variants_before_subscribing:=true (every '
                             'variant built, one build per core, before the road '
                             'subscription exists)')
    parser.add_argument('--json', help='also write the figures to this file')
    if '--relay' in sys.argv:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from bench_node import relay_main       # the same relay as bench_node.py's
        return relay_main(sys.argv[sys.argv.index('--relay') + 1])
    if '--client' in sys.argv:
        i = sys.argv.index('--client')
        ns, rate, dur, out, wait = sys.argv[i + 1:i + 6]
        return client_main(ns, float(rate), float(dur), out, wait == 'ready')
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('ROS_HOME', os.path.join(REPO, '.ros'))
    env = dict(os.environ, ROS_DOMAIN_ID=str(1 + os.getpid() % 101))
    work = tempfile.mkdtemp(prefix='bench-wheels-')
    print(f'bench_wheels: {platform.node()} {platform.machine()} {os.cpu_count()} cpus, '
          f'Python {platform.python_version()}, {time.strftime("%Y-%m-%d %H:%M", time.gmtime())}'
          f' UTC; {args.duration:g} s per stream, tubes {"on" if args.tubes else "off"}')
    figures = []
    try:
        for n_nodes in args.nodes:
            for rate in args.rates:
                relay = phase('relay', n_nodes, rate, args.duration, args.tubes, env, work)
                nodes = phase('node', n_nodes, rate, args.duration, args.tubes, env, work,
                              args.wait_ready, args.filled_store, args.variants_first)
                if nodes['fill'] is not None:
                    print(f"store filled first: {nodes['fill']['wall_s']:.1f} s wall, "
                          f"{nodes['fill']['cpu_s']:.1f} CPU s ({nodes['fill']['summary']})")
                figures.append({'nodes': n_nodes, 'rate_hz': rate, 'relay': relay,
                                'node': nodes})
                nc = list(nodes['cpu_percent'].values())
                rc = list(relay['cpu_percent'].values())
                missing = {w: c['sent'] - c['received'] for w, c in nodes['clients'].items()}
                rmissing = {w: c['sent'] - c['received'] for w, c in relay['clients'].items()}
                mem = nodes['memory_mb']
                print(f'{n_nodes} node(s) at {rate:g} Hz: node CPU '
                      f'{sum(nc) / len(nc):.1f} % per node (relay {sum(rc) / len(rc):.1f} %, '
                      f'x{sum(nc) / max(sum(rc), 1e-9):.2f}); builders '
                      f'{sum(nodes["builder_cpu_s"].values()):.1f} CPU s in all during the '
                      f'stream; answers missing {missing} (relay {rmissing})')
                print('    road_height matched after [s from start] ' + ', '.join(
                    f'{w}: {c["matched_s"]:.1f}' for w, c in nodes['clients'].items()))
                ready = {w: c['ready_s'] for w, c in nodes['clients'].items()}
                if args.wait_ready:
                    print('    every variant ready after [s from start] ' + ', '.join(
                        f'{w}: {"-" if s is None else f"{s:.1f}"}' for w, s in ready.items()))
                    print(f'    CPU from the start to every variant ready and the stream '
                          f'answered: builders '
                          f'{sum(nodes["builder_cpu_at_end_s"].values()):.1f} s (every '
                          f'variant), nodes {sum(nodes["node_cpu_at_end_s"].values()):.1f} s '
                          f'in all (their start and the stream)')
                stages = [('end of stream', mem)]
                if args.wait_ready:
                    stages.append(('all variants ready', nodes['memory_ready_mb']))
                for label, m_all in stages:
                    print(f'    memory [MB] at {label}: ' + ', '.join(
                        f'{w}: rss {m["rss"]:.0f} anon {m["anon"]:.0f} pss {m["pss"]:.0f}'
                        for w, m in m_all.items()))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as f:
            json.dump(figures, f, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
