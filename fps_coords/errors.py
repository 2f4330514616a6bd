"""The one exception family of fps_coords.

Configuration and programmer errors raise; per-point problems (a target outside the field
model, a point out of a robot's reach, a NaN coordinate) never raise: they come back as
``False`` in the ``ok`` / ``reachable`` mask of the transform that met them.
"""


class FPSError(Exception):
    """Base class of every exception raised by fps_coords."""


class ConfigurationError(FPSError):
    """A bad context value: unknown site, robot, GFA, fibre, wavelength without a model..."""


class CalibrationError(ConfigurationError):
    """A metrology / calibration file that is missing, malformed or incomplete.

    The message names the file and, where it applies, the row and the column.
    """

    def __init__(self, message, *, path=None, row=None, column=None):
        where = []
        if path is not None:
            where.append(f"file {path}")
        if row is not None:
            where.append(f"row {row}")
        if column is not None:
            where.append(f"column {column!r}")
        full = f"{message} ({', '.join(where)})" if where else message
        super().__init__(full)
        self.path = path
        self.row = row
        self.column = column


class InputError(FPSError, ValueError):
    """Arguments of the wrong shape or type, or a scalar context value out of its domain."""
