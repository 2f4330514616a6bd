"""ICRS <-> observed: against erfa.atco13 / atoc13 one target at a time, round trips, IERS, weather."""

import warnings

import erfa
import numpy as np
import pytest

import fps_coords as fc
from fps_coords import iers, sky
from fps_coords.sites import barometric_pressure, get_site

MAS = 1.0 / 3.6e6  # deg
TIME = "2026-12-14T04:00:00"
D2R = np.pi / 180


def _atco13(site, utc, ra, dec, pmra, pmdec, px, rv, wl, tc=10.0, rh=0.5, phpa=None):
    s = get_site(site)
    dut1, xp, yp = iers.earth_orientation(*utc)
    phpa = s.pressure if phpa is None else phpa
    pr = pmra / 3.6e6 * D2R / np.cos(dec * D2R)
    aob, zob, hob, dob, rob, eo = erfa.atco13(ra * D2R, dec * D2R, pr, pmdec / 3.6e6 * D2R, px / 1000, rv,
                                              utc[0], utc[1], dut1, s.longitude * D2R, s.latitude * D2R,
                                              s.elevation, xp / 3600 * D2R, yp / 3600 * D2R, phpa, tc, rh, wl)
    return 90 - zob / D2R, np.mod(aob / D2R, 360)


@pytest.mark.parametrize("site,ra0,dec0", [("APO", 60.0, 20.0), ("LCO", 80.0, -40.0)])
def test_matches_atco13_target_by_target(site, ra0, dec0):
    rng = np.random.default_rng(7)
    n = 40
    ra = ra0 + rng.uniform(-1.5, 1.5, n)
    dec = dec0 + rng.uniform(-1.5, 1.5, n)
    pmra = rng.normal(0, 50, n)
    pmdec = rng.normal(0, 50, n)
    px = rng.uniform(0, 20, n)
    rv = rng.normal(0, 30, n)
    utc = fc.times.utc_jd(TIME)
    alt, az, ok = fc.icrs_to_observed(ra, dec, site=site, time=TIME, wavelength="boss", pmra=pmra, pmdec=pmdec,
                                      parallax=px, radial_velocity=rv)
    assert ok.all()
    for i in range(n):
        a, z = _atco13(site, utc, ra[i], dec[i], pmra[i], pmdec[i], px[i], rv[i], 0.54)
        assert abs(alt[i] - a) < 1e-9
        assert abs(((az[i] - z) + 180) % 360 - 180) < 1e-9


def test_round_trip_icrs_observed_below_one_mas():
    rng = np.random.default_rng(11)
    n = 2000
    ra = rng.uniform(20, 100, n)
    dec = rng.uniform(-10, 60, n)
    for wl in ("boss", "apogee", 0.8):
        alt, az, ok = fc.icrs_to_observed(ra, dec, site="APO", time=TIME, wavelength=wl)
        ra2, dec2, ok2 = fc.observed_to_icrs(alt, az, site="APO", time=TIME, wavelength=wl)
        m = ok & (alt > 15)
        assert m.sum() > 500
        sep = np.hypot((ra2 - ra)[m] * np.cos(dec[m] * D2R), (dec2 - dec)[m])
        assert sep.max() < 1 * MAS


def test_round_trip_with_proper_motion_returns_catalogue_position():
    rng = np.random.default_rng(3)
    n = 300
    ra = rng.uniform(40, 80, n)
    dec = rng.uniform(0, 40, n)
    motion = dict(pmra=rng.normal(0, 500, n), pmdec=rng.normal(0, 500, n), parallax=rng.uniform(0, 300, n),
                  radial_velocity=rng.normal(0, 50, n), epoch=2016.0)
    alt, az, ok = fc.icrs_to_observed(ra, dec, site="APO", time=TIME, wavelength="boss", **motion)
    ra2, dec2, ok2 = fc.observed_to_icrs(alt, az, site="APO", time=TIME, wavelength="boss", **motion)
    m = ok & (alt > 15)
    assert m.sum() > 100
    sep = np.hypot((ra2 - ra)[m] * np.cos(dec[m] * D2R), (dec2 - dec)[m])
    assert sep.max() < 1 * MAS


def test_epoch_equal_to_observation_makes_proper_motion_vanish():
    ctx = sky.AstrometryContext(site="APO", time=TIME, wavelength="boss")
    still = ctx.to_observed(50.0, 20.0)
    moving = ctx.to_observed(50.0, 20.0, pmra=3000.0, pmdec=-2000.0, epoch=ctx.epoch)
    # Only ERFA's Roemer term remains: pmpx adds the light time SSB -> observer (<= 499 s) to the
    # proper-motion interval: 3606 mas/yr * 499 s = 0.057 mas.
    assert abs(still.alt - moving.alt) < 0.06 * MAS and abs(still.az - moving.az) < 0.06 * MAS / np.cos(73 * D2R)
    # ... and a 10-year-old epoch moves it by 10 years of proper motion (30", 20") to ~1 mas.
    old = ctx.to_observed(50.0, 20.0, pmdec=-2000.0, epoch=ctx.epoch - 10.0)
    ra_b, dec_b, _ = ctx.to_icrs(old.alt, old.az)
    assert abs((dec_b - 20.0) - (-20.0 / 3600)) < 2 * MAS


def test_per_point_wavelength_equals_separate_calls():
    ra = np.array([50.0, 50.5, 51.0, 49.5])
    dec = np.array([20.0, 20.5, 19.5, 20.0])
    wl = np.array(["boss", "apogee", "boss", "apogee"])
    alt, az, ok = fc.icrs_to_observed(ra, dec, site="APO", time=TIME, wavelength=wl)
    for name in ("boss", "apogee"):
        m = wl == name
        a2, z2, _ = fc.icrs_to_observed(ra[m], dec[m], site="APO", time=TIME, wavelength=name)
        np.testing.assert_array_equal(alt[m], a2)
        np.testing.assert_array_equal(az[m], z2)
    # refraction is larger in the blue: BOSS targets sit higher than the same star seen by APOGEE
    a_b, _, _ = fc.icrs_to_observed(50.0, 20.0, site="APO", time=TIME, wavelength="boss")
    a_a, _, _ = fc.icrs_to_observed(50.0, 20.0, site="APO", time=TIME, wavelength="apogee")
    assert a_b > a_a


def test_default_pressure_is_barometric_and_zero_is_a_value():
    assert barometric_pressure(2788.0) == pytest.approx(728.02, abs=0.005)
    assert barometric_pressure(2380.0) == pytest.approx(764.11, abs=0.005)
    assert get_site("APO").pressure == pytest.approx(728.02, abs=0.005)
    ctx = sky.AstrometryContext(site="APO", time=TIME, wavelength="boss", temperature=0.0, humidity=0.0)
    assert ctx.temperature == 0.0 and ctx.humidity == 0.0
    # no atmosphere: pressure 0 turns refraction off, the star sits lower
    vac = sky.AstrometryContext(site="APO", time=TIME, wavelength="boss", pressure=0.0).to_observed(50.0, 20.0)
    air = sky.AstrometryContext(site="APO", time=TIME, wavelength="boss").to_observed(50.0, 20.0)
    assert air.alt - vac.alt > 10 / 3600


def test_bad_weather_and_time_raise_named_errors():
    with pytest.raises(fc.InputError, match="humidity"):
        sky.AstrometryContext(site="APO", time=TIME, wavelength="boss", humidity=50)
    with pytest.raises(fc.InputError, match="time"):
        sky.AstrometryContext(site="APO", time="yesterday", wavelength="boss")
    with pytest.raises(fc.ConfigurationError, match="unknown site"):
        fc.icrs_to_observed(1.0, 2.0, site="KPNO", time=TIME, wavelength="boss")
    with pytest.raises(fc.ConfigurationError, match="wavelength"):
        fc.icrs_to_observed(1.0, 2.0, site="APO", time=TIME, wavelength="xray")
    with pytest.raises(fc.InputError, match="broadcast"):
        fc.icrs_to_observed(np.zeros(3), np.zeros(4), site="APO", time=TIME, wavelength="boss")


def test_nan_and_below_horizon_are_flagged_not_raised():
    alt, az, ok = fc.icrs_to_observed([np.nan, 50.0, 230.0], [20.0, np.nan, -60.0], site="APO", time=TIME,
                                      wavelength="boss")
    assert not ok.any()
    assert np.isnan(alt[0]) and np.isnan(alt[1])
    assert alt[2] < 0  # computed, but flagged below the horizon


def test_time_forms_agree():
    import datetime as dt

    jd = fc.times.utc_jd(TIME)
    assert fc.times.utc_jd(dt.datetime(2026, 12, 14, 4)) == jd
    assert fc.times.utc_jd("2026-12-14T04:00:00Z") == jd
    assert fc.times.utc_jd(dt.datetime(2026, 12, 13, 21, tzinfo=dt.timezone(dt.timedelta(hours=-7)))) == jd
    assert sum(fc.times.utc_jd(jd[0] + jd[1])) == pytest.approx(sum(jd), abs=1e-9)


def test_iers_values_from_bundled_table():
    # 2026-10-01 (MJD 61314), read off finals2000A.all: the Bulletin B (final) columns win over
    # Bulletin A (-0.0225246 s, 0.174596", 0.325269")
    dut1, xp, yp = iers.earth_orientation(2400000.5, 61314.0)
    assert dut1 == pytest.approx(-0.0224957, abs=1e-7)
    assert xp == pytest.approx(0.174626, abs=1e-6) and yp == pytest.approx(0.325287, abs=1e-6)
    # across the 2017-01-01 leap second UT1-UTC jumps by +1 s; interpolation must not smear it
    before = iers.earth_orientation(2400000.5, 57753.99)[0]
    after = iers.earth_orientation(2400000.5, 57754.0)[0]
    assert after - before == pytest.approx(1.0, abs=0.01)


def test_outside_iers_table_warns_and_holds_nearest_value():
    lo, hi = iers.table_range()
    with pytest.warns(fc.IERSRangeWarning):
        far = iers.earth_orientation(2400000.5, hi + 30)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        last = iers.earth_orientation(2400000.5, hi)
    assert far[1:] == pytest.approx(last[1:])
    # explicit values bypass the table: no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sky.AstrometryContext(site="APO", time=2400000.5 + hi + 30, wavelength="boss", dut1=0.1, polar_motion=(0, 0))


def test_boresight_parallactic_angle_is_hd2pa_of_observed_place():
    ctx = sky.AstrometryContext(site="LCO", time=TIME, wavelength="gfa")
    b = fc.boresight(80.0, -30.0, site="LCO", time=TIME)
    place = ctx.to_observed(80.0, -30.0)
    q = erfa.hd2pa(place.hour_angle * D2R, place.dec * D2R, get_site("LCO").latitude * D2R) / D2R
    assert b.parallactic_angle == pytest.approx(q, abs=1e-12)
    assert b.alt == pytest.approx(place.alt, abs=1e-12)
    # hour angle sign: a field east of the meridian has HA < 0 and q < 0 in the north... here just consistency
    assert np.sign(b.hour_angle) == np.sign(b.parallactic_angle) or abs(b.hour_angle) < 1e-6


def test_unix_ns_round_trip_is_exact():
    rng = np.random.default_rng(21)
    for ns in rng.integers(1_600_000_000_000_000_000, 2_000_000_000_000_000_000, 200, dtype=np.int64).tolist():
        assert fc.times.jd_to_unix_ns(*fc.times.unix_ns_to_jd(ns)) == ns
    assert fc.times.unix_ns_to_jd(0) == (2440587.5, 0.0)
