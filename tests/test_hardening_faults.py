"""Hardening (issue 7), node faults during a simulated night: every simulation node is SIGKILLed in
turn mid-night and restarted; the suite recovers, the recorder keeps everything the others
publish, the night summary reports the gap. Then the recorder itself is SIGKILLed mid-night and
its file is read back up to the last complete chunk.

How the night is driven: lockstep (max speed) with the driver's gap tolerance -- an update still
incomplete after ``GAP_S`` is given up (recorded in ``NightDriver.gaps``) and the clock moves to the
next tick, so the night survives a dead node. Each node is held dead for ``DEAD_S`` wall seconds,
then started again with its launch command (:meth:`Suite.start`), so an outage covers a few ticks.

Recovery is measured from the MCAP: the recorder's receive time of the node's first *correct*
output after the restart minus the restart time. "Correct" is judged against a fault-free reference
run of the same plan (lockstep nights are deterministic): the boresight, the centroids equal to
1e-9; the wok positions, and the BOSS fibre positions of the commanded arm angles, within 1 um --
the guider's history lost a few points in the outages, so later scales differ by a fraction of a ppm;
the design node: its field message of the field being observed; the guider: its first applied
scale within 5 ppm of the truth again (a restarted guider starts from the site default: nothing
else holds its filter state, so it has to re-converge).

The tables are printed (``-s`` shows them); the report of issue 7 quotes them.
"""

import collections
import os
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from nodes_helpers import ROOT  # noqa: E402

from fps_coords.log.reader import LogReader  # noqa: E402
from fps_coords.sim.plan import iso, load_plan  # noqa: E402
from fps_coords.sim.summary import CONVERGED_PPM, NightSummary, TOPICS as SUMMARY_TOPICS  # noqa: E402
from fps_msgs_py.joints import joint_state_to_angles  # noqa: E402
from fps_msgs_py.stamps import stamp_to_ns  # noqa: E402
from fps_msgs_py.topics import (BORESIGHT, DESIGN_FIELD, GUIDER_CENTROIDS, GUIDER_EXPECTED, GUIDER_SCALE,  # noqa: E402
                                ROBOT_COMMANDS, ROBOT_MOVES, ROBOT_STATUS, SIM_TRUTH, WOK_TARGETS)
from launch_scripts.launch_suite import launch  # noqa: E402
from launch_scripts.night import sim_nodes, start_recorder, suite_parameters, wait_recorder_ready  # noqa: E402

SHORT = os.path.join(ROOT, "config", "plans", "short_apo.yaml")
GAP_S = 2.0  # wall seconds the driver waits for an update before recording a gap
DEAD_S = 3.0  # wall seconds a killed node stays dead before its restart
RECOVER_S = 15.0  # stated bound: restart -> first correct output of the node (start-up ~1-2 s, discovery, a tick)
GUIDER_RECOVER_ITERATIONS = 15  # a restarted guider is within 5 ppm again after this many iterations

#: node -> its output topic (the one whose first correct message after the restart is "recovered")
OUTPUT = {"design": DESIGN_FIELD.name, "pointing": BORESIGHT.name, "field": WOK_TARGETS.name,
          "robot": ROBOT_COMMANDS.name, "camera": GUIDER_CENTROIDS.name, "guider": GUIDER_SCALE.name}
#: node -> topics that do not depend on it: they must go on through its outage, every tick recorded
INDEPENDENT = {
    "design": (BORESIGHT.name, SIM_TRUTH.name),  # the rest follows the design node's (wrong) start-up field
    "pointing": (SIM_TRUTH.name,),  # everything else is driven by the boresight
    "field": (BORESIGHT.name, GUIDER_EXPECTED.name, SIM_TRUTH.name),
    "robot": (BORESIGHT.name, WOK_TARGETS.name, GUIDER_EXPECTED.name, GUIDER_CENTROIDS.name, GUIDER_SCALE.name,
              SIM_TRUTH.name),
    "camera": (BORESIGHT.name, WOK_TARGETS.name, ROBOT_COMMANDS.name, ROBOT_STATUS.name, GUIDER_EXPECTED.name,
               SIM_TRUTH.name),
    "guider": (BORESIGHT.name, WOK_TARGETS.name, ROBOT_COMMANDS.name, ROBOT_STATUS.name, GUIDER_CENTROIDS.name,
               SIM_TRUTH.name),
}
#: (node, field index, tick in the field's window, wall s dead): guider last (it resets the scale); the
#: design node in field 2 (it comes back with its start-up design, field 1), dead only 0.5 s since
#: nothing waits for it (the night runs on at ~30 ticks a second meanwhile)
FAULTS = (("pointing", 0, 15, DEAD_S), ("field", 0, 35, DEAD_S), ("robot", 0, 55, DEAD_S), ("camera", 0, 75, DEAD_S),
          ("design", 1, 5, 0.5), ("guider", 1, 60, DEAD_S))
DISCOVERY_S = 3.0  # a restarted node's messages this soon after its restart may precede the recorder's match
STREAMS = (BORESIGHT.name, WOK_TARGETS.name, ROBOT_COMMANDS.name, ROBOT_STATUS.name, GUIDER_EXPECTED.name,
           GUIDER_CENTROIDS.name, GUIDER_SCALE.name, SIM_TRUTH.name, DESIGN_FIELD.name, ROBOT_MOVES.name)


class ReceivedSummary(NightSummary):
    """The driver's summary, also keeping (stamp, receive ns) of every message it got per topic."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.received = collections.defaultdict(list)

    def add(self, topic, log_time_ns, publish_time_ns, msg):
        self.received[topic].append((stamp_to_ns(msg.header.stamp), log_time_ns))
        super().add(topic, log_time_ns, publish_time_ns, msg)


def wait_until(pred, timeout, what, stop=None):
    deadline = time.monotonic() + timeout
    while not pred():
        if stop is not None and stop.is_set():
            raise RuntimeError(f"stopped while waiting for {what}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.005)  # polling the driver's clock, which another thread advances


def shm_clean():
    """SIGKILLed participants leave /dev/shm/fastrtps_* files; remove the ones nobody uses."""
    venv_bin = os.path.join(ROOT, ".venv", "bin")
    fastdds = os.path.join(venv_bin, "fastdds")
    if os.path.exists(fastdds):
        env = dict(os.environ, PATH=venv_bin + os.pathsep + os.environ.get("PATH", ""))
        subprocess.run([fastdds, "shm", "clean"], env=env, capture_output=True, timeout=60)


def run_night_with(plan_path, workdir, *, faults=(), recorder_kill=None, gap_s=GAP_S, rate_hz=None, watch=None):
    """The night of ``run_night`` (same recorder, suite, lockstep driver), with a fault thread:
    ``faults`` (node, field index, tick, dead s) are SIGKILLed at that tick and restarted ``dead s`` later;
    ``recorder_kill`` (field index, tick) SIGKILLs the recorder (not restarted); ``rate_hz`` overrides
    the plan's boresight rate; ``watch(suite, recorder, stop)`` runs in a thread during the night
    (its return value is ``result["watch"]``). Returns a dict."""
    from fps_coords.sim.driver import NightDriver

    plan = load_plan(plan_path)
    slots = plan.schedule(rate_hz)
    plan.prepare_designs(slots, str(workdir))
    params = suite_parameters(plan, slots, rate_hz)
    out = str(workdir / "night.mcap")
    lines, events, errors = [], [], []
    log_fh = open(workdir / "nodes.log", "w", encoding="utf-8")
    recorder = start_recorder(out, dict(plan_name=plan.name), plan.site.name, plan.path, stdout=log_fh, stderr=log_fh)
    driver = NightDriver(plan, slots, summary=ReceivedSummary(), log=lines.append, gap_s=gap_s)
    suite, stop = None, threading.Event()
    at = lambda k, tick: slots[k].start_ns + tick * plan.period_ns  # noqa: E731

    def inject():
        try:
            todo = [(at(k, tick), node, dead_s) for node, k, tick, dead_s in faults]
            if recorder_kill is not None:
                todo.append((at(*recorder_kill), "recorder", None))
            for t, node, dead_s in sorted(todo):
                wait_until(lambda: driver.now_ns >= t, 300, f"the tick {iso(t)} to kill {node}", stop)
                owner = recorder if node == "recorder" else suite
                proc = owner.processes[node]
                ev = dict(node=node, kill_sim=driver.now_ns, kill_wall=time.time_ns(), pid=proc.pid)
                os.killpg(proc.pid, signal.SIGKILL)
                ev["code"] = proc.wait(timeout=10)
                if node != "recorder":
                    stop.wait(dead_s)
                    ev.update(restart_sim=driver.now_ns, restart_wall=time.time_ns())
                    suite.start(node)
                events.append(ev)
        except Exception as exc:  # noqa: BLE001 - reported by the main thread
            errors.append(exc)

    watched = []

    def watcher():
        try:
            watched.append(watch(suite, recorder, stop))
        except Exception as exc:  # noqa: BLE001 - reported by the main thread
            errors.append(exc)

    threads = [threading.Thread(target=inject, daemon=True)]
    if watch is not None:
        threads.append(threading.Thread(target=watcher, daemon=True))
    try:
        wait_recorder_ready(driver)
        suite = launch(sim_nodes(plan), params, stdout=log_fh, stderr=log_fh)
        for th in threads:
            th.start()
        driver.run()
    finally:
        stop.set()
        for th in threads:
            if th.is_alive():
                th.join(timeout=30)
        codes = suite.shutdown() if suite is not None else {}
        driver.close()
        codes.update(recorder.shutdown())
        log_fh.close()
        shm_clean()
    assert not errors, errors
    return dict(plan=plan, slots=slots, output=out, lines=lines, events=events, codes=codes, gaps=driver.gaps,
                received=driver.summary.received, driver_summary=driver.summary,
                watch=watched[0] if watched else None)


def read_log(path, recover=False):
    """{topic: [(stamp, log ns, value)]} of the stream topics; value compact per topic."""
    out = {t: [] for t in STREAMS}
    with LogReader(path, recover=recover) as r:
        for m in r.messages(topics=STREAMS):
            t = stamp_to_ns(m.message.header.stamp)
            if m.topic == ROBOT_COMMANDS.name:
                ids, a, b = joint_state_to_angles(m.message)
                v = (np.asarray(ids), np.asarray(a), np.asarray(b))  # deg
            elif m.topic == WOK_TARGETS.name:
                rows = WOK_TARGETS.from_msg(m.message)
                v = (rows["x_wok"].copy(), rows["y_wok"].copy(), int(rows["field_id"][0]) if len(rows) else -1)
            elif m.topic == GUIDER_CENTROIDS.name:
                rows = GUIDER_CENTROIDS.from_msg(m.message)
                v = (rows["x_pix"].copy(), rows["y_pix"].copy())
            elif m.topic == BORESIGHT.name:
                row = BORESIGHT.from_msg(m.message)[0]
                v = (float(row["alt"]), float(row["az"]), int(row["field_id"]))
            elif m.topic == GUIDER_SCALE.name:
                v = float(GUIDER_SCALE.from_msg(m.message)[0]["applied_scale"])
            elif m.topic == DESIGN_FIELD.name:
                v = int(DESIGN_FIELD.from_msg(m.message)[0]["field_id"])
            else:
                v = None
            out[m.topic].append((t, m.log_time_ns, v))
        damage, size, has_summary = r.damage, r.size, r.has_summary
    return out, dict(damage=damage, size=size, has_summary=has_summary)


_INSTRUMENT = {}


def fibre_wok(ids, alpha, beta):
    """Wok x, y (mm) of each robot's BOSS fibre at the commanded angles (deg)."""
    from fps_coords.instrument import Instrument

    inst = _INSTRUMENT.setdefault("APO", Instrument("APO"))
    x, y, _ = inst.convert(alpha, beta, from_frame="positioner", to_frame="wok", robot=ids, fiber="boss")
    return np.nan_to_num(x), np.nan_to_num(y)


def _close(a, b, tol):
    return all(np.shape(x) == np.shape(y) and np.allclose(x, y, rtol=0, atol=tol) for x, y in zip(a, b))


def correct(node, value, stamp, ref, plan, field_id):
    """Is ``value`` (the node's output at ``stamp``) what a fault-free night gives?"""
    if node == "design":
        return value == field_id
    if node == "guider":
        return stamp > 0 and abs(value / float(plan.truth.scale(stamp)) - 1) * 1e6 < CONVERGED_PPM
    r = ref.get(stamp)
    if r is None:
        return False
    if node == "pointing":
        return value[2] == r[2] and _close(value[:2], r[:2], 1e-9)
    if node == "field":
        return value[2] == r[2] and _close(value[:2], r[:2], 1e-3)
    if node == "robot":  # compared where the fibres go: near beta 180 a nm moves alpha by 0.1 deg
        return np.array_equal(value[0], r[0]) and _close(fibre_wok(*value), fibre_wok(*r), 1e-3)
    return _close(value, r, 1e-9)  # camera


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    res = run_night_with(SHORT, tmp_path_factory.mktemp("reference"))
    assert not res["gaps"], res["gaps"]
    log, _ = read_log(res["output"])
    return res, {topic: {t: v for t, _, v in msgs} for topic, msgs in log.items()}


@pytest.fixture(scope="module")
def faulty(tmp_path_factory):
    return run_night_with(SHORT, tmp_path_factory.mktemp("faults"), faults=FAULTS)


@pytest.mark.slow
def test_every_node_killed_and_restarted_the_night_recovers(reference, faulty):
    _, ref = reference
    res = faulty
    plan, slots = res["plan"], res["slots"]
    assert res["codes"] and all(c == 0 for c in res["codes"].values()), res["codes"]  # the restarted ones exit 0
    assert [e["node"] for e in res["events"]] == [f[0] for f in FAULTS]
    assert all(e["code"] == -signal.SIGKILL for e in res["events"]), res["events"]
    log, info = read_log(res["output"])
    assert info["has_summary"] and info["damage"] is None
    p = plan.period_ns
    ticks = [t for s in slots for t in range(s.start_ns, s.end_ns, p)]
    stamps = {topic: {t for t, _, _ in msgs} for topic, msgs in log.items()}
    field_of = {t: s.field.field_id for s in slots for t in range(s.start_ns, s.end_ns, p)}

    # 1. the recorder kept every message the driver received on the summary topics, except a restarted
    # node's first ones, published before the recorder had discovered the new process
    missed = collections.Counter()
    for topic in SUMMARY_TOPICS:
        for t, lt in res["received"][topic]:
            if t in stamps[topic]:
                continue
            who = [e["node"] for e in res["events"]
                   if OUTPUT[e["node"]] == topic and 0 <= lt - e["restart_wall"] < DISCOVERY_S * 1e9]
            if not who and topic in (BORESIGHT.name, GUIDER_SCALE.name):
                # latched = keep last 1 on the publisher: under load the next row can replace one the
                # recorder has not acknowledged yet (test_night_short allows the same for the scale)
                missed["latched overwrite"] += 1
                continue
            assert who, f"the recorder lost {topic} stamped {iso(t)}, received by the driver, not after a restart"
            missed[who[0]] += 1
    assert missed["latched overwrite"] <= 5, missed

    rows = []
    for ev, (node, k, tick, _) in zip(res["events"], FAULTS):
        topic = OUTPUT[node]
        after = [(t, lt, v) for t, lt, v in log[topic] if lt > ev["restart_wall"]]
        first_any = after[0] if after else None
        fid = slots[k].field.field_id
        good = next(((t, lt, v) for t, lt, v in after if correct(node, v, t, ref[topic], plan, fid)), None)
        assert first_any is not None, f"{node}: no {topic} at all after its restart"
        assert good is not None, f"{node}: no correct {topic} after its restart (first: {first_any[:2]})"
        recover_s = (good[1] - ev["restart_wall"]) / 1e9
        # the outage in ticks: from the kill to the node's first correct output
        out_ticks = [t for t in ticks if ev["kill_sim"] <= t <= max(good[0], ev["restart_sim"])]
        lost = {tp: sum(t not in stamps[tp] for t in out_ticks) for tp in STREAMS if tp != DESIGN_FIELD.name}
        # 2. topics independent of the dead node are continuous through its outage, every tick
        # (the kill tick itself excepted: once, a robot SIGKILLed mid-update cost the field node's wok of that
        # tick to every reader -- counted in the table as "at kill")
        at_kill = [tp for tp in INDEPENDENT[node] if ev["kill_sim"] not in stamps[tp]]
        for tp in INDEPENDENT[node]:
            later = [iso(t) for t in out_ticks if t not in stamps[tp] and t != ev["kill_sim"]]
            assert not later, (node, tp, later)
        assert len(at_kill) <= 1, (node, at_kill)
        recover_extra = f", at kill: {at_kill[0].rsplit('/', 1)[-1]}" if at_kill else ""
        if node == "guider":
            scales = [(t, v) for t, _, v in log[GUIDER_SCALE.name] if t >= ev["restart_sim"]]
            iterations = next(i for i, (t, v) in enumerate(scales) if t == good[0])
            assert iterations <= GUIDER_RECOVER_ITERATIONS, scales[:20]
            recover_note = f"{iterations} iterations to < {CONVERGED_PPM:g} ppm"
        else:
            assert recover_s < RECOVER_S, (node, recover_s)
            recover_note = f"first output {(first_any[1] - ev['restart_wall']) / 1e9:.2f} s"
        recover_note += recover_extra
        if node == "design":  # it came back with field 1: wok targets of the wrong field until the driver re-set it
            wrong = sum(1 for t, _, v in log[WOK_TARGETS.name] if t in out_ticks and v[2] != fid)
            recover_note += f", {wrong} wrong-field wok"
        rows.append((node, (ev["restart_wall"] - ev["kill_wall"]) / 1e9, len(out_ticks), recover_s, recover_note,
                     {tp: n for tp, n in lost.items() if n}, missed[node]))

    # 3. the driver gave up only updates inside outages, and the summary reports them as gaps
    in_outage = set()
    for ev, row in zip(res["events"], rows):
        in_outage |= {t for t in ticks if ev["kill_sim"] <= t <= ev["kill_sim"] + (row[2] + 2) * p}
    gap_ticks = [t for t, _, _ in res["gaps"]]
    assert gap_ticks and set(gap_ticks) <= in_outage, [iso(t) for t in gap_ticks]
    summary = NightSummary()
    with LogReader(res["output"]) as r:
        summary.feed(r.messages(topics=SUMMARY_TOPICS))
    s = summary.finish(slots, plan.truth, period_ns=p)
    no_cmd = [t for f in s["fields"] for t in f["no_command_ns"]]
    assert set(no_cmd) == {t for t in ticks if t not in stamps[ROBOT_COMMANDS.name]}
    assert s["no_command"] == len(no_cmd) > 0 and set(no_cmd) <= in_outage
    from fps_coords.sim.summary import format_summary

    text = format_summary(s, plan)
    assert any(line.startswith("gaps: field s1:") for line in text), text
    # every field kept most of its updates and ended on the right field, converged again
    for f in s["fields"]:
        assert f["updates"] >= 100 and f["targets"] == 500, f
    assert abs(s["scale_error_ppm"][-1]) < CONVERGED_PPM

    print("\nnode faults on the short plan (lockstep, gap after %g s, each node dead %g s):" % (GAP_S, DEAD_S))
    print(f"{'killed':>8} {'outage s':>8} {'ticks':>5} {'recover s':>9}  {'note':<28} {'rec. missed':>11}"
          f"  ticks without a message, per topic")
    for node, outage, nt, rec, note, lost, miss in rows:
        print(f"{node:>8} {outage:8.2f} {nt:5d} {rec:9.2f}  {note:<28} {miss:>11}  {lost or '-'}")
    for line in res["lines"]:
        print(line)
    print(f"recorder missed {missed['latched overwrite']} latched rows away from any restart")
    print(f"driver gaps: {len(gap_ticks)}; summary: {s['no_command']} updates with no robot command")
    for line in text:
        if line.startswith("gaps:"):
            print(line)


@pytest.mark.slow
def test_sigkilled_recorder_mid_night_readable_to_last_chunk(tmp_path):
    chunk_s = 1.0  # config/nodes/recorder.yaml chunk_seconds
    res = run_night_with(SHORT, tmp_path, recorder_kill=(1, 30))
    (ev,) = res["events"]
    assert ev["code"] == -signal.SIGKILL
    codes = dict(res["codes"])
    assert codes.pop("recorder") == -signal.SIGKILL and all(c == 0 for c in codes.values()), res["codes"]
    with LogReader(res["output"]) as r:  # no summary (the kill came before finish): scanned, never trusted
        assert not r.has_summary
    log, info = read_log(res["output"], recover=True)
    assert not info["has_summary"]
    kill = ev["kill_wall"]
    lines = []
    total_got = total_lost = 0
    worst = 0.0
    for topic in SUMMARY_TOPICS:
        first = {}
        for t, lt in res["received"][topic]:
            first.setdefault(t, lt)
        before = [(t, lt) for t, lt in first.items() if lt < kill]  # distinct stamps received before the kill
        got = {t for t, _, _ in log[topic]}
        lost = [(t, lt) for t, lt in before if t not in got]
        # everything lost was received within about one chunk period of the kill
        for t, lt in lost:
            worst = max(worst, (kill - lt) / 1e9)
        assert all((kill - lt) / 1e9 < chunk_s + 0.5 for _, lt in lost), (topic, [(kill - lt) / 1e9 for _, lt in lost])
        assert len(got) > 0
        total_got += len(got)
        total_lost += len(lost)
        lines.append(f"{topic:>24} {len(before):>6} {len(got):>9} {len(lost):>5}")
    last = max(lt for msgs in log.values() for _, lt, _ in msgs)
    print(f"\nrecorder SIGKILLed at {iso(ev['kill_sim'])} (sim); file {info['size']} bytes, damage: {info['damage']}")
    print(f"last recovered message {(kill - last) / 1e9:.2f} s before the kill (chunk_seconds {chunk_s:g});"
          f" oldest lost message received {worst:.2f} s before it")
    print(f"{'topic':>24} {'before':>6} {'recovered':>9} {'lost':>5}")
    for line in lines:
        print(line)
    print(f"{'total':>24} {total_got + total_lost:>6} {total_got:>9} {total_lost:>5}")
    assert (kill - last) / 1e9 < chunk_s + 0.5
