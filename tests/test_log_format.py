"""MCAP log format: rosbag2 layout, independent decoders (mcap_ros2, Foxglove under Node.js),
damaged files, inspect / export, playback plans. No ROS graph: messages are serialised in-process."""

import array
import csv
import io
import json
import math
import os
import shutil
import subprocess

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, KeyValue  # noqa: E402
from geometry_msgs.msg import Point  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import ColorRGBA  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from conftest import require_tool  # noqa: E402
from fps_coords.errors import FPSError  # noqa: E402
from fps_coords.log import LogError  # noqa: E402
from fps_coords.log.inspect import export_csv, summary  # noqa: E402
from fps_coords.log.msgdef import ros_type_name  # noqa: E402
from fps_coords.log.player import PlaybackPlan, parse_remaps  # noqa: E402
from fps_coords.log.reader import LogReader  # noqa: E402
from fps_coords.log.recorder import parse_pairs, recording_metadata  # noqa: E402
from fps_coords.log.writer import LogWriter, parse_qos_yaml  # noqa: E402
from fps_msgs_py.diagnostics import Level, diagnostic_array, diagnostic_status  # noqa: E402
from fps_msgs_py.joints import angles_to_joint_state  # noqa: E402
from fps_msgs_py.stamps import ns_to_stamp  # noqa: E402
from fps_msgs_py.topics import (BORESIGHT, CLOCK_TOPIC, DIAGNOSTICS, MARKERS, ROBOT_COMMANDS, TOPICS,  # noqa: E402
                                WOK_TARGETS)

JS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "js")
T0 = 1_797_000_000_000_000_000


def sample_messages(seed=1, n=3):
    """[(topic, msg)]: every message type of the suite, including empty ones; seeded."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = T0 + i * 200_000_000
        row = dict(field_id=[7], ra=[35.0], dec=[20.0], position_angle=[12.0], alt=[60 + rng.random()],
                   az=[100 * rng.random()], parallactic_angle=[rng.random()], hour_angle=[-rng.random()], flags=[0],
                   design_id=[70])
        out.append((BORESIGHT.name, BORESIGHT.to_msg(row, t)))
        ids = np.arange(1, 501, dtype=np.int32)
        out.append((ROBOT_COMMANDS.name, angles_to_joint_state(ids, rng.uniform(0, 360, 500), rng.uniform(0, 180, 500), t)))
        empty = {c.name: np.zeros(0, c.dtype) for c in WOK_TARGETS.schema.columns}
        out.append((WOK_TARGETS.name, WOK_TARGETS.to_msg(empty, t)))  # a PointCloud2 with 0 rows
        out.append((DIAGNOSTICS.name, DiagnosticArray()))  # empty DiagnosticArray
        out.append((DIAGNOSTICS.name, diagnostic_array([diagnostic_status(Level.WARN, "robot: x", "m",
                                                                          {"n": i})], t)))
        m = Marker(type=Marker.LINE_STRIP, id=i, ns="wok", points=[Point(x=1.0, y=2.0 * i, z=0.5)],
                   colors=[ColorRGBA(r=0.1, g=0.2, b=0.3, a=1.0)])
        m.header.frame_id = "wok"
        m.lifetime.sec = 2
        out.append((MARKERS.name, MarkerArray(markers=[m])))
        out.append((CLOCK_TOPIC.name, Clock(clock=ns_to_stamp(t))))
    return out


def write_log(path, msgs, chunk_size=16 * 1024, extra_topics=("/fps/guider/scale",), metadata=None):
    from fps_coords.log.qos import qos_to_dict

    w = LogWriter(path, metadata or {"recording": recording_metadata("APO", "plan.yaml", "config/apo")},
                  chunk_size=chunk_size)
    for topic in [t for t, _ in msgs] + list(extra_topics):
        w.add_topic(topic, ros_type_name(TOPICS[topic].msg_type), qos_to_dict(TOPICS[topic].qos))
    for k, (topic, msg) in enumerate(msgs):
        w.write(topic, serialize_message(msg), log_time_ns=T0 + k * 10_000_000)
    w.close()
    return path


def plain(v):
    """Nested builtins of a rclpy message, an mcap_ros2 SimpleNamespace or JSON (floats as-is,
    non-finite as their JS names, byte arrays as int lists)."""
    if hasattr(v, "get_fields_and_field_types"):  # rclpy: a 'byte' field is a 1-byte bytes object
        return {k: (getattr(v, k)[0] if t == "octet" else plain(getattr(v, k)))
                for k, t in v.get_fields_and_field_types().items()}
    if hasattr(type(v), "__slots__") and hasattr(v, "_type"):  # mcap_ros2 dynamic classes
        return {k: plain(getattr(v, k)) for k in type(v).__slots__}
    if hasattr(v, "__dict__") and not isinstance(v, type):
        return {k: plain(x) for k, x in vars(v).items()}
    if isinstance(v, dict):
        return {k: plain(x) for k, x in v.items()}
    if isinstance(v, (bytes, bytearray, array.array, np.ndarray, list, tuple)):
        return [plain(x) for x in (v.tolist() if hasattr(v, "tolist") else list(v))]
    if isinstance(v, float) and not math.isfinite(v):
        return "NaN" if math.isnan(v) else ("Infinity" if v > 0 else "-Infinity")
    if isinstance(v, np.generic):
        return plain(v.item())
    return v


def open_bytes(path):
    with open(path, "rb") as fh:
        return fh.read()


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    msgs = sample_messages()
    return write_log(str(tmp_path_factory.mktemp("log") / "night.mcap"), msgs), msgs


def test_rosbag2_layout(log):
    from mcap.reader import make_reader

    path, msgs = log
    with open(path, "rb") as fh:
        r = make_reader(fh)
        header = r.get_header()
        summ = r.get_summary()
    assert header.profile == "ros2"
    assert {s.encoding for s in summ.schemas.values()} == {"ros2msg"}
    assert {c.message_encoding for c in summ.channels.values()} == {"cdr"}
    names = {s.name for s in summ.schemas.values()}
    assert names == {"sensor_msgs/msg/PointCloud2", "sensor_msgs/msg/JointState", "diagnostic_msgs/msg/DiagnosticArray",
                     "visualization_msgs/msg/MarkerArray", "rosgraph_msgs/msg/Clock"}
    pc2 = next(s for s in summ.schemas.values() if s.name == "sensor_msgs/msg/PointCloud2").data.decode()
    assert "\nMSG: std_msgs/Header\n" in pc2 and "\nMSG: sensor_msgs/PointField\n" in pc2 and "MSG: std_msgs/msg/" not in pc2
    qos = {c.topic: parse_qos_yaml(c.metadata["offered_qos_profiles"]) for c in summ.channels.values()}
    assert qos[BORESIGHT.name]["durability"] == "transient_local" and qos[CLOCK_TOPIC.name]["reliability"] == "best_effort"
    assert summ.statistics.chunk_count >= 2  # chunk_size bounds chunks


def test_reader_round_trip_and_metadata(log):
    path, msgs = log
    r = LogReader(path)
    got = list(r.messages())
    assert [m.topic for m in got] == [t for t, _ in msgs]
    for m, (topic, msg) in zip(got, msgs):
        assert m.message == deserialize_message(serialize_message(msg), type(msg))
        stamp = getattr(msg, "header", None)
        want = (stamp.stamp.sec * 10**9 + stamp.stamp.nanosec) if stamp is not None else None
        if isinstance(msg, Clock):
            want = msg.clock.sec * 10**9 + msg.clock.nanosec
        assert m.publish_time_ns == (want if want else m.log_time_ns)
    counts = {t.name: t.count for t in r.topics()}
    assert counts["/fps/guider/scale"] == 0 and counts[DIAGNOSTICS.name] == 6 and counts[ROBOT_COMMANDS.name] == 3
    meta = r.metadata["recording"]
    assert meta["site"] == "APO" and meta["plan"] == "plan.yaml" and meta["software_version"]
    # filters
    assert [m.topic for m in r.messages([ROBOT_COMMANDS.name])] == [ROBOT_COMMANDS.name] * 3
    sub = list(r.messages(start_ns=T0 + 50_000_000, end_ns=T0 + 100_000_000, raw=True))
    assert [m.log_time_ns for m in sub] == [T0 + k * 10_000_000 for k in range(5, 11)]
    assert isinstance(sub[0].message, bytes)


def test_mcap_ros2_decoder_equals(log):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path, msgs = log
    with open(path, "rb") as fh:
        decoded = [(c.topic, d) for _, c, _, d in make_reader(fh, decoder_factories=[DecoderFactory()])
                   .iter_decoded_messages(log_time_order=False)]
    assert len(decoded) == len(msgs)
    for (topic, d), (t, msg) in zip(decoded, msgs):
        assert topic == t
        assert plain(d) == plain(deserialize_message(serialize_message(msg), type(msg))), topic


def _npm_ready():
    # Nothing is downloaded at test time: .ci/run installs the pinned packages (npm ci) beforehand.
    # A skip here names what is missing; under CI=true it is a failure (conftest.require_tool).
    require_tool(shutil.which("node") is not None, "Node.js (node)",
                 "apt-get install nodejs npm (as .ci/run does where apt is available)")
    require_tool(os.path.isdir(os.path.join(JS_DIR, "node_modules", "@mcap", "core")),
                 "the Foxglove npm packages (tests/js/node_modules)", "npm ci --prefix tests/js (as .ci/run does)")


def test_foxglove_decoder_equals(log):
    _npm_ready()
    path, msgs = log
    out = subprocess.run(["node", os.path.join(JS_DIR, "decode.mjs"), path], check=True, capture_output=True,
                         timeout=120, text=True).stdout
    decoded = json.loads(out)
    assert len(decoded) == len(msgs)
    for d, (topic, msg) in zip(decoded, msgs):
        assert d["topic"] == topic and d["schema"] == ros_type_name(type(msg))
        ref = plain(deserialize_message(serialize_message(msg), type(msg)))
        assert plain(d["message"]) == ref, topic


def test_truncated_file_clear_error_and_prefix(log, tmp_path):
    path, msgs = log
    data = open_bytes(path)
    r0 = LogReader(path)
    full = [m.topic for m in r0.messages()]
    second = r0._chunk_indexes[1]  # cut through the second chunk, as a hard kill would
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: second.chunk_start_offset + second.chunk_length // 2])
    with pytest.raises(LogError) as info:
        LogReader(str(cut))
    assert isinstance(info.value, FPSError) and str(cut) in str(info.value) and info.value.offset is not None
    assert f"offset {info.value.offset}" in str(info.value)
    r = LogReader(str(cut), recover=True)
    got = [m.topic for m in r.messages()]
    assert 0 < len(got) < len(full) and got == full[: len(got)]
    assert r.damage is not None and r.damage.offset == info.value.offset == second.chunk_start_offset


def test_corrupted_chunk_clear_error_and_rest_readable(log, tmp_path):
    path, msgs = log
    r0 = LogReader(path)
    chunks = r0._chunk_indexes
    assert len(chunks) >= 2
    data = bytearray(open_bytes(path))
    bad = chunks[1]
    data[bad.chunk_start_offset + bad.chunk_length - 10] ^= 0xFF  # inside the compressed data
    p = tmp_path / "bad.mcap"
    p.write_bytes(bytes(data))
    r = LogReader(str(p))
    seen = []
    with pytest.raises(LogError) as info:
        for m in r.messages():
            seen.append(m.topic)
    assert info.value.offset == bad.chunk_start_offset and str(p) in str(info.value)
    full = [m.topic for m in r0.messages()]
    assert seen == full[: len(seen)] and len(seen) > 0
    rr = LogReader(str(p), recover=True)
    rest = list(rr.messages())
    assert len(seen) < len(rest) < len(full) and rr.damage.offset == bad.chunk_start_offset


def test_not_mcap(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"hello world, not a log")
    with pytest.raises(LogError, match="offset 0"):
        LogReader(str(p))
    with pytest.raises(LogError, match="cannot open"):
        LogReader(str(tmp_path / "missing.mcap"))


def test_inspect_and_export(log, tmp_path):
    path, msgs = log
    s = summary(path)
    assert s["messages"] == len(msgs) and s["metadata"]["recording"]["site"] == "APO"
    by = {t["name"]: t for t in s["topics"]}
    assert by["/fps/guider/scale"]["count"] == 0 and by[ROBOT_COMMANDS.name]["type"] == "sensor_msgs/msg/JointState"
    out = tmp_path / "cmds.csv"
    assert export_csv(path, ROBOT_COMMANDS.name, str(out)) == 3
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    cmd = next(m for t, m in msgs if t == ROBOT_COMMANDS.name)
    assert len(rows[0]) == 2 + 1000 and int(rows[0]["stamp_ns"]) == T0
    assert float(rows[0]["alpha_1"]) == pytest.approx(math.degrees(cmd.position[0]), abs=1e-12)
    assert float(rows[0]["beta_500"]) == pytest.approx(math.degrees(cmd.position[999]), abs=1e-12)
    buf = io.StringIO()
    assert export_csv(path, BORESIGHT.name, buf) == 3  # one row per record
    assert "parallactic_angle" in buf.getvalue().splitlines()[0]
    assert export_csv(path, WOK_TARGETS.name, io.StringIO()) == 0  # 0-row clouds
    buf = io.StringIO()
    assert export_csv(path, DIAGNOSTICS.name, buf) == 3  # one row per status; empty arrays give none
    assert "status.name" in buf.getvalue().splitlines()[0]
    assert export_csv(path, "/fps/guider/scale", io.StringIO()) == 0


def test_playback_plan(log):
    path, msgs = log
    plan = PlaybackPlan(path, topics=[ROBOT_COMMANDS.name, BORESIGHT.name], remap=parse_remaps(["/fps/boresight:=/b"]),
                        speed=2.0)
    items = list(plan.items())
    assert [t for _, t, _, _ in items] == [("/b" if t == BORESIGHT.name else t) for t, _ in msgs
                                           if t in (ROBOT_COMMANDS.name, BORESIGHT.name)]
    assert items[0][0] == 0.0 and items[1][0] == pytest.approx(0.005)  # 10 ms of log time at 2x
    assert {o[0] for o in plan.outputs()} == {"/b", ROBOT_COMMANDS.name}
    fast = list(PlaybackPlan(path, speed=0).items())
    assert len(fast) == len(msgs) and all(d == 0 for d, *_ in fast)
    window = list(PlaybackPlan(path, start_ns=50_000_000, end_ns=60_000_000).items())
    assert [lt for *_, lt in window] == [T0 + 50_000_000, T0 + 60_000_000]
    looped = PlaybackPlan(path, topics=[ROBOT_COMMANDS.name], loop=True).items()
    first6 = [next(looped) for _ in range(6)]
    assert [d for d, *_ in first6][3] > first6[2][0]
    with pytest.raises(LogError, match="not in the log"):
        PlaybackPlan(path, topics=["/nope"])
    with pytest.raises(LogError):
        parse_remaps(["/a=/b"])


def test_metadata_pairs():
    assert parse_pairs(["observer=me", "note=a=b"]) == {"observer": "me", "note": "a=b"}
    with pytest.raises(ValueError, match="key=value"):
        parse_pairs(["nope"])
    m = recording_metadata("LCO", "p", "m", {"x": 1}, start_ns=0)
    assert m["start_time"].startswith("1970-01-01T00:00:00") and m["x"] == "1" and m["site"] == "LCO"
