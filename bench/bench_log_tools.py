"""Wall time of the log tools on a night log: ``fps-log audit`` (lineage of every record) and the
offline ``fps-log compare`` (every command recomputed with the nodes' logic classes), against the
night's own wall time when the log's metadata has it (compare must be faster than the night).

    .venv/bin/fps-night config/plans/apo_2026-12-14.yaml --rate-hz 0.05 -o apo.mcap
    .venv/bin/python bench/bench_log_tools.py apo.mcap
"""

import argparse
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from fps_coords.log.audit import audit  # noqa: E402
from fps_coords.log.compare import compare_offline  # noqa: E402
from fps_coords.log.reader import LogReader  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="+")
    opts = ap.parse_args(argv)
    for path in opts.logs:
        with LogReader(path) as r:
            night_s = (r.end_ns - r.start_ns) / 1e9 if r.start_ns is not None else float("nan")
        t0 = time.perf_counter()
        a = audit(path)
        t1 = time.perf_counter()
        c = compare_offline(path)
        t2 = time.perf_counter()
        print(f"{os.path.basename(path)}: night (log span) {night_s:.1f} s wall; audit {t1 - t0:.2f} s "
              f"({a.updates} wok tables, {a.field_changes} field changes, {len(a.violations)} violations); "
              f"compare {t2 - t1:.2f} s ({c.n_commands} commands, {c.max_deg:.1e} deg, {c.wok_um:.1e} um, "
              f"{c.n_commands / max(t2 - t1, 1e-9):.0f} commands/s)")


if __name__ == "__main__":
    main()
