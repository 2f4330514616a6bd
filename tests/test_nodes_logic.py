"""The node logic classes without ROS (fps_coords.nodes.logic never imports rclpy)."""

import subprocess
import sys

import numpy as np
import pytest

from fps_coords import Instrument
from fps_coords.config import config_dir
from fps_coords.nodes.logic import (CameraModel, FieldLogic, GuiderModel, PointingLogic, RobotLogic, design_columns,
                                    expected_guide_pixels, fit_similarity, match_by_catalog_id, similarity_transform)
from fps_coords.sky import boresight
from fps_coords.times import jd_to_unix_ns, utc_jd
from fps_msgs_py.flags import BoresightFlags, RobotFlags, WokTargetFlags

EXAMPLE = str(config_dir() / "examples" / "apo_example.yaml")


@pytest.fixture(scope="module")
def setup():
    inst = Instrument("APO")
    field, targets, guide = design_columns(EXAMPLE)
    t = jd_to_unix_ns(*utc_jd("2026-12-14T04:00:00"))
    row = PointingLogic("APO").compute(field_id=field["field_id"], ra=field["ra"], dec=field["dec"],
                                       position_angle=field["position_angle"], time_ns=t)
    return inst, field, targets, guide, t, row


def test_logic_does_not_import_rclpy():
    code = "import sys, fps_coords.nodes, fps_coords.nodes.logic; sys.exit('rclpy' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_design_columns(setup):
    _, field, targets, guide, _, _ = setup
    assert field["field_id"] == 1 and field["site_code"] == 0
    assert len(targets["ra"]) == 500 and set(np.unique(targets["fiber_type"])) <= {0, 1}
    assert len(guide["ra"]) == 26  # guide stars of the shipped example design


def test_pointing_equals_library_and_flags():
    t = jd_to_unix_ns(*utc_jd("2026-12-14T04:00:00"))
    row = PointingLogic("APO").compute(field_id=1, ra=35.0, dec=20.0, position_angle=12.0, time_ns=t)
    b = boresight(35.0, 20.0, site="APO", time=utc_jd("2026-12-14T04:00:00"))
    assert row["alt"] == pytest.approx(b.alt, abs=1e-9) and row["flags"] == 0
    low = PointingLogic("APO", altitude_limit=80.0).compute(field_id=1, ra=35.0, dec=20.0, position_angle=0,
                                                          time_ns=t)
    assert low["flags"] == BoresightFlags.BELOW_ALT_LIMIT
    set_ = PointingLogic("APO").compute(field_id=1, ra=35.0, dec=20.0, position_angle=0, time_ns=t + 12 * 3600 * 10**9)
    assert set_["flags"] == BoresightFlags.BELOW_ALT_LIMIT | BoresightFlags.BELOW_HORIZON
    assert -180 <= set_["hour_angle"] < 180


def test_field_flags_out_of_field_and_unassigned(setup):
    inst, field, targets, _, t, row = setup
    tg = {k: np.array(v[:5], copy=True) for k, v in targets.items()}
    tg["dec"][1] = field["dec"] + 1.7  # beyond the 1.5 deg field model
    tg["ra"][1] = field["ra"]
    tg["positioner_id"][2] = -1
    tg["dec"][3] = -80.0  # below the horizon at APO
    cols = FieldLogic(inst).compute(tg, row, t)
    assert cols["flags"].tolist() == [0, WokTargetFlags.OUTSIDE_FIELD_MODEL, WokTargetFlags.UNASSIGNED,
                                      WokTargetFlags.BELOW_HORIZON, 0]
    assert np.isfinite(cols["x_wok"][[0, 1, 2, 4]]).all()


def test_field_uses_given_scale(setup):
    inst, _, targets, _, t, row = setup
    a = FieldLogic(inst).compute(targets, row, t, scale=1.0)
    b = FieldLogic(inst).compute(targets, row, t, scale=1.0001)
    np.testing.assert_allclose(b["x_wok"] * 1.0001, a["x_wok"], atol=1e-9)


def test_robot_parks_unassigned_and_flags_unreachable(setup):
    inst, _, targets, _, t, row = setup
    tg = {k: np.array(v, copy=True) for k, v in targets.items()}
    drop = np.arange(len(tg["ra"])) >= 450  # 50 robots without a target
    tg = {k: v[~drop] for k, v in tg.items()}
    wok = FieldLogic(inst).compute(tg, row, t)
    wok["x_wok"][0] += 100.0  # far out of its robot's reach
    wok["x_wok"][1] = np.nan
    status, problems = RobotLogic(inst, park_alpha=10.0, park_beta=170.0).compute(wok)
    assert problems == dict(unknown=[], duplicate=[], clean=True, collisions=[])
    assert len(status["positioner_id"]) == 500
    i = inst.robots.index(wok["positioner_id"][:2])
    assert (status["flags"][i] == RobotFlags.UNREACHABLE).all()
    assert (status["alpha"][i] == 10.0).all() and (status["beta"][i] == 170.0).all()
    assert (status["catalog_id"][i] == wok["catalog_id"][:2]).all()
    served = set(wok["positioner_id"].tolist())
    parked = np.array([p not in served for p in status["positioner_id"]])
    assert parked.sum() == 50
    assert (status["flags"][parked] == RobotFlags.UNASSIGNED_PARKED).all()
    assert (status["beta"][parked] == 170.0).all()
    good = (status["flags"] == 0)
    assert good.sum() == 448
    a, b, ok = inst.convert(wok["x_wok"][2:], wok["y_wok"][2:], from_frame="wok", to_frame="positioner",
                            robot=wok["positioner_id"][2:],
                            fiber=np.where(wok["fiber_type"][2:] == 1, "apogee", "boss"))
    k = inst.robots.index(wok["positioner_id"][2:])
    assert ok.all() and np.allclose(status["alpha"][k], a, atol=1e-12)


def test_robot_reports_unknown_and_duplicate(setup):
    inst, _, targets, _, t, row = setup
    wok = FieldLogic(inst).compute({k: v[:3] for k, v in targets.items()}, row, t)
    wok["positioner_id"] = np.array([99999, wok["positioner_id"][1], wok["positioner_id"][1]], np.int32)
    _, problems = RobotLogic(inst).compute(wok)
    assert problems["unknown"] == [99999] and problems["duplicate"] == [int(wok["positioner_id"][1])]


def test_fit_similarity_exact():
    rng = np.random.default_rng(1)
    xy = rng.uniform(-300, 300, (20, 2))
    k, rot, tx, ty, rms = fit_similarity(xy, similarity_transform(xy, 1.0002, 0.01, (0.1, -0.2)))
    assert k == pytest.approx(1.0002, abs=1e-12) and rot == pytest.approx(0.01, abs=1e-10)
    assert (tx, ty) == pytest.approx((0.1, -0.2), abs=1e-10) and rms < 1e-9


def _exposures(setup, model, camera, n, t0=0.0, dt=10.0):
    inst, _, _, guide, t, row = setup
    field = FieldLogic(inst)
    out = []
    for k in range(n):
        exp, on = expected_guide_pixels(inst, field.observation(row, t, model.applied_scale), guide)
        exp = {c: v[on] for c, v in exp.items()}
        cen = camera.centroids(field.observation(row, t, camera.true_scale), guide)
        ie, im = match_by_catalog_id(exp, cen)
        out.append(model.update(t0 + k * dt, exp["gfa_id"][ie], np.column_stack([exp["x_pix"][ie], exp["y_pix"][ie]]),
                                np.column_stack([cen["x_pix"][im], cen["y_pix"][im]]), model.applied_scale))
    return out


def test_guider_recovers_300ppm_scale_error(setup):
    inst = setup[0]
    truth = inst.site.scale * (1 + 300e-6)
    camera = CameraModel(inst, true_scale=truth, rotation=0.003, offset_x=0.02, offset_y=-0.01, noise_pix=0.05, seed=7)
    model = GuiderModel(inst, max_step_ppm=100.0)
    out = _exposures(setup, model, camera, 10)
    assert all(o["accepted"] for o in out) and out[0]["n_stars"] == len(setup[3]["ra"])
    steps = np.diff([inst.site.scale] + [o["applied_scale"] for o in out])
    assert np.all(np.abs(steps) <= 100e-6 * truth * (1 + 1e-9))  # clipped per update (100 ppm of the applied)
    assert abs(model.applied_scale / truth - 1) < 5e-6
    assert abs(out[-1]["rotation"] - 0.003) < 5e-4


def test_guider_rejects_bad_fits_and_falls_back(setup):
    inst = setup[0]
    noisy = CameraModel(inst, true_scale=inst.site.scale * (1 + 300e-6), noise_pix=20.0, seed=1)
    model = GuiderModel(inst, max_rms_mm=0.05)
    out = _exposures(setup, model, noisy, 3)
    assert not any(o["accepted"] for o in out) and model.applied_scale == inst.site.scale
    jump = CameraModel(inst, true_scale=inst.site.scale * (1 + 5000e-6), noise_pix=0.05, seed=1)
    out = _exposures(setup, model, jump, 2)
    assert not any(o["accepted"] for o in out) and model.applied_scale == inst.site.scale
    # a good history, then nothing but old fits: back to the default scale
    good = CameraModel(inst, true_scale=inst.site.scale * (1 + 200e-6), noise_pix=0.05, seed=2)
    model = GuiderModel(inst, max_age_s=100.0, min_points=3)
    _exposures(setup, model, good, 5)
    assert abs(model.applied_scale / inst.site.scale - 1 - 200e-6) < 5e-6
    for k in range(3):  # 1000 s later every fit is too old; a rejected exposure moves it back
        _exposures(setup, model, noisy, 1, t0=1000.0 + k)
    assert abs(model.applied_scale / inst.site.scale - 1) < 101e-6
    _exposures(setup, model, noisy, 2, t0=1010.0)
    assert model.applied_scale == pytest.approx(inst.site.scale, abs=1e-12)


def test_guider_holds_with_too_few_points(setup):
    inst = setup[0]
    camera = CameraModel(inst, true_scale=inst.site.scale * (1 + 300e-6), noise_pix=0.05, seed=4)
    model = GuiderModel(inst, min_points=3)
    _exposures(setup, model, camera, 2)
    assert model.applied_scale == inst.site.scale  # 2 fits < min_points: held
    _exposures(setup, model, camera, 1, t0=20.0)
    assert model.applied_scale > inst.site.scale


def test_robot_logic_resolves_deliberate_conflicts_by_priority(setup):
    """Two neighbours pointed at each other: the higher design priority keeps its target."""
    from fps_coords.collision import CollisionModel
    from fps_coords.design import default_collision_model

    inst, _, targets, _, t, row = setup
    r = inst.robots
    model = default_collision_model(inst)
    d = np.hypot(*(r.origin[:, None, :] - r.origin[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    i, j = np.unravel_index(np.argmin(d), d.shape)
    # fibres on the segment between the two alpha axes: each robot reaches 11 mm towards the other
    u = (r.origin[j] - r.origin[i]) / d[i, j]
    pts = np.array([r.origin[i] + 11.0 * u, r.origin[j] - 11.0 * u])
    wok = dict(field_id=np.full(2, 1, np.int32), catalog_id=np.array([11, 22], np.int64),
               positioner_id=r.positioner_id[[i, j]].astype(np.int32), fiber_type=np.zeros(2, np.uint8),
               priority=np.array([1, 5], np.int32), x_wok=pts[:, 0], y_wok=pts[:, 1], z_wok=np.zeros(2),
               flags=np.zeros(2, np.uint32))
    plain, _ = RobotLogic(inst).compute(wok)
    assert not model.check(plain["alpha"], plain["beta"]).clean  # the conflict is real
    status, problems = RobotLogic(inst, collisions=model).compute(wok)
    assert problems["clean"] and model.check(status["alpha"], status["beta"]).clean
    assert status["flags"][j] == 0 and status["alpha"][j] == plain["alpha"][j]  # priority 5 kept
    assert status["flags"][i] & RobotFlags.COLLISION_FALLBACK
    assert (status["alpha"][i], status["beta"][i]) == (0.0, 180.0)
    assert any(f"robot {int(r.positioner_id[i])}" in line for line in problems["collisions"])
    # refuse mode: nothing moves, and the configuration is reported as not clean
    status, problems = RobotLogic(inst, collisions=model, collision_mode="refuse").compute(wok)
    assert not problems["clean"] and status["alpha"][i] == plain["alpha"][i]
    assert isinstance(model, CollisionModel)
