"""The FVC loop (fps_coords.zhaoburge, fps_coords.fvc, fps_coords.sim.fvc): Zhao-Burge terms,
the pixels <-> wok transform, matching (dark, ambiguous, spurious), the correction (clip, dead
band) and the turbulence removal. Seeded; no ROS."""

import numpy as np
import pytest

from fps_coords import fvc
from fps_coords import zhaoburge as zb
from fps_coords.design import draw_configuration
from fps_coords.errors import FPSError, InputError
from fps_coords.fvc import CorrectionFlag, FVCFitError, FVCTransform
from fps_coords.instrument import Instrument
from fps_coords.sim.fvc import DEFAULT_DISTORTION, SimulatedFVC, angle_errors, turbulence_field


@pytest.fixture(scope="module")
def inst():
    return Instrument("APO")


def _wok(inst, alpha, beta, fiber="metrology"):
    ids = inst.robots.positioner_id
    x, y, ok = inst.convert(alpha, beta, from_frame="positioner", to_frame="wok", robot=ids, fiber=fiber)
    assert ok.all()
    return np.stack([x, y], -1)


@pytest.fixture(scope="module")
def blind(inst):
    """A configuration after a 50 um blind move: (alpha, beta, expected xy, true xy, errors)."""
    rng = np.random.default_rng(14)
    n = len(inst.robots)
    chosen, _, a, b = draw_configuration(inst, rng, fill=1.0)  # collision-free targets
    alpha, beta = np.full(n, 10.0), np.full(n, 170.0)
    alpha[chosen], beta[chosen] = a, b
    err = angle_errors(inst, inst.robots.positioner_id, alpha, beta, 50.0, rng)
    return alpha, beta, _wok(inst, alpha, beta), _wok(inst, alpha + err[0], beta + err[1]), err


def _disk_quadrature(nr=24, nt=48):
    xg, wg = np.polynomial.legendre.leggauss(nr)
    r = 0.5 * (xg + 1)
    t = np.arange(nt) * 2 * np.pi / nt
    rr, tt = np.meshgrid(r, t, indexing="ij")
    w = np.outer(0.5 * wg * r, np.full(nt, 2 * np.pi / nt))
    return rr * np.cos(tt), rr * np.sin(tt), w


# ============================================================================ Zhao-Burge
def test_zb_terms_are_orthonormal_on_the_unit_disk():
    u, v, w = _disk_quadrature()
    val = zb.zb_terms(u, v, zb.ALL_TERMS)
    gram = (np.einsum("aij,bij,ij->ab", val[:, 0], val[:, 0], w)
            + np.einsum("aij,bij,ij->ab", val[:, 1], val[:, 1], w)) / np.pi
    assert np.abs(gram - np.eye(len(zb.ALL_TERMS))).max() < 1e-12


def test_zb_closed_forms():
    u, v = np.array([0.3, -0.7, 0.0]), np.array([0.5, 0.1, -1.0])
    val = zb.zb_terms(u, v, (0, 1, 2, 27, 9))
    r2 = u * u + v * v
    np.testing.assert_allclose(val[0], [np.ones(3), np.zeros(3)], atol=1e-15)  # S2: x translation
    np.testing.assert_allclose(val[1], [np.zeros(3), np.ones(3)], atol=1e-15)  # S3
    np.testing.assert_allclose(val[2], np.sqrt(2) * np.array([u, v]), atol=1e-14)  # S4: magnification
    np.testing.assert_allclose(val[3], np.sqrt(2) * np.array([v, -u]), atol=1e-14)  # T4: rotation
    np.testing.assert_allclose(val[4], 2 * (3 * r2 - 2) * np.array([u, v]), atol=1e-13)  # S11: radial cubic
    assert [zb.term_name(t) for t in zb.DEFAULT_TERMS] == ["S2", "S3", "S4", "S5", "S6", "S7", "S8", "S11", "S22",
                                                            "T4", "T7", "T8", "T11"]


def test_zb_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    c = rng.normal(0, 0.05, len(zb.ALL_TERMS))
    x, y = rng.uniform(-300, 300, 20), rng.uniform(-300, 300, 20)
    jac = zb.zb_field_jacobian(x, y, c, zb.ALL_TERMS, radius=330.0)
    h = 1e-3
    for j, (ex, ey) in enumerate(((h, 0), (0, h))):
        px, py = zb.zb_field(x + ex, y + ey, c, zb.ALL_TERMS, radius=330.0)
        mx, my = zb.zb_field(x - ex, y - ey, c, zb.ALL_TERMS, radius=330.0)
        np.testing.assert_allclose(jac[0, j], (px - mx) / (2 * h), atol=1e-10)
        np.testing.assert_allclose(jac[1, j], (py - my) / (2 * h), atol=1e-10)


def test_zb_fit_recovers_coefficients_and_radius_normalisation():
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-300, 300, 80), rng.uniform(-300, 300, 80)
    c = rng.normal(0, 0.03, 13)
    dx, dy = zb.zb_field(x, y, c, radius=330.0)
    fit, rx, ry = zb.fit_zb(x, y, dx, dy, radius=330.0)
    np.testing.assert_allclose(fit, c, atol=1e-12)
    assert np.nanmax(np.abs(rx)) < 1e-12 and np.nanmax(np.abs(ry)) < 1e-12
    # the radius maps x to the unit disk: the same field at twice the radius is the field at half x
    a = zb.zb_field(x, y, c, radius=330.0)
    b = zb.zb_field(2 * x, 2 * y, c, radius=660.0)
    np.testing.assert_allclose(a, b, atol=1e-15)
    # a term has unit RMS over the disk: 0.01 mm of S11 is 0.01 mm RMS
    u, v, w = _disk_quadrature()
    fx, fy = zb.zb_field(330 * u, 330 * v, [0.01], (9,), radius=330.0)
    assert np.sqrt(np.sum((fx ** 2 + fy ** 2) * w) / np.pi) == pytest.approx(0.01, rel=1e-12)


def test_zb_fit_ignores_non_finite_points():
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-300, 300, 40), rng.uniform(-300, 300, 40)
    c = rng.normal(0, 0.03, 13)
    dx, dy = zb.zb_field(x, y, c)
    dx[5] = np.nan
    fit, rx, _ = zb.fit_zb(x, y, dx, dy)
    np.testing.assert_allclose(fit, c, atol=1e-12)
    assert np.isnan(rx[5])


# ============================================================================ transform
def test_round_trip_wok_pixels_wok():
    rng = np.random.default_rng(4)
    t = FVCTransform.from_camera(scale=0.12, rotation=0.7, centre=(3000, 3000), reflect=True,
                                 coeffs=rng.normal(0, 0.05, 13))
    r, a = 330 * np.sqrt(rng.uniform(size=2000)), rng.uniform(0, 2 * np.pi, 2000)
    x, y = r * np.cos(a), r * np.sin(a)
    px, py, ok = t.wok_to_pixels(x, y)
    assert ok.all()
    x2, y2, ok2 = t.pixels_to_wok(px, py)
    assert ok2.all()
    assert np.max(np.hypot(x2 - x, y2 - y)) < 1e-6
    assert t.reflected and t.scale == pytest.approx(0.12) and t.rotation == pytest.approx(0.7)
    bad = t.wok_to_pixels(np.array([np.nan, 0.0]), np.array([0.0, 0.0]))[2]
    assert bad.tolist() == [False, True]


def test_similarity_fit_recovers_scale_rotation_reflection():
    rng = np.random.default_rng(5)
    src = rng.uniform(0, 6000, (30, 2))
    for reflect in (False, True):
        truth = FVCTransform.from_camera(scale=0.1203, rotation=-1.3, centre=(2990, 3012), reflect=reflect)
        dst = np.stack(truth.pixels_to_wok(*src.T)[:2], -1)
        a, t = fvc.fit_similarity(src, dst)
        np.testing.assert_allclose(a, truth.matrix, atol=1e-12)
        np.testing.assert_allclose(t, truth.translation, atol=1e-8)


def test_recovers_injected_distortion_without_noise(inst, blind):
    _, _, expected, true, _ = blind
    cam = SimulatedFVC(seed=1, centroid_noise_um=0.0, dark_fraction=0.0, n_spurious=0)
    img = cam.image(inst.fiducials.xy, true, seed=1)
    m = fvc.measure(img.centroids, inst.fiducials.xy, expected, guess=cam.nominal)
    assert m.counts["matched"] == len(true) and m.counts["fiducials_used"] == 60
    # only the ~1 um RMS of distortion outside the 13 terms is left
    assert m.fiducial_rms_um < 2.0
    err = np.hypot(*(m.measured_xy - true).T) * 1e3
    assert np.sqrt(np.mean(err ** 2)) < 2.0 and err.max() < 5.0
    # without those terms the fit is exact but for the ZB field composed with itself (D grad D ~ 0.04 um)
    in_set = {k: v for k, v in DEFAULT_DISTORTION.items() if k in zb.DEFAULT_TERMS}
    cam = SimulatedFVC(seed=1, centroid_noise_um=0.0, dark_fraction=0.0, n_spurious=0, distortion=in_set)
    img = cam.image(inst.fiducials.xy, true, seed=1)
    m = fvc.measure(img.centroids, inst.fiducials.xy, expected, guess=cam.nominal)
    assert m.fiducial_rms_um < 0.1
    assert np.max(np.hypot(*(m.measured_xy - true).T)) * 1e3 < 0.5


def test_fit_with_noise_is_at_the_noise_level(inst, blind):
    _, _, expected, true, _ = blind
    cam = SimulatedFVC(seed=2, reflect=True)  # 3 um centroid noise, 1 % dark, 3 spurious spots
    img = cam.image(inst.fiducials.xy, true, seed=7)
    m = fvc.measure(img.centroids, inst.fiducials.xy, expected, guess=cam.nominal)
    assert m.transform.reflected
    assert 2.0 < m.fiducial_rms_um < 4.0
    assert m.stage_rms_um[0] > 10 * m.stage_rms_um[2]  # the similarity alone leaves the distortion
    ok = np.isfinite(m.offset_um)
    err = np.hypot(*(m.measured_xy[ok] - true[ok]).T) * 1e3
    assert np.sqrt(np.mean(err ** 2)) < 4.0
    np.testing.assert_array_equal(m.dark, img.dark_robot)
    assert m.counts["spurious"] == 3 and not m.ambiguous.any()
    # the offsets are measured - expected, um
    np.testing.assert_allclose(m.offset_um[ok], np.hypot(*(m.measured_xy - expected)[ok].T) * 1e3)
    # the same seeds give the same image
    np.testing.assert_array_equal(cam.image(inst.fiducials.xy, true, seed=7).centroids, img.centroids)


def test_fit_clips_a_fiducial_with_wrong_metrology(inst, blind):
    _, _, expected, true, _ = blind
    cam = SimulatedFVC(seed=3)
    fid_true = inst.fiducials.xy.copy()
    fid_true[10] += [0.08, 0.0]  # the fiducial is really 80 um from where its metrology says
    img = cam.image(fid_true, true, seed=1)
    m = fvc.measure(img.centroids, inst.fiducials.xy, expected, guess=cam.nominal)
    assert not m.fiducial_used[10] and m.fiducial_used.sum() == 59
    assert m.fiducial_residual_um[10, 0] == pytest.approx(80, abs=10)
    assert m.fiducial_rms_um < 4.0


def test_bad_guess_raises_fit_error(inst, blind):
    _, _, expected, true, _ = blind
    cam = SimulatedFVC(seed=4)
    img = cam.image(inst.fiducials.xy, true, seed=1)
    shifted = FVCTransform.from_camera(scale=0.12, rotation=0.5, centre=(3400, 3000))  # 48 mm off
    with pytest.raises(FVCFitError, match="outer fiducials"):
        fvc.measure(img.centroids, inst.fiducials.xy, expected, guess=shifted)
    # 30 deg off: part of the outer ring matches other fiducials of the ring; caught at the end
    rotated = FVCTransform.from_camera(scale=0.12, rotation=30.5, centre=(3000, 3000))
    with pytest.raises(FVCFitError, match="fiducials matched"):
        fvc.measure(img.centroids, inst.fiducials.xy, expected, guess=rotated)
    # the true camera is found from a guess a few mm off
    near = FVCTransform.from_camera(scale=0.1205, rotation=1.0, centre=(3020, 2985))
    assert fvc.measure(img.centroids, inst.fiducials.xy, expected, guess=near).fiducial_rms_um < 4.0
    assert issubclass(FVCFitError, FPSError)


# ============================================================================ matching
def test_dark_fibre_is_flagged_and_not_corrected(inst, blind):
    alpha, beta, expected, true, _ = blind
    cam = SimulatedFVC(seed=5, dark_fraction=0.0)
    forced = np.zeros(len(true), bool)
    forced[[17, 333]] = True
    img = cam.image(inst.fiducials.xy, true, seed=1, dark=forced)
    m = fvc.measure(img.centroids, inst.fiducials.xy, expected, guess=cam.nominal)
    assert np.nonzero(m.dark)[0].tolist() == [17, 333]
    assert np.isnan(m.measured_xy[[17, 333]]).all() and np.isnan(m.offset_um[[17, 333]]).all()
    c = fvc.correct(inst, inst.robots.positioner_id, alpha, beta, *m.measured_xy.T, dark=m.dark,
                    ambiguous=m.ambiguous)
    assert c.flagged(CorrectionFlag.DARK).tolist() == m.dark.tolist()
    assert not c.corrected[[17, 333]].any()
    np.testing.assert_array_equal(c.alpha[[17, 333]], alpha[[17, 333]])
    np.testing.assert_array_equal(c.beta[[17, 333]], beta[[17, 333]])
    assert c.corrected.sum() >= len(true) - 2 - 30  # the rest is corrected (bar the dead band)


def test_ambiguous_two_expected_positions_claim_one_spot(inst, blind):
    _, _, expected, true, _ = blind
    cam = SimulatedFVC(seed=6, dark_fraction=0.0, n_spurious=0)
    img = cam.image(inst.fiducials.xy, true, seed=1)
    exp = expected.copy()
    exp[41] = true[40] + [0.2, -0.1]  # robot 41 is expected right next to robot 40's spot
    m = fvc.measure(img.centroids, inst.fiducials.xy, exp, guess=cam.nominal)
    assert m.ambiguous[40] and m.ambiguous[41]
    assert not m.dark[40] and not m.dark[41]
    assert np.isnan(m.measured_xy[[40, 41]]).all()
    assert m.ambiguous.sum() == 2
    assert m.counts["spurious"] == 1  # robot 41's own spot is near nothing expected
    c = fvc.correct(inst, inst.robots.positioner_id, *blind[:2], *m.measured_xy.T, dark=m.dark,
                    ambiguous=m.ambiguous)
    assert c.flagged(CorrectionFlag.AMBIGUOUS)[[40, 41]].all() and not c.corrected[[40, 41]].any()


def test_ambiguous_two_spots_within_tolerance_of_one_robot(inst, blind):
    _, _, expected, true, _ = blind
    cam = SimulatedFVC(seed=7, dark_fraction=0.0, n_spurious=0)
    img = cam.image(inst.fiducials.xy, true, seed=1)
    k = int(np.nonzero((img.kind == 1) & (img.source == 99))[0][0])
    extra = img.centroids[k] + [2.0, 1.0]  # px: 0.27 mm away
    m = fvc.measure(np.vstack([img.centroids, extra]), inst.fiducials.xy, expected, guess=cam.nominal)
    assert m.ambiguous[99] and m.ambiguous.sum() == 1 and np.isnan(m.offset_um[99])


def test_match_strict_and_nearest_small_cases():
    exp = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [np.nan, 0.0]])
    cen = np.array([[0.1, 0.0], [10.0, 0.3], [10.0, -0.3], [50.0, 0.0]])
    idx, dark, amb, claimed = fvc.match_strict(exp, cen, 0.5)
    assert idx.tolist() == [0, -1, -1, -1]
    assert dark.tolist() == [False, False, True, True] and amb.tolist() == [False, True, False, False]
    assert claimed.tolist() == [True, True, True, False]
    assert fvc.match_nearest(exp, cen, 0.5).tolist()[:3] in ([0, 1, -1], [0, 2, -1])


# ============================================================================ correction
def _measured_at(inst, alpha, beta):
    return _wok(inst, alpha, beta).T


def test_correction_is_exact_and_respects_dead_band(inst, blind):
    alpha, beta, expected, _, _ = blind
    ids = inst.robots.positioner_id
    da = np.zeros(len(ids))
    db = np.zeros(len(ids))
    da[0], db[0] = 0.1, -0.2  # tens of um off
    mx, my = _measured_at(inst, alpha + da, beta + db)
    # robot 1: 3 um off (inside the 5 um dead band); robot 2: 7 um off (outside)
    mx[1] += 0.003
    mx[2] += 0.007
    c = fvc.correct(inst, ids, alpha, beta, mx, my)
    assert c.corrected[0] and c.delta_alpha[0] == pytest.approx(-0.1, abs=1e-9)
    assert c.delta_beta[0] == pytest.approx(0.2, abs=1e-9)
    assert c.flagged(CorrectionFlag.DEAD_BAND)[1] and not c.corrected[1]
    assert c.alpha[1] == alpha[1] and c.beta[1] == beta[1]
    assert c.corrected[2] and c.offset_um[2] == pytest.approx(7.0, abs=1e-6)
    # every robot exactly where expected is in the dead band
    assert c.flagged(CorrectionFlag.DEAD_BAND)[3:].all() and not c.corrected[3:].any()
    # the corrected command brings the fibre back when the robot keeps its offset
    x, y, _ = inst.convert(c.alpha[0] + da[0], c.beta[0] + db[0], from_frame="positioner", to_frame="wok",
                           robot=ids[0], fiber="metrology")
    assert np.hypot(x - expected[0, 0], y - expected[0, 1]) < 1e-9
    # commanded angles other than the expected ones: the correction is added to them
    c2 = fvc.correct(inst, ids, alpha, beta, mx, my, commanded_alpha=alpha + 1.0, commanded_beta=beta)
    assert c2.alpha[0] == pytest.approx(alpha[0] + 1.0 - 0.1, abs=1e-9)


def test_robot_beyond_the_clip_is_flagged_and_clipped(inst, blind):
    alpha, beta, _, _, _ = blind
    ids = inst.robots.positioner_id
    off = np.zeros(len(ids))
    off[5] = 20.0  # alpha 20 deg from where it should be
    mx, my = _measured_at(inst, alpha + off, beta)
    c = fvc.correct(inst, ids, alpha, beta, mx, my)
    assert c.flagged(CorrectionFlag.CLIPPED).tolist() == (off > 0).tolist()
    assert c.corrected[5] and c.delta_alpha[5] == pytest.approx(-15.0)
    assert abs(c.delta_beta[5]) < 1e-9
    c = fvc.correct(inst, ids, alpha, beta, mx, my, beyond_clip="skip")
    assert c.flagged(CorrectionFlag.CLIPPED)[5] and not c.corrected[5] and c.alpha[5] == alpha[5]
    c = fvc.correct(inst, ids, alpha, beta, mx, my, clip_deg=25.0)
    assert not c.flagged(CorrectionFlag.CLIPPED).any() and c.delta_alpha[5] == pytest.approx(-20.0, abs=1e-9)
    # gain 0.5 halves the correction
    c = fvc.correct(inst, ids, alpha, beta, mx, my, clip_deg=25.0, gain=0.5)
    assert c.delta_alpha[5] == pytest.approx(-10.0, abs=1e-9)


def test_unreachable_excluded_and_limits(inst, blind):
    alpha, beta, _, _, _ = blind
    ids = inst.robots.positioner_id
    mx, my = _measured_at(inst, alpha, beta)
    mx[7], my[7] = inst.robots.origin[7] + [25.0, 0.0]  # beyond the arms' reach
    mx[8] += 0.05
    active = np.ones(len(ids), bool)
    active[8] = False
    c = fvc.correct(inst, ids, alpha, beta, mx, my, active=active)
    assert c.flagged(CorrectionFlag.UNREACHABLE)[7] and not c.corrected[7] and np.isnan(c.measured_alpha[7])
    assert c.flagged(CorrectionFlag.EXCLUDED)[8] and not c.corrected[8] and c.offset_um[8] == pytest.approx(50, 1e-6)
    # a correction past beta = 180 stays at the limit
    b = beta.copy()
    b[9] = 179.9
    mx, my = _measured_at(inst, alpha, b - np.where(np.arange(len(ids)) == 9, 0.5, 0.0))
    c = fvc.correct(inst, ids, alpha, b, mx, my)
    assert c.flagged(CorrectionFlag.LIMIT)[9] and c.beta[9] == 180.0


def test_one_correction_in_the_simulation(inst, blind):
    alpha, beta, expected, true, err = blind
    ids = inst.robots.positioner_id
    cam = SimulatedFVC(seed=8)
    img = cam.image(inst.fiducials.xy, true, seed=1)
    m = fvc.measure(img.centroids, inst.fiducials.xy, expected, guess=cam.nominal)
    c = fvc.correct(inst, ids, alpha, beta, *m.measured_xy.T, dark=m.dark, ambiguous=m.ambiguous)
    eta = angle_errors(inst, ids, c.alpha, c.beta, 2.5, np.random.default_rng(9))
    after = _wok(inst, np.where(c.corrected, c.alpha + err[0] + eta[0], alpha + err[0]),
                 np.where(c.corrected, c.beta + err[1] + eta[1], beta + err[1]))
    sel = np.isfinite(m.offset_um)
    blind_err = np.hypot(*(true - expected)[sel].T) * 1e3
    after_err = np.hypot(*(after - expected)[sel].T) * 1e3
    assert 40 < np.sqrt(np.mean(blind_err ** 2)) < 60
    assert np.sqrt(np.mean(after_err ** 2)) < 5.0 and np.percentile(after_err, 90) < 8.0
    # the second image, fitted from the first one's transform, sees it too
    m2 = fvc.measure(cam.image(inst.fiducials.xy, after, seed=2).centroids, inst.fiducials.xy, expected,
                     guess=m.transform)
    assert np.nanpercentile(m2.offset_um[sel], 90) < 12.0


# ============================================================================ turbulence
def test_turbulence_recovered_on_a_synthetic_field():
    rng = np.random.default_rng(10)
    field = turbulence_field(rng, 5.0, 100.0)
    r, a = 320 * np.sqrt(rng.uniform(size=700)), rng.uniform(0, 2 * np.pi, 700)
    x, y = r * np.cos(a), r * np.sin(a)
    tx, ty = field(x, y)
    assert np.sqrt(np.mean(tx ** 2 + ty ** 2)) * 1e3 == pytest.approx(5.0, rel=0.25)
    ref, at = slice(0, 200), slice(200, None)  # 200 stationary points, 500 robots
    noise = rng.normal(0, 1.5e-3, (2, 200))
    fx, fy = fvc.estimate_turbulence(x[ref], y[ref], tx[ref] + noise[0], ty[ref] + noise[1], x[at], y[at])
    truth_rms = np.sqrt(np.mean(tx[at] ** 2 + ty[at] ** 2)) * 1e3
    miss = np.sqrt(np.mean((fx - tx[at]) ** 2 + (fy - ty[at]) ** 2)) * 1e3
    assert miss < 0.4 * truth_rms and miss < 2.0
    # the ZB method on a low-order field is exact without noise
    c = rng.normal(0, 0.003, 13)
    dx, dy = zb.zb_field(x, y, c)
    fx, fy = fvc.estimate_turbulence(x[ref], y[ref], dx[ref], dy[ref], x[at], y[at], method="zb",
                                     terms=zb.DEFAULT_TERMS)
    assert np.max(np.hypot(fx - dx[at], fy - dy[at])) < 1e-12


def test_turbulence_removed_from_a_simulated_image(inst, blind):
    _, _, expected, true, _ = blind
    cam = SimulatedFVC(seed=11, turbulence_um=5.0)
    img = cam.image(inst.fiducials.xy, true, seed=1)
    assert img.turbulence is not None
    m = fvc.measure(img.centroids, inst.fiducials.xy, expected, guess=cam.nominal)
    used = m.fiducial_used
    t = fvc.remove_turbulence(*m.measured_xy.T, m.fiducial_measured_xy[used], inst.fiducials.xy[used])
    ok = np.isfinite(m.offset_um)
    before = np.sqrt(np.mean(np.sum((m.measured_xy - true)[ok] ** 2, 1))) * 1e3
    after = np.sqrt(np.mean((t.x - true[:, 0])[ok] ** 2 + (t.y - true[:, 1])[ok] ** 2)) * 1e3
    assert after < before - 0.5 and t.n_reference == used.sum()
    assert t.rms_after_um < t.rms_before_um
    assert np.isnan(t.x[m.dark]).all()
    # a new image has a new field
    img2 = cam.image(inst.fiducials.xy, true, seed=2)
    assert not np.allclose(img2.turbulence_at(100.0, 0.0), img.turbulence_at(100.0, 0.0))


# ============================================================================ input errors
def test_invalid_input_raises_input_error_naming_the_argument(inst, blind):
    alpha, beta, expected, true, _ = blind
    ids = inst.robots.positioner_id
    fid = inst.fiducials.xy
    cam = SimulatedFVC(seed=12)
    cen = cam.image(fid, true, seed=1).centroids
    cases = [
        (lambda: fvc.measure(cen[:, :1], fid, expected, guess=cam.nominal), "centroids"),
        (lambda: fvc.measure(cen, fid, expected[:, :1], guess=cam.nominal), "metrology_xy"),
        (lambda: fvc.measure(cen, fid, expected, guess=None), "guess"),
        (lambda: fvc.measure(cen, fid, expected, guess=cam.nominal, tolerances=(0.5, 2.5, 10)), "tolerances"),
        (lambda: fvc.measure(cen, fid, expected, guess=cam.nominal, similarity="inner"), "similarity"),
        (lambda: fvc.correct(inst, ids, alpha, beta, *expected.T, gain=-1.0), "gain"),
        (lambda: fvc.correct(inst, ids, alpha, beta, *expected.T, clip_deg=0.0), "clip_deg"),
        (lambda: fvc.correct(inst, ids, alpha, beta, *expected.T, dead_band_um=-1.0), "dead_band_um"),
        (lambda: fvc.correct(inst, ids, alpha[:3], beta, *expected.T), "expected_alpha"),
        (lambda: fvc.correct(inst, ids, alpha, beta, *expected.T, beyond_clip="ignore"), "beyond_clip"),
        (lambda: fvc.estimate_turbulence([0.0], [0.0], [0.0], [0.0], 0.0, 0.0, method="spline"), "method"),
        (lambda: fvc.remove_turbulence(expected[:, 0], expected[:, 1], fid, fid[:5]), "reference_known_xy"),
        (lambda: zb.zb_field(0.1, 0.1, [0.1, 0.2], (0, 40)), "terms"),
        (lambda: zb.zb_field(0.1, 0.1, [0.1, 0.2], (0,)), "coeffs"),
        (lambda: zb.zb_field(0.1, 0.1, [0.1], (0,), radius=0.0), "radius"),
        (lambda: zb.fit_zb([1.0, 2.0], [1.0, 2.0], [0.0, 0.0], [0.0, 0.0]), "fit_zb needs"),
        (lambda: FVCTransform.from_camera(scale=0.0), "scale"),
        (lambda: SimulatedFVC(dark_fraction=2.0), "dark_fraction"),
        (lambda: SimulatedFVC(centroid_noise_um=-3.0), "centroid_noise_um"),
        (lambda: cam.image(fid, true[:, :1]), "metrology_xy"),
        (lambda: angle_errors(inst, ids, alpha, beta, -1.0, np.random.default_rng(0)), "rms_um"),
    ]
    for call, name in cases:
        with pytest.raises(InputError, match=name):
            call()
