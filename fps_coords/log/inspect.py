"""Summaries and CSV export of logs.

:func:`summary` (topics, types, counts, rates, time span, metadata) costs only the summary
section of a complete log. :func:`export_csv` writes one topic:

- ``sensor_msgs/JointState``: one row per message: ``log_time_ns, stamp_ns`` then, for fps joint
  names (``<id>_alpha``/``<id>_beta``), ``alpha_<id>, beta_<id>`` per robot in degrees; other
  joint names: one column per joint, degrees;
- ``sensor_msgs/PointCloud2``: one row per record (point): ``log_time_ns, stamp_ns`` then the
  columns (the contract's record schema for suite topics, e.g. int64 ids rejoined);
- any other type: messages flattened (``a.b.c`` columns); a message whose only sequence of
  messages is e.g. ``status`` or ``markers`` gives one row per element; other sequences as JSON.
"""

import csv
import json
import math

from .reader import LogReader


#: Types whose CDR starts with a time (std_msgs/Header or builtin_interfaces/Time): their stamps
#: give the log's spans and rates in *stamp* time (sim time for a simulated night).
STAMPED_TYPES = {"sensor_msgs/msg/PointCloud2", "sensor_msgs/msg/JointState", "diagnostic_msgs/msg/DiagnosticArray",
                 "rosgraph_msgs/msg/Clock"}


def stamp_spans(reader):
    """{topic: (first stamp, last stamp, count)} in ns over the positive stamps of stamped types
    (reads every such message's first bytes: a scan of the log, no deserialisation)."""
    from .msgdef import cdr_leading_stamp_ns

    types = {t.name: t.type for t in reader.topics()}
    wanted = [n for n, ty in types.items() if ty in STAMPED_TYPES]
    out = {}
    for m in reader.messages(wanted, raw=True):
        s = cdr_leading_stamp_ns(m.message)
        if s is None or s <= 0:
            continue
        lo, hi, n = out.get(m.topic, (s, s, 0))
        out[m.topic] = (min(lo, s), max(hi, s), n + 1)
    return out


def summary(reader, stamps=True):
    """{'path', 'start_ns', 'end_ns', 'duration_s', 'messages', 'topics': [{name, type, count,
    rate_hz, stamp_rate_hz}], 'metadata', 'stamp_start_ns', 'stamp_end_ns', 'stamp_duration_s'}.
    Log time (the recorder's wall clock): rate = count / duration of the whole log. Stamp time (the
    header stamps: sim time for a simulated night), with ``stamps``: span of every stamped topic and
    its rate = (stamps - 1) / its own stamp span."""
    r = reader if isinstance(reader, LogReader) else LogReader(reader)
    span = (r.end_ns - r.start_ns) / 1e9 if r.start_ns is not None else 0.0
    spans = stamp_spans(r) if stamps else {}

    def stamp_rate(name):
        lo, hi, n = spans.get(name, (0, 0, 0))
        return (n - 1) / ((hi - lo) / 1e9) if n > 1 and hi > lo else math.nan

    topics = [{"name": t.name, "type": t.type, "count": t.count,
               "rate_hz": (t.count / span if span > 0 else math.nan), "stamp_rate_hz": stamp_rate(t.name)}
              for t in r.topics()]
    s0 = min((v[0] for v in spans.values()), default=None)
    s1 = max((v[1] for v in spans.values()), default=None)
    return {"path": r.path, "start_ns": r.start_ns, "end_ns": r.end_ns, "duration_s": span,
            "messages": sum(t["count"] for t in topics), "topics": topics, "metadata": r.metadata,
            "damage": None if r.damage is None else str(r.damage), "stamp_start_ns": s0, "stamp_end_ns": s1,
            "stamp_duration_s": (s1 - s0) / 1e9 if s0 is not None else math.nan}


def format_summary(s):
    import datetime

    def iso(ns):
        return "-" if ns is None else datetime.datetime.fromtimestamp(ns / 1e9, datetime.timezone.utc).isoformat()

    lines = [f"file:      {s['path']}", f"start:     {iso(s['start_ns'])}   (log time: when recorded)",
             f"end:       {iso(s['end_ns'])}", f"duration:  {s['duration_s']:.3f} s", f"messages:  {s['messages']}"]
    if s.get("stamp_start_ns") is not None:
        lines[4:4] = [f"stamps:    {iso(s['stamp_start_ns'])} .. {iso(s['stamp_end_ns'])}   (stamp time: "
                      f"sim time for a simulated night)", f"           {s['stamp_duration_s']:.3f} s of stamps"]
    if s["damage"]:
        lines.append(f"DAMAGED:   {s['damage']}")
    width = max([len(t["name"]) for t in s["topics"]] + [5])
    lines.append(f"topics:    {len(s['topics'])}")
    lines.append(f"  {'topic':<{width}}  {'count':>8}  {'log rate':>12}  {'stamp rate':>12}  type")
    for t in s["topics"]:
        rate = "-" if math.isnan(t["rate_hz"]) else f"{t['rate_hz']:.3f} Hz"
        srate = t.get("stamp_rate_hz", math.nan)
        srate = "-" if math.isnan(srate) else f"{srate:.4g} Hz"
        lines.append(f"  {t['name']:<{width}}  {t['count']:>8}  {rate:>12}  {srate:>12}  {t['type']}")
    for name, data in sorted(s["metadata"].items()):
        lines.append(f"metadata {name}:")
        lines.extend(f"  {k}: {v}" for k, v in data.items())
    return "\n".join(lines)


def _stamp_ns(msg):
    h = getattr(msg, "header", None)
    return None if h is None else h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def _flatten(value, prefix, out):
    if hasattr(value, "get_fields_and_field_types"):
        for name in value.get_fields_and_field_types():
            _flatten(getattr(value, name), f"{prefix}{name}.", out)
    elif isinstance(value, (list, tuple)) or type(value).__name__ == "array" or hasattr(value, "tolist"):
        items = list(value.tolist() if hasattr(value, "tolist") else value)
        out[prefix[:-1]] = json.dumps([_plain(v) for v in items])
    elif isinstance(value, bytes):
        out[prefix[:-1]] = value.hex()
    else:
        out[prefix[:-1]] = value
    return out


def _plain(v):
    if hasattr(v, "get_fields_and_field_types"):
        return {k: _plain(getattr(v, k)) for k in v.get_fields_and_field_types()}
    if hasattr(v, "tolist"):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, bytes):
        return v.hex()
    return v


def _rows_joint_state(m, columns):
    import numpy as np

    from fps_msgs_py.errors import MessageError
    from fps_msgs_py.joints import joint_state_to_angles

    row = {"log_time_ns": m.log_time_ns, "stamp_ns": _stamp_ns(m.message)}
    try:
        ids, alpha, beta = joint_state_to_angles(m.message)
        for i, a, b in zip(ids.tolist(), alpha.tolist(), beta.tolist()):
            row[f"alpha_{i}"], row[f"beta_{i}"] = a, b
    except MessageError:
        for name, pos in zip(m.message.name, np.degrees(np.asarray(m.message.position, dtype=float)).tolist()):
            row[f"{name}_deg"] = pos
    yield row


def _rows_point_cloud(m, topic):
    from fps_msgs_py.pointcloud import point_cloud_to_records
    from fps_msgs_py.topics import RECORD_TOPICS

    rec = RECORD_TOPICS.get(topic)
    records = rec.schema.from_msg(m.message) if rec is not None else point_cloud_to_records(m.message)
    stamp = _stamp_ns(m.message)
    for r in records:
        row = {"log_time_ns": m.log_time_ns, "stamp_ns": stamp}
        row.update({n: r[n].item() for n in records.dtype.names})
        yield row


def _rows_generic(m):
    msg = m.message
    base = {"log_time_ns": m.log_time_ns, "stamp_ns": _stamp_ns(msg)}
    fields = msg.get_fields_and_field_types()
    seq_msgs = [n for n, t in fields.items() if t.startswith("sequence<") and "/" in t]
    if len(seq_msgs) == 1:
        others = {}
        for n in fields:
            if n != seq_msgs[0]:
                _flatten(getattr(msg, n), f"{n}.", others)
        for i, item in enumerate(getattr(msg, seq_msgs[0])):
            row = dict(base, **others, index=i)
            _flatten(item, f"{seq_msgs[0]}.", row)
            yield row
        return
    yield _flatten(msg, "", dict(base))


def export_rows(reader, topic):
    """Yield the CSV rows (dicts) of ``topic`` (see the module doc)."""
    r = reader if isinstance(reader, LogReader) else LogReader(reader)
    type_name = r.type_name(topic)
    for m in r.messages([topic]):
        if type_name == "sensor_msgs/msg/JointState":
            yield from _rows_joint_state(m, None)
        elif type_name == "sensor_msgs/msg/PointCloud2":
            yield from _rows_point_cloud(m, topic)
        else:
            yield from _rows_generic(m)


def export_csv(reader, topic, out):
    """Write ``topic`` as CSV to ``out`` (path or text file); returns the number of rows. The
    header is the union of the columns in first-seen order."""
    rows = list(export_rows(reader, topic))
    columns = {}
    for row in rows:
        for k in row:
            columns.setdefault(k, None)
    fh = open(out, "w", newline="", encoding="utf-8") if isinstance(out, (str, bytes)) or hasattr(out, "__fspath__") \
        else out
    try:
        w = csv.DictWriter(fh, fieldnames=list(columns) or ["log_time_ns", "stamp_ns"], restval="")
        w.writeheader()
        for row in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    finally:
        if fh is not out:
            fh.close()
    return len(rows)
