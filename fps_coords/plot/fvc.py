"""The FVC loop of a field, drawn: the robots' residuals in the wok, one panel per image.

Reading (:func:`read_fvc`, no matplotlib): every ``/fps/fvc/fit`` of a log (one row per image:
the fit, the figures, the loop's action, lineage) keyed by its header stamp (the image's), with
the ``/fps/fvc/measured`` rows (per robot: expected / measured metrology-fibre wok xy, flags,
assigned, correct) and the ``/fps/sim/fvc`` truth (kind-1 rows: the true metrology-fibre
positions, dark ones too) of the same stamp. The true figures of an image are computed with the
night summary's own functions (:func:`fps_coords.sim.summary.true_offsets_um`,
:func:`~fps_coords.sim.summary.offset_figures`), and the images of a field are the ones the
summary picks (the stamps of its ``fvc_stamps_ns``, or :func:`fps_coords.sim.summary.field_images`
for a log the summary cannot window): the picture, the summary and the report print the same
numbers, formatted by :func:`fps_coords.sim.summary.um_text`.

Drawing (matplotlib, Agg): :func:`draw_fvc` -> a Figure whose axes are exactly the panels (whole
wok, to scale, wok mm), one per image of the field's configuration (iteration 0: after the blind
move; k: after the k-th correction). Per panel: an arrow per measured robot from its expected
position, measured - expected magnified (each panel its own scale, its p90 drawn 18 mm long, or
one ``arrow_scale`` for all; ``quiverkey`` gid ``scale_key`` gives it in um), the assigned robots
dark blue (gid ``residuals``; the robots counted in RMS / p90), the others grey
(``residuals_unassigned``); dark robots red crosses at their expected position (``dark``; with
the truth, a green arrow to where they truly are, ``dark_true``), ambiguous ones orange diamonds
(``ambiguous``); on an image followed by a correction the assigned robots measured but not
corrected (dead band, unreachable, excluded) purple rings (``not_corrected``), and on a later
image the assigned robots the previous image's correction did not move (their commanded angles
unchanged: dark or ambiguous then, dead band, held by the correction move, ...) pink rings
(``not_moved_before``: they keep their earlier error); GFAs (``gfa_<id>``) and fiducials
(``fiducials``). The panel title gives the image's RMS / p90 (measured: the fit's; true: the
simulator's), the suptitle the field's blind -> final figures and the loop's last action.
"""

from dataclasses import dataclass, field

import numpy as np

from fps_msgs_py.flags import FVCAction

from ..errors import FPSError

FVC_FIT = "/fps/fvc/fit"
FVC_MEASURED = "/fps/fvc/measured"
SIM_FVC = "/fps/sim/fvc"

DARK_COLOUR = "#d62728"
AMBIGUOUS_COLOUR = "#e08a00"
NOT_CORRECTED_COLOUR = "#6a3d9a"
ASSIGNED_COLOUR = "#1f3b73"
UNASSIGNED_COLOUR = "#a0a0a0"
TRUE_COLOUR = "#2ca02c"
NOT_MOVED_COLOUR = "#e377c2"


class NoFVCImages(FPSError):
    """The log has no FVC image of the field (or iteration) asked for; the message lists what it has."""


@dataclass(eq=False)
class FVCImage:
    """One FVC image of a log. ``stamp_ns`` (header stamp); ``fit``: the night summary's dict of
    its /fps/fvc/fit row (``action``, ``rms_um``, ``p90_um``, ``n_dark``, ..., lineage) with the
    ``true_*`` figures when the log has its truth; ``measured``: the /fps/fvc/measured columns
    (dict of arrays, None without); ``truth``: /fps/sim/fvc kind-1 columns (``source_id``,
    ``x_wok``, ``y_wok``, ``centroid``; None without)."""

    stamp_ns: int
    fit: dict
    measured: dict = None
    truth: dict = None
    site: str = "APO"

    @property
    def field_id(self):
        return self.fit["field_id"]

    @property
    def design_id(self):
        return self.fit["design_id"]

    @property
    def iteration(self):
        return self.fit["iteration"]

    @property
    def config_stamp_ns(self):
        return self.fit["config_stamp_ns"]

    @property
    def action(self):
        from ..sim.summary import FVC_ACTIONS

        return FVC_ACTIONS.get(self.fit["action"], f"action {self.fit['action']}")

    def true_offsets_um(self):
        """(N,) |true - expected| um of every robot of ``measured`` (NaN: no truth for it)."""
        from ..sim.summary import true_offsets_um

        m, t = self.measured, self.truth
        if m is None or t is None:
            return None
        return true_offsets_um(m["positioner_id"], m["expected_x"], m["expected_y"], t["source_id"], t["x_wok"],
                               t["y_wok"])


@dataclass(eq=False)
class FVCLog:
    """The FVC images of a log: ``images`` {stamp: :class:`FVCImage`}; ``site``; ``path``."""

    images: dict
    site: str = "APO"
    path: str = ""
    summary_stamps: dict = field(default_factory=dict)  # {field_id: [stamps]} from the night summary, if any

    def fits(self):
        """{stamp: fit dict}: what :func:`fps_coords.sim.summary.field_images` selects from."""
        return {t: im.fit for t, im in self.images.items()}

    def field_ids(self):
        """The fields with FVC images, in the order of their first image."""
        out = []
        for t in sorted(self.images):
            f = self.images[t].field_id
            if f not in out:
                out.append(f)
        return out

    def describe(self):
        """'field 1001 (2 images), field 1002 (1 image)' (for messages)."""
        if not self.images:
            return "no FVC images"
        n = {}
        for im in self.images.values():
            n[im.field_id] = n.get(im.field_id, 0) + 1
        return ", ".join(f"field {f} ({n[f]} image{'s' if n[f] != 1 else ''})" for f in self.field_ids())

    def field_images(self, field_id):
        """The images of the field's configuration (by iteration): the night summary's choice."""
        from ..sim.summary import field_images

        stamps = self.summary_stamps.get(int(field_id))
        if stamps:
            return [self.images[t] for t in stamps if t in self.images]
        return [self.images[t] for t, _ in field_images(self.fits(), field_id)]

    def configurations(self, field_id):
        from ..sim.summary import field_configurations

        return field_configurations(self.fits(), field_id)


def read_fvc(path, *, field_id=None, summary_stamps=None):
    """The FVC images of the log at ``path`` (an :class:`FVCLog`). ``field_id``: only that
    field's measurements and truth are decoded (every fit is). ``summary_stamps``: {field_id:
    stamps} of the night summary (``fvc_stamps_ns`` of :func:`fps_coords.sim.summary.log_figures`);
    None: taken from ``log_figures(path)`` when the log has robot status (else
    :func:`fps_coords.sim.summary.field_images` picks). Raises
    :class:`fps_coords.plot.logdata.MissingTopics` for a log without /fps/fvc/fit and
    /fps/fvc/measured messages."""
    from ..sim.summary import _fvc_fit_row, offset_figures
    from .logdata import _decode, _require, _stamp, open_log, raw_messages, site_of

    with open_log(path) as reader:
        counts = _require(reader, [FVC_FIT, FVC_MEASURED], "an FVC picture")
        site = site_of(reader)
        fits, raw = {}, {FVC_MEASURED: {}, SIM_FVC: {}}
        for topic, log_t, _, data in raw_messages(reader, [FVC_FIT, FVC_MEASURED, SIM_FVC]):
            s = _stamp(data, log_t)
            if topic == FVC_FIT:
                rows = _decode(reader, FVC_FIT, data)
                if len(rows):
                    fits[s] = _fvc_fit_row(rows[0])
            else:
                raw[topic][s] = data  # the last of a stamp, as the summary (decoded below, those wanted)
        images = {}
        for s, fit in fits.items():
            if field_id is not None and fit["field_id"] != int(field_id):
                images[s] = FVCImage(s, fit, site=site)
                continue
            m = t = None
            if s in raw[FVC_MEASURED]:
                rows = _decode(reader, FVC_MEASURED, raw[FVC_MEASURED][s])
                m = {n: np.asarray(rows[n]) for n in rows.dtype.names}
            if s in raw[SIM_FVC]:
                rows = _decode(reader, SIM_FVC, raw[SIM_FVC][s])
                k = rows["kind"] == 1
                t = {n: np.asarray(rows[n][k]) for n in ("source_id", "x_wok", "y_wok", "centroid")}
            im = FVCImage(s, dict(fit), m, t, site)
            off = im.true_offsets_um()
            if off is not None:
                a = m["assigned"] != 0
                im.fit.update({f"true_{k}": v for k, v in offset_figures(off[a]).items()})
            images[s] = im
        has_status = bool(counts.get("/fps/robot/status"))
    if summary_stamps is None:
        summary_stamps = {}
        if has_status:
            from ..sim.summary import log_figures

            try:
                summ = log_figures(path)["summary"]
                summary_stamps = {f["field_id"]: list(f["fvc_stamps_ns"]) for f in summ["fields"]
                                  if not f["skipped"] and f.get("fvc_images")}
            except FPSError:
                summary_stamps = {}
    return FVCLog(images, site, str(path), dict(summary_stamps))


def select_images(log, field_id, iteration=None):
    """(images of the field's configuration, all images of it): only ``iteration`` in the first
    when given. Raises :class:`NoFVCImages` naming the field (and the iteration) and listing what
    the log has."""
    every = log.field_images(field_id)
    if not every:
        raise NoFVCImages(f"field {field_id} has no FVC images in {log.path}; the log's fields with FVC data: "
                          f"{log.describe()}")
    if iteration is None:
        return every, every
    pick = [im for im in every if im.iteration == int(iteration)]
    if not pick:
        raise NoFVCImages(f"field {field_id} has no FVC image of iteration {iteration} in {log.path} (its "
                          f"iterations: {', '.join(str(im.iteration) for im in every)})")
    return pick, every


def field_figures(images):
    """The night summary's per-field FVC figures (``fvc_`` keys, :func:`fps_coords.sim.summary.fvc_figures`)
    of a field's images, as a summary field dict."""
    from ..sim.summary import fvc_figures

    return {f"fvc_{k}": v for k, v in fvc_figures([(im.stamp_ns, im.fit) for im in images]).items()}


# --------------------------------------------------------------------------- drawing
def residuals_um(image):
    """(dx, dy) um, measured - expected, of every robot of the image's measurement (NaN: not measured)."""
    m = image.measured
    return (np.asarray(m["measured_x"], float) - m["expected_x"]) * 1e3, \
        (np.asarray(m["measured_y"], float) - m["expected_y"]) * 1e3


def default_arrow_scale(images):
    """(mm of arrow per um, key um): the largest image p90 (measured) drawn as ~18 mm, the key a round number."""
    p90 = [im.fit["p90_um"] for im in images if np.isfinite(im.fit["p90_um"])]
    if not p90:
        off = [np.nanmax(np.hypot(*residuals_um(im))) for im in images
               if im.measured is not None and np.isfinite(np.hypot(*residuals_um(im))).any()]
        p90 = off or [50.0]
    ref = max(max(p90), 1.0)
    key = float(min((1, 2, 5, 10, 20, 50, 100, 200, 500, 1000), key=lambda k: abs(np.log(k / ref))))
    return 18.0 / ref, key


def _panel_title(im, mm_per_um):
    from ..sim.summary import um_text
    from ..times import jd_to_iso, unix_ns_to_jd

    f = im.fit
    what = "blind move" if im.iteration == 0 else f"correction {im.iteration}"
    when = jd_to_iso(*unix_ns_to_jd(int(im.stamp_ns)), ndp=0)[11:19]
    true = (f"true {um_text(f.get('true_rms_um'))} / {um_text(f.get('true_p90_um'))}"
            if "true_rms_um" in f else "no truth")
    return (f"image {im.iteration} (after the {what}) {when} UTC\n"
            f"RMS / p90 {um_text(f['rms_um'])} / {um_text(f['p90_um'])} um ({true})\n"
            f"{im.action}: dark {f['n_dark']}, ambiguous {f['n_ambiguous']}, corrected {f['n_corrected']}; "
            f"fiducials {um_text(f['fiducial_rms_um'])} um; arrows x{mm_per_um * 1e3:.0f}")


def _draw_panel(ax, inst, im, mm_per_um, key_um, previous=None):
    from matplotlib.lines import Line2D

    from ..fvc import CorrectionFlag
    from .scene import gfa_outlines
    from .wok import frame_wok

    gid, outline = gfa_outlines(inst)
    for g_, o in zip(gid, outline):
        ax.add_line(Line2D(o[:, 0], o[:, 1], color="#444444", linewidth=0.8, gid=f"gfa_{int(g_)}", zorder=2))
    fid = np.asarray(inst.fiducials.xy, float)
    ax.scatter(fid[:, 0], fid[:, 1], s=3, c="k", marker="s", gid="fiducials", zorder=2, linewidths=0)
    allp = np.concatenate([outline.reshape(-1, 2), fid])
    counts = dict(dark=0, ambiguous=0, not_corrected=0, not_moved_before=0, assigned=0, unassigned=0)
    m = im.measured
    q = None
    if m is not None:
        ex, ey = np.asarray(m["expected_x"], float), np.asarray(m["expected_y"], float)
        dx, dy = residuals_um(im)
        flags = np.asarray(m["flags"], np.int64)
        assigned = np.asarray(m["assigned"]) != 0
        seen = np.isfinite(dx) & np.isfinite(dy)
        dark = (flags & int(CorrectionFlag.DARK)) != 0
        amb = (flags & int(CorrectionFlag.AMBIGUOUS)) != 0
        allp = np.concatenate([allp, np.stack([ex, ey], 1)[np.isfinite(ex) & np.isfinite(ey)]])
        kw = dict(angles="xy", scale_units="xy", scale=1.0 / mm_per_um, width=0.0022, headwidth=3.5, headlength=4,
                  zorder=4)
        # quiver needs at least one vector; an empty set is drawn as nothing (and still carries its gid)
        for sel, colour, name in ((seen & ~assigned, UNASSIGNED_COLOUR, "residuals_unassigned"),
                                  (seen & assigned, ASSIGNED_COLOUR, "residuals")):
            qq = ax.quiver(ex[sel], ey[sel], dx[sel], dy[sel], color=colour, gid=name, **kw)
            if name == "residuals":
                q = qq
        counts["assigned"], counts["unassigned"] = int((seen & assigned).sum()), int((seen & ~assigned).sum())
        ax.scatter(ex[dark], ey[dark], s=22, marker="x", c=DARK_COLOUR, linewidths=1.0, gid="dark", zorder=6)
        ax.scatter(ex[amb], ey[amb], s=22, marker="D", facecolors="none", edgecolors=AMBIGUOUS_COLOUR,
                   linewidths=0.9, gid="ambiguous", zorder=6)
        counts["dark"], counts["ambiguous"] = int(dark.sum()), int(amb.sum())
        if im.fit["action"] == FVCAction.CORRECT:  # followed by a correction: who was not moved
            nc = assigned & seen & (np.asarray(m["correct"]) == 0)
        else:
            nc = np.zeros(len(ex), bool)
        ax.scatter(ex[nc], ey[nc], s=40, facecolors="none", edgecolors=NOT_CORRECTED_COLOUR, linewidths=0.9,
                   gid="not_corrected", zorder=5)
        counts["not_corrected"] = int(nc.sum())
        kept = np.zeros(len(ex), bool)
        pm = previous.measured if previous is not None and previous.fit["action"] == FVCAction.CORRECT else None
        if pm is not None:  # the robots the correction before this image left where they were: same commanded angles
            before = {int(p): (a_, b_) for p, a_, b_ in zip(pm["positioner_id"], pm["commanded_alpha"],
                                                          pm["commanded_beta"])}
            same = [int(p) in before and abs(before[int(p)][0] - a_) <= 1e-9 and abs(before[int(p)][1] - b_) <= 1e-9
                    for p, a_, b_ in zip(m["positioner_id"], m["commanded_alpha"], m["commanded_beta"])]
            kept = assigned & np.array(same, bool)
        ax.scatter(ex[kept], ey[kept], s=55, facecolors="none", edgecolors=NOT_MOVED_COLOUR, linewidths=0.9,
                   gid="not_moved_before", zorder=5)
        counts["not_moved_before"] = int(kept.sum())
        off = im.true_offsets_um()
        if off is not None:
            t = im.truth
            order = np.argsort(t["source_id"], kind="stable")
            ids = np.asarray(m["positioner_id"], np.int64)
            k = np.clip(np.searchsorted(np.asarray(t["source_id"])[order], ids), 0, max(len(order) - 1, 0))
            has = len(order) > 0
            hit = (np.asarray(t["source_id"])[order][k] == ids) if has else np.zeros(len(ids), bool)
            sel = dark & hit
            j = order[k][sel] if has else np.zeros(0, int)
            tx = (np.asarray(t["x_wok"], float)[j] - ex[sel]) * 1e3
            ty = (np.asarray(t["y_wok"], float)[j] - ey[sel]) * 1e3
            ax.quiver(ex[sel], ey[sel], tx, ty, color=TRUE_COLOUR, gid="dark_true", **kw)
    else:
        ax.text(0.5, 0.5, f"no {FVC_MEASURED} for this image", transform=ax.transAxes, ha="center", va="center")
    if q is None:  # a key needs a quiver: an empty one
        q = ax.quiver([], [], [], [], angles="xy", scale_units="xy", scale=1.0 / mm_per_um, gid="residuals")
    key = ax.quiverkey(q, 0.80, 0.035, key_um, f"{key_um:g} um", labelpos="E", coordinates="axes",
                       fontproperties=dict(size=8))
    key.set_gid("scale_key")
    frame_wok(ax, allp)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(_panel_title(im, mm_per_um), fontsize=8)
    return counts


def _suptitle(images, every, common, n_configs=1):
    from ..sim.summary import fvc_cells
    from ..times import jd_to_iso, unix_ns_to_jd

    first = every[0]
    c = fvc_cells(field_figures(every))
    when = jd_to_iso(*unix_ns_to_jd(int(first.config_stamp_ns)), ndp=0) if first.config_stamp_ns > 0 else "?"
    which = f", configuration 1 of {n_configs} of the field" if n_configs > 1 else ""
    shown = "" if len(images) == len(every) else f" (image {', '.join(str(i.iteration) for i in images)} shown)"
    how = "(see the key)" if len(images) == 1 else "the same in every panel" if common else "per panel (see its key)"
    return (f"{first.site} field {first.field_id} design {first.design_id}: FVC loop of the configuration of {when} "
            f"UTC{which}, {len(every)} image{'s' if len(every) != 1 else ''}{shown}\n"
            f"blind RMS / p90 {c['blind_rms']} / {c['blind_p90']} um (true {c['blind_true_rms']} / "
            f"{c['blind_true_p90']}) -> final {c['final_rms']} / {c['final_p90']} um (true {c['final_true_rms']} / "
            f"{c['final_true_p90']}); {c['action']}, {c['corrected']} robots corrected, {c['dark']} dark\n"
            f"arrows: metrology fibre measured - expected, magnified "
            f"{how} (assigned robots blue: the RMS / p90; the others grey)")


def draw_fvc(images, instrument=None, *, every=None, arrow_scale=None, key_um=None, panel_size=6.0, dpi=100,
             n_configs=1):
    """The residual panels of ``images`` (:class:`FVCImage` of one configuration, by iteration;
    ``every``: all images of the configuration, for the suptitle's blind -> final figures, default
    ``images``). ``arrow_scale``: mm of arrow per um, the same in every panel (default: each
    panel's :func:`default_arrow_scale`); ``key_um``: the key's length (default: the round number
    nearest the largest p90). Returns the Figure; ``fig.axes`` are the panels, in iteration order."""
    from ..instrument import Instrument
    from .wok import pyplot

    plt = pyplot()
    every = list(images) if every is None else list(every)
    if not images:
        raise NoFVCImages("no FVC images to draw")
    inst = instrument if instrument is not None else Instrument(images[0].site)
    if arrow_scale is not None:
        scales = [(float(arrow_scale), default_arrow_scale(images)[1])] * len(images)
    else:
        scales = [default_arrow_scale([im]) for im in images]
    if key_um is not None:
        scales = [(mm, float(key_um)) for mm, _ in scales]
    n = len(images)
    ncols = min(n, 3)
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(panel_size * ncols, panel_size * nrows + 1.6), dpi=dpi,
                             squeeze=False, layout="constrained")
    flat = list(axes.ravel())
    for ax in flat[n:]:
        fig.delaxes(ax)
    before = {im.iteration + 1: im for im in every}
    counts = [_draw_panel(ax, inst, im, mm, key, before.get(im.iteration))
              for ax, im, (mm, key) in zip(flat, images, scales)]
    fig.suptitle(_suptitle(images, every, arrow_scale is not None, n_configs), fontsize=9)
    _legend(fig, counts)
    fig.fvc_counts = counts  # per panel: the robots drawn in each style (tests, messages)
    return fig


def _legend(fig, counts):
    from matplotlib.lines import Line2D

    tot = lambda k: ", ".join(str(c[k]) for c in counts)  # noqa: E731
    handles = [
        Line2D([], [], color=ASSIGNED_COLOUR, linewidth=2, label=f"assigned, measured ({tot('assigned')})"),
        Line2D([], [], color=UNASSIGNED_COLOUR, linewidth=2, label=f"not assigned ({tot('unassigned')})"),
        Line2D([], [], linestyle="none", marker="x", color=DARK_COLOUR, label=f"dark ({tot('dark')})"),
        Line2D([], [], linestyle="none", marker="D", markerfacecolor="none", markeredgecolor=AMBIGUOUS_COLOUR,
               label=f"ambiguous ({tot('ambiguous')})"),
        Line2D([], [], linestyle="none", marker="o", markersize=8, markerfacecolor="none",
               markeredgecolor=NOT_CORRECTED_COLOUR, label=f"measured, not corrected ({tot('not_corrected')})"),
        Line2D([], [], linestyle="none", marker="o", markersize=9, markerfacecolor="none",
               markeredgecolor=NOT_MOVED_COLOUR, label=f"not moved by the last correction ({tot('not_moved_before')})"),
        Line2D([], [], color=TRUE_COLOUR, linewidth=2, label="dark: true - expected"),
    ]
    fig.legend(handles=handles, fontsize=8, frameon=False, loc="outside lower center", ncol=4)
