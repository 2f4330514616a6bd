"""End-to-end latency of the node suite: boresight published -> all 500 robot commands published,
and CPU time per update of each node process, at a chosen boresight rate (sim time at the example
design's time, so the field is up).

    .venv/bin/python bench/bench_nodes.py --rates 1 10 --seconds 15

Latency is measured in a probe process as (receive time of /fps/robot/commands) - (receive time
of the /fps/boresight with the same stamp); both travel the same loopback path, so this is the
pointing -> field -> robot pipeline time. CPU per update: utime + stime of each process
(/proc/<pid>/stat) over the window divided by the number of boresights. It includes each
process's idle cost (DDS housekeeping, the 50 Hz /clock of sim time); the design node does no
per-update work, so its figure is that idle baseline.
"""

import argparse
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "tests"))

from fps_msgs_py import configure_ros_environment  # noqa: E402

configure_ros_environment()

from nodes_helpers import Probe  # noqa: E402

from fps_coords.design import read_design  # noqa: E402
from fps_coords.nodes.design import default_design_file  # noqa: E402
from fps_coords.times import jd_to_unix_ns, utc_jd  # noqa: E402
from fps_msgs_py.stamps import stamp_to_ns  # noqa: E402
from fps_msgs_py.topics import BORESIGHT, ROBOT_COMMANDS  # noqa: E402
from launch_scripts.launch_suite import launch  # noqa: E402

TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as fh:
        f = fh.read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / TICK


def run(rate, seconds, nodes):
    doc = read_design(default_design_file())[0]
    probe = Probe(start_ns=jd_to_unix_ns(*utc_jd(doc["time"])))
    recv = {"b": {}, "c": {}}
    probe.node.create_subscription(BORESIGHT.msg_type, BORESIGHT.name,
                                   lambda m: recv["b"].setdefault(stamp_to_ns(m.header.stamp), time.perf_counter()),
                                   BORESIGHT.qos)
    probe.node.create_subscription(ROBOT_COMMANDS.msg_type, ROBOT_COMMANDS.name,
                                   lambda m: recv["c"].setdefault(stamp_to_ns(m.header.stamp), time.perf_counter()),
                                   ROBOT_COMMANDS.qos)
    sim = {"use_sim_time": True}
    params = {n: dict(sim) for n in nodes}
    params["pointing"]["rate_hz"] = float(rate)
    suite = launch(nodes, params)
    try:
        probe.spin_until(lambda: len(recv["b"].keys() & recv["c"].keys()) >= 3, 60.0, "the pipeline to run")
        cpu0 = {n: cpu_seconds(p.pid) for n, p in suite.processes.items()}
        n0 = len(recv["b"])
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            probe.executor.spin_once(timeout_sec=0.05)
        cpu1 = {n: cpu_seconds(p.pid) for n, p in suite.processes.items()}
        n_updates = len(recv["b"]) - n0
        probe.spin_until(lambda: True, 1.0, "")
    finally:
        codes = suite.shutdown()
        probe.close()
    stamps = sorted(recv["b"].keys() & recv["c"].keys())[2:]
    lat = np.array([recv["c"][s] - recv["b"][s] for s in stamps]) * 1e3
    cpu = {n: (cpu1[n] - cpu0[n]) / max(n_updates, 1) * 1e3 for n in cpu0}
    return lat, cpu, n_updates, codes


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[1.0, 10.0])
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--no-guider", action="store_true", help="leave out guider and camera")
    opts = ap.parse_args()
    nodes = ["design", "pointing", "field", "robot"] + ([] if opts.no_guider else ["guider", "camera"])
    for rate in opts.rates:
        lat, cpu, n, codes = run(rate, opts.seconds, nodes)
        print(f"rate {rate:g} Hz: {len(lat)} updates, boresight -> 500 robot commands latency median "
              f"{np.median(lat):.1f} ms, p99 {np.percentile(lat, 99):.1f} ms, max {lat.max():.1f} ms")
        print("  CPU per update (ms): " + ", ".join(f"{k} {v:.1f}" for k, v in cpu.items()) + f"  exit codes {codes}")
        print(f"  (design = idle baseline: {cpu['design']:.1f} ms per update interval)")


if __name__ == "__main__":
    main()
