"""What a picture of the wok shows, as numpy arrays in wok mm: no matplotlib, no rclpy.

A :class:`WokScene` is built either from a design file and a time (:func:`scene_from_design`,
which runs the node logic: pointing -> field -> robots with the robot node's collision model,
so no log is needed) or from decoded log rows (:func:`scene_from_rows`, used by
:mod:`fps_coords.plot.logdata`). The drawing (:mod:`fps_coords.plot.wok`) and the live markers
node (:mod:`fps_coords.nodes.markers`) both take their geometry from :func:`robot_geometry`.

Robot geometry (all wok mm, RobotTable order unless ``robots`` is given):

* alpha axis: the robot's tangent origin, ``tangent_to_wok(0, 0)`` (with the measured dx, dy);
* beta axis: the point (0, 0) of the beta-arm frame, l_alpha (cos a, sin a) in the tangent
  frame (``positioner_to_tangent`` with a zero fibre position);
* fibre: ``Instrument.convert(alpha, beta, from_frame="positioner", to_frame="wok")`` of the
  robot's assigned fibre (BOSS when it has none): the alpha arm is drawn alpha axis -> beta
  axis, the beta arm beta axis -> fibre;
* patrol annulus of that fibre: |l_alpha - r_F| <= r <= l_alpha + r_F, r_F = |(x_beta, y_beta)|.
"""

from dataclasses import dataclass, field

import numpy as np

from fps_msgs_py.flags import FiberType, RobotFlags, Site, WokTargetFlags

from ..collision import GFA_CHIP_HALF_WIDTH
from ..instrument import Instrument
from ..positioner import positioner_to_tangent
from ..tangent import tangent_to_wok

FIBER_NAMES = {int(FiberType.BOSS): "boss", int(FiberType.APOGEE): "apogee", int(FiberType.METROLOGY): "metrology"}

#: Robot states (``WokScene.robot_state``), in drawing priority.
ROBOT_OK, ROBOT_UNASSIGNED, ROBOT_UNREACHABLE, ROBOT_COLLISION = "ok", "unassigned", "unreachable", "collision"
#: Target states (``WokScene.target_state``).
TARGET_OK, TARGET_UNREACHABLE, TARGET_OUT_OF_FIELD, TARGET_COLLISION, TARGET_UNASSIGNED = (
    "ok", "unreachable", "out_of_field", "collision", "unassigned")


@dataclass(frozen=True)
class RobotGeometry:
    """Per robot (N,): ``positioner_id``, ``fiber`` (name), ``alpha``/``beta`` (deg commanded);
    (N, 2) wok mm: ``alpha_axis``, ``beta_axis``, ``fibre``; ``r_inner``/``r_outer`` (N,) mm."""

    positioner_id: np.ndarray
    fiber: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    alpha_axis: np.ndarray
    beta_axis: np.ndarray
    fibre: np.ndarray
    r_inner: np.ndarray
    r_outer: np.ndarray


def robot_geometry(instrument, alpha, beta, fiber="boss", robots=None):
    """Arms and fibre of robots (positioner ids ``robots``; default all, RobotTable order) at
    commanded ``alpha``, ``beta`` (deg, scalar or per robot); ``fiber`` names or FiberType codes
    (scalar or per robot). Returns a :class:`RobotGeometry` (wok mm)."""
    r = instrument.robots
    idx = np.arange(len(r)) if robots is None else np.atleast_1d(r.index(np.asarray(robots)))
    n = len(idx)
    pid = r.positioner_id[idx]
    alpha = np.broadcast_to(np.asarray(alpha, float), (n,)).copy()
    beta = np.broadcast_to(np.asarray(beta, float), (n,)).copy()
    fib = np.asarray(fiber)
    if fib.dtype.kind in "iu":
        fib = np.array([FIBER_NAMES.get(int(f), "boss") for f in np.broadcast_to(fib, (n,))])
    fib = np.broadcast_to(fib, (n,)).astype(str)
    frame = dict(origin=r.origin[idx], x_hat=r.x_hat[idx], y_hat=r.y_hat[idx], offset=r.offset[idx])
    zero = np.zeros(n)
    ax, ay, _ = tangent_to_wok(zero, zero, **frame)
    tx, ty, _ = positioner_to_tangent(alpha, beta, alpha_length=r.alpha_length[idx], fiber_x=0.0, fiber_y=0.0,
                                      alpha_offset=r.alpha_offset[idx], beta_offset=r.beta_offset[idx])
    bx, by, _ = tangent_to_wok(tx, ty, **frame)
    if n:
        fx, fy, _ = instrument.convert(alpha, beta, from_frame="positioner", to_frame="wok", robot=pid, fiber=fib)
    else:
        fx = fy = zero
    fxy = r.fiber_xy(fib, idx) if n else np.zeros((0, 2))
    rf = np.hypot(fxy[..., 0], fxy[..., 1])
    la = r.alpha_length[idx]
    st = lambda a, b: np.stack([np.reshape(a, n), np.reshape(b, n)], -1)  # noqa: E731
    return RobotGeometry(pid, fib, alpha, beta, st(ax, ay), st(bx, by), st(fx, fy), np.abs(la - rf), la + rf)


def gfa_outlines(instrument):
    """(gfa_id (G,), outlines (G, 5, 2) wok mm): each chip's 27.648 mm square, closed, drawn in its
    own tangent frame (corners at +-13.824 mm along the CCD rows and columns)."""
    g = instrument.gfas
    h = GFA_CHIP_HALF_WIDTH
    cx = np.array([-h, h, h, -h, -h])
    cy = np.array([-h, -h, h, h, -h])
    out = np.empty((len(g.gfa_id), 5, 2))
    for k in range(len(g.gfa_id)):
        x, y, _ = tangent_to_wok(cx, cy, origin=g.origin[k], x_hat=g.x_hat[k], y_hat=g.y_hat[k])
        out[k] = np.stack([x, y], -1)
    return np.asarray(g.gfa_id), out


def guide_pixels_to_wok(instrument, gfa_id, x_pix, y_pix):
    """Guide-camera pixels -> (N, 2) wok mm (NaN where not finite)."""
    gfa_id = np.asarray(gfa_id, np.int64)
    if not len(gfa_id):
        return np.zeros((0, 2))
    x, y, _ = instrument.convert(np.asarray(x_pix, float), np.asarray(y_pix, float), from_frame="guide",
                                 to_frame="wok", gfa=gfa_id)
    return np.stack([np.ravel(x), np.ravel(y)], -1)


@dataclass
class WokScene:
    """Everything :func:`fps_coords.plot.wok.draw_wok` draws (wok mm).

    Robots: ``robots`` (:class:`RobotGeometry`) and ``robot_state`` (N,) one of ROBOT_*.
    Targets (M,): ``target_xy`` (M, 2), ``target_fiber`` (names), ``target_positioner``,
    ``target_state`` one of TARGET_*. ``gfa_id``, ``gfa_outline`` (G, 5, 2); guide stars
    ``guide_expected`` / ``guide_measured`` (K, 2) (None: not available); ``fiducials`` (F, 2).
    Context: ``site``, ``field_id``, ``design_id``, ``position_angle`` (deg), ``time_ns`` (UTC ns),
    ``source`` (what it was built from), ``notes`` (what could not be drawn and why).
    """

    site: str
    robots: RobotGeometry
    robot_state: np.ndarray
    target_xy: np.ndarray
    target_fiber: np.ndarray
    target_positioner: np.ndarray
    target_state: np.ndarray
    gfa_id: np.ndarray
    gfa_outline: np.ndarray
    fiducials: np.ndarray
    guide_expected: np.ndarray = None
    guide_measured: np.ndarray = None
    field_id: int = -1
    design_id: int = -1
    position_angle: float = float("nan")
    time_ns: int = None
    source: str = ""
    notes: list = field(default_factory=list)

    def counts(self):
        """{state: count} of robots and targets (for titles, legends and summaries)."""
        out = {f"robots_{s}": int((self.robot_state == s).sum())
               for s in (ROBOT_OK, ROBOT_UNASSIGNED, ROBOT_UNREACHABLE, ROBOT_COLLISION)}
        out.update({f"targets_{s}": int((self.target_state == s).sum())
                    for s in (TARGET_OK, TARGET_UNREACHABLE, TARGET_OUT_OF_FIELD, TARGET_COLLISION,
                              TARGET_UNASSIGNED)})
        return out


def robot_states(flags):
    """ROBOT_* state per robot from RobotFlags (collision > unreachable > unassigned > ok)."""
    flags = np.asarray(flags, np.uint32)
    state = np.full(len(flags), ROBOT_OK, dtype=object)
    state[(flags & int(RobotFlags.UNASSIGNED_PARKED)) != 0] = ROBOT_UNASSIGNED
    state[(flags & int(RobotFlags.UNREACHABLE)) != 0] = ROBOT_UNREACHABLE
    state[(flags & int(RobotFlags.COLLISION_FALLBACK)) != 0] = ROBOT_COLLISION
    return state.astype(str)


def scene_from_rows(instrument, status, wok, *, guide_expected=None, guide_measured=None, field_id=None,
                    design_id=-1, position_angle=float("nan"), time_ns=None, source=""):
    """A scene from ROBOT_STATUS columns ``status`` and WOK_TARGETS columns ``wok`` (mappings of
    arrays, the contract's units); optional GUIDER_EXPECTED / GUIDER_CENTROIDS columns."""
    inst = instrument
    notes = []
    pid = np.asarray(status["positioner_id"], np.int64)
    known = np.isin(pid, inst.robots.positioner_id)
    if not known.all():
        notes.append(f"{int((~known).sum())} robots of the status are not in the {inst.site.name} metrology")
    sel = {k: np.asarray(v)[known] for k, v in status.items()}
    flags = np.asarray(sel["flags"], np.uint32)
    state = robot_states(flags)
    geom = robot_geometry(inst, sel["alpha"], sel["beta"], np.asarray(sel["fiber_type"], np.int64),
                          robots=sel["positioner_id"])
    by_pid = {int(p): k for k, p in enumerate(geom.positioner_id)}

    n = len(wok["positioner_id"]) if wok is not None else 0
    if n:
        txy = np.stack([np.asarray(wok["x_wok"], float), np.asarray(wok["y_wok"], float)], -1)
        tpid = np.asarray(wok["positioner_id"], np.int64)
        tfib = np.array([FIBER_NAMES.get(int(f), "boss") for f in wok["fiber_type"]])
        tflags = np.asarray(wok["flags"], np.uint32)
        tcat = np.asarray(wok["catalog_id"], np.int64)
        rows = np.array([by_pid.get(int(p), -1) for p in tpid], np.int64)
        tstate = np.full(n, TARGET_OK, dtype=object)
        rstate = np.where(rows >= 0, state[np.maximum(rows, 0)], ROBOT_UNASSIGNED)
        served = (rows >= 0) & (np.asarray(sel["catalog_id"], np.int64)[np.maximum(rows, 0)] == tcat)
        tstate[(tpid < 0) | ((tflags & int(WokTargetFlags.UNASSIGNED)) != 0)] = TARGET_UNASSIGNED
        tstate[served & (rstate == ROBOT_COLLISION)] = TARGET_COLLISION
        unreach = (served & (rstate == ROBOT_UNREACHABLE)) | ((tflags & int(WokTargetFlags.OUTSIDE_PATROL_AREA)) != 0)
        tstate[unreach] = TARGET_UNREACHABLE
        out = ((tflags & int(WokTargetFlags.OUTSIDE_FIELD_MODEL | WokTargetFlags.BELOW_HORIZON)) != 0)
        out |= ~np.isfinite(txy).all(1)
        tstate[out] = TARGET_OUT_OF_FIELD
        # A target without a finite wok position is drawn at its robot's alpha axis.
        lost = ~np.isfinite(txy).all(1)
        at_robot = lost & (rows >= 0)
        txy[at_robot] = geom.alpha_axis[rows[at_robot]]
        if (lost & (rows < 0)).any():
            notes.append(f"{int((lost & (rows < 0)).sum())} targets without a wok position or robot are not drawn")
        if at_robot.any():
            notes.append(f"{int(at_robot.sum())} targets without a wok position drawn at their robot's centre")
        tstate = tstate.astype(str)
    else:
        txy, tfib, tpid, tstate = np.zeros((0, 2)), np.zeros(0, str), np.zeros(0, np.int64), np.zeros(0, str)
        notes.append("no wok targets")
    gid, outline = gfa_outlines(inst)
    ge = gm = None
    if guide_expected is not None and len(guide_expected["gfa_id"]):
        ge = guide_pixels_to_wok(inst, guide_expected["gfa_id"], guide_expected["x_pix"], guide_expected["y_pix"])
    if guide_measured is not None and len(guide_measured["gfa_id"]):
        gm = guide_pixels_to_wok(inst, guide_measured["gfa_id"], guide_measured["x_pix"], guide_measured["y_pix"])
    if field_id is None:
        field_id = int(np.asarray(status["field_id"])[0]) if len(status["field_id"]) else -1
    return WokScene(inst.site.name, geom, state, txy, tfib, tpid, tstate, gid, outline,
                    np.asarray(inst.fiducials.xy, float), ge, gm, int(field_id), int(design_id),
                    float(position_angle), time_ns, source, notes)


def scene_from_design(path, time=None, *, scale=None, instrument=None, collisions=True):
    """The scene of design file ``path`` observed at ``time`` (ISO UTC, JD or datetime; default the
    design's own time) with the node logic: boresight (PointingLogic), wok targets (FieldLogic at
    ``scale``, default the site's), robot angles (RobotLogic with the robot node's default collision
    model when ``collisions``) and the expected guide-star positions. No log needed."""
    from ..design import default_collision_model, read_design
    from ..nodes.logic import FieldLogic, PointingLogic, RobotLogic, design_columns, expected_guide_pixels
    from ..times import jd_to_unix_ns, utc_jd

    doc = read_design(path)[0]
    fld, tcols, gcols = design_columns(path)
    site = Site(int(fld["site_code"])).name
    inst = instrument if instrument is not None else Instrument(site)
    when = time if time is not None else doc.get("time")
    if when is None:
        from ..errors import ConfigurationError

        raise ConfigurationError(f"design {path!r} has no time: give one")
    time_ns = jd_to_unix_ns(*utc_jd(when))
    bore = PointingLogic(inst.site).compute(field_id=fld["field_id"], ra=fld["ra"], dec=fld["dec"],
                                            position_angle=fld["position_angle"], time_ns=time_ns)
    field_logic = FieldLogic(inst)
    wok = field_logic.compute(tcols, bore, time_ns, scale)
    robot = RobotLogic(inst, collisions=default_collision_model(inst) if collisions else None)
    status, _ = robot.compute(wok)
    obs = field_logic.observation(bore, time_ns, scale)
    expected, on = expected_guide_pixels(inst, obs, gcols)
    expected = {k: np.asarray(v)[on] for k, v in expected.items()}
    return scene_from_rows(inst, status, wok, guide_expected=expected, field_id=fld["field_id"],
                           design_id=fld["design_id"], position_angle=fld["position_angle"], time_ns=time_ns,
                           source=f"design {path}")
