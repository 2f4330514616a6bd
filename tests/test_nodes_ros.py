"""Node adapters in-process (own rclpy Context, one executor): parameter validation, immediate
field changes, warn-once, bad / stale input reported on /diagnostics without a crash."""

import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from fps_coords import Instrument  # noqa: E402
from fps_coords.nodes.design import DesignNode  # noqa: E402
from fps_coords.nodes.logic import FieldLogic, PointingLogic, design_columns  # noqa: E402
from fps_coords.nodes.design import default_design_file  # noqa: E402
from fps_coords.nodes.pointing import PointingNode  # noqa: E402
from fps_coords.nodes.robot import RobotNode  # noqa: E402
from fps_coords.times import jd_to_unix_ns, utc_jd  # noqa: E402
from fps_msgs_py.topics import BORESIGHT, DESIGN_FIELD, DIAGNOSTICS, ROBOT_COMMANDS, WOK_TARGETS  # noqa: E402


@pytest.fixture
def ros():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    nodes = []

    def add(node):
        nodes.append(node)
        ex.add_node(node)
        return node

    def spin_until(pred, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred():
                return
            ex.spin_once(timeout_sec=0.05)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    probe = add(rclpy.create_node("probe", context=ctx))
    try:
        yield ctx, add, probe, spin_until
    finally:
        ex.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _results(node, **values):
    return [r.successful for r in node.set_parameters([Parameter(k, value=v) for k, v in values.items()])]


def test_parameters_validated(ros):
    ctx, add, _, _ = ros
    p = add(PointingNode(context=ctx))
    assert _results(p, rate_hz=-1.0) == [False]
    assert _results(p, dec=95.0) == [False]
    assert _results(p, site="Mars") == [False]
    assert _results(p, rate_hz=10.0) == [True] and p.param("rate_hz") == 10.0
    assert p.param("altitude_limit") == 30.0  # the site's
    r = add(RobotNode(context=ctx))
    assert _results(r, park_beta=400.0) == [False]
    assert _results(r, park_beta=170.0) == [True] and r.logic.park_beta == 170.0
    d = add(DesignNode(context=ctx))
    assert _results(d, design_file="/nonexistent.yaml") == [False]


class _Spy:
    def __init__(self):
        self.warnings = []

    def warning(self, msg, *a, **k):
        self.warnings.append(msg)

    info = error = debug = lambda self, *a, **k: None


def test_pointing_field_change_at_once_and_warns_once(ros):
    ctx, add, probe, spin_until = ros
    got = []
    probe.create_subscription(BORESIGHT.msg_type, BORESIGHT.name, got.append, BORESIGHT.qos)
    pub = probe.create_publisher(DESIGN_FIELD.msg_type, DESIGN_FIELD.name, DESIGN_FIELD.qos)
    p = add(PointingNode(context=ctx, parameter_overrides=[Parameter("rate_hz", value=0.01),
                                                           Parameter("altitude_limit", value=89.9)]))
    spy = _Spy()
    p._logger = spy
    spin_until(lambda: pub.get_subscription_count() > 0 and BORESIGHT.name in dict(probe.get_topic_names_and_types()),
               10.0, "discovery")
    row = dict(field_id=[7], design_id=[1], site_code=[0], ra=[40.0], dec=[10.0], position_angle=[5.0], jd_start=[0.0])
    pub.publish(DESIGN_FIELD.to_msg(row, 1))
    spin_until(lambda: any(BORESIGHT.from_msg(m)[0]["field_id"] == 7 for m in got), 10.0, "boresight of field 7")
    b = BORESIGHT.from_msg(got[-1])[0]
    t = got[-1].header.stamp.sec * 10**9 + got[-1].header.stamp.nanosec
    ref = PointingLogic("APO", 89.9).compute(field_id=7, ra=40.0, dec=10.0, position_angle=5.0, time_ns=t)
    assert b["alt"] == pytest.approx(ref["alt"], abs=1e-9) and b["flags"] == ref["flags"] != 0
    for _ in range(3):
        p.tick()
    assert len(spy.warnings) == 1  # below the limit: warned once, not every tick


def test_robot_bad_and_stale_input_reported(ros):
    ctx, add, probe, spin_until = ros
    cmds, diags = [], []
    probe.create_subscription(ROBOT_COMMANDS.msg_type, ROBOT_COMMANDS.name, cmds.append, ROBOT_COMMANDS.qos)
    probe.create_subscription(DIAGNOSTICS.msg_type, DIAGNOSTICS.name, diags.append, DIAGNOSTICS.qos)
    pub = probe.create_publisher(WOK_TARGETS.msg_type, WOK_TARGETS.name, WOK_TARGETS.qos)
    add(RobotNode(context=ctx))
    spin_until(lambda: pub.get_subscription_count() > 0 and ROBOT_COMMANDS.name in
               dict(probe.get_topic_names_and_types()), 10.0, "discovery")

    def names():
        return [s.name for m in diags for s in m.status]

    field, targets, _ = design_columns(default_design_file())
    t = jd_to_unix_ns(*utc_jd("2026-12-14T04:00:00"))
    row = PointingLogic("APO").compute(field_id=1, ra=35.0, dec=20.0, position_angle=12.0, time_ns=t)
    wok = FieldLogic(Instrument("APO")).compute(targets, row, t)
    bad = WOK_TARGETS.to_msg(wok, t)
    bad.header.frame_id = "focal"
    pub.publish(bad)
    spin_until(lambda: "robot: bad_wok_targets" in names(), 10.0, "bad_wok_targets diagnostic")
    pub.publish(WOK_TARGETS.to_msg(wok, t))
    spin_until(lambda: len(cmds) == 1, 10.0, "commands")
    pub.publish(WOK_TARGETS.to_msg(wok, t - 10**9))
    spin_until(lambda: "robot: stale_wok_targets" in names(), 10.0, "stale_wok_targets diagnostic")
    assert len(cmds) == 1
    pub.publish(WOK_TARGETS.to_msg(wok, t + 10**9))
    spin_until(lambda: len(cmds) == 2, 10.0, "commands after the stale input")
    assert np.isfinite(np.frombuffer(cmds[-1].position)).all()


def test_design_latched_for_late_subscriber_and_republished_on_change(ros, tmp_path):
    from fps_coords.design import read_design, write_design
    from fps_msgs_py.topics import DESIGN_TARGETS

    ctx, add, probe, spin_until = ros
    doc, targets, guide = read_design(default_design_file())
    other = write_design(str(tmp_path), "other", site="APO", field_id=42, design_id=9, ra=doc["ra"], dec=doc["dec"],
                         position_angle=doc["position_angle"], time=doc["time"], targets=targets[:10],
                         guide_stars=guide)
    d = add(DesignNode(context=ctx))
    fields, tg = [], []
    probe.create_subscription(DESIGN_FIELD.msg_type, DESIGN_FIELD.name, fields.append, DESIGN_FIELD.qos)  # late
    probe.create_subscription(DESIGN_TARGETS.msg_type, DESIGN_TARGETS.name, tg.append, DESIGN_TARGETS.qos)
    spin_until(lambda: fields and tg, 10.0, "the latched design")
    assert DESIGN_FIELD.from_msg(fields[-1])[0]["field_id"] == 1 and len(DESIGN_TARGETS.from_msg(tg[-1])) == 500
    assert _results(d, design_file=other) == [True]
    spin_until(lambda: DESIGN_FIELD.from_msg(fields[-1])[0]["field_id"] == 42, 10.0, "the new design")
    spin_until(lambda: len(DESIGN_TARGETS.from_msg(tg[-1])) == 10, 10.0, "the new targets")


def _conflicting_wok(inst, t):
    """WOK_TARGETS columns for 10 pairs of neighbouring robots whose fibres point at each other."""
    r = inst.robots
    d = np.hypot(*(r.origin[:, None, :] - r.origin[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    used, pairs = set(), []
    for i, j in zip(*np.nonzero(d < 23.0)):
        if i < j and not {i, j} & used and len(pairs) < 10:
            pairs.append((i, j))
            used |= {i, j}
    rows, pts, prio = [], [], []
    for k, (i, j) in enumerate(pairs):
        u = (r.origin[j] - r.origin[i]) / d[i, j]
        rows += [i, j]
        pts += [r.origin[i] + 11.0 * u, r.origin[j] - 11.0 * u]
        prio += [1, 2] if k % 2 else [2, 1]
    pts = np.array(pts)
    n = len(rows)
    wok = dict(field_id=np.ones(n, np.int32), catalog_id=np.arange(100, 100 + n, dtype=np.int64),
               positioner_id=r.positioner_id[rows].astype(np.int32), fiber_type=np.zeros(n, np.uint8),
               priority=np.array(prio, np.int32), x_wok=pts[:, 0], y_wok=pts[:, 1], z_wok=np.zeros(n),
               flags=np.zeros(n, np.uint32), design_id=np.ones(n, np.int32), scale=np.ones(n),
               scale_stamp_ns=np.zeros(n, np.int64))
    return wok, np.array(rows), np.array(prio)


@pytest.mark.parametrize("mode", ["resolve", "refuse"])
def test_robot_node_never_publishes_a_colliding_configuration(ros, mode):
    from fps_coords.design import default_collision_model
    from fps_msgs_py.flags import RobotFlags
    from fps_msgs_py.joints import joint_state_to_angles
    from fps_msgs_py.topics import ROBOT_STATUS

    ctx, add, probe, spin_until = ros
    inst = Instrument("APO")
    cmds, status, diags = [], [], []
    probe.create_subscription(ROBOT_COMMANDS.msg_type, ROBOT_COMMANDS.name, cmds.append, ROBOT_COMMANDS.qos)
    probe.create_subscription(ROBOT_STATUS.msg_type, ROBOT_STATUS.name, status.append, ROBOT_STATUS.qos)
    probe.create_subscription(DIAGNOSTICS.msg_type, DIAGNOSTICS.name, diags.append, DIAGNOSTICS.qos)
    pub = probe.create_publisher(WOK_TARGETS.msg_type, WOK_TARGETS.name, WOK_TARGETS.qos)
    add(RobotNode(context=ctx, parameter_overrides=[Parameter("collision_mode", value=mode)]))
    spin_until(lambda: pub.get_subscription_count() > 0, 10.0, "robot node subscription")
    t = jd_to_unix_ns(*utc_jd("2026-12-14T04:00:00"))
    wok, rows, prio = _conflicting_wok(inst, t)
    pub.publish(WOK_TARGETS.to_msg(wok, t))
    spin_until(lambda: len(status) >= 1, 10.0, "robot status for the conflicting design")
    st = ROBOT_STATUS.from_msg(status[-1])
    model = default_collision_model(inst)
    lost = (st["flags"] & RobotFlags.COLLISION_FALLBACK) != 0
    if mode == "refuse":
        spin_until(lambda: any(s.name == "robot: collision" for m in diags for s in m.status), 10.0,
                   "collision ERROR diagnostic")
        assert cmds == [] and not lost.any()  # reported, not commanded
        assert not model.check(st["alpha"], st["beta"]).clean
        return
    spin_until(lambda: len(cmds) >= 1, 10.0, "commands for the conflicting design")
    ids, alpha, beta = joint_state_to_angles(cmds[-1])
    assert model.check(alpha, beta).clean
    # in every pair the priority-2 robot kept its target, the priority-1 robot fell back (0, 180)
    assert lost[rows[prio == 1]].all() and not lost[rows[prio == 2]].any()
    assert np.all(alpha[rows[prio == 1]] == 0.0) and np.all(beta[rows[prio == 1]] == 180.0)
    spin_until(lambda: any(s.name == "robot: collision_fallback" for m in diags for s in m.status), 10.0,
               "collision_fallback diagnostic")
