"""fps-log compare: a recorded suite run (sim time) replayed into fresh field + robot nodes
reproduces the recorded commands to 1e-9 deg; a tampered log does not."""

import subprocess
import sys

import pytest

rclpy = pytest.importorskip("rclpy")

from nodes_helpers import Probe, rewrite  # noqa: E402
from test_log_record import recorder, stop, wait_count  # noqa: E402

from fps_coords.design import read_design  # noqa: E402
from fps_coords.log.audit import audit  # noqa: E402
from fps_coords.log.compare import compare, compare_offline  # noqa: E402
from fps_coords.log.reader import LogReader  # noqa: E402
from fps_coords.log.writer import LogWriter  # noqa: E402
from fps_coords.times import jd_to_unix_ns, utc_jd  # noqa: E402
from fps_msgs_py.stamps import stamp_to_ns  # noqa: E402
from fps_msgs_py.topics import BORESIGHT, ROBOT_COMMANDS, WOK_TARGETS  # noqa: E402
from launch_scripts.launch_suite import child_environment, launch  # noqa: E402

EXAMPLE = __import__("fps_coords.nodes.design", fromlist=["default_design_file"]).default_design_file()


@pytest.fixture(scope="module")
def night(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("night") / "night.mcap")
    doc = read_design(EXAMPLE)[0]
    probe = Probe(start_ns=jd_to_unix_ns(*utc_jd(doc["time"])))
    rec = recorder(path)
    sim = {"use_sim_time": True}
    suite = launch(["design", "pointing", "field", "robot"], dict(design=sim, pointing={**sim, "rate_hz": 5.0},
                                                                field=sim, robot=sim))
    codes = {}
    try:
        probe.spin_until(lambda: len(probe.msgs[ROBOT_COMMANDS.name]) >= 8, 60, "8 robot commands from the suite")
        wait_count(path, 30, 30, "recorded messages")
        # no new updates, then every wok table answered before the rest stops: a node still busy
        # under load at shutdown would otherwise leave the log's last updates without a command
        codes["pointing"] = suite.stop("pointing")
        # (not a wok table for *every* boresight of the design: one that arrives before the design's
        # targets is superseded by the next one while the field node waits for them -- a CI run
        # waited 30 s for a wok table that is never made)
        stamps = lambda name: {stamp_to_ns(m.header.stamp) for m in probe.msgs[name]}  # noqa: E731
        last = lambda: max((stamp_to_ns(m.header.stamp) for m in probe.msgs[BORESIGHT.name]  # noqa: E731
                            if int(BORESIGHT.from_msg(m)[0]["design_id"]) >= 0), default=None)
        probe.spin_until(lambda: last() is not None and last() in stamps(WOK_TARGETS.name)
                         and stamps(WOK_TARGETS.name) <= stamps(ROBOT_COMMANDS.name),
                         30, "a wok table for the last boresight of the design and a robot command for every wok table")
    finally:
        codes.update(suite.shutdown())
        code, err = stop(rec)
        probe.close()
    assert code == 0 and all(c == 0 for c in codes.values()), (codes, err)
    return path


def test_compare_reproduces_recorded_commands(night):
    counts = {t.name: t.count for t in LogReader(night).topics()}
    assert counts[ROBOT_COMMANDS.name] >= 5 and counts["/clock"] > 0
    # offline (the default): the nodes' logic classes straight from the log, every command, exactly
    off = compare_offline(night)
    # every command is compared, except any whose boresight the recorder never had because it
    # matched the pointing node's (latched, keep-last-1) writer after it: those are stamped before
    # the log's first boresight (test_compare_offline_judges_a_gap_but_not_the_recording_start)
    assert off.ok and off.n_commands + off.early == counts[ROBOT_COMMANDS.name] and off.max_deg == 0.0, off.lines()
    assert off.n_commands >= 5
    assert off.wok_um == 0.0 and len(off.per_robot) == 500
    # the free-running log's lineage is clean too (one command per update, no mixed designs)
    res = audit(night)
    assert res.ok and not res.lockstep, res.lines()
    assert res.commands == res.updates == counts[ROBOT_COMMANDS.name]
    # --live: through freshly started field and robot node processes
    result = compare(night, 1e-9)
    assert result.ok, result.lines()
    # every command whose boresight is in the log: the same ones the offline compare judged (the first
    # may predate the recorder's latched boresight; under load a CI run's recorder matched the 5 Hz
    # pointing node two boresights late, and a fixed "- 1" failed there)
    assert result.n_commands == off.n_commands and off.early <= 3 and len(result.per_robot) == 500
    assert result.max_deg <= 1e-9


def test_compare_cli_fails_on_a_tampered_log(night, tmp_path):
    last = [m.log_time_ns for m in LogReader(night).messages([ROBOT_COMMANDS.name], raw=True)][-1]

    def edit(topic, msg, log_ns):
        if topic == ROBOT_COMMANDS.name and log_ns == last:
            msg.position[0] += 1e-6  # rad: 5.7e-5 deg on the first robot's alpha
        return [(msg, log_ns)]
    bad = rewrite(night, str(tmp_path / "tampered.mcap"), edit)
    out = subprocess.run([sys.executable, "-m", "fps_coords.log.cli", "compare", bad], env=child_environment(),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "FAIL" in out.stdout.splitlines()[-1] and "robot " in out.stdout


def test_compare_with_the_design_logged_after_the_first_boresights(night, tmp_path):
    """The recorder may log a latched design (received on discovery) after the first boresights,
    although the live nodes had it before them: compare replays by stamp, so it still reproduces
    every command (replayed in log order, the first boresights had no targets and went missing)."""
    from fps_msgs_py.topics import BORESIGHT, DESIGN_FIELD, DESIGN_TARGETS

    r = LogReader(night)
    late = str(tmp_path / "late_design.mcap")
    w = LogWriter(late, r.metadata)
    for t in r.topics():
        w.add_topic(t.name, t.type)
    msgs = list(r.messages(raw=True))
    design = [m for m in msgs if m.topic in (DESIGN_FIELD.name, DESIGN_TARGETS.name)]
    rest = [m for m in msgs if m.topic not in (DESIGN_FIELD.name, DESIGN_TARGETS.name)]
    third = [k for k, m in enumerate(rest) if m.topic == BORESIGHT.name][2]
    for m in rest[:third + 1] + design + rest[third + 1:]:  # the design after the third boresight
        w.write(m.topic, m.message, m.log_time_ns, m.publish_time_ns)
    w.close()
    order = [m.topic for m in LogReader(late).messages(raw=True)]
    assert order.index(DESIGN_TARGETS.name) > order.index(BORESIGHT.name)  # the case is really built
    result = compare(late, 1e-9)
    assert result.ok, result.lines()
    assert result.max_deg <= 1e-9


def test_compare_replays_the_last_of_two_boresights_with_one_stamp(night, tmp_path):
    """On a field change the pointing node can publish a second boresight with the stamp of the
    previous one (its clock has not moved); the live nodes answer the last. A log with a field-0
    boresight logged just before a field-1 one of the same stamp still compares clean."""
    from fps_msgs_py.topics import BORESIGHT

    done = []

    def edit(topic, msg, log_ns):
        if topic == BORESIGHT.name and not done and int(BORESIGHT.from_msg(msg)[0]["field_id"]) == 1:
            rows = BORESIGHT.from_msg(msg).copy()
            rows["field_id"] = 0
            done.append(True)
            return [(BORESIGHT.to_msg(rows, msg.header.stamp), log_ns - 1), (msg, log_ns)]
        return [(msg, log_ns)]
    dup = rewrite(night, str(tmp_path / "same_stamp.mcap"), edit)
    assert done
    result = compare(dup, 1e-9)
    assert result.ok, result.lines()


def _without_boresights(night, path, drop):
    """A copy of the night log without the boresights whose stamp ``drop(stamp)`` is true."""
    from fps_msgs_py.stamps import stamp_to_ns
    from fps_msgs_py.topics import BORESIGHT

    return rewrite(night, path, lambda topic, msg, log_ns: [] if topic == BORESIGHT.name and
                   drop(stamp_to_ns(msg.header.stamp)) else [(msg, log_ns)])


def test_compare_offline_judges_a_gap_but_not_the_recording_start(night, tmp_path):
    """The audit's rule, in compare: a command whose boresight is stamped before the recorder's
    first boresight is not compared (the recording began after it: counted in ``early``); a
    boresight missing later in the log is a failure naming its stamp."""
    from fps_msgs_py.stamps import stamp_to_ns

    base = compare_offline(night)
    cmds = sorted(stamp_to_ns(m.message.header.stamp) for m in LogReader(night).messages([ROBOT_COMMANDS.name]))
    assert len(cmds) - base.early >= 5, base.lines()  # the first base.early of them are not compared
    first = cmds[base.early]  # the first command the base compares
    # the recording "began" after the first compared command's boresight: all boresights up to it gone
    start = compare_offline(_without_boresights(night, str(tmp_path / "start.mcap"), lambda t: t <= first))
    assert start.ok, start.lines()
    assert start.early == base.early + 1 and start.n_commands == base.n_commands - 1, (base.lines(), start.lines())
    assert any("not compared: " in ln for ln in start.lines())
    # a boresight missing in the middle of the log: a failure naming its stamp
    gap = cmds[base.early + 3]
    mid = compare_offline(_without_boresights(night, str(tmp_path / "gap.mcap"), lambda t: t == gap))
    assert not mid.ok and mid.missing == [gap] and mid.early == base.early, mid.lines()
