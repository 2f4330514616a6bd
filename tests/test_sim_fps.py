"""The simulated positioners (fps_coords.sim.fps) and the robot node's move logic
(fps_coords.nodes.logic.MoveLogic): plain numpy, no ROS."""

import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "bench"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_paths import design_targets  # noqa: E402
from test_paths import head_on_case  # noqa: E402

from fps_coords.collision import COLLISION_DEFAULTS, CollisionModel  # noqa: E402
from fps_coords.errors import InputError  # noqa: E402
from fps_coords.instrument import Instrument  # noqa: E402
from fps_coords.nodes.logic import MoveLogic  # noqa: E402
from fps_coords.paths import FOLD_ALPHA, FOLD_BETA, PathStatus, plan_paths  # noqa: E402
from fps_coords.sim.fps import START_TOLERANCE_DEG, SimulatedFPS  # noqa: E402

T0 = 1_797_219_000_000_000_000  # 2026-12-14T03:30:00 UTC, ns
NS = 1_000_000_000


@pytest.fixture(scope="module")
def inst():
    return Instrument("APO")


@pytest.fixture(scope="module")
def model(inst):
    return CollisionModel(inst, **COLLISION_DEFAULTS)


@pytest.fixture(scope="module")
def configuration(inst):
    """A seeded design's robot status columns (assigned robots at their poses, the rest flagged)."""
    a, b, asg = design_targets(inst, np.random.default_rng(3))
    n = len(a)
    return dict(positioner_id=np.asarray(inst.robots.positioner_id, np.int32), alpha=a, beta=b,
                flags=np.where(asg, 0, 1).astype(np.uint32), catalog_id=np.where(asg, 7, -1).astype(np.int64),
                design_id=np.full(n, 5, np.int32), field_id=np.full(n, 9, np.int32))


@pytest.fixture(scope="module")
def unfold(model, configuration):
    moves = MoveLogic(model)
    return moves, moves.unfold(configuration)


def fibre_xy(inst, alpha, beta):
    x, y, _ = inst.convert(alpha, beta, from_frame="positioner", to_frame="wok",
                           robot=np.asarray(inst.robots.positioner_id))
    return x, y


def test_unfold_then_fold_returns_to_the_fold(model, configuration, unfold):
    moves, plan = unfold
    assert plan.clean and plan.direction == "unfold"
    go = configuration["flags"] == 0
    reached = plan.status == PathStatus.REACHED
    assert reached[go].mean() >= 0.99
    assert np.array_equal(moves.alpha[reached & go], configuration["alpha"][reached & go])  # exactly the commanded pose
    assert np.all(moves.alpha[~go] == FOLD_ALPHA) and np.all(moves.beta[~go] == FOLD_BETA)  # no target: stays folded
    assert moves.design_id == 5
    fold = moves.fold()
    assert fold.clean and fold.direction == "fold" and fold.duration == plan.duration
    assert np.array_equal(fold.alpha[0], plan.alpha[-1]) and np.array_equal(fold.alpha[-1], plan.alpha[0])
    assert moves.folded() and moves.fold() is None  # folded: nothing more to do
    moves.alpha, moves.beta = plan.alpha[-1].copy(), plan.beta[-1].copy()  # as if unfolded again (state restored)
    moves.last = (plan, True)


def test_move_records_carry_lineage_and_per_robot_status(model, unfold):
    moves, plan = unfold
    rec = moves.records(plan, 9, 5, T0)
    assert np.array_equal(rec["status"], plan.status) and rec["unfold"].all()
    assert np.all(rec["config_stamp_ns"] == T0) and np.all(rec["design_id"] == 5) and np.all(rec["field_id"] == 9)
    assert np.all(rec["duration"] == plan.duration) and np.all(rec["min_clearance"] == plan.min_clearance)
    from fps_msgs_py.topics import ROBOT_MOVES

    back = ROBOT_MOVES.from_msg(ROBOT_MOVES.to_msg(rec, T0))
    assert np.array_equal(back["target_alpha"], plan.alpha[-1])


def test_broken_robot_is_stuck_in_the_plan_and_never_moved(inst, model, configuration):
    go = np.flatnonzero(configuration["flags"] == 0)
    broken = int(configuration["positioner_id"][go[0]])
    moves = MoveLogic(model, broken=[broken])
    plan = moves.unfold(configuration)
    r = int(go[0])
    assert plan.clean and plan.status[r] == PathStatus.STUCK and "broken" in plan.reason[r]
    assert np.all(plan.alpha[:, r] == FOLD_ALPHA) and np.all(plan.beta[:, r] == FOLD_BETA)
    fps = SimulatedFPS(inst, model=model, broken=[broken], blind_error_um=0.0)
    ok, why = fps.execute(T0, moves.positioner_id, plan.time, plan.alpha, plan.beta)
    assert ok, why
    # a trajectory that moves it is refused, never executed
    fps2 = SimulatedFPS(inst, model=model, broken=[broken], blind_error_um=0.0)
    free = MoveLogic(model).unfold(configuration)
    ok, why = fps2.execute(T0, moves.positioner_id, free.time, free.alpha, free.beta)
    assert not ok and why == f"moves broken robots [{broken}]"
    a, b = fps2.angles_at(T0 + 60 * NS)
    assert np.all(a == FOLD_ALPHA) and np.all(b == FOLD_BETA)
    with pytest.raises(InputError, match="broken robots \\[1\\] are not robots of this wok"):
        MoveLogic(model, broken=[1])


def test_blind_move_error_is_50_um_rms_seeded_and_continuous(inst, model, unfold):
    moves, plan = unfold
    runs = []
    for seed in (1, 1, 2):
        fps = SimulatedFPS(inst, model=model, seed=seed)
        ok, why = fps.execute(T0, moves.positioner_id, plan.time, plan.alpha, plan.beta)
        assert ok, why
        runs.append(fps)
    end = T0 + int(round(plan.duration * NS))
    a1, b1 = runs[0].angles_at(end)
    a2, b2 = runs[1].angles_at(end)
    a3, _ = runs[2].angles_at(end)
    assert np.array_equal(a1, a2) and np.array_equal(b1, b2) and not np.array_equal(a1, a3)
    moved = np.abs(plan.alpha[-1] - plan.alpha[0]) + np.abs(plan.beta[-1] - plan.beta[0]) > 0
    x, y = fibre_xy(inst, a1, b1)
    x0, y0 = fibre_xy(inst, plan.alpha[-1], plan.beta[-1])
    d_um = np.hypot(x - x0, y - y0)[moved] * 1e3
    rms = float(np.sqrt(np.mean(d_um ** 2)))
    assert 45.0 < rms < 55.0, rms  # 496 robots: the RMS of 2-D normal errors of 50 um RMS is within +-10 %
    assert np.all(a1[~moved] == plan.alpha[0][~moved])  # robots that stay have no error
    # the motion starts where the robots are and is continuous through the move (time forwards:
    # the simulator is not rewound)
    fps = SimulatedFPS(inst, model=model, seed=1)
    assert fps.execute(T0, moves.positioner_id, plan.time, plan.alpha, plan.beta) == (True, "")
    a0, _ = fps.angles_at(T0)
    assert np.array_equal(a0, plan.alpha[0])
    prev = a0
    for tk in T0 + np.arange(1, int(plan.duration * 10) + 2) * NS // 10:
        a, _ = fps.angles_at(int(tk))
        assert np.max(np.abs(a - prev)) < 1.2 + 0.01  # 12 deg/s x 0.1 s, plus the error's drift
        prev = a
    assert np.array_equal(prev, a1)  # at rest at the seeded end pose


def test_colliding_trajectory_is_refused_and_never_executed(inst, model):
    # a head-on pair moved in a straight line (all arriving together) collides on the way
    i, j, ta, tb = head_on_case(model)
    a0 = np.full(model.n_robots, FOLD_ALPHA)
    b0 = np.full(model.n_robots, FOLD_BETA)
    fps = SimulatedFPS(inst, model=model)
    ids = np.asarray(inst.robots.positioner_id)
    ok, why = fps.execute(T0, ids, [0.0, 20.0], np.stack([a0, ta]), np.stack([b0, tb]))
    pj = int(ids[j])
    assert not ok and why.startswith("would collide: ") and f"robot {pj}" in why, why  # j crosses a neighbour
    assert fps.refused == [(T0, why)] and fps.executed == []
    a, b = fps.angles_at(T0 + 30 * NS)
    assert np.all(a == FOLD_ALPHA) and np.all(b == FOLD_BETA)
    # the planner's path between the same poses is taken
    plan = plan_paths(model, ta, tb)
    ok, why = fps.execute(T0 + 1, ids, plan.time, plan.alpha, plan.beta)
    assert ok, why


def test_refusals_name_the_problem(inst, model, unfold):
    moves, plan = unfold
    ids = moves.positioner_id
    fps = SimulatedFPS(inst, model=model)
    ok, why = fps.execute(T0, ids[:-1], plan.time, plan.alpha[:, :-1], plan.beta[:, :-1])
    assert not ok and why.startswith("trajectory names other robots than the wok's") and str(int(ids[-1])) in why
    shifted = plan.alpha.copy()
    shifted[:, 3] += START_TOLERANCE_DEG + 0.5
    ok, why = fps.execute(T0, ids, plan.time, shifted, plan.beta)
    assert not ok and why == f"robot {int(ids[3])} starts {START_TOLERANCE_DEG + 0.5:.2f} deg from where it is (limit 1 deg)"
    assert fps.execute(T0, ids, plan.time, plan.alpha, plan.beta) == (True, "")
    ok, why = fps.execute(T0 + NS, ids, plan.time, plan.alpha, plan.beta)
    assert not ok and "while the move stamped" in why  # still moving
    end = T0 + int(round(plan.duration * NS))
    ok, why = fps.execute(end - NS, ids, plan.time, plan.alpha, plan.beta)
    assert not ok and "while the move stamped" in why
    with pytest.raises(InputError, match="blind_error_um"):
        SimulatedFPS(inst, blind_error_um=-1.0)


def test_ticks_are_the_10_hz_grid(inst):
    fps = SimulatedFPS(inst)
    t = fps.ticks(T0 + 50_000_000, T0 + NS)
    assert t[0] == T0 + 100_000_000 and t[-1] == T0 + NS and len(t) == 10 and np.all(np.diff(t) == 100_000_000)


def test_a_small_correction_move_lands_with_the_correction_error(inst, model, unfold):
    """After the blind move, a correction of tens of um (the fibre moves < 1 mm) moves the robot by
    the commanded change from where it really is: a perfect correction lands within
    correction_error_um (2.5 um RMS) of the target, not another 50 um off."""
    moves, plan = unfold
    ids = moves.positioner_id
    fps = SimulatedFPS(inst, model=model, seed=3)
    assert fps.execute(T0, ids, plan.time, plan.alpha, plan.beta) == (True, "")
    end = T0 + int(round(plan.duration * NS))
    a, b = fps.angles_at(end)
    moved = (np.abs(plan.alpha[-1] - plan.alpha[0]) + np.abs(plan.beta[-1] - plan.beta[0])) > 0
    # the correction: command the targets again from where the robots are (gain 1, perfect measurement)
    ca = np.where(moved, plan.alpha[-1] + (plan.alpha[-1] - a), plan.alpha[-1])
    cb = np.clip(np.where(moved, plan.beta[-1] + (plan.beta[-1] - b), plan.beta[-1]), 0, 180)
    t = np.array([0.0, 1.0])
    ok, why = fps.execute(end + NS, ids, t, np.stack([plan.alpha[-1], ca]), np.stack([plan.beta[-1], cb]))
    assert ok, why
    a2, b2 = fps.angles_at(end + 3 * NS)
    x, y = fibre_xy(inst, a2, b2)
    xt, yt = fibre_xy(inst, plan.alpha[-1], plan.beta[-1])
    x0, y0 = fibre_xy(inst, a, b)
    blind = np.hypot(x0 - xt, y0 - yt)[moved] * 1e3
    assert 40 < np.sqrt(np.mean(blind ** 2)) < 60  # the blind move's 50 um RMS
    d = np.hypot(x - xt, y - yt)[moved] * 1e3
    assert 2.0 < np.sqrt(np.mean(d ** 2)) < 3.0  # the correction move's own error, 2.5 um RMS
    xc, yc = fibre_xy(inst, ca, cb)  # the commanded pose itself is the blind error away
    assert np.sqrt(np.mean((np.hypot(x - xc, y - yc)[moved] * 1e3) ** 2)) > 40
    with pytest.raises(InputError, match="correction_error_um"):
        SimulatedFPS(inst, correction_error_um=float("nan"))


def test_the_fold_record_says_every_robot_reaches_the_fold(model, configuration):
    moves = MoveLogic(model)
    plan = moves.unfold(configuration)
    assert (plan.status == PathStatus.DEADLOCKED).any() or (plan.status == PathStatus.LEFT_FOLDED).any()
    fold = moves.fold()
    assert np.all(fold.status == PathStatus.REACHED) and np.all(fold.reason == "")
    assert np.allclose(fold.alpha[-1], FOLD_ALPHA) and np.allclose(fold.beta[-1], FOLD_BETA)
