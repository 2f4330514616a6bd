"""A robot move of a log, drawn: a strip of wok panels over the move (PNG / SVG) and an animation (GIF).

Reading (:func:`read_moves`, no matplotlib): every ``/fps/robot/trajectory`` of a log (the planned
move of every robot, ``fps_msgs_py.joints.joint_trajectory_to_path``; header stamp = start of the
move) is paired with the ``/fps/robot/moves`` record of the same stamp (field, design, unfold /
fold, per-robot :class:`fps_coords.paths.PathStatus`, duration, min clearance) and with the
``/fps/robot/joint_states`` (the actual angles, ~10 Hz during a move) stamped in its span
``[start, start + duration]``. A trajectory without a record is kept with field / design -1,
status -1 (unknown) and its direction guessed (a fold ends with every robot at 10 / 170 deg); a
record without its trajectory is dropped (nothing to draw).

Angles drawn at time ``t`` from the start of a move (:meth:`Move.angles_at`): the **actual** ones of
the last joint state stamped at or before ``t`` in the move's span and at most ``max_age_s``
(1 s) older than ``t``; a robot absent from that state (or NaN in it), or every robot when there is
no such state (no joint states in the log, ``t`` before the first one of the span, a gap), is drawn
at the **planned** trajectory's angles at ``t`` (linear between its points). Each panel says which.

Drawing (matplotlib, Agg): :func:`draw_move` -> a Figure whose axes are exactly the panels (whole
wok, to scale, wok mm), at ``frames`` evenly spaced times from 0 to the duration; :func:`write_gif`
-> an animated GIF (matplotlib.animation, Pillow writer) of the wok over the move at
:func:`gif_times` (4 frames per second of move, at most 60 frames; played at 10 frames per wall
second); an ``.mp4`` needs ffmpeg (refused with a message when matplotlib finds none). The arm
geometry is :func:`fps_coords.plot.scene.robot_geometry`'s (the wok picture's), drawn for the BOSS
fibre (a trajectory does not say which fibre a robot serves). Artists carry gids like the wok
picture's: ``alpha_arms`` / ``beta_arms`` (LineCollection, one segment per robot, robots in the
order of ``Move.positioner_id`` known to the metrology), ``fibres``, ``ends`` (planned end fibre
positions of the robots that move), ``robots_not_reached`` (rings at the alpha axes of the deadlocked,
left-folded and stuck robots), ``gfa_<id>``, ``fiducials``. Robots are coloured by their
PathStatus: reached blue, folded (unassigned) grey, deadlocked red, left folded orange, stuck purple.
"""

import os
from dataclasses import dataclass

import numpy as np

from fps_msgs_py.joints import JointStateDecoder

from ..errors import ConfigurationError

ROBOT_TRAJECTORY = "/fps/robot/trajectory"
ROBOT_MOVES = "/fps/robot/moves"
JOINT_STATES = "/fps/robot/joint_states"

#: PathStatus code -> (name, colour); -1: no /fps/robot/moves record for the move.
STATUS_STYLE = {0: ("reached", "#1f3b73"), 1: ("folded", "#b0b0b0"), 2: ("deadlocked", "#d62728"),
                3: ("left folded", "#e08a00"), 4: ("stuck", "#6a3d9a"), -1: ("status unknown", "#7f7f7f")}
MAX_AGE_S = 1.0  #: oldest joint state (s before a frame's time) still drawn as the actual angles
GIF_RATE = 4.0  #: GIF frames per second of move
GIF_MAX_FRAMES = 60
GIF_FPS = 10  #: GIF playback, frames per wall second


# --------------------------------------------------------------------------- reading
@dataclass(eq=False)
class Move:
    """One move of a log (see the module docstring).

    ``stamp_ns`` start (header stamp, ns); ``field_id``, ``design_id`` (-1 without a record);
    ``unfold`` (True: the move to the configuration, False: the fold); ``duration`` s;
    ``min_clearance`` mm (NaN without a record); ``positioner_id`` (N,); ``status`` (N,) PathStatus
    code (-1 unknown); ``target_alpha``, ``target_beta`` (N,) deg (the trajectory's end without a
    record); ``time_s`` (T,), ``alpha``, ``beta`` (T, N) deg: the planned trajectory;
    ``joint_states``: ``(t_ns (K,), alpha (K, N), beta (K, N))`` the actual angles stamped in the
    span, sorted (NaN for a robot a state lacks); ``site``; ``plan_time`` s; ``config_stamp_ns``;
    ``has_record``."""

    stamp_ns: int
    field_id: int
    design_id: int
    unfold: bool
    duration: float
    min_clearance: float
    positioner_id: np.ndarray
    status: np.ndarray
    target_alpha: np.ndarray
    target_beta: np.ndarray
    time_s: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    joint_states: tuple
    site: str = "APO"
    plan_time: float = float("nan")
    config_stamp_ns: int = 0
    has_record: bool = True
    correction: bool = False  #: an FVC correction move (ROBOT_MOVES kind 2): neither unfold nor fold

    @property
    def end_ns(self):
        return int(self.stamp_ns) + int(round(self.duration * 1e9))

    @property
    def kind(self):
        return "correction" if self.correction else "unfold" if self.unfold else "fold"

    def counts(self):
        """{status name: robots} for every PathStatus (and 'status unknown' when the record is missing)."""
        return {name: int((self.status == code).sum()) for code, (name, _) in STATUS_STYLE.items()
                if code >= 0 or (self.status == code).any()}

    def planned(self, t):
        """(alpha, beta) (N,) deg of the planned trajectory at ``t`` s (clipped to the move)."""
        ts = self.time_s
        t = float(np.clip(t, ts[0], ts[-1]))
        if len(ts) == 1:
            return self.alpha[0].copy(), self.beta[0].copy()
        k = int(np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2))
        f = (t - ts[k]) / (ts[k + 1] - ts[k])
        return (self.alpha[k] + f * (self.alpha[k + 1] - self.alpha[k]),
                self.beta[k] + f * (self.beta[k + 1] - self.beta[k]))

    def actual_index(self, t, max_age_s=MAX_AGE_S):
        """Index of the joint state drawn at ``t`` s (the last at or before it, not older than
        ``max_age_s``), or None."""
        ts = self.joint_states[0]
        if not len(ts):
            return None
        at = int(self.stamp_ns) + int(round(float(t) * 1e9))
        k = int(np.searchsorted(ts, at, side="right")) - 1
        if k < 0 or at - int(ts[k]) > max_age_s * 1e9:
            return None
        return k

    def angles_at(self, t, max_age_s=MAX_AGE_S):
        """(alpha, beta, source) at ``t`` s from the start: the actual angles (``source`` 'actual',
        'actual + planned' when some robots are missing from the state) or the planned ones
        ('planned'); see the module docstring."""
        pa, pb = self.planned(t)
        k = self.actual_index(t, max_age_s)
        if k is None:
            return pa, pb, "planned"
        a, b = self.joint_states[1][k], self.joint_states[2][k]
        ok = np.isfinite(a) & np.isfinite(b)
        if ok.all():
            return a.copy(), b.copy(), "actual"
        if not ok.any():
            return pa, pb, "planned"
        return np.where(ok, a, pa), np.where(ok, b, pb), "actual + planned"


def read_moves(path, *, field_id=None, unfold=None, joint_states=True):
    """The moves of the log at ``path`` (a list of :class:`Move`, by start stamp).

    ``field_id`` / ``unfold`` (True / False): only those moves (their joint states are the only
    ones decoded); ``joint_states=False``: none decoded (a quick listing). Raises
    :class:`fps_coords.plot.logdata.MissingTopics` (exit 2 in the CLI) for a log without
    ``/fps/robot/trajectory`` messages."""
    from fps_msgs_py.joints import joint_trajectory_to_path
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    from .logdata import _decode, _require, _stamp, open_log, raw_messages, site_of

    with open_log(path) as reader:
        counts = _require(reader, [ROBOT_TRAJECTORY], "a move picture")
        site = site_of(reader)
        trajectories, records = {}, {}
        for topic, log_t, _, data in raw_messages(reader, [ROBOT_TRAJECTORY, ROBOT_MOVES]):
            s = _stamp(data, log_t)
            if topic == ROBOT_MOVES:
                rows = _decode(reader, ROBOT_MOVES, data)
                if len(rows):
                    records.setdefault(s, rows)
            elif s not in trajectories:
                trajectories[s] = data  # decoded below, only those selected
        moves = []
        for s in sorted(trajectories):
            rec = records.get(s)
            if rec is not None:
                fid, did = int(rec["field_id"][0]), int(rec["design_id"][0])
                kind = int(rec["unfold"][0])
                unf = kind == 1
            else:
                fid = did = -1
                unf = kind = None
            if field_id is not None and fid != int(field_id):
                continue
            if unfold is not None and (kind == 2 or (unf is not None and unf != bool(unfold))):
                continue  # a correction is neither the unfold nor the fold
            ids, t, a, b = joint_trajectory_to_path(deserialize_message(trajectories[s], JointTrajectory))
            ids = ids.astype(np.int64)
            n = len(ids)
            status = np.full(n, -1, np.int16)
            ta, tb = a[-1].copy(), b[-1].copy()
            extra = dict(plan_time=float("nan"), config_stamp_ns=0, has_record=rec is not None)
            duration, clearance = float(t[-1]), float("nan")
            if rec is not None:
                rid = np.asarray(rec["positioner_id"], np.int64)
                order = np.argsort(rid)
                k = np.clip(np.searchsorted(rid[order], ids), 0, max(len(rid) - 1, 0))
                hit = rid[order][k] == ids
                rows = order[k]
                status[hit] = np.asarray(rec["status"], np.int16)[rows[hit]]
                ta[hit] = np.asarray(rec["target_alpha"], float)[rows[hit]]
                tb[hit] = np.asarray(rec["target_beta"], float)[rows[hit]]
                duration = float(rec["duration"][0])
                clearance = float(rec["min_clearance"][0])
                extra.update(plan_time=float(rec["plan_time"][0]), config_stamp_ns=int(rec["config_stamp_ns"][0]))
            if unf is None:
                # no record: guessed, a fold ends with every robot at the default fold (10, 170)
                unf = not (np.allclose(a[-1], 10.0) and np.allclose(b[-1], 170.0))
                if unfold is not None and unf != bool(unfold):
                    continue
            empty = (np.zeros(0, np.int64), np.zeros((0, n)), np.zeros((0, n)))
            moves.append(Move(int(s), fid, did, unf, duration, clearance, ids, status, ta, tb, t, a, b, empty,
                              site=site, correction=kind == 2, **extra))
        if joint_states and moves and counts.get(JOINT_STATES):
            _attach_joint_states(reader, moves)
    return moves


def _attach_joint_states(reader, moves):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from .logdata import _stamp, raw_messages

    starts = np.array([m.stamp_ns for m in moves], np.int64)
    ends = np.array([m.end_ns for m in moves], np.int64)
    got = {i: [] for i in range(len(moves))}
    decode = JointStateDecoder()
    index = [{int(p): j for j, p in enumerate(m.positioner_id)} for m in moves]
    for _, log_t, _, data in raw_messages(reader, [JOINT_STATES]):
        s = _stamp(data, log_t)
        hits = np.nonzero((starts <= s) & (s <= ends))[0]  # spans may touch: a state can be in two
        if not len(hits):
            continue
        ids, a, b = decode(deserialize_message(data, JointState))
        for i in hits:
            n = len(moves[i].positioner_id)
            row_a, row_b = np.full(n, np.nan), np.full(n, np.nan)
            cols = np.array([index[i].get(int(p), -1) for p in ids], np.int64)
            ok = cols >= 0
            row_a[cols[ok]], row_b[cols[ok]] = a[ok], b[ok]
            got[int(i)].append((s, row_a, row_b))
    for i, rows in got.items():
        if not rows:
            continue
        rows.sort(key=lambda r: r[0])
        dedup = {}
        for r in rows:
            dedup[r[0]] = r  # the last state of a stamp wins
        rows = [dedup[k] for k in sorted(dedup)]
        moves[i].joint_states = (np.array([r[0] for r in rows], np.int64), np.stack([r[1] for r in rows]),
                                 np.stack([r[2] for r in rows]))


def describe_moves(moves):
    """'field 9001 unfold, fold; field 9002 unfold' (for messages)."""
    if not moves:
        return "no moves"
    per = {}
    for m in moves:
        per.setdefault(m.field_id, []).append(m.kind)
    return "; ".join(f"field {f} {', '.join(k)}" for f, k in per.items())


# --------------------------------------------------------------------------- drawing
class _Panel:
    """One wok panel of a move: static GFAs / fiducials / end positions, arms updated per time."""

    def __init__(self, ax, inst, move):
        from matplotlib.collections import LineCollection
        from matplotlib.lines import Line2D

        from .scene import gfa_outlines, robot_geometry
        from .wok import frame_wok

        self.ax, self.inst, self.move = ax, inst, move
        known = np.isin(move.positioner_id, inst.robots.positioner_id)
        self.known = known
        self.ids = move.positioner_id[known]
        status = np.asarray(move.status)[known]
        self.colours = [STATUS_STYLE.get(int(s), STATUS_STYLE[-1])[1] for s in status]
        g = robot_geometry(inst, move.alpha[0][known], move.beta[0][known], "boss", robots=self.ids)
        self.alpha_axis = g.alpha_axis
        self.alpha_arms = LineCollection(np.stack([g.alpha_axis, g.beta_axis], 1), colors=self.colours,
                                         linewidths=1.0, gid="alpha_arms", zorder=3)
        self.beta_arms = LineCollection(np.stack([g.beta_axis, g.fibre], 1), colors=self.colours, linewidths=0.7,
                                        gid="beta_arms", zorder=3)
        ax.add_collection(self.alpha_arms)
        ax.add_collection(self.beta_arms)
        self.fibres = ax.scatter(g.fibre[:, 0], g.fibre[:, 1], s=2, c=self.colours, gid="fibres", zorder=4,
                                 linewidths=0)
        bad = np.isin(status, (2, 3, 4))  # deadlocked, left folded, stuck: ringed
        ax.scatter(g.alpha_axis[bad, 0], g.alpha_axis[bad, 1], s=40, facecolors="none",
                   edgecolors=[c for c, b in zip(self.colours, bad) if b], linewidths=0.9, gid="robots_not_reached",
                   zorder=5)
        a0, b0 = move.alpha[:, known], move.beta[:, known]
        moving = (np.ptp(a0, axis=0) > 1e-9) | (np.ptp(b0, axis=0) > 1e-9) if len(a0) else np.zeros(0, bool)
        end = robot_geometry(inst, move.alpha[-1][known], move.beta[-1][known], "boss", robots=self.ids).fibre
        ax.scatter(end[moving, 0], end[moving, 1], s=9, facecolors="none", edgecolors="#2ca02c", linewidths=0.5,
                   gid="ends", zorder=2)
        gid, outline = gfa_outlines(inst)
        for g_, o in zip(gid, outline):
            ax.add_line(Line2D(o[:, 0], o[:, 1], color="#444444", linewidth=0.8, gid=f"gfa_{int(g_)}", zorder=2))
        fid = np.asarray(inst.fiducials.xy, float)
        ax.scatter(fid[:, 0], fid[:, 1], s=2, c="k", marker="s", gid="fiducials", zorder=2, linewidths=0)
        pts = [outline.reshape(-1, 2), g.alpha_axis, fid]
        frame_wok(ax, np.concatenate([p for p in pts if len(p)]))
        ax.set_xticks([])
        ax.set_yticks([])
        self.source = None

    def show(self, t, max_age_s=MAX_AGE_S):
        """Arms at ``t`` s from the start; returns the angle source ('actual', 'planned', ...)."""
        from .scene import robot_geometry

        a, b, source = self.move.angles_at(t, max_age_s)
        g = robot_geometry(self.inst, a[self.known], b[self.known], "boss", robots=self.ids)
        self.alpha_arms.set_segments(np.stack([g.alpha_axis, g.beta_axis], 1))
        self.beta_arms.set_segments(np.stack([g.beta_axis, g.fibre], 1))
        self.fibres.set_offsets(g.fibre)
        self.ax.set_title(f"t = {t:.2f} s ({source})", fontsize=9)
        self.source = source
        return source


def _title(move, n_moves=1, index=0):
    from ..times import jd_to_iso, unix_ns_to_jd

    when = jd_to_iso(*unix_ns_to_jd(int(move.stamp_ns)), ndp=0)
    c = move.counts()
    which = f" ({index + 1} of {n_moves} {move.kind}s of the field)" if n_moves > 1 else ""
    head = (f"{move.site} field {move.field_id} design {move.design_id}: {move.kind}{which} from {when} UTC, "
            f"{move.duration:.2f} s")
    if move.has_record:
        body = (f"{c['reached']} reached, {c['deadlocked']} deadlocked, {c['left folded']} left folded, "
                f"{c['stuck']} stuck, {c['folded']} folded (unassigned); min clearance {move.min_clearance:.3f} mm")
    else:
        body = f"no {ROBOT_MOVES} record for this move: robot statuses unknown"
    k = len(move.joint_states[0])
    src = (f"arms at the actual angles ({k} joint states in the move)" if k
           else "arms at the planned trajectory (no joint states in the log for this move)")
    return f"{head}\n{body}\n{src}"


def _legend(fig, move, **kw):
    from matplotlib.lines import Line2D

    c = move.counts()
    handles = [Line2D([], [], color=STATUS_STYLE[code][1], linewidth=2, label=f"{name} ({c[name]})")
               for code, (name, _) in STATUS_STYLE.items() if name in c]
    handles.append(Line2D([], [], linestyle="none", marker="o", markerfacecolor="none", markeredgecolor="#2ca02c",
                          label="planned end of a moving fibre"))
    handles.append(Line2D([], [], linestyle="none", marker="o", markersize=8, markerfacecolor="none",
                          markeredgecolor="#555555", label="robot not reaching its target (ringed)"))
    fig.legend(handles=handles, fontsize=8, frameon=False, **kw)


def frame_times(duration, frames):
    """``frames`` evenly spaced times (s) from 0 to ``duration`` (one frame: the end)."""
    if frames < 1:
        raise ConfigurationError(f"frames must be >= 1, got {frames}")
    return np.array([float(duration)]) if frames == 1 else np.linspace(0.0, float(duration), int(frames))


def draw_move(move, instrument=None, *, frames=8, ncols=None, panel_size=3.6, dpi=100, n_moves=1, index=0,
              max_age_s=MAX_AGE_S):
    """The frame strip of ``move`` (a :class:`Move`): ``frames`` panels of the whole wok at
    :func:`frame_times`, in rows of ``ncols`` (default: at most 4, rows filled evenly). Returns
    the Figure; ``fig.axes`` are the panels, in time order."""
    from ..instrument import Instrument
    from .wok import pyplot

    plt = pyplot()
    inst = instrument if instrument is not None else Instrument(move.site)
    times = frame_times(move.duration, frames)
    if ncols is None:
        ncols = int(np.ceil(len(times) / np.ceil(len(times) / 4)))
    ncols = max(1, min(int(ncols), len(times)))
    nrows = int(np.ceil(len(times) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(panel_size * ncols, panel_size * nrows + 1.2), dpi=dpi,
                             squeeze=False, layout="constrained")
    flat = list(axes.ravel())
    for ax in flat[len(times):]:
        fig.delaxes(ax)
    for ax, t in zip(flat, times):
        _Panel(ax, inst, move).show(t, max_age_s)
    fig.suptitle(_title(move, n_moves, index), fontsize=10)
    _legend(fig, move, loc="outside lower center", ncol=7)
    return fig


def gif_times(duration, rate=GIF_RATE, max_frames=GIF_MAX_FRAMES):
    """Times (s) of the animation's frames: ``rate`` per second of move, 2 to ``max_frames``, 0 .. duration."""
    n = int(np.clip(int(np.ceil(float(duration) * rate)) + 1, 2, max_frames))
    return np.linspace(0.0, float(duration), n)


def check_animation_path(path):
    """``path`` if it is a .gif (or an .mp4 with ffmpeg available), else ConfigurationError."""
    ext = os.path.splitext(str(path))[1].lower()
    if ext == ".gif":
        return path
    if ext == ".mp4":
        from matplotlib import animation

        if not animation.writers.is_available("ffmpeg"):
            raise ConfigurationError(f"animation {path!r}: an .mp4 needs ffmpeg, which matplotlib does not find "
                                     "(install ffmpeg or write a .gif)")
        return path
    raise ConfigurationError(f"animation {path!r}: use a .gif (or .mp4 with ffmpeg) file name")


def _blit_writer_class():
    from matplotlib import animation

    class BlitPillowWriter(animation.PillowWriter):
        """PillowWriter taking each frame from the canvas as drawn (no savefig redraw), all frames
        mapped to one palette (of the first and last frames: every colour of the picture is in
        its legend) instead of a median cut per frame: ~25x faster, and a smaller file."""

        def grab_canvas(self):
            from PIL import Image

            rgba = np.asarray(self.fig.canvas.buffer_rgba())
            self._frames.append(Image.fromarray(rgba[..., :3].copy(), "RGB"))

        def finish(self):
            from PIL import Image

            first, last = self._frames[0], self._frames[-1]
            both = Image.new("RGB", (first.width, first.height + last.height), "white")
            both.paste(first, (0, 0))
            both.paste(last, (0, first.height))
            palette = both.quantize(colors=128, method=Image.Quantize.FASTOCTREE)
            self._frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in self._frames]
            super().finish()

    return BlitPillowWriter


def _BlitPillowWriter(**kw):  # noqa: N802  (a class made on first use: matplotlib is imported lazily)
    return _blit_writer_class()(**kw)


def write_gif(move, path, instrument=None, *, times=None, fps=GIF_FPS, dpi=80, size=6.5, max_age_s=MAX_AGE_S,
              n_moves=1, index=0):
    """Animate ``move`` over ``times`` (default :func:`gif_times`) into ``path`` (.gif with Pillow;
    .mp4 with ffmpeg). Returns the number of frames written."""
    from matplotlib import animation

    from ..instrument import Instrument
    from .wok import pyplot

    check_animation_path(path)
    plt = pyplot()
    inst = instrument if instrument is not None else Instrument(move.site)
    times = gif_times(move.duration) if times is None else np.asarray(times, float)
    fig, ax = plt.subplots(figsize=(size, size + 1.1), dpi=dpi)
    panel = _Panel(ax, inst, move)
    fig.suptitle(_title(move, n_moves, index), fontsize=8)
    _legend(fig, move, loc="lower center", ncol=3)
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.1, top=0.84)

    if str(path).lower().endswith(".mp4"):
        writer = animation.FFMpegWriter(fps=fps)
        try:
            with writer.saving(fig, str(path), dpi):
                for t in times:
                    panel.show(float(t), max_age_s)
                    writer.grab_frame()
        finally:
            plt.close(fig)
        return len(times)
    # GIF: the Pillow writer, fed by blitting: the static wok (GFAs, fiducials, ends, titles,
    # legend) is rendered once, each frame redraws only the arms, fibres and the panel title
    # (a full redraw per frame is ~5x slower, mostly text rendering).
    writer = _BlitPillowWriter(fps=fps)
    moving = (panel.alpha_arms, panel.beta_arms, panel.fibres, ax.title)
    try:
        with writer.saving(fig, str(path), dpi):
            panel.show(float(times[0]), max_age_s)
            for a in moving:
                a.set_animated(True)
            fig.canvas.draw()
            background = fig.canvas.copy_from_bbox(fig.bbox)
            for t in times:
                panel.show(float(t), max_age_s)
                fig.canvas.restore_region(background)
                for a in moving:
                    ax.draw_artist(a)
                writer.grab_canvas()
    finally:
        plt.close(fig)
    return len(times)


def select_move(moves, field_id, unfold=True):
    """(move, n, index) of the first move of ``field_id`` in that direction, or None."""
    chosen = [m for m in moves if m.field_id == int(field_id) and m.unfold == bool(unfold) and not m.correction]
    return (chosen[0], len(chosen), 0) if chosen else None
