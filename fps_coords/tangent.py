"""Wok <-> tangent (x, y mm): paper Sec. 6, Eq. 16.

Each robot and each guide camera has its own tangent frame: origin (x_b, y_b) at the centre of
the robot's workspace (its alpha axis) or of the GFA chip, axes x_hat, y_hat (unit vectors in
wok coordinates; for robots x_hat points along alpha = 0, ~[0, -1]; for GFAs along the CCD
rows). ``offset`` is a measured displacement (dx, dy, mm) of the element in its own tangent
frame (the robot table's ``dx``, ``dy``; zero for GFAs): subtracted after the rotation going
wok -> tangent and added back going tangent -> wok.

``origin``, ``x_hat``, ``y_hat`` and ``offset`` are (2,) or (N, 2) and broadcast against the
points (N,). The wok is flat ("flatNominal" metrology: z_hat = [0, 0, 1] everywhere), so the
transform is planar.
"""

import numpy as np

from ._arrays import broadcast, finite, quiet, squeeze0, vec2


def _frame(x, y, origin, x_hat, y_hat, offset):
    """The points (x, y) and the frame's components, broadcast together (InputError naming the shapes)."""
    o, xh, yh, off = (vec2(n, v) for n, v in
                      (("origin", origin), ("x_hat", x_hat), ("y_hat", y_hat), ("offset", offset)))
    return broadcast(x=x, y=y, origin_x=o[..., 0], origin_y=o[..., 1], x_hat_x=xh[..., 0], x_hat_y=xh[..., 1],
                     y_hat_x=yh[..., 0], y_hat_y=yh[..., 1], offset_x=off[..., 0], offset_y=off[..., 1])


@quiet
def wok_to_tangent(x, y, *, origin, x_hat, y_hat, offset=(0.0, 0.0)):
    """Wok (x, y mm) -> tangent (x, y mm, ok): rotate (x - x_b) onto (x_hat, y_hat), minus offset."""
    x, y, ox, oy, xx, xy, yx, yy, dx, dy = _frame(x, y, origin, x_hat, y_hat, offset)
    ux, uy = x - ox, y - oy
    xt = xx * ux + xy * uy - dx
    yt = yx * ux + yy * uy - dy
    xt, yt = np.broadcast_arrays(xt, yt)
    return squeeze0(xt, yt, finite(xt, yt))


@quiet
def tangent_to_wok(x, y, *, origin, x_hat, y_hat, offset=(0.0, 0.0)):
    """Tangent (x, y mm) -> wok (x, y mm, ok); the inverse of :func:`wok_to_tangent`.

    Uses the inverse of the [x_hat; y_hat] matrix, so measured axes that are not exactly
    orthonormal still round-trip exactly.
    """
    x, y, ox, oy, xx, xy, yx, yy, dx, dy = _frame(x, y, origin, x_hat, y_hat, offset)
    a, b = x + dx, y + dy
    det = xx * yy - xy * yx
    xw = (yy * a - xy * b) / det + ox
    yw = (-yx * a + xx * b) / det + oy
    xw, yw = np.broadcast_arrays(xw, yw)
    return squeeze0(xw, yw, finite(xw, yw))
