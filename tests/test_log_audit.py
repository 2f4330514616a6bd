"""fps-log audit on a real lockstep night (the shipped short plan): clean, every field change
audited, and the offline compare reproduces every command to 0 deg; then the same log tampered
in each way the audit exists to catch -- mixed designs, two commands for one update, a command
without its boresight, a scale other than the one in force, a boresight left unanswered -- each
found and named (stamp, topic, design), exit status 1."""

import os
import subprocess
import sys

import pytest

rclpy = pytest.importorskip("rclpy")

from nodes_helpers import ROOT, assert_night_exited_cleanly, rewrite  # noqa: E402

from fps_coords.log.audit import audit  # noqa: E402
from fps_coords.log.compare import compare_offline  # noqa: E402
from fps_coords.log.reader import LogReader  # noqa: E402
from fps_msgs_py.stamps import stamp_to_ns  # noqa: E402
from fps_msgs_py.topics import BORESIGHT, GUIDER_SCALE, ROBOT_COMMANDS, ROBOT_STATUS, WOK_TARGETS  # noqa: E402
from launch_scripts.launch_suite import child_environment  # noqa: E402
from launch_scripts.night import run_night  # noqa: E402

SHORT = os.path.join(ROOT, "config", "plans", "short_apo.yaml")


@pytest.fixture(scope="module")
def night(tmp_path_factory):
    d = tmp_path_factory.mktemp("audit")
    res = run_night(SHORT, output=str(d / "night.mcap"), log=lambda line: None)
    assert_night_exited_cleanly(res)
    return res["output"]


def first_change(path):
    """(stamp of the first boresight of the second design, the first design, the second design)."""
    with LogReader(path) as r:
        designs = [(stamp_to_ns(m.message.header.stamp), int(BORESIGHT.from_msg(m.message)[0]["design_id"]))
                   for m in r.messages([BORESIGHT.name])]
    designs = [x for x in designs if x[1] >= 0]
    k = next(i for i, (_, d) in enumerate(designs) if d != designs[0][1])
    return designs[k][0], designs[0][1], designs[k][1]


def test_real_lockstep_night_is_clean_and_compares_to_zero(night):
    res = audit(night)
    assert res.ok, res.lines()
    assert res.lockstep and res.field_changes == 1 and len(res.designs) == 2
    assert res.boresights == res.updates == res.commands == 248  # one command per update (2 x 120 + warm-up + slew + 6 at the moves' ends: 2 unfolds, 2 FVC corrections, 2 folds)
    cmp = compare_offline(night)
    assert cmp.ok and cmp.max_deg == 0.0 and cmp.wok_um == 0.0 and cmp.n_commands == 248, cmp.lines()


def _violations(path, **kw):
    res = audit(path, **kw)
    assert not res.ok
    return res, [v.what for v in res.violations]


def test_wok_table_of_the_other_design_at_a_field_change(night, tmp_path):
    t, old, new = first_change(night)

    def edit(topic, msg, lt):
        if topic == WOK_TARGETS.name and stamp_to_ns(msg.header.stamp) == t:
            rows = WOK_TARGETS.from_msg(msg).copy()
            rows["design_id"] = old  # the new boresight's update labelled (and projected) as the old design
            msg = WOK_TARGETS.to_msg(rows, msg.header.stamp)
        return [(msg, lt)]

    res, what = _violations(rewrite(night, str(tmp_path / "mixed.mcap"), edit))
    v = next(v for v in res.violations if v.topic == WOK_TARGETS.name)
    assert v.stamp_ns == t and v.design_id == old and f"at a boresight of design {new}" in v.what
    assert any(f"robot status of design {new} for a wok table of design {old}" in w for w in what)
    assert any("targets that are not design" in w for w in what)


def test_two_commands_for_one_update(night, tmp_path):
    with LogReader(night) as r:
        t = stamp_to_ns(list(r.messages([ROBOT_COMMANDS.name]))[100].message.header.stamp)

    def edit(topic, msg, lt):
        if topic == ROBOT_COMMANDS.name and stamp_to_ns(msg.header.stamp) == t:
            return [(msg, lt), (msg, lt + 1)]
        return [(msg, lt)]

    res, what = _violations(rewrite(night, str(tmp_path / "dup.mcap"), edit))
    assert [(v.stamp_ns, v.topic) for v in res.violations] == [(t, ROBOT_COMMANDS.name)]
    assert what == ["2 messages for one update"]


def test_command_without_its_boresight(night, tmp_path):
    with LogReader(night) as r:
        t = stamp_to_ns(list(r.messages([BORESIGHT.name]))[50].message.header.stamp)
    drop = lambda topic, msg, lt: [] if topic == BORESIGHT.name and stamp_to_ns(msg.header.stamp) == t else [(msg, lt)]  # noqa: E731
    res, what = _violations(rewrite(night, str(tmp_path / "nobore.mcap"), drop))
    assert [(v.stamp_ns, v.topic, v.what) for v in res.violations] == [(t, WOK_TARGETS.name,
                                                                        "wok table without its boresight")]


def test_a_command_without_its_status(night, tmp_path):
    """Judged anywhere in a lockstep log and in the middle of a free-running one; the last update of a
    free-running recording (stopped between the robot's command and its status) is a note."""
    with LogReader(night) as r:
        stamps = [stamp_to_ns(m.message.header.stamp) for m in r.messages([ROBOT_STATUS.name])]
    for t, name in ((stamps[50], "mid"), (stamps[-1], "last")):
        drop = lambda topic, msg, lt, t=t: ([] if topic == ROBOT_STATUS.name and stamp_to_ns(msg.header.stamp) == t  # noqa: E731
                                            else [(msg, lt)])
        path = rewrite(night, str(tmp_path / f"nostatus_{name}.mcap"), drop)
        for lockstep in (True, False):
            res = audit(path, lockstep=lockstep)
            if name == "last" and not lockstep:
                assert res.ok and any("ended mid-update" in n for n in res.notes), res.lines()
            else:
                got = [(v.stamp_ns, v.what) for v in res.violations]
                want = [(t, "command without its robot status")] + (
                    [(t, "boresight left unanswered (no robot status)")] if lockstep else [])
                assert sorted(got) == sorted(want), (name, lockstep, res.lines())


def test_a_scale_other_than_the_one_in_force(night, tmp_path):
    with LogReader(night) as r:
        scales = [(stamp_to_ns(m.message.header.stamp), float(GUIDER_SCALE.from_msg(m.message)[0]["applied_scale"]))
                  for m in r.messages([GUIDER_SCALE.name])]
        t = stamp_to_ns(list(r.messages([WOK_TARGETS.name]))[120].message.header.stamp)
    older = [s for s in scales if 0 < s[0] < t][-3]  # a real scale of the night, two exposures too old

    def edit(topic, msg, lt):
        if topic == WOK_TARGETS.name and stamp_to_ns(msg.header.stamp) == t:
            rows = WOK_TARGETS.from_msg(msg).copy()
            rows["scale_stamp_ns"], rows["scale"] = older
            msg = WOK_TARGETS.to_msg(rows, msg.header.stamp)
        return [(msg, lt)]

    bad = rewrite(night, str(tmp_path / "scale.mcap"), edit)
    res, what = _violations(bad)
    assert [v.stamp_ns for v in res.violations] == [t] and "not the one in force" in what[0]
    assert audit(bad, lockstep=False).ok  # free-running, an older (real) scale is legitimate
    # and a value that the named scale never had is a violation in either mode
    def edit2(topic, msg, lt):
        if topic == WOK_TARGETS.name and stamp_to_ns(msg.header.stamp) == t:
            rows = WOK_TARGETS.from_msg(msg).copy()
            rows["scale"] = rows["scale"] * (1 + 1e-6)
            msg = WOK_TARGETS.to_msg(rows, msg.header.stamp)
        return [(msg, lt)]
    _, what = _violations(rewrite(night, str(tmp_path / "value.mcap"), edit2), lockstep=False)
    assert "used scale" in what[0]


def test_a_boresight_left_unanswered_and_the_cli(night, tmp_path):
    with LogReader(night) as r:
        t = stamp_to_ns(list(r.messages([BORESIGHT.name]))[77].message.header.stamp)
    gone = (WOK_TARGETS.name, ROBOT_STATUS.name, ROBOT_COMMANDS.name)
    drop = lambda topic, msg, lt: [] if topic in gone and stamp_to_ns(msg.header.stamp) == t else [(msg, lt)]  # noqa: E731
    bad = rewrite(night, str(tmp_path / "unanswered.mcap"), drop)
    res, what = _violations(bad)
    assert [(v.stamp_ns, v.topic) for v in res.violations] == [(t, BORESIGHT.name)]
    assert "left unanswered" in what[0]
    out = subprocess.run([sys.executable, "-m", "fps_coords.log.cli", "audit", bad], env=child_environment(),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 1, out.stdout + out.stderr
    assert str(t) in out.stdout and BORESIGHT.name in out.stdout and "design" in out.stdout
    assert out.stdout.splitlines()[-1].startswith("FAIL")
    ok = subprocess.run([sys.executable, "-m", "fps_coords.log.cli", "audit", night], env=child_environment(),
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and ok.stdout.splitlines()[-1].startswith("OK"), ok.stdout + ok.stderr


def test_moves_and_fvc_lineage_tampered(night, tmp_path):
    """Issue 14: a correction move to angles other than the FVC's, an FVC measurement that expects
    another configuration, and an FVC image without its fit: each found and named."""
    from fps_msgs_py.flags import MoveKind
    from fps_msgs_py.topics import FVC_FIT, FVC_MEASURED, ROBOT_MOVES

    with LogReader(night) as r:
        moves = [(stamp_to_ns(m.message.header.stamp), ROBOT_MOVES.from_msg(m.message))
                 for m in r.messages([ROBOT_MOVES.name])]
        images = [stamp_to_ns(m.message.header.stamp) for m in r.messages([FVC_MEASURED.name])]
    corr = next(t for t, rows in moves if rows["unfold"][0] == MoveKind.CORRECTION)
    design = int(next(rows for t, rows in moves if t == corr)["design_id"][0])

    def edit(topic, msg, lt):
        if not hasattr(msg, "header"):  # /clock
            return [(msg, lt)]
        t = stamp_to_ns(msg.header.stamp)
        if topic == ROBOT_MOVES.name and t == corr:
            rows = ROBOT_MOVES.from_msg(msg).copy()
            rows["target_alpha"][7] += 0.01  # one robot not where the FVC said
            msg = ROBOT_MOVES.to_msg(rows, msg.header.stamp)
        elif topic == FVC_MEASURED.name and t == images[-1]:
            rows = FVC_MEASURED.from_msg(msg).copy()
            rows["expected_beta"][3] -= 0.5  # expects a pose the unfold did not go to
            msg = FVC_MEASURED.to_msg(rows, msg.header.stamp)
        elif topic == FVC_FIT.name and t == images[0]:
            return []
        return [(msg, lt)]

    res, what = _violations(rewrite(night, str(tmp_path / "fvc.mcap"), edit))
    got = sorted((v.stamp_ns, v.topic, v.what) for v in res.violations)
    assert (corr, ROBOT_MOVES.name, f"correction move not to the angles of the FVC measurement stamped {images[0]}") in got
    assert any(t == images[-1] and "expects other angles than the unfold" in w for t, _, w in got), got
    assert (images[0], FVC_MEASURED.name, "FVC measurement without its fit of the same stamp") in got
    assert len(got) == 3 and all(v.design_id >= 0 for v in res.violations), got
    assert any(v.design_id == design for v in res.violations)
