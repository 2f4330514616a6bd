"""Robot node: wok targets -> arm angles of every robot (inverse kinematics per robot and fibre).

Parameters: ``site``; ``park_alpha`` / ``park_beta`` (deg, the fold position of robots without
a reachable target; default 0, 180). Publishes ROBOT_COMMANDS (JointState, every robot, radians)
and ROBOT_STATUS (flags: UNASSIGNED_PARKED, UNREACHABLE) with the wok targets' stamp, and one
/diagnostics summary per update with unreachable robots. Collision avoidance hooks in through
``RobotLogic(resolver=...)`` (not wired to ``fps_coords.collision`` yet).
"""

import numpy as np

from fps_msgs_py import MessageError
from fps_msgs_py.diagnostics import Level, flags_status
from fps_msgs_py.flags import RobotFlags
from fps_msgs_py.joints import angles_to_joint_state
from fps_msgs_py.topics import ROBOT_COMMANDS, ROBOT_STATUS, WOK_TARGETS

from ..errors import FPSError
from ..instrument import Instrument
from ._ros import FPSNode, finite, header_ns, run
from .logic import RobotLogic
from .pointing import _site_ok


class RobotNode(FPSNode):
    def __init__(self, resolver=None, **kwargs):
        super().__init__("robot", **kwargs)
        site = self.declare("site", "APO", _site_ok, "site name")
        self.declare("park_alpha", 0.0, lambda v: finite(v) and 0 <= v <= 360, "park alpha, deg")
        self.declare("park_beta", 180.0, lambda v: finite(v) and 0 <= v <= 360, "park beta, deg")
        self.logic = RobotLogic(Instrument(site), self.param("park_alpha"), self.param("park_beta"), resolver)
        self.add_post_set_parameters_callback(self._after_set)
        self.last_ns = None
        self.commands_pub = self.create_publisher(ROBOT_COMMANDS.msg_type, ROBOT_COMMANDS.name, ROBOT_COMMANDS.qos)
        self.status_pub = self.create_publisher(ROBOT_STATUS.msg_type, ROBOT_STATUS.name, ROBOT_STATUS.qos)
        self.create_subscription(WOK_TARGETS.msg_type, WOK_TARGETS.name, self.on_wok, WOK_TARGETS.qos)

    def _after_set(self, params):
        self.logic.park_alpha = self.param("park_alpha")
        self.logic.park_beta = self.param("park_beta")

    def on_wok(self, msg):
        try:
            rows = WOK_TARGETS.from_msg(msg)
        except MessageError as exc:
            self.problem("bad_wok_targets", f"ignored wok targets: {exc}")
            return
        t = header_ns(msg)
        if self.last_ns is not None and t < self.last_ns:
            self.problem("stale_wok_targets", f"ignored wok targets stamped {t} ns, older than {self.last_ns} ns")
            return
        self.resolve("bad_wok_targets")
        self.resolve("stale_wok_targets")
        try:
            status, problems = self.logic.compute({n: rows[n] for n in rows.dtype.names})
        except FPSError as exc:
            self.problem("kinematics", f"cannot compute the arm angles: {exc}", Level.ERROR)
            return
        self.last_ns = t
        self.commands_pub.publish(angles_to_joint_state(status["positioner_id"], status["alpha"], status["beta"], t))
        self.status_pub.publish(ROBOT_STATUS.to_msg(status, t))
        if problems["unknown"] or problems["duplicate"]:
            self.problem("assignment", f"targets assigned to unknown robots {problems['unknown'][:20]} or to one "
                                       f"robot twice {problems['duplicate'][:20]} (first kept)", stamp_ns=t)
        bad = status["flags"] & np.uint32(int(RobotFlags.UNREACHABLE | RobotFlags.COLLISION_FALLBACK))
        if bad.any():
            self.publish_status(flags_status("robot: unreachable targets", bad, status["positioner_id"], RobotFlags,
                                             id_name="positioner_id"), t)


def main(args=None):
    run(RobotNode, args)


if __name__ == "__main__":
    main()
