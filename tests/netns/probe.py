"""Probe process of the netns tests: appends ``<topic> <stamp ns> <receive wall ns>`` per message
to a file (flushed per line) until SIGINT/SIGTERM."""

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException

from fps_msgs_py.stamps import stamp_to_ns
from fps_msgs_py.topics import TOPICS


def main():
    out_path, topics = sys.argv[1], sys.argv[2:]
    rclpy.init()
    node = rclpy.create_node("netns_probe")
    out = open(out_path, "a", buffering=1)
    for name in topics:
        t = TOPICS[name]
        node.create_subscription(t.msg_type, t.name, lambda m, n=name: out.write(
            f"{n} {stamp_to_ns(m.header.stamp)} {time.time_ns()}\n"), t.qos)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        out.close()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
