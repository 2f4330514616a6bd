"""``diagnostic_msgs`` helpers for ``/diagnostics``: per-target and per-robot problems.

Nodes report problems of individual rows (a target outside the field model, a
robot that could not reach its target) as ``diagnostic_msgs/DiagnosticStatus``
entries on ``/diagnostics``, which every ROS tool (and Foxglove's diagnostics
panels) can show. :func:`flags_status` turns a flags column into one status
that counts each flag and lists the affected ids; :func:`diagnostic_status`
builds any other status.
"""

import enum

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .errors import MessageError
from .stamps import make_header


class Level(enum.IntEnum):
    """``DiagnosticStatus.level`` (a ``byte`` on the wire)."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


def diagnostic_status(level, name, message, values=None, hardware_id=""):
    """A ``diagnostic_msgs/DiagnosticStatus``.

    Parameters
    ----------
    level : Level or int
        0 OK, 1 WARN, 2 ERROR, 3 STALE.
    name : str
        What is checked, conventionally ``"<node>: <check>"``.
    message : str
        One-line human summary.
    values : Mapping[str, object], optional
        Key/values, in order; values are converted with ``str`` (give units in the key,
        e.g. ``"alt [deg]"``).
    hardware_id : str, optional
        E.g. ``"positioner 17"`` or ``"gfa3"``.
    """
    try:
        level = Level(level)
    except ValueError:
        raise MessageError(f"diagnostic level {level!r} is not one of {[int(v) for v in Level]}") from None
    return DiagnosticStatus(
        level=bytes([level]),
        name=name,
        message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()],
    )


def status_level(status):
    """The :class:`Level` of a ``DiagnosticStatus`` (whose ``level`` field is a 1-byte ``bytes``)."""
    return Level(status.level[0])


def diagnostic_array(statuses, stamp):
    """``diagnostic_msgs/DiagnosticArray`` of ``statuses``, stamped ``stamp`` (Time, rclpy Time or int ns)."""
    return DiagnosticArray(header=make_header(stamp, ""), status=list(statuses))


def flags_status(name, flags, ids, flag_type, *, error_flags=0, id_name="id", max_ids=20, hardware_id=""):
    """One status summarising a flags column (e.g. ``/fps/robot/status`` flags).

    Parameters
    ----------
    name : str
        Status name, e.g. ``"robot: status flags"``.
    flags : array_like of int, shape (N,)
        Per-row flag bits of ``flag_type``.
    ids : array_like, shape (N,)
        Per-row ids to list (positioner ids, catalogue ids).
    flag_type : type[enum.IntFlag]
        The topic's flag enum (from :mod:`fps_msgs_py.flags`).
    error_flags : int, optional
        Bits that make the status ERROR; any other set bit makes it WARN.
    id_name : str, optional
        What the ids are, used in the keys (``"UNREACHABLE positioner_id"``).
    max_ids : int, optional
        At most this many ids listed per flag (the count is always complete).

    Returns
    -------
    diagnostic_msgs.msg.DiagnosticStatus
        Level OK / WARN / ERROR; message ``"3 of 500 flagged: UNREACHABLE 2, COLLISION_FALLBACK 1"``;
        values ``rows``, ``flagged``, and per set flag its count and ids. Bits not
        in ``flag_type`` are reported as ``unknown bits`` (WARN at least).
    """
    flags = np.asarray(flags)
    ids = np.asarray(ids)
    if flags.ndim != 1 or (flags.size and flags.dtype.kind not in "iu"):
        raise MessageError(f"flags must be a 1-D integer array, got {flags.dtype} with shape {flags.shape}")
    if ids.shape != flags.shape:
        raise MessageError(f"ids {ids.shape} and flags {flags.shape} differ in shape")
    flags = flags.astype(np.uint64)

    counts, values, known = [], {}, 0
    for member in flag_type:
        bit = int(member)
        known |= bit
        hit = (flags & np.uint64(bit)) != 0
        count = int(hit.sum())
        if count:
            counts.append(f"{member.name} {count}")
            listed = " ".join(str(i) for i in ids[hit][:max_ids].tolist())
            values[member.name] = count
            values[f"{member.name} {id_name}"] = listed + (f" (+{count - max_ids} more)" if count > max_ids else "")
    unknown = flags & ~np.uint64(known)
    if unknown.any():
        bits = int(np.bitwise_or.reduce(unknown))
        count = int((unknown != 0).sum())
        counts.append(f"unknown bits {count}")
        values["unknown bits"] = f"0x{bits:x} in {count} rows"

    flagged = int((flags != 0).sum())
    if (flags & np.uint64(int(error_flags))).any():
        level = Level.ERROR
    elif flagged:
        level = Level.WARN
    else:
        level = Level.OK
    message = f"{flagged} of {flags.size} flagged" + (": " + ", ".join(counts) if counts else "")
    return diagnostic_status(level, name, message, {"rows": flags.size, "flagged": flagged, **values}, hardware_id)
