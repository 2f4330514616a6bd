"""MCAP writer in the rosbag2 layout (no rclpy import).

Profile ``ros2``; one schema per type (name ``pkg/msg/Type``, encoding ``ros2msg``, the full
definition text); channels with message encoding ``cdr`` and rosbag2's
``offered_qos_profiles`` metadata; chunked, zstd compressed, CRCs on. Data are CDR bytes as
they come from the wire (``raw=True`` subscriptions) or from ``serialize_message``.

A chunk is closed when it exceeds ``chunk_size`` bytes (uncompressed) or when
:meth:`LogWriter.flush` is called (the recorder does that every ``chunk_seconds``); each closed
chunk is flushed to the OS, so a process killed hard loses at most the open chunk.
"""

import time

from mcap.writer import CompressionType, Writer

from .errors import LogError
from .msgdef import cdr_leading_stamp_ns, full_msg_definition, has_leading_stamp

LIBRARY = "fps_coords.log"

_QOS_KEYS = ("history", "depth", "reliability", "durability")


def qos_yaml(qos):
    """rosbag2's ``offered_qos_profiles`` text for one profile given as a dict with keys
    history ('keep_last'/'keep_all'), depth, reliability ('reliable'/'best_effort'),
    durability ('volatile'/'transient_local'); None -> ''."""
    if not qos:
        return ""
    inf = "{sec: 9223372036, nsec: 854775807}"
    return (f"- history: {qos['history']}\n  depth: {qos['depth']}\n  reliability: {qos['reliability']}\n"
            f"  durability: {qos['durability']}\n  deadline: {inf}\n  lifespan: {inf}\n  liveliness: automatic\n"
            f"  liveliness_lease_duration: {inf}\n  avoid_ros_namespace_conventions: false\n")


def parse_qos_yaml(text):
    """The first profile of an ``offered_qos_profiles`` text as a dict (keys as :func:`qos_yaml`);
    None when empty or unreadable. Numeric rosbag2 enums (Humble) are mapped to names."""
    if not text or not text.strip():
        return None
    out = {}
    for line in text.splitlines():
        line = line.strip().lstrip("- ").strip()
        key, _, value = line.partition(":")
        key, value = key.strip(), value.strip()
        if key in _QOS_KEYS and key not in out:
            out[key] = value
    if not all(k in out for k in _QOS_KEYS):
        return None
    numeric = {"history": {"1": "keep_last", "2": "keep_all"}, "reliability": {"1": "reliable", "2": "best_effort"},
               "durability": {"1": "transient_local", "2": "volatile"}}
    for k, table in numeric.items():
        out[k] = table.get(out[k], out[k])
    try:
        out["depth"] = int(out["depth"])
    except ValueError:
        return None
    return out


class LogWriter:
    """Write one MCAP log.

    ``LogWriter(path, metadata=None, chunk_size=256 KiB, compression='zstd')``;
    :meth:`add_topic` (once per topic), :meth:`write` (CDR bytes), :meth:`add_metadata`,
    :meth:`flush` (close the open chunk), :meth:`close` (summary and index; idempotent).
    ``metadata``: {record name: {key: value}} written at once.
    """

    def __init__(self, path, metadata=None, *, chunk_size=256 * 1024, compression="zstd"):
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        if compression not in comp:
            raise LogError(f"compression {compression!r} is not one of {sorted(comp)}", path=path)
        self.path = str(path)
        self._fh = open(self.path, "wb")
        self._w = Writer(self._fh, chunk_size=int(chunk_size), compression=comp[compression])
        self._w.start(profile="ros2", library=LIBRARY)
        self._schemas = {}
        self._channels = {}  # topic -> (channel id, stamped?)
        self.counts = {}
        self.bytes = 0
        self.closed = False
        for name, data in (metadata or {}).items():
            self.add_metadata(name, data)

    def add_topic(self, topic, type_name, qos=None, definition=None):
        """Register ``topic`` of ``type_name`` ('pkg/msg/Type'); ``qos`` as for :func:`qos_yaml`.
        Returns the channel id. A topic already registered keeps its first registration."""
        if topic in self._channels:
            return self._channels[topic][0]
        if type_name not in self._schemas:
            text = full_msg_definition(type_name) if definition is None else definition
            sid = self._w.register_schema(name=type_name, encoding="ros2msg", data=text.encode("utf-8"))
            self._schemas[type_name] = (sid, has_leading_stamp(text))
        sid, stamped = self._schemas[type_name]
        cid = self._w.register_channel(topic=topic, message_encoding="cdr", schema_id=sid,
                                       metadata={"offered_qos_profiles": qos_yaml(qos)})
        self._channels[topic] = (cid, stamped)
        self.counts[topic] = 0
        return cid

    def write(self, topic, data, log_time_ns=None, publish_time_ns=None, sequence=0):
        """Append one message (CDR bytes) on a registered topic. ``log_time_ns`` defaults to now;
        ``publish_time_ns`` to the message's header stamp where it has one, else the log time."""
        cid, stamped = self._channels[topic]
        data = bytes(data)
        log_time_ns = time.time_ns() if log_time_ns is None else int(log_time_ns)
        if publish_time_ns is None:
            publish_time_ns = cdr_leading_stamp_ns(data) if stamped else None
            if publish_time_ns is None or publish_time_ns <= 0:  # an unset stamp (0) is not a time
                publish_time_ns = log_time_ns
        self._w.add_message(channel_id=cid, log_time=log_time_ns, publish_time=int(publish_time_ns),
                            sequence=int(sequence) & 0xFFFFFFFF, data=data)
        self.counts[topic] += 1
        self.bytes += len(data)

    def add_metadata(self, name, data):
        """An MCAP metadata record ``name`` of string pairs (values are converted with str)."""
        self._w.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def flush(self):
        """Close the open chunk (if it has messages) and flush it to the OS."""
        if not self.closed:
            self._w.flush()

    def close(self):
        """Write the summary and the index, close the file. Safe to call twice."""
        if self.closed:
            return
        self.closed = True
        try:
            self._w.finish()
        finally:
            self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
