"""What the pictures need from an MCAP log of the node suite, as numpy arrays.

Reads with :class:`fps_coords.log.reader.LogReader`. Messages are taken raw (CDR bytes) and
selected by their header stamp (the first 8 bytes after the CDR header: the time the values were
computed for, UTC), so only the messages a picture uses are deserialised and decoded: a whole
night's log (tens of thousands of robot tables) reads in seconds.

* :func:`wok_rows` -> the rows for one wok picture at a time or of a field;
* :func:`read_night` -> a :class:`NightData`: boresight, guider scale, robot-status counts per
  update (decimated to one every ``status_every_s``), per-field target radii, truth, and the
  rows of each field's first robot status (``snapshots``, for its wok picture) in the same pass.

A log without a topic a picture needs raises :class:`MissingTopics` naming what is missing and
what the log has (the CLI exits 2).

Truth (the simulator's true scale) is looked for in, in order: a metadata record whose name
contains ``truth`` with a time key (``truth_time_s``, ``time_s``, ``t_s``; or ``truth_time_ns``,
``time_ns``) and a scale key (``truth_scale``, ``scale``) holding a JSON list or comma /
space separated numbers; then a topic whose name contains ``truth`` (PointCloud2 with a ``scale``
column, or a message with a ``data`` number), stamped by its header or log time. None found:
``NightData.truth`` is None and the plots say so.
"""

import json
from dataclasses import dataclass, field

import numpy as np

from fps_msgs_py.flags import RobotFlags, Site

from ..errors import FPSError

BORESIGHT = "/fps/boresight"
GUIDER_SCALE = "/fps/guider/scale"
ROBOT_STATUS = "/fps/robot/status"
WOK_TARGETS = "/fps/field/wok_targets"
DESIGN_FIELD = "/fps/design/field"
GUIDER_EXPECTED = "/fps/guider/expected"
GUIDER_CENTROIDS = "/fps/guider/centroids"


class MissingTopics(FPSError):
    """The log lacks topics a picture needs. ``missing``: their names; ``present``: the log's."""

    def __init__(self, path, what, missing, present):
        self.missing, self.present = list(missing), list(present)
        have = ", ".join(f"{n} ({c})" for n, c in present) if present else "no topics at all"
        super().__init__(f"{path}: {what} needs {', '.join(self.missing)} with at least one message; "
                         f"the log has {have}")


def _topic(name):
    from fps_msgs_py import topics

    return {t.name: t for t in topics.TOPICS.values()}[name]


def open_log(path):
    """A :class:`fps_coords.log.reader.LogReader` of ``path``."""
    from ..log.reader import LogReader

    return LogReader(path)


import collections

_Raw = collections.namedtuple("_Raw", "topic log_time_ns publish_time_ns message")


def raw_messages(reader, topics):
    """Yield (topic, log_time_ns, publish_time_ns, cdr bytes) of ``topics`` in file order.

    A complete file is read through its summary (mcap's public reader API) and its chunks are
    walked with ``struct``: only the channel id of a record is looked at before it is skipped, so
    a night's 250k messages cost a second rather than the ~100 us a record of a general reader.
    A file without a summary, or with an unknown compression, goes through
    ``LogReader.messages(raw=True)`` (which also reports damage).
    """
    import struct

    from mcap.reader import make_reader

    wanted = set(topics)
    try:
        with open(reader.path, "rb") as fh:
            summary = make_reader(fh).get_summary()
            if summary is None or not summary.chunk_indexes:
                raise ValueError("no summary")
            ids = {cid: c.topic for cid, c in summary.channels.items() if c.topic in wanted}
            chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
            if any(c.compression not in ("", "zstd", "lz4") for c in chunks):
                raise ValueError("compression")
            out = []
            for ci in chunks:
                if ci.message_index_offsets and not (set(ci.message_index_offsets) & set(ids)):
                    continue
                fh.seek(ci.chunk_start_offset + 9)
                body = fh.read(ci.chunk_length - 9)
                clen = struct.unpack_from("<I", body, 28)[0]
                comp = body[32:32 + clen].decode()
                rlen = struct.unpack_from("<Q", body, 32 + clen)[0]
                data = body[40 + clen:40 + clen + rlen]
                if comp == "zstd":
                    import zstandard

                    data = zstandard.ZstdDecompressor().decompress(data, max_output_size=ci.uncompressed_size)
                elif comp == "lz4":
                    import lz4.frame

                    data = lz4.frame.decompress(data)
                pos, end = 0, len(data)
                unpack = struct.unpack_from
                while pos < end:
                    op, length = unpack("<BQ", data, pos)
                    pos += 9
                    if op == 0x05:
                        cid = unpack("<H", data, pos)[0]
                        topic = ids.get(cid)
                        if topic is not None:
                            log_t, pub_t = unpack("<QQ", data, pos + 6)
                            out.append((topic, log_t, pub_t, data[pos + 22:pos + length]))
                    pos += length
                yield from out
                out.clear()
            return
    except (ValueError, OSError, struct.error, KeyError):
        pass
    for m in reader.messages(topics=list(wanted), raw=True):
        yield m.topic, m.log_time_ns, m.publish_time_ns, m.message


def _require(reader, names, what):
    counts = {t.name: t.count for t in reader.topics()}
    missing = [n for n in names if counts.get(n, 0) == 0]
    if missing:
        raise MissingTopics(reader.path, what, missing, [(n, c) for n, c in sorted(counts.items()) if c])
    return counts


def _stamp(data, log_time):
    from ..log.msgdef import cdr_leading_stamp_ns

    s = cdr_leading_stamp_ns(data)
    return log_time if s is None else s


def _decode(reader, topic, data):
    from rclpy.serialization import deserialize_message

    t = _topic(topic)
    return t.from_msg(deserialize_message(data, t.msg_type))


_POINT_FORMATS = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


class _OneRowDecoder:
    """Decode a single-row record topic fast: after one full decode (deserialise + schema check)
    proves the layout, later messages are read straight from the CDR bytes (the point data is the
    byte sequence just before the trailing ``is_dense`` flag), checked by the sequence length; any
    message that does not fit goes through the full decode."""

    def __init__(self, reader, topic):
        self.reader, self.topic = reader, topic
        self.dtype = self.length = None

    def __call__(self, data):
        import struct

        n = self.length
        if n is not None and len(data) > n + 9:
            endian = "<" if data[1] & 1 else ">"
            if struct.unpack_from(endian + "I", data, len(data) - 1 - n - 4)[0] == n:
                return np.frombuffer(data, self.dtype, count=1, offset=len(data) - 1 - n)
        rows = _decode(self.reader, self.topic, data)
        if self.length is None:
            self._learn(data, rows)
        return rows

    def _learn(self, data, rows):
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(data, _topic(self.topic).msg_type)
        if msg.width * msg.height != 1 or any(f.count != 1 or f.datatype not in _POINT_FORMATS for f in msg.fields):
            return
        order = ">" if msg.is_bigendian else "<"
        dt = np.dtype(dict(names=[f.name for f in msg.fields], offsets=[f.offset for f in msg.fields],
                           formats=[order + _POINT_FORMATS[f.datatype] for f in msg.fields], itemsize=msg.point_step))
        if not set(rows.dtype.names) <= set(dt.names):
            return
        fast = np.frombuffer(bytes(msg.data), dt, count=1)
        if all(np.array_equal(fast[k], rows[k], equal_nan=rows[k].dtype.kind == "f") for k in rows.dtype.names):
            self.dtype, self.length = dt, msg.point_step


def _columns(rows):
    return {n: rows[n] for n in rows.dtype.names}


def site_of(reader, default="APO"):
    """Site name of a log: metadata (a ``site`` key in any record), else the design field, else ``default``."""
    for rec in reader.metadata.values():
        for k in ("site", "site_name"):
            if k in rec and str(rec[k]).upper() in ("APO", "LCO"):
                return str(rec[k]).upper()
    for m in reader.messages(topics=[DESIGN_FIELD], raw=True):
        return Site(int(_decode(reader, DESIGN_FIELD, m.message)[0]["site_code"])).name
    return default


# --------------------------------------------------------------------------- wok picture
@dataclass
class WokRows:
    """Decoded rows for one wok picture (column dicts; None where the log has none)."""

    site: str
    status: dict
    wok: dict
    boresight: dict
    design: dict
    expected: dict
    centroids: dict
    time_ns: int


def wok_rows(path, *, time_ns=None, field_id=None):
    """Rows for the wok at ``time_ns`` (the last robot status stamped at or before it) or of
    ``field_id`` (its first robot status); neither: the last robot status of the log. Every other
    topic: its last message stamped at or before the chosen status (wok targets: the one with the
    same stamp when there is one)."""
    from ..errors import ConfigurationError

    with open_log(path) as reader:
        _require(reader, [ROBOT_STATUS], "a wok picture")
        site = site_of(reader)
        chosen = None
        if field_id is None:
            for m in map(_Raw._make, raw_messages(reader, [ROBOT_STATUS])):
                s = _stamp(m.message, m.log_time_ns)
                if time_ns is None or s <= time_ns:
                    if chosen is None or s >= chosen[0]:
                        chosen = (s, m.message)
        else:
            # Decode one status every 30 s of stamps; once one is of the field, the first of the
            # field is among the raw ones since the previous decode.
            pending = []
            last = None

            def of_field(data):
                rows = _decode(reader, ROBOT_STATUS, data)
                return bool(len(rows)) and int(rows["field_id"][0]) == int(field_id)

            for m in map(_Raw._make, raw_messages(reader, [ROBOT_STATUS])):
                s = _stamp(m.message, m.log_time_ns)
                pending.append((s, m.message))
                if last is not None and s - last < 30e9:
                    continue
                last = s
                if of_field(m.message):
                    chosen = next(p for p in pending if of_field(p[1]))
                    break
                pending = []
            if chosen is None and pending:
                chosen = next((p for p in pending if of_field(p[1])), None)
        if chosen is None:
            what = f"field {field_id}" if field_id is not None else f"time {time_ns} ns (UTC)"
            raise ConfigurationError(f"{path}: no robot status for {what}")
        t = chosen[0]
        status = _decode(reader, ROBOT_STATUS, chosen[1])
        design_id = int(status["design_id"][0]) if len(status) else -1
        latest = {}
        for m in map(_Raw._make, raw_messages(reader, [WOK_TARGETS, BORESIGHT, DESIGN_FIELD, GUIDER_EXPECTED,
                                                        GUIDER_CENTROIDS])):
            s = _stamp(m.message, m.log_time_ns)
            if m.topic == DESIGN_FIELD:
                # the design the robots were commanded for (contract v2: the status names it), whatever
                # its stamp (latched: loaded once); not simply the last design of the log
                if design_id >= 0 and int(_decode(reader, DESIGN_FIELD, m.message)["design_id"][0]) != design_id:
                    continue
                s = min(s, t)
            if s <= t:
                prev = latest.get(m.topic)
                if prev is None or s >= prev[0] or (m.topic == WOK_TARGETS and s == t):
                    if not (m.topic == WOK_TARGETS and prev is not None and prev[0] == t and s != t):
                        latest[m.topic] = (s, m.message)
        dec = {k: _columns(_decode(reader, k, v[1])) for k, v in latest.items()}
        return WokRows(site, _columns(status), dec.get(WOK_TARGETS),
                       dec.get(BORESIGHT), dec.get(DESIGN_FIELD), dec.get(GUIDER_EXPECTED),
                       dec.get(GUIDER_CENTROIDS), t)


def field_mid_ns(path, field_id):
    """The middle of field ``field_id``'s window in the log's figures (the plan's window when the
    log names its plan; fps_coords.sim.summary.log_figures), or None."""
    from ..sim.summary import log_figures

    try:
        w = log_figures(path)["windows"].get(int(field_id))
    except (FPSError, KeyError):
        return None
    return None if w is None else (w[0] + w[1]) // 2


def scene_from_log(path, *, time_ns=None, field_id=None, instrument=None):
    """A :class:`~fps_coords.plot.scene.WokScene` from a log (see :func:`wok_rows`). With
    ``field_id`` and no time: the wok at the middle of the field's window (its robot status at or
    before that instant), not the field's first update (which may be a warm-up or slew update)."""
    if field_id is not None and time_ns is None:
        mid = field_mid_ns(path, field_id)
        if mid is not None:
            return scene_from_wok_rows(wok_rows(path, time_ns=mid), path, instrument)
    return scene_from_wok_rows(wok_rows(path, time_ns=time_ns, field_id=field_id), path, instrument)


def scene_from_wok_rows(r, path="", instrument=None):
    """A :class:`~fps_coords.plot.scene.WokScene` from :class:`WokRows`."""
    from ..instrument import Instrument
    from .scene import scene_from_rows

    inst = instrument if instrument is not None else Instrument(r.site)
    design_id, pa = -1, float("nan")
    if r.design is not None:
        design_id = int(r.design["design_id"][0])
        pa = float(r.design["position_angle"][0])
    if r.boresight is not None:
        pa = float(r.boresight["position_angle"][0])
    scene = scene_from_rows(inst, r.status, r.wok, guide_expected=r.expected, guide_measured=r.centroids,
                            design_id=design_id, position_angle=pa, time_ns=r.time_ns, source=f"log {path}")
    if r.wok is None:
        scene.notes.append(f"no {WOK_TARGETS} in the log: targets not drawn")
    return scene


# --------------------------------------------------------------------------- night
@dataclass
class NightData:
    """A night from a log (times are header stamps, UTC ns).

    ``boresight``: {time_ns, field_id, alt, az, parallactic_angle}; ``scale``: {time_ns, field_id,
    scale, applied_scale, accepted, rms, n_stars}; ``status``: {time_ns, field_id, reached,
    unreachable, collision, unassigned} (robot counts per decoded update); ``field_radius``:
    {field_id: (rms, max) mm of the field's target radii on the wok}; ``truth``: (time_ns, scale)
    or None, with ``truth_source``; ``site``, ``base_scale`` (the site's default, the ppm zero);
    ``topics`` {name: count}; ``metadata``.
    """

    site: str
    base_scale: float
    boresight: dict
    scale: dict
    status: dict
    field_radius: dict
    truth: tuple = None
    truth_source: str = ""
    topics: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)
    path: str = ""
    snapshots: dict = field(default_factory=dict)  # {field_id: WokRows} at the field's first robot status
    figures: dict = None  # fps_coords.sim.summary.log_figures of the log (None without status / wok targets)

    @property
    def start_ns(self):
        t = [a["time_ns"][0] for a in (self.boresight, self.scale, self.status) if len(a["time_ns"])]
        return int(min(t)) if t else 0

    def field_ids(self):
        ids = np.concatenate([self.boresight["field_id"], self.scale["field_id"], self.status["field_id"]])
        return [int(i) for i in sorted(set(ids.tolist())) if i >= 0]


def _numbers(text):
    text = str(text).strip()
    try:
        v = json.loads(text)
        return np.asarray(v, float).ravel()
    except (ValueError, TypeError):
        return np.asarray([float(t) for t in text.replace(",", " ").split()], float)


def truth_from_metadata(metadata):
    """(time_ns, scale) arrays from a metadata record whose name contains 'truth', or None."""
    for name, rec in metadata.items():
        if "truth" not in name.lower():
            continue
        t = s = None
        for k, mult in (("truth_time_s", 1e9), ("time_s", 1e9), ("t_s", 1e9), ("truth_time_ns", 1), ("time_ns", 1)):
            if k in rec:
                try:
                    t = _numbers(rec[k]) * mult
                except ValueError:
                    continue
                break
        for k in ("truth_scale", "scale"):
            if k in rec:
                try:
                    s = _numbers(rec[k])
                except ValueError:
                    continue
                break
        if t is not None and s is not None and len(t) == len(s) and len(t):
            return t.astype(np.float64), s, f"metadata record {name!r}"
    return None


def _truth_from_topic(reader, counts):
    from rclpy.serialization import deserialize_message

    from ..log.msgdef import message_class

    for name in sorted(counts):
        if "truth" not in name.lower() or not counts[name]:
            continue
        cls = message_class(reader.type_name(name))
        ts, ss = [], []
        for m in reader.messages(topics=[name], raw=True):
            msg = deserialize_message(m.message, cls)
            if hasattr(msg, "fields") and hasattr(msg, "point_step"):
                from fps_msgs_py.pointcloud import point_cloud_to_records

                rows = point_cloud_to_records(msg)
                if "scale" not in rows.dtype.names:
                    break
                val = float(rows["scale"][0])
            elif hasattr(msg, "data") and np.ndim(msg.data) == 0:
                val = float(msg.data)
            else:
                break
            ts.append(_stamp(m.message, m.log_time_ns) if hasattr(msg, "header") else m.log_time_ns)
            ss.append(val)
        if ts:
            return np.asarray(ts, float), np.asarray(ss, float), f"topic {name}"
    return None


def read_night(path, *, status_every_s=30.0, snapshots=True):
    """A :class:`NightData` of the log at ``path``. Needs BORESIGHT and GUIDER_SCALE (robot status
    and wok targets are optional: without them the reachable counts / placement error are empty).
    Robot status is decoded at most once per ``status_every_s`` of stamp time, plus the first of
    every field (the counts change only with the field)."""
    from ..sites import get_site

    with open_log(path) as reader:
        counts = _require(reader, [BORESIGHT, GUIDER_SCALE], "a night plot")
        snapshots_wanted = snapshots
        site = site_of(reader)
        b = {k: [] for k in ("time_ns", "field_id", "alt", "az", "parallactic_angle")}
        sc = {k: [] for k in ("time_ns", "field_id", "scale", "applied_scale", "accepted", "rms", "n_stars")}
        st = {k: [] for k in ("time_ns", "field_id", "reached", "unreachable", "collision", "unassigned")}
        radius = {}
        last_status = {}
        seen_wok = set()
        bore_rows, scale_rows = _OneRowDecoder(reader, BORESIGHT), _OneRowDecoder(reader, GUIDER_SCALE)
        snapshots = {}
        latest = {}  # raw (stamp, bytes) of the context topics, for the snapshots
        for m in map(_Raw._make, raw_messages(reader, [BORESIGHT, GUIDER_SCALE, ROBOT_STATUS, WOK_TARGETS,
                                                            DESIGN_FIELD, GUIDER_EXPECTED, GUIDER_CENTROIDS])):
            t = _stamp(m.message, m.log_time_ns)
            if t <= 0 and m.topic != DESIGN_FIELD:
                # Stamped before the ROS clock ran (e.g. a node's initial state on sim time before
                # the first /clock): no place on the night's time axis.
                continue
            if m.topic in (WOK_TARGETS, BORESIGHT, DESIGN_FIELD, GUIDER_EXPECTED, GUIDER_CENTROIDS):
                latest[m.topic] = (t, m.message)
            if m.topic == BORESIGHT:
                row = bore_rows(m.message)[0]
                b["time_ns"].append(t)
                for k in ("field_id", "alt", "az", "parallactic_angle"):
                    b[k].append(row[k])
            elif m.topic == GUIDER_SCALE:
                row = scale_rows(m.message)[0]
                sc["time_ns"].append(t)
                for k in ("field_id", "scale", "applied_scale", "accepted", "rms", "n_stars"):
                    sc[k].append(row[k])
            elif m.topic == ROBOT_STATUS:
                # The counts change with the field: decode the first status after a field change
                # (seen on the boresight, which precedes it) and then one every status_every_s.
                cur = int(b["field_id"][-1]) if b["field_id"] else None
                prev = last_status.get(cur)
                if cur is not None and prev is not None and t - prev < status_every_s * 1e9:
                    continue
                rows = _decode(reader, ROBOT_STATUS, m.message)
                fid = int(rows["field_id"][0]) if len(rows) else -1
                last_status[fid] = last_status[cur] = t
                if snapshots_wanted and fid not in snapshots:
                    dec = {k: _columns(_decode(reader, k, v[1])) for k, v in latest.items()}
                    if WOK_TARGETS in dec and (not len(dec[WOK_TARGETS]["field_id"])
                                               or int(dec[WOK_TARGETS]["field_id"][0]) != fid):
                        del dec[WOK_TARGETS]
                    snapshots[fid] = WokRows(site, _columns(rows), dec.get(WOK_TARGETS), dec.get(BORESIGHT),
                                             dec.get(DESIGN_FIELD), dec.get(GUIDER_EXPECTED),
                                             dec.get(GUIDER_CENTROIDS), t)
                f = rows["flags"]
                st["time_ns"].append(t)
                st["field_id"].append(fid)
                st["unassigned"].append(int(((f & int(RobotFlags.UNASSIGNED_PARKED)) != 0).sum()))
                st["unreachable"].append(int(((f & int(RobotFlags.UNREACHABLE)) != 0).sum()))
                st["collision"].append(int(((f & int(RobotFlags.COLLISION_FALLBACK)) != 0).sum()))
                st["reached"].append(int((f == 0).sum()))
            elif m.topic == WOK_TARGETS:
                # One wok table per field is enough for the radii (targets drift by microns).
                cur = int(b["field_id"][-1]) if b["field_id"] else None
                if cur in radius or cur in seen_wok:
                    continue
                seen_wok.add(cur)
                rows = _decode(reader, WOK_TARGETS, m.message)
                if not len(rows):
                    continue
                fid = int(rows["field_id"][0])
                seen_wok.add(fid)
                r = np.hypot(rows["x_wok"], rows["y_wok"])
                r = r[np.isfinite(r) & (rows["positioner_id"] >= 0)]
                radius[fid] = (float(np.sqrt(np.mean(r * r))), float(r.max())) if len(r) else (0.0, 0.0)
        truth = truth_from_metadata(reader.metadata) or _truth_from_topic(reader, counts)
        meta = dict(reader.metadata)
    arrays = lambda d: {k: np.asarray(v) for k, v in d.items()}  # noqa: E731
    b, sc, st = arrays(b), arrays(sc), arrays(st)
    for d in (b, sc, st):
        d["time_ns"] = d["time_ns"].astype(np.int64)
    base = get_site(site).scale
    figures = None
    if counts.get(ROBOT_STATUS) and counts.get(WOK_TARGETS):  # topic names here
        from ..sim.summary import log_figures

        figures = log_figures(path)  # the per-field numbers: the same function as the fps-night summary
    return NightData(site, base, b, sc, st, radius, truth[:2] if truth else None, truth[2] if truth else "",
                     counts, meta, str(path), snapshots, figures)
