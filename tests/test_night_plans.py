"""Every shipped night plan, run twice through the whole suite (lockstep, recorded): the audit finds
no lineage violation and audits every field change, the offline compare reproduces every command
to 0 deg, and the two runs give identical command streams (counts and values). The full-night
plans run at a coarse boresight rate (``--rate-hz``) so the suite stays fast; the fields-change-
every-minute plans run at their own 1 Hz. (The short plan: tests/test_night_short.py.)"""

import os
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from nodes_helpers import ROOT, assert_night_exited_cleanly  # noqa: E402

from fps_coords.log.audit import audit  # noqa: E402
from fps_coords.log.compare import compare_offline  # noqa: E402
from launch_scripts.night import run_night  # noqa: E402

PLANS = os.path.join(ROOT, "config", "plans")
#: plan file -> (boresight rate for the test or None = the plan's, field changes expected)
CASES = {"apo_2026-12-14.yaml": (0.01, 9), "lco_2026-12-14.yaml": (0.01, 7),
         "fast_changes_apo.yaml": (None, 7), "fast_changes_lco.yaml": (None, 7)}


def test_every_shipped_plan_is_in_the_cases():
    shipped = {f for f in os.listdir(PLANS) if f.endswith(".yaml")}
    assert shipped - {"short_apo.yaml"} == set(CASES)


@pytest.mark.slow
@pytest.mark.parametrize("plan", sorted(CASES))
def test_plan_audits_clean_compares_to_zero_and_reruns_identically(plan, tmp_path):
    rate, changes = CASES[plan]
    runs = []
    for k in range(2):
        out = str(tmp_path / f"run{k}" / "night.mcap")
        w0 = time.monotonic()
        res = run_night(os.path.join(PLANS, plan), rate_hz=rate, output=out, keep_commands=True,
                        workdir=str(tmp_path / "designs"), log=lambda line: None)
        night_s = time.monotonic() - w0
        assert_night_exited_cleanly(res)
        s = res["summary"]
        assert s["skipped"] == 0 and s["no_command"] == 0, s["fields"]
        a = audit(out)
        assert a.ok, a.lines()
        assert a.lockstep and a.field_changes == changes and a.commands == a.updates == s["updates"], a.lines()
        w0 = time.monotonic()
        c = compare_offline(out)
        compare_s = time.monotonic() - w0
        assert c.ok and c.max_deg == 0.0 and c.wok_um == 0.0 and c.n_commands == a.commands, c.lines()
        print(f"\n{plan} run {k}: {a.commands} commands, {a.field_changes} field changes audited; "
              f"night {night_s:.1f} s wall, offline compare {compare_s:.1f} s")
        runs.append(res["logged"].commands)
    first, second = runs
    assert sorted(first) == sorted(second) and len(first) == s["updates"]
    for t in first:
        assert np.array_equal(first[t][0], second[t][0])
        assert np.array_equal(first[t][1], second[t][1]) and np.array_equal(first[t][2], second[t][2]), t
