"""Recorder and player as real processes: record, SIGINT/SIGKILL, record -> replay -> record."""

import os
import signal
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from test_log_format import sample_messages  # noqa: E402

from fps_coords.log.reader import LogReader  # noqa: E402
from fps_msgs_py.topics import BORESIGHT, TOPICS  # noqa: E402
from launch_scripts.launch_suite import child_environment  # noqa: E402


def start(module, *args):
    return subprocess.Popen([sys.executable, "-m", module, *args], env=child_environment(), start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def recorder(path, *params):
    args = ["--ros-args", "-p", f"output:={path}", "-p", "chunk_seconds:=0.2", "-p", "metadata:=['observer=test']"]
    for p in params:
        args += ["-p", p]
    return start("fps_coords.nodes.recorder", *args)


def on_disk(path):
    """(number of messages readable in ``path`` now, what was seen); -1 while nothing is readable yet."""
    if not (os.path.exists(path) and os.path.getsize(path) > 8):
        return -1, None
    try:
        seen = [m.topic for m in LogReader(path, recover=True).messages(raw=True)]
    except Exception as exc:  # noqa: BLE001 - a file being written
        return -1, repr(exc)
    return len(seen), seen


def wait_count(path, n, timeout, what):
    deadline = time.monotonic() + timeout
    got, seen = -1, None
    while time.monotonic() < deadline:
        got, seen = on_disk(path)
        if got >= n:
            return got
        time.sleep(0.1)  # polling a file another process writes: nothing to wait on
    raise AssertionError(f"timed out after {timeout} s waiting for {n} {what} in {path} (got {got}: {seen})")


def stop(proc, sig=signal.SIGINT):
    """Signal ``proc`` and wait; a process that does not exit in 20 s is killed (never an orphan:
    a stray recorder on a released ROS domain would answer another test's discovery)."""
    proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        reap(proc)
        raise AssertionError(f"{proc.args[2:4]} did not exit within 20 s of signal {sig}; killed") from None
    return proc.returncode, err


def reap(proc):
    """Make sure a process started by a test is gone (SIGKILL if it still runs)."""
    if proc.poll() is None:
        proc.kill()
    proc.communicate(timeout=20)


class Publisher:
    def __init__(self):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("log_test_pub", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.pubs = {name: self.node.create_publisher(t.msg_type, name, t.qos) for name, t in TOPICS.items()}

    def spin_until(self, pred, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred():
                return
            self.ex.spin_once(timeout_sec=0.01)
        if not pred():
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def publish_spaced(self, msgs, spacing=0.02):
        for topic, msg in msgs:
            t = time.monotonic() + spacing
            self.pubs[topic].publish(msg)
            self.spin_until(lambda: time.monotonic() >= t, spacing + 1, "spacing")

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rec")
    path = str(folder / "a.mcap")
    msgs = sample_messages(seed=5)
    pub = Publisher()
    try:
        pub.pubs[BORESIGHT.name].publish(msgs[0][1])  # latched, published before the recorder exists
        rec = recorder(path)
        try:
            pub.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pub.pubs.values()), 20,
                           "recorder subscriptions")
            wait_count(path, 1, 20, "the latched boresight (the recorder has discovered the publisher)")
            pub.publish_spaced(msgs[1:])
            try:
                wait_count(path, len(msgs), 20, "recorded messages")
            except AssertionError as exc:
                raise AssertionError(f"{exc}; recorder said: {stop(rec)}") from None
        finally:
            code, err = stop(rec) if rec.poll() is None else (rec.returncode, "")
    finally:
        pub.close()
    assert code == 0, err
    return path, msgs, err, folder


def same(got, msgs, across_topics=True):
    """Equal messages in the same order (per topic; across topics too unless ``across_topics`` is
    False: separate DDS writers do not order deliveries between topics, so a replay under load
    can swap two messages of different topics published close together)."""
    if across_topics:
        assert [m.topic for m in got] == [t for t, _ in msgs]
    for topic in {t for t, _ in msgs}:
        a = [m.message for m in got if m.topic == topic]
        b = [deserialize_message(serialize_message(msg), type(msg)) for t, msg in msgs if t == topic]
        assert a == b, topic


def test_recorder_records_every_type_and_latched(recorded):
    path, msgs, err, _ = recorded
    r = LogReader(path)  # complete: summary present after SIGINT
    assert r.has_summary and r.profile == "ros2"
    same(list(r.messages()), msgs)
    counts = {t.name: t.count for t in r.topics()}
    assert set(counts) == set(TOPICS) and counts["/fps/guider/scale"] == 0
    assert r.metadata["recording"]["observer"] == "test" and r.metadata["recording"]["site"] == "APO"
    stats = r.metadata["recording_stats"]
    assert stats["count:/fps/robot/commands"] == "3" and stats["dropped:/fps/robot/commands"] == "0"
    assert "recorder: total: 21 messages, 0 dropped" in err


def test_record_replay_record_same_messages(recorded):
    path, msgs, _, folder = recorded
    again = str(folder / "b.mcap")
    rec = recorder(again)
    player = start("fps_coords.nodes.player", path, "--wait-subscribers", "20")
    try:
        out, err = player.communicate(timeout=60)
        assert player.returncode == 0, err
        wait_count(again, len(msgs), 20, "re-recorded messages")
        code, err = stop(rec)
        assert code == 0, err
    finally:
        reap(player)
        reap(rec)
    got = list(LogReader(again).messages())
    same(got, msgs, across_topics=False)
    assert sorted(m.topic for m in got) == sorted(t for t, _ in msgs)


def test_sigkilled_recorder_leaves_readable_prefix(tmp_path):
    path = str(tmp_path / "killed.mcap")
    msgs = [m for m in sample_messages(seed=9, n=40) if m[0] == "/fps/robot/commands"]
    pub = Publisher()
    sent = []
    rec = recorder(path, "topics:=['/fps/robot/commands']")
    try:
        pub.spin_until(lambda: pub.pubs["/fps/robot/commands"].get_subscription_count() > 0, 20, "recorder")
        deadline = time.monotonic() + 30
        while len(sent) < len(msgs) and time.monotonic() < deadline:  # publish until 6 are on disk
            pub.publish_spaced(msgs[len(sent):len(sent) + 1], spacing=0.05)
            sent.append(msgs[len(sent)])
            if len(sent) >= 6 and on_disk(path)[0] >= 6:
                break
        assert on_disk(path)[0] >= 6, f"fewer than 6 messages on disk after {len(sent)} sent: {on_disk(path)}"
        rec.send_signal(signal.SIGKILL)
        rec.communicate(timeout=20)
    finally:
        reap(rec)
        pub.close()
    from fps_coords.log import LogError

    with pytest.raises(LogError):  # no summary and a cut or missing tail: not silently accepted
        r = LogReader(path)
        list(r.messages())
        if r.damage is None and not r.has_summary:
            raise LogError("no summary", path=path)
    r = LogReader(path, recover=True)
    got = list(r.messages())
    assert not r.has_summary and len(got) >= 6
    same(got, got_in(got, sent))


def got_in(got, sent):
    """The published messages ``got`` corresponds to: the recorded ones are a contiguous run of
    what was sent (the first may be lost to discovery), in order."""
    first = next(k for k, (_, m) in enumerate(sent)
                 if deserialize_message(serialize_message(m), type(m)) == got[0].message)
    return sent[first:first + len(got)]
