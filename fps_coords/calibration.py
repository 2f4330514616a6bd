"""Wok metrology and focal-plane models, loaded on demand from ``config/<site>/`` (never at import).

Files (the SDSS-V FPS calibrations; see ``config/README.md``):

* ``wokCoords.csv``: every wok hole: base position (mm) and tangent axes (unit vectors).
* ``positionerTable.csv``: every robot: hole, alpha-arm length (mm), fibre positions in the
  beta-arm frame (mm: metrology ``metX metY``, APOGEE ``apX apY``, BOSS ``bossX bossY``), arm
  zero points ``alphaOffset betaOffset`` (deg) and displacement ``dx dy`` (mm, tangent frame).
* ``gfaCoords.csv``: the six guide cameras: chip centre and CCD row/column directions.
* ``fiducialCoords.csv``: fixed fiducials (mm).
* ``focalPlaneModel.csv``: Table 2 (``focal`` rows) and the Eq. 23 inverse (``field`` rows).
* ``wokOrientation.csv``: wok vertex offset and tilts in focal-plane coordinates.

A missing or malformed file raises CalibrationError naming the file, row and column.
"""

import csv
import functools
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import config_dir
from .errors import CalibrationError, ConfigurationError
from .sites import get_site
from .wavelength import WAVELENGTHS, wavelength_name

FIBERS = ("metrology", "apogee", "boss")
_FIBER_COLUMNS = {"metrology": ("metX", "metY"), "apogee": ("apX", "apY"), "boss": ("bossX", "bossY")}
_WAVE_CATS = {"boss": "Boss", "apogee": "Apogee", "gfa": "GFA"}


def fiber_name(fiber):
    """Canonical fibre name ("metrology", "apogee", "boss") from a name or alias ("met", "ap")."""
    aliases = {"metrology": "metrology", "met": "metrology", "apogee": "apogee", "ap": "apogee", "boss": "boss"}
    try:
        return aliases[str(fiber).lower()]
    except KeyError:
        raise ConfigurationError(f"unknown fibre {fiber!r}; use one of {FIBERS}") from None


def read_table(path, required):
    """Rows of a CSV (comment lines ``#`` skipped) as {column: list of str}; checks ``required`` columns."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            lines = [ln for ln in fh if not ln.lstrip().startswith("#") and ln.strip()]
    except FileNotFoundError:
        raise CalibrationError("metrology file missing", path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"cannot read metrology file: {exc}", path=path) from exc
    reader = csv.reader(lines)
    try:
        header = next(reader)
    except StopIteration:
        raise CalibrationError("metrology file is empty", path=path) from None
    header = [h.strip() for h in header]
    for col in required:
        if col not in header:
            raise CalibrationError("required column missing", path=path, column=col)
    cols = {h: [] for h in header}
    for i, row in enumerate(reader, start=1):
        if len(row) != len(header):
            raise CalibrationError(f"expected {len(header)} fields, found {len(row)}", path=path, row=i)
        for h, v in zip(header, row):
            cols[h].append(v.strip())
    if not cols[header[0]] and required:
        raise CalibrationError("metrology file has no data rows", path=path)
    return cols


def _floats(cols, name, path, *, finite=True):
    out = np.empty(len(cols[name]))
    for i, v in enumerate(cols[name]):
        try:
            out[i] = float(v)
        except ValueError:
            raise CalibrationError(f"value {v!r} is not a number", path=path, row=i + 1, column=name) from None
        if finite and not np.isfinite(out[i]):
            raise CalibrationError(f"value {v!r} is not finite", path=path, row=i + 1, column=name)
    return out


def _ints(cols, name, path):
    vals = _floats(cols, name, path)
    if np.any(vals != np.round(vals)):
        i = int(np.argmax(vals != np.round(vals)))
        raise CalibrationError(f"value {cols[name][i]!r} is not an integer", path=path, row=i + 1, column=name)
    return vals.astype(np.int64)


def _unit_axes(x_hat, y_hat, path, what):
    for name, v in (("x_hat", x_hat), ("y_hat", y_hat)):
        norm = np.hypot(v[:, 0], v[:, 1])
        bad = np.abs(norm - 1.0) > 1e-6
        if bad.any():
            i = int(np.argmax(bad))
            raise CalibrationError(f"{what} {name} is not a unit vector in the wok plane (norm {norm[i]:.9f})",
                                   path=path, row=i + 1)


@dataclass(frozen=True)
class FocalPlaneModel:
    """One site's focal-plane model at one wavelength: R (mm), b (mm), forward (Table 2) and
    inverse (Eq. 23) odd-polynomial coefficients c0..c4 (degrees), and the field radius (deg)."""

    site: str
    wavelength: str
    radius: float
    b: float
    forward: tuple
    inverse: tuple
    field_radius: float

    @property
    def wavelength_um(self):
        return WAVELENGTHS[self.wavelength]


@dataclass(frozen=True)
class RobotTable:
    """Per-robot metrology, one row per robot, sorted by positioner id (arrays of length N).

    ``origin``, ``x_hat``, ``y_hat``, ``offset`` (N, 2) mm / unit vectors in wok coordinates;
    ``alpha_length`` (N,) mm; ``fibers[name]`` (N, 2) mm in the beta-arm frame;
    ``alpha_offset``, ``beta_offset`` (N,) deg; ``has_apogee`` (N,) bool (APOGEE fibre plugged:
    holes of type ApogeeBoss); ``hole_id`` (N,) str; ``positioner_id`` (N,) int.
    """

    positioner_id: np.ndarray
    hole_id: np.ndarray
    hole_type: np.ndarray
    origin: np.ndarray
    x_hat: np.ndarray
    y_hat: np.ndarray
    offset: np.ndarray
    alpha_length: np.ndarray
    fibers: dict
    alpha_offset: np.ndarray
    beta_offset: np.ndarray
    has_apogee: np.ndarray
    _by_id: dict = field(repr=False, default=None)
    _by_hole: dict = field(repr=False, default=None)

    def __len__(self):
        return len(self.positioner_id)

    def index(self, robot):
        """Row indices of robots given by positioner id (int) or hole id (str), scalar or array.

        Raises ConfigurationError naming the first unknown robot.
        """
        if isinstance(robot, (list, tuple)):
            robot = np.array(robot, dtype=object)
        arr = np.asarray(robot)
        if arr.dtype.kind in "iu":  # the common, fast case: positioner ids
            ids = arr.ravel()
            out = np.fromiter((self._by_id.get(int(r), -1) for r in ids), np.int64, len(ids))
            if (out < 0).any():
                bad = ids[np.argmax(out < 0)].item()
                raise ConfigurationError(f"unknown robot {bad!r} (not a positioner id of this wok)")
            return out.reshape(arr.shape)
        flat = arr.ravel()
        out = np.empty(flat.shape, dtype=np.int64)
        for k, r in enumerate(flat.tolist()):
            try:
                if isinstance(r, str) and not r.strip().isdigit():
                    out[k] = self._by_hole[r.strip()]
                else:
                    out[k] = self._by_id[int(r)]
            except (KeyError, ValueError, TypeError):
                raise ConfigurationError(f"unknown robot {r!r} (not a positioner id or hole id of this wok)") from None
        return out.reshape(arr.shape)

    def fiber_xy(self, fiber, idx=slice(None)):
        """(x_beta, y_beta) mm of fibre ``fiber`` for rows ``idx``; fiber may be per-row names."""
        if isinstance(fiber, str):
            return self.fibers[fiber_name(fiber)][idx]
        names = np.asarray(fiber)
        rows = np.arange(len(self))[idx]
        out = np.empty(np.shape(rows) + (2,))
        for nm in np.unique(names):
            m = names == nm
            out[m] = self.fibers[fiber_name(nm)][rows[m]]
        return out


@dataclass(frozen=True)
class GFATable:
    """The guide cameras: ``gfa_id`` (N,), chip centre ``origin`` and CCD row / column
    directions ``x_hat``, ``y_hat`` (N, 2) in wok coordinates."""

    gfa_id: np.ndarray
    origin: np.ndarray
    x_hat: np.ndarray
    y_hat: np.ndarray

    def index(self, gfa):
        arr = np.asarray(gfa)
        out = np.empty(arr.shape, dtype=np.int64).ravel()
        ids = self.gfa_id.tolist()
        for k, g in enumerate(arr.ravel().tolist()):
            try:
                out[k] = ids.index(int(g))
            except (ValueError, TypeError):
                raise ConfigurationError(f"unknown GFA {g!r}; GFAs are {ids}") from None
        return out.reshape(arr.shape)


@dataclass(frozen=True)
class FiducialTable:
    """Fixed fiducials: ``hole_id``, ``fiducial_id`` (str), ``xy`` (N, 2) mm, ``xy_var`` (mm^2)."""

    hole_id: np.ndarray
    fiducial_id: np.ndarray
    xy: np.ndarray
    xy_var: np.ndarray


@dataclass(frozen=True)
class Metrology:
    """Everything measured about one site's wok."""

    site: str
    folder: Path
    robots: RobotTable
    gfas: GFATable
    fiducials: FiducialTable
    focal_models: dict
    wok_offset: tuple  # wok vertex (x, y) in focal-plane mm (zero for both sites)


def _check_site_column(cols, path, site):
    if "site" in cols:
        for i, v in enumerate(cols["site"]):
            if v.upper() != site:
                raise CalibrationError(f"row is for site {v!r}, expected {site!r}", path=path, row=i + 1,
                                       column="site")


def _load_focal_models(path, site, field_radius):
    cols = read_table(path, ["direction", "site", "waveCat", "R", "b", "c0", "c1", "c2", "c3", "c4"])
    _check_site_column(cols, path, site)
    coeffs = np.stack([_floats(cols, f"c{i}", path) for i in range(5)], -1)
    radius, b = _floats(cols, "R", path), _floats(cols, "b", path)
    found = {}
    for i, (direction, cat) in enumerate(zip(cols["direction"], cols["waveCat"])):
        if direction not in ("focal", "field"):
            raise CalibrationError(f"direction {direction!r} is not 'focal' or 'field'", path=path, row=i + 1,
                                   column="direction")
        found[(direction, cat.lower())] = (tuple(float(c) for c in coeffs[i]), float(radius[i]), float(b[i]))
    models = {}
    for name, cat in _WAVE_CATS.items():
        for direction in ("focal", "field"):
            if (direction, name) not in found:
                raise CalibrationError(f"no {direction!r} row for waveCat {cat!r}", path=path, column="waveCat")
        fwd, rad, bb = found[("focal", name)]
        inv = found[("field", name)][0]
        models[name] = FocalPlaneModel(site, name, rad, bb, fwd, inv, field_radius)
    return models


def _load_robots(folder):
    wpath, ppath = folder / "wokCoords.csv", folder / "positionerTable.csv"
    wok = read_table(wpath, ["holeID", "holeType", "xWok", "yWok", "ix", "iy", "jx", "jy"])
    holes = {h: i for i, h in enumerate(wok["holeID"])}
    wxy = np.stack([_floats(wok, "xWok", wpath), _floats(wok, "yWok", wpath)], -1)
    wx = np.stack([_floats(wok, "ix", wpath), _floats(wok, "iy", wpath)], -1)
    wy = np.stack([_floats(wok, "jx", wpath), _floats(wok, "jy", wpath)], -1)
    _unit_axes(wx, wy, wpath, "hole")
    need = ["holeID", "positionerID", "alphaArmLen", "metX", "metY", "apX", "apY", "bossX", "bossY",
            "alphaOffset", "betaOffset", "dx", "dy"]
    pos = read_table(ppath, need)
    pid = _ints(pos, "positionerID", ppath)
    rows = []
    for i, h in enumerate(pos["holeID"]):
        if h not in holes:
            raise CalibrationError(f"hole {h!r} is not in {wpath.name}", path=ppath, row=i + 1, column="holeID")
        if wok["holeType"][holes[h]] == "Fiducial":
            raise CalibrationError(f"hole {h!r} is a fiducial hole", path=ppath, row=i + 1, column="holeID")
        rows.append(holes[h])
    rows = np.array(rows)
    for name, arr in (("positionerID", pid), ("holeID", np.array(pos["holeID"]))):
        uniq, counts = np.unique(arr, return_counts=True)
        if (counts > 1).any():
            dup = uniq[counts > 1][0]
            row = int(np.nonzero(arr == dup)[0][1]) + 1
            raise CalibrationError(f"duplicate {name} {dup!r}", path=ppath, row=row, column=name)
    la = _floats(pos, "alphaArmLen", ppath)
    if np.any(la <= 0):
        i = int(np.argmax(la <= 0))
        raise CalibrationError(f"alpha arm length {la[i]} must be > 0", path=ppath, row=i + 1, column="alphaArmLen")
    order = np.argsort(pid, kind="stable")
    fibers = {}
    for name, (cx, cy) in _FIBER_COLUMNS.items():
        fibers[name] = np.stack([_floats(pos, cx, ppath), _floats(pos, cy, ppath)], -1)[order]
    hole_type = np.array(wok["holeType"])[rows][order]
    hole_id = np.array(pos["holeID"])[order]
    pid = pid[order]
    return RobotTable(
        positioner_id=pid,
        hole_id=hole_id,
        hole_type=hole_type,
        origin=wxy[rows][order],
        x_hat=wx[rows][order],
        y_hat=wy[rows][order],
        offset=np.stack([_floats(pos, "dx", ppath), _floats(pos, "dy", ppath)], -1)[order],
        alpha_length=la[order],
        fibers=fibers,
        alpha_offset=_floats(pos, "alphaOffset", ppath)[order],
        beta_offset=_floats(pos, "betaOffset", ppath)[order],
        has_apogee=hole_type == "ApogeeBoss",
        _by_id={int(p): i for i, p in enumerate(pid)},
        _by_hole={h: i for i, h in enumerate(hole_id)},
    )


def _load_gfas(folder, site):
    path = folder / "gfaCoords.csv"
    g = read_table(path, ["id", "xWok", "yWok", "ix", "iy", "jx", "jy"])
    _check_site_column(g, path, site)
    xh = np.stack([_floats(g, "ix", path), _floats(g, "iy", path)], -1)
    yh = np.stack([_floats(g, "jx", path), _floats(g, "jy", path)], -1)
    _unit_axes(xh, yh, path, "GFA")
    ids = _ints(g, "id", path)
    order = np.argsort(ids)
    return GFATable(ids[order], np.stack([_floats(g, "xWok", path), _floats(g, "yWok", path)], -1)[order],
                    xh[order], yh[order])


def _load_fiducials(folder, site):
    path = folder / "fiducialCoords.csv"
    f = read_table(path, ["holeID", "id", "xWok", "yWok"])
    _check_site_column(f, path, site)
    var = _floats(f, "xyVar", path) if "xyVar" in f else np.zeros(len(f["id"]))
    return FiducialTable(np.array(f["holeID"]), np.array(f["id"]),
                         np.stack([_floats(f, "xWok", path), _floats(f, "yWok", path)], -1), var)


def _load_orientation(folder, site):
    path = folder / "wokOrientation.csv"
    o = read_table(path, ["site", "x", "y", "xTilt", "yTilt"])
    rows = [i for i, s in enumerate(o["site"]) if s.upper() == site]
    if not rows:
        raise CalibrationError(f"no row for site {site!r}", path=path, column="site")
    i = rows[0]
    vals = {c: _floats(o, c, path)[i] for c in ("x", "y", "xTilt", "yTilt")}
    if vals["xTilt"] != 0 or vals["yTilt"] != 0:
        raise CalibrationError("wok tilts are not supported by this planar model (must be 0)", path=path,
                               row=i + 1, column="xTilt" if vals["xTilt"] else "yTilt")
    return (float(vals["x"]), float(vals["y"]))


@functools.lru_cache(maxsize=8)
def _load(site_name, folder, field_radius):
    if not folder.is_dir():
        raise CalibrationError("metrology folder missing", path=folder)
    robots = _load_robots(folder)
    for path in (folder / "wokCoords.csv", folder / "positionerTable.csv"):
        _check_site_column(read_table(path, []), path, site_name)
    return Metrology(
        site=site_name,
        folder=folder,
        robots=robots,
        gfas=_load_gfas(folder, site_name),
        fiducials=_load_fiducials(folder, site_name),
        focal_models=_load_focal_models(folder / "focalPlaneModel.csv", site_name, field_radius),
        wok_offset=_load_orientation(folder, site_name),
    )


def load_metrology(site, *, folder=None, config=None):
    """The Metrology of ``site`` ("APO", "LCO" or a Site), cached after the first call.

    ``folder`` overrides the metrology folder (default ``config/<site.metrology>``); ``config``
    names another configuration folder. Every row must be for ``site``: metrology of the other
    site is refused with a CalibrationError.
    """
    s = get_site(site, config)
    if folder is None:
        if not s.metrology:
            raise ConfigurationError(f"site {s.name} names no metrology folder")
        folder = config_dir(config) / s.metrology
    return _load(s.name, Path(os.path.abspath(folder)), s.field_radius)


def focal_plane_model(site, wavelength, *, nearest=False, config=None):
    """The FocalPlaneModel of ``site`` at ``wavelength`` (name or um; see field_to_focal)."""
    name = wavelength_name(wavelength, nearest=nearest)
    return load_metrology(site, config=config).focal_models[name]
