"""Run a simulated night: a night plan through the whole node suite on sim time, recorded to MCAP.

    python launch_scripts/night.py config/plans/apo_2026-12-14.yaml              # max speed, processes
    python launch_scripts/night.py config/plans/short_apo.yaml --speed 600       # 600x real time
    python launch_scripts/night.py PLAN --compose -o night.mcap --rate-hz 0.1

The plan is loaded and validated (and its generated designs written) before any process starts;
then every node runs as its own process (``--compose``: one process) with ``use_sim_time``, the
recorder writes every topic to one MCAP file, and the driver (this process) publishes ``/clock``
and sequences the fields. One progress line per field, a summary at the end (computed from the
recorded log). Ctrl-C stops the night cleanly: every process is shut down, the MCAP is finished,
the summary of what ran is printed, exit code 0.
"""

import argparse
import os
import signal
import sys
import threading
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(_HERE)
if _ROOT not in sys.path:  # run as a script from a checkout
    sys.path.insert(0, _ROOT)

from fps_coords.errors import FPSError  # noqa: E402
from fps_coords.sim.plan import PlanError, hhmm, load_plan  # noqa: E402
from fps_coords.sim.summary import TOPICS as SUMMARY_TOPICS, NightSummary, format_summary, log_topics  # noqa: E402
from fps_msgs_py.env import configure_ros_environment  # noqa: E402
from launch_scripts.launch_suite import Suite, default_params_dir, format_value, launch  # noqa: E402

SIM_NODES = ("design", "pointing", "field", "robot", "guider", "camera")


def first_design_id(path):
    """design_id of a design file (the pointing node starts on the night's first design)."""
    from fps_coords.nodes.logic import design_columns

    return int(design_columns(path)[0]["design_id"])


#: Lockstep: the field node waits this long (wall s) for the guider's answer to the previous update,
#: so the scale in force depends on the stamps only and reruns are identical (0 in real time).
LOCKSTEP_SCALE_WAIT_S = 5.0


def suite_parameters(plan, slots, rate_hz=None, lockstep=True):
    """{node: {param: value}} of the simulation nodes for ``plan`` (sim time, site, truth): the
    nodes of :func:`sim_nodes` (the positioners only when the plan moves robots)."""
    first = next(s for s in slots if not s.skipped)
    site = plan.site.name
    common = {"use_sim_time": True}
    out = dict(
        design={**common, "design_file": first.design_file},
        pointing={**common, "site": site, "rate_hz": float(rate_hz or plan.rate_hz),
                  "altitude_limit": float(plan.altitude_limit), "field_id": first.field.field_id,
                  "design_id": first_design_id(first.design_file),
                  "ra": first.field.ra, "dec": first.field.dec, "position_angle": first.field.position_angle},
        field={**common, "site": site, "scale_wait_s": LOCKSTEP_SCALE_WAIT_S if lockstep else 0.0},
        robot={**common, "site": site, "trajectories": bool(plan.robots.moves),
               "broken_ids": [int(b) for b in plan.robots.broken] or [0]},
        guider={**common, "site": site},
        camera={**common, "site": site, **plan.truth.camera_parameters()},
        positioners={**common, "site": site, "seed": int(plan.robots.seed),
                     "blind_error_um": float(plan.robots.blind_error_um),
                     "broken_ids": [int(b) for b in plan.robots.broken] or [0]},
        fvc_camera={**common, "site": site, "seed": int(plan.fvc.seed), "turbulence_um": float(plan.fvc.turbulence_um),
                    "dark_fraction": float(plan.fvc.dark_fraction)},
        fvc={**common, "site": site, "max_images": int(plan.fvc.max_images),
             "target_p90_um": float(plan.fvc.target_p90_um)},
    )
    return {k: v for k, v in out.items() if k in sim_nodes(plan)}


def sim_nodes(plan):
    """The simulation's nodes: SIM_NODES, the simulated positioners when the plan moves robots, and
    the simulated FVC camera with the FVC node when its FVC is on."""
    return SIM_NODES + (("positioners",) if plan.robots.moves else ()) + (("fvc_camera", "fvc") if plan.fvc.on else ())


def recorder_command(path, metadata, site, plan_path, python=None):
    """argv of the recorder node process (fps_coords.nodes.recorder, issue 5)."""
    cmd = [python or sys.executable, "-m", "fps_coords.nodes.recorder", "--ros-args"]
    yaml_path = os.path.join(default_params_dir(), "recorder.yaml")
    if os.path.exists(yaml_path):
        cmd += ["--params-file", yaml_path]
    for k, v in dict(output=os.path.abspath(path), site=site, plan=os.path.abspath(plan_path),
                     metadata=[f"{k}={v}" for k, v in metadata.items()] or [""]).items():
        cmd += ["-p", f"{k}:={format_value(v)}"]
    return cmd


def start_recorder(path, metadata, site, plan_path, stdout=None, stderr=None):
    """Start the recorder as its own process (also with --compose, so recording never competes
    with the nodes' executor). Returns a :class:`Suite` of one process, or None when the
    recorder is not installed."""
    import importlib.util

    if importlib.util.find_spec("fps_coords.nodes.recorder") is None:
        return None
    return Suite({"recorder": recorder_command(path, metadata, site, plan_path)}, stdout=stdout, stderr=stderr)


def wait_recorder_ready(driver, timeout=60.0):
    """Until the recorder subscribes to the summary topics (so nothing of the night is missed)."""
    n = driver.node
    driver.spin_until(lambda: all(n.count_subscribers(t) >= 2 for t in SUMMARY_TOPICS), timeout,
                      "the recorder to subscribe", republish=False)


def run_night(plan_path, *, speed=None, compose=False, output=None, rate_hz=None, record=True, workdir=None,
              keep_commands=False, stop=None, log=print, node_output=None):
    """Load, validate, run and summarise a night. Returns a dict: plan, slots, summary (dict),
    lines (the report), output (MCAP path or None), codes (exit codes), interrupted, wall_s,
    node_log (the nodes' output file, None when the caller gave ``node_output``)."""
    plan = load_plan(plan_path)  # PlanError before anything starts
    slots = plan.schedule(rate_hz)
    output = output or f"night-{plan.name}.mcap"
    os.makedirs(os.path.dirname(os.path.abspath(output)), exist_ok=True)  # else the recorder cannot open it
    workdir = workdir or os.path.splitext(os.path.abspath(output))[0] + ".designs"
    for s in slots:
        if s.skipped:
            log(f"night: field {s.field.name} will be skipped: {s.reason}")
    if not any(not s.skipped for s in slots):
        raise PlanError(f"{plan.path}: no field of the plan can be observed")
    plan.prepare_designs(slots, workdir)
    params = suite_parameters(plan, slots, rate_hz, lockstep=speed is None)

    configure_ros_environment()
    from fps_coords.sim.driver import NightDriver, NightInterrupted

    own_log = node_output is None
    if own_log:
        os.makedirs(workdir, exist_ok=True)
        node_output = open(os.path.join(workdir, "nodes.log"), "w", encoding="utf-8")
    recorder = None
    meta = dict(plan_name=plan.name, site=plan.site.name, speed="max" if speed is None else str(speed),
                rate_hz=str(plan.rate_hz), truth_seed=str(plan.truth.seed),
                initial_error_ppm=str(plan.truth.initial_error_ppm))
    if record:
        recorder = start_recorder(output, meta, plan.site.name, plan.path, stdout=node_output, stderr=node_output)
        if recorder is None:
            log("night: fps_coords.nodes.recorder is not installed: nothing is recorded")
    summary = NightSummary(keep_commands=keep_commands)
    driver = NightDriver(plan, slots, speed=speed, summary=summary, stop=stop, log=log)
    suite = None
    wall0 = time.monotonic()
    interrupted = False

    def progress(s, wall_s):
        k = slots.index(s) + 1
        if s.skipped:
            log(f"[{k}/{len(slots)}] {s.field.name} (field {s.field.field_id}) skipped: {s.reason}")
            return
        f = summary.finish([s], plan.truth)["fields"][0]
        log(f"[{k}/{len(slots)}] {s.field.name} (field {s.field.field_id}) {hhmm(s.start_ns)}-{hhmm(s.end_ns)} UTC, "
            f"{s.n_exposures} x {s.field.exposure_s:g} s: {f['updates']} updates, placed {f['placed_min']}/"
            f"{f['targets']}, unreachable {f['unreachable_max']}, outside {f['outside_max']}, lost {f['lost_max']}, "
            f"guider err {f['scale_err_ppm_last']:+.2f} ppm, placement <= {f['placement_um_max']:.2f} um, "
            f"{wall_s:.1f} s wall" + (f" ({s.note})" if s.note else ""))

    try:
        if recorder is not None:
            wait_recorder_ready(driver)
        suite = launch(sim_nodes(plan), params, compose=compose, stdout=node_output, stderr=node_output)
        driver.run(progress)
    except NightInterrupted:
        interrupted = True
        log("night: interrupted; shutting down")
    finally:
        wall_s = time.monotonic() - wall0
        codes = {}
        if suite is not None:
            codes.update(suite.shutdown())
        driver.close()
        if recorder is not None:
            codes.update(recorder.shutdown())
        if own_log:
            node_output.close()
    result = dict(plan=plan, slots=slots, output=output if recorder is not None else None, codes=codes,
                  interrupted=interrupted, wall_s=wall_s, probed=summary,
                  node_log=os.path.join(workdir, "nodes.log") if own_log else None)
    if recorder is not None and os.path.exists(output):
        from fps_coords.log.reader import LogReader

        with LogReader(output) as reader:  # the summary is the log's, not the driver's
            logged = NightSummary(keep_commands=keep_commands).feed(reader.messages(topics=log_topics()))
        result["logged"] = logged
    else:
        logged = summary
    ran = [s for s in slots if s.skipped or s.start_ns <= driver.now_ns] if interrupted else slots
    result["summary"] = logged.finish(ran, plan.truth, period_ns=plan.period_ns)
    result["lines"] = format_summary(result["summary"], plan, wall_s)
    return result


def main(argv=None):
    p = argparse.ArgumentParser(prog="fps-night", description=__doc__.splitlines()[0])
    p.add_argument("plan", help="night plan YAML (config/plans/...)")
    p.add_argument("--speed", default="max", help="sim/wall speed factor, or 'max' (lockstep, as fast as the nodes)")
    p.add_argument("--compose", action="store_true", help="all nodes in one process")
    p.add_argument("-o", "--output", default=None, help="MCAP file (default night-<plan name>.mcap)")
    p.add_argument("--rate-hz", type=float, default=None, help="boresight updates per sim second (default: plan's)")
    p.add_argument("--workdir", default=None, help="generated designs and node logs (default <output>.designs/)")
    p.add_argument("--no-record", action="store_true", help="do not record (summary from the probed topics)")
    p.add_argument("--network", action="store_true", help="discovery on the LAN (SUBNET) unless "
                   "ROS_AUTOMATIC_DISCOVERY_RANGE is set; default LOCALHOST")
    opts = p.parse_args(argv)
    configure_ros_environment(network=opts.network)  # the nodes and the recorder inherit it
    if opts.speed == "max":
        speed = None
    else:
        try:
            speed = float(opts.speed)
            if not speed > 0:
                raise ValueError
        except ValueError:
            p.error(f"--speed {opts.speed!r}: a positive number or 'max'")
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        res = run_night(opts.plan, speed=speed, compose=opts.compose, output=opts.output, rate_hz=opts.rate_hz,
                        record=not opts.no_record, workdir=opts.workdir, stop=stop,
                        log=lambda line: print(line, flush=True))
    except PlanError as exc:
        print(f"fps-night: bad plan: {exc}", file=sys.stderr)
        return 2
    except FPSError as exc:
        print(f"fps-night: {exc}", file=sys.stderr)
        return 1
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    for line in res["lines"]:
        print(line)
    if res["output"]:
        print(f"recorded: {res['output']}")
    bad = {n: c for n, c in res["codes"].items() if c != 0}
    for n, c in bad.items():
        print(f"fps-night: {n} exited with {c}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
