"""Positioner (alpha, beta) <-> tangent (x, y mm): paper Sec. 8, Eq. 19-21, and closed-form inverse.

Each robot has an alpha arm of length l_alpha (~7.4 mm, measured per robot) and a beta arm
carrying three fibres (metrology, APOGEE, BOSS) at measured positions (x_beta, y_beta) in the
beta-arm frame (origin on the beta axis, +x towards the metrology fibre).

Angle conventions (degrees):

* **commanded** alpha, beta: what the robot is told and what this module takes and returns;
  alpha in [0, 360), beta in [0, 180].
* **physical** arm angles in Eq. 21: alpha + alpha_offset and beta + beta_offset, where the
  offsets are the measured zero points of the arms (``alphaOffset``, ``betaOffset`` of the
  robot table).

Forward (Eq. 19-21): theta_F = atan2(y_beta, x_beta), r_F = |(x_beta, y_beta)|,

    x = l_alpha cos(a) + r_F cos(a + b + theta_F),  y = l_alpha sin(a) + r_F sin(a + b + theta_F)

with a, b the physical angles.

Inverse (the 2-link "2RIK" solution): with r the distance of the point from the alpha axis,
cos(g) = (r^2 - l_alpha^2 - r_F^2) / (2 l_alpha r_F) where g = b + theta_F, and
a = atan2(y, x) - atan2(r_F sin g, l_alpha + r_F cos g). The branch g >= 0 is taken first (the
robots' normal "right-handed" pose); where its commanded beta falls outside [0, 180] (this
happens within |theta_F + beta_offset| of full extension or full fold) the mirrored branch
g < 0 is used if its beta is in range. Hence the only places without an exact round trip
alpha, beta -> x, y -> alpha, beta are poses whose physical fibre angle g = beta + beta_offset
+ theta_F is negative or above 180 deg: the same fibre position is also reached by the
mirrored pose, and the inverse returns that one (the fibre lands at the same x, y).
A point outside the patrol annulus |l_alpha - r_F| <= r <= l_alpha + r_F, or reachable only
with beta outside [0, 180], gets NaN angles and ``reachable = False``, never an exception.

At the arm limits the inverse allows the rounding of its input: a point on the annulus'
boundary within rounding (a few ulps of r^2) is reachable, at exactly full extension or full
fold; a beta just outside [0, 180] by no more than the conditioning of arccos allows (d(cos g)
/ sin g, bounded by sqrt(2 d(cos g)) near g = 0 and 180 deg) is clipped to the limit, and alpha
is then computed from the clipped beta. So the poses at the limits (beta = 0, beta = 180, the
fold where unassigned robots are parked; g = 0, g = 180) round-trip to < 1e-6 deg.
"""

import numpy as np

from ._arrays import broadcast, finite, quiet, squeeze0, wrap360

D2R = np.pi / 180.0
R2D = 180.0 / np.pi

#: Commanded beta range (deg).
BETA_MIN, BETA_MAX = 0.0, 180.0


@quiet
def positioner_to_tangent(alpha, beta, *, alpha_length, fiber_x, fiber_y, alpha_offset=0.0, beta_offset=0.0):
    """Commanded (alpha, beta deg) -> fibre position in tangent coordinates (x, y mm, ok); Eq. 19-21.

    Every argument broadcasts (e.g. per-robot arrays of arm lengths and fibre positions).
    ``ok`` is False for non-finite input or a commanded beta outside [0, 180].
    """
    alpha, beta, la, fx, fy, ao, bo = broadcast(
        alpha=alpha, beta=beta, alpha_length=alpha_length, fiber_x=fiber_x, fiber_y=fiber_y,
        alpha_offset=alpha_offset, beta_offset=beta_offset)
    theta_f = np.arctan2(fy, fx)  # Eq. 19
    r_f = np.hypot(fx, fy)  # Eq. 20
    a = (alpha + ao) * D2R
    ab = a + (beta + bo) * D2R + theta_f
    x = la * np.cos(a) + r_f * np.cos(ab)  # Eq. 21
    y = la * np.sin(a) + r_f * np.sin(ab)
    ok = finite(x, y) & (beta >= BETA_MIN) & (beta <= BETA_MAX)
    return squeeze0(x, y, ok)


@quiet
def tangent_to_positioner(x, y, *, alpha_length, fiber_x, fiber_y, alpha_offset=0.0, beta_offset=0.0):
    """Tangent (x, y mm) -> commanded (alpha, beta deg, reachable); closed-form inverse of Eq. 21.

    alpha in [0, 360), beta in [0, 180]; NaN and ``reachable = False`` where the fibre cannot
    reach the point. See the module docstring for the branch choice and for the tolerance at
    the arm limits (full extension, full fold, beta = 0 and beta = 180).
    """
    x, y, la, fx, fy, ao, bo = broadcast(
        x=x, y=y, alpha_length=alpha_length, fiber_x=fiber_x, fiber_y=fiber_y,
        alpha_offset=alpha_offset, beta_offset=beta_offset)
    theta_f = np.arctan2(fy, fx) * R2D
    r_f = np.hypot(fx, fy)
    r2 = x * x + y * y
    with np.errstate(invalid="ignore", divide="ignore"):
        den = 2.0 * la * r_f
        cos_g = (r2 - la * la - r_f * r_f) / den
        # Rounding of cos_g: of r2 (the point's own rounding, ~2 ulp of r2, and of the forward
        # transform that produced it) and of the sum, relative to the terms summed.
        tol_c = _COS_ULPS * _EPS * (r2 + la * la + r_f * r_f) / np.abs(den)
    # On the reach boundary within rounding (|cos g| = 1 +- tol_c): reachable, at exactly full
    # extension (g = 0) or full fold (g = 180 deg).
    inside = finite(cos_g, tol_c) & (np.abs(cos_g) <= 1.0 + tol_c)
    edge = inside & (np.abs(cos_g) >= 1.0 - tol_c)
    cos_g = np.where(edge, np.sign(cos_g), np.clip(np.where(inside, cos_g, 1.0), -1.0, 1.0))
    g = np.arccos(cos_g) * R2D  # g in [0, 180]
    # Tolerance on beta from the conditioning of arccos: d(g) = d(cos g) / sin g away from
    # g = 0, 180 deg, bounded by sqrt(2 d(cos g)) near them; plus the rounding of the sums.
    sin_g = np.sqrt(np.maximum(0.0, 1.0 - cos_g * cos_g))
    tol_b = np.minimum(np.sqrt(2.0 * tol_c), tol_c / np.maximum(sin_g, 1e-300)) * R2D + _BETA_SUM_TOL
    polar = np.arctan2(y, x) * R2D
    best_a = np.full(x.shape, np.nan)
    best_b = np.full(x.shape, np.nan)
    found = np.zeros(x.shape, dtype=bool)
    for sign in (1.0, -1.0):
        beta = sign * g - theta_f - bo
        take = inside & ~found & (beta >= BETA_MIN - tol_b) & (beta <= BETA_MAX + tol_b)
        beta = np.clip(beta, BETA_MIN, BETA_MAX)
        # alpha from the beta returned (clipped to its range), so that alpha, beta land on the point
        gr = (beta + theta_f + bo) * D2R
        a_phys = polar - np.arctan2(r_f * np.sin(gr), la + r_f * np.cos(gr)) * R2D
        best_a = np.where(take, wrap360(a_phys - ao), best_a)
        best_b = np.where(take, beta, best_b)
        found |= take
    return squeeze0(best_a, best_b, found)


_EPS = np.finfo(np.float64).eps
#: ulps of (r^2 + l_alpha^2 + r_F^2) allowed on the numerator of cos g (measured: the forward
#: transform of poses at the arm limits lands within 3 of them).
_COS_ULPS = 8.0
#: Rounding of beta = g - theta_F - beta_offset (deg).
_BETA_SUM_TOL = 1e-12
