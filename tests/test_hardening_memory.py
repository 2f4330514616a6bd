"""Hardening (issue 7), memory over a whole night: the shipped APO plan (10 fields, 01:30-11:25 UTC)
at a reduced boresight rate (``RATE_HZ``: ~2400 pipeline updates over ~10 h of sim time, every field
change, the guider loop all night) through the whole suite at max speed, with the RSS of every
node process and of the recorder sampled (/proc/<pid>/status VmRSS) every ``PERIOD_S`` wall s.

Bound (after warm-up), per process: the median RSS of the last quarter of the samples is at most
the second quarter's median + max(10 %, 20 MB). The table is printed (``-s``).
"""

import os
import statistics
import time

import pytest

pytest.importorskip("rclpy")

from nodes_helpers import ROOT, assert_night_exited_cleanly  # noqa: E402
from test_hardening_faults import run_night_with  # noqa: E402

APO = os.path.join(ROOT, "config", "plans", "apo_2026-12-14.yaml")
RATE_HZ = 1 / 15  # one update per 15 sim s
PERIOD_S = 0.5
GROWTH_FRACTION, GROWTH_MB = 0.10, 20.0


def rss_mb(pid):
    """VmRSS of ``pid`` in MB, or None when it has gone."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def sample(suite, recorder, stop):
    """{name: [(wall s, MB)]} every PERIOD_S until ``stop``."""
    out = {}
    t0 = time.monotonic()
    while not stop.wait(PERIOD_S):
        procs = dict(suite.processes)
        procs.update(recorder.processes)
        for name, p in procs.items():
            mb = rss_mb(p.pid)
            if mb is not None:
                out.setdefault(name, []).append((time.monotonic() - t0, mb))
    return out


@pytest.mark.slow
def test_no_memory_growth_over_a_whole_night(tmp_path):
    wall0 = time.monotonic()
    res = run_night_with(APO, tmp_path, rate_hz=RATE_HZ, watch=sample)
    wall = time.monotonic() - wall0
    assert_night_exited_cleanly(res)
    assert not res["gaps"], res["gaps"]
    series = res["watch"]
    assert set(series) == {"design", "pointing", "field", "robot", "guider", "camera", "positioners", "fvc_camera", "fvc",
                           "recorder"}, \
        sorted(series)
    updates = len(res["driver_summary"].status)
    print(f"\nRSS over the APO night at {RATE_HZ:.4g} Hz: {updates} updates, {wall:.0f} s wall, "
          f"sampled every {PERIOD_S:g} s")
    print(f"{'process':>9} {'start MB':>9} {'Q2 med':>8} {'Q4 med':>8} {'end MB':>8} {'peak MB':>8} {'growth':>8}")
    bad = []
    for name in ("design", "pointing", "field", "robot", "guider", "camera", "positioners", "fvc_camera", "fvc", "recorder"):
        mb = [v for _, v in series[name]]
        assert len(mb) >= 40, (name, len(mb))
        q = len(mb) // 4
        q2, q4 = statistics.median(mb[q:2 * q]), statistics.median(mb[3 * q:])
        bound = q2 + max(GROWTH_FRACTION * q2, GROWTH_MB)
        print(f"{name:>9} {mb[0]:9.1f} {q2:8.1f} {q4:8.1f} {mb[-1]:8.1f} {max(mb):8.1f} {q4 - q2:+8.1f}")
        if q4 > bound:
            bad.append(f"{name}: last-quarter median {q4:.1f} MB > {bound:.1f} MB (second quarter {q2:.1f} MB)")
    assert not bad, bad
    print(f"wall time {wall:.1f} s")  # speed is the benchmarks' business, not a test's
