"""Contract v2 logic, without ROS: the field node's joins by identity (FieldJoin), the order and
freshness gate (InputGate), one boresight per stamp (StampSequencer), the watchdog, and design
identity through the pointing / field / robot logic classes. Real APO designs and metrology."""

import numpy as np
import pytest

from fps_coords.errors import InputError
from fps_coords.instrument import Instrument
from fps_coords.nodes.design import default_design_file
from fps_coords.nodes.logic import (FieldJoin, FieldLogic, InputGate, PointingLogic, RobotLogic, StampSequencer,
                                    Watchdog, design_columns)
from fps_coords.times import jd_to_unix_ns, utc_jd

INST = Instrument("APO")
FIELD, TARGETS, GUIDE = design_columns(default_design_file())
T0 = jd_to_unix_ns(*utc_jd("2026-12-14T04:00:00"))
S = 10**9
A = int(FIELD["design_id"])
B = A + 1


def targets_of(design, shift=0.0):
    """The example design's targets as design ``design`` (catalog ids offset so designs differ)."""
    t = {k: np.array(v).copy() for k, v in TARGETS.items()}
    t["design_id"][:] = design
    t["catalog_id"] = t["catalog_id"] + (design - A) * 10**6
    t["ra"] = t["ra"] + shift
    return t


def bore(t, design, ra_shift=0.0):
    return PointingLogic("APO").compute(field_id=FIELD["field_id"], ra=FIELD["ra"] + ra_shift, dec=FIELD["dec"],
                                        position_angle=FIELD["position_angle"], time_ns=t, design_id=design)


def published(events):
    return [(t, cols) for kind, *rest in events if kind == "publish" for t, cols in [rest]]


def problems(events):
    return [rest[0] for kind, *rest in events if kind == "problem"]


@pytest.fixture
def join():
    return FieldJoin(FieldLogic(INST), wait_s=1.0)


def test_boresight_of_the_new_design_waits_for_its_targets_never_projects_the_old_ones(join):
    assert published(join.add_targets(targets_of(A))) == []
    (t1, w1), = published(join.add_boresight(bore(T0, A), T0, wall_now=0.0))
    assert t1 == T0 and set(w1["design_id"]) == {A}
    # field change: the new design's boresight arrives before its targets
    ev = join.add_boresight(bore(T0 + S, B, 5.0), T0 + S, wall_now=0.0)
    assert published(ev) == [] and "no_targets" in problems(ev)
    (t2, w2), = published(join.add_targets(targets_of(B, 5.0)))
    assert t2 == T0 + S and set(w2["design_id"]) == {B}
    assert set(w2["catalog_id"]) == set(targets_of(B)["catalog_id"])  # B's targets, at B's boresight
    ref = FieldLogic(INST).compute(targets_of(B, 5.0), bore(T0 + S, B, 5.0), T0 + S)
    assert np.array_equal(w2["x_wok"], ref["x_wok"], equal_nan=True)


def test_new_targets_are_never_projected_at_the_last_boresight(join):
    join.add_targets(targets_of(A))
    join.add_boresight(bore(T0, A), T0, wall_now=0.0)
    # the next design's targets arrive while the last boresight is still the old design's
    assert published(join.add_targets(targets_of(B, 5.0))) == []
    # and the old design's boresight keeps projecting the old design
    (_, w), = published(join.add_boresight(bore(T0 + S, A), T0 + S, wall_now=0.0))
    assert set(w["design_id"]) == {A}


def test_mixed_design_targets_and_no_design_boresights_are_refused(join):
    mixed = targets_of(A)
    mixed["design_id"][:3] = B
    with pytest.raises(InputError, match="mix designs"):
        join.add_targets(mixed)
    join.add_targets(targets_of(A))
    ev = join.add_boresight(bore(T0, -1), T0, wall_now=0.0)
    assert published(ev) == [] and "no_design" in problems(ev)
    with pytest.raises(InputError, match="cannot be projected at a boresight of design"):
        FieldLogic(INST).compute(targets_of(B), bore(T0, A), T0)


def test_one_output_per_boresight_stamp_and_reset_on_a_clock_jump(join):
    join.add_targets(targets_of(A))
    assert len(published(join.add_boresight(bore(T0, A), T0, wall_now=0.0))) == 1
    ev = join.add_boresight(bore(T0, A), T0, wall_now=0.0)  # the same stamp again (a re-delivery)
    assert published(ev) == [] and "stale_boresight" in problems(ev)
    ev = join.add_boresight(bore(T0 - S, A), T0 - S, wall_now=0.0)
    assert published(ev) == [] and "stale_boresight" in problems(ev)
    join.reset()  # the clock jumped backwards (replay loop)
    assert len(published(join.add_boresight(bore(T0 - S, A), T0 - S, wall_now=0.0))) == 1


def _pass(join, scale, early=False):
    """One replay pass of a lockstep log: boresight k, then the guider's scale stamped k; the
    clock's jump back (``join.reset()``) is seen after the pass's first scale when ``early``
    (DDS delivers the clock and the scales on different topics)."""
    out = []
    for k, t in enumerate(sorted(scale)):
        if k == 0 and not early:
            join.reset()
        out += published(join.add_boresight(bore(t, A), t, wall_now=0.0))
        out += published(join.add_scale(t, scale[t]))
        if k == 0 and early:
            join.reset()
    return out


@pytest.mark.parametrize("early", [False, True])
def test_replay_pass_after_a_clock_jump_uses_the_same_scales(early):
    """``fps-replay --clock --loop``: the second pass is projected with exactly the scales of the
    first, also when its first scale arrives before the jump is seen (the reset keeps the scales)."""
    join = FieldJoin(FieldLogic(INST), wait_s=1.0)
    join.add_targets(targets_of(A))
    join.add_scale(T0 - S, INST.site.scale, exposure_ns=0)  # the guider's start-up row
    scale = {T0 + k * S: 1.0 + 1e-5 * (k + 1) for k in range(4)}
    first, second = dict(_pass(join, scale)), dict(_pass(join, scale, early=early))
    assert sorted(first) == sorted(scale)
    # a boresight delivered before the jump is seen is refused as stale, as it must be; every other
    # stamp of the pass is answered
    assert sorted(second) == sorted(scale)[1:] if early else sorted(scale)
    for t, y in second.items():
        x = first[t]
        assert np.array_equal(x["scale_stamp_ns"], y["scale_stamp_ns"]) and np.array_equal(x["scale"], y["scale"])
        assert np.array_equal(x["x_wok"], y["x_wok"], equal_nan=True)
    last = sorted(scale)[-1]
    assert int(second[last]["scale_stamp_ns"][0]) == sorted(scale)[-2]  # the scale stamped just before
    assert float(second[last]["scale"][0]) == scale[sorted(scale)[-2]]


def test_a_scale_sent_again_replaces_and_the_bound_drops_the_first_arrived():
    join = FieldJoin(FieldLogic(INST), keep_scales=3)
    join.add_scale(T0, 1.1)
    join.add_scale(T0, 1.2)  # the same stamp again: replaced, not kept twice
    assert join.scales == [(T0, 1.2)] and join.scale_for(T0 + 1) == (T0, 1.2)
    for k in (1, 2, 3):
        join.add_scale(T0 + k * S, 1.0 + k)
    assert [t for t, _ in join.scales] == [T0 + S, T0 + 2 * S, T0 + 3 * S]  # T0 arrived first: dropped
    join.reset()
    join.add_scale(T0 - S, 0.5)  # after a jump back the newest arrival is the oldest stamp: kept
    assert [t for t, _ in join.scales] == [T0 - S, T0 + 2 * S, T0 + 3 * S]
    assert join.scale_for(T0) == (T0 - S, 0.5)


@pytest.mark.parametrize("order", ["targets, scale", "scale, targets"])
def test_a_boresight_waiting_for_its_targets_then_waits_for_the_scale_in_force(order):
    """A boresight that came before its design's targets is projected, once they come, with the
    scale of the boresight before it -- the same output whichever of the two arrives first."""
    join = FieldJoin(FieldLogic(INST), wait_s=1.0)
    join.add_scale(T0 - 2 * S, INST.site.scale, exposure_ns=0)  # the guider is up
    join.add_targets(targets_of(A))
    assert len(published(join.add_boresight(bore(T0, A), T0, wall_now=0.0))) == 1
    ev = join.add_boresight(bore(T0 + S, B), T0 + S, wall_now=0.0)  # field change: B's targets not here yet
    assert published(ev) == [] and "no_targets" in problems(ev)
    out = []
    for what in order.split(", "):
        if what == "targets":
            out += published(join.add_targets(targets_of(B), wall_now=0.0))
            if order.startswith("targets"):
                assert out == []  # the guider's answer to boresight T0 has not come: keep waiting
        else:
            out += published(join.add_scale(T0, 1.00004))  # the guider's answer to boresight T0
    (t, w), = out
    assert t == T0 + S and set(w["design_id"]) == {B}
    assert int(w["scale_stamp_ns"][0]) == T0 and float(w["scale"][0]) == 1.00004


@pytest.mark.parametrize("scale_first", [True, False])
def test_after_a_too_old_boresight_the_next_waits_for_its_scale(scale_first):
    """A boresight refused as too old (a loaded node behind a fast sim clock) is still the one the
    guider answers: the next boresight waits for that answer, so its scale does not depend on
    whether the answer arrived before it."""
    join = FieldJoin(FieldLogic(INST), wait_s=1.0, max_age_s=5.0)
    join.add_scale(T0 - 2 * S, INST.site.scale, exposure_ns=0)  # the guider is up
    join.add_targets(targets_of(A))
    assert len(published(join.add_boresight(bore(T0, A), T0, now_ns=T0, wall_now=0.0))) == 1
    join.add_scale(T0, 1.00001)
    ev = join.add_boresight(bore(T0 + S, A), T0 + S, now_ns=T0 + 7 * S, wall_now=0.0)  # 6 s old: refused
    assert published(ev) == [] and "old_boresight" in problems(ev)
    out = []
    if scale_first:
        out += published(join.add_scale(T0 + S, 1.00003))
    out += published(join.add_boresight(bore(T0 + 2 * S, A), T0 + 2 * S, now_ns=T0 + 7 * S, wall_now=0.0))
    if not scale_first:
        assert out == []  # waits for the answer to T0 + S
        out += published(join.add_scale(T0 + S, 1.00003))
    (t, w), = out
    assert t == T0 + 2 * S and int(w["scale_stamp_ns"][0]) == T0 + S and float(w["scale"][0]) == 1.00003


def test_too_old_boresight_not_acted_on_by_the_node_clock():
    join = FieldJoin(FieldLogic(INST), max_age_s=5.0)
    join.add_targets(targets_of(A))
    ev = join.add_boresight(bore(T0, A), T0, now_ns=T0 + 6 * S, wall_now=0.0)
    assert published(ev) == [] and "old_boresight" in problems(ev)
    assert len(published(join.add_boresight(bore(T0 + S, A), T0 + S, now_ns=T0 + 6 * S, wall_now=0.0))) == 1
    # a clock that has not started (sim time before the first /clock) ages nothing
    assert len(published(join.add_boresight(bore(T0 + 2 * S, A), T0 + 2 * S, now_ns=0, wall_now=0.0))) == 1


def _run(order):
    """Three lockstep updates with the guider answering each; ``order`` says whether the guider's
    scale of update k arrives before ('s') or after ('b') boresight k + 1. Returns the outputs."""
    join = FieldJoin(FieldLogic(INST), wait_s=1.0)
    join.add_targets(targets_of(A))
    scale = {T0: 1.00001, T0 + S: 1.00002, T0 + 2 * S: 1.00003}
    out = []
    out += published(join.add_boresight(bore(T0, A), T0, wall_now=0.0))
    out += published(join.add_scale(T0, scale[T0]))
    for k, when in enumerate(order, start=1):
        t = T0 + k * S
        if when == "s":
            out += published(join.add_scale(t - S, scale[t - S])) if k > 1 else []
            out += published(join.add_boresight(bore(t, A), t, wall_now=0.0))
        else:
            out += published(join.add_boresight(bore(t, A), t, wall_now=0.0))
            out += published(join.add_scale(t - S, scale[t - S])) if k > 1 else []
    return out


def test_scale_in_force_depends_on_stamps_not_on_arrival_order():
    a, b = _run("ss"), _run("sb")
    assert [t for t, _ in a] == [t for t, _ in b] == [T0, T0 + S, T0 + 2 * S]
    for (_, x), (_, y) in zip(a, b):
        assert np.array_equal(x["x_wok"], y["x_wok"], equal_nan=True)
        assert np.array_equal(x["scale_stamp_ns"], y["scale_stamp_ns"])
    # lineage: each update names the scale stamped just before it, and its value
    assert [int(w["scale_stamp_ns"][0]) for _, w in a] == [0, T0, T0 + S]
    assert float(a[0][1]["scale"][0]) == INST.site.scale and float(a[2][1]["scale"][0]) == 1.00002


def test_scale_wait_gives_up_after_wait_s_and_says_so():
    join = FieldJoin(FieldLogic(INST), wait_s=1.0)
    join.add_targets(targets_of(A))
    join.add_boresight(bore(T0, A), T0, wall_now=0.0)
    join.add_scale(T0, 1.00001)
    join.add_boresight(bore(T0 + S, A), T0 + S, wall_now=0.0)
    ev = join.add_boresight(bore(T0 + 2 * S, A), T0 + 2 * S, wall_now=10.0)  # the guider answered T0 only
    assert published(ev) == []  # waits for the scale of T0 + S
    assert join.poll(wall_now=10.5) == []
    ev = join.poll(wall_now=11.1)
    (_, w), = published(ev)
    assert "scale_late" in problems(ev) and int(w["scale_stamp_ns"][0]) == T0


def test_an_empty_design_is_projected_as_an_empty_table(join):
    join.add_targets(targets_of(A))
    join.add_targets({k: np.asarray(v)[:0] for k, v in targets_of(B).items()})
    (_, w), = published(join.add_boresight(bore(T0, B), T0, wall_now=0.0))
    assert len(w["x_wok"]) == 0
    # the old design is still the old design
    (_, w), = published(join.add_boresight(bore(T0 + S, A), T0 + S, wall_now=0.0))
    assert len(w["x_wok"]) == len(TARGETS["ra"])


def test_input_gate_order_and_age():
    g = InputGate("wok_targets", max_age_s=2.0)
    assert g.refuse(T0, T0) is None
    g.accept(T0)
    assert g.refuse(T0, T0)[0] == "stale_wok_targets"  # strict: one output per stamp
    assert g.refuse(T0 + 1, T0 + 3 * S)[0] == "old_wok_targets"
    assert "2.99" in g.refuse(T0 + S // 100, T0 + 3 * S)[1]
    assert g.refuse(T0 + 1, T0 + S) is None
    loose = InputGate("centroids", strict=False)
    loose.accept(T0)
    assert loose.refuse(T0, 0) is None and loose.refuse(T0 - 1, 0)[0] == "stale_centroids"
    g.reset()
    assert g.refuse(T0 - 10 * S, T0 - 9 * S) is None


def test_stamp_sequencer_one_stamp_per_boresight():
    s = StampSequencer()
    assert s.next(T0) == T0
    assert s.next(T0) == T0 + 1  # a field change at the same clock reading
    assert s.next(T0) == T0 + 2
    assert s.next(T0 + S) == T0 + S
    assert s.next(T0 - 60 * S) == T0 - 60 * S  # the clock jumped backwards: a new sequence


def test_watchdog_says_once_an_input_has_stopped():
    w = Watchdog("boresight", 10.0)
    assert w.check(T0) is None  # starts watching
    assert w.check(T0 + 9 * S) is None
    assert "no boresight for 11.0 s" in w.check(T0 + 11 * S)
    w.feed(T0 + 11 * S)
    assert w.check(T0 + 12 * S) is None
    assert Watchdog("x", 0.0).check(T0 + 100 * S) is None


def test_design_identity_flows_through_pointing_field_and_robot():
    b = bore(T0, A)
    assert b["design_id"] == A
    wok = FieldLogic(INST).compute(targets_of(A), b, T0, 1.0001, scale_stamp_ns=T0 - S)
    assert set(wok["design_id"]) == {A} and set(wok["scale"]) == {1.0001} and set(wok["scale_stamp_ns"]) == {T0 - S}
    status, _ = RobotLogic(INST).compute(wok)
    assert set(status["design_id"]) == {A} and len(status["positioner_id"]) == 500
    assert set(GUIDE["design_id"]) == {A}


def test_the_second_boresight_waits_for_the_answer_to_the_first():
    """The night's first window tick follows the warm-up update: the guider (up, its start-up row
    stamped 0) has not answered the warm-up yet -- the tick waits for that answer instead of using
    the start-up scale (the audit caught this on a real night)."""
    for order in ("scale first", "boresight first"):
        join = FieldJoin(FieldLogic(INST), wait_s=1.0)
        join.add_targets(targets_of(A))
        join.add_scale(0, INST.site.scale, exposure_ns=0)  # the guider's start-up row
        out = published(join.add_boresight(bore(T0, A), T0, wall_now=0.0))
        if order == "scale first":
            out += published(join.add_scale(T0, 1.00002))
            out += published(join.add_boresight(bore(T0 + 1800 * S, A), T0 + 1800 * S, wall_now=0.0))
        else:
            out += published(join.add_boresight(bore(T0 + 1800 * S, A), T0 + 1800 * S, wall_now=0.0))
            out += published(join.add_scale(T0, 1.00002))
        assert [int(w["scale_stamp_ns"][0]) for _, w in out] == [0, T0], order


def test_a_late_scale_is_waited_for_while_the_guider_answers():
    """Under load the field node can receive boresight t before the guider's scales of t - 1 *and*
    t - 2 (a CI night run did): it still waits for the scale of t - 1 and uses it."""
    join = FieldJoin(FieldLogic(INST), wait_s=1.0)
    join.add_targets(targets_of(A))
    join.add_scale(0, INST.site.scale, exposure_ns=0)
    out = published(join.add_boresight(bore(T0, A), T0, wall_now=0.0))
    out += published(join.add_scale(T0, 1.00001))
    out += published(join.add_boresight(bore(T0 + S, A), T0 + S, wall_now=0.0))
    out += published(join.add_boresight(bore(T0 + 2 * S, A), T0 + 2 * S, wall_now=0.0))  # before scale(T0 + S)
    assert len(out) == 2
    out += published(join.add_scale(T0 + S, 1.00002))
    assert [int(w["scale_stamp_ns"][0]) for _, w in out] == [0, T0, T0 + S]


def test_a_silent_guider_costs_one_wait_not_one_per_update():
    join = FieldJoin(FieldLogic(INST), wait_s=1.0)
    join.add_targets(targets_of(A))
    join.add_scale(0, INST.site.scale, exposure_ns=0)  # the guider is up ... but never answers
    assert len(published(join.add_boresight(bore(T0, A), T0, wall_now=0.0))) == 1
    assert published(join.add_boresight(bore(T0 + S, A), T0 + S, wall_now=0.0)) == []  # waits once
    ev = join.poll(wall_now=1.5)
    assert len(published(ev)) == 1 and "scale_late" in problems(ev)
    for k in range(2, 6):  # no more waits
        assert len(published(join.add_boresight(bore(T0 + k * S, A), T0 + k * S, wall_now=2.0))) == 1
    # an answer makes it wait again
    join.add_scale(T0 + 5 * S, 1.00003)
    assert len(published(join.add_boresight(bore(T0 + 6 * S, A), T0 + 6 * S, wall_now=3.0))) == 1  # T0+5S answered
    assert published(join.add_boresight(bore(T0 + 7 * S, A), T0 + 7 * S, wall_now=3.0)) == []  # waits for T0+6S
