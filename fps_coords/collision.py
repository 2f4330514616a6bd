"""Collision model of the wok: every robot's beta arm against its neighbours, fiducials and GFAs.

Geometry (all lengths mm, wok coordinates unless stated):

* **Beta arm.** Each robot's beta arm is a segment in its beta-arm frame (origin on the beta
  axis, +x towards the metrology fibre) from (0, 0) to (L, 0), L = 16.2 - d with
  d = sqrt(b^2 + 0.3^2) - 0.55 and b the robot's collision buffer: the segment grown by b (a
  capsule) encloses the arm's flat tip. It is placed with the robot's own metrology: the beta
  axis is the point (0, 0) of the beta-arm frame and the segment end the point (L, 0), both
  taken to tangent coordinates by :func:`fps_coords.positioner.positioner_to_tangent` (beta axis
  at l_alpha (cos a, sin a), a = alpha + alpha_offset; the segment runs along beta-arm +x, so
  its direction is a + beta + beta_offset whatever the fibres' theta_F) and to the wok by
  :func:`fps_coords.tangent.tangent_to_wok` (origin, axes and the measured dx, dy offset).
* **Fiducials** are points with a buffer (default 1.5 mm).
* **GFAs** are segments along the edge of the 27.648 mm chip (2048 px of 13.5 um) that faces
  the robots, with a buffer (default 0.5 mm: the segment is the physical edge itself, so the
  buffer is only a metrology margin, unlike a fiducial point that stands for a round ferrule).
  The facing edge is, of the chip's four edges, the one whose midpoint is nearest the wok
  centre; for the shipped metrology that is the edge at tangent y = -13.824 mm (the GFA +y axis
  points away from the wok centre). ``gfa_edge_distance`` / ``gfa_half_length`` move and resize
  that edge (e.g. to model the camera housing rather than the chip): see :class:`CollisionModel`.

Two elements collide when the distance between their segments is **less than** the sum of their
buffers. The *separation* of a pair is that distance minus the sum of the buffers (mm; negative
means overlap; segments that cross have distance 0, so separation -(b_i + b_j)).

Robot pairs that can touch at all are found once from the metrology: alpha axes (tangent
(0, 0) in wok coordinates) closer than reach_i + reach_j + b_i + b_j (+ 0.5 mm margin), where
reach = l_alpha + L bounds the distance of the segment from the alpha axis (the brief's
2 (reach + buffer) for equal robots). Likewise for robot-fiducial and robot-GFA pairs. The
check itself is one vectorised pass over those pairs: a bounding-circle prefilter, then the
closed-form segment-segment distance of :func:`segment_distance`.

Angles are *commanded* alpha, beta (deg), arrays aligned with the :class:`RobotTable` order
(sorted by positioner id). A robot pose that is non-finite or has beta outside [0, 180] is
*invalid*: it is never declared clean (its geometry, when finite, is still checked).

Entry points (:class:`CollisionModel`, built once per wok):

* :meth:`~CollisionModel.check` (alias ``collided``): a :class:`CollisionReport`.
* :meth:`~CollisionModel.resolve`: send losing robots to their fallback pose (default folded,
  alpha 0 / beta 180) until clean, or (``mode="refuse"``) only report; a :class:`Resolution`
  with per-robot ``lost`` / ``reason`` (:class:`Conflict`) / conflicting element. Rank: assigned
  before unassigned, then higher priority, then lower positioner id.
* :meth:`~CollisionModel.clearance` (one robot, many candidate poses) and
  :meth:`~CollisionModel.clearance_each` (every robot alone at a candidate pose) against the
  current poses of the others: for design generators.

What the shipped metrology gives (tests/test_collision.py checks it): the folded wok is clean
with the default buffers on both woks (closest folded pair 6.99 mm apart after buffers at APO,
7.30 mm at LCO; closest robot-fiducial 12.1 mm; it stays clean up to a uniform robot buffer of
~7.08 mm APO / ~7.23 mm LCO). No robot can reach a GFA *chip edge*: the edges are >= 61.6 mm
from every alpha axis and a capsule reaches <= 24.2 mm, so GFA collisions only appear with
``gfa_edge_distance`` / ``gfa_half_length`` describing something nearer, such as the housing.
"""

import enum
from dataclasses import dataclass

import numpy as np

from ._arrays import as_float, quiet, wrap180
from .calibration import Metrology, load_metrology
from .errors import ConfigurationError, InputError
from .guide import CCD_PIXELS, PIXEL_SIZE_UM
from .positioner import BETA_MAX, BETA_MIN, positioner_to_tangent
from .tangent import tangent_to_wok

#: Length of the beta arm from the beta axis to its flat tip (mm).
BETA_ARM_LENGTH = 16.2
#: Constants of d = sqrt(b^2 + TIP_HALF_WIDTH^2) - TIP_SETBACK (mm), the shortening of the
#: beta segment that makes the capsule of radius b enclose the arm's flat tip.
TIP_HALF_WIDTH = 0.3
TIP_SETBACK = 0.55
#: Default collision buffers (mm). These constants and :data:`COLLISION_DEFAULTS` are the one
#: definition of the collision defaults: CollisionModel's keyword defaults, the robot node's
#: parameter defaults (fps_coords.nodes.logic.ROBOT_DEFAULTS) and the design generator's model
#: (fps_coords.design.default_collision_model, plus its margin) all take them from here.
ROBOT_BUFFER = 2.0
FIDUCIAL_BUFFER = 1.5
GFA_BUFFER = 2.0
#: Half the side of a GFA chip (mm): 2048 px x 13.5 um / 2.
GFA_CHIP_HALF_WIDTH = CCD_PIXELS * PIXEL_SIZE_UM / 2000.0
#: Default GFA collision segment: the face of the camera *housing* towards the robots (distance
#: from the chip centre 51.8 mm, half length 56.5 mm, GFA tangent frame), with a 2 mm buffer --
#: what the robot node has always guarded on a night: 36 outer robots per wok can reach the housing,
#: none can reach the chip edge (13.824 mm), so guarding only the chip would let arms be commanded
#: into the cameras. Model the chip alone with gfa_edge_distance = gfa_half_length =
#: GFA_CHIP_HALF_WIDTH.
GFA_EDGE_DISTANCE = 51.8
GFA_HALF_LENGTH = 56.5
#: Default fallback ("folded") pose (deg, commanded).
FALLBACK_ALPHA, FALLBACK_BETA = 0.0, 180.0
#: The collision defaults, by CollisionModel keyword.
COLLISION_DEFAULTS = dict(buffer=ROBOT_BUFFER, fiducial_buffer=FIDUCIAL_BUFFER, gfa_buffer=GFA_BUFFER,
                          gfa_edge_distance=GFA_EDGE_DISTANCE, gfa_half_length=GFA_HALF_LENGTH,
                          fallback_alpha=FALLBACK_ALPHA, fallback_beta=FALLBACK_BETA)
#: Extra distance (mm) when building neighbour lists, so that rounding in the frame transforms
#: (axes orthonormal to 1e-6, checked by the loader) can never drop a pair that can touch.
NEIGHBOUR_MARGIN = 0.5
#: Two commanded poses closer than this (deg) are the same pose (used to tell "at fallback").
POSE_TOLERANCE = 1e-9


class Conflict(enum.IntEnum):
    """Why a robot lost its target or is flagged (``reason`` of :class:`Resolution`)."""

    NONE = 0  #: no conflict.
    ROBOT = 1  #: collides with another robot (when moved: one ranked above it); conflict: its positioner id.
    FOLDED_ROBOT = 2  #: collides with a robot at its fallback pose, which cannot move further.
    FIDUCIAL = 3  #: collides with a fiducial (conflict: the fiducial id).
    GFA = 4  #: collides with a GFA (conflict: the GFA id).
    INVALID_POSE = 5  #: commanded pose non-finite or beta outside [0, 180].


def beta_segment_length(buffer):
    """Length L (mm) of the beta-arm collision segment for collision buffer ``buffer`` (mm).

    L = 16.2 - (sqrt(b^2 + 0.3^2) - 0.55); broadcasts.
    """
    b = np.asarray(buffer, dtype=np.float64)
    return BETA_ARM_LENGTH - (np.sqrt(b * b + TIP_HALF_WIDTH ** 2) - TIP_SETBACK)


# --------------------------------------------------------------------------- geometry kernel
def _segment_distance_xy(ax, ay, ux, uy, bx, by, vx, vy):
    """Distance between segments A = a + s u and B = b + t v, s, t in [0, 1] (all broadcast).

    In the plane the distance is 0 when the segments cross properly, otherwise the smallest of
    the four endpoint-to-segment distances. That form has no special cases: parallel and
    collinear segments are handled by the endpoint distances (an overlap puts an endpoint on
    the other segment), zero-length segments (points) by a zero clamp parameter.
    """
    wx = bx - ax  # b - a
    wy = by - ay
    uu = ux * ux + uy * uy
    vv = vx * vx + vy * vy
    with np.errstate(divide="ignore"):
        inv_uu = np.where(uu > 0.0, 1.0 / uu, 0.0)
        inv_vv = np.where(vv > 0.0, 1.0 / vv, 0.0)
    wu = wx * ux + wy * uy
    wv = wx * vx + wy * vy
    uv = ux * vx + uy * vy

    def clamp01(t):
        return np.minimum(np.maximum(t, 0.0), 1.0)

    # b onto A: |w - t u|^2
    t = clamp01(wu * inv_uu)
    d2 = (wx - t * ux) ** 2 + (wy - t * uy) ** 2
    # b + v onto A: |w + v - t u|^2
    t = clamp01((wu + uv) * inv_uu)
    d2 = np.minimum(d2, (wx + vx - t * ux) ** 2 + (wy + vy - t * uy) ** 2)
    # a onto B: |-w - t v|^2
    t = clamp01(-wv * inv_vv)
    d2 = np.minimum(d2, (wx + t * vx) ** 2 + (wy + t * vy) ** 2)
    # a + u onto B: |u - w - t v|^2
    t = clamp01((uv - wv) * inv_vv)
    d2 = np.minimum(d2, (ux - wx - t * vx) ** 2 + (uy - wy - t * vy) ** 2)
    # Proper crossing: the endpoints of each segment strictly on opposite sides of the other.
    c_uw = ux * wy - uy * wx
    c_uv = ux * vy - uy * vx
    c_vw = vx * wy - vy * wx
    crossing = (c_uw * (c_uw + c_uv) < 0.0) & (c_vw * (c_vw + c_uv) < 0.0)
    return np.where(crossing, 0.0, np.sqrt(d2))


def segment_distance(p0, p1, q0, q1):
    """Distance (mm) between segments p0-p1 and q0-q1 (arrays (..., 2) mm that broadcast).

    Exact closed form, robust for crossing, parallel, collinear and zero-length segments.
    """
    p0, p1, q0, q1 = (as_float(n, v) for n, v in (("p0", p0), ("p1", p1), ("q0", q0), ("q1", q1)))
    for name, v in (("p0", p0), ("p1", p1), ("q0", q0), ("q1", q1)):
        if v.ndim == 0 or v.shape[-1] != 2:
            raise InputError(f"{name} must have shape (..., 2), got {v.shape}")
    u, v = p1 - p0, q1 - q0
    d = _segment_distance_xy(p0[..., 0], p0[..., 1], u[..., 0], u[..., 1],
                             q0[..., 0], q0[..., 1], v[..., 0], v[..., 1])
    return d[()] if d.ndim == 0 else d


def gfa_collision_segments(gfas, *, edge_distance=GFA_CHIP_HALF_WIDTH, half_length=GFA_CHIP_HALF_WIDTH):
    """(G, 2, 2) wok mm: the collision segment of each GFA, endpoints [start, end].

    Of the four edges of the square centred on the GFA origin (tangent +-edge_distance along
    x_hat and y_hat), the one whose midpoint is nearest the wok centre faces the robots; the
    segment runs along it, ``half_length`` mm either side of that midpoint. Defaults: the chip
    edge (13.824 mm from the chip centre, full chip width).
    """
    ed = float(edge_distance)
    hl = float(half_length)
    if not (np.isfinite(ed) and ed >= 0 and np.isfinite(hl) and hl >= 0):
        raise ConfigurationError(f"GFA edge_distance {edge_distance!r} and half_length {half_length!r} must be "
                                 "finite and >= 0")
    g = len(gfas.gfa_id)
    # candidate edge midpoints and edge directions in the GFA tangent frame
    mids = np.array([[ed, 0.0], [-ed, 0.0], [0.0, ed], [0.0, -ed]])
    along = np.array([[0.0, 1.0], [0.0, 1.0], [1.0, 0.0], [1.0, 0.0]])
    out = np.empty((g, 2, 2))
    for k in range(g):  # six cameras, built once
        frame = dict(origin=gfas.origin[k], x_hat=gfas.x_hat[k], y_hat=gfas.y_hat[k])
        mx, my, _ = tangent_to_wok(mids[:, 0], mids[:, 1], **frame)
        e = int(np.argmin(mx * mx + my * my))
        p = mids[e] - hl * along[e], mids[e] + hl * along[e]
        ex, ey, _ = tangent_to_wok(np.array([p[0][0], p[1][0]]), np.array([p[0][1], p[1][1]]), **frame)
        out[k] = np.stack([ex, ey], -1)
    return out


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class CollisionReport:
    """Collision status of one configuration of all robots.

    Per robot (N,): ``collided`` (any geometric collision), ``with_robot``, ``with_fiducial``,
    ``with_gfa`` (bool), ``invalid`` (pose non-finite or beta outside [0, 180]).
    Pairs (only the colliding ones): ``robot_pairs`` (K, 2) row indices i < j with
    ``robot_separation`` (K,) mm; ``fiducial_pairs`` (Kf, 2) [robot row, fiducial row] with
    ``fiducial_separation``; ``gfa_pairs`` (Kg, 2) [robot row, GFA row] with
    ``gfa_separation``. Separation = distance - sum of buffers (mm), negative here.
    """

    collided: np.ndarray
    with_robot: np.ndarray
    with_fiducial: np.ndarray
    with_gfa: np.ndarray
    invalid: np.ndarray
    robot_pairs: np.ndarray
    robot_separation: np.ndarray
    fiducial_pairs: np.ndarray
    fiducial_separation: np.ndarray
    gfa_pairs: np.ndarray
    gfa_separation: np.ndarray

    @property
    def clean(self):
        """True only when no robot collides and every pose is valid."""
        return not (self.collided.any() or self.invalid.any())

    @property
    def n_conflicts(self):
        """Number of colliding pairs (robot-robot + robot-fiducial + robot-GFA)."""
        return len(self.robot_separation) + len(self.fiducial_separation) + len(self.gfa_separation)


@dataclass(frozen=True)
class Resolution:
    """Result of :meth:`CollisionModel.resolve`.

    ``alpha``, ``beta`` (N,) deg: the commanded angles to send (unchanged in refuse mode).
    ``moved`` (N,) bool: robots sent to their fallback pose. ``lost`` (N,) bool: assigned
    robots that will not reach their target (moved, or still colliding, or - refuse mode -
    colliding). ``reason`` (N,) :class:`Conflict` codes (int8) and ``conflict_index`` (N,) the
    row of the robot / fiducial / GFA it conflicted with (-1 if none); ``conflict_id`` (N,)
    object: that element's id (positioner id int, fiducial id str, GFA id int, or None).
    For a moved robot the reason is why it was moved; for a robot still colliding in the
    returned configuration and not moved (refuse mode, or already at fallback) it is its
    worst (most negative separation) remaining conflict.
    ``unresolved`` (N,) bool: robots that still collide (or are invalid) in the returned
    configuration. ``clean``: True only if a fresh check of the returned angles found nothing
    (``report`` is that check). ``rounds``: collision checks made while resolving.
    """

    alpha: np.ndarray
    beta: np.ndarray
    moved: np.ndarray
    lost: np.ndarray
    reason: np.ndarray
    conflict_index: np.ndarray
    conflict_id: np.ndarray
    unresolved: np.ndarray
    clean: bool
    report: CollisionReport
    rounds: int

    def describe(self, robots):
        """One line per flagged robot (moved, lost or unresolved), naming ids; ``robots`` the RobotTable."""
        lines = []
        for k in np.flatnonzero(self.moved | self.lost | self.unresolved):
            code = Conflict(int(self.reason[k]))
            tags = [t for t, m in (("moved", self.moved), ("lost", self.lost), ("unresolved", self.unresolved))
                    if m[k]]
            what = code.name.lower() + ("" if self.conflict_id[k] is None else f" {self.conflict_id[k]}")
            lines.append(f"robot {int(robots.positioner_id[k])}: {', '.join(tags)} ({what})")
        return lines


# --------------------------------------------------------------------------- the model
def _per_element(name, value, n, default, ids=None):
    """A (n,) float array from a scalar, an (n,) array or a dict {id: value} over ``default``."""
    if value is None:
        out = np.full(n, float(default))
    elif isinstance(value, dict):
        if ids is None:
            raise InputError(f"{name} cannot be a dict here")
        out = np.full(n, float(default))
        for key, v in value.items():
            out[ids(key)] = float(v)
    else:
        arr = as_float(name, value)
        if arr.ndim == 0:
            out = np.full(n, float(arr))
        elif arr.shape == (n,):
            out = arr.copy()
        else:
            raise InputError(f"{name} must be a scalar or shape ({n},), got shape {arr.shape}")
    return out


class CollisionModel:
    """The collision geometry of one wok, built once from its metrology.

    ``metrology``: a :class:`~fps_coords.calibration.Metrology`, an
    :class:`~fps_coords.instrument.Instrument` or a site name ("APO", "LCO").

    Buffers (mm, >= 0): ``buffer`` the global robot buffer (default 2.0), ``buffers`` per-robot
    overrides as an (N,) array in RobotTable order or a dict {positioner_id: b};
    ``fiducial_buffer`` scalar or (F,) (default 1.5); ``gfa_buffer`` scalar or (G,) (default 0.5).
    ``gfa_edge_distance``, ``gfa_half_length`` (mm) place the GFA collision segment (default:
    the chip edge facing the robots, see :func:`gfa_collision_segments`).
    ``fallback_alpha``, ``fallback_beta`` (deg, scalar or (N,)): the pose a robot is sent to by
    :meth:`resolve` (default folded, alpha 0 / beta 180).

    The model is immutable; build another for other buffers. Attributes: ``robots``,
    ``buffers`` (N,), ``segment_length`` (N,) mm, ``robot_pairs`` (P, 2) candidate neighbour
    rows i < j, ``fiducial_pairs`` (Pf, 2), ``gfa_pairs`` (Pg, 2), ``fiducial_xy`` (F, 2),
    ``gfa_segments`` (G, 2, 2) wok mm.
    """

    def __init__(self, metrology, *, buffer=ROBOT_BUFFER, buffers=None, fiducial_buffer=FIDUCIAL_BUFFER,
                 gfa_buffer=GFA_BUFFER, gfa_edge_distance=GFA_EDGE_DISTANCE,
                 gfa_half_length=GFA_HALF_LENGTH, fallback_alpha=FALLBACK_ALPHA,
                 fallback_beta=FALLBACK_BETA):
        if hasattr(metrology, "metrology"):  # an Instrument
            metrology = metrology.metrology
        if not isinstance(metrology, Metrology):
            metrology = load_metrology(metrology)
        self.metrology = metrology
        r = self.robots = metrology.robots
        n = self.n_robots = len(r)
        self.buffers = _per_element("buffers", buffers, n, float(buffer), ids=lambda pid: r.index(int(pid)))
        self.segment_length = beta_segment_length(self.buffers)
        bad = ~(np.isfinite(self.buffers) & (self.buffers >= 0) & (self.segment_length > 0))
        if bad.any():
            k = int(np.argmax(bad))
            raise InputError(f"collision buffer {self.buffers[k]!r} of robot {int(r.positioner_id[k])} must be "
                             f">= 0 and leave a beta segment of positive length")
        self.fiducial_xy = np.asarray(metrology.fiducials.xy, dtype=np.float64)
        self.gfa_segments = gfa_collision_segments(metrology.gfas, edge_distance=gfa_edge_distance,
                                                   half_length=gfa_half_length)
        nf, ng = len(self.fiducial_xy), len(self.gfa_segments)
        self.fiducial_buffers = _per_element("fiducial_buffer", fiducial_buffer, nf, FIDUCIAL_BUFFER)
        self.gfa_buffers = _per_element("gfa_buffer", gfa_buffer, ng, GFA_BUFFER)
        for name, b in (("fiducial_buffer", self.fiducial_buffers), ("gfa_buffer", self.gfa_buffers)):
            if not (np.isfinite(b) & (b >= 0)).all():
                raise InputError(f"{name} must be finite and >= 0, got {b[~(np.isfinite(b) & (b >= 0))][0]!r}")
        self.fallback_alpha = _per_element("fallback_alpha", fallback_alpha, n, FALLBACK_ALPHA)
        self.fallback_beta = _per_element("fallback_beta", fallback_beta, n, FALLBACK_BETA)
        fb_ok = (np.isfinite(self.fallback_alpha) & np.isfinite(self.fallback_beta)
                 & (self.fallback_beta >= BETA_MIN) & (self.fallback_beta <= BETA_MAX))
        if not fb_ok.all():
            k = int(np.argmax(~fb_ok))
            raise InputError(f"fallback pose ({self.fallback_alpha[k]!r}, {self.fallback_beta[k]!r}) of robot "
                             f"{int(r.positioner_id[k])} must be finite with beta in [0, 180]")
        self._kin = dict(alpha_length=r.alpha_length, alpha_offset=r.alpha_offset, beta_offset=r.beta_offset)
        self._frame = dict(origin=r.origin, x_hat=r.x_hat, y_hat=r.y_hat, offset=r.offset)
        self._fiber_x = np.stack([np.zeros(n), self.segment_length])  # (2, N) beta axis, segment end
        self._build_pairs()

    def __repr__(self):
        return (f"CollisionModel({self.metrology.site!r}, {self.n_robots} robots, {len(self.robot_pairs)} robot "
                f"pairs, {len(self.fiducial_pairs)} fiducial pairs, {len(self.gfa_pairs)} GFA pairs)")

    # ------------------------------------------------------------------ set-up
    def _build_pairs(self):
        n, r = self.n_robots, self.robots
        ax, ay, _ = tangent_to_wok(np.zeros(n), np.zeros(n), **self._frame)  # alpha axes
        self.alpha_axis = np.stack([ax, ay], -1)
        reach = r.alpha_length + self.segment_length  # segment within this of the alpha axis
        grow = reach + self.buffers
        dx = ax[:, None] - ax[None, :]
        dy = ay[:, None] - ay[None, :]
        close = np.hypot(dx, dy) < grow[:, None] + grow[None, :] + NEIGHBOUR_MARGIN
        i, j = np.nonzero(np.triu(close, 1))
        self.robot_pairs = np.stack([i, j], -1)
        # fiducials: distance from the alpha axis
        fd = np.hypot(ax[:, None] - self.fiducial_xy[None, :, 0], ay[:, None] - self.fiducial_xy[None, :, 1])
        ri, fi = np.nonzero(fd < grow[:, None] + self.fiducial_buffers[None, :] + NEIGHBOUR_MARGIN)
        self.fiducial_pairs = np.stack([ri, fi], -1)
        # GFAs: distance from the alpha axis to the GFA segment
        g0 = self.gfa_segments[:, 0]
        gu = self.gfa_segments[:, 1] - g0
        z = np.zeros((n, 1))
        gd = _segment_distance_xy(ax[:, None], ay[:, None], z, z, g0[None, :, 0], g0[None, :, 1],
                                  gu[None, :, 0], gu[None, :, 1])
        ri, gi = np.nonzero(gd < grow[:, None] + self.gfa_buffers[None, :] + NEIGHBOUR_MARGIN)
        self.gfa_pairs = np.stack([ri, gi], -1)
        # One combined element list: robots 0..n-1, fiducials n..n+F-1, GFAs n+F..; obstacle
        # segments are fixed (fiducials have zero length).
        nf = len(self.fiducial_xy)
        self._obs_start = np.concatenate([self.fiducial_xy, g0])
        self._obs_dir = np.concatenate([np.zeros_like(self.fiducial_xy), gu])
        self._element_template = np.zeros((4, n + len(self._obs_start)))
        self._element_template[:2, n:] = self._obs_start.T
        self._element_template[2:, n:] = self._obs_dir.T
        self._pi = np.concatenate([self.robot_pairs[:, 0], self.fiducial_pairs[:, 0], self.gfa_pairs[:, 0]])
        self._pj = np.concatenate([self.robot_pairs[:, 1], n + self.fiducial_pairs[:, 1],
                                   n + nf + self.gfa_pairs[:, 1]])
        elem_buf = np.concatenate([self.buffers, self.fiducial_buffers, self.gfa_buffers])
        elem_half = np.concatenate([self.segment_length / 2, np.zeros(nf), np.hypot(gu[:, 0], gu[:, 1]) / 2])
        self._pair_buffer = elem_buf[self._pi] + elem_buf[self._pj]
        # Bounding circles (centre = segment midpoint, radius = half length): a pair whose
        # circles are farther apart than the buffers cannot collide. The 1e-3 mm covers the
        # length change of a segment through axes orthonormal only to 1e-6 (<= 3e-5 mm).
        self._pair_reach2 = (elem_half[self._pi] + elem_half[self._pj] + self._pair_buffer + 1e-3) ** 2
        self._n_rr = len(self.robot_pairs)
        self._n_rf = len(self.fiducial_pairs)
        # Directed pairs (robot k -> element j, both directions of robot pairs), sorted by k,
        # with CSR pointers: what one robot must be tested against (the single-robot helpers).
        rob = self._pj < n
        dk = np.concatenate([self._pi, self._pj[rob]])
        dj = np.concatenate([self._pj, self._pi[rob]])
        dbuf = np.concatenate([self._pair_buffer, self._pair_buffer[rob]])
        order = np.lexsort((dj, dk))
        self._dk, self._dj, self._dbuf = dk[order], dj[order], dbuf[order]
        self._dptr = np.searchsorted(self._dk, np.arange(n + 1))

    # ------------------------------------------------------------------ geometry
    def _angles(self, alpha, beta):
        alpha = as_float("alpha", alpha)
        beta = as_float("beta", beta)
        n = self.n_robots
        for name, v in (("alpha", alpha), ("beta", beta)):
            if v.shape not in ((), (n,)):
                raise InputError(f"{name} must be a scalar or shape ({n},) (one per robot, RobotTable order), "
                                 f"got shape {v.shape}")
        return np.broadcast_to(alpha, (n,)), np.broadcast_to(beta, (n,))

    def _segments(self, alpha, beta, idx=None):
        """(sx, sy, ux, uy, valid): beta-axis wok position and segment vector (mm) of robots idx."""
        # beta axis = beta-arm frame point (0, 0); segment end = (L, 0): one call for both.
        if idx is None:
            kin, frame, fx = self._kin, self._frame, self._fiber_x
        else:
            kin = {k: v[idx] for k, v in self._kin.items()}
            frame = {k: v[idx] for k, v in self._frame.items()}
            fx = self._fiber_x[:, idx]
        tx, ty, ok = positioner_to_tangent(alpha, beta, fiber_x=fx, fiber_y=0.0, **kin)
        wx, wy, _ = tangent_to_wok(tx, ty, **frame)
        # ok: finite and beta in range (a finite tangent point stays finite in the wok)
        return wx[0], wy[0], wx[1] - wx[0], wy[1] - wy[0], ok[0] & ok[1]

    def beta_segments(self, alpha, beta):
        """Beta-arm collision segments of all robots: (start (N, 2), end (N, 2), valid (N,)).

        ``alpha``, ``beta`` commanded deg (scalar or (N,), RobotTable order); start is the beta
        axis, end the segment end, wok mm; ``valid`` False for a non-finite pose or beta outside
        [0, 180].
        """
        a, b = self._angles(alpha, beta)
        sx, sy, ux, uy, valid = self._segments(a, b)
        start = np.stack([sx, sy], -1)
        return start, start + np.stack([ux, uy], -1), valid

    def _element_segments(self, alpha, beta):
        """(sx, sy, ux, uy, valid): start and vector of every element (robots, then fiducials,
        then GFAs), mm; ``valid`` (N,) for the robots."""
        sx, sy, ux, uy, valid = self._segments(alpha, beta)
        seg = self._element_template.copy()
        n = self.n_robots
        seg[0, :n], seg[1, :n], seg[2, :n], seg[3, :n] = sx, sy, ux, uy
        return seg[0], seg[1], seg[2], seg[3], valid

    def _pair_distance(self, sx, sy, ux, uy, p, q):
        return _segment_distance_xy(sx[p], sy[p], ux[p], uy[p], sx[q], sy[q], ux[q], uy[q])

    @quiet
    def pair_separations(self, alpha, beta):
        """Separations (mm) of every candidate pair, no prefilter (for tests and plots).

        Returns (robot (P,), fiducial (Pf,), gfa (Pg,), valid (N,)) aligned with
        ``robot_pairs``, ``fiducial_pairs``, ``gfa_pairs``; distance minus the sum of the two
        buffers, NaN where a robot's pose is non-finite.
        """
        a, b = self._angles(alpha, beta)
        sx, sy, ux, uy, valid = self._element_segments(a, b)
        sep = self._pair_distance(sx, sy, ux, uy, self._pi, self._pj) - self._pair_buffer
        k1, k2 = self._n_rr, self._n_rr + self._n_rf
        return sep[:k1], sep[k1:k2], sep[k2:], valid

    # ------------------------------------------------------------------ the check
    @quiet
    def check(self, alpha, beta):
        """Collision status of a configuration of all robots -> :class:`CollisionReport`.

        ``alpha``, ``beta``: commanded deg, scalar or (N,) in RobotTable order.
        """
        a, b = self._angles(alpha, beta)
        sx, sy, ux, uy, valid = self._element_segments(a, b)
        pi, pj = self._pi, self._pj
        # prefilter on the segments' bounding circles
        mx = sx + 0.5 * ux
        my = sy + 0.5 * uy
        dx = mx[pi] - mx[pj]
        dy = my[pi] - my[pj]
        near = np.flatnonzero(dx * dx + dy * dy < self._pair_reach2)
        if len(near):
            sep = self._pair_distance(sx, sy, ux, uy, pi[near], pj[near]) - self._pair_buffer[near]
            hit = sep < 0.0
            k, sep = near[hit], sep[hit]
        else:
            k, sep = near, np.zeros(0)
        k1, k2 = self._n_rr, self._n_rr + self._n_rf
        rr, rf = k < k1, (k >= k1) & (k < k2)
        rg = k >= k2
        n, nf = self.n_robots, len(self.fiducial_xy)
        robot_pairs = np.stack([pi[k[rr]], pj[k[rr]]], -1)
        fid_pairs = np.stack([pi[k[rf]], pj[k[rf]] - n], -1)
        gfa_pairs = np.stack([pi[k[rg]], pj[k[rg]] - n - nf], -1)
        with_robot = np.zeros(n, dtype=bool)
        with_robot[robot_pairs.ravel()] = True
        with_fid = np.zeros(n, dtype=bool)
        with_fid[fid_pairs[:, 0]] = True
        with_gfa = np.zeros(n, dtype=bool)
        with_gfa[gfa_pairs[:, 0]] = True
        return CollisionReport(with_robot | with_fid | with_gfa, with_robot, with_fid, with_gfa, ~valid,
                               robot_pairs, sep[rr], fid_pairs, sep[rf], gfa_pairs, sep[rg])

    def collided(self, alpha, beta):
        """Same as :meth:`check` (the name used by issue 8)."""
        return self.check(alpha, beta)

    # ------------------------------------------------------------------ candidate poses
    def _candidate_separation(self, cur, cand, robots):
        """(len(robots),) min separation (mm) of each listed robot at its candidate segment against
        every other element at its current segment. ``cur``: element segments (sx, sy, ux, uy);
        ``cand``: robot segments (sx, sy, ux, uy) indexed by robot row; ``robots`` sorted rows.
        +inf with nothing in reach, -inf where a distance is NaN (a pose that cannot be checked).
        """
        out = np.full(len(robots), np.inf)
        lo, hi = self._dptr[robots], self._dptr[robots + 1]
        count = hi - lo
        if count.sum() == 0:
            return out
        # concatenated CSR ranges of the listed robots
        sel = np.repeat(lo - np.cumsum(count) + count, count) + np.arange(count.sum())
        k, j = self._dk[sel], self._dj[sel]
        d = _segment_distance_xy(cand[0][k], cand[1][k], cand[2][k], cand[3][k],
                                 cur[0][j], cur[1][j], cur[2][j], cur[3][j]) - self._dbuf[sel]
        d = np.where(np.isnan(d), -np.inf, d)
        has = count > 0
        starts = np.concatenate([[0], np.cumsum(count[has])[:-1]])
        out[has] = np.minimum.reduceat(d, starts)
        return out

    @quiet
    def clearance_each(self, alpha, beta, cand_alpha, cand_beta, robots=None):
        """Each listed robot tried *alone* at its candidate pose, every other robot at its current
        pose: the smallest separation (mm) per listed robot.

        ``alpha``, ``beta``, ``cand_alpha``, ``cand_beta``: commanded deg, scalar or (N,)
        RobotTable order; ``robots`` rows (int array) or an (N,) bool mask (default all).
        Returns an array aligned with ``robots`` (or (N,) if None): +inf if nothing can reach,
        -inf for an invalid candidate pose or a neighbour whose current pose is non-finite.
        Candidates are not tested against each other (see :meth:`clearance` for one robot).
        """
        a, b = self._angles(alpha, beta)
        ca, cb = self._angles(cand_alpha, cand_beta)
        n = self.n_robots
        if robots is None:
            rows = np.arange(n)
        else:
            rows = np.asarray(robots)
            if rows.dtype == bool:
                if rows.shape != (n,):
                    raise InputError(f"robots mask must have shape ({n},), got {rows.shape}")
                rows = np.flatnonzero(rows)
            rows = rows.astype(np.int64, copy=False).ravel()
            if ((rows < 0) | (rows >= n)).any():
                raise InputError(f"robot rows must be in [0, {n}), got {rows[(rows < 0) | (rows >= n)][0]}")
        order = np.argsort(rows, kind="stable")
        cur = self._element_segments(a, b)
        cand = self._segments(ca, cb)
        sep = np.empty(len(rows))
        sep[order] = self._candidate_separation(cur[:4], cand[:4], rows[order])
        return np.where(cand[4][rows], sep, -np.inf)

    @quiet
    def clearance(self, alpha, beta, robot, cand_alpha, cand_beta):
        """Smallest separation (mm) of many candidate poses of one robot against everything else.

        ``alpha``, ``beta`` (N,) deg: the current configuration (the entries of ``robot`` are
        ignored); ``robot`` a row index (use ``robots.index(positioner_id)``);
        ``cand_alpha``, ``cand_beta`` commanded deg, scalars or arrays that broadcast (M,).
        Returns (M,) (or scalar) mm: the minimum over the robot's neighbours at their current
        poses, nearby fiducials and GFAs of distance minus the sum of buffers; +inf if nothing
        can reach; -inf where the candidate pose is invalid (non-finite, beta outside [0, 180])
        or a neighbour's current pose is non-finite (it cannot be checked).
        """
        a, b = self._angles(alpha, beta)
        k = int(robot)
        if not 0 <= k < self.n_robots:
            raise InputError(f"robot row {robot!r} out of range [0, {self.n_robots})")
        ca, cb = np.broadcast_arrays(as_float("cand_alpha", cand_alpha), as_float("cand_beta", cand_beta))
        shape = ca.shape
        ca, cb = ca.ravel(), cb.ravel()
        sx, sy, ux, uy, cvalid = self._segments(ca, cb, np.full(len(ca), k))
        sel = slice(self._dptr[k], self._dptr[k + 1])
        j = self._dj[sel]
        if len(j) == 0:
            out = np.full(len(ca), np.inf)
        else:
            rob = j[j < self.n_robots]
            nx, ny, nux, nuy, _ = self._segments(a[rob], b[rob], rob)
            obs = j[j >= self.n_robots] - self.n_robots  # j is sorted: robots first
            ex = np.concatenate([nx, self._obs_start[obs, 0]])
            ey = np.concatenate([ny, self._obs_start[obs, 1]])
            eux = np.concatenate([nux, self._obs_dir[obs, 0]])
            euy = np.concatenate([nuy, self._obs_dir[obs, 1]])
            d = _segment_distance_xy(sx[:, None], sy[:, None], ux[:, None], uy[:, None], ex[None], ey[None],
                                     eux[None], euy[None]) - self._dbuf[sel][None]
            out = np.where(np.isnan(d), -np.inf, d).min(1)
        out = np.where(cvalid, out, -np.inf).reshape(shape)
        return out[()] if out.ndim == 0 else out

    def collides_with(self, alpha, beta, robot, cand_alpha, cand_beta):
        """True where a candidate pose of ``robot`` collides with (or cannot be checked against)
        the current configuration; see :meth:`clearance` (collides <=> clearance < 0)."""
        return self.clearance(alpha, beta, robot, cand_alpha, cand_beta) < 0.0

    # ------------------------------------------------------------------ resolution
    def at_fallback(self, alpha, beta):
        """(N,) bool: robots whose commanded pose is their fallback pose (to 1e-9 deg)."""
        a, b = self._angles(alpha, beta)
        return ((np.abs(wrap180(a - self.fallback_alpha)) <= POSE_TOLERANCE)
                & (np.abs(b - self.fallback_beta) <= POSE_TOLERANCE))

    def rank(self, priority, assigned=None):
        """(N,) int: 0 for the robot that wins every conflict, N-1 for the one that loses.

        Order: assigned robots before unassigned ones, then higher ``priority`` first, then
        lower positioner id first (the deterministic tie-break).
        """
        n = self.n_robots
        pr = as_float("priority", priority)
        if pr.shape not in ((), (n,)):
            raise InputError(f"priority must be a scalar or shape ({n},), got shape {pr.shape}")
        pr = np.broadcast_to(pr, (n,))
        if not np.isfinite(pr).all():
            raise InputError(f"priority must be finite, got {pr[~np.isfinite(pr)][0]!r}")
        asg = self._assigned(assigned)
        order = np.lexsort((self.robots.positioner_id, -pr, ~asg))
        rank = np.empty(n, dtype=np.int64)
        rank[order] = np.arange(n)
        return rank

    def _assigned(self, assigned):
        n = self.n_robots
        if assigned is None:
            return np.ones(n, dtype=bool)
        asg = np.asarray(assigned)
        if asg.shape not in ((), (n,)) or asg.dtype != bool:
            raise InputError(f"assigned must be a bool scalar or shape ({n},), got {asg.dtype} {asg.shape}")
        return np.broadcast_to(asg, (n,))

    def _conflicts(self, report, rank, at_fb):
        """The moves a report asks for: (robot, code, other row, separation, movable_winner, stuck).

        Each robot pair is oriented as (loser, winner): a robot at fallback wins (it cannot
        move further), otherwise the lower-ranked robot (larger rank number) loses. Fiducial,
        GFA and invalid-pose conflicts make the robot itself lose. ``stuck``: the loser is
        already at fallback (nothing left to do); ``movable_winner``: the winner is a robot that
        could still move.
        """
        rp = report.robot_pairs
        i, j = rp[:, 0], rp[:, 1]
        i_loses = np.where(at_fb[i] != at_fb[j], at_fb[j], rank[i] > rank[j])
        loser = np.where(i_loses, i, j)
        winner = np.where(i_loses, j, i)
        inv = np.flatnonzero(report.invalid)
        nf, ng, ni = len(report.fiducial_pairs), len(report.gfa_pairs), len(inv)
        robot = np.concatenate([loser, report.fiducial_pairs[:, 0], report.gfa_pairs[:, 0], inv])
        code = np.concatenate([np.where(at_fb[winner], Conflict.FOLDED_ROBOT, Conflict.ROBOT),
                               np.full(nf, Conflict.FIDUCIAL), np.full(ng, Conflict.GFA),
                               np.full(ni, Conflict.INVALID_POSE)]).astype(np.int8)
        other = np.concatenate([winner, report.fiducial_pairs[:, 1], report.gfa_pairs[:, 1], np.full(ni, -1)])
        sep = np.concatenate([report.robot_separation, report.fiducial_separation, report.gfa_separation,
                              np.full(ni, -np.inf)])
        movable_winner = np.concatenate([~at_fb[winner], np.zeros(nf + ng + ni, dtype=bool)])
        return robot, code, other, sep, movable_winner, at_fb[robot]

    @staticmethod
    def _robot_conflicts(report, at_fb):
        """Every conflict of every robot of a report, both sides of robot pairs:
        (robot, code, other row, separation)."""
        rp = report.robot_pairs
        inv = np.flatnonzero(report.invalid)
        nf, ng, ni = len(report.fiducial_pairs), len(report.gfa_pairs), len(inv)
        robot = np.concatenate([rp[:, 0], rp[:, 1], report.fiducial_pairs[:, 0], report.gfa_pairs[:, 0], inv])
        code = np.concatenate([np.where(at_fb[rp[:, 1]], Conflict.FOLDED_ROBOT, Conflict.ROBOT),
                               np.where(at_fb[rp[:, 0]], Conflict.FOLDED_ROBOT, Conflict.ROBOT),
                               np.full(nf, Conflict.FIDUCIAL), np.full(ng, Conflict.GFA),
                               np.full(ni, Conflict.INVALID_POSE)]).astype(np.int8)
        other = np.concatenate([rp[:, 1], rp[:, 0], report.fiducial_pairs[:, 1], report.gfa_pairs[:, 1],
                                np.full(ni, -1)])
        sep = np.concatenate([report.robot_separation, report.robot_separation, report.fiducial_separation,
                              report.gfa_separation, np.full(ni, -np.inf)])
        return robot, code, other, sep

    @staticmethod
    def _first_per_robot(robot, code, other, sep):
        """For each robot listed, its worst conflict (INVALID first, then most negative separation,
        then lowest code, then lowest other row): (robots, codes, others)."""
        if len(robot) == 0:
            return robot, code, other
        order = np.lexsort((other, code, sep, robot))
        robot, code, other = robot[order], code[order], other[order]
        first = np.concatenate([[True], robot[1:] != robot[:-1]])
        return robot[first], code[first], other[first]

    def _conflict_ids(self, code, index):
        ids = np.full(len(code), None, dtype=object)
        r, f, g = self.robots.positioner_id, self.metrology.fiducials.fiducial_id, self.metrology.gfas.gfa_id
        for k in np.flatnonzero(code != Conflict.NONE):  # only flagged robots
            c, i = int(code[k]), int(index[k])
            if c in (Conflict.ROBOT, Conflict.FOLDED_ROBOT):
                ids[k] = int(r[i])
            elif c == Conflict.FIDUCIAL:
                ids[k] = str(f[i])
            elif c == Conflict.GFA:
                ids[k] = int(g[i])
        return ids

    @quiet
    def resolve(self, alpha, beta, *, priority=0.0, assigned=None, mode="resolve", restore=True):
        """Make a configuration collision-free by sending losing robots to their fallback pose.

        ``alpha``, ``beta``: commanded deg (N,) RobotTable order. ``priority`` (N,) or scalar:
        higher wins. ``assigned`` (N,) bool (default all True): robots with a target; an
        assigned robot always outranks an unassigned one. Ties: lower positioner id wins
        (see :meth:`rank`). ``mode``: "resolve" (move losers) or "refuse" (report only,
        angles unchanged).

        Resolution, in rounds of one full check each: every colliding pair names a loser - a
        robot colliding with a fiducial, a GFA or a robot already at its fallback pose (which
        cannot move further) must move; of two movable robots the lower-ranked one. Losers
        whose winner is itself a loser this round wait for the next round (the winner may
        move away), so each round moves at least one robot and at most N rounds are made.
        Robots at fallback that still collide with an obstacle or with each other are
        *unresolved* and reported. With ``restore`` (default), moved robots are then tried
        back at their commanded pose in rank order and kept there if that pose is now clear.
        The returned ``clean`` comes from a fresh check of the returned angles.
        """
        if mode not in ("resolve", "refuse"):
            raise InputError(f"mode must be 'resolve' or 'refuse', got {mode!r}")
        a0, b0 = self._angles(alpha, beta)
        n = self.n_robots
        rank = self.rank(priority, assigned)
        asg = self._assigned(assigned)
        a, b = a0.copy(), b0.copy()
        at_fb = self.at_fallback(a, b)
        moved = np.zeros(n, dtype=bool)
        reason = np.zeros(n, dtype=np.int8)
        index = np.full(n, -1, dtype=np.int64)
        rounds = 0
        report = self.check(a, b)
        rounds += 1
        if mode == "resolve":
            while not report.clean:
                robot, code, other, sep, movable_winner, stuck = self._conflicts(report, rank, at_fb)
                go = ~stuck
                if not go.any():
                    break
                is_loser = np.zeros(n, dtype=bool)
                is_loser[robot[go]] = True
                # wait if the winner is a movable robot that is itself losing this round
                go &= ~(movable_winner & is_loser[np.where(movable_winner, other, 0)])
                lr, lc, lo = self._first_per_robot(robot[go], code[go], other[go], sep[go])
                a[lr], b[lr] = self.fallback_alpha[lr], self.fallback_beta[lr]
                at_fb[lr] = True
                moved[lr] = True
                reason[lr], index[lr] = lc, lo
                report = self.check(a, b)
                rounds += 1
            if restore and moved.any():
                restored = self._restore(a, b, a0, b0, moved, rank)
                reason[restored], index[restored] = Conflict.NONE, -1
                report = self.check(a, b)
                rounds += 1
        unresolved = report.collided | report.invalid
        if unresolved.any():
            ur, uc, uo = self._first_per_robot(*self._robot_conflicts(report, self.at_fallback(a, b)))
            keep = ~moved[ur]  # a moved robot keeps the reason it was moved for
            reason[ur[keep]], index[ur[keep]] = uc[keep], uo[keep]
        lost = asg & (moved | unresolved)
        return Resolution(a, b, moved, lost, reason, index, self._conflict_ids(reason, index), unresolved,
                          bool(report.clean), report, rounds)

    def _restore(self, a, b, a0, b0, moved, rank):
        """Put moved robots back at their commanded pose (a0, b0) where it is now clear.

        In rounds: every moved robot whose commanded pose clears everything at its current pose
        is a candidate; of two candidates that would collide with each other the lower-ranked
        one waits for the next round. Updates ``a``, ``b``, ``moved`` in place and returns the
        restored rows. Each round restores at least the best-ranked candidate.
        """
        n = self.n_robots
        cur = list(self._element_segments(a, b)[:4])
        cand_all = self._segments(a0, b0)
        cand, cand_valid = cand_all[:4], cand_all[4]
        restored = np.zeros(n, dtype=bool)
        rp = self.robot_pairs
        rbuf = self._pair_buffer[:self._n_rr]
        while True:
            rows = np.flatnonzero(moved & cand_valid)
            if len(rows) == 0:
                break
            clear = np.zeros(n, dtype=bool)
            clear[rows] = self._candidate_separation(cur, cand, rows) >= 0.0
            both = np.flatnonzero(clear[rp[:, 0]] & clear[rp[:, 1]])
            if len(both):
                i, j = rp[both, 0], rp[both, 1]
                d = _segment_distance_xy(cand[0][i], cand[1][i], cand[2][i], cand[3][i],
                                         cand[0][j], cand[1][j], cand[2][j], cand[3][j]) - rbuf[both]
                hit = d < 0.0
                clear[np.where(rank[i] > rank[j], i, j)[hit]] = False
            go = np.flatnonzero(clear)
            if len(go) == 0:
                break
            a[go], b[go] = a0[go], b0[go]
            moved[go] = False
            restored[go] = True
            for c in range(4):
                cur[c][go] = cand[c][go]
        return np.flatnonzero(restored)
