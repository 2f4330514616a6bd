"""Times: UTC as ISO-8601 strings, datetimes or Julian Dates, to two-part JD (UTC).

ERFA takes UTC as a two-part quasi-JD (``utc1 + utc2``); keeping the parts apart preserves
microsecond resolution. Leap seconds come from ERFA's built-in table (``erfa.dat``).
"""

import datetime as _dt

import erfa
import numpy as np

from .errors import InputError

MJD0 = 2400000.5
J2000 = 2451545.0


def utc_jd(time):
    """Two-part Julian Date (utc1, utc2) of ``time`` (UTC).

    ``time`` is an ISO-8601 string ("2026-12-14T03:00:00", a trailing "Z" or "+00:00" allowed),
    a ``datetime`` (naive = UTC; aware ones are converted to UTC), or a Julian Date (float,
    UTC, e.g. 2461388.625). Raises InputError naming the bad value.
    """
    if isinstance(time, (tuple, list)) and len(time) == 2:
        try:
            d1, d2 = float(time[0]), float(time[1])
        except (TypeError, ValueError) as exc:
            raise InputError(f"time {time!r} is not a two-part Julian Date") from exc
        if not (np.isfinite(d1) and np.isfinite(d2) and 0.0 < d1 + d2 < 1e7):
            raise InputError(f"time {time!r} is not a plausible two-part Julian Date")
        return d1, d2
    if isinstance(time, str):
        text = time.strip()
        if text.endswith("Z"):
            text = text[:-1] + "+00:00"
        try:
            time = _dt.datetime.fromisoformat(text)
        except ValueError as exc:
            raise InputError(f"time {time!r} is not an ISO-8601 UTC date/time") from exc
    if isinstance(time, _dt.date) and not isinstance(time, _dt.datetime):
        time = _dt.datetime(time.year, time.month, time.day)
    if isinstance(time, _dt.datetime):
        if time.tzinfo is not None:
            time = time.astimezone(_dt.timezone.utc).replace(tzinfo=None)
        sec = time.second + time.microsecond * 1e-6
        try:
            d1, d2 = erfa.dtf2d("UTC", time.year, time.month, time.day, time.hour, time.minute, sec)
        except (erfa.ErfaError, ValueError) as exc:
            raise InputError(f"time {time!r} is not a valid UTC date/time: {exc}") from exc
        return float(d1), float(d2)
    try:
        jd = float(time)
    except (TypeError, ValueError) as exc:
        raise InputError(f"time must be an ISO string, a datetime or a Julian Date, got {time!r}") from exc
    if not np.isfinite(jd) or not 0.0 < jd < 1e7:
        raise InputError(f"time {time!r} is not a plausible Julian Date")
    whole = np.floor(jd - 0.5) + 0.5
    return float(whole), float(jd - whole)


def jd_to_iso(jd1, jd2=0.0, ndp=3):
    """ISO-8601 UTC string of a (two-part) Julian Date, ``ndp`` decimals of seconds."""
    y, m, d, hmsf = erfa.d2dtf("UTC", ndp, jd1, jd2)
    h, mi, s, f = (int(v) for v in hmsf)
    frac = f"{f:0{ndp}d}" if ndp > 0 else ""
    return f"{int(y):04d}-{int(m):02d}-{int(d):02d}T{h:02d}:{mi:02d}:{s:02d}" + (f".{frac}" if frac else "")


def julian_year(jd1, jd2=0.0):
    """Julian epoch (e.g. 2026.95) of a Julian Date (TT and UTC differ by ~1e-6 yr; ignored)."""
    return 2000.0 + ((jd1 - J2000) + jd2) / 365.25


def unix_ns_to_jd(ns):
    """Two-part UTC JD of a Unix time in integer nanoseconds (ROS time is Unix time)."""
    ns = int(ns)
    days, rem = divmod(ns, 86_400_000_000_000)
    return 2440587.5 + days, rem / 86_400_000_000_000


def jd_to_unix_ns(jd1, jd2=0.0):
    """Unix time (integer nanoseconds) of a two-part UTC JD (inverse of unix_ns_to_jd).

    Each part is converted separately (``jd1 - 2440587.5`` is exact for the half-integer first
    part ERFA produces), so no precision is lost by adding the parts as floats first.
    """
    from fractions import Fraction

    day_ns = 86_400_000_000_000
    total = (Fraction(float(jd1)) - Fraction(2440587.5) + Fraction(float(jd2))) * day_ns
    return round(total)
