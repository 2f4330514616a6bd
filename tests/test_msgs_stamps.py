"""Header stamps <-> nanoseconds <-> Julian Date, UTC (fps_msgs_py.stamps)."""

import datetime

import pytest

pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from rclpy.time import Time as RclpyTime  # noqa: E402

from fps_msgs_py import MessageError  # noqa: E402
from fps_msgs_py.stamps import (  # noqa: E402
    NS_PER_S,
    jd_to_ns,
    jd_to_stamp,
    make_header,
    ns_to_jd,
    ns_to_stamp,
    stamp_to_jd,
    stamp_to_ns,
    to_stamp,
)

NS_MIN, NS_MAX = -(2**31) * NS_PER_S, (2**31 - 1) * NS_PER_S + NS_PER_S - 1
J2000_NS = 946_728_000 * NS_PER_S  # 2000-01-01T12:00:00 UTC


def unix_ns(*args):
    dt = datetime.datetime(*args, tzinfo=datetime.timezone.utc)
    return round(dt.timestamp()) * NS_PER_S + dt.microsecond * 1000


class TestNanoseconds:
    def test_known_values(self):
        assert (ns_to_stamp(0).sec, ns_to_stamp(0).nanosec) == (0, 0)
        s = ns_to_stamp(1_797_000_000_123_456_789)
        assert (s.sec, s.nanosec) == (1_797_000_000, 123_456_789)

    def test_negative_times_keep_nanosec_in_range(self):
        s = ns_to_stamp(-1)
        assert (s.sec, s.nanosec) == (-1, 999_999_999)
        assert stamp_to_ns(s) == -1

    @settings(max_examples=200)
    @given(st.integers(NS_MIN, NS_MAX))
    def test_round_trip_is_exact(self, ns):
        assert stamp_to_ns(ns_to_stamp(ns)) == ns

    def test_int32_seconds_limits(self):
        assert stamp_to_ns(ns_to_stamp(NS_MAX)) == NS_MAX
        assert stamp_to_ns(ns_to_stamp(NS_MIN)) == NS_MIN
        for bad in (NS_MAX + 1, NS_MIN - 1):
            with pytest.raises(MessageError, match="int32"):
                ns_to_stamp(bad)

    def test_floats_are_refused(self):
        with pytest.raises(TypeError):
            ns_to_stamp(1.5e18)
        with pytest.raises(TypeError):
            to_stamp(1.5e9)

    def test_to_stamp_accepts_stamps_rclpy_times_and_ints(self):
        stamp = Time(sec=5, nanosec=6)
        assert to_stamp(stamp) is stamp
        assert to_stamp(RclpyTime(nanoseconds=5_000_000_006)) == stamp
        assert to_stamp(5_000_000_006) == stamp
        header = make_header(5_000_000_006, "wok")
        assert header.stamp == stamp and header.frame_id == "wok"


class TestJulianDate:
    def test_unix_epoch_and_j2000(self):
        assert ns_to_jd(0) == (2440587.5, 0.0)
        assert ns_to_jd(J2000_NS) == (2451544.5, 0.5)
        assert jd_to_ns(2451545.0) == J2000_NS

    def test_any_split_of_the_date(self):
        for jd1, jd2 in [(2451545.0, 0.0), (2451544.5, 0.5), (2400000.5, 51544.5), (0.0, 2451545.0), (2451546.0, -1.0)]:
            assert jd_to_ns(jd1, jd2) == J2000_NS, (jd1, jd2)

    def test_fraction_of_the_day(self):
        jd1, jd2 = ns_to_jd(unix_ns(2026, 12, 13, 18, 0, 0))
        assert jd1 == 2461387.5 and jd2 == 0.75

    @settings(max_examples=300)
    @given(st.integers(NS_MIN, NS_MAX))
    def test_ns_round_trip_through_jd_is_exact(self, ns):
        jd1, jd2 = ns_to_jd(ns)
        assert jd1 % 1 == 0.5 and 0 <= jd2 < 1
        assert jd_to_ns(jd1, jd2) == ns

    def test_stamp_helpers(self):
        stamp = ns_to_stamp(J2000_NS + 123)
        assert jd_to_stamp(*stamp_to_jd(stamp)) == stamp

    def test_agrees_with_erfa_utc_on_an_ordinary_day(self):
        erfa = pytest.importorskip("erfa")
        d1, d2 = erfa.dtf2d("UTC", 2026, 12, 13, 15, 30, 12.345678)
        jd1, jd2 = ns_to_jd(unix_ns(2026, 12, 13, 15, 30, 12, 345678))
        assert abs((d1 - jd1) + (d2 - jd2)) < 1e-11  # < 1 us

    def test_non_finite_dates_are_refused(self):
        for bad in (float("nan"), float("inf")):
            with pytest.raises(MessageError, match="not finite"):
                jd_to_ns(2451545.0, bad)
