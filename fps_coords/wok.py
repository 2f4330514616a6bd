"""Focal plane <-> wok (x, y mm): paper Sec. 5, Eq. 15, with the position-angle sign used in operations.

The position angle ``position_angle`` (deg) is the astronomical one: measured from North
through East to the wok +y axis. With focal +x = +RA and +y = +Dec:

    x_wok = (x cos PA - y sin PA) / scale
    y_wok = (x sin PA + y cos PA) / scale

This is the convention of the SDSS-V operations software. Eq. 15 as printed in the paper has
the opposite sign of PA (its matrix is the transpose of this one); we follow operations, so a
target due North of the field centre at PA = 30 deg lands 30 deg from wok +y towards -x.
``scale`` divides going to the wok (a scale > 1 means the sky image is larger than nominal,
so the same sky lands closer to the wok centre). Defaults per site: APO 0.9998082,
LCO 0.9999588 (``config/sites.yaml``), refined through the night by guider feedback.
"""

import numpy as np

from ._arrays import broadcast, finite, quiet, squeeze0
from .errors import InputError

D2R = np.pi / 180.0


def _check_scale(scale):
    try:
        s = np.asarray(scale, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"scale must be a number, got {scale!r}") from None
    if np.any(~np.isfinite(s)) or np.any(s <= 0):
        raise InputError(f"scale must be finite and > 0, got {scale!r}")
    return s


@quiet
def focal_to_wok(x, y, *, position_angle, scale):
    """Focal plane (x, y mm) -> wok (x, y mm, ok): rotate by PA (deg), divide by ``scale``."""
    x, y, pa = broadcast(x=x, y=y, position_angle=position_angle)
    s = _check_scale(scale)
    c, sn = np.cos(pa * D2R), np.sin(pa * D2R)
    xw = (x * c - y * sn) / s
    yw = (x * sn + y * c) / s
    return squeeze0(xw, yw, finite(xw, yw))


@quiet
def wok_to_focal(x, y, *, position_angle, scale):
    """Wok (x, y mm) -> focal plane (x, y mm, ok); the inverse of :func:`focal_to_wok`."""
    x, y, pa = broadcast(x=x, y=y, position_angle=position_angle)
    s = _check_scale(scale)
    c, sn = np.cos(pa * D2R), np.sin(pa * D2R)
    xf = (x * c + y * sn) * s
    yf = (-x * sn + y * c) * s
    return squeeze0(xf, yf, finite(xf, yf))
