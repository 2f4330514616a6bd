"""Loop-free conversion between numpy structured arrays and ``sensor_msgs/PointCloud2``.

A record set (one row per target, robot, star, ...) travels as an unorganised
point cloud: ``height = 1``, ``width = N``, one named ``PointField`` per column,
little-endian, rows packed back to back with no padding
(``row_step = point_step * width``). Packing and unpacking go through numpy
views and ``tobytes``/``frombuffer``; nothing loops over rows in Python.

64-bit integers
---------------
``sensor_msgs/PointField`` (Jazzy) has no 64-bit integer datatype: it stops at
``INT32``/``UINT32``/``FLOAT32``/``FLOAT64``. An ``int64`` or ``uint64`` column
``<name>`` is therefore carried as two ``UINT32`` fields ``<name>_hi`` (bits
63..32 of the two's-complement value) and ``<name>_lo`` (bits 31..0), and put
back together bit for bit, so catalogue ids near ``2**63 - 1`` and negative
sentinels survive exactly. (A FLOAT64 field would corrupt ids above ``2**53``.)

Booleans travel as ``UINT8`` (0/1).

Reading
-------
:func:`point_cloud_to_records` honours the message's own ``offsets``,
``point_step``, ``count`` and ``is_bigendian``, so clouds written by other
tools can be read too. Pass the expected ``dtype`` (usually a schema's) to get
exactly those columns back, type-checked; fields the message has beyond those
are ignored, so publishers may add columns without breaking subscribers.
"""

import array

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from .errors import MessageError

#: Suffixes of the two ``UINT32`` halves of a 64-bit integer column.
HI_SUFFIX = "_hi"
LO_SUFFIX = "_lo"

_NUMPY_TYPE_OF_NAME = {
    "INT8": np.int8,
    "UINT8": np.uint8,
    "INT16": np.int16,
    "UINT16": np.uint16,
    "INT32": np.int32,
    "UINT32": np.uint32,
    "FLOAT32": np.float32,
    "FLOAT64": np.float64,
}
#: PointField datatype code -> numpy type (byte order added when used).
POINT_FIELD_TYPES = {getattr(PointField, name): np.dtype(t) for name, t in _NUMPY_TYPE_OF_NAME.items()}
#: PointField datatype code -> its constant's name, for messages.
POINT_FIELD_TYPE_NAMES = {getattr(PointField, name): name for name in _NUMPY_TYPE_OF_NAME}
_DATATYPE_OF = {(dt.kind, dt.itemsize): code for code, dt in POINT_FIELD_TYPES.items()}
_DATATYPE_OF[("b", 1)] = PointField.UINT8
_MASK_32 = np.uint64(0xFFFFFFFF)
_SHIFT_32 = np.uint64(32)


def _type_name(datatype):
    return POINT_FIELD_TYPE_NAMES.get(datatype, f"unknown datatype {datatype}")


def _is_split(dt):
    """True for the 64-bit integer types that travel as ``_hi``/``_lo`` UINT32 pairs."""
    return dt.kind in "iu" and dt.itemsize == 8


def _column_layout(dtype):
    """Wire layout of a record dtype.

    Returns ``[(column, base dtype, count, [(wire name, datatype code), ...]), ...]``
    in column order; raises :class:`MessageError` for columns PointCloud2 cannot carry.
    """
    if dtype.names is None:
        raise MessageError(f"records must be a structured array with named columns, got dtype {dtype}")
    layout = []
    for name in dtype.names:
        field = dtype.fields[name][0]
        base, shape = field.base, field.shape
        if len(shape) > 1 or (shape and shape[0] < 1):
            raise MessageError(f"column {name!r} has shape {shape}; only scalars and 1-D sub-arrays fit a PointField")
        count = shape[0] if shape else 1
        if _is_split(base):
            wire = [(name + HI_SUFFIX, PointField.UINT32), (name + LO_SUFFIX, PointField.UINT32)]
        elif (base.kind, base.itemsize) in _DATATYPE_OF:
            wire = [(name, _DATATYPE_OF[(base.kind, base.itemsize)])]
        else:
            raise MessageError(f"column {name!r} has dtype {base}, which PointCloud2 cannot carry")
        layout.append((name, base, count, wire))
    return layout


def point_fields(dtype):
    """The ``PointField`` list and ``point_step`` that :func:`records_to_point_cloud` writes for ``dtype``.

    Parameters
    ----------
    dtype : numpy.dtype
        Structured dtype of the records (named columns).

    Returns
    -------
    fields : list of sensor_msgs.msg.PointField
        One field per column (two, ``_hi``/``_lo``, per 64-bit integer column),
        packed back to back in column order.
    point_step : int
        Bytes per row.
    """
    fields, offset = [], 0
    for _, _, count, wire in _column_layout(np.dtype(dtype)):
        for wire_name, datatype in wire:
            fields.append(PointField(name=wire_name, offset=offset, datatype=datatype, count=count))
            offset += POINT_FIELD_TYPES[datatype].itemsize * count
    return fields, offset


def _wire_dtype(fields, point_step, byteorder):
    """numpy dtype of one row as laid out by ``fields`` (honouring offsets)."""
    formats = []
    for f in fields:
        base = POINT_FIELD_TYPES[f.datatype].newbyteorder(byteorder)
        formats.append(base if f.count == 1 else (base, (f.count,)))
    return np.dtype(
        {
            "names": [f.name for f in fields],
            "formats": formats,
            "offsets": [f.offset for f in fields],
            "itemsize": point_step,
        }
    )


def records_to_point_cloud(records, header=None):
    """Pack a structured array into a ``sensor_msgs/PointCloud2`` (one point per row).

    Parameters
    ----------
    records : numpy.ndarray
        1-D structured array. Column types: bool, int8/16/32/64, uint8/16/32/64,
        float32, float64, scalars or 1-D sub-arrays (``PointField.count``).
        Units are whatever the columns hold; the schemas in
        :mod:`fps_msgs_py.topics` fix them (degrees, mm, pixels, ...).
    header : std_msgs.msg.Header, optional
        Copied into the message (stamp = time the values were computed for,
        frame_id = frame of the coordinates). Default: an empty header.

    Returns
    -------
    sensor_msgs.msg.PointCloud2
        ``height = 1``, ``width = len(records)``, little-endian, packed rows,
        ``is_dense`` False if any float value is NaN or infinite.

    Raises
    ------
    MessageError
        Not a 1-D structured array, a column type PointCloud2 cannot carry, or
        a ``<name>_hi``/``<name>_lo`` field name that collides with another column.
    """
    records = np.asarray(records)
    if records.ndim != 1:
        raise MessageError(f"records must be 1-D, got shape {records.shape}")
    layout = _column_layout(records.dtype)
    fields, point_step = point_fields(records.dtype)
    names = [f.name for f in fields]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise MessageError(f"wire field names collide: {dup} (64-bit columns add '_hi'/'_lo' fields)")

    out = np.empty(len(records), dtype=_wire_dtype(fields, point_step, "<"))
    is_dense = True
    for name, base, _, wire in layout:
        column = records[name]
        if _is_split(base):
            # Bit pattern as uint64 (two's complement for int64), then the two halves.
            bits = np.asarray(column, dtype=base.newbyteorder("=")).view(np.uint64)
            out[wire[0][0]] = bits >> _SHIFT_32
            out[wire[1][0]] = bits & _MASK_32
        else:
            out[name] = column
            if base.kind == "f" and is_dense:
                is_dense = bool(np.isfinite(column).all())

    data = array.array("B")
    if out.nbytes:
        data.frombytes(out.view(np.uint8))
    msg = PointCloud2(
        height=1,
        width=len(records),
        fields=fields,
        is_bigendian=False,
        point_step=point_step,
        row_step=point_step * len(records),
        is_dense=is_dense,
    )
    msg.data = data
    if header is not None:
        msg.header = header
    return msg


def _message_wire(msg):
    """Validate the layout of ``msg`` and return ``(fields by name, rows as a structured array)``."""
    fields = list(msg.fields)
    by_name = {}
    for f in fields:
        if not f.name:
            raise MessageError("PointCloud2 has a PointField with an empty name")
        if f.name in by_name:
            raise MessageError(f"PointCloud2 has two PointFields named {f.name!r}")
        if f.datatype not in POINT_FIELD_TYPES:
            raise MessageError(f"field {f.name!r}: unknown PointField datatype {f.datatype}")
        if f.count < 1:
            raise MessageError(f"field {f.name!r}: count {f.count}, expected >= 1")
        end = f.offset + POINT_FIELD_TYPES[f.datatype].itemsize * f.count
        if end > msg.point_step:
            raise MessageError(
                f"field {f.name!r} (offset {f.offset}, {f.count} x {_type_name(f.datatype)}) ends at byte {end}, "
                f"beyond point_step {msg.point_step}"
            )
        by_name[f.name] = f
    ordered = sorted(fields, key=lambda f: f.offset)
    for a, b in zip(ordered, ordered[1:], strict=False):
        if a.offset + POINT_FIELD_TYPES[a.datatype].itemsize * a.count > b.offset:
            raise MessageError(f"fields {a.name!r} (offset {a.offset}) and {b.name!r} (offset {b.offset}) overlap")

    rows = msg.height * msg.width
    if msg.row_step != msg.point_step * msg.width:
        raise MessageError(
            f"row_step {msg.row_step} != point_step {msg.point_step} * width {msg.width} "
            "(padded rows are not supported)"
        )
    if len(msg.data) != msg.row_step * msg.height:
        raise MessageError(
            f"data has {len(msg.data)} bytes, expected row_step {msg.row_step} * height {msg.height} = "
            f"{msg.row_step * msg.height}"
        )
    if rows and msg.point_step == 0:
        raise MessageError(f"point_step is 0 for {rows} points")
    wire = _wire_dtype(fields, msg.point_step, ">" if msg.is_bigendian else "<")
    return by_name, np.frombuffer(msg.data, dtype=wire, count=rows) if rows else np.empty(0, dtype=wire)


def _expect(by_name, wire_name, datatype, count, column):
    f = by_name.get(wire_name)
    if f is None:
        what = f"field {wire_name!r}" + (f" (half of 64-bit column {column!r})" if wire_name != column else "")
        raise MessageError(f"PointCloud2 is missing {what}; it has {sorted(by_name)}")
    if f.datatype != datatype:
        raise MessageError(
            f"field {wire_name!r} has datatype {_type_name(f.datatype)}, expected {_type_name(datatype)}"
        )
    if f.count != count:
        raise MessageError(f"field {wire_name!r} has count {f.count}, expected {count}")


def _join(hi, lo, base):
    bits = (hi.astype(np.uint64) << _SHIFT_32) | lo.astype(np.uint64)
    return bits.view(np.int64) if base.kind == "i" else bits


def point_cloud_to_records(msg, dtype=None):
    """Unpack a ``sensor_msgs/PointCloud2`` into a structured array (one row per point).

    Parameters
    ----------
    msg : sensor_msgs.msg.PointCloud2
        Any layout: offsets, ``point_step``, ``count`` and ``is_bigendian`` are
        honoured; an organised cloud (``height > 1``) is flattened row-major.
    dtype : numpy.dtype, optional
        Expected structured dtype (e.g. ``schema.dtype``). Every column must
        be present with the datatype :func:`records_to_point_cloud` writes for
        it (64-bit integers as ``<name>_hi``/``<name>_lo`` UINT32); extra
        fields are ignored. Default: every field of the message, native byte
        order, with ``_hi``/``_lo`` UINT32 pairs joined into int64 columns.

    Returns
    -------
    numpy.ndarray
        A new array (it does not share memory with ``msg.data``) of length
        ``height * width``, with ``dtype`` if given.

    Raises
    ------
    MessageError
        ``row_step``/``point_step``/data length inconsistent, a field beyond
        ``point_step`` or overlapping another, an unknown datatype, or (with
        ``dtype``) a missing field or one with the wrong datatype or count.
    """
    by_name, wire = _message_wire(msg)
    if dtype is None:
        dtype = _default_dtype(msg.fields)
    dtype = np.dtype(dtype)
    layout = _column_layout(dtype)
    for name, _, count, wire_fields in layout:
        for wire_name, datatype in wire_fields:
            _expect(by_name, wire_name, datatype, count, name)

    out = np.empty(len(wire), dtype=dtype)
    for name, base, _, wire_fields in layout:
        if _is_split(base):
            out[name] = _join(wire[wire_fields[0][0]], wire[wire_fields[1][0]], base)
        else:
            out[name] = wire[name]
    return out


def _default_dtype(fields):
    """Record dtype for a message read without a schema: its own fields, ``_hi``/``_lo`` pairs joined."""
    by_name = {f.name: f for f in fields}
    names, formats = [], []
    for f in fields:
        if f.datatype == PointField.UINT32 and f.name.endswith((HI_SUFFIX, LO_SUFFIX)):
            stem = f.name[: -len(HI_SUFFIX)]
            hi, lo = by_name.get(stem + HI_SUFFIX), by_name.get(stem + LO_SUFFIX)
            paired = (
                hi is not None
                and lo is not None
                and hi.datatype == lo.datatype == PointField.UINT32
                and hi.count == lo.count
                and stem not in by_name
            )
            if paired:
                if f is hi:
                    names.append(stem)
                    formats.append(np.int64 if f.count == 1 else (np.int64, (f.count,)))
                continue
        base = POINT_FIELD_TYPES[f.datatype]  # _message_wire has rejected unknown datatypes
        names.append(f.name)
        formats.append(base if f.count == 1 else (base, (f.count,)))
    return np.dtype({"names": names, "formats": formats})
