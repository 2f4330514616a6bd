"""Enumerations and per-row flag bits of the message contract (no ROS import here).

Flags columns are ``uint32``; each topic with a ``flags`` column has its own
:class:`enum.IntFlag`. Bits are independent: a row can carry several, and 0
means "nothing to report". Bit values are part of the wire contract: never
renumber a bit, only add new ones (unknown bits must be tolerated by readers;
:func:`fps_msgs_py.diagnostics.flags_status` reports them as unknown).
"""

import enum


class Site(enum.IntEnum):
    """``site_code`` of ``/fps/design/field``."""

    APO = 0  #: Apache Point Observatory, 2.5 m Sloan telescope (northern FPS).
    LCO = 1  #: Las Campanas Observatory, 2.5 m du Pont telescope (southern FPS).


class FiberType(enum.IntEnum):
    """``fiber_type`` column: which of a robot's fibres a row refers to."""

    BOSS = 0  #: optical spectrograph fibre.
    APOGEE = 1  #: infrared spectrograph fibre.
    METROLOGY = 2  #: back-illuminated metrology fibre (seen by the FVC).


class BoresightFlags(enum.IntFlag):
    """``flags`` of ``/fps/boresight``."""

    BELOW_ALT_LIMIT = 1 << 0  #: altitude below the telescope's lower pointing limit (site configuration).
    BELOW_HORIZON = 1 << 1  #: altitude below 0 deg: the field has not risen or has set (BELOW_ALT_LIMIT is set too).
    NEAR_ZENITH = 1 << 2  #: altitude above the upper limit where the azimuth rate becomes untrackable.
    IERS_EXTRAPOLATED = 1 << 3  #: time outside the bundled IERS table; UT1-UTC and polar motion extrapolated.


class WokTargetFlags(enum.IntFlag):
    """``flags`` of ``/fps/field/wok_targets``."""

    OUTSIDE_FIELD_MODEL = 1 << 0  #: beyond the radius where the optical (field/focal) model is calibrated.
    BELOW_HORIZON = 1 << 1  #: the target is below the horizon at the stamp time; wok position meaningless.
    UNASSIGNED = 1 << 2  #: no positioner assigned (``positioner_id == -1``).
    OUTSIDE_PATROL_AREA = 1 << 3  #: outside the reach of its assigned positioner's fibre.


class RobotFlags(enum.IntFlag):
    """``flags`` of ``/fps/robot/status``."""

    UNASSIGNED_PARKED = 1 << 0  #: no target assigned; the robot is commanded to its park position.
    UNREACHABLE = 1 << 1  #: the assigned target has no inverse-kinematics solution; parked instead.
    COLLISION_FALLBACK = 1 << 2  #: the target would collide with a neighbour; sent to a collision-free fallback.
    DISABLED = 1 << 3  #: robot disabled/offline in the calibration; it stays where it is.


class MoveKind(enum.IntEnum):
    """``unfold`` column of ``/fps/robot/moves``: the kind of move."""

    FOLD = 0  #: the fold after a field.
    UNFOLD = 1  #: the move to a new configuration.
    CORRECTION = 2  #: an FVC correction of the configuration.


class FVCAction(enum.IntEnum):
    """``action`` of ``/fps/fvc/fit``: what the FVC loop does after an image."""

    DONE = 0  #: the 90th percentile offset is within the goal: no more images.
    CORRECT = 1  #: a correction move follows, then another image.
    GAVE_UP = 2  #: the last image allowed (or nothing left to correct), goal not met.
    FAILED = 3  #: the image could not be fitted.
