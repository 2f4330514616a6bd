"""Zhao-Burge vector polynomials on the unit disk: evaluation, Jacobians, least-squares fits.

The Zhao-Burge (ZB) S and T polynomials (Zhao & Burge 2007, 2008) are 2-D vector fields
built from gradients of Zernike polynomials; they are orthonormal on the unit disk:

    (1 / pi) * integral over r <= 1 of  V_j . V_k  dA  =  delta_jk

so each term has unit RMS length over the disk (a coefficient of 0.01 mm is a field of
0.01 mm RMS over the disk). ``tests/test_fvc.py`` checks this by quadrature for every term.

Term ids (``polid``) follow desimeter / coordio (``getZhaoBurgeTerm``) so that their term sets
can be compared id for id: 0 S2 (x translation), 1 S3 (y translation), 2 S4 (magnification),
3 S5, 4 S6 (the two astigmatic shears), 5 S7, 6 S8 (the two comas), 7 S9, 8 S10 (trefoil),
9 S11 (radial cubic: the first lens-distortion term), 10-19 S12-S21, 20 S22 (radial quintic),
21-26 S23-S28, 27 T4 (rotation), 28 T7, 29 T8, 30 T11, 31 T12, 32 T13 (the curl terms).
Their Zernikes are the area-normalised ones of Noll's numbering (``zernike``).

:data:`DEFAULT_TERMS` is the 13-term set SDSS-V (coordio ``FVCTransformAPO``) and DESI fit to the
FVC fiducials: 0, 1, 2, 3, 4, 5, 6, 9, 20, 27, 28, 29, 30 (S2 S3 S4 S5 S6 S7 S8 S11 S22 T4 T7
T8 T11). It holds translation, magnification and rotation, so it absorbs the residual of any
similarity transform fitted before it.

Normalisation: a point (x, y) (mm) is taken to the unit disk by dividing by ``radius`` (mm;
330 mm for the FVC, as coordio's ``zbNormFactor``). A fitted field is

    d(x, y) = sum_k c_k V_k(x / radius, y / radius)

with coefficients ``c_k`` in the unit of the displacement (mm here). coordio's coefficients are
dimensionless: ``c_coordio = c / radius``. Outside the disk the polynomials extrapolate
(``ok`` is still True: the wok's fiducials and fibres stay within 325 mm).

The polynomials are built once (on first use) as exact monomial coefficient tables, so
evaluation is one matrix product over the points and the Jacobian comes from the same tables.
"""

import functools
from math import comb, factorial, sqrt

import numpy as np

from ._arrays import as_float, broadcast, quiet
from .errors import InputError

#: The 13 ZB terms fitted to the FVC fiducials by SDSS-V and DESI (see the module docstring).
DEFAULT_TERMS = (0, 1, 2, 3, 4, 5, 6, 9, 20, 27, 28, 29, 30)
#: Normalisation radius (mm) of the FVC fit: wok points are divided by it.
DEFAULT_RADIUS = 330.0

_H = sqrt(0.5)
# polid: (name, x component [(coefficient, Noll index)], y component [...]); desimeter's table.
_TERMS = {
    0: ("S2", [(1.0, 1)], []),
    1: ("S3", [], [(1.0, 1)]),
    2: ("S4", [(_H, 2)], [(_H, 3)]),
    3: ("S5", [(_H, 3)], [(_H, 2)]),
    4: ("S6", [(_H, 2)], [(-_H, 3)]),
    5: ("S7", [(0.5, 5)], [(_H, 4), (-0.5, 6)]),
    6: ("S8", [(_H, 4), (0.5, 6)], [(0.5, 5)]),
    7: ("S9", [(_H, 5)], [(_H, 6)]),
    8: ("S10", [(_H, 6)], [(-_H, 5)]),
    9: ("S11", [(_H, 8)], [(_H, 7)]),
    10: ("S12", [(0.5, 8), (0.5, 10)], [(-0.5, 7), (0.5, 9)]),
    11: ("S13", [(0.5, 7), (0.5, 9)], [(0.5, 8), (-0.5, 10)]),
    12: ("S14", [(_H, 10)], [(-_H, 9)]),
    13: ("S15", [(_H, 9)], [(_H, 10)]),
    14: ("S16", [(_H, 11), (0.5, 12)], [(0.5, 13)]),
    15: ("S17", [(0.5, 13)], [(_H, 11), (-0.5, 12)]),
    16: ("S18", [(0.5, 12), (0.5, 14)], [(0.5, 15), (-0.5, 13)]),
    17: ("S19", [(0.5, 13), (0.5, 15)], [(0.5, 12), (-0.5, 14)]),
    18: ("S20", [(_H, 14)], [(-_H, 15)]),
    19: ("S21", [(_H, 15)], [(_H, 14)]),
    20: ("S22", [(_H, 16)], [(_H, 17)]),
    21: ("S23", [(0.5, 17), (0.5, 19)], [(0.5, 16), (-0.5, 18)]),
    22: ("S24", [(0.5, 16), (0.5, 18)], [(-0.5, 17), (0.5, 19)]),
    23: ("S25", [(0.5, 19), (0.5, 21)], [(0.5, 18), (-0.5, 20)]),
    24: ("S26", [(0.5, 18), (0.5, 20)], [(-0.5, 19), (0.5, 21)]),
    25: ("S27", [(_H, 21)], [(_H, 20)]),
    26: ("S28", [(_H, 20)], [(-_H, 21)]),
    27: ("T4", [(_H, 3)], [(-_H, 2)]),
    28: ("T7", [(_H, 4), (-0.5, 6)], [(-0.5, 5)]),
    29: ("T8", [(0.5, 5)], [(-_H, 4), (-0.5, 6)]),
    30: ("T11", [(_H, 7)], [(-_H, 8)]),
    31: ("T12", [(-0.5, 7), (0.5, 9)], [(-0.5, 8), (-0.5, 10)]),
    32: ("T13", [(0.5, 8), (-0.5, 10)], [(-0.5, 7), (-0.5, 9)]),
}
#: Every term id available (0-32).
ALL_TERMS = tuple(sorted(_TERMS))
#: Highest monomial degree of any term (S22-S28 use the n = 5 Zernikes).
_DEGREE = 5


def term_name(polid):
    """The Zhao-Burge name of term ``polid`` ("S2" ... "S28", "T4" ... "T13")."""
    return _TERMS[_check_term(polid)][0]


def _check_term(polid):
    try:
        k = int(polid)
    except (TypeError, ValueError):
        raise InputError(f"terms must be integer ZB term ids in 0-32, got {polid!r}") from None
    if k != polid or k not in _TERMS:
        raise InputError(f"terms must be integer ZB term ids in 0-32, got {polid!r}")
    return k


def check_terms(terms):
    """``terms`` as a tuple of distinct ZB term ids (InputError naming ``terms`` otherwise)."""
    if terms is None:
        return DEFAULT_TERMS
    if isinstance(terms, (int, np.integer)):
        terms = (terms,)
    try:
        out = tuple(_check_term(t) for t in terms)
    except TypeError:
        raise InputError(f"terms must be a sequence of ZB term ids in 0-32, got {terms!r}") from None
    if not out:
        raise InputError("terms must name at least one ZB term")
    if len(set(out)) != len(out):
        raise InputError(f"terms must be distinct, got {terms!r}")
    return out


def check_radius(radius):
    """``radius`` (mm) as a finite float > 0, or an InputError naming it."""
    try:
        r = float(radius)
    except (TypeError, ValueError):
        raise InputError(f"radius must be a number (mm), got {radius!r}") from None
    if not (np.isfinite(r) and r > 0):
        raise InputError(f"radius must be finite and > 0 mm, got {radius!r}")
    return r


# --------------------------------------------------------------------------- polynomial tables
def noll_to_nm(j):
    """Noll index j >= 1 -> (n, m) with m > 0 for cos(m theta), m < 0 for sin(|m| theta)."""
    if int(j) != j or j < 1:
        raise InputError(f"Noll index must be an integer >= 1, got {j!r}")
    n = 0
    while (n + 1) * (n + 2) // 2 < j:
        n += 1
    k = n * (n + 1) // 2 + 1  # first Noll index of radial order n
    for am in range(n % 2, n + 1, 2):
        slots = 1 if am == 0 else 2
        if j < k + slots:
            if am == 0:
                return n, 0
            return (n, am) if j % 2 == 0 else (n, -am)  # even j: cos, odd j: sin (Noll)
        k += slots
    raise AssertionError("unreachable")


def _polymul(a, b):
    out = np.zeros((a.shape[0] + b.shape[0] - 1, a.shape[1] + b.shape[1] - 1))
    for (p, q), v in np.ndenumerate(a):
        if v:
            out[p:p + b.shape[0], q:q + b.shape[1]] += v * b
    return out


@functools.lru_cache(maxsize=64)
def zernike(j):
    """Area-normalised Zernike polynomial of Noll index ``j`` as a monomial table C (read-only):
    Z_j(x, y) = sum_{p, q} C[p, q] x^p y^q, with (1 / pi) * integral of Z_j^2 over the disk = 1."""
    n, m = noll_to_nm(j)
    am = abs(m)
    # r^|m| cos(|m| t) = Re (x + i y)^|m|, r^|m| sin(|m| t) = Im (x + i y)^|m|
    ang = np.zeros((am + 1, am + 1))
    for k in range(am + 1):
        ik = 1j ** k
        part = ik.real if m >= 0 else ik.imag
        ang[am - k, k] = comb(am, k) * round(part)
    table = np.zeros((n + 1, n + 1))
    for i in range((n - am) // 2 + 1):
        c = (-1) ** i * factorial(n - i) / (factorial(i) * factorial((n + am) // 2 - i) * factorial((n - am) // 2 - i))
        e = (n - 2 * i - am) // 2  # r^(n - 2i) = r^|m| (x^2 + y^2)^e
        r2e = np.zeros((2 * e + 1, 2 * e + 1))
        for l in range(e + 1):
            r2e[2 * l, 2 * (e - l)] = comb(e, l)
        prod = _polymul(r2e, ang)
        table[:prod.shape[0], :prod.shape[1]] += c * prod
    table *= sqrt(n + 1) if m == 0 else sqrt(2 * (n + 1))
    table.setflags(write=False)
    return table


def _monomials():
    return [(p, d - p) for d in range(_DEGREE + 1) for p in range(d, -1, -1)]


@functools.lru_cache(maxsize=1)
def _tables():
    """(monomial exponents (M, 2), coefficient tensor (33, 2, M)) of every ZB term."""
    mono = _monomials()
    index = {pq: i for i, pq in enumerate(mono)}
    coef = np.zeros((len(ALL_TERMS), 2, len(mono)))
    for t, (_, xs, ys) in _TERMS.items():
        for comp, parts in ((0, xs), (1, ys)):
            for c, j in parts:
                for (p, q), v in np.ndenumerate(zernike(j)):
                    if v:
                        coef[t, comp, index[(p, q)]] += c * v
    exps = np.array(mono)
    exps.setflags(write=False)
    coef.setflags(write=False)
    return exps, coef


def _basis(u, v, exps):
    """(P, M) monomials u^p v^q of the flattened points."""
    pu = np.stack([u ** k for k in range(_DEGREE + 1)], -1)
    pv = np.stack([v ** k for k in range(_DEGREE + 1)], -1)
    return pu[:, exps[:, 0]] * pv[:, exps[:, 1]]


def _derivative_tables(coef, exps, axis):
    """Coefficients of d/du (axis 0) or d/dv (axis 1) of every term, on the same monomials."""
    index = {tuple(e): i for i, e in enumerate(exps.tolist())}
    out = np.zeros_like(coef)
    for i, e in enumerate(exps.tolist()):
        if e[axis] == 0:
            continue
        lower = list(e)
        lower[axis] -= 1
        out[..., index[tuple(lower)]] += e[axis] * coef[..., i]
    return out


@functools.lru_cache(maxsize=1)
def _derivatives():
    exps, coef = _tables()
    return _derivative_tables(coef, exps, 0), _derivative_tables(coef, exps, 1)


# --------------------------------------------------------------------------- evaluation
@quiet
def zb_terms(u, v, terms=DEFAULT_TERMS, *, jacobian=False):
    """The ZB vector terms at unit-disk points (u, v) (dimensionless, broadcast together).

    Returns ``values`` of shape (K, 2) + shape: values[k, 0] and values[k, 1] are the x and y
    components of term ``terms[k]``. With ``jacobian=True`` also ``jac`` (K, 2, 2) + shape:
    jac[k, i, j] = d(component i) / d(coordinate j), coordinates (u, v).
    """
    terms = check_terms(terms)
    u, v = broadcast(u=u, v=v)
    shape = u.shape
    exps, coef = _tables()
    b = _basis(u.ravel(), v.ravel(), exps)  # (P, M)
    sel = coef[list(terms)]  # (K, 2, M)
    values = (sel @ b.T).reshape((len(terms), 2) + shape)
    if not jacobian:
        return values
    du, dv = _derivatives()
    ju = (du[list(terms)] @ b.T).reshape((len(terms), 2) + shape)
    jv = (dv[list(terms)] @ b.T).reshape((len(terms), 2) + shape)
    return values, np.stack([ju, jv], axis=2)


def _coeffs(coeffs, terms):
    c = as_float("coeffs", coeffs)
    if c.shape != (len(terms),):
        raise InputError(f"coeffs must have shape ({len(terms)},) (one per term), got shape {c.shape}")
    return c


@quiet
def zb_field(x, y, coeffs, terms=DEFAULT_TERMS, *, radius=DEFAULT_RADIUS):
    """Displacement (dx, dy) = sum_k coeffs[k] V_terms[k](x / radius, y / radius) at (x, y) (mm).

    ``coeffs`` (K,) in the unit of the displacement (mm); ``radius`` mm. Broadcasts over x, y.
    """
    terms = check_terms(terms)
    c = _coeffs(coeffs, terms)
    radius = check_radius(radius)
    x, y = broadcast(x=x, y=y)
    val = zb_terms(x / radius, y / radius, terms)
    d = np.tensordot(c, val, axes=(0, 0))
    return d[0], d[1]


@quiet
def zb_field_jacobian(x, y, coeffs, terms=DEFAULT_TERMS, *, radius=DEFAULT_RADIUS):
    """Jacobian (2, 2) + shape of :func:`zb_field` with respect to (x, y) (dimensionless: mm/mm)."""
    terms = check_terms(terms)
    c = _coeffs(coeffs, terms)
    radius = check_radius(radius)
    x, y = broadcast(x=x, y=y)
    _, jac = zb_terms(x / radius, y / radius, terms, jacobian=True)
    return np.tensordot(c, jac, axes=(0, 0)) / radius


# --------------------------------------------------------------------------- fitting
def design_matrix(x, y, terms=DEFAULT_TERMS, *, radius=DEFAULT_RADIUS):
    """(2P, K) least-squares design matrix: rows 0..P-1 the x components at the P points, rows
    P..2P-1 the y components; column k is term ``terms[k]`` at (x / radius, y / radius)."""
    terms = check_terms(terms)
    radius = check_radius(radius)
    x, y = broadcast(x=x, y=y)
    val = zb_terms(x.ravel() / radius, y.ravel() / radius, terms)  # (K, 2, P)
    return np.concatenate([val[:, 0, :].T, val[:, 1, :].T], axis=0)


@quiet
def fit_zb(x, y, dx, dy, terms=DEFAULT_TERMS, *, radius=DEFAULT_RADIUS, weights=None):
    """Least-squares ZB fit of the displacement field (dx, dy) measured at points (x, y).

    All four (P,) arrays in the same length unit (mm); points that are not finite are left
    out. ``weights`` (P,): optional per-point weights (1 / variance). Returns ``(coeffs, resid_x,
    resid_y)``: coefficients (K,) in the unit of dx, dy (see :func:`zb_field`) and the residuals
    (dx, dy minus the fitted field; NaN at points left out). Raises InputError when fewer points
    than needed (2 P < K) are usable.
    """
    terms = check_terms(terms)
    x, y, dx, dy = broadcast(x=x, y=y, dx=dx, dy=dy)
    if x.ndim != 1:
        raise InputError(f"x, y, dx, dy must be 1-D arrays of points, got shape {x.shape}")
    use = np.isfinite(x) & np.isfinite(y) & np.isfinite(dx) & np.isfinite(dy)
    w = None
    if weights is not None:
        w = np.broadcast_to(as_float("weights", weights), x.shape)
        if np.any(w[use] < 0) or not np.all(np.isfinite(w[use])):
            raise InputError("weights must be finite and >= 0")
        use &= w > 0
    n = int(use.sum())
    if 2 * n < len(terms):
        raise InputError(f"fit_zb needs at least {(len(terms) + 1) // 2} usable points for {len(terms)} terms, "
                         f"got {n}")
    h = design_matrix(x[use], y[use], terms, radius=radius)
    b = np.concatenate([dx[use], dy[use]])
    if w is not None:
        sw = np.sqrt(np.concatenate([w[use], w[use]]))
        coeffs = np.linalg.lstsq(h * sw[:, None], b * sw, rcond=None)[0]
    else:
        coeffs = np.linalg.lstsq(h, b, rcond=None)[0]
    fx, fy = zb_field(x, y, coeffs, terms, radius=radius)
    rx = np.where(use, dx - fx, np.nan)
    ry = np.where(use, dy - fy, np.nan)
    return coeffs, rx, ry
