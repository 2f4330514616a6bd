"""The Fibre Viewing Camera (FVC) loop: FVC pixels <-> wok, centroid matching, the correction
of the robots and the removal of dome turbulence. Plain numpy (no rclpy).

Units: FVC pixels (px), wok mm, offsets and RMS um (named ``_um``), angles deg.

**Transform** (:class:`FVCTransform`): pixels -> wok is a similarity (scale mm/px, rotation,
optional reflection, translation) followed by a Zhao-Burge field (:mod:`fps_coords.zhaoburge`,
default the 13 terms of SDSS-V / DESI, normalised at 330 mm) evaluated at the similarity's
output:

    u = A p + t,    wok = u + sum_k c_k V_k(u / radius)

The fit (:func:`fit_transform`) takes matched (pixel, wok) pairs: the similarity by least squares
(Umeyama / orthogonal Procrustes; a reflection is found when the camera mirrors the wok),
optionally from a subset (the outer fiducials), then the ZB coefficients (mm) fitted to what the
similarity leaves, with iterative clipping of outliers. Wok -> pixels inverts the ZB step by
Newton iteration (|grad| of the field ~1e-3, so it converges in 2-3 steps; round trip < 1e-9 mm).

**Matching** (:func:`measure`): centroids are taken to the wok with the starting ``guess`` (e.g.
the nominal camera, or the previous image's transform) and matched at shrinking tolerances
(default 10, 2.5, 0.5 mm, as coordio's ``FVCTransformAPO.fit``):

1. 10 mm: every expected position (fiducials and metrology fibres) is paired with its nearest
   centroid when each is the other's nearest within the tolerance; the similarity is fitted to
   the outer fiducials (r > 310 mm) so paired.
2. 2.5 mm: the same pairing through that similarity; similarity + ZB fitted to every paired
   fiducial.
3. 0.5 mm: strict matching through that transform, the transform refitted on the fiducials so
   matched, and strict matching again. Strict: an expected position with no centroid within the
   tolerance is *dark*; one with two or more, or whose only centroid is also within the
   tolerance of another expected position, is *ambiguous* (both claimants are); a centroid
   within the tolerance of no expected position is *spurious*.

Dark and ambiguous robots get NaN measured positions. An image that cannot be fitted raises
:class:`FVCFitError`: fewer than 3 outer fiducials paired, a first similarity that leaves more
than the second tolerance, too few fiducials for the ZB terms, or fewer than half of the
fiducials in the final fit (``min_fiducial_fraction``).

**Correction** (:func:`correct`): measured metrology-fibre wok xy -> measured (alpha, beta) by the
inverse kinematics of the metrology fibre -> new commanded = commanded + gain x (expected -
measured), per arm, clipped to +-``clip_deg`` (SDSS-V / jaeger: gain 1, 15 deg), new angles kept
in alpha [0, 360], beta [0, 180]; robots whose metrology fibre is within ``dead_band_um`` of its
expected position (5 um) are not moved. Flags per robot: :class:`CorrectionFlag`.

**Turbulence** (:func:`estimate_turbulence`, :func:`remove_turbulence`): air in the dome bends the
light of every spot by a smooth field that changes from image to image (DESI: 3-8 um). Points
that did not move -- fiducials, robots not commanded since a trusted measurement -- show it as
an apparent motion, measured minus reference. A smooth field fitted to those (a Gaussian
process, the default, or a ZB fit) is evaluated at every robot and subtracted. The fiducials'
residuals after the fit are the natural references: the 13 ZB terms absorbed the low-order part
of the turbulence everywhere, and what they leave at the fiducials is what is left at the robots.
The result is only as good as the reference: with a previous *image* as reference, what remains
is that image's turbulence; with known (averaged) positions it is the turbulence of this image.

On the simulated FVC (``bench/bench_fvc.py``, 3 um centroid noise, 2.5 um correction-move error,
both sites): 50 um RMS blind -> ~4.1 um RMS (p90 ~6.3 um) after one correction; with 5 um of
turbulence ~5.8 um (p90 ~8.9) left as it is, ~4.5 um (p90 ~6.8) once removed from the fiducials.
"""

import enum
from dataclasses import dataclass

import numpy as np

from . import zhaoburge as zb
from ._arrays import as_float, quiet, scalar, wrap180
from .errors import FPSError, InputError

#: Matching tolerances (mm): rough, after the similarity, final.
DEFAULT_TOLERANCES = (10.0, 2.5, 0.5)
#: Fiducials beyond this wok radius (mm) set the first similarity (the outer ring).
OUTER_RADIUS = 310.0
#: Fiducials further than this many RMS from the fit are dropped from it (iteratively).
CLIP_SIGMA = 4.0
#: Smallest clipping threshold (um): noise-free fits are not clipped to nothing.
CLIP_FLOOR_UM = 2.0


class FVCFitError(FPSError):
    """An FVC image that cannot be fitted (too few fiducials matched at some stage)."""


def _points(name, value, *, allow_nan=True):
    arr = as_float(name, value)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(f"{name} must have shape (N, 2), got shape {arr.shape}")
    if not allow_nan and not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite")
    return arr


# =========================================================================== transform
def fit_similarity(src, dst, *, allow_reflection=True):
    """Least-squares similarity dst ~ A src + t of (N, 2) point pairs (N >= 2, finite).

    Returns ``(A, t)``: A (2, 2) = scale x orthogonal matrix (a rotation, or with
    ``allow_reflection`` a reflection when that fits better), t (2,).
    """
    src, dst = _points("src", src, allow_nan=False), _points("dst", dst, allow_nan=False)
    if src.shape != dst.shape or len(src) < 2:
        raise InputError(f"src and dst must be (N, 2) with the same N >= 2, got {src.shape}, {dst.shape}")
    ms, md = src.mean(0), dst.mean(0)
    s0, d0 = src - ms, dst - md
    var = np.mean(np.sum(s0 * s0, 1))
    if not var > 0:
        raise InputError("src points are all the same: the similarity is undetermined")
    u, sv, vt = np.linalg.svd(d0.T @ s0 / len(src))
    det = np.sign(np.linalg.det(u @ vt))
    d = np.array([1.0, 1.0 if (allow_reflection or det >= 0) else -1.0])
    rot = u @ np.diag(d) @ vt
    scale = np.sum(sv * d) / var
    a = scale * rot
    return a, md - a @ ms


@dataclass(frozen=True, eq=False)
class FVCTransform:
    """FVC pixels -> wok mm: ``wok = u + ZB(u)``, ``u = matrix @ pixel + translation``.

    ``matrix`` (2, 2) mm/px, ``translation`` (2,) mm, ``terms`` ZB term ids, ``coeffs`` (K,) mm,
    ``radius`` mm (ZB normalisation). ``rms_um``: RMS (2-D) residual of the fiducials the fit used
    (NaN for a transform not fitted), ``n_fit`` how many.
    """

    matrix: np.ndarray
    translation: np.ndarray
    terms: tuple = zb.DEFAULT_TERMS
    coeffs: np.ndarray = None
    radius: float = zb.DEFAULT_RADIUS
    rms_um: float = float("nan")
    n_fit: int = 0

    def __post_init__(self):
        m = np.asarray(self.matrix, float)
        if m.shape != (2, 2) or not np.all(np.isfinite(m)) or abs(np.linalg.det(m)) == 0:
            raise InputError(f"matrix must be a finite invertible (2, 2) array, got {self.matrix!r}")
        t = np.asarray(self.translation, float)
        if t.shape != (2,) or not np.all(np.isfinite(t)):
            raise InputError(f"translation must be finite of shape (2,), got {self.translation!r}")
        terms = zb.check_terms(self.terms)
        c = np.zeros(len(terms)) if self.coeffs is None else np.asarray(self.coeffs, float)
        if c.shape != (len(terms),):
            raise InputError(f"coeffs must have shape ({len(terms)},), got {c.shape}")
        for name, v in (("matrix", m), ("translation", t), ("coeffs", c)):
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "terms", terms)
        object.__setattr__(self, "radius", zb.check_radius(self.radius))

    @classmethod
    def from_camera(cls, *, scale, rotation=0.0, centre=(0.0, 0.0), reflect=False, **kw):
        """The similarity of a camera: ``scale`` mm/px, wok axes rotated by ``rotation`` deg from
        the pixel axes, pixel ``centre`` (px) at the wok origin, ``reflect`` if the image is
        mirrored (pixel y flipped). No ZB field unless ``coeffs`` are given."""
        s = scalar("scale", scale, positive=True)
        th = np.radians(scalar("rotation", rotation))
        rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        a = s * rot @ np.diag([1.0, -1.0 if reflect else 1.0])
        c = as_float("centre", centre)
        if c.shape != (2,):
            raise InputError(f"centre must be (x, y) px, got {centre!r}")
        return cls(a, -a @ c, **kw)

    @property
    def scale(self):
        """mm per pixel."""
        return float(np.sqrt(abs(np.linalg.det(self.matrix))))

    @property
    def reflected(self):
        return bool(np.linalg.det(self.matrix) < 0)

    @property
    def rotation(self):
        """Rotation (deg) of the wok axes from the pixel axes (after the reflection, if any)."""
        m = self.matrix @ np.diag([1.0, -1.0 if self.reflected else 1.0])
        return float(np.degrees(np.arctan2(m[1, 0], m[0, 0])))

    @quiet
    def pixels_to_wok(self, px, py):
        """FVC pixels (px, py) -> wok (x, y mm, ok); ``ok`` False where the input is not finite."""
        px, py = np.broadcast_arrays(as_float("px", px), as_float("py", py))
        m, t = self.matrix, self.translation
        ux = m[0, 0] * px + m[0, 1] * py + t[0]
        uy = m[1, 0] * px + m[1, 1] * py + t[1]
        dx, dy = zb.zb_field(ux, uy, self.coeffs, self.terms, radius=self.radius)
        x, y = ux + dx, uy + dy
        return x, y, np.isfinite(x) & np.isfinite(y)

    @quiet
    def wok_to_pixels(self, x, y, *, tolerance=1e-10, max_iterations=20):
        """Wok (x, y mm) -> FVC pixels (px, py, ok): Newton iteration on the ZB step to
        ``tolerance`` mm; ``ok`` False where the input is not finite or it did not converge."""
        x, y = np.broadcast_arrays(as_float("x", x), as_float("y", y))
        ux, uy = x.copy(), y.copy()
        done = np.zeros(x.shape, bool)
        for _ in range(int(max_iterations)):
            dx, dy = zb.zb_field(ux, uy, self.coeffs, self.terms, radius=self.radius)
            j = zb.zb_field_jacobian(ux, uy, self.coeffs, self.terms, radius=self.radius)
            fx, fy = ux + dx - x, uy + dy - y
            a, b, c, d = 1.0 + j[0, 0], j[0, 1], j[1, 0], 1.0 + j[1, 1]
            det = a * d - b * c
            sx, sy = (d * fx - b * fy) / det, (a * fy - c * fx) / det
            ux, uy = ux - sx, uy - sy
            done = np.hypot(sx, sy) < tolerance
            if np.all(done | ~np.isfinite(sx)):
                break
        inv = np.linalg.inv(self.matrix)
        vx, vy = ux - self.translation[0], uy - self.translation[1]
        px = inv[0, 0] * vx + inv[0, 1] * vy
        py = inv[1, 0] * vx + inv[1, 1] * vy
        return px, py, done & np.isfinite(px) & np.isfinite(py)


def fit_transform(pixels, wok, *, terms=zb.DEFAULT_TERMS, radius=zb.DEFAULT_RADIUS, similarity_from=None,
                  weights=None, clip_sigma=CLIP_SIGMA, max_clip=3, allow_reflection=True):
    """Fit an :class:`FVCTransform` to matched points: ``pixels`` (N, 2) px -> ``wok`` (N, 2) mm.

    ``similarity_from`` (N,) bool: the points the similarity is fitted to (default all; the
    FVC fit passes the outer fiducials); the ZB terms are fitted to all. ``weights`` (N,): 1 /
    variance for the ZB fit. Points further than ``clip_sigma`` x the RMS (and more than
    :data:`CLIP_FLOOR_UM`) from the fit are dropped and the fit redone, at most ``max_clip``
    times (``clip_sigma=None``: no clipping). Rows with non-finite values are left out.
    Returns ``(transform, used)``: ``used`` (N,) the points of the final fit.
    """
    terms = zb.check_terms(terms)
    pixels, wok = _points("pixels", pixels), _points("wok", wok)
    if pixels.shape != wok.shape:
        raise InputError(f"pixels and wok must have the same shape, got {pixels.shape}, {wok.shape}")
    use = np.all(np.isfinite(pixels), 1) & np.all(np.isfinite(wok), 1)
    sim_from = np.ones(len(use), bool) if similarity_from is None else np.asarray(similarity_from, bool)
    if sim_from.shape != use.shape:
        raise InputError(f"similarity_from must have shape ({len(use)},), got {sim_from.shape}")
    w = None if weights is None else np.broadcast_to(as_float("weights", weights), use.shape)
    for it in range(max(int(max_clip), 0) + 1):
        sim = use & sim_from
        if sim.sum() < 2:
            raise FVCFitError(f"the similarity needs >= 2 matched points, got {int(sim.sum())}")
        if 2 * use.sum() < len(terms) + 2:
            raise FVCFitError(f"the {len(terms)}-term ZB fit needs >= {(len(terms) + 3) // 2} matched points, "
                              f"got {int(use.sum())}")
        a, t = fit_similarity(pixels[sim], wok[sim], allow_reflection=allow_reflection)
        u = pixels @ a.T + t
        r = wok - u
        coeffs, rx, ry = zb.fit_zb(np.where(use, u[:, 0], np.nan), u[:, 1], r[:, 0], r[:, 1], terms,
                                   radius=radius, weights=None if w is None else np.where(use, w, 0.0))
        if clip_sigma is None or it == max_clip:
            break
        res = np.hypot(rx, ry)
        # robust RMS of 2-D Gaussian residuals: 1.2 x the median length (Rayleigh)
        rms = 1.2011 * np.nanmedian(res)
        bad = use & (res > max(clip_sigma * rms, CLIP_FLOOR_UM * 1e-3))
        if not bad.any() or 2 * (use.sum() - bad.sum()) < len(terms) + 2 or (sim & ~bad).sum() < 2:
            break
        use = use & ~bad
    res = np.hypot(rx, ry)[use]
    rms = float(np.sqrt(np.mean(res ** 2)) * 1e3)
    return FVCTransform(a, t, terms, coeffs, radius, rms, int(use.sum())), use


# =========================================================================== matching
def close_pairs(expected, centroids, tolerance):
    """Every (expected, centroid) pair closer than ``tolerance``: ``(ie, ic, d)`` index and distance
    arrays. Points are binned in cells of the tolerance, so only neighbouring cells are compared
    (linear in the number of points; non-finite points have no pairs)."""
    e_ok = np.all(np.isfinite(expected), 1)
    c_ok = np.all(np.isfinite(centroids), 1)
    empty = np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    if not e_ok.any() or not c_ok.any():
        return empty
    ei, ci = np.nonzero(e_ok)[0], np.nonzero(c_ok)[0]
    e, c = expected[ei], centroids[ci]
    lo = np.minimum(e.min(0), c.min(0))
    ecell = np.floor((e - lo) / tolerance).astype(np.int64)
    ccell = np.floor((c - lo) / tolerance).astype(np.int64)
    ny = int(max(ecell[:, 1].max(), ccell[:, 1].max())) + 3
    ckey = (ccell[:, 0] + 1) * ny + ccell[:, 1] + 1
    order = np.argsort(ckey, kind="stable")
    sorted_keys = ckey[order]
    ie, ic = [], []
    for ox in (-1, 0, 1):
        for oy in (-1, 0, 1):
            q = (ecell[:, 0] + 1 + ox) * ny + ecell[:, 1] + 1 + oy
            start, stop = np.searchsorted(sorted_keys, q, "left"), np.searchsorted(sorted_keys, q, "right")
            n = stop - start
            rows = np.repeat(np.arange(len(e)), n)
            offs = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
            ie.append(rows)
            ic.append(order[np.repeat(start, n) + offs])
    ie, ic = np.concatenate(ie), np.concatenate(ic)
    d = np.hypot(e[ie, 0] - c[ic, 0], e[ie, 1] - c[ic, 1])
    keep = d < tolerance
    return ei[ie[keep]], ci[ic[keep]], d[keep]


def _nearest(keys, d, n):
    """(n,) index into the pairs of the closest pair of each key (-1 where a key has none)."""
    best = np.full(n, -1)
    order = np.lexsort((d, keys))
    first = np.ones(len(order), bool)
    first[1:] = keys[order][1:] != keys[order][:-1]
    best[keys[order][first]] = order[first]
    return best


def match_nearest(expected, centroids, tolerance):
    """(E,) index of the centroid paired with each expected point, -1 when none: pairs are
    mutual nearest neighbours closer than ``tolerance`` (same unit as the points)."""
    ie, ic, d = close_pairs(expected, centroids, tolerance)
    out = np.full(len(expected), -1)
    if len(d) == 0:
        return out
    be, bc = _nearest(ie, d, len(expected)), _nearest(ic, d, len(centroids))
    has = be >= 0
    cand = ic[be[has]]
    mutual = bc[cand] == be[has]
    out[np.nonzero(has)[0][mutual]] = cand[mutual]
    return out


def match_strict(expected, centroids, tolerance):
    """Strict matching within ``tolerance``: ``(index, dark, ambiguous, claimed)``.

    ``index`` (E,) the centroid of each expected point (-1 when dark or ambiguous); ``dark``
    (E,) no centroid within the tolerance; ``ambiguous`` (E,) two or more centroids within it,
    or its centroid is within it of another expected point too; ``claimed`` (C,) centroids
    within the tolerance of at least one expected point (the others are spurious).
    """
    e, c = len(expected), len(centroids)
    ie, ic, _ = close_pairs(expected, centroids, tolerance)
    per_exp, per_cen = np.bincount(ie, minlength=e), np.bincount(ic, minlength=c)
    unique = (per_exp[ie] == 1) & (per_cen[ic] == 1)
    index = np.full(e, -1)
    index[ie[unique]] = ic[unique]
    return index, per_exp == 0, (per_exp > 0) & (index < 0), per_cen > 0


@dataclass(frozen=True, eq=False)
class FVCMeasurement:
    """What one FVC image measured (:func:`measure`). Robot arrays are (N,) in the order of the
    ``metrology_xy`` given, fiducial arrays (F,) in the order of ``fiducial_xy``.

    ``measured_xy`` (N, 2) wok mm (NaN when dark or ambiguous); ``offset_um`` (N,) distance from
    the expected position (um, NaN likewise); ``dark``, ``ambiguous`` (N,) flags;
    ``centroid_index`` (N,) the centroid matched (-1 if none). ``fiducial_measured_xy`` (F, 2),
    ``fiducial_dark``, ``fiducial_ambiguous``, ``fiducial_used`` (in the final fit) (F,),
    ``fiducial_residual_um`` (F, 2) measured - known (um). ``fiducial_rms_um``: RMS of the fit on
    the fiducials it used. ``spurious``: indices of centroids near no expected position.
    ``stage_rms_um``: the fit RMS after each stage. ``positioner_id`` as given (or None).
    """

    transform: FVCTransform
    positioner_id: object
    expected_xy: np.ndarray
    measured_xy: np.ndarray
    offset_um: np.ndarray
    dark: np.ndarray
    ambiguous: np.ndarray
    centroid_index: np.ndarray
    fiducial_measured_xy: np.ndarray
    fiducial_dark: np.ndarray
    fiducial_ambiguous: np.ndarray
    fiducial_used: np.ndarray
    fiducial_residual_um: np.ndarray
    fiducial_rms_um: float
    spurious: np.ndarray
    n_centroids: int
    stage_rms_um: tuple

    @property
    def counts(self):
        """Counts for logs and topics (dict of int)."""
        return dict(centroids=self.n_centroids, robots=len(self.dark), matched=int(np.isfinite(self.offset_um).sum()),
                    dark=int(self.dark.sum()), ambiguous=int(self.ambiguous.sum()),
                    fiducials=len(self.fiducial_dark), fiducials_matched=int((~self.fiducial_dark
                                                                             & ~self.fiducial_ambiguous).sum()),
                    fiducials_used=int(self.fiducial_used.sum()), spurious=len(self.spurious))


def _check_tolerances(tolerances):
    tol = as_float("tolerances", tolerances)
    if tol.ndim != 1 or len(tol) != 3 or not np.all(np.isfinite(tol)) or np.any(tol <= 0) or \
            np.any(np.diff(tol) > 0):
        raise InputError(f"tolerances must be three finite positive non-increasing distances (mm), got {tolerances!r}")
    return tol


@quiet
def measure(centroids, fiducial_xy, metrology_xy, *, guess, tolerances=DEFAULT_TOLERANCES, outer_radius=OUTER_RADIUS,
            terms=zb.DEFAULT_TERMS, radius=zb.DEFAULT_RADIUS, similarity="outer", clip_sigma=CLIP_SIGMA,
            fiducial_weights=None, min_fiducial_fraction=0.5, positioner_id=None):
    """Fit one FVC image and measure the robots (see the module docstring, "Matching").

    ``centroids`` (C, 2) px (rows with NaN ignored); ``fiducial_xy`` (F, 2) wok mm of the
    fiducials; ``metrology_xy`` (N, 2) wok mm where each robot's metrology fibre is expected
    (NaN: not expected anywhere, reported dark); ``guess`` an :class:`FVCTransform` good to a few
    mm (the nominal camera or the last fit); ``tolerances`` (mm) of the three stages;
    ``similarity`` "outer" (fiducials beyond ``outer_radius`` mm set the similarity of stages 2
    and 3) or "all"; ``fiducial_weights`` (F,) 1 / variance; ``min_fiducial_fraction``: the final
    fit must use at least that fraction of the fiducials (else FVCFitError: an aliased match of a
    symmetric ring, for one); ``positioner_id`` (N,) is only carried into the result.
    Returns an :class:`FVCMeasurement`.
    """
    cen = _points("centroids", centroids)
    fid = _points("fiducial_xy", fiducial_xy, allow_nan=False)
    met = _points("metrology_xy", metrology_xy)
    if not isinstance(guess, FVCTransform):
        raise InputError(f"guess must be an FVCTransform, got {type(guess).__name__}")
    tol = _check_tolerances(tolerances)
    if similarity not in ("outer", "all"):
        raise InputError(f"similarity must be 'outer' or 'all', got {similarity!r}")
    outer_radius = scalar("outer_radius", outer_radius)
    min_fiducial_fraction = scalar("min_fiducial_fraction", min_fiducial_fraction)
    cen = cen[np.all(np.isfinite(cen), 1)]
    nf = len(fid)
    expected = np.concatenate([fid, met])
    outer = np.hypot(fid[:, 0], fid[:, 1]) > outer_radius
    sim_from = outer if similarity == "outer" else None

    def to_wok(t):
        x, y, _ = t.pixels_to_wok(cen[:, 0], cen[:, 1])
        return np.stack([x, y], -1)

    def fiducial_pairs(idx):
        pix = np.full((nf, 2), np.nan)
        ok = idx[:nf] >= 0
        pix[ok] = cen[idx[:nf][ok]]
        return pix

    # stage 1: pair through the guess, similarity on the outer ring
    idx = match_nearest(expected, to_wok(guess), tol[0])
    pix = fiducial_pairs(idx)
    n_outer = int((outer & np.all(np.isfinite(pix), 1)).sum())
    if n_outer < 3:
        raise FVCFitError(f"only {n_outer} outer fiducials (r > {outer_radius:g} mm) matched within {tol[0]:g} mm "
                          "of the guess; need >= 3")
    good = np.all(np.isfinite(pix), 1) & outer
    a, t = fit_similarity(pix[good], fid[good])
    res = np.hypot(*(pix @ a.T + t - fid).T)
    drop = good & (res > max(4.0 * np.median(res[good]), tol[2]))  # a few wrong pairs (a fibre near a fiducial)
    if drop.any() and (good & ~drop).sum() >= 3:
        good &= ~drop
        a, t = fit_similarity(pix[good], fid[good])
        res = np.hypot(*(pix @ a.T + t - fid).T)
    rms1 = float(np.sqrt(np.mean(res[good] ** 2)))
    if not rms1 < tol[1]:
        raise FVCFitError(f"the similarity fitted to the {int(good.sum())} outer fiducials matched within "
                          f"{tol[0]:g} mm of the guess leaves {rms1:.2f} mm RMS (>= {tol[1]:g} mm): a wrong guess "
                          "or too few fiducials")
    t1 = FVCTransform(a, t, terms, None, radius)
    stage = [rms1 * 1e3]
    # stage 2: pair through the similarity, fit similarity + ZB on every paired fiducial
    idx = match_nearest(expected, to_wok(t1), tol[1])
    kw = dict(terms=terms, radius=radius, weights=fiducial_weights, clip_sigma=clip_sigma)
    sim_kw = dict(similarity_from=sim_from) if sim_from is not None and \
        (outer & (idx[:nf] >= 0)).sum() >= 3 else {}
    t2, _ = fit_transform(fiducial_pairs(idx), fid, **kw, **sim_kw)
    stage.append(t2.rms_um)
    # stage 3: strict match, refit, strict match again
    idx, _, _, _ = match_strict(expected, to_wok(t2), tol[2])
    sim_kw = dict(similarity_from=sim_from) if sim_from is not None and \
        (outer & (idx[:nf] >= 0)).sum() >= 3 else {}
    t3, used = fit_transform(fiducial_pairs(idx), fid, **kw, **sim_kw)
    stage.append(t3.rms_um)
    wok = to_wok(t3)
    idx, dark, amb, claimed = match_strict(expected, wok, tol[2])
    got = idx >= 0
    meas = np.full((len(expected), 2), np.nan)
    meas[got] = wok[idx[got]]
    used = used & got[:nf]  # a fiducial lost in the last match is not counted as used
    if used.sum() < min_fiducial_fraction * nf:
        raise FVCFitError(f"only {int(used.sum())} of {nf} fiducials matched within {tol[2]:g} mm at the end "
                          f"(< {min_fiducial_fraction:g} of them): a wrong guess, or the image is not of this wok")
    off = np.hypot(*(meas - expected).T) * 1e3
    return FVCMeasurement(
        transform=t3, positioner_id=None if positioner_id is None else np.asarray(positioner_id),
        expected_xy=met, measured_xy=meas[nf:], offset_um=off[nf:], dark=dark[nf:], ambiguous=amb[nf:],
        centroid_index=idx[nf:], fiducial_measured_xy=meas[:nf], fiducial_dark=dark[:nf],
        fiducial_ambiguous=amb[:nf], fiducial_used=used, fiducial_residual_um=(meas[:nf] - fid) * 1e3,
        fiducial_rms_um=t3.rms_um, spurious=np.nonzero(~claimed)[0], n_centroids=len(cen), stage_rms_um=tuple(stage))


# =========================================================================== correction
class CorrectionFlag(enum.IntFlag):
    """Per-robot flags of :func:`correct` (bits; 0 = corrected normally)."""

    NONE = 0
    DARK = 1  #: no centroid matched: not corrected.
    AMBIGUOUS = 2  #: centroid not attributable: not corrected.
    UNREACHABLE = 4  #: the measured position is out of the metrology fibre's reach: not corrected.
    CLIPPED = 8  #: an arm's correction was beyond +-clip_deg: clipped (or, beyond_clip="skip", not corrected).
    DEAD_BAND = 16  #: within dead_band_um of its expected position: not moved.
    EXCLUDED = 32  #: not asked to be corrected (``active`` False).
    LIMIT = 64  #: the corrected angle was outside alpha [0, 360] / beta [0, 180] and was kept at the limit.


#: Flags with which a robot is not moved.
NOT_CORRECTED = (CorrectionFlag.DARK | CorrectionFlag.AMBIGUOUS | CorrectionFlag.UNREACHABLE
                 | CorrectionFlag.DEAD_BAND | CorrectionFlag.EXCLUDED)


@dataclass(frozen=True, eq=False)
class Correction:
    """The result of :func:`correct`, arrays (N,) in the order of the robots given.

    ``alpha``, ``beta``: the new commanded angles (deg; = the commanded ones where not
    corrected); ``delta_alpha``, ``delta_beta``: what was added (deg); ``measured_alpha``,
    ``measured_beta``: from the inverse kinematics (deg, NaN if not measured or unreachable);
    ``offset_um``: metrology fibre measured - expected (um, NaN if not measured); ``flags``
    (int, :class:`CorrectionFlag` bits); ``corrected`` (bool): the robot is moved.
    """

    positioner_id: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    delta_alpha: np.ndarray
    delta_beta: np.ndarray
    measured_alpha: np.ndarray
    measured_beta: np.ndarray
    offset_um: np.ndarray
    flags: np.ndarray
    corrected: np.ndarray

    def flagged(self, flag):
        """(N,) bool: robots carrying ``flag``."""
        return (self.flags & int(flag)) != 0


@quiet
def correct(instrument, positioner_id, expected_alpha, expected_beta, measured_x, measured_y, *, commanded_alpha=None,
            commanded_beta=None, dark=None, ambiguous=None, active=None, gain=1.0, clip_deg=15.0, dead_band_um=5.0,
            beyond_clip="clip", fiber="metrology"):
    """One FVC correction of the robots ``positioner_id`` (N,) of ``instrument``.

    ``expected_alpha``, ``expected_beta`` (N,) deg: where the robots should be;
    ``commanded_alpha``, ``commanded_beta``: what they were last told (default: the expected
    angles, as after a blind move); ``measured_x``, ``measured_y`` (N,) wok mm of the ``fiber``
    (NaN: not measured); ``dark``, ``ambiguous``, ``active`` (N,) bool masks. ``gain`` (> 0),
    ``clip_deg`` (deg, per arm), ``dead_band_um`` (um, at the fibre); ``beyond_clip``: "clip"
    (apply the clipped correction, jaeger's rule) or "skip" (do not move such a robot).
    Returns a :class:`Correction`.
    """
    ids = np.asarray(positioner_id)
    n = ids.shape[0] if ids.ndim == 1 else -1
    if n < 0:
        raise InputError(f"positioner_id must be a 1-D array of robots, got shape {ids.shape}")

    def per_robot(name, v, default=None, kind=float):
        if v is None:
            return default
        arr = as_float(name, v) if kind is float else np.asarray(v, bool)
        if arr.shape != (n,):
            raise InputError(f"{name} must have shape ({n},) (one per robot), got shape {arr.shape}")
        return arr

    ea, eb = per_robot("expected_alpha", expected_alpha), per_robot("expected_beta", expected_beta)
    mx, my = per_robot("measured_x", measured_x), per_robot("measured_y", measured_y)
    ca = per_robot("commanded_alpha", commanded_alpha, ea)
    cb = per_robot("commanded_beta", commanded_beta, eb)
    false = np.zeros(n, bool)
    dark = per_robot("dark", dark, false, bool)
    amb = per_robot("ambiguous", ambiguous, false, bool)
    active = per_robot("active", active, ~false, bool)
    for name, v in (("expected_alpha", ea), ("expected_beta", eb), ("commanded_alpha", ca), ("commanded_beta", cb)):
        if not np.all(np.isfinite(v)):
            raise InputError(f"{name} must be finite")
    gain = scalar("gain", gain, positive=True)
    clip_deg = scalar("clip_deg", clip_deg, positive=True)
    dead_band_um = scalar("dead_band_um", dead_band_um)
    if dead_band_um < 0:
        raise InputError(f"dead_band_um must be >= 0, got {dead_band_um!r}")
    if beyond_clip not in ("clip", "skip"):
        raise InputError(f"beyond_clip must be 'clip' or 'skip', got {beyond_clip!r}")

    conv = dict(robot=ids, fiber=fiber)
    ex, ey, _ = instrument.convert(ea, eb, from_frame="positioner", to_frame="wok", **conv)
    ma, mb, reach = instrument.convert(mx, my, from_frame="wok", to_frame="positioner", **conv)
    seen = np.isfinite(mx) & np.isfinite(my) & ~dark & ~amb
    flags = np.zeros(n, np.int64)
    flags[dark | (~np.isfinite(mx) & ~amb)] |= CorrectionFlag.DARK
    flags[amb] |= CorrectionFlag.AMBIGUOUS
    flags[seen & ~reach] |= CorrectionFlag.UNREACHABLE
    flags[~active] |= CorrectionFlag.EXCLUDED
    off = np.where(seen, np.hypot(mx - ex, my - ey) * 1e3, np.nan)
    flags[seen & (off < dead_band_um)] |= CorrectionFlag.DEAD_BAND
    ok = seen & reach
    da = np.where(ok, gain * wrap180(ea - ma), 0.0)
    db = np.where(ok, gain * (eb - mb), 0.0)
    move = (flags & int(NOT_CORRECTED)) == 0
    big = move & ((np.abs(da) > clip_deg) | (np.abs(db) > clip_deg))
    flags[big] |= CorrectionFlag.CLIPPED
    da, db = np.clip(da, -clip_deg, clip_deg), np.clip(db, -clip_deg, clip_deg)
    if beyond_clip == "skip":
        move &= ~big
    na = np.where(move, ca + da, ca)
    nb = np.where(move, cb + db, cb)
    lim = move & ((na < 0) | (na > 360) | (nb < 0) | (nb > 180))
    flags[lim] |= CorrectionFlag.LIMIT
    na, nb = np.clip(na, 0.0, 360.0), np.clip(nb, 0.0, 180.0)
    na, nb = np.where(move, na, ca), np.where(move, nb, cb)
    return Correction(ids, na, nb, na - ca, nb - cb, np.where(ok, ma, np.nan), np.where(ok, mb, np.nan), off, flags,
                      move)


# =========================================================================== turbulence
#: Default Gaussian-process length scale (mm) and measurement noise (um, per axis: a 3 um 2-D
#: centroid noise) of the turbulence estimate. Chosen on the simulated FVC (turbulence of 100 mm
#: correlation length, bench/bench_fvc.py): 50-120 mm do about as well.
TURBULENCE_LENGTH = 80.0
TURBULENCE_NOISE_UM = 2.1


@quiet
def estimate_turbulence(x, y, dx, dy, at_x, at_y, *, method="gp", length=TURBULENCE_LENGTH,
                        noise_um=TURBULENCE_NOISE_UM, signal_um=None, terms=zb.ALL_TERMS, radius=zb.DEFAULT_RADIUS):
    """A smooth displacement field fitted to apparent motions (dx, dy) (mm) at points (x, y) (mm),
    evaluated at (at_x, at_y) (mm). Returns (fx, fy) mm at the ``at`` points.

    ``method="gp"``: Gaussian-process regression (the mean of the posterior), each component
    with a squared-exponential covariance of ``length`` mm and prior RMS ``signal_um`` per axis
    (default: from the data, sqrt(mean(d^2) - noise^2)), and white noise ``noise_um`` per axis
    (the centroid noise). ``method="zb"``: a least-squares ZB fit with ``terms`` (default all 33:
    up to 5th order) normalised at ``radius`` mm. Non-finite input points are left out.
    """
    if method not in ("gp", "zb"):
        raise InputError(f"method must be 'gp' or 'zb', got {method!r}")
    x, y, dx, dy = (as_float(n, v).ravel() for n, v in (("x", x), ("y", y), ("dx", dx), ("dy", dy)))
    if not (x.shape == y.shape == dx.shape == dy.shape):
        raise InputError(f"x, y, dx, dy must have the same length, got {x.shape}, {y.shape}, {dx.shape}, {dy.shape}")
    ax, ay = np.broadcast_arrays(as_float("at_x", at_x), as_float("at_y", at_y))
    use = np.isfinite(x) & np.isfinite(y) & np.isfinite(dx) & np.isfinite(dy)
    x, y, dx, dy = x[use], y[use], dx[use], dy[use]
    if method == "zb":
        c, _, _ = zb.fit_zb(x, y, dx, dy, terms, radius=radius)
        return zb.zb_field(ax, ay, c, terms, radius=radius)
    length = scalar("length", length, positive=True)
    noise = scalar("noise_um", noise_um) * 1e-3
    if noise < 0:
        raise InputError(f"noise_um must be >= 0, got {noise_um!r}")
    if len(x) == 0:
        raise InputError("estimate_turbulence needs at least one finite point")
    if signal_um is None:
        s2 = max(0.5 * np.mean(dx * dx + dy * dy) - noise * noise, (0.1 * noise) ** 2, 1e-12)
    else:
        s2 = (scalar("signal_um", signal_um, positive=True) * 1e-3) ** 2
    k = s2 * np.exp(-0.5 * ((x[:, None] - x[None, :]) ** 2 + (y[:, None] - y[None, :]) ** 2) / length ** 2)
    k[np.diag_indices_from(k)] += noise * noise + 1e-12 * s2
    w = np.linalg.solve(k, np.stack([dx, dy], -1))
    fx, fy = ax.ravel(), ay.ravel()
    ks = s2 * np.exp(-0.5 * ((fx[:, None] - x[None, :]) ** 2 + (fy[:, None] - y[None, :]) ** 2) / length ** 2)
    f = ks @ w
    return f[:, 0].reshape(ax.shape), f[:, 1].reshape(ax.shape)


@dataclass(frozen=True, eq=False)
class TurbulenceEstimate:
    """:func:`remove_turbulence`: ``x``, ``y`` the corrected positions (mm), ``dx``, ``dy`` the field
    removed (mm), ``n_reference`` points used, ``rms_before_um`` / ``rms_after_um`` (2-D RMS of the
    reference points' apparent motion before / after subtracting the field)."""

    x: np.ndarray
    y: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    n_reference: int
    rms_before_um: float
    rms_after_um: float


@quiet
def remove_turbulence(measured_x, measured_y, reference_measured_xy, reference_known_xy, **kw):
    """Subtract the turbulence field seen on reference points from measured positions.

    ``measured_x``, ``measured_y`` (N,) mm: positions to correct (NaN stays NaN);
    ``reference_measured_xy`` (R, 2) mm: where the points that did not move were measured in this
    image (fiducials, robots not moved), ``reference_known_xy`` (R, 2) mm: where they are (their
    metrology, or an earlier measurement); keywords as :func:`estimate_turbulence`.
    Returns a :class:`TurbulenceEstimate`.
    """
    rm = _points("reference_measured_xy", reference_measured_xy)
    rk = _points("reference_known_xy", reference_known_xy)
    if rm.shape != rk.shape:
        raise InputError(f"reference_measured_xy and reference_known_xy must have the same shape, got {rm.shape}, "
                         f"{rk.shape}")
    mx, my = np.broadcast_arrays(as_float("measured_x", measured_x), as_float("measured_y", measured_y))
    d = rm - rk
    use = np.all(np.isfinite(d), 1)
    fx, fy = estimate_turbulence(rm[:, 0], rm[:, 1], d[:, 0], d[:, 1], np.concatenate([mx.ravel(), rm[use, 0]]),
                                 np.concatenate([my.ravel(), rm[use, 1]]), **kw)
    n = mx.size
    before = np.sqrt(np.mean(np.sum(d[use] ** 2, 1))) * 1e3 if use.any() else float("nan")
    after = np.sqrt(np.mean((d[use, 0] - fx[n:]) ** 2 + (d[use, 1] - fy[n:]) ** 2)) * 1e3 if use.any() else float("nan")
    fx, fy = fx[:n].reshape(mx.shape), fy[:n].reshape(mx.shape)
    return TurbulenceEstimate(mx - fx, my - fy, fx, fy, int(use.sum()), float(before), float(after))
