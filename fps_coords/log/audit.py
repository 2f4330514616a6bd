"""Lineage audit of a whole log (contract v2): ``fps-log audit LOG``.

Every record of a design-dependent topic names its design (``design_id``), every output names
the inputs that made it (wok targets: the boresight by their stamp, the guider scale in force by
``scale``/``scale_stamp_ns``; robot status and commands: the wok targets by their stamp; a guider
scale: its exposure by ``exposure_ns``). :func:`audit` checks, from the log alone:

* one boresight per stamp; one wok table, one robot status and one command per update;
* no record mixes designs; the wok table of a stamp is of the design of the boresight of that
  stamp and holds that design's targets (when the log has them); robot status of the same design;
* every wok table has its boresight, every command and status its wok table;
* the scale a wok table used exists in the log with that value, was stamped before the boresight,
  and (lockstep runs) is the one in force: the newest guider scale stamped before the boresight;
* (lockstep runs) every boresight of a design is answered: wok table, status.
* robot moves (issue 13) and the FVC loop (issue 14): an unfold moves to the robot status of its
  stamp (same design); a correction or a fold names (``config_stamp_ns``) an unfold of its design;
  every FVC measurement has its image (centroids) and fit of the same stamp, names an unfold of
  its design, expects exactly that unfold's end angles, and images the end of a move of that
  configuration; every correction move goes exactly to the angles of the newest FVC measurement
  of its configuration stamped at or before it, which asked for a correction.

A violation names the stamp, the topic and the design. What cannot be judged (records stamped
before the recorder's first message of a topic; in a free-running recording, commands after the
last robot status: the suite stopped mid-update) is counted as a note, never a violation.
"""

import bisect
import dataclasses

import numpy as np

from .errors import LogError
from .reader import LogReader


@dataclasses.dataclass
class Violation:
    stamp_ns: int
    topic: str
    design_id: int
    what: str

    def line(self):
        from ..sim.plan import iso

        return f"{iso(self.stamp_ns)} ({self.stamp_ns} ns) {self.topic} design {self.design_id}: {self.what}"


@dataclasses.dataclass
class AuditResult:
    path: str
    lockstep: bool
    boresights: int = 0
    updates: int = 0  # wok tables
    commands: int = 0
    designs: list = dataclasses.field(default_factory=list)  # design ids in boresight order
    field_changes: int = 0
    moves: int = 0
    fvc_images: int = 0
    violations: list = dataclasses.field(default_factory=list)
    notes: list = dataclasses.field(default_factory=list)

    @property
    def ok(self):
        return not self.violations

    def add(self, stamp, topic, design, what):
        self.violations.append(Violation(int(stamp), topic, int(design), what))

    def lines(self, limit=50):
        out = [v.line() for v in self.violations[:limit]]
        if len(self.violations) > limit:
            out.append(f"... and {len(self.violations) - limit} more")
        out += [f"note: {n}" for n in self.notes]
        out.append(f"{'OK' if self.ok else 'FAIL'}: {self.boresights} boresights, {self.updates} wok tables, "
                   f"{self.commands} commands, {len(self.designs)} designs, {self.field_changes} field changes"
                   f"{f', {self.moves} moves, {self.fvc_images} FVC images' if self.moves else ''}"
                   f" audited ({'lockstep' if self.lockstep else 'free-running'}); {len(self.violations)} violations")
        return out


def _single(values):
    u = np.unique(np.asarray(values))
    return int(u[0]) if len(u) == 1 else (None if len(u) == 0 else -999)


def audit(path, lockstep=None):
    """Audit ``path``; ``lockstep`` None: from the recording metadata (``speed: max``)."""
    from fps_msgs_py.stamps import stamp_to_ns
    from fps_msgs_py.topics import (BORESIGHT, DESIGN_TARGETS, GUIDER_SCALE, ROBOT_COMMANDS, ROBOT_STATUS,
                                    WOK_TARGETS)

    with LogReader(path) as reader:
        if lockstep is None:
            lockstep = reader.metadata.get("recording", {}).get("speed") == "max"
        res = AuditResult(str(path), bool(lockstep))
        names = {t.name: t.count for t in reader.topics()}
        if not names.get(BORESIGHT.name):
            raise LogError("the log has no boresights to audit", path=reader.path)
        first = {}  # topic -> first log time (what the recorder can have missed is before it)
        design_catalog = {}  # design -> set of catalog ids
        bores = {}  # stamp -> [design]
        scales = []  # (stamp, applied_scale)
        wok = {}  # stamp -> [(design or None/-999, catalog set, scale values, scale stamps)]
        status = {}  # stamp -> [design]
        commands = {}  # stamp -> count
        for m in reader.messages([DESIGN_TARGETS.name, BORESIGHT.name, GUIDER_SCALE.name, WOK_TARGETS.name,
                                  ROBOT_STATUS.name, ROBOT_COMMANDS.name]):
            topic, msg = m.topic, m.message
            t = stamp_to_ns(msg.header.stamp)
            first.setdefault(topic, t)
            if topic == DESIGN_TARGETS.name:
                rows = DESIGN_TARGETS.from_msg(msg)
                d = _single(rows["design_id"])
                if d == -999:
                    res.add(t, topic, -1, f"design targets mix designs {np.unique(rows['design_id']).tolist()}")
                elif d is not None:
                    design_catalog[d] = set(rows["catalog_id"].tolist())
            elif topic == BORESIGHT.name:
                row = BORESIGHT.from_msg(msg)[0]
                bores.setdefault(t, []).append(int(row["design_id"]))
            elif topic == GUIDER_SCALE.name:
                row = GUIDER_SCALE.from_msg(msg)[0]
                scales.append((t, float(row["applied_scale"])))
                if int(row["exposure_ns"]) not in (0, t):
                    res.add(t, topic, int(row["design_id"]), f"scale fitted from exposure {int(row['exposure_ns'])} "
                                                             f"but stamped {t}")
            elif topic == WOK_TARGETS.name:
                rows = WOK_TARGETS.from_msg(msg)
                wok.setdefault(t, []).append((_single(rows["design_id"]), set(rows["catalog_id"].tolist()),
                                              set(rows["scale"].tolist()), set(rows["scale_stamp_ns"].tolist())))
            elif topic == ROBOT_STATUS.name:
                rows = ROBOT_STATUS.from_msg(msg)
                status.setdefault(t, []).append(_single(rows["design_id"]))
            else:
                commands[t] = commands.get(t, 0) + 1
    scales.sort()
    scale_value = {}
    for s, v in scales:
        scale_value.setdefault(s, set()).add(v)
    scale_stamps = [s for s, _ in scales]

    # boresights
    res.boresights = sum(len(v) for v in bores.values())
    last = None
    for t in sorted(bores):
        ds = bores[t]
        if len(ds) > 1:
            res.add(t, BORESIGHT.name, ds[-1], f"{len(ds)} boresights with one stamp (designs {ds})")
        d = ds[-1]
        if d >= 0:
            if d != last:
                res.designs.append(d)
                if last is not None:
                    res.field_changes += 1
            last = d
    res.field_changes = max(len(res.designs) - 1, 0)

    # wok tables
    res.updates = sum(len(v) for v in wok.values())
    early = 0
    for t in sorted(wok):
        entries = wok[t]
        d0 = entries[0][0]
        dshow = -1 if d0 in (None, -999) else d0
        if len(entries) > 1:
            res.add(t, WOK_TARGETS.name, dshow, f"{len(entries)} wok tables for one update")
        for d, cats, svals, sstamps in entries:
            if d == -999:
                res.add(t, WOK_TARGETS.name, -1, "wok table mixes designs")
                continue
            if d is None:  # an empty design: nothing to mix
                continue
            if t not in bores:
                if t < first.get(BORESIGHT.name, t):
                    early += 1
                else:
                    res.add(t, WOK_TARGETS.name, d, "wok table without its boresight")
            elif d != bores[t][-1]:
                res.add(t, WOK_TARGETS.name, d, f"wok table of design {d} at a boresight of design {bores[t][-1]}")
            if d in design_catalog and not cats <= design_catalog[d]:
                res.add(t, WOK_TARGETS.name, d, f"{len(cats - design_catalog[d])} targets that are not design {d}'s")
            if len(svals) != 1 or len(sstamps) != 1:
                res.add(t, WOK_TARGETS.name, d, "rows used different scales")
                continue
            (sv,), (ss,) = svals, sstamps
            if ss >= t:
                res.add(t, WOK_TARGETS.name, d, f"used the scale stamped {ss}, not before the boresight")
                continue
            k = bisect.bisect_left(scale_stamps, t)
            in_force = scale_stamps[k - 1] if k else 0
            if ss != 0 and ss not in scale_value:
                if scale_stamps and ss < scale_stamps[0]:
                    early += 1
                else:
                    res.add(t, WOK_TARGETS.name, d, f"used a scale stamped {ss} that the log does not have")
                continue
            if ss != 0 and sv not in scale_value[ss]:
                res.add(t, WOK_TARGETS.name, d, f"used scale {sv!r}, but the scale stamped {ss} is "
                                                f"{sorted(scale_value[ss])}")
            if lockstep and ss != in_force and not (ss == 0 and in_force == 0):
                if scale_stamps and t <= scale_stamps[0]:
                    early += 1
                else:
                    res.add(t, WOK_TARGETS.name, d, f"used the scale stamped {ss}, not the one in force "
                                                    f"(stamped {in_force})")

    # robot status and commands
    res.commands = sum(commands.values())
    # A free-running recording can end between the robot node's command and its status (the suite
    # stopped mid-update): the last update's missing status is a note, not a violation. A lockstep
    # run drains its last update before it stops, so there it is judged.
    last_status = max(status) if status else None
    cut = 0
    for t in sorted(set(status) | set(commands)):
        wd = wok.get(t, [(None,)])[0][0]
        for topic, n in ((ROBOT_STATUS.name, len(status.get(t, ()))), (ROBOT_COMMANDS.name, commands.get(t, 0))):
            if n > 1:
                res.add(t, topic, -1 if wd is None else wd, f"{n} messages for one update")
        if t not in wok:
            if t < first.get(WOK_TARGETS.name, t):
                early += 1
                continue
            res.add(t, ROBOT_COMMANDS.name if t in commands else ROBOT_STATUS.name, -1,
                    "robot output without its wok table")
            continue
        for sd in status.get(t, ()):
            if wd is not None and sd != wd:
                res.add(t, ROBOT_STATUS.name, sd, f"robot status of design {sd} for a wok table of design {wd}")
        if t in commands and t not in status:
            if not lockstep and (last_status is None or t > last_status):
                cut += 1
                continue
            res.add(t, ROBOT_COMMANDS.name, -1 if wd is None else wd, "command without its robot status")

    # lockstep: every boresight of a design answered
    if lockstep:
        for t in sorted(bores):
            d = bores[t][-1]
            if d < 0:
                continue
            if t not in wok:
                res.add(t, BORESIGHT.name, d, "boresight left unanswered (no wok table)")
            elif t not in status:
                res.add(t, BORESIGHT.name, d, "boresight left unanswered (no robot status)")
    if cut:
        res.notes.append(f"{cut} command(s) after the last robot status: the free-running recording ended "
                         f"mid-update (not judged)")
    if early:
        res.notes.append(f"{early} records reference inputs from before the recorder's first message (not judged)")
    _audit_moves(path, res, {t: v[-1] for t, v in status.items() if v})
    return res


def _audit_moves(path, res, status_design):
    """The moves and FVC lineage checks (see the module docstring); ``status_design``: stamp ->
    design of the robot status of that stamp."""
    from fps_msgs_py.flags import MoveKind
    from fps_msgs_py.stamps import stamp_to_ns
    from fps_msgs_py.topics import FVC_CENTROIDS, FVC_FIT, FVC_MEASURED, ROBOT_MOVES

    from ..paths import PathStatus

    moves, measured, images, fits = {}, {}, set(), set()
    with LogReader(path) as reader:
        names = {t.name for t in reader.topics() if t.count}
        if ROBOT_MOVES.name not in names:
            return
        for m in reader.messages([ROBOT_MOVES.name, FVC_MEASURED.name, FVC_CENTROIDS.name, FVC_FIT.name]):
            t = stamp_to_ns(m.message.header.stamp)
            if m.topic == ROBOT_MOVES.name:
                rows = ROBOT_MOVES.from_msg(m.message)
                if len(rows):
                    moves[t] = rows
            elif m.topic == FVC_MEASURED.name:
                measured[t] = FVC_MEASURED.from_msg(m.message)
            elif m.topic == FVC_CENTROIDS.name:
                images.add(t)
            else:
                fits.add(t)
    res.moves, res.fvc_images = len(moves), len(images)
    unfolds = {t: r for t, r in moves.items() if int(r["unfold"][0]) == MoveKind.UNFOLD}
    ends = {t + int(round(float(r["duration"][0]) * 1e9)): t for t, r in moves.items()}
    for t, rows in sorted(moves.items()):
        d, kind, config = _single(rows["design_id"]), int(rows["unfold"][0]), int(rows["config_stamp_ns"][0])
        name = {0: "fold", 1: "unfold", 2: "correction"}.get(kind, f"kind {kind}")
        if d == -999 or len(set(rows["config_stamp_ns"].tolist())) > 1:
            res.add(t, ROBOT_MOVES.name, -1, f"{name} record mixes designs or configurations")
            continue
        if kind == MoveKind.UNFOLD:
            if config != t:
                res.add(t, ROBOT_MOVES.name, d, f"unfold stamped {t} names the configuration stamped {config}")
            elif t in status_design and status_design[t] != d:
                res.add(t, ROBOT_MOVES.name, d, f"unfold of design {d} to a robot status of design {status_design[t]}")
        elif config not in unfolds or _single(unfolds[config]["design_id"]) != d:
            res.add(t, ROBOT_MOVES.name, d, f"{name} of design {d} names no unfold of that design (configuration "
                                            f"stamped {config})")
        if kind == MoveKind.CORRECTION:
            before = [s for s, mrows in measured.items() if s <= t and int(mrows["config_stamp_ns"][0]) == config]
            if not before:
                res.add(t, ROBOT_MOVES.name, d, "correction move without an FVC measurement of its configuration")
                continue
            mrows = measured[max(before)]
            if not mrows["correct"].any():
                res.add(t, ROBOT_MOVES.name, d, f"correction move after the FVC measurement stamped {max(before)}, "
                                                "which asked for none")
            # a robot the straight move would have collided is held where it was (status HELD)
            held = np.asarray(rows["status"]) == PathStatus.HELD
            want_a = np.where(held, mrows["commanded_alpha"], mrows["new_alpha"])
            want_b = np.where(held, mrows["commanded_beta"], mrows["new_beta"])
            if not (np.array_equal(mrows["positioner_id"], rows["positioner_id"])
                    and np.array_equal(want_a, rows["target_alpha"]) and np.array_equal(want_b, rows["target_beta"])):
                res.add(t, ROBOT_MOVES.name, d, f"correction move not to the angles of the FVC measurement stamped "
                                                f"{max(before)}")
    for t, mrows in sorted(measured.items()):
        d, config, move = _single(mrows["design_id"]), int(mrows["config_stamp_ns"][0]), int(mrows["move_stamp_ns"][0])
        for what, have in (("image (centroids)", images), ("fit", fits)):
            if t not in have:
                res.add(t, FVC_MEASURED.name, d, f"FVC measurement without its {what} of the same stamp")
        u = unfolds.get(config)
        if u is None or _single(u["design_id"]) != d:
            res.add(t, FVC_MEASURED.name, d, f"FVC measurement of design {d} names no unfold of that design "
                                             f"(configuration stamped {config})")
            continue
        if not (np.array_equal(mrows["positioner_id"], u["positioner_id"])
                and np.array_equal(mrows["expected_alpha"], u["target_alpha"])
                and np.array_equal(mrows["expected_beta"], u["target_beta"])):
            res.add(t, FVC_MEASURED.name, d, f"FVC measurement expects other angles than the unfold stamped {config}")
        if ends.get(t) != move or int(moves[move]["config_stamp_ns"][0]) != config:
            res.add(t, FVC_MEASURED.name, d, f"FVC image stamped {t} is not of the end of the move stamped {move} "
                                             "of its configuration")
