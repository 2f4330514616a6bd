"""Composition (all nodes, one process, one SingleThreadedExecutor) and the launcher's own main()
(signal forwarding, exit code 0, no orphans), both as real processes."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from nodes_helpers import ROOT, Probe  # noqa: E402

from fps_coords.design import read_design  # noqa: E402
from fps_coords.nodes.design import default_design_file  # noqa: E402
from fps_coords.times import jd_to_unix_ns, utc_jd  # noqa: E402
from fps_msgs_py.joints import joint_state_to_angles  # noqa: E402
from fps_msgs_py.topics import BORESIGHT, GUIDER_SCALE, ROBOT_COMMANDS, WOK_TARGETS  # noqa: E402
from launch_scripts.launch_suite import child_environment, launch  # noqa: E402


def test_all_nodes_composed_in_one_process():
    doc = read_design(default_design_file())[0]
    probe = Probe(start_ns=jd_to_unix_ns(*utc_jd(doc["time"])))
    sim = {"use_sim_time": True}
    s = launch(["design", "pointing", "field", "robot", "guider", "camera"],
               {n: dict(sim) for n in ("design", "pointing", "field", "robot", "guider", "camera")}, compose=True)
    try:
        assert list(s.processes) == ["compose"]

        def aligned():
            common = probe.by_stamp(BORESIGHT).keys() & probe.by_stamp(WOK_TARGETS).keys() \
                & probe.by_stamp(ROBOT_COMMANDS).keys()
            return sorted(common) if len(common) >= 2 else None
        t = probe.spin_until(aligned, 30.0, "boresight, wok targets and commands with one stamp")[-1]
        ids, alpha, beta = joint_state_to_angles(probe.by_stamp(ROBOT_COMMANDS)[t])
        assert len(ids) == 500 and np.isfinite(alpha).all()
        wok = WOK_TARGETS.from_msg(probe.by_stamp(WOK_TARGETS)[t])
        assert (wok["flags"] == 0).all()
        probe.spin_until(lambda: any(GUIDER_SCALE.from_msg(m)[0]["accepted"] for m in probe.msgs[GUIDER_SCALE.name]),
                         20.0, "an accepted guider fit")
        assert s.poll() == {"compose": None}
    finally:
        codes = s.shutdown()
        probe.close()
    assert codes == {"compose": 0}


def _children(pid):
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            if ppid == pid:
                out.append(int(entry))
    return out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_launcher_main_forwards_signals_and_exits_0(sig):
    probe = Probe()
    proc = subprocess.Popen([sys.executable, os.path.join(ROOT, "launch_scripts", "launch_suite.py"),
                             "design", "pointing", "-p", "pointing.rate_hz=20.0"],
                            env=child_environment(), start_new_session=True)
    try:
        probe.spin_until(lambda: len(probe.msgs[BORESIGHT.name]) >= 3, 30.0, "boresights from the launched pointing")
        kids = _children(proc.pid)
        assert len(kids) == 2
        proc.send_signal(sig)
        assert proc.wait(timeout=20) == 0
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and any(os.path.exists(f"/proc/{k}") for k in kids):
            time.sleep(0.05)
        assert not any(os.path.exists(f"/proc/{k}") for k in kids), "orphaned node processes"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        probe.close()
