"""Header stamps: ``builtin_interfaces/Time`` <-> integer nanoseconds <-> Julian Date (UTC).

Every message of the contract carries a ``std_msgs/Header`` whose stamp is the
time the values were computed for (not the time they were published).

Time scale
----------
A ROS stamp is POSIX (Unix) time: nanoseconds since 1970-01-01T00:00:00 UTC,
counting every day as exactly 86400 s, i.e. UTC without leap seconds (a leap
second is not representable; the clock repeats or smears it). The Julian Dates
here use the same convention: ``JD = 2440587.5 + unix_seconds / 86400``, which
is the UTC "quasi-JD" ERFA expects (``erfa.utctai(jd1, jd2)`` etc.) on every day
without a leap second. On a day that ends in a leap second ERFA spreads 86401 s
over the day, so the two differ by up to 1 s (growing through that day); convert
such times through calendar fields (``erfa.dtf2d``) if that matters. TAI, TT or
UT1 are for the library (``fps_coords``) to derive, with its IERS table.

Precision
---------
Nanoseconds are Python ints, so stamp <-> ns is exact. Julian Dates come as an
ERFA-style two-part pair ``(jd1, jd2)``: ``jd1`` is the JD of the preceding 0h
UTC (ends in .5), ``jd2`` the fraction of the day in [0, 1). ``ns -> JD -> ns``
round-trips exactly; a single float64 JD would only resolve ~40 us.
"""

import math
import operator
from fractions import Fraction

from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from .errors import MessageError

NS_PER_S = 1_000_000_000
NS_PER_DAY = 86_400 * NS_PER_S
#: Julian Date of the Unix epoch, 1970-01-01T00:00:00 UTC.
JD_UNIX_EPOCH = 2440587.5
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


def stamp_to_ns(stamp):
    """Nanoseconds since the Unix epoch (int, exact) of a ``builtin_interfaces/Time``."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def ns_to_stamp(ns):
    """``builtin_interfaces/Time`` for ``ns`` nanoseconds since the Unix epoch (int; exact).

    Raises
    ------
    MessageError
        ``ns`` outside what ``Time.sec`` (int32) holds: before 1901-12-13 or
        after 2038-01-19T03:14:07 UTC.
    TypeError
        ``ns`` is not an integer (floats would lose nanoseconds).
    """
    ns = operator.index(ns)
    sec, nanosec = divmod(ns, NS_PER_S)  # floor division: nanosec stays in [0, 1e9) for negative times
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise MessageError(f"time {ns} ns is outside the int32 seconds range of builtin_interfaces/Time")
    return Time(sec=sec, nanosec=nanosec)


def to_stamp(t):
    """Normalise a time to ``builtin_interfaces/Time``.

    Parameters
    ----------
    t : builtin_interfaces.msg.Time, rclpy.time.Time or int
        A stamp (returned as is), an rclpy time (e.g. ``node.get_clock().now()``),
        or integer nanoseconds since the Unix epoch.
    """
    if isinstance(t, Time):
        return t
    if hasattr(t, "nanoseconds") and hasattr(t, "to_msg"):  # rclpy.time.Time, without importing rclpy here
        return ns_to_stamp(t.nanoseconds)
    if isinstance(t, float):
        raise TypeError("a float time is ambiguous and lossy; pass integer nanoseconds or a Time")
    return ns_to_stamp(t)


def make_header(stamp, frame_id):
    """``std_msgs/Header`` with the given stamp (anything :func:`to_stamp` takes) and ``frame_id`` (str)."""
    return Header(stamp=to_stamp(stamp), frame_id=frame_id)


def ns_to_jd(ns):
    """Two-part Julian Date (UTC, POSIX days) of ``ns`` nanoseconds since the Unix epoch.

    Returns
    -------
    jd1 : float
        JD of 0h UTC of the day (``2440587.5 + whole days``, exact).
    jd2 : float
        Fraction of the day, in [0, 1) (correctly rounded).
    """
    days, rem = divmod(operator.index(ns), NS_PER_DAY)
    return JD_UNIX_EPOCH + days, rem / NS_PER_DAY


def jd_to_ns(jd1, jd2=0.0):
    """Nanoseconds since the Unix epoch (int) of the Julian Date ``jd1 + jd2`` (UTC, POSIX days).

    The sum is formed exactly (rational arithmetic on the two floats) and
    rounded to the nearest nanosecond, so any split of the date works and
    :func:`ns_to_jd` output comes back exactly.
    """
    jd1, jd2 = float(jd1), float(jd2)
    if not (math.isfinite(jd1) and math.isfinite(jd2)):
        raise MessageError(f"Julian Date ({jd1}, {jd2}) is not finite")
    days = Fraction(jd1) + Fraction(jd2) - Fraction(JD_UNIX_EPOCH)
    return round(days * NS_PER_DAY)


def stamp_to_jd(stamp):
    """Two-part Julian Date ``(jd1, jd2)`` (UTC, POSIX days) of a ``builtin_interfaces/Time``; see :func:`ns_to_jd`."""
    return ns_to_jd(stamp_to_ns(stamp))


def jd_to_stamp(jd1, jd2=0.0):
    """``builtin_interfaces/Time`` of the Julian Date ``jd1 + jd2`` (UTC, POSIX days), to the nearest ns."""
    return ns_to_stamp(jd_to_ns(jd1, jd2))
