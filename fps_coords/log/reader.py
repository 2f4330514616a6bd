"""Read MCAP logs written by :class:`~fps_coords.log.writer.LogWriter` (or any ROS 2 MCAP).

``LogReader(path)`` opens a complete file through its summary (schemas, channels, statistics,
chunk index, metadata index), so :meth:`LogReader.topics` and :attr:`LogReader.metadata` cost
only the summary. A file without a summary (a recorder killed hard, a truncated copy) is scanned
record by record. Damage -- a truncated record, a chunk whose CRC or compression is wrong, a bad
magic -- raises :class:`~fps_coords.log.errors.LogError` naming the file and the byte offset;
every message before it has been yielded by then. ``LogReader(path, recover=True)`` never
raises for damage: it yields every message it can read, skipping bad chunks whose framing is
intact and stopping where the framing is lost, and leaves the first problem in
:attr:`LogReader.damage`.

:meth:`LogReader.messages` yields :class:`LogMessage` ``(topic, log_time_ns, publish_time_ns,
message)`` in file order (the order the recorder received them); ``message`` is the
deserialised ROS message (``rclpy.serialization.deserialize_message``, type resolved from the
schema name, module imported on first use) or, with ``raw=True``, the CDR bytes. rclpy is only
imported for deserialisation.
"""

import collections
import io
import os
import struct

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, Footer, Message, Metadata, MetadataIndex, Schema, Statistics)
from mcap.stream_reader import get_chunk_data_stream

from .errors import LogError
from .msgdef import message_class

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LEN = 1 + 8 + 20

LogMessage = collections.namedtuple("LogMessage", "topic log_time_ns publish_time_ns message")
TopicInfo = collections.namedtuple("TopicInfo", "name type count")


def _parse(cls, body):
    stream = ReadDataStream(io.BytesIO(body))
    return cls.read(stream, len(body)) if cls is Message else cls.read(stream)


class LogReader:
    """One MCAP log. Attributes: ``path``, ``metadata`` {record name: {key: value}},
    ``start_ns`` / ``end_ns`` (log time span, None when empty), ``damage`` (LogError or None),
    ``profile``, ``library``, ``has_summary``."""

    def __init__(self, path, *, recover=False):
        self.path = str(path)
        self.recover = recover
        self.damage = None
        self._fd = None
        try:
            self._fd = os.open(self.path, os.O_RDONLY)
        except OSError as exc:
            raise LogError(f"cannot open log: {exc.strerror}", path=self.path) from None
        self.size = os.fstat(self._fd).st_size
        self.schemas = {}  # id -> Schema
        self.channels = {}  # id -> Channel
        self.counts = collections.Counter()  # channel id -> messages
        self.metadata = {}
        self.start_ns = self.end_ns = None
        self.profile = self.library = None
        self._chunk_indexes = None
        self._data_end = self.size
        self._classes = {}
        if os.pread(self._fd, 8, 0) != MAGIC:
            self.close()
            raise LogError("not an MCAP file (bad magic)", path=self.path, offset=0)
        self.has_summary = self._read_summary()
        if not self.has_summary:
            self._scan()

    # ------------------------------------------------------------------ low level
    def _damaged(self, message, offset):
        err = LogError(message, path=self.path, offset=offset)
        if self.damage is None:
            self.damage = err
        if not self.recover:
            raise err
        return err

    def _records(self, offset, end):
        """Yield (offset, opcode, body) from ``offset`` until ``end``/a footer; LogError on truncation."""
        while offset < end:
            head = os.pread(self._fd, 9, offset)
            if len(head) < 9:
                raise LogError(f"truncated: record header cut after {len(head)} of 9 bytes", path=self.path,
                               offset=offset)
            opcode, length = struct.unpack("<BQ", head)
            if length > self.size - offset - 9:
                raise LogError(f"truncated: record (opcode 0x{opcode:02x}) of {length} bytes runs past the end "
                               f"of the file ({self.size} bytes)", path=self.path, offset=offset)
            body = os.pread(self._fd, length, offset + 9)
            yield offset, opcode, body
            offset += 9 + length
            if opcode == Opcode.FOOTER:
                return

    def _read_at(self, offset, cls):
        for _, opcode, body in self._records(offset, offset + 1):
            return _parse(cls, body)

    def _read_summary(self):
        if self.size < 8 + _FOOTER_LEN + 8:
            return False
        tail = os.pread(self._fd, _FOOTER_LEN + 8, self.size - 8 - _FOOTER_LEN)
        if tail[-8:] != MAGIC or tail[0] != Opcode.FOOTER:
            return False
        try:
            footer = _parse(Footer, tail[9:_FOOTER_LEN])
            if footer.summary_start == 0:
                return False
            chunk_indexes, meta_indexes = [], []
            end = self.size - 8 - _FOOTER_LEN
            for off, opcode, body in self._records(footer.summary_start, end):
                if opcode == Opcode.SCHEMA:
                    s = _parse(Schema, body)
                    self.schemas[s.id] = s
                elif opcode == Opcode.CHANNEL:
                    c = _parse(Channel, body)
                    self.channels[c.id] = c
                elif opcode == Opcode.STATISTICS:
                    st = _parse(Statistics, body)
                    self.counts.update(st.channel_message_counts)
                    if st.message_count:
                        self.start_ns, self.end_ns = st.message_start_time, st.message_end_time
                elif opcode == Opcode.CHUNK_INDEX:
                    chunk_indexes.append(_parse(ChunkIndex, body))
                elif opcode == Opcode.METADATA_INDEX:
                    meta_indexes.append(_parse(MetadataIndex, body))
            for mi in meta_indexes:
                m = self._read_at(mi.offset, Metadata)
                self.metadata[m.name] = dict(m.metadata)
            self._read_header()
        except (LogError, McapError, struct.error, UnicodeDecodeError, ValueError):
            self.schemas.clear(), self.channels.clear(), self.counts.clear(), self.metadata.clear()
            return False  # an unreadable summary: fall back to scanning the data
        self._chunk_indexes = sorted(chunk_indexes, key=lambda c: c.chunk_start_offset)
        self._data_end = footer.summary_start
        return True

    def _read_header(self):
        from mcap.records import Header

        h = self._read_at(8, Header)
        self.profile, self.library = h.profile, h.library

    def _chunk_records(self, offset, body):
        """Records inside one chunk; LogError (through _damaged) when it is corrupt."""
        try:
            chunk = _parse(Chunk, body)
            stream, length = get_chunk_data_stream(chunk, validate_crc=True)
            out = []
            while stream.count < length:
                opcode, rlen = stream.read1(), stream.read8()
                data = stream.read(rlen)
                if len(data) != rlen:
                    raise ValueError("record runs past the end of the chunk")
                out.append((opcode, data))
            return chunk, out
        except Exception as exc:  # zstd, CRC, struct, EndOfFile: all "this chunk is damaged"
            self._damaged(f"damaged chunk: {type(exc).__name__}: {exc}", offset)
            return None, []

    def _scan(self):
        """Summary-less pass over the data: schemas, channels, counts, time span, metadata."""
        try:
            for off, opcode, body in self._records(8, self.size):
                if opcode == Opcode.HEADER:
                    from mcap.records import Header

                    h = _parse(Header, body)
                    self.profile, self.library = h.profile, h.library
                elif opcode == Opcode.METADATA:
                    m = _parse(Metadata, body)
                    self.metadata[m.name] = dict(m.metadata)
                elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
                    self._note(opcode, body)
                elif opcode == Opcode.CHUNK:
                    _, recs = self._chunk_records(off, body)
                    for op, data in recs:
                        self._note(op, data)
                elif opcode == Opcode.DATA_END:
                    self._data_end = off
                    break
        except LogError as err:
            if self.damage is None:
                self.damage = err
            if not self.recover:
                self.close()
                raise LogError(f"{str(err).rsplit(' (', 1)[0]}; LogReader(path, recover=True) reads the "
                               f"{sum(self.counts.values())} messages before it", path=self.path,
                               offset=err.offset) from None

    def _note(self, opcode, data):
        if opcode == Opcode.SCHEMA:
            s = _parse(Schema, data)
            self.schemas[s.id] = s
        elif opcode == Opcode.CHANNEL:
            c = _parse(Channel, data)
            self.channels[c.id] = c
        elif opcode == Opcode.MESSAGE:
            m = _parse(Message, data)
            self.counts[m.channel_id] += 1
            self.start_ns = m.log_time if self.start_ns is None else min(self.start_ns, m.log_time)
            self.end_ns = m.log_time if self.end_ns is None else max(self.end_ns, m.log_time)

    # ------------------------------------------------------------------ public
    def topics(self):
        """[TopicInfo(name, type, count)] sorted by name (registered topics with no message too)."""
        out = []
        for cid, c in self.channels.items():
            schema = self.schemas.get(c.schema_id)
            out.append(TopicInfo(c.topic, schema.name if schema else "", int(self.counts.get(cid, 0))))
        return sorted(out, key=lambda t: t.name)

    def topic_qos(self, topic):
        """The recorded ``offered_qos_profiles`` text of ``topic`` ('' if none)."""
        for c in self.channels.values():
            if c.topic == topic:
                return c.metadata.get("offered_qos_profiles", "")
        raise LogError(f"no topic {topic!r} in the log", path=self.path)

    def type_name(self, topic):
        for c in self.channels.values():
            if c.topic == topic:
                return self.schemas[c.schema_id].name
        raise LogError(f"no topic {topic!r} in the log", path=self.path)

    def _message_from(self, data, channels, topics, start_ns, end_ns, raw):
        m = _parse(Message, data)
        c = channels.get(m.channel_id)
        if c is None:
            return None
        if (topics is not None and c.topic not in topics) or (start_ns is not None and m.log_time < start_ns) \
                or (end_ns is not None and m.log_time > end_ns):
            return None
        if raw:
            return LogMessage(c.topic, m.log_time, m.publish_time, m.data)
        return LogMessage(c.topic, m.log_time, m.publish_time, self._deserialize(m.data, c))

    def _deserialize(self, data, channel):
        from rclpy.serialization import deserialize_message

        cls = self._classes.get(channel.id)
        if cls is None:
            cls = self._classes[channel.id] = message_class(self.schemas[channel.schema_id].name)
        return deserialize_message(data, cls)

    def messages(self, topics=None, start_ns=None, end_ns=None, *, raw=False):
        """Yield LogMessage(topic, log_time_ns, publish_time_ns, message) in file order, for
        ``topics`` (None: all) with ``start_ns <= log_time_ns <= end_ns`` (None: open)."""
        topics = None if topics is None else set([topics] if isinstance(topics, str) else topics)
        channels = dict(self.channels)
        wanted = None if topics is None else {cid for cid, c in channels.items() if c.topic in topics}
        if self._chunk_indexes is not None:
            for ci in self._chunk_indexes:
                if (start_ns is not None and ci.message_end_time < start_ns) or \
                        (end_ns is not None and ci.message_start_time > end_ns):
                    continue
                if wanted is not None and ci.message_index_offsets and not (wanted & set(ci.message_index_offsets)):
                    continue
                try:
                    off, opcode, body = next(self._records(ci.chunk_start_offset, ci.chunk_start_offset + 1))
                except LogError as err:
                    self._damaged(str(err).rsplit(" (", 1)[0], ci.chunk_start_offset)
                    continue
                if opcode != Opcode.CHUNK:
                    self._damaged(f"chunk index points at a record of opcode 0x{opcode:02x}", off)
                    continue
                yield from self._yield_chunk(off, body, channels, topics, start_ns, end_ns, raw)
            return
        try:
            for off, opcode, body in self._records(8, self._data_end):
                if opcode == Opcode.CHANNEL:
                    c = _parse(Channel, body)
                    channels.setdefault(c.id, c)
                elif opcode == Opcode.MESSAGE:
                    m = self._message_from(body, channels, topics, start_ns, end_ns, raw)
                    if m is not None:
                        yield m
                elif opcode == Opcode.CHUNK:
                    yield from self._yield_chunk(off, body, channels, topics, start_ns, end_ns, raw)
                elif opcode == Opcode.DATA_END:
                    return
        except LogError as err:
            if self.damage is None:
                self.damage = err
            if not self.recover:
                raise

    def _yield_chunk(self, off, body, channels, topics, start_ns, end_ns, raw):
        chunk, recs = self._chunk_records(off, body)
        if chunk is None:
            return
        if (start_ns is not None and chunk.message_end_time < start_ns) or \
                (end_ns is not None and chunk.message_start_time > end_ns):
            return
        for op, data in recs:
            if op == Opcode.CHANNEL:
                c = _parse(Channel, data)
                channels.setdefault(c.id, c)
            elif op == Opcode.SCHEMA:
                s = _parse(Schema, data)
                self.schemas.setdefault(s.id, s)
            elif op == Opcode.MESSAGE:
                m = self._message_from(data, channels, topics, start_ns, end_ns, raw)
                if m is not None:
                    yield m

    def close(self):
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __del__(self):  # readers handed around (summary(path), PlaybackPlan(path)) close with their last reference
        if getattr(self, "_fd", None) is not None:
            self.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
