"""RecordSession drop detection: gaps in one publisher's sequence numbers count, a restart does not."""

from fps_coords.log.recorder import RecordSession


def test_drops_counted_from_gaps_and_reset_by_a_publisher_change(tmp_path):
    s = RecordSession(str(tmp_path / "a.mcap"), {})
    s.add_topic("/t", "std_msgs/msg/Header", {})
    s.set_single_publisher("/t", True)
    for seq in (1, 2, 3, 5):  # 4 missing: one drop
        s.on_message("/t", b"\x00\x01\x00\x00" + b"\x00" * 12, 1, seq)
    assert s.drops["/t"] == 1
    # The publisher is killed and restarted: for a while two endpoints are listed (no tracking),
    # the new one numbers from 1 and has sent 40 samples by the time it is alone again.
    s.set_single_publisher("/t", False)
    for seq in range(1, 41):
        s.on_message("/t", b"\x00\x01\x00\x00" + b"\x00" * 12, 1, seq)
    s.set_single_publisher("/t", True)
    for seq in (41, 42, 45):  # 43, 44 missing
        s.on_message("/t", b"\x00\x01\x00\x00" + b"\x00" * 12, 1, seq)
    assert s.drops["/t"] == 1 + 2
    s.finish()
