"""The FVC loop as the nodes run it, without ROS: the robot node's MoveLogic unfolds, the
simulated FPS executes with its 50 um blind error, the simulated FVC images, FVCLoop fits and
corrects, MoveLogic plans the correction, the FPS executes it, the FVC images again -- measured
against the simulation's truth."""

import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "bench"))

from bench_paths import design_targets  # noqa: E402

from fps_coords.collision import COLLISION_DEFAULTS, CollisionModel  # noqa: E402
from fps_coords.errors import InputError  # noqa: E402
from fps_coords.fvc import CorrectionFlag  # noqa: E402
from fps_coords.instrument import Instrument  # noqa: E402
from fps_coords.nodes.fvcloop import FVC_CORRECT, FVC_DONE, FVC_FAILED, FVC_GAVE_UP  # noqa: E402
from fps_coords.paths import PathStatus, plan_correction  # noqa: E402
from fps_coords.sim.fvcrun import ConfigurationRun  # noqa: E402



class Night(ConfigurationRun):
    """One seeded design of ``site`` through the loop's pieces."""

    def __init__(self, site, seed, turbulence_um=0.0, dark=None):
        inst = Instrument(site)
        model = CollisionModel(inst, **COLLISION_DEFAULTS)
        a, b, asg = design_targets(inst, np.random.default_rng(seed))
        super().__init__(inst, model, a, b, asg, seed=seed, turbulence_um=turbulence_um, dark=dark)

    def image(self, k):
        assert k == self.images
        return super().image()


def rms(v):
    return float(np.sqrt(np.mean(v * v)))


@pytest.mark.parametrize("site,turbulence_um", [("APO", 0.0), ("LCO", 0.0), ("APO", 5.0)])
def test_one_correction_brings_the_blind_move_within_the_goal(site, turbulence_um):
    night = Night(site, 11, turbulence_um)
    sel = night.assigned
    blind = night.true_offsets_um()[sel]
    assert 40 < rms(blind) < 60  # the simulated FPS's 50 um RMS blind move
    measured, fit = night.image(0)
    assert fit["action"] == FVC_CORRECT and fit["iteration"] == 0 and fit["design_id"] == 5
    # the measurement agrees with the truth to the centroid noise
    seen = np.isfinite(measured["offset_um"]) & sel
    assert abs(fit["rms_um"] - rms(night.true_offsets_um()[seen])) < 1.5
    # fiducials: 3 um centroid noise + ~1 um of distortion outside the 13 terms (+ the turbulence)
    assert fit["fiducial_rms_um"] < 4.0 + turbulence_um and fit["n_fiducials"] >= 50
    plan = night.correct(measured)
    assert plan.duration == pytest.approx(1.0)  # corrections of tenths of a degree: the 1 s minimum
    after = night.true_offsets_um()[seen]
    assert rms(after) <= 5.0 and np.percentile(after, 90) <= 8.0, (rms(after), np.percentile(after, 90))
    measured2, fit2 = night.image(1)
    assert fit2["iteration"] == 1 and fit2["action"] == FVC_DONE and fit2["p90_um"] <= 30
    assert not measured2["correct"].any()
    # the loop has finished: a later image of the same move is not measured
    assert night.loop.expects(night.loop.config["move_stamp_ns"]) is not None


def test_a_dark_fibre_is_flagged_and_not_corrected():
    inst = Instrument("APO")
    dark = np.zeros(len(inst.robots.positioner_id), bool)
    night0 = Night("APO", 12)
    dark[np.flatnonzero(night0.assigned)[:3]] = True
    night = Night("APO", 12, dark=dark)
    measured, fit = night.image(0)
    flags = measured["flags"]
    assert np.all(flags[dark] & CorrectionFlag.DARK) and not measured["correct"][dark].any()
    assert np.all(np.isnan(measured["measured_x"][dark]))
    assert np.array_equal(measured["new_alpha"][dark], measured["commanded_alpha"][dark])
    assert fit["n_dark"] >= 3


def test_a_robot_beyond_the_clip_is_clipped_and_a_small_offset_is_in_the_dead_band():
    night = Night("APO", 13)
    loop = night.loop
    loop.clip_deg = 0.05  # deg: the blind move's 50 um is ~0.1 deg of arm
    measured, fit = night.image(0)
    clipped = (measured["flags"] & CorrectionFlag.CLIPPED) != 0
    assert clipped.sum() > 10
    d = np.maximum(np.abs(measured["new_alpha"] - measured["commanded_alpha"]),
                   np.abs(measured["new_beta"] - measured["commanded_beta"]))
    assert np.all(d[clipped] <= 0.05 + 1e-9) and np.all(d[measured["correct"] == 1] <= 0.05 + 1e-9)
    small = (measured["offset_um"] < 5.0) & (measured["assigned"] == 1)
    assert small.any() and not measured["correct"][small].any()
    assert np.all(measured["flags"][small] & CorrectionFlag.DEAD_BAND)


def test_max_images_and_a_failed_fit():
    night = Night("APO", 14)
    night.loop.max_images = 1
    _, fit = night.image(0)
    assert fit["action"] == FVC_GAVE_UP
    night2 = Night("APO", 15)
    measured, fit = night2.loop.image(np.random.default_rng(0).uniform(0, 6000, (40, 2)))  # not this wok
    assert measured is None and fit["action"] == FVC_FAILED and fit["why"]
    # a later image that fits neither through the previous fit nor through the design: FAILED too
    # (it raised FVCFitError, and the FVC node published no fit for the driver to wait on)
    night3 = Night("APO", 17)
    measured, fit = night3.image(0)
    assert fit["action"] == FVC_CORRECT and night3.loop.last_transform is not None
    night3.correct(measured)
    measured, fit = night3.loop.image(np.random.default_rng(1).uniform(0, 6000, (40, 2)))
    assert measured is None and fit["action"] == FVC_FAILED and fit["iteration"] == 1 and "fiducials" in fit["why"]
    assert night3.loop.expects(night3.loop.config["move_stamp_ns"]) is not None  # the loop has finished


def test_a_correction_for_another_configuration_is_refused():
    night = Night("APO", 16)
    measured, _ = night.image(0)
    with pytest.raises(InputError, match="another configuration"):
        night.moves.correct(measured["commanded_alpha"] + 0.5, measured["commanded_beta"], measured["new_alpha"],
                            measured["new_beta"])


def test_plan_correction_holds_a_robot_whose_straight_move_would_collide():
    inst = Instrument("APO")
    model = CollisionModel(inst, **COLLISION_DEFAULTS)
    n = len(inst.robots.positioner_id)
    sa, sb = np.full(n, 10.0), np.full(n, 170.0)
    # robot 0 swings its beta arm out, straight through a neighbour's folded arm
    ta, tb = sa.copy(), sb.copy()
    ok = plan_correction(model, sa, sb, ta, tb)
    assert ok.clean and ok.duration == pytest.approx(1.0)
    for r in range(n):
        tb2 = tb.copy()
        tb2[r] = 0.0
        p = plan_correction(model, sa, sb, ta, tb2)
        if (p.status == PathStatus.HELD).any():
            break
    else:
        pytest.fail("no robot's straight unfold collided")
    assert p.clean and p.status[r] == PathStatus.HELD and p.beta[-1, r] == 170.0
    assert "correction would collide with" in p.reason[r]


@pytest.mark.parametrize("site,seed", [("APO", 26), ("LCO", 21)])
def test_the_fold_after_a_correction_retraces_the_moves_and_the_fps_takes_it(site, seed):
    """After the unfold and an FVC correction the fold is the correction reversed, then the unfold
    reversed: it starts exactly where the robots were sent, is collision-free, ends at the fold,
    and the simulated FPS executes it (a fold planned afresh left robots the reverse search could
    not reach at the fold, so it started 118 deg from one: the LCO night's positioners refused it)."""
    from fps_coords.paths import FOLD_ALPHA, FOLD_BETA

    night = Night(site, seed)
    measured, _ = night.image(0)
    corr = night.correct(measured)
    start_a, start_b = night.moves.alpha.copy(), night.moves.beta.copy()
    if seed == 26:  # here a fold searched afresh (as after a restart: the moves unknown) misses 3 robots
        legs, night.moves.legs = night.moves.legs, None
        fresh = night.moves.fold()
        assert not fresh.clean and fresh.info["start_mismatch"] == [787, 868, 1013]
        assert np.array_equal(night.moves.alpha, start_a)  # a refused plan changes nothing
        night.moves.legs = legs
    fold = night.moves.fold()
    assert fold.clean and fold.direction == "fold"
    assert np.array_equal(fold.alpha[0], start_a) and np.array_equal(fold.beta[0], start_b)
    assert np.allclose(fold.alpha[-1], FOLD_ALPHA, atol=1e-9) and np.allclose(fold.beta[-1], FOLD_BETA, atol=1e-9)
    assert fold.duration == pytest.approx(night.unfold.duration + corr.duration)
    assert (fold.status == PathStatus.REACHED).all()
    night.execute(fold)  # the FPS refuses a trajectory that does not start where the robots are
    assert night.moves.folded() and night.moves.fold() is None
