"""
Message <-> array conversion: the one place where ROS messages and numbers meet.

Stamps are carried as integer nanoseconds wherever they are compared or copied, so a
``builtin_interfaces/Time`` survives the round trip exactly; float seconds are derived
from them only where the physics needs a time [s]. Wrenches are ``(6,)`` arrays ordered
``(fx, fy, fz, mx, my, mz)`` [N, N m] in the wheel frame (docs/architecture.md).

The road stream also has a byte-level codec (:func:`road_from_cdr`,
:class:`WrenchSerializer`): the serialized CDR form of ``geometry_msgs/PointStamped`` and
``geometry_msgs/WrenchStamped`` read and written with :mod:`struct`, which the node uses
instead of rclpy's per-message conversion (test/ros/test_cdr.py proves it equal to
``rclpy.serialization``). Layout of both (CDR of a final type): a 4-byte encapsulation
header (2-byte identifier, 2 option bytes), then the body, every field aligned to its size
relative to the start of the body, 8-byte values to at most 8 (XCDR1) or 4 (XCDR2):
int32 ``sec``, uint32 ``nanosec``, uint32 length of ``frame_id`` including its NUL, the
characters, padding, then the float64 fields.
"""

from __future__ import annotations

import math
import struct
from typing import Iterable, Mapping, Optional, Sequence, Tuple

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import KeyValue
from geometry_msgs.msg import PointStamped, Vector3Stamped, WrenchStamped
import numpy as np
from numpy.typing import NDArray
from sensor_msgs.msg import JointState

from tirecav_core.errors import InputError

#: Nanoseconds per second.
NS_PER_S = 1_000_000_000

_SEC_MIN = -(2 ** 31)
_SEC_MAX = 2 ** 31 - 1

#: CDR encapsulation identifiers the byte-level codec reads: byte order and the alignment
#: of 8-byte values (CDR_BE, CDR_LE: XCDR1; PLAIN_CDR2_BE, PLAIN_CDR2_LE: XCDR2).
CDR_ENCAPSULATIONS = {0x0000: ('>', 8), 0x0001: ('<', 8), 0x0006: ('>', 4), 0x0007: ('<', 4)}

#: Encapsulation header of what :class:`WrenchSerializer` writes (CDR_LE, no options), as
#: rmw_fastrtps serializes on a little-endian machine.
CDR_LE_HEADER = b'\x00\x01\x00\x00'

_CDR_HEADER_FIELDS = {order: struct.Struct(order + 'iII') for order in '<>'}
_CDR_FLOAT64 = {order: struct.Struct(order + 'd') for order in '<>'}
_CDR_BODY = 4                   # the encapsulation header precedes the body
_POINT_STAMPED_MIN = _CDR_BODY + 12 + 24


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


def seconds_to_ns(t: float) -> int:
    """
    Return float seconds as the nearest integer nanoseconds.

    The whole seconds are split off first, so the result is the nanosecond nearest to the
    double ``t`` itself, not to a rounded ``t * 1e9``.

    Parameters
    ----------
    t : float
        Time [s], finite.

    Raises
    ------
    InputError
        If ``t`` is not finite.

    """
    t = float(t)
    if not math.isfinite(t):
        raise InputError(f'stamp: expected a finite time in seconds, got {t!r}')
    whole = math.floor(t)
    return int(whole) * NS_PER_S + round((t - whole) * NS_PER_S)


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


def road_from_cdr(data: bytes) -> Tuple[int, int, float]:
    """
    Return ``(sec, nanosec, z)`` of a serialized ``geometry_msgs/PointStamped``.

    Reads the stamp and ``point.z`` straight from the CDR bytes (either byte order, XCDR1
    or XCDR2 alignment, as the encapsulation header declares); ``frame_id``, ``point.x``
    and ``point.y`` are skipped unread. The same numbers as
    ``rclpy.serialization.deserialize_message(data, PointStamped)``; trailing bytes are
    ignored, as there.

    Parameters
    ----------
    data : bytes
        The serialized message, encapsulation header first.

    Returns
    -------
    tuple of int, int, float
        ``header.stamp.sec`` [s], ``header.stamp.nanosec`` [ns], ``point.z`` [m].

    Raises
    ------
    InputError
        If the bytes are too short for the message or declare an encapsulation other
        than :data:`CDR_ENCAPSULATIONS`.

    """
    n = len(data)
    if n < _POINT_STAMPED_MIN:
        raise InputError(f'road_height: {n} bytes, shorter than any serialized '
                         f'PointStamped ({_POINT_STAMPED_MIN})')
    kind = CDR_ENCAPSULATIONS.get(data[0] << 8 | data[1])
    if kind is None:
        raise InputError(f'road_height: CDR encapsulation 0x{data[0]:02x}{data[1]:02x} '
                         'not supported (expected 0x0000, 0x0001, 0x0006 or 0x0007)')
    order, align = kind
    sec, nanosec, length = _CDR_HEADER_FIELDS[order].unpack_from(data, _CDR_BODY)
    end = 12 + length                           # body offset after frame_id
    z_at = _CDR_BODY + end + (-end) % align + 16
    if z_at + 8 > n:
        raise InputError(f'road_height: {n} bytes, too short for a PointStamped with a '
                         f'frame_id of {length} bytes ({z_at + 8} needed)')
    return sec, nanosec, _CDR_FLOAT64[order].unpack_from(data, z_at)[0]


def road_cdr(sec: int, nanosec: int, height: float, frame_id: str = '',
             order: str = '<', align: int = 8) -> bytes:
    """
    Serialize a ``road_height`` message by hand (``point.x = point.y = 0``).

    For tests and tools that send raw CDR; ``order`` ``'<'`` or ``'>'`` and ``align`` 8
    (XCDR1) or 4 (XCDR2) choose among :data:`CDR_ENCAPSULATIONS`.
    """
    code = {v: k for k, v in CDR_ENCAPSULATIONS.items()}[(order, align)]
    raw = frame_id.encode('utf-8') + b'\x00'
    end = 12 + len(raw)
    return (struct.pack('>H2x', code) + struct.pack(order + 'iII', sec, nanosec, len(raw))
            + raw + bytes((-end) % align) + struct.pack(order + '3d', 0.0, 0.0, height))


class WrenchSerializer:
    """
    Serializer of ``geometry_msgs/WrenchStamped`` with a fixed ``frame_id`` (CDR_LE).

    Writes the bytes ``rclpy.serialization.serialize_message`` writes for the same message
    (padding bytes zero), so ``Publisher.publish(bytes)`` sends the message without
    rclpy's per-message conversion.

    Parameters
    ----------
    frame_id : str
        ``header.frame_id`` of every message.

    """

    def __init__(self, frame_id: str) -> None:
        raw = frame_id.encode('utf-8') + b'\x00'
        pad = (-(12 + len(raw))) % 8
        self.frame_id = frame_id
        self._struct = struct.Struct(f'<4siI{4 + len(raw)}s{pad}x6d')
        self._frame = struct.pack('<I', len(raw)) + raw

    def serialize(self, wrench: NDArray, sec: int, nanosec: int) -> bytes:
        """
        Return the serialized message of a ``(6,)`` wrench with stamp ``(sec, nanosec)``.

        Raises
        ------
        InputError
            If the wrench has the wrong shape or a non-finite entry, or the stamp does
            not fit int32 ``sec`` / uint32 ``nanosec`` (nothing is returned to publish).

        """
        values = np.asarray(wrench, dtype=float).tolist()
        if not isinstance(values, list) or len(values) != 6 or isinstance(values[0], list):
            raise InputError(f'wrench: expected shape (6,), got {np.shape(wrench)}')
        if not all(map(math.isfinite, values)):
            raise InputError(f'wrench: non-finite entries {values}')
        try:
            return self._struct.pack(CDR_LE_HEADER, sec, nanosec, self._frame, *values)
        except struct.error as exc:
            raise InputError(f'stamp: sec={sec!r}, nanosec={nanosec!r}: {exc}') from None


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
    try:
        index = list(msg.name).index(joint)
    except ValueError:
        return None
    if index >= len(msg.position):
        return None
    return float(msg.position[index])


def joint_state_msg(stamp_ns: int, positions: Mapping[str, float]) -> JointState:
    """Build a ``sensor_msgs/JointState`` with the given joint positions [rad]."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(positions)
    msg.position = [float(v) for v in positions.values()]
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
