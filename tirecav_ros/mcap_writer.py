"""
MCAP rosbag2 writing in bulk: the records of many messages assembled with numpy.

:class:`BagWriter` writes a rosbag2 directory (version 9, ``metadata.yaml`` plus one
``.mcap`` file) atomically. It drives rosbags' :class:`rosbags.rosbag2.Writer` with a
subclass of its MCAP storage that accepts blocks of messages: the MCAP Message records
(opcode 0x05: channel id, sequence 0, log time, publish time = log time, payload) of a
block are built with strided numpy copies, and the chunks, message indexes and summary
are those rosbags writes, byte for byte (test/ros/test_bags.py), chunk closed at the first
record past :data:`CHUNK_LIMIT`. The subclass uses rosbags' storage internals
(``rosbags.rosbag2.storage_mcap``), so requirements.in bounds rosbags below 0.12 and
:func:`check_rosbags_version` refuses another minor release.

Metadata as ``ros2 bag record`` of ROS 2 Jazzy writes it: ``ros_distro: jazzy`` (in
``metadata.yaml`` and in the MCAP metadata record), and per topic the offered QoS of the
publisher as the ROS graph reports it (:func:`offered_qos`).
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import struct
import tempfile
from typing import List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import NDArray

from tirecav_core.errors import InputError
from tirecav_ros.cdr import typestore

#: Bytes of an MCAP Message record before its payload: opcode (1) + length (8) + channel,
#: sequence, log time, publish time (2 + 4 + 8 + 8).
MESSAGE_HEADER_SIZE = 31
#: rosbags closes a chunk once it exceeds this many bytes; the bulk path does the same.
CHUNK_LIMIT = 2 ** 20
#: The rosbags releases whose MCAP storage internals the bulk writer was checked against.
ROSBAGS_SUPPORTED = ((0, 11), (0, 12))       # [lower, upper) as (major, minor)
#: The distribution written into the metadata.
ROS_DISTRO = 'jazzy'
#: rmw's RMW_DURATION_INFINITE as rmw_time_t {sec, nsec}: what rmw_fastrtps reports for a
#: publisher's unset deadline, lifespan and liveliness lease (measured with rclpy's
#: ``get_publishers_info_by_topic`` on this build), and so what rosbag2 records.
DURATION_INFINITE = (9223372036, 854775807)

#: An MCAP Message record header as a numpy structured type (little-endian, packed).
MESSAGE_RECORD = np.dtype([('op', 'u1'), ('len', '<u8'), ('ch', '<u2'), ('seq', '<u4'),
                           ('log', '<u8'), ('pub', '<u8')])


def check_rosbags_version() -> None:
    """Raise InputError unless the installed rosbags is one the bulk writer supports."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        text = version('rosbags')
    except PackageNotFoundError:
        raise InputError('rosbags is not installed (pip install "rosbags>=0.11.9,<0.12")') \
            from None
    parts = tuple(int(p) for p in text.split('.')[:2] if p.isdigit())
    lo, hi = ROSBAGS_SUPPORTED
    if not lo <= parts < hi:
        raise InputError(f'rosbags {text} is not supported: the bag writer uses the MCAP '
                         'storage internals of rosbags 0.11 (install "rosbags>=0.11.9,<0.12")')


def spacing(start: NDArray) -> Optional[int]:
    """Return the common step of an arithmetic progression of offsets, else None."""
    if start.size < 2:
        return 0
    d = np.diff(start)
    step = int(d[0])
    return step if step > 0 and np.all(d == step) else None


def take_rows(src: NDArray, start: NDArray, length: int) -> NDArray:
    """Return rows ``src[start[i]:start[i] + length]``: a strided view when evenly spaced."""
    step = spacing(start)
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
    step = spacing(dest)
    if step is not None and step >= width and m:
        first = int(dest[0])
        np.lib.stride_tricks.as_strided(out[first:], shape=(m, width),
                                        strides=(max(step, 1), 1))[:] = rows
    else:
        out[dest[:, None] + np.arange(width)] = rows


_RECORD = np.dtype([('op', 'u1'), ('len', '<u8'), ('ch', '<u2'), ('seq', '<u4'),
                    ('log', '<u8'), ('pub', '<u8')])


def _mcap_records(cids: NDArray, log_ns: NDArray, src: NDArray, start: NDArray,
                  plen: NDArray) -> NDArray:
    """
    Build MCAP Message records (opcode 0x05); payload i is ``src[start[i]:][:plen[i]]``.

    Records are assembled per payload length (one per topic, normally) with strided
    copies, so the cost is that of copying the bytes once.
    """
    n = cids.size
    hdr = np.zeros(n, dtype=MESSAGE_RECORD)
    hdr['op'] = 5
    hdr['len'] = 22 + plen
    hdr['ch'] = cids
    hdr['log'] = log_ns
    hdr['pub'] = log_ns
    hbytes = hdr.view(np.uint8).reshape(n, MESSAGE_HEADER_SIZE)
    size = MESSAGE_HEADER_SIZE + plen
    dest = np.cumsum(size) - size
    out = np.empty(int(size.sum()), dtype=np.uint8)
    for length in np.unique(plen):
        sel = np.flatnonzero(plen == length)
        full = np.empty((sel.size, MESSAGE_HEADER_SIZE + int(length)), dtype=np.uint8)
        full[:, :MESSAGE_HEADER_SIZE] = hbytes[sel]
        full[:, MESSAGE_HEADER_SIZE:] = take_rows(src, start[sel], int(length))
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
            size = MESSAGE_HEADER_SIZE + plen
            i = 0
            n = cids.size
            while i < n:
                pos = self.chunk.bio.tell()
                ends = pos + np.cumsum(size[i:])
                # rosbags closes the chunk after the first message that crosses the limit.
                j = int(np.searchsorted(ends, CHUNK_LIMIT, side='right'))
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
                if self.chunk.bio.tell() > CHUNK_LIMIT:
                    self.close_chunk()

        def close(self, version: int, metadata: str) -> None:
            super().close(version, with_ros_distro(metadata))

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

        def close(self) -> None:
            """Close the storage; write metadata.yaml with the ROS 2 distribution."""
            super().close()
            self.metapath.write_text(with_ros_distro(self.metapath.read_text('utf-8')),
                                     'utf-8')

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
        try:
            check_rosbags_version()
        except InputError:
            self._cleanup()
            raise
        store = typestore()
        cls = _bulk_writer_class()
        self._writer = cls(os.path.join(self._tmp, os.path.basename(self.path)), version=9,
                           storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
            for topic, msgtype in self._topics:
                self.connections.append(self._writer.add_connection(
                    topic, msgtype, typestore=store, offered_qos_profiles=[offered_qos()]))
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


def offered_qos():
    """
    Return the offered QoS recorded for a topic, as rosbag2 records the node's publishers.

    The node and ``tirecav play`` publish RELIABLE, KEEP_LAST 1000, VOLATILE with the
    other policies at their defaults. ``ros2 bag record`` stores what the ROS graph reports
    of the publisher (``get_publishers_info_by_topic``), and rmw_fastrtps reports history
    UNKNOWN with depth 0 (history is not part of a DDS endpoint's discovery data) and the
    unset durations as :data:`DURATION_INFINITE`; measured on this build.
    """
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    infinite = QosTime(sec=DURATION_INFINITE[0], nsec=DURATION_INFINITE[1])
    return Qos(history=QosHistory.UNKNOWN, depth=0,
               reliability=QosReliability.RELIABLE, durability=QosDurability.VOLATILE,
               deadline=infinite, lifespan=infinite,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=infinite,
               avoid_ros_namespace_conventions=False)


def with_ros_distro(text: str) -> str:
    """Return rosbags' metadata text with the ``ros_distro`` that rosbag2 would write."""
    key = 'ros_distro: rosbags'
    if text.count(key) != 1:
        raise InputError('rosbags wrote metadata without its ros_distro entry: this rosbags '
                         'release is not supported (install "rosbags>=0.11.9,<0.12")')
    return text.replace(key, f'ros_distro: {ROS_DISTRO}')
