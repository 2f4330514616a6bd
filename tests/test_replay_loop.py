"""A clock that jumps backwards resets the ordering state: ``fps-replay --clock --loop`` of a real
night log into fresh field and robot nodes (sim time, config/nodes parameters, freshness on).
Each pass of the loop takes the clock back to the log's start; the nodes answer the second pass
exactly as the first -- without the reset every boresight of the second pass would be refused
as stale (not after the last one used) or too old."""

import collections
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from nodes_helpers import ROOT, Probe, assert_night_exited_cleanly  # noqa: E402

from fps_coords.log.player import PlaybackPlan  # noqa: E402
from fps_msgs_py.joints import joint_state_to_angles  # noqa: E402
from fps_msgs_py.stamps import stamp_to_ns  # noqa: E402
from fps_msgs_py.topics import BORESIGHT, DESIGN_TARGETS, GUIDER_SCALE, ROBOT_COMMANDS, WOK_TARGETS  # noqa: E402
from launch_scripts.launch_suite import child_environment, launch  # noqa: E402
from launch_scripts.night import run_night  # noqa: E402

SHORT = os.path.join(ROOT, "config", "plans", "short_apo.yaml")


@pytest.fixture(scope="module")
def night(tmp_path_factory):
    d = tmp_path_factory.mktemp("loop")
    res = run_night(SHORT, output=str(d / "night.mcap"), log=lambda line: None)
    assert_night_exited_cleanly(res)
    return res["output"]


def test_recorded_clock_is_the_sim_clock(night):
    plan = PlaybackPlan(night)
    rec = plan.recorded_clock()
    assert rec is not None and len(rec[0]) > 100
    lt, cv = rec
    assert cv.max() < lt.min() - 86400 * 10**9  # sim time (2026-12-14) vs the recorder's wall time (days later)
    assert plan.clock_at(lt[10], rec) == cv[10] and plan.clock_at(lt[10] + 1, rec) == cv[10]
    assert plan.clock_at(lt[0] - 10**9, rec) == cv[0]
    assert plan.clock_at(12345, None) == 12345


def pass_s(night, boresights=31):
    """Seconds of log time from the log's start that hold its first ``boresights`` boresights: a
    pass of that length replays the same number of updates however fast the night was recorded (a
    fixed 2.5 s held 15 updates of a night recorded under load, fewer than the 20 asked for)."""
    from fps_coords.log.reader import LogReader

    with LogReader(night) as r:
        times = [m.log_time_ns for m in r.messages(topics=[BORESIGHT.name])]
        start = r.start_ns
    assert len(times) > boresights
    return (times[boresights - 1] - start) / 1e9 + 0.05


@pytest.mark.slow
def test_replay_loop_is_answered_again_after_the_clock_jumps_back(night):
    probe = Probe()
    # scale_wait_s as in the lockstep night that made the log, so every pass is the same
    suite = launch(["field", "robot"], {"field": {"use_sim_time": True, "scale_wait_s": 5.0},
                                        "robot": {"use_sim_time": True}})
    player = None
    try:
        probe.spin_until(lambda: probe.node.count_publishers(ROBOT_COMMANDS.name) >= 1
                         and probe.node.count_subscribers(BORESIGHT.name) >= 1, 30, "the field and robot nodes")
        player = subprocess.Popen(
            [sys.executable, "-m", "fps_coords.nodes.player", night, "--clock", "--loop", "--end", f"{pass_s(night):.3f}",
             "--topics", DESIGN_TARGETS.name, BORESIGHT.name, GUIDER_SCALE.name, "--wait-subscribers", "20"],
            env=child_environment(), start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

        def repeated():
            # distinct stamps commanded in two passes (the first boresights of a pass can arrive before
            # the clock's jump back and be refused as stale: not every stamp is answered in every pass)
            stamps = [stamp_to_ns(m.header.stamp) for m in probe.msgs[ROBOT_COMMANDS.name]]
            return len({s for s in stamps if stamps.count(s) >= 2}) >= 20

        try:
            probe.spin_until(repeated, 90, "the second pass of the loop to be commanded")
        except AssertionError as exc:
            stamps = [stamp_to_ns(m.header.stamp) for m in probe.msgs[ROBOT_COMMANDS.name]]
            counts = collections.Counter(stamps)
            raise AssertionError(f"{exc}: {len(stamps)} commands, {len(counts)} stamps, answered per stamp "
                                 f"{sorted(counts.values())[-25:]}; first stamps {stamps[:12]}") from None
    finally:
        if player is not None:
            player.send_signal(signal.SIGINT)
            try:
                player.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                player.kill()
                player.communicate(timeout=20)
        codes = suite.shutdown()
        probe.close()
    assert all(c == 0 for c in codes.values()), codes
    by = {}
    for m in probe.msgs[ROBOT_COMMANDS.name]:
        by.setdefault(stamp_to_ns(m.header.stamp), []).append(joint_state_to_angles(m))
    twice = [t for t, v in by.items() if len(v) >= 2]
    assert len(twice) >= 20
    wok = {}
    for m in probe.msgs[WOK_TARGETS.name]:
        rows = WOK_TARGETS.from_msg(m)
        wok.setdefault(stamp_to_ns(m.header.stamp), []).append(
            (int(rows["scale_stamp_ns"][0]), float(rows["scale"][0])) if len(rows) else None)
    for t in twice:  # the second pass commands exactly what the first did
        (i0, a0, b0), (i1, a1, b1) = by[t][:2]
        assert np.array_equal(i0, i1) and np.array_equal(a0, a1) and np.array_equal(b0, b1), (
            f"stamp {t}: the passes differ; (scale stamp, scale) of its wok tables per pass: {wok.get(t)}; "
            f"of the stamps before: {[(u, wok[u]) for u in sorted(wok) if u < t][-3:]}")
