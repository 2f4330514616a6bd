"""focal <-> wok (Eq. 15, operations PA sign), wok <-> tangent (Eq. 16) on real rows, tangent <-> guide (Eq. 17-18)."""

import numpy as np
import pytest

import fps_coords as fc
from fps_coords.calibration import load_metrology


def test_due_north_at_pa30_lands_30_deg_towards_minus_x():
    x, y, ok = fc.focal_to_wok(0.0, 100.0, position_angle=30.0, scale=1.0)
    assert x == pytest.approx(-50.0, abs=1e-12)
    assert y == pytest.approx(100 * np.cos(np.pi / 6), abs=1e-12)


def test_scale_divides_going_to_wok():
    x, y, _ = fc.focal_to_wok(100.0, 0.0, position_angle=0.0, scale=1.001)
    assert x == pytest.approx(100 / 1.001, abs=1e-12)
    with pytest.raises(fc.InputError, match="scale"):
        fc.focal_to_wok(1.0, 1.0, position_angle=0.0, scale=0.0)


def test_wok_round_trip():
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-330, 330, (2, 10000))
    pa = rng.uniform(-180, 180, 10000)
    xw, yw, ok = fc.focal_to_wok(x, y, position_angle=pa, scale=0.9998082)
    x2, y2, ok2 = fc.wok_to_focal(xw, yw, position_angle=pa, scale=0.9998082)
    assert np.hypot(x2 - x, y2 - y).max() < 1e-9


def test_tangent_real_apo_robot_row():
    # positionerTable.csv row 0: hole R-1C14, positioner 3, dx=0.0997247.., dy=0.1549263..
    # wokCoords.csv R-1C14: x_hat = (0, -1), y_hat = (1, 0)
    m = load_metrology("APO")
    i = m.robots.index(3)
    assert m.robots.hole_id[i] == "R-1C14"
    ox, oy = m.robots.origin[i]
    dx, dy = 0.09972470700003108, 0.15492634688402165
    assert m.robots.offset[i] == pytest.approx([dx, dy], abs=0)
    # a point 5 mm towards wok +x and 2 mm towards +y from the hole: tangent x = -2, y = 5, minus (dx, dy)
    xt, yt, ok = fc.wok_to_tangent(ox + 5.0, oy + 2.0, origin=m.robots.origin[i], x_hat=m.robots.x_hat[i],
                                   y_hat=m.robots.y_hat[i], offset=m.robots.offset[i])
    assert xt == pytest.approx(-2.0 - dx, abs=1e-12)
    assert yt == pytest.approx(5.0 - dy, abs=1e-12)


@pytest.mark.parametrize("site", ["APO", "LCO"])
def test_tangent_round_trip_every_robot_and_gfa(site):
    m = load_metrology(site)
    rng = np.random.default_rng(2)
    r = m.robots
    x, y = rng.uniform(-20, 20, (2, len(r)))
    xw, yw, _ = fc.tangent_to_wok(x, y, origin=r.origin, x_hat=r.x_hat, y_hat=r.y_hat, offset=r.offset)
    x2, y2, _ = fc.wok_to_tangent(xw, yw, origin=r.origin, x_hat=r.x_hat, y_hat=r.y_hat, offset=r.offset)
    assert np.hypot(x2 - x, y2 - y).max() < 1e-9
    g = m.gfas
    x, y = rng.uniform(-14, 14, (2, len(g.gfa_id)))
    xw, yw, _ = fc.tangent_to_wok(x, y, origin=g.origin, x_hat=g.x_hat, y_hat=g.y_hat)
    x2, y2, _ = fc.wok_to_tangent(xw, yw, origin=g.origin, x_hat=g.x_hat, y_hat=g.y_hat)
    assert np.hypot(x2 - x, y2 - y).max() < 1e-9


def test_gfa_origin_maps_to_chip_centre():
    m = load_metrology("APO")
    g = m.gfas
    i = g.index(2)
    xt, yt, _ = fc.wok_to_tangent(*g.origin[i], origin=g.origin[i], x_hat=g.x_hat[i], y_hat=g.y_hat[i])
    xp, yp, on = fc.tangent_to_guide(xt, yt)
    assert (xp, yp) == (1024.0, 1024.0) and on
    xp, yp, on = fc.tangent_to_guide(xt, yt, bin_x=2, bin_y=2)
    assert (xp, yp) == (512.0, 512.0) and on


def test_guide_hand_values_and_chip_edges():
    # 13.5 um pixels: 1 mm = 1000/13.5 px
    xp, yp, on = fc.tangent_to_guide([1.0, 13.824, -13.824], [0.0, 0.0, 0.0])
    assert xp[0] == pytest.approx(1024 + 1000 / 13.5, abs=1e-9)
    assert xp[1] == pytest.approx(2048.0, abs=1e-9) and not on[1]  # the right edge is off the chip
    assert xp[2] == pytest.approx(0.0, abs=1e-9) and on[2]  # the lower-left corner is on it
    x, y, on = fc.guide_to_tangent(0.5, 0.5)
    assert x == pytest.approx((0.5 - 1024) * 0.0135, abs=1e-12)
    rng = np.random.default_rng(4)
    xp, yp = rng.uniform(0, 1024, (2, 1000))
    x, y, _ = fc.guide_to_tangent(xp, yp, bin_x=2, bin_y=2)
    xp2, yp2, on = fc.tangent_to_guide(x, y, bin_x=2, bin_y=2)
    assert on.all() and np.abs(xp2 - xp).max() < 1e-9 and np.abs(yp2 - yp).max() < 1e-9
    with pytest.raises(fc.InputError, match="bin_x"):
        fc.tangent_to_guide(0.0, 0.0, bin_x=0)


def test_shapes_broadcast_or_fail_clearly():
    with pytest.raises(fc.InputError, match="origin"):
        fc.wok_to_tangent([1.0], [2.0], origin=(1, 2, 3), x_hat=(1, 0), y_hat=(0, 1))
    x, y, ok = fc.wok_to_tangent([1.0, np.nan], [2.0, 3.0], origin=(0, 0), x_hat=(1, 0), y_hat=(0, 1))
    assert ok.tolist() == [True, False]
