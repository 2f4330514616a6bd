"""The topic contract (fps_msgs_py.topics) and the record schemas (fps_msgs_py.schema)."""

import enum
import re

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

from fps_msgs_py import MessageError, flags  # noqa: E402
from fps_msgs_py import topics as T  # noqa: E402
from fps_msgs_py.stamps import stamp_to_ns  # noqa: E402
from msgs_helpers import assert_records_equal, random_records  # noqa: E402

RECORD_TOPICS = sorted(T.RECORD_TOPICS.values(), key=lambda t: t.name)
STAMP_NS = 1_797_000_000_123_456_789  # 2026-12-13, an arbitrary ns-precise time

# The contract as the design brief states it: topic -> (columns, QoS, frame). A change here is a
# change of the wire contract and must be made on purpose.
EXPECTED = {
    "/fps/design/field": ("field_id design_id site_code ra dec position_angle jd_start", "LATCHED", "icrs"),
    "/fps/design/targets": (
        "catalog_id ra dec pmra pmdec parallax epoch fiber_type positioner_id priority magnitude design_id",
        "LATCHED",
        "icrs",
    ),
    "/fps/design/guide_stars": ("catalog_id ra dec pmra pmdec parallax epoch magnitude gfa_id design_id", "LATCHED", "icrs"),
    "/fps/boresight": (
        "field_id ra dec position_angle alt az parallactic_angle hour_angle flags design_id",
        "LATCHED",
        "observed",
    ),
    "/fps/field/wok_targets": (
        "field_id catalog_id positioner_id fiber_type priority x_wok y_wok z_wok flags design_id scale scale_stamp_ns",
        "STREAM", "wok"),
    "/fps/robot/status": ("field_id positioner_id alpha beta catalog_id fiber_type flags design_id", "STREAM", "wok"),
    "/fps/guider/expected": ("gfa_id catalog_id x_pix y_pix magnitude design_id", "STREAM", "gfa"),
    "/fps/guider/centroids": ("gfa_id catalog_id x_pix y_pix flux design_id", "STREAM", "gfa"),
    "/fps/guider/scale": (
        "field_id scale rotation offset_x offset_y rms n_stars accepted applied_scale design_id exposure_ns",
        "LATCHED_HISTORY",
        "wok",
    ),
    "/fps/sim/truth": ("scale rotation offset_x offset_y temperature", "STREAM", "wok"),
    "/fps/robot/moves": ("field_id positioner_id status unfold target_alpha target_beta duration min_clearance "
                         "plan_time design_id config_stamp_ns", "LATCHED", "wok"),
    "/fps/sim/fibres": ("positioner_id alpha beta x_wok y_wok moving move_stamp_ns", "STREAM", "wok"),
    "/fps/fvc/centroids": ("x_pix y_pix flux field_id design_id config_stamp_ns move_stamp_ns iteration",
        "STREAM", "fvc"),
    "/fps/fvc/measured": ("positioner_id expected_x expected_y measured_x measured_y offset_um expected_alpha expected_beta measured_alpha measured_beta commanded_alpha commanded_beta new_alpha new_beta flags assigned correct turbulence_x_um turbulence_y_um field_id design_id config_stamp_ns move_stamp_ns iteration",
        "STREAM", "wok"),
    "/fps/fvc/fit": ("action scale rotation reflected translation_x translation_y zb_0 zb_1 zb_2 zb_3 zb_4 zb_5 zb_6 zb_9 zb_20 zb_27 zb_28 zb_29 zb_30 fiducial_rms_um n_fiducials n_centroids n_matched n_dark n_ambiguous n_spurious n_assigned rms_um p90_um max_um n_corrected turbulence_rms_um compute_s field_id design_id config_stamp_ns move_stamp_ns iteration",
        "STREAM", "fvc"),
    "/fps/sim/fvc": ("kind source_id x_wok y_wok centroid turbulence_x_um turbulence_y_um shift_x shift_y field_id design_id config_stamp_ns move_stamp_ns iteration",
        "STREAM", "wok"),
}
KNOWN_UNITS = {"deg", "mm", "um", "mm/pix", "pix", "mas", "mas/yr", "yr", "d", "s", "mag", "adu", "1", "C", ""}


def sample(topic, n, seed=0):
    """Seeded rows for ``topic`` with plausible values (ids, codes, flags in range)."""
    rows = random_records(topic.schema.dtype, n, seed)
    rng = np.random.default_rng(seed + 1)
    for name in rows.dtype.names:
        if rows.dtype[name].kind == "f":
            rows[name] = rng.uniform(-90, 360, n)
    if "ra" in rows.dtype.names:
        rows["ra"] = rng.uniform(0, 360, n)
        rows["dec"] = rng.uniform(-90, 90, n)
    return rows


class TestContract:
    def test_topics_are_the_expected_ones(self):
        assert set(T.RECORD_TOPICS) == set(EXPECTED)
        assert set(T.TOPICS) == set(EXPECTED) | {"/fps/robot/commands", "/diagnostics", "/clock", "/fps/markers",
                                                 "/fps/robot/trajectory", "/fps/robot/joint_states"}

    @pytest.mark.parametrize("name", sorted(EXPECTED))
    def test_record_topic_columns_qos_and_frame(self, name):
        columns, qos, frame = EXPECTED[name]
        topic = T.TOPICS[name]
        assert topic.msg_type is PointCloud2
        assert topic.schema.names == tuple(columns.split())
        assert topic.qos is getattr(T, qos)
        assert topic.frame_id == frame

    def test_non_record_topics(self):
        from diagnostic_msgs.msg import DiagnosticArray
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from visualization_msgs.msg import MarkerArray

        assert T.TOPICS["/fps/robot/commands"].msg_type is JointState
        assert T.TOPICS["/fps/robot/commands"].qos is T.STREAM
        assert T.TOPICS["/diagnostics"].msg_type is DiagnosticArray
        assert T.TOPICS["/clock"].msg_type is Clock and T.TOPICS["/clock"].qos is T.CLOCK
        assert T.TOPICS["/fps/markers"].msg_type is MarkerArray

    @pytest.mark.parametrize("topic", T.TOPICS.values(), ids=lambda t: t.name)
    def test_names_and_docs(self, topic):
        assert re.fullmatch(r"(/[a-z][a-z0-9_]*)+", topic.name), topic.name
        assert topic.doc.strip()
        if isinstance(topic, T.RecordTopic):
            assert topic.schema.doc.strip()
            for c in topic.schema.columns:
                assert re.fullmatch(r"[a-z][a-z0-9_]*", c.name), c.name
                assert c.unit in KNOWN_UNITS, (c.name, c.unit)
                assert c.doc.strip(), c.name

    def test_units_of_the_brief(self):
        units = {name: T.TOPICS[name].schema.units for name in EXPECTED}
        assert units["/fps/design/targets"]["pmra"] == "mas/yr"
        assert units["/fps/design/targets"]["parallax"] == "mas"
        assert units["/fps/design/targets"]["epoch"] == "yr"
        assert all(units["/fps/boresight"][c] == "deg" for c in ("ra", "dec", "alt", "az", "hour_angle"))
        assert units["/fps/field/wok_targets"]["x_wok"] == "mm"
        assert units["/fps/robot/status"]["alpha"] == "deg"
        assert units["/fps/guider/centroids"]["x_pix"] == "pix"
        assert units["/fps/guider/scale"]["rms"] == "mm"
        assert units["/fps/guider/scale"]["offset_x"] == "mm"

    def test_catalog_ids_are_int64_everywhere(self):
        for topic in RECORD_TOPICS:
            if "catalog_id" in topic.schema.names:
                assert topic.schema.column("catalog_id").dtype == np.int64, topic.name

    def test_qos_profiles(self):
        assert T.LATCHED.reliability == ReliabilityPolicy.RELIABLE
        assert T.LATCHED.durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert (T.LATCHED.history, T.LATCHED.depth) == (HistoryPolicy.KEEP_LAST, 1)
        assert T.STREAM.reliability == ReliabilityPolicy.RELIABLE
        assert T.STREAM.durability == DurabilityPolicy.VOLATILE
        assert (T.STREAM.history, T.STREAM.depth) == (HistoryPolicy.KEEP_LAST, 10)
        assert T.CLOCK.reliability == ReliabilityPolicy.BEST_EFFORT

    def test_single_row_topics(self):
        single = {t.name for t in RECORD_TOPICS if t.schema.single_row}
        assert single == {"/fps/design/field", "/fps/boresight", "/fps/guider/scale", "/fps/sim/truth",
                          "/fps/fvc/fit"}

    def test_gfa_frames(self):
        assert [T.gfa_frame(i) for i in T.GFA_IDS] == ["gfa1", "gfa2", "gfa3", "gfa4", "gfa5", "gfa6"]
        for bad in (0, 7, -1, "1"):
            with pytest.raises(MessageError, match="gfa_id"):
                T.gfa_frame(bad)

    @pytest.mark.parametrize(
        "flag_type", [flags.BoresightFlags, flags.WokTargetFlags, flags.RobotFlags], ids=lambda f: f.__name__
    )
    def test_flag_bits_are_distinct_single_bits_in_uint32(self, flag_type):
        values = [int(m) for m in flag_type]
        assert len(values) == len(set(values)) >= 3
        assert all(v > 0 and v & (v - 1) == 0 and v < 2**32 for v in values)
        assert issubclass(flag_type, enum.IntFlag)

    def test_flags_named_in_the_brief(self):
        assert {"BELOW_ALT_LIMIT", "BELOW_HORIZON"} <= set(flags.BoresightFlags.__members__)
        assert {"OUTSIDE_FIELD_MODEL", "BELOW_HORIZON"} <= set(flags.WokTargetFlags.__members__)
        assert {"UNASSIGNED_PARKED", "UNREACHABLE", "COLLISION_FALLBACK"} <= set(flags.RobotFlags.__members__)
        assert (flags.Site.APO, flags.Site.LCO) == (0, 1)
        assert (flags.FiberType.BOSS, flags.FiberType.APOGEE, flags.FiberType.METROLOGY) == (0, 1, 2)


class TestRecordTopicRoundTrip:
    @pytest.mark.parametrize("topic", RECORD_TOPICS, ids=lambda t: t.name)
    def test_round_trip_with_header(self, topic):
        n = 1 if topic.schema.single_row else 37
        rows = sample(topic, n)
        msg = topic.to_msg(rows, STAMP_NS)
        assert msg.header.frame_id == topic.frame_id
        assert stamp_to_ns(msg.header.stamp) == STAMP_NS
        assert_records_equal(topic.from_msg(msg), rows)

    @pytest.mark.parametrize("topic", RECORD_TOPICS, ids=lambda t: t.name)
    def test_rclpy_serialization_round_trip(self, topic):
        n = 1 if topic.schema.single_row else 500
        rows = sample(topic, n, seed=5)
        msg = topic.to_msg(rows, STAMP_NS)
        again = deserialize_message(serialize_message(msg), PointCloud2)
        assert again == msg
        assert_records_equal(topic.from_msg(again), rows)

    @pytest.mark.parametrize("topic", [t for t in RECORD_TOPICS if not t.schema.single_row], ids=lambda t: t.name)
    def test_empty_set(self, topic):
        msg = topic.to_msg(topic.schema.empty(0), STAMP_NS)
        assert msg.width == 0 and len(msg.data) == 0 and len(msg.fields) > 0
        assert_records_equal(topic.from_msg(msg), topic.schema.empty(0))

    def test_100k_targets(self):
        rows = sample(T.DESIGN_TARGETS, 100_000, seed=7)
        rows["catalog_id"][:3] = [2**63 - 1, -1, 27021598150411843]
        msg = T.DESIGN_TARGETS.to_msg(rows, STAMP_NS)
        assert msg.width == 100_000 and len(msg.data) == 100_000 * msg.point_step
        back = T.DESIGN_TARGETS.from_msg(msg)
        assert_records_equal(back, rows)
        assert back["catalog_id"][:3].tolist() == [2**63 - 1, -1, 27021598150411843]

    def test_500_robots(self):
        rows = sample(T.ROBOT_STATUS, 500, seed=8)
        rows["positioner_id"] = np.arange(1, 501)
        again = deserialize_message(serialize_message(T.ROBOT_STATUS.to_msg(rows, STAMP_NS)), PointCloud2)
        assert_records_equal(T.ROBOT_STATUS.from_msg(again), rows)

    def test_single_row_topics_refuse_other_row_counts(self):
        two = sample(T.BORESIGHT, 2)
        with pytest.raises(MessageError, match="exactly one row"):
            T.BORESIGHT.to_msg(two, STAMP_NS)
        cloud = T.WOK_TARGETS.schema.to_msg(T.WOK_TARGETS.schema.empty(0), STAMP_NS, "observed")
        with pytest.raises(MessageError, match="^/fps/boresight: .*exactly one row per message, got 0"):
            T.BORESIGHT.from_msg(cloud)

    def test_wrong_frame_is_refused(self):
        msg = T.GUIDER_SCALE.schema.to_msg(sample(T.GUIDER_SCALE, 1), STAMP_NS, "focal")
        with pytest.raises(MessageError, match="frame_id 'focal', expected 'wok'"):
            T.GUIDER_SCALE.from_msg(msg)

    def test_another_topics_message_is_refused_with_the_missing_column(self):
        msg = T.GUIDER_EXPECTED.to_msg(sample(T.GUIDER_EXPECTED, 3), STAMP_NS)
        with pytest.raises(MessageError, match="^/fps/guider/centroids: PointCloud2 is missing field 'flux'"):
            T.GUIDER_CENTROIDS.from_msg(msg)

    def test_a_newer_publisher_with_an_extra_column_is_read(self):
        rows = sample(T.GUIDER_CENTROIDS, 4)
        extended = np.empty(4, dtype=T.GUIDER_CENTROIDS.schema.dtype.descr + [("fwhm", "f4")])
        for name in rows.dtype.names:
            extended[name] = rows[name]
        extended["fwhm"] = 1.5
        from fps_msgs_py.pointcloud import records_to_point_cloud
        from fps_msgs_py.stamps import make_header

        msg = records_to_point_cloud(extended, make_header(STAMP_NS, "gfa"))
        assert_records_equal(T.GUIDER_CENTROIDS.from_msg(msg), rows)


class TestBuildingRecords:
    schema = T.TARGETS_SCHEMA

    def columns(self, n=3, **override):
        cols = dict(
            catalog_id=np.arange(n, dtype=np.int64) + 2**62,
            ra=np.linspace(0, 10, n),
            dec=-30.0,
            pmra=0.0,
            pmdec=0.0,
            parallax=0.0,
            epoch=2015.5,
            fiber_type=flags.FiberType.APOGEE,
            positioner_id=np.arange(n),
            priority=1,
            magnitude=np.linspace(10, 12, n),
            design_id=7,
        )
        cols.update(override)
        return cols

    def test_from_columns_broadcasts_and_casts(self):
        rows = self.schema.from_columns(**self.columns())
        assert rows.dtype == self.schema.dtype and len(rows) == 3
        assert rows["dec"].tolist() == [-30.0] * 3
        assert rows["fiber_type"].tolist() == [1, 1, 1]
        assert rows["magnitude"].dtype == np.float32
        assert rows["catalog_id"].tolist() == [2**62, 2**62 + 1, 2**62 + 2]

    def test_all_scalars_is_one_row(self):
        cols = {name: 1 for name in T.BORESIGHT_SCHEMA.names}
        assert len(T.BORESIGHT_SCHEMA.from_columns(**cols)) == 1

    def test_missing_and_unknown_columns(self):
        cols = self.columns()
        del cols["parallax"]
        cols["paralax"] = 0.0
        with pytest.raises(MessageError, match=r"missing \['parallax'\], unknown \['paralax'\]"):
            self.schema.from_columns(**cols)

    def test_lengths_that_do_not_broadcast(self):
        with pytest.raises(MessageError, match="broadcast"):
            self.schema.from_columns(**self.columns(ra=np.zeros(4)))

    def test_integer_overflow_names_the_column_and_value(self):
        with pytest.raises(MessageError, match=r"'positioner_id': value 2147483648 does not fit int32"):
            self.schema.from_columns(**self.columns(positioner_id=np.array([1, 2, 2**31])))
        with pytest.raises(MessageError, match=r"'fiber_type': value -1 does not fit uint8"):
            self.schema.from_columns(**self.columns(fiber_type=-1))

    def test_floats_are_not_truncated_into_integer_columns(self):
        with pytest.raises(MessageError, match=r"'catalog_id': cannot store float64"):
            self.schema.from_columns(**self.columns(catalog_id=np.array([1.0, 2.0, 3.0])))

    def test_strings_are_refused(self):
        with pytest.raises(MessageError, match="'ra'"):
            self.schema.from_columns(**self.columns(ra=np.array(["1", "2", "3"])))

    def test_coerce_reorders_and_casts_a_structured_array(self):
        rows = self.schema.from_columns(**self.columns())
        names = list(reversed(rows.dtype.names))
        other = np.empty(3, dtype=[(n, "f8" if rows.dtype[n].kind == "f" else "i8") for n in names])
        for n in names:
            other[n] = rows[n]
        assert_records_equal(self.schema.coerce(other), rows)
        assert self.schema.coerce(rows) is rows

    def test_coerce_refuses_extra_columns_and_plain_arrays(self):
        rows = self.schema.from_columns(**self.columns())
        extra = np.empty(3, dtype=rows.dtype.descr + [("x", "f8")])
        with pytest.raises(MessageError, match=r"unknown \['x'\]"):
            self.schema.coerce(extra)
        with pytest.raises(MessageError, match="structured"):
            self.schema.coerce(np.zeros(3))

    def test_to_msg_takes_a_mapping(self):
        msg = T.DESIGN_TARGETS.to_msg(self.columns(), STAMP_NS)
        assert T.DESIGN_TARGETS.from_msg(msg)["positioner_id"].tolist() == [0, 1, 2]
