"""Helpers of the node integration tests: a test node in its own rclpy Context that publishes
/clock (sim time from a chosen UTC start) and records the suite's topics; deadline loops."""

import os
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock

from fps_msgs_py.stamps import ns_to_stamp, stamp_to_ns
from fps_msgs_py.topics import (BORESIGHT, CLOCK_TOPIC, DIAGNOSTICS, GUIDER_EXPECTED, GUIDER_SCALE, ROBOT_COMMANDS, ROBOT_STATUS,
                                WOK_TARGETS)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

RECORDED = (BORESIGHT, WOK_TARGETS, ROBOT_COMMANDS, ROBOT_STATUS, GUIDER_SCALE, GUIDER_EXPECTED, DIAGNOSTICS)


class Probe:
    """Own context + node + executor; ``msgs[topic name]`` lists every message received."""

    def __init__(self, start_ns=None, name="probe"):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.msgs = {t.name: [] for t in RECORDED}
        for t in RECORDED:
            self.node.create_subscription(t.msg_type, t.name, self.msgs[t.name].append, t.qos)
        self.start_ns = start_ns
        self.wall0 = time.monotonic_ns()
        if start_ns is not None:
            self.clock_pub = self.node.create_publisher(Clock, CLOCK_TOPIC.name, 10)
            self.node.create_timer(0.02, self.publish_clock)

    def sim_ns(self):
        return self.start_ns + (time.monotonic_ns() - self.wall0)

    def publish_clock(self):
        self.clock_pub.publish(Clock(clock=ns_to_stamp(self.sim_ns())))

    def spin_until(self, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            self.executor.spin_once(timeout_sec=0.05)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def by_stamp(self, topic):
        return {stamp_to_ns(m.header.stamp): m for m in self.msgs[topic.name]}

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def node_log_lines(res, contains=None):
    """Lines of a ``run_night`` result's node log (``res["node_log"]``), those holding
    ``contains`` if given (e.g. ``"recorder:"``: the recorder's per-topic counts and drops)."""
    path = res.get("node_log")  # where run_night wrote it (its workdir, <output>.designs/ by default)
    if not path and res.get("output"):
        path = os.path.join(os.path.splitext(os.path.abspath(res["output"]))[0] + ".designs", "nodes.log")
    if not path or not os.path.exists(path):
        return []
    with open(path, encoding="utf-8", errors="replace") as fh:
        return [ln.rstrip("\n") for ln in fh if contains is None or contains in ln]


def assert_night_exited_cleanly(res, tail_lines=40):
    """Every process of a ``run_night`` result exited 0; otherwise fail naming each process and
    its exit code, with the tail of the night's node log (``<output>.designs/nodes.log``), so a
    red CI run says which node failed and why."""
    codes = res.get("codes") or {}
    bad = {n: c for n, c in codes.items() if c != 0}
    if codes and not bad:
        return
    tail = "\n".join(node_log_lines(res)[-tail_lines:])
    raise AssertionError(f"processes exited non-zero: {bad or 'no exit codes at all'} (all: {codes})\n"
                         f"--- last {tail_lines} lines of the node log ---\n{tail}")


def rewrite(src, dst, edit):
    """Copy log ``src`` to ``dst`` through ``edit(topic, msg, log_ns) -> [(msg, log_ns)]``."""
    from rclpy.serialization import serialize_message

    from fps_coords.log.reader import LogReader
    from fps_coords.log.writer import LogWriter

    r = LogReader(src)
    w = LogWriter(dst, r.metadata)
    for t in r.topics():
        w.add_topic(t.name, t.type)
    for m in r.messages():
        for msg, lt in edit(m.topic, m.message, m.log_time_ns):
            w.write(m.topic, serialize_message(msg), lt, m.publish_time_ns)
    w.close()
    r.close()
    return dst
