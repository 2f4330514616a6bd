"""One real topic: a latched record set published and received over DDS in a private context."""

import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from fps_msgs_py import topics as T  # noqa: E402
from fps_msgs_py.stamps import stamp_to_ns  # noqa: E402
from msgs_helpers import assert_records_equal, random_records  # noqa: E402

TIMEOUT_S = 15.0  # discovery takes <= 0.5 s with the project's Fast DDS profile; this is the failure bound


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def spin_until(executor, done, what):
    """Spin ``executor`` until ``done()`` is true; fail with ``what`` after TIMEOUT_S."""
    deadline = time.monotonic() + TIMEOUT_S
    while not done():
        if time.monotonic() > deadline:
            pytest.fail(f"{what} within {TIMEOUT_S} s")
        executor.spin_once(timeout_sec=0.1)


def test_latched_targets_reach_a_subscriber_started_after_the_publish(context):
    topic = T.DESIGN_TARGETS
    rows = random_records(topic.schema.dtype, 500, seed=11)
    rows["catalog_id"][:2] = [2**63 - 1, -1]
    stamp_ns = 1_797_000_000_000_000_007

    publisher_node = rclpy.create_node("fps_msgs_test_publisher", context=context)
    subscriber_node = None
    executor = SingleThreadedExecutor(context=context)
    try:
        publisher = publisher_node.create_publisher(topic.msg_type, topic.name, topic.qos)
        publisher.publish(topic.to_msg(rows, stamp_ns))

        # Created after the publish: only transient-local durability can deliver it.
        subscriber_node = rclpy.create_node("fps_msgs_test_subscriber", context=context)
        received = []
        subscriber_node.create_subscription(topic.msg_type, topic.name, received.append, topic.qos)
        executor.add_node(publisher_node)
        executor.add_node(subscriber_node)
        spin_until(executor, lambda: received, f"the latched {topic.name} message did not reach the late subscriber")
        spin_until(executor, lambda: publisher.get_subscription_count() == 1, "the publisher did not see 1 subscriber")
    finally:
        executor.shutdown()
        for node in (publisher_node, subscriber_node):
            if node is not None:
                node.destroy_node()

    assert len(received) == 1, f"expected the one latched message, got {len(received)}"
    msg = received[0]
    assert stamp_to_ns(msg.header.stamp) == stamp_ns
    back = topic.from_msg(msg)
    assert_records_equal(back, rows)
    assert back["catalog_id"][:2].tolist() == [2**63 - 1, -1]
