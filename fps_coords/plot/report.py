"""One self-contained static HTML page for a night's log: no server, no network.

Images are PNGs embedded as ``data:image/png;base64`` URIs, the style is inline, there is no
script and no external reference, so the page opens from a mail attachment or a USB stick. It
holds: the night's summary table (per field and overall), the FVC table (per field, when the log
has FVC images: the night summary's ``fvc_`` figures, as fps-night prints them), the night figure
(all fields), and per field its wok at the field's first robot status, its FVC residuals (fps-plot
fvc's picture) and its own night figure.
"""

import base64
import html
import io

import numpy as np

from .wok import pyplot

_STYLE = """body{font-family:sans-serif;margin:1.5em;color:#222}table{border-collapse:collapse;font-size:0.85em}
th,td{border:1px solid #bbb;padding:3px 7px;text-align:right}th{background:#e8eef7}td.l,th.l{text-align:left}
img{max-width:100%;height:auto;border:1px solid #ddd}h2{margin-top:1.6em;border-bottom:1px solid #ccc}
.note{color:#666;font-size:0.85em}"""


def png_data_uri(fig, dpi=80):
    """A figure as a ``data:image/png;base64,...`` URI (the figure is closed)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    pyplot().close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _iso(ns):
    from ..times import jd_to_iso, unix_ns_to_jd

    return jd_to_iso(*unix_ns_to_jd(int(ns)), ndp=0) if ns is not None else ""


def summary_rows(night):
    """Per-field summary dicts (and a last one, field "all"), from a NightData. With the log's
    figures (fps_coords.sim.summary.log_figures: the fps-night summary's function) every count,
    window and placement error is that summary's; otherwise (a log without robot status or wok
    targets) the rows are computed from the plotted series."""
    if night.figures is not None:
        return figure_rows(night)
    from .night import night_series

    rows = []
    for f in night.field_ids() + [None]:
        s = night_series(night, f)
        b = night.boresight
        mb = np.ones(len(b["time_ns"]), bool) if f is None else b["field_id"] == f
        st = night.status
        mt = np.ones(len(st["time_ns"]), bool) if f is None else st["field_id"] == f
        sc = night.scale
        ms = np.ones(len(sc["time_ns"]), bool) if f is None else sc["field_id"] == f
        t = b["time_ns"][mb]
        app = s["scale_applied"][1]
        pl = s["placement_rms"][1]
        reach = st["reached"][mt]
        rows.append(dict(
            field="all" if f is None else str(f),
            start=_iso(t.min()) if len(t) else "", end=_iso(t.max()) if len(t) else "",
            hours=f"{(t.max() - t.min()) / 3.6e12:.2f}" if len(t) else "",
            alt=f"{np.min(b['alt'][mb]):.1f} .. {np.max(b['alt'][mb]):.1f}" if len(t) else "",
            fits=f"{int(np.sum(sc['accepted'][ms]))} / {int(ms.sum())}",
            applied_ppm=f"{np.mean(app):.1f}" if len(app) else "",
            placement_um=(f"{np.nanmedian(pl):.2f} / {np.nanmax(pl):.2f}" if len(pl) and np.isfinite(pl).any() else ""),
            reachable=(f"{int(reach.min())} .. {int(reach.max())}" if len(reach) else ""),
            unreachable=str(int(st["unreachable"][mt].max())) if len(reach) else "",
            collision=str(int(st["collision"][mt].max())) if len(reach) else "",
        ))
    return rows


def figure_rows(night):
    """The report's rows from the log's figures: the night summary's per-field numbers, plus the
    altitude range and the guider fits inside each field's window (from the night's series)."""
    s = night.figures["summary"]
    b, sc = night.boresight, night.scale
    rows = []
    done = [f for f in s["fields"] if not f["skipped"]]
    for f in done + [None]:
        if f is None:
            mb = np.zeros(len(b["time_ns"]), bool)
            ms = np.zeros(len(sc["time_ns"]), bool)
            for g in done:
                mb |= (b["time_ns"] >= g["start_ns"]) & (b["time_ns"] <= g["end_ns"]) & (b["field_id"] == g["field_id"])
                ms |= (sc["time_ns"] >= g["start_ns"]) & (sc["time_ns"] <= g["end_ns"]) & (sc["field_id"] == g["field_id"])
            t0 = min((g["start_ns"] for g in done), default=None)
            t1 = max((g["end_ns"] for g in done), default=None)
        else:
            mb = (b["time_ns"] >= f["start_ns"]) & (b["time_ns"] <= f["end_ns"]) & (b["field_id"] == f["field_id"])
            ms = (sc["time_ns"] >= f["start_ns"]) & (sc["time_ns"] <= f["end_ns"]) & (sc["field_id"] == f["field_id"])
            t0, t1 = f["start_ns"], f["end_ns"]
        pick = done if f is None else [f]
        num = lambda k, agg: agg([g[k] for g in pick]) if pick else 0  # noqa: E731
        place = [g["placement_um_max"] for g in pick if np.isfinite(g["placement_um_max"])]
        rows.append(dict(
            field="all" if f is None else str(f["field_id"]),
            design="" if f is None else str(f["design_id"]),
            start=_iso(t0) if t0 is not None else "", end=_iso(t1) if t1 is not None else "",
            hours=f"{(t1 - t0) / 3.6e12:.2f}" if t0 is not None else "",
            alt=f"{np.min(b['alt'][mb]):.1f} .. {np.max(b['alt'][mb]):.1f}" if mb.any() else "",
            updates=str(num("updates", sum)), targets=str(num("targets", max)),
            placed=str(num("placed_min", min)), unreachable=str(num("unreachable_max", max)),
            outside=str(num("outside_max", max)), collision=str(num("lost_max", max)),
            fits=f"{int(np.sum(sc['accepted'][ms]))} / {int(ms.sum())}",
            err_ppm=f"{f['scale_err_ppm_last']:.2f}" if f is not None and np.isfinite(f["scale_err_ppm_last"]) else "",
            placement_um=f"{max(place):.3f}" if place else "",
            **_move_cells(pick, f is None),
        ))
    return rows


def _move_cells(pick, total):
    """Report cells of the robot moves (the summary's ``move_`` figures) of the fields in ``pick``."""
    moved = [g for g in pick if g.get("move_moved")]
    if not moved:
        return dict(move_s="", move_robots="", clearance_mm="")
    unfold = [g["move_unfold_s"] for g in moved]
    fold = [g["move_fold_s"] for g in moved if np.isfinite(g["move_fold_s"])]
    add = lambda k: sum(g[k] for g in moved)  # noqa: E731
    clear = [g["move_clearance_mm"] for g in moved if np.isfinite(g["move_clearance_mm"])]
    return dict(move_s=(f"{max(unfold):.2f} / {max(fold):.2f}" if fold else f"{max(unfold):.2f} / -")
                + (" (max)" if total else ""),
                move_robots=f"{add('move_reached')} / {add('move_deadlocked')} / {add('move_left_folded')} / "
                            f"{add('move_stuck')}",
                clearance_mm=f"{min(clear):.3f}" if clear else "")


_FIGURE_COLUMNS = (("field", "field"), ("design", "design"), ("start", "window start (UTC)"),
                   ("end", "window end (UTC)"), ("hours", "hours"), ("alt", "altitude (deg)"), ("updates", "updates"),
                   ("targets", "targets"), ("placed", "placed (min)"), ("unreachable", "unreachable (max)"),
                   ("outside", "outside field (max)"), ("collision", "lost to collision (max)"),
                   ("fits", "accepted / guider fits"), ("err_ppm", "guider error at the end (ppm)"),
                   ("placement_um", "placement error from scale, max (um)"),
                   ("move_s", "move / fold (s)"), ("move_robots", "robots reached / deadlocked / left folded / stuck"),
                   ("clearance_mm", "closest clearance on the moves (mm)"))

_COLUMNS = (("field", "field"), ("start", "start (UTC)"), ("end", "end (UTC)"), ("hours", "hours"),
            ("alt", "altitude (deg)"), ("fits", "accepted / guider fits"), ("applied_ppm", "mean applied scale (ppm)"),
            ("placement_um", "placement error from scale, median / max RMS (um)"),
            ("reachable", "robots on target"), ("unreachable", "unreachable (max)"),
            ("collision", "lost to collision (max)"))


def fvc_rows(night):
    """Per-field FVC rows of the report: the night summary's ``fvc_`` figures of each field with FVC
    images, as :func:`fps_coords.sim.summary.fvc_cells` formats them (the fps-night summary's FVC
    table and fps-plot fvc's titles print the same texts); [] when no field has any."""
    if night.figures is None:
        return []
    from ..sim.summary import fvc_cells

    return [dict(field=str(f["field_id"]), **fvc_cells(f)) for f in night.figures["summary"]["fields"]
            if not f["skipped"] and f.get("fvc_images")]


_FVC_COLUMNS = (("field", "field"), ("images", "FVC images"), ("blind_rms", "blind RMS (um)"),
                ("blind_p90", "blind p90 (um)"), ("blind_true_rms", "blind true RMS (um)"),
                ("blind_true_p90", "blind true p90 (um)"), ("final_rms", "final RMS (um)"),
                ("final_p90", "final p90 (um)"), ("final_true_rms", "final true RMS (um)"),
                ("final_true_p90", "final true p90 (um)"), ("dark", "dark fibres (image 0)"),
                ("fiducial_rms", "fiducial fit RMS, max (um)"), ("corrected", "robots corrected"),
                ("held", "held by the correction (would collide)"),
                ("correction_s", "correction moves (s)"), ("action", "last action"))


def _table(rows, columns=None, table_id="summary"):
    if columns is None:
        columns = _FIGURE_COLUMNS if rows and "updates" in rows[0] else _COLUMNS
    head = "".join(f"<th class='l'>{html.escape(t)}</th>" if k == "field" else f"<th>{html.escape(t)}</th>"
                   for k, t in columns)
    body = []
    for r in rows:
        cells = "".join(f"<td class='l'>{html.escape(r[k])}</td>" if k == "field" else f"<td>{html.escape(r[k])}</td>"
                        for k, _ in columns)
        body.append(f"<tr>{cells}</tr>")
    return f"<table id='{table_id}'><tr>{head}</tr>{''.join(body)}</table>"


def build_report(path, *, wok_per_field=True, dpi=80):
    """The HTML text of the report of the log at ``path``."""
    from .logdata import read_night, scene_from_wok_rows
    from .night import draw_night
    from .wok import draw_wok

    night = read_night(path)
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>FPS night {html.escape(str(path))}"
             f"</title><style>{_STYLE}</style></head><body>",
             f"<h1>{html.escape(night.site)} night report</h1>",
             f"<p class='note'>log {html.escape(str(path))}; topics: "
             + html.escape(", ".join(f"{n} ({c})" for n, c in sorted(night.topics.items()) if c)) + "</p>",
             "<h2>Summary</h2>", _table(summary_rows(night))]
    if night.truth is None:
        parts.append("<p class='note'>No truth in this log (no metadata record or topic named 'truth'): "
                     "placement errors are against the guider's measured scale.</p>")
    else:
        parts.append(f"<p class='note'>Truth: {html.escape(night.truth_source)}.</p>")
    fvc = fvc_rows(night)
    if fvc:
        parts += ["<h2>FVC</h2>", _table(fvc, _FVC_COLUMNS, "fvc"),
                  "<p class='note'>RMS / p90 of the assigned robots' metrology fibres: blind = image 0 (after the "
                  "unfold), final = the field's last image; measured = the FVC fit's (/fps/fvc/fit), true = the "
                  "simulator's (/fps/sim/fvc, dark fibres included; '-' without it).</p>"]
    parts += ["<h2>Night</h2>", f"<img id='night_all' alt='night' src='{png_data_uri(draw_night(night), dpi)}'>"]
    instrument = None
    if night.snapshots or night.figures is not None:
        from ..instrument import Instrument

        instrument = Instrument(night.site)
    windows = night.figures["windows"] if night.figures is not None else {}
    fvc_log = None
    if fvc:
        try:
            from .fvc import read_fvc

            fvc_log = read_fvc(path, summary_stamps={
                f["field_id"]: list(f["fvc_stamps_ns"]) for f in night.figures["summary"]["fields"]
                if not f["skipped"] and f.get("fvc_images")})
        except Exception as exc:  # noqa: BLE001 - the rest of the report stands without the FVC pictures
            parts.append(f"<p class='note'>FVC pictures not drawn: {html.escape(str(exc))}</p>")
    for f in (list(windows) if windows else night.field_ids()):
        parts.append(f"<h2 id='field_{f}'>Field {f}</h2>")
        if wok_per_field and (f in windows or f in night.snapshots):
            try:
                if f in windows:  # the wok at the middle of the field's window (as fps-plot wok --field)
                    from .logdata import wok_rows

                    rows = wok_rows(path, time_ns=(windows[f][0] + windows[f][1]) // 2)
                else:
                    rows = night.snapshots[f]
                scene = scene_from_wok_rows(rows, path, instrument)
                parts.append(f"<img id='wok_{f}' alt='wok of field {f}' "
                             f"src='{png_data_uri(draw_wok(scene, figsize=(12, 9.5)), dpi)}'>")
            except Exception as exc:  # one bad field must not lose the whole report
                parts.append(f"<p class='note'>wok of field {f} not drawn: {html.escape(str(exc))}</p>")
        if fvc_log is not None and fvc_log.summary_stamps.get(f):
            try:
                from .fvc import draw_fvc, select_images

                images, every = select_images(fvc_log, f)
                parts.append(f"<img id='fvc_{f}' alt='FVC residuals of field {f}' "
                             f"src='{png_data_uri(draw_fvc(images, instrument, every=every, panel_size=5.0), dpi)}'>")
            except Exception as exc:  # noqa: BLE001 - one bad field must not lose the whole report
                parts.append(f"<p class='note'>FVC of field {f} not drawn: {html.escape(str(exc))}</p>")
        parts.append(f"<img id='night_{f}' alt='night of field {f}' "
                     f"src='{png_data_uri(draw_night(night, f, figsize=(12, 9)), dpi)}'>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(path, out, **kwargs):
    """Write the report of log ``path`` to ``out`` (HTML); returns ``out``."""
    text = build_report(path, **kwargs)
    with open(out, "w", encoding="utf-8") as fh:
        fh.write(text)
    return out
