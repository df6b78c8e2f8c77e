"""
The real-time spindle-loads node: road excitation in, spindle wrench out.

The node reads its parameters (one per :data:`tirecav_core.parameters.REGISTRY` entry),
builds one :class:`tirecav_core.simulation.Simulator`, and steps it once per
``road_height`` message. It holds no physics: topics, parameters, statistics and
diagnostics only, each in a module of its own (:mod:`tirecav_ros.qos`,
:mod:`tirecav_ros.node_parameters`, :mod:`tirecav_ros.input_statistics`,
:mod:`tirecav_ros.road_loop`, :mod:`tirecav_ros.node_diagnostics`). Topics (relative, so
a namespace or a remapping moves them):

``road_height`` (geometry_msgs/PointStamped, in)
    Road elevation under the contact patch z_r = ``point.z`` [m]; the stamp is the time.
``hub_displacement`` (geometry_msgs/Vector3Stamped, in)
    Hub vertical displacement z_h = ``vector.z`` [m]; latest value used, 0 until one
    arrives.
``joint_states`` (sensor_msgs/JointState, in)
    Wheel angle phi [rad]: position of the joint named by ``wheel_joint``; 0 until named.
    Its velocity [rad/s] times the effective rolling radius is the forward speed
    (``rolling.speed`` until a message carries one): the variant of the nearest grid
    speed is used (``reduction.speed_step_kmh``), built in the background when the speed
    first comes near it, the nearest built speed meanwhile (counted).
``spindle_wrench`` (geometry_msgs/WrenchStamped, out)
    Exactly one per accepted ``road_height`` message, with its stamp, in order: the
    wrench the tire applies to the hub about the spindle point, as a perturbation about
    the static preload [N, N m].
``spindle_preload`` (geometry_msgs/WrenchStamped, out, transient local)
    The static preload, published once.
``/diagnostics`` (diagnostic_msgs/DiagnosticArray, out)
    Counters, rejections, gaps, missing samples, loss of contact, step-time statistics,
    active controls and the preload, every ``diagnostics_period_s``.

Every control variant the node may switch to that does not turn with the wheel is built
before the ``road_height`` subscription exists, by a separate process
(:class:`tirecav_core.variants.VariantFactory`, ``builder='process'``) into an on-disk
store shared by every node of the same tire; the same process then lowers itself to the
lowest CPU priority and builds the rotating-tube grids and new loss factors, so the
stream never shares the interpreter with an assembly and the node's memory never holds
an eigen-decomposition. The bad-input rules and the threading are in docs/node.md.
"""

from __future__ import annotations

from concurrent.futures import Future
import gc
import math
import os
import sys
import threading
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Vector3Stamped, WrenchStamped
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.exceptions import (InvalidParameterTypeException,
                              InvalidParameterValueException)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from tirecav_core.errors import InputError, ParameterError, TirecavError
from tirecav_core.parameters import ModelConfig, NODE_NAME, REGISTRY, spec
from tirecav_core.status import REJECTED as REJECTED_STATUSES, Status
from tirecav_core.variants import BUILD_SLOTS, default_store_root, VariantFactory, VariantStore
from tirecav_ros import conversions
from tirecav_ros.input_statistics import InputStatistics
from tirecav_ros.node_diagnostics import DiagnosticsWindow, Snapshot
from tirecav_ros.node_parameters import (descriptor_for, kind_text, parameter_table,  # noqa
                                         plain_value, ros_default, RUNTIME_PARAMETERS,
                                         update_parameter_table, value_text)
from tirecav_ros.qos import (DIAGNOSTICS_QOS, OVERRIDES, PRELOAD_QOS, STREAM_QOS,  # noqa
                             stream_qos)
from tirecav_ros.road_loop import ROAD_WAIT_NS, RoadLoop, RoadLoopGroup  # noqa: F401
from tirecav_ros.slope_pairing import SlopePairing

#: Statuses whose sample is not integrated and yields no wrench.
REJECTED = tuple(s.value for s in REJECTED_STATUSES)
#: A ``road_height`` message whose bytes are not a PointStamped.
MALFORMED = Status.REJECTED_MALFORMED.value
#: A sample the simulator could not step (it raised, or gave a non-finite wrench).
MODEL_ERROR = Status.REJECTED_MODEL.value

#: Parameters rclpy declares itself.
_RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')

_LOG_THROTTLE_S = 1.0

#: Wait before a wrench refused by a full KEEP_ALL writer is offered again [s].
PUBLISH_RETRY_S = 0.002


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
        self.stats = InputStatistics(values['max_gap_s'])
        self._diagnostics = DiagnosticsWindow()
        self._hub = 0.0
        self._angle = 0.0
        self._t0_ns: Optional[int] = None
        self.side_counts = {'hub_messages': 0, 'hub_rejected_nonfinite': 0,
                            'joint_messages': 0, 'joint_rejected_nonfinite': 0,
                            'joint_missing': 0, 'joint_velocity_rejected_nonfinite': 0}
        # forward speed from the joint velocity [m/s]; None: rolling.speed
        self._speed: Optional[float] = None

        from tirecav_core.simulation import Simulator
        started = time.perf_counter()
        self.get_logger().info('building the control variants that do not turn with the '
                               'wheel (the road_height subscription follows)')
        # Before the subscription exists nothing streams here: with every variant to be
        # built first, the builder takes one build per core from its start.
        first = bool(values['variants_before_subscribing'])
        store = VariantStore(values['variant_cache_dir'] or default_store_root(),
                             slots=(os.cpu_count() or 1) if first else BUILD_SLOTS)
        # Assembly in a process of its own: a thread here would take the interpreter lock
        # from the road loop for most of a minute, and the decompositions' workspace
        # would stay in this process's heap (docs/node.md).
        self._factory = VariantFactory(config, 'deformed', store=store, builder='process')
        # A real-time stream never waits for a grid eigen-decomposition: while the
        # background fills the rotating-tube grid, a step uses the nearest angle built.
        self._sim = Simulator(config, case='deformed', missing_angle='nearest',
                              factory=self._factory)
        self.build_time_s = time.perf_counter() - started
        self._stop_if_shut_down()
        self._warn_if_the_road_pulls(config)
        #: Seconds spent building every variant before subscribing
        #: (``variants_before_subscribing``); 0 when they are left to the background.
        self.variants_wait_s = 0.0
        if first and self._factory.pending():
            self.variants_wait_s = self._build_before_subscribing(store)
        # Everything else is built by the builder process: the assembly caches go.
        from tirecav_core.model import clear_build_caches
        clear_build_caches()
        gc.collect()
        _return_freed_memory()
        self._preload = np.asarray(self._sim.preload, dtype=float)
        self._background_total = self._factory.pending()
        self._background_logged = -1
        self._requested = dict(self._sim.controls)
        self._controls_pending = 0
        self._last_change: Optional[Future] = None

        qos = stream_qos(values['qos_depth'], values['qos_history'])
        self._keep_all = values['qos_history'] == 'keep_all'
        self._stopping = False
        self._qos_text = {'history': values['qos_history'], 'depth': str(values['qos_depth'])}
        self._wrench_pub = self.create_publisher(
            WrenchStamped, 'spindle_wrench', qos, qos_overriding_options=OVERRIDES())
        self._wrench_cdr = conversions.WrenchSerializer(self._frame_id)
        self._preload_pub = self.create_publisher(WrenchStamped, 'spindle_preload',
                                                  PRELOAD_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics',
                                               DIAGNOSTICS_QOS)
        self.create_subscription(Vector3Stamped, 'hub_displacement', self._on_hub, qos,
                                 qos_overriding_options=OVERRIDES())
        self.create_subscription(JointState, 'joint_states', self._on_joint_states, qos,
                                 qos_overriding_options=OVERRIDES())
        self._publish_preload()
        self.create_timer(values['diagnostics_period_s'], self.publish_diagnostics)
        # The slope stream (contact.slope_input) before the road stream: a road sample is
        # stepped with the slope of its own stamp, both taken on the road loop's thread.
        self._pairing: Optional[SlopePairing] = None
        self._slope_sub = None
        if self._sim.road_slope:
            self._pairing = SlopePairing()
            self._slope_sub = self.create_subscription(
                Vector3Stamped, 'road_slope', self._on_slope_cdr, qos,
                callback_group=RoadLoopGroup(), raw=True, qos_overriding_options=OVERRIDES())
        # Last, once everything it needs is ready: the subscription is matched from here
        # on, and the loop takes from it at once. Raw: the road loop gets CDR bytes.
        self._road_sub = self.create_subscription(
            PointStamped, 'road_height', self._on_road_cdr, qos,
            callback_group=RoadLoopGroup(), raw=True, qos_overriding_options=OVERRIDES())
        self._check_qos_overrides()
        self._qos_text['road_height.reliability'] = \
            self._road_sub.qos_profile.reliability.name.lower()
        self._qos_text['spindle_wrench.reliability'] = \
            self._wrench_pub.qos_profile.reliability.name.lower()
        self._road_loop = RoadLoop(
            self, self._road_sub, self._on_road_cdr, 'tirecav-road',
            companion=self._slope_sub, companion_callback=self._on_slope_cdr,
            after=self._release_paired if self._pairing is not None else None)
        self._road_loop.start()
        pending = self._factory.pending()
        hint = ('; `tirecav variants --controls all --up-to-kmh 0` with this parameters '
                'file fills the store ahead, for every variant from the first sample'
                if pending else '')
        self.get_logger().info(
            f'model ready in {self.build_time_s:.2f} s; controls '
            f'{self._controls_text()}; preload fz {self._preload[2]:.1f} N; '
            f'{pending} variants building in the background (store {store.root}){hint}')

    def _build_before_subscribing(self, store: VariantStore) -> float:
        """
        Build every pending variant before the road subscription exists; return the time.

        Nothing streams to this node yet, so its store was opened with one build slot
        per core instead of the one that keeps a running stream whole
        (``variants.BUILD_SLOTS``); the builder goes back to that before the topics are
        created (``VariantFactory.set_build_slots``). Progress is logged every 5 s; a
        variant that fails is reported by the diagnostics as in the background case.
        """
        started = time.perf_counter()
        total = self._factory.pending()
        self.get_logger().info(
            f'building {total} control variants before subscribing to road_height '
            f'(variants_before_subscribing; store {store.root})')
        try:
            last = started
            while not self._factory.wait_ready(0.2):
                self._stop_if_shut_down()
                if time.perf_counter() - last >= 5.0:
                    last = time.perf_counter()
                    done = total - self._factory.pending()
                    self.get_logger().info(f'variants before subscribing: {done} of {total} '
                                           f'built ({last - started:.0f} s)')
        finally:
            self._factory.set_build_slots(BUILD_SLOTS)
        elapsed = time.perf_counter() - started
        self.get_logger().info(f'variants before subscribing: all {total} built in '
                               f'{elapsed:.1f} s')
        return elapsed

    def _stop_if_shut_down(self) -> None:
        """
        End the start-up when the context was shut down meanwhile (Ctrl-C, SIGTERM).

        rclpy's signal handler shuts the context down; the start-up's waits for the
        builder would otherwise go on, and every call into rcl after them fails.
        """
        if not self.context.ok():
            raise ExternalShutdownException()

    def _warn_if_the_road_pulls(self, config: ModelConfig) -> None:
        """Log a warning when the static contact has a negative pressure (not unilateral)."""
        from tirecav_core.contact import pull_warning
        from tirecav_core.model import _structure
        # the simulator has just built it: the structure cache's entry
        _, contact = _structure(config.tire, config.model, config.contact)
        if contact is None:
            return
        warning = pull_warning(contact.min_pressure, contact.mean_pressure)
        if warning is not None:
            self.get_logger().warning(f'static contact: {warning}')

    # ---------------------------------------------------------------- parameters

    def _check_unknown_overrides(self) -> None:
        """Reject overrides that name no parameter (a typo would be lost silently)."""
        for name in self._parameter_overrides:
            if not (name in REGISTRY or name in _RCLPY_PARAMETERS
                    or name.startswith('qos_overrides.')):
                spec(name)

    def _check_qos_overrides(self) -> None:
        """Reject ``qos_overrides.*`` overrides that name no topic of the node."""
        for name in self._parameter_overrides:
            if name.startswith('qos_overrides.') and not self.has_parameter(name):
                raise ParameterError(name, 'no such QoS override: the node offers '
                                     'qos_overrides.<topic>.<publisher|subscription>.'
                                     '<depth|durability|history|reliability> for '
                                     'road_height, road_slope (contact.slope_input), '
                                     'hub_displacement, joint_states and spindle_wrench '
                                     '(fully qualified topic names)')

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
                    reason = f'expected a {kind_text(s.kind)}, got {given!r}'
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
        road sample. Otherwise the variant is built first, in the background (seconds;
        :meth:`Simulator.request` returns a future) while the stream goes on with the
        old controls, and the change applies from the first sample after it is ready.
        Each change waits for the one before it, so changes always apply in order.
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
            previous = self._last_change
            if (previous is None or previous.done()) and self._sim.is_ready(target,
                                                                            self._angle):
                self._set_controls(changes)
                return
            self._controls_pending += 1
            applied: Future = Future()
            self._last_change = applied
            ready = self._sim.request(target, self._angle)
        self.get_logger().info(f'preparing controls {changes} (applied when ready)')
        waits = [f for f in (previous, ready) if f is not None]
        remaining = [len(waits)]
        guard = threading.Lock()

        def one_done(_: Future) -> None:
            with guard:
                remaining[0] -= 1
                if remaining[0]:
                    return
            self._apply_when_ready(changes, ready, applied)
        for f in waits:
            f.add_done_callback(one_done)

    def _apply_when_ready(self, changes: Dict[str, Any], ready: Future,
                          applied: Future) -> None:
        """Apply ``changes`` once their variant is built (a future's callback thread)."""
        try:
            error = ready.exception()
            with self._lock:
                if error is None:
                    self._set_controls(changes)
                self._controls_pending -= 1
            if error is not None:
                self.get_logger().error(f'controls {changes} not applied: {error}')
        finally:
            applied.set_result(None)

    def _set_controls(self, changes: Dict[str, Any]) -> None:
        """Apply controls now (the caller holds the lock)."""
        try:
            self._sim.set_controls(changes)
        except TirecavError as exc:
            self.get_logger().error(f'controls not applied: {exc}')
            return
        self.get_logger().info(f'controls now {self._controls_text()}')

    @property
    def controls_pending(self) -> int:
        """Return the number of control changes accepted but not applied yet."""
        return self._controls_pending

    def _controls_text(self) -> str:
        return ', '.join(f'{k}={value_text(v)}' for k, v in self.controls.items())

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
        """Stop the road loop and the background builder, then destroy the node."""
        self._stopping = True
        road_loop = getattr(self, '_road_loop', None)
        if road_loop is not None:
            road_loop.stop()
            if self._pairing is not None:
                self._release_paired(final=True)
        factory = getattr(self, '_factory', None)
        if factory is not None:
            factory.close()
        super().destroy_node()

    # ---------------------------------------------------------------- inputs

    def _on_road_cdr(self, data: bytes) -> None:
        """Handle one serialized ``road_height`` message (the road loop's thread)."""
        try:
            sec, nanosec, height = conversions.road_from_cdr(data)
        except InputError as exc:
            with self._lock:
                self.stats.record_rejected(str(exc), Status.REJECTED_MALFORMED)
            self.get_logger().warning(f'road_height message rejected ({MALFORMED}): {exc}',
                                      throttle_duration_sec=_LOG_THROTTLE_S)
            return
        if self._pairing is None:
            self._on_road(sec, nanosec, height)
            return
        with self._lock:
            self._pairing.add_road(sec * conversions.NS_PER_S + nanosec,
                                   (sec, nanosec, height), time.monotonic_ns())

    def _on_slope_cdr(self, data: bytes) -> None:
        """Handle one serialized ``road_slope`` message (the road loop's thread)."""
        try:
            sec, nanosec, slope = conversions.slope_from_cdr(data)
        except InputError as exc:
            with self._lock:
                self._pairing.rejected_malformed += 1
            self.get_logger().warning(f'road_slope message rejected ({MALFORMED}): {exc}',
                                      throttle_duration_sec=_LOG_THROTTLE_S)
            return
        with self._lock:
            self._pairing.add_slope(sec * conversions.NS_PER_S + nanosec, slope)
        if not math.isfinite(slope):
            self.get_logger().warning(f'road_slope {slope!r} at {sec}.{nanosec:09d} s not '
                                      'finite: its road sample takes the held slope',
                                      throttle_duration_sec=_LOG_THROTTLE_S)

    def _release_paired(self, final: bool = False) -> Optional[int]:
        """
        Step the road samples whose slope came (or will not); return the wait [ns].

        ``final`` (the road loop stopped): every sample still waiting goes too.
        """
        pairing = self._pairing
        with self._lock:
            missing = pairing.missing
            now = time.monotonic_ns()
            ready = pairing.flush(now) if final else pairing.release(now)
        for (sec, nanosec, height), slope in ready:
            self._on_road(sec, nanosec, height, slope)
        if pairing.missing != missing:
            throttle = {} if final else {'throttle_duration_sec': _LOG_THROTTLE_S}
            self.get_logger().warning(
                f'road_slope: {pairing.missing - missing} road samples stepped without '
                f'their slope{" at shutdown" if final else ""} (last at '
                f'{pairing.last_missing})', **throttle)
        with self._lock:
            return pairing.wait_ns_left(time.monotonic_ns())

    def _on_road(self, sec: int, nanosec: int, height: float, slope: float = 0.0) -> None:
        """Step the simulator with one road sample; publish its wrench unless rejected."""
        stamp_ns = sec * conversions.NS_PER_S + nanosec
        if self._t0_ns is None:
            self._t0_ns = stamp_ns
        # Time relative to the first sample, from exact integer nanoseconds: an epoch
        # stamp as a double would carry only ~0.2 us resolution.
        t = (stamp_ns - self._t0_ns) / conversions.NS_PER_S
        log = self.get_logger()
        # One lock over the whole sample: the diagnostics (executor thread) see every
        # sample either not yet counted or counted and published.
        with self._lock:
            started = time.perf_counter_ns()
            try:
                result = self._sim.step(t, height, hub=self._hub, wheel_angle=self._angle,
                                        speed=self._speed, slope=slope)
            except Exception as exc:        # a model failure must not stop the stream
                self.stats.record_rejected(f'{type(exc).__name__}: {exc}',
                                           Status.REJECTED_MODEL)
                log.error(f'road_height sample at {stamp_ns} ns not stepped ({MODEL_ERROR}): '
                          f'{exc}', throttle_duration_sec=_LOG_THROTTLE_S)
                return
            step_ns = time.perf_counter_ns() - started
            status, message = result.status, result.message
            data = None
            if status not in REJECTED:
                try:
                    data = self._wrench_cdr.serialize(result.wrench, sec, nanosec)
                except InputError as exc:
                    # counted once, as a sample the model could not answer
                    status, message = Status.REJECTED_MODEL, f'non-finite output: {exc}'
            self.stats.record(stamp_ns, status, step_ns, message)
            for before, after, missing in self.stats.take_new_events():
                log.warning(f'road_height: {missing} samples missing between stamps '
                            f'{before} ns and {after} ns (input period '
                            f'{self.stats.period_s:.6g} s)',
                            throttle_duration_sec=_LOG_THROTTLE_S)
            if data is None:
                log.warning(f'road_height sample at {stamp_ns} ns rejected ({status}): '
                            f'{message}', throttle_duration_sec=_LOG_THROTTLE_S)
                return
            if status != Status.OK:
                log.warning(f'road_height sample at {stamp_ns} ns: {status}: {message}',
                            throttle_duration_sec=_LOG_THROTTLE_S)
        # Outside the lock: a KEEP_ALL writer whose reader is full refuses the sample
        # after its blocking time; the loop then waits and offers it again, holding the
        # road stream back in turn (backpressure up to the source, never a lost wrench).
        retries = 0
        while True:
            try:
                self._wrench_pub.publish(data)
                break
            except Exception as exc:        # rclpy raises RCLError for a full writer
                if self._keep_all and self.context.ok() and not self._stopping:
                    retries += 1
                    time.sleep(PUBLISH_RETRY_S)
                    continue
                with self._lock:
                    self.stats.publish_failures += 1
                log.error(f'wrench of the sample at {stamp_ns} ns not published: {exc!r}',
                          throttle_duration_sec=_LOG_THROTTLE_S)
                return
        with self._lock:
            self.stats.published += 1
            self.stats.publish_retries += retries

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
        rate = conversions.wheel_velocity_from_joint_state(msg, self._wheel_joint)
        if angle is None and rate is None:
            self.side_counts['joint_missing'] += 1
            return
        log = self.get_logger()
        if angle is not None:
            if math.isfinite(angle):
                self._angle = angle
            else:
                self.side_counts['joint_rejected_nonfinite'] += 1
                log.warning(f'{self._wheel_joint} position {angle!r} ignored (not finite); '
                            f'keeping {self._angle:g} rad',
                            throttle_duration_sec=_LOG_THROTTLE_S)
        if rate is not None:
            if math.isfinite(rate):
                self._speed = rate * self._sim.rolling_radius
            else:
                self.side_counts['joint_velocity_rejected_nonfinite'] += 1
                log.warning(f'{self._wheel_joint} velocity {rate!r} ignored (not finite); '
                            f'keeping the speed {self._sim.speed_requested:g} m/s',
                            throttle_duration_sec=_LOG_THROTTLE_S)

    # ---------------------------------------------------------------- outputs

    def _publish_preload(self) -> None:
        stamp = self.get_clock().now().to_msg()
        self._preload_pub.publish(conversions.wrench_to_msg(self._preload, stamp,
                                                            self._frame_id))

    def snapshot(self) -> Snapshot:
        """Return the node's counters at this moment (taken under the node's lock)."""
        st, sim = self.stats, self._sim
        with self._lock:            # the road loop records samples on its own thread
            last = st.missing_events[-1] if st.missing_events else None
            built, total = sim.grid_progress()
            snap = Snapshot(
                counts=dict(st.counts), received=st.received, rejected=st.rejected,
                published=st.published, publish_failures=st.publish_failures,
                publish_retries=st.publish_retries,
                missing=st.missing_samples,
                last_missing=(f'{last[2]} between stamps {last[0]} and {last[1]} ns'
                              if last else ''),
                last_rejection=st.last_rejection,
                loss_of_contact_events=st.loss_of_contact_events, period_s=st.period_s,
                timing=st.step_summary(reset=True), side_counts=dict(self.side_counts),
                controls=self.controls, controls_pending=self._controls_pending,
                variants_pending=self._factory.pending(),
                failures=[(k.name(), m) for k, m in sim.background_errors],
                grid_built=built, grid_total=total,
                grid_substitutions=sim.grid_substitutions,
                grid_substitution_max_deg=sim.grid_substitution_max_deg,
                speed=sim.speed, speed_requested=sim.speed_requested,
                speed_source='joint_states' if self._speed is not None else 'rolling.speed',
                speed_substitutions=sim.speed_substitutions,
                speed_substitution_max=sim.speed_substitution_max,
                preload=self._preload.tolist(), build_time_s=self.build_time_s,
                variants_wait_s=self.variants_wait_s, qos=dict(self._qos_text),
                slope=self._pairing.counts() if self._pairing is not None else {})
        return snap

    def diagnostic_status(self):
        """
        Return the current diagnostic status and start a new timing window.

        Counters are totals since start; the step-time statistics cover the samples
        since the previous status. The level is WARN if anything was rejected, reset,
        lost contact, went missing or failed since the previous status
        (:class:`~tirecav_ros.node_diagnostics.DiagnosticsWindow`).
        """
        return self._diagnostics.status(self.snapshot(), self.get_fully_qualified_name(),
                                        self._frame_id)

    def publish_diagnostics(self) -> None:
        """Publish one ``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics``."""
        self._log_background_progress()
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostic_status()]
        self._diag_pub.publish(msg)

    def _log_background_progress(self) -> None:
        """Log how far the builder process has got, when it moved (diagnostics period)."""
        pending = self._factory.pending()
        self._background_total = max(self._background_total, pending)
        if pending == self._background_logged:
            return
        self._background_logged = pending
        done = self._background_total - pending
        if pending:
            self.get_logger().info(f'background variants: {done} of '
                                   f'{self._background_total} built')
        elif self._background_total:
            self.get_logger().info(f'background variants: all {self._background_total} '
                                   'built')


def _return_freed_memory() -> None:
    """Hand the heap the start-up builds freed back to the system (glibc only)."""
    try:
        import ctypes
        ctypes.CDLL('libc.so.6').malloc_trim(0)
    except (OSError, AttributeError):
        pass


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
