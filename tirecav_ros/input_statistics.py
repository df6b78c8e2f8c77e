"""
Counters, step timing and missing-sample accounting of the ``road_height`` stream.

Plain Python, no ROS: the node records every message here under one lock, and the
diagnostics read a snapshot.

Missing samples: PointStamped carries no sequence counter, so a loss is inferred from
the stamps. The input period is estimated from the recent intervals between accepted
samples as the median of the *base cluster*: the intervals no longer than
:attr:`InputStatistics.DROP_FACTOR` times the 10th percentile. A stream that loses
most of its samples still has some consecutive pairs, so the estimate stays the true
period where a plain median would drift to the typical gap. An interval longer than
``DROP_FACTOR`` periods counts ``round(interval / period) - 1`` missing samples,
whatever its length: a gap beyond ``max_gap_s`` resets the simulator *and* counts its
missing samples. Until the window of recent intervals first fills, every interval so
far is judged again with each new estimate (a stream that starts with losses would
otherwise set its first estimate too long), and what that adds is counted.
"""

from __future__ import annotations

from collections import deque
import math
from typing import Deque, Dict, List, Optional, Tuple

import numpy as np

from tirecav_core.status import ALL_STATUSES, REJECTED, Status
from tirecav_ros import conversions


class InputStatistics:
    """
    Counters and step timing of the ``road_height`` stream (plain Python, no ROS).

    Parameters
    ----------
    max_gap_s : float
        Largest interval integrated [s] (longer ones are counted as ``reset_gap``).
    window : int
        Recent intervals the period is estimated from.
    timing_samples : int
        Step times kept for the percentile (the latest ones).

    Attributes
    ----------
    missing_samples : int
        Samples inferred missing from the stamps, since the start.
    missing_events : list of (int, int, int)
        The latest ``(stamp before [ns], stamp after [ns], samples missing)`` (at most
        :attr:`EVENTS_KEPT`), oldest first; :meth:`take_new_events` hands each out once.

    """

    MIN_INTERVALS = 5
    DROP_FACTOR = 1.5
    #: Percentile of the recent intervals that anchors the base cluster: the estimate is
    #: the true period while more than this share of them are single periods.
    BASE_PERCENTILE = 5.0
    EVENTS_KEPT = 20

    def __init__(self, max_gap_s: float, window: int = 201,
                 timing_samples: int = 100_000) -> None:
        self.max_gap_ns = conversions.seconds_to_ns(max_gap_s)
        self.counts: Dict[str, int] = {s.value: 0 for s in ALL_STATUSES}
        self.received = 0
        self.published = 0
        self.publish_failures = 0
        self.publish_retries = 0
        self.missing_samples = 0
        self.missing_events: Deque[Tuple[int, int, int]] = deque(maxlen=self.EVENTS_KEPT)
        self._new_events: List[Tuple[int, int, int]] = []
        self.loss_of_contact_events = 0
        self.last_rejection = ''
        self.last_status = ''
        self._last_ns: Optional[int] = None
        self._intervals: Deque[int] = deque(maxlen=window)
        self._unjudged: List[Tuple[int, int]] = []     # (stamp before, interval) [ns]
        self._warming = True
        self._warm_counted: List[int] = []
        self._period_ns: Optional[int] = None
        self._since_estimate = 0
        self._steps: Deque[int] = deque(maxlen=timing_samples)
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
        return sum(self.counts[s.value] for s in REJECTED)

    @property
    def period_s(self) -> float:
        """Return the estimated input period [s] (nan before enough samples)."""
        return math.nan if self._period_ns is None else self._period_ns / conversions.NS_PER_S

    def record(self, stamp_ns: int, status: str, step_ns: int, message: str = '') -> None:
        """
        Account for one ``road_height`` sample.

        Parameters
        ----------
        stamp_ns : int
            Stamp of the sample [ns].
        status : str
            Status returned by the simulator (a :class:`~tirecav_core.status.Status`).
        step_ns : int
            Time spent in the step [ns].
        message : str
            The simulator's explanation (kept for rejections).

        """
        status = Status(status)
        self.received += 1
        self.counts[status.value] += 1
        if status.rejected:
            self.last_rejection = f'{status}: {message}' if message else status.value
        if status is Status.LOSS_OF_CONTACT and self.last_status != Status.LOSS_OF_CONTACT:
            self.loss_of_contact_events += 1
        self.last_status = status.value
        self._steps.append(step_ns)
        self._step_sum_ns += step_ns
        self._step_count += 1
        self._step_max_ns = max(self._step_max_ns, step_ns)
        if status is Status.REJECTED_STAMP:
            return
        if self._last_ns is not None and stamp_ns > self._last_ns:
            self._interval(self._last_ns, stamp_ns - self._last_ns)
        if self._last_ns is None or stamp_ns > self._last_ns:
            self._last_ns = stamp_ns

    def record_rejected(self, reason: str,
                        status: Status = Status.REJECTED_MALFORMED) -> None:
        """Account for one ``road_height`` message refused before or by the simulator."""
        status = Status(status)
        self.received += 1
        self.counts[status.value] += 1
        self.last_rejection = f'{status}: {reason}'

    def take_new_events(self) -> List[Tuple[int, int, int]]:
        """Return the missing-sample events found since the last call (for the log)."""
        out, self._new_events = self._new_events, []
        return out

    def _interval(self, before_ns: int, dt_ns: int) -> None:
        self._intervals.append(dt_ns)
        self._since_estimate += 1
        n = len(self._intervals)
        if self._warming:
            # Until the window is full the estimate may still fall (a stream that
            # starts with losses); the intervals so far are judged again with each new
            # estimate, and only what that adds is counted.
            self._unjudged.append((before_ns, dt_ns))
            if n >= self.MIN_INTERVALS:
                self._period_ns = self._estimate()
                self._rejudge_warm_up()
            if n == self._intervals.maxlen:
                self._warming = False
                self._unjudged, self._warm_counted = [], []
            return
        if self._since_estimate >= 50:
            self._period_ns = self._estimate()
            self._since_estimate = 0
        self._judge(before_ns, dt_ns)

    def _rejudge_warm_up(self) -> None:
        period = self._period_ns
        for i, (before, dt) in enumerate(self._unjudged):
            counted = self._warm_counted[i] if i < len(self._warm_counted) else 0
            missing = self._missing_in(dt, period)
            if missing > counted:
                self.missing_samples += missing - counted
                event = (before, before + dt, missing - counted)
                self.missing_events.append(event)
                self._new_events.append(event)
            if i < len(self._warm_counted):
                self._warm_counted[i] = max(counted, missing)
            else:
                self._warm_counted.append(missing)

    def _missing_in(self, dt_ns: int, period: int) -> int:
        if period and dt_ns > self.DROP_FACTOR * period:
            return max(0, int(round(dt_ns / period)) - 1)
        return 0

    def _estimate(self) -> int:
        values = np.fromiter(self._intervals, dtype=np.int64)
        low = np.percentile(values, self.BASE_PERCENTILE)
        base = values[values <= self.DROP_FACTOR * low]
        return int(np.median(base))

    def _judge(self, before_ns: int, dt_ns: int) -> None:
        missing = self._missing_in(dt_ns, self._period_ns)
        if missing:
            self.missing_samples += missing
            event = (before_ns, before_ns + dt_ns, missing)
            self.missing_events.append(event)
            self._new_events.append(event)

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
