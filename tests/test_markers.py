"""/fps/markers: the MarkerArray's arm points are the library's wok positions (m) for given angles;
stable namespaces / ids; the node publishes it live from a robot status."""

import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

from fps_coords import Instrument  # noqa: E402
from fps_coords.nodes.markers import IDS, MarkersNode, build_markers  # noqa: E402
from fps_msgs_py.flags import FiberType, RobotFlags  # noqa: E402
from fps_msgs_py.topics import MARKERS, ROBOT_STATUS, WOK_TARGETS  # noqa: E402


@pytest.fixture(scope="module")
def inst():
    return Instrument("APO")


def _status(inst, seed=11):
    rng = np.random.default_rng(seed)
    n = len(inst.robots)
    fiber = np.where(inst.robots.has_apogee & (rng.uniform(size=n) < 0.5), int(FiberType.APOGEE),
                     int(FiberType.BOSS)).astype(np.uint8)
    flags = np.zeros(n, np.uint32)
    flags[:5] = int(RobotFlags.UNASSIGNED_PARKED)
    flags[5] = int(RobotFlags.COLLISION_FALLBACK)
    return dict(field_id=np.full(n, 3, np.int32), positioner_id=inst.robots.positioner_id.astype(np.int32),
                alpha=rng.uniform(0, 360, n), beta=rng.uniform(0, 180, n), catalog_id=np.arange(n, dtype=np.int64),
                fiber_type=fiber, flags=flags, design_id=np.full(n, 1, np.int32))


def _xy(marker):
    return np.array([[p.x, p.y, p.z] for p in marker.points])


def test_arm_points_are_library_positions_in_metres(inst):
    st = _status(inst)
    arr = build_markers(inst, st, None, stamp_ns=1_800_000_000_123_456_789)
    by = {m.ns: m for m in arr.markers}
    assert {ns: m.id for ns, m in by.items()} == IDS
    for m in arr.markers:
        assert m.header.frame_id == "wok" and m.action == Marker.ADD
        assert m.header.stamp.sec == 1_800_000_000 and m.header.stamp.nanosec == 123_456_789
    beta = _xy(by["beta_arms"])
    alpha = _xy(by["alpha_arms"])
    n = len(st["positioner_id"])
    assert by["beta_arms"].type == Marker.LINE_LIST and len(beta) == 2 * n and len(by["beta_arms"].colors) == 2 * n
    fib = np.array(["apogee" if f == int(FiberType.APOGEE) else "boss" for f in st["fiber_type"]])
    x, y, _ = inst.convert(st["alpha"], st["beta"], from_frame="positioner", to_frame="wok",
                           robot=st["positioner_id"], fiber=fib)
    np.testing.assert_allclose(beta[1::2, 0], x / 1000.0, atol=1e-12, rtol=0)  # 1e-9 mm
    np.testing.assert_allclose(beta[1::2, 1], y / 1000.0, atol=1e-12, rtol=0)
    assert (beta[:, 2] == 0).all()
    ax, ay, _ = inst.convert(np.zeros(n), np.zeros(n), from_frame="tangent", to_frame="wok", robot=st["positioner_id"])
    np.testing.assert_allclose(alpha[0::2, :2], np.stack([ax, ay], -1) / 1000.0, atol=1e-12, rtol=0)
    np.testing.assert_array_equal(alpha[1::2], beta[0::2])  # the beta arm starts at the beta axis
    seg = np.hypot(*(alpha[1::2, :2] - alpha[0::2, :2]).T)
    np.testing.assert_allclose(seg, inst.robots.alpha_length / 1000.0, atol=1e-12)
    np.testing.assert_allclose(_xy(by["fibres"])[:, :2], np.stack([x, y], -1) / 1000.0, atol=1e-12)
    # colours by status: parked grey, collision red, others the same "on target" colour
    c = by["alpha_arms"].colors
    assert c[0].r == c[0].g == c[0].b and c[0].r > 0.5
    assert c[10].r > 0.8 and c[10].g < 0.3  # robot 5 (vertices 10, 11) lost its target
    assert (c[12].r, c[12].g, c[12].b) == (c[2 * n - 1].r, c[2 * n - 1].g, c[2 * n - 1].b)
    assert len(_xy(by["gfas"])) == 6 * 4 * 2 and len(_xy(by["fiducials"])) == len(inst.fiducials.xy)


def test_node_publishes_markers_live(inst):
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    node = MarkersNode(context=ctx)
    probe = rclpy.create_node("markers_probe", context=ctx)
    got = []
    try:
        for n_ in (node, probe):
            ex.add_node(n_)
        probe.create_subscription(MARKERS.msg_type, MARKERS.name, got.append, MARKERS.qos)
        pub_s = probe.create_publisher(ROBOT_STATUS.msg_type, ROBOT_STATUS.name, ROBOT_STATUS.qos)
        pub_w = probe.create_publisher(WOK_TARGETS.msg_type, WOK_TARGETS.name, WOK_TARGETS.qos)
        st = _status(inst)
        from fps_coords.plot.scene import robot_geometry

        g = robot_geometry(inst, st["alpha"], st["beta"], st["fiber_type"])
        n = len(st["positioner_id"])
        wok = dict(field_id=st["field_id"], catalog_id=st["catalog_id"], positioner_id=st["positioner_id"],
                   fiber_type=st["fiber_type"], priority=np.zeros(n, np.int32), x_wok=g.fibre[:, 0],
                   y_wok=g.fibre[:, 1], z_wok=np.zeros(n), flags=np.zeros(n, np.uint32),
                   design_id=np.full(n, 1, np.int32), scale=np.ones(n), scale_stamp_ns=np.zeros(n, np.int64))
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and (pub_s.get_subscription_count() == 0 or pub_w.get_subscription_count() == 0
                                               or probe.count_publishers(MARKERS.name) == 0):
            ex.spin_once(timeout_sec=0.05)
        stamp = 1_800_000_000 * 10**9
        pub_w.publish(WOK_TARGETS.to_msg(wok, stamp))
        t_end = time.monotonic() + 2
        while time.monotonic() < t_end and node.wok is None:
            ex.spin_once(timeout_sec=0.05)
        pub_s.publish(ROBOT_STATUS.to_msg(st, stamp))
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not got:
            ex.spin_once(timeout_sec=0.05)
        assert got, "no MarkerArray on /fps/markers within 20 s of a robot status"
        by = {m.ns: m for m in got[-1].markers}
        assert by["beta_arms"].header.stamp.sec == 1_800_000_000
        np.testing.assert_allclose(_xy(by["beta_arms"])[1::2, :2], g.fibre / 1000.0, atol=1e-12)
        np.testing.assert_allclose(_xy(by["targets"])[:, :2], g.fibre / 1000.0, atol=1e-12)
        assert by["targets"].type == Marker.SPHERE_LIST
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
