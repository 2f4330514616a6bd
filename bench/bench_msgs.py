"""Throughput of the fps_msgs_py converters (numpy <-> ROS 2 messages).

Run with the venv's interpreter (ROS wheels need it):

    .venv/bin/python bench/bench_msgs.py [--repeat 7]

For 500 rows (one robot table) and 100k rows (a large target list) it times,
as the best of ``--repeat`` runs (seconds per call, rows/s, MB/s of PointCloud2 data):

- pack:   ``DESIGN_TARGETS.to_msg(rows, stamp)`` (schema check + PointCloud2)
- unpack: ``DESIGN_TARGETS.from_msg(msg)``
- serialize / deserialize: ``rclpy.serialization`` of that message (CDR),
  for comparison with the cost of the wire format itself
- JointState pack/unpack for 500 robots (``angles_to_joint_state`` / ``joint_state_to_angles``).

Nothing is written to disk and no ROS context is created.
"""

import argparse
import sys
import timeit

import numpy as np


from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

from fps_msgs_py import topics  # noqa: E402
from fps_msgs_py.joints import angles_to_joint_state, joint_state_to_angles  # noqa: E402

STAMP_NS = 1_797_000_000_000_000_000


def targets(n, seed=0):
    """``n`` seeded design targets (schema units)."""
    rng = np.random.default_rng(seed)
    return topics.TARGETS_SCHEMA.from_columns(
        catalog_id=rng.integers(0, 2**63 - 1, n, dtype=np.int64),
        ra=rng.uniform(0, 360, n),
        dec=rng.uniform(-90, 90, n),
        pmra=rng.normal(0, 10, n),
        pmdec=rng.normal(0, 10, n),
        parallax=rng.uniform(0, 5, n),
        epoch=2015.5,
        fiber_type=rng.integers(0, 3, n),
        positioner_id=rng.integers(-1, 1500, n),
        priority=rng.integers(0, 10, n),
        magnitude=rng.uniform(8, 20, n),
    )


def best(fn, repeat):
    """Best wall time of one call of ``fn`` (s), over ``repeat`` timing runs of enough calls each."""
    timer = timeit.Timer(fn)
    number, _ = timer.autorange()
    return min(timer.repeat(repeat=repeat, number=number)) / number


def report(label, seconds, rows, nbytes=None):
    line = f"{label:<34s} {seconds * 1e3:9.3f} ms  {rows / seconds / 1e6:8.2f} M rows/s"
    if nbytes is not None:
        line += f"  {nbytes / seconds / 1e6:8.0f} MB/s"
    print(line)


def bench_targets(n, repeat):
    """Pack, unpack, serialize and deserialize ``n`` rows of /fps/design/targets."""
    topic = topics.DESIGN_TARGETS
    rows = targets(n)
    msg = topic.to_msg(rows, STAMP_NS)
    data = serialize_message(msg)
    nbytes = len(msg.data)
    print(f"\n{topic.name}: {n} rows, point_step {msg.point_step} B, {nbytes / 1e6:.2f} MB of point data")
    report("pack   (to_msg)", best(lambda: topic.to_msg(rows, STAMP_NS), repeat), n, nbytes)
    report("unpack (from_msg)", best(lambda: topic.from_msg(msg), repeat), n, nbytes)
    report("rclpy serialize_message", best(lambda: serialize_message(msg), repeat), n, nbytes)
    report("rclpy deserialize_message", best(lambda: deserialize_message(data, PointCloud2), repeat), n, nbytes)


def bench_joint_state(n, repeat):
    """Pack and unpack a JointState command for ``n`` robots."""
    rng = np.random.default_rng(1)
    ids, alpha, beta = np.arange(1, n + 1), rng.uniform(0, 360, n), rng.uniform(0, 180, n)
    msg = angles_to_joint_state(ids, alpha, beta, STAMP_NS)
    print(f"\n/fps/robot/commands: JointState, {n} robots ({2 * n} joints)")
    report("pack   (angles_to_joint_state)", best(lambda: angles_to_joint_state(ids, alpha, beta, STAMP_NS), repeat), n)
    report("unpack (joint_state_to_angles)", best(lambda: joint_state_to_angles(msg), repeat), n)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="timing runs per measurement (best is kept)")
    args = parser.parse_args(argv)
    print(f"numpy {np.__version__}, Python {sys.version.split()[0]}, best of {args.repeat}")
    for n in (500, 100_000):
        bench_targets(n, args.repeat)
    bench_joint_state(500, args.repeat)


if __name__ == "__main__":
    main()
