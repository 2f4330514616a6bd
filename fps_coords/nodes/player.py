"""Player node (``fps-replay``): publish a log's messages on their topics with their QoS.

``python -m fps_coords.nodes.player night.mcap [--speed 2 | --fast] [--clock] [--loop]
[--topics /fps/boresight /fps/design/targets ...] [--remap /a:=/b ...] [--start S] [--end S]
[--wait-subscribers SECONDS] [--ack-timeout S] [--ros-args ...]``

Timing: at the original log-time spacing divided by ``--speed`` (``--fast``: as fast as
possible). ``--clock`` publishes ``/clock`` (best effort, every ``--clock-hz`` and before every
message) so nodes on sim time follow it: the clock the log recorded at the playback cursor (the
last ``/clock`` message logged before it: a night's sim time, which its stamps belong to), or the
cursor's log time when the log has no ``/clock``; the log's own ``/clock`` topic is then not
replayed. With ``--loop`` the clock jumps back at every pass: nodes reset their ordering state. QoS: the contract's profile for suite
topics (latched topics stay latched), else the recorded offered profile. ``--start``/``--end``
are seconds from the log's start.

Delivery: on a reliable topic the player never has more messages unacknowledged than its
publisher's history holds (1 for a latched topic, ``VOLATILE_WINDOW`` for a volatile one, whose
history no late subscriber sees): when that many are out it
waits (``Publisher.wait_for_all_acked``, up to ``--ack-timeout`` s) until every matched reliable
subscriber has acknowledged them, so a fast replay (``--fast``) does not overwrite a message a
subscriber has not received yet -- it goes as fast as the slowest reliable subscriber. At the end
it waits for the last acknowledgements the same way. Messages whose acknowledgement timed out are
counted per topic and printed; the exit code is then 1. (A best-effort topic is not paced; a
subscriber whose own queue overflows before it takes its messages can still lose them.)
Exits 0 when the log is played and acknowledged (never ends with ``--loop``).
"""

import argparse
import signal
import sys
import threading
import time

from ..log.msgdef import message_class
from ..log.player import PlaybackPlan, parse_remaps
from ..log.qos import topic_qos
from . import NAMESPACE


#: Default s to wait for the reliable subscribers' acknowledgements of one publisher's window.
ACK_TIMEOUT_S = 5.0

#: History depth of the player's reliable volatile publishers (messages out unacknowledged per topic).
VOLATILE_WINDOW = 1000


def build_parser():
    p = argparse.ArgumentParser(prog="fps-replay", description=__doc__.splitlines()[0])
    p.add_argument("log")
    p.add_argument("--topics", nargs="+", default=None)
    p.add_argument("--remap", nargs="+", default=[], help="/from:=/to")
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--fast", action="store_true", help="as fast as possible")
    p.add_argument("--clock", action="store_true", help="publish /clock from the log's time")
    p.add_argument("--clock-hz", type=float, default=100.0)
    p.add_argument("--start", type=float, default=None, help="s from the log's start")
    p.add_argument("--end", type=float, default=None, help="s from the log's start")
    p.add_argument("--loop", action="store_true")
    p.add_argument("--wait-subscribers", type=float, default=0.0,
                   help="wait up to this many s until every output topic has a subscriber")
    p.add_argument("--ack-timeout", type=float, default=ACK_TIMEOUT_S, metavar="S",
                   help=f"wait up to S s for reliable subscribers to acknowledge (default {ACK_TIMEOUT_S:g}); "
                        "what times out is reported and the exit code is 1")
    p.add_argument("--network", action="store_true", help="discovery on the LAN (SUBNET) unless "
                   "ROS_AUTOMATIC_DISCOVERY_RANGE is set; default LOCALHOST")
    return p


class Player:
    """Publishes a :class:`PlaybackPlan` from ``node``; :meth:`step` publishes what is due and
    returns the seconds until the next item (None when finished)."""

    def __init__(self, node, plan, clock=False, clock_hz=100.0, ack_timeout=ACK_TIMEOUT_S):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        from fps_msgs_py.topics import CLOCK_TOPIC

        self.node, self.plan, self.clock = node, plan, clock
        self.pubs = {}
        self.window = {}  # reliable topic -> messages that may be out unacknowledged (its history depth)
        for out, type_name, src, qos_text in plan.outputs():
            if clock and src == CLOCK_TOPIC.name:
                continue
            qos = topic_qos(src, qos_text)
            if qos.reliability == ReliabilityPolicy.RELIABLE and qos.durability == DurabilityPolicy.VOLATILE:
                # a volatile writer's history is only its retransmission window (a late subscriber
                # gets none of it): a deep one lets a fast replay run ahead of the acknowledgements
                qos = QoSProfile(history=qos.history, depth=max(int(qos.depth), VOLATILE_WINDOW),
                                 reliability=qos.reliability, durability=qos.durability)  # a copy: not the contract's
            self.pubs[out] = node.create_publisher(message_class(type_name), out, qos)
            if qos.reliability == ReliabilityPolicy.RELIABLE:
                self.window[out] = max(int(qos.depth), 1) if qos.history != HistoryPolicy.KEEP_ALL else 1000
        self.ack_timeout = float(ack_timeout)
        self.unacked = {t: 0 for t in self.window}  # published since the last confirmed acknowledgement
        self.unconfirmed = {}  # topic -> messages whose acknowledgement timed out
        self.ack_waits, self.ack_wait_s = 0, 0.0
        self._Clock = Clock
        self.clock_pub = node.create_publisher(Clock, CLOCK_TOPIC.name, CLOCK_TOPIC.qos) if clock else None
        self._items = plan.items()
        self._next = next(self._items, None)
        self.t0 = None
        self.log0 = self._next[3] if self._next else None
        self.cursor_ns = self.log0
        self.published = 0
        self.lateness = []  # s late per message (wall publish - due)
        self.recorded = plan.recorded_clock() if clock else None
        if clock:
            node.create_timer(1.0 / clock_hz, self.publish_clock)

    def publish_clock(self):
        if self.clock_pub is None or self.cursor_ns is None:
            return
        if self.t0 is not None and self.plan.speed and self._next is not None:
            # the log time "now" is the next item's, less the wall time still to wait for it (x speed):
            # right across --loop passes too, where log times start again and the clock jumps back
            due, _, _, log_ns = self._next
            ahead = max(0.0, due - (time.monotonic() - self.t0))
            self.cursor_ns = log_ns - int(ahead * self.plan.speed * 1e9)
        from fps_msgs_py.stamps import ns_to_stamp

        self.clock_pub.publish(self._Clock(clock=ns_to_stamp(self.plan.clock_at(self.cursor_ns, self.recorded))))

    def step(self):
        if self.t0 is None:
            self.t0 = time.monotonic()
        while self._next is not None:
            due, topic, data, log_ns = self._next
            now = time.monotonic() - self.t0
            if due > now:
                return due - now
            pub = self.pubs.get(topic)
            if pub is not None:
                if self.clock_pub is not None:
                    self.cursor_ns = log_ns
                    self.publish_clock()
                pub.publish(data)
                self.published += 1
                if topic in self.unacked:
                    self.unacked[topic] += 1
                    if self.unacked[topic] >= self.window[topic]:  # its history is full of unacked messages
                        self.await_acks(topic)
                self.lateness.append(time.monotonic() - self.t0 - due)
            self._next = next(self._items, None)
        return None

    def await_acks(self, topic):
        """Wait until every reliable subscriber of ``topic`` acknowledged what was published on it
        (or ``ack_timeout``: those messages are counted in :attr:`unconfirmed`); True when acked."""
        from rclpy.duration import Duration

        t0 = time.monotonic()
        ok = self.pubs[topic].wait_for_all_acked(Duration(nanoseconds=int(self.ack_timeout * 1e9)))
        self.ack_waits += 1
        self.ack_wait_s += time.monotonic() - t0
        if not ok:
            self.unconfirmed[topic] = self.unconfirmed.get(topic, 0) + self.unacked[topic]
        self.unacked[topic] = 0
        return ok

    def finish(self):
        """Wait for the acknowledgement of everything still unacknowledged; {topic: unconfirmed}."""
        for topic, n in self.unacked.items():
            if n:
                self.await_acks(topic)
        return dict(self.unconfirmed)

    def wait_for_subscribers(self, executor, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(p.get_subscription_count() == 0 for p in self.pubs.values()):
            executor.spin_once(timeout_sec=0.05)
        # The publisher side sees a subscriber before that subscriber has matched the publisher;
        # give the other side's discovery a moment so the first messages are not lost.
        settle = time.monotonic() + 0.5
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.05)

    def run(self, executor, stop=None):
        """Play to the end (or until ``stop`` is set), spinning ``executor`` meanwhile."""
        stop = stop or threading.Event()
        while not stop.is_set():
            wait = self.step()
            if wait is None:
                return True
            if wait > 0.002:
                executor.spin_once(timeout_sec=min(wait - 0.001, 0.05))
            else:
                time.sleep(max(wait, 0.0))
        return False


def main(args=None):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from fps_msgs_py import configure_ros_environment
    from fps_msgs_py.env import wants_network

    args = sys.argv if args is None else args
    configure_ros_environment(network=wants_network(args))
    user = rclpy.utilities.remove_ros_args(args)[1:]
    opts = build_parser().parse_args(user)
    plan = PlaybackPlan(opts.log, topics=opts.topics, remap=parse_remaps(opts.remap),
                        start_ns=None if opts.start is None else int(opts.start * 1e9),
                        end_ns=None if opts.end is None else int(opts.end * 1e9),
                        speed=0.0 if opts.fast else opts.speed, loop=opts.loop)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.set())
    node = rclpy.create_node("player", namespace=NAMESPACE)  # /fps/player
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        player = Player(node, plan, clock=opts.clock, clock_hz=opts.clock_hz, ack_timeout=opts.ack_timeout)
        if opts.wait_subscribers > 0:
            player.wait_for_subscribers(executor, opts.wait_subscribers)
        t0 = time.monotonic()
        player.run(executor, stop)
        unconfirmed = {} if stop.is_set() else player.finish()  # the last window of every reliable topic, before the publishers go
        wall = time.monotonic() - t0
        print(f"player: published {player.published} messages in {wall:.2f} s "
              f"({player.ack_waits} acknowledgement waits, {player.ack_wait_s:.2f} s)", file=sys.stderr, flush=True)
        if unconfirmed:
            print(f"player: NOT acknowledged within {player.ack_timeout:g} s by every reliable subscriber "
                  f"(may be lost): {sum(unconfirmed.values())} messages: " +
                  ", ".join(f"{t} {n}" for t, n in sorted(unconfirmed.items())), file=sys.stderr, flush=True)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 1 if unconfirmed else 0


if __name__ == "__main__":
    sys.exit(main())
