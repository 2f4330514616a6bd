"""The wok to scale (matplotlib, Agg): patrol annuli, arms, fibres, targets, GFAs, fiducials.

Every artist carries a ``gid`` (and the legend entries a label) so tests and tools can find
what was drawn; collections list robots in the order of ``scene.robots.positioner_id``:

=====================  ==========================================================  ===========
gid                    what                                                         artist
=====================  ==========================================================  ===========
``patrol_annuli``      patrol annulus of each robot's fibre                         PatchCollection
``alpha_arms``         alpha axis -> beta axis, one segment per robot               LineCollection
``beta_arms``          beta axis -> fibre, one segment per robot                    LineCollection
``fibres``             fibre positions                                              PathCollection
``targets_boss``       reached BOSS targets                                         PathCollection
``targets_apogee``     reached APOGEE targets                                       PathCollection
``targets_unreachable``  targets no fibre can reach (x)                             PathCollection
``targets_out_of_field`` targets outside the field model / below the horizon (D)    PathCollection
``targets_collision``  targets lost to a collision (robot folded, triangle)          PathCollection
``targets_unassigned`` targets with no robot (.)                                    PathCollection
``robots_collision``   alpha axes of robots that lost their target to a collision   PathCollection
``gfa_<id>``           GFA chip outline                                             Line2D
``guide_expected``     expected guide-star positions (+)                            PathCollection
``guide_measured``     measured centroids (o)                                       PathCollection
``fiducials``          fiducials                                                    PathCollection
=====================  ==========================================================  ===========

Unassigned (parked) robots are drawn grey, unreachable ones orange, collision losers red.
"""

import numpy as np

from .scene import (ROBOT_COLLISION, ROBOT_OK, ROBOT_UNASSIGNED, ROBOT_UNREACHABLE, TARGET_COLLISION, TARGET_OK,
                    TARGET_OUT_OF_FIELD, TARGET_UNASSIGNED, TARGET_UNREACHABLE)

ROBOT_COLOURS = {ROBOT_OK: "#1f3b73", ROBOT_UNASSIGNED: "#b0b0b0", ROBOT_UNREACHABLE: "#e08a00",
                 ROBOT_COLLISION: "#d62728"}
FIBER_COLOURS = {"boss": "#1f77b4", "apogee": "#c2185b", "metrology": "#2ca02c"}
#: (gid, state, marker, colour, label) of the non-ok target classes.
TARGET_MARKS = (
    ("targets_unreachable", TARGET_UNREACHABLE, "x", "#e08a00", "unreachable target"),
    ("targets_out_of_field", TARGET_OUT_OF_FIELD, "D", "#8c564b", "out of field / below horizon"),
    ("targets_collision", TARGET_COLLISION, "^", "#d62728", "target lost to collision"),
    ("targets_unassigned", TARGET_UNASSIGNED, ".", "#7f7f7f", "target without robot"),
)


def pyplot():
    """matplotlib.pyplot with the Agg backend (imported here, on first use, never at import)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def frame_wok(ax, points, *, margin=25.0, default=350.0):
    """Square, equal-aspect wok limits around ``points`` ((N, 2) mm, NaN ignored): +-(largest |coordinate|
    + ``margin``) mm, +-``default`` mm without points. Returns the half width (mm)."""
    lim = float(np.nanmax(np.abs(points))) + margin if len(points) else default
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    return lim


def _title(scene):
    from ..times import jd_to_iso, unix_ns_to_jd

    when = jd_to_iso(*unix_ns_to_jd(scene.time_ns), ndp=0) if scene.time_ns is not None else "time unknown"
    c = scene.counts()
    pa = f"PA {scene.position_angle:.3f} deg" if np.isfinite(scene.position_angle) else "PA unknown"
    return (f"{scene.site} field {scene.field_id} design {scene.design_id}   {when} UTC   {pa}\n"
            f"{c['robots_ok']} on target, {c['robots_unassigned']} unassigned, {c['robots_unreachable']} "
            f"unreachable, {c['robots_collision']} lost to collisions")


def draw_wok(scene, ax=None, *, figsize=(13.5, 10.5), dpi=100, legend=True):
    """Draw ``scene`` (a :class:`~fps_coords.plot.scene.WokScene`) into ``ax`` (or a new figure).

    Returns the Figure. Lengths are wok mm with equal aspect, so the picture is to scale.
    """
    plt = pyplot()
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Annulus

    if ax is None:
        fig, ax = plt.subplots(figsize=figsize, dpi=dpi)
    else:
        fig = ax.figure
    g = scene.robots
    colours = [ROBOT_COLOURS[s] for s in scene.robot_state]
    width = np.maximum(g.r_outer - g.r_inner, 1e-6)
    ann = PatchCollection([Annulus(tuple(c), float(ro), float(w)) for c, ro, w in zip(g.alpha_axis, g.r_outer, width)],
                          facecolors=[(0.85, 0.85, 0.85, 0.35) if s == ROBOT_UNASSIGNED else (0.55, 0.7, 0.9, 0.25)
                                      for s in scene.robot_state],
                          edgecolors="none", gid="patrol_annuli", zorder=1)
    ax.add_collection(ann)
    ax.add_collection(LineCollection(np.stack([g.alpha_axis, g.beta_axis], 1), colors=colours, linewidths=1.2,
                                     gid="alpha_arms", zorder=3))
    ax.add_collection(LineCollection(np.stack([g.beta_axis, g.fibre], 1), colors=colours, linewidths=0.8,
                                     gid="beta_arms", zorder=3))
    ax.scatter(g.fibre[:, 0], g.fibre[:, 1], s=3, c=colours, marker="o", gid="fibres", zorder=4, linewidths=0)
    lost = scene.robot_state == ROBOT_COLLISION
    ax.scatter(g.alpha_axis[lost, 0], g.alpha_axis[lost, 1], s=60, facecolors="none", edgecolors="#d62728",
               marker="o", linewidths=1.2, gid="robots_collision", label="robot lost target to collision", zorder=5)
    ok = scene.target_state == TARGET_OK
    for fib, label in (("boss", "BOSS target"), ("apogee", "APOGEE target")):
        m = ok & (scene.target_fiber == fib)
        ax.scatter(scene.target_xy[m, 0], scene.target_xy[m, 1], s=10, c=FIBER_COLOURS[fib], marker="o",
                   gid=f"targets_{fib}", label=f"{label} ({int(m.sum())})", zorder=6, linewidths=0)
    for gid, state, marker, colour, label in TARGET_MARKS:
        m = scene.target_state == state
        ax.scatter(scene.target_xy[m, 0], scene.target_xy[m, 1], s=40, c=colour, marker=marker, gid=gid,
                   label=f"{label} ({int(m.sum())})", zorder=7, linewidths=1.5)
    for gid_, outline in zip(scene.gfa_id, scene.gfa_outline):
        ax.add_line(Line2D(outline[:, 0], outline[:, 1], color="#444444", linewidth=1.2, gid=f"gfa_{int(gid_)}",
                           label="GFA chip" if gid_ == scene.gfa_id[0] else None, zorder=2))
        c = outline[:4].mean(0)
        ax.annotate(f"GFA {int(gid_)}", c, ha="center", va="center", fontsize=7, color="#444444")
    if scene.guide_expected is not None:
        e = scene.guide_expected
        ax.scatter(e[:, 0], e[:, 1], s=25, c="#9467bd", marker="+", gid="guide_expected",
                   label=f"guide star, expected ({len(e)})", zorder=8, linewidths=1)
    if scene.guide_measured is not None:
        m = scene.guide_measured
        ax.scatter(m[:, 0], m[:, 1], s=25, facecolors="none", edgecolors="#17becf", marker="o",
                   gid="guide_measured", label=f"guide star, measured ({len(m)})", zorder=8, linewidths=1)
    ax.scatter(scene.fiducials[:, 0], scene.fiducials[:, 1], s=12, c="k", marker="s", gid="fiducials",
               label=f"fiducial ({len(scene.fiducials)})", zorder=4, linewidths=0)
    # Robots greyed / coloured by state in the legend (proxy artists, not data).
    for s, name in ((ROBOT_OK, "robot on target"), (ROBOT_UNASSIGNED, "robot unassigned (parked)"),
                    (ROBOT_UNREACHABLE, "robot with unreachable target"), (ROBOT_COLLISION, "robot folded (collision)")):
        ax.plot([], [], color=ROBOT_COLOURS[s], linewidth=1.5, label=f"{name} ({int((scene.robot_state == s).sum())})")
    pts = [scene.gfa_outline.reshape(-1, 2), g.alpha_axis, scene.fiducials]
    lim = frame_wok(ax, np.concatenate([p for p in pts if len(p)]))
    ax.set_xlabel("wok x (mm)  +x \u2192")
    ax.set_ylabel("wok y (mm)  +y \u2192")
    ax.annotate("", xy=(-lim + 45, -lim + 10), xytext=(-lim + 10, -lim + 10),
                arrowprops=dict(arrowstyle="->", color="k"))
    ax.annotate("", xy=(-lim + 10, -lim + 45), xytext=(-lim + 10, -lim + 10),
                arrowprops=dict(arrowstyle="->", color="k"))
    ax.text(-lim + 48, -lim + 10, "+x", va="center", fontsize=8)
    ax.text(-lim + 10, -lim + 48, "+y", ha="center", fontsize=8)
    ax.set_title(_title(scene), fontsize=10)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    if legend:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, framealpha=0.85, borderaxespad=0)
    if scene.notes:
        ax.text(0.01, 0.005, "; ".join(scene.notes), transform=ax.transAxes, fontsize=6, color="#555555",
                va="bottom")
    return fig


def find_artist(fig_or_ax, gid):
    """The first artist with ``gid`` in a figure or axes (None if none): for tests and tools."""
    ax = fig_or_ax.axes[0] if hasattr(fig_or_ax, "axes") and not hasattr(fig_or_ax, "collections") else fig_or_ax
    for a in list(ax.collections) + list(ax.lines) + list(ax.patches):
        if a.get_gid() == gid:
            return a
    return None


def save(fig, path, dpi=None):
    """Save ``fig`` as PNG or SVG (by the extension of ``path``) and close it."""
    import os

    ext = os.path.splitext(str(path))[1].lower()
    if ext not in (".png", ".svg"):
        from ..errors import ConfigurationError

        raise ConfigurationError(f"output {path!r}: use a .png or .svg file name")
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    pyplot().close(fig)
