"""
Streaming reads of rosbag2 bags: the raw CDR records of chosen topics, block by block.

:class:`BagReader` opens a bag directory (``metadata.yaml``) or a single ``.mcap`` /
``.db3`` file with rosbags and yields the messages of the topics asked for in blocks
(:class:`RawBlock`), in bag order: by log time, then by position in the file. Topics are
named by their absolute names (:func:`tirecav_ros.names.bag_name`).

MCAP files are read one chunk at a time: memory holds one chunk (about 1 MiB) of raw
records plus the block's index arrays, never the whole bag. A chunk is located through
the chunk index of the summary; its messages through its message-index records or, when
the file has none (a writer may leave them out: they are optional in MCAP), by scanning
the records of the decompressed chunk. Files without a chunk index, with chunks that
overlap in time, sqlite3 bags and per-message-compressed bags go through rosbags' own
reader, one message at a time.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
import struct
from types import MappingProxyType
from typing import Dict, Iterator, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import NDArray

from tirecav_core.errors import InputError
from tirecav_ros.mcap_writer import MESSAGE_HEADER_SIZE, MESSAGE_RECORD, spacing, take_rows
from tirecav_ros.names import bag_name

_READ_ERRORS = (OSError, EOFError, ValueError, KeyError, IndexError, TypeError,
                AttributeError, struct.error, AssertionError, UnicodeDecodeError)
_OP_MESSAGE = 0x05
_OP_MESSAGE_INDEX = 0x07


def _records_view(buf: NDArray, offs: NDArray) -> NDArray:
    """Return the MCAP Message record headers at ``offs`` in ``buf``, as a structured array."""
    step = spacing(offs)
    if step is not None and step >= MESSAGE_HEADER_SIZE and offs.size:
        return np.ndarray(shape=(offs.size,), dtype=MESSAGE_RECORD, buffer=buf,
                          offset=int(offs[0]), strides=(step,))
    raw = np.ascontiguousarray(buf[offs[:, None] + np.arange(MESSAGE_HEADER_SIZE)])
    return raw.view(MESSAGE_RECORD).ravel()


def _scan_chunk(raw: bytes, wanted: Dict[int, object]) -> List[Tuple[int, NDArray, NDArray]]:
    """
    Return ``(channel id, log times, record offsets)`` of the wanted messages of a chunk.

    For chunks without message-index records: the records of the decompressed chunk are
    walked one by one (opcode, uint64 length, body), as an MCAP reader without an index
    does; a record that runs past the chunk is corruption.
    """
    found: Dict[int, Tuple[list, list]] = {}
    pos, end = 0, len(raw)
    while pos < end:
        if pos + 9 > end:
            raise InputError('corrupt MCAP chunk (a record header runs past its end)')
        op, length = struct.unpack_from('<BQ', raw, pos)
        if pos + 9 + length > end:
            raise InputError('corrupt MCAP chunk (a record runs past its end)')
        if op == _OP_MESSAGE and length >= 22:
            (cid,) = struct.unpack_from('<H', raw, pos + 9)
            if cid in wanted:
                (log,) = struct.unpack_from('<Q', raw, pos + 15)
                ts, offs = found.setdefault(cid, ([], []))
                ts.append(log)
                offs.append(pos)
        pos += 9 + length
    return [(cid, np.array(ts, dtype=np.uint64).astype(np.int64),
             np.array(offs, dtype=np.int64)) for cid, (ts, offs) in found.items()]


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
        """Map of absolute topic name to ``(msgtype, message count)``."""
        out: Dict[str, Tuple[str, int]] = {}
        for c in self._reader.connections:
            name = bag_name(c.topic)
            typ, cnt = out.get(name, (c.msgtype, 0))
            out[name] = (typ, cnt + c.msgcount)
        return out

    def check_topics(self, required: Mapping[str, str],
                     optional: Mapping[str, str] = MappingProxyType({})) -> None:
        """
        Raise InputError for a missing required topic or a topic of the wrong type.

        Parameters
        ----------
        required, optional : mapping
            Absolute topic name -> expected message type.

        """
        topics = self.topics
        have = ', '.join(sorted(topics)) or 'none'
        for topic in required:
            if topic not in topics:
                raise InputError(f'{self.path}: no {topic} topic (topics: {have}); '
                                 'choose the names with --namespace / --remap')
        for topic, msgtype in list(required.items()) + list(optional.items()):
            if topic in topics and topics[topic][0] != msgtype:
                raise InputError(f'{self.path}: {topic} has type {topics[topic][0]}, '
                                 f'expected {msgtype}')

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

        Each block maps absolute topic name -> :class:`RawBlock`; the ``order`` keys
        increase over the whole stream, so blocks can be merged by them.
        """
        from rosbags.rosbag2.errors import ReaderError
        try:
            storages = self._mcap_storages()
            if storages is not None:
                yield from self._mcap_blocks(storages, topics)
            else:
                yield from self._generic_blocks(topics)
        except InputError as exc:
            raise InputError(f'{self.path}: {exc}') from None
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
            wanted = {c.id: c for c in storage.connections if bag_name(c.topic) in topics}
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
                indexed = bool(chunk.message_index_offsets)
                ids = [cid for cid in chunk.message_index_offsets if cid in wanted]
                if indexed and not ids:
                    continue
                bio.seek(chunk.chunk_start_offset + 9 + 24)
                (crc,) = struct.unpack('<I', _read_exact(bio, 4))
                bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
                raw = decompress(_read_exact(bio, chunk.compressed_size), chunk.compression,
                                 chunk.uncompressed_size, crc)
                buf = np.frombuffer(raw, dtype=np.uint8)
                parts = [] if indexed else _scan_chunk(raw, wanted)
                for cid in ids:
                    bio.seek(chunk.message_index_offsets[cid])
                    head = _read_exact(bio, 15)
                    op, _, ch, size = struct.unpack('<BQHI', head)
                    if op != _OP_MESSAGE_INDEX or ch != cid or size % 16:
                        raise InputError('corrupt MCAP message index')
                    pairs = np.frombuffer(_read_exact(bio, size), dtype='<u8').reshape(-1, 2)
                    parts.append((cid, pairs[:, 0].astype(np.int64),
                                  pairs[:, 1].astype(np.int64)))
                if not parts:
                    continue
                block: Dict[str, RawBlock] = {}
                lens = []
                for cid, ts, offs in parts:
                    if offs.size and (offs.max() + MESSAGE_HEADER_SIZE > buf.size
                                      or offs.min() < 0):
                        raise InputError('MCAP index points outside its chunk')
                    rec = _records_view(buf, offs)
                    length = rec['len'].astype(np.int64)
                    if (np.any(rec['op'] != _OP_MESSAGE) or np.any(rec['ch'] != cid)
                            or np.any(rec['log'].astype(np.int64) != ts)
                            or np.any(length < 22) or np.any(offs + 9 + length > buf.size)):
                        raise InputError('corrupt MCAP chunk (index and '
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
                    _add(block, RawBlock(bag_name(conn.topic), conn.msgtype, ts, sub, buf,
                                         offs + MESSAGE_HEADER_SIZE, length - 22))
                yield block

    def _generic_blocks(self, topics: Sequence[str], block: int = 50000) -> Iterator[dict]:
        conns = [c for c in self._reader.connections if bag_name(c.topic) in topics]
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
            pending.setdefault(bag_name(conn.topic), []).append((counter, timestamp,
                                                                 bytes(data)))
            counter += 1
            count += 1
            if count >= block:
                yield flush()
                count = 0
        if pending:
            yield flush()


def _type_of(conns: list, topic: str) -> str:
    return next(c.msgtype for c in conns if bag_name(c.topic) == topic)


def _add(block: Dict[str, RawBlock], raw: RawBlock) -> None:
    """Put ``raw`` into ``block``, merged in bag order with another connection's part."""
    old = block.get(raw.topic)
    if old is None:
        block[raw.topic] = raw
        return
    if old.data is not raw.data:
        raise InputError(f'{raw.topic}: two connections of one topic in different buffers')
    srt = np.argsort(np.concatenate([old.order, raw.order]), kind='stable')
    cat = [np.concatenate([getattr(old, f), getattr(raw, f)])[srt]
           for f in ('log_ns', 'order', 'start', 'length')]
    block[raw.topic] = RawBlock(raw.topic, raw.msgtype, cat[0], cat[1], raw.data, cat[2],
                                cat[3])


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
        yield sel, take_rows(block.data, block.start[sel], int(length))
