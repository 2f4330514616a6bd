"""positioner <-> tangent (Eq. 19-21) and the closed-form inverse: hand values, real rows, reach edges."""

import numpy as np
import pytest

import fps_coords as fc
from fps_coords.calibration import load_metrology


def _kin(m, idx, fiber):
    r = m.robots
    f = r.fibers[fiber][idx]
    return dict(alpha_length=r.alpha_length[idx], fiber_x=f[..., 0], fiber_y=f[..., 1],
                alpha_offset=r.alpha_offset[idx], beta_offset=r.beta_offset[idx])


def test_zero_pose_puts_metrology_fibre_on_x_axis():
    m = load_metrology("APO")
    i = m.robots.index(3)  # row 0 of positionerTable.csv
    la, mx = 7.39101267553251, 14.253911258464832
    x, y, ok = fc.positioner_to_tangent(0.0, 0.0, alpha_length=la, fiber_x=mx, fiber_y=0.0)
    assert (x, y) == (pytest.approx(la + mx, abs=1e-12), pytest.approx(0.0, abs=1e-12))
    kw = _kin(m, i, "metrology")
    kw.update(alpha_offset=0.0, beta_offset=0.0)
    x, y, ok = fc.positioner_to_tangent(0.0, 0.0, **kw)
    assert x == pytest.approx(la + mx, abs=1e-12) and ok


def test_offsets_add_to_commanded_angles():
    m = load_metrology("APO")
    i = m.robots.index(3)
    ao, bo = 0.9080522368072312, 0.4870595085199679
    kw = _kin(m, i, "boss")
    x, y, _ = fc.positioner_to_tangent(10.0, 20.0, **kw)
    kw0 = dict(kw, alpha_offset=0.0, beta_offset=0.0)
    x0, y0, _ = fc.positioner_to_tangent(10.0 + ao, 20.0 + bo, **kw0)
    assert (x, y) == (pytest.approx(x0, abs=1e-12), pytest.approx(y0, abs=1e-12))


def test_hand_value_right_angle():
    # alpha 90, beta 90, fibre on the beta x axis: alpha arm up (0, la), beta arm pointing -x
    x, y, _ = fc.positioner_to_tangent(90.0, 90.0, alpha_length=7.4, fiber_x=15.0, fiber_y=0.0)
    assert x == pytest.approx(-15.0, abs=1e-12) and y == pytest.approx(7.4, abs=1e-12)
    a, b, ok = fc.tangent_to_positioner(-15.0, 7.4, alpha_length=7.4, fiber_x=15.0, fiber_y=0.0)
    assert ok and a == pytest.approx(90.0, abs=1e-9) and b == pytest.approx(90.0, abs=1e-9)


@pytest.mark.parametrize("site", ["APO", "LCO"])
@pytest.mark.parametrize("fiber", ["metrology", "apogee", "boss"])
def test_round_trip_every_robot(site, fiber):
    m = load_metrology(site)
    n = len(m.robots)
    idx = np.arange(n)
    rng = np.random.default_rng(12)
    kw = _kin(m, idx, fiber)
    theta_f = np.degrees(np.arctan2(kw["fiber_y"], kw["fiber_x"]))
    alpha = rng.uniform(0, 360, (20, n))
    # stay clear (0.01 deg) of the mirrored-pose zones documented in fps_coords.positioner
    g_lo = np.maximum(0.0, -(theta_f + kw["beta_offset"])) + 0.01
    g_hi = np.minimum(180.0, 180.0 - (theta_f + kw["beta_offset"])) - 0.01
    beta = rng.uniform(g_lo, g_hi, (20, n))
    x, y, ok = fc.positioner_to_tangent(alpha, beta, **kw)
    assert ok.all()
    a2, b2, reach = fc.tangent_to_positioner(x, y, **kw)
    assert reach.all()
    assert np.abs((a2 - alpha + 180) % 360 - 180).max() < 1e-6
    assert np.abs(b2 - beta).max() < 1e-6
    assert ((a2 >= 0) & (a2 < 360)).all() and ((b2 >= 0) & (b2 <= 180)).all()


def test_mirrored_zone_still_reaches_the_same_point():
    m = load_metrology("APO")
    i = m.robots.index(3)
    kw = _kin(m, i, "boss")  # theta_F = atan2(-0.36, 14.91) = -1.39 deg, beta offset 0.49
    x, y, ok = fc.positioner_to_tangent(40.0, 0.3, **kw)  # g = 0.3 + 0.49 - 1.39 < 0
    a2, b2, reach = fc.tangent_to_positioner(x, y, **kw)
    assert reach and b2 != pytest.approx(0.3, abs=1e-3)  # the other pose ...
    x2, y2, _ = fc.positioner_to_tangent(a2, b2, **kw)
    assert np.hypot(x2 - x, y2 - y) < 1e-9  # ... puts the fibre on the same spot


def test_reachability_at_patrol_annulus_edges():
    la, fx, fy = 7.4, 15.0, 0.0
    rmax, rmin = la + fx, fx - la
    eps = 1e-7
    r = np.array([rmin - eps, rmin + eps, 10.0, rmax - eps, rmax + eps, 0.0, 40.0])
    a, b, reach = fc.tangent_to_positioner(r, np.zeros_like(r), alpha_length=la, fiber_x=fx, fiber_y=fy)
    assert reach.tolist() == [False, True, True, True, False, False, False]
    assert np.isnan(a[[0, 4, 5, 6]]).all() and np.isnan(b[[0, 4, 5, 6]]).all()
    expect = np.degrees(np.arccos((r[[1, 3]] ** 2 - la ** 2 - fx ** 2) / (2 * la * fx)))
    assert b[[1, 3]] == pytest.approx(expect, abs=1e-9)  # nearly folded (~180) and nearly straight (~0)
    assert b[1] > 179.9 and b[3] < 0.1


def test_apogee_fibre_cannot_fully_extend():
    # theta_F > 0: full extension needs beta = -theta_F < 0, out of the commanded range
    la, fx, fy = 7.4, 14.9, 0.38
    rf = np.hypot(fx, fy)
    a, b, reach = fc.tangent_to_positioner(la + rf - 1e-9, 0.0, alpha_length=la, fiber_x=fx, fiber_y=fy)
    assert not reach


def test_nan_input_is_unreachable_not_an_error():
    a, b, reach = fc.tangent_to_positioner([np.nan, 15.0], [0.0, np.inf], alpha_length=7.4, fiber_x=15.0, fiber_y=0.0)
    assert not reach.any()
    x, y, ok = fc.positioner_to_tangent(10.0, [-1.0, 181.0, 90.0], alpha_length=7.4, fiber_x=15.0, fiber_y=0.0)
    assert ok.tolist() == [False, False, True]
