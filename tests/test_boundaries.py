"""The library at its boundaries: every robot and fibre of both woks (the shipped metrology,
config/apo and config/lco) at exact full extension and exact fold, and points at exactly the
field radius of every site and wavelength model.

A point on a boundary, within rounding, is inside: reachable / ``ok``, and it round-trips.
"""

import numpy as np
import pytest

import fps_coords as fc
from fps_coords.calibration import focal_plane_model
from fps_coords.focal import _poly

SITES = ("APO", "LCO")
FIBERS = fc.FIBERS  # metrology, apogee, boss
ALPHAS = np.array([0.0, 37.5, 90.0, 181.25, 270.0, 359.0])


def _kinematics(site, fiber):
    """Per-robot arrays (N,) of every robot of the site's wok, for one fibre."""
    r = fc.Instrument(site).robots
    fxy = r.fibers[fiber]
    return dict(alpha_length=r.alpha_length, fiber_x=fxy[:, 0], fiber_y=fxy[:, 1],
                alpha_offset=r.alpha_offset, beta_offset=r.beta_offset)


def _dalpha(a, b):
    return np.abs((a - b + 180.0) % 360.0 - 180.0)


def _check_round_trip(kin, alpha, beta, what):
    """positioner -> tangent -> positioner at commanded (alpha, beta) (N, K): reachable everywhere;
    the same pose back (< 1e-6 deg) where the physical fibre angle g is in [0, 180] deg, the same
    fibre position otherwise (the mirrored pose, see fps_coords.positioner)."""
    kin2 = {k: v[:, None] for k, v in kin.items()}
    x, y, ok = fc.positioner_to_tangent(alpha, beta, **kin2)
    assert ok.all(), f"{what}: forward not ok"
    a2, b2, reach = fc.tangent_to_positioner(x, y, **kin2)
    n_bad = int((~reach).sum())
    assert n_bad == 0, f"{what}: {n_bad} of {reach.size} poses ({100 * n_bad / reach.size:.1f} %) flagged unreachable"
    assert ((b2 >= 0.0) & (b2 <= 180.0)).all() and ((a2 >= 0.0) & (a2 < 360.0)).all()
    theta_f = np.degrees(np.arctan2(kin2["fiber_y"], kin2["fiber_x"]))
    g = beta + kin2["beta_offset"] + theta_f
    same = np.broadcast_to((g >= -1e-9) & (g <= 180.0 + 1e-9), x.shape)  # 1e-9: g's own rounding
    da, db = _dalpha(a2, alpha), np.abs(b2 - beta)
    if same.any():
        assert da[same].max() < 1e-6, f"{what}: alpha round trip {da[same].max():.3g} deg"
        assert db[same].max() < 1e-6, f"{what}: beta round trip {db[same].max():.3g} deg"
    x3, y3, ok3 = fc.positioner_to_tangent(a2, b2, **kin2)
    assert ok3.all()
    assert np.hypot(x3 - x, y3 - y).max() < 1e-9, f"{what}: the pose back does not land on the fibre position"
    return int(same.sum()), int((~same).sum())


@pytest.mark.parametrize("fiber", FIBERS)
@pytest.mark.parametrize("site", SITES)
@pytest.mark.parametrize("beta", [0.0, 180.0], ids=["beta0", "beta180-folded"])
def test_every_robot_and_fibre_at_the_commanded_beta_limits(site, fiber, beta):
    """beta = 0 (fully extended as commanded) and beta = 180 (folded: where unassigned robots park)."""
    kin = _kinematics(site, fiber)
    alpha = np.broadcast_to(ALPHAS, (len(kin["alpha_length"]), len(ALPHAS)))
    _check_round_trip(kin, alpha, np.full(alpha.shape, beta), f"{site} {fiber} beta={beta}")


@pytest.mark.parametrize("fiber", FIBERS)
@pytest.mark.parametrize("site", SITES)
@pytest.mark.parametrize("g", [0.0, 180.0], ids=["full-extension", "full-fold"])
def test_every_robot_and_fibre_at_exact_full_extension_and_fold(site, fiber, g):
    """The pose whose physical fibre angle g = beta + beta_offset + theta_F is exactly 0 (the fibre at
    l_alpha + r_F, the outer edge of the patrol annulus) or 180 deg (at |l_alpha - r_F|, the inner
    edge), for every robot where that pose has its commanded beta in [0, 180]; where it has not,
    the point is out of reach (no pose with beta in [0, 180] gets there)."""
    kin = _kinematics(site, fiber)
    theta_f = np.degrees(np.arctan2(kin["fiber_y"], kin["fiber_x"]))
    beta = g - theta_f - kin["beta_offset"]
    rows = (beta >= 0.0) & (beta <= 180.0)
    # the fibre's angle theta_F + beta_offset straddles 0 for boss and metrology (so both cases
    # occur); the APOGEE fibre's theta_F (~ +-1.5 deg) puts its limit poses on one side only
    far = np.abs(np.where(beta < 0.0, beta, beta - 180.0)) > 1e-4  # beyond the conditioning of arccos at the limit
    lim = {k: v[~rows & far] for k, v in kin.items()}
    r = np.hypot(lim["fiber_x"], lim["fiber_y"])
    edge_r = lim["alpha_length"] + r if g == 0.0 else np.abs(lim["alpha_length"] - r)
    _, _, reach = fc.tangent_to_positioner(edge_r, 0.0, **lim)
    assert not reach.any(), "a limit point reachable only with beta outside [0, 180] flagged reachable"
    if not rows.any():
        return
    kin = {k: v[rows] for k, v in kin.items()}
    alpha = np.broadcast_to(ALPHAS, (int(rows.sum()), len(ALPHAS)))
    same, _ = _check_round_trip(kin, alpha, np.broadcast_to(beta[rows][:, None], alpha.shape),
                                f"{site} {fiber} g={g}")
    assert same == alpha.size  # g in [0, 180]: the exact pose comes back


@pytest.mark.parametrize("g", [0.0, 180.0])
def test_just_beyond_the_reach_boundary_is_unreachable(g):
    """The tolerance is rounding, not reach: 1e-9 mm beyond the annulus is unreachable."""
    kin = _kinematics("APO", "boss")
    la, rf = kin["alpha_length"], np.hypot(kin["fiber_x"], kin["fiber_y"])
    r = (la + rf + 1e-9) if g == 0.0 else (np.abs(la - rf) - 1e-9)
    _, _, reach = fc.tangent_to_positioner(r, 0.0, **kin)
    assert not reach.any()
    r = (la + rf - 1e-6) if g == 0.0 else (np.abs(la - rf) + 1e-6)
    a, b, reach = fc.tangent_to_positioner(r, 0.0, **kin)
    theta_f = np.degrees(np.arctan2(kin["fiber_y"], kin["fiber_x"]))
    # reachable just inside where some pose with beta in [0, 180] gets there
    gs = np.array([g, -g])[:, None]
    in_range = ((gs - theta_f - kin["beta_offset"] >= -1e-3) & (gs - theta_f - kin["beta_offset"] <= 180 + 1e-3)).any(0)
    assert reach[in_range].all()


# ------------------------------------------------------------------------ field radius


@pytest.mark.parametrize("inverse", ["exact", "polynomial"])
@pytest.mark.parametrize("wavelength", ["boss", "apogee", "gfa"])
@pytest.mark.parametrize("site", SITES)
def test_points_at_exactly_the_field_radius(site, wavelength, inverse):
    radius = fc.get_site(site).field_radius
    theta = np.linspace(0.0, 360.0, 1441)[:-1]
    phi = np.full(theta.shape, radius)
    x, y, ok = fc.field_to_focal(phi, theta, site=site, wavelength=wavelength)
    assert ok.all()
    phi2, theta2, ok2 = fc.focal_to_field(x, y, site=site, wavelength=wavelength, inverse=inverse)
    n_bad = int((~ok2).sum())
    assert n_bad == 0, f"{n_bad} of {ok2.size} points at the field radius flagged outside the model"
    tol = 1e-12 if inverse == "exact" else 2e-6  # polynomial: Eq. 23's fit residual (module doc)
    assert np.abs(phi2 - radius).max() < tol
    assert _dalpha(theta2, theta).max() < 1e-9
    x3, y3, ok3 = fc.field_to_focal(phi2, theta2, site=site, wavelength=wavelength)
    if inverse == "exact":
        assert ok3.all()
        assert np.hypot(x3 - x, y3 - y).max() < 1e-9


@pytest.mark.parametrize("wavelength", ["boss", "apogee", "gfa"])
@pytest.mark.parametrize("site", SITES)
def test_just_beyond_the_field_radius_is_outside(site, wavelength):
    """The tolerance is rounding: 1e-9 deg (relative) beyond the field radius is outside, both ways."""
    radius = fc.get_site(site).field_radius * (1 + 1e-9)
    theta = np.linspace(0.0, 360.0, 73)
    x, y, ok = fc.field_to_focal(np.full(theta.shape, radius), theta, site=site, wavelength=wavelength)
    assert not ok.any()
    for inverse in ("exact", "polynomial"):
        _, _, ok2 = fc.focal_to_field(x, y, site=site, wavelength=wavelength, inverse=inverse)
        assert not ok2.any()


@pytest.mark.parametrize("site", SITES)
def test_convert_at_the_field_radius(site):
    """Through Instrument.convert: field -> focal -> field at exactly the field radius is ok."""
    inst = fc.Instrument(site)
    radius = inst.site.field_radius
    theta = np.linspace(0.0, 360.0, 361)[:-1]
    for wl in ("boss", "apogee", "gfa"):
        m = focal_plane_model(site, wl)
        assert float(_poly(m.forward, radius)) > 0
        x, y, ok = inst.convert(np.full(theta.shape, radius), theta, from_frame="field", to_frame="focal",
                                wavelength=wl)
        phi, th, ok2 = inst.convert(x, y, from_frame="focal", to_frame="field", wavelength=wl)
        assert ok.all() and ok2.all()
        assert np.abs(phi - radius).max() < 1e-12
