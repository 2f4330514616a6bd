"""Observed (alt, az) <-> field (phi, theta): paper Sec. 3, Eq. 1-12.

Field coordinates are spherical about the telescope boresight: ``phi`` (deg) is the on-sky
separation from the boresight, ``theta`` (deg, in [0, 360)) the direction from the boresight
to the target measured from +RA through +Dec. The rotation M_B = M3 M2 M1 (Eq. 3-6) is built
from the boresight's observed alt/az (Eq. 1-2) and its parallactic angle q (Eq. 5; see
:func:`fps_coords.sky.boresight`).
"""

import numpy as np

from ._arrays import broadcast, finite, quiet, squeeze0, wrap360

D2R = np.pi / 180.0
R2D = 180.0 / np.pi


def boresight_matrix(boresight_alt, boresight_az, parallactic_angle):
    """M_B = M3 M2 M1 of Eq. 6 for boresight alt, az and parallactic angle q (deg); shape (..., 3, 3)."""
    alt, az, q = broadcast(boresight_alt=boresight_alt, boresight_az=boresight_az,
                           parallactic_angle=parallactic_angle)
    theta_b = -az * D2R + 2.0 * np.pi  # Eq. 1
    phi_b = np.pi / 2.0 - alt * D2R  # Eq. 2
    a = np.pi / 2.0 + theta_b
    qr = q * D2R
    zero, one = np.zeros_like(a), np.ones_like(a)
    m1 = np.stack([np.stack([np.cos(a), np.sin(a), zero], -1),
                   np.stack([-np.sin(a), np.cos(a), zero], -1),
                   np.stack([zero, zero, one], -1)], -2)  # Eq. 3
    m2 = np.stack([np.stack([one, zero, zero], -1),
                   np.stack([zero, np.cos(phi_b), np.sin(phi_b)], -1),
                   np.stack([zero, -np.sin(phi_b), np.cos(phi_b)], -1)], -2)  # Eq. 4
    m3 = np.stack([np.stack([np.cos(qr), np.sin(qr), zero], -1),
                   np.stack([-np.sin(qr), np.cos(qr), zero], -1),
                   np.stack([zero, zero, one], -1)], -2)  # Eq. 5
    return m3 @ m2 @ m1


def _apply(m, v):
    # m (..., 3, 3) or (3, 3); v (..., 3)
    return np.einsum("...ij,...j->...i", m, v)


@quiet
def observed_to_field(alt, az, *, boresight_alt, boresight_az, parallactic_angle):
    """Observed (alt, az deg) -> field (phi, theta deg, ok); Eq. 8-12.

    ``boresight_alt``, ``boresight_az``, ``parallactic_angle`` (deg) broadcast against the
    targets (usually scalars). ``ok`` is False for non-finite input and for alt outside [-90, 90].
    """
    alt, az = broadcast(alt=alt, az=az)
    m = boresight_matrix(boresight_alt, boresight_az, parallactic_angle)
    theta_t = -az * D2R + 2.0 * np.pi  # Eq. 8
    phi_t = np.pi / 2.0 - alt * D2R  # Eq. 9
    v = np.stack([np.cos(theta_t) * np.sin(phi_t), np.sin(theta_t) * np.sin(phi_t), np.cos(phi_t)], -1)  # Eq. 10
    vp = _apply(m, v)  # Eq. 11
    # Eq. 12 as atan2(|(x', y')|, z'): the same angle as arccos(z'), without arccos's loss of
    # precision near the boresight (1e-8 deg at phi ~ 0).
    phi = np.arctan2(np.hypot(vp[..., 0], vp[..., 1]), vp[..., 2]) * R2D
    theta = wrap360(np.arctan2(vp[..., 1], vp[..., 0]) * R2D)
    ok = finite(phi, theta) & (np.abs(alt) <= 90.0)
    return squeeze0(phi, theta, ok)


@quiet
def field_to_observed(phi, theta, *, boresight_alt, boresight_az, parallactic_angle):
    """Field (phi, theta deg) -> observed (alt, az deg, ok); the inverse of Eq. 8-12 (M_B transposed).

    ``ok`` is False for non-finite input and for phi outside [0, 180].
    """
    phi, theta = broadcast(phi=phi, theta=theta)
    m = boresight_matrix(boresight_alt, boresight_az, parallactic_angle)
    p, t = phi * D2R, theta * D2R
    vp = np.stack([np.cos(t) * np.sin(p), np.sin(t) * np.sin(p), np.cos(p)], -1)
    v = _apply(np.swapaxes(m, -1, -2), vp)
    alt = np.arctan2(v[..., 2], np.hypot(v[..., 0], v[..., 1])) * R2D
    az = wrap360(-np.arctan2(v[..., 1], v[..., 0]) * R2D)
    ok = finite(alt, az) & (phi >= 0.0) & (phi <= 180.0)
    return squeeze0(alt, az, ok)
