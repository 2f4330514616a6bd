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
