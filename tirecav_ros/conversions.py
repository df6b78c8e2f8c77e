"""
Message <-> array conversion: the one place where ROS messages and numbers meet.

Stamps are carried as integer nanoseconds wherever they are compared or copied, so a
``builtin_interfaces/Time`` survives the round trip exactly; float seconds are derived
from them only where the physics needs a time [s]. Wrenches are ``(6,)`` arrays ordered
``(fx, fy, fz, mx, my, mz)`` [N, N m] in the wheel frame (docs/architecture.md).

The road stream's byte-level codec (:func:`road_from_cdr`, :class:`WrenchSerializer`),
which the node uses instead of rclpy's per-message conversion, lives with the bags' bulk
codecs in :mod:`tirecav_ros.cdr`, the package's one CDR vocabulary, and is re-exported
here (test/ros/test_cdr.py proves it equal to ``rclpy.serialization``).
"""

from __future__ import annotations

import math
from typing import Iterable, Mapping, Optional, Sequence, Tuple

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import KeyValue
from geometry_msgs.msg import PointStamped, Vector3Stamped, WrenchStamped
import numpy as np
from numpy.typing import NDArray
from sensor_msgs.msg import JointState

from tirecav_core.errors import InputError
from tirecav_ros.cdr import (CDR_ENCAPSULATIONS, CDR_LE_HEADER, NS_PER_S,  # noqa: F401
                             road_cdr, road_from_cdr, seconds_to_ns, slope_from_cdr,
                             WrenchSerializer)

_SEC_MIN = -(2 ** 31)
_SEC_MAX = 2 ** 31 - 1


def stamp_to_ns(stamp: Time) -> int:
    """
    Return a ``builtin_interfaces/Time`` as integer nanoseconds (exact).

    Parameters
    ----------
    stamp : builtin_interfaces.msg.Time
        ``sec`` [s] and ``nanosec`` [ns], 0 <= nanosec < 1e9.

    Returns
    -------
    int
        ``sec * 1e9 + nanosec`` [ns].

    """
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """
    Return integer nanoseconds as a ``builtin_interfaces/Time`` (exact).

    Parameters
    ----------
    ns : int
        Time [ns]; negative values give a negative ``sec`` and ``0 <= nanosec < 1e9``.

    Raises
    ------
    InputError
        If the seconds do not fit the message's int32 ``sec`` field.

    """
    sec, nanosec = divmod(int(ns), NS_PER_S)
    if not _SEC_MIN <= sec <= _SEC_MAX:
        raise InputError(f'stamp: {ns} ns is outside the int32 seconds of '
                         'builtin_interfaces/Time')
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_seconds(stamp: Time) -> float:
    """Return a ``builtin_interfaces/Time`` as float seconds [s] (rounded to a double)."""
    return stamp_to_ns(stamp) / NS_PER_S


def seconds_to_stamp(t: float) -> Time:
    """Return float seconds [s] as the nearest ``builtin_interfaces/Time``."""
    return ns_to_stamp(seconds_to_ns(t))


def copy_stamp(stamp: Time) -> Time:
    """Return an independent copy of a stamp (same ``sec`` and ``nanosec``)."""
    return Time(sec=stamp.sec, nanosec=stamp.nanosec)


def wrench_to_msg(wrench: NDArray, stamp: Time, frame_id: str) -> WrenchStamped:
    """
    Build a ``geometry_msgs/WrenchStamped`` from a ``(6,)`` wrench.

    Parameters
    ----------
    wrench : array_like, shape (6,)
        ``(fx, fy, fz)`` [N] and ``(mx, my, mz)`` [N m], all finite.
    stamp : builtin_interfaces.msg.Time
        Header stamp, copied exactly.
    frame_id : str
        Header frame.

    Raises
    ------
    InputError
        If the wrench has the wrong shape or a non-finite entry (never published).

    """
    msg = WrenchStamped()
    msg.header.frame_id = frame_id
    return fill_wrench_msg(msg, wrench, stamp)


def fill_wrench_msg(msg: WrenchStamped, wrench: NDArray, stamp: Time) -> WrenchStamped:
    """
    Write a ``(6,)`` wrench and a stamp into an existing message; return it.

    For a publisher that reuses one message (rclpy serializes it during ``publish``);
    ``header.frame_id`` is left as it is. Checks as :func:`wrench_to_msg`: the message is
    not touched when the wrench is refused.
    """
    values = np.asarray(wrench, dtype=float).tolist()
    if not isinstance(values, list) or len(values) != 6 or isinstance(values[0], list):
        raise InputError(f'wrench: expected shape (6,), got {np.shape(wrench)}')
    if not all(map(math.isfinite, values)):
        raise InputError(f'wrench: non-finite entries {values}')
    msg.header.stamp.sec = stamp.sec
    msg.header.stamp.nanosec = stamp.nanosec
    force, torque = msg.wrench.force, msg.wrench.torque
    force.x, force.y, force.z, torque.x, torque.y, torque.z = values
    return msg


def msg_to_wrench(msg: WrenchStamped) -> NDArray:
    """Return the ``(6,)`` wrench ``(fx, fy, fz, mx, my, mz)`` [N, N m] of a message."""
    f, m = msg.wrench.force, msg.wrench.torque
    return np.array([f.x, f.y, f.z, m.x, m.y, m.z])


def road_from_msg(msg: PointStamped) -> Tuple[int, float]:
    """Return ``(stamp [ns], road height z_r [m])`` of a ``road_height`` message."""
    return stamp_to_ns(msg.header.stamp), float(msg.point.z)


def road_msg(stamp_ns: int, height: float, frame_id: str = '') -> PointStamped:
    """
    Build a ``road_height`` message.

    Parameters
    ----------
    stamp_ns : int
        Stamp [ns].
    height : float
        Road elevation under the patch z_r [m] (``point.z``); not checked, so test and
        replay tools can send non-finite values on purpose.
    frame_id : str
        Header frame.

    """
    msg = PointStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.point.z = float(height)
    return msg


def hub_from_msg(msg: Vector3Stamped) -> float:
    """Return the hub vertical displacement z_h [m] (``vector.z``) of a message."""
    return float(msg.vector.z)


def hub_msg(stamp_ns: int, displacement: float, frame_id: str = '') -> Vector3Stamped:
    """Build a ``hub_displacement`` message with ``vector.z`` = z_h [m]."""
    msg = Vector3Stamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.vector.z = float(displacement)
    return msg


def wheel_angle_from_joint_state(msg: JointState, joint: str) -> Optional[float]:
    """
    Return the position [rad] of ``joint`` in a ``sensor_msgs/JointState``.

    Returns
    -------
    float or None
        None if the joint is not named in the message or has no position entry.

    """
    return _joint_value(msg.position, msg, joint)


def wheel_velocity_from_joint_state(msg: JointState, joint: str) -> Optional[float]:
    """
    Return the velocity [rad/s] of ``joint`` in a ``sensor_msgs/JointState``.

    Returns
    -------
    float or None
        None if the joint is not named in the message or has no velocity entry (the
        message's ``velocity`` array may be empty: REP/JointState allows it).

    """
    return _joint_value(msg.velocity, msg, joint)


def _joint_value(values, msg: JointState, joint: str) -> Optional[float]:
    """Return ``values[i]`` for the joint named ``joint`` at ``msg.name[i]``, or None."""
    try:
        index = list(msg.name).index(joint)
    except ValueError:
        return None
    if index >= len(values):
        return None
    return float(values[index])


def joint_state_msg(stamp_ns: int, positions: Mapping[str, float],
                    velocities: Optional[Mapping[str, float]] = None) -> JointState:
    """
    Build a ``sensor_msgs/JointState`` with joint positions [rad] (and velocities).

    ``velocities`` [rad/s], when given, must name the same joints in the same order.
    """
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(positions)
    msg.position = [float(v) for v in positions.values()]
    if velocities is not None:
        msg.velocity = [float(velocities[k]) for k in positions]
    return msg


def key_values(items: Iterable[Tuple[str, object]]) -> list:
    """
    Return ``diagnostic_msgs/KeyValue`` entries for ``(key, value)`` pairs.

    Floats are written with 6 significant digits, booleans as ``true``/``false``
    (as in parameters files), everything else with ``str``.
    """
    out = []
    for key, value in items:
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, float):
            text = f'{value:.6g}'
        elif isinstance(value, (list, tuple)):
            text = '[' + ', '.join(f'{v:g}' if isinstance(v, float) else str(v)
                                   for v in value) + ']'
        else:
            text = str(value)
        out.append(KeyValue(key=key, value=text))
    return out


def values_of(key_value_list: Sequence[KeyValue]) -> dict:
    """Return the ``diagnostic_msgs/KeyValue`` entries of a status as a dict of text."""
    return {kv.key: kv.value for kv in key_value_list}
