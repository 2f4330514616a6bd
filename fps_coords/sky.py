"""ICRS <-> observed (alt, az): paper Sec. 2, with pyerfa (SOFA).

The star-independent astrometry context (``erfa.apco13``: Earth orientation, aberration,
light deflection, refraction constants) is computed once per (site, time, wavelength,
weather, Earth orientation) and cached; the star-dependent steps are applied to whole arrays
(``atciq``/``atciqz`` then ``atioq`` forward, ``atoiq`` then ``aticq`` inverse). This is
exactly ``erfa.atco13`` / ``erfa.atoc13`` split so that no Python loop runs over targets.

Conventions: angles in degrees; azimuth measured from North through East, in [0, 360);
altitude above the horizon, refracted (observed); ``pmra`` in mas/yr *including* cos(dec),
``pmdec`` mas/yr, ``parallax`` mas, ``radial_velocity`` km/s, ``epoch`` the Julian year of the
catalogue position (proper motion is applied from ``epoch`` to the observation time by
shifting ERFA's proper-motion interval, so e.g. Gaia DR3 positions at 2016.0 are used as they
are). ``time`` is UTC (ISO string, datetime or Julian Date). Weather: ``temperature`` C,
``pressure`` hPa, ``humidity`` relative 0-1; ``None`` means the site default (pressure from the
barometric formula), while 0 is a real value. ``dut1`` (UT1-UTC, s) and ``polar_motion``
((xp, yp) arcsec) default to the bundled IERS table (see :mod:`fps_coords.iers`).
"""

import functools
from collections import namedtuple

import erfa
import numpy as np

from ._arrays import broadcast, broadcast_shape, finite, quiet, scalar, squeeze0, wrap360
from .errors import InputError
from .iers import earth_orientation
from .sites import get_site
from .times import J2000, utc_jd
from .wavelength import WAVELENGTHS, group_wavelengths

D2R = np.pi / 180.0
R2D = 180.0 / np.pi
MAS2RAD = D2R / 3.6e6

#: Space motion beyond any star's (Barnard's star: 10.4 arcsec/yr, Proxima: 768 mas) by orders of
#: magnitude is flagged, not applied: motions of degrees per year wrap, and their inverse is not unique.
MAX_PROPER_MOTION = 1e6  # mas/yr
MAX_PARALLAX = 1e6  # mas
MAX_RADIAL_VELOCITY = 3e5  # km/s


def _plausible_motion(pmra, pmdec, parallax, rv):
    return ((np.abs(pmra) <= MAX_PROPER_MOTION) & (np.abs(pmdec) <= MAX_PROPER_MOTION)
            & (np.abs(parallax) <= MAX_PARALLAX) & (np.abs(rv) <= MAX_RADIAL_VELOCITY))

#: The boresight is always computed at the guide-camera wavelength (um), whatever the fibre.
BORESIGHT_WAVELENGTH = WAVELENGTHS["gfa"]

ObservedPlace = namedtuple("ObservedPlace", "alt az hour_angle dec ok")
ObservedPlace.__doc__ = """Observed place: alt, az, observed hour angle and declination (deg), ok mask."""

Boresight = namedtuple("Boresight", "alt az parallactic_angle hour_angle dec_observed")
Boresight.__doc__ = """Boresight at the GFA wavelength: alt, az, parallactic angle q (Eq. 5),
observed (refracted) hour angle and declination, all degrees."""


def weather_for(site, temperature=None, pressure=None, humidity=None):
    """(temperature C, pressure hPa, humidity 0-1) with the site's defaults for ``None``."""
    site = get_site(site)
    tc = site.temperature if temperature is None else scalar("temperature", temperature)
    phpa = site.pressure if pressure is None else scalar("pressure", pressure)
    rh = site.humidity if humidity is None else scalar("humidity", humidity)
    if phpa < 0:
        raise InputError(f"pressure must be >= 0 hPa, got {phpa}")
    if not 0.0 <= rh <= 1.0:
        raise InputError(f"humidity must be a relative humidity in [0, 1], got {rh}")
    if not -100.0 < tc < 100.0:
        raise InputError(f"temperature must be in degrees C, got {tc}")
    return tc, phpa, rh


@functools.lru_cache(maxsize=256)
def _apco13(utc1, utc2, dut1, elong, phi, hm, xp, yp, phpa, tc, rh, wl):
    astrom, eo = erfa.apco13(utc1, utc2, dut1, elong, phi, hm, xp, yp, phpa, tc, rh, wl)
    astrom = np.array(astrom)  # 0-d structured array; read-only because it is shared by the cache
    astrom.flags.writeable = False
    return astrom, float(eo)


class AstrometryContext:
    """Star-independent astrometry for one site, time, wavelength, weather and Earth orientation.

    Build it once and apply it to any number of targets (:meth:`to_observed`,
    :meth:`to_icrs`). ``wavelength`` is a number in micrometres or a channel name.
    """

    def __init__(self, *, site, time, wavelength, temperature=None, pressure=None, humidity=None,
                 dut1=None, polar_motion=None):
        self.site = get_site(site)
        self.utc1, self.utc2 = utc_jd(time)
        self.wavelength = next(iter(group_wavelengths(wavelength, ())))
        self.temperature, self.pressure, self.humidity = weather_for(self.site, temperature, pressure, humidity)
        if dut1 is None or polar_motion is None:
            t_dut1, t_xp, t_yp = earth_orientation(self.utc1, self.utc2)
        self.dut1 = t_dut1 if dut1 is None else scalar("dut1", dut1)
        if abs(self.dut1) > 1.0:
            raise InputError(f"dut1 (UT1-UTC) must be within +-1 s, got {self.dut1}")
        if polar_motion is None:
            self.xp, self.yp = t_xp, t_yp
        else:
            try:
                self.xp, self.yp = (scalar("polar_motion", v) for v in polar_motion)
            except (TypeError, ValueError):
                raise InputError(f"polar_motion must be (xp, yp) in arcsec, got {polar_motion!r}") from None
        try:
            self.astrom, self.eo = _apco13(
                self.utc1, self.utc2, self.dut1, self.site.longitude * D2R, self.site.latitude * D2R,
                self.site.elevation, self.xp * D2R / 3600.0, self.yp * D2R / 3600.0,
                self.pressure, self.temperature, self.humidity, self.wavelength,
            )
        except erfa.ErfaError as exc:
            raise InputError(f"ERFA rejected the observation context: {exc}") from exc

    @property
    def epoch(self):
        """Julian year of the observation (TDB, as ERFA's proper-motion interval uses)."""
        return 2000.0 + float(self.astrom["pmt"])

    def _astrom_for_epoch(self, epoch):
        if epoch == 2000.0:
            return self.astrom
        a = self.astrom.copy()
        a["pmt"] = a["pmt"] + (2000.0 - epoch)
        return a

    @quiet
    def to_observed(self, ra, dec, *, pmra=0.0, pmdec=0.0, parallax=0.0, radial_velocity=0.0, epoch=2000.0):
        """ICRS (deg) -> ObservedPlace (alt, az, hour angle, dec in deg; ok = finite and above horizon)."""
        ra, dec, pmra, pmdec, parallax, rv, epoch = broadcast(
            ra=ra, dec=dec, pmra=pmra, pmdec=pmdec, parallax=parallax, radial_velocity=radial_velocity, epoch=epoch)
        ok = finite(ra, dec, pmra, pmdec, parallax, rv, epoch) & (np.abs(dec) <= 90.0)
        ok &= _plausible_motion(pmra, pmdec, parallax, rv)
        rc = np.where(ok, ra * D2R, 0.0)
        dc = np.where(ok, dec * D2R, 0.0)
        moving = np.any((pmra != 0) | (pmdec != 0) | (parallax != 0) | (rv != 0))
        if not moving:
            ri, di = erfa.atciqz(rc, dc, self.astrom)
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                pr = np.where(ok, pmra * MAS2RAD / np.cos(dc), 0.0)
            pd = np.where(ok, pmdec * MAS2RAD, 0.0)
            px = np.where(ok, parallax / 1000.0, 0.0)
            rvv = np.where(ok, rv, 0.0)
            ep = np.where(ok, epoch, 2000.0)
            ri = np.empty_like(rc)
            di = np.empty_like(dc)
            for e in np.unique(ep):
                m = ep == e
                if m.all():
                    ri, di = erfa.atciq(rc, dc, pr, pd, px, rvv, self._astrom_for_epoch(float(e)))
                    break
                ri[m], di[m] = erfa.atciq(rc[m], dc[m], pr[m], pd[m], px[m], rvv[m], self._astrom_for_epoch(float(e)))
        aob, zob, hob, dob, _rob = erfa.atioq(ri, di, self.astrom)
        alt = np.where(ok, 90.0 - zob * R2D, np.nan)
        az = np.where(ok, wrap360(aob * R2D), np.nan)
        ha = np.where(ok, wrap360(hob * R2D + 180.0) - 180.0, np.nan)
        dob = np.where(ok, dob * R2D, np.nan)
        ok = ok & (alt > 0.0)
        return ObservedPlace(*squeeze0(alt, az, ha, dob, ok))

    @quiet
    def to_icrs(self, alt, az, *, pmra=0.0, pmdec=0.0, parallax=0.0, radial_velocity=0.0, epoch=2000.0,
                iterations=6):
        """Observed (alt, az deg) -> ICRS (ra, dec deg, ok) at the catalogue ``epoch``.

        With zero proper motion and parallax the result is the ICRS direction seen at the
        observation time. With them, the catalogue position (at ``epoch``) whose space motion
        brings it to the observed place is found by fixed-point iteration on ERFA's ``pmpx``
        (converges to < 1e-12 deg in 3-4 steps).
        """
        alt, az, pmra, pmdec, parallax, rv, epoch = broadcast(
            alt=alt, az=az, pmra=pmra, pmdec=pmdec, parallax=parallax, radial_velocity=radial_velocity, epoch=epoch)
        ok = finite(alt, az, pmra, pmdec, parallax, rv, epoch) & (np.abs(alt) <= 90.0)
        ok &= _plausible_motion(pmra, pmdec, parallax, rv)
        zen = np.where(ok, (90.0 - alt) * D2R, 0.0)
        azr = np.where(ok, az * D2R, 0.0)
        ri, di = erfa.atoiq("A", azr, zen, self.astrom)
        rc, dc = erfa.aticq(ri, di, self.astrom)
        moving = np.any((pmra != 0) | (pmdec != 0) | (parallax != 0) | (rv != 0))
        if moving:
            pd = np.where(ok, pmdec * MAS2RAD, 0.0)
            px = np.where(ok, parallax / 1000.0, 0.0)
            rvv = np.where(ok, rv, 0.0)
            pmt = float(self.astrom["pmt"]) + (2000.0 - np.where(ok, epoch, 2000.0))
            pob = self.astrom["eb"]
            r0, d0 = rc.copy(), dc.copy()
            for _ in range(iterations):
                with np.errstate(divide="ignore", invalid="ignore"):
                    pr = np.where(ok, pmra * MAS2RAD / np.cos(dc), 0.0)
                p = erfa.pmpx(rc, dc, pr, pd, px, rvv, pmt, pob)
                rp, dp = erfa.c2s(p)
                rc = rc + np.angle(np.exp(1j * (r0 - rp)))
                dc = dc + (d0 - dp)
            # Implausibly large motions (degrees per year) do not converge: flag, never a wrong place.
            pr = np.where(ok, pmra * MAS2RAD / np.cos(dc), 0.0)
            p = erfa.pmpx(rc, dc, pr, pd, px, rvv, pmt, pob)
            miss = np.linalg.norm(p / np.linalg.norm(p, axis=-1, keepdims=True) - erfa.s2c(r0, d0), axis=-1)
            ok = ok & (miss < 1e-10)
        ra = np.where(ok, wrap360(rc * R2D), np.nan)
        dec = np.where(ok, dc * R2D, np.nan)
        return squeeze0(ra, dec, ok & (alt > 0.0))

    def boresight(self, ra, dec):
        """Boresight (scalar ICRS ra, dec deg) -> Boresight namedtuple (degrees).

        q is ``erfa.hd2pa`` of the boresight's observed (refracted) hour angle and declination.
        """
        dec = scalar("boresight dec", dec)
        if not -90.0 <= dec <= 90.0:
            raise InputError(f"boresight dec must be in [-90, 90], got {dec!r}")
        place = self.to_observed(scalar("boresight ra", ra), dec)
        q = erfa.hd2pa(place.hour_angle * D2R, place.dec * D2R, self.site.latitude * D2R) * R2D
        return Boresight(float(place.alt), float(place.az), float(q), float(place.hour_angle), float(place.dec))


def icrs_to_observed(ra, dec, *, site, time, wavelength, pmra=0.0, pmdec=0.0, parallax=0.0, radial_velocity=0.0,
                     epoch=2000.0, temperature=None, pressure=None, humidity=None, dut1=None, polar_motion=None):
    """ICRS (ra, dec deg) -> observed (alt, az deg, ok).

    ``wavelength`` (um or "boss"/"apogee"/"gfa") may be a scalar or one value per point (the
    context is then built once per distinct wavelength). ``ok`` is False for non-finite input
    and for points below the horizon (alt <= 0, where the refraction model does not apply).
    See the module docstring for units of every keyword.
    """
    return _apply(_observed_triplet, ra, dec, **locals())


def observed_to_icrs(alt, az, *, site, time, wavelength, pmra=0.0, pmdec=0.0, parallax=0.0, radial_velocity=0.0,
                     epoch=2000.0, temperature=None, pressure=None, humidity=None, dut1=None, polar_motion=None):
    """Observed (alt, az deg) -> ICRS (ra, dec deg, ok); the inverse of :func:`icrs_to_observed`.

    With proper motion / parallax given, returns the catalogue position at ``epoch``.
    """
    return _apply(AstrometryContext.to_icrs, alt, az, **locals())


def _observed_triplet(ctx, ra, dec, **motion):
    place = ctx.to_observed(ra, dec, **motion)
    return place.alt, place.az, place.ok


def _apply(fn, a, b, *, site, time, wavelength, pmra, pmdec, parallax, radial_velocity, epoch, temperature, pressure,
           humidity, dut1, polar_motion, **_coords):
    """Run ``fn(context, a, b, **motion)`` with one AstrometryContext per distinct wavelength."""
    ctx_kw = dict(site=site, time=time, temperature=temperature, pressure=pressure, humidity=humidity, dut1=dut1,
                  polar_motion=polar_motion)
    motion = dict(pmra=pmra, pmdec=pmdec, parallax=parallax, radial_velocity=radial_velocity, epoch=epoch)
    shape = broadcast_shape(a=a, b=b, **motion)
    groups = group_wavelengths(wavelength, shape)
    if len(groups) == 1:
        return fn(AstrometryContext(wavelength=next(iter(groups)), **ctx_kw), a, b, **motion)
    a = np.broadcast_to(np.asarray(a, float), shape)
    b = np.broadcast_to(np.asarray(b, float), shape)
    motion = {k: np.broadcast_to(np.asarray(v, float), shape) for k, v in motion.items()}
    out1 = np.full(shape, np.nan)
    out2 = np.full(shape, np.nan)
    ok = np.zeros(shape, bool)
    for wl, mask in groups.items():
        ctx = AstrometryContext(wavelength=wl, **ctx_kw)
        out1[mask], out2[mask], ok[mask] = fn(ctx, a[mask], b[mask], **{k: v[mask] for k, v in motion.items()})
    return out1, out2, ok


def boresight(ra, dec, *, site, time, temperature=None, pressure=None, humidity=None, dut1=None, polar_motion=None):
    """Observed boresight of a field centre (ICRS ra, dec deg) at the GFA wavelength (0.6231 um).

    Returns a Boresight(alt, az, parallactic_angle, hour_angle, dec_observed), all degrees.
    """
    ctx = AstrometryContext(site=site, time=time, wavelength=BORESIGHT_WAVELENGTH, temperature=temperature,
                            pressure=pressure, humidity=humidity, dut1=dut1, polar_motion=polar_motion)
    return ctx.boresight(ra, dec)


__all__ = ["AstrometryContext", "Boresight", "ObservedPlace", "boresight", "icrs_to_observed", "observed_to_icrs",
           "weather_for", "BORESIGHT_WAVELENGTH", "J2000"]
