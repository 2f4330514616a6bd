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

Moves (issue 13): ``trajectories`` (default false; fps-night turns it on, with the simulated
positioners, in lockstep: the planning, 0.4-3 s, runs in this callback and would hold up a
free-running suite's commands meanwhile): on the first clean configuration of a new
design the node plans the collision-free move of every robot from where they are (the fold at
start, alpha ``fold_alpha`` / beta ``fold_beta``, default 10 / 170 deg) to that configuration
(:class:`fps_coords.nodes.logic.MoveLogic`, :func:`fps_coords.paths.plan_paths`) and publishes
it on ROBOT_TRAJECTORY (``trajectory_msgs/JointTrajectory``, stamped with the configuration's
stamp, which is the move's start) with the per-robot result on ROBOT_MOVES (reached, folded,
deadlocked, left folded, stuck, and a /diagnostics WARN with each reason). The service
``~/fold`` (``std_srvs/Trigger``) folds the robots: the fold trajectory, stamped with the
node's clock. ``broken_ids``: robots that never move (0 = none). A plan whose executed path is
not proven collision-free is never published (ERROR diagnostic).

Publishes ROBOT_COMMANDS (JointState, every robot, radians) and ROBOT_STATUS (flags:
UNASSIGNED_PARKED, UNREACHABLE, COLLISION_FALLBACK) with the wok targets' stamp, and a
/diagnostics summary per update naming unreachable robots and robots that lost their target to a
collision (and what they collided with). A configuration that still collides is **never**
published on ROBOT_COMMANDS: the status is published with an ERROR diagnostic instead.
"""

import numpy as np

from fps_msgs_py.diagnostics import Level, flags_status
from fps_msgs_py.flags import RobotFlags
from fps_msgs_py.joints import angles_to_joint_state, path_to_joint_trajectory
from fps_msgs_py.topics import (FVC_MEASURED, JOINT_STATES, ROBOT_COMMANDS, ROBOT_MOVES, ROBOT_STATUS, ROBOT_TRAJECTORY,
                                WOK_TARGETS)

from ..errors import FPSError
from ._ros import FPSNode, finite, header_ns, run
from .logic import ROBOT_DEFAULTS, InputGate, MoveLogic, RobotLogic, robot_logic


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
        self.declare("trajectories", False, lambda v: isinstance(v, bool),
                     "plan and publish the move to each new design (on where an FPS executes them: fps-night)")
        self.declare("fold_alpha", 10.0, lambda v: finite(v) and 0 <= v < 360, "alpha of the folded lattice, deg", read_only=True)
        self.declare("fold_beta", 170.0, lambda v: finite(v) and 0 <= v <= 180, "beta of the folded lattice, deg", read_only=True)
        self.declare("broken_ids", [0], lambda v: all(isinstance(x, int) and x >= 0 for x in v),
                     "positioner ids of robots that never move (0 = none)", read_only=True)
        self.declare_freshness(watched=("wok targets",))
        self.inst = inst
        self.gate = InputGate("wok_targets", self.param("max_input_age_s"))
        self.logic = RobotLogic(self.inst, self.param("park_alpha"), self.param("park_beta"))
        self._configure_collisions()
        self.add_post_set_parameters_callback(self._after_set)
        self.commands_pub = self.create_publisher(ROBOT_COMMANDS.msg_type, ROBOT_COMMANDS.name, ROBOT_COMMANDS.publisher_qos)
        self.status_pub = self.create_publisher(ROBOT_STATUS.msg_type, ROBOT_STATUS.name, ROBOT_STATUS.publisher_qos)
        self.create_subscription(WOK_TARGETS.msg_type, WOK_TARGETS.name, self.on_wok, WOK_TARGETS.qos)
        self.trajectory_pub = self.create_publisher(ROBOT_TRAJECTORY.msg_type, ROBOT_TRAJECTORY.name,
                                                    ROBOT_TRAJECTORY.publisher_qos)
        self.moves_pub = self.create_publisher(ROBOT_MOVES.msg_type, ROBOT_MOVES.name, ROBOT_MOVES.publisher_qos)
        self.moves = self._move_logic()
        self.field_of_config = -1
        self.folded_from = None  # design of the last fold (its remaining updates plan no move)
        self.config_stamp_ns = 0  # stamp of the configuration the robots were last sent to
        self.move_stamp_ns = 0  # stamp of the last trajectory published
        from std_srvs.srv import Trigger

        self.create_service(Trigger, "~/fold", self.on_fold)
        self.create_subscription(FVC_MEASURED.msg_type, FVC_MEASURED.name, self.on_fvc, FVC_MEASURED.queued_qos)
        # where the robots are (the FPS's joint states): a restarted node plans from there. Only the
        # newest matters and it is rarely read: keep-last-1, raw bytes, decoded when needed (a paced
        # night at 60x sends ~600 a second, which decoding each would not keep up with).
        from rclpy.qos import HistoryPolicy, QoSProfile

        from fps_msgs_py.joints import JointStateDecoder

        self._joints_raw = None
        self._decode_joints = JointStateDecoder()
        newest = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=JOINT_STATES.qos.reliability,
                            durability=JOINT_STATES.qos.durability)
        self.create_subscription(JOINT_STATES.msg_type, JOINT_STATES.name, self.on_joint_state, newest, raw=True)

    def on_joint_state(self, raw):
        self._joints_raw = raw

    @property
    def actual(self):
        """(alpha, beta) deg (N,) of the newest joint state, RobotTable order (None: none yet or bad)."""
        if self._joints_raw is None:
            return None
        from rclpy.serialization import deserialize_message

        try:
            ids, a, b = self._decode_joints(deserialize_message(self._joints_raw, JOINT_STATES.msg_type))
        except Exception as exc:  # noqa: BLE001 - a bad joint state is reported, never acted on
            self.problem("bad_joint_states", f"ignored a joint state: {exc}")
            return None
        if not np.array_equal(ids, self.moves.positioner_id):
            order = {int(p): k for k, p in enumerate(ids)}
            if set(order) != set(self.moves.positioner_id.tolist()):
                self.problem("bad_joint_states", "a joint state does not name every robot of the wok: ignored")
                return None
            k = np.array([order[int(p)] for p in self.moves.positioner_id])
            a, b = a[k], b[k]
        self.resolve("bad_joint_states")
        return a, b

    def adopt_actual(self, status, design):
        """A node that has planned nothing yet (a restart) takes the robots' reported pose as its
        start: True when they are already at ``status``' configuration (within 1 deg: the
        blind-move error is ~0.1 deg), so no move is needed."""
        from ..sim.fps import START_TOLERANCE_DEG

        actual = None if self.move_stamp_ns else self.actual
        if actual is None:
            return False
        a, b = actual
        ta, tb = self.moves.targets(status)
        off = np.maximum(np.abs((a - ta + 180.0) % 360.0 - 180.0), np.abs(b - tb))
        if np.all(off <= START_TOLERANCE_DEG):
            self.moves.alpha, self.moves.beta, self.moves.design_id = ta, tb, design
            self.get_logger().info(f"the robots are at design {design}'s configuration already: no move")
            return True
        self.moves.alpha = np.mod(a, 360.0)  # not there: the move starts where the robots are
        self.moves.beta = np.clip(b, 0.0, 180.0)
        return False

    def _move_logic(self):
        from ..collision import CollisionModel

        model = self.logic.collisions if self.logic.collisions is not None else CollisionModel(self.inst)
        try:
            return MoveLogic(model, self.param("fold_alpha"), self.param("fold_beta"), self.param("broken_ids"))
        except FPSError as exc:
            raise ValueError(f"robot: parameter broken_ids: {exc}") from None

    def publish_move(self, plan, stamp_ns, field_id, design_id):
        """The trajectory and per-robot results of a clean ``plan`` starting at ``stamp_ns``."""
        from ..paths import PathStatus

        self.trajectory_pub.publish(path_to_joint_trajectory(self.moves.positioner_id, plan.time, plan.alpha,
                                                             plan.beta, stamp_ns))
        self.moves_pub.publish(ROBOT_MOVES.to_msg(self.moves.records(plan, field_id, design_id, self.config_stamp_ns),
                                                  stamp_ns))
        self.move_stamp_ns = stamp_ns
        st = np.asarray(plan.status)
        bad = np.flatnonzero(np.isin(st, [PathStatus.DEADLOCKED, PathStatus.LEFT_FOLDED, PathStatus.STUCK, PathStatus.HELD]))
        if len(bad):
            why = "; ".join(f"{int(self.moves.positioner_id[r])}: {PathStatus(int(st[r])).name.lower()} ({plan.reason[r]})"
                            for r in bad[:20])
            self.problem("move_robots", f"{plan.direction} of design {design_id}: {len(bad)} robots not moved to "
                                        f"their targets: {why}", Level.WARN, stamp_ns=stamp_ns)
        else:
            self.resolve("move_robots")

    def plan_move(self, status, t):
        """On the first clean configuration of a new design: plan and publish the move to it."""
        design = int(status["design_id"][0]) if len(status["design_id"]) else -1
        if not self.param("trajectories") or design in (self.moves.design_id, self.folded_from) \
                or t <= self.move_stamp_ns:
            return  # not a new design (or the design just folded from: its later updates move nothing)
        if self.adopt_actual(status, design):
            return
        try:
            plan = self.moves.unfold(status)
        except FPSError as exc:
            self.problem("trajectory", f"cannot plan the move to design {design}: {exc}", Level.ERROR, stamp_ns=t)
            return
        if not plan.clean:
            self.problem("trajectory", f"the move to design {design} is not collision-free, NOT published: "
                                       f"{len(plan.info.get('colliding_pairs', ()))} pairs", Level.ERROR, stamp_ns=t)
            return
        self.resolve("trajectory")
        self.config_stamp_ns = t
        self.publish_move(plan, t, int(status["field_id"][0]), design)

    def on_fvc(self, msg):
        """An FVC measurement with robots to correct: the correction move, if it was computed for
        the configuration the robots were last sent to (lineage ``config_stamp_ns`` and the
        commanded angles)."""
        rows = self.decode(FVC_MEASURED, msg, "bad_fvc", "FVC measurement")
        if rows is None or not len(rows) or not rows["correct"].any() or not self.param("trajectories"):
            return
        t = header_ns(msg)
        config = int(rows["config_stamp_ns"][0])
        if config != self.config_stamp_ns:
            self.problem("correction", f"FVC correction stamped {t} ns ignored: it is of the configuration stamped "
                                       f"{config} ns, the robots were sent to the one stamped {self.config_stamp_ns} ns",
                         Level.ERROR, stamp_ns=t)
            return
        ids = np.asarray(rows["positioner_id"], np.int64)
        if not np.array_equal(ids, self.moves.positioner_id):
            self.problem("correction", "FVC correction ignored: its rows are not the wok's robots in RobotTable order",
                         Level.ERROR, stamp_ns=t)
            return
        stamp = max(t, self.now_ns(), self.move_stamp_ns + 1)
        try:
            plan = self.moves.correct(rows["commanded_alpha"], rows["commanded_beta"], rows["new_alpha"],
                                      rows["new_beta"])
        except FPSError as exc:
            self.problem("correction", f"FVC correction stamped {t} ns not moved: {exc}", Level.ERROR, stamp_ns=t)
            return
        if not plan.clean:
            self.problem("correction", f"the FVC correction stamped {t} ns is not collision-free: NOT published",
                         Level.ERROR, stamp_ns=t)
            return
        self.resolve("correction")
        self.publish_move(plan, stamp, int(rows["field_id"][0]), int(rows["design_id"][0]))
        self.get_logger().info(f"FVC correction {int(rows['iteration'][0])} of design {int(rows['design_id'][0])}: "
                               f"{int(rows['correct'].sum())} robots, {plan.duration:.2f} s, stamped {stamp} ns")

    def on_fold(self, request, response):
        """``~/fold``: fold the robots now (node clock)."""
        t = max(self.now_ns(), self.move_stamp_ns + 1)
        design = self.moves.design_id if self.moves.design_id is not None else -1
        try:
            plan = self.moves.fold()
        except FPSError as exc:
            response.success, response.message = False, f"cannot plan the fold: {exc}"
            return response
        if plan is None:
            response.success, response.message = True, "already folded: no move"
            return response
        if not plan.clean:
            bad = plan.info.get("start_mismatch")
            response.success, response.message = False, (
                f"the fold does not start where robots {bad} are: NOT published" if bad
                else "the fold is not collision-free: NOT published")
            self.problem("trajectory", response.message, Level.ERROR, stamp_ns=t)
            return response
        self.publish_move(plan, t, self.field_of_config, design)
        self.moves.design_id, self.folded_from = None, design
        response.success = True
        response.message = f"fold stamped {t} ns: {plan.duration:.2f} s"
        return response

    def _configure_collisions(self):
        logic, unknown = robot_logic(self.inst, {k: self.param(k) for k in ROBOT_DEFAULTS})
        if unknown:
            self.problem("buffer_overrides", f"buffer overrides for unknown robots {unknown} ignored", Level.WARN)
        else:
            self.resolve("buffer_overrides")
        self.logic.collisions, self.logic.collision_mode = logic.collisions, logic.collision_mode
        if getattr(self, "moves", None) is not None and logic.collisions is not None:
            self.moves.model = logic.collisions  # moves are planned with the buffers the node checks with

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
            self.field_of_config = int(status["field_id"][0]) if len(status["field_id"]) else -1
            self.plan_move(status, t)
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
