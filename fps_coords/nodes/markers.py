"""Markers node: the focal plane live as ``visualization_msgs/MarkerArray`` on ``/fps/markers``.

Subscribes ROBOT_STATUS, WOK_TARGETS and JOINT_STATES (``/fps/robot/joint_states``, the robots'
actual angles from the FPS). Publishes, in frame ``wok`` and in **metres** (REP 103; the
contract's wok mm / 1000, z = 0: the wok model is planar), one marker per namespace with a stable
id (each update replaces it in place):

=================  ==  ==========  =====================================================
ns                 id  type        what
=================  ==  ==========  =====================================================
``alpha_arms``     1   LINE_LIST   alpha axis -> beta axis of every robot (2 points each)
``beta_arms``      2   LINE_LIST   beta axis -> assigned fibre (BOSS if none)
``fibres``         3   POINTS      fibre positions
``targets``        4   SPHERE_LIST wok targets (finite positions only)
``gfas``           5   LINE_LIST   the six GFA chip outlines (4 edges each)
``fiducials``      6   POINTS      fiducials
=================  ==  ==========  =====================================================

* On every **robot status**: all six, stamped with it (:func:`build_markers`).
* On every **joint state**: the three arm namespaces at the joint state's angles, stamped with
  the joint state, plus the ``targets`` / ``gfas`` / ``fiducials`` markers of the last status
  unchanged (its stamp), so every array is the whole picture (:func:`joint_state_markers`).
  Before any status the robots are those of the wok (RobotTable order), parked (grey), BOSS
  fibre, and there are no targets (:func:`idle_status`).

Which angles the arms show: the **actual** ones, once the FPS has reported them. The node keeps
the last reported angles of every robot (:func:`update_poses`); a robot **missing** from a joint
state (or NaN in it) is kept at its last reported pose, and one never reported is drawn at the
commanded angles of the status (:func:`pose_angles`). A robot status therefore also draws the
arms where the robots are, not at the configuration they are about to move to (without joint
states, as before: at the status' commanded angles). Robots of a joint state that are not in the
status are not drawn (the status names the robots and their order).

Robots are in the order of the status message. Colours: robots by state (on target blue, parked
grey, unreachable orange, lost to collision red); targets by fibre (BOSS blue, APOGEE magenta),
unreachable orange, out of field brown, lost to collision red. The geometry is
:func:`fps_coords.plot.scene.robot_geometry` (the same as the wok picture's).

Parameters: ``site`` (default APO).
"""

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from fps_msgs_py import MessageError
from fps_msgs_py.flags import FiberType, RobotFlags
from fps_msgs_py.joints import JointStateDecoder
from fps_msgs_py.stamps import make_header
from fps_msgs_py.topics import FRAME_WOK, JOINT_STATES, MARKERS, ROBOT_STATUS, WOK_TARGETS

from ..errors import FPSError
from ..plot.scene import gfa_outlines, robot_geometry, robot_states, scene_from_rows
from ._ros import FPSNode, header_ns, run

MM = 1e-3  #: wok mm -> marker metres
IDS = dict(alpha_arms=1, beta_arms=2, fibres=3, targets=4, gfas=5, fiducials=6)
ARMS = ("alpha_arms", "beta_arms", "fibres")  #: the namespaces a joint state redraws
ROBOT_RGBA = dict(ok=(0.12, 0.23, 0.45, 1.0), unassigned=(0.69, 0.69, 0.69, 1.0), unreachable=(0.88, 0.54, 0.0, 1.0),
                  collision=(0.84, 0.15, 0.16, 1.0))
TARGET_RGBA = dict(boss=(0.12, 0.47, 0.71, 1.0), apogee=(0.76, 0.09, 0.36, 1.0), metrology=(0.17, 0.63, 0.17, 1.0),
                   unreachable=(0.88, 0.54, 0.0, 1.0), out_of_field=(0.55, 0.34, 0.29, 1.0),
                   collision=(0.84, 0.15, 0.16, 1.0), unassigned=(0.5, 0.5, 0.5, 1.0))


def _points(xy_mm):
    """(N, 2) mm -> [geometry_msgs/Point] in metres (z = 0)."""
    out = []
    for x, y in (np.asarray(xy_mm, float).reshape(-1, 2) * MM).tolist():
        p = Point()  # attribute setters: ~4x faster than Point(x=..., y=...) (1000 points: 3 ms, not 12)
        p.x, p.y = x, y
        out.append(p)
    return out


def _colour(c):
    out = ColorRGBA()
    out.r, out.g, out.b, out.a = (float(v) for v in c)
    return out


def _colours(rgba_list):
    return [_colour(c) for c in rgba_list]


def _marker(ns, mtype, stamp_ns, points, colours, scale):
    m = Marker()
    m.header = make_header(int(stamp_ns), FRAME_WOK)
    m.ns, m.id, m.type, m.action = ns, IDS[ns], mtype, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = scale
    m.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
    m.points = points
    m.colors = colours
    m.lifetime = Duration(sec=0, nanosec=0)  # forever: replaced by the next update (same ns, id)
    return m


def arm_markers(geometry, robot_state, stamp_ns):
    """The ``alpha_arms``, ``beta_arms`` and ``fibres`` markers of a
    :class:`~fps_coords.plot.scene.RobotGeometry` with ROBOT_* states ``robot_state`` (colours)."""
    g = geometry
    # one ColorRGBA per state, shared by the vertices of that colour (the message is serialised as usual)
    palette = {s: _colour(ROBOT_RGBA[s]) for s in set(np.asarray(robot_state).tolist())}
    rc = [palette[s] for s in np.asarray(robot_state).tolist()]
    pair = lambda a, b: np.stack([a, b], 1).reshape(-1, 2)  # noqa: E731  [a0, b0, a1, b1, ...]
    twice = [c for c in rc for _ in (0, 1)]
    return [_marker("alpha_arms", Marker.LINE_LIST, stamp_ns, _points(pair(g.alpha_axis, g.beta_axis)), twice,
                    (0.6 * MM, 0.0, 0.0)),
            _marker("beta_arms", Marker.LINE_LIST, stamp_ns, _points(pair(g.beta_axis, g.fibre)), list(twice),
                    (0.4 * MM, 0.0, 0.0)),
            _marker("fibres", Marker.POINTS, stamp_ns, _points(g.fibre), rc, (0.8 * MM, 0.8 * MM, 0.0))]


def update_poses(poses, positioner_ids, alpha, beta):
    """The last reported angles of every robot after a joint state: ``poses`` (None or
    ``(positioner_id (P,) sorted, alpha (P,), beta (P,))`` deg) updated with the robots of the
    joint state whose angles are finite; the others keep theirs. Returns the new triple."""
    ids = np.asarray(positioner_ids, np.int64).ravel()
    a = np.asarray(alpha, float).ravel()
    b = np.asarray(beta, float).ravel()
    if not (len(ids) == len(a) == len(b)):
        raise MessageError(f"joint state: {len(ids)} robots, {len(a)} alpha and {len(b)} beta angles")
    ok = np.isfinite(a) & np.isfinite(b)
    ids, a, b = ids[ok], a[ok], b[ok]
    if poses is not None:
        keep = ~np.isin(poses[0], ids)
        ids, a, b = (np.concatenate([p[keep], q]) for p, q in zip(poses, (ids, a, b)))
    order = np.argsort(ids, kind="stable")
    return ids[order], a[order], b[order]


def pose_angles(status, poses):
    """(alpha, beta, reported) per row of ROBOT_STATUS columns ``status``: the robot's last
    reported angles (``poses`` from :func:`update_poses`), else the status' commanded angles;
    ``reported`` (N,) bool says which."""
    pid = np.asarray(status["positioner_id"], np.int64)
    a = np.array(status["alpha"], float, copy=True)
    b = np.array(status["beta"], float, copy=True)
    hit = np.zeros(len(pid), bool)
    if poses is not None and len(poses[0]) and len(pid):
        k = np.clip(np.searchsorted(poses[0], pid), 0, len(poses[0]) - 1)
        hit = poses[0][k] == pid
        a[hit], b[hit] = poses[1][k[hit]], poses[2][k[hit]]
    return a, b, hit


def _at_poses(status, poses):
    """``status`` with its alpha / beta replaced by :func:`pose_angles` (a shallow copy)."""
    if poses is None:
        return status
    a, b, _ = pose_angles(status, poses)
    return {**status, "alpha": a, "beta": b}


def idle_status(instrument, alpha=10.0, beta=170.0):
    """ROBOT_STATUS columns of the wok before any status: every robot (RobotTable order) parked
    (UNASSIGNED_PARKED, grey) at the fold (``alpha`` / ``beta`` deg), BOSS fibre, no target."""
    r = instrument.robots
    n = len(r)
    return dict(field_id=np.full(n, -1, np.int32), positioner_id=np.asarray(r.positioner_id, np.int32),
                alpha=np.full(n, float(alpha)), beta=np.full(n, float(beta)), catalog_id=np.full(n, -1, np.int64),
                fiber_type=np.full(n, int(FiberType.BOSS), np.uint8),
                flags=np.full(n, int(RobotFlags.UNASSIGNED_PARKED), np.uint32), design_id=np.full(n, -1, np.int32))


def build_markers(instrument, status, wok=None, stamp_ns=0, *, poses=None):
    """The MarkerArray of ROBOT_STATUS columns ``status`` and (optional) WOK_TARGETS columns ``wok``;
    with ``poses`` (:func:`update_poses`) the arms are at the robots' reported angles
    (:func:`pose_angles`), else at the status' commanded ones."""
    scene = scene_from_rows(instrument, _at_poses(status, poses), wok)
    out = MarkerArray()
    out.markers.extend(arm_markers(scene.robots, scene.robot_state, stamp_ns))
    pair = lambda a, b: np.stack([a, b], 1).reshape(-1, 2)  # noqa: E731
    finite = np.isfinite(scene.target_xy).all(1)
    tc = [TARGET_RGBA[f] if s == "ok" else TARGET_RGBA[s]
          for f, s in zip(scene.target_fiber[finite], scene.target_state[finite])]
    out.markers.append(_marker("targets", Marker.SPHERE_LIST, stamp_ns, _points(scene.target_xy[finite]), _colours(tc),
                               (1.5 * MM, 1.5 * MM, 1.5 * MM)))
    _, outline = gfa_outlines(instrument)
    edges = np.concatenate([pair(o[:-1], o[1:]) for o in outline]) if len(outline) else np.zeros((0, 2))
    out.markers.append(_marker("gfas", Marker.LINE_LIST, stamp_ns, _points(edges),
                               _colours([(0.27, 0.27, 0.27, 1.0)] * len(edges)), (0.8 * MM, 0.0, 0.0)))
    fid = np.asarray(instrument.fiducials.xy, float)
    out.markers.append(_marker("fiducials", Marker.POINTS, stamp_ns, _points(fid),
                               _colours([(0.0, 0.0, 0.0, 1.0)] * len(fid)), (1.5 * MM, 1.5 * MM, 0.0)))
    return out


def fixed_markers(markers):
    """The markers of a MarkerArray a joint state does not redraw (targets, GFAs, fiducials)."""
    return [m for m in markers.markers if m.ns not in ARMS]


def joint_state_markers(instrument, status, fixed, poses, stamp_ns):
    """The MarkerArray of a joint state: the arms of the robots of ROBOT_STATUS columns ``status``
    (order, fibre, colour by flags) at their reported angles ``poses`` (:func:`update_poses` with
    this joint state; a robot missing from it keeps its last pose, see :func:`pose_angles`),
    stamped ``stamp_ns``, followed by the markers ``fixed`` (:func:`fixed_markers` of the last
    status' array) as they are."""
    st = _at_poses(status, poses)
    pid = np.asarray(st["positioner_id"], np.int64)
    known = np.isin(pid, instrument.robots.positioner_id)  # as scene_from_rows: robots of the metrology
    flags = np.asarray(st["flags"], np.uint32)[known]
    geom = robot_geometry(instrument, np.asarray(st["alpha"], float)[known], np.asarray(st["beta"], float)[known],
                          np.asarray(st["fiber_type"], np.int64)[known], robots=pid[known])
    out = MarkerArray()
    out.markers.extend(arm_markers(geom, robot_states(flags), stamp_ns))
    out.markers.extend(fixed)
    return out


class MarkersNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("markers", **kwargs)
        self.inst = self.declare_instrument()
        self.wok = None
        self.status = None  # ROBOT_STATUS columns of the last status
        self.fixed = None  # its targets / gfas / fiducials markers
        self.poses = None  # last reported angles (update_poses)
        self.joints = JointStateDecoder()
        self.pub = self.create_publisher(MARKERS.msg_type, MARKERS.name, MARKERS.publisher_qos)
        self.create_subscription(WOK_TARGETS.msg_type, WOK_TARGETS.name, self.on_wok, WOK_TARGETS.qos)
        self.create_subscription(ROBOT_STATUS.msg_type, ROBOT_STATUS.name, self.on_status, ROBOT_STATUS.qos)
        self.create_subscription(JOINT_STATES.msg_type, JOINT_STATES.name, self.on_joint_state, JOINT_STATES.qos)

    def on_wok(self, msg):
        rows = self.decode(WOK_TARGETS, msg, "bad_wok_targets", "wok targets")
        if rows is not None:
            self.wok = {n: rows[n] for n in rows.dtype.names}

    def on_status(self, msg):
        rows = self.decode(ROBOT_STATUS, msg, "bad_robot_status", "robot status")
        if rows is None:
            return
        status = {n: rows[n] for n in rows.dtype.names}
        try:
            markers = build_markers(self.inst, status, self.wok, header_ns(msg), poses=self.poses)
        except FPSError as exc:
            self.problem("markers", f"cannot draw the robot status: {exc}")
            return
        self.resolve("markers")
        self.status, self.fixed = status, fixed_markers(markers)
        self.pub.publish(markers)

    def on_joint_state(self, msg):
        try:
            ids, alpha, beta = self.joints(msg)
            poses = update_poses(self.poses, ids, alpha, beta)
        except MessageError as exc:
            self.problem("bad_joint_states", f"ignored joint state: {exc}")
            return
        self.resolve("bad_joint_states")
        self.poses = poses
        if self.status is None:
            self.status = idle_status(self.inst)
            self.fixed = fixed_markers(build_markers(self.inst, self.status, None, 0))
        try:
            markers = joint_state_markers(self.inst, self.status, self.fixed, poses, header_ns(msg))
        except FPSError as exc:
            self.problem("markers", f"cannot draw the joint state: {exc}")
            return
        self.resolve("markers")
        self.pub.publish(markers)


__all__ = ["MarkersNode", "build_markers", "joint_state_markers", "update_poses", "pose_angles", "idle_status",
           "robot_geometry"]


def main(args=None):
    run(MarkersNode, args)


if __name__ == "__main__":
    main()
