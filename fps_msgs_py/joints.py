"""Robot arm angles <-> ``sensor_msgs/JointState`` (``/fps/robot/commands``).

Each positioner has two revolute joints, named ``"<positioner_id>_alpha"`` and
``"<positioner_id>_beta"`` (decimal id, no padding: ``"17_alpha"``). The id
comes first so that names sort and group per robot and parse back with one
split; the suffixes are the arm names of the FPS papers. Positions are in
**radians** as REP 103 requires of JointState; the Python side works in
degrees, like the rest of the contract. ``velocity`` and ``effort`` are left
empty (the command is a target position, not a trajectory).

Messages are written robot by robot (alpha, beta, alpha, beta, ...) in the
order of the ids given; readers accept any order, as JointState allows.
"""

import array

import numpy as np
from sensor_msgs.msg import JointState

from .errors import MessageError
from .stamps import make_header

ALPHA_SUFFIX = "_alpha"
BETA_SUFFIX = "_beta"


def _ids_array(positioner_ids):
    ids = np.asarray(positioner_ids)
    if ids.ndim != 1 or (ids.size and ids.dtype.kind not in "iu"):
        raise MessageError(f"positioner_ids must be a 1-D integer array, got {ids.dtype} with shape {ids.shape}")
    if ids.size:
        if ids.min() < 0 or ids.max() > np.iinfo(np.int32).max:
            bad = ids.min() if ids.min() < 0 else ids.max()
            raise MessageError(f"positioner id {bad} is outside [0, 2**31 - 1]")
        unique, counts = np.unique(ids, return_counts=True)
        if (counts > 1).any():
            raise MessageError(f"duplicate positioner ids: {unique[counts > 1].tolist()}")
    return ids.astype(np.int32)


def joint_names(positioner_ids):
    """Joint names for ``positioner_ids``: ``["<id0>_alpha", "<id0>_beta", "<id1>_alpha", ...]``."""
    return [f"{p}{suffix}" for p in _ids_array(positioner_ids).tolist() for suffix in (ALPHA_SUFFIX, BETA_SUFFIX)]


def angles_to_joint_state(positioner_ids, alpha, beta, stamp):
    """``sensor_msgs/JointState`` commanding each robot to ``(alpha, beta)``.

    Parameters
    ----------
    positioner_ids : array_like of int, shape (N,)
        Unique, non-negative robot ids.
    alpha, beta : array_like of float, shape (N,)
        Arm angles in **degrees** (NaN is passed through).
    stamp : builtin_interfaces.msg.Time, rclpy.time.Time or int
        Observing time the angles are computed for (int: ns since the Unix epoch).

    Returns
    -------
    sensor_msgs.msg.JointState
        ``2N`` joints ``"<id>_alpha"``, ``"<id>_beta"``, positions in **radians**,
        header frame_id "".
    """
    names = joint_names(positioner_ids)
    alpha = np.asarray(alpha, dtype=np.float64)
    beta = np.asarray(beta, dtype=np.float64)
    n = len(names) // 2
    if alpha.shape != (n,) or beta.shape != (n,):
        raise MessageError(f"alpha {alpha.shape} and beta {beta.shape} must both have shape ({n},) like positioner_ids")
    positions = np.empty(2 * n, dtype=np.float64)
    positions[0::2] = np.radians(alpha)
    positions[1::2] = np.radians(beta)
    msg = JointState(header=make_header(stamp, ""), name=names)
    msg.position = array.array("d", positions.tobytes())
    return msg


def _parse(names, suffix):
    """Positioner ids (int64) of the names ending in ``suffix``; ``names`` is a numpy str array."""
    if not names.size:
        return np.empty(0, dtype=np.int64)
    stems = np.char.rpartition(names, "_")[:, 0]
    # Up to 18 decimal digits always fit int64; the canonical-form check rejects '05', '+5', non-ASCII digits.
    ok = np.char.isdecimal(stems) & (np.char.str_len(stems) <= 18)
    if ok.all():
        ids = stems.astype(np.int64)
        ok = ids.astype(str) == stems
    if not ok.all():
        raise MessageError(f"joint name {names[~ok][0]!r} is not '<positioner_id>{suffix}'")
    return ids


def joint_state_to_angles(msg):
    """Robot ids and arm angles of a ``sensor_msgs/JointState``.

    Parameters
    ----------
    msg : sensor_msgs.msg.JointState
        Joints ``"<id>_alpha"`` and ``"<id>_beta"``, in any order, positions in radians.

    Returns
    -------
    positioner_ids : numpy.ndarray of int32, shape (N,)
        In the order the alpha joints appear in the message.
    alpha, beta : numpy.ndarray of float64, shape (N,)
        Arm angles in **degrees**.

    Raises
    ------
    MessageError
        ``position`` and ``name`` differ in length, a name is not of that form,
        a joint is given twice, or a robot lacks its alpha or beta joint.
    """
    names = np.array(msg.name, dtype=str)
    positions = np.frombuffer(msg.position, dtype=np.float64) if len(msg.position) else np.empty(0)
    if positions.shape != names.shape:
        raise MessageError(f"JointState has {len(names)} names but {len(positions)} positions")
    is_alpha = np.char.endswith(names, ALPHA_SUFFIX)
    is_beta = np.char.endswith(names, BETA_SUFFIX)
    if not (is_alpha | is_beta).all():
        bad = names[~(is_alpha | is_beta)][0]
        raise MessageError(f"joint name {bad!r} ends neither in {ALPHA_SUFFIX!r} nor in {BETA_SUFFIX!r}")
    alpha_ids = _parse(names[is_alpha], ALPHA_SUFFIX)
    beta_ids = _parse(names[is_beta], BETA_SUFFIX)

    for ids, suffix in ((alpha_ids, ALPHA_SUFFIX), (beta_ids, BETA_SUFFIX)):
        unique, counts = np.unique(ids, return_counts=True)
        if (counts > 1).any():
            raise MessageError(f"joint '{unique[counts > 1][0]}{suffix}' appears more than once")
        if unique.size and unique[-1] > np.iinfo(np.int32).max:
            raise MessageError(f"positioner id {unique[-1]} is beyond int32")
    order_a, order_b = np.argsort(alpha_ids), np.argsort(beta_ids)
    if not np.array_equal(alpha_ids[order_a], beta_ids[order_b]):
        lonely_a = np.setdiff1d(alpha_ids, beta_ids)
        lonely_b = np.setdiff1d(beta_ids, alpha_ids)
        missing = [f"{p}{BETA_SUFFIX}" for p in lonely_a[:5]] + [f"{p}{ALPHA_SUFFIX}" for p in lonely_b[:5]]
        raise MessageError(f"robots without both joints; missing {missing}")

    # The beta of the k-th alpha joint: same rank in sorted id order.
    rank = np.empty_like(order_a)
    rank[order_a] = np.arange(order_a.size)
    beta_positions = positions[is_beta][order_b][rank]
    return alpha_ids.astype(np.int32), np.degrees(positions[is_alpha]), np.degrees(beta_positions)


# --------------------------------------------------------------------------- trajectories
def _duration(seconds):
    from builtin_interfaces.msg import Duration

    ns = int(round(float(seconds) * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def path_to_joint_trajectory(positioner_ids, time_s, alpha, beta, stamp):
    """``trajectory_msgs/JointTrajectory`` of a move of every robot (``/fps/robot/trajectory``).

    Parameters
    ----------
    positioner_ids : array_like of int, shape (N,)
    time_s : array_like of float, shape (T,)
        Waypoint times, **seconds** from the start of the move, increasing from 0.
    alpha, beta : array_like of float, shape (T, N)
        Arm angles in **degrees** at each waypoint; the executed motion is their linear
        interpolation (``velocities`` are left empty).
    stamp : builtin_interfaces.msg.Time, rclpy.time.Time or int
        Start of the move (as JointTrajectory defines ``header.stamp``), which is also its
        lineage: the stamp of the configuration it moves to (or folds from).

    Returns
    -------
    trajectory_msgs.msg.JointTrajectory
        Joints ``"<id>_alpha"``, ``"<id>_beta"`` (radians), one point per waypoint with its
        ``time_from_start``.
    """
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    names = joint_names(positioner_ids)
    n = len(names) // 2
    t = np.asarray(time_s, dtype=np.float64)
    a = np.asarray(alpha, dtype=np.float64)
    b = np.asarray(beta, dtype=np.float64)
    if t.ndim != 1 or not t.size:
        raise MessageError(f"time_s must be a non-empty 1-D array, got shape {t.shape}")
    if a.shape != (t.size, n) or b.shape != (t.size, n):
        raise MessageError(f"alpha {a.shape} and beta {b.shape} must both have shape ({t.size}, {n})")
    if not np.isfinite(t).all() or t[0] != 0.0 or (np.diff(t) <= 0).any():
        raise MessageError("time_s must start at 0 and increase strictly")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise MessageError("trajectory angles must be finite")
    pos = np.empty((t.size, 2 * n), dtype=np.float64)
    pos[:, 0::2] = np.radians(a)
    pos[:, 1::2] = np.radians(b)
    msg = JointTrajectory(header=make_header(stamp, ""), joint_names=names)
    points = []
    for k in range(t.size):
        p = JointTrajectoryPoint(time_from_start=_duration(t[k]))
        p.positions = array.array("d", pos[k].tobytes())
        points.append(p)
    msg.points = points
    return msg


def joint_trajectory_to_path(msg):
    """``(positioner_ids (N,) int32, time_s (T,), alpha (T, N) deg, beta (T, N) deg)`` of a
    ``trajectory_msgs/JointTrajectory`` written by :func:`path_to_joint_trajectory` (joints in any
    order). Raises MessageError for names not of that form, a robot without both joints, points
    without every position, or times that do not increase."""
    names = np.array(msg.joint_names, dtype=str)
    if not len(msg.points):
        raise MessageError("trajectory has no points")
    t = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points])
    if (np.diff(t) <= 0).any():
        raise MessageError("trajectory point times do not increase")
    rows = []
    for k, p in enumerate(msg.points):
        q = np.frombuffer(p.positions, dtype=np.float64) if len(p.positions) else np.empty(0)
        if q.shape != names.shape:
            raise MessageError(f"trajectory point {k} has {q.size} positions for {names.size} joints")
        rows.append(q)
    pos = np.vstack(rows)
    ids, ia, ib = joint_index(msg.joint_names)
    return ids, t, np.degrees(pos[:, ia]), np.degrees(pos[:, ib])


def joint_index(names):
    """``(positioner_ids (N,) int32, alpha_index (N,), beta_index (N,))``: where each robot's alpha
    and beta joints are in the joint-name list ``names`` (the rules and errors of
    :func:`joint_state_to_angles`, which checks them)."""
    names = list(names)
    probe = JointState(name=names)
    probe.position = array.array("d", np.arange(len(names), dtype=np.float64).tobytes())
    ids, ia, ib = joint_state_to_angles(probe)
    return ids, np.rint(np.radians(ia)).astype(np.int64), np.rint(np.radians(ib)).astype(np.int64)


class JointStateDecoder:
    """:func:`joint_state_to_angles` with the name parsing done once per joint-name list:
    ``decoder(msg) -> (positioner_ids (N,) int32, alpha (N,) deg, beta (N,) deg)``.

    A night's joint states all carry the same 1000 names; parsing them is ~90 % of the cost of a
    decode. Names are checked (same rules, same MessageError) whenever they differ from the
    previous message's; the positions are then picked by index."""

    def __init__(self):
        self._names = None
        self._map = None

    def __call__(self, msg):
        names = msg.name
        if self._names is None or len(names) != len(self._names) or list(names) != self._names:
            self._names = self._map = None
            self._map = joint_index(names)  # raises MessageError for bad names
            self._names = list(names)
        ids, ia, ib = self._map
        pos = np.frombuffer(msg.position, dtype=np.float64) if len(msg.position) else np.empty(0)
        if pos.size != len(names):
            raise MessageError(f"JointState has {len(names)} names but {pos.size} positions")
        return ids.copy(), np.degrees(pos[ia]), np.degrees(pos[ib])
