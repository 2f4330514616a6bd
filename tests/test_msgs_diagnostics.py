"""diagnostic_msgs helpers (fps_msgs_py.diagnostics)."""

import numpy as np
import pytest

pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from fps_msgs_py import MessageError, RobotFlags, WokTargetFlags  # noqa: E402
from fps_msgs_py.diagnostics import (  # noqa: E402
    Level,
    diagnostic_array,
    diagnostic_status,
    flags_status,
    status_level,
)
from fps_msgs_py.stamps import stamp_to_ns  # noqa: E402


def values(status):
    return {kv.key: kv.value for kv in status.values}


class TestDiagnosticStatus:
    def test_fields(self):
        s = diagnostic_status(Level.WARN, "field: wok", "2 targets outside", {"alt [deg]": 12.5, "n": 2}, "gfa3")
        assert s.level == DiagnosticStatus.WARN and status_level(s) is Level.WARN
        assert (s.name, s.message, s.hardware_id) == ("field: wok", "2 targets outside", "gfa3")
        assert [(kv.key, kv.value) for kv in s.values] == [("alt [deg]", "12.5"), ("n", "2")]

    def test_levels_match_the_message_constants(self):
        for level, const in [(0, "OK"), (1, "WARN"), (2, "ERROR"), (3, "STALE")]:
            assert diagnostic_status(level, "n", "m").level == getattr(DiagnosticStatus, const)

    def test_bad_level(self):
        with pytest.raises(MessageError, match="level 4"):
            diagnostic_status(4, "n", "m")

    def test_array_round_trip(self):
        arr = diagnostic_array([diagnostic_status(0, "a", "ok"), diagnostic_status(2, "b", "bad", {"k": "v"})], 7)
        assert stamp_to_ns(arr.header.stamp) == 7 and len(arr.status) == 2
        assert deserialize_message(serialize_message(arr), DiagnosticArray) == arr


class TestFlagsStatus:
    def test_all_clear_is_ok(self):
        s = flags_status("robot: flags", np.zeros(500, np.uint32), np.arange(500), RobotFlags)
        assert status_level(s) is Level.OK
        assert s.message == "0 of 500 flagged"
        assert values(s) == {"rows": "500", "flagged": "0"}

    def test_counts_ids_and_levels(self):
        flags = np.zeros(500, np.uint32)
        flags[[3, 10]] = RobotFlags.UNREACHABLE
        flags[7] = RobotFlags.UNREACHABLE | RobotFlags.COLLISION_FALLBACK
        ids = np.arange(1000, 1500)
        s = flags_status("robot: flags", flags, ids, RobotFlags, id_name="positioner_id")
        assert status_level(s) is Level.WARN
        assert s.message == "3 of 500 flagged: UNREACHABLE 3, COLLISION_FALLBACK 1"
        v = values(s)
        assert v["UNREACHABLE"] == "3" and v["UNREACHABLE positioner_id"] == "1003 1007 1010"
        assert v["COLLISION_FALLBACK positioner_id"] == "1007"
        error = flags_status("robot: flags", flags, ids, RobotFlags, error_flags=RobotFlags.COLLISION_FALLBACK)
        assert status_level(error) is Level.ERROR

    def test_id_list_is_truncated_but_count_is_complete(self):
        flags = np.full(100, WokTargetFlags.OUTSIDE_FIELD_MODEL, np.uint32)
        ids = np.arange(100, dtype=np.int64) + 2**62
        v = values(flags_status("field", flags, ids, WokTargetFlags, max_ids=3))
        assert v["OUTSIDE_FIELD_MODEL"] == "100"
        assert v["OUTSIDE_FIELD_MODEL id"] == f"{2**62} {2**62 + 1} {2**62 + 2} (+97 more)"

    def test_unknown_bits_are_reported(self):
        s = flags_status("robot", np.array([0, 1 << 20], np.uint32), [1, 2], RobotFlags)
        assert status_level(s) is Level.WARN
        assert values(s)["unknown bits"] == "0x100000 in 1 rows"

    def test_shape_mismatch(self):
        with pytest.raises(MessageError, match="shape"):
            flags_status("x", [0, 1], [1], RobotFlags)
