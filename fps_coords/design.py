"""Field designs made by running the library's inverse chain: targets inside their robots'
patrol zones and guide stars on the GFA chips, for any field centre, position angle and time.

A design is two structured arrays (``TARGET_DTYPE``, ``GUIDE_DTYPE``) plus the field
description; :func:`write_design` / :func:`read_design` store it as a small YAML header and two
CSV tables. Everything is seeded (``numpy.random.default_rng(seed)``) so a design is
reproducible from its arguments.
"""

import numpy as np

from .guide import CCD_PIXELS, guide_to_tangent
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


def generate_design(instrument, observation, *, seed=0, fill=1.0, apogee_fraction=0.4, guide_per_gfa=6,
                    epoch=2016.0, catalog_id_base=4_000_000_000_000_000):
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
    n = len(r)
    chosen = np.sort(rng.choice(n, size=int(round(fill * n)), replace=False))
    fiber = np.where(r.has_apogee[chosen] & (rng.uniform(size=len(chosen)) < apogee_fraction), "apogee", "boss")
    alpha = np.empty(len(chosen))
    beta = np.empty(len(chosen))
    for fib in ("boss", "apogee"):
        m = fiber == fib
        alpha[m], beta[m], _ = random_poses(inst, chosen[m], fib, rng)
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
