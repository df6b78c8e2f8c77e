"""Message <-> array conversion: exact stamps, wrench round trips, bad values refused."""

import math

from builtin_interfaces.msg import Time
import numpy as np
import pytest

from tirecav_core.errors import InputError
from tirecav_ros import conversions as cv


@pytest.mark.parametrize('ns', [0, 1, 999_999_999, 1_000_000_000, 1_733_990_400_123_456_789,
                                -1, -1_500_000_000, (2 ** 31 - 1) * 10 ** 9 + 999_999_999],
                         ids=['zero', 'one_ns', 'below_1s', 'one_s', 'epoch_2024', 'minus_1ns',
                              'minus_1.5s', 'int32_max'])
def test_stamp_ns_round_trip_is_exact(ns):
    """Integer nanoseconds -> Time -> nanoseconds is the identity (integer arithmetic)."""
    stamp = cv.ns_to_stamp(ns)
    assert 0 <= stamp.nanosec < 10 ** 9
    assert cv.stamp_to_ns(stamp) == ns


def test_stamp_out_of_int32_range_is_refused():
    """A stamp whose seconds do not fit int32 raises InputError, not an overflow."""
    with pytest.raises(InputError, match='int32'):
        cv.ns_to_stamp(2 ** 31 * 10 ** 9)


def test_seconds_to_ns_is_nearest_nanosecond():
    """
    The nanosecond nearest to the double itself.

    For t = 1733990400.123456789 the double is 1733990400.1234567165374755859375 (exact
    binary value, 2^-22 s resolution at this magnitude), whose nearest ns is ...123456717;
    a naive round(t * 1e9) gives ...123456768, the rounding error of the product.
    """
    t = 1733990400.123456789
    exact_frac = math.fsum([t, -1733990400.0])          # exact by Sterbenz' lemma
    assert cv.seconds_to_ns(t) == 1733990400 * 10 ** 9 + round(exact_frac * 1e9)
    assert cv.seconds_to_ns(t) == 1_733_990_400_123_456_717
    assert cv.seconds_to_ns(0.5) == 500_000_000
    assert cv.seconds_to_ns(-0.25) == -250_000_000
    assert cv.seconds_to_ns(2.9999999999) == 3_000_000_000    # carries into the seconds


def test_seconds_to_ns_refuses_non_finite():
    """Non-finite times (NaN, inf) are InputErrors."""
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(InputError, match='finite'):
            cv.seconds_to_ns(bad)


def test_stamp_to_seconds():
    """Seconds are sec + nanosec / 1e9 as a double (within one ulp of the exact value)."""
    stamp = Time(sec=12, nanosec=250_000_000)
    assert cv.stamp_to_seconds(stamp) == 12.25          # exactly representable
    assert cv.seconds_to_stamp(12.25) == stamp


def test_wrench_round_trip_and_stamp_copied():
    """Array -> WrenchStamped -> array is the identity; the stamp is an equal copy."""
    w = np.array([1.5, -2.0, 3.25e3, -4.0e-3, 5.0, -6.0])
    stamp = Time(sec=7, nanosec=123)
    msg = cv.wrench_to_msg(w, stamp, 'wheel_hub')
    assert msg.header.frame_id == 'wheel_hub'
    assert msg.header.stamp == stamp and msg.header.stamp is not stamp
    np.testing.assert_array_equal(cv.msg_to_wrench(msg), w)   # float64 fields: exact


@pytest.mark.parametrize('bad', [[0, 0, math.nan, 0, 0, 0], [math.inf, 0, 0, 0, 0, 0],
                                 [0, 0, 0], np.zeros((2, 6)), np.zeros((6, 1)), 1.0],
                         ids=['nan', 'inf', 'short', 'two_rows', 'column', 'scalar'])
def test_wrench_to_msg_refuses_bad_wrench(bad):
    """A non-finite or misshapen wrench is an InputError: it is never published."""
    with pytest.raises(InputError, match='wrench'):
        cv.wrench_to_msg(bad, Time(), 'f')


def test_fill_wrench_msg_reuses_and_leaves_refused_message_alone():
    """Filling a reused message overwrites wrench and stamp; a refused wrench changes nothing."""
    msg = cv.wrench_to_msg(np.arange(6.0), Time(sec=1, nanosec=2), 'hub')
    cv.fill_wrench_msg(msg, -np.arange(6.0), Time(sec=3, nanosec=4))
    np.testing.assert_array_equal(cv.msg_to_wrench(msg), -np.arange(6.0))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (3, 4, 'hub')
    with pytest.raises(InputError, match='non-finite'):
        cv.fill_wrench_msg(msg, [0, 0, math.nan, 0, 0, 0], Time(sec=5))
    np.testing.assert_array_equal(cv.msg_to_wrench(msg), -np.arange(6.0))
    assert msg.header.stamp.sec == 3


def test_input_messages():
    """road/hub/joint builders and readers are inverse to each other."""
    stamp_ns, z = cv.road_from_msg(cv.road_msg(1_000_000_123, -0.004))
    assert (stamp_ns, z) == (1_000_000_123, -0.004)
    assert cv.hub_from_msg(cv.hub_msg(5, 0.002)) == 0.002
    js = cv.joint_state_msg(5, {'steer': 0.1, 'wheel_joint': 2.5})
    assert cv.wheel_angle_from_joint_state(js, 'wheel_joint') == 2.5
    assert cv.wheel_angle_from_joint_state(js, 'other') is None
    js.position = [0.1]                      # the wheel joint named but without position
    assert cv.wheel_angle_from_joint_state(js, 'wheel_joint') is None


def test_key_values_text():
    """Diagnostic values as text: booleans as in parameters files, floats to 6 digits."""
    kv = cv.values_of(cv.key_values([('a', True), ('b', 0.1 + 0.2), ('c', 3),
                                     ('d', [0.0, 90.0])]))
    assert kv == {'a': 'true', 'b': '0.3', 'c': '3', 'd': '[0, 90]'}
