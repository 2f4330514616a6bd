"""Tangent (x, y mm) <-> guide CCD pixels: paper Sec. 7, Eq. 17-18.

The GFA CCDs are 2048 x 2048 with 13.5 um pixels. Pixel coordinates have their origin at the
lower-left corner of the lower-left pixel (so the centre of that pixel is (0.5, 0.5) unbinned),
and the tangent origin (chip centre) is pixel (1024, 1024) unbinned, (512, 512) at bin 2.
``bin_x`` / ``bin_y`` are the column / row bin factors (positive integers).
"""

import numpy as np

from ._arrays import broadcast, finite, quiet, squeeze0
from .errors import InputError

CCD_PIXELS = 2048
PIXEL_SIZE_UM = 13.5
_PIX_PER_MM = 1000.0 / PIXEL_SIZE_UM


def _bins(bin_x, bin_y):
    out = []
    for name, b in (("bin_x", bin_x), ("bin_y", bin_y)):
        if not (isinstance(b, (int, np.integer)) or (isinstance(b, float) and b.is_integer())) or b < 1:
            raise InputError(f"{name} must be a positive integer bin factor, got {b!r}")
        out.append(int(b))
    return out


@quiet
def tangent_to_guide(x, y, *, bin_x=1, bin_y=1):
    """Tangent (x, y mm) -> guide CCD (x_pix, y_pix, on_chip); Eq. 17-18.

    ``on_chip`` is True where the point falls on the detector, 0 <= pix < 2048 / bin.
    """
    bx, by = _bins(bin_x, bin_y)
    x, y = broadcast(x=x, y=y)
    xp = (_PIX_PER_MM * x + CCD_PIXELS / 2) / bx
    yp = (_PIX_PER_MM * y + CCD_PIXELS / 2) / by
    on = finite(xp, yp) & (xp >= 0) & (xp < CCD_PIXELS / bx) & (yp >= 0) & (yp < CCD_PIXELS / by)
    return squeeze0(xp, yp, on)


@quiet
def guide_to_tangent(x_pix, y_pix, *, bin_x=1, bin_y=1):
    """Guide CCD (x_pix, y_pix) -> tangent (x, y mm, on_chip); the inverse of Eq. 17-18."""
    bx, by = _bins(bin_x, bin_y)
    xp, yp = broadcast(x_pix=x_pix, y_pix=y_pix)
    x = (xp * bx - CCD_PIXELS / 2) / _PIX_PER_MM
    y = (yp * by - CCD_PIXELS / 2) / _PIX_PER_MM
    on = finite(x, y) & (xp >= 0) & (xp < CCD_PIXELS / bx) & (yp >= 0) & (yp < CCD_PIXELS / by)
    return squeeze0(x, y, on)
