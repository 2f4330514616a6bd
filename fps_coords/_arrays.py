"""Small array helpers shared by the transforms (broadcasting, finite masks, argument checks)."""

import functools

import numpy as np

from .errors import InputError


def quiet(fn):
    """Run ``fn`` with numpy floating-point warnings off.

    NaN, inf and overflowing input is flagged per point (``ok`` False), never warned about:
    a RuntimeWarning per bad row would only flood the logs of the nodes (and is an error
    under ``-W error``).
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with np.errstate(all="ignore"):
            return fn(*args, **kwargs)

    return wrapper


def as_float(name, value):
    """``value`` as a float64 ndarray; a clear InputError naming ``name`` when it is not numeric."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {value!r}") from exc
    return arr


def broadcast(**arrays):
    """Broadcast the named arrays together (float64) or raise an InputError naming their shapes."""
    names = list(arrays)
    vals = [as_float(n, arrays[n]) for n in names]
    try:
        out = np.broadcast_arrays(*vals)
    except ValueError as exc:
        shapes = ", ".join(f"{n}{np.shape(v)}" for n, v in zip(names, vals))
        raise InputError(f"arguments do not broadcast together: {shapes}") from exc
    return out


def broadcast_shape(**arrays):
    """The broadcast shape of the named arrays, or an InputError naming their shapes."""
    try:
        return np.broadcast_shapes(*(np.shape(v) for v in arrays.values()))
    except ValueError:
        shapes = ", ".join(f"{n}{np.shape(v)}" for n, v in arrays.items())
        raise InputError(f"arguments do not broadcast together: {shapes}") from None


def vec2(name, value):
    """A (2,) or (N, 2) float array (broadcasts as (..., 2)); InputError on another shape."""
    arr = as_float(name, value)
    if arr.ndim == 0 or arr.shape[-1] != 2:
        raise InputError(f"{name} must have shape (2,) or (N, 2), got shape {arr.shape}")
    return arr


def finite(*arrays):
    """True where every one of the (broadcast) arrays is finite."""
    ok = np.ones(np.broadcast_shapes(*(np.shape(a) for a in arrays)), dtype=bool)
    for a in arrays:
        ok &= np.isfinite(a)
    return ok


def scalar(name, value, *, positive=False, finite_only=True):
    """``value`` as a Python float, with an InputError naming ``name`` if it is not a finite scalar."""
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a scalar number, got {value!r}") from exc
    if finite_only and not np.isfinite(out):
        raise InputError(f"{name} must be finite, got {value!r}")
    if positive and not out > 0:
        raise InputError(f"{name} must be > 0, got {value!r}")
    return out


def wrap360(deg):
    """Angles wrapped to [0, 360) degrees (NaN stays NaN)."""
    out = np.mod(deg, 360.0)
    # np.mod can return 360.0 for tiny negative inputs; fold it back.
    return np.where(out >= 360.0, out - 360.0, out)


def wrap180(deg):
    """Angles wrapped to [-180, 180) degrees."""
    return wrap360(np.asarray(deg) + 180.0) - 180.0


def squeeze0(*arrays):
    """Return 0-d arrays as numpy scalars so scalar input gives scalar output."""
    out = tuple(a[()] if isinstance(a, np.ndarray) and a.ndim == 0 else a for a in arrays)
    return out
