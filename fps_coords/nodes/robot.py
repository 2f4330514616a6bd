"""Robot node: wok targets -> arm angles of every robot (inverse kinematics per robot and fibre).

Parameters: ``site``; ``park_alpha`` / ``park_beta`` (deg, the fold position of robots without
a reachable target, also the collision fallback; default 0, 180); ``collision_mode`` ("resolve":
losers of a collision go to the fallback; "refuse": a colliding configuration is reported and not
commanded; "off": no check); ``collision_buffer`` (mm, every robot) with per-robot overrides
``buffer_override_ids`` / ``buffer_override_values``; ``fiducial_buffer`` (mm); ``gfa_buffer`` (mm)
and the GFA collision segment ``gfa_edge_distance`` / ``gfa_half_length`` (mm in the GFA tangent
frame). Their defaults are the library's (fps_coords.collision.COLLISION_DEFAULTS, through
``logic.ROBOT_DEFAULTS``): robot 2.0, fiducial 1.5, GFA 2.0 on the camera housing's face towards
the robots (51.8 / 56.5, which 36 outer robots per wok can reach; the chip edge, 13.824 / 13.824,
no robot can reach).

Publishes ROBOT_COMMANDS (JointState, every robot, radians) and ROBOT_STATUS (flags:
UNASSIGNED_PARKED, UNREACHABLE, COLLISION_FALLBACK) with the wok targets' stamp, and a
/diagnostics summary per update naming unreachable robots and robots that lost their target to a
collision (and what they collided with). A configuration that still collides is **never**
published on ROBOT_COMMANDS: the status is published with an ERROR diagnostic instead.
"""

import numpy as np

from fps_msgs_py.diagnostics import Level, flags_status
from fps_msgs_py.flags import RobotFlags
from fps_msgs_py.joints import angles_to_joint_state
from fps_msgs_py.topics import ROBOT_COMMANDS, ROBOT_STATUS, WOK_TARGETS

from ..errors import FPSError
from ._ros import FPSNode, finite, header_ns, run
from .logic import ROBOT_DEFAULTS, InputGate, RobotLogic, robot_logic


class RobotNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("robot", **kwargs)
        inst = self.declare_instrument()
        D = ROBOT_DEFAULTS  # noqa: N806 -- the library's collision defaults (fps_coords.collision)
        self.declare("park_alpha", D["park_alpha"], lambda v: finite(v) and 0 <= v < 360, "park / fallback alpha, deg")
        self.declare("park_beta", D["park_beta"], lambda v: finite(v) and 0 <= v <= 180, "park / fallback beta, deg")
        self.declare("collision_mode", D["collision_mode"], lambda v: v in ("resolve", "refuse", "off"),
                     "resolve, refuse or off")
        self.declare("collision_buffer", D["collision_buffer"], lambda v: finite(v) and 0 <= v <= 10, "robot collision buffer, mm")
        self.declare("buffer_override_ids", D["buffer_override_ids"], lambda v: True, "positioner ids with their own buffer (0 = none)")
        self.declare("buffer_override_values", D["buffer_override_values"], lambda v: all(finite(x) and 0 <= x <= 10 for x in v),
                     "their buffers, mm")
        self.declare("fiducial_buffer", D["fiducial_buffer"], lambda v: finite(v) and 0 <= v <= 10, "fiducial buffer, mm")
        self.declare("gfa_buffer", D["gfa_buffer"], lambda v: finite(v) and 0 <= v <= 10, "GFA collision buffer, mm")
        self.declare("gfa_edge_distance", D["gfa_edge_distance"], lambda v: finite(v) and v > 0,
                     "GFA collision edge, mm from chip centre")
        self.declare("gfa_half_length", D["gfa_half_length"], lambda v: finite(v) and v > 0,
                     "GFA collision edge half length, mm")
        self.declare_freshness(watched=("wok targets",))
        self.inst = inst
        self.gate = InputGate("wok_targets", self.param("max_input_age_s"))
        self.logic = RobotLogic(self.inst, self.param("park_alpha"), self.param("park_beta"))
        self._configure_collisions()
        self.add_post_set_parameters_callback(self._after_set)
        self.commands_pub = self.create_publisher(ROBOT_COMMANDS.msg_type, ROBOT_COMMANDS.name, ROBOT_COMMANDS.publisher_qos)
        self.status_pub = self.create_publisher(ROBOT_STATUS.msg_type, ROBOT_STATUS.name, ROBOT_STATUS.publisher_qos)
        self.create_subscription(WOK_TARGETS.msg_type, WOK_TARGETS.name, self.on_wok, WOK_TARGETS.qos)

    def _configure_collisions(self):
        logic, unknown = robot_logic(self.inst, {k: self.param(k) for k in ROBOT_DEFAULTS})
        if unknown:
            self.problem("buffer_overrides", f"buffer overrides for unknown robots {unknown} ignored", Level.WARN)
        else:
            self.resolve("buffer_overrides")
        self.logic.collisions, self.logic.collision_mode = logic.collisions, logic.collision_mode

    def on_wok(self, msg):
        rows = self.decode(WOK_TARGETS, msg, "bad_wok_targets", "wok targets")
        if rows is None:
            return
        t = header_ns(msg)
        self.feed("wok targets")
        # One command per update (contract v2): a wok table not after the last one answered, or older
        # than max_input_age_s by the node clock (e.g. delivered late after a link outage), is not acted on.
        bad = self.gate.refuse(t, self.now_ns())
        if bad is not None:
            self.problem(*bad)
            return
        self.resolve("stale_wok_targets")
        self.resolve("old_wok_targets")
        designs = np.unique(rows["design_id"])
        if len(designs) > 1:
            self.problem("mixed_designs", f"ignored wok targets stamped {t} ns: rows of designs {designs.tolist()}",
                         Level.ERROR)
            return
        self.resolve("mixed_designs")
        try:
            status, problems = self.logic.compute({n: rows[n] for n in rows.dtype.names})
        except FPSError as exc:
            self.problem("kinematics", f"cannot compute the arm angles: {exc}", Level.ERROR)
            return
        self.resolve("kinematics")
        self.gate.accept(t)
        if problems["clean"]:
            self.commands_pub.publish(angles_to_joint_state(status["positioner_id"], status["alpha"], status["beta"], t))
            self.resolve("collision")
        else:
            self.problem("collision", "configuration collides, NOT commanded: " + "; ".join(problems["collisions"][:20]),
                         Level.ERROR, stamp_ns=t)
        self.status_pub.publish(ROBOT_STATUS.to_msg(status, t))
        if problems["unknown"] or problems["duplicate"]:
            self.problem("assignment", f"targets assigned to unknown robots {problems['unknown'][:20]} or to one "
                                       f"robot twice {problems['duplicate'][:20]} (first kept)", stamp_ns=t)
        else:
            self.resolve("assignment")
        bad = status["flags"] & np.uint32(int(RobotFlags.UNREACHABLE | RobotFlags.COLLISION_FALLBACK))
        if bad.any():
            self.publish_status(flags_status("robot: unreachable targets", bad, status["positioner_id"], RobotFlags,
                                             id_name="positioner_id"), t)
        if problems["collisions"] and problems["clean"]:
            self.problem("collision_fallback", "targets lost to collisions: " + "; ".join(problems["collisions"][:20]),
                         Level.WARN, stamp_ns=t)
        else:
            self.resolve("collision_fallback")


    @property
    def last_ns(self):
        return self.gate.last_ns

    def on_clock_reset(self):
        self.gate.reset()

    def _after_set(self, params):
        self.gate.max_age_s = self.param("max_input_age_s")
        self.logic.park_alpha = self.param("park_alpha")
        self.logic.park_beta = self.param("park_beta")
        self._configure_collisions()


def main(args=None):
    run(RobotNode, args)


if __name__ == "__main__":
    main()
