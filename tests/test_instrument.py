"""Instrument: any-to-any conversion, whole-chain round trips on real metrology, hand checks."""

import numpy as np
import pytest

import fps_coords as fc
from fps_coords.design import generate_design

MAS = 1 / 3.6e6
D2R = np.pi / 180
FIELDS = {"APO": dict(ra=35.0, dec=20.0, position_angle=12.0, time="2026-12-14T04:00:00"),
          "LCO": dict(ra=80.0, dec=-40.0, position_angle=-25.0, time="2026-12-14T05:00:00")}


@pytest.fixture(scope="module", params=["APO", "LCO"])
def setup(request):
    inst = fc.Instrument(request.param)
    obs = inst.observation(**FIELDS[request.param])
    return inst, obs


def test_boresight_lands_at_field_centre(setup):
    inst, obs = setup
    x, y, ok, st = inst.convert(obs.ra, obs.dec, from_frame="icrs", to_frame="wok", observation=obs,
                                wavelength="gfa", robot=inst.robots.positioner_id[0], intermediate=True)
    assert ok
    assert st["field"][0] == pytest.approx(0.0, abs=1e-9)
    assert np.hypot(x, y) < 1e-6  # mm


def test_whole_chain_icrs_positioner_icrs(setup):
    inst, obs = setup
    targets, _ = generate_design(inst, obs, seed=3)
    kw = dict(observation=obs, robot=targets["positioner_id"], fiber=targets["fiber_type"],
              pmra=targets["pmra"], pmdec=targets["pmdec"], parallax=targets["parallax"], epoch=targets["epoch"])
    alpha, beta, ok, st = inst.convert(targets["ra"], targets["dec"], from_frame="icrs", to_frame="positioner",
                                       intermediate=True, **kw)
    assert ok.all()
    ra, dec, ok2, back = inst.convert(alpha, beta, from_frame="positioner", to_frame="icrs", intermediate=True, **kw)
    assert ok2.all()
    sep = np.hypot((ra - targets["ra"]) * np.cos(targets["dec"] * D2R), dec - targets["dec"])
    assert sep.max() < 1 * MAS
    for frame in ("focal", "wok", "tangent"):
        d = np.hypot(back[frame][0] - st[frame][0], back[frame][1] - st[frame][1])
        assert d.max() < 1e-3 * 1e-3, frame  # 1 nm... well below the 1 um requirement


def test_with_proper_motion_whole_chain(setup):
    inst, obs = setup
    rng = np.random.default_rng(8)
    robot = inst.robots.positioner_id[:50]
    alpha = rng.uniform(0, 360, 50)
    beta = rng.uniform(20, 160, 50)
    motion = dict(pmra=rng.normal(0, 200, 50), pmdec=rng.normal(0, 200, 50), parallax=rng.uniform(0, 50, 50),
                  epoch=2016.0)
    ra, dec, ok = inst.convert(alpha, beta, from_frame="positioner", to_frame="icrs", observation=obs, robot=robot,
                               **motion)
    a2, b2, ok2 = inst.convert(ra, dec, from_frame="icrs", to_frame="positioner", observation=obs, robot=robot,
                               **motion)
    assert ok.all() and ok2.all()
    assert np.abs((a2 - alpha + 180) % 360 - 180).max() < 1e-6
    assert np.abs(b2 - beta).max() < 1e-6


def test_gfa_pixel_to_icrs_and_back(setup):
    inst, obs = setup
    rng = np.random.default_rng(4)
    gfa = np.repeat(inst.gfas.gfa_id, 20)
    xp, yp = rng.uniform(100, 1948, (2, len(gfa)))
    ra, dec, ok = inst.convert(xp, yp, from_frame="guide", to_frame="icrs", observation=obs, gfa=gfa)
    xp2, yp2, ok2 = inst.convert(ra, dec, from_frame="icrs", to_frame="guide", observation=obs, gfa=gfa)
    assert np.isfinite(ra).all()
    assert np.hypot(xp2 - xp, yp2 - yp).max() < 1e-3  # pixels (13.5 nm)


def test_gfa_chip_centre_via_instrument(setup):
    inst, obs = setup
    g = inst.gfas
    xp, yp, on = inst.convert(g.origin[:, 0], g.origin[:, 1], from_frame="wok", to_frame="guide", gfa=g.gfa_id)
    assert np.allclose(xp, 1024.0, atol=1e-9) and np.allclose(yp, 1024.0, atol=1e-9) and on.all()
    xp, yp, on = inst.convert(g.origin[:, 0], g.origin[:, 1], from_frame="wok", to_frame="guide", gfa=g.gfa_id,
                              bin_x=2, bin_y=2)
    assert np.allclose(xp, 512.0, atol=1e-9)


def test_robot_at_zero_puts_metrology_fibre_on_tangent_x(setup):
    inst, obs = setup
    pid = inst.robots.positioner_id[7]
    r = inst.robots
    i = r.index(pid)
    # commanded angles that cancel the measured offsets give physical (0, 0)
    x, y, ok = inst.convert(-r.alpha_offset[i] % 360, -r.beta_offset[i], from_frame="positioner",
                            to_frame="tangent", robot=pid, fiber="metrology")
    assert not ok  # commanded beta < 0 is outside the range ...
    assert x == pytest.approx(r.alpha_length[i] + r.fibers["metrology"][i][0], abs=1e-9)  # ... but placed right
    assert y == pytest.approx(0.0, abs=1e-9)


def test_apogee_fibre_in_boss_only_hole_is_flagged(setup):
    inst, obs = setup
    r = inst.robots
    boss_only = r.positioner_id[~r.has_apogee][0]
    with_ap = r.positioner_id[r.has_apogee][0]
    a, b, ok = inst.convert([12.0, 12.0], [3.0, 3.0], from_frame="tangent", to_frame="positioner",
                            robot=[boss_only, with_ap], fiber="apogee")
    assert ok.tolist() == [False, True]


def test_unreachable_and_out_of_field_flagged_not_raised(setup):
    inst, obs = setup
    pid = inst.robots.positioner_id[0]
    x0, y0 = inst.robots.origin[0]
    a, b, ok, st = inst.convert([x0 + 12.0, x0 + 40.0], [y0, y0], from_frame="wok", to_frame="positioner", robot=pid,
                                intermediate=True)
    assert ok.tolist() == [True, False] and np.isnan(a[1])
    phi, theta, ok = inst.convert(2.0 * obs.ra, obs.dec, from_frame="icrs", to_frame="focal", observation=obs,
                                  wavelength="boss")
    assert not ok


def test_configuration_errors(setup):
    inst, obs = setup
    with pytest.raises(fc.ConfigurationError, match="needs observation"):
        inst.convert(1.0, 2.0, from_frame="icrs", to_frame="focal")
    with pytest.raises(fc.ConfigurationError, match="needs robot= or gfa="):
        inst.convert(1.0, 2.0, from_frame="wok", to_frame="tangent")
    with pytest.raises(fc.ConfigurationError, match="'guide' needs gfa="):
        inst.convert(1.0, 2.0, from_frame="wok", to_frame="guide", robot=inst.robots.positioner_id[0])
    with pytest.raises(fc.ConfigurationError, match="not one of"):
        inst.convert(1.0, 2.0, from_frame="sky", to_frame="wok")
    with pytest.raises(fc.ConfigurationError, match="unknown fibre"):
        inst.convert(1.0, 2.0, from_frame="tangent", to_frame="positioner", robot=inst.robots.positioner_id[0],
                     fiber="laser")
    with pytest.raises(fc.ConfigurationError, match="dec 95"):
        inst.observation(ra=1.0, dec=95.0, position_angle=0.0, time="2026-12-14T04:00:00")


def test_empty_arrays_with_an_empty_fibre_list_convert_to_empty(setup):
    # found by the fuzz test (2026-12-22): np.vectorize of the fibre wavelengths refused size-0 input
    inst, obs = setup
    e = np.array([], float)
    a, b, ok = inst.convert(e, e, from_frame="icrs", to_frame="observed", observation=obs, fiber=[])
    assert a.shape == b.shape == ok.shape == (0,)
    a, b, ok = inst.convert(e, e, from_frame="observed", to_frame="icrs", observation=obs, fiber=np.array([], str))
    assert a.shape == (0,)
