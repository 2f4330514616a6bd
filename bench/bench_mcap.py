"""MCAP log benchmarks: recorder write throughput, 1x playback timing accuracy, inspect/read speed
on a synthetic 10-hour night. Prints numbers; not a test.

    .venv/bin/python bench/bench_mcap.py [--night-boresights 36000]
"""

import argparse
import os
import statistics
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def write_throughput(tmp, n=2000):
    from rclpy.serialization import serialize_message

    from fps_coords.log.recorder import RecordSession, recording_metadata
    from fps_msgs_py.joints import angles_to_joint_state
    from fps_msgs_py.pointcloud import records_to_point_cloud

    rng = np.random.default_rng(1)
    ids = np.arange(1, 501, dtype=np.int32)
    js = [serialize_message(angles_to_joint_state(ids, rng.uniform(0, 360, 500), rng.uniform(0, 180, 500), i))
          for i in range(n)]
    dt = np.dtype([("x", "f8"), ("y", "f8")])
    pcs = []
    for i in range(n):
        rec = np.zeros(5000, dt)
        rec["x"], rec["y"] = rng.random(5000), rng.random(5000)
        pcs.append(serialize_message(records_to_point_cloud(rec)))
    for name, data, type_name in (("JointState 500 robots", js, "sensor_msgs/msg/JointState"),
                                  ("PointCloud2 5000 points", pcs, "sensor_msgs/msg/PointCloud2")):
        path = os.path.join(tmp, "w.mcap")
        s = RecordSession(path, recording_metadata("APO"))
        s.add_topic("/t", type_name, None)
        t = time.perf_counter()
        for k, d in enumerate(data):
            s.on_message("/t", d, k)
        s.finish()
        el = time.perf_counter() - t
        mb = sum(len(d) for d in data) / 1e6
        print(f"recorder write {name}: {n / el:,.0f} msg/s, {mb / el:,.0f} MB/s "
              f"({len(data[0]) / 1e3:.1f} KB/msg, file {os.path.getsize(path) / 1e6:.1f} MB)")


def playback_timing(tmp, n=200, period_s=0.02):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from fps_coords.log.player import PlaybackPlan
    from fps_coords.log.writer import LogWriter
    from fps_coords.nodes.player import Player
    from fps_msgs_py import configure_ros_environment

    path = os.path.join(tmp, "p.mcap")
    rng = np.random.default_rng(2)
    w = LogWriter(path)
    w.add_topic("/fps/robot/commands", "sensor_msgs/msg/JointState")
    t = 0
    for i in range(n):
        t += int(period_s * 1e9 * rng.uniform(0.5, 1.5))
        w.write("/fps/robot/commands", serialize_message(JointState()), log_time_ns=t)
    w.close()
    configure_ros_environment()
    rclpy.init()
    node = rclpy.create_node("bench_player")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    p = Player(node, PlaybackPlan(path, speed=1.0))
    p.run(ex)
    late = sorted(abs(x) * 1e3 for x in p.lateness)
    print(f"playback at 1x, {n} messages at ~{1 / period_s:.0f} Hz: timing error vs original stamps median "
          f"{statistics.median(late):.3f} ms, p99 {late[int(0.99 * (len(late) - 1))]:.3f} ms, max {late[-1]:.3f} ms")
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def night(tmp, n):
    from rclpy.serialization import serialize_message

    from fps_coords.log.inspect import summary
    from fps_coords.log.reader import LogReader
    from fps_coords.log.writer import LogWriter
    from fps_msgs_py.joints import angles_to_joint_state
    from fps_msgs_py.topics import BORESIGHT, ROBOT_COMMANDS

    path = os.path.join(tmp, "night.mcap")
    rng = np.random.default_rng(3)
    ids = np.arange(1, 501, dtype=np.int32)
    w = LogWriter(path, {"recording": {"site": "APO"}}, chunk_size=1 << 20)
    w.add_topic(BORESIGHT.name, "sensor_msgs/msg/PointCloud2")
    w.add_topic(ROBOT_COMMANDS.name, "sensor_msgs/msg/JointState")
    cmds = [serialize_message(angles_to_joint_state(ids, rng.uniform(0, 360, 500), rng.uniform(0, 180, 500), 0))
            for _ in range(20)]
    row = dict(field_id=[1], ra=[35.0], dec=[20.0], position_angle=[12.0], alt=[60.0], az=[100.0],
               parallactic_angle=[1.0], hour_angle=[0.0], flags=[0], design_id=[1])
    t0 = 1_797_000_000_000_000_000
    bs = serialize_message(BORESIGHT.to_msg(row, t0))
    t = time.perf_counter()
    for i in range(n):
        ts = t0 + i * 1_000_000_000
        w.write(BORESIGHT.name, bs, ts)
        w.write(ROBOT_COMMANDS.name, cmds[i % 20], ts + 15_000_000)
    w.close()
    print(f"synthetic night: {n} boresights + {n} commands written in {time.perf_counter() - t:.1f} s, "
          f"{os.path.getsize(path) / 1e6:.0f} MB")
    t = time.perf_counter()
    s = summary(path)
    print(f"inspect (summary): {(time.perf_counter() - t) * 1e3:.1f} ms for {s['messages']} messages")
    t = time.perf_counter()
    k = sum(1 for _ in LogReader(path).messages([BORESIGHT.name], raw=True))
    el = time.perf_counter() - t
    print(f"read one topic raw: {k} boresights in {el:.2f} s ({2 * n / el:,.0f} msg/s of the file scanned)")
    t = time.perf_counter()
    k = sum(1 for _ in LogReader(path).messages([ROBOT_COMMANDS.name], start_ns=t0, end_ns=t0 + 600 * 10**9))
    print(f"read + deserialise 10 min of commands: {k} in {time.perf_counter() - t:.2f} s")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--night-boresights", type=int, default=36000)
    opts = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        write_throughput(tmp)
        playback_timing(tmp)
        night(tmp, opts.night_boresights)


if __name__ == "__main__":
    main()
