"""QoS profiles <-> the plain dicts stored in logs (rclpy imported on use only)."""


def qos_to_dict(qos):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    return {"history": "keep_all" if qos.history == HistoryPolicy.KEEP_ALL else "keep_last",
            "depth": int(qos.depth),
            "reliability": "best_effort" if qos.reliability == ReliabilityPolicy.BEST_EFFORT else "reliable",
            "durability": "transient_local" if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile"}


def dict_to_qos(d):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if d["history"] == "keep_all" else HistoryPolicy.KEEP_LAST,
        depth=max(int(d["depth"]), 1),
        reliability=ReliabilityPolicy.BEST_EFFORT if d["reliability"] == "best_effort" else ReliabilityPolicy.RELIABLE,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if d["durability"] == "transient_local"
                    else DurabilityPolicy.VOLATILE))


def topic_qos(topic, recorded_text=""):
    """QoS for ``topic``: the fps_msgs_py contract's profile when it is a suite topic, else the
    recorded offered profile, else reliable/volatile depth 10."""
    from fps_msgs_py.topics import TOPICS

    from .writer import parse_qos_yaml

    if topic in TOPICS:
        return TOPICS[topic].qos
    d = parse_qos_yaml(recorded_text)
    return dict_to_qos(d or {"history": "keep_last", "depth": 10, "reliability": "reliable", "durability": "volatile"})
