"""Node inputs fuzzed on real topics (in-process nodes, private rclpy Context, one executor).

For each node and each of its input topics a seeded list of malformed messages is published:
wrong frame id, a field dropped / renamed / retyped, truncated or padded data, a wrong
point_step, a width larger than the data, garbage bytes, zero rows on single-row topics, stale
stamps, and (by node) empty designs, duplicated or unknown robots, NaN rows, a design for the
other site's field. The contract:

* nothing crashes (an exception in a callback would propagate out of ``spin_once`` here),
  nothing hangs (every wait has a deadline);
* each bad message is answered by a /diagnostics status naming the node and the problem, and
  the problem is logged once (until a good message resolves it), with the topic and value;
* the node's last good output stands, and it answers correctly to a good message afterwards.
"""

import random
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import PointField  # noqa: E402

from fps_coords import Instrument  # noqa: E402
from fps_coords.nodes.design import default_design_file  # noqa: E402
from fps_coords.nodes.field import FieldNode  # noqa: E402
from fps_coords.nodes.guider import GuiderNode  # noqa: E402
from fps_coords.nodes.logic import FieldLogic, PointingLogic, design_columns  # noqa: E402
from fps_coords.nodes.pointing import PointingNode  # noqa: E402
from fps_coords.nodes.robot import RobotNode  # noqa: E402
from fps_coords.times import jd_to_unix_ns, utc_jd  # noqa: E402
from fps_msgs_py.joints import joint_state_to_angles  # noqa: E402
from fps_msgs_py.topics import (BORESIGHT, DESIGN_FIELD, DESIGN_GUIDE_STARS, DESIGN_TARGETS, DIAGNOSTICS,  # noqa: E402
                                GUIDER_CENTROIDS, GUIDER_EXPECTED, GUIDER_SCALE, ROBOT_COMMANDS, ROBOT_STATUS,
                                WOK_TARGETS)

SEED = 20261214
INST = Instrument("APO")
FIELD, TARGETS, GUIDE = design_columns(default_design_file())
T0 = jd_to_unix_ns(*utc_jd("2026-12-14T04:00:00"))
S = 10**9
FIELD_ROW = {k: [v] for k, v in FIELD.items()}
CASES = {}


def boresight_row(t, field_id=None, design_id=None):
    return PointingLogic("APO").compute(field_id=FIELD["field_id"] if field_id is None else field_id, ra=FIELD["ra"],
                                        dec=FIELD["dec"], position_angle=FIELD["position_angle"], time_ns=t,
                                        design_id=FIELD["design_id"] if design_id is None else design_id)


def boresight_msg(t, **kw):
    return BORESIGHT.to_msg({k: [v] for k, v in boresight_row(t, **kw).items()}, t)


def copy(msg):
    return deserialize_message(serialize_message(msg), type(msg))


# ------------------------------------------------------------------ malformed PointCloud2


def malformations(good, rng, single_row):
    """(kind, message) pairs, each a broken copy of the PointCloud2 ``good``."""
    out = []

    def add(kind, fn):
        m = copy(good)
        fn(m)
        out.append((kind, m))

    add("frame_id", lambda m: setattr(m.header, "frame_id", rng.choice(["", "focal", "wok ", "map", "ICRS"])))
    names = [f.name for f in good.fields]
    drop = rng.choice(names)
    add(f"drop {drop}", lambda m: setattr(m, "fields", [f for f in m.fields if f.name != drop]))
    ren = rng.choice(names)
    add(f"rename {ren}", lambda m: setattr(m, "fields", [
        PointField(name=(f.name + "_x" if f.name == ren else f.name), offset=f.offset, datatype=f.datatype,
                   count=f.count) for f in m.fields]))
    ret = rng.choice(names)
    add(f"retype {ret}", lambda m: setattr(m, "fields", [
        PointField(name=f.name, offset=f.offset, datatype=(PointField.INT8 if f.name == ret else f.datatype),
                   count=f.count) for f in m.fields]))
    add("unknown datatype", lambda m: setattr(m, "fields", [
        PointField(name=f.name, offset=f.offset, datatype=(99 if i == 0 else f.datatype), count=f.count)
        for i, f in enumerate(m.fields)]))
    add("duplicate field", lambda m: setattr(m, "fields", list(m.fields) + [m.fields[0]]))
    cut = rng.randint(1, max(1, len(good.data) - 1)) if len(good.data) > 1 else 1
    add("truncated data", lambda m: setattr(m, "data", bytes(m.data)[:-cut] if len(m.data) else b"\x00"))
    add("padded data", lambda m: setattr(m, "data", bytes(m.data) + b"\x00" * rng.randint(1, 64)))
    add("point_step", lambda m: (setattr(m, "point_step", m.point_step - 1), setattr(m, "row_step", m.row_step)))
    add("width > data", lambda m: (setattr(m, "width", m.width + 3), setattr(m, "row_step", m.point_step * (m.width))))
    add("height 0", lambda m: setattr(m, "height", 0))
    if single_row:
        add("zero rows", lambda m: (setattr(m, "width", 0), setattr(m, "row_step", 0), setattr(m, "data", b"")))
        add("two rows", lambda m: (setattr(m, "width", 2), setattr(m, "row_step", 2 * m.point_step),
                                   setattr(m, "data", bytes(m.data) * 2)))
    return out


def garbage(good, rng, n=4):
    """Well-formed layout, random bytes: any values (NaN, inf, huge, random ids)."""
    out = []
    for _ in range(n):
        m = copy(good)
        m.data = bytes(rng.getrandbits(8) for _ in range(len(good.data)))
        out.append(("garbage bytes", m))
    return out


# ------------------------------------------------------------------ harness


class Env:
    def __init__(self):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.probe = rclpy.create_node("fuzz_probe", context=self.ctx)
        self.ex.add_node(self.probe)
        self.nodes = []
        self.got = {}
        self.pubs = {}
        self.sub(DIAGNOSTICS)

    def add(self, node):
        self.nodes.append(node)
        self.ex.add_node(node)
        node._logger = Spy()
        return node

    def sub(self, topic):
        self.got[topic.name] = []
        self.probe.create_subscription(topic.msg_type, topic.name, self.got[topic.name].append, topic.qos)

    def pub(self, topic):
        if topic.name not in self.pubs:
            self.pubs[topic.name] = self.probe.create_publisher(topic.msg_type, topic.name, topic.qos)
        return self.pubs[topic.name]

    def spin_until(self, pred, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred():
                return
            self.ex.spin_once(timeout_sec=0.02)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def wait_subscribed(self, *topics):
        for t in topics:
            p = self.pub(t)
            self.spin_until(lambda: p.get_subscription_count() > 0, 10.0, f"a subscriber on {t.name}")

    def diag_names(self):
        return [s.name for m in self.got[DIAGNOSTICS.name] for s in m.status]

    def diag_count(self, name):
        return self.diag_names().count(name)

    def close(self):
        self.ex.shutdown()
        for n in self.nodes:
            n.destroy_node()
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


class Spy:
    """Stands in for a node's logger; keeps every message by level."""

    def __init__(self):
        self.lines = []

    def _log(level):
        def f(self, msg, *a, **k):
            self.lines.append((level, str(msg)))
            return True
        return f

    warning = warn = _log("warn")
    error = _log("error")
    info = _log("info")
    debug = _log("debug")
    fatal = _log("fatal")


@pytest.fixture
def env(request, record_property):
    e = Env()
    CASES[request.node.name] = 0
    try:
        yield e
    finally:
        e.close()
        record_property("fuzz_cases", CASES[request.node.name])
        print(f"\n[fuzz-ros] {request.node.name}: {CASES[request.node.name]} malformed messages")


def feed_bad(env, node, topic, cases, key_of, outputs, name):
    """Publish every (kind, msg) in ``cases`` on ``topic``; each must give a diagnostic from ``node``
    whose name is one of ``key_of(kind)`` (or, for garbage that happens to be valid, an output)."""
    pub = env.pub(topic)
    for kind, msg in cases:
        keys = [f"{node.get_name()}: {k}" for k in key_of(kind)]
        before = {k: env.diag_count(k) for k in keys}
        n_out = [len(env.got[o.name]) for o in outputs]
        pub.publish(msg)
        CASES[name] += 1
        env.spin_until(lambda: any(env.diag_count(k) > before[k] for k in keys)
                       or (kind == "garbage bytes" and [len(env.got[o.name]) for o in outputs] != n_out),
                       10.0, f"{node.get_name()} diagnostic {keys} for {kind} on {topic.name} "
                             f"(log: {node._logger.lines[-3:]}, diagnostics: {env.diag_names()[-3:]})")


def logged(node, word):
    return [m for lvl, m in node._logger.lines if word in m and lvl in ("warn", "error")]


# ------------------------------------------------------------------ robot node


def good_wok(t):
    return FieldLogic(INST).compute(TARGETS, boresight_row(t), t)


def test_robot_node_fuzzed_wok_targets(env):
    robot = env.add(RobotNode(context=env.ctx))
    for t in (ROBOT_COMMANDS, ROBOT_STATUS):
        env.sub(t)
    env.wait_subscribed(WOK_TARGETS)
    pub = env.pub(WOK_TARGETS)
    rng = random.Random(SEED)
    wok = good_wok(T0)
    pub.publish(WOK_TARGETS.to_msg(wok, T0))
    env.spin_until(lambda: len(env.got[ROBOT_COMMANDS.name]) == 1, 10.0, "first commands")
    first = joint_state_to_angles(env.got[ROBOT_COMMANDS.name][0])
    good = WOK_TARGETS.to_msg(wok, T0 + S)

    bad = malformations(good, rng, single_row=False)
    feed_bad(env, robot, WOK_TARGETS, bad, lambda k: ["bad_wok_targets"], [ROBOT_COMMANDS], "test_robot_node_fuzzed_wok_targets")
    assert len(env.got[ROBOT_COMMANDS.name]) == 1, "a malformed message produced commands"
    assert len(logged(robot, "ignored wok targets")) == 1, robot._logger.lines  # once, not per message
    assert all(WOK_TARGETS.name in m for m in logged(robot, "ignored wok targets"))

    # stale stamps: reported, never commanded
    feed_bad(env, robot, WOK_TARGETS, [("stale", WOK_TARGETS.to_msg(wok, T0 - k * S)) for k in (1, 5, 3600)],
             lambda k: ["stale_wok_targets"], [ROBOT_COMMANDS], "test_robot_node_fuzzed_wok_targets")
    assert len(env.got[ROBOT_COMMANDS.name]) == 1
    assert len(logged(robot, "not after the last one used")) == 1

    # duplicated robots, unknown robots, NaN rows: commanded, reported
    dup = {k: np.array(v).copy() for k, v in wok.items()}
    dup["positioner_id"][1] = dup["positioner_id"][0]
    dup["positioner_id"][2] = 99999
    dup["x_wok"][3] = np.nan
    dup["y_wok"][4] = np.inf
    pub.publish(WOK_TARGETS.to_msg(dup, T0 + S))
    CASES["test_robot_node_fuzzed_wok_targets"] += 1
    env.spin_until(lambda: env.diag_count("robot: assignment") >= 1, 10.0, "assignment diagnostic")
    env.spin_until(lambda: len(env.got[ROBOT_COMMANDS.name]) == 2, 10.0, "commands for the duplicated design")
    msg = [m for m in logged(robot, "twice")][0]
    assert "99999" in msg and str(int(wok["positioner_id"][0])) in msg
    ids, alpha, beta = joint_state_to_angles(env.got[ROBOT_COMMANDS.name][-1])
    assert np.isfinite(alpha).all() and np.isfinite(beta).all()

    # empty design: every robot parked
    empty = {k: np.array(v)[:0] for k, v in wok.items()}
    pub.publish(WOK_TARGETS.to_msg(empty, T0 + 2 * S))
    CASES["test_robot_node_fuzzed_wok_targets"] += 1
    env.spin_until(lambda: len(env.got[ROBOT_COMMANDS.name]) == 3, 10.0, "commands for the empty design")
    _, a_e, b_e = joint_state_to_angles(env.got[ROBOT_COMMANDS.name][-1])
    assert np.allclose(a_e, 0.0) and np.allclose(b_e, 180.0)  # degrees

    # garbage bytes in a valid layout: no crash, nothing non-finite commanded
    n = len(env.got[ROBOT_COMMANDS.name])
    for k, (_, m) in enumerate(garbage(good, rng)):
        m.header.stamp = WOK_TARGETS.to_msg(wok, T0 + (3 + k) * S).header.stamp  # one update each
        pub.publish(m)
        CASES["test_robot_node_fuzzed_wok_targets"] += 1
    # random design_id columns mix designs: refused (a diagnostic) like garbage the kinematics refuse
    env.spin_until(lambda: len(env.got[ROBOT_STATUS.name]) >= n + 4 or env.diag_count("robot: kinematics") > 0
                   or env.diag_count("robot: mixed_designs") > 0, 10.0, "status for the garbage tables")
    for m in env.got[ROBOT_COMMANDS.name][n:]:
        assert np.isfinite(np.asarray(m.position)).all()

    # and it still answers a good message correctly
    pub.publish(WOK_TARGETS.to_msg(wok, T0 + 10 * S))
    env.spin_until(lambda: joint_state_to_angles(env.got[ROBOT_COMMANDS.name][-1]) is not None
                   and env.got[ROBOT_COMMANDS.name][-1].header.stamp.sec == (T0 + 10 * S) // S, 10.0, "good commands")
    ids, alpha, beta = joint_state_to_angles(env.got[ROBOT_COMMANDS.name][-1])
    assert np.array_equal(ids, first[0]) and np.allclose(alpha, first[1]) and np.allclose(beta, first[2])


# ------------------------------------------------------------------ field node


def test_field_node_fuzzed_inputs(env):
    name = "test_field_node_fuzzed_inputs"
    field = env.add(FieldNode(context=env.ctx))
    env.sub(WOK_TARGETS)
    env.wait_subscribed(DESIGN_TARGETS, BORESIGHT, GUIDER_SCALE)  # the boresight names the design: no field topic
    rng = random.Random(SEED + 1)
    env.pub(DESIGN_TARGETS).publish(DESIGN_TARGETS.to_msg(TARGETS, 1))
    env.spin_until(lambda: field.targets is not None, 10.0, "the design")
    env.pub(BORESIGHT).publish(boresight_msg(T0))
    env.spin_until(lambda: len(env.got[WOK_TARGETS.name]) == 1, 10.0, "first wok targets")
    out = lambda: env.got[WOK_TARGETS.name]  # noqa: E731

    good_b = boresight_msg(T0 + S)
    feed_bad(env, field, BORESIGHT, malformations(good_b, rng, True), lambda k: ["bad_boresight"], [WOK_TARGETS], name)
    assert len(logged(field, "ignored boresight")) == 1
    # out-of-range values in a well-formed boresight
    for col, v in (("alt", np.nan), ("alt", 95.0), ("az", np.inf), ("dec", -91.0), ("position_angle", 1e300)):
        row = boresight_row(T0 + S)
        row[col] = v
        feed_bad(env, field, BORESIGHT, [(f"{col}={v}", BORESIGHT.to_msg({k: [x] for k, x in row.items()}, T0 + S))],
                 lambda k: ["bad_boresight"], [WOK_TARGETS], name)
    assert len(out()) == 1
    feed_bad(env, field, BORESIGHT, [("stale", boresight_msg(T0 - S))], lambda k: ["stale_boresight"], [WOK_TARGETS], name)
    # a boresight of another design (whose targets never came): waits, does not project
    feed_bad(env, field, BORESIGHT, [("other design", boresight_msg(T0 + S, design_id=FIELD["design_id"] + 1))],
             lambda k: ["no_targets"], [WOK_TARGETS], name)
    assert len(out()) == 1

    good_t = DESIGN_TARGETS.to_msg(TARGETS, 2)
    feed_bad(env, field, DESIGN_TARGETS, malformations(good_t, rng, False), lambda k: ["bad_targets"], [WOK_TARGETS], name)
    good_s = GUIDER_SCALE.to_msg(dict(field_id=[1], scale=[1.0], rotation=[0.0], offset_x=[0.0], offset_y=[0.0],
                                      rms=[0.0], n_stars=[10], accepted=[1], applied_scale=[1.0001],
                                      design_id=[FIELD["design_id"]], exposure_ns=[T0]), T0)
    feed_bad(env, field, GUIDER_SCALE, malformations(good_s, rng, True), lambda k: ["bad_scale"], [WOK_TARGETS], name)
    for v in (np.nan, 0.5, 2.0, -1.0, np.inf):
        bad_s = GUIDER_SCALE.to_msg(dict(field_id=[1], scale=[1.0], rotation=[0.0], offset_x=[0.0], offset_y=[0.0],
                                         rms=[0.0], n_stars=[10], accepted=[1], applied_scale=[v],
                                         design_id=[FIELD["design_id"]], exposure_ns=[T0]), T0)
        feed_bad(env, field, GUIDER_SCALE, [(f"scale {v}", bad_s)], lambda k: ["bad_scale"], [WOK_TARGETS], name)
    # logged once; every occurrence is on /diagnostics with the field and the value
    assert len(logged(field, "ignored guider scale")) == 1
    assert any(st.name == "field: bad_scale" and "applied_scale nan" in st.message
               for m in env.got[DIAGNOSTICS.name] for st in m.status)
    assert len(out()) == 1, "a bad input changed the output"

    # the last good state stands: the next good boresight gives exactly the library's wok positions
    env.pub(BORESIGHT).publish(boresight_msg(T0 + 2 * S))
    env.spin_until(lambda: len(out()) == 2, 10.0, "wok targets after the bad inputs")
    got = WOK_TARGETS.from_msg(out()[-1])
    ref = FieldLogic(INST).compute(TARGETS, boresight_row(T0 + 2 * S), T0 + 2 * S)
    assert np.allclose(got["x_wok"], ref["x_wok"], atol=1e-9, equal_nan=True)
    assert np.array_equal(got["flags"], ref["flags"])

    # an empty design is a design: empty wok targets, no crash
    # (new targets are projected at the next boresight, never re-projected at the last one: contract v2)
    env.pub(DESIGN_TARGETS).publish(DESIGN_TARGETS.to_msg({k: np.asarray(v)[:0] for k, v in TARGETS.items()}, 4))
    CASES[name] += 1
    env.spin_until(lambda: field.targets is not None and len(field.targets["ra"]) == 0, 10.0, "the empty design")
    env.pub(BORESIGHT).publish(boresight_msg(T0 + 3 * S, design_id=FIELD["design_id"] + 5))  # the empty design's id
    env.spin_until(lambda: len(out()) == 3, 10.0, "wok targets of the empty design")
    assert len(WOK_TARGETS.from_msg(out()[-1])) == 0
    # NaN rows in the design: flagged, not dropped
    t2 = {k: np.array(v).copy() for k, v in TARGETS.items()}
    t2["ra"][0] = np.nan
    t2["dec"][1] = np.inf
    env.pub(DESIGN_TARGETS).publish(DESIGN_TARGETS.to_msg(t2, 5))
    CASES[name] += 1
    env.spin_until(lambda: field.targets is not None and len(field.targets["ra"]) > 0, 10.0, "the NaN design")
    env.pub(BORESIGHT).publish(boresight_msg(T0 + 4 * S))
    env.spin_until(lambda: len(out()) == 4, 10.0, "wok targets of the NaN design")
    w = WOK_TARGETS.from_msg(out()[-1])
    assert w["flags"][0] and w["flags"][1]
    # garbage bytes in well-formed layouts: no crash, and still the right answer afterwards
    small = DESIGN_TARGETS.to_msg({k: np.asarray(v)[:5] for k, v in TARGETS.items()}, 6)
    for topic, m in [(BORESIGHT, m) for _, m in garbage(good_b, rng, 3)] + \
            [(DESIGN_TARGETS, m) for _, m in garbage(small, rng, 3)]:
        env.pub(topic).publish(m)
        CASES[name] += 1
    for _ in range(50):
        env.ex.spin_once(timeout_sec=0.02)
    env.pub(DESIGN_TARGETS).publish(DESIGN_TARGETS.to_msg(TARGETS, 7))
    env.spin_until(lambda: field.targets is not None and len(field.targets["ra"]) == len(TARGETS["ra"]), 10.0,
                   "the good design again")
    n = len(out())
    env.pub(BORESIGHT).publish(boresight_msg(T0 + 100 * S))
    env.spin_until(lambda: len(out()) > n and out()[-1].header.stamp.sec == (T0 + 100 * S) // S, 10.0,
                   "wok targets after the garbage")
    got = WOK_TARGETS.from_msg(out()[-1])
    ref = FieldLogic(INST).compute(TARGETS, boresight_row(T0 + 100 * S), T0 + 100 * S)
    assert np.allclose(got["x_wok"], ref["x_wok"], atol=1e-9, equal_nan=True)


# ------------------------------------------------------------------ guider, pointing


def test_guider_node_fuzzed_inputs(env):
    name = "test_guider_node_fuzzed_inputs"
    g = env.add(GuiderNode(context=env.ctx))
    env.sub(GUIDER_EXPECTED)
    env.wait_subscribed(DESIGN_GUIDE_STARS, BORESIGHT, GUIDER_CENTROIDS, DESIGN_FIELD)
    rng = random.Random(SEED + 2)
    env.pub(DESIGN_GUIDE_STARS).publish(DESIGN_GUIDE_STARS.to_msg(GUIDE, 1))
    env.spin_until(lambda: g.stars is not None, 10.0, "guide stars")
    feed_bad(env, g, BORESIGHT, malformations(boresight_msg(T0), rng, True), lambda k: ["bad_boresight"],
             [GUIDER_EXPECTED], name)
    cent = GUIDER_CENTROIDS.to_msg(dict(gfa_id=GUIDE["gfa_id"], catalog_id=GUIDE["catalog_id"],
                                        x_pix=np.full(len(GUIDE["ra"]), 1000.0), y_pix=np.full(len(GUIDE["ra"]), 1000.0),
                                        flux=np.ones(len(GUIDE["ra"])), design_id=GUIDE["design_id"]), T0)
    feed_bad(env, g, GUIDER_CENTROIDS, malformations(cent, rng, False), lambda k: ["bad_centroids"], [GUIDER_EXPECTED],
             name)
    feed_bad(env, g, DESIGN_GUIDE_STARS, malformations(DESIGN_GUIDE_STARS.to_msg(GUIDE, 2), rng, False),
             lambda k: ["bad_guide_stars"], [GUIDER_EXPECTED], name)
    assert len(logged(g, "ignored boresight")) == 1 and len(logged(g, "ignored centroids")) == 1
    env.pub(BORESIGHT).publish(boresight_msg(T0 + S))
    env.spin_until(lambda: len(env.got[GUIDER_EXPECTED.name]) >= 1, 10.0, "expected pixels after the bad inputs")
    got = GUIDER_EXPECTED.from_msg(env.got[GUIDER_EXPECTED.name][-1])
    assert len(got) > 0 and np.isfinite(got["x_pix"]).all()


def test_pointing_node_fuzzed_field(env):
    name = "test_pointing_node_fuzzed_field"
    p = env.add(PointingNode(context=env.ctx))
    env.sub(BORESIGHT)
    env.wait_subscribed(DESIGN_FIELD)
    rng = random.Random(SEED + 3)
    feed_bad(env, p, DESIGN_FIELD, malformations(DESIGN_FIELD.to_msg(FIELD_ROW, 1), rng, True),
             lambda k: ["bad_field"], [BORESIGHT], name)
    for col, v in (("dec", 91.0), ("ra", np.nan), ("position_angle", np.inf), ("dec", np.nan)):
        row = dict(FIELD_ROW)
        row[col] = [v]
        feed_bad(env, p, DESIGN_FIELD, [(f"{col}={v}", DESIGN_FIELD.to_msg(row, 1))], lambda k: ["bad_field"],
                 [BORESIGHT], name)
    assert len(logged(p, "ignored design field")) == 1
    row = dict(FIELD_ROW)
    row["field_id"] = [77]
    env.pub(DESIGN_FIELD).publish(DESIGN_FIELD.to_msg(row, 1))
    env.spin_until(lambda: env.got[BORESIGHT.name] and BORESIGHT.from_msg(env.got[BORESIGHT.name][-1])[0]["field_id"] == 77,
                   10.0, "boresight of the good field after the bad ones")
    b = BORESIGHT.from_msg(env.got[BORESIGHT.name][-1])[0]
    assert np.isfinite([b["alt"], b["az"], b["parallactic_angle"]]).all()

