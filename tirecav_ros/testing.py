"""
A kit for launch-free integration tests of ``spindle_loads_node``, over real DDS.

Pipelines use the node as a process that they feed: :func:`run_node` does exactly that
in a test. It starts the node's console script as a subprocess in a ROS domain of its
own (a free ``ROS_DOMAIN_ID``, discovery limited to this machine with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), waits until the node's ``road_height``
subscription and ``spindle_wrench`` publisher are matched, publishes the road samples
from that moment at the paced rate (as a sensor driver would: it never waits for an
answer), collects the wrenches and returns them as an ``(N, 6)`` array in input order.

Installed with the package, this module is also a pytest plugin (entry point
``pytest11``, name ``tirecav``) with the fixtures :func:`tirecav_run_node` (``run_node``
with the node's log in the test's temporary directory) and :func:`tirecav_domain_id` (a
free domain held for the test). Importing it starts nothing: rclpy is imported when a
node is run.

Example (``docs/testing-kit.md`` has one to copy)::

    import numpy as np
    from tirecav_ros.testing import COARSE_MODEL, run_node

    def test_my_pipeline(tirecav_run_node):
        t = np.arange(1000) / 1000.0
        wrench = tirecav_run_node(1e-3 * np.sin(2 * np.pi * 30.0 * t), 1000.0,
                                  params=COARSE_MODEL)
        assert wrench.shape == (1000, 6)
"""

from __future__ import annotations

import contextlib
import fcntl
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from typing import Dict, Iterator, Mapping, Optional
import warnings

import numpy as np
from numpy.typing import NDArray

from tirecav_core.errors import InputError, ParameterError, TirecavWarning

#: A coarse mode set whose model builds in about a second: for tests of plumbing (topics,
#: parameters, rates), not of the physics, which needs the default model.
COARSE_MODEL: Mapping[str, object] = {
    'model.max_axial_order': 3, 'model.max_circ_order': 6,
    'model.structure_fmax_hz': 600.0, 'model.cavity_fmax_hz': 600.0,
    'model.cavity_max_circ_order': 4, 'model.contact_points': 8,
    'model.residual_axial_order': 200, 'reduction.fmax_hz': 500.0,
    'reduction.angle_step_deg': 90.0}
#: Stamp of the first sample [ns] (any increasing stamps do; the node's times are
#: relative to the first).
T0_NS = 1_700_000_000_000_000_000
#: Longest wait for the node to come up and match: it builds its model first [s].
STARTUP_TIMEOUT_S = 180.0
#: How long :func:`run_node` waits for the next wrench after the last sample [s].
ANSWER_TIMEOUT_S = 20.0
#: ROS domain ids tried (0 is everyone's default; above 101 the ports of Fast DDS can
#: collide with Linux's ephemeral range).
DOMAIN_IDS = range(1, 102)
#: RTPS well-known ports (DDSI-RTPS 2.x, 9.6.1.1): PB + DG * domain, unicast metatraffic
#: of participant 0 at offset d1.
_PB, _DG, _D1 = 7400, 250, 10
#: A ROS namespace: tokens of letters, digits and underscores, not starting with a digit.
_NAMESPACE = re.compile(r'(/?[A-Za-z_][A-Za-z0-9_]*)*/?')
#: Depth of the stream QoS of the client (the node's default history depth).
QOS_DEPTH = 1000
#: History of both sides: KEEP_ALL, so that a reader that falls behind (a loaded machine)
#: holds its reliable writer back instead of losing the oldest samples
#: (docs/node.md, "QoS"); the node runs with ``qos_history: keep_all`` unless the
#: caller's parameters say otherwise.
QOS_HISTORY = 'keep_all'


def _lock_dir() -> str:
    path = os.path.join(tempfile.gettempdir(), 'tirecav-ros-domains')
    os.makedirs(path, exist_ok=True)
    return path


def _port_free(port: int) -> bool:
    """Return whether a UDP port can be bound on this host (no participant holds it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(('0.0.0.0', port))
        except OSError:
            return False
    return True


@contextlib.contextmanager
def free_domain() -> Iterator[int]:
    """
    Hold a free ROS domain id for the duration of the ``with`` block.

    A domain is free when no other user of this kit holds it (an exclusive lock file in
    the temporary directory) and no DDS participant of this host has bound its first
    unicast discovery port (7410 + 250 d).
    """
    for domain in DOMAIN_IDS:
        f = open(os.path.join(_lock_dir(), f'{domain}.lock'), 'w')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        try:
            if not _port_free(_PB + _DG * domain + _D1):
                continue
            yield domain
            return
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
            f.close()
    raise InputError(f'no free ROS domain id in {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1}')


def node_command() -> list:
    """Return the command that starts the node: its console script, else ``python -m``."""
    for path in (os.path.join(os.path.dirname(sys.executable), 'spindle_loads_node'),
                 os.path.join(sys.prefix, 'lib', 'tirecav_ros', 'spindle_loads_node'),
                 shutil.which('spindle_loads_node')):
        if path and os.access(path, os.X_OK):
            return [path]
    return [sys.executable, '-m', 'tirecav_ros.spindle_loads_node']


def _check(road, rate_hz, params, namespace) -> NDArray:
    road = np.asarray(road, dtype=float)
    if road.ndim != 1 or road.size < 1:
        raise ParameterError('road', f'expected a 1-D array of heights [m], got shape '
                             f'{road.shape}')
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ParameterError('rate_hz', f'expected a positive rate [Hz], got {rate_hz!r}')
    if params is not None and not isinstance(params, Mapping):
        raise ParameterError('params', f'expected a mapping name -> value, got '
                             f'{type(params).__name__}')
    if not isinstance(namespace, str) or not _NAMESPACE.fullmatch(namespace):
        raise ParameterError('namespace', f'expected a ROS namespace such as /fl, got '
                             f'{namespace!r}')
    return road


def _params_file(path: str, params: Mapping[str, object]) -> str:
    """Write ``params`` (dotted names) as a ROS 2 parameters file for every node."""
    import yaml
    tree: Dict = {}
    for name, value in params.items():
        *groups, key = str(name).split('.')
        branch = tree
        for g in groups:
            branch = branch.setdefault(g, {})
        branch[key] = value.item() if isinstance(value, np.generic) else value
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump({'/**': {'ros__parameters': tree}}, f)
    return path


def _tail(path: str, size: int = 2000) -> str:
    try:
        with open(path, encoding='utf-8', errors='replace') as f:
            return f.read()[-size:]
    except OSError:
        return ''


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10.0)


def run_node(road, rate_hz: float, params: Optional[Mapping[str, object]] = None,
             namespace: str = '', *, log_dir: Optional[str] = None,
             startup_timeout_s: float = STARTUP_TIMEOUT_S,
             answer_timeout_s: float = ANSWER_TIMEOUT_S, slope=None) -> NDArray:
    """
    Run the node on a road over DDS; return its wrenches in input order.

    Parameters
    ----------
    road : array_like, shape (N,)
        Road heights under the patch [m], one per sample (``point.z`` of
        ``road_height``), stamped ``T0_NS + i / rate_hz``.
    rate_hz : float
        Rate at which the samples are published from the match on [Hz].
    params : mapping, optional
        Node parameters by dotted name (``{'cavity.enabled': False}``), written to a
        parameters file; :data:`COARSE_MODEL` for a model that builds in a second.
        ``qos_history`` defaults to ``keep_all`` here (:data:`QOS_HISTORY`): the client
        and the node hold each other back rather than lose a sample when the machine is
        loaded.
    namespace : str
        Namespace of the node (``/fl``): its topics are ``<namespace>/road_height`` ...
    log_dir : str, optional
        Directory of the node's log ``spindle_loads_node.log`` (default: a temporary
        directory, removed afterwards) and of its ROS logs when ``ROS_HOME`` is unset.
    startup_timeout_s, answer_timeout_s : float
        Longest wait for the match [s], and for the next wrench once all samples are
        sent [s]; the wait ends at once when the node's ``/diagnostics`` count every
        sample received and every wrench it published has arrived (a rejected sample
        gets none).
    slope : array_like, shape (N,), optional
        Effective road slopes [rad], published on ``road_slope`` (``vector.x``) with each
        road sample's stamp, just before it; sets ``contact.slope_input`` true.

    Returns
    -------
    ndarray, shape (N, 6)
        ``(fx, fy, fz, mx, my, mz)`` [N, N m] per sample, in input order; a row of NaN
        for a sample that got no wrench (rejected by the node, e.g. a non-finite height,
        or lost), with a :class:`~tirecav_core.errors.TirecavWarning` counting them.

    Raises
    ------
    ParameterError
        Bad arguments.
    InputError
        The node exited, or did not match within ``startup_timeout_s`` (the message
        holds the tail of its log).

    """
    road = _check(road, rate_hz, params, namespace)
    params = dict(params or {})
    if slope is not None:
        slope = np.asarray(slope, dtype=float)
        if slope.shape != road.shape:
            raise ParameterError('slope', f'expected one slope per road sample, shape '
                                 f'{road.shape}, got {slope.shape}')
        params['contact.slope_input'] = True
    ns = namespace.rstrip('/')
    if ns and not ns.startswith('/'):
        ns = '/' + ns
    own_dir = log_dir is None
    work = tempfile.mkdtemp(prefix='tirecav-node-') if own_dir else log_dir
    os.makedirs(work, exist_ok=True)
    try:
        with free_domain() as domain:
            return _run(road, float(rate_hz), params, ns, domain, work,
                        startup_timeout_s, answer_timeout_s, slope)
    finally:
        if own_dir:
            shutil.rmtree(work, ignore_errors=True)


def _run(road, rate_hz, params, ns, domain, work, startup_timeout_s, answer_timeout_s,
         slope=None):
    argv = node_command() + ['--ros-args']
    if ns:
        argv += ['-r', f'__ns:={ns}']
    params.setdefault('qos_history', QOS_HISTORY)
    argv += ['--params-file', _params_file(os.path.join(work, 'params.yaml'), params)]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    env.setdefault('ROS_HOME', os.path.join(work, 'ros'))
    # This process joins DDS too: localhost only, whatever the caller's environment.
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    log_path = os.path.join(work, 'spindle_loads_node.log')
    with open(log_path, 'wb') as log:
        proc = subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT)
    client = None
    try:
        client = _Client(domain, ns, slope is not None)
        client.wait_matched(proc, startup_timeout_s, log_path)
        period_ns = 1e9 / rate_hz
        stamps = T0_NS + np.round(np.arange(road.size) * period_ns).astype(np.int64)
        client.stream(stamps, road, rate_hz, slope)
        client.wait_answers(road.size, answer_timeout_s)
        wrench = np.full((road.size, 6), np.nan)
        index = {int(s): i for i, s in enumerate(stamps)}
        for stamp, w in client.received():
            i = index.get(stamp)
            if i is not None:
                wrench[i] = w
    finally:
        if client is not None:
            client.close()
        _stop(proc)
    missing = int(np.isnan(wrench[:, 0]).sum())
    if missing:
        warnings.warn(f'run_node: {missing} of {road.size} samples got no wrench (rows of '
                      f'NaN); node log: {log_path}', TirecavWarning, stacklevel=3)
    return wrench


class _Client:
    """The feeding side: a publisher of road_height, a subscriber of spindle_wrench."""

    def __init__(self, domain: int, ns: str, with_slope: bool = False) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from geometry_msgs.msg import PointStamped, Vector3Stamped, WrenchStamped
        from tirecav_ros.qos import stream_qos
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('tirecav_testing_client', context=self.context)
        qos = stream_qos(QOS_DEPTH, QOS_HISTORY)
        self._lock = threading.Lock()
        self._received: list = []
        self.pub = self.node.create_publisher(PointStamped, f'{ns}/road_height', qos)
        self.slope_pub = (self.node.create_publisher(Vector3Stamped, f'{ns}/road_slope',
                                                     qos) if with_slope else None)
        self.sub = self.node.create_subscription(WrenchStamped, f'{ns}/spindle_wrench',
                                                 self._on_wrench, qos)
        # The node's own account of the samples: once it has taken every one and every
        # wrench it published has arrived, a sample without a wrench will never get one.
        from diagnostic_msgs.msg import DiagnosticArray
        from tirecav_core.parameters import NODE_NAME
        from tirecav_ros.qos import DIAGNOSTICS_QOS
        self._fqn = f'{ns}/{NODE_NAME}'
        self._status: dict = {}
        self.diag_sub = self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                                      self._on_diagnostics, DIAGNOSTICS_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True,
                                        name='tirecav-testing-spin')
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException
        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass

    def _on_wrench(self, msg) -> None:
        from tirecav_ros.conversions import msg_to_wrench, stamp_to_ns
        item = (stamp_to_ns(msg.header.stamp), msg_to_wrench(msg))
        with self._lock:
            self._received.append(item)

    def _on_diagnostics(self, msg) -> None:
        from tirecav_ros.conversions import values_of
        for st in msg.status:
            if st.name == self._fqn:
                with self._lock:
                    self._status = values_of(st.values)

    def accounted(self, count: int) -> bool:
        """Whether the node reports ``count`` samples received and their wrenches in."""
        with self._lock:
            v, got = self._status, len(self._received)
        try:
            return (int(v['inputs_received']) >= count
                    and int(v['outputs_published']) + int(v['outputs_failed'])
                    >= int(v['inputs_taken'])
                    and got >= int(v['outputs_published']))
        except (KeyError, ValueError):
            return False

    def received(self) -> list:
        with self._lock:
            return list(self._received)

    def count(self) -> int:
        with self._lock:
            return len(self._received)

    def wait_matched(self, proc, timeout: float, log_path: str) -> None:
        end = time.monotonic() + timeout
        while not (self.pub.get_subscription_count() >= 1
                   and self.sub.get_publisher_count() >= 1
                   and (self.slope_pub is None
                        or self.slope_pub.get_subscription_count() >= 1)):
            if proc.poll() is not None:
                raise InputError(f'run_node: the node exited with status {proc.returncode} '
                                 f'before the match; log tail:\n{_tail(log_path)}')
            if time.monotonic() > end:
                raise InputError(f'run_node: no match of road_height and spindle_wrench '
                                 f'within {timeout:g} s; log tail:\n{_tail(log_path)}')
            time.sleep(0.005)

    def stream(self, stamps, road, rate_hz: float, slope=None) -> None:
        """Publish sample i at i / rate_hz after now, never waiting for answers."""
        from tirecav_ros.conversions import hub_msg, road_msg
        t0 = time.monotonic()
        for i, (stamp, z) in enumerate(zip(stamps, road)):
            wait = t0 + i / rate_hz - time.monotonic()
            if wait > 0.0005:
                time.sleep(wait)
            if slope is not None:
                msg = hub_msg(int(stamp), 0.0)
                msg.vector.x = float(slope[i])
                self.slope_pub.publish(msg)
            self.pub.publish(road_msg(int(stamp), float(z)))

    def wait_answers(self, count: int, timeout: float) -> None:
        last, deadline = -1, 0.0
        while self.count() < count and not self.accounted(count):
            now = time.monotonic()
            n = self.count()
            if n != last:
                last, deadline = n, now + timeout
            elif now > deadline:
                return
            time.sleep(0.01)

    def close(self) -> None:
        import rclpy
        self.executor.shutdown(timeout_sec=1.0)
        self._thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


try:
    import pytest
except ImportError:         # the kit works without pytest; the fixtures need it
    pytest = None

if pytest is not None:
    @pytest.fixture
    def tirecav_domain_id():
        """Yield a free ROS domain id, held for the test (localhost discovery only)."""
        with free_domain() as domain:
            yield domain

    @pytest.fixture
    def tirecav_run_node(tmp_path):
        """Return :func:`run_node` with the node's log in the test's ``tmp_path``."""
        count = iter(range(1000))

        def run(road, rate_hz: float, params: Optional[Mapping[str, object]] = None,
                namespace: str = '', **kwargs) -> NDArray:
            kwargs.setdefault('log_dir', str(tmp_path / f'tirecav-node-{next(count)}'))
            return run_node(road, rate_hz, params, namespace, **kwargs)
        return run
