"""Collision-free paths for the whole wok: fold -> configuration and back, verified as executed.

Units: angles deg (commanded alpha, beta, RobotTable order), times s, speeds deg/s,
accelerations deg/s^2, lengths and separations mm.

How a move is made (:func:`plan_paths`):

1. **Search in reverse** (as kaiju does): every robot starts at its target and steps towards
   the fold (alpha 10 / beta 170 by default). At each step a robot moves each arm by at most
   one angular step (``step`` deg; alpha and beta at their own speeds), preferring, in order,
   both arms towards the goal, beta alone (folding first shrinks the arm's footprint), alpha
   alone, then beta towards the goal while alpha turns either way (beta progresses in all but
   the third, so the stepping cannot cycle). All robots propose at once; a proposal that
   brings a pair closer than ``margin`` mm (or closer than it already is, where it starts
   below the margin, as at a tight target) is withdrawn - of two movers the lower-ranked
   (:meth:`CollisionModel.rank`: assigned first, then priority, then positioner id), of a
   robot and an obstacle the robot. A robot blocked
   for ``patience`` steps is *nudged* (``nudge_steps`` steps of the move that keeps it farthest
   from everything, any direction); after ``nudges`` nudges it gives up. Given-up robots form
   deadlock clusters (who blocks whom). Optionally (``retries``) the search is made again with
   those robots winning every conflict (a robot that has waited longer also wins within a
   search); then in each cluster one robot is *left folded* (its target dropped: preferably one
   whose folded pose is clear of its neighbours' targets, then the lowest-ranked) and the
   search restarts. A robot left folded whose fold pose meets a neighbour's target is parked
   with beta folded at the nearest clear alpha instead (``park``). Robots ``broken`` never
   move and are obstacles. When only alpha turns of robots at the fold beta remain and no
   robot's disc (below) meets anything, the rest of the turns are written at once.
2. **Time parameterisation.** The step states, reversed, are waypoints ``dt = step / speed``
   apart (each arm at most at its speed limit). A centred moving average of ``w`` waypoints,
   ``w`` the smallest odd integer >= 2 v / (a dt), bounds the acceleration by ``a``
   (``acceleration``) and keeps every speed within its limit (an average of increments that
   are each within the limit); the ends are held, so start and end poses are exact. The
   executed motion is the linear interpolation between the returned waypoints.
3. **Verification as executed** (:func:`verify_path`). For each waypoint interval and robot,
   D = ||M|| (|d alpha| (l_alpha + L) + |d beta| L) (rad x mm, M the tangent -> wok matrix,
   L the beta collision segment) bounds how far any point of its beta segment moves; the
   separation of a pair therefore stays >= (s_k + s_{k+1} - D_i - D_j) / 2 between waypoints
   k and k + 1 (s the separations there, D = 0 for fiducials and GFAs). Intervals where that
   bound is negative are bisected (up to ``VERIFY_DEPTH`` times, exact separations of the
   interpolated poses); what is still not proven clear is a collision. A pair in which
   neither robot's beta changes over an interval is skipped when their *discs* are apart: with
   beta fixed a beta segment stays, whatever alpha does, within
   R = ||M|| max(l_alpha, |l_alpha + L e^(i (beta + beta_offset))|) of its alpha axis.
   Failing robots (the lower-ranked of each pair) are left folded and the whole plan is made
   again, so a returned plan with ``clean`` True is collision-free along the executed path,
   not only on the grid.

The uniform form of that bound (:func:`max_arm_speed`, :func:`sample_interval`): a point of a
beta segment moves at most at v = ||M|| (w_alpha (l_alpha + L) + w_beta L) (w in rad/s), two
robots approach at most at 2 v, so if every separation sampled every dt <= m / v is >= m
(mm), no separation between samples is < 0. With 2 RPM (12 deg/s) on both arms,
l_alpha <= 7.50 mm and L = 14.73 mm (2 mm buffer): v = 7.74 mm/s, so a 0.1 mm margin needs
samples every 12.9 ms. The per-interval test above is this bound with each robot's actual
motion in place of the speed limit (so it only bisects where robots are near and moving).

Defaults: 3 deg steps (kaiju takes 0.1 deg; coarser steps are what keeps 500 robots under a
second in numpy, and the verification, not the step, is what guarantees the path), 0.5 mm
search margin, 60 deg/s^2 (an assumption: no acceleration figure of the SDSS-V robots is at
hand). Move durations are ~30-36 s for full designs: alpha may need to turn up to ~350 deg at
12 deg/s, since commanded alpha does not wrap.

From a start other than the fold (``start_alpha``, ``start_beta``: the current configuration)
the move goes through the fold: a first leg folds (searched forward, towards the fold), the
second is the reverse-searched unfold; robots that cannot fold stay where they stopped and
are obstacles for the second leg.
"""

import enum
import time as _time
from dataclasses import dataclass, field

import numpy as np

from ._arrays import as_float, quiet, scalar
from .collision import CollisionModel, _segment_distance_xy
from .errors import InputError
from .positioner import BETA_MAX, BETA_MIN
from .tangent import tangent_to_wok

#: SDSS-V's folded lattice (jaeger's settings), deg.
FOLD_ALPHA, FOLD_BETA = 10.0, 170.0
#: 2 RPM (deg/s), both arms.
SPEED = 12.0
#: Acceleration limit assumed by default (deg/s^2; reaches 2 RPM in 0.2 s).
ACCELERATION = 60.0
#: Default angular step of the search (deg).
STEP = 3.0
#: Separation kept between moving elements by the search (mm) beyond the model's buffers.
MARGIN = 0.5
#: Bisections of a waypoint interval before a not-proven-clear pair counts as a collision.
VERIFY_DEPTH = 10
#: Two poses within this (deg) are the same.
_TOL = 1e-9
D2R = np.pi / 180.0


class PathStatus(enum.IntEnum):
    """What the plan does with a robot (``status`` of :class:`PathPlan`)."""

    REACHED = 0  #: reaches its target (robots whose target is the fold included).
    FOLDED = 1  #: unassigned: its target is the fold; it stays there.
    DEADLOCKED = 2  #: left folded: deadlocked with another robot or an obstacle after the nudges.
    LEFT_FOLDED = 3  #: left folded for another reason (target collides, executed path would collide).
    STUCK = 4  #: broken / stuck (never moved) or could not fold from the start configuration.
    HELD = 5  #: a correction move left it where it was (the straight move would collide).


@dataclass(frozen=True, eq=False)
class PathPlan:
    """A verified move of all robots.

    ``time`` (T,) s from the start; ``alpha``, ``beta`` (T, N) commanded deg, RobotTable order:
    waypoints, the executed motion is their linear interpolation (:meth:`at`). ``status`` (N,)
    :class:`PathStatus`; ``reason`` (N,) str ("" when reached); ``assigned`` (N,) bool (target
    not the fold); ``target_alpha``, ``target_beta`` (N,) the requested end poses.
    ``duration`` s; ``min_clearance`` mm: the smallest separation (distance minus buffers) at
    the waypoints and bisection points of the verification; ``clean``: the executed path was
    proven collision-free (:func:`verify_path`); ``plan_time`` s of wall time; ``attempts``
    searches made; ``direction``: "unfold" (start -> target) or "fold" (target -> fold);
    ``info``: the planner's settings (``step`` deg, ``dt`` s between waypoints, smoothing
    ``window``, ``margin`` mm, ``fold_leg``, ``sample_interval`` s of the uniform bound for that
    margin) and the ``colliding_pairs`` of the final check (empty when clean).
    """

    time: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    status: np.ndarray
    reason: np.ndarray
    assigned: np.ndarray
    target_alpha: np.ndarray
    target_beta: np.ndarray
    duration: float
    min_clearance: float
    clean: bool
    plan_time: float
    attempts: int
    direction: str = "unfold"
    info: dict = field(default_factory=dict)

    @property
    def reached(self):
        """(N,) bool: robots whose end pose is their target (assigned or not)."""
        return (self.status == PathStatus.REACHED) | (self.status == PathStatus.FOLDED)

    @property
    def fraction_reached(self):
        """Fraction of the assigned robots (not broken) that reach their targets (1.0 if none)."""
        asg = self.assigned & (self.status != PathStatus.STUCK)
        return float(self.reached[asg].mean()) if asg.any() else 1.0

    def at(self, t):
        """(alpha, beta) deg (..., N) of the executed motion at times ``t`` (s, clipped to the move)."""
        t = np.clip(as_float("t", t), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.time, t, side="right") - 1, 0, max(len(self.time) - 2, 0))
        if len(self.time) == 1:
            return np.broadcast_to(self.alpha[0], t.shape + self.alpha.shape[1:]).copy(), \
                np.broadcast_to(self.beta[0], t.shape + self.beta.shape[1:]).copy()
        f = ((t - self.time[k]) / (self.time[k + 1] - self.time[k]))[..., None]
        return (self.alpha[k] + f * (self.alpha[k + 1] - self.alpha[k]),
                self.beta[k] + f * (self.beta[k + 1] - self.beta[k]))

    def reversed(self):
        """The time-reversed move (the fold after the field): same statuses, waypoints reversed."""
        return PathPlan(self.duration - self.time[::-1], self.alpha[::-1].copy(), self.beta[::-1].copy(),
                        self.status, self.reason, self.assigned, self.target_alpha, self.target_beta,
                        self.duration, self.min_clearance, self.clean, self.plan_time, self.attempts,
                        "fold" if self.direction == "unfold" else "unfold", dict(self.info))


# --------------------------------------------------------------------------- geometry
class _Geometry:
    """The beta segments of a :class:`CollisionModel` in closed form, for many poses at once.

    Element rows: robots 0..N-1, then fiducials, then GFAs. Pairs: the model's candidate robot,
    fiducial and GFA pairs (the same lists :meth:`CollisionModel.check` tests).
    """

    def __init__(self, model):
        r = model.robots
        n = self.n = model.n_robots
        # tangent -> wok is affine: wok = M t + c (checked against the model below)
        frame = dict(origin=r.origin, x_hat=r.x_hat, y_hat=r.y_hat, offset=r.offset)
        z, o = np.zeros(n), np.ones(n)
        cx, cy, _ = tangent_to_wok(z, z, **frame)
        xx, xy, _ = tangent_to_wok(o, z, **frame)
        yx, yy, _ = tangent_to_wok(z, o, **frame)
        self.c = np.stack([cx, cy])
        self.m = np.array([[xx - cx, yx - cx], [xy - cy, yy - cy]])  # (2, 2, N)
        self.m_norm = np.linalg.norm(np.moveaxis(self.m, -1, 0), ord=2, axis=(1, 2))
        self.la = np.asarray(r.alpha_length, float)
        self.ao = np.asarray(r.alpha_offset, float) * D2R
        self.bo = np.asarray(r.beta_offset, float) * D2R
        self.seg = np.asarray(model.segment_length, float)
        nf = len(model.fiducial_xy)
        g0 = model.gfa_segments[:, 0]
        gu = model.gfa_segments[:, 1] - g0
        self.obs = np.concatenate([np.concatenate([model.fiducial_xy, np.zeros_like(model.fiducial_xy)], 1),
                                   np.concatenate([g0, gu], 1)]).T  # (4, F + G): sx, sy, ux, uy
        self.pi = np.concatenate([model.robot_pairs[:, 0], model.fiducial_pairs[:, 0], model.gfa_pairs[:, 0]])
        self.pj = np.concatenate([model.robot_pairs[:, 1], n + model.fiducial_pairs[:, 1],
                                  n + nf + model.gfa_pairs[:, 1]])
        self.n_rr = len(model.robot_pairs)
        self.robot_pair = np.arange(len(self.pi)) < self.n_rr
        self.pj_robot = self.pj < n
        self.pj_row = np.minimum(self.pj, n - 1)
        ebuf = np.concatenate([model.buffers, model.fiducial_buffers, model.gfa_buffers])
        ehalf = np.concatenate([self.seg / 2, np.zeros(nf), np.hypot(gu[:, 0], gu[:, 1]) / 2])
        self.buf = ebuf[self.pi] + ebuf[self.pj]
        self.half = ehalf[self.pi] + ehalf[self.pj]
        # (N,) rad -> mm: how far a point of the beta segment moves per radian of each arm
        self.k_alpha = self.m_norm * (self.la + self.seg) * (1 + 1e-9)
        self.k_beta = self.m_norm * self.seg * (1 + 1e-9)
        # discs: a robot whose beta stays fixed lies, whatever its alpha, within radius(beta) of
        # its alpha axis; pairs whose discs are apart cannot collide (pair_gap - radii)
        ex = np.concatenate([self.c.T, model.fiducial_xy, g0])
        eu = np.concatenate([np.zeros((n, 2)), np.zeros_like(model.fiducial_xy), gu])
        self.pair_gap = _segment_distance_xy(ex[self.pi, 0], ex[self.pi, 1], eu[self.pi, 0], eu[self.pi, 1],
                                             ex[self.pj, 0], ex[self.pj, 1], eu[self.pj, 0], eu[self.pj, 1]) - self.buf
        # directed neighbour lists (robot k -> element j) for the nudges
        rob = self.pj < n
        dk = np.concatenate([self.pi, self.pj[rob]])
        dj = np.concatenate([self.pj, self.pi[rob]])
        dp = np.concatenate([np.arange(len(self.pi)), np.flatnonzero(rob)])
        order = np.lexsort((dj, dk))
        self.dk, self.dj, self.dp = dk[order], dj[order], dp[order]
        self.dptr = np.searchsorted(self.dk, np.arange(n + 1))
        # the closed form must be the model's geometry
        rng = np.random.default_rng(0)
        a, b = rng.uniform(0, 360, n), rng.uniform(0, 180, n)
        s0, s1, _ = model.beta_segments(a, b)
        sx, sy, ux, uy = self.segments(a, b)
        err = max(np.abs(sx - s0[:, 0]).max(), np.abs(sy - s0[:, 1]).max(),
                  np.abs(sx + ux - s1[:, 0]).max(), np.abs(sy + uy - s1[:, 1]).max())
        assert err < 1e-9, f"closed-form beta segments differ from the collision model by {err} mm"

    def segments(self, alpha, beta):
        """(sx, sy, ux, uy) of every robot's beta segment, shape (..., N), wok mm."""
        a = alpha * D2R + self.ao
        ab = a + beta * D2R + self.bo
        tx, ty = self.la * np.cos(a), self.la * np.sin(a)
        vx, vy = self.seg * np.cos(ab), self.seg * np.sin(ab)
        m = self.m
        return (m[0, 0] * tx + m[0, 1] * ty + self.c[0], m[1, 0] * tx + m[1, 1] * ty + self.c[1],
                m[0, 0] * vx + m[0, 1] * vy, m[1, 0] * vx + m[1, 1] * vy)

    def elements(self, alpha, beta):
        """(4, ..., N + F + G): the segments of robots at (alpha, beta) followed by the obstacles."""
        seg = self.segments(alpha, beta)
        shape = np.shape(seg[0])[:-1]
        return np.stack([np.concatenate([s, np.broadcast_to(o, shape + o.shape)], -1)
                         for s, o in zip(seg, self.obs)])

    @quiet
    def pair_sep(self, e, pairs, floor=np.inf):
        """Separations (mm) of ``pairs`` (indices into the pair list) for elements ``e`` (4, E).

        Pairs whose bounding circles are at least ``floor`` apart get that lower bound instead
        of the exact separation (exact wherever the separation is below ``floor``).
        """
        i, j = self.pi[pairs], self.pj[pairs]
        mx, my = e[0] + 0.5 * e[2], e[1] + 0.5 * e[3]
        lb = np.hypot(mx[i] - mx[j], my[i] - my[j]) - self.half[pairs] - self.buf[pairs]
        out = lb
        near = np.flatnonzero(lb < floor)
        if len(near):
            ii, jj = i[near], j[near]
            out = lb.copy()
            out[near] = _segment_distance_xy(e[0][ii], e[1][ii], e[2][ii], e[3][ii],
                                             e[0][jj], e[1][jj], e[2][jj], e[3][jj]) - self.buf[pairs[near]]
        return out

    def radius(self, beta):
        """(..., N) mm: how far each robot's beta segment reaches from its alpha axis at ``beta``
        deg, whatever alpha (the distance to a segment's far point is largest at an end)."""
        bp = beta * D2R + self.bo
        far = np.sqrt(np.maximum(self.la ** 2 + self.seg ** 2 + 2 * self.la * self.seg * np.cos(bp), 0.0))
        return self.m_norm * np.maximum(self.la, far) * (1 + 1e-9) + 1e-9

    def disc_clear(self, beta, pairs):
        """(len(pairs),) bool: pairs that cannot collide while both robots keep beta (any alpha)."""
        r = self.radius(beta)
        rj = np.where(self.pj_robot[pairs], r[self.pj_row[pairs]], 0.0)
        return self.pair_gap[pairs] >= r[self.pi[pairs]] + rj

    def pairs_of(self, robots_mask):
        """Indices of the pairs with at least one robot of ``robots_mask`` (N,) bool."""
        return np.flatnonzero(robots_mask[self.pi] | (self.pj_robot & robots_mask[self.pj_row]))

    def rows_segments(self, rows, alpha, beta):
        """(4, len(rows)) segments of robots ``rows`` at poses ``alpha``, ``beta`` (len(rows),) deg."""
        a = alpha * D2R + self.ao[rows]
        ab = a + beta * D2R + self.bo[rows]
        la, sg = self.la[rows], self.seg[rows]
        tx, ty = la * np.cos(a), la * np.sin(a)
        vx, vy = sg * np.cos(ab), sg * np.sin(ab)
        m, c = self.m[:, :, rows], self.c[:, rows]
        return np.stack([m[0, 0] * tx + m[0, 1] * ty + c[0], m[1, 0] * tx + m[1, 1] * ty + c[1],
                         m[0, 0] * vx + m[0, 1] * vy, m[1, 0] * vx + m[1, 1] * vy])


# --------------------------------------------------------------------------- bounds
def max_arm_speed(model, alpha_speed=SPEED, beta_speed=SPEED):
    """(N,) mm/s: the fastest any point of each robot's beta collision segment can move.

    v = ||M|| (w_alpha (l_alpha + L) + w_beta L), w the arm speeds in rad/s (given in deg/s),
    l_alpha the alpha-arm length, L the beta segment length (mm), ||M|| the norm of the
    robot's tangent -> wok matrix (1 to 1e-6). A robot pair approaches at most at the sum.
    """
    wa = scalar("alpha_speed", alpha_speed, positive=True) * D2R
    wb = scalar("beta_speed", beta_speed, positive=True) * D2R
    g = model if isinstance(model, _Geometry) else _geometry(model)
    return g.k_alpha * wa + g.k_beta * wb


def sample_interval(model, margin, alpha_speed=SPEED, beta_speed=SPEED):
    """Largest sampling interval (s) that proves a path clear from its samples.

    If every separation sampled at this interval is >= ``margin`` (mm), none between samples
    is < 0: two elements approach at most at v_i + v_j <= 2 v_max (:func:`max_arm_speed`), and a
    time between samples is within dt / 2 of one, so dt = margin / v_max.
    """
    m = scalar("margin", margin, positive=True)
    return m / float(np.max(max_arm_speed(model, alpha_speed, beta_speed)))


# --------------------------------------------------------------------------- verification
@dataclass(frozen=True, eq=False)
class PathCheck:
    """Result of :func:`verify_path`: ``clean``; ``min_clearance`` mm (smallest separation
    evaluated); ``colliding_pairs`` (K, 2) element rows (robots < N, then fiducials, GFAs) not
    proven clear, with ``times`` (K,) s where they were found; ``collided`` (N,) bool robots."""

    clean: bool
    min_clearance: float
    colliding_pairs: np.ndarray
    times: np.ndarray
    collided: np.ndarray


@quiet
def verify_path(model, time, alpha, beta, *, depth=VERIFY_DEPTH):
    """Prove the linearly interpolated motion through waypoints collision-free, or find where not.

    ``time`` (T,) s increasing; ``alpha``, ``beta`` (T, N) commanded deg. Every waypoint is
    checked exactly; each interval with the bound (s_k + s_{k+1} - D_i - D_j) / 2 of the module
    docstring, bisecting up to ``depth`` times where the bound is negative. Invalid poses
    (non-finite, beta outside [0, 180]) are collisions. Returns a :class:`PathCheck`.
    """
    g = model if isinstance(model, _Geometry) else _geometry(model)
    t = as_float("time", time)
    a, b = as_float("alpha", alpha), as_float("beta", beta)
    if a.ndim != 2 or a.shape[1] != g.n or b.shape != a.shape or t.shape != (a.shape[0],):
        raise InputError(f"alpha, beta must be (T, {g.n}) and time (T,), got {a.shape}, {b.shape}, {t.shape}")
    if len(t) > 1 and not (np.diff(t) > 0).all():
        raise InputError("time must be strictly increasing")
    n = g.n
    invalid = ~(np.isfinite(a) & np.isfinite(b) & (b >= BETA_MIN) & (b <= BETA_MAX))
    collided = invalid.any(0)
    # per interval displacement bounds (T-1, N) mm
    disp = (np.abs(np.diff(a, axis=0)) * g.k_alpha + np.abs(np.diff(b, axis=0)) * g.k_beta) * D2R
    disp = np.where(np.isfinite(disp), disp, np.inf)
    floor = 2 * float(disp[np.isfinite(disp)].max(initial=0.0)) + 1.0  # exact below, lower bounds above
    e = g.elements(a, b)  # (4, T, E)
    pi, pj, pjr, pjrob = g.pi, g.pj, g.pj_row, g.pj_robot
    # every pair at the first waypoint
    sep0 = g.pair_sep(e[:, 0], np.arange(len(pi)), floor)
    min_sep = float(sep0.min()) if len(sep0) else np.inf
    hits = [(np.flatnonzero(sep0 < 0), np.zeros(int((sep0 < 0).sum()), np.int64))]
    if len(t) > 1:
        mv = disp > 0  # (T-1, N)
        pm = mv[:, pi] | (pjrob & mv[:, pjr])  # (T-1, P): a robot of the pair moves in interval k
        # ... and could meet the other: not when both keep beta and their discs are apart
        still_b = np.diff(b, axis=0) == 0
        ks = np.flatnonzero(pm.any(1))
        for k0 in range(0, len(ks), 256):
            kb = ks[k0:k0 + 256]
            keep = still_b[kb][:, pi] & (~pjrob | still_b[kb][:, pjr])
            r = g.radius(b[kb])
            rj = np.where(pjrob, r[:, pjr], 0.0)
            pm[kb] &= ~(keep & (g.pair_gap >= r[:, pi] + rj))
        # the separation at waypoint k + 1 is needed where the pair moves in interval k or k + 1
        need = pm.copy()
        need[:-1] |= pm[1:]
        kk, pp = np.nonzero(need)
        k1 = kk + 1
        i, j = pi[pp], pj[pp]
        ex = e
        mx, my = ex[0] + 0.5 * ex[2], ex[1] + 0.5 * ex[3]  # (T, E)
        lb = np.hypot(mx[k1, i] - mx[k1, j], my[k1, i] - my[k1, j]) - g.half[pp] - g.buf[pp]
        sv = lb.copy()
        near = np.flatnonzero(lb < floor)
        ki, ii, jj = k1[near], i[near], j[near]
        sv[near] = _segment_distance_xy(ex[0][ki, ii], ex[1][ki, ii], ex[2][ki, ii], ex[3][ki, ii],
                                        ex[0][ki, jj], ex[1][ki, jj], ex[2][ki, jj], ex[3][ki, jj]) - g.buf[pp[near]]
        if len(sv):
            min_sep = min(min_sep, float(sv.min()))
        hit = sv < 0
        hits.append((pp[hit], k1[hit]))
        # separation at waypoint k (k + 1 of the previous interval, or the last one computed)
        full = np.full(need.shape, np.nan)
        full[kk, pp] = sv
        # a pair not needed at waypoint k keeps its separation since the last waypoint computed
        prev = np.vstack([sep0[None], full])  # (T, P) with NaN gaps where the pair is still
        filled = _ffill(prev)
        ik, ip = np.nonzero(pm)
        s0, s1 = filled[ik, ip], filled[ik + 1, ip]
        dsum = disp[ik, pi[ip]] + np.where(pjrob[ip], disp[ik, pjr[ip]], 0.0)
        doubt = np.flatnonzero((s0 >= 0) & (s1 >= 0) & (s0 + s1 < dsum))
        for k in np.unique(ik[doubt]):  # few intervals: near pairs that both move
            sel = doubt[ik[doubt] == k]
            ok, sub_min = _bisect(g, a[k], b[k], a[k + 1], b[k + 1], ip[sel], s0[sel], s1[sel], dsum[sel], depth)
            min_sep = min(min_sep, sub_min)
            hits.append((ip[sel][~ok], np.full(int((~ok).sum()), k + 1)))
    bp_idx = np.concatenate([h[0] for h in hits]).astype(np.int64)
    bt = t[np.concatenate([h[1] for h in hits]).astype(np.int64)]
    bp = np.stack([pi[bp_idx], pj[bp_idx]], -1)
    collided[bp[:, 0]] = True
    collided[bp[:, 1][bp[:, 1] < n]] = True
    return PathCheck(bool(not collided.any()), min_sep, bp, bt, collided)


def _ffill(x):
    """Forward-fill NaN along axis 0 (the first row has no NaN)."""
    idx = np.where(np.isnan(x), 0, np.arange(len(x))[:, None])
    np.maximum.accumulate(idx, axis=0, out=idx)
    return x[idx, np.arange(x.shape[1])[None, :]]


def _bisect(g, a0, b0, a1, b1, pairs, s0, s1, dsum, depth):
    """Bisect one waypoint interval for ``pairs``: (proven clear (K,) bool, smallest exact sep)."""
    # work items: (pair, f0, f1, s0, s1, dsum) with poses interpolated at fractions f
    f0, f1 = np.zeros(len(pairs)), np.ones(len(pairs))
    ok = np.ones(len(pairs), bool)
    item = np.arange(len(pairs))
    min_sep = np.inf
    i_all, j_all = g.pi, g.pj
    for _ in range(depth):
        if len(item) == 0:
            break
        fm = 0.5 * (f0 + f1)
        p = pairs[item]
        i, j = i_all[p], j_all[p]
        # the two elements at the midpoint pose
        ea = _robot_elem(g, i, a0, b0, a1, b1, fm)
        rob = j < g.n
        eb = np.empty((4, len(p)))
        jr = np.minimum(j, g.n - 1)
        eb_r = _robot_elem(g, jr, a0, b0, a1, b1, fm)
        eo = g.obs[:, np.maximum(j - g.n, 0)]
        eb = np.where(rob, eb_r, eo)
        sm = _segment_distance_xy(*ea, *eb) - g.buf[p]
        min_sep = min(min_sep, float(sm.min()))
        neg = sm < 0
        ok[item[neg]] = False
        half = dsum * 0.5
        left = ~neg & (s0 + sm < half)
        right = ~neg & (sm + s1 < half)
        # keep the doubtful halves
        item = np.concatenate([item[left], item[right]])
        f0, f1 = np.concatenate([f0[left], fm[right]]), np.concatenate([fm[left], f1[right]])
        s0, s1 = np.concatenate([s0[left], sm[right]]), np.concatenate([sm[left], s1[right]])
        dsum = np.concatenate([half[left], half[right]])
    ok[item] = False  # still not proven clear
    return ok, min_sep


def _robot_elem(g, rows, a0, b0, a1, b1, f):
    return g.rows_segments(rows, a0[rows] + f * (a1[rows] - a0[rows]), b0[rows] + f * (b1[rows] - b0[rows]))


# --------------------------------------------------------------------------- the search
@dataclass
class _Search:
    """States of one search (K + 1, N) and how it ended for each robot."""

    alpha: np.ndarray
    beta: np.ndarray
    reached: np.ndarray
    gave_up: np.ndarray
    blocker: np.ndarray  # element row that last blocked each robot (-1 none)
    nudged: np.ndarray  # nudges made per robot


_MOVES = np.array([(sa, sb) for sa in (-1, 0, 1) for sb in (-1, 0, 1) if (sa, sb) != (0, 0)], float)


@quiet
def _search(g, a0, b0, ga, gb, movable, rank, *, da, db, margin, patience, nudge_steps, nudges, max_steps):
    """Greedy, priority-resolved stepping of all robots from (a0, b0) towards (ga, gb) (deg)."""
    n = g.n
    a, b = a0.copy(), b0.copy()
    out_a, out_b = [a.copy()], [b.copy()]
    cur = g.elements(a, b)
    floor = margin + 1.0
    sep = g.pair_sep(cur, np.arange(len(g.pi)), floor)
    stall = np.zeros(n, np.int64)
    nudge_left = np.zeros(n, np.int64)
    nudged = np.zeros(n, np.int64)
    gave_up = np.zeros(n, bool)
    blocker = np.full(n, -1, np.int64)
    for _ in range(max_steps):
        active = movable & ~gave_up & ((np.abs(a - ga) > _TOL) | (np.abs(b - gb) > _TOL))
        if not active.any():
            break
        if (np.abs(b[active] - gb[active]) <= _TOL).all():
            # only alpha turns are left: if no disc of theirs meets anything, finish at once
            pairs = g.pairs_of(active)
            if g.disc_clear(b, pairs).all():
                k = int(np.ceil((np.abs(ga - a)[active] / da).max() - 1e-9))
                steps = np.arange(1, k + 1)[:, None] * da
                tail = np.where(active, a + np.clip(ga - a, -steps, steps), a)
                out_a.extend(tail)
                out_b.extend(np.repeat(b[None], k, 0))
                a = tail[-1].copy()
                break
        ta = np.clip(ga - a, -da, da)
        tb = np.clip(gb - b, -db, db)
        zero = np.zeros(n)
        # towards the goal (both arms, beta alone, alpha alone), then beta towards its goal while
        # alpha turns either way: beta progresses in every candidate but the third, so the
        # stepping cannot cycle (only nudges move away, and they are counted)
        fold_b = tb != 0
        cands = [(ta, tb), (zero, tb), (ta, zero), (np.where(fold_b & (ta != da), da, 0.0), tb),
                 (np.where(fold_b & (ta != -da), -da, 0.0), tb)]
        nudging = active & (nudge_left > 0)
        if nudging.any():
            na, nb = _nudge_moves(g, a, b, np.flatnonzero(nudging), da, db)
            cands = [(np.where(nudging, na, ta), np.where(nudging, nb, tb))] + \
                [(np.where(nudging, 0.0, ca), np.where(nudging, 0.0, cb)) for ca, cb in cands[1:]]
        # who yields: a robot that has waited longer wins, then the static rank
        order = np.lexsort((rank, -stall))
        rk = np.empty(n, np.int64)
        rk[order] = np.arange(n)
        pa, pb = a.copy(), b.copy()
        prop = cur.copy()
        locked = np.zeros(n, bool)
        for ca, cb in cands:
            trying = active & ~locked & ((ca != 0) | (cb != 0))
            trying &= (a + ca >= 0.0) & (a + ca <= 360.0)
            rows = np.flatnonzero(trying)
            if len(rows) == 0:
                continue
            pa[rows], pb[rows] = a[rows] + ca[rows], b[rows] + cb[rows]
            prop[:, rows] = g.rows_segments(rows, pa[rows], pb[rows])
            pairs = g.pairs_of(trying)
            while len(pairs):
                s = g.pair_sep(prop, pairs, floor)
                bad = s < np.minimum(margin, sep[pairs]) - 1e-12
                if not bad.any():
                    break
                p = pairs[bad]
                i, j = g.pi[p], g.pj[p]
                jj = g.pj_row[p]
                ti = trying[i]
                tj = g.pj_robot[p] & trying[jj]
                # of two movers the lower-ranked loses; else the one that is trying
                i_loses = ti & (~tj | (rk[i] > rk[jj]))
                loser = np.where(i_loses, i, jj)
                blocker[loser] = np.where(i_loses, j, i)
                trying[loser] = False
                pa[loser], pb[loser] = a[loser], b[loser]
                prop[:, loser] = cur[:, loser]
                # only pairs of a withdrawn robot with one still trying can have changed
                lost = np.zeros(n, bool)
                lost[loser] = True
                pairs = g.pairs_of(lost)
                pairs = pairs[trying[g.pi[pairs]] | (g.pj_robot[pairs] & trying[g.pj_row[pairs]])]
            locked |= trying
        moved = locked
        if moved.any():
            pairs = g.pairs_of(moved)
            a, b, cur = pa, pb, prop
            sep[pairs] = g.pair_sep(cur, pairs, floor)
            out_a.append(a.copy())
            out_b.append(b.copy())
        nudge_left[moved & (nudge_left > 0)] -= 1
        stuck = active & ~moved
        stall[moved] = 0
        stall[stuck] += 1
        nudge_left[stuck] = 0
        start = stuck & (stall >= patience)
        again = start & (nudged < nudges)
        nudge_left[again] = nudge_steps
        nudged[again] += 1
        stall[again] = 0
        gave_up |= start & ~again
    at_goal = (np.abs(a - ga) <= _TOL) & (np.abs(b - gb) <= _TOL)
    gave_up |= movable & ~at_goal
    return _Search(np.array(out_a), np.array(out_b), at_goal, gave_up & ~at_goal, blocker, nudged)


def _nudge_moves(g, a, b, rows, da, db):
    """For robots ``rows``: the +-step move (any direction) that keeps it farthest from everything."""
    k = len(rows)
    ca = a[rows, None] + _MOVES[None, :, 0] * da  # (k, 8)
    cb = b[rows, None] + _MOVES[None, :, 1] * db
    valid = (ca >= 0) & (ca <= 360) & (cb >= BETA_MIN) & (cb <= BETA_MAX)
    e = g.elements(a, b)
    lo, hi = g.dptr[rows], g.dptr[rows + 1]
    cnt = hi - lo
    best = np.full((k, len(_MOVES)), np.inf)
    has = cnt > 0
    if cnt.sum():
        sel = np.repeat(lo - np.cumsum(cnt) + cnt, cnt) + np.arange(cnt.sum())
        owner = np.repeat(np.arange(k), cnt)  # which of rows
        kk, jj, pp = g.dk[sel], g.dj[sel], g.dp[sel]
        seg = g.rows_segments(np.repeat(rows, len(_MOVES)), ca.ravel(), cb.ravel()).reshape(4, k, len(_MOVES))
        sk = seg[:, owner, :]  # (4, S, 8)
        d = _segment_distance_xy(sk[0], sk[1], sk[2], sk[3], e[0][jj, None], e[1][jj, None], e[2][jj, None],
                                 e[3][jj, None]) - g.buf[pp, None]
        starts = np.concatenate([[0], np.cumsum(cnt[has])[:-1]])
        best[has] = np.minimum.reduceat(d, starts, axis=0)
    best[~valid] = -np.inf
    pick = np.argmax(best, 1)
    out_a, out_b = np.zeros(g.n), np.zeros(g.n)
    out_a[rows] = _MOVES[pick, 0] * da
    out_b[rows] = _MOVES[pick, 1] * db
    return out_a, out_b


# --------------------------------------------------------------------------- timing
def _smooth(states, w):
    """Centred moving average of ``w`` (odd) rows of ``states`` (K + 1, N), ends held.

    Returns K + w rows; the first and last are the exact end poses, and a robot is exactly
    still wherever its window holds one pose.
    """
    h = w // 2
    if h == 0 or len(states) < 2:
        return states.copy()
    x0 = states[0]
    d = np.concatenate([np.zeros((2 * h, states.shape[1])), states - x0,
                        np.repeat(states[-1:] - x0, 2 * h, 0)])
    m = len(d) - 2 * h
    acc = np.zeros((m, states.shape[1]))
    for k in range(w):
        acc += d[k:k + m]
    out = acc / w + x0
    # exactly at rest after each robot's last change
    change = np.abs(np.diff(d, axis=0)) > 0  # (len(d) - 1, N)
    last = np.where(change.any(0), len(change) - 1 - np.argmax(change[::-1], 0), -1)
    idx = np.arange(m)[:, None]
    out = np.where(idx > last[None, :], states[-1][None, :], out)
    out[0] = states[0]
    out[-1] = states[-1]
    return out


def _window(speed, acceleration, dt):
    """Smallest odd window (waypoints) whose moving average bounds the acceleration."""
    w = int(np.ceil(2.0 * speed / (acceleration * dt) - 1e-9))
    return max(1, w + (1 - w % 2))


# --------------------------------------------------------------------------- planning
_GEOMETRY = {}


def _geometry(model):
    """The closed-form geometry of a CollisionModel, built once per model (a few kept)."""
    if not isinstance(model, CollisionModel):
        raise InputError(f"model must be a CollisionModel, got {type(model).__name__} {model!r}")
    key = id(model)
    got = _GEOMETRY.get(key)
    if got is None or got[0] is not model:
        if len(_GEOMETRY) > 8:
            _GEOMETRY.clear()
        got = _GEOMETRY[key] = (model, _Geometry(model))
    return got[1]


def _per_robot(name, value, n, default=None):
    if value is None:
        if default is None:
            raise InputError(f"{name} is required")
        value = default
    v = as_float(name, value)
    if v.shape not in ((), (n,)):
        raise InputError(f"{name} must be a scalar or shape ({n},) (one per robot, RobotTable order), "
                         f"got shape {v.shape}")
    v = np.broadcast_to(v, (n,)).astype(np.float64)
    return v


def _check_poses(name_a, a, name_b, b, robots):
    bad = ~(np.isfinite(a) & np.isfinite(b) & (a >= 0.0) & (a <= 360.0) & (b >= BETA_MIN) & (b <= BETA_MAX))
    if bad.any():
        k = int(np.argmax(bad))
        raise InputError(f"{name_a}, {name_b} of robot {int(robots.positioner_id[k])} must be finite with alpha in "
                         f"[0, 360] and beta in [0, 180], got ({float(a[k])!r}, {float(b[k])!r})")


def _broken_mask(broken, robots):
    n = len(robots)
    if broken is None:
        return np.zeros(n, bool)
    arr = np.asarray(broken)
    if arr.dtype == bool:
        if arr.shape != (n,):
            raise InputError(f"broken mask must have shape ({n},), got {arr.shape}")
        return arr.copy()
    out = np.zeros(n, bool)
    for pid in np.atleast_1d(arr).tolist():
        try:
            out[robots.index(int(pid))] = True
        except Exception as exc:  # noqa: BLE001 - any lookup failure is a bad id
            raise InputError(f"broken robot {pid!r} is not a positioner id of this wok") from exc
    return out


def element_name(model, e):
    """'robot <id>', 'fiducial <id>' or 'GFA <id>' of element row ``e`` of ``model`` (robots
    first, then fiducials, then GFAs, as :attr:`PathCheck.colliding_pairs`)."""
    n = model.n_robots
    nf = len(model.fiducial_xy)
    if e < 0:
        return "nothing"
    if e < n:
        return f"robot {int(model.robots.positioner_id[e])}"
    if e < n + nf:
        return f"fiducial {model.metrology.fiducials.fiducial_id[e - n]}"
    return f"GFA {int(model.metrology.gfas.gfa_id[e - n - nf])}"


def _target_conflicts(g, a, b, active, rank):
    """Robots to drop so that the configuration (a, b) is clean: {row: element it hit}."""
    drop = {}
    sep = g.pair_sep(g.elements(a, b), np.arange(len(g.pi)), 1.0)
    for p in np.flatnonzero(sep < 0):
        i, j = int(g.pi[p]), int(g.pj[p])
        cand = [r for r in (i, j) if r < g.n and active[r]]
        if not cand:
            continue
        loser = max(cand, key=lambda r: rank[r])
        drop.setdefault(loser, j if loser == i else i)
    return drop


def _deadlock_drops(s, rank, fold_clear):
    """One robot per deadlock cluster: {row: element that blocked it}. Preferred: a robot whose
    fold pose is clear of the others' targets (``fold_clear(row)``, so that folding it does not
    push a neighbour off its target), then the lowest-ranked."""
    gu = np.flatnonzero(s.gave_up)
    parent = {int(r): int(r) for r in gu}

    def root(r):
        while parent[r] != r:
            parent[r] = parent[parent[r]]
            r = parent[r]
        return r

    for r in gu:
        bl = int(s.blocker[r])
        if bl in parent:
            parent[root(int(r))] = root(bl)
    clusters = {}
    for r in gu:
        clusters.setdefault(root(int(r)), []).append(int(r))
    out = {}
    for c in clusters.values():
        r = max(c, key=lambda r: (fold_clear(r), rank[r]))
        out[r] = int(s.blocker[r])
    return out


def _park_alpha(g, r, ga, gb, fold_a, fold_b, margin):
    """Alpha (deg) at which robot ``r``, with beta at ``fold_b``, is clear of the others at (ga, gb):
    None when its fold pose already is (or when no alpha on a 5 deg grid is)."""
    lo, hi = g.dptr[r], g.dptr[r + 1]
    if hi == lo:
        return None
    e = g.elements(ga, gb)
    jj, pp = g.dj[lo:hi], g.dp[lo:hi]
    cand = np.concatenate([[fold_a], np.arange(0.0, 360.0 + 1e-9, 5.0)])
    seg = g.rows_segments(np.full(len(cand), r), cand, np.full(len(cand), fold_b))
    d = _segment_distance_xy(seg[0][:, None], seg[1][:, None], seg[2][:, None], seg[3][:, None], e[0][jj][None],
                             e[1][jj][None], e[2][jj][None], e[3][jj][None]) - g.buf[pp][None]
    clr = d.min(1)
    if clr[0] >= 0.0:
        return None
    for need in (margin, 0.0):
        ok = np.flatnonzero(clr[1:] >= need) + 1
        if len(ok):
            return float(cand[ok[np.argmin(np.abs(cand[ok] - fold_a))]])
    return None


def plan_paths(model, target_alpha, target_beta, *, start_alpha=None, start_beta=None, broken=None,
               priority=0.0, assigned=None, fold_alpha=FOLD_ALPHA, fold_beta=FOLD_BETA, alpha_speed=SPEED,
               beta_speed=SPEED, acceleration=ACCELERATION, step=STEP, margin=MARGIN, patience=3,
               nudge_steps=8, nudges=3, retries=0, park=True, max_attempts=12):
    """Plan and verify the move of all robots from the start (default: folded) to their targets.

    ``model``: a :class:`CollisionModel` (or what it accepts: a site name, an Instrument).
    ``target_alpha``, ``target_beta``: (N,) commanded deg, RobotTable order (alpha in [0, 360],
    beta in [0, 180]); a robot whose target is its fold pose is unassigned. ``start_alpha``,
    ``start_beta``: the current configuration (default: the fold); ``fold_alpha``,
    ``fold_beta`` (deg, scalar or (N,)): the folded lattice (default 10 / 170).
    ``broken``: positioner ids or an (N,) bool mask of robots that never move (obstacles at
    their start pose). ``priority`` (N,) or scalar, higher wins; ``assigned`` (N,) bool
    (default: target is not the fold) - see :meth:`CollisionModel.rank`.
    ``alpha_speed``, ``beta_speed`` deg/s (default 12, 2 RPM); ``acceleration`` deg/s^2;
    ``step`` deg (the faster arm's angular step per waypoint); ``margin`` mm kept by the search
    between elements beyond their buffers; ``patience`` steps blocked before a nudge,
    ``nudge_steps`` steps per nudge, ``nudges`` per robot before it gives up;
    ``retries`` searches made again with the robots that gave up winning every conflict before
    any is left folded; ``park``: a robot left folded whose fold pose meets a neighbour's
    target is parked with beta folded at the nearest clear alpha (5 deg grid) instead of
    pushing that neighbour off its target (the reason says so); ``max_attempts`` searches
    before the remaining deadlocked robots are all left folded.

    Returns a :class:`PathPlan` whose ``clean`` is True only when the executed path was proven
    collision-free by :func:`verify_path`. Invalid input raises :class:`InputError` naming
    the argument and value.
    """
    t_start = _time.perf_counter()
    if not isinstance(model, CollisionModel):
        model = CollisionModel(model)
    n, robots = model.n_robots, model.robots
    ta = _per_robot("target_alpha", target_alpha, n)
    tb = _per_robot("target_beta", target_beta, n)
    _check_poses("target_alpha", ta, "target_beta", tb, robots)
    fa = _per_robot("fold_alpha", fold_alpha, n)
    fb = _per_robot("fold_beta", fold_beta, n)
    _check_poses("fold_alpha", fa, "fold_beta", fb, robots)
    if (start_alpha is None) != (start_beta is None):
        raise InputError("start_alpha and start_beta must be given together")
    sa = _per_robot("start_alpha", start_alpha, n, fa)
    sb = _per_robot("start_beta", start_beta, n, fb)
    _check_poses("start_alpha", sa, "start_beta", sb, robots)
    vs = {k: scalar(k, v, positive=True) for k, v in (("alpha_speed", alpha_speed), ("beta_speed", beta_speed),
                                                        ("acceleration", acceleration), ("step", step))}
    if vs["step"] > 10.0:
        raise InputError(f"step must be <= 10 deg, got {step!r}")
    margin = scalar("margin", margin)
    if margin < 0:
        raise InputError(f"margin must be >= 0 mm, got {margin!r}")
    for name, v, lo in (("patience", patience, 1), ("nudge_steps", nudge_steps, 1), ("nudges", nudges, 0),
                        ("retries", retries, 0),
                        ("max_attempts", max_attempts, 1)):
        if not isinstance(v, (int, np.integer)) or v < lo:
            raise InputError(f"{name} must be an integer >= {lo}, got {v!r}")
    is_broken = _broken_mask(broken, robots)
    at_fold = (np.abs(ta - fa) <= _TOL) & (np.abs(tb - fb) <= _TOL)
    asg = ~at_fold if assigned is None else model._assigned(assigned).copy()
    rank = model.rank(priority, asg)
    g = _geometry(model)
    vmax = max(vs["alpha_speed"], vs["beta_speed"])
    dt = vs["step"] / vmax
    da, db = vs["alpha_speed"] * dt, vs["beta_speed"] * dt
    w = _window(vmax, vs["acceleration"], dt)
    max_steps = int(4 * (360.0 / da + 180.0 / db)) + 10 * (nudge_steps * nudges + patience)
    kw = dict(da=da, db=db, margin=margin, patience=patience, nudge_steps=nudge_steps, nudges=nudges,
              max_steps=max_steps)

    status = np.full(n, PathStatus.REACHED, np.int8)
    reason = np.full(n, "", dtype=object)
    status[is_broken] = PathStatus.STUCK
    reason[is_broken] = "broken: never moved"
    start_clean = _target_conflicts(g, sa, sb, np.ones(n, bool), rank)
    if start_clean:
        r0 = next(iter(start_clean))
        raise InputError(f"start configuration collides: robot {int(robots.positioner_id[r0])} with "
                         f"{element_name(model, start_clean[r0])}")
    need_fold_leg = bool((~is_broken & ((np.abs(sa - fa) > _TOL) | (np.abs(sb - fb) > _TOL))).any())
    frozen = is_broken.copy()  # never moved at all
    dropped = np.zeros(n, bool)
    # a robot left folded whose fold pose meets a neighbour's target is parked instead: beta
    # folded, alpha turned clear (searched like a target); dropped again, it goes to the fold
    parked = np.zeros(n, bool)
    park_a, park_b = fa.copy(), fb.copy()

    def drop(r, ga_, gb_):
        if parked[r]:
            parked[r] = False
            return ""
        dropped[r] = True
        if not park:
            return ""
        alpha_p = _park_alpha(g, r, np.where(np.arange(n) == r, fa, ga_), gb_, fa[r], fb[r], margin)
        if alpha_p is None:
            return ""
        parked[r] = True
        park_a[r], park_b[r] = alpha_p, fb[r]
        return f" (parked folded at alpha {alpha_p:g}: its fold pose meets a neighbour's target)"

    boost = np.zeros(n, bool)
    tries = 0
    attempts = 0
    plan = None
    # after max_attempts, every robot that gives up (or fails the check) is left folded at once;
    # a few more searches settle that, and if even they fail nobody moves (the start is clean)
    while attempts < max_attempts + 3:
        attempts += 1
        last = attempts >= max_attempts
        soft = ~frozen & ~dropped  # statuses of this attempt's legs are made afresh
        status[soft], reason[soft] = PathStatus.REACHED, ""
        # leg 1: start -> fold (robots that cannot fold stay where they stop)
        fixed = frozen.copy()
        if need_fold_leg:
            s1 = _search(g, sa, sb, np.where(frozen, sa, fa), np.where(frozen, sb, fb), ~frozen, rank, **kw)
            leg1 = (s1.alpha, s1.beta)
            cant = ~frozen & ~s1.reached
            for r in np.flatnonzero(cant):
                status[r] = PathStatus.STUCK
                reason[r] = f"could not fold from its start pose: blocked by {element_name(model, s1.blocker[r])}"
            fixed |= cant
            mid_a, mid_b = s1.alpha[-1], s1.beta[-1]
        else:
            leg1 = None
            mid_a, mid_b = np.where(frozen, sa, fa), np.where(frozen, sb, fb)
        # leg 2: targets -> fold searched, then reversed
        parked &= ~fixed
        active = ~fixed & (~dropped | parked)
        while True:
            ga_ = np.where(parked, park_a, np.where(active, ta, mid_a))
            gb_ = np.where(parked, park_b, np.where(active, tb, mid_b))
            hits = _target_conflicts(g, ga_, gb_, active, rank)
            if not hits:
                break
            for r, e in hits.items():
                status[r] = PathStatus.LEFT_FOLDED
                reason[r] = f"target collides with {element_name(model, e)}" + drop(r, ga_, gb_)
                active[r] = parked[r]
        order = np.lexsort((rank, ~boost))
        rank_eff = np.empty(n, np.int64)
        rank_eff[order] = np.arange(n)
        s2 = _search(g, ga_, gb_, mid_a, mid_b, active, rank_eff, **kw)
        if s2.gave_up.any() and not last and tries < retries:
            # a retry in which the robots that gave up win every conflict
            tries += 1
            boost |= s2.gave_up
            continue
        if s2.gave_up.any():
            def fold_clear(r, ga_=ga_, gb_=gb_):
                fa_, fb_ = ga_.copy(), gb_.copy()
                fa_[r], fb_[r] = mid_a[r], mid_b[r]
                m = np.zeros(n, bool)
                m[r] = True
                pairs = g.pairs_of(m)
                return bool((g.pair_sep(g.elements(fa_, fb_), pairs, 1.0) >= 0).all())

            drops = _deadlock_drops(s2, rank, fold_clear) if not last else {
                int(r): int(s2.blocker[r]) for r in np.flatnonzero(s2.gave_up)}
            for r, e in drops.items():
                status[r] = PathStatus.DEADLOCKED
                reason[r] = (f"deadlocked: blocked by {element_name(model, e)} after {int(s2.nudged[r])} "
                             f"nudges" + drop(r, ga_, gb_))
            continue
        # time parameterisation and the executed-path check
        parts = []
        if leg1 is not None:
            parts.append((_smooth(leg1[0], w), _smooth(leg1[1], w)))
        parts.append((_smooth(s2.alpha[::-1], w), _smooth(s2.beta[::-1], w)))
        pa = np.concatenate([p[0] for p in parts])
        pb = np.concatenate([p[1] for p in parts])
        tt = np.arange(len(pa)) * dt
        chk = verify_path(g, tt, pa, pb)
        if chk.clean:
            plan = (tt, pa, pb, chk)
            break
        n1 = len(parts[0][0]) if leg1 is not None else 0
        for (i, j), t_hit in zip(chk.colliding_pairs.tolist(), chk.times.tolist()):
            in_leg1 = t_hit < n1 * dt - 1e-12
            cand = [r for r in (i, j) if r < n and not frozen[r] and (in_leg1 or not dropped[r] or parked[r])
                    and (in_leg1 or not fixed[r])]
            if not cand:
                continue
            r = max(cand, key=lambda x: rank[x])
            other = j if r == i else i
            if in_leg1:
                frozen[r] = True
                status[r] = PathStatus.STUCK
                reason[r] = ("kept at its start pose: its folding path would collide with "
                             f"{element_name(model, other)}")
            else:
                status[r] = PathStatus.LEFT_FOLDED
                reason[r] = f"executed path would collide with {element_name(model, other)}" + drop(r, pa[-1], pb[-1])
    if plan is None:
        # no verified move: nobody moves (the start is clean)
        moving = ~is_broken & (status == PathStatus.REACHED) & asg
        start_fold = (np.abs(sa - fa) <= _TOL) & (np.abs(sb - fb) <= _TOL)
        status[moving] = np.where(start_fold[moving], PathStatus.LEFT_FOLDED, PathStatus.STUCK)
        reason[moving] = f"no verified plan after {attempts} searches: kept at its start pose"
        tt = np.zeros(1)
        pa, pb = sa[None].copy(), sb[None].copy()
        chk = verify_path(g, tt, pa, pb)
    else:
        tt, pa, pb, chk = plan
    end_a, end_b = pa[-1], pb[-1]
    at_target = (np.abs(end_a - ta) <= _TOL) & (np.abs(end_b - tb) <= _TOL)
    ok = status == PathStatus.REACHED
    status[ok & ~asg & at_target] = PathStatus.FOLDED
    status[ok & ~at_target] = PathStatus.LEFT_FOLDED  # cannot happen; never report a miss as reached
    reason[ok & ~at_target & (reason == "")] = "did not reach its target"
    info = dict(step=vs["step"], dt=dt, window=w, margin=margin, fold_leg=need_fold_leg,
                colliding_pairs=chk.colliding_pairs, sample_interval=sample_interval(g, max(margin, 1e-3),
                                                                                    vs["alpha_speed"],
                                                                                    vs["beta_speed"]))
    return PathPlan(tt, pa, pb, status, reason, asg, ta, tb, float(tt[-1]), float(chk.min_clearance),
                    bool(chk.clean), _time.perf_counter() - t_start, attempts, "unfold", info)


def plan_fold(model, alpha, beta, **kwargs):
    """The fold after a field: :func:`plan_paths` from the fold to (``alpha``, ``beta``) deg,
    time-reversed (so it starts at the configuration and ends folded). Keywords as
    :func:`plan_paths` (without ``start_alpha`` / ``start_beta``)."""
    for k in ("start_alpha", "start_beta"):
        if k in kwargs:
            raise InputError(f"plan_fold takes no {k}: it starts at the configuration given")
    return plan_paths(model, alpha, beta, **kwargs).reversed()


def plan_correction(model, start_alpha, start_beta, target_alpha, target_beta, *, speed=SPEED, min_duration=1.0):
    """A small move (an FVC correction): every robot straight from (``start_alpha``,
    ``start_beta``) to (``target_alpha``, ``target_beta``) (deg, (N,) RobotTable order) at
    ``speed`` deg/s, all arms arriving together after max(``min_duration``, largest change /
    speed) s. The move is verified (:func:`verify_path`); robots of a pair not proven clear keep
    their start pose (status HELD, "correction would collide with ...") and the move is
    verified again, until it is clean or no robot moves. Returns a :class:`PathPlan`
    (``direction`` "correction")."""
    t0 = _time.perf_counter()
    g = _geometry(model)
    n = g.n
    sa, sb = (as_float(k, v) for k, v in (("start_alpha", start_alpha), ("start_beta", start_beta)))
    ta, tb = (as_float(k, v) for k, v in (("target_alpha", target_alpha), ("target_beta", target_beta)))
    for k, v in (("start_alpha", sa), ("start_beta", sb), ("target_alpha", ta), ("target_beta", tb)):
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise InputError(f"{k} must be {n} finite angles (deg), got shape {v.shape}")
    speed = scalar("speed", speed, positive=True)
    min_duration = scalar("min_duration", min_duration, positive=True)
    status = np.full(n, PathStatus.REACHED, np.int8)
    reason = np.full(n, "", object)
    held = np.zeros(n, bool)
    while True:
        ea, eb = np.where(held, sa, ta), np.where(held, sb, tb)
        dur = max(min_duration, float(np.max(np.maximum(np.abs(ea - sa), np.abs(eb - sb)), initial=0.0)) / speed)
        time = np.array([0.0, dur])
        alpha, beta = np.stack([sa, ea]), np.stack([sb, eb])
        check = verify_path(g, time, alpha, beta)
        moving = ~held & ((ea != sa) | (eb != sb))
        if check.clean or not moving.any():
            break
        for i, j in check.colliding_pairs:
            for r, other in ((i, j), (j, i)):
                if r < n and moving[r]:
                    held[r] = True
                    status[r] = PathStatus.HELD
                    reason[r] = f"correction would collide with {element_name(model, other)}"
    return PathPlan(time, alpha, beta, status, reason.astype(str), np.ones(n, bool), ta.copy(), tb.copy(), dur,
                    float(check.min_clearance), bool(check.clean), _time.perf_counter() - t0, 1, "correction",
                    dict(held=held))


def concatenate(plans, direction=None):
    """One :class:`PathPlan` of ``plans`` executed one after the other (each must start where the
    previous ends, within 1e-9 deg): times offset, junction waypoints merged; ``duration`` and
    ``plan_time`` summed, ``min_clearance`` the smallest, ``clean`` when all are; ``status`` /
    ``reason`` / ``assigned`` / targets of the last plan; ``direction`` (default the last's)."""
    plans = list(plans)
    if not plans:
        raise InputError("concatenate needs at least one plan")
    t, a, b, offset = [plans[0].time], [plans[0].alpha], [plans[0].beta], plans[0].duration
    for prev, p in zip(plans, plans[1:]):
        if not (np.allclose(p.alpha[0], prev.alpha[-1], rtol=0, atol=1e-9)
                and np.allclose(p.beta[0], prev.beta[-1], rtol=0, atol=1e-9)):
            raise InputError("concatenate: a plan does not start where the previous one ends")
        t.append(p.time[1:] + offset)
        a.append(p.alpha[1:])
        b.append(p.beta[1:])
        offset += p.duration
    last = plans[-1]
    return PathPlan(np.concatenate(t), np.concatenate(a), np.concatenate(b), last.status, last.reason, last.assigned,
                    last.target_alpha, last.target_beta, float(offset), min(p.min_clearance for p in plans),
                    all(p.clean for p in plans), float(sum(p.plan_time for p in plans)),
                    int(sum(p.attempts for p in plans)), direction or last.direction, dict(last.info))
