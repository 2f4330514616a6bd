"""Night plots from a log: the plotted series are the logged ones; a log without the needed
topics is refused naming them (CLI exit 2)."""

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("rclpy")

from fps_coords.plot.cli import main as plot_main  # noqa: E402
from fps_coords.plot.logdata import MissingTopics, read_night, scene_from_log  # noqa: E402
from fps_coords.plot.night import draw_night, find_line, night_series  # noqa: E402
from fps_coords.plot.synth import write_synthetic_night  # noqa: E402


@pytest.fixture(scope="module")
def night_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("night") / "night.mcap"
    info = write_synthetic_night(path, hours=0.5, rate_hz=0.1, n_fields=2, unreachable=(3,), seed=4)
    return path, info


def test_scale_history_is_plotted_exactly(night_log):
    path, info = night_log
    night = read_night(path)
    fig = draw_night(night)
    base = night.base_scale
    t_app, s_app = info["applied"]
    t0 = min(t_app.min(), night.boresight["time_ns"].min())
    line = find_line(fig, "scale_applied")
    np.testing.assert_array_equal(line.get_ydata(), (s_app / base - 1.0) * 1e6)
    np.testing.assert_allclose(line.get_xdata(), (t_app - t0) / 3.6e12, rtol=0, atol=1e-12)
    t_m, s_m = info["measured"]
    np.testing.assert_array_equal(find_line(fig, "scale_measured").get_ydata(), (s_m / base - 1.0) * 1e6)
    # truth from the log's metadata
    assert night.truth_source == "metadata record 'truth'"
    tt, ts = info["truth"]
    truth = find_line(fig, "scale_truth")
    ppm = (ts / base - 1.0) * 1e6
    assert len(truth.get_ydata()) > 10
    assert np.isin(truth.get_ydata(), ppm).all()
    # a wrong series would not match: the applied scale is not the measured one
    assert not np.array_equal(find_line(fig, "scale_applied").get_ydata(), find_line(fig, "scale_measured").get_ydata())


def test_placement_error_and_reachable(night_log):
    path, info = night_log
    night = read_night(path)
    s = night_series(night)
    x, err = s["placement_rms"]
    _, err_max = s["placement_max"]
    tt, ts = info["truth"]
    t_app, s_app = info["applied"]
    # the summary's definition (one truth for plot, report and fps-night), recomputed here from the
    # log's wok tables: per update t, r * |s_used / s_truth(t) - 1| over the update's good targets,
    # s_used the applied scale stamped last before t (the site default before any)
    from fps_coords.log.reader import LogReader
    from fps_msgs_py.stamps import stamp_to_ns
    from fps_msgs_py.topics import WOK_TARGETS

    want_t, want_rms, want_max = [], [], []
    with LogReader(path) as r:
        for m in r.messages([WOK_TARGETS.name]):
            t = stamp_to_ns(m.message.header.stamp)
            rows = WOK_TARGETS.from_msg(m.message)
            rad = np.hypot(rows["x_wok"], rows["y_wok"])[rows["flags"] == 0]
            k = np.searchsorted(t_app, t) - 1
            used = s_app[k] if k >= 0 else night.base_scale
            frac = abs(used / np.interp(float(t), tt.astype(float), ts) - 1)
            want_t.append(t)
            want_rms.append(np.sqrt(np.mean(rad ** 2)) * frac * 1000.0)
            want_max.append(rad.max() * frac * 1000.0)
    order = np.argsort(want_t, kind="stable")
    np.testing.assert_allclose(x, (np.asarray(want_t)[order] - night.start_ns) / 3.6e12, rtol=0, atol=1e-12)
    np.testing.assert_allclose(err, np.asarray(want_rms)[order], rtol=1e-12)
    np.testing.assert_allclose(err_max, np.asarray(want_max)[order], rtol=1e-12)
    assert 150 < np.sqrt(np.mean(rad ** 2)) < 250  # RMS radius of 500 targets over a 325 mm wok
    _, reach = s["reachable"]
    _, unr = s["unreachable"]
    assert (unr >= 1).all() and (reach + unr <= 500).all() and reach.min() > 400
    assert set(night.field_ids()) == {f for f, _, _ in info["fields"]}
    alt = find_line(draw_night(night), "altitude")
    np.testing.assert_array_equal(alt.get_ydata(), night.boresight["alt"])


def test_without_truth_says_so(tmp_path):
    path = tmp_path / "nt.mcap"
    write_synthetic_night(path, hours=0.1, rate_hz=0.05, n_fields=1)
    # strip the truth: rewrite without metadata
    from fps_coords.log.reader import LogReader
    from fps_coords.log.writer import LogWriter

    out = tmp_path / "notruth.mcap"
    with LogReader(path) as r, LogWriter(out) as w:
        for t in r.topics():
            w.add_topic(t.name, t.type)
        for m in r.messages(raw=True):
            w.write(m.topic, m.message, log_time_ns=m.log_time_ns)
    night = read_night(out)
    assert night.truth is None
    fig = draw_night(night)
    assert find_line(fig, "scale_truth") is None
    labels = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    assert "truth: not in this log" in labels
    assert "no truth in the log" in night_series(night)["truth_note"]


def test_missing_topics_named_and_exit_2(tmp_path, capsys):
    path = tmp_path / "status_only.mcap"
    write_synthetic_night(path, hours=0.05, rate_hz=0.05, n_fields=1, topics=["/fps/robot/status"])
    with pytest.raises(MissingTopics) as exc:
        read_night(path)
    assert "/fps/boresight" in str(exc.value) and "/fps/guider/scale" in str(exc.value)
    assert "/fps/robot/status (" in str(exc.value)
    assert plot_main(["night", str(path), "-o", str(tmp_path / "n.png")]) == 2
    err = capsys.readouterr().err
    assert "needs /fps/boresight, /fps/guider/scale" in err
    from fps_coords.plot.cli import report_main

    assert report_main([str(path), "-o", str(tmp_path / "r.html")]) == 2
    assert not (tmp_path / "r.html").exists()
    empty = tmp_path / "bore_only.mcap"
    write_synthetic_night(empty, hours=0.05, rate_hz=0.05, n_fields=1, topics=["/fps/boresight"])
    assert plot_main(["wok", "--log", str(empty), "-o", str(tmp_path / "w.png")]) == 2
    assert "a wok picture needs /fps/robot/status" in capsys.readouterr().err


def test_cli_wok_from_log_and_design(night_log, tmp_path):
    path, info = night_log
    fid = info["fields"][1][0]
    scene = scene_from_log(path, field_id=fid)
    assert scene.field_id == fid and scene.counts()["targets_unreachable"] >= 1
    assert scene.guide_expected is not None and scene.guide_measured is not None
    from fps_coords.times import jd_to_iso, unix_ns_to_jd

    when = jd_to_iso(*unix_ns_to_jd(info["fields"][0][1] + 60 * 10**9), ndp=0)
    assert scene_from_log(path, time_ns=info["fields"][0][1] + 60 * 10**9).field_id == info["fields"][0][0]
    for args in (["wok", "--log", str(path), "--time", when, "-o", str(tmp_path / "a.png")],
                 ["wok", "--log", str(path), "--field", str(fid), "-o", str(tmp_path / "b.svg")],
                 ["night", str(path), "--field", str(fid), "-o", str(tmp_path / "c.png")]):
        assert plot_main(args) == 0, args
    assert plot_main(["wok", "--log", str(path), "-o", str(tmp_path / "x.jpg")]) == 2
    assert plot_main(["wok", "--log", str(path), "--field", "999999", "-o", str(tmp_path / "d.png")]) == 2
