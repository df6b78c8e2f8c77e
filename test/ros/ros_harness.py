"""
Helpers of the DDS tests: one ROS domain per test, a probe node, node processes.

Every test gets its own ``ROS_DOMAIN_ID`` (a per-session counter offset by the process
id, in 1..101) and discovery limited to this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), so tests never see each other's nodes nor
anything beyond the host. Nodes run for real: either in this process, in the test's own
rclpy ``Context``, or as a subprocess started from the console script.
"""

import itertools
import os
import signal
import subprocess
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONFIG = os.path.join(REPO, 'config', 'tire_195_65R15.yaml')
NODE_NAME = 'spindle_loads'

#: Waits for discovery, services and streams [s]: discovery alone can take 1-3 s here.
TIMEOUT_S = 20.0

# Set before any context is initialised (rmw reads them at init).
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_HOME', os.path.join(REPO, '.ros'))
os.makedirs(os.environ['ROS_HOME'], exist_ok=True)

#: History depth of a :class:`PacedClient`'s KEEP_LAST answer reader [messages]: deeper
#: than any stream a test sends, so the client's reader never overwrites an answer it has
#: not taken yet and what goes missing is lost before the client.
ANSWER_DEPTH = 100_000

#: Longest wait for a node process to come up: it builds its model first (seconds on a
#: quiet machine, much longer on a loaded one) [s].
STARTUP_TIMEOUT_S = 180.0

#: A coarse mode set for the tests of plumbing (topics, parameters, bad input), whose
#: simulator builds in about a second; the physics tests use the full default model.
#: A 90 degree wheel-angle grid keeps the background assembly of the rotating-tube
#: variants short.
SMALL = {'model.max_axial_order': 3, 'model.max_circ_order': 6,
         'model.structure_fmax_hz': 600.0, 'model.cavity_fmax_hz': 600.0,
         'model.cavity_max_circ_order': 4, 'model.contact_points': 8,
         'model.residual_axial_order': 200, 'reduction.fmax_hz': 500.0,
         'reduction.angle_step_deg': 90.0}

_DOMAIN_COUNTER = itertools.count()


def settled(values: Dict[str, str]) -> bool:
    """
    Whether a diagnostics status was taken with no sample in flight.

    A status taken between a sample's arrival and its wrench counts the sample taken but
    not yet published; the counts to check are those after every taken sample's wrench
    went out (or failed to).
    """
    return (int(values['outputs_published']) + int(values['outputs_failed'])
            >= int(values['inputs_taken']))


def last_status(ros: 'Ros', fqn: str, predicate: Callable[[Dict[str, str]], bool] = None,
                timeout: float = TIMEOUT_S):
    """Wait for a /diagnostics status of node ``fqn`` whose values satisfy ``predicate``."""
    from tirecav_ros import conversions as cv
    found = {}

    def check() -> bool:
        for msg in reversed(list(ros.diagnostics)):
            for st in msg.status:
                if st.name == fqn:
                    values = cv.values_of(st.values)
                    if predicate is None or predicate(values):
                        found['status'] = st
                        found['values'] = values
                        return True
        return False
    ros.spin_until(check, timeout, f'diagnostics of {fqn}')
    return found['status'], found['values']


def write_params(path: str, values: Dict[str, object], node: str = '/**') -> str:
    """Write flat dotted ``values`` as a ROS 2 parameters file for ``node``; return the path."""
    import yaml
    tree: Dict = {}
    for name, value in values.items():
        *groups, key = name.split('.')
        branch = tree
        for g in groups:
            branch = branch.setdefault(g, {})
        branch[key] = value
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump({node: {'ros__parameters': tree}}, f)
    return str(path)


def next_domain_id() -> int:
    """Return a ROS domain id in 1..101 not used before in this test session."""
    return 1 + (os.getpid() * 37 + next(_DOMAIN_COUNTER)) % 101


def node_executable() -> Optional[str]:
    """Return the venv's ``spindle_loads_node`` console script (bin/ or lib/tirecav_ros/)."""
    for path in (os.path.join(sys.prefix, 'bin', 'spindle_loads_node'),
                 os.path.join(sys.prefix, 'lib', 'tirecav_ros', 'spindle_loads_node')):
        if os.access(path, os.X_OK):
            return path
    return None


def ros_env(domain_id: int, **extra: str) -> Dict[str, str]:
    """Return the environment of a node process in ``domain_id`` (localhost only)."""
    env = dict(os.environ)
    env.update({'ROS_DOMAIN_ID': str(domain_id), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                'PYTHONUNBUFFERED': '1'})
    env.update(extra)
    return env


class NodeProcess:
    """
    A node started as a subprocess; stopped with SIGINT (then SIGKILL) at teardown.

    Parameters
    ----------
    argv : sequence of str
        Command line.
    env : dict
        Environment.
    log_path : str
        File that receives standard output and error.

    """

    def __init__(self, argv: Sequence[str], env: Dict[str, str], log_path: str) -> None:
        self.argv = list(argv)
        self.log_path = log_path
        self._log = open(log_path, 'wb')
        self.proc = subprocess.Popen(self.argv, env=env, stdout=self._log,
                                     stderr=subprocess.STDOUT, cwd=REPO)

    def log(self) -> str:
        """Return what the process wrote so far."""
        if not self._log.closed:
            self._log.flush()
        with open(self.log_path, encoding='utf-8', errors='replace') as f:
            return f.read()

    def wait(self, timeout: float) -> int:
        """Wait for the process to end; return its exit status."""
        return self.proc.wait(timeout=timeout)

    def stop(self) -> Optional[int]:
        """Stop the process (SIGINT, then SIGKILL after 10 s); return its exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10.0)
        self._log.close()
        # Shown by pytest when the test fails (captured output).
        print(f'--- {self.argv[0]} exited {self.proc.returncode}; log tail:\n'
              f'{self.log()[-3000:]}')
        return self.proc.returncode


class Wheel:
    """
    The probe's view of one node: publishers of its inputs, its outputs, its services.

    Parameters
    ----------
    ros : Ros
        The test's ROS harness.
    namespace : str
        Namespace of the node under test ('' or e.g. ``/fl``).

    """

    def __init__(self, ros: 'Ros', namespace: str = '') -> None:
        from geometry_msgs.msg import PointStamped, Vector3Stamped, WrenchStamped
        from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
        from sensor_msgs.msg import JointState

        from tirecav_ros.spindle_loads_node import PRELOAD_QOS, stream_qos
        self.ros = ros
        self.ns = namespace.rstrip('/')
        node = ros.probe
        qos = stream_qos(1000)
        self.road_topic = f'{self.ns}/road_height'
        self.wrench_topic = f'{self.ns}/spindle_wrench'
        self.road_pub = node.create_publisher(PointStamped, self.road_topic, qos)
        self.hub_pub = node.create_publisher(Vector3Stamped, f'{self.ns}/hub_displacement',
                                             qos)
        self.joint_pub = node.create_publisher(JointState, f'{self.ns}/joint_states', qos)
        self.wrenches: List = []
        self.preloads: List = []
        self.wrench_sub = node.create_subscription(
            WrenchStamped, self.wrench_topic, self.wrenches.append, qos)
        self.preload_sub = node.create_subscription(
            WrenchStamped, f'{self.ns}/spindle_preload', self.preloads.append, PRELOAD_QOS)
        fqn = f'{self.ns}/{NODE_NAME}'
        self.fqn = fqn
        self.set_client = node.create_client(SetParameters, f'{fqn}/set_parameters')
        self.get_client = node.create_client(GetParameters, f'{fqn}/get_parameters')
        self.describe_client = node.create_client(DescribeParameters,
                                                  f'{fqn}/describe_parameters')

    def handshake(self, timeout: float = STARTUP_TIMEOUT_S) -> None:
        """Wait until the node's inputs, outputs and parameter services are matched."""
        probe = self.ros.probe
        self.ros.spin_until(
            lambda: (self.road_pub.get_subscription_count() >= 1
                     and self.hub_pub.get_subscription_count() >= 1
                     and self.joint_pub.get_subscription_count() >= 1
                     and probe.count_publishers(self.wrench_topic) >= 1
                     and self.set_client.service_is_ready()
                     and self.get_client.service_is_ready()
                     and self.describe_client.service_is_ready()),
            timeout, f'discovery of {self.fqn}')
        # The subscription count rises when the reader is matched; give the reliable
        # writer-reader pair its first heartbeat before the stream starts.
        self.ros.spin_for(0.2)

    def send_road(self, stamp_ns: int, height: float) -> None:
        """Publish one road_height sample."""
        from tirecav_ros.conversions import road_msg
        self.road_pub.publish(road_msg(stamp_ns, height))

    def stream(self, stamps_ns: Sequence[int], heights: Sequence[float],
               window: int = 400, timeout: float = TIMEOUT_S,
               pauses: Optional[Dict[int, Callable[[], None]]] = None,
               pre_send: Optional[Callable[[int], None]] = None) -> List:
        """
        Send road samples that are all accepted; return the wrenches they produced.

        At most ``window`` samples are in flight (sent but not yet answered), below the
        QoS depth of 1000, so a reliable KEEP_LAST history never overwrites a sample.
        A wait fails only when no answer arrives for ``timeout`` seconds (a loaded machine
        slows the node down; a lost sample stops the answers).

        Parameters
        ----------
        stamps_ns, heights : sequence
            Stamps [ns] and road heights [m].
        window : int
            Largest number of unanswered samples.
        timeout : float
            Longest wait without a new answer [s].
        pauses : dict of int to callable, optional
            ``pauses[i]()`` is called before sample ``i`` is sent, once every earlier
            sample has been answered (e.g. a parameter change at a known sample).
        pre_send : callable, optional
            ``pre_send(i)`` is called just before sample ``i`` is published (e.g. the
            ``road_slope`` message of the same stamp).

        """
        from tirecav_ros.conversions import road_msg
        base = len(self.wrenches)
        pauses = pauses or {}

        def answered() -> int:
            return len(self.wrenches) - base
        for i, (stamp, z) in enumerate(zip(stamps_ns, heights)):
            if i in pauses:
                self._wait_answers(base, i, timeout, f'outputs before sample {i}')
                pauses[i]()
            if i - answered() >= window:
                self._wait_answers(base, i - window // 2, timeout,
                                   f'outputs of {self.road_topic} (sample {i})')
            if pre_send is not None:
                pre_send(i)
            self.road_pub.publish(road_msg(int(stamp), float(z)))
        n = len(stamps_ns)
        self._wait_answers(base, n, timeout, f'all {n} outputs of {self.road_topic}')
        return self.wrenches[base:]

    def _wait_answers(self, base: int, count: int, timeout: float, what: str) -> None:
        """Wait for ``count`` answers after ``base``; fail after ``timeout`` s without one."""
        last, deadline = -1, 0.0
        while len(self.wrenches) - base < count:
            now = time.monotonic()
            if len(self.wrenches) != last:
                last, deadline = len(self.wrenches), now + timeout
            elif now > deadline:
                raise AssertionError(f'no progress for {timeout:g} s waiting for {what} '
                                     f'({last - base} of {count} answered)')
            time.sleep(self.ros.POLL_S)

    def _call(self, client, request, timeout: float = TIMEOUT_S):
        future = client.call_async(request)
        self.ros.spin_until(future.done, timeout, f'service {client.srv_name}')
        return future.result()

    def set_parameters(self, values: Dict[str, object]) -> List:
        """Call ``<node>/set_parameters`` as ``ros2 param set`` does; return the results."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        request = SetParameters.Request()
        request.parameters = [Parameter(k, value=v).to_parameter_msg()
                              for k, v in values.items()]
        return list(self._call(self.set_client, request).results)

    def get_parameters(self, names: Sequence[str]) -> Dict[str, object]:
        """Call ``<node>/get_parameters``; return the values as Python objects."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        request = GetParameters.Request(names=list(names))
        response = self._call(self.get_client, request)
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}

    def describe_parameters(self, names: Sequence[str]) -> List:
        """Call ``<node>/describe_parameters``; return the descriptors."""
        from rcl_interfaces.srv import DescribeParameters
        request = DescribeParameters.Request(names=list(names))
        return list(self._call(self.describe_client, request).descriptors)


class Ros:
    """
    One test's ROS world: a Context in its own domain, a probe node, spinning executors.

    Every node spins in its own executor on its own thread (``executor.spin()``, which
    waits in C and takes several ready callbacks per wait), so the test's main thread
    only publishes and polls; conditions are waited for with :meth:`spin_until`.

    Attributes
    ----------
    domain_id : int
        The test's ROS_DOMAIN_ID.
    context : rclpy.context.Context
        Initialised with ``domain_id``.
    probe : rclpy.node.Node
        The test's own node (publishers of inputs, subscribers of outputs, clients).
    diagnostics : list
        Every ``/diagnostics`` message received.

    """

    POLL_S = 0.0005

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context

        from diagnostic_msgs.msg import DiagnosticArray
        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self._spinning: List = []
        self.probe = rclpy.create_node('probe', context=self.context)
        self.diagnostics: List = []
        self.probe.create_subscription(DiagnosticArray, '/diagnostics',
                                       self.diagnostics.append, 100)
        self.add_node(self.probe)

    def add_node(self, node) -> None:
        """Spin ``node`` in an executor of its own, on a thread of its own."""
        import threading

        from rclpy.executors import SingleThreadedExecutor
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(node)
        thread = threading.Thread(target=self._spin, args=(executor,), daemon=True,
                                  name=f'spin-{node.get_name()}')
        self._spinning.append((node, executor, thread))
        thread.start()

    @staticmethod
    def _spin(executor) -> None:
        from rclpy.executors import ExternalShutdownException
        try:
            executor.spin()
        except ExternalShutdownException:
            pass

    def wheel(self, namespace: str = '') -> Wheel:
        """Return a probe view of the node in ``namespace``."""
        return Wheel(self, namespace)

    def spin_once(self, timeout: float = 0.0) -> None:
        """Let the executor threads run for ``timeout`` [s] (at least one poll period)."""
        time.sleep(max(timeout, self.POLL_S))

    def spin_for(self, duration: float) -> None:
        """Let the executor threads run for ``duration`` [s] of wall time."""
        time.sleep(duration)

    def spin_until(self, predicate: Callable[[], bool], timeout: float = TIMEOUT_S,
                   what: str = 'condition') -> None:
        """Wait until ``predicate()`` holds; fail the test after ``timeout`` [s]."""
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                raise AssertionError(f'timed out after {timeout:g} s waiting for {what}')
            time.sleep(self.POLL_S)

    def close(self) -> None:
        """Stop the executors, destroy the nodes and shut the context down."""
        import rclpy
        for _, executor, _ in self._spinning:
            executor.shutdown(timeout_sec=2.0)
        for _, _, thread in self._spinning:
            thread.join(timeout=5.0)
        for node, _, _ in self._spinning:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def wrench_stamp_ns(data: bytes) -> int:
    """Return the header stamp [ns] of a serialized WrenchStamped (CDR, either order)."""
    import struct
    order = '<' if data[1] in (1, 3, 7, 9, 11) else '>'
    sec, nanosec = struct.unpack_from(order + 'iI', data, 4)
    return sec * 1_000_000_000 + nanosec


class PacedClient:
    """
    A client as a user's pipeline is: it streams at a fixed rate, whatever the answers.

    It publishes ``road_height`` on the monotonic clock from the moment it is told to
    (after the match), never waiting for an answer, and records the stamp of every
    ``spindle_wrench`` it receives (a raw subscription: the client's own cost per message
    stays small, and its history deeper than the stream, so what goes missing is the
    node's). Pacing sleeps to the next sample and publishes what is due, so the client
    does not take a core from the node.

    Parameters
    ----------
    ros : Ros
        The test's ROS world (the probe node publishes and subscribes).
    namespace : str
        Namespace of the node under test.
    qos : QoSProfile, optional
        Of the publisher and the subscription (default: the node's stream QoS); a
        KEEP_LAST subscription gets :data:`ANSWER_DEPTH` at least.
    keep_data : bool
        Keep every wrench's serialized bytes in :attr:`data` too (for its values).

    """

    def __init__(self, ros: 'Ros', namespace: str = '', qos=None,
                 keep_data: bool = False) -> None:
        from geometry_msgs.msg import PointStamped, WrenchStamped
        from rclpy.qos import HistoryPolicy, QoSProfile

        from tirecav_ros.qos import stream_qos
        self.ros = ros
        ns = namespace.rstrip('/')
        self.road_topic = f'{ns}/road_height'
        self.wrench_topic = f'{ns}/spindle_wrench'
        qos = qos or stream_qos(1000)
        if qos.history == HistoryPolicy.KEEP_LAST:
            # the test process takes the answers in Python, beside its feeders: a reader
            # of depth 1000 overwrote answers the node had sent (about 180 of 60000 per
            # wheel, every wheel's count of its own published 60000) when the process
            # stalled for a second; a history deeper than any stream keeps them
            answer_qos = QoSProfile(reliability=qos.reliability, history=qos.history,
                                    depth=max(qos.depth, ANSWER_DEPTH),
                                    durability=qos.durability)
        else:
            answer_qos = qos
        self.received: List[int] = []
        #: Serialized wrenches, in the order received (``keep_data``).
        self.data: List[bytes] = []
        #: Samples a KEEP_ALL writer refused and :meth:`stream` offered again.
        self.refused = 0
        self.pub = ros.probe.create_publisher(PointStamped, self.road_topic, qos)

        def on_wrench(data: bytes) -> None:
            self.received.append(wrench_stamp_ns(data))
            if keep_data:
                self.data.append(data)
        self.sub = ros.probe.create_subscription(WrenchStamped, self.wrench_topic,
                                                 on_wrench, answer_qos, raw=True)

    def wait_matched(self, timeout: float = STARTUP_TIMEOUT_S) -> float:
        """Wait until the node's road subscription and wrench publisher are matched."""
        started = time.monotonic()
        self.ros.spin_until(lambda: (self.pub.get_subscription_count() >= 1
                                     and self.sub.get_publisher_count() >= 1),
                            timeout, f'the match of {self.road_topic}')
        return time.monotonic() - started

    def stream(self, rate_hz: float, stamps_ns: Sequence[int], heights: Sequence[float],
               paced: bool = True, before: Optional[Callable[[int], None]] = None,
               backpressure: bool = False) -> None:
        """
        Publish the samples at ``rate_hz`` from now (``paced=False``: at once).

        ``before(i)``, if given, is called before sample i is published (another input
        of the same pipeline, e.g. joint_states every tenth sample).

        Unpaced (or with ``backpressure``), a sample that a KEEP_ALL writer refuses (its
        reliable reader is full: the node holds the source back) is offered again, as a
        source that takes backpressure does; :attr:`refused` counts the refusals.
        """
        from rclpy._rclpy_pybind11 import RCLError

        from tirecav_ros.conversions import road_msg
        t0 = time.monotonic()
        for i, (stamp, z) in enumerate(zip(stamps_ns, heights)):
            if paced:
                wait = t0 + i / rate_hz - time.monotonic()
                if wait > 0.0005:
                    time.sleep(wait)
            if before is not None:
                before(i)
            msg = road_msg(int(stamp), float(z))
            while True:
                try:
                    self.pub.publish(msg)
                    break
                except RCLError as exc:
                    if (paced and not backpressure) or 'cannot publish data' not in str(exc):
                        raise
                    self.refused += 1
                    time.sleep(0.001)

    def close(self) -> None:
        """
        Destroy the publisher and the subscription (what was received stays).

        A baseline fed after this client in the same process would otherwise share the
        probe's executor with its idle entities: three relay rounds of 10 s in one process
        lost 0, then 27 % and 31 % of their answers (2026-12-18) with the earlier rounds'
        clients left in place.
        """
        self.ros.probe.destroy_publisher(self.pub)
        self.ros.probe.destroy_subscription(self.sub)

    def wait_answers(self, count: int, timeout: float = TIMEOUT_S) -> None:
        """Wait until ``count`` wrenches arrived, or no new one for ``timeout`` [s]."""
        last, deadline = -1, 0.0
        while len(self.received) < count:
            now = time.monotonic()
            if len(self.received) != last:
                last, deadline = len(self.received), now + timeout
            elif now > deadline:
                return
            time.sleep(0.01)
