"""One truth for the numbers: the fps-night summary, the report's table, the night plot and
fps-plot wok all take their per-field figures from one log through the same function
(fps_coords.sim.summary.log_figures), and agree field by field -- on a real lockstep night (the
fields-change-every-minute LCO plan: 8 fields, 7 field changes)."""

import os

import numpy as np
import pytest

pytest.importorskip("matplotlib")
rclpy = pytest.importorskip("rclpy")

from nodes_helpers import ROOT, assert_night_exited_cleanly  # noqa: E402

from fps_coords.log.inspect import summary as inspect_summary  # noqa: E402
from fps_coords.plot.logdata import read_night, scene_from_log  # noqa: E402
from fps_coords.plot.night import _field_spans, draw_night, night_series  # noqa: E402
from fps_coords.plot.report import build_report, summary_rows  # noqa: E402
from fps_coords.sim.plan import iso  # noqa: E402
from fps_coords.sim.summary import NightSummary, log_figures  # noqa: E402
from launch_scripts.night import run_night  # noqa: E402

PLAN = os.path.join(ROOT, "config", "plans", "fast_changes_lco.yaml")
KEYS = ("field_id", "start_ns", "end_ns", "updates", "targets", "placed_min", "unreachable_max", "outside_max",
        "lost_max", "placement_um_max", "scale_err_ppm_last", "design_id", "guider_iterations")


@pytest.fixture(scope="module")
def night(tmp_path_factory):
    d = tmp_path_factory.mktemp("truth")
    res = run_night(PLAN, output=str(d / "night.mcap"), log=lambda line: None)
    assert_night_exited_cleanly(res)
    return res, log_figures(res["output"]), read_night(res["output"])


def fields(summary):
    return [f for f in summary["fields"] if not f["skipped"]]


def test_windows_are_the_plans_and_the_warmup_is_in_no_field(night):
    res, fig, data = night
    assert fig["source"].startswith("plan ") and fig["plan"].name == res["plan"].name
    assert fig["windows"] == {s.field.field_id: (s.start_ns, s.end_ns) for s in res["slots"] if not s.skipped}
    first = min(w[0] for w in fig["windows"].values())
    # the night's first update (the warm-up, 30 min before the first field) is outside every window
    assert data.boresight["time_ns"].min() < first - 20 * 60 * 10**9
    spans = _field_spans(data)
    t0 = data.start_ns
    assert [(f, round(h0 * 3.6e12) + t0, round(h1 * 3.6e12) + t0) for f, h0, h1 in spans] == \
        [(f, w0, w1) for f, (w0, w1) in fig["windows"].items()]


def test_summary_lines_are_the_log_figures(night):
    res, fig, _ = night
    a, b = fields(res["summary"]), fields(fig["summary"])
    assert len(a) == len(b) == 8
    for x, y in zip(a, b):
        for k in KEYS:
            assert x[k] == y[k] or (isinstance(x[k], float) and np.isnan(x[k]) and np.isnan(y[k])), (k, x[k], y[k])
    for f, line in zip(b, [ln for ln in res["lines"] if ln.strip().startswith("c")]):
        cols = line.split()
        assert cols[0] == f["name"] and int(cols[1]) == f["field_id"] and int(cols[4]) == f["updates"]
        assert (int(cols[6]), int(cols[7]), int(cols[8]), int(cols[9])) == \
            (f["placed_min"], f["unreachable_max"], f["outside_max"], f["lost_max"])
        assert float(cols[11]) == pytest.approx(f["placement_um_max"], abs=5e-4)


def test_report_table_is_the_summary(night):
    res, fig, data = night
    rows = {r["field"]: r for r in summary_rows(data)}
    for f in fields(fig["summary"]):
        r = rows[str(f["field_id"])]
        assert r["design"] == str(f["design_id"])
        assert r["start"].startswith(iso(f["start_ns"])[:19].replace("T", " ")) or \
            r["start"].startswith(iso(f["start_ns"])[:19])
        assert int(r["updates"]) == f["updates"] and int(r["targets"]) == f["targets"]
        assert int(r["placed"]) == f["placed_min"] and int(r["unreachable"]) == f["unreachable_max"]
        assert int(r["outside"]) == f["outside_max"] and int(r["collision"]) == f["lost_max"]
        assert float(r["placement_um"]) == pytest.approx(f["placement_um_max"], abs=5e-4)
        assert r["fits"] == f"{f['guider_iterations']} / {f['guider_iterations']}"  # every fit of the field accepted
    assert int(rows["all"]["updates"]) == sum(f["updates"] for f in fields(fig["summary"]))
    html = build_report(res["output"], wok_per_field=False)
    for f in fields(fig["summary"]):
        assert f"id='field_{f['field_id']}'" in html and f"id='night_{f['field_id']}'" in html


def test_night_plot_series_are_the_summary(night):
    _, fig, data = night
    s = night_series(data)
    t0 = data.start_ns
    x, y = s["placement_max"]
    for f in fields(fig["summary"]):
        inwin = (x >= (f["start_ns"] - t0) / 3.6e12 - 1e-12) & (x <= (f["end_ns"] - t0) / 3.6e12 + 1e-12)
        assert inwin.sum() == f["updates"]
        assert np.nanmax(y[inwin]) == f["placement_um_max"]
    per = night_series(data, fig["summary"]["fields"][2]["field_id"])
    assert np.nanmax(per["placement_max"][1]) == fig["summary"]["fields"][2]["placement_um_max"]
    draw_night(data)  # draws


def test_wok_picture_at_mid_window_has_the_fields_design_and_counts(night):
    res, fig, _ = night
    summ = NightSummary()
    from fps_coords.log.reader import LogReader
    from fps_coords.sim.summary import TOPICS

    with LogReader(res["output"]) as r:
        summ.feed(r.messages(topics=TOPICS))
    for f in fields(fig["summary"]):
        scene = scene_from_log(res["output"], field_id=f["field_id"])
        mid = (f["start_ns"] + f["end_ns"]) // 2
        assert f["start_ns"] <= scene.time_ns <= mid  # the update at (or just before) mid-window
        assert scene.field_id == f["field_id"] and scene.design_id == f["design_id"]
        fid, placed, unreachable, lost, design = summ.status[scene.time_ns]
        c = scene.counts()
        assert (fid, design) == (f["field_id"], f["design_id"])
        assert c["robots_unreachable"] == unreachable and c["robots_collision"] == lost


def test_first_fields_placement_error_is_before_convergence_and_said(night):
    res, fig, _ = night
    s = fig["summary"]
    f0 = fields(s)[0]
    assert f0["placement_um_max"] > 10 * max(f["placement_um_max"] for f in fields(s)[1:])
    assert s["converged_at_ns"] is not None and f0["placement_um_max_ns"] < s["converged_at_ns"]
    note = [ln for ln in res["lines"] if ln.startswith("placement: field c1")]
    assert note and "before the guider converged" in note[0] and iso(f0["placement_um_max_ns"])[11:19] in note[0]


def test_inspect_gives_spans_and_rates_in_stamp_time(night):
    res, fig, _ = night
    s = inspect_summary(res["output"])
    # the night's stamps are sim time (2026-12-14), the log times the recorder's wall clock (later)
    assert s["stamp_end_ns"] < s["start_ns"] - 86400 * 10**9
    assert s["stamp_end_ns"] >= max(w[1] for w in fig["windows"].values()) - 10**9
    cmds = next(t for t in s["topics"] if t["name"] == "/fps/robot/commands")
    span = (s["stamp_end_ns"] - s["stamp_start_ns"]) / 1e9
    assert 0.0 < cmds["stamp_rate_hz"] < cmds["rate_hz"] and cmds["stamp_rate_hz"] == pytest.approx(
        (cmds["count"] - 1) / span, rel=0.05)
