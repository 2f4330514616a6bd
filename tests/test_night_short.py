"""The shipped short plan through the whole suite on sim time at max speed, recorded to MCAP:
completes, the guider loop converges (read from the recorded log), a rerun (composed in one
process) commands the same angles, and Ctrl-C shuts everything down cleanly."""

import os
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from nodes_helpers import ROOT, assert_night_exited_cleanly, node_log_lines  # noqa: E402

from fps_coords.log.audit import audit  # noqa: E402
from fps_coords.log.compare import compare_offline  # noqa: E402
from fps_coords.log.reader import LogReader  # noqa: E402
from fps_coords.sim.summary import CONVERGED_PPM  # noqa: E402
from launch_scripts.launch_suite import child_environment  # noqa: E402
from launch_scripts.night import run_night  # noqa: E402

SHORT = os.path.join(ROOT, "config", "plans", "short_apo.yaml")
MAX_ITERATIONS = 10  # documented: 300 ppm -> < 5 ppm within 10 guider iterations (min_points 3, 100 ppm/step)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = []
    for compose in (False, False, True):  # two runs as processes (reproducibility), one composed
        d = tmp_path_factory.mktemp("compose" if compose else "processes")
        lines = []
        out.append(run_night(SHORT, compose=compose, output=str(d / "night.mcap"), keep_commands=True,
                             log=lines.append))
        out[-1]["driver_lines"] = lines
    return out


def test_short_night_completes_and_is_recorded(runs):
    for res in runs:
        assert_night_exited_cleanly(res)
        assert "recorder" in res["codes"] and not res["interrupted"]
        s = res["summary"]
        assert s["observed"] == 2 and s["skipped"] == 0
        for f in s["fields"]:
            assert f["updates"] == 120 and f["targets"] == 500 and f["outside_max"] == 0, (f, res["driver_lines"])
            assert f["placed_min"] + f["unreachable_max"] + f["lost_max"] >= 490
        with LogReader(res["output"]) as r:
            counts = {t.name: t.count for t in r.topics()}
        # one command per update, nothing lost (contract v2: the scale is latched with history, so no
        # row is overwritten before the recorder has it): the start-up scale row + one per exposure
        assert counts["/fps/robot/commands"] == counts["/fps/field/wok_targets"] == counts["/fps/boresight"] == 242, (
            counts, node_log_lines(res, "recorder:"))
        assert counts["/fps/guider/scale"] == 243
        res_audit = audit(res["output"])
        assert res_audit.ok and res_audit.field_changes == 1, res_audit.lines()
        cmp = compare_offline(res["output"])
        assert cmp.ok and cmp.max_deg == 0.0 and cmp.n_commands == 242, cmp.lines()


def test_guider_converges_and_tracks_the_drift_from_the_log(runs):
    res = runs[0]
    s = res["summary"]  # computed from the MCAP (run_night reads it back), not from the simulator
    err, t = s["scale_error_ppm"], s["scale_error_t_ns"]
    truth = res["plan"].truth
    assert abs(err[0]) > 250  # starts 300 ppm off
    assert s["converged_after"] is not None and s["converged_after"] <= MAX_ITERATIONS, err[:15]
    assert np.all(np.abs(err[s["converged_after"]:]) < CONVERGED_PPM)
    drift_ppm = (truth.scale(t[-1]) / truth.scale(t[s["converged_after"]]) - 1) * 1e6
    assert abs(drift_ppm) > CONVERGED_PPM  # the truth moved by more than the tolerance meanwhile
    assert s["fields"][1]["placement_um_max"] < CONVERGED_PPM * 1e-6 * 330 * 1e3  # < 1.7 um once converged


def test_rerun_commands_the_same_angles(runs):
    """Identical command streams, counts and values, in the three runs (two as processes, one
    composed): the joins are by identity and stamp, never by arrival order."""
    def why(k):  # which run, which stamps, and what the recorder said it received and dropped
        got = set(runs[k]["logged"].commands)
        return (f"run {k} ({'composed' if k == 2 else 'processes'}): {len(got)} command stamps; "
                f"missing vs run 0: {sorted(set(runs[0]['logged'].commands) - got)[:10]}; "
                f"recorder: {node_log_lines(runs[k], 'recorder:')}; driver: {runs[k]['driver_lines'][-3:]}")

    a = runs[0]["logged"].commands
    assert len(a) == 242, why(0)
    for k, other in enumerate(runs[1:], 1):
        b = other["logged"].commands
        assert sorted(a) == sorted(b), why(k)
        for t in a:
            assert np.array_equal(a[t][0], b[t][0])
            assert np.array_equal(a[t][1], b[t][1]) and np.array_equal(a[t][2], b[t][2]), t


def _marked(marker):
    pids = []
    for p in os.listdir("/proc"):
        if p.isdigit():
            try:
                with open(f"/proc/{p}/environ", "rb") as fh:
                    if marker.encode() in fh.read():
                        pids.append(int(p))
            except OSError:
                pass
    return pids


def test_ctrl_c_stops_cleanly(tmp_path):
    marker = f"FPS_NIGHT_TEST={uuid.uuid4().hex}"
    env = child_environment()
    env[marker.split("=")[0]] = marker.split("=")[1]
    out = tmp_path / "night.mcap"
    proc = subprocess.Popen([sys.executable, os.path.join(ROOT, "launch_scripts", "night.py"), SHORT, "-o", str(out)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if line.startswith("[1/2]") or not line:
            break
    assert lines[-1].startswith("[1/2]"), lines
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, rest
    assert "interrupted" in rest and "night short-apo" in rest
    deadline = time.monotonic() + 10
    while _marked(marker) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _marked(marker) == []
    with LogReader(out) as r:
        assert r.has_summary and r.damage is None
        assert sum(1 for _ in r.messages(topics=["/fps/robot/status"])) >= 100
