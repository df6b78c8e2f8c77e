"""
The node's ``/diagnostics`` status: totals since start, trouble since the last status.

:class:`DiagnosticsWindow` turns a snapshot of the node's counters (taken under the
node's lock) into one ``diagnostic_msgs/DiagnosticStatus``; it remembers the previous
snapshot, so the level says whether anything went wrong *since the previous status*
while the values are totals.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticStatus

from tirecav_core.status import ALL_STATUSES, Status
from tirecav_ros import conversions


@dataclass
class Snapshot:
    """The node's counters at one moment (see :meth:`SpindleLoadsNode.snapshot`)."""

    counts: Dict[str, int]
    received: int
    rejected: int
    published: int
    publish_failures: int
    publish_retries: int
    missing: int
    last_missing: str
    last_rejection: str
    loss_of_contact_events: int
    period_s: float
    timing: Dict[str, float]
    side_counts: Dict[str, int]
    controls: Dict[str, Any]
    controls_pending: int
    variants_pending: int
    failures: List[Tuple[Any, str]]
    grid_built: int
    grid_total: int
    grid_substitutions: int
    grid_substitution_max_deg: float
    preload: Sequence[float]
    build_time_s: float
    qos: Dict[str, str] = field(default_factory=dict)
    #: Seconds the node waited for every variant before subscribing
    #: (``variants_before_subscribing``; 0 when they are left to the background).
    variants_wait_s: float = 0.0
    #: Speed of the variant in use and of the last step [m/s], where it came from, and
    #: the steps at another grid speed than asked (while that one was built).
    speed: float = 0.0
    speed_requested: float = 0.0
    speed_source: str = 'rolling.speed'
    speed_substitutions: int = 0
    speed_substitution_max: float = 0.0
    #: The road-slope pairing's counters (:meth:`SlopePairing.counts`; empty without
    #: ``contact.slope_input``).
    slope: Dict[str, Any] = field(default_factory=dict)


class DiagnosticsWindow:
    """Builds each status from a snapshot and the previous one (not thread-safe)."""

    def __init__(self) -> None:
        self._counts: Dict[str, int] = {s.value: 0 for s in ALL_STATUSES}
        self._missing = 0
        self._failures = 0
        self._substitutions = 0
        self._speed_substitutions = 0
        self._publish_failures = 0
        self._slope: Dict[str, Any] = {}

    def status(self, snap: Snapshot, name: str, hardware_id: str) -> DiagnosticStatus:
        """
        Return the status of ``snap``; its level covers what changed since the last call.

        WARN if, since the previous status, any sample was rejected, reset, lost contact
        or went missing, a wrench could not be published, a control variant failed to
        build or a step used a neighbouring wheel angle or grid speed.
        """
        counts = snap.counts
        window = {k: counts[k] - self._counts.get(k, 0) for k in counts}
        trouble = [f'{window[s.value]} {s.value}' for s in ALL_STATUSES
                   if s is not Status.OK and window[s.value]]
        missing = snap.missing - self._missing
        if missing:
            trouble.append(f'{missing} samples missing ({snap.last_missing})')
        failed_publish = snap.publish_failures - self._publish_failures
        if failed_publish:
            trouble.append(f'{failed_publish} wrenches not published')
        if len(snap.failures) > self._failures:
            trouble.append(f'{len(snap.failures) - self._failures} control variants failed '
                           'to build in the background')
        if snap.grid_substitutions > self._substitutions:
            trouble.append(f'{snap.grid_substitutions - self._substitutions} samples at a '
                           f'neighbouring wheel angle (tube grid {snap.grid_built} of '
                           f'{snap.grid_total} built, up to '
                           f'{snap.grid_substitution_max_deg:.1f} deg off)')
        if snap.speed_substitutions > self._speed_substitutions:
            trouble.append(f'{snap.speed_substitutions - self._speed_substitutions} samples '
                           f'at a neighbouring grid speed ({snap.speed:.2f} m/s for '
                           f'{snap.speed_requested:.2f} m/s while it is built, up to '
                           f'{snap.speed_substitution_max * 3.6:.1f} km/h off)')
        for key, what in (('slope_missing', 'road samples stepped without their slope'),
                          ('slope_unmatched', 'road_slope samples that matched no '
                                              'road_height stamp'),
                          ('slope_rejected_malformed', 'road_slope messages malformed')):
            more = snap.slope.get(key, 0) - self._slope.get(key, 0)
            if more:
                last = snap.slope.get('last_slope_missing', '')
                trouble.append(f'{more} {what}' + (f' (last {last})' if key == 'slope_missing'
                                                   else ''))
        self._slope = dict(snap.slope)
        self._speed_substitutions = snap.speed_substitutions
        self._counts = dict(counts)
        self._missing = snap.missing
        self._failures = len(snap.failures)
        self._substitutions = snap.grid_substitutions
        self._publish_failures = snap.publish_failures
        if trouble:
            level, message = DiagnosticStatus.WARN, ', '.join(trouble)
        elif snap.received == 0:
            level, message = DiagnosticStatus.OK, 'waiting for road_height'
        else:
            level, message = DiagnosticStatus.OK, 'ok'
        timing = snap.timing
        items: List[Tuple[str, Any]] = [
            ('inputs_received', snap.received),
            ('inputs_taken', snap.received - snap.rejected),
            ('inputs_rejected', snap.rejected),
            ('outputs_published', snap.published),
            ('outputs_failed', snap.publish_failures),
            ('outputs_held_back', snap.publish_retries),
        ]
        items += [(f'status.{s.value}', counts[s.value]) for s in ALL_STATUSES]
        items += [
            ('last_rejection', snap.last_rejection),
            ('gaps', counts[Status.RESET_GAP.value]),
            ('loss_of_contact_events', snap.loss_of_contact_events),
            ('loss_of_contact_samples', counts[Status.LOSS_OF_CONTACT.value]),
            ('missing_samples', snap.missing),
            ('suspected_drops', snap.missing),
            ('last_missing', snap.last_missing),
            ('input_period_s', snap.period_s),
            ('median_interval_s', snap.period_s),
            ('step_count', timing['count']),
            ('step_us_mean', timing['mean_us']),
            ('step_us_p99', timing['p99_us']),
            ('step_us_max', timing['max_us']),
        ]
        items += list(snap.side_counts.items())
        items += list(snap.slope.items())
        items += [(f'active.{k}', v) for k, v in snap.controls.items()]
        items.append(('controls_pending', snap.controls_pending))
        items.append(('variants_building', snap.variants_pending > 0))
        items.append(('variants_pending', snap.variants_pending))
        items.append(('variants_failed', len(snap.failures)))
        if snap.failures:
            key, reason = snap.failures[-1]
            items.append(('last_variant_failure', f'{key}: {reason}'))
        items.append(('grid_angles_built', f'{snap.grid_built}/{snap.grid_total}'
                      if snap.grid_total else 'n/a'))
        items.append(('grid_substitutions', snap.grid_substitutions))
        items.append(('grid_substitution_max_deg', snap.grid_substitution_max_deg))
        items += [('speed_mps', snap.speed), ('speed_kmh', snap.speed * 3.6),
                  ('speed_requested_mps', snap.speed_requested),
                  ('speed_source', snap.speed_source),
                  ('speed_substitutions', snap.speed_substitutions),
                  ('speed_substitution_max_kmh', snap.speed_substitution_max * 3.6)]
        items += [(f'qos.{k}', v) for k, v in snap.qos.items()]
        items += [(f'preload.{k}', float(v))
                  for k, v in zip(('fx', 'fy', 'fz', 'mx', 'my', 'mz'), snap.preload)]
        items.append(('model_build_s', snap.build_time_s))
        items.append(('variants_wait_s', snap.variants_wait_s))
        return DiagnosticStatus(level=level, name=name, message=message,
                                hardware_id=hardware_id, values=conversions.key_values(items))
