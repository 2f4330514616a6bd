"""The night's timeline (issue 15 item 4): per field slew, reconfiguration, FVC, acquisition,
exposures, fold (fps_coords.sim.summary.field_timeline). Hand-made messages (the topics' to_msg,
the helpers of test_summary_fvc) with known stamps -> known phases, to the nanosecond; the phases
tile the night from the first update to the last fold; the summary's timeline table; a night
without moves prints exactly as before (lines frozen from the summary before the timeline); and
the night plot's bands are the summary's phases (a log written here, read by fps-plot night's
reader)."""

import types

import numpy as np
import pytest

pytest.importorskip("rclpy")

from test_summary_fvc import CONFIG, FIELD, PLAN, S, feed, fit_msg, moves_msg  # noqa: E402

from fps_coords.sim.summary import (PHASES, NightSummary, Window, field_moves, field_timeline,  # noqa: E402
                                    format_summary, timeline_figures)
from fps_msgs_py import topics as T  # noqa: E402

C = CONFIG
FIELD_B = FIELD + 1
TRUTH = types.SimpleNamespace(base=1.0, scale=lambda t: 1.0)
MS = 10**6


def _rows(topic, n=1, **cols):
    row = {c.name: np.zeros(n, c.dtype) for c in topic.schema.columns}
    row.update({k: np.asarray(v, row[k].dtype) if np.ndim(v) else np.full(n, v, row[k].dtype)
                for k, v in cols.items()})
    return row


def status_msg(stamp, field):
    return T.ROBOT_STATUS.to_msg(_rows(T.ROBOT_STATUS, 3, field_id=field, positioner_id=np.arange(3), catalog_id=7,
                                       design_id=9), stamp)


def scale_msg(stamp, field):
    return T.GUIDER_SCALE.to_msg(_rows(T.GUIDER_SCALE, field_id=field, scale=1.0, applied_scale=1.0, accepted=1,
                                       n_stars=20, design_id=9), stamp)


# Field A: first update 7 s before its unfold (the warm-up), unfold 30 s, FVC image 0 at its end asks for a
# correction (5.5 s) at once, image 1 at the correction's end: done; a guider fit during the acquisition (not
# the window's first); window [C + 100 s, C + 400 s) every 20 s; the fold at the window's last tick, 31 s.
# Field B: slew update 1 ms after A's fold end, unfold 40 s (no FVC) overrunning its window's start
# (C + 440 s): a tick crossed during the move (fit at C + 440 s, before the arrival), the first fit after
# the arrival at C + 460 s; fold at C + 780 s, 25 s.
A_WIN, B_WIN = (C + 100 * S, C + 400 * S), (C + 440 * S, C + 800 * S)
A_UPD = [C - 7 * S, C, C + 50 * S] + list(range(A_WIN[0], A_WIN[1], 20 * S))
B_SLEW = C + 411 * S + MS
B_UPD = [B_SLEW, C + 440 * S] + list(range(C + 460 * S, B_WIN[1], 20 * S))
WANT = {
    FIELD: [("slew", C - 7 * S, C), ("reconfiguration", C, C + 30 * S), ("fvc", C + 30 * S, C + 35_500 * MS),
            ("acquisition", C + 35_500 * MS, C + 100 * S), ("exposures", C + 100 * S, C + 380 * S),
            ("fold", C + 380 * S, C + 411 * S)],
    FIELD_B: [("slew", C + 411 * S, B_SLEW), ("reconfiguration", B_SLEW, B_SLEW + 40 * S),
              ("acquisition", B_SLEW + 40 * S, C + 460 * S), ("exposures", C + 460 * S, C + 780 * S),
              ("fold", C + 780 * S, C + 805 * S)]}
WANT_S = {FIELD: dict(slew=7.0, reconfiguration=30.0, fvc=5.5, acquisition=64.5, exposures=280.0, fold=31.0),
          FIELD_B: dict(slew=0.001, reconfiguration=40.0, fvc=float("nan"), acquisition=8.999, exposures=320.0,
                        fold=25.0)}


def night_messages(moves=True):
    msgs = []
    for t in A_UPD:
        msgs += [(T.ROBOT_STATUS, status_msg(t, FIELD)), (T.GUIDER_SCALE, scale_msg(t, FIELD))]
    for t in B_UPD:
        msgs += [(T.ROBOT_STATUS, status_msg(t, FIELD_B)), (T.GUIDER_SCALE, scale_msg(t, FIELD_B))]
    if moves:
        s0, s1 = C + 30 * S, C + 35_500 * MS
        msgs += [(T.ROBOT_MOVES, moves_msg(C, T.MOVE_UNFOLD, 30.0)),
                 (T.FVC_FIT, fit_msg(s0, 0, T.FVC_CORRECT, 48.0, 77.0, n_corrected=8)),
                 (T.ROBOT_MOVES, moves_msg(s0, T.MOVE_CORRECTION, 5.5)),
                 (T.FVC_FIT, fit_msg(s1, 1, T.FVC_DONE, 4.5, 7.25, move=s0)),
                 (T.ROBOT_MOVES, moves_msg(C + 380 * S, T.MOVE_FOLD, 31.0)),
                 (T.ROBOT_MOVES, moves_msg(B_SLEW, T.MOVE_UNFOLD, 40.0, config=B_SLEW, field=FIELD_B)),
                 (T.ROBOT_MOVES, moves_msg(C + 780 * S, T.MOVE_FOLD, 25.0, config=B_SLEW, field=FIELD_B))]
    return msgs


def slots():
    return [Window(FIELD, *A_WIN), Window(FIELD_B, *B_WIN)]


def finish(msgs):
    return feed(NightSummary(), msgs).finish(slots(), TRUTH)


def test_known_stamps_known_phases():
    fields = {f["field_id"]: f for f in finish(night_messages())["fields"]}
    for fid in (FIELD, FIELD_B):
        f = fields[fid]
        assert f["timeline"] == WANT[fid], fid
        for k in PHASES:
            want, got = WANT_S[fid][k], f[f"phase_{k}_s"]
            assert got == want or (np.isnan(want) and np.isnan(got)), (fid, k, got, want)
    # the phases tile the night: the first update of the night to the last fold's end, to the ns
    tl = fields[FIELD]["timeline"] + fields[FIELD_B]["timeline"]
    assert all(a[2] == b[1] for a, b in zip(tl, tl[1:]))
    assert sum(t1 - t0 for _, t0, t1 in tl) == C + 805 * S - (C - 7 * S)
    # the existing figures are untouched: arrival, unfold and fold durations, the window started late
    assert fields[FIELD]["move_arrived_ns"] == C + 35_500 * MS and fields[FIELD_B]["move_arrived_ns"] == B_SLEW + 40 * S
    assert fields[FIELD]["fvc_images"] == 2 and fields[FIELD]["move_correction_s"] == 5.5


def test_message_order_does_not_matter():
    a = finish(night_messages())["fields"]
    b = finish(night_messages()[::-1])["fields"]
    assert [f["timeline"] for f in a] == [f["timeline"] for f in b] == [WANT[FIELD], WANT[FIELD_B]]


def test_field_timeline_edge_cases():
    none = dict(unfold=None, fold=None, corrections=[])
    assert field_timeline(none, 5, 90, [5, 25]) == [("exposures", 5, 90)]  # no moves: the window
    figs = timeline_figures([("exposures", 5, 90)])
    assert figs["phase_exposures_s"] == 85e-9 and all(np.isnan(figs[f"phase_{k}_s"]) for k in PHASES[:4] + ("fold",))

    # an unfold at 100 ns of 10 ns, a fold at 500 ns of 20 ns (the summary's own move rows)
    moves = feed(NightSummary(), [(T.ROBOT_MOVES, moves_msg(100, T.MOVE_UNFOLD, 1e-8, field=1)),
                                  (T.ROBOT_MOVES, moves_msg(500, T.MOVE_FOLD, 2e-8, field=1))]).moves
    m = field_moves(moves, 1, 0, 10**12)
    # FVC on, image 0 says done: an FVC phase of 0 s (it happened); without images and corrections: none
    assert [p[0] for p in field_timeline(m, 200, 600, [200], fvc_images=1)] == list(PHASES)
    assert field_timeline(m, 200, 600, [200], fvc_images=1)[2] == ("fvc", 110, 110)
    assert "fvc" not in [p[0] for p in field_timeline(m, 200, 600, [200])]
    # no guider fit in the window: the acquisition ends at the window's start; a fold before it: never negative
    assert field_timeline(m, 200, 600, [])[2] == ("acquisition", 110, 200)
    tl = field_timeline(m, 700, 900, [700], since_ns=50)
    assert tl[0] == ("slew", 50, 100) and all(t1 >= t0 for _, t0, t1 in tl)
    assert tl[-1] == ("fold", 700, 700) and all(a[2] == b[1] for a, b in zip(tl, tl[1:]))  # moved up to the fit


def test_timeline_table():
    lines = format_summary(finish(night_messages()), PLAN)
    k = next(i for i, ln in enumerate(lines) if ln.split()[:2] == ["timeline", "id"])
    assert lines[k].split() == ["timeline", "id", "slew", "s", "reconf", "s", "FVC", "s", "acq", "s", "exp", "s",
                                "fold", "s", "total", "s"]
    assert lines[k + 1].split() == [str(FIELD)] * 2 + ["7.000", "30.000", "5.500", "64.500", "280.000", "31.000",
                                                       "418.000"]
    assert lines[k + 2].split() == [str(FIELD_B)] * 2 + ["0.001", "40.000", "-", "8.999", "320.000", "25.000",
                                                         "394.000"]
    assert lines[k + 3].startswith("timeline: sim seconds per phase")
    assert lines[k - 3].split()[:2] == ["fvc", "id"] and lines[k - 1].startswith("fvc: RMS")  # after the FVC table


# format_summary of the night below without moves, as the summary printed it before the timeline
# (fps_coords/sim/summary.py at the commit before issue 15 item 4)
NO_MOVES_LINES = [
    "night unit at APO: 2 fields observed, 0 skipped, 37 pipeline updates, 33 guider iterations",
    "   field     id    window UTC  exp    upd targets placed unreach outside  lost  err ppm  place um",
    "    4242   4242 03:31-03:36    0     15       0      3       0       0     0     0.00       nan",
    "    4243   4243 03:37-03:43    0     18       0      3       0       0     0     0.00       nan",
    "gaps: field 4242: 14 updates with no robot command (03:32:10, 03:32:30, 03:32:50, 03:33:10, 03:33:30, "
    "03:33:50, 03:34:10, 03:34:30, 03:34:50, 03:35:10, ...)",
    "gaps: field 4243: 17 updates with no robot command (03:37:50, 03:38:10, 03:38:30, 03:38:50, 03:39:10, "
    "03:39:30, 03:39:50, 03:40:10, 03:40:30, 03:40:50, ...)",
    "guider: |applied - truth| < 5 ppm from iteration 0 on (max 0.00 ppm after)",
    "  hour  0.0:     33 iterations, median |err|    0.00 ppm, max     0.00 ppm",
    "fibre placement error from the scale error (|scale used / truth - 1| x max target radius): max 0.000 um "
    "(per-field max and RMS above)",
]


def test_a_night_without_moves_prints_as_before():
    summ = finish(night_messages(moves=False))
    assert format_summary(summ, PLAN) == NO_MOVES_LINES
    for f in summ["fields"]:  # only the exposures: the window
        assert f["timeline"] == [("exposures", f["start_ns"], f["end_ns"])]
        assert f["phase_exposures_s"] == (f["end_ns"] - f["start_ns"]) / 1e9
        assert all(np.isnan(f[f"phase_{k}_s"]) for k in PHASES if k != "exposures")


# --------------------------------------------------------------------------- the night plot's bands


def write_log(path):
    """The night above as a log (boresight, wok targets, robot status, guider scale, moves, FVC fits)."""
    from rclpy.serialization import serialize_message
    from test_plot_fvc import _writer

    w = _writer(path, [T.BORESIGHT, T.GUIDER_SCALE, T.ROBOT_STATUS, T.WOK_TARGETS, T.ROBOT_MOVES, T.FVC_FIT])
    msgs = night_messages()
    for fid, ups in ((FIELD, A_UPD), (FIELD_B, B_UPD)):
        for t in ups:
            msgs.append((T.BORESIGHT, T.BORESIGHT.to_msg(_rows(T.BORESIGHT, field_id=fid, alt=60.0 + t / 1e12 % 10,
                                                               design_id=9), t)))
            msgs.append((T.WOK_TARGETS, T.WOK_TARGETS.to_msg(_rows(
                T.WOK_TARGETS, 3, field_id=fid, catalog_id=7, positioner_id=np.arange(3), x_wok=[10.0, 100.0, 200.0],
                y_wok=0.0, design_id=9, scale=1.0), t)))
    order = sorted(range(len(msgs)), key=lambda k: (msgs[k][1].header.stamp.sec, msgs[k][1].header.stamp.nanosec))
    for k in order:
        topic, msg = msgs[k]
        stamp = msg.header.stamp.sec * S + msg.header.stamp.nanosec
        w.write(topic.name, serialize_message(msg), log_time_ns=stamp)
    w.close()
    return path


@pytest.fixture(scope="module")
def night_log(tmp_path_factory):
    pytest.importorskip("matplotlib")
    return write_log(tmp_path_factory.mktemp("timeline") / "timeline.mcap")


def test_plot_bands_are_the_summary_phases(night_log):
    from fps_coords.plot.logdata import read_night
    from fps_coords.plot.night import draw_night, night_series, phase_bands
    from fps_coords.sim.summary import log_figures

    night = read_night(night_log)
    summ = log_figures(night_log)["summary"]
    fields = {f["field_id"]: f for f in summ["fields"]}
    # the log names no plan: windows from the robot status stamps, first to last (so A's acquisition ends at
    # the fit at C + 50 s, the first after the arrival); every other phase as with the plan's windows
    assert fields[FIELD]["timeline"] == WANT[FIELD][:3] + [
        ("acquisition", C + 35_500 * MS, C + 50 * S), ("exposures", C + 50 * S, C + 380 * S), WANT[FIELD][5]]
    assert fields[FIELD_B]["timeline"] == WANT[FIELD_B]
    t0 = night.start_ns
    assert t0 == C - 7 * S
    h = lambda t: (t - t0) / 3.6e12  # noqa: E731
    want = [(fid, name, h(a), h(b)) for fid in (FIELD, FIELD_B) for name, a, b in fields[fid]["timeline"]]
    assert night_series(night)["phases"] == want
    fig = draw_night(night)
    bands = phase_bands(fig)
    assert [b[0] for b in bands] == [w[1] for w in want]
    np.testing.assert_allclose([b[1:] for b in bands], [w[2:] for w in want], rtol=0, atol=1e-12)
    for ax in fig.axes[:4]:  # on every panel
        assert sum((p.get_gid() or "").startswith("phase_") for p in ax.patches) == len(want)
    labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert labels == ["slew", "reconfiguration (unfold)", "FVC (corrections)", "acquisition", "exposures (guiding)",
                      "fold"]
    # one field: its phases only
    one = draw_night(night, field_id=FIELD_B)
    assert [b[0] for b in phase_bands(one)] == [n for n, _, _ in WANT[FIELD_B]]
    assert phase_bands(one)[1][1] == pytest.approx(h(B_SLEW), abs=1e-12)
    import matplotlib.pyplot as plt

    plt.close(fig)
    plt.close(one)


def test_plot_without_moves_has_no_bands(tmp_path):
    pytest.importorskip("matplotlib")
    from fps_coords.plot.logdata import read_night
    from fps_coords.plot.night import draw_night, night_series, phase_bands
    from fps_coords.plot.synth import write_synthetic_night

    path = tmp_path / "plain.mcap"
    write_synthetic_night(path, hours=0.1, rate_hz=0.05, n_fields=2)
    night = read_night(path)
    assert night.figures is not None and night_series(night)["phases"] == []
    fig = draw_night(night)
    assert phase_bands(fig) == [] and not fig.legends
    assert len(fig.axes[0].patches) == 2  # the fields' windows, shaded as before
    import matplotlib.pyplot as plt

    plt.close(fig)
