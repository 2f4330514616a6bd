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
    reach the point. See the module docstring for the branch choice.
    """
    x, y, la, fx, fy, ao, bo = broadcast(
        x=x, y=y, alpha_length=alpha_length, fiber_x=fiber_x, fiber_y=fiber_y,
        alpha_offset=alpha_offset, beta_offset=beta_offset)
    theta_f = np.arctan2(fy, fx) * R2D
    r_f = np.hypot(fx, fy)
    r2 = x * x + y * y
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_g = (r2 - la * la - r_f * r_f) / (2.0 * la * r_f)
    inside = finite(cos_g) & (np.abs(cos_g) <= 1.0)
    g = np.arccos(np.clip(np.where(inside, cos_g, 1.0), -1.0, 1.0)) * R2D  # g in [0, 180]
    polar = np.arctan2(y, x) * R2D
    best_a = np.full(x.shape, np.nan)
    best_b = np.full(x.shape, np.nan)
    found = np.zeros(x.shape, dtype=bool)
    for sign in (1.0, -1.0):
        gs = sign * g
        gr = gs * D2R
        a_phys = polar - np.arctan2(r_f * np.sin(gr), la + r_f * np.cos(gr)) * R2D
        beta = gs - theta_f - bo
        take = inside & ~found & (beta >= BETA_MIN - 1e-12) & (beta <= BETA_MAX + 1e-12)
        best_a = np.where(take, wrap360(a_phys - ao), best_a)
        best_b = np.where(take, np.clip(beta, BETA_MIN, BETA_MAX), best_b)
        found |= take
    return squeeze0(best_a, best_b, found)
