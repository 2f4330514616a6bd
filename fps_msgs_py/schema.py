"""Record schemas: the ordered, typed, unit-carrying columns of a PointCloud2 topic.

A :class:`RecordSchema` says what one row of a topic is. It builds and checks
numpy structured arrays (:meth:`~RecordSchema.from_columns`,
:meth:`~RecordSchema.coerce`) and converts them to and from
``sensor_msgs/PointCloud2`` (:meth:`~RecordSchema.to_msg`,
:meth:`~RecordSchema.from_msg`). The schemas themselves live in
:mod:`fps_msgs_py.topics`.

Casting rules (applied column by column, never per row)
-------------------------------------------------------
- float columns take any bool, integer or float input (float64 -> float32
  rounds: the schema decides the precision);
- integer columns take bool or integer input whose values fit; floats are
  refused rather than silently truncated;
- anything else (strings, objects, complex) is refused.
"""

import dataclasses
import functools
from collections.abc import Mapping

import numpy as np

from .errors import MessageError
from .pointcloud import point_cloud_to_records, records_to_point_cloud
from .stamps import make_header


@dataclasses.dataclass(frozen=True)
class Column:
    """One column of a record schema.

    Attributes
    ----------
    name : str
        Column (and PointField) name, snake_case.
    dtype : numpy.dtype
        Type in memory; the wire type follows from it (int64 -> ``_hi``/``_lo`` UINT32 pair).
    unit : str
        Unit of the values (``"deg"``, ``"mm"``, ``"pix"``, ...; ``""`` for ids, codes and flags).
    doc : str
        Meaning, frame and conventions of the values.
    """

    name: str
    dtype: np.dtype
    unit: str
    doc: str

    def __post_init__(self):
        object.__setattr__(self, "dtype", np.dtype(self.dtype))


def _cast_column(name, values, dtype):
    """``values`` as an array of ``dtype``, under the casting rules of this module."""
    values = np.asarray(values)
    src = values.dtype
    if dtype.kind == "f":
        ok = src.kind in "biuf"
    elif dtype.kind in "iu":
        ok = src.kind in "biu"
        if ok and not np.can_cast(src, dtype, "safe") and values.size:
            info = np.iinfo(dtype)
            low, high = values.min(), values.max()
            if low < info.min or high > info.max:
                bad = low if low < info.min else high
                raise MessageError(f"column {name!r}: value {bad} does not fit {dtype}")
    elif dtype.kind == "b":
        ok = src.kind == "b"
    else:
        ok = False
    if not ok:
        raise MessageError(f"column {name!r}: cannot store {src} values as {dtype}")
    return values.astype(dtype, copy=False)


@dataclasses.dataclass(frozen=True)
class RecordSchema:
    """Ordered columns of one record topic.

    Attributes
    ----------
    columns : tuple of Column
        In wire order.
    doc : str
        What one row is.
    single_row : bool
        True for state topics that carry exactly one row per message
        (field, boresight, guider scale).
    """

    columns: tuple
    doc: str
    single_row: bool = False

    def __post_init__(self):
        names = [c.name for c in self.columns]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate column names in schema: {names}")

    @functools.cached_property
    def dtype(self):
        """numpy structured dtype of one row (native byte order, packed)."""
        return np.dtype([(c.name, c.dtype) for c in self.columns])

    @property
    def names(self):
        """Column names, in order."""
        return tuple(c.name for c in self.columns)

    @property
    def units(self):
        """``{column name: unit}``."""
        return {c.name: c.unit for c in self.columns}

    def column(self, name):
        """The :class:`Column` called ``name`` (KeyError if there is none)."""
        for c in self.columns:
            if c.name == name:
                return c
        raise KeyError(name)

    def empty(self, n=0):
        """``n`` zero-filled rows (a structured array of :attr:`dtype`)."""
        return np.zeros(n, dtype=self.dtype)

    def _check_names(self, given):
        missing = [n for n in self.names if n not in given]
        extra = [n for n in given if n not in self.names]
        if missing or extra:
            raise MessageError(f"columns do not match the schema: missing {missing}, unknown {extra}")

    def from_columns(self, **columns):
        """Rows built from one array (or scalar) per column, broadcast to a common length.

        Every schema column must be given and no other; values are cast under
        the module's casting rules (units are the columns' units).

        Returns
        -------
        numpy.ndarray
            1-D structured array of :attr:`dtype`.
        """
        self._check_names(list(columns))
        try:
            arrays = np.broadcast_arrays(*(np.asarray(columns[n]) for n in self.names))
        except ValueError as exc:
            shapes = {n: np.shape(columns[n]) for n in self.names}
            raise MessageError(f"column lengths do not broadcast: {shapes}") from exc
        if arrays and arrays[0].ndim > 1:
            raise MessageError(f"columns must be 1-D or scalars, got shape {arrays[0].shape}")
        n = arrays[0].size if arrays and arrays[0].ndim == 1 else 1
        out = np.empty(n, dtype=self.dtype)
        for c, values in zip(self.columns, arrays, strict=True):
            out[c.name] = _cast_column(c.name, values, c.dtype)
        return out

    def coerce(self, records):
        """``records`` as a structured array of exactly :attr:`dtype`.

        Parameters
        ----------
        records : numpy.ndarray or Mapping[str, array_like]
            A 1-D structured array with exactly the schema's column names (any
            order, castable types), or a mapping for :meth:`from_columns`.
        """
        if isinstance(records, Mapping):
            return self.from_columns(**records)
        records = np.asarray(records)
        if records.dtype.names is None:
            raise MessageError(f"records must be a structured array or a mapping, got dtype {records.dtype}")
        if records.ndim != 1:
            raise MessageError(f"records must be 1-D, got shape {records.shape}")
        if records.dtype == self.dtype:
            return records
        self._check_names(records.dtype.names)
        out = np.empty(len(records), dtype=self.dtype)
        for c in self.columns:
            out[c.name] = _cast_column(c.name, records[c.name], c.dtype)
        return out

    def _check_rows(self, n):
        if self.single_row and n != 1:
            raise MessageError(f"this topic carries exactly one row per message, got {n}")

    def to_msg(self, records, stamp, frame_id):
        """``sensor_msgs/PointCloud2`` of ``records`` (see :meth:`coerce`).

        Parameters
        ----------
        records : numpy.ndarray or Mapping[str, array_like]
            Rows in the schema's units.
        stamp : builtin_interfaces.msg.Time, rclpy.time.Time or int
            Time the values were computed for (int: ns since the Unix epoch).
        frame_id : str
            Frame of the coordinates (the topic's frame).
        """
        records = self.coerce(records)
        self._check_rows(len(records))
        return records_to_point_cloud(records, make_header(stamp, frame_id))

    def from_msg(self, msg):
        """Rows of a ``sensor_msgs/PointCloud2`` as a structured array of :attr:`dtype`.

        Raises
        ------
        MessageError
            The message is malformed, lacks a column or has it with another
            type, or (single-row schemas) does not hold exactly one row.
        """
        self._check_rows(msg.height * msg.width)
        return point_cloud_to_records(msg, self.dtype)
