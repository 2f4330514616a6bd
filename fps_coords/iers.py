"""Earth orientation (UT1-UTC, polar motion) from the IERS table that astropy-iers-data ships.

Nothing is downloaded. The table (``finals2000A.all``: IERS Bulletin B final values where they
exist, Bulletin A values and predictions after them) is read on first use and cached.

UT1-UTC is interpolated linearly as UT1-TAI, which is continuous across leap seconds, and
converted back with ERFA's TAI-UTC. Polar motion is interpolated linearly.

Outside the table (before 1973-01-02 or after the last prediction, about a year after the
package's release) an ``IERSRangeWarning`` is issued and the value at the nearest end of the
table is held constant: UT1-UTC then drifts from the truth by up to ~1 ms a day (the sky stage
error grows by ~15 mas/day in hour angle), polar motion by ~0.1" a month. Pass ``dut1=`` and
``polar_motion=`` explicitly to avoid this.
"""

import functools
import warnings

import erfa
import numpy as np

from .errors import CalibrationError


class IERSRangeWarning(UserWarning):
    """The requested time is outside the bundled IERS table; a fallback value was used."""


@functools.lru_cache(maxsize=1)
def _table():
    import astropy_iers_data

    path = astropy_iers_data.IERS_A_FILE
    mjd, pmx, pmy, dut = [], [], [], []
    try:
        with open(path, encoding="ascii") as fh:
            for line in fh:
                if len(line) < 68 or not line[58:68].strip():
                    continue
                m = float(line[7:15])
                bx, by, bu = line[134:144].strip(), line[144:154].strip(), line[154:165].strip()
                if bx and by and bu:  # Bulletin B (final) values
                    x, y, u = float(bx), float(by), float(bu)
                else:
                    x, y, u = float(line[18:27]), float(line[37:46]), float(line[58:68])
                mjd.append(m)
                pmx.append(x)
                pmy.append(y)
                dut.append(u)
    except (OSError, ValueError) as exc:
        raise CalibrationError(f"cannot read IERS table: {exc}", path=path) from exc
    mjd = np.array(mjd)
    # TAI-UTC at each tabulated date (0h UTC), to interpolate the continuous UT1-TAI.
    y, mo, d, _ = erfa.jd2cal(2400000.5, mjd)
    tai_utc = erfa.dat(y, mo, d, 0.0)
    return mjd, np.array(pmx), np.array(pmy), np.array(dut) - tai_utc, path


def table_range():
    """(first, last) MJD of the bundled IERS table."""
    mjd = _table()[0]
    return float(mjd[0]), float(mjd[-1])


def earth_orientation(utc1, utc2=0.0):
    """(dut1 s, xp arcsec, yp arcsec) at the UTC two-part JD, from the bundled IERS table.

    Outside the table: IERSRangeWarning and the nearest tabulated values (see module doc).
    """
    mjd_tab, pmx, pmy, ut1_tai, path = _table()
    mjd = (utc1 - 2400000.5) + utc2
    if not mjd_tab[0] <= mjd <= mjd_tab[-1]:
        warnings.warn(
            f"MJD {mjd:.3f} is outside the bundled IERS table {path} "
            f"(MJD {mjd_tab[0]:.0f}-{mjd_tab[-1]:.0f}); using the nearest tabulated UT1-UTC and polar motion",
            IERSRangeWarning,
            stacklevel=3,
        )
    x = float(np.interp(mjd, mjd_tab, pmx))
    yv = float(np.interp(mjd, mjd_tab, pmy))
    u = float(np.interp(mjd, mjd_tab, ut1_tai))
    yr, mo, dd, frac = erfa.jd2cal(utc1, utc2)
    dut1 = u + float(erfa.dat(yr, mo, dd, frac))
    return dut1, x, yv
