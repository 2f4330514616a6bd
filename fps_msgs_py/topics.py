"""The message contract: topic names, message types, QoS, frame ids, units and record schemas.

This module is the single source of truth for what travels between the
fps_coords nodes. Only standard ``common_interfaces`` types are used, so any
ROS 2 or Foxglove tool can show every topic without a build step.

Record topics (target lists, robot tables, star lists, single state rows) are
``sensor_msgs/PointCloud2`` with one point per row and one named PointField
per column (see :mod:`fps_msgs_py.pointcloud`; int64 catalogue ids travel as
``<name>_hi``/``<name>_lo`` UINT32 pairs). Their columns are described by a
:class:`~fps_msgs_py.schema.RecordSchema`; use :meth:`RecordTopic.to_msg` and
:meth:`RecordTopic.from_msg`.

Header stamps are the time the values were computed for (UTC, see
:mod:`fps_msgs_py.stamps`); header frame ids name the frame of the coordinate
columns.

Angles are degrees everywhere except in ``sensor_msgs/JointState`` (radians,
REP 103); lengths in the wok are mm; detector positions are pixels.

Quality of service
------------------
:data:`LATCHED` (reliable, transient local, keep last 1)
    For state that changes rarely and that a node started or restarted later
    must still get: the design, the boresight, the guider scale. The publisher
    keeps the last message and hands it to every new subscriber. Both ends must
    use it: a transient-local subscriber and a volatile publisher are
    incompatible and nothing is delivered.
:data:`STREAM` (reliable, volatile, keep last 10)
    For per-cycle data (wok targets, robot commands and status, guider
    centroids, diagnostics). Reliable, because our rates are low (<= a few Hz)
    and a lost robot table is worse than a late one; volatile, because a late
    joiner must not act on a stale cycle; depth 10 absorbs a subscriber stalled
    for a few cycles.
:data:`CLOCK` (best effort, volatile, keep last 1)
    For ``/clock``, as rclpy's own sim-time subscription expects; only the
    newest time matters.
"""

import dataclasses

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, PointCloud2
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from .errors import MessageError
from .flags import FVCAction, MoveKind
from .schema import Column, RecordSchema

# --------------------------------------------------------------------------- QoS

LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: Latched with history: every sample of a state that changes every cycle (the guider scale) is
#: kept for a late joiner and none is overwritten before delivery (keep-last-1 can lose one).
LATCHED_HISTORY = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

STREAM = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: What the publishers of STREAM topics offer: the same, but transient local. Subscribers of the
#: suite keep :data:`STREAM` (volatile: a late joiner never acts on a stale cycle); the recorder
#: asks for transient local, so a subscription matched late by DDS (graph discovery is ahead of
#: matching under load) still records the first cycles from the writer's last 10. (Depth 100 was
#: tried as a wider retransmission window for a reader starved of CPU: the replay-loop test then
#: failed 3 times in 14 runs -- a second pass answered with other values, a robot node SIGKILLed at
#: shutdown -- against 0 in 8 at depth 10 on the same code; kept at 10.)
STREAM_OFFERED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: For the actual joint states (:data:`JOINT_STATES`): reliable, volatile, keep last 1000. In a
#: lockstep night the clock jumps over a whole move and the FPS publishes its 10 Hz states of
#: that span at once (300 for a 30 s move); a shorter history would overwrite states that a
#: reader (the recorder) has not acknowledged yet.
MOTION = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Reader queue of :attr:`Topic.queued_qos` (messages a busy node may fall behind by, per topic).
READER_QUEUE_DEPTH = 10

CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

# --------------------------------------------------------------------------- frame ids

FRAME_ICRS = "icrs"  #: ICRS (ra, dec), catalogue epoch given per row.
FRAME_OBSERVED = "observed"  #: topocentric observed (refracted) alt/az, hour angle.
FRAME_FOCAL = "focal"  #: telescope focal plane (mm).
FRAME_WOK = "wok"  #: wok frame (mm), fixed to the plate holding the robots and GFAs.
FRAME_TANGENT = "tangent"  #: tangent plane of one robot or GFA (mm).
FRAME_FVC = "fvc"  #: Fibre Viewing Camera detector (pixels).
#: Header frame of guider record sets: each row is in the frame ``gfa<gfa_id>`` of its own camera.
FRAME_GFA_ROWS = "gfa"
GFA_IDS = (1, 2, 3, 4, 5, 6)


def gfa_frame(gfa_id):
    """Frame id ``"gfa<N>"`` (pixels of guide camera ``N``, 1..6)."""
    if gfa_id not in GFA_IDS:
        raise MessageError(f"gfa_id {gfa_id!r} is not one of {GFA_IDS}")
    return f"gfa{int(gfa_id)}"


# --------------------------------------------------------------------------- units

DEG = "deg"
MM = "mm"
PIX = "pix"
MAS = "mas"
MAS_PER_YR = "mas/yr"
JULIAN_YEAR = "yr"  # Julian epoch, e.g. 2015.5
JD_UTC = "d"  # Julian Date, UTC (POSIX days, see fps_msgs_py.stamps)
MAG = "mag"
ADU = "adu"
SECONDS = "s"
UM = "um"  # micrometres: small offsets (FVC measurements)
MM_PER_PIX = "mm/pix"
ONE = "1"  # dimensionless ratio
NONE = ""  # ids, codes, counts and flags


# --------------------------------------------------------------------------- topic classes


@dataclasses.dataclass(frozen=True, kw_only=True)
class Topic:
    """One topic of the contract.

    Attributes
    ----------
    name : str
        Absolute topic name.
    msg_type : type
        Message class (a ``common_interfaces`` type).
    qos : rclpy.qos.QoSProfile
        Profile both publishers and subscribers use.
    frame_id : str
        ``header.frame_id`` of every message ("" where the type has no frame).
    doc : str
        What the topic carries and what its stamp means.
    """

    name: str
    msg_type: type
    qos: QoSProfile
    frame_id: str
    doc: str

    @property
    def publisher_qos(self):
        """The profile the topic's publishers offer: :data:`STREAM_OFFERED` for STREAM topics
        (compatible with :data:`STREAM` subscribers), else :attr:`qos`."""
        return STREAM_OFFERED if self.qos is STREAM else self.qos

    @property
    def queued_qos(self):
        """The profile a consumer that must act on *every* message asks for: :attr:`qos` with a
        reader queue of :data:`READER_QUEUE_DEPTH` (for a latched topic the writer still keeps its
        last 1 for a late joiner: depth is not part of QoS matching). A keep-last-1 reader loses a
        boresight whenever the next one arrives while its node is still busy with the previous one
        (a loaded replay lost two in a row, and the next update then waited for an older guider
        scale)."""
        if self.qos.depth >= READER_QUEUE_DEPTH:
            return self.qos
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=READER_QUEUE_DEPTH,
                          reliability=self.qos.reliability, durability=self.qos.durability)


@dataclasses.dataclass(frozen=True, kw_only=True)
class RecordTopic(Topic):
    """A ``sensor_msgs/PointCloud2`` topic whose points are rows of :attr:`schema`."""

    schema: RecordSchema

    def to_msg(self, records, stamp):
        """PointCloud2 of ``records`` (structured array or column mapping, schema units), stamped ``stamp``.

        ``stamp``: ``builtin_interfaces/Time``, ``rclpy.time.Time`` or int ns since the Unix epoch.
        """
        try:
            return self.schema.to_msg(records, stamp, self.frame_id)
        except MessageError as exc:
            raise MessageError(f"{self.name}: {exc}") from None

    def from_msg(self, msg):
        """Rows of ``msg`` as a structured array of ``schema.dtype``; checks the frame id too.

        Raises
        ------
        MessageError
            Prefixed with the topic name: malformed message, wrong frame id, or
            a column missing or mistyped (see :meth:`RecordSchema.from_msg`).
        """
        if msg.header.frame_id != self.frame_id:
            raise MessageError(f"{self.name}: header.frame_id {msg.header.frame_id!r}, expected {self.frame_id!r}")
        try:
            return self.schema.from_msg(msg)
        except MessageError as exc:
            raise MessageError(f"{self.name}: {exc}") from None


# --------------------------------------------------------------------------- shared columns


def _ra(doc="right ascension, ICRS"):
    return Column("ra", "f8", DEG, doc)


def _dec(doc="declination, ICRS"):
    return Column("dec", "f8", DEG, doc)


_CATALOG_ID = Column("catalog_id", "i8", NONE, "catalogue id (SDSS catalogid), exact int64; -1 = none")
_FIELD_ID = Column("field_id", "i4", NONE, "field id of the design this row belongs to")
#: Design identity (contract v2): every record of a design-dependent topic carries the design it
#: belongs to; a consumer never combines rows of two designs.
_DESIGN_ID = Column("design_id", "i4", NONE, "design id this row belongs to (-1: no design yet)")
_PMRA = Column("pmra", "f8", MAS_PER_YR, "proper motion in right ascension, times cos(dec); 0 if unknown")
_PMDEC = Column("pmdec", "f8", MAS_PER_YR, "proper motion in declination; 0 if unknown")
_PARALLAX = Column("parallax", "f8", MAS, "parallax; 0 if unknown")
_EPOCH = Column("epoch", "f8", JULIAN_YEAR, "Julian epoch of ra/dec (e.g. 2015.5 for Gaia DR2/DR3)")
_FIBER_TYPE = Column("fiber_type", "u1", NONE, "fps_msgs_py.flags.FiberType: 0 BOSS, 1 APOGEE, 2 METROLOGY")
_POSITIONER_ID = Column("positioner_id", "i4", NONE, "positioner (robot) id; -1 = unassigned")
_GFA_ID = Column("gfa_id", "i4", NONE, "guide camera 1..6 (frame gfa<gfa_id>)")
_X_PIX = Column("x_pix", "f8", PIX, "column position on the GFA detector (CCD frame of fps_coords.guide)")
_Y_PIX = Column("y_pix", "f8", PIX, "row position on the GFA detector (CCD frame of fps_coords.guide)")
_POSITION_ANGLE = Column(
    "position_angle", "f8", DEG, "position angle of the field, east of north (convention of fps_coords.field)"
)

# --------------------------------------------------------------------------- record schemas

FIELD_SCHEMA = RecordSchema(
    columns=(
        _FIELD_ID,
        Column("design_id", "i4", NONE, "design id"),
        Column("site_code", "u1", NONE, "fps_msgs_py.flags.Site: 0 APO, 1 LCO"),
        _ra("boresight right ascension, ICRS"),
        _dec("boresight declination, ICRS"),
        _POSITION_ANGLE,
        Column("jd_start", "f8", JD_UTC, "planned start of the observation, Julian Date UTC"),
    ),
    doc="The field being observed: boresight and position angle of the current design.",
    single_row=True,
)

TARGETS_SCHEMA = RecordSchema(
    columns=(
        _CATALOG_ID,
        _ra(),
        _dec(),
        _PMRA,
        _PMDEC,
        _PARALLAX,
        _EPOCH,
        _FIBER_TYPE,
        _POSITIONER_ID,
        Column("priority", "i4", NONE, "design priority, passed through unchanged"),
        Column("magnitude", "f4", MAG, "magnitude used in the design (band as in the design); NaN if unknown"),
        _DESIGN_ID,
    ),
    doc="One science, sky or standard target of the design and the fibre it is assigned to.",
)

GUIDE_STARS_SCHEMA = RecordSchema(
    columns=(
        _CATALOG_ID,
        _ra(),
        _dec(),
        _PMRA,
        _PMDEC,
        _PARALLAX,
        _EPOCH,
        Column("magnitude", "f4", MAG, "guide-band magnitude (Gaia G); NaN if unknown"),
        _GFA_ID,
        _DESIGN_ID,
    ),
    doc="One guide star of the design and the camera expected to see it.",
)

BORESIGHT_SCHEMA = RecordSchema(
    columns=(
        _FIELD_ID,
        _ra("boresight right ascension, ICRS"),
        _dec("boresight declination, ICRS"),
        _POSITION_ANGLE,
        Column("alt", "f8", DEG, "observed (refracted) altitude of the boresight"),
        Column("az", "f8", DEG, "observed azimuth of the boresight, north = 0, east = 90"),
        Column("parallactic_angle", "f8", DEG, "parallactic angle of the boresight"),
        Column("hour_angle", "f8", DEG, "local apparent hour angle, positive west, in [-180, 180)"),
        Column("flags", "u4", NONE, "fps_msgs_py.flags.BoresightFlags"),
        _DESIGN_ID,
    ),
    doc="Where the telescope points at the stamp time (header frame 'observed'; ra/dec are ICRS).",
    single_row=True,
)

WOK_TARGETS_SCHEMA = RecordSchema(
    columns=(
        _FIELD_ID,
        _CATALOG_ID,
        _POSITIONER_ID,
        _FIBER_TYPE,
        Column("priority", "i4", NONE, "design priority of the target (higher wins a collision); 0 if none"),
        Column("x_wok", "f8", MM, "wok x"),
        Column("y_wok", "f8", MM, "wok y"),
        Column("z_wok", "f8", MM, "wok z: always 0 (the wok model is planar: x_wok, y_wok are the projection on "
               "the wok's x-y plane; the focal surface's sag is not modelled)"),
        Column("flags", "u4", NONE, "fps_msgs_py.flags.WokTargetFlags"),
        _DESIGN_ID,
        Column("scale", "f8", ONE, "lineage: focal -> wok scale factor the projection used"),
        Column("scale_stamp_ns", "i8", NONE,
               "lineage: header stamp (exposure time, Unix ns) of the guider scale in force; 0 = none (site default)"),
    ),
    doc="One design target projected into the wok at the stamp time (the stamp is the boresight's: lineage).",
)

ROBOT_STATUS_SCHEMA = RecordSchema(
    columns=(
        _FIELD_ID,
        Column("positioner_id", "i4", NONE, "positioner (robot) id"),
        Column("alpha", "f8", DEG, "commanded alpha (first arm) angle"),
        Column("beta", "f8", DEG, "commanded beta (second arm) angle"),
        Column("catalog_id", "i8", NONE, "catalogue id of the target it serves; -1 = none"),
        Column("fiber_type", "u1", NONE, "FiberType of the fibre placed on the target"),
        Column("flags", "u4", NONE, "fps_msgs_py.flags.RobotFlags"),
        _DESIGN_ID,
    ),
    doc="One robot: the arm angles it is commanded to and why.",
)

GUIDER_EXPECTED_SCHEMA = RecordSchema(
    columns=(
        _GFA_ID,
        _CATALOG_ID,
        _X_PIX,
        _Y_PIX,
        Column("magnitude", "f4", MAG, "guide-band magnitude (Gaia G)"),
        _DESIGN_ID,
    ),
    doc="One guide star where it should appear on its camera at the stamp time.",
)

GUIDER_CENTROIDS_SCHEMA = RecordSchema(
    columns=(
        _GFA_ID,
        Column("catalog_id", "i8", NONE, "matched guide star; -1 = unmatched detection"),
        _X_PIX,
        _Y_PIX,
        Column("flux", "f8", ADU, "background-subtracted flux of the detection"),
        _DESIGN_ID,
    ),
    doc="One star detected on a guide camera (measured or simulated).",
)

GUIDER_SCALE_SCHEMA = RecordSchema(
    columns=(
        _FIELD_ID,
        Column("scale", "f8", ONE, "fitted plate-scale factor of this exposure (1 = nominal)"),
        Column("rotation", "f8", DEG, "fitted rotation about the wok centre, counter-clockwise"),
        Column("offset_x", "f8", MM, "fitted offset along wok x"),
        Column("offset_y", "f8", MM, "fitted offset along wok y"),
        Column("rms", "f8", MM, "RMS of the fit residuals, in the wok (mm)"),
        Column("n_stars", "i4", NONE, "number of stars in the fit"),
        Column("accepted", "u1", NONE, "1 if the fit entered the scale history, 0 if rejected"),
        Column("applied_scale", "f8", ONE, "scale factor in use after filtering (history mean, clipped)"),
        _DESIGN_ID,
        Column("exposure_ns", "i8", NONE, "lineage: stamp (Unix ns) of the centroids this fit is from; 0 = start-up row"),
    ),
    doc="The guider's scale/rotation/offset fit and the scale factor applied to the focal-plane model.",
    single_row=True,
)

SIM_TRUTH_SCHEMA = RecordSchema(
    columns=(
        Column("scale", "f8", ONE, "true focal -> wok scale factor the simulated cameras see"),
        Column("rotation", "f8", DEG, "true rotation error of the simulated sky"),
        Column("offset_x", "f8", MM, "true offset error along wok x"),
        Column("offset_y", "f8", MM, "true offset error along wok y"),
        Column("temperature", "f8", "C", "simulated ambient temperature"),
    ),
    doc="The simulator's truth at the stamp time (what the guider should measure).",
    single_row=True,
)

ROBOT_MOVES_SCHEMA = RecordSchema(
    columns=(
        _FIELD_ID,
        Column("positioner_id", "i4", NONE, "positioner (robot) id"),
        Column("status", "u1", NONE, "fps_coords.paths.PathStatus: 0 reached, 1 folded (unassigned), "
               "2 deadlocked (left folded), 3 left folded (other reason), 4 stuck / broken, 5 held (a correction "
               "not made: it would collide)"),
        Column("unfold", "u1", NONE, "kind of move (MOVE_FOLD, MOVE_UNFOLD, MOVE_CORRECTION): 1 the move to the "
               "configuration; 0 the fold after it; 2 an FVC correction of the configuration"),
        Column("target_alpha", "f8", DEG, "requested end alpha of the move"),
        Column("target_beta", "f8", DEG, "requested end beta of the move"),
        Column("duration", "f8", SECONDS, "duration of the whole move (same on every row)"),
        Column("min_clearance", "f8", MM, "closest approach (distance minus buffers) along the executed move, "
               "whole wok (same on every row)"),
        Column("plan_time", "f8", SECONDS, "wall time the planner took (same on every row)"),
        _DESIGN_ID,
        Column("config_stamp_ns", "i8", NONE, "lineage: stamp (Unix ns) of the robot status / wok table of "
               "the configuration moved to or folded from"),
    ),
    doc="One robot of a planned move: what the move does with it (the trajectory carries the angles).",
)

#: ROBOT_MOVES ``unfold`` values: the kind of move (fps_msgs_py.flags.MoveKind).
MOVE_FOLD, MOVE_UNFOLD, MOVE_CORRECTION = (int(k) for k in MoveKind)

#: FVC_FIT ``action`` values: what the loop does after this image (fps_msgs_py.flags.FVCAction).
FVC_DONE, FVC_CORRECT, FVC_GAVE_UP, FVC_FAILED = (int(a) for a in FVCAction)

_FVC_LINEAGE = (
    _FIELD_ID,
    _DESIGN_ID,
    Column("config_stamp_ns", "i8", NONE, "lineage: stamp (Unix ns) of the configuration (robot status) imaged"),
    Column("move_stamp_ns", "i8", NONE, "lineage: stamp (Unix ns) of the move whose end was imaged"),
    Column("iteration", "i4", NONE, "image of this configuration: 0 after the blind move, k after the k-th correction"),
)

FVC_CENTROIDS_SCHEMA = RecordSchema(
    columns=(
        Column("x_pix", "f8", PIX, "centroid column on the FVC detector"),
        Column("y_pix", "f8", PIX, "centroid row on the FVC detector"),
        Column("flux", "f8", ADU, "integrated flux of the spot"),
    ) + _FVC_LINEAGE,
    doc="One FVC image's spots (back-lit fiducials and metrology fibres, and whatever else shines); the "
        "detector does not know which is which.",
)

FVC_MEASURED_SCHEMA = RecordSchema(
    columns=(
        _POSITIONER_ID,
        Column("expected_x", "f8", MM, "wok x of the metrology fibre at the configuration's angles"),
        Column("expected_y", "f8", MM, "wok y of the metrology fibre at the configuration's angles"),
        Column("measured_x", "f8", MM, "measured wok x of the metrology fibre (turbulence removed); NaN: dark "
               "or ambiguous"),
        Column("measured_y", "f8", MM, "measured wok y of the metrology fibre; NaN: dark or ambiguous"),
        Column("offset_um", "f8", UM, "measured - expected, 2-D (NaN when not measured)"),
        Column("expected_alpha", "f8", DEG, "alpha of the configuration"),
        Column("expected_beta", "f8", DEG, "beta of the configuration"),
        Column("measured_alpha", "f8", DEG, "alpha from the measured position (inverse kinematics); NaN if none"),
        Column("measured_beta", "f8", DEG, "beta from the measured position; NaN if none"),
        Column("commanded_alpha", "f8", DEG, "alpha the robot was last sent to (the move imaged)"),
        Column("commanded_beta", "f8", DEG, "beta the robot was last sent to"),
        Column("new_alpha", "f8", DEG, "alpha of the correction (= commanded when not corrected)"),
        Column("new_beta", "f8", DEG, "beta of the correction (= commanded when not corrected)"),
        Column("flags", "u4", NONE, "fps_coords.fvc.CorrectionFlag bits: 1 dark, 2 ambiguous, 4 unreachable, "
               "8 clipped, 16 dead band, 32 excluded (no target), 64 at an angle limit"),
        Column("assigned", "u1", NONE, "1: the robot holds a target in this configuration (counted in RMS / p90)"),
        Column("correct", "u1", NONE, "1: the robot is to move to new_alpha / new_beta (the correction move)"),
        Column("turbulence_x_um", "f8", UM, "turbulence removed from measured_x"),
        Column("turbulence_y_um", "f8", UM, "turbulence removed from measured_y"),
    ) + _FVC_LINEAGE,
    doc="Per robot: what one FVC image measured and the correction computed from it.",
)

FVC_FIT_SCHEMA = RecordSchema(
    columns=(
        Column("action", "u1", NONE, "what follows this image: 0 done (p90 within the goal), 1 a correction "
               "move, 2 gave up (max images reached), 3 the fit failed"),
        Column("scale", "f8", MM_PER_PIX, "similarity scale, wok mm per FVC pixel"),
        Column("rotation", "f8", DEG, "rotation of the wok axes from the pixel axes"),
        Column("reflected", "u1", NONE, "1 if the image is mirrored"),
        Column("translation_x", "f8", MM, "wok x of pixel (0, 0) before the ZB field"),
        Column("translation_y", "f8", MM, "wok y of pixel (0, 0) before the ZB field"),
    ) + tuple(Column(f"zb_{k}", "f8", MM, f"Zhao-Burge term {k} coefficient (normalised at 330 mm)")
              for k in (0, 1, 2, 3, 4, 5, 6, 9, 20, 27, 28, 29, 30)) + (
        Column("fiducial_rms_um", "f8", UM, "RMS residual of the fiducials in the fit"),
        Column("n_fiducials", "i4", NONE, "fiducials in the final fit"),
        Column("n_centroids", "i4", NONE, "spots in the image"),
        Column("n_matched", "i4", NONE, "metrology fibres matched"),
        Column("n_dark", "i4", NONE, "metrology fibres dark (no spot within the final tolerance)"),
        Column("n_ambiguous", "i4", NONE, "metrology fibres ambiguous (a spot two of them claim)"),
        Column("n_spurious", "i4", NONE, "spots near no expected position"),
        Column("n_assigned", "i4", NONE, "robots holding a target"),
        Column("rms_um", "f8", UM, "RMS offset of the assigned robots measured"),
        Column("p90_um", "f8", UM, "90th percentile offset of the assigned robots measured"),
        Column("max_um", "f8", UM, "largest offset of the assigned robots measured"),
        Column("n_corrected", "i4", NONE, "robots the correction moves"),
        Column("turbulence_rms_um", "f8", UM, "RMS of the turbulence field removed at the robots (0: off)"),
        Column("compute_s", "f8", SECONDS, "wall time of fit + correction"),
    ) + _FVC_LINEAGE,
    doc="One FVC image's fit (similarity + ZB), its figures, and what the loop does next.",
    single_row=True,
)

SIM_FVC_SCHEMA = RecordSchema(
    columns=(
        Column("kind", "u1", NONE, "0 fiducial, 1 metrology fibre, 2 spurious spot"),
        Column("source_id", "i4", NONE, "fiducial index (kind 0), positioner id (kind 1), -1 (kind 2)"),
        Column("x_wok", "f8", MM, "true wok x of what shone (or would have: dark ones too)"),
        Column("y_wok", "f8", MM, "true wok y"),
        Column("centroid", "i4", NONE, "row of /fps/fvc/centroids it made; -1: dark or off the detector"),
        Column("turbulence_x_um", "f8", UM, "the image's true turbulence displacement at this point"),
        Column("turbulence_y_um", "f8", UM, "the image's true turbulence displacement at this point"),
        Column("shift_x", "f8", MM, "the image's flexure shift (same on every row)"),
        Column("shift_y", "f8", MM, "the image's flexure shift (same on every row)"),
    ) + _FVC_LINEAGE,
    doc="Simulated FVC only: the truth of one image.",
)

SIM_FIBRES_SCHEMA = RecordSchema(
    columns=(
        Column("positioner_id", "i4", NONE, "positioner (robot) id"),
        Column("alpha", "f8", DEG, "true alpha the robot reached (blind-move error included)"),
        Column("beta", "f8", DEG, "true beta the robot reached"),
        Column("x_wok", "f8", MM, "true wok x of its science (BOSS) fibre"),
        Column("y_wok", "f8", MM, "true wok y of its science (BOSS) fibre"),
        Column("moving", "u1", NONE, "1 while a trajectory is being executed"),
        Column("move_stamp_ns", "i8", NONE, "lineage: header stamp (Unix ns) of the last trajectory executed; 0 = none"),
    ),
    doc="Simulated FPS only: the truth of where each robot and fibre is.",
)

# --------------------------------------------------------------------------- topics

DESIGN_FIELD = RecordTopic(
    name="/fps/design/field",
    msg_type=PointCloud2,
    qos=LATCHED,
    frame_id=FRAME_ICRS,
    doc="Current field (one row). Stamp: when the design was loaded.",
    schema=FIELD_SCHEMA,
)
DESIGN_TARGETS = RecordTopic(
    name="/fps/design/targets",
    msg_type=PointCloud2,
    qos=LATCHED,
    frame_id=FRAME_ICRS,
    doc="Targets of the current design. Stamp: when the design was loaded.",
    schema=TARGETS_SCHEMA,
)
DESIGN_GUIDE_STARS = RecordTopic(
    name="/fps/design/guide_stars",
    msg_type=PointCloud2,
    qos=LATCHED,
    frame_id=FRAME_ICRS,
    doc="Guide stars of the current design. Stamp: when the design was loaded.",
    schema=GUIDE_STARS_SCHEMA,
)
BORESIGHT = RecordTopic(
    name="/fps/boresight",
    msg_type=PointCloud2,
    qos=LATCHED,
    frame_id=FRAME_OBSERVED,
    doc="Telescope pointing (one row). Stamp: the time alt/az/hour angle are computed for.",
    schema=BORESIGHT_SCHEMA,
)
WOK_TARGETS = RecordTopic(
    name="/fps/field/wok_targets",
    msg_type=PointCloud2,
    qos=STREAM,
    frame_id=FRAME_WOK,
    doc="Design targets in the wok. Stamp: the observing time of the projection.",
    schema=WOK_TARGETS_SCHEMA,
)
ROBOT_COMMANDS = Topic(
    name="/fps/robot/commands",
    msg_type=JointState,
    qos=STREAM,
    frame_id="",
    doc=(
        "Arm angles for every robot (fps_msgs_py.joints: joints '<positioner_id>_alpha'/'_beta', radians). "
        "Stamp: the observing time the angles are computed for."
    ),
)
ROBOT_STATUS = RecordTopic(
    name="/fps/robot/status",
    msg_type=PointCloud2,
    qos=STREAM,
    frame_id=FRAME_WOK,
    doc="Per-robot command details and flags. Stamp: same as the matching /fps/robot/commands.",
    schema=ROBOT_STATUS_SCHEMA,
)
GUIDER_EXPECTED = RecordTopic(
    name="/fps/guider/expected",
    msg_type=PointCloud2,
    qos=STREAM,
    frame_id=FRAME_GFA_ROWS,
    doc="Predicted guide-star pixels. Stamp: the time of the prediction.",
    schema=GUIDER_EXPECTED_SCHEMA,
)
GUIDER_CENTROIDS = RecordTopic(
    name="/fps/guider/centroids",
    msg_type=PointCloud2,
    qos=STREAM,
    frame_id=FRAME_GFA_ROWS,
    doc="Detected guide-star centroids. Stamp: mid-exposure time.",
    schema=GUIDER_CENTROIDS_SCHEMA,
)
GUIDER_SCALE = RecordTopic(
    name="/fps/guider/scale",
    msg_type=PointCloud2,
    qos=LATCHED_HISTORY,
    frame_id=FRAME_WOK,
    doc="Scale fit of one exposure and the applied scale (one row; latched, last 100 kept). Stamp: mid-exposure time of the fit.",
    schema=GUIDER_SCALE_SCHEMA,
)
DIAGNOSTICS = Topic(
    name="/diagnostics",
    msg_type=DiagnosticArray,
    qos=STREAM,
    frame_id="",
    doc="Per-target / per-robot problems (fps_msgs_py.diagnostics). Stamp: time of the check.",
)
CLOCK_TOPIC = Topic(
    name="/clock",
    msg_type=Clock,
    qos=CLOCK,
    frame_id="",
    doc="Simulated time (use_sim_time) published by the night simulator and replay.",
)
MARKERS = Topic(
    name="/fps/markers",
    msg_type=MarkerArray,
    qos=STREAM,
    frame_id=FRAME_WOK,
    doc="The wok live for Foxglove/RViz (fps_coords.nodes.markers): arms, fibres, targets, GFAs and fiducials "
        "as visualization_msgs/MarkerArray in metres, stamped with each robot status (the arms also with each "
        "joint state: the actual angles).",
)

SIM_TRUTH = RecordTopic(
    name="/fps/sim/truth",
    msg_type=PointCloud2,
    qos=STREAM,
    frame_id=FRAME_WOK,
    schema=SIM_TRUTH_SCHEMA,
    doc="Simulated nights only: the truth the simulated cameras see, one row per clock step. Stamp: sim time.",
)

ROBOT_TRAJECTORY = Topic(
    name="/fps/robot/trajectory",
    msg_type=JointTrajectory,
    qos=LATCHED,
    frame_id="",
    doc=(
        "The collision-checked move of every robot (fps_msgs_py.joints.path_to_joint_trajectory: joints "
        "'<positioner_id>_alpha'/'_beta', radians, linear between points). Stamp: the start of the move, which "
        "is the configuration's stamp (the robot status it moves to, or the one it folds from)."
    ),
)
ROBOT_MOVES = RecordTopic(
    name="/fps/robot/moves",
    msg_type=PointCloud2,
    qos=LATCHED,
    frame_id=FRAME_WOK,
    schema=ROBOT_MOVES_SCHEMA,
    doc="Per-robot result of each planned move (reached, deadlocked, folded, stuck). Stamp: the trajectory's.",
)
JOINT_STATES = Topic(
    name="/fps/robot/joint_states",
    msg_type=JointState,
    qos=MOTION,
    frame_id="",
    doc=(
        "The robots' actual arm angles (joints as /fps/robot/commands, radians), from the FPS (here the "
        "simulated one): every 0.1 s of sim time while a trajectory runs, else once per clock step (at most "
        "10 Hz). Stamp: the time the angles are for."
    ),
)
SIM_FIBRES = RecordTopic(
    name="/fps/sim/fibres",
    msg_type=PointCloud2,
    qos=STREAM,
    frame_id=FRAME_WOK,
    schema=SIM_FIBRES_SCHEMA,
    doc="Simulated FPS only: true angles and fibre positions at the start (moving 1) and end of every move, and "
        "once at start-up. Stamp: sim time (the move's start or end).",
)

FVC_CENTROIDS = RecordTopic(
    name="/fps/fvc/centroids",
    msg_type=PointCloud2,
    qos=STREAM,
    frame_id=FRAME_FVC,
    schema=FVC_CENTROIDS_SCHEMA,
    doc="The spots of one Fibre Viewing Camera image. Stamp: the image (the end of the move it images).",
)
FVC_MEASURED = RecordTopic(
    name="/fps/fvc/measured",
    msg_type=PointCloud2,
    qos=STREAM,
    frame_id=FRAME_WOK,
    schema=FVC_MEASURED_SCHEMA,
    doc="Per robot, the FVC measurement of one image and its correction. Stamp: the image's.",
)
FVC_FIT = RecordTopic(
    name="/fps/fvc/fit",
    msg_type=PointCloud2,
    qos=STREAM,
    frame_id=FRAME_FVC,
    schema=FVC_FIT_SCHEMA,
    doc="The FVC fit of one image (pixels -> wok) and the loop's decision. Stamp: the image's.",
)
SIM_FVC = RecordTopic(
    name="/fps/sim/fvc",
    msg_type=PointCloud2,
    qos=STREAM,
    frame_id=FRAME_WOK,
    schema=SIM_FVC_SCHEMA,
    doc="Simulated FVC only: what made each spot of an image, and the dark ones. Stamp: the image's.",
)

#: Every topic of the contract, by name.
TOPICS = {
    t.name: t
    for t in (
        DESIGN_FIELD,
        DESIGN_TARGETS,
        DESIGN_GUIDE_STARS,
        BORESIGHT,
        WOK_TARGETS,
        ROBOT_COMMANDS,
        ROBOT_STATUS,
        GUIDER_EXPECTED,
        GUIDER_CENTROIDS,
        GUIDER_SCALE,
        DIAGNOSTICS,
        CLOCK_TOPIC,
        MARKERS,
        SIM_TRUTH,
        ROBOT_TRAJECTORY,
        ROBOT_MOVES,
        JOINT_STATES,
        SIM_FIBRES,
        FVC_CENTROIDS,
        FVC_MEASURED,
        FVC_FIT,
        SIM_FVC,
    )
}
#: The PointCloud2 record topics, by name.
RECORD_TOPICS = {name: t for name, t in TOPICS.items() if isinstance(t, RecordTopic)}
