"""
rosbag2 files through ``rosbags`` (no rclpy): input bags, streaming reads, output bags.

Bag layout (docs/roads-and-bags.md): MCAP storage, rosbag2 version 9, CDR
little-endian messages on

``road_height`` (geometry_msgs/msg/PointStamped)
    ``point.z`` = road elevation under the patch z_r [m]; the header stamp is the time.
``hub_displacement`` (geometry_msgs/msg/Vector3Stamped)
    ``vector.z`` = hub vertical displacement z_h [m].
``joint_states`` (sensor_msgs/msg/JointState)
    One joint (``wheel_joint``) whose position is the wheel angle phi [rad].
``spindle_wrench`` (geometry_msgs/msg/WrenchStamped, output bags)
    The wrench of the replay, one per accepted road sample, stamped like it.

Speed: a 60 s, 10 kHz bag holds 1.8 million input messages, and per-message Python
costs (building a message object, serializing it, one MCAP record) would dominate
everything else. The messages here have a fixed CDR layout for a given ``frame_id`` and
joint name, so they are encoded and decoded in bulk with numpy (OMG CDR 1.0 rules as
used by ROS 2: 4-byte encapsulation header ``00 01 00 00``; each primitive aligned to
its size relative to the byte after that header; strings as a uint32 length including
the NUL, the bytes, the NUL). MCAP chunks are read through their message indexes and
written by :class:`_BulkMcapWriter`, which produces the same file as rosbags' own
writer (tested byte for byte). Anything irregular (another layout, another endianness,
an unindexed or sqlite3 bag, per-message compression) goes through rosbags'
per-message path, which is slower but general.

Reading streams chunk by chunk: memory holds one MCAP chunk (about 1 MiB) of raw bytes
plus the decoded numbers (a few float64 per message), never the whole bag.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import shutil
import struct
import tempfile
from typing import Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import NDArray

from tirecav_core.errors import InputError

ROAD_TOPIC = 'road_height'
HUB_TOPIC = 'hub_displacement'
JOINT_TOPIC = 'joint_states'
WRENCH_TOPIC = 'spindle_wrench'

POINT_STAMPED = 'geometry_msgs/msg/PointStamped'
VECTOR3_STAMPED = 'geometry_msgs/msg/Vector3Stamped'
JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'

#: Message type of each topic this package reads or writes.
TOPIC_TYPES = {ROAD_TOPIC: POINT_STAMPED, HUB_TOPIC: VECTOR3_STAMPED,
               JOINT_TOPIC: JOINT_STATE, WRENCH_TOPIC: WRENCH_STAMPED}
INPUT_TOPICS = (ROAD_TOPIC, HUB_TOPIC, JOINT_TOPIC)

NS_PER_S = 1_000_000_000
_CDR_LE = b'\x00\x01\x00\x00'
_MCAP_HEADER = 31          # opcode (1) + length (8) + channel, sequence, log, publish (22)
_CHUNK_LIMIT = 2 ** 20     # rosbags closes a chunk once it exceeds this many bytes
_READ_ERRORS = (OSError, EOFError, ValueError, KeyError, IndexError, TypeError,
                AttributeError, struct.error, AssertionError, UnicodeDecodeError)


def typestore():
    """Return the rosbags type store of ROS 2 Jazzy (cached by rosbags)."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


# --------------------------------------------------------------------------------------
# CDR layouts
# --------------------------------------------------------------------------------------


def _align(pos: int, size: int) -> int:
    return (pos + size - 1) // size * size


def _string_bytes(text: str, what: str) -> bytes:
    data = text.encode('utf-8')
    if b'\x00' in data:
        raise InputError(f'{what}: must not contain a NUL character')
    return data + b'\x00'


def _header_layout(frame_id: str) -> Tuple[bytes, int]:
    """Return the header bytes after the stamp and the body offset after them."""
    fid = _string_bytes(frame_id, 'frame_id')
    return struct.pack('<I', len(fid)) + fid, 8 + 4 + len(fid)


def _split_stamps(stamp_ns: NDArray) -> Tuple[NDArray, NDArray]:
    ns = np.asarray(stamp_ns, dtype=np.int64)
    sec, nsec = np.divmod(ns, NS_PER_S)
    if ns.size and (sec.min() < -2 ** 31 or sec.max() > 2 ** 31 - 1):
        raise InputError('stamp: time outside the int32 seconds of builtin_interfaces/Time')
    return sec.astype('<i4'), nsec.astype('<u4')


def _fixed_records(stamp_ns: NDArray, frame_id: str, body: bytes,
                   floats: Sequence[Tuple[int, NDArray]], align_body: int = 8) -> NDArray:
    """Build CDR records ``[enc][stamp][frame_id][pad][body template]`` in bulk."""
    head, pos = _header_layout(frame_id)
    start = _align(pos, align_body)
    length = 4 + start + len(body)
    n = int(np.asarray(stamp_ns).size)
    template = bytearray(length)
    template[0:4] = _CDR_LE
    template[12:12 + len(head)] = head
    template[4 + start:4 + start + len(body)] = body
    rows = np.empty((n, length), dtype=np.uint8)
    rows[:] = np.frombuffer(bytes(template), dtype=np.uint8)
    if n == 0:
        return rows
    sec, nsec = _split_stamps(stamp_ns)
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


def _joint_body(name: str, body_start: int) -> Tuple[bytes, int]:
    """Return the JointState body template after the header and the position offset."""
    nb = _string_bytes(name, 'wheel_joint')
    out = bytearray()
    pos = body_start

    def put(data: bytes, align: int) -> None:
        nonlocal pos
        pad = _align(pos, align) - pos
        out.extend(bytes(pad) + data)
        pos += pad + len(data)

    put(struct.pack('<I', 1), 4)                      # name: sequence of 1 string
    put(struct.pack('<I', len(nb)) + nb, 4)
    put(struct.pack('<I', 1), 4)                      # position: sequence of 1 double
    put(b'', 8)
    value_at = pos - body_start
    put(bytes(8), 8)
    put(struct.pack('<I', 0), 4)                      # velocity: empty
    put(struct.pack('<I', 0), 4)                      # effort: empty
    return bytes(out), value_at


def encode_joint_state(stamp_ns: NDArray, position: NDArray, name: str = 'wheel_joint',
                       frame_id: str = '') -> NDArray:
    """
    Encode sensor_msgs/msg/JointState with one named joint in bulk.

    Parameters
    ----------
    stamp_ns : array_like of int, shape (N,)
        Header stamps [ns].
    position : array_like, shape (N,)
        Joint position [rad]; velocity and effort are empty.
    name : str
        Joint name.
    frame_id : str
        Header frame.

    Returns
    -------
    ndarray of uint8, shape (N, L)
        CDR records.

    """
    _, pos = _header_layout(frame_id)
    body, value_at = _joint_body(name, pos)
    return _fixed_records(stamp_ns, frame_id, body, [(value_at, position)], align_body=1)


# ---------------------------------------------------------------------- decoding


@dataclass(frozen=True)
class _Layout:
    """Byte offsets (from the record start) of the numbers read from one record."""

    length: int
    value: int                   # first float64 read
    count: int                   # float64 values read from there
    same: Tuple[Tuple[int, int], ...]   # byte ranges that must equal the reference row


def _layout(msgtype: str, rec: bytes, joint: str) -> Optional[_Layout]:
    """Return the fixed layout of one little-endian record, or None if irregular."""
    if len(rec) < 16 or rec[0:2] != b'\x00\x01':
        return None
    (flen,) = struct.unpack_from('<I', rec, 12)
    pos = 12 + flen                    # relative to the byte after the encapsulation
    if 4 + pos > len(rec) or flen == 0:
        return None
    same = [(0, 2), (12, 16)]       # CDR little-endian; frame_id length
    if msgtype in (POINT_STAMPED, VECTOR3_STAMPED, WRENCH_STAMPED):
        count = 6 if msgtype == WRENCH_STAMPED else 3
        start = _align(pos, 8)
        if not 0 <= len(rec) - (4 + start + 8 * count) < 8:
            return None
        return _Layout(len(rec), 4 + start, count, tuple(same))
    if msgtype != JOINT_STATE:
        return None

    def u32(p: int) -> Tuple[int, int]:
        p = _align(p, 4)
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
        index = names.index(joint) if joint in names else npos
        p = _align(p, 8) if npos else p
        value = 4 + p + 8 * index if index < npos else -1      # -1: joint absent
        p += 8 * npos
        nvel, p = u32(p)
        p = (_align(p, 8) if nvel else p) + 8 * nvel
        neff, p = u32(p)
        p = (_align(p, 8) if neff else p) + 8 * neff
    except (IndexError, UnicodeDecodeError):
        return None
    # Trailing bytes (rclpy's serializer appends up to 8) do not change the layout.
    if not 0 <= len(rec) - (4 + p) <= 8:
        return None
    return _Layout(len(rec), value, 1, tuple(same))


def _deserialize(store, msgtype: str, rec: bytes):
    from rosbags.serde import SerdeError
    try:
        return store.deserialize_cdr(rec, msgtype)
    except (SerdeError,) + _READ_ERRORS as exc:
        raise InputError(f'cannot decode a {msgtype} message: {exc}') from None


def _decode_one(store, msgtype: str, rec: bytes, joint: str) -> Tuple[int, float]:
    """Decode one record with rosbags: ``(stamp [ns], value)``; value NaN if absent."""
    msg = _deserialize(store, msgtype, rec)
    stamp = int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec)
    if msgtype == POINT_STAMPED:
        return stamp, float(msg.point.z)
    if msgtype == VECTOR3_STAMPED:
        return stamp, float(msg.vector.z)
    names = list(msg.name)
    if joint in names and names.index(joint) < len(msg.position):
        return stamp, float(msg.position[names.index(joint)])
    return stamp, float('nan')


def decode_records(msgtype: str, rows: NDArray, joint: str = 'wheel_joint',
                   store=None) -> Tuple[NDArray, NDArray, NDArray]:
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

    Returns
    -------
    stamp_ns : ndarray of int64, shape (N,)
        Header stamps [ns].
    values : ndarray of float64, shape (N,) or (N, 6)
        The field read (NaN where a JointState does not name ``joint``).
    fallback : ndarray of bool, shape (N,)
        Rows decoded by rosbags' per-message path.

    """
    rows = np.asarray(rows, dtype=np.uint8)
    n = rows.shape[0]
    width = 6 if msgtype == WRENCH_STAMPED else 1
    stamps = np.zeros(n, dtype=np.int64)
    values = np.full((n, width), np.nan)
    slow = np.ones(n, dtype=bool)
    if n:
        lay = _layout(msgtype, rows[0].tobytes(), joint)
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
                pick = 2 if width == 1 and msgtype != JOINT_STATE else 0
                values[ok] = picked[:, pick:pick + 1] if width == 1 else picked
            slow = ~ok
    if slow.any():
        store = store or typestore()
        for i in np.flatnonzero(slow):
            if msgtype == WRENCH_STAMPED:
                msg = _deserialize(store, msgtype, rows[i].tobytes())
                stamps[i] = int(msg.header.stamp.sec) * NS_PER_S + msg.header.stamp.nanosec
                f, m = msg.wrench.force, msg.wrench.torque
                values[i] = [f.x, f.y, f.z, m.x, m.y, m.z]
            else:
                stamps[i], values[i, 0] = _decode_one(store, msgtype, rows[i].tobytes(), joint)
    return stamps, (values if width > 1 else values[:, 0]), slow


# --------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------


def _spacing(start: NDArray) -> Optional[int]:
    """Return the common step of an arithmetic progression of offsets, else None."""
    if start.size < 2:
        return 0
    d = np.diff(start)
    step = int(d[0])
    return step if step > 0 and np.all(d == step) else None


def _take(src: NDArray, start: NDArray, length: int) -> NDArray:
    """Rows ``src[start[i]:start[i] + length]``: a strided view when evenly spaced."""
    step = _spacing(start)
    if step is not None and step >= length and start.size:
        first = int(start[0])
        if first + step * (start.size - 1) + length <= src.size:
            return np.lib.stride_tricks.as_strided(
                src[first:], shape=(start.size, length), strides=(max(step, 1), 1),
                writeable=False)
    return src[np.asarray(start, dtype=np.int64)[:, None] + np.arange(length)]


def _place(out: NDArray, dest: NDArray, rows: NDArray) -> None:
    """Write ``rows[i]`` to ``out[dest[i]:]``: a strided copy when evenly spaced."""
    m, width = rows.shape
    step = _spacing(dest)
    if step is not None and step >= width and m:
        first = int(dest[0])
        np.lib.stride_tricks.as_strided(out[first:], shape=(m, width),
                                        strides=(max(step, 1), 1))[:] = rows
    else:
        out[dest[:, None] + np.arange(width)] = rows


_RECORD = np.dtype([('op', 'u1'), ('len', '<u8'), ('ch', '<u2'), ('seq', '<u4'),
                    ('log', '<u8'), ('pub', '<u8')])


def _records_view(buf: NDArray, offs: NDArray) -> NDArray:
    """MCAP Message record headers at ``offs`` in ``buf``, as a structured array."""
    step = _spacing(offs)
    if step is not None and step >= _MCAP_HEADER and offs.size:
        return np.ndarray(shape=(offs.size,), dtype=_RECORD, buffer=buf,
                          offset=int(offs[0]), strides=(step,))
    raw = np.ascontiguousarray(buf[offs[:, None] + np.arange(_MCAP_HEADER)])
    return raw.view(_RECORD).ravel()


def _mcap_records(cids: NDArray, log_ns: NDArray, src: NDArray, start: NDArray,
                  plen: NDArray) -> NDArray:
    """
    Build MCAP Message records (opcode 0x05); payload i is ``src[start[i]:][:plen[i]]``.

    Records are assembled per payload length (one per topic, normally) with strided
    copies, so the cost is that of copying the bytes once.
    """
    n = cids.size
    hdr = np.zeros(n, dtype=_RECORD)
    hdr['op'] = 5
    hdr['len'] = 22 + plen
    hdr['ch'] = cids
    hdr['log'] = log_ns
    hdr['pub'] = log_ns
    hbytes = hdr.view(np.uint8).reshape(n, _MCAP_HEADER)
    size = _MCAP_HEADER + plen
    dest = np.cumsum(size) - size
    out = np.empty(int(size.sum()), dtype=np.uint8)
    for length in np.unique(plen):
        sel = np.flatnonzero(plen == length)
        full = np.empty((sel.size, _MCAP_HEADER + int(length)), dtype=np.uint8)
        full[:, :_MCAP_HEADER] = hbytes[sel]
        full[:, _MCAP_HEADER:] = _take(src, start[sel], int(length))
        _place(out, dest[sel], full)
    return out


def _bulk_writer_class():
    """Build the rosbags Writer subclass with bulk MCAP writes (imports rosbags lazily)."""
    from io import BytesIO

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.storage_mcap import (McapWriter, PendingChunk, write_record,
                                              write_string, write_uint32, write_uint64)

    class _BulkMcapWriter(McapWriter):
        """rosbags' MCAP writer with a bulk path; same bytes as per-message writes."""

        def __init__(self, path: Path, compression) -> None:
            super().__init__(path, compression)
            self._index: List[Tuple[NDArray, NDArray, NDArray]] = []

        def write(self, connection, timestamp: int, data) -> None:
            payload = np.frombuffer(bytes(data), dtype=np.uint8)
            self.write_block(np.array([connection.id]), np.array([timestamp]), payload,
                             np.array([0]), np.array([payload.size]))

        def write_block(self, cids: NDArray, log_ns: NDArray, src: NDArray,
                        start: NDArray, plen: NDArray) -> None:
            """Write messages: channel ids, log times, payloads ``src[start:][:plen]``."""
            cids = np.asarray(cids, dtype=np.int64)
            log_ns = np.asarray(log_ns, dtype=np.int64)
            start = np.asarray(start, dtype=np.int64)
            plen = np.asarray(plen, dtype=np.int64)
            size = _MCAP_HEADER + plen
            i = 0
            n = cids.size
            while i < n:
                pos = self.chunk.bio.tell()
                ends = pos + np.cumsum(size[i:])
                # rosbags closes the chunk after the first message that crosses the limit.
                j = int(np.searchsorted(ends, _CHUNK_LIMIT, side='right'))
                stop = min(n, i + j + 1)
                sl = slice(i, stop)
                recs = _mcap_records(cids[sl], log_ns[sl], src, start[sl], plen[sl])
                offs = pos + np.concatenate([[0], np.cumsum(size[sl])[:-1]])
                self.chunk.bio.write(recs.tobytes())
                self._index.append((cids[sl], log_ns[sl], offs))
                lo, hi = int(log_ns[sl].min()), int(log_ns[sl].max())
                self.message_start_time = min(lo, self.message_start_time)
                self.message_end_time = max(hi, self.message_end_time)
                self.chunk.message_start_time = min(lo, self.chunk.message_start_time)
                self.chunk.message_end_time = max(hi, self.chunk.message_end_time)
                for cid, cnt in zip(*np.unique(cids[sl], return_counts=True)):
                    self.channel_stats[int(cid)] += int(cnt)
                i = stop
                if self.chunk.bio.tell() > _CHUNK_LIMIT:
                    self.close_chunk()

        def close_chunk(self) -> None:
            rec = BytesIO()
            write_uint64(rec, self.chunk.message_start_time)
            write_uint64(rec, self.chunk.message_end_time)
            write_uint64(rec, self.chunk.bio.tell())
            write_uint32(rec, 0)
            compressed = self.compressor(self.chunk.bio.getvalue())
            write_string(rec, self.compression)
            write_uint64(rec, len(compressed))
            rec.write(compressed)
            chunk_start = self.bio.tell()
            write_record(self.bio, 0x06, rec)
            chunk_end = self.bio.tell()

            offsets = []
            if self._index:
                cids = np.concatenate([x[0] for x in self._index])
                ts = np.concatenate([x[1] for x in self._index])
                offs = np.concatenate([x[2] for x in self._index])
                uniq, first = np.unique(cids, return_index=True)
                for cid in uniq[np.argsort(first)]:     # order of first appearance
                    sel = cids == cid
                    offsets.append((int(cid), self.bio.tell()))
                    pairs = np.empty((int(sel.sum()), 2), dtype='<u8')
                    pairs[:, 0] = ts[sel]
                    pairs[:, 1] = offs[sel]
                    rec = BytesIO()
                    rec.write(struct.pack('<HI', int(cid), pairs.size * 8))
                    rec.write(pairs.tobytes())
                    write_record(self.bio, 0x07, rec)

            rec = BytesIO()
            write_uint64(rec, self.chunk.message_start_time)
            write_uint64(rec, self.chunk.message_end_time)
            write_uint64(rec, chunk_start)
            write_uint64(rec, chunk_end - chunk_start)
            write_uint32(rec, len(offsets) * 10)
            for cid, offset in offsets:
                rec.write(struct.pack('<HQ', cid, offset))
            write_uint64(rec, self.bio.tell() - chunk_end)
            write_string(rec, self.compression)
            write_uint64(rec, len(compressed))
            write_uint64(rec, self.chunk.bio.tell())
            self.chunks.append(rec)
            self.chunk = PendingChunk(2 ** 63 - 1, 0, BytesIO(), {})
            self._index = []

    class BulkWriter(Writer):
        """rosbags Writer whose MCAP storage accepts blocks of messages."""

        STORAGE_PLUGINS = {StoragePlugin.MCAP: _BulkMcapWriter}

        def write_block(self, connections: Sequence, conn_index: NDArray, log_ns: NDArray,
                        src: NDArray, start: NDArray, plen: NDArray) -> None:
            """Write messages; ``conn_index`` selects from ``connections``."""
            ids = np.array([c.id for c in connections], dtype=np.int64)[conn_index]
            self.storage.write_block(ids, log_ns, src, start, plen)
            for k, cnt in zip(*np.unique(conn_index, return_counts=True)):
                self.counts[connections[int(k)].id] += int(cnt)
            if len(log_ns):
                self.min_timestamp = min(int(np.min(log_ns)), self.min_timestamp)
                self.max_timestamp = max(int(np.max(log_ns)), self.max_timestamp)

    return BulkWriter


class BagWriter:
    """
    Write an MCAP rosbag2 bag atomically: a temporary directory renamed at the end.

    Use as a context manager. On an exception nothing remains at ``path``. Messages are
    added in blocks: :meth:`write_rows` (fixed-size CDR records) or :meth:`write_mixed`.

    Parameters
    ----------
    path : str
        Bag directory to create; must not exist.
    topics : sequence of (topic, msgtype)
        Connections, in this order.

    """

    def __init__(self, path: str, topics: Sequence[Tuple[str, str]]) -> None:
        self.path = os.path.abspath(path)
        if os.path.lexists(self.path):
            raise InputError(f'{path} exists already; remove it or choose another --out')
        parent = os.path.dirname(self.path)
        try:
            os.makedirs(parent, exist_ok=True)
            self._tmp = tempfile.mkdtemp(prefix='.' + os.path.basename(self.path) + '.',
                                         suffix='.partial', dir=parent)
        except OSError as exc:
            raise InputError(f'cannot create {path}: {exc.strerror}') from None
        self._topics = list(topics)
        self._writer = None
        self.connections: list = []
        self.counts = {t: 0 for t, _ in self._topics}

    def __enter__(self) -> 'BagWriter':
        from rosbags.rosbag2 import StoragePlugin
        store = typestore()
        cls = _bulk_writer_class()
        self._writer = cls(os.path.join(self._tmp, os.path.basename(self.path)), version=9,
                           storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
            for topic, msgtype in self._topics:
                self.connections.append(self._writer.add_connection(
                    topic, msgtype, typestore=store, offered_qos_profiles=[_reliable_qos()]))
        except BaseException:
            self._cleanup()
            raise
        return self

    def write_rows(self, topic: str, log_ns: NDArray, rows: NDArray) -> None:
        """Write fixed-size records of one topic at the given log times [ns]."""
        k = [t for t, _ in self._topics].index(topic)
        rows = np.ascontiguousarray(rows, dtype=np.uint8)
        n, width = rows.shape
        self._writer.write_block(self.connections, np.full(n, k), np.asarray(log_ns),
                                 rows.ravel(), np.arange(n, dtype=np.int64) * width,
                                 np.full(n, width))
        self.counts[topic] += n

    def write_mixed(self, topic_index: NDArray, log_ns: NDArray, src: NDArray,
                    start: NDArray, plen: NDArray) -> None:
        """
        Write messages of several topics in the given order.

        ``topic_index`` indexes ``topics``; message i is ``src[start[i]:][:plen[i]]``.
        """
        self._writer.write_block(self.connections, np.asarray(topic_index), log_ns,
                                 src, start, plen)
        for k, cnt in zip(*np.unique(topic_index, return_counts=True)):
            self.counts[self._topics[int(k)][0]] += int(cnt)

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            try:
                self._writer.close()
                os.rename(os.path.join(self._tmp, os.path.basename(self.path)), self.path)
            except OSError as err:
                self._cleanup()
                raise InputError(f'cannot write {self.path}: {err.strerror}') from None
            except BaseException:
                self._cleanup()
                raise
            self._cleanup()
        else:
            self._cleanup()

    def _cleanup(self) -> None:
        if self._writer is not None and self._writer.storage is not None:
            try:
                self._writer.storage.abort()
            except OSError:
                pass
            self._writer.storage = None
        shutil.rmtree(self._tmp, ignore_errors=True)


def _reliable_qos():
    """Offered QoS recorded in the bag: RELIABLE, KEEP_LAST 1000, VOLATILE."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    unspecified = QosTime(sec=0, nsec=0)      # rmw: use the default (infinite) duration
    return Qos(history=QosHistory.KEEP_LAST, depth=1000,
               reliability=QosReliability.RELIABLE, durability=QosDurability.VOLATILE,
               deadline=unspecified, lifespan=unspecified,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=unspecified,
               avoid_ros_namespace_conventions=False)


def seconds_to_ns(t: NDArray) -> NDArray:
    """
    Return float seconds as the nearest integer nanoseconds, elementwise.

    Whole seconds are split off first, as :func:`tirecav_ros.conversions.seconds_to_ns`
    does, so large times keep nanosecond resolution.
    """
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)):
        raise InputError('stamp: non-finite time')
    whole = np.floor(t)
    return whole.astype(np.int64) * NS_PER_S + np.round((t - whole) * NS_PER_S).astype(
        np.int64)


def write_input_bag(path: str, stamp_ns: NDArray, road: NDArray, *,
                    hub: Optional[NDArray] = None, wheel_angle: Optional[NDArray] = None,
                    write_hub: bool = True, wheel_joint: str = 'wheel_joint',
                    frame_id: str = '') -> Dict[str, int]:
    """
    Write an input bag for the node or :func:`replay`.

    For every sample ``i`` the bag holds, at log time = header stamp = ``stamp_ns[i]``,
    in this order: ``hub_displacement`` (if written), ``joint_states`` (if a wheel angle
    is given), ``road_height``. So the hub and angle of a sample are known when its road
    message arrives.

    Parameters
    ----------
    path : str
        Bag directory to create (must not exist).
    stamp_ns : array_like of int, shape (N,)
        Stamps [ns], strictly increasing, >= 0.
    road : array_like, shape (N,)
        Road elevation z_r [m].
    hub : array_like, shape (N,), optional
        Hub vertical displacement z_h [m]; zero if not given and ``write_hub``.
    wheel_angle : array_like, shape (N,), optional
        Wheel angle phi [rad]; no ``joint_states`` topic if not given.
    write_hub : bool
        Write the ``hub_displacement`` topic.
    wheel_joint : str
        Joint name in ``joint_states``.
    frame_id : str
        Header frame of the input messages.

    Returns
    -------
    dict
        Message count per topic.

    """
    stamps = np.asarray(stamp_ns, dtype=np.int64)
    z = np.asarray(road, dtype=float)
    n = stamps.size
    if n == 0:
        raise InputError('write_input_bag: no samples')
    if stamps.ndim != 1 or z.shape != (n,):
        raise InputError(f'write_input_bag: road has shape {z.shape}, expected ({n},)')
    if stamps[0] < 0 or np.any(np.diff(stamps) <= 0):
        raise InputError('write_input_bag: stamps must be >= 0 and strictly increasing')
    arrays = {'road': z}
    if hub is not None:
        arrays['hub'] = np.asarray(hub, dtype=float)
        write_hub = True
    elif write_hub:
        arrays['hub'] = np.zeros(n)
    if wheel_angle is not None:
        arrays['angle'] = np.asarray(wheel_angle, dtype=float)
    for name, a in arrays.items():
        if a.shape != (n,):
            raise InputError(f'write_input_bag: {name} has shape {a.shape}, expected ({n},)')
        if not np.all(np.isfinite(a)):
            raise InputError(f'write_input_bag: {name} has non-finite values')
    topics, parts = [], []
    xyz = np.zeros((n, 3))
    if 'hub' in arrays:
        xyz[:, 2] = arrays['hub']
        topics.append((HUB_TOPIC, VECTOR3_STAMPED))
        parts.append(encode_point_stamped(stamps, xyz, frame_id))
    if 'angle' in arrays:
        topics.append((JOINT_TOPIC, JOINT_STATE))
        parts.append(encode_joint_state(stamps, arrays['angle'], wheel_joint, frame_id))
    xyz = np.zeros((n, 3))
    xyz[:, 2] = z
    topics.append((ROAD_TOPIC, POINT_STAMPED))
    parts.append(encode_point_stamped(stamps, xyz, frame_id))
    with BagWriter(path, topics) as bag:
        _write_interleaved(bag, stamps, parts)
    return dict(bag.counts)


def _write_interleaved(bag: BagWriter, log_ns: NDArray, parts: List[NDArray],
                       block: int = 20000) -> None:
    """Write per-sample groups ``parts[0][i], parts[1][i], ...`` in blocks."""
    k = len(parts)
    widths = np.array([p.shape[1] for p in parts], dtype=np.int64)
    n = log_ns.size
    for lo in range(0, n, block):
        hi = min(n, lo + block)
        m = hi - lo
        payload = np.concatenate([p[lo:hi] for p in parts], axis=1).ravel()
        plen = np.tile(widths, m)
        bag.write_mixed(np.tile(np.arange(k), m), np.repeat(log_ns[lo:hi], k), payload,
                        np.cumsum(plen) - plen, plen)


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RawBlock:
    """
    Messages of one topic from one stretch of a bag, as raw CDR records.

    Attributes
    ----------
    topic, msgtype : str
        Topic and type.
    log_ns : ndarray of int64
        Log (receive) times [ns].
    order : ndarray of int64
        Global position of each message in bag order (log time, then file order).
    data : ndarray of uint8
        Concatenated records.
    start, length : ndarray of int64
        Where each record lies in ``data``.

    """

    topic: str
    msgtype: str
    log_ns: NDArray
    order: NDArray
    data: NDArray
    start: NDArray
    length: NDArray


class BagReader:
    """
    Stream the messages of chosen topics of a bag, in blocks.

    Opens directories (metadata.yaml) and single ``.mcap`` / ``.db3`` files. Every
    failure to read (missing, truncated, corrupt file) is an InputError.

    Parameters
    ----------
    path : str
        Bag directory or storage file.

    """

    def __init__(self, path: str) -> None:
        self.path = path
        self._reader = None

    def __enter__(self) -> 'BagReader':
        from rosbags.rosbag2 import Reader
        from rosbags.rosbag2.errors import ReaderError
        if not os.path.exists(self.path):
            raise InputError(f'{self.path}: no such bag')
        try:
            self._reader = Reader(self.path)
            self._reader.open()
        except (ReaderError, FileNotFoundError) as exc:
            self._reader = None
            raise InputError(f'{self.path}: not a readable rosbag2 bag: {exc}') from None
        except _READ_ERRORS as exc:
            self._reader = None
            raise InputError(f'{self.path}: corrupt or truncated bag: {exc}') from None
        return self

    def __exit__(self, *exc) -> None:
        if self._reader is not None:
            try:
                self._reader.close()
            except _READ_ERRORS:
                pass
            self._reader = None

    @property
    def topics(self) -> Dict[str, Tuple[str, int]]:
        """Map of topic to ``(msgtype, message count)``."""
        out: Dict[str, Tuple[str, int]] = {}
        for c in self._reader.connections:
            typ, cnt = out.get(c.topic, (c.msgtype, 0))
            out[c.topic] = (typ, cnt + c.msgcount)
        return out

    def check_topics(self, required: Sequence[str], optional: Sequence[str] = ()) -> None:
        """Raise InputError for a missing required topic or a topic of the wrong type."""
        topics = self.topics
        for topic in required:
            if topic not in topics:
                have = ', '.join(sorted(topics)) or 'none'
                raise InputError(f'{self.path}: no {topic} topic (topics: {have})')
            if topics[topic][1] == 0:
                raise InputError(f'{self.path}: the {topic} topic has no messages')
        for topic in list(required) + list(optional):
            if topic in topics and topics[topic][0] != TOPIC_TYPES[topic]:
                raise InputError(f'{self.path}: {topic} has type {topics[topic][0]}, '
                                 f'expected {TOPIC_TYPES[topic]}')

    def _mcap_storages(self) -> Optional[list]:
        """Return the MCAP storages if every one can be read through its indexes."""
        from rosbags.rosbag2.reader import DirectoryReader
        from rosbags.rosbag2.storage_mcap import McapReader
        storage = self._reader.storage
        if isinstance(storage, McapReader):
            storages = [storage]
        elif isinstance(storage, DirectoryReader):
            if storage.metadata.compression_mode == 'message':
                return None
            storages = list(storage.storages)
        else:
            return None
        if not all(isinstance(s, McapReader) and s.chunks for s in storages):
            return None
        return storages

    def blocks(self, topics: Sequence[str]) -> Iterator[Dict[str, RawBlock]]:
        """
        Yield the messages of ``topics`` block by block, in bag order.

        Each block maps topic -> :class:`RawBlock`; the ``order`` keys increase over the
        whole stream, so blocks can be merged by them.
        """
        from rosbags.rosbag2.errors import ReaderError
        try:
            storages = self._mcap_storages()
            if storages is not None:
                yield from self._mcap_blocks(storages, topics)
            else:
                yield from self._generic_blocks(topics)
        except ReaderError as exc:
            raise InputError(f'{self.path}: corrupt or truncated bag: {exc}') from None
        except _READ_ERRORS as exc:
            raise InputError(f'{self.path}: corrupt or truncated bag: '
                             f'{type(exc).__name__}: {exc}') from None

    def _mcap_blocks(self, storages: list, topics: Sequence[str]) -> Iterator[dict]:
        from rosbags.rosbag2.storage_mcap import decompress
        counter = 0
        for storage in storages:
            bio = storage.bio
            wanted = {c.id: c for c in storage.connections if c.topic in topics}
            if not wanted:
                continue
            chunks = sorted(storage.chunks, key=lambda c: (c.message_start_time,
                                                           c.chunk_start_offset))
            overlap = any(a.message_end_time > b.message_start_time
                          for a, b in zip(chunks[:-1], chunks[1:]))
            if overlap:
                # Chunks overlap in time: bag order needs a merge across chunks.
                yield from self._generic_blocks(topics)
                return
            for chunk in chunks:
                ids = [cid for cid in chunk.message_index_offsets if cid in wanted]
                if not ids:
                    continue
                bio.seek(chunk.chunk_start_offset + 9 + 24)
                (crc,) = struct.unpack('<I', _read_exact(bio, 4))
                bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
                raw = decompress(_read_exact(bio, chunk.compressed_size), chunk.compression,
                                 chunk.uncompressed_size, crc)
                buf = np.frombuffer(raw, dtype=np.uint8)
                parts = []
                for cid in ids:
                    bio.seek(chunk.message_index_offsets[cid])
                    head = _read_exact(bio, 15)
                    op, _, ch, size = struct.unpack('<BQHI', head)
                    if op != 0x07 or ch != cid or size % 16:
                        raise InputError(f'{self.path}: corrupt MCAP message index')
                    pairs = np.frombuffer(_read_exact(bio, size), dtype='<u8').reshape(-1, 2)
                    parts.append((cid, pairs[:, 0].astype(np.int64),
                                  pairs[:, 1].astype(np.int64)))
                block = {}
                lens = []
                for cid, ts, offs in parts:
                    if offs.size and (offs.max() + _MCAP_HEADER > buf.size or offs.min() < 0):
                        raise InputError(f'{self.path}: MCAP index points outside its chunk')
                    rec = _records_view(buf, offs)
                    length = rec['len'].astype(np.int64)
                    if (np.any(rec['op'] != 5) or np.any(rec['ch'] != cid)
                            or np.any(rec['log'].astype(np.int64) != ts)
                            or np.any(length < 22) or np.any(offs + 9 + length > buf.size)):
                        raise InputError(f'{self.path}: corrupt MCAP chunk (index and '
                                         'records disagree)')
                    lens.append(length)
                # Bag order in a chunk: by log time, then by position (rosbags' order).
                off_all = np.concatenate([p[2] for p in parts])
                ts_all = np.concatenate([p[1] for p in parts])
                perm = np.argsort(off_all, kind='stable')
                if np.any(np.diff(ts_all[perm]) < 0):
                    perm = np.lexsort((off_all, ts_all))
                order = np.empty(off_all.size, dtype=np.int64)
                order[perm] = counter + np.arange(off_all.size, dtype=np.int64)
                counter += off_all.size
                k = 0
                for (cid, ts, offs), length in zip(parts, lens):
                    conn = wanted[cid]
                    sub = order[k:k + ts.size]
                    k += ts.size
                    srt = np.argsort(sub, kind='stable') if np.any(np.diff(sub) < 0) else None
                    if srt is not None:
                        ts, offs, length, sub = ts[srt], offs[srt], length[srt], sub[srt]
                    block[conn.topic] = RawBlock(conn.topic, conn.msgtype, ts, sub, buf,
                                                 offs + _MCAP_HEADER, length - 22)
                yield block

    def _generic_blocks(self, topics: Sequence[str], block: int = 50000) -> Iterator[dict]:
        conns = [c for c in self._reader.connections if c.topic in topics]
        if not conns:
            return
        counter = 0
        pending: Dict[str, list] = {}

        def flush() -> dict:
            out = {}
            for topic, items in pending.items():
                datas = [d for _, _, d in items]
                lengths = np.array([len(d) for d in datas], dtype=np.int64)
                data = np.frombuffer(b''.join(datas), dtype=np.uint8)
                out[topic] = RawBlock(topic, _type_of(conns, topic),
                                      np.array([t for _, t, _ in items], dtype=np.int64),
                                      np.array([o for o, _, _ in items], dtype=np.int64),
                                      data, np.cumsum(lengths) - lengths, lengths)
            pending.clear()
            return out

        count = 0
        for conn, timestamp, data in self._reader.messages(connections=conns):
            pending.setdefault(conn.topic, []).append((counter, timestamp, bytes(data)))
            counter += 1
            count += 1
            if count >= block:
                yield flush()
                count = 0
        if pending:
            yield flush()


def _type_of(conns: list, topic: str) -> str:
    return next(c.msgtype for c in conns if c.topic == topic)


def _read_exact(bio, size: int) -> bytes:
    data = bio.read(size)
    if len(data) != size:
        raise InputError('bag file ends early (truncated)')
    return data


def block_rows(block: RawBlock) -> Iterator[Tuple[NDArray, NDArray]]:
    """Yield ``(selection, rows)`` groups of equal-length records of a block."""
    lengths = block.length
    for length in np.unique(lengths):
        sel = np.flatnonzero(lengths == length)
        yield sel, _take(block.data, block.start[sel], int(length))


# ---------------------------------------------------------------------- replay inputs


@dataclass(frozen=True)
class TopicSeries:
    """
    Decoded samples of one input topic, in bag order.

    Attributes
    ----------
    stamp_ns : ndarray of int64
        Header stamps [ns] (empty where not kept).
    value : ndarray of float64
        ``point.z``, ``vector.z`` or the joint position (NaN if the joint is absent).
    order : ndarray of int64
        Position in bag order.
    log_ns : ndarray of int64
        Log times [ns] (empty where not kept).

    """

    stamp_ns: NDArray
    value: NDArray
    order: NDArray
    log_ns: NDArray

    @property
    def count(self) -> int:
        """Return the number of messages."""
        return int(self.value.size)


@dataclass(frozen=True)
class BagInputs:
    """
    The inputs of a bag as the node would see them, one row per road_height message.

    Attributes
    ----------
    stamp_ns : ndarray of int64
        Road message stamps [ns].
    log_ns : ndarray of int64
        Road message log times [ns].
    road : ndarray
        z_r [m] (may hold non-finite values: the simulator rejects those samples).
    hub : ndarray
        Latest finite hub displacement before each road message in bag order [m]
        (0 before the first).
    wheel_angle : ndarray
        Latest finite wheel angle before each road message [rad] (0 before the first).
    order : ndarray of int64
        Bag-order position of each road message.
    counts : dict
        Messages per input topic, and ``hub_nonfinite``, ``joint_nonfinite``,
        ``joint_missing`` (JointState messages without the wheel joint), all ignored
        as the node ignores them.
    fallback : int
        Messages decoded through rosbags' per-message path.

    """

    stamp_ns: NDArray
    log_ns: NDArray
    road: NDArray
    hub: NDArray
    wheel_angle: NDArray
    order: NDArray
    counts: Dict[str, int]
    fallback: int

    def time_s(self) -> NDArray:
        """Return the road times [s] relative to the first road stamp, as the node does."""
        return (self.stamp_ns - self.stamp_ns[0]) / NS_PER_S


def _decode_block(block: RawBlock, joint: str, store) -> Tuple[NDArray, NDArray, int]:
    n = block.log_ns.size
    stamps = np.zeros(n, dtype=np.int64)
    values = np.zeros(n)
    slow = 0
    for sel, rows in block_rows(block):
        s, v, fb = decode_records(block.msgtype, rows, joint, store)
        stamps[sel] = s
        values[sel] = v
        slow += int(fb.sum())
    return stamps, values, slow


def read_inputs(path: str, wheel_joint: str = 'wheel_joint') -> BagInputs:
    """
    Read the input topics of a bag and align them to the road messages.

    The hub displacement and wheel angle of a road sample are the latest finite ones
    that precede it in bag order, exactly what a node fed by a player in that order
    holds when the road message arrives (non-finite values and JointState messages
    without ``wheel_joint`` are skipped, as the node skips them).

    Parameters
    ----------
    path : str
        Bag directory or file.
    wheel_joint : str
        Joint name read from ``joint_states``.

    Returns
    -------
    BagInputs
        Aligned inputs.

    Raises
    ------
    InputError
        Unreadable, truncated or corrupt bag, no ``road_height`` messages, or a topic
        of the wrong type.

    """
    store = typestore()
    series: Dict[str, List[Tuple[NDArray, ...]]] = {t: [] for t in INPUT_TOPICS}
    fallback = 0
    with BagReader(path) as bag:
        bag.check_topics([ROAD_TOPIC], [HUB_TOPIC, JOINT_TOPIC])
        for block in bag.blocks(INPUT_TOPICS):
            for topic, raw in block.items():
                stamps, values, slow = _decode_block(raw, wheel_joint, store)
                fallback += slow
                if topic == ROAD_TOPIC:
                    series[topic].append((stamps, values, raw.order, raw.log_ns))
                else:           # only the value and the bag order are needed
                    series[topic].append((values, raw.order))
    merged = {}
    none = np.zeros(0, dtype=np.int64)
    for topic, parts in series.items():
        width = 4 if topic == ROAD_TOPIC else 2
        cols = [np.concatenate([p[i] for p in parts]) if parts else none
                for i in range(width)]
        parts.clear()
        if topic == ROAD_TOPIC:
            merged[topic] = TopicSeries(cols[0], cols[1].astype(float), cols[2], cols[3])
        else:           # hub and joint: stamps and log times are not kept
            merged[topic] = TopicSeries(none, cols[0].astype(float), cols[1], none)
    road = merged[ROAD_TOPIC]
    if road.count == 0:
        raise InputError(f'{path}: the {ROAD_TOPIC} topic has no messages')
    counts = {t: merged[t].count for t in INPUT_TOPICS}
    hub = merged[HUB_TOPIC]
    joint = merged[JOINT_TOPIC]
    hub_ok = np.isfinite(hub.value)
    joint_missing = np.isnan(joint.value)
    joint_ok = np.isfinite(joint.value)
    counts['hub_nonfinite'] = int((~hub_ok).sum())
    counts['joint_missing'] = int(joint_missing.sum())
    counts['joint_nonfinite'] = int((~joint_ok & ~joint_missing).sum())
    return BagInputs(
        stamp_ns=road.stamp_ns, log_ns=road.log_ns, road=road.value,
        hub=_latest(hub.order[hub_ok], hub.value[hub_ok], road.order),
        wheel_angle=_latest(joint.order[joint_ok], joint.value[joint_ok], road.order),
        order=road.order, counts=counts, fallback=fallback)


def _latest(order: NDArray, value: NDArray, at: NDArray) -> NDArray:
    """Value of the last sample with ``order < at`` (0 before the first)."""
    if order.size == 0:
        return np.zeros(at.size)
    k = np.searchsorted(order, at, side='left') - 1
    out = np.where(k >= 0, value[np.maximum(k, 0)], 0.0)
    return out


# ---------------------------------------------------------------------- output bags


def write_output_bag(in_path: str, out_path: str, inputs: BagInputs, accepted: NDArray,
                     wrench: NDArray, frame_id: str = 'wheel_hub') -> Dict[str, int]:
    """
    Write the replay output: ``spindle_wrench`` plus copies of the input topics.

    The input messages are copied byte for byte, in bag order, at their log times;
    each wrench follows the road message it answers, with that message's stamp and log
    time. The input bag is read a second time, block by block, so memory stays bounded.

    Parameters
    ----------
    in_path : str
        The input bag.
    out_path : str
        Output bag directory (must not exist; written atomically).
    inputs : BagInputs
        From :func:`read_inputs` of ``in_path``.
    accepted : ndarray of bool, shape (N,)
        Road samples that produce a wrench (rejected samples produce none).
    wrench : ndarray, shape (N, 6)
        Wrench of each road sample [N, N m] (rows of rejected samples ignored).
    frame_id : str
        frame_id of the wrench messages.

    Returns
    -------
    dict
        Message count per topic written.

    """
    accepted = np.asarray(accepted, dtype=bool)
    w = np.asarray(wrench, dtype=float)
    if not np.all(np.isfinite(w[accepted])):
        raise InputError('write_output_bag: non-finite wrench in an accepted sample')
    rows_of = np.flatnonzero(accepted)
    worder = inputs.order[accepted]
    wlog = inputs.log_ns[accepted]
    with BagReader(in_path) as bag:
        present = [t for t in INPUT_TOPICS if t in bag.topics]
        topics = [(t, TOPIC_TYPES[t]) for t in present] + [(WRENCH_TOPIC, WRENCH_STAMPED)]
        kw = len(topics) - 1
        with BagWriter(out_path, topics) as out:
            done = 0
            for block in bag.blocks(present):
                parts = [(present.index(t), b) for t, b in block.items()]
                last = max(int(b.order.max()) for _, b in parts if b.order.size)
                hi = int(np.searchsorted(worder, last, side='right'))
                sel = slice(done, hi)
                done = hi
                # Encode only this block's wrenches: memory stays bounded by a chunk.
                idx = rows_of[sel]
                wrows = encode_wrench_stamped(inputs.stamp_ns[idx], w[idx], frame_id)
                _write_merged(out, parts, kw, worder[sel], wlog[sel], wrows,
                              wrows.shape[1])
            if done != worder.size:
                raise InputError(f'{in_path}: changed while it was read')
        return dict(out.counts)


def _write_merged(out: BagWriter, parts: list, kw: int, worder: NDArray, wlog: NDArray,
                  wrows: NDArray, width: int) -> None:
    """Write one block of input copies and wrenches merged in bag order."""
    # Blocks of one MCAP chunk share its buffer: put each buffer into ``src`` once.
    bufs: list = []
    where: Dict[int, int] = {}
    size = 0
    for _, b in parts:
        if id(b.data) not in where:
            where[id(b.data)] = size
            bufs.append(b.data)
            size += b.data.size
    keys = [2 * b.order for _, b in parts] + [2 * worder + 1]   # wrench after its road
    logs = [b.log_ns for _, b in parts] + [wlog]
    index = [np.full(b.order.size, k) for k, b in parts] + [np.full(worder.size, kw)]
    starts = [b.start + where[id(b.data)] for _, b in parts]
    starts.append(size + np.arange(worder.size, dtype=np.int64) * width)
    lens = [b.length for _, b in parts] + [np.full(worder.size, width, dtype=np.int64)]
    src = np.concatenate(bufs + [wrows.ravel()])
    perm = np.argsort(np.concatenate(keys), kind='stable')
    start = np.concatenate(starts)[perm]
    length = np.concatenate(lens)[perm]
    out.write_mixed(np.concatenate(index)[perm], np.concatenate(logs)[perm], src, start,
                    length)


def read_wrenches(path: str) -> Tuple[NDArray, NDArray, NDArray]:
    """
    Read the ``spindle_wrench`` topic of a bag.

    Returns
    -------
    stamp_ns : ndarray of int64
        Header stamps [ns].
    wrench : ndarray, shape (N, 6)
        ``(fx, fy, fz, mx, my, mz)`` [N, N m].
    log_ns : ndarray of int64
        Log times [ns].

    """
    store = typestore()
    stamps, values, logs = [], [], []
    with BagReader(path) as bag:
        bag.check_topics([WRENCH_TOPIC])
        for block in bag.blocks([WRENCH_TOPIC]):
            raw = block.get(WRENCH_TOPIC)
            if raw is None:
                continue
            s = np.zeros(raw.log_ns.size, dtype=np.int64)
            v = np.zeros((raw.log_ns.size, 6))
            for sel, rows in block_rows(raw):
                s[sel], v[sel], _ = decode_records(WRENCH_STAMPED, rows, store=store)
            stamps.append(s)
            values.append(v)
            logs.append(raw.log_ns)
    if not stamps:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 6)), np.zeros(0, dtype=np.int64)
    return np.concatenate(stamps), np.concatenate(values), np.concatenate(logs)


def record_digest(path: str, topics: Sequence[str] = (WRENCH_TOPIC,)) -> str:
    """Return a SHA-256 over the log times and raw records of ``topics``, in bag order."""
    import hashlib
    h = hashlib.sha256()
    with BagReader(path) as bag:
        for block in bag.blocks(list(topics)):
            merged = sorted(((int(o), t, i) for t, b in block.items()
                             for i, o in enumerate(b.order)))
            for _, topic, i in merged:
                b = block[topic]
                h.update(topic.encode())
                h.update(int(b.log_ns[i]).to_bytes(8, 'little', signed=True))
                h.update(b.data[b.start[i]:b.start[i] + b.length[i]].tobytes())
    return h.hexdigest()
