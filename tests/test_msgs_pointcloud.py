"""Generic structured array <-> sensor_msgs/PointCloud2 converter (fps_msgs_py.pointcloud)."""

import array

import numpy as np
import pytest

pytest.importorskip("rclpy")

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import PointCloud2, PointField  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

from fps_msgs_py import MessageError  # noqa: E402
from fps_msgs_py.pointcloud import point_cloud_to_records, point_fields, records_to_point_cloud  # noqa: E402
from msgs_helpers import assert_records_equal, random_records  # noqa: E402

ALL_TYPES = np.dtype(
    [
        ("b", "?"),
        ("i1", "i1"),
        ("u1", "u1"),
        ("i2", "i2"),
        ("u2", "u2"),
        ("i4", "i4"),
        ("u4", "u4"),
        ("i8", "i8"),
        ("u8", "u8"),
        ("f4", "f4"),
        ("f8", "f8"),
        ("vec", "f8", (3,)),
        ("ids", "i8", (2,)),
    ]
)


def cloud(fields, point_step, data, width, height=1, row_step=None, is_bigendian=False):
    msg = PointCloud2(
        height=height,
        width=width,
        fields=[PointField(name=n, offset=o, datatype=d, count=c) for n, o, d, c in fields],
        is_bigendian=is_bigendian,
        point_step=point_step,
        row_step=point_step * width if row_step is None else row_step,
    )
    msg.data = array.array("B", data)
    return msg


class TestRoundTrip:
    @pytest.mark.parametrize("n", [0, 1, 500, 100_000])
    def test_every_type_round_trips(self, n):
        records = random_records(ALL_TYPES, n)
        msg = records_to_point_cloud(records)
        assert (msg.height, msg.width) == (1, n)
        assert msg.row_step == msg.point_step * n
        assert len(msg.data) == msg.row_step
        assert not msg.is_bigendian
        assert_records_equal(point_cloud_to_records(msg, ALL_TYPES), records)

    def test_layout_is_packed_in_column_order(self):
        fields, step = point_fields(np.dtype([("a", "u1"), ("id", "i8"), ("x", "f8"), ("v", "f4", (2,))]))
        assert [(f.name, f.offset, f.datatype, f.count) for f in fields] == [
            ("a", 0, PointField.UINT8, 1),
            ("id_hi", 1, PointField.UINT32, 1),
            ("id_lo", 5, PointField.UINT32, 1),
            ("x", 9, PointField.FLOAT64, 1),
            ("v", 17, PointField.FLOAT32, 2),
        ]
        assert step == 25

    def test_int64_ids_are_exact_at_the_extremes(self):
        ids = np.array(
            [2**63 - 1, 2**63 - 2, -(2**63), -1, 0, 1, 2**53 + 1, 2**32, 2**32 - 1, -(2**32), 27021598150411843],
            dtype=np.int64,
        )
        records = np.zeros(len(ids), dtype=[("catalog_id", "i8")])
        records["catalog_id"] = ids
        msg = records_to_point_cloud(records)
        assert [f.name for f in msg.fields] == ["catalog_id_hi", "catalog_id_lo"]
        back = point_cloud_to_records(msg, records.dtype)["catalog_id"]
        assert back.tolist() == ids.tolist()
        # Without a dtype the pair is joined into int64 as well.
        assert point_cloud_to_records(msg)["catalog_id"].tolist() == ids.tolist()

    def test_uint64_extremes(self):
        records = np.array([(2**64 - 1,), (2**63,), (0,)], dtype=[("u", "u8")])
        back = point_cloud_to_records(records_to_point_cloud(records), records.dtype)
        assert back["u"].tolist() == [2**64 - 1, 2**63, 0]

    def test_hi_lo_words_are_the_twos_complement_halves(self):
        records = np.array([(-2,)], dtype=[("id", "i8")])
        wire = point_cloud_to_records(records_to_point_cloud(records), np.dtype([("id_hi", "u4"), ("id_lo", "u4")]))
        assert (int(wire["id_hi"][0]), int(wire["id_lo"][0])) == (0xFFFFFFFF, 0xFFFFFFFE)

    def test_non_native_byte_order_input(self):
        records = random_records(np.dtype([("x", ">f8"), ("id", ">i8"), ("k", ">u2")]), 50)
        back = point_cloud_to_records(records_to_point_cloud(records), records.dtype)
        assert_records_equal(back, records)

    def test_strided_input_is_packed(self):
        records = random_records(ALL_TYPES, 20)[::3]
        assert_records_equal(point_cloud_to_records(records_to_point_cloud(records), ALL_TYPES), records)

    def test_output_does_not_share_memory_with_the_message(self):
        records = random_records(np.dtype([("x", "f8")]), 10)
        msg = records_to_point_cloud(records)
        back = point_cloud_to_records(msg, records.dtype)
        assert back.flags.writeable and back.flags.owndata
        back["x"][:] = 0
        assert_records_equal(point_cloud_to_records(msg, records.dtype), records)

    def test_header_and_is_dense(self):
        header = Header(frame_id="wok")
        header.stamp.sec, header.stamp.nanosec = 12, 34
        records = np.zeros(3, dtype=[("x", "f8"), ("n", "i4")])
        msg = records_to_point_cloud(records, header)
        assert msg.header == header
        assert msg.is_dense
        records["x"][1] = np.nan
        assert not records_to_point_cloud(records).is_dense

    def test_rclpy_serialization_round_trip(self):
        records = random_records(ALL_TYPES, 500, seed=3)
        msg = records_to_point_cloud(records, Header(frame_id="icrs"))
        again = deserialize_message(serialize_message(msg), PointCloud2)
        assert again == msg
        assert_records_equal(point_cloud_to_records(again, ALL_TYPES), records)

    @settings(max_examples=40, deadline=None)
    @given(
        st.lists(
            st.tuples(
                st.from_regex(r"[a-z]{1,4}", fullmatch=True),
                st.sampled_from([np.dtype(t) for t in ("?", "i1", "u2", "<i4", ">u4", "i8", "u8")])
                | hnp.floating_dtypes(sizes=(32, 64)),
            ),
            min_size=1,
            max_size=6,
            unique_by=lambda column: column[0],
        ).flatmap(lambda columns: hnp.arrays(dtype=np.dtype(columns), shape=st.integers(0, 30)))
    )
    def test_any_supported_structured_array_round_trips(self, records):
        back = point_cloud_to_records(records_to_point_cloud(records), records.dtype)
        assert back.dtype == records.dtype
        # Bitwise comparison, so NaN payloads and -0.0 count too.
        for name in records.dtype.names:
            assert back[name].tobytes() == np.ascontiguousarray(records[name]).tobytes(), name


class TestReadingForeignLayouts:
    def test_offsets_padding_and_field_order_are_honoured(self):
        # x at 8, id halves at 0 and 4 (lo first), one pad byte after 'k', point_step 20.
        rows = np.zeros(
            2,
            dtype={
                "names": ["lo", "hi", "x", "k"],
                "formats": ["<u4", "<u4", "<f8", "u1"],
                "offsets": [0, 4, 8, 16],
                "itemsize": 20,
            },
        )
        rows["lo"], rows["hi"], rows["x"], rows["k"] = [1, 0xFFFFFFFF], [0, 0x7FFFFFFF], [1.5, -2.5], [7, 9]
        msg = cloud(
            [
                ("id_lo", 0, PointField.UINT32, 1),
                ("id_hi", 4, PointField.UINT32, 1),
                ("k", 16, PointField.UINT8, 1),
                ("x", 8, PointField.FLOAT64, 1),
            ],
            20,
            rows.tobytes(),
            2,
        )
        back = point_cloud_to_records(msg, np.dtype([("id", "i8"), ("x", "f8"), ("k", "u1")]))
        assert back["id"].tolist() == [1, 2**63 - 1]
        assert back["x"].tolist() == [1.5, -2.5]
        assert back["k"].tolist() == [7, 9]

    def test_big_endian_message(self):
        rows = np.array([(1.25, 7), (-3.0, -9)], dtype=[("x", ">f4"), ("n", ">i2")])
        msg = cloud(
            [("x", 0, PointField.FLOAT32, 1), ("n", 4, PointField.INT16, 1)], 6, rows.tobytes(), 2, is_bigendian=True
        )
        back = point_cloud_to_records(msg)
        assert back["x"].tolist() == [1.25, -3.0] and back["n"].tolist() == [7, -9]
        assert back.dtype["x"].isnative

    def test_organised_cloud_is_flattened(self):
        data = np.arange(6, dtype="<f4").tobytes()
        msg = cloud([("x", 0, PointField.FLOAT32, 1)], 4, data, width=3, height=2)
        assert point_cloud_to_records(msg)["x"].tolist() == [0, 1, 2, 3, 4, 5]

    def test_extra_fields_are_ignored_when_a_dtype_is_given(self):
        records = random_records(np.dtype([("a", "f8"), ("b", "i4"), ("c", "u1")]), 5)
        back = point_cloud_to_records(records_to_point_cloud(records), np.dtype([("c", "u1"), ("a", "f8")]))
        assert back["a"].tolist() == records["a"].tolist() and back["c"].tolist() == records["c"].tolist()

    def test_empty_message_with_fields(self):
        msg = cloud([("x", 0, PointField.FLOAT64, 1)], 8, b"", width=0)
        back = point_cloud_to_records(msg, np.dtype([("x", "f8")]))
        assert back.shape == (0,) and back.dtype == np.dtype([("x", "f8")])

    def test_default_message_is_an_empty_cloud(self):
        assert point_cloud_to_records(PointCloud2()).shape == (0,)


class TestMalformed:
    DTYPE = np.dtype([("catalog_id", "i8"), ("x", "f8")])

    def good(self, n=3):
        return records_to_point_cloud(random_records(self.DTYPE, n))

    def check(self, msg, *words, dtype=DTYPE):
        with pytest.raises(MessageError) as info:
            point_cloud_to_records(msg, dtype)
        for w in words:
            assert w in str(info.value)

    def test_wrong_point_step(self):
        msg = self.good()
        msg.point_step += 1
        self.check(msg, "row_step")
        msg.row_step = msg.point_step * msg.width
        self.check(msg, "data has")

    def test_field_beyond_point_step(self):
        msg = self.good()
        msg.point_step = 12
        msg.row_step = 12 * msg.width
        msg.data = array.array("B", bytes(msg.row_step))
        self.check(msg, "'x'", "point_step 12")

    def test_data_length_mismatch(self):
        msg = self.good()
        msg.data = msg.data[:-1]
        self.check(msg, "data has", str(msg.row_step))

    def test_width_mismatch(self):
        msg = self.good()
        msg.width += 1
        self.check(msg, "row_step")

    def test_missing_field(self):
        msg = self.good()
        self.check(msg, "'y'", dtype=np.dtype([("x", "f8"), ("y", "f8")]))

    def test_missing_half_of_an_int64(self):
        msg = self.good()
        msg.fields = [f for f in msg.fields if f.name != "catalog_id_lo"]
        self.check(msg, "'catalog_id_lo'", "'catalog_id'")

    def test_wrong_datatype(self):
        msg = self.good()
        self.check(msg, "'x'", "FLOAT64", "FLOAT32", dtype=np.dtype([("x", "f4")]))

    def test_wrong_count(self):
        msg = self.good()
        self.check(msg, "'x'", "count", dtype=np.dtype([("x", "f8", (2,))]))

    def test_unknown_datatype(self):
        msg = self.good()
        msg.fields[2].datatype = 9
        self.check(msg, "'x'", "datatype 9")

    def test_overlapping_fields(self):
        msg = self.good()
        msg.fields[2].offset = 6
        self.check(msg, "overlap")

    def test_duplicate_field_names(self):
        msg = self.good()
        msg.fields[1].name = "catalog_id_hi"
        self.check(msg, "two PointFields", "'catalog_id_hi'")

    def test_zero_count(self):
        msg = self.good()
        msg.fields[2].count = 0
        self.check(msg, "'x'", "count 0")

    def test_message_error_is_a_value_error(self):
        assert issubclass(MessageError, ValueError)


class TestUnpackableRecords:
    @pytest.mark.parametrize("dtype", ["U4", "f2", "c16", "O", "M8[s]"])
    def test_unsupported_column_types(self, dtype):
        with pytest.raises(MessageError, match="'bad'"):
            records_to_point_cloud(np.zeros(2, dtype=[("ok", "f8"), ("bad", dtype)]))

    def test_not_structured(self):
        with pytest.raises(MessageError, match="structured"):
            records_to_point_cloud(np.zeros(3))

    def test_not_1d(self):
        with pytest.raises(MessageError, match="1-D"):
            records_to_point_cloud(np.zeros((2, 2), dtype=[("x", "f8")]))

    def test_2d_subarray(self):
        with pytest.raises(MessageError, match="'m'"):
            records_to_point_cloud(np.zeros(2, dtype=[("m", "f8", (2, 2))]))

    def test_split_name_collision(self):
        with pytest.raises(MessageError, match="id_hi"):
            records_to_point_cloud(np.zeros(2, dtype=[("id", "i8"), ("id_hi", "u4")]))
