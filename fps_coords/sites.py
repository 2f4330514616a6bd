"""Observatory sites (APO, LCO): position, default weather, field radius, default scale.

Sites are read from ``config/sites.yaml`` on first use (never at import) and cached.
"""

import functools
import math
from dataclasses import dataclass

import yaml

from .config import config_dir
from .errors import CalibrationError, ConfigurationError

# Standard atmosphere constants of the barometric formula (see sites.yaml).
_G = 9.80665  # m s^-2
_M = 0.02896968  # kg mol^-1
_T0 = 288.16  # K
_R = 8.314462618  # J mol^-1 K^-1
_P0 = 1013.25  # hPa


def barometric_pressure(elevation):
    """Standard-atmosphere pressure (hPa) at ``elevation`` (m): 1013.25 exp(-h g M / (T0 R))."""
    return _P0 * math.exp(-elevation * _G * _M / (_T0 * _R))


@dataclass(frozen=True)
class Site:
    """An observatory.

    Attributes: ``name`` ("APO" / "LCO"); ``latitude`` (deg, geodetic, +N); ``longitude`` (deg,
    East-positive, in (-180, 180]); ``elevation`` (m); default ``temperature`` (C), ``humidity``
    (relative, 0-1) and ``pressure`` (hPa); ``field_radius`` (deg, validity of the focal-plane
    model); ``scale`` (default focal -> wok scale); ``altitude_limit`` (deg); ``metrology``
    (folder of the wok metrology under the configuration folder).
    """

    name: str
    latitude: float
    longitude: float
    elevation: float
    temperature: float = 10.0
    humidity: float = 0.5
    pressure: float = None
    field_radius: float = 1.5
    scale: float = 1.0
    altitude_limit: float = 30.0
    metrology: str = None
    description: str = ""

    def __post_init__(self):
        if not -90.0 <= self.latitude <= 90.0:
            raise ConfigurationError(f"site {self.name}: latitude {self.latitude} out of [-90, 90]")
        lon = ((self.longitude + 180.0) % 360.0) - 180.0
        object.__setattr__(self, "longitude", 180.0 if lon == -180.0 else lon)
        if self.pressure is None:
            object.__setattr__(self, "pressure", barometric_pressure(self.elevation))

    @property
    def code(self):
        """Integer site code used on topics: 0 APO, 1 LCO, -1 any other site."""
        return {"APO": 0, "LCO": 1}.get(self.name, -1)


@functools.lru_cache(maxsize=8)
def _load_sites(folder):
    path = folder / "sites.yaml"
    try:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh)
    except FileNotFoundError as exc:
        raise CalibrationError("sites file missing", path=path) from exc
    except yaml.YAMLError as exc:
        raise CalibrationError(f"sites file is not valid YAML: {exc}", path=path) from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("sites"), dict):
        raise CalibrationError("sites file must have a top-level 'sites' mapping", path=path)
    sites = {}
    for name, entry in doc["sites"].items():
        try:
            weather = entry.get("weather") or {}
            sites[name.upper()] = Site(
                name=name.upper(),
                latitude=float(entry["latitude"]),
                longitude=float(entry["longitude"]),
                elevation=float(entry["elevation"]),
                temperature=float(weather.get("temperature", 10.0)),
                humidity=float(weather.get("humidity", 0.5)),
                pressure=None if weather.get("pressure") is None else float(weather["pressure"]),
                field_radius=float(entry.get("field_radius", 1.5)),
                scale=float(entry.get("scale", 1.0)),
                altitude_limit=float(entry.get("altitude_limit", 30.0)),
                metrology=entry.get("metrology"),
                description=str(entry.get("name", "")),
            )
        except KeyError as exc:
            raise CalibrationError(f"site {name}: missing key", path=path, column=exc.args[0]) from exc
        except (TypeError, ValueError, AttributeError) as exc:
            raise CalibrationError(f"site {name}: bad value: {exc}", path=path) from exc
    return sites


def get_site(site, config=None):
    """A Site from a name ("APO", "LCO", any case) or a Site object (returned as is).

    ``config`` names a configuration folder (default: the shipped one).
    Raises ConfigurationError for an unknown site.
    """
    if isinstance(site, Site):
        return site
    if not isinstance(site, str):
        raise ConfigurationError(f"site must be 'APO', 'LCO' or a Site, got {site!r}")
    sites = _load_sites(config_dir(config))
    try:
        return sites[site.upper()]
    except KeyError:
        raise ConfigurationError(f"unknown site {site!r}; known sites: {', '.join(sorted(sites))}") from None
