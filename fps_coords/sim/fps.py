"""A simulated Focal Plane System: 500 robots that execute trajectories as real ones do, with a
blind-move error, broken robots that never move, and a refusal of any trajectory that would
collide. Plain numpy (no rclpy): :mod:`fps_coords.nodes.fps_sim` is its node.

Angles are degrees, times ns since the Unix epoch (sim time) unless named ``_s`` (seconds).

The blind-move error: at the end of every move each moving robot is off its commanded end pose
by a random (alpha, beta) error, drawn per robot and per move from a generator seeded by
(``seed``, the trajectory's stamp), so a rerun is identical. Its size is set at the fibre: the
angle errors are scaled by the robot's own Jacobian at the end pose so that the fibre's 2-D error
is ``blind_error_um`` RMS (50 um by default, as SDSS-V's blind moves). During a move the error
passes linearly (in time) from the previous move's to this one's, so the motion is continuous.
A small move -- a correction after a Fibre Viewing Camera image, the fibre moved less than
``SMALL_MOVE_MM`` -- keeps the robot's error and adds a fresh ``correction_error_um`` RMS (2.5 um
by default): the robot moves by the commanded change from where it really is, so a correction
computed from a measurement of that error removes it (the blind error is the long move's; a
robot corrected by tens of microns is not sent 50 um off again).
"""

import numpy as np

from ..collision import CollisionModel
from .._arrays import as_float
from ..errors import InputError
from ..instrument import Instrument
from ..paths import FOLD_ALPHA, FOLD_BETA, element_name, verify_path

NS = 1_000_000_000
#: A trajectory whose first point is further than this (deg) from where a robot is is refused.
START_TOLERANCE_DEG = 1.0
#: How far (deg) a broken robot may "move" in a trajectory (rounding) before it is refused.
BROKEN_TOLERANCE_DEG = 1e-6
#: A move whose fibre moves less than this (mm, commanded start to end) is a small (correction) move.
SMALL_MOVE_MM = 1.0


class SimulatedFPS:
    """The robots of one wok.

    ``instrument``: an :class:`Instrument` or site name; ``model``: the :class:`CollisionModel`
    trajectories are checked with (default: the instrument's, library defaults); ``seed``;
    ``blind_error_um`` (fibre RMS, um; 0 = perfect robots); ``broken``: positioner ids that
    never move (kept at their start pose); ``fold_alpha`` / ``fold_beta``: where every robot
    starts (deg). ``positioner_id`` (N,) is the robots' order (RobotTable order)."""

    def __init__(self, instrument, *, model=None, seed=0, blind_error_um=50.0, broken=(), fold_alpha=FOLD_ALPHA,
                 fold_beta=FOLD_BETA, correction_error_um=2.5):
        self.inst = instrument if isinstance(instrument, Instrument) else Instrument(instrument)
        self.model = model if model is not None else CollisionModel(self.inst)
        self.positioner_id = np.asarray(self.inst.robots.positioner_id, np.int64)
        n = len(self.positioner_id)
        if not (np.isfinite(blind_error_um) and blind_error_um >= 0):
            raise InputError(f"blind_error_um must be >= 0 um, got {blind_error_um!r}")
        if not (np.isfinite(correction_error_um) and correction_error_um >= 0):
            raise InputError(f"correction_error_um must be >= 0 um, got {correction_error_um!r}")
        self.seed, self.blind_error_um = int(seed), float(blind_error_um)
        self.correction_error_um = float(correction_error_um)
        self._index = {int(p): k for k, p in enumerate(self.positioner_id)}
        broken = [int(b) for b in broken if int(b) != 0]
        unknown = [b for b in broken if b not in self._index]
        if unknown:
            raise InputError(f"broken robots {unknown} are not robots of this wok")
        self.broken = np.zeros(n, bool)
        self.broken[[self._index[b] for b in broken]] = True
        self.cmd_alpha = np.full(n, float(fold_alpha))  # last commanded end pose
        self.cmd_beta = np.full(n, float(fold_beta))
        self.err = np.zeros((2, n))  # actual - commanded at rest (deg)
        self.move = None  # the trajectory being executed (dict), until it has ended
        self.last_stamp_ns = 0  # stamp of the last trajectory executed
        self.executed = []  # (stamp ns, duration s) of every trajectory executed
        self.refused = []  # (stamp ns, reason) of every trajectory refused

    # ------------------------------------------------------------------ state
    def moving(self, t_ns):
        return self.move is not None and t_ns < self.move["end_ns"]

    def angles_at(self, t_ns):
        """(alpha, beta) deg (N,): where the robots actually are at ``t_ns``."""
        m = self.move
        if m is None or t_ns >= m["end_ns"]:
            if m is not None:
                self._finish()
            return self.cmd_alpha + self.err[0], self.cmd_beta + self.err[1]
        s = max(0.0, (t_ns - m["start_ns"]) / NS)
        t = m["time"]
        k = int(np.clip(np.searchsorted(t, s, side="right") - 1, 0, len(t) - 2)) if len(t) > 1 else 0
        if len(t) > 1:
            f = (s - t[k]) / (t[k + 1] - t[k])
            a = m["alpha"][k] + f * (m["alpha"][k + 1] - m["alpha"][k])
            b = m["beta"][k] + f * (m["beta"][k + 1] - m["beta"][k])
        else:
            a, b = m["alpha"][0], m["beta"][0]
        w = min(1.0, s / max(t[-1], 1e-9))
        e = (1.0 - w) * m["err0"] + w * m["err1"]
        return a + e[0], b + e[1]

    def _finish(self):
        m, self.move = self.move, None
        self.cmd_alpha, self.cmd_beta = m["alpha"][-1].copy(), m["beta"][-1].copy()
        self.err = m["err1"]

    def end_ns(self):
        """End (ns) of the move being executed, or None."""
        return None if self.move is None else self.move["end_ns"]

    def ticks(self, after_ns, upto_ns, rate_hz=10.0):
        """The ``rate_hz`` grid of sim time in (``after_ns``, ``upto_ns``] (ns, int64)."""
        p = int(round(NS / rate_hz))
        first = (int(after_ns) // p + 1) * p
        return np.arange(first, int(upto_ns) + 1, p, dtype=np.int64)

    def fibres(self, t_ns, fiber="boss"):
        """True wok (x, y) mm (N,) of each robot's ``fiber`` at ``t_ns``, with the angles."""
        a, b = self.angles_at(t_ns)
        x, y, ok = self.inst.convert(a, b, from_frame="positioner", to_frame="wok", robot=self.positioner_id,
                                     fiber=fiber)
        return np.where(ok, x, np.nan), np.where(ok, y, np.nan), a, b

    # ------------------------------------------------------------------ trajectories
    def execute(self, stamp_ns, positioner_ids, time_s, alpha, beta):
        """Take a trajectory (as :func:`fps_msgs_py.joints.joint_trajectory_to_path` returns it)
        starting at ``stamp_ns``. Returns ``(True, "")`` when it is executed, else ``(False,
        reason)``: it is refused -- never executed -- when it names other robots than the wok's,
        starts while another move runs or away from where a robot is, moves a broken robot, or
        would collide anywhere along the executed (interpolated) motion (:func:`verify_path`)."""
        ok, why = self._accept(int(stamp_ns), positioner_ids, time_s, alpha, beta)
        if not ok:
            self.refused.append((int(stamp_ns), why))
        return ok, why

    def _accept(self, stamp_ns, ids, time_s, alpha, beta):
        ids = np.asarray(ids, np.int64)
        n = len(self.positioner_id)
        if len(ids) != n or set(ids.tolist()) != set(self._index):
            extra = sorted(set(ids.tolist()) - set(self._index))[:5]
            missing = sorted(set(self._index) - set(ids.tolist()))[:5]
            return False, f"trajectory names other robots than the wok's (unknown {extra}, missing {missing})"
        order = np.array([self._index[int(p)] for p in ids])
        a = np.empty((len(time_s), n))
        b = np.empty_like(a)
        a[:, order] = np.asarray(alpha, float)
        b[:, order] = np.asarray(beta, float)
        t = np.asarray(time_s, float)
        if self.move is not None and stamp_ns < self.move["end_ns"]:
            return False, (f"starts at {stamp_ns} ns while the move stamped {self.move['start_ns']} ns runs "
                           f"until {self.move['end_ns']} ns")
        if stamp_ns <= self.last_stamp_ns:
            return False, f"stamp {stamp_ns} ns is not after the last trajectory's ({self.last_stamp_ns} ns)"
        self.angles_at(stamp_ns)  # ends a finished move
        off = np.maximum(np.abs((a[0] - self.cmd_alpha + 180.0) % 360.0 - 180.0), np.abs(b[0] - self.cmd_beta))
        if (off > START_TOLERANCE_DEG).any():
            r = int(np.argmax(off))
            return False, (f"robot {int(self.positioner_id[r])} starts {off[r]:.2f} deg from where it is "
                           f"(limit {START_TOLERANCE_DEG:g} deg)")
        moved = (np.abs(a - self.cmd_alpha).max(axis=0) > BROKEN_TOLERANCE_DEG) | \
                (np.abs(b - self.cmd_beta).max(axis=0) > BROKEN_TOLERANCE_DEG)
        if (moved & self.broken).any():
            bad = self.positioner_id[moved & self.broken][:10].tolist()
            return False, f"moves broken robots {bad}"
        check = verify_path(self.model, t, a, b)
        if not check.clean:
            i, j = check.colliding_pairs[0]
            return False, (f"would collide: {len(check.colliding_pairs)} pairs, first {element_name(self.model, i)} "
                           f"with {element_name(self.model, j)} at {check.times[0]:.2f} s")
        err1 = self._blind_errors(stamp_ns, a[0], b[0], a[-1], b[-1], moved)
        err1[:, ~moved] = self.err[:, ~moved]  # a robot that does not move keeps its error
        self.move = dict(start_ns=stamp_ns, end_ns=stamp_ns + int(round(t[-1] * NS)), time=t, alpha=a, beta=b,
                         err0=self.err.copy(), err1=err1)
        self.last_stamp_ns = stamp_ns
        self.executed.append((stamp_ns, float(t[-1])))
        return True, ""

    def _blind_errors(self, stamp_ns, alpha0, beta0, alpha, beta, moved):
        """(2, N) deg: each moving robot's end-pose error: a fresh one of fibre RMS
        ``blind_error_um``, or for a robot whose fibre moves less than SMALL_MOVE_MM its error so far
        plus a fresh one of ``correction_error_um`` (it moves by the commanded change)."""
        n = len(alpha)
        rng = np.random.default_rng([self.seed, stamp_ns & 0x7FFF_FFFF_FFFF_FFFF])
        x0, y0 = self._xy(alpha0, beta0)
        x1, y1 = self._xy(alpha, beta)
        small = np.hypot(x1 - x0, y1 - y0) < SMALL_MOVE_MM
        rms = np.where(small, self.correction_error_um, self.blind_error_um)
        e = angle_errors(self.inst, self.positioner_id, alpha, beta, rms, rng, fiber="boss") if rms.any() \
            else np.zeros((2, n))
        e[:, small] += self.err[:, small]
        e[:, ~moved] = 0.0
        return e

    def _xy(self, alpha, beta):
        x, y, _ = self.inst.convert(alpha, beta, from_frame="positioner", to_frame="wok", robot=self.positioner_id)
        return x, y


def angle_errors(instrument, positioner_id, alpha, beta, rms_um, rng, *, fiber="metrology"):
    """(2, N) deg: random (alpha, beta) errors whose ``fiber`` position error is ``rms_um`` 2-D
    RMS (a scalar or one per robot), scaled per robot by its Jacobian at the pose (alpha, beta)
    (SimulatedFPS draws its blind-move errors with it, at the BOSS fibre)."""
    alpha, beta = as_float("alpha", alpha), as_float("beta", beta)
    rms_um = np.broadcast_to(as_float("rms_um", rms_um), alpha.shape)
    if not np.all(np.isfinite(rms_um) & (rms_um >= 0)):
        raise InputError(f"rms_um must be finite and >= 0, got {rms_um!r}")
    eps = 1e-3  # deg

    def xy(a, b):
        x, y, _ = instrument.convert(a, b, from_frame="positioner", to_frame="wok", robot=positioner_id, fiber=fiber)
        return x, y

    x0, y0 = xy(alpha, beta)
    xa, ya = xy(alpha + eps, beta)
    xb, yb = xy(alpha, beta - eps)  # inward: a pose at beta = 180 stays in range
    ja, jb = np.hypot(xa - x0, ya - y0) / eps, np.hypot(xb - x0, yb - y0) / eps
    s = rms_um * 1e-3 / np.sqrt(ja * ja + jb * jb)
    return rng.standard_normal((2, len(alpha))) * s

