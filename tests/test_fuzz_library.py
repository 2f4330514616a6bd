"""Bad input, fuzzed: every library transform under NaN, inf, huge, empty, mismatched and
out-of-range input (hypothesis, derandomized, bounded example counts).

The contract checked for every call: either
  * it returns arrays of the broadcast shape, with ``ok`` False wherever the output is not
    finite; where ``ok`` is True the output is finite and round-trips through the inverse; or
  * it raises an :class:`fps_coords.FPSError` subclass whose message names the bad field;
never another exception type (warnings count as exceptions here: pytest turns them into errors),
never a hang (hypothesis deadline).

The number of cases each property tried is printed (``-s``) and recorded as a test property
(``fuzz_cases``, in JUnit XML).
"""

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import fps_coords as fc
from fps_coords import FPSError

INST = fc.Instrument("APO")
TIME = "2026-12-14T04:00:00"
OBS = INST.observation(ra=35.0, dec=20.0, position_angle=12.0, time=TIME)
ROBOTS = INST.robots.positioner_id
N_ROBOTS = len(ROBOTS)

#: Fixed seed, bounded: the suite stays fast and every run tries the same cases.
FUZZ = settings(derandomize=True, max_examples=150, deadline=2000, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
FUZZ_SLOW = settings(FUZZ, max_examples=60)



@pytest.fixture(autouse=True)
def _test_arithmetic_quiet():
    """The tests' own comparisons of NaN/inf outputs are quiet; the library calls are not (see call())."""
    old = np.seterr(all="ignore")
    yield
    np.seterr(**old)




# ------------------------------------------------------------------------ strategies

BAD = st.sampled_from([np.nan, np.inf, -np.inf, 1e308, -1e308, 1e300, -1e300, 1e-320, 0.0, -0.0])


def values(lo, hi):
    """Mostly in-range floats, with NaN, inf, huge and subnormal values mixed in."""
    return st.one_of(st.floats(lo, hi), st.floats(lo, hi), BAD, st.floats(allow_nan=True, allow_infinity=True))


def arrays(lo, hi, max_len=8):
    """1-D arrays (empty allowed) or scalars of :func:`values`."""
    return st.one_of(values(lo, hi), hnp.arrays(np.float64, st.integers(0, max_len), elements=values(lo, hi)))


def pairs(lo1, hi1, lo2, hi2, max_len=8):
    """Two arrays that usually broadcast together, sometimes not (mismatched lengths)."""
    return st.one_of(
        st.integers(0, max_len).flatmap(lambda n: st.tuples(
            hnp.arrays(np.float64, n, elements=values(lo1, hi1)), hnp.arrays(np.float64, n, elements=values(lo2, hi2)))),
        st.tuples(arrays(lo1, hi1, max_len), arrays(lo2, hi2, max_len)),
    )


# ------------------------------------------------------------------------ the contract


def _shape(*args):
    try:
        return np.broadcast_shapes(*(np.shape(a) for a in args))
    except ValueError:
        return None


def call(fn, *args, raises=(), **kw):
    """Call ``fn`` under the library's contract (fps_coords.errors): bad points come back flagged,
    never raised. An FPSError is accepted only where the caller says raising is legitimate: a
    configuration / programmer error, ``raises`` naming the fields one of which the message must
    name (e.g. ``("broadcast",)`` for inputs that do not broadcast together). Returns the outputs,
    or None after an accepted raise."""
    try:
        with np.errstate(all="warn"), warnings.catch_warnings():
            warnings.simplefilter("error")  # a warning from the library is a failure, whatever the caller's filters
            out = fn(*args, **kw)
    except FPSError as exc:
        if not raises:
            pytest.fail(f"{getattr(fn, '__name__', fn)} raised on input whose points must come back flagged, "
                        f"not raised: {type(exc).__name__}: {exc}")
        assert any(f in str(exc) for f in raises), f"{type(exc).__name__} does not name {raises}: {exc}"
        return None
    a, b, ok = (np.asarray(v) for v in out[:3])
    assert ok.dtype == bool
    assert a.shape == b.shape == ok.shape, (a.shape, b.shape, ok.shape)
    assert np.isfinite(a[ok]).all() and np.isfinite(b[ok]).all(), "ok=True with a non-finite output"
    return a, b, ok


def mismatch(*inputs):
    """``("broadcast",)`` where the inputs do not broadcast together (the only raise allowed for
    per-point arrays), else ``()``."""
    return ("broadcast",) if _shape(*inputs) is None else ()


def expect_shape(result, *inputs):
    """The call raised exactly when the inputs do not broadcast; otherwise outputs have their shape."""
    shape = _shape(*inputs)
    if result is None:
        assert shape is None, f"raised on inputs of shapes {[np.shape(v) for v in inputs]}, which broadcast"
        return
    assert shape is not None, f"mismatched inputs {[np.shape(v) for v in inputs]} did not raise"
    assert result[0].shape == shape


def plain(*arrays, limit=1e6):
    """True where every array is finite and of modest size (the inputs a transform must serve)."""
    out = np.ones(np.broadcast_shapes(*(np.shape(a) for a in arrays)), bool)
    for a in arrays:
        a = np.asarray(a, float)
        out &= np.isfinite(a) & (np.abs(a) < limit)
    return out


def expect_ok(ok, valid, what):
    """The contract's other half: a point the transform must serve comes back ``ok`` (bad points
    flagged, good points never: NaN-and-flagged everywhere is not a pass)."""
    valid = np.broadcast_to(valid, np.shape(ok))
    assert np.asarray(ok)[valid].all(), f"{what}: {int((~np.asarray(ok)[valid]).sum())} valid points flagged not ok"


def close(u, v, tol):
    u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
    scale = np.maximum(1.0, np.maximum(np.abs(u), np.abs(v)))
    return np.abs(u - v) <= tol * scale


def unit(lon_deg, lat_deg):
    lo, la = np.radians(lon_deg), np.radians(lat_deg)
    return np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], -1)


def same_direction(lon1, lat1, lon2, lat2, tol_deg):
    d = np.linalg.norm(unit(lon1, lat1) - unit(lon2, lat2), axis=-1)
    return d <= np.radians(tol_deg)


# ------------------------------------------------------------------------ sky


@FUZZ_SLOW
@given(pairs(-10, 370, -95, 95), st.sampled_from(["boss", "apogee", "gfa", 0.54, 1.66]),
       st.one_of(st.just(0.0), values(-1e3, 1e3)))
def test_icrs_observed(cases, radec, wavelength, pmra):
    cases()
    ra, dec = radec
    kw = dict(site="APO", time=TIME, wavelength=wavelength)
    res = call(fc.icrs_to_observed, ra, dec, pmra=pmra, raises=mismatch(ra, dec, pmra), **kw)
    expect_shape(res, ra, dec, pmra)
    if res is None:
        return
    alt, az, ok = res
    assert not ok[~np.broadcast_to(np.abs(dec) <= 90, ok.shape)].any(), "ok for |dec| > 90"
    back = call(fc.observed_to_icrs, alt, az, pmra=pmra, **kw)
    assert back is not None
    ra2, dec2, ok2 = back
    # ERFA's refraction inverse (atoiq) closes on atioq to < 1 mas only above ~15 deg (40 mas at 6 deg);
    # beyond 1e6 deg an angle in
    # degrees names its direction only to its own rounding once converted to radians
    m = ok & ok2 & (alt > 15.0) & (np.abs(ra) < 1e6)
    ra_b, dec_b = np.broadcast_to(ra, ok.shape), np.broadcast_to(dec, ok.shape)
    assert same_direction(ra_b[m], dec_b[m], ra2[m], dec2[m], 1e-6).all()


@pytest.mark.parametrize("wavelength", ["boss", "apogee", "gfa"])
def test_icrs_observed_serves_the_field(wavelength):
    """The other half of the contract for the sky edge: targets of the field (above the horizon,
    within 1.5 deg of the centre) come back ok, and close the round trip (bad points flagged is
    not enough: NaN-and-flagged everywhere must fail)."""
    g = np.linspace(-1.5, 1.5, 7)
    ra = OBS.ra + g[:, None] / np.cos(np.radians(OBS.dec)) + 0 * g[None, :]
    dec = OBS.dec + 0 * g[:, None] + g[None, :]
    kw = dict(site="APO", time=TIME, wavelength=wavelength)
    alt, az, ok = call(fc.icrs_to_observed, ra, dec, **kw)
    assert OBS.boresight.alt > 30 and ok.all()
    assert (np.abs(alt - OBS.boresight.alt) < 2.0).all()
    ra2, dec2, ok2 = call(fc.observed_to_icrs, alt, az, **kw)
    assert ok2.all() and same_direction(ra, dec, ra2, dec2, 1e-6).all()


@FUZZ_SLOW
@given(pairs(-100, 100, -400, 400))
def test_observed_to_icrs(cases, altaz):
    cases()
    alt, az = altaz
    res = call(fc.observed_to_icrs, alt, az, site="LCO", time=TIME, wavelength="gfa", raises=mismatch(alt, az))
    expect_shape(res, alt, az)
    if res is not None:
        assert not res[2][~np.broadcast_to(np.abs(alt) <= 90, res[2].shape)].any()
        expect_ok(res[2], plain(alt, az) & (np.asarray(alt) >= 5.0) & (np.asarray(alt) <= 89.0), "observed_to_icrs")


_BAD_CONTEXT = [
    (dict(site="Mars"), "Mars"), (dict(site=3), "site"), (dict(site=None), "site"),
    (dict(time="yesterday"), "time"), (dict(time=np.nan), "time"), (dict(time=(np.nan, 0.0)), "time"),
    (dict(time=(np.inf, 0.0)), "time"), (dict(time=None), "time"), (dict(time=-5.0), "time"),
    (dict(wavelength="xray"), "wavelength"), (dict(wavelength=np.nan), "wavelength"),
    (dict(wavelength=-1.0), "wavelength"), (dict(wavelength=[0.54, np.nan]), "wavelength"),
    (dict(wavelength=[0.54, 0.54, 0.54]), "wavelength"),
    (dict(temperature=np.nan), "temperature"), (dict(temperature=500.0), "temperature"),
    (dict(pressure=-1.0), "pressure"), (dict(pressure=np.inf), "pressure"), (dict(humidity=1.5), "humidity"),
    (dict(dut1="x"), "dut1"), (dict(dut1=5.0), "dut1"), (dict(polar_motion=(1.0,)), "polar_motion"),
    (dict(polar_motion=5.0), "polar_motion"), (dict(polar_motion=("a", "b")), "polar_motion"),
    (dict(pmra="fast"), "pmra"), (dict(epoch=[2000.0, 2016.0, 2020.0]), "broadcast"),
]


@pytest.mark.parametrize("bad,field", _BAD_CONTEXT, ids=[str(b) for b, _ in _BAD_CONTEXT])
@pytest.mark.parametrize("fn", [fc.icrs_to_observed, fc.observed_to_icrs], ids=["fwd", "inv"])
def test_sky_bad_context_raises_fps_error(fn, bad, field):
    kw = dict(site="APO", time=TIME, wavelength="boss")
    kw.update(bad)
    with pytest.raises(FPSError, match=field):
        fn([10.0, 20.0], [30.0, 40.0], **kw)


# ------------------------------------------------------------------------ field


@FUZZ
@given(pairs(-100, 100, -400, 400), st.tuples(values(-90, 90), values(0, 360), values(-180, 180)))
def test_observed_field(cases, altaz, bs):
    cases()
    alt, az = altaz
    kw = dict(boresight_alt=bs[0], boresight_az=bs[1], parallactic_angle=bs[2])
    res = call(fc.observed_to_field, alt, az, raises=mismatch(alt, az), **kw)
    expect_shape(res, alt, az)
    if res is None:
        return
    phi, theta, ok = res
    bs_ok = plain(*bs)
    expect_ok(ok, plain(alt, az) & (np.abs(alt) <= 90) & bs_ok, "observed_to_field")
    back = call(fc.field_to_observed, phi, theta, **kw)
    alt2, az2, ok2 = back
    expect_ok(ok2, ok & bs_ok, "field_to_observed of observed_to_field's output")
    m = ok & ok2
    a0, z0 = np.broadcast_to(alt, ok.shape), np.broadcast_to(az, ok.shape)
    # out-of-range angles are directions (alt 95 = alt 85 the other way): compare directions
    small = (np.abs(a0) < 1e6) & (np.abs(z0) < 1e6)
    assert same_direction(-z0[m & small], a0[m & small], -az2[m & small], alt2[m & small], 1e-8).all()


@FUZZ
@given(pairs(-5, 200, -400, 400), st.tuples(values(-90, 90), values(0, 360), values(-180, 180)))
def test_field_to_observed(cases, pt, bs):
    cases()
    phi, theta = pt
    res = call(fc.field_to_observed, phi, theta, boresight_alt=bs[0], boresight_az=bs[1], parallactic_angle=bs[2],
               raises=mismatch(phi, theta))
    expect_shape(res, phi, theta)
    if res is not None:
        expect_ok(res[2], plain(phi, theta, *bs) & (np.asarray(phi) >= 0) & (np.asarray(phi) <= 180), "field_to_observed")


# ------------------------------------------------------------------------ focal


@FUZZ
@given(pairs(-0.5, 2.0, -400, 400), st.sampled_from(["APO", "LCO"]), st.sampled_from(["boss", "apogee", "gfa", 0.6231]))
def test_field_focal(cases, pt, site, wl):
    cases()
    phi, theta = pt
    res = call(fc.field_to_focal, phi, theta, site=site, wavelength=wl, raises=mismatch(phi, theta))
    expect_shape(res, phi, theta)
    if res is None:
        return
    x, y, ok = res
    p0 = np.broadcast_to(phi, ok.shape)
    expect_ok(ok, plain(phi, theta) & (p0 >= 0) & (p0 <= fc.get_site(site).field_radius), "field_to_focal")
    edge = fc.get_site(site).field_radius * (1 + 4 * np.finfo(float).eps)  # rounding (fps_coords.focal)
    assert not ok[~((p0 >= 0) & (p0 <= edge))].any(), "ok beyond the field model"
    phi2, theta2, ok2 = call(fc.focal_to_field, x, y, site=site, wavelength=wl)
    expect_ok(ok2, ok, "focal_to_field of field_to_focal's output")
    m = ok & ok2
    assert close(phi2[m], p0[m], 1e-9).all()
    x3, y3, _ = call(fc.field_to_focal, phi2, theta2, site=site, wavelength=wl)
    assert (close(x3[m], x[m], 1e-9) & close(y3[m], y[m], 1e-9)).all()


@FUZZ
@given(pairs(-1e4, 1e4, -1e4, 1e4), st.sampled_from(["exact", "polynomial"]))
def test_focal_to_field(cases, xy, inverse):
    cases()
    res = call(fc.focal_to_field, *xy, site="APO", wavelength="boss", inverse=inverse, raises=mismatch(*xy))
    expect_shape(res, *xy)
    if res is not None:  # 300 mm: well inside the APO field model (1.5 deg, ~330 mm)
        expect_ok(res[2], plain(*xy) & (np.hypot(*np.broadcast_arrays(*xy)) <= 300.0), "focal_to_field")


@pytest.mark.parametrize("kw,field", [
    (dict(wavelength=0.7), "wavelength"), (dict(wavelength="uv"), "wavelength"), (dict(wavelength=np.nan), "wavelength"),
    (dict(wavelength=[0.54]), "wavelength"), (dict(site="Mars"), "Mars"), (dict(site=None), "site"),
])
def test_focal_bad_context(kw, field):
    args = dict(site="APO", wavelength="boss")
    args.update(kw)
    for fn in (fc.field_to_focal, fc.focal_to_field):
        with pytest.raises(FPSError, match=field):
            fn([0.1], [10.0], **args)
    with pytest.raises(FPSError, match="inverse"):
        fc.focal_to_field([1.0], [1.0], site="APO", wavelength="boss", inverse="newton")


# ------------------------------------------------------------------------ wok


@FUZZ
@given(pairs(-400, 400, -400, 400), arrays(-720, 720, 3), st.one_of(st.floats(0.9, 1.1), BAD))
def test_focal_wok(cases, xy, pa, scale):
    cases()
    x, y = xy
    bad_scale = not (np.isfinite(scale) and scale > 0)  # a context value: raising is legitimate
    res = call(fc.focal_to_wok, x, y, position_angle=pa, scale=scale,
               raises=("scale",) + mismatch(x, y, pa) if bad_scale else mismatch(x, y, pa))
    if bad_scale:
        assert res is None, f"scale={scale!r} did not raise"
        return
    expect_shape(res, x, y, pa)
    if res is None:
        return
    xw, yw, ok = res
    sane = 0.5 <= scale <= 2.0  # beyond, x / scale may overflow (scale 1e-320): flagged, legitimately
    expect_ok(ok, plain(x, y, pa) & sane, "focal_to_wok")
    back = call(fc.wok_to_focal, xw, yw, position_angle=pa, scale=scale)
    x2, y2, ok2 = back
    expect_ok(ok2, plain(xw, yw, pa) & sane, "wok_to_focal")
    m = ok & ok2 & np.broadcast_to(np.abs(pa) < 1e6, ok.shape)
    x0, y0 = np.broadcast_to(x, ok.shape), np.broadcast_to(y, ok.shape)
    mag = np.maximum(np.abs(x0), np.abs(y0))
    assert (np.abs(x2 - x0)[m] <= 1e-9 * np.maximum(1, mag[m])).all()
    assert (np.abs(y2 - y0)[m] <= 1e-9 * np.maximum(1, mag[m])).all()


@pytest.mark.parametrize("scale", [0.0, -1.0, np.nan, np.inf, "big", None, [1.0, -1.0]])
def test_wok_bad_scale(scale):
    for fn in (fc.focal_to_wok, fc.wok_to_focal):
        with pytest.raises(FPSError, match="scale"):
            fn([1.0, 2.0], [1.0, 2.0], position_angle=0.0, scale=scale)


# ------------------------------------------------------------------------ tangent


@FUZZ
@given(pairs(-1e4, 1e4, -1e4, 1e4), st.integers(0, N_ROBOTS - 1))
def test_wok_tangent(cases, xy, k):
    cases()
    x, y = xy
    r = INST.robots
    frame = dict(origin=r.origin[k], x_hat=r.x_hat[k], y_hat=r.y_hat[k], offset=r.offset[k])
    res = call(fc.wok_to_tangent, x, y, raises=mismatch(x, y), **frame)
    expect_shape(res, x, y)
    if res is None:
        return
    xt, yt, ok = res
    expect_ok(ok, plain(x, y), "wok_to_tangent")
    x2, y2, ok2 = call(fc.tangent_to_wok, xt, yt, **frame)
    expect_ok(ok2, plain(xt, yt), "tangent_to_wok")
    m = ok & ok2
    x0, y0 = np.broadcast_to(x, ok.shape), np.broadcast_to(y, ok.shape)
    mag = np.maximum(np.abs(x0), np.abs(y0))
    assert (np.abs(x2 - x0)[m] <= 1e-9 * np.maximum(1, mag[m])).all()
    assert (np.abs(y2 - y0)[m] <= 1e-9 * np.maximum(1, mag[m])).all()


@pytest.mark.parametrize("frame,field", [
    (dict(origin=(1.0, 2.0, 3.0)), "origin"), (dict(origin="ab"), "origin"), (dict(origin=1.0), "origin"),
    (dict(x_hat=[[0, 1], [1, 0]] * 2), "broadcast"), (dict(offset=[(0, 0)] * 2), "broadcast"),
    (dict(y_hat=None), "y_hat"),
])
def test_tangent_bad_frame(frame, field):
    kw = dict(origin=(1.0, 2.0), x_hat=(0.0, -1.0), y_hat=(1.0, 0.0), offset=(0.0, 0.0))
    kw.update(frame)
    for fn in (fc.wok_to_tangent, fc.tangent_to_wok):
        with pytest.raises(FPSError, match=field):
            fn([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], **kw)


def test_tangent_degenerate_axes_flagged():
    x, y, ok = fc.tangent_to_wok([1.0], [1.0], origin=(0, 0), x_hat=(1.0, 0.0), y_hat=(1.0, 0.0))
    assert not ok.any()


# ------------------------------------------------------------------------ guide


@FUZZ
@given(pairs(-100, 100, -100, 100), st.integers(1, 4), st.integers(1, 4))
def test_tangent_guide(cases, xy, bx, by):
    cases()
    x, y = xy
    res = call(fc.tangent_to_guide, x, y, bin_x=bx, bin_y=by, raises=mismatch(x, y))
    expect_shape(res, x, y)
    if res is None:
        return
    px, py, on = res
    # inside the chip (the tangent frame's centre +- 13 mm: 2048 px of 13.5 um is +-13.824 mm)
    expect_ok(on, plain(x, y) & (np.abs(x) < 13.0) & (np.abs(y) < 13.0), "tangent_to_guide")
    x2, y2, on2 = call(fc.guide_to_tangent, px, py, bin_x=bx, bin_y=by)
    expect_ok(on2, on, "guide_to_tangent of tangent_to_guide's output")
    assert np.array_equal(on, on2 & on)
    x0, y0 = np.broadcast_to(x, on.shape), np.broadcast_to(y, on.shape)
    assert (close(x2[on], x0[on], 1e-9) & close(y2[on], y0[on], 1e-9)).all()
    # on chip means on the detector
    assert ((px[on] >= 0) & (px[on] < 2048 / bx) & (py[on] >= 0) & (py[on] < 2048 / by)).all()


@pytest.mark.parametrize("b", [0, -1, 1.5, "2", np.nan, np.inf, None])
def test_guide_bad_bins(b):
    for fn in (fc.tangent_to_guide, fc.guide_to_tangent):
        with pytest.raises(FPSError, match="bin_x"):
            fn([1.0], [1.0], bin_x=b)


# ------------------------------------------------------------------------ positioner


@FUZZ
@given(pairs(-400, 800, -200, 400), st.integers(0, N_ROBOTS - 1), st.sampled_from(["boss", "apogee", "metrology"]))
def test_positioner_tangent(cases, ab, k, fiber):
    cases()
    alpha, beta = ab
    kin = INST.robot_kinematics(int(ROBOTS[k]), fiber)
    res = call(fc.positioner_to_tangent, alpha, beta, raises=mismatch(alpha, beta), **kin)
    expect_shape(res, alpha, beta)
    if res is None:
        return
    x, y, ok = res
    b0 = np.broadcast_to(beta, ok.shape)
    assert not ok[~((b0 >= 0) & (b0 <= 180))].any(), "ok with beta outside [0, 180]"
    expect_ok(ok, plain(alpha, beta) & (b0 >= 0) & (b0 <= 180), "positioner_to_tangent")
    a2, b2, ok2 = call(fc.tangent_to_positioner, x, y, **kin)
    # (|alpha| < 1e6: at 1e308 deg, adding beta to alpha in radians is lost to rounding, so the
    # forward lands on a position no pose in range reaches)
    expect_ok(ok2, ok & plain(alpha, beta), "tangent_to_positioner of a pose's fibre position (it was reached)")
    m = ok & ok2
    x3, y3, ok3 = call(fc.positioner_to_tangent, a2, b2, **kin)
    assert ok3[m].all()
    assert (np.hypot(x3 - x, y3 - y)[m] < 1e-9).all(), "the inverse does not land on the same fibre position"


@FUZZ
@given(pairs(-1e3, 1e3, -1e3, 1e3), st.floats(-10, 10), st.floats(-20, 20), st.floats(-5, 5))
def test_tangent_to_positioner_any_arm(cases, xy, la, fx, fy):
    cases()
    x, y = xy
    res = call(fc.tangent_to_positioner, x, y, alpha_length=la, fiber_x=fx, fiber_y=fy, raises=mismatch(x, y))
    expect_shape(res, x, y)
    if res is None:
        return
    a, b, ok = res
    assert ((a[ok] >= 0) & (a[ok] < 360) & (b[ok] >= 0) & (b[ok] <= 180)).all()
    x2, y2, ok2 = call(fc.positioner_to_tangent, a, b, alpha_length=la, fiber_x=fx, fiber_y=fy)
    x0, y0 = np.broadcast_to(x, ok.shape), np.broadcast_to(y, ok.shape)
    assert (np.hypot(x2 - x0, y2 - y0)[ok] < 1e-7 * np.maximum(1, np.hypot(x0, y0)[ok])).all()


# ------------------------------------------------------------------------ Instrument.convert

FRAMES = fc.FRAMES
_RANGES = {"icrs": (-10, 370, -95, 95), "observed": (-5, 95, -10, 370), "field": (-0.2, 2.0, -10, 370),
           "focal": (-400, 400, -400, 400), "wok": (-400, 400, -400, 400), "tangent": (-30, 30, -30, 30),
           "positioner": (-10, 370, -10, 190), "guide": (-100, 2200, -100, 2200)}


@st.composite
def convert_case(draw):
    f0 = draw(st.sampled_from(FRAMES))
    f1 = draw(st.sampled_from(FRAMES))
    n = draw(st.integers(0, 6))
    lo1, hi1, lo2, hi2 = _RANGES[f0]
    a = draw(hnp.arrays(np.float64, n, elements=values(lo1, hi1)))
    b = draw(hnp.arrays(np.float64, n, elements=values(lo2, hi2)))
    kw = {}
    if "guide" in (f0, f1):
        kw["gfa"] = draw(st.one_of(st.integers(1, 6), st.sampled_from([0, 7, -1]),
                                   hnp.arrays(np.int64, n, elements=st.integers(0, 7))))
    elif draw(st.booleans()) or {"tangent", "positioner"} & {f0, f1}:
        kw["robot"] = draw(st.one_of(
            st.sampled_from(list(ROBOTS[:20]) + [0, 99999, -1]),
            st.sampled_from(["not-a-hole", "R+0C1", 1.5]),
            hnp.arrays(np.int64, draw(st.sampled_from([n, n, n + 1])),
                       elements=st.sampled_from(list(ROBOTS[:50]) + [99999]))))
        kw["fiber"] = draw(st.one_of(st.sampled_from(["boss", "apogee", "metrology", "laser"]),
                                     st.lists(st.sampled_from(["boss", "apogee", "metrology"]),
                                              min_size=n, max_size=n)))
    if draw(st.booleans()):
        kw["wavelength"] = draw(st.sampled_from(["boss", "apogee", "gfa", 0.54, 0.7, "uv", np.nan]))
    if draw(st.booleans()):
        kw["pmra"] = draw(st.one_of(values(-1e3, 1e3), hnp.arrays(np.float64, draw(st.sampled_from([n, n + 1])),
                                                                  elements=values(-1e3, 1e3))))
    if draw(st.booleans()):
        kw["observation"] = OBS
    return a, b, f0, f1, kw


_NAMES = ("frame", "robot", "gfa", "GFA", "fibre", "fiber", "wavelength", "observation", "broadcast", "pmra", "shape")
_ROBOT_CHAIN, _GFA_CHAIN = FRAMES[:7], FRAMES[:6] + ("guide",)


def _fits(value, n):
    """A per-point context value broadcasts to the points' shape (n,)."""
    return np.ndim(value) == 0 or (np.ndim(value) == 1 and len(value) in (1, n))


def context_is_bad(n, f0, f1, kw):
    """Whether a convert case carries a configuration / programmer error, the only raise
    Instrument.convert's contract allows: decided from the case itself (frames, metrology ids,
    names, shapes), never by calling a transform."""
    chain = _GFA_CHAIN if "gfa" in kw else _ROBOT_CHAIN
    if f0 not in chain or f1 not in chain:
        return True  # e.g. positioner with gfa=
    lo, hi = sorted((chain.index(f0), chain.index(f1)))
    if hi >= chain.index("tangent") and "robot" not in kw and "gfa" not in kw:
        return True
    needs_obs = lo < chain.index("field") or (lo <= chain.index("focal") and hi >= chain.index("wok"))
    if needs_obs and "observation" not in kw:
        return True
    for key, table in (("robot", INST.robots), ("gfa", INST.gfas)):
        if key in kw:
            if not _fits(kw[key], n):
                return True
            try:
                table.index(kw[key])
            except FPSError:
                return True
    fiber = kw.get("fiber", "boss")
    if isinstance(fiber, str) and fiber not in fc.FIBERS:
        return True
    wl = kw.get("wavelength")
    if wl is not None and not (isinstance(wl, str) and wl in ("boss", "apogee", "gfa")) \
            and wl not in fc.WAVELENGTHS.values():
        return True
    return not _fits(kw.get("pmra", 0.0), n)


@FUZZ
@given(convert_case())
def test_instrument_convert_any_pair(cases, case):
    cases()
    a, b, f0, f1, kw = case
    bad = context_is_bad(len(a), f0, f1, kw)
    res = call(INST.convert, a, b, from_frame=f0, to_frame=f1, raises=_NAMES if bad else (), **kw)
    if bad:
        assert res is None, f"a bad context did not raise: {f0} -> {f1}, {kw}"
        return
    assert res[0].shape == a.shape
    x, y, ok = res
    if not ok.any():
        return
    # where ok, the way back lands where we started (same direction for the sky frames)
    back = call(INST.convert, x, y, from_frame=f1, to_frame=f0, **kw)
    assert back is not None
    a2, b2, ok2 = back
    m = ok & ok2 & (np.abs(a) < 1e6) & (np.abs(b) < 1e6)  # beyond, degrees lose their precision as radians
    if f0 == "icrs" and f1 != "observed":
        return  # icrs -> ... -> icrs closes to 1 mas; covered by test_instrument.py with its own tolerance
    if f0 in ("icrs", "observed"):
        lon = (lambda u, v: (u, v)) if f0 == "icrs" else (lambda u, v: (-v, u))
        assert same_direction(*lon(a[m], b[m]), *lon(a2[m], b2[m]), 1e-6).all()
    elif f0 == "field":
        assert same_direction(b[m], 90 - a[m], b2[m], 90 - a2[m], 1e-8).all()
    elif f0 == "positioner":
        # mirrored poses reach the same fibre position: compare positions in the tangent frame
        t1 = call(INST.convert, a, b, from_frame=f0, to_frame="tangent", **kw)
        t2 = call(INST.convert, a2, b2, from_frame=f0, to_frame="tangent", **kw)
        assert (np.hypot(t1[0] - t2[0], t1[1] - t2[1])[m] < 1e-6).all()
    else:
        tol = 1e-6 if f0 == "guide" else 1e-7
        assert (close(a2[m], a[m], tol) & close(b2[m], b[m], tol)).all()


@pytest.mark.parametrize("kw,field", [
    (dict(robot=[int(ROBOTS[0])] * 2), "broadcast"), (dict(robot=int(ROBOTS[0]), fiber=["boss"] * 2), "fib"),
    (dict(robot=int(ROBOTS[0]), wavelength=[0.54] * 2), "wavelength"),
    (dict(robot=int(ROBOTS[0]), pmra=[1.0, 2.0]), "pmra"), (dict(robot=int(ROBOTS[0]), pmra="x"), "pmra"),
    (dict(robot=int(ROBOTS[0]), fiber=3), "fibre"), (dict(robot=np.nan), "robot"),
    (dict(robot=int(ROBOTS[0]), gfa=1), "robot"), (dict(robot=int(ROBOTS[0]), inverse="guess"), "inverse"),
])
def test_convert_bad_context(kw, field):
    with pytest.raises(FPSError, match=field):
        INST.convert([35.0, 35.1, 35.2], [20.0, 20.1, 20.2], from_frame="icrs", to_frame="positioner",
                     observation=OBS, **kw)


@pytest.mark.parametrize("kw,field", [
    (dict(ra=np.nan), "ra"), (dict(dec=95.0), "dec"), (dict(position_angle=np.inf), "position_angle"),
    (dict(time="soon"), "time"), (dict(time=(np.nan, 0.0)), "time"), (dict(scale=0.0), "scale"),
    (dict(humidity=-0.1), "humidity"), (dict(pressure=np.nan), "pressure"),
])
def test_observation_bad_context(kw, field):
    args = dict(ra=35.0, dec=20.0, position_angle=12.0, time=TIME)
    args.update(kw)
    with pytest.raises(FPSError, match=field):
        INST.observation(**args)


def test_instrument_unknown_site_and_wrong_metrology(tmp_path):
    with pytest.raises(FPSError, match="Mars"):
        fc.Instrument("Mars")
    lco = fc.config.config_dir() / "lco"
    with pytest.raises(fc.CalibrationError, match="LCO"):
        fc.Instrument("APO", metrology=lco)
    with pytest.raises(fc.CalibrationError, match="missing"):
        fc.Instrument("APO", metrology=tmp_path / "none")


# ------------------------------------------------------------------------ collision

CM = fc.CollisionModel(INST.metrology)


@FUZZ_SLOW
@given(st.data())
def test_collision_check(cases, data):
    cases()
    n = data.draw(st.sampled_from([N_ROBOTS, N_ROBOTS, N_ROBOTS, 0, 1, N_ROBOTS - 1, N_ROBOTS + 1]))
    base_a = data.draw(st.floats(0, 359.9))
    alpha = np.full(n, base_a)
    beta = np.full(n, 180.0)
    k = data.draw(st.lists(st.integers(0, max(n - 1, 0)), max_size=10))
    for i in k:
        if n:
            alpha[i] = data.draw(values(-10, 370))
            beta[i] = data.draw(values(-10, 190))
    scalar = data.draw(st.booleans())
    a_in = base_a if scalar else alpha
    b_in = 180.0 if scalar else beta
    try:
        rep = CM.check(a_in, b_in)
    except FPSError as exc:
        assert n != N_ROBOTS and not scalar, f"good shape refused: {exc}"
        assert "alpha" in str(exc) or "beta" in str(exc)
        return
    assert scalar or n == N_ROBOTS
    assert rep.collided.shape == rep.invalid.shape == (N_ROBOTS,)
    if not scalar:
        bad = ~(np.isfinite(alpha) & np.isfinite(beta) & (beta >= 0) & (beta <= 180))
        assert np.array_equal(rep.invalid, bad), "invalid poses not flagged as invalid"
        if bad.any():
            assert not rep.clean, "a configuration with an invalid pose was declared clean"


def test_collision_bad_arguments():
    for a, b, field in (([], [], "alpha"), (np.zeros(3), np.zeros(3), "alpha"), (np.zeros(N_ROBOTS), np.zeros(2), "beta"),
                        (["a"] * N_ROBOTS, np.zeros(N_ROBOTS), "alpha")):
        with pytest.raises(FPSError, match=field):
            CM.check(a, b)
