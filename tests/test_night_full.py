"""Slow: each shipped full-night plan end to end at max speed, from the command line, with the
boresight rate lowered (--rate-hz 1/120: every field, every exposure, one update per 2 sim
minutes) so it runs in about a minute; bench/bench_night.py runs the 1 Hz night."""

import os
import subprocess
import sys

import pytest

pytest.importorskip("rclpy")

from nodes_helpers import ROOT  # noqa: E402

from fps_coords.log.reader import LogReader  # noqa: E402
from launch_scripts.launch_suite import child_environment  # noqa: E402


@pytest.mark.slow
@pytest.mark.parametrize("plan, nfields", [("apo_2026-12-14.yaml", 10), ("lco_2026-12-14.yaml", 8)])
def test_full_night_from_one_command(tmp_path, plan, nfields):
    out = tmp_path / "night.mcap"
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "launch_scripts", "night.py"),
                           os.path.join(ROOT, "config", "plans", plan), "-o", str(out), "--rate-hz", str(1 / 120)],
                          env=child_environment(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    assert sum(line.startswith("[") for line in lines) == nfields
    assert any(f"{nfields} fields observed, 0 skipped" in line for line in lines)
    assert any(line.startswith("guider: |applied - truth| < 5 ppm from iteration") for line in lines), lines[-15:]
    with LogReader(out) as r:
        assert r.has_summary
        counts = {t.name: t.count for t in r.topics()}
    assert counts["/fps/robot/commands"] >= nfields * 27
