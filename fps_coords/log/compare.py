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
    wok_um: float = 0.0  # largest recomputed - recorded wok position, um (offline mode)
    tolerance_um: float = math.inf
    early: int = 0  # commands whose inputs are stamped before the recorder's first of that topic (not compared)

    @property
    def max_deg(self):
        return max(self.per_robot.values(), default=0.0)

    @property
    def worst_robot(self):
        return max(self.per_robot, key=self.per_robot.get) if self.per_robot else None

    @property
    def ok(self):
        return (self.n_commands > 0 and not self.missing and self.max_deg <= self.tolerance_deg
                and self.wok_um <= self.tolerance_um)

    def lines(self, all_robots=False):
        out = []
        rows = sorted(self.per_robot.items()) if all_robots else \
            [(r, d) for r, d in sorted(self.per_robot.items()) if d > self.tolerance_deg]
        out.extend(f"robot {r}: {d:.3e} deg" for r, d in rows)
        if self.early:
            out.append(f"not compared: {self.early} command(s) at the start of the recording whose boresight or "
                       f"wok table is stamped before the recorder's first message of that topic (the recording "
                       f"began after them)")
        if self.missing:
            out.append(f"missing: no recomputed command for {len(self.missing)} stamps (first {self.missing[0]} ns)")
        if math.isfinite(self.tolerance_um):
            out.append(f"wok positions: largest difference {self.wok_um:.3e} um (tolerance {self.tolerance_um:g} um)")
        out.append(f"{'OK' if self.ok else 'FAIL'}: {self.n_commands} recorded commands of {len(self.per_robot)} robots; "
                   f"largest difference {self.max_deg:.3e} deg (robot {self.worst_robot}), tolerance "
                   f"{self.tolerance_deg:g} deg")
        return out


def _wrap(d):
    return (d + 180.0) % 360.0 - 180.0


def _accumulate(per_robot, recorded, recomputed):
    """Fold one command's differences into ``per_robot`` (id -> largest |difference|, deg):
    ``recorded`` and ``recomputed`` are (ids, alpha, beta) in deg; alpha differences wrap at 360;
    a robot missing from the recomputed command, or NaN on one side only, counts as infinite."""
    import numpy as np

    ids0, a0, b0 = recorded
    ids1, a1, b1 = recomputed
    pos = {int(i): k for k, i in enumerate(ids1)}
    for k, i in enumerate(np.asarray(ids0).tolist()):
        j = pos.get(int(i))
        d = math.inf if j is None else max(abs(_wrap(a1[j] - a0[k])), abs(b1[j] - b0[k]))
        if np.isnan(d):
            d = 0.0 if (np.isnan(a0[k]) and np.isnan(a1[j])) else math.inf
        per_robot[int(i)] = max(per_robot.get(int(i), 0.0), float(d))


def node_parameters(name, params_dir=None):
    """``ros__parameters`` of ``config/nodes/<name>.yaml`` (what the launcher gives the node)."""
    import os

    from ..config import load_yaml_mapping
    from launch_scripts.launch_suite import default_params_dir

    path = os.path.join(params_dir or default_params_dir(), f"{name}.yaml")
    if not os.path.exists(path):
        return {}
    doc = load_yaml_mapping(path, what="node parameters")
    out = {}
    for section in doc.values():
        if isinstance(section, dict):
            out.update(section.get("ros__parameters", {}) or {})
    return out


def compare_offline(path, tolerance_deg=1e-9, *, params=None, tolerance_um=1e-6):
    """Recompute every recorded command of ``path`` with the nodes' own logic classes, straight
    from the log (no processes): for each command stamp, the boresight of that stamp, the design
    targets of the boresight's design and the guider scale the wok table names (lineage) go through
    :class:`~fps_coords.nodes.logic.FieldLogic` and the robot node's :func:`robot_logic`
    (``config/nodes/robot.yaml`` + ``params``). The recomputed wok positions must equal the
    recorded ones within ``tolerance_um`` and the angles within ``tolerance_deg``. That the scale
    named was the one in force is the audit's job (``fps-log audit``). A command whose boresight or
    wok table is missing and stamped before the recorder's first message of that topic (the
    recording began after it) is counted in ``early``, not compared, as the audit does; a missing
    input later in the log is a failure (``missing``)."""
    import numpy as np

    from fps_msgs_py.joints import joint_state_to_angles
    from fps_msgs_py.stamps import stamp_to_ns
    from fps_msgs_py.topics import BORESIGHT, DESIGN_TARGETS, ROBOT_COMMANDS, WOK_TARGETS

    from ..instrument import Instrument
    from ..nodes.logic import FieldLogic, robot_logic

    reader = LogReader(path)
    try:
        names = {t.name: t.count for t in reader.topics()}
        for needed in (BORESIGHT.name, ROBOT_COMMANDS.name, DESIGN_TARGETS.name, WOK_TARGETS.name):
            if not names.get(needed):
                raise LogError(f"the log has no {needed} messages to compare with", path=reader.path)
        site = reader.metadata.get("recording", {}).get("site", "APO")
        targets, bores, lineage, recorded = {}, {}, {}, {}
        first = {}  # topic -> stamp of the recorder's first message (what it can have missed is before it)
        for m in reader.messages([DESIGN_TARGETS.name, BORESIGHT.name, WOK_TARGETS.name, ROBOT_COMMANDS.name]):
            t = stamp_to_ns(m.message.header.stamp)
            first.setdefault(m.topic, t)
            if m.topic == DESIGN_TARGETS.name:
                rows = DESIGN_TARGETS.from_msg(m.message)
                if len(rows):
                    targets[int(rows["design_id"][0])] = {n: rows[n] for n in rows.dtype.names}
            elif m.topic == BORESIGHT.name:
                bores[t] = BORESIGHT.from_msg(m.message)[0]
            elif m.topic == WOK_TARGETS.name:
                rows = WOK_TARGETS.from_msg(m.message)
                lineage.setdefault(t, rows)
            else:
                recorded.setdefault(t, joint_state_to_angles(m.message))
    finally:
        reader.close()
    inst = Instrument(site)
    field = FieldLogic(inst)
    robot, _ = robot_logic(inst, {**node_parameters("robot"), **(params or {}).get("robot", {})})
    per_robot, missing, n, wok_um, early = {}, [], 0, 0.0, 0
    for t in sorted(recorded):
        row, w = bores.get(t), lineage.get(t)
        # The audit's rule: an input stamped before the recorder's first message of its topic can
        # have been missed by the recording (a live recorder matched after it), not by the suite.
        if (row is None and t < first[BORESIGHT.name]) or (w is None and t < first[WOK_TARGETS.name]):
            early += 1
            continue
        n += 1
        if row is None or w is None or (len(w) and int(w["design_id"][0]) not in targets):
            missing.append(t)
            continue
        if len(w):
            d = int(w["design_id"][0])
            cols = field.compute(targets[d], row, t, float(w["scale"][0]), scale_stamp_ns=int(w["scale_stamp_ns"][0]))
            ok = np.isfinite(w["x_wok"])
            same = np.array_equal(np.isfinite(cols["x_wok"]), ok)
            diff = np.hypot(cols["x_wok"][ok] - w["x_wok"][ok], cols["y_wok"][ok] - w["y_wok"][ok]) * 1e3 \
                if same else np.array([math.inf])
            wok_um = max(wok_um, float(diff.max(initial=0.0)))
        else:
            cols = {k: w[k] for k in w.dtype.names}
        status, _ = robot.compute(cols)
        # through radians and back, as the command travels (JointState), so equal means 0.0
        a1, b1 = np.degrees(np.radians(status["alpha"])), np.degrees(np.radians(status["beta"]))
        _accumulate(per_robot, recorded[t], (status["positioner_id"], a1, b1))
    res = CompareResult(per_robot, n, missing, tolerance_deg, early=early)
    res.wok_um, res.tolerance_um = wok_um, tolerance_um
    return res


def compare(path, tolerance_deg=1e-9, *, timeout_s=30.0, params=None, resend_s=1.0):
    """``--live``: replay ``path``'s inputs into fresh field + robot nodes; returns a :class:`CompareResult`.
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
    node_params["field"].setdefault("scale_wait_s", 5.0)  # the replayed scales may trail their boresights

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
            _accumulate(per_robot, recorded[stamp], joint_state_to_angles(got[stamp]))
    finally:
        suite.shutdown()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        reader.close()
    return CompareResult(per_robot, n, missing, tolerance_deg)
