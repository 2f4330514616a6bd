"""A simulated Fibre Viewing Camera: back-lit fiducials and metrology fibres -> centroids in FVC
pixels, with the truth that made them. Plain numpy, seeded (no rclpy).

The true mapping of a wok point w (mm) to the sensor, per image:

    w' = w + D(w) + shift + T(w),      pixel = A^-1 (w' - t)

* ``A``, ``t``: the camera's similarity: ``pixel_scale`` (mm/px) x (1 + ``scale_error``), rotation
  ``rotation`` + ``rotation_error`` (deg), optional mirror (``reflect``), the wok centre at pixel
  ``centre``. :attr:`SimulatedFVC.nominal` is the camera *as designed* (without the errors): the
  starting guess a fit gets. Defaults: 0.12 mm/px on a 6000 x 6000 sensor (720 mm: the 650 mm
  wok fits), 0.2 % scale error, 0.1 deg rotation error.
* ``D``: a static Zhao-Burge distortion (:data:`DEFAULT_DISTORTION`, mm at radius 330 mm): a
  radial cubic of ~0.12 mm at the wok edge plus coma, astigmatism, curl terms, ~0.2 mm at the
  edge in all; and ~1 um RMS of terms *outside* the 13-term fit set (trefoil and higher), so
  the fit cannot be perfect.
* ``shift``: a flexure shift drawn per image, ``flexure_mm`` RMS per axis (0.3 mm).
* ``T``: optional dome turbulence, new every image: the gradient of a Gaussian random field with
  a squared-exponential covariance of length ``turbulence_length`` (100 mm; 64 random Fourier
  modes), scaled to ``turbulence_um`` 2-D RMS over the wok (0: off). Air bends light by the
  gradient of the optical path, so the field is curl-free, as DESI models it.

Then centroid noise, ``centroid_noise_um`` 2-D RMS at the wok (3 um, i.e. 2.1 um per axis), a
fraction ``dark_fraction`` of the metrology fibres (and ``dark_fiducial_fraction`` of the
fiducials) give no spot, ``n_spurious`` spots appear uniformly over the wok (r < 320 mm), spots
off the sensor are lost, and the centroids are shuffled (a detector does not know what it sees).

:func:`angle_errors` draws the (alpha, beta) errors of a move whose fibre error has a given RMS
(the blind move's 50 um, or a small correction move's few um), the way
:class:`fps_coords.sim.fps.SimulatedFPS` does.
"""

from dataclasses import dataclass

import numpy as np

from .. import zhaoburge as zb
from .._arrays import as_float
from ..errors import InputError
from ..fvc import FVCTransform
from .fps import angle_errors  # noqa: F401 -- the move-error model, shared with SimulatedFPS

#: Static FVC distortion (ZB term id: coefficient mm, radius 330 mm). In the 13-term set: S4 S5
#: S6 S7 S8 S11 S22 T7 T8 T11; outside it (not fittable, ~1 um RMS): S9 S10 S12 S13 S16 T12.
DEFAULT_DISTORTION = {2: 0.040, 3: 0.010, 4: -0.015, 5: 0.020, 6: -0.010, 9: 0.060, 20: -0.015, 28: 0.005,
                      29: -0.004, 30: 0.006,
                      7: 0.0006, 8: -0.0004, 10: 0.0004, 11: -0.0003, 14: 0.0003, 31: 0.0003}
SENSOR_PIXELS = 6000
_N_MODES = 64


def _polar_grid(radius, n_r=12, n_t=48):
    r = radius * np.sqrt((np.arange(n_r) + 0.5) / n_r)
    t = np.arange(n_t) * 2 * np.pi / n_t
    rr, tt = np.meshgrid(r, t, indexing="ij")
    return (rr * np.cos(tt)).ravel(), (rr * np.sin(tt)).ravel()


@dataclass(frozen=True, eq=False)
class TurbulenceField:
    """One image's turbulence: curl-free displacement (mm) = ``amplitude`` x grad of
    sum_m cos(k_m . w + phase_m); :meth:`__call__` evaluates it at wok points (mm)."""

    k: np.ndarray  # (M, 2) 1/mm
    phase: np.ndarray  # (M,)
    amplitude: float  # mm^2

    def __call__(self, x, y):
        x, y = np.broadcast_arrays(as_float("x", x), as_float("y", y))
        arg = x[..., None] * self.k[:, 0] + y[..., None] * self.k[:, 1] + self.phase
        s = np.sin(arg)
        return -self.amplitude * (s @ self.k[:, 0]), -self.amplitude * (s @ self.k[:, 1])


def turbulence_field(rng, rms_um, length, radius=325.0):
    """A random :class:`TurbulenceField` of ``rms_um`` 2-D RMS over the disk of ``radius`` mm
    (or None when ``rms_um`` is 0), correlation length ``length`` mm."""
    if rms_um == 0:
        return None
    k = rng.standard_normal((_N_MODES, 2)) / length
    phase = rng.uniform(0, 2 * np.pi, _N_MODES)
    f = TurbulenceField(k, phase, 1.0)
    gx, gy = _polar_grid(radius)
    dx, dy = f(gx, gy)
    rms = np.sqrt(np.mean(dx * dx + dy * dy))
    return TurbulenceField(k, phase, rms_um * 1e-3 / rms)


@dataclass(frozen=True, eq=False)
class FVCImage:
    """One simulated image. ``centroids`` (C, 2) px; per centroid ``kind`` (0 fiducial, 1 metrology
    fibre, 2 spurious), ``source`` (index in the fiducial / robot list given, -1 if spurious) and
    ``true_xy`` (C, 2) wok mm of what made it; ``dark_robot`` (N,), ``dark_fiducial`` (F,) bool
    (no spot); ``shift`` (2,) mm the flexure shift; ``turbulence`` the field (or None)."""

    centroids: np.ndarray
    kind: np.ndarray
    source: np.ndarray
    true_xy: np.ndarray
    dark_robot: np.ndarray
    dark_fiducial: np.ndarray
    shift: np.ndarray
    turbulence: object

    def turbulence_at(self, x, y):
        """The turbulence displacement (dx, dy) mm of this image at wok (x, y) mm (0 when off)."""
        x, y = np.broadcast_arrays(as_float("x", x), as_float("y", y))
        if self.turbulence is None:
            return np.zeros(x.shape), np.zeros(x.shape)
        return self.turbulence(x, y)


def _nonneg(name, value, upper=None):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(v) or v < 0 or (upper is not None and v > upper):
        raise InputError(f"{name} must be finite and in [0, {upper if upper is not None else 'inf'}], got {value!r}")
    return v


class SimulatedFVC:
    """The FVC of one wok (see the module docstring for the model and its defaults).

    ``seed`` seeds every image together with the image's own seed. ``distortion``: {ZB term id:
    mm} at ``radius`` mm. Lengths mm, angles deg, noise and turbulence um (2-D RMS).
    """

    def __init__(self, *, seed=0, pixel_scale=0.12, rotation=0.5, centre=(SENSOR_PIXELS / 2, SENSOR_PIXELS / 2),
                 reflect=False, scale_error=2e-3, rotation_error=0.1, distortion=None, radius=zb.DEFAULT_RADIUS,
                 flexure_mm=0.3, centroid_noise_um=3.0, dark_fraction=0.01, dark_fiducial_fraction=0.0,
                 n_spurious=3, turbulence_um=0.0, turbulence_length=100.0, sensor=SENSOR_PIXELS):
        self.seed = int(seed)
        self.nominal = FVCTransform.from_camera(scale=pixel_scale, rotation=rotation, centre=centre, reflect=reflect)
        self.camera = FVCTransform.from_camera(scale=pixel_scale * (1 + float(scale_error)),
                                               rotation=float(rotation) + float(rotation_error), centre=centre,
                                               reflect=reflect)
        dist = DEFAULT_DISTORTION if distortion is None else dict(distortion)
        self.terms = zb.check_terms(tuple(dist))
        self.coeffs = as_float("distortion", [dist[t] for t in self.terms])
        self.radius = zb.check_radius(radius)
        self.flexure_mm = _nonneg("flexure_mm", flexure_mm)
        self.centroid_noise_um = _nonneg("centroid_noise_um", centroid_noise_um)
        self.dark_fraction = _nonneg("dark_fraction", dark_fraction, 1.0)
        self.dark_fiducial_fraction = _nonneg("dark_fiducial_fraction", dark_fiducial_fraction, 1.0)
        self.n_spurious = int(_nonneg("n_spurious", n_spurious))
        self.turbulence_um = _nonneg("turbulence_um", turbulence_um)
        self.turbulence_length = _nonneg("turbulence_length", turbulence_length)
        if self.turbulence_um and not self.turbulence_length:
            raise InputError("turbulence_length must be > 0 mm when turbulence_um > 0")
        self.sensor = int(sensor)

    def distortion(self, x, y):
        """The static distortion D (dx, dy) mm at wok (x, y) mm."""
        return zb.zb_field(x, y, self.coeffs, self.terms, radius=self.radius)

    def wok_to_pixels(self, x, y, *, shift=(0.0, 0.0), turbulence=None):
        """True wok (x, y) mm -> noiseless pixels (px, py) through the camera with ``shift`` (mm)
        and an optional :class:`TurbulenceField`."""
        x, y = np.broadcast_arrays(as_float("x", x), as_float("y", y))
        dx, dy = self.distortion(x, y)
        wx, wy = x + dx + shift[0], y + dy + shift[1]
        if turbulence is not None:
            tx, ty = turbulence(x, y)
            wx, wy = wx + tx, wy + ty
        px, py, _ = self.camera.wok_to_pixels(wx, wy)
        return px, py

    def image(self, fiducial_xy, metrology_xy, seed=0, *, dark=None):
        """One image of fiducials at ``fiducial_xy`` (F, 2) and metrology fibres at ``metrology_xy``
        (N, 2) (true wok mm; NaN rows give no spot). ``seed``: this image's seed; ``dark`` (N,)
        bool: robots forced dark (besides the random ``dark_fraction``). Returns an :class:`FVCImage`."""
        fid = as_float("fiducial_xy", fiducial_xy)
        met = as_float("metrology_xy", metrology_xy)
        for name, v in (("fiducial_xy", fid), ("metrology_xy", met)):
            if v.ndim != 2 or v.shape[1] != 2:
                raise InputError(f"{name} must have shape (N, 2), got shape {v.shape}")
        rng = np.random.default_rng([self.seed, int(seed)])
        nf, nr = len(fid), len(met)
        dark_r = rng.uniform(size=nr) < self.dark_fraction
        if dark is not None:
            d = np.asarray(dark, bool)
            if d.shape != (nr,):
                raise InputError(f"dark must have shape ({nr},), got shape {d.shape}")
            dark_r |= d
        dark_f = rng.uniform(size=nf) < self.dark_fiducial_fraction
        shift = rng.standard_normal(2) * self.flexure_mm
        turb = turbulence_field(rng, self.turbulence_um, self.turbulence_length) if self.turbulence_um else None
        r = 320.0 * np.sqrt(rng.uniform(size=self.n_spurious))
        t = rng.uniform(0, 2 * np.pi, self.n_spurious)
        spur = np.stack([r * np.cos(t), r * np.sin(t)], -1)
        true = np.concatenate([fid, met, spur])
        kind = np.concatenate([np.zeros(nf, int), np.ones(nr, int), np.full(self.n_spurious, 2)])
        source = np.concatenate([np.arange(nf), np.arange(nr), np.full(self.n_spurious, -1)])
        lit = np.concatenate([~dark_f, ~dark_r, np.ones(self.n_spurious, bool)]) & np.all(np.isfinite(true), 1)
        px, py = self.wok_to_pixels(true[:, 0], true[:, 1], shift=shift, turbulence=turb)
        sigma = self.centroid_noise_um * 1e-3 / np.sqrt(2) / self.camera.scale  # px per axis
        noise = rng.standard_normal((len(true), 2)) * sigma
        cen = np.stack([px, py], -1) + noise
        lit &= np.all((cen >= 0) & (cen < self.sensor), 1)
        order = rng.permutation(np.nonzero(lit)[0])
        return FVCImage(cen[order], kind[order], source[order], true[order], dark_r, dark_f, shift, turb)
