"""Field (phi, theta) <-> focal plane (x, y mm): paper Sec. 4, Eq. 13-14 and Eq. 23.

Focal-plane coordinates are Cartesian (mm) about the field centre, +x along +RA, +y along +Dec.
The focal surface is a sphere of radius R; the focal angle phi' is an odd polynomial of the
field angle phi (Eq. 13, degrees), and x, y = R sin(pi - phi') (cos theta, sin theta) (Eq. 14).
The coefficients (Table 2) depend on site and wavelength: BOSS 0.54 um, APOGEE 1.66 um,
GFA 0.6231 um (``config/<site>/focalPlaneModel.csv``, rows ``focal``).

The inverse has two methods:

* ``inverse="exact"`` (default): Eq. 23 with the separately fitted ``field`` coefficients as
  the first guess, then Newton steps on Eq. 13 until phi reproduces phi' exactly (to ~1e-13
  deg). focal -> field -> focal then closes to < 1 nm, which the whole-chain round trips
  (ICRS -> positioner -> ICRS to 1 mas) need.
* ``inverse="polynomial"``: Eq. 23 alone, as the paper prints it and as coordio does. Its fit
  residual against Eq. 13 reaches 0.9e-6 deg (3.3 mas, 0.2 um) at APO BOSS and 1.6e-6 deg
  (5.7 mas, 0.5 um) at LCO BOSS at the field edge.

Points beyond the model's validity (``site.field_radius``: 1.5 deg APO, 1.1 deg LCO) are
returned but flagged ``ok = False``; a point at exactly the field radius is inside, both ways.
"""

import numpy as np

from ._arrays import broadcast, finite, quiet, squeeze0, wrap360
from .errors import ConfigurationError

D2R = np.pi / 180.0
R2D = 180.0 / np.pi


def _poly(c, x):
    """Odd polynomial c0 x + c1 x^3 + ... (Horner in x^2)."""
    x2 = x * x
    acc = np.zeros_like(x) + c[-1]
    for ci in c[-2::-1]:
        acc = acc * x2 + ci
    return acc * x


def _dpoly(c, x):
    x2 = x * x
    return sum((2 * i + 1) * ci * x2 ** i for i, ci in enumerate(c))


def _resolve_model(site, wavelength, nearest, model):
    if model is not None:
        return model
    from .calibration import focal_plane_model  # local: calibration imports this module's users

    return focal_plane_model(site, wavelength, nearest=nearest)


@quiet
def field_to_focal(phi, theta, *, site, wavelength, nearest=False, model=None):
    """Field (phi, theta deg) -> focal plane (x, y mm, ok); Eq. 13-14.

    ``site`` "APO"/"LCO"/Site; ``wavelength`` "boss"/"apogee"/"gfa" or um (one of 0.54, 1.66,
    0.6231; another value raises ConfigurationError unless ``nearest=True``). ``ok`` is False
    for non-finite input, phi < 0, and phi beyond the site's field radius (by more than 4 ulps:
    phi at exactly the field radius, or returned for it by :func:`focal_to_field`, is inside).
    """
    m = _resolve_model(site, wavelength, nearest, model)
    phi, theta = broadcast(phi=phi, theta=theta)
    phi_p = _poly(m.forward, phi)  # Eq. 13 (degrees)
    # Eq. 14 has sin(pi - phi'): the same value as sin(phi'), computed without the rounding of
    # pi - phi' (up to ~90 ulp of a 2 deg angle), which would move points at the field radius off it.
    r = m.radius * np.sin(phi_p * D2R)  # Eq. 14
    t = theta * D2R
    x, y = r * np.cos(t), r * np.sin(t)
    # to rounding (a few ulps): the phi that focal_to_field returns for a point at the field
    # radius maps back inside
    ok = finite(x, y) & (phi >= 0.0) & (phi <= m.field_radius * (1.0 + _EDGE_ULPS * _EPS))
    return squeeze0(x, y, ok)


@quiet
def focal_to_field(x, y, *, site, wavelength, nearest=False, inverse="exact", model=None):
    """Focal plane (x, y mm) -> field (phi, theta deg, ok); Eq. 23 (see module doc for ``inverse``).

    ``ok`` is False for non-finite input, points beyond the sphere (r > R) and points beyond the
    site's field radius (their focal angle phi' beyond Eq. 13 at the field radius, to rounding: a
    point at exactly the field radius is inside).
    """
    m = _resolve_model(site, wavelength, nearest, model)
    if inverse not in ("exact", "polynomial"):
        raise ConfigurationError(f"inverse must be 'exact' or 'polynomial', got {inverse!r}")
    x, y = broadcast(x=x, y=y)
    r = np.hypot(x, y)
    inside = r <= m.radius
    phi_p = np.arcsin(np.where(inside, r, 0.0) / m.radius) * R2D  # invert Eq. 14 (degrees)
    phi = _poly(m.inverse, phi_p)  # Eq. 23
    if inverse == "exact":
        for _ in range(4):
            phi = phi - (_poly(m.forward, phi) - phi_p) / _dpoly(m.forward, phi)
    theta = wrap360(np.arctan2(y, x) * R2D)
    phi = np.where(inside, phi, np.nan)
    # Inside the model where the point's focal angle is within that of the field radius: the
    # test is made on phi' (measured) rather than on phi (an inversion with up to ~40 ulp of
    # Newton rounding, 1e-6 deg with inverse="polynomial"), so a point at exactly the field
    # radius (field_to_focal(field_radius, ...)) is inside with either inverse.
    ok = finite(phi, theta) & (phi_p <= _edge(m) * (1.0 + _EDGE_ULPS * _EPS))
    return squeeze0(phi, theta, ok)


#: Rounding allowed on phi' at the field edge (field_to_focal at the field radius then
#: focal_to_field lands within 1 ulp of the edge's phi'; measured over every site and wavelength).
_EDGE_ULPS = 4
_EPS = np.finfo(np.float64).eps


def _edge(m):
    """phi' (deg) of the field radius: Eq. 13 at ``m.field_radius``."""
    return float(_poly(m.forward, np.float64(m.field_radius)))
