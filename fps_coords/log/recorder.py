"""The recording session without ROS: per-topic counts, drop detection, metadata, the file.

The node (:mod:`fps_coords.nodes.recorder`) creates ``raw=True`` subscriptions and hands every
message to :meth:`RecordSession.on_message` (CDR bytes, receive time, and the publisher's
sequence number when the middleware gives one). Drops are detected per topic from gaps in the
publication sequence numbers of a topic with one publisher (Fast DDS numbers each writer's
samples 1, 2, 3...); a number going backwards is a restarted publisher, not a drop. Messages are
written on the callback thread (no queue, so no queue overflow: ``queue_overflows`` stays 0).
"""

import datetime
import time

from .. import __version__
from .writer import LogWriter


def recording_metadata(site="", plan="", metrology="", extra=None, start_ns=None):
    """The ``recording`` metadata record: site, plan, metrology folder, software version, start
    time (ISO UTC and ns), and every ``extra`` key=value pair."""
    start_ns = time.time_ns() if start_ns is None else int(start_ns)
    iso = datetime.datetime.fromtimestamp(start_ns / 1e9, tz=datetime.timezone.utc).isoformat()
    out = {"site": site, "plan": plan, "metrology": metrology, "software": "fps_coords",
           "software_version": __version__, "start_time": iso, "start_time_ns": str(start_ns)}
    out.update({str(k): str(v) for k, v in (extra or {}).items()})
    return out


def parse_pairs(items):
    """['k=v', ...] -> {k: v}; ValueError naming a malformed item."""
    out = {}
    for item in items or ():
        key, sep, value = str(item).partition("=")
        if not sep or not key:
            raise ValueError(f"metadata item {item!r} is not key=value")
        out[key.strip()] = value
    return out


class RecordSession:
    """One log being recorded: ``add_topic`` then ``on_message``; ``finish`` writes the
    ``recording_stats`` metadata record (counts, drops) and closes the file."""

    def __init__(self, path, metadata, *, chunk_size=256 * 1024, compression="zstd"):
        self.writer = LogWriter(path, {"recording": metadata}, chunk_size=chunk_size, compression=compression)
        self.path = self.writer.path
        self.counts = {}
        self.drops = {}
        self.queue_overflows = 0
        self._last_seq = {}
        self.single_publisher = {}

    def add_topic(self, topic, type_name, qos):
        self.writer.add_topic(topic, type_name, qos)
        self.counts.setdefault(topic, 0)
        self.drops.setdefault(topic, 0)

    def set_single_publisher(self, topic, single):
        """Whether ``topic`` has exactly one publisher now (drop detection runs only then).

        Any change forgets the last sequence number: numbers seen while a restarted publisher's
        dead endpoint was still listed are not a baseline for the new one (counting the gap as
        drops would report messages that were never published to us as lost)."""
        if self.single_publisher.get(topic) != single:
            self._last_seq.pop(topic, None)
        self.single_publisher[topic] = single

    def on_message(self, topic, data, receive_ns, publication_sequence=None):
        self.counts[topic] += 1
        if publication_sequence and self.single_publisher.get(topic, False):
            last = self._last_seq.get(topic)
            if last is not None and publication_sequence > last + 1:
                self.drops[topic] += publication_sequence - last - 1
            self._last_seq[topic] = publication_sequence
        self.writer.write(topic, data, log_time_ns=receive_ns)

    def report(self):
        """Lines 'topic: N messages, D dropped' and a total line."""
        lines = [f"{t}: {n} messages, {self.drops.get(t, 0)} dropped" for t, n in sorted(self.counts.items())]
        lines.append(f"total: {sum(self.counts.values())} messages, {sum(self.drops.values())} dropped, "
                     f"{self.queue_overflows} queue overflows, {self.writer.bytes} bytes -> {self.path}")
        return lines

    def finish(self):
        if self.writer.closed:
            return
        stats = {f"count:{t}": n for t, n in self.counts.items()}
        stats.update({f"dropped:{t}": n for t, n in self.drops.items()})
        stats["queue_overflows"] = self.queue_overflows
        stats["end_time_ns"] = time.time_ns()
        self.writer.add_metadata("recording_stats", stats)
        self.writer.close()
