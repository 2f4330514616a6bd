"""The night summary's FVC figures (fps_coords.sim.summary): known messages in (built with the
topics' to_msg), known figures out -- the blind / final RMS and p90 from the fit, the true ones
from the simulator's truth against the expected positions (assigned robots only, dark ones
included), the configuration of the field, the correction moves; and the FVC table of
format_summary, absent (the rest unchanged) for a night without FVC images."""

import types

import numpy as np
import pytest

pytest.importorskip("rclpy")

from fps_coords.sim.summary import (NightSummary, Window, field_images, format_summary, fvc_cells,  # noqa: E402
                                    offset_figures, true_offsets_um)
from fps_msgs_py import topics as T  # noqa: E402

S = 10**9
T0 = 1_797_219_000_000_000_000
FIELD = 4242
CONFIG = T0 + 10 * S
PLAN = types.SimpleNamespace(name="unit", site=types.SimpleNamespace(name="APO"))

# 12 robots: 10 assigned with true offsets 1..10 um along x (robot 105 dark), 2 unassigned 500 um off
IDS = np.arange(100, 112)
ASSIGNED = np.array([1] * 10 + [0, 0], "u1")
EX = np.linspace(-200.0, 200.0, 12)
EY = np.linspace(100.0, -100.0, 12)
TRUE_OFF_UM = np.array([1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 500, 500], float)
# sqrt(mean(1..10 squared)) = sqrt(38.5); numpy's p90 of 1..10 (linear) = 9.1
TRUE_RMS, TRUE_P90 = np.sqrt(38.5), 9.1


def _lineage(n, iteration, config=CONFIG, move=CONFIG, field=FIELD):
    return dict(field_id=np.full(n, field, "i4"), design_id=np.full(n, 9, "i4"),
                config_stamp_ns=np.full(n, config, "i8"), move_stamp_ns=np.full(n, move, "i8"),
                iteration=np.full(n, iteration, "i4"))


def measured_msg(stamp, iteration, dark=(105,), **lin):
    n = len(IDS)
    mx = EX + TRUE_OFF_UM * 1e-3 + 0.5e-3  # measured: 0.5 um beyond the truth along x
    my = EY.copy()
    d = np.isin(IDS, dark)
    mx[d] = my[d] = np.nan
    z = np.zeros(n)
    cols = dict(positioner_id=IDS.astype("i4"), expected_x=EX, expected_y=EY, measured_x=mx, measured_y=my,
                offset_um=np.hypot(mx - EX, my - EY) * 1e3, expected_alpha=z, expected_beta=z, measured_alpha=z,
                measured_beta=z, commanded_alpha=z, commanded_beta=z, new_alpha=z, new_beta=z,
                flags=np.where(d, 1, 0).astype("u4"), assigned=ASSIGNED, correct=np.zeros(n, "u1"),
                turbulence_x_um=z, turbulence_y_um=z, **_lineage(n, iteration, **lin))
    return T.FVC_MEASURED.to_msg(cols, stamp)


def truth_msg(stamp, iteration, off_um=TRUE_OFF_UM, **lin):
    # 2 fiducials (kind 0) at the same positions as robots 100 / 101 with source ids 100 / 101 (they must
    # not be taken for those robots), the 12 metrology fibres (kind 1), a spurious spot (kind 2)
    k = np.array([0, 0] + [1] * 12 + [2], "u1")
    src = np.concatenate([[100, 101], IDS, [-1]]).astype("i4")
    x = np.concatenate([[EX[0] + 1.0, EX[1] + 1.0], EX + off_um * 1e-3, [0.0]])
    y = np.concatenate([[EY[0], EY[1]], EY, [0.0]])
    n = len(k)
    z = np.zeros(n)
    return T.SIM_FVC.to_msg(dict(kind=k, source_id=src, x_wok=x, y_wok=y, centroid=np.arange(n, dtype="i4"),
                                 turbulence_x_um=z, turbulence_y_um=z, shift_x=z, shift_y=z,
                                 **_lineage(n, iteration, **lin)), stamp)


def fit_msg(stamp, iteration, action, rms, p90, *, n_dark=1, n_corrected=0, fid=3.0, **lin):
    row = {c.name: np.zeros(1, c.dtype) for c in T.FVC_FIT_SCHEMA.columns}
    row.update(action=np.array([action], "u1"), rms_um=np.array([rms]), p90_um=np.array([p90]),
               max_um=np.array([p90 + 1]), n_dark=np.array([n_dark], "i4"), n_corrected=np.array([n_corrected], "i4"),
               fiducial_rms_um=np.array([fid]), n_assigned=np.array([10], "i4"))
    row.update({k: v[:1] for k, v in _lineage(1, iteration, **lin).items()})
    return T.FVC_FIT.to_msg(row, stamp)


def moves_msg(stamp, kind, duration, config=CONFIG, field=FIELD, status=(0, 0, 0)):
    n = 3
    return T.ROBOT_MOVES.to_msg(dict(field_id=np.full(n, field, "i4"), positioner_id=np.arange(n, dtype="i4"),
                                     status=np.asarray(status, "u1"), unfold=np.full(n, kind, "u1"),
                                     target_alpha=np.zeros(n), target_beta=np.zeros(n), duration=np.full(n, duration),
                                     min_clearance=np.full(n, 1.0), plan_time=np.zeros(n),
                                     design_id=np.full(n, 9, "i4"), config_stamp_ns=np.full(n, config, "i8")), stamp)


def feed(summary, msgs):
    for topic, msg in msgs:
        summary.add(topic.name, 0, 0, msg)
    return summary


def night(order=None):
    s0, s1 = CONFIG + 30 * S, CONFIG + 45 * S
    msgs = [(T.ROBOT_MOVES, moves_msg(CONFIG, T.MOVE_UNFOLD, 30.0)),
            (T.FVC_FIT, fit_msg(s0, 0, T.FVC_CORRECT, 48.0, 77.0, n_dark=1, n_corrected=8, fid=3.2)),
            (T.SIM_FVC, truth_msg(s0, 0)),  # the truth before the measurement
            (T.FVC_MEASURED, measured_msg(s0, 0)),
            (T.ROBOT_MOVES, moves_msg(s0 + 2 * S, T.MOVE_CORRECTION, 5.5, status=(0, 5, 0))),  # one robot held
            (T.FVC_MEASURED, measured_msg(s1, 1, dark=(), move=s0 + 2 * S)),  # the measurement before the truth
            (T.SIM_FVC, truth_msg(s1, 1, off_um=TRUE_OFF_UM / 10, move=s0 + 2 * S)),
            (T.FVC_FIT, fit_msg(s1, 1, T.FVC_DONE, 4.5, 7.25, n_dark=0, fid=3.6, move=s0 + 2 * S)),
            (T.ROBOT_MOVES, moves_msg(CONFIG + 500 * S, T.MOVE_FOLD, 31.0))]
    if order is not None:
        msgs = [msgs[k] for k in order]
    return feed(NightSummary(), msgs)


def finish(summary, start=CONFIG - 5 * S, end=CONFIG + 400 * S):
    return summary.finish([Window(FIELD, start, end)], types.SimpleNamespace(base=1.0, scale=lambda t: 1.0))


def test_true_offsets_by_positioner_id():
    off = true_offsets_um([7, 3, 9], [0.0, 1.0, 2.0], [0.0, 0.0, 0.0], [3, 7], [1.003, 0.0], [0.004, 0.0])
    np.testing.assert_allclose(off, [0.0, 5.0, np.nan], rtol=1e-9)  # robot 9: no truth
    f = offset_figures([3.0, 4.0, np.nan, 12.0])
    assert f["n"] == 3 and f["max_um"] == 12.0 and f["rms_um"] == pytest.approx(np.sqrt((9 + 16 + 144) / 3))
    assert f["p90_um"] == pytest.approx(10.4)  # 4 + 0.8 * (12 - 4)
    assert np.isnan(offset_figures([np.nan])["rms_um"]) and offset_figures([])["n"] == 0


def test_field_figures_known_numbers():
    f = finish(night())["fields"][0]
    assert f["fvc_images"] == 2 and f["fvc_iterations"] == [0, 1]
    assert (f["fvc_blind_rms_um"], f["fvc_blind_p90_um"]) == (48.0, 77.0)  # the fit's (what the node measured)
    assert (f["fvc_final_rms_um"], f["fvc_final_p90_um"]) == (4.5, 7.25)
    # true: the 10 assigned robots (the dark one included), not the 2 unassigned 500 um off, nor the fiducials
    assert f["fvc_blind_true_rms_um"] == pytest.approx(TRUE_RMS, rel=1e-9)
    assert f["fvc_blind_true_p90_um"] == pytest.approx(TRUE_P90, rel=1e-9)
    assert f["fvc_final_true_rms_um"] == pytest.approx(TRUE_RMS / 10, rel=1e-6)
    assert f["fvc_final_true_p90_um"] == pytest.approx(TRUE_P90 / 10, rel=1e-6)
    assert f["fvc_blind_true_max_um"] == pytest.approx(10.0, rel=1e-9)
    assert f["fvc_dark"] == 1 and f["fvc_corrected"] == 8 and f["fvc_fiducial_rms_um"] == 3.6
    assert f["fvc_action"] == "done" and f["fvc_action_code"] == T.FVC_DONE and f["fvc_config_stamp_ns"] == CONFIG
    # the correction move is neither the unfold nor the fold
    assert f["move_unfold_s"] == 30.0 and f["move_fold_s"] == 31.0 and f["move_corrections"] == 1
    assert f["fvc_correction_s"] == 5.5 and f["move_correction_s"] == 5.5 and f["fvc_held"] == 1
    c = fvc_cells(f)
    assert (c["blind_rms"], c["blind_p90"], c["blind_true_rms"], c["blind_true_p90"]) == ("48.0", "77.0", "6.2", "9.1")
    assert (c["final_rms"], c["final_p90"], c["final_true_rms"], c["final_true_p90"]) == ("4.5", "7.2", "0.6", "0.9")


def test_message_order_does_not_matter():
    a = finish(night())["fields"][0]
    b = finish(night(order=[8, 7, 6, 5, 4, 3, 2, 1, 0]))["fields"][0]
    for k in a:
        if k.startswith("fvc_"):
            assert a[k] == b[k] or (isinstance(a[k], float) and np.isnan(a[k]) and np.isnan(b[k])), k


def test_without_truth_the_true_figures_are_nan():
    s = night(order=[0, 1, 3, 4, 5, 7, 8])  # no /fps/sim/fvc
    f = finish(s)["fields"][0]
    assert f["fvc_images"] == 2 and f["fvc_blind_rms_um"] == 48.0 and np.isnan(f["fvc_blind_true_rms_um"])
    assert fvc_cells(f)["blind_true_rms"] == "-"
    # the assigned robots' expected positions wait for a truth (a real FVC has none: ~12 kB an image)
    assert sorted(s._fvc_expected) == sorted(s.fvc) and not s._fvc_truth


def test_the_configuration_of_the_unfold_is_chosen():
    s = night()
    other = CONFIG + 200 * S  # a second configuration of the field, imaged earlier than the first's images
    feed(s, [(T.FVC_FIT, fit_msg(CONFIG + 20 * S, 0, T.FVC_GAVE_UP, 99.0, 99.0, config=other))])
    f = finish(s)["fields"][0]
    assert f["fvc_config_stamp_ns"] == CONFIG and f["fvc_images"] == 2
    # without the moves: the field's first configuration (by its first image) imaged before the window's end
    imgs = field_images(s.fvc, FIELD)
    assert [m["config_stamp_ns"] for _, m in imgs] == [other]
    imgs = field_images(s.fvc, FIELD, before_ns=CONFIG + 10 * S)
    assert [m["config_stamp_ns"] for _, m in imgs] == [other]  # the only one by then; else the first
    assert field_images(s.fvc, FIELD + 1) == []


def test_gave_up_and_failed_are_the_last_action():
    s = feed(NightSummary(), [(T.FVC_FIT, fit_msg(CONFIG + S, 0, T.FVC_CORRECT, 50.0, 80.0, n_corrected=9)),
                              (T.FVC_FIT, fit_msg(CONFIG + 9 * S, 1, T.FVC_GAVE_UP, 20.0, 35.0, n_corrected=4))])
    f = finish(s)["fields"][0]
    # corrected: the robots of the correction moves made (the last image's 4 were not moved: it gave up)
    assert f["fvc_action"] == "gave up" and f["fvc_final_p90_um"] == 35.0 and f["fvc_corrected"] == 9
    assert np.isnan(f["move_unfold_s"]) and f["fvc_correction_s"] == 0.0  # no moves in this log
    s = feed(NightSummary(), [(T.FVC_FIT, fit_msg(CONFIG + S, 0, T.FVC_FAILED, np.nan, np.nan, n_dark=0))])
    f = finish(s)["fields"][0]
    assert f["fvc_action"] == "failed" and np.isnan(f["fvc_blind_rms_um"]) and fvc_cells(f)["final_p90"] == "-"


def test_format_summary_fvc_table_and_none_without_fvc():
    summ = finish(night())
    on = format_summary(summ, PLAN)
    head = [k for k, ln in enumerate(on) if ln.split()[:2] == ["fvc", "id"]]
    assert len(head) == 1
    k = head[0]
    assert on[k - 2].split()[0] == "moves"  # after the moves table
    assert on[k + 1].split() == [str(FIELD), str(FIELD), "2", "48.0", "77.0", "6.2", "9.1", "4.5", "7.2", "0.6", "0.9",
                                 "1", "3.6", "8", "1", "5.5", "done"]
    assert on[k + 2].startswith("fvc: RMS / p90 um of the assigned robots")
    # the same night without FVC messages: the same lines without the FVC table (and nothing else changes)
    s = feed(NightSummary(), [(T.ROBOT_MOVES, moves_msg(CONFIG, T.MOVE_UNFOLD, 30.0)),
                              (T.ROBOT_MOVES, moves_msg(CONFIG + 32 * S, T.MOVE_CORRECTION, 5.5, status=(0, 5, 0))),
                              (T.ROBOT_MOVES, moves_msg(CONFIG + 500 * S, T.MOVE_FOLD, 31.0))])
    off = format_summary(finish(s), PLAN)
    assert off == on[:k] + on[k + 3:]
    assert not any("fvc" in ln for ln in off)
    f = finish(s)["fields"][0]
    assert f["fvc_images"] == 0 and f["fvc_action"] is None and finish(s)["fvc_fields"] == 0
