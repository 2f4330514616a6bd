"""Robot arm angles <-> sensor_msgs/JointState (fps_msgs_py.joints)."""

import math

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from fps_msgs_py import MessageError  # noqa: E402
from fps_msgs_py.joints import angles_to_joint_state, joint_names, joint_state_to_angles  # noqa: E402
from fps_msgs_py.stamps import stamp_to_ns  # noqa: E402


def robots(n=500, seed=0):
    rng = np.random.default_rng(seed)
    ids = rng.permutation(np.arange(1, 1500))[:n]
    return ids, rng.uniform(0, 360, n), rng.uniform(0, 180, n)


def assert_same(decoded, ids, alpha, beta):
    got_ids, got_alpha, got_beta = decoded
    assert got_ids.dtype == np.int32
    assert got_ids.tolist() == list(ids)
    np.testing.assert_allclose(got_alpha, alpha, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_beta, beta, rtol=0, atol=1e-12)


class TestRoundTrip:
    def test_500_robots(self):
        ids, alpha, beta = robots()
        msg = angles_to_joint_state(ids, alpha, beta, 1_797_000_000_000_000_001)
        assert stamp_to_ns(msg.header.stamp) == 1_797_000_000_000_000_001
        assert len(msg.name) == len(msg.position) == 1000
        assert len(msg.velocity) == len(msg.effort) == 0
        assert_same(joint_state_to_angles(msg), ids, alpha, beta)

    def test_names_and_radians(self):
        msg = angles_to_joint_state([17, 3], [90.0, 180.0], [45.0, -30.0], 0)
        assert list(msg.name) == ["17_alpha", "17_beta", "3_alpha", "3_beta"]
        assert list(msg.position) == pytest.approx([math.pi / 2, math.pi / 4, math.pi, -math.pi / 6], abs=1e-15)
        assert joint_names(np.array([5], dtype=np.uint16)) == ["5_alpha", "5_beta"]

    def test_any_joint_order_is_read(self):
        ids, alpha, beta = robots(50, seed=1)
        msg = angles_to_joint_state(ids, alpha, beta, 0)
        perm = np.random.default_rng(2).permutation(100)
        shuffled = JointState(name=[msg.name[i] for i in perm], position=[msg.position[i] for i in perm])
        got_ids, got_alpha, got_beta = joint_state_to_angles(shuffled)
        order = np.argsort(got_ids)
        expected = np.argsort(ids)
        assert got_ids[order].tolist() == ids[expected].tolist()
        np.testing.assert_allclose(got_alpha[order], alpha[expected], atol=1e-12)
        np.testing.assert_allclose(got_beta[order], beta[expected], atol=1e-12)

    def test_empty(self):
        msg = angles_to_joint_state([], [], [], 0)
        assert len(msg.name) == 0
        ids, alpha, beta = joint_state_to_angles(msg)
        assert ids.shape == alpha.shape == beta.shape == (0,)

    def test_nan_passes_through(self):
        _, alpha, beta = joint_state_to_angles(angles_to_joint_state([1], [np.nan], [2.0], 0))
        assert np.isnan(alpha[0]) and beta[0] == pytest.approx(2.0)

    def test_rclpy_serialization_round_trip(self):
        ids, alpha, beta = robots(seed=3)
        msg = angles_to_joint_state(ids, alpha, beta, 42)
        again = deserialize_message(serialize_message(msg), JointState)
        assert again == msg
        assert_same(joint_state_to_angles(again), ids, alpha, beta)


class TestMalformedMessages:
    def check(self, names, positions, *words):
        with pytest.raises(MessageError) as info:
            joint_state_to_angles(JointState(name=names, position=positions))
        for w in words:
            assert w in str(info.value), str(info.value)

    def test_length_mismatch(self):
        self.check(["1_alpha", "1_beta"], [0.0], "2 names but 1 positions")

    @pytest.mark.parametrize("bad", ["1_gamma", "P1_alpha", "01_alpha", "-1_alpha", "+1_alpha", "_alpha", "1_2_alpha"])
    def test_bad_names(self, bad):
        self.check([bad, "1_beta"], [0.0, 0.0], repr(bad))

    def test_huge_id(self):
        self.check(["99999999999_alpha", "99999999999_beta"], [0.0, 0.0], "99999999999")

    def test_duplicate_joint(self):
        self.check(["1_alpha", "1_beta", "1_alpha"], [0.0, 0.0, 0.0], "'1_alpha' appears more than once")

    def test_missing_partner(self):
        self.check(["1_alpha", "1_beta", "2_alpha"], [0.0, 0.0, 0.0], "'2_beta'")
        self.check(["1_alpha", "1_beta", "3_beta"], [0.0, 0.0, 0.0], "'3_alpha'")


class TestBadInput:
    def test_duplicate_ids(self):
        with pytest.raises(MessageError, match=r"duplicate positioner ids: \[4\]"):
            angles_to_joint_state([4, 5, 4], [0, 0, 0], [0, 0, 0], 0)

    def test_negative_or_float_ids(self):
        with pytest.raises(MessageError, match="-1"):
            angles_to_joint_state([-1], [0], [0], 0)
        with pytest.raises(MessageError, match="integer"):
            angles_to_joint_state([1.0], [0], [0], 0)

    def test_shape_mismatch(self):
        with pytest.raises(MessageError, match="shape"):
            angles_to_joint_state([1, 2], [0, 0], [0], 0)


# --------------------------------------------------------------------------- trajectories
def test_trajectory_round_trip_radians_and_times():
    from fps_msgs_py.joints import joint_trajectory_to_path, path_to_joint_trajectory

    rng = np.random.default_rng(4)
    ids = np.array([17, 3, 250])
    t = np.array([0.0, 0.25, 0.5, 31.25])
    a = rng.uniform(0, 360, (4, 3))
    b = rng.uniform(0, 180, (4, 3))
    msg = path_to_joint_trajectory(ids, t, a, b, 1_797_219_000_123_456_789)
    assert list(msg.joint_names) == ["17_alpha", "17_beta", "3_alpha", "3_beta", "250_alpha", "250_beta"]
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_797_219_000, 123_456_789)
    assert msg.points[3].time_from_start.sec == 31 and msg.points[3].time_from_start.nanosec == 250_000_000
    assert msg.points[1].positions[2] == pytest.approx(np.radians(a[1, 1]), abs=0)  # robot 3's alpha, radians
    got_ids, got_t, got_a, got_b = joint_trajectory_to_path(msg)
    assert got_ids.tolist() == [17, 3, 250] and np.array_equal(got_t, t)
    assert np.allclose(got_a, a, rtol=0, atol=1e-12) and np.allclose(got_b, b, rtol=0, atol=1e-12)
    # joints in another order read back the same
    perm = [4, 5, 0, 1, 2, 3]
    msg.joint_names = [msg.joint_names[k] for k in perm]
    for p in msg.points:
        q = list(p.positions)
        p.positions = [q[k] for k in perm]
    ids2, _, a2, _ = joint_trajectory_to_path(msg)
    assert ids2.tolist() == [250, 17, 3] and np.allclose(a2, a[:, [2, 0, 1]], rtol=0, atol=1e-12)


def test_trajectory_errors_name_the_problem():
    from fps_msgs_py.joints import joint_trajectory_to_path, path_to_joint_trajectory

    ok = dict(positioner_ids=[1, 2], time_s=[0.0, 1.0], alpha=np.zeros((2, 2)), beta=np.zeros((2, 2)), stamp=5)
    with pytest.raises(MessageError, match="start at 0 and increase strictly"):
        path_to_joint_trajectory(**{**ok, "time_s": [0.0, 0.0]})
    with pytest.raises(MessageError, match=r"must both have shape \(2, 2\)"):
        path_to_joint_trajectory(**{**ok, "alpha": np.zeros((3, 2))})
    with pytest.raises(MessageError, match="finite"):
        path_to_joint_trajectory(**{**ok, "beta": np.array([[0.0, np.nan], [0.0, 0.0]])})
    msg = path_to_joint_trajectory(**ok)
    msg.points[1].positions = [0.0, 0.0, 0.0]
    with pytest.raises(MessageError, match="trajectory point 1 has 3 positions for 4 joints"):
        joint_trajectory_to_path(msg)
    msg = path_to_joint_trajectory(**ok)
    msg.joint_names = ["1_alpha", "1_beta", "2_alpha", "2_gamma"]
    with pytest.raises(MessageError, match="2_gamma"):
        joint_trajectory_to_path(msg)
    msg = path_to_joint_trajectory(**ok)
    msg.points = []
    with pytest.raises(MessageError, match="no points"):
        joint_trajectory_to_path(msg)
