"""Regression replay: recompute a log's robot commands with freshly started field and robot nodes.

:func:`compare` starts ``field`` and ``robot`` with the launcher (separate processes, sim time,
the site of the log's metadata and config/nodes parameters), then feeds them, in log order, the
log's design field and targets, guider scale fits and boresights; before each boresight it
publishes ``/clock`` at the boresight's stamp. For every boresight whose stamp has a recorded
``/fps/robot/commands`` message it waits for the recomputed command of that stamp (re-sending the
boresight if none comes, e.g. when it raced the latched design) and compares both per robot:
the largest |difference| of alpha (wrapped) and beta in degrees.
"""

import dataclasses
import math
import time

from .errors import LogError
from .reader import LogReader


@dataclasses.dataclass
class CompareResult:
    per_robot: dict  # positioner id -> largest |difference|, deg
    n_commands: int  # recorded commands compared
    missing: list  # stamps (ns) with no recomputed command
    tolerance_deg: float

    @property
    def max_deg(self):
        return max(self.per_robot.values(), default=0.0)

    @property
    def worst_robot(self):
        return max(self.per_robot, key=self.per_robot.get) if self.per_robot else None

    @property
    def ok(self):
        return self.n_commands > 0 and not self.missing and self.max_deg <= self.tolerance_deg

    def lines(self, all_robots=False):
        out = []
        rows = sorted(self.per_robot.items()) if all_robots else \
            [(r, d) for r, d in sorted(self.per_robot.items()) if d > self.tolerance_deg]
        out.extend(f"robot {r}: {d:.3e} deg" for r, d in rows)
        if self.missing:
            out.append(f"missing: no recomputed command for {len(self.missing)} stamps (first {self.missing[0]} ns)")
        out.append(f"{'OK' if self.ok else 'FAIL'}: {self.n_commands} recorded commands of {len(self.per_robot)} robots; "
                   f"largest difference {self.max_deg:.3e} deg (robot {self.worst_robot}), tolerance "
                   f"{self.tolerance_deg:g} deg")
        return out


def _wrap(d):
    return (d + 180.0) % 360.0 - 180.0


def compare(path, tolerance_deg=1e-9, *, timeout_s=30.0, params=None, resend_s=1.0):
    """Replay ``path``'s inputs into fresh field + robot nodes; returns a :class:`CompareResult`.
    ``params``: {node: {name: value}} overrides for the launched nodes."""
    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    from fps_msgs_py.joints import joint_state_to_angles
    from fps_msgs_py.stamps import ns_to_stamp, stamp_to_ns
    from fps_msgs_py.topics import BORESIGHT, CLOCK_TOPIC, DESIGN_FIELD, DESIGN_TARGETS, GUIDER_SCALE, ROBOT_COMMANDS
    from launch_scripts.launch_suite import launch

    from .msgdef import cdr_leading_stamp_ns

    reader = LogReader(path)
    names = {t.name: t.count for t in reader.topics()}
    for needed in (BORESIGHT.name, ROBOT_COMMANDS.name, DESIGN_TARGETS.name):
        if not names.get(needed):
            raise LogError(f"the log has no {needed} messages to compare with", path=reader.path)
    recorded = {}
    for m in reader.messages([ROBOT_COMMANDS.name]):
        recorded[stamp_to_ns(m.message.header.stamp)] = joint_state_to_angles(m.message)
    inputs = [(m.topic, m.message) for m in reader.messages([DESIGN_FIELD.name, DESIGN_TARGETS.name,
                                                             GUIDER_SCALE.name, BORESIGHT.name], raw=True)]
    # Replay in the order of the stamps, not of the log: the recorder can log a latched design
    # (received on discovery) after the first boresights, while the live nodes had it before them.
    # At equal stamps: the design, then the boresight, then the guider scale fitted at that time.
    rank = {DESIGN_FIELD.name: 0, DESIGN_TARGETS.name: 0, BORESIGHT.name: 1, GUIDER_SCALE.name: 2}
    inputs.sort(key=lambda item: ((cdr_leading_stamp_ns(item[1]) or 0), rank[item[0]]))
    # Two boresights can share a stamp (the pointing node publishes at once on a field change,
    # before its clock has moved): the live nodes answered the last one, so replay only that.
    last_of = {cdr_leading_stamp_ns(d): k for k, (t, d) in enumerate(inputs) if t == BORESIGHT.name}
    inputs = [(t, d) for k, (t, d) in enumerate(inputs)
              if t != BORESIGHT.name or last_of[cdr_leading_stamp_ns(d)] == k]
    site = reader.metadata.get("recording", {}).get("site", "APO")
    node_params = {n: {"use_sim_time": True, "site": site, **(params or {}).get(n, {})} for n in ("field", "robot")}

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("fps_log_compare", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    pubs = {t.name: node.create_publisher(t.msg_type, t.name, t.qos)
            for t in (DESIGN_FIELD, DESIGN_TARGETS, GUIDER_SCALE, BORESIGHT)}
    clock = node.create_publisher(Clock, CLOCK_TOPIC.name, CLOCK_TOPIC.qos)
    got = {}
    node.create_subscription(ROBOT_COMMANDS.msg_type, ROBOT_COMMANDS.name,
                             lambda msg: got.setdefault(stamp_to_ns(msg.header.stamp), msg), ROBOT_COMMANDS.qos)

    def spin_until(pred, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred():
                return True
            executor.spin_once(timeout_sec=0.02)
        return bool(pred())

    suite = launch(["field", "robot"], node_params)
    per_robot, missing, n = {}, [], 0
    try:
        if not spin_until(lambda: pubs[BORESIGHT.name].get_subscription_count() >= 1
                          and node.count_publishers(ROBOT_COMMANDS.name) >= 1
                          and pubs[DESIGN_TARGETS.name].get_subscription_count() >= 1, timeout_s):
            raise LogError("field / robot nodes did not come up", path=reader.path)
        spin_until(lambda: False, 0.5)  # the nodes' side of discovery lags what this side sees
        for topic, data in inputs:
            stamp = cdr_leading_stamp_ns(data)
            if topic != BORESIGHT.name:
                pubs[topic].publish(data)
                spin_until(lambda: False, 0.2)  # let the field node take it before the next boresight
                continue
            want = stamp in recorded
            deadline = time.monotonic() + timeout_s
            while True:  # re-send until answered: the first ones can race discovery and the latched design
                clock.publish(Clock(clock=ns_to_stamp(stamp)))
                pubs[topic].publish(data)
                if not want or spin_until(lambda: stamp in got, resend_s) or time.monotonic() > deadline:
                    break
            if not want:
                continue
            n += 1
            if stamp not in got:
                missing.append(stamp)
                continue
            ids0, a0, b0 = recorded[stamp]
            ids1, a1, b1 = joint_state_to_angles(got[stamp])
            pos = {int(i): k for k, i in enumerate(ids1)}
            for k, i in enumerate(ids0.tolist()):
                j = pos.get(int(i))
                d = math.inf if j is None else max(abs(_wrap(a1[j] - a0[k])), abs(b1[j] - b0[k]))
                if np.isnan(d):
                    d = 0.0 if (np.isnan(a0[k]) and np.isnan(a1[j])) else math.inf
                per_robot[int(i)] = max(per_robot.get(int(i), 0.0), float(d))
    finally:
        suite.shutdown()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        reader.close()
    return CompareResult(per_robot, n, missing, tolerance_deg)
