"""/fps/markers: the MarkerArray's arm points are the library's wok positions (m) for given angles;
stable namespaces / ids; the node publishes it live from a robot status, and from every joint state
(the arms at the actual angles; a robot missing from a joint state keeps its last pose)."""

import contextlib
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

from fps_coords import Instrument  # noqa: E402
from fps_coords.nodes.markers import (IDS, MarkersNode, build_markers, fixed_markers, idle_status,  # noqa: E402
                                      joint_state_markers, pose_angles, update_poses)
from fps_coords.plot.move import JointStateDecoder  # noqa: E402
from fps_msgs_py.flags import FiberType, RobotFlags  # noqa: E402
from fps_msgs_py.joints import angles_to_joint_state  # noqa: E402
from fps_msgs_py.topics import JOINT_STATES, MARKERS, ROBOT_STATUS, WOK_TARGETS  # noqa: E402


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


@contextlib.contextmanager
def live_markers(probe_name):
    """A markers node and a probe node (own context) on one executor; the probe collects every
    /fps/markers array in ``got``. Yields (node, probe, executor, got); everything is torn down."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    node = MarkersNode(context=ctx)
    probe = rclpy.create_node(probe_name, context=ctx)
    got = []
    try:
        for n_ in (node, probe):
            ex.add_node(n_)
        probe.create_subscription(MARKERS.msg_type, MARKERS.name, got.append, MARKERS.qos)
        yield node, probe, ex, got
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_node_publishes_markers_live(inst):
    with live_markers("markers_probe") as (node, probe, ex, got):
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


# --------------------------------------------------------------------------- joint states
S_STATUS = 1_800_000_000 * 10**9
S_JOINTS = S_STATUS + 2_500_000_000


def _fibres_mm(inst, st, alpha, beta):
    fib = np.array(["apogee" if f == int(FiberType.APOGEE) else "boss" for f in st["fiber_type"]])
    x, y, _ = inst.convert(alpha, beta, from_frame="positioner", to_frame="wok", robot=st["positioner_id"], fiber=fib)
    return np.stack([x, y], -1)


def test_joint_state_markers_put_fibres_at_the_actual_angles(inst):
    st = _status(inst)
    status_arr = build_markers(inst, st, None, stamp_ns=S_STATUS)
    fixed = fixed_markers(status_arr)
    assert [m.ns for m in fixed] == ["targets", "gfas", "fiducials"]
    rng = np.random.default_rng(4)
    n = len(st["positioner_id"])
    a, b = rng.uniform(0, 360, n), rng.uniform(0, 180, n)
    order = rng.permutation(n)  # a joint state lists robots in any order
    msg = angles_to_joint_state(st["positioner_id"][order], a[order], b[order], S_JOINTS)
    ids, ja, jb = JointStateDecoder()(msg)
    arr = joint_state_markers(inst, st, fixed, update_poses(None, ids, ja, jb), S_JOINTS)
    by = {m.ns: m for m in arr.markers}
    assert {ns: m.id for ns, m in by.items()} == IDS and len(arr.markers) == 6
    for ns in ("alpha_arms", "beta_arms", "fibres"):
        assert (by[ns].header.stamp.sec, by[ns].header.stamp.nanosec) == (1_800_000_002, 500_000_000)
        assert by[ns].header.frame_id == "wok"
    for m, f in zip(arr.markers[3:], fixed):  # the last status' markers, as they were
        assert m is f and m.header.stamp.sec == 1_800_000_000 and m.header.stamp.nanosec == 0
    want = _fibres_mm(inst, st, a, b) / 1000.0
    np.testing.assert_allclose(_xy(by["fibres"])[:, :2], want, atol=1e-12, rtol=0)
    np.testing.assert_allclose(_xy(by["beta_arms"])[1::2, :2], want, atol=1e-12, rtol=0)
    # alpha axes do not move; the beta axes are l_alpha from them along the actual alpha
    alpha_pts = _xy(by["alpha_arms"])
    np.testing.assert_array_equal(alpha_pts[0::2], _xy({m.ns: m for m in status_arr.markers}["alpha_arms"])[0::2])
    np.testing.assert_allclose(np.hypot(*(alpha_pts[1::2, :2] - alpha_pts[0::2, :2]).T),
                               inst.robots.alpha_length / 1000.0, atol=1e-12)
    # not the commanded angles of the status
    assert np.median(np.hypot(*(want - _fibres_mm(inst, st, st["alpha"], st["beta"]) / 1000.0).T)) > 1e-3
    # colours are the status' (robot 5 lost its target: red)
    c = by["alpha_arms"].colors
    assert c[10].r > 0.8 and c[10].g < 0.3 and c[0].r == c[0].g == c[0].b
    # a robot status after joint states draws the arms where the robots are
    again = {m.ns: m for m in build_markers(inst, st, None, S_STATUS, poses=update_poses(None, ids, ja, jb)).markers}
    np.testing.assert_allclose(_xy(again["fibres"])[:, :2], want, atol=1e-12, rtol=0)


def test_robots_missing_from_a_joint_state_keep_their_last_pose(inst):
    st = _status(inst)
    fixed = fixed_markers(build_markers(inst, st, None, stamp_ns=S_STATUS))
    pid = st["positioner_id"]
    n = len(pid)
    rng = np.random.default_rng(8)
    a1, b1 = rng.uniform(0, 360, n), rng.uniform(0, 180, n)
    a2, b2 = rng.uniform(0, 360, n), rng.uniform(0, 180, n)
    first = np.arange(n) >= 5  # robots 0-4 are never reported
    poses = update_poses(None, pid[first], a1[first], b1[first])
    second = np.arange(n) >= 10  # robots 5-9 missing from the second state, robot 10 NaN in it
    a2[10] = np.nan
    poses = update_poses(poses, pid[second], a2[second], b2[second])
    a, b, reported = pose_angles(st, poses)
    np.testing.assert_array_equal(reported, np.arange(n) >= 5)
    want_a = np.where(np.arange(n) < 5, st["alpha"], np.where(np.arange(n) < 10, a1, a2))
    want_b = np.where(np.arange(n) < 5, st["beta"], np.where(np.arange(n) < 10, b1, b2))
    want_a[10], want_b[10] = a1[10], b1[10]
    np.testing.assert_array_equal(a, want_a)
    np.testing.assert_array_equal(b, want_b)
    arr = joint_state_markers(inst, st, fixed, poses, S_JOINTS)
    fib = _xy({m.ns: m for m in arr.markers}["fibres"])[:, :2]
    np.testing.assert_allclose(fib, _fibres_mm(inst, st, want_a, want_b) / 1000.0, atol=1e-12, rtol=0)
    # robots of a joint state that are not in the status are not drawn; a bad joint state is refused
    extra = update_poses(poses, [99999], [1.0], [2.0])
    assert len(_xy({m.ns: m for m in joint_state_markers(inst, st, fixed, extra, S_JOINTS).markers}["fibres"])) == n
    from fps_msgs_py import MessageError

    with pytest.raises(MessageError):
        update_poses(None, pid[:3], a1[:2], b1[:3])
    # before any status: the wok's robots, parked (grey), no targets
    idle = idle_status(inst)
    arr = joint_state_markers(inst, idle, fixed_markers(build_markers(inst, idle, None, 0)),
                              update_poses(None, pid, a1, b1), S_JOINTS)
    by = {m.ns: m for m in arr.markers}
    assert len(by) == 6 and len(by["targets"].points) == 0
    c = by["beta_arms"].colors[0]
    assert c.r == c.g == c.b and c.r > 0.5


def test_node_draws_joint_states_live(inst):
    with live_markers("markers_joint_probe") as (node, probe, ex, got):
        pub_s = probe.create_publisher(ROBOT_STATUS.msg_type, ROBOT_STATUS.name, ROBOT_STATUS.qos)
        pub_j = probe.create_publisher(JOINT_STATES.msg_type, JOINT_STATES.name, JOINT_STATES.qos)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and (pub_s.get_subscription_count() == 0
                                               or pub_j.get_subscription_count() == 0
                                               or probe.count_publishers(MARKERS.name) == 0):
            ex.spin_once(timeout_sec=0.05)

        def wait(k):
            end = time.monotonic() + 20
            while time.monotonic() < end and len(got) < k:
                ex.spin_once(timeout_sec=0.05)
            assert len(got) >= k, f"no MarkerArray {k} on /fps/markers within 20 s"
            return {m.ns: m for m in got[k - 1].markers}

        st = _status(inst)
        pid = st["positioner_id"]
        n = len(pid)
        rng = np.random.default_rng(6)
        a, b = rng.uniform(0, 360, n), rng.uniform(0, 180, n)
        pub_j.publish(angles_to_joint_state(pid, a, b, S_STATUS - 10**9))  # before any status
        by = wait(1)
        idle = idle_status(inst)
        np.testing.assert_allclose(_xy(by["fibres"])[:, :2], _fibres_mm(inst, idle, a, b) / 1000.0, atol=1e-12)
        pub_s.publish(ROBOT_STATUS.to_msg(st, S_STATUS))
        by = wait(2)  # the status: arms stay where the robots are
        assert by["targets"].header.stamp.sec == 1_800_000_000
        np.testing.assert_allclose(_xy(by["fibres"])[:, :2], _fibres_mm(inst, st, a, b) / 1000.0, atol=1e-12)
        a2 = a + 1.0
        pub_j.publish(angles_to_joint_state(pid[1:], a2[1:], b[1:], S_JOINTS))  # robot 0 missing
        by = wait(3)
        assert (by["beta_arms"].header.stamp.sec, by["beta_arms"].header.stamp.nanosec) == (1_800_000_002, 500_000_000)
        assert by["gfas"].header.stamp.sec == 1_800_000_000
        a2[0] = a[0]
        np.testing.assert_allclose(_xy(by["fibres"])[:, :2], _fibres_mm(inst, st, a2, b) / 1000.0, atol=1e-12)
