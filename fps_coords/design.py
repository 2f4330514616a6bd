"""Field designs made by running the library's inverse chain: targets inside their robots'
patrol zones and guide stars on the GFA chips, for any field centre, position angle and time.

A design is two structured arrays (``TARGET_DTYPE``, ``GUIDE_DTYPE``) plus the field
description; :func:`write_design` / :func:`read_design` store it as a small YAML header and two
CSV tables. Everything is seeded (``numpy.random.default_rng(seed)``) so a design is
reproducible from its arguments.
"""

import numpy as np

from .guide import CCD_PIXELS
from .instrument import Instrument

TARGET_DTYPE = np.dtype([
    ("catalog_id", "i8"), ("ra", "f8"), ("dec", "f8"), ("pmra", "f8"), ("pmdec", "f8"), ("parallax", "f8"),
    ("epoch", "f8"), ("fiber_type", "U9"), ("positioner_id", "i4"), ("priority", "i4"), ("magnitude", "f8"),
])
GUIDE_DTYPE = np.dtype([
    ("catalog_id", "i8"), ("ra", "f8"), ("dec", "f8"), ("pmra", "f8"), ("pmdec", "f8"), ("parallax", "f8"),
    ("epoch", "f8"), ("magnitude", "f8"), ("gfa_id", "i4"),
])


def random_poses(instrument, idx, fiber, rng, margin=0.05):
    """Random (alpha, beta) deg for robots ``idx`` whose ``fiber`` lands uniformly in area over the
    patrol annulus shrunk by ``margin`` mm at both edges (so every pose is safely reachable)."""
    r = instrument.robots
    la = r.alpha_length[idx]
    fxy = r.fiber_xy(fiber, idx)
    rf = np.hypot(fxy[..., 0], fxy[..., 1])
    rmin, rmax = np.abs(la - rf) + margin, la + rf - margin
    rad = np.sqrt(rng.uniform(rmin ** 2, rmax ** 2))
    ang = rng.uniform(0.0, 2 * np.pi, len(idx))
    from .positioner import tangent_to_positioner

    alpha, beta, ok = tangent_to_positioner(
        rad * np.cos(ang), rad * np.sin(ang), alpha_length=la, fiber_x=fxy[..., 0], fiber_y=fxy[..., 1],
        alpha_offset=r.alpha_offset[idx], beta_offset=r.beta_offset[idx])
    return alpha, beta, ok


def default_collision_model(instrument, margin=0.0, **overrides):
    """The collision model with the library's defaults (:data:`fps_coords.collision.COLLISION_DEFAULTS`,
    also the robot node's parameter defaults): robot buffer 2 mm, fiducial 1.5 mm, GFA 2 mm on
    the camera housing's face towards the robots (51.8 / 56.5 mm).

    ``margin`` (mm) is added to every buffer: designs are made with a 0.1 mm margin so that they
    stay collision-free as the targets drift over the wok during an observation (tens of um an hour).
    ``overrides``: other :class:`~fps_coords.collision.CollisionModel` keywords (e.g. the fallback pose).
    """
    from .collision import COLLISION_DEFAULTS, CollisionModel

    kw = dict(COLLISION_DEFAULTS)
    for k in ("buffer", "fiducial_buffer", "gfa_buffer"):
        kw[k] = kw[k] + margin
    kw.update(overrides)
    return CollisionModel(instrument.metrology, **kw)


def _untangle(inst, chosen, fiber, alpha, beta, rng, model, redraws):
    """Redraw the poses of robots that lose a collision; drop the targets of those that still do."""
    model = default_collision_model(inst, margin=0.1) if model is None else model
    a_all = np.array(model.fallback_alpha, float)
    b_all = np.array(model.fallback_beta, float)
    a_all[chosen], b_all[chosen] = alpha, beta
    assigned = np.zeros(len(a_all), bool)
    assigned[chosen] = True
    fiber_of = dict(zip(chosen.tolist(), fiber.tolist()))
    for _ in range(redraws):
        losers = np.flatnonzero(model.resolve(a_all, b_all, assigned=assigned).lost & assigned)
        if not len(losers):
            break
        for fib in ("boss", "apogee"):
            m = np.array([i for i in losers if fiber_of[i] == fib], dtype=np.int64)
            if len(m):
                a_all[m], b_all[m], _ = random_poses(inst, m, fib, rng)
    final = model.resolve(a_all, b_all, assigned=assigned)
    keep = ~final.lost[chosen]
    return chosen[keep], fiber[keep], a_all[chosen[keep]], b_all[chosen[keep]]


def draw_configuration(inst, rng, *, fill=1.0, apogee_fraction=0.4, model=None, redraws=30):
    """The robots and poses of a random design (what :func:`generate_design` places targets on):
    ``fill`` of the robots chosen, an APOGEE fibre on ``apogee_fraction`` of those in ApogeeBoss
    holes, each fibre uniform over its patrol annulus, collisions under ``model`` (default:
    :func:`default_collision_model` with a 0.1 mm margin; robots without a target at its fallback
    pose) redrawn up to ``redraws`` times, then dropped. Returns (robot indices, fibres, alpha deg,
    beta deg) of the robots that keep a target."""
    n = len(inst.robots)
    chosen = np.sort(rng.choice(n, size=int(round(fill * n)), replace=False))
    fiber = np.where(inst.robots.has_apogee[chosen] & (rng.uniform(size=len(chosen)) < apogee_fraction),
                     "apogee", "boss")
    alpha = np.empty(len(chosen))
    beta = np.empty(len(chosen))
    for fib in ("boss", "apogee"):
        m = fiber == fib
        alpha[m], beta[m], _ = random_poses(inst, chosen[m], fib, rng)
    return _untangle(inst, chosen, fiber, alpha, beta, rng, model, redraws)


def generate_design(instrument, observation, *, seed=0, fill=1.0, apogee_fraction=0.4, guide_per_gfa=6,
                    epoch=2016.0, catalog_id_base=4_000_000_000_000_000, collisions=None, redraws=30):
    """A design for ``observation`` on ``instrument`` (an Instrument or site name).

    ``fill`` is the fraction of robots given a target; a robot in an ApogeeBoss hole gets an
    APOGEE target with probability ``apogee_fraction``. Targets and guide stars get zero proper
    motion at ``epoch`` (the ICRS positions are those that land on the chosen poses at the
    observation time). Returns (targets, guide_stars) structured arrays. Targets whose pose is
    unreachable or outside the field model are dropped (there are none with the default margin).
    """
    inst = instrument if isinstance(instrument, Instrument) else Instrument(instrument)
    rng = np.random.default_rng(seed)
    r = inst.robots
    chosen, fiber, alpha, beta = draw_configuration(inst, rng, fill=fill, apogee_fraction=apogee_fraction,
                                                    model=collisions, redraws=redraws)
    pid = r.positioner_id[chosen]
    ra, dec, ok = inst.convert(alpha, beta, from_frame="positioner", to_frame="icrs", observation=observation,
                               robot=pid, fiber=fiber)
    t = np.zeros(int(ok.sum()), TARGET_DTYPE)
    t["catalog_id"] = catalog_id_base + rng.choice(10 ** 9, size=len(t), replace=False)
    t["ra"], t["dec"] = ra[ok], dec[ok]
    t["epoch"] = epoch
    t["fiber_type"] = fiber[ok]
    t["positioner_id"] = pid[ok]
    t["priority"] = rng.integers(1, 6, len(t))
    t["magnitude"] = rng.uniform(13.0, 19.5, len(t))
    # Guide stars: uniform on each chip, 64 px in from the edges.
    gids = np.repeat(inst.gfas.gfa_id, guide_per_gfa)
    xp = rng.uniform(64, CCD_PIXELS - 64, len(gids))
    yp = rng.uniform(64, CCD_PIXELS - 64, len(gids))
    gra, gdec, gok = inst.convert(xp, yp, from_frame="guide", to_frame="icrs", observation=observation, gfa=gids)
    g = np.zeros(int(gok.sum()), GUIDE_DTYPE)
    g["catalog_id"] = catalog_id_base + 10 ** 9 + rng.choice(10 ** 9, size=len(g), replace=False)
    g["ra"], g["dec"] = gra[gok], gdec[gok]
    g["epoch"] = epoch
    g["magnitude"] = rng.uniform(12.0, 17.0, len(g))
    g["gfa_id"] = gids[gok]
    return t, g


# ------------------------------------------------------------------------- files
_CSV_FORMATS = {"i": "{:d}", "u": "{:d}", "f": "{!r}", "U": "{}"}


def write_table(path, arr):
    """Write a structured array as CSV (header = field names; floats with full precision)."""
    names = arr.dtype.names
    fmts = [_CSV_FORMATS[arr.dtype[n].kind] for n in names]
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(",".join(names) + "\n")
        for row in arr.tolist():
            fh.write(",".join(f.format(float(v) if f == "{!r}" else v) for f, v in zip(fmts, row)) + "\n")


def read_table(path, dtype):
    """Read a CSV written by write_table into a structured array of ``dtype``.

    Raises ConfigurationError naming the file, line and column on a missing column or bad value.
    """
    from .calibration import read_table as _read
    from .errors import CalibrationError, ConfigurationError

    try:
        cols = _read(path, list(dtype.names))
    except CalibrationError as exc:
        raise ConfigurationError(str(exc)) from None
    n = len(cols[dtype.names[0]])
    out = np.zeros(n, dtype)
    for name in dtype.names:
        kind = dtype[name].kind
        for i, v in enumerate(cols[name]):
            try:
                out[name][i] = v if kind == "U" else (int(v) if kind in "iu" else float(v))
            except ValueError:
                raise ConfigurationError(f"{path}: line {i + 2}, column {name!r}: bad value {v!r}") from None
    return out


def write_design(folder, name, *, site, field_id, design_id, ra, dec, position_angle, time, targets, guide_stars):
    """Write ``<name>.yaml`` (the field) and ``<name>_targets.csv`` / ``<name>_guide.csv`` into ``folder``."""
    import os

    import yaml

    os.makedirs(folder, exist_ok=True)
    doc = dict(site=site, field_id=int(field_id), design_id=int(design_id), ra=float(ra), dec=float(dec),
               position_angle=float(position_angle), time=str(time), targets=f"{name}_targets.csv",
               guide_stars=f"{name}_guide.csv")
    with open(os.path.join(folder, f"{name}.yaml"), "w", encoding="utf-8") as fh:
        yaml.safe_dump(doc, fh, sort_keys=False)
    write_table(os.path.join(folder, doc["targets"]), targets)
    write_table(os.path.join(folder, doc["guide_stars"]), guide_stars)
    return os.path.join(folder, f"{name}.yaml")


def read_design(path):
    """Read a design YAML (and its two tables) -> (field dict, targets, guide_stars).

    Raises ConfigurationError naming the file and the key / column that is missing or bad.
    """
    import os

    from .config import load_yaml_mapping
    from .errors import ConfigurationError

    doc = load_yaml_mapping(path, "design file")
    for key in ("site", "field_id", "design_id", "ra", "dec", "position_angle", "targets", "guide_stars"):
        if key not in doc:
            raise ConfigurationError(f"design file {path!r} has no key {key!r}")
    base = os.path.dirname(os.path.abspath(path))
    targets = read_table(os.path.join(base, doc["targets"]), TARGET_DTYPE)
    guide = read_table(os.path.join(base, doc["guide_stars"]), GUIDE_DTYPE)
    return doc, targets, guide
