"""
The real-time spindle-loads node: road excitation in, spindle wrench out.

The node reads its parameters (one per :data:`tirecav_core.parameters.REGISTRY` entry),
builds one :class:`tirecav_core.simulation.Simulator`, and steps it once per
``road_height`` message. It holds no physics: topics, parameters, statistics and
diagnostics only. Topics (relative, so a namespace or a remapping moves them):

``road_height`` (geometry_msgs/PointStamped, in)
    Road elevation under the contact patch z_r = ``point.z`` [m]; the stamp is the time.
``hub_displacement`` (geometry_msgs/Vector3Stamped, in)
    Hub vertical displacement z_h = ``vector.z`` [m]; latest value used, 0 until one
    arrives.
``joint_states`` (sensor_msgs/JointState, in)
    Wheel angle phi [rad]: position of the joint named by ``wheel_joint``; 0 until named.
``spindle_wrench`` (geometry_msgs/WrenchStamped, out)
    Exactly one per accepted ``road_height`` message, with its stamp, in order: the
    wrench the tire applies to the hub about the spindle point, as a perturbation about
    the static preload [N, N m].
``spindle_preload`` (geometry_msgs/WrenchStamped, out, transient local)
    The static preload, published once.
``/diagnostics`` (diagnostic_msgs/DiagnosticArray, out)
    Counters, rejections, gaps, loss of contact, suspected drops, step-time statistics,
    active controls and the preload, every ``diagnostics_period_s``.

The ``road_height`` stream does not go through the executor: a thread of the node's own
(:class:`RoadLoop`) waits on that one subscription, takes its messages as CDR bytes and
publishes the wrench as CDR bytes (:mod:`tirecav_ros.conversions`); the executor serves
everything else (parameter services, timers, the side inputs). The bad-input rules and
the threading are in docs/node.md.
"""

from __future__ import annotations

from collections import deque
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
import math
import sys
import threading
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, Vector3Stamped, WrenchStamped
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange,
                                ParameterDescriptor, SetParametersResult)
import rclpy
from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import (InvalidParameterTypeException,
                              InvalidParameterValueException)
from rclpy.executors import ExternalShutdownException
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState

from tirecav_core.errors import InputError, ParameterError, TirecavError
from tirecav_core.parameters import ModelConfig, NODE_NAME, ParameterSpec, REGISTRY, spec
from tirecav_ros import conversions

#: The parameters that may change while the node runs (all others are read-only).
RUNTIME_PARAMETERS = tuple(name for name, s in REGISTRY.items() if s.runtime)

#: Input and output streams: every sample matters, so RELIABLE and a deep KEEP_LAST
#: history (the depth is replaced by the ``qos_depth`` parameter, default 1000: a 1 kHz
#: stream replayed from a bag is not thinned).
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

#: Step statuses of :meth:`tirecav_core.simulation.Simulator.step`.
STATUSES = ('ok', 'rejected_nonfinite', 'rejected_stamp', 'reset_gap', 'loss_of_contact')

#: A ``road_height`` message whose bytes are not a PointStamped (never reaches the
#: simulator).
MALFORMED = 'rejected_malformed'

#: A sample the simulator could not step (it raised, e.g. a control variant that could
#: not be assembled): not integrated, no wrench, the state unchanged, the stream goes on.
MODEL_ERROR = 'rejected_model'

#: Every status a ``road_height`` message is counted under (``status.<status>``).
INPUT_STATUSES = STATUSES + (MALFORMED, MODEL_ERROR)

#: Statuses whose sample is not integrated and yields no wrench.
REJECTED = ('rejected_nonfinite', 'rejected_stamp', MALFORMED, MODEL_ERROR)

#: Parameters rclpy declares itself.
_RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')

_LOG_THROTTLE_S = 1.0

#: Longest blocking wait of the road loop before it checks whether to stop [ns].
ROAD_WAIT_NS = 100_000_000

#: Longest wait for the simulator to assemble the variant of a control change [s]; the
#: change is applied after it regardless (the simulator then assembles it itself).
PREPARE_TIMEOUT_S = 300.0


def stream_qos(depth: int) -> QoSProfile:
    """Return :data:`STREAM_QOS` with history depth ``depth`` [messages]."""
    return QoSProfile(reliability=STREAM_QOS.reliability, history=STREAM_QOS.history,
                      depth=int(depth), durability=STREAM_QOS.durability)


def descriptor_for(s: ParameterSpec) -> ParameterDescriptor:
    """
    Return the ParameterDescriptor of one registry entry.

    The description carries the unit in brackets and the accepted range; numbers get a
    ``floating_point_range`` or ``integer_range`` (inclusive, as ROS defines it: an
    exclusive bound is enforced by the node's on-set callback); everything but the
    run-time parameters is read-only.
    """
    unit = '' if s.unit == '-' else f' [{s.unit}]'
    d = ParameterDescriptor(
        name=s.name,
        description=f'{s.description}{unit}',
        additional_constraints=f'accepted: {s.range_text()}',
        read_only=not s.runtime)
    if s.kind in ('float', 'float_list') and (math.isfinite(s.low) or math.isfinite(s.high)):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(s.low), to_value=float(s.high), step=0.0)]
    elif s.kind == 'int':
        d.integer_range = [IntegerRange(from_value=int(s.low), to_value=int(s.high), step=1)]
    return d


def ros_default(s: ParameterSpec) -> Any:
    """Return the registry default in the type rclpy declares it with."""
    if s.kind == 'float_list':
        return [float(v) for v in s.default]
    if s.kind == 'float':
        return float(s.default)
    return s.default


def plain_value(value: Any) -> Any:
    """Return an rclpy parameter value as plain Python (arrays become lists)."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    try:
        return list(value)
    except TypeError:
        return value


def parameter_table() -> str:
    """
    Return the Markdown table of every node parameter, generated from the registry.

    Columns: name, type, default, unit, accepted range, whether it may change at run
    time, description. docs/node.md embeds this table (a test keeps them equal).
    """
    rows = ['| parameter | type | default | unit | accepted | run time | description |',
            '|---|---|---|---|---|---|---|']
    for name, s in REGISTRY.items():
        default = s.default
        if s.kind == 'float_list':
            default = '[' + ', '.join(f'{v:g}' for v in default) + ']'
        else:
            default = _text(default)
        accepted = s.range_text()
        if s.unit != '-' and accepted.endswith(' ' + s.unit):
            accepted = accepted[:-len(s.unit) - 1]
        cells = [f'`{name}`', s.kind, default, s.unit, accepted,
                 'yes' if s.runtime else 'no', s.description]
        rows.append('| ' + ' | '.join(c.replace('|', '\\|') for c in cells) + ' |')
    return '\n'.join(rows) + '\n'


def update_parameter_table(path: str) -> bool:
    """
    Replace the generated parameter table of a Markdown file (docs/node.md).

    The table sits between ``<!-- parameters:begin ... -->`` and
    ``<!-- parameters:end -->``; returns whether the file changed.
    """
    with open(path, encoding='utf-8') as f:
        text = f.read()
    try:
        begin = text.index('-->', text.index('<!-- parameters:begin')) + 4
        end = text.index('<!-- parameters:end -->')
    except ValueError:
        raise InputError(f'{path}: no <!-- parameters:begin/end --> markers') from None
    new = text[:begin] + parameter_table() + text[end:]
    if new != text:
        with open(path, 'w', encoding='utf-8') as f:
            f.write(new)
    return new != text


class InputStatistics:
    """
    Counters and step timing of the ``road_height`` stream (plain Python, no ROS).

    Suspected drops: PointStamped has no sequence counter, so a drop is inferred from
    the stamps. Each interval between consecutive received samples (rejected stamps
    excluded) is compared with the median of the last ``window`` intervals; an interval
    longer than 1.5 median and no longer than ``max_gap_s`` counts
    ``round(interval / median) - 1`` suspected drops. Longer intervals are gaps (the
    simulator resets) and are counted as such.

    Parameters
    ----------
    max_gap_s : float
        Largest interval integrated [s].
    window : int
        Intervals in the running median.
    timing_samples : int
        Step times kept for the percentile (the latest ones).

    """

    MIN_INTERVALS = 5
    DROP_FACTOR = 1.5

    def __init__(self, max_gap_s: float, window: int = 201,
                 timing_samples: int = 100_000) -> None:
        self.max_gap_ns = conversions.seconds_to_ns(max_gap_s)
        self.counts: Dict[str, int] = dict.fromkeys(INPUT_STATUSES, 0)
        self.received = 0
        self.published = 0
        self.suspected_drops = 0
        self.loss_of_contact_events = 0
        self.last_rejection = ''
        self.last_status = ''
        self._last_ns: Optional[int] = None
        self._intervals: deque = deque(maxlen=window)
        self._median_ns: Optional[int] = None
        self._since_median = 0
        self._steps: deque = deque(maxlen=timing_samples)
        self._step_sum_ns = 0
        self._step_count = 0
        self._step_max_ns = 0

    @property
    def taken(self) -> int:
        """Return the number of samples integrated (statuses other than rejected)."""
        return self.received - self.rejected

    @property
    def rejected(self) -> int:
        """Return the number of samples not integrated (they yield no wrench)."""
        return sum(self.counts[s] for s in REJECTED)

    @property
    def median_interval_s(self) -> float:
        """Return the running median input interval [s] (nan before enough samples)."""
        return math.nan if self._median_ns is None else self._median_ns / conversions.NS_PER_S

    def record(self, stamp_ns: int, status: str, step_ns: int, message: str = '') -> None:
        """
        Account for one ``road_height`` sample.

        Parameters
        ----------
        stamp_ns : int
            Stamp of the sample [ns].
        status : str
            Status returned by the simulator (one of :data:`STATUSES`).
        step_ns : int
            Time spent in the step [ns].
        message : str
            The simulator's explanation (kept for rejections).

        """
        self.received += 1
        self.counts[status] = self.counts.get(status, 0) + 1
        if status in REJECTED:
            self.last_rejection = f'{status}: {message}' if message else status
        if status == 'loss_of_contact' and self.last_status != 'loss_of_contact':
            self.loss_of_contact_events += 1
        self.last_status = status
        self._steps.append(step_ns)
        self._step_sum_ns += step_ns
        self._step_count += 1
        self._step_max_ns = max(self._step_max_ns, step_ns)
        if status == 'rejected_stamp':
            return
        if self._last_ns is not None:
            self._interval(stamp_ns - self._last_ns)
        self._last_ns = stamp_ns

    def record_malformed(self, reason: str, status: str = MALFORMED) -> None:
        """Account for one ``road_height`` message refused before or by the simulator."""
        self.received += 1
        self.counts[status] += 1
        self.last_rejection = f'{status}: {reason}'

    def _interval(self, dt_ns: int) -> None:
        if dt_ns <= 0:
            return
        median = self._median_ns
        if (median is not None and self.DROP_FACTOR * median < dt_ns <= self.max_gap_ns):
            self.suspected_drops += max(0, round(dt_ns / median) - 1)
        self._intervals.append(dt_ns)
        self._since_median += 1
        n = len(self._intervals)
        if n >= self.MIN_INTERVALS and (median is None or n < 50 or self._since_median >= 50):
            self._median_ns = sorted(self._intervals)[n // 2]
            self._since_median = 0

    def step_summary(self, reset: bool = True) -> Dict[str, float]:
        """
        Return step-time statistics since the last reset [us].

        Returns
        -------
        dict
            ``count``, ``mean_us``, ``p99_us``, ``max_us`` (nan when no step was made).

        """
        n = self._step_count
        if n == 0:
            out = {'count': 0, 'mean_us': math.nan, 'p99_us': math.nan, 'max_us': math.nan}
        else:
            out = {'count': n, 'mean_us': self._step_sum_ns / n / 1e3,
                   'p99_us': float(np.percentile(np.fromiter(self._steps, float), 99)) / 1e3,
                   'max_us': self._step_max_ns / 1e3}
        if reset:
            self._steps.clear()
            self._step_sum_ns = 0
            self._step_count = 0
            self._step_max_ns = 0
        return out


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

    """

    def __init__(self, node: Node, subscription: Subscription, callback: Any,
                 name: str) -> None:
        self._sub = subscription
        self._callback = callback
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
        sub, callback = self._sub, self._callback
        events = list(sub.event_handlers)
        try:
            with ExitStack() as held:
                for entity in (sub.handle, self._wake.handle, self._context.handle, *events):
                    held.enter_context(entity)
                wait_set = _rclpy.WaitSet(1, 1, 0, 0, 0, len(events), self._context.handle)
                while not self._stop:
                    wait_set.clear_entities()
                    wait_set.add_subscription(sub.handle)
                    wait_set.add_guard_condition(self._wake.handle)
                    for event in events:
                        event.add_to_wait_set(wait_set)
                    wait_set.wait(ROAD_WAIT_NS)
                    for event in events:
                        if event.is_ready(wait_set):
                            self._handle_event(event)
                    while not self._stop:
                        taken = sub.handle.take_message(sub.msg_type, sub.raw)
                        if taken is None:
                            break
                        try:
                            callback(taken[0])
                        except Exception as exc:
                            self._logger.error(f'{sub.topic_name}: message not handled: '
                                               f'{exc!r}', throttle_duration_sec=1.0)
        except Exception as exc:
            if not self._stop and self._context.ok():
                self._logger.error(f'{sub.topic_name}: stopped taking messages: {exc!r}')

    def _handle_event(self, event: Any) -> None:
        try:
            taken = event.take_data()
            if taken:
                event.callback(taken)
        except Exception as exc:
            self._logger.error(f'{self._sub.topic_name}: QoS event not handled: {exc!r}',
                               throttle_duration_sec=1.0)


class SpindleLoadsNode(Node):
    """
    ROS 2 node ``spindle_loads``: one simulator stepped per ``road_height`` message.

    Parameters
    ----------
    node_name : str
        Node name (default ``spindle_loads``, the section name of the parameters file).
    **kwargs
        Passed to :class:`rclpy.node.Node` (``namespace``, ``context``,
        ``parameter_overrides``, ``cli_args``, ...).

    Raises
    ------
    ParameterError
        If a parameter is unknown, of the wrong type or out of range, or the parameters
        do not form a valid model (e.g. rim radius not below outer radius).

    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._lock = threading.Lock()
        self._sim = None
        try:
            self._setup()
        except BaseException:
            self.destroy_node()
            raise

    def _setup(self) -> None:
        """Declare parameters, build the simulator, create the topics."""
        self._check_unknown_overrides()
        self.add_on_set_parameters_callback(self._validate_parameters)
        values = self._declare_registry()
        self.add_post_set_parameters_callback(self._apply_parameters)
        config = ModelConfig.from_params(values)
        self._config = config
        self._frame_id: str = values['frame_id']
        self._wheel_joint: str = values['wheel_joint']
        depth = values['qos_depth']
        self.stats = InputStatistics(values['max_gap_s'])
        self._window_counts = dict(self.stats.counts)
        self._window_drops = 0
        self._window_substitutions = 0
        self._window_failures = 0
        self._hub = 0.0
        self._angle = 0.0
        self._t0_ns: Optional[int] = None
        self.side_counts = {'hub_messages': 0, 'hub_rejected_nonfinite': 0,
                            'joint_messages': 0, 'joint_rejected_nonfinite': 0,
                            'joint_missing': 0}

        from tirecav_core.simulation import Simulator
        started = time.perf_counter()
        # A real-time stream never waits for a grid eigen-decomposition: while the
        # background fills the rotating-tube grid, a step uses the nearest angle built.
        self._sim = Simulator(config, case='deformed', missing_angle='nearest')
        self.build_time_s = time.perf_counter() - started
        self._preload = np.asarray(self._sim.preload, dtype=float)
        self._requested = dict(self._sim.controls)
        self._controls_pending = 0
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix='tirecav-controls')

        self._wrench_pub = self.create_publisher(WrenchStamped, 'spindle_wrench',
                                                 stream_qos(depth))
        self._wrench_cdr = conversions.WrenchSerializer(self._frame_id)
        self._preload_pub = self.create_publisher(WrenchStamped, 'spindle_preload',
                                                  PRELOAD_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics',
                                               DIAGNOSTICS_QOS)
        # Raw: the road loop gets CDR bytes, parsed and answered with struct.
        self._road_sub = self.create_subscription(
            PointStamped, 'road_height', self._on_road_cdr, stream_qos(depth),
            callback_group=RoadLoopGroup(), raw=True)
        self._road_loop = RoadLoop(self, self._road_sub, self._on_road_cdr, 'tirecav-road')
        self.create_subscription(Vector3Stamped, 'hub_displacement', self._on_hub,
                                 stream_qos(depth))
        self.create_subscription(JointState, 'joint_states', self._on_joint_states,
                                 stream_qos(depth))
        self._publish_preload()
        self.create_timer(values['diagnostics_period_s'], self.publish_diagnostics)
        self._road_loop.start()
        self.get_logger().info(
            f'model ready in {self.build_time_s:.2f} s; controls '
            f'{self._controls_text()}; preload fz {self._preload[2]:.1f} N')

    # ---------------------------------------------------------------- parameters

    def _check_unknown_overrides(self) -> None:
        """Reject overrides that name no parameter (a typo would be lost silently)."""
        for name in self._parameter_overrides:
            if not (name in REGISTRY or name in _RCLPY_PARAMETERS
                    or name.startswith('qos_overrides.')):
                spec(name)

    def _declare_registry(self) -> Dict[str, Any]:
        """Declare every registry parameter; return the validated values."""
        values = {}
        for name, s in REGISTRY.items():
            try:
                p = self.declare_parameter(name, ros_default(s), descriptor_for(s))
            except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
                reason = str(exc).split('Reason: ', 1)[-1]
                if isinstance(exc, InvalidParameterTypeException) or \
                        reason.startswith('Wrong parameter type'):
                    given = plain_value(self._parameter_overrides[name].value)
                    reason = f'expected a {_kind_text(s.kind)}, got {given!r}'
                raise ParameterError(name, reason) from None
            values[name] = s.validate(plain_value(p.value))
        return values

    def _validate_parameters(self, params: List[Parameter]) -> SetParametersResult:
        """On-set callback: check each value against the registry; say why if not."""
        for p in params:
            s = REGISTRY.get(p.name)
            if s is None:
                continue
            try:
                s.validate(plain_value(p.value))
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: List[Parameter]) -> None:
        """
        Post-set callback: hand accepted run-time changes to the simulator.

        A change whose simulator variant is built already applies at once, from the next
        road sample. Otherwise the variant is assembled first (seconds; the simulator's
        background builder, a new loss factor queued to it): a worker thread waits for
        it while the stream goes on with the old controls, and the change applies from
        the first sample after it is ready. Later changes queue behind it, so changes
        always apply in order.
        """
        if self._sim is None:
            return
        changes = {p.name: REGISTRY[p.name].validate(plain_value(p.value))
                   for p in params if p.name in RUNTIME_PARAMETERS}
        if not changes:
            return
        with self._lock:
            self._requested.update(changes)
            target = dict(self._requested)
            if self._controls_pending == 0 and self._variant_ready(target):
                self._set_controls(changes)
                return
            self._controls_pending += 1
        self.get_logger().info(f'preparing controls {changes} (applied when ready)')
        self._worker.submit(self._apply_later, changes, target)

    def _variant_ready(self, controls: Dict[str, Any]) -> bool:
        """Return whether switching to ``controls`` needs no assembly."""
        return self._sim.is_ready(controls, self._angle)

    def _set_controls(self, changes: Dict[str, Any]) -> None:
        """Apply controls now (the caller holds the lock)."""
        try:
            self._sim.set_controls(changes)
        except TirecavError as exc:
            self.get_logger().error(f'controls not applied: {exc}')
            return
        self.get_logger().info(f'controls now {self._controls_text()}')

    def _apply_later(self, changes: Dict[str, Any], target: Dict[str, Any]) -> None:
        """Worker thread: wait until the variant of ``target`` is built, then apply."""
        try:
            if target['controls.acoustic_damping.enabled']:
                self._sim.prepare_loss_factor(target['controls.acoustic_damping.loss_factor'])
            deadline = time.monotonic() + PREPARE_TIMEOUT_S
            while not self._variant_ready(target) and time.monotonic() < deadline:
                time.sleep(0.02)
            with self._lock:
                self._set_controls(changes)
        except TirecavError as exc:
            self.get_logger().error(f'controls not applied: {exc}')
        finally:
            with self._lock:
                self._controls_pending -= 1

    @property
    def controls_pending(self) -> int:
        """Return the number of control changes accepted but not applied yet."""
        return self._controls_pending

    def _controls_text(self) -> str:
        return ', '.join(f'{k}={_text(v)}' for k, v in self.controls.items())

    @property
    def controls(self) -> Dict[str, Any]:
        """Return the active run-time controls of the simulator."""
        return dict(self._sim.controls)

    @property
    def preload(self) -> np.ndarray:
        """Return the static preload ``(6,)`` [N, N m]."""
        return self._preload.copy()

    @property
    def config(self) -> ModelConfig:
        """Return the configuration the simulator was built from."""
        return self._config

    def destroy_node(self) -> None:
        """Stop the road loop and the control worker, then destroy the node."""
        road_loop = getattr(self, '_road_loop', None)
        if road_loop is not None:
            road_loop.stop()
        worker = getattr(self, '_worker', None)
        if worker is not None:
            worker.shutdown(wait=False, cancel_futures=True)
        super().destroy_node()

    # ---------------------------------------------------------------- inputs

    def _on_road_cdr(self, data: bytes) -> None:
        """Handle one serialized ``road_height`` message (the road loop's thread)."""
        try:
            sec, nanosec, height = conversions.road_from_cdr(data)
        except InputError as exc:
            with self._lock:
                self.stats.record_malformed(str(exc))
            self.get_logger().warning(f'road_height message rejected ({MALFORMED}): {exc}',
                                      throttle_duration_sec=_LOG_THROTTLE_S)
            return
        self._on_road(sec, nanosec, height)

    def _on_road(self, sec: int, nanosec: int, height: float) -> None:
        """Step the simulator with one road sample; publish its wrench unless rejected."""
        stamp_ns = sec * conversions.NS_PER_S + nanosec
        if self._t0_ns is None:
            self._t0_ns = stamp_ns
        # Time relative to the first sample, from exact integer nanoseconds: an epoch
        # stamp as a double would carry only ~0.2 us resolution.
        t = (stamp_ns - self._t0_ns) / conversions.NS_PER_S
        # One lock over the whole sample: the diagnostics (executor thread) see every
        # sample either not yet counted or counted and published.
        with self._lock:
            started = time.perf_counter_ns()
            try:
                result = self._sim.step(t, height, hub=self._hub, wheel_angle=self._angle)
            except Exception as exc:        # a model failure must not stop the stream
                self.stats.record_malformed(f'{type(exc).__name__}: {exc}', MODEL_ERROR)
                self.get_logger().error(
                    f'road_height sample at {stamp_ns} ns not stepped ({MODEL_ERROR}): '
                    f'{exc}', throttle_duration_sec=_LOG_THROTTLE_S)
                return
            step_ns = time.perf_counter_ns() - started
            status = result.status
            self.stats.record(stamp_ns, status, step_ns, result.message)
            if status in REJECTED:
                self.get_logger().warning(
                    f'road_height sample at {stamp_ns} ns rejected ({status}): '
                    f'{result.message}', throttle_duration_sec=_LOG_THROTTLE_S)
                return
            if status != 'ok':
                self.get_logger().warning(
                    f'road_height sample at {stamp_ns} ns: {status}: {result.message}',
                    throttle_duration_sec=_LOG_THROTTLE_S)
            try:
                data = self._wrench_cdr.serialize(result.wrench, sec, nanosec)
            except InputError as exc:
                self.stats.counts['rejected_nonfinite'] += 1
                self.stats.last_rejection = f'non-finite output: {exc}'
                self.get_logger().error(f'wrench not published: {exc}',
                                        throttle_duration_sec=_LOG_THROTTLE_S)
                return
            self._wrench_pub.publish(data)
            self.stats.published += 1

    def _on_hub(self, msg: Vector3Stamped) -> None:
        z = conversions.hub_from_msg(msg)
        self.side_counts['hub_messages'] += 1
        if not math.isfinite(z):
            self.side_counts['hub_rejected_nonfinite'] += 1
            self.get_logger().warning(f'hub_displacement {z!r} ignored (not finite); '
                                      f'keeping {self._hub:g} m',
                                      throttle_duration_sec=_LOG_THROTTLE_S)
            return
        self._hub = z

    def _on_joint_states(self, msg: JointState) -> None:
        self.side_counts['joint_messages'] += 1
        angle = conversions.wheel_angle_from_joint_state(msg, self._wheel_joint)
        if angle is None:
            self.side_counts['joint_missing'] += 1
            return
        if not math.isfinite(angle):
            self.side_counts['joint_rejected_nonfinite'] += 1
            self.get_logger().warning(f'{self._wheel_joint} position {angle!r} ignored '
                                      f'(not finite); keeping {self._angle:g} rad',
                                      throttle_duration_sec=_LOG_THROTTLE_S)
            return
        self._angle = angle

    # ---------------------------------------------------------------- outputs

    def _publish_preload(self) -> None:
        stamp = self.get_clock().now().to_msg()
        self._preload_pub.publish(conversions.wrench_to_msg(self._preload, stamp,
                                                            self._frame_id))

    def diagnostic_status(self) -> DiagnosticStatus:
        """
        Return the current diagnostic status and start a new timing window.

        Counters are totals since start; the step-time statistics cover the samples
        since the previous status. The level is WARN if anything was rejected, reset,
        lost contact or was suspected dropped since the previous status.
        """
        st = self.stats
        with self._lock:            # the road loop records samples on its own thread
            timing = st.step_summary(reset=True)
            counts = dict(st.counts)
            received, rejected, published = st.received, st.rejected, st.published
            suspected = st.suspected_drops
            last_rejection, loc_events = st.last_rejection, st.loss_of_contact_events
        window = {k: counts[k] - self._window_counts.get(k, 0) for k in counts}
        drops = suspected - self._window_drops
        self._window_counts = counts
        self._window_drops = suspected
        substitutions = self._sim.grid_substitutions
        built, total = self._sim.grid_progress()
        trouble = [f'{window[k]} {k}' for k in INPUT_STATUSES if k != 'ok' and window[k]]
        if drops:
            trouble.append(f'{drops} suspected drops')
        if len(self._sim.background_errors) > self._window_failures:
            trouble.append(f'{len(self._sim.background_errors) - self._window_failures} '
                           'control variants failed to build in the background')
            self._window_failures = len(self._sim.background_errors)
        if substitutions > self._window_substitutions:
            trouble.append(f'{substitutions - self._window_substitutions} samples at a '
                           f'neighbouring wheel angle (tube grid {built} of {total} built, '
                           f'up to {self._sim.grid_substitution_max_deg:.1f} deg off)')
        self._window_substitutions = substitutions
        if trouble:
            level, message = DiagnosticStatus.WARN, ', '.join(trouble)
        elif received == 0:
            level, message = DiagnosticStatus.OK, 'waiting for road_height'
        else:
            level, message = DiagnosticStatus.OK, 'ok'
        items = [
            ('inputs_received', received),
            ('inputs_taken', received - rejected),
            ('inputs_rejected', rejected),
            ('outputs_published', published),
        ]
        items += [(f'status.{k}', counts[k]) for k in INPUT_STATUSES]
        items += [
            ('last_rejection', last_rejection),
            ('gaps', counts['reset_gap']),
            ('loss_of_contact_events', loc_events),
            ('loss_of_contact_samples', counts['loss_of_contact']),
            ('suspected_drops', suspected),
            ('median_interval_s', st.median_interval_s),
            ('step_count', timing['count']),
            ('step_us_mean', timing['mean_us']),
            ('step_us_p99', timing['p99_us']),
            ('step_us_max', timing['max_us']),
        ]
        items += list(self.side_counts.items())
        items += [(f'active.{k}', v) for k, v in self.controls.items()]
        items.append(('controls_pending', self._controls_pending))
        items.append(('variants_building', not self._sim.wait_ready(0.0)))
        failures = list(self._sim.background_errors)
        items.append(('variants_failed', len(failures)))
        if failures:
            items.append(('last_variant_failure', f'{failures[-1][0]}: {failures[-1][1]}'))
        items.append(('grid_angles_built', f'{built}/{total}' if total else 'n/a'))
        items.append(('grid_substitutions', substitutions))
        items.append(('grid_substitution_max_deg', self._sim.grid_substitution_max_deg))
        items += [(f'preload.{k}', float(v))
                  for k, v in zip(('fx', 'fy', 'fz', 'mx', 'my', 'mz'), self._preload)]
        items.append(('model_build_s', self.build_time_s))
        return DiagnosticStatus(level=level, name=f'{self.get_fully_qualified_name()}',
                                message=message, hardware_id=self._frame_id,
                                values=conversions.key_values(items))

    def publish_diagnostics(self) -> None:
        """Publish one ``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics``."""
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostic_status()]
        self._diag_pub.publish(msg)


def _kind_text(kind: str) -> str:
    return {'float': 'floating-point number (write 1.0, not 1)', 'int': 'whole number',
            'bool': 'true or false', 'str': 'text',
            'float_list': 'list of floating-point numbers'}[kind]


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return f'{value:g}' if isinstance(value, float) else str(value)


def main(args: Optional[List[str]] = None) -> int:
    """
    Run the node until shutdown (console script ``spindle_loads_node``).

    Returns
    -------
    int
        0 after a normal shutdown, 2 when the parameters are invalid (one line on
        standard error names the parameter).

    """
    rclpy.init(args=args)
    node = None
    status = 0
    try:
        node = SpindleLoadsNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except TirecavError as exc:
        print(f'spindle_loads_node: error: {exc}', file=sys.stderr)
        status = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
