"""Night summary from the suite's messages: per field targets placed, unreachable, outside the
field model, lost to collisions; guider scale error against the truth over time; fibre placement
error caused by the scale error; the robot moves; the FVC loop of each field's configuration
(images, blind and final RMS / p90 measured and true, dark fibres, fiducial fit, the loop's last
action: :func:`fvc_figures`; read from the FVC topics, :func:`fvc_topics`, when fed them); the
night's timeline (per field: slew, reconfiguration, FVC, acquisition, exposures, fold:
:func:`field_timeline`).
Streaming: feed it ``(topic, log_time_ns, publish_time_ns, msg)`` tuples -- exactly what
:meth:`fps_coords.log.reader.LogReader.messages` yields, or what the night driver receives on
the topics -- then call :meth:`NightSummary.finish`.

Only small per-update values are kept (no message is stored), except the commanded angles when
``keep_commands`` is set (short nights, for the reproducibility test); an FVC image's assigned
robots' expected positions and its truth are kept until both are in, then reduced to figures.
"""

import numpy as np

from fps_msgs_py.flags import FVCAction, MoveKind, RobotFlags, WokTargetFlags

CONVERGED_PPM = 5.0


def _topics():
    """fps_msgs_py.topics, imported on first use: it pulls rclpy and the ROS message packages in,
    which plan loading (fps_coords.sim.plan, through fps_coords.sim) must not need."""
    from fps_msgs_py import topics

    return topics


def summary_topics():
    """The topics a NightSummary reads (boresight, wok targets, robot status and commands, guider
    scale, robot moves)."""
    T = _topics()
    return (T.BORESIGHT.name, T.WOK_TARGETS.name, T.ROBOT_STATUS.name, T.ROBOT_COMMANDS.name, T.GUIDER_SCALE.name,
            T.ROBOT_MOVES.name)


def fvc_topics():
    """The FVC topics a NightSummary also reads when it is fed them (the fit of each image, the
    per-robot measurements, the simulator's truth of each image). Not in :func:`summary_topics`:
    a night without the FVC has nobody publishing them, and the recorder's readiness wait and the
    fault tests go over the summary topics."""
    T = _topics()
    return (T.FVC_FIT.name, T.FVC_MEASURED.name, T.SIM_FVC.name)


def log_topics():
    """Every topic :func:`log_figures` feeds its NightSummary from a log: the summary's and the FVC's."""
    return summary_topics() + fvc_topics()


def __getattr__(name):
    # ``TOPICS`` (summary_topics()) is computed on first access: importing this module stays ROS-free.
    if name == "TOPICS":
        return summary_topics()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class NightSummary:
    def __init__(self, keep_commands=False):
        self.keep_commands = keep_commands
        self.wok = {}  # stamp -> (field_id, n_targets, n_outside, max radius of good targets, mm)
        self.status = {}  # stamp -> (field_id, placed, unreachable, lost)
        self.scale = {}  # stamp -> (field_id, applied_scale, accepted, fitted scale)
        self.commands = {}  # stamp -> (ids, alpha deg, beta deg)
        self.n_commands = 0
        self.command_stamps = set()  # stamps of every robot command (gaps: updates without one)
        self.moves = {}  # trajectory stamp -> dict of one robot move (see _move_row)
        self.fvc = {}  # FVC image stamp -> dict of its fit (see _fvc_fit_row), true_* figures added when paired
        self._fvc_expected = {}  # image stamp -> assigned robots' (ids, expected x, y) until its truth comes
        self._fvc_truth = {}  # image stamp -> kind-1 (ids, true x, y) until its measurement comes

    def add(self, topic, log_time_ns, publish_time_ns, msg):
        from fps_msgs_py.stamps import stamp_to_ns

        T = _topics()
        BORESIGHT, WOK_TARGETS, ROBOT_STATUS, ROBOT_COMMANDS, GUIDER_SCALE = (  # noqa: N806
            T.BORESIGHT, T.WOK_TARGETS, T.ROBOT_STATUS, T.ROBOT_COMMANDS, T.GUIDER_SCALE)
        if topic == WOK_TARGETS.name:
            rows = WOK_TARGETS.from_msg(msg)
            good = (rows["flags"] == 0)
            r = np.hypot(rows["x_wok"][good], rows["y_wok"][good])
            # contract v2: one wok table per update (fps-log audit checks it)
            self.wok[stamp_to_ns(msg.header.stamp)] = (
                int(rows["field_id"][0]) if len(rows) else -1, len(rows),
                int(np.count_nonzero(rows["flags"] & int(WokTargetFlags.OUTSIDE_FIELD_MODEL))),
                float(r.max()) if len(r) else 0.0, float(np.sqrt(np.mean(r * r))) if len(r) else 0.0)
        elif topic == ROBOT_STATUS.name:
            rows = ROBOT_STATUS.from_msg(msg)
            f = rows["flags"]
            self.status[stamp_to_ns(msg.header.stamp)] = (
                int(rows["field_id"][0]) if len(rows) else -1,
                int(np.count_nonzero((f == 0) & (rows["catalog_id"] >= 0))),
                int(np.count_nonzero(f & int(RobotFlags.UNREACHABLE))),
                int(np.count_nonzero(f & int(RobotFlags.COLLISION_FALLBACK))),
                int(rows["design_id"][0]) if len(rows) else -1)
        elif topic == GUIDER_SCALE.name:
            row = GUIDER_SCALE.from_msg(msg)[0]
            self.scale[stamp_to_ns(msg.header.stamp)] = (int(row["field_id"]), float(row["applied_scale"]),
                                                         int(row["accepted"]), float(row["scale"]))
        elif topic == T.ROBOT_MOVES.name:
            self.moves[stamp_to_ns(msg.header.stamp)] = _move_row(T.ROBOT_MOVES.from_msg(msg))
        elif topic == T.FVC_FIT.name:
            rows = T.FVC_FIT.from_msg(msg)
            if len(rows):
                s = stamp_to_ns(msg.header.stamp)
                self.fvc[s] = dict(self.fvc.get(s, {}), **_fvc_fit_row(rows[0]))
        elif topic == T.FVC_MEASURED.name:
            rows = T.FVC_MEASURED.from_msg(msg)
            a = rows["assigned"] != 0
            self._fvc_expected[stamp_to_ns(msg.header.stamp)] = (
                rows["positioner_id"][a], rows["expected_x"][a], rows["expected_y"][a])
            self._fvc_pair(stamp_to_ns(msg.header.stamp))
        elif topic == T.SIM_FVC.name:
            rows = T.SIM_FVC.from_msg(msg)
            k = rows["kind"] == 1
            self._fvc_truth[stamp_to_ns(msg.header.stamp)] = (rows["source_id"][k], rows["x_wok"][k], rows["y_wok"][k])
            self._fvc_pair(stamp_to_ns(msg.header.stamp))
        elif topic == ROBOT_COMMANDS.name:
            self.n_commands += 1
            self.command_stamps.add(stamp_to_ns(msg.header.stamp))
            if self.keep_commands:
                from fps_msgs_py.joints import joint_state_to_angles

                ids, a, b = joint_state_to_angles(msg)
                self.commands.setdefault(stamp_to_ns(msg.header.stamp), (np.asarray(ids), np.asarray(a), np.asarray(b)))

    def _fvc_pair(self, stamp):
        """Once an image's measurement and truth are both in: its true figures, and the arrays dropped."""
        if stamp in self._fvc_expected and stamp in self._fvc_truth:
            ids, ex, ey = self._fvc_expected.pop(stamp)
            off = true_offsets_um(ids, ex, ey, *self._fvc_truth.pop(stamp))
            self.fvc.setdefault(stamp, {}).update({f"true_{k}": v for k, v in offset_figures(off).items()})

    def feed(self, messages):
        for m in messages:
            self.add(*m)
        return self

    def finish(self, slots, truth, period_ns=None):
        """Per-field and whole-night figures (a dict) for the observed ``slots`` and the ``truth``
        (a :class:`fps_coords.sim.truth.TruthModel`). ``no_command`` per field: the boresight ticks
        of the window (every ``period_ns``; without it, the updates with a robot status) that have no
        robot command -- the gaps a node outage leaves."""
        fields, err_t, err_ppm = [], [], []
        sc_t = np.array(sorted(self.scale), dtype=np.int64)
        sc_v = np.array([self.scale[t][1] for t in sc_t]) if len(sc_t) else np.zeros(0)
        prev_fold_end = None  # the end of the previous observed field's fold (None: no fold)
        for s in slots:
            if s.skipped:
                fields.append(dict(name=s.field.name, field_id=s.field.field_id, skipped=True, reason=s.reason))
                continue
            fid = s.field.field_id
            inwin = lambda d: sorted(t for t, v in d.items() if s.start_ns <= t <= s.end_ns and v[0] == fid)  # noqa
            st = inwin(self.status)
            wk = inwin(self.wok)
            sc = inwin(self.scale)
            placed = [self.status[t][1] for t in st]
            mv = field_moves(self.moves, fid, s.start_ns, s.end_ns)
            mf = move_figures(mv)
            fv = fvc_figures(field_images(self.fvc, fid, config_stamp_ns=mv["unfold"]["config_stamp_ns"]
                                          if mv["unfold"] else None, before_ns=s.end_ns), mv)
            # a window the moves (the unfold and its FVC corrections) overran starts later
            arrived = mf["arrived_ns"] if mv["unfold"] else s.start_ns
            # the timeline: the slew starts at the previous field's fold end, else (the night's first
            # field) at the field's first update (the driver's warm-up update)
            since = prev_fold_end
            if since is None and mv["unfold"]:
                since = min((t for t, v in self.status.items() if v[0] == fid and t <= mv["unfold"]["stamp_ns"]),
                            default=None)
            phases = field_timeline(mv, s.start_ns, s.end_ns, sc, since_ns=since, fvc_images=fv["images"])
            prev_fold_end = phases[-1][2] if phases[-1][0] == "fold" else None
            ticks = range(s.start_ns, s.end_ns, int(period_ns)) if period_ns else st
            gaps = [t for t in ticks if t not in self.command_stamps and t > arrived]
            # placement error: the scale used for the wok at t is the guider's last applied before t
            place_um, place_rms_um = [], []
            for t in wk:
                k = np.searchsorted(sc_t, t) - 1
                used = sc_v[k] if k >= 0 else truth.base
                frac = abs(used / float(truth.scale(t)) - 1.0)
                place_um.append(frac * self.wok[t][3] * 1e3)
                place_rms_um.append(frac * self.wok[t][4] * 1e3)
            worst = int(np.nanargmax(place_um)) if place_um and np.isfinite(place_um).any() else None
            e = [(self.scale[t][1] / float(truth.scale(t)) - 1.0) * 1e6 for t in sc]
            err_t += sc
            err_ppm += e
            fields.append(dict(
                name=s.field.name, field_id=fid, skipped=False, start_ns=s.start_ns, end_ns=s.end_ns,
                n_exposures=s.n_exposures, note=s.note, updates=len(st), no_command=len(gaps), no_command_ns=gaps,
                design_id=self.status[st[-1]][4] if st else -1, guider_iterations=len(sc),
                placement_t_ns=np.array(wk, np.int64), placement_max_um=np.array(place_um, float),
                placement_rms_um=np.array(place_rms_um, float),
                placement_um_max_ns=wk[worst] if worst is not None else None,
                targets=self.wok[wk[-1]][1] if wk else 0,
                placed_min=min(placed) if placed else 0, placed_last=placed[-1] if placed else 0,
                unreachable_max=max((self.status[t][2] for t in st), default=0),
                lost_max=max((self.status[t][3] for t in st), default=0),
                outside_max=max((self.wok[t][2] for t in wk), default=0),
                max_radius_mm=max((self.wok[t][3] for t in wk), default=0.0),
                scale_err_ppm_last=e[-1] if e else float("nan"),
                scale_err_ppm_max_after=float(np.max(np.abs(e[min(len(e), 10):]))) if len(e) > 10 else float("nan"),
                placement_um_max=max(place_um, default=float("nan")),
                placement_um_rms=float(np.sqrt(np.mean(np.square(place_um)))) if place_um else float("nan"),
                **{f"move_{k}": v for k, v in mf.items()},
                **{f"fvc_{k}": v for k, v in fv.items()},
                timeline=phases, **timeline_figures(phases)))
        err = np.array(err_ppm)
        conv = converged_after(err)
        return dict(fields=fields, observed=sum(not f["skipped"] for f in fields),
                    skipped=sum(f["skipped"] for f in fields), updates=len(self.status),
                    guider_iterations=len(err), scale_error_t_ns=np.array(err_t, np.int64), scale_error_ppm=err,
                    converged_after=conv, converged_at_ns=int(err_t[conv]) if conv is not None and err_t else None,
                    no_command=sum(len(f.get("no_command_ns", ())) for f in fields),
                    fvc_fields=sum(bool(f.get("fvc_images")) for f in fields),
                    max_error_after_convergence_ppm=float(np.max(np.abs(err[conv:]))) if conv is not None else float("nan"),
                    placement_um_max=max((f.get("placement_um_max", 0.0) for f in fields
                                          if not f["skipped"] and np.isfinite(f["placement_um_max"])), default=0.0))


def _move_row(rows):
    """One ROBOT_MOVES message as the summary keeps it: counts per PathStatus, not the robots.
    ``kind``: the ``unfold`` column (MOVE_FOLD 0, MOVE_UNFOLD 1, MOVE_CORRECTION 2); ``unfold``:
    the move to the configuration (kind 1 only: an FVC correction is not an unfold)."""
    st = rows["status"]
    first = lambda c, d: type(d)(rows[c][0]) if len(rows) else d  # noqa: E731
    kind = first("unfold", 0)
    return dict(field_id=first("field_id", -1), design_id=first("design_id", -1), unfold=kind == MoveKind.UNFOLD,
                kind=kind, duration=first("duration", 0.0), min_clearance=first("min_clearance", float("nan")),
                plan_time=first("plan_time", 0.0), n=len(rows), config_stamp_ns=first("config_stamp_ns", 0),
                reached=int(np.count_nonzero(st == 0)), folded=int(np.count_nonzero(st == 1)),
                deadlocked=int(np.count_nonzero(st == 2)), left_folded=int(np.count_nonzero(st == 3)),
                stuck=int(np.count_nonzero(st == 4)), held=int(np.count_nonzero(st == 5)))


def field_moves(moves, field_id, start_ns, end_ns):
    """The field's moves: ``unfold`` (the move to its configuration: the first one of the field
    stamped before the window's end) and ``fold`` (the first fold of the field after that), each
    a :func:`_move_row` dict with its ``stamp_ns`` and ``end_ns``, or None; ``corrections``: the
    FVC correction moves of the field between the two (a list of such dicts)."""
    out = dict(unfold=None, fold=None, corrections=[])
    for t in sorted(moves):
        m = moves[t]
        if m["field_id"] != field_id:
            continue
        row = dict(m, stamp_ns=t, end_ns=t + int(round(m["duration"] * 1e9)))
        kind = m.get("kind", int(m["unfold"]))
        if kind == MoveKind.UNFOLD and t < end_ns and out["unfold"] is None:
            out["unfold"] = row
        elif kind == MoveKind.CORRECTION and out["unfold"] is not None and out["fold"] is None:
            out["corrections"].append(row)
        elif kind == MoveKind.FOLD and out["unfold"] is not None and out["fold"] is None:
            out["fold"] = row
    return out


def move_figures(mv):
    """Per-field move figures (``move_`` keys of a summary field): unfold / fold durations (s,
    NaN: no move), robots reached / folded (unassigned) / deadlocked / left folded / stuck of the
    unfold, the closest clearance (mm) of all its moves, the time the robots arrived (the end of
    the unfold, or of its last FVC correction); the FVC correction moves (``corrections``, their
    total duration ``correction_s``)."""
    u, f = mv["unfold"], mv["fold"]
    nan = float("nan")
    corr = mv.get("corrections", [])
    clear = [m["min_clearance"] for m in [u, f] + corr if m is not None]
    return dict(unfold_s=u["duration"] if u else nan, fold_s=f["duration"] if f else nan,
                reached=u["reached"] if u else 0, folded=u["folded"] if u else 0,
                deadlocked=u["deadlocked"] if u else 0, left_folded=u["left_folded"] if u else 0,
                stuck=u["stuck"] if u else 0, clearance_mm=min(clear) if clear else nan,
                arrived_ns=(corr[-1] if corr else u)["end_ns"] if u else None, moved=u is not None,
                corrections=len(corr), correction_s=float(sum(m["duration"] for m in corr)))


# --------------------------------------------------------------------------- the night's timeline
#: The phases of a field, in order (:func:`field_timeline`; summary keys ``phase_<name>_s``).
PHASES = ("slew", "reconfiguration", "fvc", "acquisition", "exposures", "fold")


def field_timeline(mv, start_ns, end_ns, fit_ns=(), *, since_ns=None, fvc_images=0):
    """The phases of one observed field on sim time: a list of ``(name, start_ns, end_ns)`` in
    the order of :data:`PHASES`, each starting where the one before ended, so they tile the span
    from ``since_ns`` (or the unfold's start) to the fold's end exactly. The one function behind
    the summary's ``phase_<name>_s`` and timeline table and the night plot's phase bands.

    ``mv``: the field's moves (:func:`field_moves`); ``start_ns``, ``end_ns``: its window;
    ``fit_ns``: the stamps of its guider fits (/fps/guider/scale); ``since_ns``: the end of the
    previous field's fold (the night's first field: its first update, the driver's warm-up
    update); ``fvc_images``: the FVC images of its configuration (:func:`fvc_figures`).

    * ``slew``: ``since_ns`` to the unfold's start (the lockstep driver plans the unfold on the
      slew update, 1 ms after the previous fold's end, so the plan's overhead shows up in the
      acquisition, not here);
    * ``reconfiguration``: the unfold (kind MOVE_UNFOLD), its start to its end;
    * ``fvc``: the end of the unfold to the robots' arrival (the end of the last FVC correction
      move, ``move_arrived_ns``): the correction moves -- the FVC images and fits take no sim time
      today (an image is stamped at the move's end and answered on the clock's reading). Only with
      FVC images or correction moves;
    * ``acquisition``: the arrival to the first guider fit stamped at or after the window's start
      (or the arrival, when the moves overran the start). There is no separate acquisition step yet:
      this is the wait for the window (and its first fit); the arrival when there is no fit;
    * ``exposures``: that first fit (the window's start, or the first tick after the arrival when
      the moves overran it) to the fold's start (the window's end without a fold). The lockstep
      driver folds at the window's last tick, one boresight period before the window's end: the
      exposures end there, so the last period of the window is the fold's;
    * ``fold``: the fold (kind MOVE_FOLD), its start to its end.

    A field without an unfold (a night without moves) has only ``exposures``: its window. A
    boundary earlier than the one before it (never in a lockstep night) is moved up to it: a
    phase is never negative."""
    u, f = mv["unfold"], mv["fold"]
    if u is None:
        return [("exposures", int(start_ns), int(end_ns))]
    arrived = move_figures(mv)["arrived_ns"]
    fits = sorted(t for t in fit_ns if t >= max(start_ns, arrived))
    begin = u["stamp_ns"] if since_ns is None else min(int(since_ns), u["stamp_ns"])
    marks = [("slew", u["stamp_ns"]), ("reconfiguration", u["end_ns"])]
    if fvc_images or mv.get("corrections"):
        marks.append(("fvc", arrived))
    marks += [("acquisition", fits[0] if fits else max(int(start_ns), arrived)),
              ("exposures", f["stamp_ns"] if f is not None else int(end_ns))]
    if f is not None:
        marks.append(("fold", f["end_ns"]))
    out, t0 = [], begin
    for name, t1 in marks:
        t1 = max(int(t1), t0)
        out.append((name, t0, t1))
        t0 = t1
    return out


def timeline_figures(phases):
    """``phase_<name>_s`` (sim seconds) of each of :data:`PHASES` from :func:`field_timeline`'s
    phases; NaN for a phase that did not happen."""
    got = {name: (t1 - t0) / 1e9 for name, t0, t1 in phases}
    return {f"phase_{k}_s": float(got.get(k, float("nan"))) for k in PHASES}


def timeline_table(summary):
    """The timeline lines of the summary (none when no field moved): per field the sim seconds of
    each phase (:func:`field_timeline`) and their sum ('-': the phase did not happen)."""
    shown = [f for f in summary["fields"] if not f["skipped"] and f.get("move_moved")]
    if not shown:
        return []
    heads = ("slew s", "reconf s", "FVC s", "acq s", "exp s", "fold s")
    lines = [f"{'timeline':>8} {'id':>6} " + " ".join(f"{h:>8}" for h in heads) + f" {'total s':>8}"]
    for f in shown:
        v = [f[f"phase_{k}_s"] for k in PHASES]
        cells = " ".join(f"{x:>8.3f}" if np.isfinite(x) else f"{'-':>8}" for x in v)
        total = (f["timeline"][-1][2] - f["timeline"][0][1]) / 1e9 if f.get("timeline") else float("nan")
        lines.append(f"{f['name']:>8} {f['field_id']:>6} {cells} {total:>8.3f}")
    lines.append("timeline: sim seconds per phase, from the previous fold's end (the first field: its first "
                 "update) to this fold's end; acquisition = the robots' arrival to the window's first guider fit "
                 "(no separate acquisition step yet); the FVC images take no sim time")
    return lines


# --------------------------------------------------------------------------- FVC figures
#: FVC_FIT ``action`` -> the word the summary, the report and fps-plot fvc print.
FVC_ACTIONS = {FVCAction.DONE: "done", FVCAction.CORRECT: "correct", FVCAction.GAVE_UP: "gave up",
               FVCAction.FAILED: "failed"}
#: FVC_FIT columns kept per image (with the lineage).
_FVC_FIT_KEEP = ("action", "fiducial_rms_um", "n_fiducials", "n_centroids", "n_matched", "n_dark", "n_ambiguous",
                 "n_spurious", "n_assigned", "rms_um", "p90_um", "max_um", "n_corrected", "turbulence_rms_um",
                 "compute_s", "field_id", "design_id", "config_stamp_ns", "move_stamp_ns", "iteration")


def _fvc_fit_row(row):
    """One FVC_FIT row as the summary keeps it: the figures and lineage, as Python numbers."""
    return {k: (float(row[k]) if row.dtype[k].kind == "f" else int(row[k])) for k in _FVC_FIT_KEEP}


def true_offsets_um(ids, expected_x, expected_y, true_ids, true_x, true_y):
    """|true - expected| (um) of the metrology fibre of each robot ``ids`` (its expected wok x, y
    mm, from FVC_MEASURED), the truth (SIM_FVC kind-1 rows: ``true_ids`` = source_id, true x, y mm)
    of the same image; NaN for a robot the truth lacks. Dark robots count: the truth knows where
    they are."""
    ids = np.asarray(ids, np.int64)
    tid = np.asarray(true_ids, np.int64)
    out = np.full(len(ids), np.nan)
    if not len(tid) or not len(ids):
        return out
    order = np.argsort(tid, kind="stable")
    k = np.clip(np.searchsorted(tid[order], ids), 0, len(tid) - 1)
    hit = tid[order][k] == ids
    j = order[k][hit]
    out[hit] = np.hypot(np.asarray(true_x, float)[j] - np.asarray(expected_x, float)[hit],
                        np.asarray(true_y, float)[j] - np.asarray(expected_y, float)[hit]) * 1e3
    return out


def offset_figures(offset_um):
    """RMS, 90th percentile (numpy's linear interpolation), max and count of the finite offsets (um);
    NaN (count 0) when there is none."""
    v = np.asarray(offset_um, float)
    v = v[np.isfinite(v)]
    if not len(v):
        return dict(rms_um=float("nan"), p90_um=float("nan"), max_um=float("nan"), n=0)
    return dict(rms_um=float(np.sqrt(np.mean(v * v))), p90_um=float(np.percentile(v, 90)), max_um=float(v.max()),
                n=int(len(v)))


def field_images(images, field_id, *, config_stamp_ns=None, before_ns=None):
    """The FVC images of one field's configuration, as a list of (stamp_ns, image dict) by
    iteration (then stamp). ``images``: {stamp: fit dict} (:attr:`NightSummary.fvc`, or
    :func:`fps_coords.plot.fvc.read_fvc`'s). The configuration is the one stamped
    ``config_stamp_ns`` (the field's unfold) when the field has images of it; else the field's
    first configuration (by its first image) imaged before ``before_ns`` (the window's end), else
    its first. Every reader of a log (summary, report, fps-plot fvc) picks the images with this."""
    mine = [(t, m) for t, m in images.items() if m.get("field_id") == int(field_id)]
    if not mine:
        return []
    configs = {}
    for t, m in sorted(mine, key=lambda tm: tm[0]):
        configs.setdefault(m["config_stamp_ns"], []).append((t, m))
    if config_stamp_ns is not None and config_stamp_ns in configs:
        pick = config_stamp_ns
    else:
        order = list(configs)  # by first image (insertion in stamp order)
        early = [c for c in order if before_ns is None or configs[c][0][0] <= before_ns]
        pick = (early or order)[0]
    return sorted(configs[pick], key=lambda tm: (tm[1]["iteration"], tm[0]))


def field_configurations(images, field_id):
    """The config stamps of the field's FVC images, in the order of their first image."""
    seen = []
    for t, m in sorted(images.items()):
        if m.get("field_id") == int(field_id) and m["config_stamp_ns"] not in seen:
            seen.append(m["config_stamp_ns"])
    return seen


def fvc_figures(imgs, mv=None):
    """Per-field FVC figures (``fvc_`` keys of a summary field) of the images :func:`field_images`
    picked: ``images``; ``blind_*`` of iteration 0 and ``final_*`` of the last image: ``rms_um``,
    ``p90_um`` (FVC_FIT: the assigned robots measured) and ``true_rms_um``, ``true_p90_um``
    (SIM_FVC vs the expected positions, every assigned robot; NaN without truth); ``dark``
    (n_dark of iteration 0), ``fiducial_rms_um`` (the largest of the images), ``action`` (of the
    last image, :data:`FVC_ACTIONS`), ``corrected`` (robots moved, summed over the images followed
    by a correction: what the FVC asked for), ``config_stamp_ns``, ``stamps_ns``; from ``mv``
    (field_moves) the correction moves' total duration ``correction_s`` and the robots they held
    (``held``: PathStatus 5, a correction that would collide, not made)."""
    nan = float("nan")
    out = dict(images=len(imgs), config_stamp_ns=None, stamps_ns=[t for t, _ in imgs], iterations=[],
               action=None, action_code=None, dark=0, fiducial_rms_um=nan, corrected=0,
               correction_s=float(sum(m["duration"] for m in (mv or {}).get("corrections", []))),
               held=int(sum(m.get("held", 0) for m in (mv or {}).get("corrections", []))))
    for k in ("blind", "final"):
        out.update({f"{k}_{q}": nan for q in ("rms_um", "p90_um", "max_um", "true_rms_um", "true_p90_um",
                                              "true_max_um")})
    if not imgs:
        return out
    blind = next((m for _, m in imgs if m["iteration"] == 0), None)
    last = imgs[-1][1]
    for k, m in (("blind", blind), ("final", last)):
        if m is None:
            continue
        for q in ("rms_um", "p90_um", "max_um", "true_rms_um", "true_p90_um", "true_max_um"):
            out[f"{k}_{q}"] = float(m.get(q, nan))
    fid = [m["fiducial_rms_um"] for _, m in imgs if np.isfinite(m["fiducial_rms_um"])]
    out.update(config_stamp_ns=last["config_stamp_ns"], iterations=[m["iteration"] for _, m in imgs],
               action_code=last["action"], action=FVC_ACTIONS.get(last["action"], f"action {last['action']}"),
               dark=blind["n_dark"] if blind is not None else 0, fiducial_rms_um=max(fid) if fid else nan,
               corrected=int(sum(m["n_corrected"] for _, m in imgs if m["action"] == FVCAction.CORRECT)))
    return out


def um_text(v, ndp=1):
    """An offset (um) as every FVC table prints it: ``ndp`` decimals, '-' for NaN."""
    return f"{v:.{ndp}f}" if v is not None and np.isfinite(v) else "-"


def fvc_cells(f):
    """The FVC figures of a summary field as the texts the summary table, the report and the
    fps-plot fvc titles print (one formatting: the three agree to the digit)."""
    t = lambda k: um_text(f[f"fvc_{k}"])  # noqa: E731
    return dict(images=str(f["fvc_images"]), blind_rms=t("blind_rms_um"), blind_p90=t("blind_p90_um"),
                blind_true_rms=t("blind_true_rms_um"), blind_true_p90=t("blind_true_p90_um"),
                final_rms=t("final_rms_um"), final_p90=t("final_p90_um"),
                final_true_rms=t("final_true_rms_um"), final_true_p90=t("final_true_p90_um"),
                dark=str(f["fvc_dark"]), fiducial_rms=t("fiducial_rms_um"), corrected=str(f["fvc_corrected"]),
                held=str(f["fvc_held"]), correction_s=f"{f['fvc_correction_s']:.1f}", action=f["fvc_action"] or "-")


def converged_after(err_ppm, limit=CONVERGED_PPM):
    """Index of the first guider iteration from which |error| stays below ``limit`` ppm (None: never)."""
    bad = np.flatnonzero(~(np.abs(np.asarray(err_ppm)) < limit))
    if len(err_ppm) == 0:
        return None
    if not len(bad):
        return 0
    return int(bad[-1] + 1) if bad[-1] + 1 < len(err_ppm) else None


def scale_error_table(summary, hours=1.0):
    """Rows (hour since the first iteration, n, median |err| ppm, max |err| ppm) per ``hours`` bin."""
    t, e = summary["scale_error_t_ns"], summary["scale_error_ppm"]
    if not len(t):
        return []
    h = (t - t[0]) / 3.6e12
    out = []
    for b in range(int(h.max() // hours) + 1):
        m = (h >= b * hours) & (h < (b + 1) * hours)
        if m.any():
            out.append((b * hours, int(m.sum()), float(np.median(np.abs(e[m]))), float(np.max(np.abs(e[m])))))
    return out


def placement_notes(summary):
    """Where a field's largest placement error comes from when it is before the guider converged
    (the night's first field: its first update uses the warm-up's scale, still ~200 ppm off)."""
    from .plan import iso

    out = []
    conv_t = summary.get("converged_at_ns")
    for f in summary["fields"]:
        t = None if f["skipped"] else f.get("placement_um_max_ns")
        if t is None:
            continue
        if conv_t is None or t < conv_t:
            k = int(np.searchsorted(f["placement_t_ns"], t)) + 1
            when = f"iteration {summary['converged_after']} at {iso(conv_t)[11:19]}" if conv_t is not None else "never"
            out.append(f"placement: field {f['name']}'s max {f['placement_um_max']:.2f} um is at {iso(t)[11:19]} "
                       f"(its update {k}), before the guider converged ({when})")
    return out


def fvc_table(summary):
    """The FVC lines of the summary (none when no field has FVC images): per field the images of
    its configuration, the blind (image 0) and final (last image) RMS / p90 um of the assigned
    robots' metrology fibres, measured (the FVC fit) and true (the simulator's), dark fibres of
    image 0, the worst fiducial fit RMS, robots corrected (the FVC's), those of them the correction
    moves held (would collide), the correction moves' seconds, the loop's last action."""
    shown = [f for f in summary["fields"] if not f["skipped"] and f.get("fvc_images")]
    if not shown:
        return []
    lines = [f"{'fvc':>8} {'id':>6} {'img':>3} {'blind um':>8} {'p90':>6} {'true':>6} {'p90':>6} {'final um':>8} "
             f"{'p90':>6} {'true':>6} {'p90':>6} {'dark':>4} {'fid um':>6} {'corr':>5} {'held':>4} {'corr s':>6} "
             f"{'action':>7}"]
    for f in shown:
        c = fvc_cells(f)
        lines.append(f"{f['name']:>8} {f['field_id']:>6} {c['images']:>3} {c['blind_rms']:>8} {c['blind_p90']:>6} "
                     f"{c['blind_true_rms']:>6} {c['blind_true_p90']:>6} {c['final_rms']:>8} {c['final_p90']:>6} "
                     f"{c['final_true_rms']:>6} {c['final_true_p90']:>6} {c['dark']:>4} {c['fiducial_rms']:>6} "
                     f"{c['corrected']:>5} {c['held']:>4} {c['correction_s']:>6} {c['action']:>7}")
    lines.append("fvc: RMS / p90 um of the assigned robots' metrology fibres, blind = image 0 (after the unfold), "
                 "final = the last image; measured = the FVC fit's (/fps/fvc/fit), true = the simulator's "
                 "(/fps/sim/fvc, dark fibres included; '-' without it)")
    return lines


def format_summary(summary, plan, wall_s=None):
    """The end-of-night report, as lines."""
    from .plan import hhmm, iso

    lines = [f"night {plan.name} at {plan.site.name}: {summary['observed']} fields observed, "
             f"{summary['skipped']} skipped, {summary['updates']} pipeline updates, "
             f"{summary['guider_iterations']} guider iterations"]
    lines.append(f"{'field':>8} {'id':>6} {'window UTC':>13} {'exp':>4} {'upd':>6} {'targets':>7} {'placed':>6} "
                 f"{'unreach':>7} {'outside':>7} {'lost':>5} {'err ppm':>8} {'place um':>9}")
    for f in summary["fields"]:
        if f["skipped"]:
            lines.append(f"{f['name']:>8} {f['field_id']:>6} skipped: {f['reason']}")
            continue
        lines.append(f"{f['name']:>8} {f['field_id']:>6} {hhmm(f['start_ns'])}-{hhmm(f['end_ns'])} "
                     f"{f['n_exposures']:>4} {f['updates']:>6} {f['targets']:>7} {f['placed_min']:>6} "
                     f"{f['unreachable_max']:>7} {f['outside_max']:>7} {f['lost_max']:>5} "
                     f"{f['scale_err_ppm_last']:>8.2f} {f['placement_um_max']:>9.3f}"
                     + (f"  ({f['note']})" if f["note"] else ""))
    moved = [f for f in summary["fields"] if not f["skipped"] and f.get("move_moved")]
    if moved:
        lines.append(f"{'moves':>8} {'id':>6} {'unfold s':>8} {'fold s':>7} {'reached':>7} {'unassig':>7} "
                     f"{'deadlock':>8} {'l.folded':>8} {'stuck':>5} {'clear mm':>8} {'arrived':>8}")
        for f in moved:
            late = f["move_arrived_ns"] - f["start_ns"]
            lines.append(f"{f['name']:>8} {f['field_id']:>6} {f['move_unfold_s']:>8.2f} {f['move_fold_s']:>7.2f} "
                         f"{f['move_reached']:>7} {f['move_folded']:>7} {f['move_deadlocked']:>8} "
                         f"{f['move_left_folded']:>8} {f['move_stuck']:>5} {f['move_clearance_mm']:>8.3f} "
                         f"{iso(f['move_arrived_ns'])[11:19]:>8}" + (f"  (window started {late / 1e9:.0f} s late)"
                                                                    if late > 0 else ""))
    lines += fvc_table(summary)
    lines += timeline_table(summary)
    for f in summary["fields"]:
        if not f["skipped"] and f["no_command"]:
            from .plan import iso

            shown = ", ".join(iso(t)[11:19] for t in f["no_command_ns"][:10])
            lines.append(f"gaps: field {f['name']}: {f['no_command']} updates with no robot command ({shown}"
                         f"{', ...' if f['no_command'] > 10 else ''})")
    conv = summary["converged_after"]
    lines.append(f"guider: |applied - truth| < {CONVERGED_PPM:g} ppm from iteration {conv} on"
                 f" (max {summary['max_error_after_convergence_ppm']:.2f} ppm after)" if conv is not None
                 else f"guider: never stayed within {CONVERGED_PPM:g} ppm")
    for h, n, med, mx in scale_error_table(summary):
        lines.append(f"  hour {h:4.1f}: {n:6d} iterations, median |err| {med:7.2f} ppm, max {mx:8.2f} ppm")
    lines.append(f"fibre placement error from the scale error (|scale used / truth - 1| x max target radius): "
                 f"max {summary['placement_um_max']:.3f} um (per-field max and RMS above)")
    lines += placement_notes(summary)
    if wall_s is not None:
        span = sum(f["end_ns"] - f["start_ns"] for f in summary["fields"] if not f["skipped"]) / 1e9
        lines.append(f"wall time {wall_s:.1f} s for {span / 3600:.2f} h observed: speed-up {span / max(wall_s, 1e-9):.0f}x")
    return lines


# --------------------------------------------------------------------------- one truth for the numbers


class TableTruth:
    """A truth given as a table (times ns, scales) -- a log's /fps/sim/truth or metadata record --
    with the ``base`` (site default) scale; NaN everywhere when there is no table."""

    def __init__(self, base, table=None):
        self.base = float(base)
        self.table = None if table is None else (np.asarray(table[0], float), np.asarray(table[1], float))

    def scale(self, t_ns):
        if self.table is None or not len(self.table[0]):
            return float("nan")
        return float(np.interp(float(t_ns), *self.table))


class Window:
    """A field's window when the log names no plan: the span of its robot status stamps."""

    def __init__(self, field_id, start_ns, end_ns):
        import types

        self.field = types.SimpleNamespace(name=str(field_id), field_id=int(field_id))
        self.start_ns, self.end_ns = int(start_ns), int(end_ns)
        self.n_exposures, self.note, self.skipped, self.reason = 0, "", False, ""


def log_figures(path):
    """The per-field figures of a night log -- the **one** function behind the ``fps-night``
    summary, the report's table, the night plot's field windows and placement error, and
    ``fps-plot wok``'s default time. Returns dict(summary=NightSummary.finish(...), slots, plan,
    windows={field_id: (start_ns, end_ns)}, source).

    Field windows come from the plan the log's metadata names (``fps-night`` records it, with the
    boresight rate it ran at), the truth from the plan; a log without a loadable plan gets windows
    from its robot status stamps (first to last of each field) and the truth from the log
    (/fps/sim/truth or a metadata record), if any. The FVC topics (:func:`log_topics`) are fed
    too: a log with FVC images has the ``fvc_`` figures of each field (:func:`fvc_figures`, the
    numbers fps-plot fvc and the report's FVC table print)."""
    import os

    from ..log.reader import LogReader
    from ..sites import get_site

    with LogReader(path) as reader:
        meta = reader.metadata.get("recording", {})
        summary = NightSummary().feed(reader.messages(topics=log_topics()))
        plan = slots = None
        plan_path = meta.get("plan", "")
        if plan_path.endswith((".yaml", ".yml")) and os.path.exists(plan_path):
            from .plan import load_plan

            try:
                plan = load_plan(plan_path)
                rate = float(meta["rate_hz"]) if meta.get("rate_hz") else None
                slots = plan.schedule(rate)
                period = plan.period_ns  # schedule() took the recorded rate
            except Exception:  # noqa: BLE001 - a plan that no longer loads: fall back to the log's own windows
                plan = slots = None
        if plan is not None:
            truth, source = plan.truth, f"plan {plan_path}"
        else:
            from ..plot.logdata import _truth_from_topic, site_of, truth_from_metadata

            counts = {t.name: t.count for t in reader.topics()}
            table = truth_from_metadata(reader.metadata) or _truth_from_topic(reader, counts)
            truth = TableTruth(get_site(site_of(reader)).scale, table[:2] if table else None)
            by = {}
            for t, v in sorted(summary.status.items()):
                if v[0] >= 0 and t > 0:
                    by.setdefault(v[0], []).append(t)
            slots = [Window(f, ts[0], ts[-1]) for f, ts in sorted(by.items(), key=lambda kv: kv[1][0])]
            period, source = None, "robot status stamps (the log names no plan)"
    fin = summary.finish(slots, truth, period_ns=period)
    windows = {f["field_id"]: (f["start_ns"], f["end_ns"]) for f in fin["fields"] if not f["skipped"]}
    return dict(summary=fin, slots=slots, plan=plan, windows=windows, source=source)
