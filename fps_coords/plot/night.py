"""Time plots of a night (matplotlib, Agg) from a :class:`~fps_coords.plot.logdata.NightData`.

Panels, x = hours since the first stamp of the night (UTC), the fields' windows (the plan's, when
the log names one) shaded alternately:

1. boresight altitude and parallactic angle (deg)                 gids ``altitude``, ``parallactic_angle``
2. guider scale, ppm from the site's default scale: measured fits ``scale_measured`` (rejected fits
   ``scale_rejected``), applied ``scale_applied``, truth ``scale_truth`` (when the log has it)
3. fibre placement error from scale (um), per pipeline update in the fields' windows: RMS and max
   over the update's targets of r * |s_used / s_truth - 1|, s_used the scale that update's wok
   positions used -- the numbers of the night summary (fps_coords.sim.summary.log_figures), so the
   plot, the report and the fps-night summary agree; a log without robot status / wok targets: per
   guider fit, r * |s_ref / s_applied - 1| (s_ref the truth, else the measured scale)  ``placement_rms``, ``placement_max``
4. reachable targets (robots on target) per robot-status update   ``reachable``, ``unreachable``, ``collision``

A night with robot moves has, instead of the window shading, each field's timeline as coloured
bands on every panel (gids ``phase_<name>``, their legend below the panels): slew, reconfiguration,
FVC, acquisition, exposures, fold -- the phases of the night summary
(:func:`fps_coords.sim.summary.field_timeline`, the ``timeline`` of each field of
fps_coords.sim.summary.log_figures), so the bands and the summary's timeline table agree. Phases a
few seconds long are narrower than a pixel on a whole night: they get a thin edge of their colour
(``fps-plot night --field`` shows them to scale).

:func:`night_series` gives the plotted arrays (so tests compare them with the input).
"""

import numpy as np

from .wok import pyplot

#: Band colour of each phase of a field's timeline (fps_coords.sim.summary.PHASES).
PHASE_COLOURS = {"slew": "#c7c7c7", "reconfiguration": "#fdae6b", "fvc": "#f7b6d2", "acquisition": "#9ecae1",
                 "exposures": "#e5f5e0", "fold": "#c49c94"}
PHASE_LABELS = {"slew": "slew", "reconfiguration": "reconfiguration (unfold)", "fvc": "FVC (corrections)",
                "acquisition": "acquisition", "exposures": "exposures (guiding)", "fold": "fold"}


def _ppm(scale, base):
    return (np.asarray(scale, float) / base - 1.0) * 1e6


def night_series(night, field_id=None):
    """The arrays the night figure plots: {name: (x_hours, y)}, plus ``t0_ns``, ``truth_note`` and
    ``phases``: the bands, [(field_id, phase name, h0, h1)] from each field's ``timeline`` in the
    log's figures (the night summary's :func:`~fps_coords.sim.summary.field_timeline`); empty for a
    night without robot moves (its timeline is only the exposures: the window shading shows it).

    ``field_id``: only that field's rows (the per-field plots of the report)."""
    t0 = night.start_ns

    def sel(d):
        return np.ones(len(d["time_ns"]), bool) if field_id is None else d["field_id"] == field_id

    def hours(t):
        return (np.asarray(t, np.int64) - t0) / 3.6e12

    b, s, st = night.boresight, night.scale, night.status
    mb, ms, mt = sel(b), sel(s), sel(st)
    out = dict(t0_ns=t0)
    out["altitude"] = (hours(b["time_ns"][mb]), np.asarray(b["alt"], float)[mb])
    out["parallactic_angle"] = (hours(b["time_ns"][mb]), np.asarray(b["parallactic_angle"], float)[mb])
    acc = np.asarray(s["accepted"], bool)[ms]
    ts = s["time_ns"][ms]
    meas = np.asarray(s["scale"], float)[ms]
    appl = np.asarray(s["applied_scale"], float)[ms]
    out["scale_measured"] = (hours(ts[acc]), _ppm(meas[acc], night.base_scale))
    out["scale_rejected"] = (hours(ts[~acc]), _ppm(meas[~acc], night.base_scale))
    out["scale_applied"] = (hours(ts), _ppm(appl, night.base_scale))
    if night.truth is not None:
        tt, tv = night.truth
        keep = np.ones(len(tt), bool)
        if len(ts):
            keep = (tt >= ts.min() - 60e9) & (tt <= ts.max() + 60e9)
        out["scale_truth"] = (hours(np.asarray(tt)[keep]), _ppm(np.asarray(tv)[keep], night.base_scale))
        ref = np.interp(ts.astype(float), np.asarray(tt, float), np.asarray(tv, float))
        out["truth_note"] = f"truth from {night.truth_source}"
    else:
        ref = meas
        out["truth_note"] = "no truth in the log: placement error vs the guider's measured scale"
    if night.figures is not None:
        # the summary's own per-update numbers (fps_coords.sim.summary.log_figures): one truth
        fs = [f for f in night.figures["summary"]["fields"] if not f["skipped"]
              and (field_id is None or f["field_id"] == field_id)]
        cat = lambda k, dt: np.concatenate([f[k] for f in fs]).astype(dt) if fs else np.zeros(0, dt)  # noqa: E731
        tp = cat("placement_t_ns", np.int64)
        out["placement_rms"] = (hours(tp), cat("placement_rms_um", float))
        out["placement_max"] = (hours(tp), cat("placement_max_um", float))
    else:
        fids = np.asarray(s["field_id"])[ms]
        rms_r = np.array([night.field_radius.get(int(f), (np.nan, np.nan))[0] for f in fids], float)
        max_r = np.array([night.field_radius.get(int(f), (np.nan, np.nan))[1] for f in fids], float)
        frac = np.abs(ref / appl - 1.0)
        out["placement_rms"] = (hours(ts), rms_r * frac * 1000.0)
        out["placement_max"] = (hours(ts), max_r * frac * 1000.0)
    for k in ("reached", "unreachable", "collision"):
        out["reachable" if k == "reached" else k] = (hours(st["time_ns"][mt]), np.asarray(st[k], float)[mt])
    out["phases"] = []
    if night.figures is not None:
        fs = [f for f in night.figures["summary"]["fields"] if not f["skipped"]]
        if any(f.get("move_moved") for f in fs):
            out["phases"] = [(f["field_id"], name, float(hours(a)), float(hours(b))) for f in fs
                             if field_id is None or f["field_id"] == field_id for name, a, b in f.get("timeline", ())]
    return out


def _field_spans(night, field_id=None):
    """[(field_id, h0, h1)]: the fields' windows of the log's figures (the plan's, see
    fps_coords.sim.summary.log_figures), else from the boresight stamps."""
    b = night.boresight
    t0 = night.start_ns
    out = []
    if night.figures is not None:
        return [(f, (w0 - t0) / 3.6e12, (w1 - t0) / 3.6e12) for f, (w0, w1) in night.figures["windows"].items()
                if field_id is None or f == field_id]
    for f in night.field_ids():
        if field_id is not None and f != field_id:
            continue
        t = b["time_ns"][b["field_id"] == f]
        if len(t):
            out.append((f, (t.min() - t0) / 3.6e12, (t.max() - t0) / 3.6e12))
    return out


def draw_night(night, field_id=None, *, figsize=(12, 11), dpi=100):
    """The night figure (four panels, see the module doc); ``field_id`` restricts it to one field."""
    from ..times import jd_to_iso, unix_ns_to_jd

    plt = pyplot()
    series = night_series(night, field_id)
    fig, axes = plt.subplots(4, 1, figsize=figsize, dpi=dpi, sharex=True)
    spans = _field_spans(night, field_id)
    for ax in axes:
        if series["phases"]:
            for f, name, h0, h1 in series["phases"]:
                c = PHASE_COLOURS[name]
                ax.axvspan(h0, h1, facecolor=c, edgecolor=c, linewidth=0 if name == "exposures" else 0.6, zorder=0,
                           gid=f"phase_{name}")
        else:
            for k, (f, h0, h1) in enumerate(spans):
                ax.axvspan(h0, h1, color="#f0f0f0" if k % 2 else "#e4ecf7", zorder=0, linewidth=0)
        ax.grid(True, linewidth=0.3, alpha=0.6)
    for f, h0, h1 in spans:
        axes[0].text((h0 + h1) / 2, 1.01, str(f), transform=axes[0].get_xaxis_transform(), ha="center", fontsize=7)

    ax = axes[0]
    x, y = series["altitude"]
    ax.plot(x, y, color="#1f77b4", linewidth=1.0, gid="altitude", label="boresight altitude")
    ax.set_ylabel("altitude (deg)")
    ax2 = ax.twinx()
    x, y = series["parallactic_angle"]
    ax2.plot(x, y, color="#ff7f0e", linewidth=1.0, gid="parallactic_angle", label="parallactic angle")
    ax2.set_ylabel("parallactic angle (deg)")
    h1_, l1 = ax.get_legend_handles_labels()
    h2_, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1_ + h2_, l1 + l2, loc="lower right", fontsize=7)

    ax = axes[1]
    x, y = series["scale_measured"]
    ax.plot(x, y, ".", color="#7f7f7f", markersize=2, gid="scale_measured", label="guider-measured (accepted fits)")
    x, y = series["scale_rejected"]
    ax.plot(x, y, "x", color="#d62728", markersize=3, gid="scale_rejected", label=f"rejected fits ({len(x)})")
    x, y = series["scale_applied"]
    ax.plot(x, y, color="#2ca02c", linewidth=1.4, gid="scale_applied", label="applied")
    if "scale_truth" in series:
        x, y = series["scale_truth"]
        ax.plot(x, y, "--", color="k", linewidth=1.0, gid="scale_truth", label="truth (simulator)")
    else:
        ax.plot([], [], " ", label="truth: not in this log")
    ax.set_ylabel(f"scale (ppm from {night.base_scale:.7f})")
    ax.legend(loc="upper right", fontsize=7)

    ax = axes[2]
    x, y = series["placement_rms"]
    ax.plot(x, y, color="#9467bd", linewidth=1.0, gid="placement_rms", label="RMS over targets")
    x, y = series["placement_max"]
    ax.plot(x, y, color="#8c564b", linewidth=0.8, gid="placement_max", label="max over targets")
    ax.set_ylabel("placement error\nfrom scale (um)")
    ax.legend(loc="upper right", fontsize=7, title=series["truth_note"], title_fontsize=7)

    ax = axes[3]
    for key, colour, label in (("reachable", "#1f77b4", "robots on target"), ("unreachable", "#e08a00", "unreachable"),
                               ("collision", "#d62728", "lost to collision")):
        x, y = series[key]
        ax.step(x, y, where="post", color=colour, linewidth=1.0, gid=key, label=label)
    ax.set_ylabel("targets")
    ax.set_xlabel(f"hours since {jd_to_iso(*unix_ns_to_jd(series['t0_ns']), ndp=0)} UTC")
    ax.legend(loc="center right", fontsize=7)
    what = f"field {field_id}" if field_id is not None else f"{len(night.field_ids())} fields"
    fig.suptitle(f"{night.site} night: {what}   ({night.path})", fontsize=10)
    if series["phases"]:
        from matplotlib.patches import Patch

        names = [n for n in PHASE_COLOURS if any(p[1] == n for p in series["phases"])]
        fig.legend(handles=[Patch(facecolor=PHASE_COLOURS[n], edgecolor="#7f7f7f", linewidth=0.4,
                                  label=PHASE_LABELS[n]) for n in names],
                   loc="lower center", fontsize=7, ncol=len(names) + 1, title=None, frameon=False,
                   bbox_to_anchor=(0.5, 0.0))
        fig.tight_layout(rect=(0, 0.025, 1, 1))
    else:
        fig.tight_layout()
    return fig


def find_line(fig, gid):
    """The first Line2D with ``gid`` in any axes of ``fig`` (None if none)."""
    for ax in fig.axes:
        for line in ax.lines:
            if line.get_gid() == gid:
                return line
    return None


def phase_bands(fig):
    """The phase bands drawn in the first panel of ``fig``: [(phase name, h0, h1)] in drawing order."""
    out = []
    for p in fig.axes[0].patches:
        gid = p.get_gid() or ""
        if gid.startswith("phase_"):
            x0, x1 = sorted(float(v) for v in (p.get_x(), p.get_x() + p.get_width()))
            out.append((gid[len("phase_"):], x0, x1))
    return out
