"""Markers node: the focal plane live as ``visualization_msgs/MarkerArray`` on ``/fps/markers``.

Subscribes ROBOT_STATUS and WOK_TARGETS; on every robot status publishes, stamped with it, in
frame ``wok`` and in **metres** (REP 103; the contract's wok mm / 1000, z = 0: the wok model is
planar), one marker per namespace with a stable id (each update replaces it in place):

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

from fps_msgs_py.stamps import make_header
from fps_msgs_py.topics import FRAME_WOK, MARKERS, ROBOT_STATUS, WOK_TARGETS

from ..errors import FPSError
from ..plot.scene import gfa_outlines, robot_geometry, scene_from_rows
from ._ros import FPSNode, header_ns, run

MM = 1e-3  #: wok mm -> marker metres
IDS = dict(alpha_arms=1, beta_arms=2, fibres=3, targets=4, gfas=5, fiducials=6)
ROBOT_RGBA = dict(ok=(0.12, 0.23, 0.45, 1.0), unassigned=(0.69, 0.69, 0.69, 1.0), unreachable=(0.88, 0.54, 0.0, 1.0),
                  collision=(0.84, 0.15, 0.16, 1.0))
TARGET_RGBA = dict(boss=(0.12, 0.47, 0.71, 1.0), apogee=(0.76, 0.09, 0.36, 1.0), metrology=(0.17, 0.63, 0.17, 1.0),
                   unreachable=(0.88, 0.54, 0.0, 1.0), out_of_field=(0.55, 0.34, 0.29, 1.0),
                   collision=(0.84, 0.15, 0.16, 1.0), unassigned=(0.5, 0.5, 0.5, 1.0))


def _points(xy_mm):
    """(N, 2) mm -> [geometry_msgs/Point] in metres (z = 0)."""
    return [Point(x=float(x) * MM, y=float(y) * MM, z=0.0) for x, y in np.asarray(xy_mm, float)]


def _colours(rgba_list):
    return [ColorRGBA(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3])) for c in rgba_list]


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


def build_markers(instrument, status, wok=None, stamp_ns=0):
    """The MarkerArray of ROBOT_STATUS columns ``status`` and (optional) WOK_TARGETS columns ``wok``."""
    scene = scene_from_rows(instrument, status, wok)
    g = scene.robots
    rc = [ROBOT_RGBA[s] for s in scene.robot_state]
    pair = lambda a, b: np.stack([a, b], 1).reshape(-1, 2)  # noqa: E731  [a0, b0, a1, b1, ...]
    twice = [c for c in rc for _ in (0, 1)]
    out = MarkerArray()
    out.markers.append(_marker("alpha_arms", Marker.LINE_LIST, stamp_ns, _points(pair(g.alpha_axis, g.beta_axis)),
                               _colours(twice), (0.6 * MM, 0.0, 0.0)))
    out.markers.append(_marker("beta_arms", Marker.LINE_LIST, stamp_ns, _points(pair(g.beta_axis, g.fibre)),
                               _colours(twice), (0.4 * MM, 0.0, 0.0)))
    out.markers.append(_marker("fibres", Marker.POINTS, stamp_ns, _points(g.fibre), _colours(rc), (0.8 * MM, 0.8 * MM, 0.0)))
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


class MarkersNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("markers", **kwargs)
        self.inst = self.declare_instrument()
        self.wok = None
        self.pub = self.create_publisher(MARKERS.msg_type, MARKERS.name, MARKERS.publisher_qos)
        self.create_subscription(WOK_TARGETS.msg_type, WOK_TARGETS.name, self.on_wok, WOK_TARGETS.qos)
        self.create_subscription(ROBOT_STATUS.msg_type, ROBOT_STATUS.name, self.on_status, ROBOT_STATUS.qos)

    def on_wok(self, msg):
        rows = self.decode(WOK_TARGETS, msg, "bad_wok_targets", "wok targets")
        if rows is not None:
            self.wok = {n: rows[n] for n in rows.dtype.names}

    def on_status(self, msg):
        rows = self.decode(ROBOT_STATUS, msg, "bad_robot_status", "robot status")
        if rows is None:
            return
        try:
            markers = build_markers(self.inst, {n: rows[n] for n in rows.dtype.names}, self.wok, header_ns(msg))
        except FPSError as exc:
            self.problem("markers", f"cannot draw the robot status: {exc}")
            return
        self.resolve("markers")
        self.pub.publish(markers)


__all__ = ["MarkersNode", "build_markers", "robot_geometry"]


def main(args=None):
    run(MarkersNode, args)


if __name__ == "__main__":
    main()
