"""
The CDR vocabulary of the package: stamps, layouts, per-message and bulk codecs.

One module for every byte this package reads or writes as CDR, so the node's stream
(:func:`road_from_cdr`, :class:`WrenchSerializer`) and the bags (:func:`encode_point_stamped`,
:func:`decode_records`, ...) share one set of rules. It needs numpy only: no rclpy, no
rosbags at import time.

Layout (OMG CDR as used by ROS 2, final types): a 4-byte encapsulation header (2-byte
identifier, 2 option bytes, :data:`CDR_ENCAPSULATIONS`), then the body; every primitive is
aligned to its size relative to the first byte of the body, 8-byte values to at most 8
(XCDR1) or 4 (XCDR2). ``std_msgs/Header`` is int32 ``sec``, uint32 ``nanosec``, then
``frame_id`` as a uint32 length including the NUL, the UTF-8 bytes and the NUL. A
sequence is a uint32 count, then its elements.

The bulk codecs build or read many records of one fixed layout at once with numpy: a
60 s, 10 kHz bag holds 1.8 million input messages, and per-message Python costs would
dominate everything else. The records equal rosbags' ``serialize_cdr`` byte for byte
(test/ros/test_bags.py); records of another layout are read through rosbags per message.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import struct
from typing import Optional, Sequence, Tuple, Union

import numpy as np
from numpy.typing import NDArray

from tirecav_core.errors import InputError

#: Nanoseconds per second.
NS_PER_S = 1_000_000_000

#: Message types read or written here.
POINT_STAMPED = 'geometry_msgs/msg/PointStamped'
VECTOR3_STAMPED = 'geometry_msgs/msg/Vector3Stamped'
JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'

#: CDR encapsulation identifiers the byte-level codec reads: byte order and the alignment
#: of 8-byte values (CDR_BE, CDR_LE: XCDR1; PLAIN_CDR2_BE, PLAIN_CDR2_LE: XCDR2).
CDR_ENCAPSULATIONS = {0x0000: ('>', 8), 0x0001: ('<', 8), 0x0006: ('>', 4), 0x0007: ('<', 4)}

#: Encapsulation header of what this package writes (CDR_LE, no options), as rmw_fastrtps
#: serializes on a little-endian machine.
CDR_LE_HEADER = b'\x00\x01\x00\x00'

_SEC_MIN = -(2 ** 31)
_SEC_MAX = 2 ** 31 - 1
_CDR_HEADER_FIELDS = {order: struct.Struct(order + 'iII') for order in '<>'}
_CDR_FLOAT64 = {order: struct.Struct(order + 'd') for order in '<>'}
_CDR_BODY = 4                   # the encapsulation header precedes the body
_POINT_STAMPED_MIN = _CDR_BODY + 12 + 24


# ----------------------------------------------------------------------------- stamps


def seconds_to_ns(t: Union[float, NDArray]) -> Union[int, NDArray]:
    """
    Return float seconds as the nearest integer nanoseconds (a scalar or elementwise).

    The whole seconds are split off first, so the result is the nanosecond nearest to the
    double ``t`` itself, not to a rounded ``t * 1e9``; large times keep nanosecond
    resolution.

    Parameters
    ----------
    t : float or array_like
        Time [s], finite.

    Returns
    -------
    int or ndarray of int64
        Time [ns]: a Python int for a scalar, an array for an array.

    Raises
    ------
    InputError
        If ``t`` has a non-finite value.

    """
    if np.ndim(t) == 0:
        value = float(t)
        if not math.isfinite(value):
            raise InputError(f'stamp: expected a finite time in seconds, got {value!r}')
        whole = math.floor(value)
        return int(whole) * NS_PER_S + round((value - whole) * NS_PER_S)
    arr = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InputError('stamp: non-finite time')
    whole = np.floor(arr)
    return whole.astype(np.int64) * NS_PER_S + np.round((arr - whole) * NS_PER_S).astype(
        np.int64)


def split_stamps(stamp_ns: NDArray) -> Tuple[NDArray, NDArray]:
    """Return ``(sec, nanosec)`` of integer nanoseconds as CDR int32 / uint32 arrays."""
    ns = np.asarray(stamp_ns, dtype=np.int64)
    sec, nsec = np.divmod(ns, NS_PER_S)
    if ns.size and (sec.min() < _SEC_MIN or sec.max() > _SEC_MAX):
        raise InputError('stamp: time outside the int32 seconds of builtin_interfaces/Time')
    return sec.astype('<i4'), nsec.astype('<u4')


# --------------------------------------------------------------------------- layout


def align(pos: int, size: int) -> int:
    """Return ``pos`` rounded up to a multiple of ``size`` (CDR alignment)."""
    return (pos + size - 1) // size * size


def string_bytes(text: str, what: str) -> bytes:
    """Return a CDR string's bytes after its length: UTF-8 and the NUL."""
    data = text.encode('utf-8')
    if b'\x00' in data:
        raise InputError(f'{what}: must not contain a NUL character')
    return data + b'\x00'


def _header_layout(frame_id: str) -> Tuple[bytes, int]:
    """Return the header bytes after the stamp and the body offset after them."""
    fid = string_bytes(frame_id, 'frame_id')
    return struct.pack('<I', len(fid)) + fid, 8 + 4 + len(fid)


# ------------------------------------------------------------ per-message: the node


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
    return stamped_component_from_cdr(data, 2, 'road_height', 'PointStamped')


def slope_from_cdr(data: bytes) -> Tuple[int, int, float]:
    """
    Return ``(sec, nanosec, x)`` of a serialized ``geometry_msgs/Vector3Stamped``.

    The ``road_slope`` stream: ``vector.x`` is the effective forward slope [rad]. The
    layout is that of a PointStamped (a header and three doubles), read as
    :func:`road_from_cdr` reads it; raises :class:`InputError` as that does.
    """
    return stamped_component_from_cdr(data, 0, 'road_slope', 'Vector3Stamped')


def stamped_component_from_cdr(data: bytes, index: int, topic: str,
                               type_name: str) -> Tuple[int, int, float]:
    """
    Return the stamp and component ``index`` (0, 1, 2: x, y, z) of a stamped 3-vector.

    ``geometry_msgs/PointStamped`` and ``Vector3Stamped`` share one layout: a
    ``std_msgs/Header`` and three float64. ``topic`` and ``type_name`` name the stream in
    the errors.
    """
    n = len(data)
    if n < _POINT_STAMPED_MIN:
        raise InputError(f'{topic}: {n} bytes, shorter than any serialized '
                         f'{type_name} ({_POINT_STAMPED_MIN})')
    kind = CDR_ENCAPSULATIONS.get(data[0] << 8 | data[1])
    if kind is None:
        raise InputError(f'{topic}: CDR encapsulation 0x{data[0]:02x}{data[1]:02x} '
                         'not supported (expected 0x0000, 0x0001, 0x0006 or 0x0007)')
    order, alignment = kind
    sec, nanosec, length = _CDR_HEADER_FIELDS[order].unpack_from(data, _CDR_BODY)
    end = 12 + length                           # body offset after frame_id
    at = _CDR_BODY + end + (-end) % alignment + 8 * index
    if at + 8 > n:
        raise InputError(f'{topic}: {n} bytes, too short for a {type_name} with a '
                         f'frame_id of {length} bytes ({at + 8} needed)')
    return sec, nanosec, _CDR_FLOAT64[order].unpack_from(data, at)[0]


def road_cdr(sec: int, nanosec: int, height: float, frame_id: str = '',
             order: str = '<', alignment: int = 8) -> bytes:
    """
    Serialize a ``road_height`` message by hand (``point.x = point.y = 0``).

    For tests and tools that send raw CDR; ``order`` ``'<'`` or ``'>'`` and
    ``alignment`` 8 (XCDR1) or 4 (XCDR2) choose among :data:`CDR_ENCAPSULATIONS`.
    """
    code = {v: k for k, v in CDR_ENCAPSULATIONS.items()}[(order, alignment)]
    raw = frame_id.encode('utf-8') + b'\x00'
    end = 12 + len(raw)
    return (struct.pack('>H2x', code) + struct.pack(order + 'iII', sec, nanosec, len(raw))
            + raw + bytes((-end) % alignment) + struct.pack(order + '3d', 0.0, 0.0, height))


class WrenchSerializer:
    """
    Serializer of ``geometry_msgs/WrenchStamped`` with a fixed ``frame_id`` (CDR_LE).

    Writes the bytes ``rclpy.serialization.serialize_message`` writes for the same message
    (padding bytes zero), so ``Publisher.publish(bytes)`` sends the message without
    rclpy's per-message conversion. The same bytes as :func:`encode_wrench_stamped`.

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


# ------------------------------------------------------------------ bulk encoding


def _fixed_records(stamp_ns: NDArray, frame_id: str, body: bytes,
                   floats: Sequence[Tuple[int, NDArray]], align_body: int = 8) -> NDArray:
    """Build CDR records ``[enc][stamp][frame_id][pad][body template]`` in bulk."""
    head, pos = _header_layout(frame_id)
    start = align(pos, align_body)
    length = 4 + start + len(body)
    n = int(np.asarray(stamp_ns).size)
    template = bytearray(length)
    template[0:4] = CDR_LE_HEADER
    template[12:12 + len(head)] = head
    template[4 + start:4 + start + len(body)] = body
    rows = np.empty((n, length), dtype=np.uint8)
    rows[:] = np.frombuffer(bytes(template), dtype=np.uint8)
    if n == 0:
        return rows
    sec, nsec = split_stamps(stamp_ns)
    rows[:, 4:8] = sec.view(np.uint8).reshape(n, 4)
    rows[:, 8:12] = nsec.view(np.uint8).reshape(n, 4)
    for offset, values in floats:
        v = np.ascontiguousarray(np.asarray(values, dtype='<f8').reshape(n, -1))
        width = v.shape[1] * 8
        rows[:, 4 + start + offset:4 + start + offset + width] = v.view(np.uint8)
    return rows


def encode_point_stamped(stamp_ns: NDArray, xyz: NDArray, frame_id: str = '') -> NDArray:
    """
    Encode geometry_msgs/msg/PointStamped (or Vector3Stamped: same layout) in bulk.

    Parameters
    ----------
    stamp_ns : array_like of int, shape (N,)
        Header stamps [ns].
    xyz : array_like, shape (N, 3)
        Point (or vector) components.
    frame_id : str
        Header frame, the same for every message.

    Returns
    -------
    ndarray of uint8, shape (N, L)
        One CDR record per row, equal to rosbags' ``serialize_cdr`` byte for byte.

    """
    return _fixed_records(stamp_ns, frame_id, bytes(24), [(0, xyz)])


def encode_wrench_stamped(stamp_ns: NDArray, wrench: NDArray, frame_id: str) -> NDArray:
    """
    Encode geometry_msgs/msg/WrenchStamped in bulk.

    Parameters
    ----------
    stamp_ns : array_like of int, shape (N,)
        Header stamps [ns].
    wrench : array_like, shape (N, 6)
        ``(fx, fy, fz, mx, my, mz)`` [N, N m].
    frame_id : str
        Header frame.

    Returns
    -------
    ndarray of uint8, shape (N, L)
        CDR records.

    """
    return _fixed_records(stamp_ns, frame_id, bytes(48), [(0, wrench)])


def _joint_body(name: str, body_start: int,
                velocity: bool = False) -> Tuple[bytes, int, Optional[int]]:
    """
    Return the JointState body template after the header and the value offsets.

    ``(body, position offset, velocity offset or None)``; with ``velocity`` the velocity
    sequence holds one double too.
    """
    nb = string_bytes(name, 'wheel_joint')
    out = bytearray()
    pos = body_start

    def put(data: bytes, size: int) -> None:
        nonlocal pos
        pad = align(pos, size) - pos
        out.extend(bytes(pad) + data)
        pos += pad + len(data)

    put(struct.pack('<I', 1), 4)                      # name: sequence of 1 string
    put(struct.pack('<I', len(nb)) + nb, 4)
    put(struct.pack('<I', 1), 4)                      # position: sequence of 1 double
    put(b'', 8)
    value_at = pos - body_start
    put(bytes(8), 8)
    rate_at = None
    if velocity:
        put(struct.pack('<I', 1), 4)                  # velocity: sequence of 1 double
        put(b'', 8)
        rate_at = pos - body_start
        put(bytes(8), 8)
    else:
        put(struct.pack('<I', 0), 4)                  # velocity: empty
    put(struct.pack('<I', 0), 4)                      # effort: empty
    return bytes(out), value_at, rate_at


def encode_joint_state(stamp_ns: NDArray, position: NDArray, name: str = 'wheel_joint',
                       frame_id: str = '', velocity: Optional[NDArray] = None) -> NDArray:
    """
    Encode sensor_msgs/msg/JointState with one named joint in bulk.

    Parameters
    ----------
    stamp_ns : array_like of int, shape (N,)
        Header stamps [ns].
    position : array_like, shape (N,)
        Joint position [rad]; effort is empty.
    name : str
        Joint name.
    frame_id : str
        Header frame.
    velocity : array_like, shape (N,), optional
        Joint velocity [rad/s] (default: the velocity sequence is empty).

    Returns
    -------
    ndarray of uint8, shape (N, L)
        CDR records.

    """
    _, pos = _header_layout(frame_id)
    body, value_at, rate_at = _joint_body(name, pos, velocity is not None)
    fields = [(value_at, position)]
    if velocity is not None:
        fields.append((rate_at, velocity))
    return _fixed_records(stamp_ns, frame_id, body, fields, align_body=1)


# ------------------------------------------------------------------ bulk decoding

#: Component of a stamped 3-vector read by ``field`` (default ``z``).
_COMPONENT = {'x': 0, 'y': 1, 'z': 2}


@dataclass(frozen=True)
class _Layout:
    """Byte offsets (from the record start) of the numbers read from one record."""

    length: int
    value: int                   # first float64 read (-1: the joint is absent)
    count: int                   # float64 values read from there
    same: Tuple[Tuple[int, int], ...]   # byte ranges that must equal the reference row


def _layout(msgtype: str, rec: bytes, joint: str,
            field: str = 'position') -> Optional[_Layout]:
    """
    Return the fixed layout of one little-endian XCDR1 record, or None if irregular.

    ``field``: the JointState sequence read for ``joint`` (``position`` or ``velocity``).
    """
    if len(rec) < 16 or rec[0:2] != CDR_LE_HEADER[0:2]:
        return None
    (flen,) = struct.unpack_from('<I', rec, 12)
    pos = 12 + flen                    # relative to the byte after the encapsulation
    if 4 + pos > len(rec) or flen == 0:
        return None
    same = [(0, 2), (12, 16)]       # CDR little-endian; frame_id length
    if msgtype in (POINT_STAMPED, VECTOR3_STAMPED, WRENCH_STAMPED):
        count = 6 if msgtype == WRENCH_STAMPED else 3
        start = align(pos, 8)
        if not 0 <= len(rec) - (4 + start + 8 * count) < 8:
            return None
        return _Layout(len(rec), 4 + start, count, tuple(same))
    if msgtype != JOINT_STATE:
        return None

    def u32(p: int) -> Tuple[int, int]:
        p = align(p, 4)
        if 4 + p + 4 > len(rec):
            raise IndexError
        same.append((4 + p, 8 + p))         # counts and lengths fix the layout
        return struct.unpack_from('<I', rec, 4 + p)[0], p + 4

    try:
        count, p = u32(pos)
        names = []
        for _ in range(count):
            slen, p = u32(p)
            if slen == 0 or 4 + p + slen > len(rec):
                return None
            names.append(rec[4 + p:4 + p + slen - 1].decode('utf-8'))
            same.append((4 + p, 4 + p + slen))
            p += slen
        npos, p = u32(p)
        index = names.index(joint) if joint in names else -1
        p = align(p, 8) if npos else p
        value = 4 + p + 8 * index if 0 <= index < npos else -1      # -1: joint absent
        p += 8 * npos
        nvel, p = u32(p)
        p = align(p, 8) if nvel else p
        if field == 'velocity':
            value = 4 + p + 8 * index if 0 <= index < nvel else -1
        p += 8 * nvel
        neff, p = u32(p)
        p = (align(p, 8) if neff else p) + 8 * neff
    except (IndexError, UnicodeDecodeError):
        return None
    # Trailing bytes (rclpy's serializer appends up to 8) do not change the layout.
    if not 0 <= len(rec) - (4 + p) <= 8:
        return None
    return _Layout(len(rec), value, 1, tuple(same))


def typestore():
    """Return the rosbags type store of ROS 2 Jazzy (cached by rosbags)."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def _deserialize(store, msgtype: str, rec: bytes):
    from rosbags.serde import SerdeError
    try:
        return store.deserialize_cdr(rec, msgtype)
    except (SerdeError, ValueError, KeyError, IndexError, TypeError, AttributeError,
            struct.error, AssertionError, UnicodeDecodeError) as exc:
        raise InputError(f'cannot decode a {msgtype} message: {exc}') from None


def _decode_one(store, msgtype: str, rec: bytes, joint: str,
                field: str = 'position') -> Tuple[int, NDArray]:
    """Decode one record with rosbags: ``(stamp [ns], values)``; NaN if absent."""
    msg = _deserialize(store, msgtype, rec)
    stamp = int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec)
    if msgtype in (POINT_STAMPED, VECTOR3_STAMPED):
        xyz = msg.point if msgtype == POINT_STAMPED else msg.vector
        return stamp, np.array([getattr(xyz, field if field in _COMPONENT else 'z')])
    if msgtype == WRENCH_STAMPED:
        f, m = msg.wrench.force, msg.wrench.torque
        return stamp, np.array([f.x, f.y, f.z, m.x, m.y, m.z])
    names = list(msg.name)
    seq = msg.velocity if field == 'velocity' else msg.position
    if joint in names and names.index(joint) < len(seq):
        return stamp, np.array([seq[names.index(joint)]])
    return stamp, np.array([np.nan])


def decode_records(msgtype: str, rows: NDArray, joint: str = 'wheel_joint',
                   store=None, field: str = 'position') -> Tuple[NDArray, NDArray, NDArray]:
    """
    Decode equal-length CDR records of one type by byte offset, in bulk.

    Parameters
    ----------
    msgtype : str
        ``geometry_msgs/msg/PointStamped`` (``point.z``), ``.../Vector3Stamped``
        (``vector.z``), ``sensor_msgs/msg/JointState`` (position of ``joint``) or
        ``.../WrenchStamped`` (all six components).
    rows : ndarray of uint8, shape (N, L)
        One record per row.
    joint : str
        Joint whose position is read from JointState.
    store : rosbags Typestore, optional
        Used for rows that do not share the first row's layout.
    field : str
        ``position`` (default) or ``velocity``: which JointState value of ``joint``;
        ``x`` or ``y`` read that component of a PointStamped or Vector3Stamped instead
        of ``z`` (the ``road_slope`` stream: ``vector.x``).

    Returns
    -------
    stamp_ns : ndarray of int64, shape (N,)
        Header stamps [ns].
    values : ndarray of float64, shape (N,) or (N, 6)
        The field read (NaN where a JointState does not name ``joint``).
    fallback : ndarray of bool, shape (N,)
        Rows decoded by rosbags' per-message path.

    Raises
    ------
    InputError
        If a record that does not share the fixed layout cannot be decoded.

    """
    rows = np.asarray(rows, dtype=np.uint8)
    n = rows.shape[0]
    width = 6 if msgtype == WRENCH_STAMPED else 1
    stamps = np.zeros(n, dtype=np.int64)
    values = np.full((n, width), np.nan)
    slow = np.ones(n, dtype=bool)
    if n:
        lay = _layout(msgtype, rows[0].tobytes(), joint, field)
        if lay is not None:
            ok = np.ones(n, dtype=bool)
            for a, b in lay.same:
                ok &= np.all(rows[:, a:b] == rows[0, a:b], axis=1)
            good = rows if ok.all() else rows[ok]
            sec = good[:, 4:8].copy().view('<i4').ravel().astype(np.int64)
            nsec = good[:, 8:12].copy().view('<u4').ravel().astype(np.int64)
            stamps[ok] = sec * NS_PER_S + nsec
            if lay.value >= 0:
                picked = good[:, lay.value:lay.value + 8 * lay.count].copy().view('<f8')
                pick = (_COMPONENT.get(field, 2) if width == 1 and msgtype != JOINT_STATE
                        else 0)
                values[ok] = picked[:, pick:pick + 1] if width == 1 else picked
            slow = ~ok
    if slow.any():
        store = store or typestore()
        for i in np.flatnonzero(slow):
            stamps[i], values[i] = _decode_one(store, msgtype, rows[i].tobytes(), joint,
                                               field)
    return stamps, (values if width > 1 else values[:, 0]), slow
