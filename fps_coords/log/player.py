"""What a replay publishes and when, without ROS: topic selection, remapping, time window, speed, loop.

:class:`PlaybackPlan` turns a log into ``(due_s, topic_out, cdr_bytes, log_time_ns)`` items:
``due_s`` is the wall time after the start of playback at which the item is due (log-time
differences divided by ``speed``; ``speed=0`` means as fast as possible, every item due at 0).
The node (:mod:`fps_coords.nodes.player`) publishes them with the recorded topic's QoS.
"""

from .errors import LogError
from .reader import LogReader


def parse_remaps(items):
    """['/a:=/b', ...] -> {'/a': '/b'}; LogError naming a malformed item."""
    out = {}
    for item in items or ():
        if not item:
            continue
        src, sep, dst = item.partition(":=")
        if not sep or not src or not dst:
            raise LogError(f"remap {item!r} is not /from:=/to")
        out[src] = dst
    return out


class PlaybackPlan:
    """``PlaybackPlan(path_or_reader, topics=None, remap=None, start_ns=None, end_ns=None,
    speed=1.0, loop=False)``. ``start_ns``/``end_ns`` are log times (absolute ns), or offsets
    from the log's start when smaller than 1e15 (i.e. given in ns since the start)."""

    def __init__(self, log, topics=None, remap=None, start_ns=None, end_ns=None, speed=1.0, loop=False):
        self.reader = log if isinstance(log, LogReader) else LogReader(log)
        known = {t.name: t for t in self.reader.topics()}
        topics = [t for t in (topics or []) if t]
        missing = [t for t in topics if t not in known]
        if missing:
            raise LogError(f"topics {missing} are not in the log (it has {sorted(known)})", path=self.reader.path)
        self.topics = topics or sorted(known)
        self.remap = dict(remap or {})
        base = self.reader.start_ns or 0
        self.start_ns = None if start_ns is None else (base + start_ns if start_ns < 10**15 else start_ns)
        self.end_ns = None if end_ns is None else (base + end_ns if end_ns < 10**15 else end_ns)
        if speed < 0:
            raise LogError(f"speed {speed!r} must be >= 0 (0 = as fast as possible)")
        self.speed = float(speed)
        self.loop = bool(loop)

    def recorded_clock(self):
        """(log times, clock values) in ns of the log's own ``/clock`` messages, sorted by log time;
        None when the log has none. A night on sim time records its /clock: replayed with
        ``--clock``, that -- not the recorder's wall time -- is the time the messages' stamps belong to."""
        import numpy as np

        from fps_msgs_py.stamps import stamp_to_ns

        if not any(t.name == "/clock" and t.count for t in self.reader.topics()):
            return None
        pairs = sorted((m.log_time_ns, stamp_to_ns(m.message.clock)) for m in self.reader.messages(["/clock"]))
        return np.array([p[0] for p in pairs], np.int64), np.array([p[1] for p in pairs], np.int64)

    def clock_at(self, log_ns, recorded=None):
        """The clock to publish at playback cursor ``log_ns``: the last recorded /clock value at or
        before it (the first one before it), or the log time itself when the log has no /clock."""
        import numpy as np

        if recorded is None:
            return int(log_ns)
        lt, cv = recorded
        k = int(np.searchsorted(lt, log_ns, side="right")) - 1
        return int(cv[max(k, 0)])

    def outputs(self):
        """[(topic_out, type_name, topic_in, recorded QoS text)] of the selected topics."""
        return [(self.remap.get(t, t), self.reader.type_name(t), t, self.reader.topic_qos(t)) for t in self.topics]

    def items(self):
        """Yield (due_s, topic_out, data, log_time_ns); forever when ``loop``."""
        offset_s = 0.0
        while True:
            first = last = None
            for m in self.reader.messages(self.topics, self.start_ns, self.end_ns, raw=True):
                if first is None:
                    first = m.log_time_ns
                last = m.log_time_ns
                due = 0.0 if self.speed == 0 else offset_s + (m.log_time_ns - first) / 1e9 / self.speed
                yield due, self.remap.get(m.topic, m.topic), m.message, m.log_time_ns
            if not self.loop or first is None:
                return
            if self.speed:
                offset_s += (last - first) / 1e9 / self.speed + 0.1 / self.speed
