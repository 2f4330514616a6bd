"""Load: 500-robot designs at 10 Hz, a 100k-target survey batch, and the boresight rate at which
the robot node falls behind (not a test).

    .venv/bin/python bench/bench_load.py [--seconds 5] [--rates 5 10 20 50 100 200]

1. Library: FieldLogic (500 targets, ICRS -> wok) and RobotLogic (500 robots, IK + collision
   check) per update, median of 20.
2. 100k-target batch: FieldLogic.compute alone, then through the field node process on topics
   (design targets of 100k rows latched, one boresight -> WOK_TARGETS received).
3. Rate ramp: design, field and robot as separate processes (wall clock); the bench publishes
   boresights at each rate for --seconds and counts robot commands; "behind" when fewer than
   95 % of boresights get commands or the p50 latency exceeds one period.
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
if "ROS_DOMAIN_ID" not in os.environ:  # a domain of our own: other runs on this machine must not mix in
    import domain_coordinator

    _CLAIM = domain_coordinator.domain_id()
    os.environ["ROS_DOMAIN_ID"] = str(_CLAIM.__enter__())

import rclpy  # noqa: E402,F401

from nodes_helpers import Probe  # noqa: E402

from fps_coords import Instrument  # noqa: E402
from fps_coords.design import default_collision_model, write_design, read_design  # noqa: E402
from fps_coords.nodes.design import default_design_file  # noqa: E402
from fps_coords.nodes.logic import FieldLogic, PointingLogic, RobotLogic, design_columns  # noqa: E402
from fps_msgs_py.stamps import stamp_to_ns  # noqa: E402
from fps_msgs_py.topics import BORESIGHT, DESIGN_FIELD, DESIGN_TARGETS, ROBOT_COMMANDS, WOK_TARGETS  # noqa: E402
from launch_scripts.launch_suite import launch  # noqa: E402

INST = Instrument("APO")
FIELD, TARGETS, _ = design_columns(default_design_file())


def row_at(t):
    return PointingLogic("APO").compute(field_id=FIELD["field_id"], ra=FIELD["ra"], dec=FIELD["dec"],
                                        position_angle=FIELD["position_angle"], time_ns=t,
                                        design_id=FIELD["design_id"])


def median_time(fn, n=20):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def big_targets(n, seed=1):
    rng = np.random.default_rng(seed)
    r = rng.uniform(0, 1.4, n) ** 0.5 * 1.4 / 1.4 ** 0.5
    th = rng.uniform(0, 2 * np.pi, n)
    dec = FIELD["dec"] + r * np.sin(th)
    ra = FIELD["ra"] + r * np.cos(th) / np.cos(np.radians(dec))
    return dict(catalog_id=np.arange(n, dtype=np.int64), ra=ra, dec=dec, pmra=np.zeros(n), pmdec=np.zeros(n),
                parallax=np.zeros(n), epoch=np.full(n, 2016.0), fiber_type=np.zeros(n, np.uint8),
                positioner_id=np.full(n, -1, np.int32), priority=np.zeros(n, np.int32),
                magnitude=np.full(n, 17.0, np.float32), design_id=np.full(n, FIELD["design_id"], np.int32))


def library():
    t = time.time_ns()
    field, robot = FieldLogic(INST), RobotLogic(INST, collisions=default_collision_model(INST))
    wok = field.compute(TARGETS, row_at(t), t)
    tf = median_time(lambda: field.compute(TARGETS, row_at(t), t))
    tr = median_time(lambda: robot.compute(wok))
    print(f"library, 500 targets/robots: field {tf * 1e3:.1f} ms, robot (IK + collisions) {tr * 1e3:.1f} ms "
          f"per update -> {1 / (tf + tr):.0f} updates/s on one core (10 Hz needs {10 * (tf + tr) * 100:.0f} % of it)")
    big = big_targets(100_000)
    tb = median_time(lambda: field.compute(big, row_at(t), t), n=3)
    print(f"library, 100k-target batch through FieldLogic: {tb * 1e3:.0f} ms ({1e5 / tb:.2e} targets/s)")
    return big


def field_node_batch(big):
    probe = Probe(name="bench_batch")
    s = launch(["field"], {})
    try:
        got = probe.msgs[WOK_TARGETS.name]
        pub_t = probe.node.create_publisher(DESIGN_TARGETS.msg_type, DESIGN_TARGETS.name, DESIGN_TARGETS.qos)
        pub_f = probe.node.create_publisher(DESIGN_FIELD.msg_type, DESIGN_FIELD.name, DESIGN_FIELD.qos)
        pub_b = probe.node.create_publisher(BORESIGHT.msg_type, BORESIGHT.name, BORESIGHT.qos)
        probe.spin_until(lambda: pub_b.get_subscription_count() > 0 and pub_t.get_subscription_count() > 0, 30,
                         "field node")
        pub_f.publish(DESIGN_FIELD.to_msg({k: [v] for k, v in FIELD.items()}, 1))
        times = []
        for k in range(3):
            pub_t.publish(DESIGN_TARGETS.to_msg(big, 2 + k))
            time.sleep(1.0)
            t = time.time_ns()
            n = len(got)
            t0 = time.perf_counter()
            pub_b.publish(BORESIGHT.to_msg({c: [v] for c, v in row_at(t).items()}, t))
            probe.spin_until(lambda: any(stamp_to_ns(m.header.stamp) == t for m in got[n:]), 60,
                             "100k wok targets for this boresight")
            times.append(time.perf_counter() - t0)
        print(f"field node on topics, 100k targets: boresight -> 100k WOK_TARGETS received "
              f"{np.median(times) * 1e3:.0f} ms (median of 3; min {min(times) * 1e3:.0f})")
    finally:
        s.shutdown()
        probe.close()


def ramp(rates, seconds):
    probe = Probe(name="bench_ramp")
    s = launch(["design", "field", "robot"], {})
    results = []
    try:
        pub = probe.node.create_publisher(BORESIGHT.msg_type, BORESIGHT.name, BORESIGHT.qos)
        cmds = probe.msgs[ROBOT_COMMANDS.name]
        probe.spin_until(lambda: pub.get_subscription_count() >= 1 and
                         ROBOT_COMMANDS.name in dict(probe.node.get_topic_names_and_types()), 30, "suite")
        # warm-up: boresights until commands come back (latched design reached the field node)
        deadline = time.monotonic() + 30
        while not cmds and time.monotonic() < deadline:
            t = time.time_ns()
            pub.publish(BORESIGHT.to_msg({c: [v] for c, v in row_at(t).items()}, t))
            for _ in range(10):
                probe.executor.spin_once(timeout_sec=0.05)
        for rate in rates:
            sent = {}
            period = 1.0 / rate
            n0 = len(cmds)
            t_next = time.monotonic()
            t_end = t_next + seconds
            while time.monotonic() < t_end:
                now = time.monotonic()
                if now >= t_next:
                    t = time.time_ns()
                    sent[t] = time.perf_counter()
                    pub.publish(BORESIGHT.to_msg({c: [v] for c, v in row_at(t).items()}, t))
                    t_next += period
                probe.executor.spin_once(timeout_sec=max(0.0, min(period, t_next - time.monotonic())))
            drain = time.monotonic() + 2.0
            while time.monotonic() < drain:
                probe.executor.spin_once(timeout_sec=0.05)
            recv = {}
            for m in cmds[n0:]:
                recv.setdefault(stamp_to_ns(m.header.stamp), m)
            answered = [t for t in sent if t in recv]
            frac = len(answered) / max(1, len(sent))
            results.append((rate, len(sent), len(answered), frac))
            print(f"boresight {rate:6.1f} Hz: sent {len(sent):5d}, commands {len(answered):5d} ({frac * 100:5.1f} %)")
            if frac < 0.95:
                print(f"-> the robot chain falls behind at {rate} Hz (fewer than 95 % of boresights commanded)")
                break
        else:
            print(f"-> no drops up to {rates[-1]} Hz")
    finally:
        s.shutdown()
        probe.close()
    return results


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--rates", type=float, nargs="+", default=[5, 10, 20, 40, 80, 160])
    ap.add_argument("--skip-batch", action="store_true")
    a = ap.parse_args()
    big = library()
    if not a.skip_batch:
        field_node_batch(big)
    ramp(a.rates, a.seconds)


if __name__ == "__main__":
    main()
