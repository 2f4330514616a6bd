"""observed <-> field (Eq. 1-12) and field <-> focal plane (Eq. 13-14, 23): hand values and round trips."""

import numpy as np
import pytest

import fps_coords as fc

D2R = np.pi / 180


def test_field_hand_value_q0_points_to_zenith():
    # Boresight due south at alt 45, q = 0: a target 1 deg higher is phi = 1, theta = 90 (Eq. 3-12 by hand).
    phi, theta, ok = fc.observed_to_field(46.0, 180.0, boresight_alt=45.0, boresight_az=180.0, parallactic_angle=0.0)
    assert ok
    assert phi == pytest.approx(1.0, abs=1e-12)
    assert theta == pytest.approx(90.0, abs=1e-10)


def test_field_parallactic_angle_rotates_theta_by_minus_q():
    phi, theta, _ = fc.observed_to_field(46.0, 180.0, boresight_alt=45.0, boresight_az=180.0, parallactic_angle=30.0)
    assert phi == pytest.approx(1.0, abs=1e-12)
    assert theta == pytest.approx(60.0, abs=1e-10)


def test_boresight_is_field_centre():
    phi, theta, ok = fc.observed_to_field(63.2, 121.7, boresight_alt=63.2, boresight_az=121.7, parallactic_angle=-41.0)
    assert phi == pytest.approx(0.0, abs=1e-12)


def test_field_round_trip():
    rng = np.random.default_rng(5)
    phi = rng.uniform(0, 1.5, 5000)
    theta = rng.uniform(0, 360, 5000)
    kw = dict(boresight_alt=55.0, boresight_az=250.0, parallactic_angle=37.0)
    alt, az, ok = fc.field_to_observed(phi, theta, **kw)
    phi2, theta2, ok2 = fc.observed_to_field(alt, az, **kw)
    assert ok.all() and ok2.all()
    # compare as vectors on the sphere (theta is ill-defined at phi = 0)
    d = np.hypot(phi2 * np.cos(theta2 * D2R) - phi * np.cos(theta * D2R),
                 phi2 * np.sin(theta2 * D2R) - phi * np.sin(theta * D2R))
    assert d.max() < 1e-10  # deg


def test_focal_hand_value_apo_boss():
    # Table 2, APO 0.54 um: phi' = sum(c) at phi = 1 deg; x = R sin(pi - phi')
    c = [1.36580, 6.09425e-03, 6.54926e-04, 2.62176e-05, -2.27106e-05]
    phi_p = sum(c)
    x, y, ok = fc.field_to_focal(1.0, 0.0, site="APO", wavelength="boss")
    assert ok
    assert x == pytest.approx(9208 * np.sin(np.pi - phi_p * D2R), abs=1e-9)
    assert y == pytest.approx(0.0, abs=1e-12)
    x, y, ok = fc.field_to_focal(0.5, 90.0, site="LCO", wavelength=1.66)
    c = [2.11890, 1.40826e-02, 1.27996e-04, 6.99967e-05, 0]
    phi_p = sum(ci * 0.5 ** (2 * i + 1) for i, ci in enumerate(c))
    assert y == pytest.approx(8905 * np.sin(phi_p * D2R), abs=1e-9)
    assert x == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("site,limit", [("APO", 1.5), ("LCO", 1.1)])
@pytest.mark.parametrize("wl", ["boss", "apogee", "gfa"])
def test_focal_round_trip_exact_below_nanometre(site, limit, wl):
    rng = np.random.default_rng(9)
    phi = rng.uniform(0, limit, 5000)
    theta = rng.uniform(0, 360, 5000)
    x, y, ok = fc.field_to_focal(phi, theta, site=site, wavelength=wl)
    assert ok.all()
    phi2, theta2, ok2 = fc.focal_to_field(x, y, site=site, wavelength=wl)
    x2, y2, _ = fc.field_to_focal(phi2, theta2, site=site, wavelength=wl)
    assert np.hypot(x2 - x, y2 - y).max() < 1e-6  # mm
    assert np.abs(phi2 - phi).max() < 1e-11


def test_focal_polynomial_inverse_is_eq23_and_close():
    x, y, _ = fc.field_to_focal(1.4, 30.0, site="APO", wavelength="boss")
    r = np.hypot(x, y)
    phi_p = np.arcsin(r / 9208) / D2R
    c = [7.32171e-01, -1.74740e-03, -9.28511e-05, 1.80969e-06, 6.48944e-07]
    eq23 = sum(ci * phi_p ** (2 * i + 1) for i, ci in enumerate(c))
    phi, theta, ok = fc.focal_to_field(x, y, site="APO", wavelength="boss", inverse="polynomial")
    assert phi == pytest.approx(eq23, abs=1e-13)
    assert abs(phi - 1.4) < 1e-6  # the fit residual documented in fps_coords.focal


def test_focal_flags_outside_model():
    x, y, ok = fc.field_to_focal([1.49, 1.51, np.nan], 0.0, site="APO", wavelength="boss")
    assert ok.tolist() == [True, False, False]
    assert np.isfinite(x[1])  # computed, but flagged
    x, y, ok = fc.field_to_focal([1.09, 1.11], 0.0, site="LCO", wavelength="boss")
    assert ok.tolist() == [True, False]
    phi, theta, ok = fc.focal_to_field([1e5], [0.0], site="APO", wavelength="boss")
    assert not ok[0] and np.isnan(phi[0])


def test_focal_unknown_wavelength():
    with pytest.raises(fc.ConfigurationError, match="no focal-plane model"):
        fc.field_to_focal(1.0, 0.0, site="APO", wavelength=0.7)
    x, y, ok = fc.field_to_focal(1.0, 0.0, site="APO", wavelength=0.63, nearest=True)
    x_gfa, _, _ = fc.field_to_focal(1.0, 0.0, site="APO", wavelength="gfa")
    assert x == x_gfa
    with pytest.raises(fc.ConfigurationError, match="inverse"):
        fc.focal_to_field(1.0, 0.0, site="APO", wavelength="gfa", inverse="newton")
