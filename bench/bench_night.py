"""Night benchmark: wall time, peak memory and sim/wall speed-up of a plan at max speed, and where
the time of one pipeline update goes (pointing -> field -> robot with the collision check, plus
message packing), measured in-process on the logic classes.

    python bench/bench_night.py [config/plans/apo_2026-12-14.yaml] [--rate-hz R] [--compose] [--stages-only]

``--rate-hz`` below the plan's 1 Hz runs fewer updates; the wall time of the 1 Hz night is then
extrapolated from the measured time per update (printed as such).
"""

import argparse
import os
import resource
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def stages(plan_path, n=50):
    import numpy as np

    from fps_coords.design import default_collision_model, read_design
    from fps_coords.instrument import Instrument
    from fps_coords.nodes.logic import FieldLogic, PointingLogic, RobotLogic, design_columns
    from fps_coords.sim.plan import load_plan
    from fps_msgs_py.joints import angles_to_joint_state
    from fps_msgs_py.topics import BORESIGHT, ROBOT_STATUS, WOK_TARGETS

    plan = load_plan(plan_path)
    slots = plan.prepare_designs(plan.schedule(), tempfile.mkdtemp(prefix="bench-night-"))
    s = slots[0]
    field, targets, _ = design_columns(s.design_file)
    inst = Instrument(plan.site)
    pl, fl = PointingLogic(plan.site), FieldLogic(inst)
    rl = RobotLogic(inst, collisions=default_collision_model(inst))
    acc = {k: [] for k in ("pointing", "boresight msg", "field", "wok msg pack+unpack", "robot (IK + collisions)",
                           "commands+status msgs")}
    for k in range(n):
        t = s.start_ns + k * 10**9
        c0 = time.perf_counter(); row = pl.compute(field_id=s.field.field_id, ra=s.field.ra, dec=s.field.dec,
                                                   position_angle=s.field.position_angle, time_ns=t)
        c1 = time.perf_counter(); brow = BORESIGHT.from_msg(BORESIGHT.to_msg({k2: [v] for k2, v in row.items()}, t))[0]
        c2 = time.perf_counter(); wok = fl.compute(targets, brow, t, None)
        c3 = time.perf_counter(); rows = WOK_TARGETS.from_msg(WOK_TARGETS.to_msg(wok, t))
        c4 = time.perf_counter(); st, _ = rl.compute({nm: rows[nm] for nm in rows.dtype.names})
        c5 = time.perf_counter(); angles_to_joint_state(st["positioner_id"], st["alpha"], st["beta"], t); ROBOT_STATUS.to_msg(st, t)
        c6 = time.perf_counter()
        for key, v in zip(acc, np.diff([c0, c1, c2, c3, c4, c5, c6])):
            acc[key].append(v * 1e3)
    print(f"per update, in-process, median of {n} (ms):")
    total = 0.0
    for key, v in acc.items():
        total += float(np.median(v))
        print(f"  {key:28s} {np.median(v):7.2f}")
    print(f"  {'serial chain total':28s} {total:7.2f}  -> {total * 36000 / 1e3:.0f} s of CPU for 36,000 updates")
    return total


def main():
    p = argparse.ArgumentParser()
    p.add_argument("plan", nargs="?", default=os.path.join(ROOT, "config", "plans", "apo_2026-12-14.yaml"))
    p.add_argument("--rate-hz", type=float, default=None)
    p.add_argument("--compose", action="store_true")
    p.add_argument("--stages-only", action="store_true")
    opts = p.parse_args()
    stages(opts.plan)
    if opts.stages_only:
        return
    from launch_scripts.night import run_night

    out = os.path.join(tempfile.mkdtemp(prefix="bench-night-"), "night.mcap")
    t0 = time.monotonic()
    res = run_night(opts.plan, compose=opts.compose, output=out, rate_hz=opts.rate_hz,
                    log=lambda line: print(line, flush=True))
    wall = time.monotonic() - t0
    s = res["summary"]
    span = sum(f["end_ns"] - f["start_ns"] for f in s["fields"] if not f["skipped"]) / 1e9
    per = res["wall_s"] / max(s["updates"], 1)
    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"night: {s['updates']} updates in {res['wall_s']:.1f} s driver wall ({wall:.1f} s incl. design generation "
          f"and start-up): {per * 1e3:.1f} ms per update, sim/wall speed-up {span / res['wall_s']:.0f}x")
    print(f"peak RSS: driver {me:.0f} MB, largest child process {kids:.0f} MB; MCAP {os.path.getsize(out) / 1e6:.0f} MB")
    if opts.rate_hz:
        n1 = span * 1.0
        print(f"extrapolated to 1 Hz ({n1:.0f} updates): {n1 * per:.0f} s wall")


if __name__ == "__main__":
    main()
