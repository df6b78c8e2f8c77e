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

A bag cut short (an MCAP file without its footer and summary, as a recorder that was
killed or lost power leaves it) cannot be opened through its summary. :class:`BagReader`
then reads its MCAP file(s) as a stream (:class:`mcap.stream_reader.StreamReader`, chunk
CRCs checked) up to the last complete chunk, and warns (:class:`TirecavWarning`) how many
messages and bytes were recovered. The messages of a chunk that was cut are lost with it
(its CRC cannot be checked and, compressed, it cannot be decoded): a file cut inside its
first chunk has no complete message and is an :class:`InputError`.
"""

from __future__ import annotations

from dataclasses import dataclass
import glob
import os
import struct
from types import MappingProxyType
from typing import Dict, Iterator, List, Mapping, Optional, Sequence, Tuple
import warnings

import numpy as np
from numpy.typing import NDArray

from tirecav_core.errors import InputError, TirecavWarning
from tirecav_ros.mcap_writer import MESSAGE_HEADER_SIZE, MESSAGE_RECORD, spacing, take_rows
from tirecav_ros.names import bag_name

_READ_ERRORS = (OSError, EOFError, ValueError, KeyError, IndexError, TypeError,
                AttributeError, struct.error, AssertionError, UnicodeDecodeError)
#: The magic bytes an MCAP file starts with (MCAP specification, version 0).
MCAP_MAGIC = b'\x89MCAP0\r\n'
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
            self._reader = _recover(self.path, f'not a readable rosbag2 bag: {exc}')
        except _READ_ERRORS as exc:
            self._reader = _recover(self.path, f'corrupt or truncated bag: {exc}')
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


@dataclass(frozen=True)
class RecoveredConnection:
    """A channel of a bag read as a stream (the fields of rosbags' Connection used here)."""

    id: int          # noqa: A003 - the name rosbags' Connection gives it
    topic: str
    msgtype: str
    msgcount: int


@dataclass(frozen=True)
class Recovery:
    """
    What was read of the MCAP files of a bag cut short.

    Attributes
    ----------
    messages : int
        Complete messages recovered.
    bytes_read, bytes_total : int
        Bytes up to the end of the last complete chunk, and the files' sizes [bytes].
    last_log_ns : int
        Log time of the last message recovered [ns].
    complete : bool
        Whether every file was read to its footer (nothing was cut).

    """

    messages: int
    bytes_read: int
    bytes_total: int
    last_log_ns: int
    complete: bool


class StreamedBag:
    """
    The complete messages of a bag's MCAP files read as a stream, behind rosbags' API.

    Offers what :class:`BagReader` uses of a rosbags ``Reader``: ``connections``,
    ``messages(connections=...)`` in bag order (log time, then file order) and ``close``;
    ``storage`` is None, so the generic block path reads it.
    """

    storage = None

    def __init__(self, files: Sequence[str]) -> None:
        from mcap.exceptions import McapError
        from mcap.records import Channel, Footer, Message, Schema
        from mcap.stream_reader import StreamReader
        schemas: Dict[Tuple[int, int], str] = {}
        channels: Dict[Tuple[int, int], Tuple[str, str]] = {}
        self._messages: List[Tuple[int, int, int, int, bytes]] = []
        read = total = 0
        complete = True
        for k, path in enumerate(files):
            size = os.path.getsize(path)
            total += size
            done, footer = 0, False
            with open(path, 'rb') as f:
                reader = StreamReader(f, validate_crcs=True)
                try:
                    for rec in reader.records:
                        if isinstance(rec, Schema):
                            schemas[(k, rec.id)] = rec.name
                        elif isinstance(rec, Channel):
                            channels[(k, rec.id)] = (rec.topic, rec.schema_id)
                        elif isinstance(rec, Message):
                            self._messages.append((rec.log_time, len(self._messages), k,
                                                   rec.channel_id, rec.data))
                        elif isinstance(rec, Footer):
                            footer = True
                        done = f.tell()
                except _READ_ERRORS + (McapError,):   # the end of what was written
                    pass
            complete = complete and footer
            read += done if not footer else size
        self._messages.sort(key=lambda m: (m[0], m[1]))
        ids: Dict[Tuple[int, int], int] = {}
        counts: Dict[int, int] = {}
        for _, _, k, cid, _ in self._messages:
            key = ids.setdefault((k, cid), len(ids))
            counts[key] = counts.get(key, 0) + 1
        self.connections = []
        for (k, cid), key in ids.items():
            topic, schema_id = channels.get((k, cid), (None, None))
            if topic is None or (k, schema_id) not in schemas:
                raise InputError(f'{files[k]}: message of channel {cid} without its channel '
                                 'or schema record')
            self.connections.append(RecoveredConnection(key, topic, schemas[(k, schema_id)],
                                                        counts[key]))
        self._ids = ids
        last = self._messages[-1][0] if self._messages else 0
        self.recovery = Recovery(len(self._messages), read, total, int(last), complete)

    def messages(self, connections: Sequence[RecoveredConnection] = ()):
        """Yield ``(connection, log time [ns], raw CDR)`` in bag order."""
        by_key = {c.id: c for c in self.connections}
        wanted = {c.id for c in connections} if connections else set(by_key)
        for log, _, k, cid, data in self._messages:
            key = self._ids[(k, cid)]
            if key in wanted:
                yield by_key[key], log, data

    def close(self) -> None:
        """Release the messages."""
        self._messages = []


def _mcap_files(path: str) -> List[str]:
    """Return the MCAP files of a bag directory (metadata order when readable) or file."""
    if os.path.isfile(path):
        return [path] if path.endswith('.mcap') else []
    listed: List[str] = []
    try:
        import yaml
        with open(os.path.join(path, 'metadata.yaml'), encoding='utf-8') as f:
            info = yaml.safe_load(f)['rosbag2_bagfile_information']
        listed = [os.path.join(path, p) for p in info['relative_file_paths']]
    except (OSError, KeyError, TypeError, ValueError):
        pass
    if listed and all(p.endswith('.mcap') and os.path.isfile(p) for p in listed):
        return listed
    return sorted(glob.glob(os.path.join(path, '*.mcap')))


def _recover(path: str, reason: str) -> StreamedBag:
    """
    Read a bag that rosbags refused as a stream of complete chunks, warning what was kept.

    Raises InputError naming ``reason`` when the bag has no MCAP file or no complete
    message (a file cut inside its first chunk).
    """
    files = _mcap_files(path)
    if not files:
        raise InputError(f'{path}: {reason}')
    for name in files:
        with open(name, 'rb') as f:
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise InputError(f'{path}: {reason}; {os.path.basename(name)} does not '
                                 'start as an MCAP file')
    bag = StreamedBag(files)
    r = bag.recovery
    if not r.messages:
        raise InputError(f'{path}: {reason.rstrip(".")}; read as a stream, it has no '
                         f'complete message (cut inside its first chunk: {r.bytes_total} '
                         'bytes)')
    if not r.complete:
        # stacklevel 1: one location, so the default filter shows it once per bag even
        # when a command opens the bag twice (replay reads it, then copies it).
        warnings.warn(
            f'{path}: cut short ({reason.rstrip(".")}): recovered {r.messages} complete '
            f'messages up to log time {r.last_log_ns / 1e9:.6f} s from the first '
            f'{r.bytes_read} of {r.bytes_total} bytes '
            f'({100.0 * r.bytes_read / max(1, r.bytes_total):.1f} %); the remaining '
            f'{r.bytes_total - r.bytes_read} bytes (an unfinished chunk or summary) are '
            'skipped', TirecavWarning, stacklevel=1)
    return bag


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
