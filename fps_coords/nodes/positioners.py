"""Positioners node: a simulated FPS that executes the robot node's trajectories
(:class:`fps_coords.sim.fps.SimulatedFPS`).

Parameters: ``site``; ``seed`` and ``blind_error_um`` (fibre RMS of the blind-move error, um;
default 50, as SDSS-V's blind moves); ``correction_error_um`` (a small move's, fibre moved < 1 mm:
default 2.5); ``broken_ids`` (robots that never move; 0 = none: give the
robot node the same list); ``rate_hz`` (joint-state rate in sim time while moving, default 10);
``rest_rate_hz`` (while still, default 1: the angles do not change, and a paced night at 60x
would otherwise send 600 full states a wall second);
``fold_alpha`` / ``fold_beta`` (deg, where the robots start: the folded lattice, 10 / 170).

Subscribes ROBOT_TRAJECTORY: each trajectory is checked (every robot of the wok named, starts
where the robots are, moves no broken robot, collision-free along the executed motion at the
bound of :func:`fps_coords.paths.verify_path`) and executed from its stamp, or refused -- never
executed -- with an ERROR diagnostic naming why. Publishes JOINT_STATES: the actual angles on
the ``rate_hz`` grid of sim time, every tick while a move runs (a clock that jumps over a move is
caught up tick by tick, stamps in order), and when still the newest tick of the ``rest_rate_hz``
grid each clock step that passes one; and
SIM_FIBRES, the true angles and fibre positions, when a move starts (stamp: the trajectory's,
``moving`` 1) and when it ends (stamp: its end), and once at start-up.
"""

import numpy as np

from fps_msgs_py import MessageError
from fps_msgs_py.joints import angles_to_joint_state, joint_trajectory_to_path
from fps_msgs_py.topics import JOINT_STATES, ROBOT_TRAJECTORY, SIM_FIBRES

from ..errors import FPSError
from fps_msgs_py.diagnostics import Level

from ._ros import FPSNode, finite, header_ns, non_negative, positive, run


class PositionersNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("positioners", **kwargs)
        inst = self.declare_instrument()
        self.declare("seed", 0, lambda v: isinstance(v, int) and v >= 0, "blind-move error seed")
        self.declare("blind_error_um", 50.0, non_negative, "blind-move error at the fibre, um RMS")
        self.declare("correction_error_um", 2.5, non_negative,
                     "error of a small (correction) move, fibre moved < 1 mm, um RMS")
        self.declare("broken_ids", [0], lambda v: all(isinstance(x, int) and x >= 0 for x in v),
                     "positioner ids of robots that never move (0 = none)", read_only=True)
        self.declare("rate_hz", 10.0, lambda v: positive(v) and v <= 100, "joint-state rate while moving, Hz of sim time")
        self.declare("rest_rate_hz", 1.0, lambda v: positive(v) and v <= 100, "joint-state rate while still, Hz of sim time")
        self.declare("fold_alpha", 10.0, lambda v: finite(v) and 0 <= v < 360, "start alpha (fold), deg", read_only=True)
        self.declare("fold_beta", 170.0, lambda v: finite(v) and 0 <= v <= 180, "start beta (fold), deg", read_only=True)
        from ..sim.fps import SimulatedFPS

        try:
            self.fps = SimulatedFPS(inst, seed=self.param("seed"), blind_error_um=self.param("blind_error_um"),
                                    broken=self.param("broken_ids"), fold_alpha=self.param("fold_alpha"),
                                    fold_beta=self.param("fold_beta"),
                                    correction_error_um=self.param("correction_error_um"))
        except FPSError as exc:
            raise ValueError(f"positioners: {exc}") from None
        self.add_post_set_parameters_callback(self._after_set)
        self.last_tick_ns = None  # stamp of the last joint state published
        self.announced = None  # end (ns) of the last move whose fibres were published
        self.joints_pub = self.create_publisher(JOINT_STATES.msg_type, JOINT_STATES.name, JOINT_STATES.publisher_qos)
        self.fibres_pub = self.create_publisher(SIM_FIBRES.msg_type, SIM_FIBRES.name, SIM_FIBRES.publisher_qos)
        self.create_subscription(ROBOT_TRAJECTORY.msg_type, ROBOT_TRAJECTORY.name, self.on_trajectory,
                                 ROBOT_TRAJECTORY.queued_qos)
        self.timer = self.create_timer(1.0 / self.param("rate_hz"), self.tick)

    def _after_set(self, params):
        names = {p.name for p in params}
        if "blind_error_um" in names:
            self.fps.blind_error_um = float(self.param("blind_error_um"))
        if "correction_error_um" in names:
            self.fps.correction_error_um = float(self.param("correction_error_um"))
        if "seed" in names:
            self.fps.seed = int(self.param("seed"))
        if "rate_hz" in names:
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / self.param("rate_hz"), self.tick)

    def on_trajectory(self, msg):
        t = header_ns(msg)
        try:
            ids, time_s, alpha, beta = joint_trajectory_to_path(msg)
        except MessageError as exc:
            self.problem("bad_trajectory", f"ignored trajectory stamped {t} ns: {exc}", Level.ERROR, stamp_ns=t)
            return
        self.resolve("bad_trajectory")
        if t <= self.fps.last_stamp_ns:
            return  # the latched last trajectory again (a restart of the robot node): already executed
        self.tick()  # states up to now, before the move starts
        ok, why = self.fps.execute(t, ids, time_s, alpha, beta)
        if not ok:
            self.problem("refused", f"trajectory stamped {t} ns REFUSED, not executed: {why}", Level.ERROR, stamp_ns=t)
            return
        self.resolve("refused")
        self.get_logger().info(f"executing the trajectory stamped {t} ns: {time_s[-1]:.2f} s")
        self.publish_fibres(t)  # where the move starts (moving=1): tells a lockstep driver it was taken
        self.tick()

    def tick(self):
        now = self.now_ns()
        if now <= 0:
            return  # sim time not started
        fps = self.fps
        rate = self.param("rate_hz")
        if self.last_tick_ns is None:
            self.publish_fibres(now)
            self.last_tick_ns = now - 1
        end = fps.end_ns()
        ticks = fps.ticks(self.last_tick_ns, now, rate)
        if not len(ticks) and (end is None or end > now):
            return
        if end is None:  # at rest: the newest tick of the rest grid, if this clock step passed one
            rest = fps.ticks(self.last_tick_ns, now, self.param("rest_rate_hz"))
            ticks = rest[-1:]
            if not len(ticks):
                return
        else:
            # a move: every tick before its end, the end itself once the clock has passed it, then
            # (at rest) the latest tick
            moving = ticks[ticks < end]
            rest = fps.ticks(end, now, self.param("rest_rate_hz"))
            ticks = np.concatenate([moving, [end] if end <= now else [], rest[-1:]]).astype(np.int64)
        for t in ticks:
            end_before = fps.end_ns()
            a, b = fps.angles_at(int(t))
            self.joints_pub.publish(angles_to_joint_state(fps.positioner_id, a, b, int(t)))
            if end_before is not None and fps.end_ns() is None:
                self.publish_fibres(end_before)
        self.last_tick_ns = int(ticks[-1])

    def publish_fibres(self, t):
        x, y, a, b = self.fps.fibres(int(t))
        n = len(x)
        self.fibres_pub.publish(SIM_FIBRES.to_msg(dict(
            positioner_id=self.fps.positioner_id.astype(np.int32), alpha=a, beta=b, x_wok=x, y_wok=y,
            moving=np.full(n, self.fps.moving(int(t)), np.uint8),
            move_stamp_ns=np.full(n, self.fps.last_stamp_ns, np.int64)), int(t)))


def main(args=None):
    run(PositionersNode, args)


if __name__ == "__main__":
    main()
