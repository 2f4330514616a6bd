"""``fps-plot fvc``: a field's FVC loop of a log drawn as residual arrows in the wok, one panel per
image; and the same figures in the night summary (log_figures / format_summary) and the report.

The log is made here, with known numbers: the APO robots at seeded angles, their metrology fibres'
expected wok positions from the library (Instrument.convert), a true position per robot = expected
+ a known offset (the truth, /fps/sim/fvc, dark robots included), a measured one = truth + a small
known error (NaN for the dark and ambiguous ones), two images of one field's configuration (the
blind image followed by a correction, then a final one: done) and one image of a second field
(failed); robot status, wok targets and robot moves (unfold, one FVC correction, fold) so that
log_figures windows the fields."""

import os
import types

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("rclpy")

from rclpy.serialization import serialize_message  # noqa: E402

from fps_coords import Instrument  # noqa: E402
from fps_coords.fvc import CorrectionFlag  # noqa: E402
from fps_coords.plot.cli import main as plot_main  # noqa: E402
from fps_coords.plot.fvc import draw_fvc, read_fvc, select_images  # noqa: E402
from fps_coords.plot.wok import find_artist  # noqa: E402
from fps_msgs_py import topics as T  # noqa: E402

T0 = 1_797_219_000_000_000_000
S = 10**9
FIELD, FIELD2, DESIGN = 7001, 7002, 70
N_UNASSIGNED = 20


def _writer(path, topics):
    from fps_coords.log.msgdef import ros_type_name
    from fps_coords.log.qos import qos_to_dict
    from fps_coords.log.recorder import recording_metadata
    from fps_coords.log.writer import LogWriter

    w = LogWriter(str(path), {"recording": recording_metadata("APO", "", "config/apo", start_ns=T0)})
    for t in topics:
        w.add_topic(t.name, ros_type_name(t.msg_type), qos_to_dict(t.qos))
    return w


def _rms(v):
    return float(np.sqrt(np.mean(np.square(v))))


def _fit_row(action, meas_off_assigned, n_dark, n_amb, n_corrected, fid_rms, lineage):
    v = meas_off_assigned[np.isfinite(meas_off_assigned)]
    row = {c.name: np.zeros(1, c.dtype) for c in T.FVC_FIT_SCHEMA.columns}
    row.update(action=np.array([action], "u1"), scale=np.array([0.12]), fiducial_rms_um=np.array([fid_rms]),
               n_fiducials=np.array([60], "i4"), n_centroids=np.array([555], "i4"), n_matched=np.array([len(v)], "i4"),
               n_dark=np.array([n_dark], "i4"), n_ambiguous=np.array([n_amb], "i4"),
               n_assigned=np.array([len(meas_off_assigned)], "i4"),
               rms_um=np.array([_rms(v) if len(v) else np.nan]),
               p90_um=np.array([np.percentile(v, 90) if len(v) else np.nan]),
               max_um=np.array([v.max() if len(v) else np.nan]), n_corrected=np.array([n_corrected], "i4"),
               compute_s=np.array([0.012]))
    for k, val in lineage.items():
        row[k] = np.array([val], row[k].dtype)
    return row


def build_fvc_log(path, inst, seed=3):
    """Write the log; returns what was written (per image: stamp, expected, true and measured xy,
    flags, assigned, correct, the fit row)."""
    rng = np.random.default_rng(seed)
    ids = np.asarray(inst.robots.positioner_id, np.int64)
    n = len(ids)
    alpha, beta = rng.uniform(20, 340, n), rng.uniform(30, 150, n)
    ex, ey, ok = inst.convert(alpha, beta, from_frame="positioner", to_frame="wok", robot=ids, fiber="metrology")
    assert ok.all()
    assigned = np.ones(n, bool)
    assigned[rng.choice(n, N_UNASSIGNED, replace=False)] = False
    fid = np.asarray(inst.fiducials.xy, float)
    config = T0 + 100 * S  # the robot status moved to
    unfold_s, corr_s, fold_s = 40.0, 6.5, 38.0
    w = _writer(path, [T.ROBOT_STATUS, T.WOK_TARGETS, T.ROBOT_MOVES, T.FVC_FIT, T.FVC_MEASURED, T.SIM_FVC,
                       T.FVC_CENTROIDS])

    def put(topic, cols, stamp):
        w.write(topic.name, serialize_message(topic.to_msg(cols, stamp)), log_time_ns=stamp)

    def status(fid_, stamp):
        put(T.ROBOT_STATUS, dict(field_id=np.full(n, fid_, "i4"), positioner_id=ids.astype("i4"), alpha=alpha,
                                 beta=beta, catalog_id=np.where(assigned, np.arange(n), -1).astype("i8"),
                                 fiber_type=np.zeros(n, "u1"), flags=np.zeros(n, "u4"),
                                 design_id=np.full(n, DESIGN, "i4")), stamp)
        put(T.WOK_TARGETS, dict(field_id=np.full(n, fid_, "i4"), catalog_id=np.arange(n, dtype="i8"),
                                positioner_id=ids.astype("i4"), fiber_type=np.zeros(n, "u1"),
                                priority=np.zeros(n, "i4"), x_wok=ex, y_wok=ey, z_wok=np.zeros(n),
                                flags=np.zeros(n, "u4"), design_id=np.full(n, DESIGN, "i4"), scale=np.ones(n),
                                scale_stamp_ns=np.zeros(n, "i8")), stamp)

    def move(fid_, kind, stamp, duration, status=None):
        put(T.ROBOT_MOVES, dict(field_id=np.full(n, fid_, "i4"), positioner_id=ids.astype("i4"),
                                status=np.zeros(n, "u1") if status is None else status, unfold=np.full(n, kind, "u1"), target_alpha=alpha,
                                target_beta=beta, duration=np.full(n, duration), min_clearance=np.full(n, 0.5),
                                plan_time=np.full(n, 0.2), design_id=np.full(n, DESIGN, "i4"),
                                config_stamp_ns=np.full(n, config, "i8")), stamp)

    images = []

    def image(fid_, stamp, move_stamp, iteration, true_off, meas_err, dark, amb, correct, action, fid_rms, n_spur=2,
              commanded=None):
        ca, cb = (alpha, beta) if commanded is None else commanded
        tx, ty = ex + true_off[:, 0] * 1e-3, ey + true_off[:, 1] * 1e-3
        mx, my = tx + meas_err[:, 0] * 1e-3, ty + meas_err[:, 1] * 1e-3
        bad = dark | amb
        mx[bad] = my[bad] = np.nan
        flags = np.where(dark, int(CorrectionFlag.DARK), 0) | np.where(amb, int(CorrectionFlag.AMBIGUOUS), 0)
        flags = flags | np.where(~assigned, int(CorrectionFlag.EXCLUDED), 0)
        off = np.hypot(mx - ex, my - ey) * 1e3
        lin = dict(field_id=fid_, design_id=DESIGN, config_stamp_ns=config, move_stamp_ns=move_stamp,
                   iteration=iteration)
        linc = {k: np.full(n, v, T.FVC_MEASURED_SCHEMA.dtype[k]) for k, v in lin.items()}
        put(T.FVC_MEASURED, dict(positioner_id=ids.astype("i4"), expected_x=ex, expected_y=ey, measured_x=mx,
                                 measured_y=my, offset_um=off, expected_alpha=alpha, expected_beta=beta,
                                 measured_alpha=alpha, measured_beta=beta, commanded_alpha=ca, commanded_beta=cb,
                                 new_alpha=np.where(correct, ca + 0.01, ca), new_beta=np.where(correct, cb - 0.01, cb), flags=flags.astype("u4"),
                                 assigned=assigned.astype("u1"), correct=correct.astype("u1"),
                                 turbulence_x_um=np.zeros(n), turbulence_y_um=np.zeros(n), **linc), stamp)
        fit = _fit_row(action, off[assigned], int(dark.sum()), int(amb.sum()), int(correct.sum()), fid_rms, lin)
        put(T.FVC_FIT, fit, stamp)
        nf = len(fid)
        spur = rng.uniform(-300, 300, (n_spur, 2))
        kind = np.concatenate([np.zeros(nf), np.ones(n), np.full(n_spur, 2)]).astype("u1")
        src = np.concatenate([np.arange(nf), ids, np.full(n_spur, -1)]).astype("i4")
        cen = np.concatenate([np.arange(nf), np.where(dark, -1, nf + np.arange(n)),
                              nf + n + np.arange(n_spur)]).astype("i4")
        m = len(kind)
        put(T.SIM_FVC, dict(kind=kind, source_id=src, x_wok=np.concatenate([fid[:, 0], tx, spur[:, 0]]),
                            y_wok=np.concatenate([fid[:, 1], ty, spur[:, 1]]), centroid=cen,
                            turbulence_x_um=np.zeros(m), turbulence_y_um=np.zeros(m), shift_x=np.zeros(m),
                            shift_y=np.zeros(m),
                            **{k: np.full(m, v, T.SIM_FVC_SCHEMA.dtype[k]) for k, v in lin.items()}), stamp)
        images.append(dict(stamp=stamp, field_id=fid_, iteration=iteration, true=(tx, ty), measured=(mx, my),
                           dark=dark, amb=amb, correct=correct, fit={k: v[0] for k, v in fit.items()}, offset=off))

    status(FIELD, config)
    status(FIELD, config + 600 * S)
    move(FIELD, T.MOVE_UNFOLD, config, unfold_s)
    s0 = config + int(unfold_s * S)
    dark0 = np.zeros(n, bool)
    dark0[[3, 50, 400]] = True
    amb0 = np.zeros(n, bool)
    amb0[[10, 11]] = True
    true0 = rng.normal(0, 35.0, (n, 2))
    err0 = rng.normal(0, 2.0, (n, 2))
    meas0 = np.hypot(*((true0 + err0).T))
    correct0 = assigned & ~dark0 & ~amb0 & (meas0 >= 5.0)  # the dead band's robots stay
    image(FIELD, s0, config, 0, true0, err0, dark0, amb0, correct0, T.FVC_CORRECT, 3.1)
    s_corr = s0 + 2 * S
    held = np.zeros(n, bool)
    held[np.nonzero(correct0)[0][[7, 70]]] = True  # two corrections the move held (they would collide)
    move(FIELD, T.MOVE_CORRECTION, s_corr, corr_s, status=np.where(held, 5, 0).astype("u1"))
    moved = correct0 & ~held
    s1 = s_corr + int(corr_s * S)
    true1 = np.where(moved[:, None], rng.normal(0, 3.0, (n, 2)), true0)
    err1 = rng.normal(0, 2.0, (n, 2))
    dark1 = np.zeros(n, bool)
    dark1[[3]] = True
    image(FIELD, s1, s_corr, 1, true1, err1, dark1, np.zeros(n, bool), np.zeros(n, bool), T.FVC_DONE, 3.4,
          commanded=(np.where(moved, alpha + 0.01, alpha), np.where(moved, beta - 0.01, beta)))
    move(FIELD, T.MOVE_FOLD, config + 700 * S, fold_s)
    # the second field: its only image failed (no measurement: NaN everywhere, no robot corrected)
    config2 = config + 800 * S
    status(FIELD2, config2)
    status(FIELD2, config2 + 300 * S)
    dark2 = np.ones(n, bool)
    image(FIELD2, config2 + 50 * S, config2, 0, np.zeros((n, 2)), np.zeros((n, 2)), dark2, np.zeros(n, bool),
          np.zeros(n, bool), T.FVC_FAILED, np.nan)
    w.close()
    return dict(path=str(path), ids=ids, expected=(ex, ey), assigned=assigned, images=images, config=config,
                corr_s=corr_s, held=held, moved=moved)


@pytest.fixture(scope="module")
def inst():
    return Instrument("APO")


@pytest.fixture(scope="module")
def fvc_log(tmp_path_factory, inst):
    return build_fvc_log(tmp_path_factory.mktemp("fvc") / "fvc.mcap", inst)


def plt_close(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)


def _true_figures(img, info):
    ex, ey = info["expected"]
    a = info["assigned"]
    d = np.hypot(img["true"][0] - ex, img["true"][1] - ey)[a] * 1e3
    return _rms(d), float(np.percentile(d, 90))


def test_read_fvc_pairs_fit_measured_and_truth(fvc_log):
    log = read_fvc(fvc_log["path"])
    assert log.field_ids() == [FIELD, FIELD2] and log.site == "APO"
    assert log.describe() == f"field {FIELD} (2 images), field {FIELD2} (1 image)"
    images, every = select_images(log, FIELD)
    assert [im.iteration for im in images] == [0, 1] and images == every
    assert [im.stamp_ns for im in images] == [i["stamp"] for i in fvc_log["images"][:2]]
    # the night summary chose these images (the log has robot status: log_figures windows it)
    assert log.summary_stamps[FIELD] == [im.stamp_ns for im in images]
    for im, want in zip(images, fvc_log["images"]):
        assert im.fit["rms_um"] == want["fit"]["rms_um"] and im.fit["p90_um"] == want["fit"]["p90_um"]
        assert im.fit["n_dark"] == int(want["dark"].sum()) and im.fit["config_stamp_ns"] == fvc_log["config"]
        rms, p90 = _true_figures(want, fvc_log)
        assert im.fit["true_rms_um"] == pytest.approx(rms, rel=1e-12)
        assert im.fit["true_p90_um"] == pytest.approx(p90, rel=1e-12)
        assert im.fit["true_n"] == int(fvc_log["assigned"].sum())  # dark ones included
        np.testing.assert_array_equal(im.measured["positioner_id"], fvc_log["ids"])
    # blind ~ 35 um per axis, after the correction ~3 um on the corrected robots (known numbers)
    assert 45 < images[0].fit["true_rms_um"] < 55 and images[1].fit["true_rms_um"] < 15


def test_panels_arrows_and_markers(fvc_log, inst):
    log = read_fvc(fvc_log["path"], field_id=FIELD)
    images, every = select_images(log, FIELD)
    fig = draw_fvc(images, inst, every=every, arrow_scale=0.2)
    assert len(fig.axes) == 2
    ex, ey = fvc_log["expected"]
    a = fvc_log["assigned"]
    for ax, want in zip(fig.axes, fvc_log["images"]):
        q = find_artist(ax, "residuals")
        mx, my = want["measured"]
        seen = np.isfinite(mx) & a
        np.testing.assert_allclose(q.X, ex[seen], rtol=0, atol=1e-12)
        np.testing.assert_allclose(q.U, (mx - ex)[seen] * 1e3, rtol=1e-9)
        np.testing.assert_allclose(q.V, (my - ey)[seen] * 1e3, rtol=1e-9)
        assert q.scale == pytest.approx(5.0)  # 1 / (0.2 mm per um)
        un = find_artist(ax, "residuals_unassigned")
        assert len(un.X) == int((np.isfinite(mx) & ~a).sum()) == N_UNASSIGNED - int((want["dark"] & ~a).sum()
                                                                                     + (want["amb"] & ~a).sum())
        np.testing.assert_allclose(find_artist(ax, "dark").get_offsets(), np.stack([ex, ey], 1)[want["dark"]])
        np.testing.assert_allclose(find_artist(ax, "ambiguous").get_offsets(), np.stack([ex, ey], 1)[want["amb"]])
        # the dark robots' true residual (the truth knows where they are)
        tq = find_artist(ax, "dark_true")
        np.testing.assert_allclose(tq.U, (want["true"][0] - ex)[want["dark"]] * 1e3, rtol=1e-9)
        key = next(c for c in ax.get_children() if c.get_gid() == "scale_key")  # a QuiverKey: in ax.artists
        # one scale given: the key is the round length nearest the largest p90 (the blind image's, ~80 um)
        assert 70.8 < fvc_log["images"][0]["fit"]["p90_um"] < 141 and key.U == 100.0
        assert key.text.get_text() == "100 um" and "arrows x200" in ax.get_title()
        assert find_artist(ax, "fiducials") is not None and find_artist(ax, "gfa_1") is not None
    # not corrected (measured, assigned, correct 0) marked only on the image followed by a correction
    w0 = fvc_log["images"][0]
    nc = a & np.isfinite(w0["measured"][0]) & ~w0["correct"]
    assert nc.sum() > 0
    np.testing.assert_allclose(find_artist(fig.axes[0], "not_corrected").get_offsets(), np.stack([ex, ey], 1)[nc])
    assert len(find_artist(fig.axes[1], "not_corrected").get_offsets()) == 0
    # on the next image, the assigned robots that correction left where they were (dark, ambiguous, dead band,
    # and the 2 the correction move held): their commanded angles did not change
    kept = a & ~fvc_log["moved"]
    assert kept.sum() == nc.sum() + 5 + 2 and fig.fvc_counts[1]["not_moved_before"] == int(kept.sum())
    np.testing.assert_allclose(find_artist(fig.axes[1], "not_moved_before").get_offsets(), np.stack([ex, ey], 1)[kept])
    assert len(find_artist(fig.axes[0], "not_moved_before").get_offsets()) == 0
    assert fig.fvc_counts[0]["not_corrected"] == int(nc.sum())
    # the titles: the fit's RMS / p90, the true ones, formatted as the summary prints them
    for ax, want in zip(fig.axes, fvc_log["images"]):
        rms, p90 = _true_figures(want, fvc_log)
        t = ax.get_title()
        assert f"RMS / p90 {want['fit']['rms_um']:.1f} / {want['fit']['p90_um']:.1f} um" in t, t
        assert f"(true {rms:.1f} / {p90:.1f})" in t, t
    assert "correct: dark 3, ambiguous 2" in fig.axes[0].get_title()
    assert fig.axes[1].get_title().splitlines()[2].startswith("done: dark 1")
    sup = fig._suptitle.get_text()
    w1 = fvc_log["images"][1]
    assert (f"blind RMS / p90 {w0['fit']['rms_um']:.1f} / {w0['fit']['p90_um']:.1f} um" in sup
            and f"-> final {w1['fit']['rms_um']:.1f} / {w1['fit']['p90_um']:.1f} um" in sup), sup
    assert "done" in sup and "the same in every panel" in sup
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_a_wrong_residual_would_fail(fvc_log, inst):
    # the arrows are measured - expected, not true - expected (which differ by the ~2 um measurement error)
    log = read_fvc(fvc_log["path"], field_id=FIELD)
    images, every = select_images(log, FIELD, 0)
    fig = draw_fvc(images, inst, every=every)
    assert len(fig.axes) == 1
    q = find_artist(fig.axes[0], "residuals")
    w0 = fvc_log["images"][0]
    ex, _ = fvc_log["expected"]
    seen = np.isfinite(w0["measured"][0]) & fvc_log["assigned"]
    assert not np.allclose(q.U, (w0["true"][0] - ex)[seen] * 1e3, rtol=0, atol=0.5)
    plt_close(fig)
    # without a scale given each panel has its own: its p90 drawn 18 mm long, the key a round number near it
    log_images, every = select_images(log, FIELD)
    fig = draw_fvc(log_images, inst, every=every)
    for ax, im in zip(fig.axes, log_images):
        q = find_artist(ax, "residuals")
        assert q.scale == pytest.approx(im.fit["p90_um"] / 18.0)
        key = next(c for c in ax.get_children() if c.get_gid() == "scale_key")
        assert key.U == (100.0 if im.iteration == 0 else 10.0)
    assert "per panel (see its key)" in fig._suptitle.get_text()
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_cli_writes_png_and_iteration(fvc_log, tmp_path, capsys):
    out = tmp_path / "fvc.png"
    assert plot_main(["fvc", "--log", fvc_log["path"], "--field", str(FIELD), "-o", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20000
    one = tmp_path / "one.svg"
    assert plot_main(["fvc", "--log", fvc_log["path"], "--field", str(FIELD), "--iteration", "1", "-o", str(one)]) == 0
    assert b"<svg" in one.read_bytes()[:500]
    # a failed image (no measurement) still draws, and says so
    two = tmp_path / "two.png"
    assert plot_main(["fvc", "--log", fvc_log["path"], "--field", str(FIELD2), "-o", str(two)]) == 0


def test_cli_errors_exit_2(fvc_log, tmp_path, capsys):
    out = str(tmp_path / "x.png")
    assert plot_main(["fvc", "--log", fvc_log["path"], "--field", "5", "-o", out]) == 2
    err = capsys.readouterr().err
    assert "field 5 has no FVC images" in err and f"field {FIELD} (2 images), field {FIELD2} (1 image)" in err, err
    assert plot_main(["fvc", "--log", fvc_log["path"], "--field", str(FIELD), "--iteration", "4", "-o", out]) == 2
    err = capsys.readouterr().err
    assert "no FVC image of iteration 4" in err and "its iterations: 0, 1" in err, err
    assert plot_main(["fvc", "--log", fvc_log["path"], "--field", str(FIELD), "-o", str(tmp_path / "x.jpg")]) == 2
    assert "use a .png or .svg" in capsys.readouterr().err
    # a log without the FVC topics: named, with what the log has
    from fps_coords.plot.synth import write_synthetic_night

    night = tmp_path / "night.mcap"
    write_synthetic_night(night, hours=0.05, rate_hz=0.05, n_fields=1)
    assert plot_main(["fvc", "--log", str(night), "--field", "1", "-o", out]) == 2
    err = capsys.readouterr().err
    assert "an FVC picture needs /fps/fvc/fit, /fps/fvc/measured" in err and "/fps/boresight" in err, err
    assert not os.path.exists(out)


def test_summary_report_and_plot_agree(fvc_log, tmp_path):
    """One log, three readers: log_figures (the fps-night summary's numbers and its FVC table),
    the report's FVC table, fps-plot fvc's titles -- the same texts for each field."""
    from fps_coords.plot.report import fvc_rows
    from fps_coords.sim.summary import format_summary, fvc_cells, log_figures

    fig = log_figures(fvc_log["path"])
    fields = {f["field_id"]: f for f in fig["summary"]["fields"]}
    f = fields[FIELD]
    w0, w1 = fvc_log["images"][:2]
    assert f["fvc_images"] == 2 and f["fvc_iterations"] == [0, 1] and f["fvc_action"] == "done"
    assert f["fvc_blind_rms_um"] == w0["fit"]["rms_um"] and f["fvc_final_p90_um"] == w1["fit"]["p90_um"]
    assert f["fvc_blind_true_rms_um"] == pytest.approx(_true_figures(w0, fvc_log)[0], rel=1e-12)
    assert f["fvc_final_true_p90_um"] == pytest.approx(_true_figures(w1, fvc_log)[1], rel=1e-12)
    assert f["fvc_dark"] == 3 and f["fvc_corrected"] == int(w0["correct"].sum())
    assert f["fvc_fiducial_rms_um"] == pytest.approx(3.4)
    assert f["fvc_correction_s"] == fvc_log["corr_s"] and f["move_corrections"] == 1
    assert f["move_unfold_s"] == 40.0 and f["move_fold_s"] == 38.0  # the correction is not the unfold nor a fold
    g = fields[FIELD2]
    assert g["fvc_images"] == 1 and g["fvc_action"] == "failed" and np.isnan(g["fvc_final_rms_um"])
    assert fig["summary"]["fvc_fields"] == 2

    lines = format_summary(fig["summary"], types.SimpleNamespace(name="t", site=types.SimpleNamespace(name="APO")))
    head = next(k for k, ln in enumerate(lines) if ln.split()[:2] == ["fvc", "id"])
    c = fvc_cells(f)
    row = lines[head + 1].split()
    assert row[:3] == [str(FIELD), str(FIELD), "2"]
    assert row[3:11] == [c["blind_rms"], c["blind_p90"], c["blind_true_rms"], c["blind_true_p90"], c["final_rms"],
                         c["final_p90"], c["final_true_rms"], c["final_true_p90"]]
    assert float(row[3]) == pytest.approx(w0["fit"]["rms_um"], abs=0.05)
    assert row[11:] == ["3", "3.4", str(f["fvc_corrected"]), "2", "6.5", "done"]
    assert f["fvc_held"] == 2
    # the failed field: no measurement (NaN: '-'), the truth still known (every robot where expected)
    assert lines[head + 2].split() == [str(FIELD2), str(FIELD2), "1", "-", "-", "0.0", "0.0", "-", "-", "0.0", "0.0",
                                       "500", "-", "0", "0", "0.0", "failed"]
    assert lines[head + 3].startswith("fvc: RMS / p90 um")
    # the report's FVC rows come from the same figures (read_night takes them from log_figures)
    rows = fvc_rows(types.SimpleNamespace(figures=fig))
    r = {x["field"]: x for x in rows}[str(FIELD)]
    assert {k: r[k] for k in c} == c

    log = read_fvc(fvc_log["path"])
    images, every = select_images(log, FIELD)
    pic = draw_fvc(images, every=every)
    sup = pic._suptitle.get_text()
    assert (f"blind RMS / p90 {c['blind_rms']} / {c['blind_p90']} um (true {c['blind_true_rms']} / "
            f"{c['blind_true_p90']}) -> final {c['final_rms']} / {c['final_p90']} um (true {c['final_true_rms']} / "
            f"{c['final_true_p90']}); done, {c['corrected']} robots corrected, {c['dark']} dark") in sup, sup
    import matplotlib.pyplot as plt

    plt.close(pic)


def test_report_has_the_fvc_table(fvc_log, tmp_path, monkeypatch):
    """The report of a log with FVC images: the FVC table (the summary's texts) and a picture per field."""
    import fps_coords.plot.report as report
    from fps_coords.sim.summary import fvc_cells, log_figures

    fig = log_figures(fvc_log["path"])
    stub = types.SimpleNamespace(figures=fig, site="APO", topics={}, truth=None, truth_source="", snapshots={},
                                 field_ids=lambda: [FIELD, FIELD2])
    monkeypatch.setattr("fps_coords.plot.logdata.read_night", lambda path: stub)
    monkeypatch.setattr("fps_coords.plot.night.draw_night", lambda *a, **k: __import__(
        "fps_coords.plot.wok", fromlist=["pyplot"]).pyplot().figure(figsize=(2, 2)))
    monkeypatch.setattr(report, "summary_rows", lambda night: [])
    text = report.build_report(fvc_log["path"], wok_per_field=False)
    assert "<table id='fvc'>" in text and f"id='fvc_{FIELD}'" in text and f"id='fvc_{FIELD2}'" in text
    f = next(x for x in fig["summary"]["fields"] if x["field_id"] == FIELD)
    c = fvc_cells(f)
    row = text.split("<table id='fvc'>")[1].split("</table>")[0].split("<tr>")[2]
    cells = [x.split(">", 1)[1].split("<")[0] for x in row.split("<td")[1:]]
    assert cells == [str(FIELD)] + [c[k] for k in ("images", "blind_rms", "blind_p90", "blind_true_rms",
                                                     "blind_true_p90", "final_rms", "final_p90", "final_true_rms",
                                                     "final_true_p90", "dark", "fiducial_rms", "corrected",
                                                     "held", "correction_s", "action")]
