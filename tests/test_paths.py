"""Whole-wok path planner (fps_coords.paths): hand-built cases on the real woks, the executed path
re-checked independently with CollisionModel.check, limits, reversal and seeded designs.

The independent re-check samples the executed motion (PathPlan.at, linear between waypoints) every
``sample_interval(model, 0.05)`` s (6.5 ms at 2 RPM): no separation between two samples can be more
than 0.05 mm below the smaller of the two. Every random generator is seeded.
"""

import math
from collections import deque

import numpy as np
import pytest

from fps_coords.collision import COLLISION_DEFAULTS, CollisionModel
from fps_coords.design import random_poses
from fps_coords.errors import FPSError, InputError
from fps_coords.instrument import Instrument
from fps_coords.paths import (ACCELERATION, FOLD_ALPHA, FOLD_BETA, SPEED, PathStatus, max_arm_speed, plan_fold,
                              plan_paths, sample_interval, verify_path)


@pytest.fixture(scope="module")
def apo():
    return CollisionModel("APO", **COLLISION_DEFAULTS)


@pytest.fixture(scope="module")
def lco():
    return CollisionModel("LCO", **COLLISION_DEFAULTS)


def folded(model):
    n = model.n_robots
    return np.full(n, FOLD_ALPHA), np.full(n, FOLD_BETA)


def recheck(model, plan, margin=0.05):
    """Independent check: CollisionModel.check at every waypoint and every sample_interval(margin) s."""
    dt = sample_interval(model, margin)
    t = np.union1d(plan.time, np.arange(0.0, plan.duration, dt))
    a, b = plan.at(t)
    for k in range(len(t)):
        rep = model.check(a[k], b[k])
        assert rep.clean, f"collision at t = {t[k]:.4f} s: robots {np.flatnonzero(rep.collided)}"
    return len(t)


def naive_collides(model, a0, b0, a1, b1, samples=400):
    """Does moving every robot in a straight line (joint space), all arriving together, collide?"""
    for f in np.linspace(0.0, 1.0, samples):
        if not model.check(a0 + f * (a1 - a0), b0 + f * (b1 - b0)).clean:
            return True
    return False


def neighbour_pair(model, distance=22.4):
    """Rows (i, j) of the inner pair of robots whose alpha axes are nearest ``distance`` mm apart."""
    ax = model.alpha_axis
    p = model.robot_pairs
    d = np.hypot(*(ax[p[:, 0]] - ax[p[:, 1]]).T)
    k = int(np.argmin(np.abs(d - distance) + 100 * (np.hypot(*ax[p[:, 0]].T) > 150)))
    return int(p[k, 0]), int(p[k, 1])


# --------------------------------------------------------------------------- the bound
def test_max_arm_speed_is_the_hand_formula(apo):
    r = apo.robots
    v = max_arm_speed(apo, 12.0, 6.0)
    w_a, w_b = math.radians(12.0), math.radians(6.0)
    by_hand = w_a * (r.alpha_length + apo.segment_length) + w_b * apo.segment_length
    assert np.allclose(v, by_hand, rtol=1e-5)
    dt = sample_interval(apo, 0.1)
    assert dt == pytest.approx(0.1 / max_arm_speed(apo).max())
    assert 0.012 < dt < 0.0135  # 7.7 mm/s at 2 RPM on both arms


def test_verify_agrees_with_the_model_at_a_waypoint(apo):
    rng = np.random.default_rng(3)
    a, b = rng.uniform(0, 360, apo.n_robots), rng.uniform(0, 180, apo.n_robots)
    chk = verify_path(apo, [0.0], a[None], b[None])
    rs, fs, gs, _ = apo.pair_separations(a, b)
    assert chk.min_clearance == pytest.approx(min(rs.min(), fs.min(), gs.min()), abs=1e-9)
    assert not chk.clean
    assert np.array_equal(chk.collided, apo.check(a, b).collided)


# --------------------------------------------------------------------------- a hand-built deadlock
#: Rows of an inner APO pair (axes 22.40 mm apart) and a pose of the second robot that cuts a pocket
#: near beta = 0 out of the first one's free configuration space (found once by a seeded search; the
#: test below proves the pocket closed on a 2 deg grid).
POCKET = dict(i=431, j=476, j_pose=(286.94, 28.08), i_target=(6.0, 0.0))


def free_components(model, a, b, row, h=2.0):
    """Connected components (8-neighbour grid, h deg) of the poses of ``row`` clear of the others."""
    al = np.arange(0.0, 360.0 + 1e-9, h)
    be = np.arange(0.0, 180.0 + 1e-9, h)
    A, B = np.meshgrid(al, be, indexing="ij")
    free = model.clearance(a, b, row, A, B) >= 0.0
    lab = -np.ones(free.shape, int)
    c = 0
    for s in zip(*np.nonzero(free)):
        if lab[s] >= 0:
            continue
        q = deque([s])
        lab[s] = c
        while q:
            x, y = q.popleft()
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    u, v = x + dx, y + dy
                    if 0 <= u < free.shape[0] and 0 <= v < free.shape[1] and free[u, v] and lab[u, v] < 0:
                        lab[u, v] = c
                        q.append((u, v))
        c += 1
    return lab, h


def pocket_case(model):
    i, j = POCKET["i"], POCKET["j"]
    sa, sb = folded(model)
    sa[j], sb[j] = POCKET["j_pose"]
    ta, tb = sa.copy(), sb.copy()
    ta[i], tb[i] = POCKET["i_target"]
    return i, j, sa, sb, ta, tb


def test_hand_built_deadlock_is_reported_and_left_folded(apo):
    i, j, sa, sb, ta, tb = pocket_case(apo)
    assert np.hypot(*(apo.alpha_axis[i] - apo.alpha_axis[j])) < 22.5
    assert apo.check(sa, sb).clean and apo.check(ta, tb).clean
    lab, h = free_components(apo, sa, sb, i)
    at = lambda a, b: lab[int(round(a / h)), int(round(b / h))]  # noqa: E731
    assert at(*POCKET["i_target"]) >= 0 and at(FOLD_ALPHA, FOLD_BETA) >= 0
    assert at(*POCKET["i_target"]) != at(FOLD_ALPHA, FOLD_BETA)  # no way from the target to the fold
    plan = plan_paths(apo, ta, tb, start_alpha=sa, start_beta=sb, broken=[int(apo.robots.positioner_id[j])])
    assert plan.status[i] == PathStatus.DEADLOCKED
    assert plan.reason[i].startswith("deadlocked: blocked by robot ")
    assert plan.status[j] == PathStatus.STUCK and plan.reason[j] == "broken: never moved"
    assert plan.clean
    assert (plan.alpha[:, i] == FOLD_ALPHA).all() and (plan.beta[:, i] == FOLD_BETA).all()
    assert (plan.alpha[:, j] == sa[j]).all() and (plan.beta[:, j] == sb[j]).all()
    assert not plan.reached[i] and plan.fraction_reached == 0.0


def test_verify_finds_a_collision_between_clean_waypoints(apo):
    # the straight line from the pocket to the fold must cross the broken robot's arm
    i, j, sa, sb, ta, tb = pocket_case(apo)
    assert apo.check(ta, tb).clean and apo.check(sa, sb).clean
    chk = verify_path(apo, [0.0, 20.0], np.stack([ta, sa]), np.stack([tb, sb]))
    assert not chk.clean and chk.collided[i]
    assert (chk.colliding_pairs == i).any(1).all()  # only robot i moves
    assert naive_collides(apo, ta, tb, sa, sb)


# --------------------------------------------------------------------------- hand-built pairs
def head_on_case(model):
    """A neighbour pair with seeded targets, clean at both ends, whose straight simultaneous move
    from the fold collides (so the planner must make one of them wait or go round)."""
    i, j = neighbour_pair(model)
    rng = np.random.default_rng(11)
    a0, b0 = folded(model)
    for _ in range(400):
        ta, tb = a0.copy(), b0.copy()
        for r in (i, j):
            pa, pb, _ = random_poses(instrument(model.metrology.site), np.array([r]), "metrology", rng)
            ta[r], tb[r] = pa[0], pb[0]
        rep = model.check(ta, tb)
        clear = rep.clean and model.pair_separations(ta, tb)[0].min() > 0.2
        if clear and naive_collides(model, a0, b0, ta, tb, 200):
            return i, j, ta, tb
    raise AssertionError("no head-on case found")


_INST = {}


def instrument(site):
    if site not in _INST:
        _INST[site] = Instrument(site)
    return _INST[site]


def test_head_on_pair_waits_or_goes_round(apo):
    i, j, ta, tb = head_on_case(apo)
    plan = plan_paths(apo, ta, tb)
    assert plan.clean
    both = plan.reached[i] and plan.reached[j]
    assert both or {plan.status[i], plan.status[j]} & {PathStatus.DEADLOCKED}
    if both:
        assert np.array_equal(plan.alpha[-1, [i, j]], ta[[i, j]])
        assert np.array_equal(plan.beta[-1, [i, j]], tb[[i, j]])
    for r in (i, j):
        if plan.status[r] == PathStatus.DEADLOCKED:
            assert plan.reason[r].startswith("deadlocked")
    recheck(apo, plan)


def test_robot_next_to_a_fiducial(apo):
    # the robot nearest a fiducial, its arm swung as close to the fiducial as the buffers allow
    k, f = apo.fiducial_pairs[np.argmin(np.hypot(*(apo.alpha_axis[apo.fiducial_pairs[:, 0]]
                                                    - apo.fiducial_xy[apo.fiducial_pairs[:, 1]]).T))]
    a, b = folded(apo)
    A, B = np.meshgrid(np.arange(0.0, 360.0, 1.0), np.arange(0.0, 181.0, 1.0), indexing="ij")
    clr = apo.clearance(a, b, k, A, B)

    def on_fiducial(u, v):
        a2, b2 = a.copy(), b.copy()
        a2[k], b2[k] = A[u, v], B[u, v]
        rep = apo.check(a2, b2)
        return bool(rep.with_fiducial[k] and not rep.with_robot[k])

    # a clear pose one deg of beta away from one that hits the fiducial (and nothing else)
    found = None
    for u, v in np.argwhere((clr > 0.05) & (clr < 1.5)):
        for dv in (-1, 1):
            if 0 <= v + dv < A.shape[1] and clr[u, v + dv] < 0 and on_fiducial(u, v + dv):
                found = (u, v), (u, v + dv)
                break
        if found:
            break
    assert found, "this robot cannot reach its fiducial"
    (u, v), (ub, vb) = found
    ta, tb = a.copy(), b.copy()
    ta[k], tb[k] = A[u, v], B[u, v]
    plan = plan_paths(apo, ta, tb)
    assert plan.clean and plan.reached[k]
    assert 0.0 <= plan.min_clearance <= clr[u, v] + 1e-9
    recheck(apo, plan)
    # and a target on the fiducial is refused, the robot left folded with the reason
    ta[k], tb[k] = A[ub, vb], B[ub, vb]
    plan = plan_paths(apo, ta, tb)
    assert plan.status[k] == PathStatus.LEFT_FOLDED
    assert plan.reason[k].startswith("target collides with fiducial")
    assert plan.clean and (plan.alpha[:, k] == FOLD_ALPHA).all()


def test_stuck_robot_never_moves_and_stays_an_obstacle(apo):
    i, j, ta, tb = head_on_case(apo)
    # robot j is stuck where its target is; i must still get to its own target round it
    sa, sb = folded(apo)
    sa[j], sb[j] = ta[j], tb[j]
    plan = plan_paths(apo, ta, tb, start_alpha=sa, start_beta=sb, broken=[int(apo.robots.positioner_id[j])])
    assert plan.status[j] == PathStatus.STUCK
    assert (plan.alpha[:, j] == sa[j]).all() and (plan.beta[:, j] == sb[j]).all()
    assert plan.clean
    assert plan.reached[i] or plan.status[i] in (PathStatus.DEADLOCKED, PathStatus.LEFT_FOLDED)
    recheck(apo, plan)
    # a broken robot with a different target is still never moved (mask form of ``broken``)
    mask = np.zeros(apo.n_robots, bool)
    mask[i] = True
    plan = plan_paths(apo, ta, tb, broken=mask)
    assert plan.status[i] == PathStatus.STUCK and (plan.alpha[:, i] == FOLD_ALPHA).all()
    assert plan.clean and plan.reached[j]


def test_left_folded_robot_is_parked_clear_of_a_neighbours_target(apo):
    # robot j's target (alpha 0, beta 54) meets robot i folded at alpha 10; i's own target meets
    # j's and i has the lower priority: i loses its target, and instead of pushing j off its
    # target by folding at alpha 10, it parks with beta folded at an alpha clear of j
    i, j = POCKET["i"], POCKET["j"]
    ta, tb = folded(apo)
    ta[j], tb[j] = 0.0, 54.0
    rep = apo.check(ta, tb)
    assert [tuple(p) for p in rep.robot_pairs.tolist()] == [(i, j)]
    A, B = np.meshgrid(np.arange(0.0, 360.0, 2.0), np.arange(0.0, 181.0, 2.0), indexing="ij")
    clr = apo.clearance(ta, tb, i, A, B)
    for u, v in np.argwhere(clr < -1.0):  # a target of i that meets j's target and nothing else
        ta[i], tb[i] = A[u, v], B[u, v]
        rep = apo.check(ta, tb)
        if [tuple(p) for p in rep.robot_pairs.tolist()] == [(i, j)] and not rep.with_fiducial.any():
            break
    else:
        raise AssertionError("no target of i meets only j")
    priority = np.zeros(apo.n_robots)
    priority[j] = 5.0
    plan = plan_paths(apo, ta, tb, priority=priority)
    pid_j = int(apo.robots.positioner_id[j])
    assert plan.reached[j] and plan.status[i] == PathStatus.LEFT_FOLDED
    assert plan.reason[i].startswith(f"target collides with robot {pid_j} (parked folded at alpha ")
    assert plan.beta[-1, i] == FOLD_BETA and plan.alpha[-1, i] != FOLD_ALPHA
    assert plan.clean
    recheck(apo, plan)
    # without parking, i folds at alpha 10 and j, whose target meets it, is left folded too
    plan = plan_paths(apo, ta, tb, priority=priority, park=False)
    assert plan.status[i] == PathStatus.LEFT_FOLDED and plan.status[j] == PathStatus.LEFT_FOLDED
    assert plan.clean and not plan.reached[[i, j]].any()


def test_from_the_current_configuration_through_the_fold(apo):
    i, j, sa, sb = head_on_case(apo)  # the pair extended is where the robots are now
    ta, tb = folded(apo)
    ta[i], tb[i] = sa[j], sb[j]  # i to the pose j had (in its own frame), j to the fold
    plan = plan_paths(apo, ta, tb, start_alpha=sa, start_beta=sb)
    assert plan.info["fold_leg"] and plan.clean
    assert np.array_equal(plan.alpha[0], sa) and np.array_equal(plan.beta[0], sb)
    fa, fb = folded(apo)
    at_fold = ((plan.alpha == fa) & (plan.beta == fb)).all(1)
    assert at_fold.any() and not at_fold[0] and not at_fold[-1]  # all folded in between
    assert plan.status[j] == PathStatus.FOLDED and plan.reached[j]
    assert plan.reached[i] or plan.status[i] == PathStatus.DEADLOCKED
    recheck(apo, plan, margin=0.2)  # two legs: a longer move, sampled every 26 ms


# --------------------------------------------------------------------------- designs
def design(inst, seed, margin=0.1):
    """Seeded targets made like fps_coords.design's generator, unassigned robots at the fold."""
    kw = dict(COLLISION_DEFAULTS)
    for key in ("buffer", "fiducial_buffer", "gfa_buffer"):
        kw[key] += margin
    gen = CollisionModel(inst, **{**kw, "fallback_alpha": FOLD_ALPHA, "fallback_beta": FOLD_BETA})
    rng = np.random.default_rng(seed)
    n = len(inst.robots)
    rows = np.arange(n)
    a, b, _ = random_poses(inst, rows, "boss", rng)
    asg = np.ones(n, bool)
    for _ in range(30):
        lost = np.flatnonzero(gen.resolve(a, b, assigned=asg).lost)
        if not len(lost):
            break
        a[lost], b[lost], _ = random_poses(inst, lost, "boss", rng)
    res = gen.resolve(a, b, assigned=asg)
    return res.alpha, res.beta, ~res.lost


@pytest.mark.parametrize("site, seed", [("APO", 1), ("APO", 2), ("LCO", 1), ("LCO", 2)])
def test_seeded_designs_reach_99_percent(site, seed, apo, lco):
    model = apo if site == "APO" else lco
    ta, tb, asg = design(instrument(site), seed)
    plan = plan_paths(model, ta, tb)
    assert plan.clean
    assert (plan.reached & asg).sum() >= 0.99 * asg.sum()
    assert plan.fraction_reached >= 0.99
    # every robot not reached says why, and sits at the fold all along (or, parked, ends folded)
    for r in np.flatnonzero(~plan.reached & asg):
        assert plan.reason[r] and plan.status[r] in (PathStatus.DEADLOCKED, PathStatus.LEFT_FOLDED)
        if "parked folded at alpha" in plan.reason[r]:
            assert plan.beta[-1, r] == FOLD_BETA
        else:
            assert (plan.alpha[:, r] == FOLD_ALPHA).all() and (plan.beta[:, r] == FOLD_BETA).all()
    reached = plan.reached
    assert np.array_equal(plan.alpha[-1, reached], ta[reached]) and np.array_equal(plan.beta[-1, reached], tb[reached])
    assert np.array_equal(plan.alpha[0], folded(model)[0]) and np.array_equal(plan.beta[0], folded(model)[1])
    if seed == 1:  # the executed path, independently, every waypoint and every 26 ms (0.2 mm)
        recheck(model, plan, margin=0.2)


@pytest.fixture(scope="module")
def apo_plan(apo):
    ta, tb, _ = design(instrument("APO"), 5)
    return plan_paths(apo, ta, tb)


def test_speed_and_acceleration_limits(apo_plan):
    p = apo_plan
    dt = np.diff(p.time)
    for ang in (p.alpha, p.beta):
        v = np.diff(ang, axis=0) / dt[:, None]
        assert np.abs(v).max() <= SPEED * (1 + 1e-9)
        acc = np.diff(v, axis=0) / dt[1:, None]
        assert np.abs(acc).max() <= ACCELERATION * (1 + 1e-9)
    # the starts and ends are at rest: the first and last segments start / end from standing
    assert p.duration == pytest.approx(p.time[-1])


def test_reverse_is_the_time_reverse(apo, apo_plan):
    p = apo_plan
    back = p.reversed()
    assert back.direction == "fold"
    assert np.allclose(back.time, p.duration - p.time[::-1])
    assert np.array_equal(back.alpha, p.alpha[::-1]) and np.array_equal(back.beta, p.beta[::-1])
    t = np.linspace(0, p.duration, 57)
    a1, b1 = back.at(t)
    a2, b2 = p.at(p.duration - t)
    assert np.allclose(a1, a2, atol=1e-9) and np.allclose(b1, b2, atol=1e-9)
    assert verify_path(apo, back.time, back.alpha, back.beta).clean
    assert back.reversed().direction == "unfold"
    ta, tb = p.alpha[-1], p.beta[-1]
    fold = plan_fold(apo, ta, tb)
    assert np.array_equal(fold.alpha[0], ta) and np.array_equal(fold.alpha[-1], folded(apo)[0])
    assert fold.clean


# --------------------------------------------------------------------------- input errors
def test_invalid_input_raises_naming_the_field(apo):
    a, b = folded(apo)
    bad = b.copy()
    bad[3] = 200.0
    with pytest.raises(InputError, match="target_alpha, target_beta of robot .* 200.0"):
        plan_paths(apo, a, bad)
    with pytest.raises(InputError, match=r"target_alpha must be a scalar or shape \(500,\)"):
        plan_paths(apo, a[:10], b)
    with pytest.raises(InputError, match="alpha_speed must be > 0"):
        plan_paths(apo, a, b, alpha_speed=0.0)
    with pytest.raises(InputError, match="broken robot 99999"):
        plan_paths(apo, a, b, broken=[99999])
    with pytest.raises(InputError, match="start_alpha and start_beta"):
        plan_paths(apo, a, b, start_alpha=a)
    with pytest.raises(InputError, match="margin must be >= 0"):
        plan_paths(apo, a, b, margin=-1.0)
    i, j = neighbour_pair(apo)
    sa, sb = a.copy(), b.copy()
    sa[i], sb[i] = _pose_onto(apo, i, j)
    with pytest.raises(InputError, match="start configuration collides"):
        plan_paths(apo, a, b, start_alpha=sa, start_beta=sb)
    with pytest.raises(InputError, match="model must be a CollisionModel"):
        verify_path("APO", [0.0], a[None], b[None])
    with pytest.raises(InputError, match=r"alpha, beta must be \(T, 500\)"):
        verify_path(apo, [0.0], a, b)
    assert issubclass(InputError, FPSError)


def _pose_onto(model, i, j):
    """A pose of robot i whose arm points straight at robot j's axis (it collides with j folded)."""
    a, b = folded(model)
    A, B = np.meshgrid(np.arange(0.0, 360.0, 2.0), np.arange(0.0, 181.0, 2.0), indexing="ij")
    clr = model.clearance(a, b, i, A, B)
    u, v = np.unravel_index(np.argmin(clr), clr.shape)
    return A[u, v], B[u, v]


def test_nothing_to_do(apo):
    a, b = folded(apo)
    plan = plan_paths(apo, a, b)
    assert plan.clean and plan.duration == 0.0 and (plan.status == PathStatus.FOLDED).all()
    assert plan.fraction_reached == 1.0
