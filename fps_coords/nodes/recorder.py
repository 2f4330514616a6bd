"""Recorder node: every suite topic (or a chosen set, or every discovered topic) to one MCAP log.

``fps-record [-o night.mcap] [--topics /fps/boresight ...] [--discover] [--metadata observer=me ...]
[--ros-args -p output:=night.mcap ...]`` (also ``python -m fps_coords.nodes.recorder``; ``--help``)

Parameters (config/nodes/recorder.yaml): ``output`` (default ``fps-<UTC>.mcap``); ``topics``
(``['all']``: every topic of fps_msgs_py.topics); ``discover`` (also record every other topic
seen in the graph, re-scanned every ``discover_period`` s); ``chunk_size`` (bytes) and
``chunk_seconds`` (a chunk is closed at least this often, bounding what a hard kill loses);
``compression``; ``site``, ``plan``, ``metrology`` (default ``config/<site>``) and ``metadata``
(``key=value`` strings) for the ``recording`` metadata record.

Subscriptions are ``raw=True`` (CDR bytes, no deserialisation) with the topic's QoS from the
contract (latched topics transient local, so the latched message is recorded). SIGINT/SIGTERM:
the file is finished (summary, index) and the per-topic counts are printed.
"""

import os
import sys
import time

from rclpy.qos import HistoryPolicy, QoSProfile

from ..log.msgdef import message_class
from ..log.qos import qos_to_dict, topic_qos

from ..log.recorder import RecordSession, parse_pairs, recording_metadata
from ._ros import FPSNode, positive, run

#: Subscription queue depth of the recorder for every topic (messages held between executor turns).
RECORD_QUEUE_DEPTH = 1000


def _default_output():
    return time.strftime("fps-%Y%m%dT%H%M%SZ.mcap", time.gmtime())


class RecorderNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        from fps_msgs_py.topics import TOPICS

        output = self.declare("output", "", lambda v: isinstance(v, str), "MCAP file to write ('' = fps-<UTC>.mcap)")
        topics = self.declare("topics", ["all"], lambda v: all(isinstance(t, str) for t in v),
                              "topics to record; ['all'] = every suite topic")
        self.declare("discover", False, lambda v: isinstance(v, bool), "also record every discovered topic")
        self.declare("discover_period", 2.0, positive, "graph re-scan period, s")
        chunk_size = self.declare("chunk_size", 262144, lambda v: isinstance(v, int) and v >= 1024,
                                  "chunk size before compression, bytes")
        chunk_seconds = self.declare("chunk_seconds", 1.0, positive, "close a chunk at least this often, s")
        compression = self.declare("compression", "zstd", lambda v: v in ("zstd", "lz4", "none"), "chunk compression")
        site = self.declare("site", "APO", lambda v: isinstance(v, str), "site for the metadata")
        plan = self.declare("plan", "", lambda v: isinstance(v, str), "night plan / design file for the metadata")
        metrology = self.declare("metrology", "", lambda v: isinstance(v, str), "metrology folder ('' = config/<site>)")
        extra = self.declare("metadata", [""], lambda v: all(isinstance(t, str) for t in v), "key=value pairs")
        if not metrology:
            from ..config import config_dir

            metrology = os.path.join(str(config_dir()), site.lower())
        meta = recording_metadata(site, plan, metrology, parse_pairs([m for m in extra if m]))
        self.session = RecordSession(output or _default_output(), meta, chunk_size=chunk_size,
                                     compression=compression)
        self.get_logger().info(f"recording to {self.session.path}")
        self._subs = {}
        self._added, self._durability = set(), {}
        self._suite = TOPICS
        names = list(TOPICS) if list(topics) in (["all"], [""], []) else [t for t in topics if t]
        for name in names:
            if name in TOPICS:
                self._subscribe(name, TOPICS[name].msg_type)
        self._wanted = set(names)
        self.create_timer(chunk_seconds, self.session.writer.flush)
        self.create_timer(self.param("discover_period"), self.rescan)
        self.rescan()

    def _stream_durability(self, name):
        """Durability to ask on a suite topic: its publishers' offered one (transient local for the
        suite's STREAM publishers, so a late DDS match still records the first cycles from the
        writers' history), but volatile as soon as one publisher offers only volatile (a tool, a
        replay): a transient-local reader would not match it (as rosbag2 adapts to the offer)."""
        from rclpy.qos import DurabilityPolicy

        offered = self._suite[name].publisher_qos.durability
        if offered != DurabilityPolicy.TRANSIENT_LOCAL:
            return offered
        infos = self.get_publishers_info_by_topic(name)
        if any(i.qos_profile.durability != DurabilityPolicy.TRANSIENT_LOCAL for i in infos):
            return DurabilityPolicy.VOLATILE
        return offered

    def _subscribe(self, name, cls, qos=None):
        from ..log.msgdef import ros_type_name

        qos = topic_qos(name) if qos is None else qos
        if name not in self._added:
            self._added.add(name)
            self.session.add_topic(name, ros_type_name(cls), qos_to_dict(qos))

        def callback(data, info, name=name):
            self.session.on_message(name, data, time.time_ns(), info.get("publication_sequence_number"))

        # Same reliability / durability as the topic's contract, but a deep queue: a latched topic's
        # depth 1 would let a burst (two scale fits between two executor turns) overwrite a
        # message before it is written.
        durability = self._stream_durability(name) if name in self._suite else qos.durability
        self._durability[name] = durability
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(int(qos.depth), RECORD_QUEUE_DEPTH),
                          reliability=qos.reliability, durability=durability)
        self._subs[name] = self.create_subscription(cls, name, callback, deep, raw=True)

    def _discovered_qos(self, name):
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        infos = self.get_publishers_info_by_topic(name)
        latched = bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        best = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
        return QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT if best else ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

    def rescan(self):
        """Subscribe to newly wanted / discovered topics; refresh the one-publisher flags of drop detection."""
        graph = dict(self.get_topic_names_and_types())
        for name, types in graph.items():
            if name in self._subs or not types:
                continue
            if name in self._wanted or self.param("discover"):
                try:
                    self._subscribe(name, message_class(types[0]),
                                    None if name in self._suite else self._discovered_qos(name))
                except Exception as exc:  # noqa: BLE001 - an unknown type must not stop the recording
                    self.problem(f"cannot_record:{name}", f"cannot record {name} ({types[0]}): {exc}")
        from rclpy.qos import DurabilityPolicy

        for name in list(self._subs):
            if (name in self._suite and self._durability.get(name) == DurabilityPolicy.TRANSIENT_LOCAL
                    and self._stream_durability(name) == DurabilityPolicy.VOLATILE):
                self.get_logger().info(f"{name}: a publisher offers only volatile; recording it volatile")
                self.destroy_subscription(self._subs.pop(name))
                self._subscribe(name, self._suite[name].msg_type)
        for name in self._subs:
            self.session.set_single_publisher(name, self.count_publishers(name) == 1)

    def destroy_node(self):
        if not self.session.writer.closed:
            self.session.finish()
            for line in self.session.report():
                print(f"recorder: {line}", file=sys.stderr, flush=True)
        super().destroy_node()


def build_parser():
    import argparse

    p = argparse.ArgumentParser(
        prog="fps-record", description=__doc__.splitlines()[0],
        epilog="Records until Ctrl-C (SIGINT) or SIGTERM, then finishes the file and prints the per-topic "
               "counts. An option given here wins over the same parameter given with --ros-args.")
    p.add_argument("-o", "--output", default=None, metavar="FILE", help="MCAP file to write (default fps-<UTC>.mcap)")
    p.add_argument("--topics", nargs="+", default=None, metavar="TOPIC", help="topics to record (default: every "
                   "suite topic)")
    p.add_argument("--discover", action="store_true", default=None, help="also record every other topic seen")
    p.add_argument("--metadata", nargs="+", default=None, metavar="KEY=VALUE", help="extra recording metadata")
    p.add_argument("--network", action="store_true", help="discovery on the LAN (SUBNET) unless "
                   "ROS_AUTOMATIC_DISCOVERY_RANGE is set; default LOCALHOST")  # acted on by _ros.run
    return p


def parameter_overrides(opts):
    """rclpy Parameters of the command-line options that were given."""
    from rclpy.parameter import Parameter

    out = []
    if opts.output is not None:
        out.append(Parameter("output", Parameter.Type.STRING, opts.output))
    if opts.topics is not None:
        out.append(Parameter("topics", Parameter.Type.STRING_ARRAY, list(opts.topics)))
    if opts.discover:
        out.append(Parameter("discover", Parameter.Type.BOOL, True))
    if opts.metadata is not None:
        out.append(Parameter("metadata", Parameter.Type.STRING_ARRAY, list(opts.metadata)))
    return out


def main(args=None):
    import functools

    from rclpy.utilities import remove_ros_args

    args = sys.argv if args is None else list(args)
    opts = build_parser().parse_args(remove_ros_args(args)[1:])  # --help / a bad option: exits here, nothing recorded
    if opts.metadata is not None:
        bad = [m for m in opts.metadata if "=" not in m]
        if bad:
            build_parser().error(f"--metadata {bad}: expected key=value")
    run(functools.partial(RecorderNode, parameter_overrides=parameter_overrides(opts)), args)


if __name__ == "__main__":
    main()
