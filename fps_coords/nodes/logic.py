"""Plain logic of the fps_coords nodes: numpy + fps_coords only, never rclpy.

Every class here is what one node computes; the rclpy adapters in this package
(:mod:`fps_coords.nodes.pointing`, ``field``, ``robot``, ``guider``, ``camera``,
``design``) only turn messages into the arrays these classes take and back.
Record arrays use the column names of :mod:`fps_msgs_py.topics` (degrees, mm,
pixels); times are integer nanoseconds since the Unix epoch (ROS time, UTC).
"""

import bisect
import collections
import math
import time

import numpy as np

from fps_msgs_py.flags import BoresightFlags, FiberType, MoveKind, RobotFlags, WokTargetFlags

from .._arrays import quiet
from ..collision import COLLISION_DEFAULTS as _COLLISION_DEFAULTS
from ..errors import FPSError, InputError
from ..instrument import Instrument
from ..sites import get_site
from ..sky import Boresight, boresight
from ..times import unix_ns_to_jd, utc_jd, jd_to_unix_ns

NS = 1_000_000_000
FIBER_NAMES = {int(FiberType.BOSS): "boss", int(FiberType.APOGEE): "apogee", int(FiberType.METROLOGY): "metrology"}
FIBER_CODES = {v: k for k, v in FIBER_NAMES.items()}


def wrap180(deg):
    """Angles wrapped to [-180, 180) degrees."""
    return np.mod(np.asarray(deg, float) + 180.0, 360.0) - 180.0


# --------------------------------------------------------------------------- design


def design_columns(path):
    """Read a design file -> (field, targets, guide_stars) as column dicts of the contract's
    FIELD / TARGETS / GUIDE_STARS schemas (fiber_type as FiberType codes, site as site code)."""
    from ..design import read_design

    doc, targets, guide = read_design(path)
    site = get_site(doc["site"])
    time = doc.get("time")
    jd = sum(utc_jd(time)) if time is not None else float("nan")
    field = dict(field_id=int(doc["field_id"]), design_id=int(doc["design_id"]), site_code=site.code,
                 ra=float(doc["ra"]), dec=float(doc["dec"]), position_angle=float(doc["position_angle"]),
                 jd_start=jd)
    try:
        fiber = np.array([FIBER_CODES[str(f).strip().lower()] for f in targets["fiber_type"]], np.uint8)
    except KeyError as exc:
        raise InputError(f"design {path!r}: fiber_type {exc.args[0]!r} is not one of {sorted(FIBER_CODES)}") from None
    tcols = {n: targets[n] for n in ("catalog_id", "ra", "dec", "pmra", "pmdec", "parallax", "epoch",
                                     "positioner_id", "priority", "magnitude")}
    tcols["fiber_type"] = fiber
    gcols = {n: guide[n] for n in guide.dtype.names}
    # Design identity (contract v2): every row says which design it belongs to.
    tcols["design_id"] = np.full(len(targets), field["design_id"], np.int32)
    gcols["design_id"] = np.full(len(guide), field["design_id"], np.int32)
    return field, tcols, gcols


# --------------------------------------------------------------------------- pointing


class PointingLogic:
    """Boresight of a field at a time: ``compute(ra, dec, time_ns)`` -> dict of BORESIGHT columns.

    ``altitude_limit`` (deg) sets BELOW_ALT_LIMIT; below 0 deg BELOW_HORIZON is set too.
    """

    def __init__(self, site, altitude_limit=None):
        self.site = get_site(site)
        self.altitude_limit = self.site.altitude_limit if altitude_limit is None else float(altitude_limit)

    def compute(self, *, field_id, ra, dec, position_angle, time_ns, design_id=-1):
        b = boresight(ra, dec, site=self.site, time=unix_ns_to_jd(time_ns))
        flags = BoresightFlags(0)
        if not b.alt >= self.altitude_limit:
            flags |= BoresightFlags.BELOW_ALT_LIMIT
        if not b.alt >= 0.0:
            flags |= BoresightFlags.BELOW_HORIZON | BoresightFlags.BELOW_ALT_LIMIT
        return dict(field_id=int(field_id), ra=float(ra), dec=float(dec), position_angle=float(position_angle),
                    alt=b.alt, az=b.az, parallactic_angle=b.parallactic_angle,
                    hour_angle=float(wrap180(b.hour_angle)), flags=int(flags), design_id=int(design_id))


def _names(row):
    """Column names of a record row (numpy structured row) or mapping."""
    names = getattr(getattr(row, "dtype", None), "names", None)
    return names if names is not None else tuple(row)


def boresight_from_row(row):
    """A :class:`fps_coords.sky.Boresight` from a BORESIGHT record row (dec_observed is not carried: NaN)."""
    return Boresight(float(row["alt"]), float(row["az"]), float(row["parallactic_angle"]),
                     float(row["hour_angle"]), float("nan"))


def check_boresight_row(row):
    """Raise InputError if a BORESIGHT row is out of range."""
    for name, lo, hi in (("alt", -90.0, 90.0), ("az", -360.0, 360.0), ("parallactic_angle", -360.0, 360.0),
                         ("ra", -360.0, 360.0), ("dec", -90.0, 90.0), ("position_angle", -360.0, 360.0)):
        v = float(row[name])
        if not (math.isfinite(v) and lo <= v <= hi):
            raise InputError(f"boresight {name} {v!r} is outside [{lo}, {hi}]")


# --------------------------------------------------------------------------- field


class FieldLogic:
    """Design targets -> wok positions for one boresight (the published one) and scale.

    ``compute(targets, boresight_row, time_ns, scale)`` -> dict of WOK_TARGETS columns, flags:
    OUTSIDE_FIELD_MODEL (beyond the field/focal model), BELOW_HORIZON, UNASSIGNED.
    """

    def __init__(self, instrument):
        self.inst = instrument if isinstance(instrument, Instrument) else Instrument(instrument)

    def observation(self, boresight_row, time_ns, scale=None):
        r = boresight_row
        return self.inst.observation(ra=float(r["ra"]), dec=float(r["dec"]), position_angle=float(r["position_angle"]),
                                     time=unix_ns_to_jd(time_ns), scale=scale, boresight=boresight_from_row(r))

    def compute(self, targets, boresight_row, time_ns, scale=None, scale_stamp_ns=0):
        """Lineage: the output's ``design_id`` is the boresight's (which must be the targets'),
        ``scale`` the scale used (the site's when ``scale`` is None) and ``scale_stamp_ns`` the
        stamp of the guider scale it came from (0: none)."""
        design = int(boresight_row["design_id"]) if "design_id" in _names(boresight_row) else -1
        tdesign = np.unique(np.asarray(targets["design_id"])) if "design_id" in targets else np.zeros(0)
        if design < 0 and len(tdesign) == 1:  # a boresight that names no design (library use): the targets'
            design = int(tdesign[0])
        if len(tdesign) and np.any(tdesign != design):
            raise InputError(f"targets of design {sorted(set(np.asarray(targets['design_id']).tolist()))} "
                             f"cannot be projected at a boresight of design {design}")
        obs = self.observation(boresight_row, time_ns, scale)
        n = len(targets["ra"])
        fiber = np.array([FIBER_NAMES.get(int(f), "boss") for f in targets["fiber_type"]]) if n else "boss"
        x, y, ok, stages = self.inst.convert(
            targets["ra"], targets["dec"], from_frame="icrs", to_frame="wok", observation=obs, fiber=fiber,
            pmra=targets["pmra"], pmdec=targets["pmdec"], parallax=targets["parallax"], epoch=targets["epoch"],
            intermediate=True)
        flags = np.zeros(n, np.uint32)
        below = ~stages["observed"][2]
        flags[below] |= int(WokTargetFlags.BELOW_HORIZON)
        outside = ~stages["focal"][2] & ~below
        flags[outside] |= int(WokTargetFlags.OUTSIDE_FIELD_MODEL)
        flags[np.asarray(targets["positioner_id"]) < 0] |= int(WokTargetFlags.UNASSIGNED)
        return dict(field_id=np.full(n, int(boresight_row["field_id"]), np.int32),
                    catalog_id=np.asarray(targets["catalog_id"]), positioner_id=np.asarray(targets["positioner_id"]),
                    fiber_type=np.asarray(targets["fiber_type"]),
                    priority=np.asarray(targets["priority"], np.int32) if "priority" in targets else np.zeros(n, np.int32),
                    x_wok=np.array(x, float).reshape(n),
                    y_wok=np.array(y, float).reshape(n),
                    # The library's wok frame is planar (x, y); z is not modelled yet.
                    z_wok=np.zeros(n), flags=flags, design_id=np.full(n, design, np.int32),
                    scale=np.full(n, float(obs.scale)), scale_stamp_ns=np.full(n, int(scale_stamp_ns), np.int64))


# --------------------------------------------------------------------------- robots


class RobotLogic:
    """Wok targets -> arm angles for every robot of the wok, collision-checked.

    Each robot with an assigned target gets the inverse kinematics of its fibre with its own
    metrology; unassigned robots are parked at (``park_alpha``, ``park_beta``) deg; a target
    without a solution (or with no finite wok position) is flagged UNREACHABLE and its robot parked.

    ``collisions`` (optional) is a :class:`fps_coords.collision.CollisionModel`: the whole
    configuration is checked and, with ``collision_mode="resolve"``, colliding robots of lower
    priority (design priority, then lower positioner id wins ties) are sent to their fallback pose
    and flagged COLLISION_FALLBACK. ``compute`` reports ``clean``: False means the configuration
    still collides (refuse mode, or a fallback that collides with an obstacle) and must not be
    commanded.
    """

    def __init__(self, instrument, park_alpha=0.0, park_beta=180.0, collisions=None, collision_mode="resolve"):
        self.inst = instrument if isinstance(instrument, Instrument) else Instrument(instrument)
        self.park_alpha, self.park_beta = float(park_alpha), float(park_beta)
        self.collisions = collisions
        self.collision_mode = collision_mode
        self.positioner_id = np.asarray(self.inst.robots.positioner_id, np.int32)

    def compute(self, wok):
        """``wok``: mapping of WOK_TARGETS columns. Returns (status columns dict, problems dict)
        where problems holds ``unknown`` (positioner ids not in this wok) and ``duplicate`` ids."""
        ids = self.positioner_id
        n = len(ids)
        alpha = np.full(n, self.park_alpha)
        beta = np.full(n, self.park_beta)
        catalog = np.full(n, -1, np.int64)
        fiber_type = np.zeros(n, np.uint8)
        flags = np.full(n, int(RobotFlags.UNASSIGNED_PARKED), np.uint32)
        field_id = int(wok["field_id"][0]) if len(wok["field_id"]) else -1
        design_id = int(wok["design_id"][0]) if "design_id" in wok and len(wok["design_id"]) else -1

        pid = np.asarray(wok["positioner_id"], np.int64)
        index = {int(p): k for k, p in enumerate(ids)}
        rows = np.fromiter((index.get(int(p), -1) for p in pid), np.int64, len(pid))
        unknown = sorted(set(pid[(rows < 0) & (pid >= 0)].tolist()))
        assigned = np.flatnonzero(rows >= 0)
        _, first, counts = np.unique(rows[assigned], return_index=True, return_counts=True)
        duplicate = sorted(pid[assigned[first[counts > 1]]].tolist())
        take = assigned[first]
        if len(take):
            r = rows[take]
            fib = np.array([FIBER_NAMES.get(int(f), "boss") for f in np.asarray(wok["fiber_type"])[take]])
            x = np.asarray(wok["x_wok"], float)[take]
            y = np.asarray(wok["y_wok"], float)[take]
            a, b, ok = self.inst.convert(x, y, from_frame="wok", to_frame="positioner", robot=ids[r], fiber=fib)
            ok = np.asarray(ok) & np.isfinite(a) & np.isfinite(b)
            catalog[r] = np.asarray(wok["catalog_id"])[take]
            fiber_type[r] = np.asarray(wok["fiber_type"])[take]
            alpha[r[ok]] = a[ok]
            beta[r[ok]] = b[ok]
            flags[r[ok]] = 0
            flags[r[~ok]] = int(RobotFlags.UNREACHABLE)
        priority = np.zeros(n)
        if len(take) and "priority" in wok:
            priority[rows[take]] = np.asarray(wok["priority"], float)[take]
        clean, lost = True, []
        if self.collisions is not None:
            res = self.collisions.resolve(alpha, beta, priority=priority, assigned=flags == 0,
                                          mode=self.collision_mode)
            alpha, beta = np.array(res.alpha, float), np.array(res.beta, float)
            if self.collision_mode == "resolve":  # refuse mode moves nothing: no robot is at its fallback
                flags[res.lost] |= np.uint32(int(RobotFlags.COLLISION_FALLBACK))
            clean = bool(res.clean)
            lost = res.describe(self.inst.robots) if res.lost.any() or not res.clean else []
        status = dict(field_id=np.full(n, field_id, np.int32), positioner_id=ids, alpha=alpha, beta=beta,
                      catalog_id=catalog, fiber_type=fiber_type, flags=np.asarray(flags, np.uint32),
                      design_id=np.full(n, design_id, np.int32))
        return status, dict(unknown=unknown, duplicate=duplicate, clean=clean, collisions=lost)


#: The robot node's parameters and defaults (config/nodes/robot.yaml overrides them). The collision
#: ones are the library's (:data:`fps_coords.collision.COLLISION_DEFAULTS`), never restated here.
ROBOT_DEFAULTS = dict(park_alpha=_COLLISION_DEFAULTS["fallback_alpha"], park_beta=_COLLISION_DEFAULTS["fallback_beta"],
                      collision_mode="resolve", collision_buffer=_COLLISION_DEFAULTS["buffer"],
                      buffer_override_ids=[0], buffer_override_values=[0.0],
                      fiducial_buffer=_COLLISION_DEFAULTS["fiducial_buffer"], gfa_buffer=_COLLISION_DEFAULTS["gfa_buffer"],
                      gfa_edge_distance=_COLLISION_DEFAULTS["gfa_edge_distance"],
                      gfa_half_length=_COLLISION_DEFAULTS["gfa_half_length"])


def robot_logic(inst, params=None):
    """(RobotLogic, unknown override ids) configured as the robot node is by ``params`` (missing keys:
    :data:`ROBOT_DEFAULTS`): the one place that turns those parameters into a collision model."""
    from ..collision import CollisionModel

    p = {**ROBOT_DEFAULTS, **(params or {})}
    logic = RobotLogic(inst, p["park_alpha"], p["park_beta"], collision_mode=p["collision_mode"])
    if p["collision_mode"] == "off":
        return logic, []
    overrides = {int(i): float(v) for i, v in zip(p["buffer_override_ids"], p["buffer_override_values"]) if int(i) > 0}
    known = set(int(q) for q in logic.inst.robots.positioner_id)
    unknown = sorted(set(overrides) - known)
    overrides = {i: v for i, v in overrides.items() if i in known}
    logic.collisions = CollisionModel(
        logic.inst.metrology, buffer=p["collision_buffer"], buffers=overrides or None,
        fiducial_buffer=p["fiducial_buffer"], gfa_buffer=p["gfa_buffer"], gfa_edge_distance=p["gfa_edge_distance"],
        gfa_half_length=p["gfa_half_length"], fallback_alpha=p["park_alpha"], fallback_beta=p["park_beta"])
    return logic, unknown


# --------------------------------------------------------------------------- guider


def expected_guide_pixels(inst, observation, stars):
    """Guide stars (GUIDE_STARS columns) -> (gfa_id, catalog_id, x_pix, y_pix, magnitude, on_chip)."""
    gfa = np.asarray(stars["gfa_id"], np.int64)
    x, y, ok = inst.convert(stars["ra"], stars["dec"], from_frame="icrs", to_frame="guide", observation=observation,
                            gfa=gfa, pmra=stars["pmra"], pmdec=stars["pmdec"], parallax=stars["parallax"],
                            epoch=stars["epoch"])
    return dict(gfa_id=gfa.astype(np.int32), catalog_id=np.asarray(stars["catalog_id"], np.int64),
                x_pix=np.asarray(x, float), y_pix=np.asarray(y, float),
                magnitude=np.asarray(stars["magnitude"], np.float32), design_id=_design_of(stars, len(gfa))), \
        np.asarray(ok, bool)


def _design_of(rows, n):
    """The ``design_id`` column of ``rows`` (-1 where it has none), as int32 of length ``n``."""
    if "design_id" in rows:
        return np.asarray(rows["design_id"], np.int32).reshape(n)
    return np.full(n, -1, np.int32)


def match_by_catalog_id(expected, measured):
    """Indices (i_expected, i_measured) of rows sharing a catalog_id (>= 0) and a gfa_id."""
    key_e = {(int(g), int(c)): i for i, (g, c) in enumerate(zip(expected["gfa_id"], expected["catalog_id"])) if c >= 0}
    ie, im = [], []
    for j, (g, c) in enumerate(zip(measured["gfa_id"], measured["catalog_id"])):
        i = key_e.get((int(g), int(c)))
        if i is not None:
            ie.append(i)
            im.append(j)
    return np.array(ie, np.int64), np.array(im, np.int64)


@quiet
def fit_similarity(src, dst):
    """Least-squares similarity ``dst = k R(theta) src + t`` of (N, 2) arrays.

    Returns (k, theta deg, tx, ty, rms of the residuals)."""
    src = np.asarray(src, float)
    dst = np.asarray(dst, float)
    n = len(src)
    a = np.zeros((2 * n, 4))
    a[0::2] = np.column_stack([src[:, 0], -src[:, 1], np.ones(n), np.zeros(n)])
    a[1::2] = np.column_stack([src[:, 1], src[:, 0], np.zeros(n), np.ones(n)])
    rhs = dst.reshape(-1)
    p, *_ = np.linalg.lstsq(a, rhs, rcond=None)
    res = a @ p - rhs
    rms = float(np.sqrt(np.mean(res[0::2] ** 2 + res[1::2] ** 2)))
    return float(np.hypot(p[0], p[1])), float(np.degrees(np.arctan2(p[1], p[0]))), float(p[2]), float(p[3]), rms


def similarity_transform(xy, scale_ratio, rotation_deg, offset):
    """``xy`` (N, 2) mm scaled by ``scale_ratio``, rotated by ``rotation_deg`` about the origin, then offset."""
    t = np.radians(rotation_deg)
    c, s = np.cos(t), np.sin(t)
    x, y = xy[:, 0], xy[:, 1]
    return np.column_stack([scale_ratio * (c * x - s * y) + offset[0], scale_ratio * (s * x + c * y) + offset[1]])


class GuiderModel:
    """Guider scale estimation and filtering.

    :meth:`update` takes one exposure: matched expected and measured pixels per GFA and the scale
    the expected pixels were computed with. Both are converted to wok mm through each GFA's
    tangent frame and a similarity (scale, rotation, offset) is fitted across all cameras. The
    exposure's scale estimate is ``basis_scale / k`` (the wok is focal / scale). A fit is rejected
    when it has fewer than ``min_stars`` stars, an RMS above ``max_rms_mm``, or a scale more than
    ``max_jump_ppm`` from the applied scale. Accepted fits enter a timestamped history; the target
    scale is a sigma-clipped (``clip_sigma``), recency-weighted (e-folding ``recency_s``) mean of
    the fits younger than ``max_age_s``, used only with at least ``min_points`` of them (fewer:
    the applied scale is held; none: the target is ``default_scale``). The applied scale moves
    towards the target by at most ``max_step_ppm`` per update.
    """

    def __init__(self, instrument, *, default_scale=None, min_stars=4, max_rms_mm=0.05, max_jump_ppm=2000.0,
                 min_points=3, max_age_s=600.0, recency_s=120.0, clip_sigma=3.0, max_step_ppm=100.0):
        self.inst = instrument if isinstance(instrument, Instrument) else Instrument(instrument)
        self.default_scale = self.inst.site.scale if default_scale is None else float(default_scale)
        self.min_stars, self.max_rms_mm, self.max_jump_ppm = int(min_stars), float(max_rms_mm), float(max_jump_ppm)
        self.min_points, self.max_age_s, self.recency_s = int(min_points), float(max_age_s), float(recency_s)
        self.clip_sigma, self.max_step_ppm = float(clip_sigma), float(max_step_ppm)
        self.applied_scale = self.default_scale
        self.history = []  # (time_s, scale)

    def to_wok(self, gfa_id, x_pix, y_pix):
        x, y, _ = self.inst.convert(x_pix, y_pix, from_frame="guide", to_frame="wok", gfa=gfa_id)
        return np.column_stack([np.ravel(x), np.ravel(y)])

    def target_scale(self, time_s):
        recent = [(t, s) for t, s in self.history if 0.0 <= time_s - t <= self.max_age_s]
        if not recent:
            return self.default_scale
        if len(recent) < self.min_points:
            return self.applied_scale
        t = np.array([r[0] for r in recent])
        s = np.array([r[1] for r in recent])
        w = np.exp(-(time_s - t) / self.recency_s)
        keep = np.ones(len(s), bool)
        for _ in range(5):
            mean = np.average(s[keep], weights=w[keep])
            sd = np.std(s[keep])
            new = np.abs(s - mean) <= max(self.clip_sigma * sd, 1e-12)
            if new.sum() < self.min_points or np.array_equal(new, keep):
                break
            keep = new
        return float(np.average(s[keep], weights=w[keep]))

    def update(self, time_s, gfa_id, expected_pix, measured_pix, basis_scale):
        """One exposure at ``time_s`` (s): ``gfa_id`` (N,), ``expected_pix`` / ``measured_pix`` (N, 2)
        matched rows, ``basis_scale`` the scale of the expected pixels. Returns a dict of the
        GUIDER_SCALE columns (except field_id)."""
        gfa_id = np.asarray(gfa_id, np.int64)
        expected_pix = np.asarray(expected_pix, float).reshape(-1, 2)
        measured_pix = np.asarray(measured_pix, float).reshape(-1, 2)
        # a centroid further than 1e5 pixels from a 2048-pixel chip is garbage, not a star (and would
        # overflow the fit)
        good = (np.abs(expected_pix) < 1e5).all(1) & (np.abs(measured_pix) < 1e5).all(1)
        n = int(good.sum())
        out = dict(scale=float("nan"), rotation=float("nan"), offset_x=float("nan"), offset_y=float("nan"),
                   rms=float("nan"), n_stars=n, accepted=0)
        if n >= max(self.min_stars, 2):
            src = self.to_wok(gfa_id[good], expected_pix[good, 0], expected_pix[good, 1])
            dst = self.to_wok(gfa_id[good], measured_pix[good, 0], measured_pix[good, 1])
            k, rot, tx, ty, rms = fit_similarity(src, dst)
            est = float(basis_scale) / k
            out.update(scale=est, rotation=rot, offset_x=tx, offset_y=ty, rms=rms)
            jump_ppm = abs(est / self.applied_scale - 1.0) * 1e6
            if rms <= self.max_rms_mm and jump_ppm <= self.max_jump_ppm:
                out["accepted"] = 1
                self.history.append((float(time_s), est))
        self.history = [(t, s) for t, s in self.history if time_s - t <= self.max_age_s]
        target = self.target_scale(float(time_s))
        step = self.max_step_ppm * 1e-6 * self.applied_scale
        self.applied_scale += float(np.clip(target - self.applied_scale, -step, step))
        out["applied_scale"] = self.applied_scale
        return out


class CameraModel:
    """Simulated guide cameras: the true sky with a true scale, rotation (deg) and offset (mm)
    applied in the wok, then wok -> guide pixels with seeded Gaussian centroid noise (pix).

    ``scale_table`` (optional) = (times s since the Unix epoch, scales): a time-dependent true
    scale, interpolated linearly (held at the ends) by :meth:`scale_at`; without it the true
    scale is the constant ``true_scale``."""

    def __init__(self, instrument, *, true_scale=None, rotation=0.0, offset_x=0.0, offset_y=0.0, noise_pix=0.05,
                 seed=0, scale_table=None):
        self.inst = instrument if isinstance(instrument, Instrument) else Instrument(instrument)
        self.true_scale = self.inst.site.scale if true_scale is None else float(true_scale)
        self.rotation, self.offset = float(rotation), (float(offset_x), float(offset_y))
        self.noise_pix = float(noise_pix)
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self.scale_table = None
        if scale_table is not None and len(scale_table[0]):
            ts, sc = (np.asarray(v, float) for v in scale_table)
            if ts.shape != sc.shape or np.any(np.diff(ts) <= 0):
                raise InputError("camera scale_table: times must increase and match the scales one to one")
            self.scale_table = (ts, sc)

    def scale_at(self, time_ns):
        """The true scale at ``time_ns`` (Unix ns)."""
        if self.scale_table is None:
            return self.true_scale
        return float(np.interp(time_ns * 1e-9, *self.scale_table))

    def centroids(self, observation_true, stars, time_ns=None):
        """``observation_true`` must carry the true scale. Returns dict of GUIDER_CENTROIDS columns (on-chip only).

        With ``time_ns`` the noise comes from a generator seeded by (seed, time_ns): the same
        exposure time always gets the same noise, whatever was simulated before it."""
        gfa = np.asarray(stars["gfa_id"], np.int64)
        x, y, ok = self.inst.convert(stars["ra"], stars["dec"], from_frame="icrs", to_frame="wok",
                                     observation=observation_true, wavelength="gfa", pmra=stars["pmra"], pmdec=stars["pmdec"],
                                     parallax=stars["parallax"], epoch=stars["epoch"])
        xy = similarity_transform(np.column_stack([np.ravel(x), np.ravel(y)]), 1.0, self.rotation, self.offset)
        px, py, on = self.inst.convert(xy[:, 0], xy[:, 1], from_frame="wok", to_frame="guide", gfa=gfa)
        rng = self.rng if time_ns is None else np.random.default_rng([self.seed, int(time_ns)])
        px = np.asarray(px, float) + rng.normal(0.0, self.noise_pix, len(gfa))
        py = np.asarray(py, float) + rng.normal(0.0, self.noise_pix, len(gfa))
        keep = np.asarray(ok, bool) & np.asarray(on, bool)
        mag = np.asarray(stars["magnitude"], float)
        flux = 10.0 ** (-0.4 * (mag - 25.0))
        return dict(gfa_id=gfa[keep].astype(np.int32), catalog_id=np.asarray(stars["catalog_id"], np.int64)[keep],
                    x_pix=px[keep], y_pix=py[keep], flux=np.where(np.isfinite(flux), flux, 0.0)[keep],
                    design_id=_design_of(stars, len(gfa))[keep])


__all__ = ["CameraModel", "FieldJoin", "FieldLogic", "InputGate", "StampSequencer", "GuiderModel", "PointingLogic", "RobotLogic", "boresight_from_row",
           "check_boresight_row", "design_columns", "expected_guide_pixels", "fit_similarity",
           "match_by_catalog_id", "similarity_transform", "wrap180", "jd_to_unix_ns"]


# --------------------------------------------------------------------------- joins and freshness (contract v2)


class InputGate:
    """Order and freshness of one input stream, by header stamp (ns).

    * Order: a stamp not after the last accepted one is refused (``strict``: one output per
      stamp; otherwise only older stamps are refused). The reason: a re-delivered or
      overtaken input must not produce a second output for an update already answered.
    * Freshness: with ``max_age_s`` > 0, an input stamped more than ``max_age_s`` before the
      node clock ``now_ns`` is not acted on (a restarted node's latched input, a table delivered
      late after a link outage). A clock reading <= 0 (sim time before the first ``/clock``)
      cannot age anything: the age is not checked then.
    * :meth:`reset`: a clock that jumped backwards (``fps-replay --clock --loop``, a restarted
      simulation) starts the order again instead of refusing everything as stale.
    """

    def __init__(self, what, max_age_s=0.0, strict=True):
        self.what = what
        self.max_age_s = float(max_age_s)
        self.strict = bool(strict)
        self.last_ns = None

    def refuse(self, t, now_ns):
        """None if input stamped ``t`` may be acted on, else (problem key, message)."""
        t = int(t)
        if self.last_ns is not None and (t <= self.last_ns if self.strict else t < self.last_ns):
            return (f"stale_{self.what}", f"ignored {self.what.replace('_', ' ')} stamped {t} ns: not after the last "
                                          f"one used ({self.last_ns} ns)")
        if self.max_age_s > 0 and now_ns is not None and now_ns > 0 and (now_ns - t) > self.max_age_s * NS:
            return (f"old_{self.what}", f"ignored {self.what.replace('_', ' ')} stamped {t} ns: "
                                        f"{(now_ns - t) / NS:.3f} s old, beyond max_input_age_s {self.max_age_s:g} s")
        return None

    def accept(self, t):
        self.last_ns = int(t)

    def reset(self):
        self.last_ns = None


class StampSequencer:
    """Strictly increasing output stamps from a clock that may stand still (contract v2: one
    boresight per stamp). ``next(now_ns)`` is ``now_ns`` when the clock moved on; when it has not
    (a field change published at the same clock reading as the last tick) the stamp is 1 ns after
    the last one -- and the values are computed for that stamp, so the record stays true. A clock
    more than ``jump_ns`` behind the last stamp jumped backwards: the sequence starts again."""

    def __init__(self, jump_ns=1_000_000):
        self.last_ns = None
        self.jump_ns = int(jump_ns)

    def next(self, now_ns):
        now_ns = int(now_ns)
        if self.last_ns is not None and self.last_ns - self.jump_ns < now_ns <= self.last_ns:
            now_ns = self.last_ns + 1
        self.last_ns = now_ns
        return now_ns


EMPTY_DESIGN = -2  #: key of a design that has no targets (its id cannot travel on zero rows)


class FieldJoin:
    """The field node's joins, by identity (contract v2); no rclpy.

    * **Design.** Targets are kept per ``design_id`` (the last ``keep_designs`` designs). A
      boresight names its design and is projected only with that design's targets; if they have
      not arrived yet it waits for them. A field change is therefore atomic: a new design's targets
      are never projected at an old boresight, nor old targets at a new one. A boresight of no
      design (``design_id`` < 0: the pointing node before any design) is not projected.
    * **Scale in force** at boresight ``t``: the newest guider scale stamped strictly before ``t``
      (the site default when there is none); its value and stamp travel with the output (lineage
      columns ``scale``, ``scale_stamp_ns``). The one remaining ordering rule, and its reason: the
      guider answers boresight ``p`` with a scale stamped ``p``, on another topic than the
      boresights, so the boresight after ``p`` can arrive before that scale. While the guider is
      *answering* -- it is up (its start-up row, ``exposure_ns`` 0) or a scale stamped with a
      boresight's stamp has arrived, and no wait has timed out since -- boresight ``t`` waits up to
      ``wait_s`` (wall seconds) for the scale of ``p``; then the output depends on the stamps only,
      however late a scale is delivered. A wait that times out (the guider died, or has no stars)
      ends "answering" until the next answer, so a silent guider costs one wait, not one per update.
      The scale is a property of the telescope, not of a design: it carries over a field change.
    * **Order and age** of boresights: :class:`InputGate` (``max_age_s``).

    Every method returns a list of events: ``("publish", t, columns)``, ``("problem", key,
    message)`` or ``("resolve", key)``.
    """

    def __init__(self, logic, *, wait_s=1.0, max_age_s=0.0, keep_designs=4, keep_scales=256):
        self.logic = logic
        self.wait_s = float(wait_s)
        self.gate = InputGate("boresight", max_age_s)
        self.keep_designs, self.keep_scales = int(keep_designs), int(keep_scales)
        self.targets = {}  # design_id -> target columns, insertion order = arrival
        self.scales = []  # (stamp ns, applied scale), sorted by stamp, one per stamp
        self._arrivals = collections.OrderedDict()  # stamp -> None, in arrival order (the bound)
        self.pending = None  # dict(row, t, design, prev, deadline, waits_for)
        self.last_seen = None  # stamp of the last boresight received (answered or pending)
        self.before_last = None
        self.answering = False  # the guider answers boresights (see the class doc)
        self.recent = collections.deque(maxlen=256)  # stamps of the boresights received

    # -- inputs
    def add_targets(self, cols, wall_now=None):
        ids = np.unique(np.asarray(cols["design_id"], np.int64))
        if len(ids) > 1:
            raise InputError(f"design targets mix designs {ids.tolist()}: refused")
        # A design without targets has no rows to carry its id: kept as EMPTY_DESIGN, and a boresight of
        # a design whose targets have not come gets the empty table when the newest targets were empty
        # (zero rows cannot mix two designs).
        d = int(ids[0]) if len(ids) else EMPTY_DESIGN
        self.targets.pop(d, None)
        self.targets[d] = cols
        while len(self.targets) > self.keep_designs:
            self.targets.pop(next(iter(self.targets)))
        out = []
        p = self.pending
        if p is not None and p["waits_for"] == "targets" and (p["design"] == d or d == EMPTY_DESIGN):
            if self._must_wait(p["prev"], None):
                # Its targets came, but not yet the scale of the boresight before it: it waits for that
                # too, as if the targets had been there (a replay pass whose targets came late otherwise
                # projected its first update with an older scale than the next pass did).
                p["waits_for"] = "scale"
                p["deadline"] = (time.monotonic() if wall_now is None else wall_now) + self.wait_s
            else:
                out += self._release(None)
        return out

    def add_scale(self, stamp, value, wall_now=None, exposure_ns=None):
        """A guider scale stamped ``stamp``; ``exposure_ns`` 0 marks the guider's start-up row."""
        if exposure_ns == 0 or int(stamp) in self.recent:
            self.answering = True
        stamp = int(stamp)
        # A scale is a fact about its stamp: one sent again for the same stamp (a replay's next pass,
        # a republished row) replaces it. The bound drops the scales that arrived first (not the
        # oldest stamps: after a clock jump back the new scales are the oldest stamps).
        k = bisect.bisect_left(self.scales, (stamp, -math.inf))
        if k < len(self.scales) and self.scales[k][0] == stamp:
            del self.scales[k]
        bisect.insort(self.scales, (stamp, float(value)))
        self._arrivals.pop(stamp, None)
        self._arrivals[stamp] = None
        while len(self._arrivals) > self.keep_scales:
            old, _ = self._arrivals.popitem(last=False)
            j = bisect.bisect_left(self.scales, (old, -math.inf))
            if j < len(self.scales) and self.scales[j][0] == old:
                del self.scales[j]
        p = self.pending
        if p is not None and p["waits_for"] == "scale" and self._scale_arrived(p["prev"]):
            return self._release(None)
        return []

    def guider_present(self):
        """A guider publishes scales but none has arrived yet (DDS matched us late): expect its
        answers, as its start-up row would have said."""
        if not self.scales:
            self.answering = True

    def add_boresight(self, row, t, now_ns=None, wall_now=None):
        t = int(t)
        bad = self.gate.refuse(t, now_ns)
        if bad is not None:
            if bad[0] == "old_boresight" and (self.last_seen is None or t > self.last_seen):
                # In order but too old to act on: the guider answers it all the same, so the next
                # boresight waits for *its* scale (else it waited for an older one and the scale it got
                # depended on arrival: a loaded replay's passes differed).
                self.before_last, self.last_seen = self.last_seen, t
                self.recent.append(t)
            return [("problem", *bad)]
        out = [("resolve", "stale_boresight"), ("resolve", "old_boresight")]
        if self.pending is not None:  # a newer boresight: the waiting one goes now (scale) or never (targets)
            if self.pending["waits_for"] == "scale":
                out += self._release(None, late=True)
            else:
                out.append(("problem", "superseded", f"boresight {self.pending['t']} ns of design "
                                                     f"{self.pending['design']} superseded before its targets came"))
                self.pending = None
        d = int(row["design_id"])
        prev, before = self.last_seen, self.before_last
        self.before_last, self.last_seen = prev, t
        self.recent.append(t)
        if d < 0:
            return out + [("problem", "no_design", "boresight of no design (design_id -1): not projected")]
        self.gate.accept(t)
        wall_now = time.monotonic() if wall_now is None else wall_now
        p = dict(row=row, t=t, design=d, prev=prev, deadline=wall_now + self.wait_s, waits_for=None)
        if self._targets_of(d) is None:
            p["waits_for"] = "targets"
            self.pending = p
            return out + [("problem", "no_targets", f"boresight {t} ns of design {d}: its targets have not "
                                                    f"arrived; waiting")]
        if self._must_wait(prev, before):
            p["waits_for"] = "scale"
            self.pending = p
            return out
        self.pending = p
        return out + self._release(None)

    def poll(self, wall_now=None):
        """Release a boresight whose scale wait is over (call periodically)."""
        p = self.pending
        if p is None or p["waits_for"] != "scale":
            return []
        wall_now = time.monotonic() if wall_now is None else wall_now
        if self._scale_arrived(p["prev"]):
            return self._release(None)
        if wall_now >= p["deadline"]:
            return self._release(None, late=True)
        return []

    def reset(self):
        """The clock jumped backwards: forget the order -- the boresight gate, the waiting boresight,
        the previous stamps. Targets, scales and "answering" stay: they are facts about designs and
        stamps, not order. A replay's next pass re-sends the same scales for the same stamps (they
        replace the kept ones), and its first rows can be delivered before the jump is seen: wiping
        the scales here made the second pass of ``fps-replay --clock --loop`` use other scales than
        the first (a CI run caught it). A restarted simulation that sends different scales for the
        same stamps replaces them likewise; one with other stamps should restart the field node."""
        self.gate.reset()
        self.pending = None
        self.last_seen = self.before_last = None
        self.recent.clear()

    # -- rules
    def _targets_of(self, design):
        if design in self.targets:
            return self.targets[design]
        if self.targets and next(reversed(self.targets)) == EMPTY_DESIGN:
            return self.targets[EMPTY_DESIGN]
        return None

    def _scale_arrived(self, prev):
        return prev is not None and bool(self.scales) and self.scales[-1][0] >= prev

    def _must_wait(self, prev, before):
        return self.wait_s > 0 and self.answering and prev is not None and not self._scale_arrived(prev)

    def scale_for(self, t):
        """(stamp, value) of the newest guider scale stamped strictly before ``t``; (0, None) if none."""
        k = bisect.bisect_left(self.scales, (int(t), -math.inf))
        return self.scales[k - 1] if k else (0, None)

    def _release(self, _unused, late=False):
        p, self.pending = self.pending, None
        out = []
        if late:
            self.answering = False
            out.append(("problem", "scale_late", f"no guider scale for the boresight stamped {p['prev']} ns within "
                                                 f"{self.wait_s:g} s; using the newest one"))
        stamp, value = self.scale_for(p["t"])
        try:
            cols = self.logic.compute(self._targets_of(p["design"]), p["row"], p["t"], value, scale_stamp_ns=stamp)
        except FPSError as exc:
            return out + [("problem", "projection", f"cannot project the targets: {exc}")]
        return out + [("resolve", "no_targets"), ("publish", p["t"], cols)]


class ProblemEpisodes:
    """Which problem reports a node logs: each *episode* of a problem once.

    An episode of problem ``key`` starts at its first report (:meth:`start` returns True: log it)
    and lasts, whatever the number of reports (each still published on /diagnostics), until the
    problem clears (:meth:`clear`, called where the node next does that work without the problem).
    The next report after that starts a new episode and is logged again: a node logs when a
    problem starts and again when it starts anew, never only the first one in its lifetime, and
    never once per message while it lasts. ``episodes[key]`` counts the episodes so far.
    """

    def __init__(self):
        self.active = set()
        self.episodes = collections.Counter()

    def start(self, key):
        """A report of ``key``: True when it starts an episode (log it), False while one lasts."""
        if key in self.active:
            return False
        self.active.add(key)
        self.episodes[key] += 1
        return True

    def clear(self, key):
        """``key`` is not a problem (any more): True when this ends an episode."""
        if key in self.active:
            self.active.discard(key)
            return True
        return False


class Watchdog:
    """Says when an expected input stops: ``check(now_ns)`` is a message once more than
    ``timeout_s`` (node clock) have passed since the last :meth:`feed` (or since the first check,
    if it never came), None otherwise; ``timeout_s`` 0 disables it."""

    def __init__(self, what, timeout_s):
        self.what, self.timeout_s = what, float(timeout_s)
        self.last_ns = None
        self.since_ns = None

    def feed(self, now_ns):
        self.last_ns = int(now_ns)

    def check(self, now_ns):
        if self.timeout_s <= 0 or now_ns <= 0:
            return None
        ref = self.last_ns if self.last_ns is not None else self.since_ns
        if ref is None:
            self.since_ns = int(now_ns)
            return None
        if now_ns < ref:  # the clock went backwards: start watching again
            self.last_ns, self.since_ns = None, int(now_ns)
            return None
        quiet = (now_ns - ref) / NS
        if quiet > self.timeout_s:
            return f"no {self.what} for {quiet:.1f} s (watchdog_s {self.timeout_s:g})"
        return None


class MoveLogic:
    """The robot node's moves: the collision-free trajectory from where the robots are to a new
    configuration, and the fold after it (:mod:`fps_coords.paths`).

    ``model``: the :class:`fps_coords.collision.CollisionModel` the robot node checks with;
    ``fold_alpha`` / ``fold_beta`` (deg): the folded lattice the night starts and ends in;
    ``broken``: positioner ids that never move (kept out of the moving set, reported STUCK).
    ``alpha`` / ``beta`` (N,) deg: the configuration the robots were last sent to (the fold at
    start). Robots without a target in a configuration (unassigned, unreachable, lost to a
    collision: robot status flags not 0) stay at (or go to) the fold; the others move to the
    status' commanded angles."""

    def __init__(self, model, fold_alpha=10.0, fold_beta=170.0, broken=()):
        self.model = model
        self.fold_alpha, self.fold_beta = float(fold_alpha), float(fold_beta)
        ids = np.asarray(model.robots.positioner_id, np.int64)
        self.positioner_id = ids
        self.broken = sorted({int(b) for b in broken if int(b) != 0})
        unknown = sorted(set(self.broken) - set(ids.tolist()))
        if unknown:
            raise InputError(f"broken robots {unknown} are not robots of this wok")
        self.alpha = np.full(len(ids), self.fold_alpha)
        self.beta = np.full(len(ids), self.fold_beta)
        self.legs = None  # the moves since the last unfold from the fold (unfold, corrections), or None
        self.design_id = None  # design of the configuration the robots were last sent to

    def targets(self, status):
        """(alpha, beta) deg (N,) end pose of the move to robot status ``status`` (columns)."""
        ids = np.asarray(status["positioner_id"], np.int64)
        if not np.array_equal(ids, self.positioner_id):
            raise InputError("robot status rows are not the wok's robots in RobotTable order")
        go = (np.asarray(status["flags"]) == 0) & (np.asarray(status["catalog_id"]) >= 0)
        ta = np.where(go, np.asarray(status["alpha"], float), self.fold_alpha)
        tb = np.where(go, np.asarray(status["beta"], float), self.fold_beta)
        brk = np.isin(ids, self.broken)
        return np.where(brk, self.alpha, ta), np.where(brk, self.beta, tb)

    def folded(self):
        return bool(np.all(np.abs(self.alpha - self.fold_alpha) < 1e-9) and np.all(np.abs(self.beta - self.fold_beta) < 1e-9))

    def unfold(self, status):
        """The :class:`fps_coords.paths.PathPlan` from where the robots are to ``status``' configuration.
        Only a clean plan (its executed path proven collision-free) becomes the robots' configuration."""
        from ..paths import plan_paths

        ta, tb = self.targets(status)
        from_fold = self.folded()
        plan = plan_paths(self.model, ta, tb, start_alpha=self.alpha, start_beta=self.beta,
                          fold_alpha=self.fold_alpha, fold_beta=self.fold_beta, broken=self.broken or None)
        if plan.clean:
            self.alpha, self.beta = plan.alpha[-1].copy(), plan.beta[-1].copy()
            self.legs = [plan] if from_fold else None
            self.design_id = int(np.asarray(status["design_id"])[0]) if len(status["design_id"]) else -1
        return plan

    def fold(self):
        """The fold of the current configuration (None when the robots are folded already): when
        the robots came from the fold (an unfold, then FVC corrections) and are where the last of
        those moves ended, those moves time-reversed in reverse order (each was verified, so their
        reverse is collision-free and ends exactly at the fold); else a plan of its own. A plan that
        does not start where the robots are (a robot the search could not reach from the fold)
        is returned not clean (``info['start_mismatch']``): never to be published."""
        import dataclasses

        from ..paths import PathStatus, concatenate, plan_fold

        if self.folded():
            return None
        plan = None
        if self.legs:
            end = self.legs[-1]
            if np.array_equal(end.alpha[-1], self.alpha) and np.array_equal(end.beta[-1], self.beta):
                plan = concatenate([p.reversed() for p in reversed(self.legs)], direction="fold")
                # the unfold's statuses say what it did; in its reverse every robot but a stuck one reaches the fold
                stuck = np.asarray(self.legs[0].status) == PathStatus.STUCK
                plan = dataclasses.replace(plan, status=np.where(stuck, PathStatus.STUCK,
                                                                 PathStatus.REACHED).astype(np.int8),
                                           reason=np.where(stuck, self.legs[0].reason, ""))
        if plan is None:
            plan = plan_fold(self.model, self.alpha, self.beta, fold_alpha=self.fold_alpha, fold_beta=self.fold_beta,
                             broken=self.broken or None)
            off = np.maximum(np.abs(plan.alpha[0] - self.alpha), np.abs(plan.beta[0] - self.beta))
            if (off > 1e-6).any():
                bad = self.positioner_id[off > 1e-6][:10].tolist()
                plan = dataclasses.replace(plan, clean=False, info=dict(plan.info, start_mismatch=bad))
        if plan.clean:
            self.alpha, self.beta = plan.alpha[-1].copy(), plan.beta[-1].copy()
            self.legs = None
        return plan

    def correct(self, start_alpha, start_beta, new_alpha, new_beta, tolerance_deg=1e-6):
        """The correction move (:func:`fps_coords.paths.plan_correction`) from the configuration to
        (``new_alpha``, ``new_beta``) deg (N,), computed by the FVC from an image of the robots
        commanded to (``start_alpha``, ``start_beta``): refused (InputError) unless that is where the
        robots were last sent (within ``tolerance_deg``), or when it moves a broken robot. A clean
        plan becomes the robots' configuration."""
        from ..paths import plan_correction

        sa, sb, na, nb = (np.asarray(v, float) for v in (start_alpha, start_beta, new_alpha, new_beta))
        n = len(self.positioner_id)
        if any(v.shape != (n,) for v in (sa, sb, na, nb)):
            raise InputError(f"a correction needs {n} start and new angles (RobotTable order)")
        off = np.maximum(np.abs(sa - self.alpha), np.abs(sb - self.beta))
        if not np.all(off <= tolerance_deg):
            r = int(np.argmax(off))
            raise InputError(f"the correction was computed for robot {int(self.positioner_id[r])} at "
                             f"({sa[r]:.4f}, {sb[r]:.4f}) deg, but it was sent to ({self.alpha[r]:.4f}, "
                             f"{self.beta[r]:.4f}) deg: an image of another configuration")
        stuck = np.isin(self.positioner_id, self.broken)
        brk = stuck & ((na != sa) | (nb != sb))
        if brk.any():
            raise InputError(f"the correction moves broken robots {self.positioner_id[brk][:10].tolist()}")
        plan = plan_correction(self.model, self.alpha, self.beta, na, nb)
        if stuck.any():  # a broken robot is reported as such in every move record
            import dataclasses

            from ..paths import PathStatus

            plan = dataclasses.replace(plan, status=np.where(stuck, PathStatus.STUCK, plan.status).astype(np.int8),
                                       reason=np.where(stuck, "broken: never moved", plan.reason))
        if plan.clean:
            self.alpha, self.beta = plan.alpha[-1].copy(), plan.beta[-1].copy()
            if self.legs is not None:
                self.legs.append(plan)
        return plan

    def records(self, plan, field_id, design_id, config_stamp_ns):
        """ROBOT_MOVES columns of ``plan``."""
        n = len(self.positioner_id)
        full = lambda v, dt: np.full(n, v, dt)  # noqa: E731
        return dict(field_id=full(field_id, np.int32), positioner_id=self.positioner_id.astype(np.int32),
                    status=np.asarray(plan.status, np.uint8), unfold=full(MoveKind[plan.direction.upper()], np.uint8),
                    target_alpha=np.asarray(plan.alpha[-1], float), target_beta=np.asarray(plan.beta[-1], float),
                    duration=full(plan.duration, float), min_clearance=full(plan.min_clearance, float),
                    plan_time=full(plan.plan_time, float), design_id=full(design_id, np.int32),
                    config_stamp_ns=full(int(config_stamp_ns), np.int64))
