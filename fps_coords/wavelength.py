"""Wavelengths: names of the FPS fibres / cameras and their effective wavelengths (micrometres)."""

import numpy as np

from .errors import ConfigurationError

#: Effective wavelength (um) of each named channel: BOSS optical fibres, APOGEE infrared fibres,
#: the guide cameras. These are the wavelengths the focal-plane model was fitted at.
WAVELENGTHS = {"boss": 0.54, "apogee": 1.66, "gfa": 0.6231}


def wavelength_um(wavelength):
    """A wavelength in micrometres from a name ("boss", "apogee", "gfa", any case) or a number.

    Raises ConfigurationError for an unknown name or a non-positive / non-finite value.
    """
    if isinstance(wavelength, str):
        try:
            return WAVELENGTHS[wavelength.lower()]
        except KeyError:
            raise ConfigurationError(
                f"unknown wavelength name {wavelength!r}; use one of {sorted(WAVELENGTHS)} or micrometres"
            ) from None
    try:
        wl = float(wavelength)
    except (TypeError, ValueError):
        raise ConfigurationError(f"wavelength must be a name or micrometres, got {wavelength!r}") from None
    if not np.isfinite(wl) or wl <= 0:
        raise ConfigurationError(f"wavelength must be a positive number of micrometres, got {wavelength!r}")
    return wl


def wavelength_name(wl_um, *, nearest=False, tol=1e-6):
    """The channel name ("boss", "apogee", "gfa") of a wavelength in micrometres.

    Without ``nearest`` a wavelength that is not one of the modelled ones raises
    ConfigurationError; with ``nearest=True`` the closest modelled wavelength is used.
    """
    wl = wavelength_um(wl_um)
    names = list(WAVELENGTHS)
    diffs = np.array([abs(WAVELENGTHS[n] - wl) for n in names])
    i = int(np.argmin(diffs))
    if diffs[i] <= tol or nearest:
        return names[i]
    raise ConfigurationError(
        f"no focal-plane model at wavelength {wl} um; models exist for "
        + ", ".join(f"{n} ({WAVELENGTHS[n]} um)" for n in names)
        + " (pass nearest=True to use the closest one)"
    )


def group_wavelengths(wavelength, shape):
    """Split a scalar or per-point wavelength (names or um) into {um: boolean mask of shape}."""
    if isinstance(wavelength, str) or np.ndim(wavelength) == 0:
        return {wavelength_um(wavelength): np.ones(shape, dtype=bool)}
    arr = np.asarray(wavelength)
    try:
        arr = np.broadcast_to(arr, shape)
    except ValueError:
        raise ConfigurationError(f"wavelength of shape {arr.shape} does not broadcast to {shape}") from None
    out = {}
    for value in np.unique(arr):
        out.setdefault(wavelength_um(value.item() if hasattr(value, "item") else value), np.zeros(shape, bool))
        out[wavelength_um(value.item() if hasattr(value, "item") else value)] |= arr == value
    return out
