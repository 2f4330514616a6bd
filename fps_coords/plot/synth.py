"""A synthetic night log (MCAP, the suite's topics) for tests and benchmarks of the pictures.

Not the night simulator (:mod:`fps_coords.sim`): no nodes run. Each field is the shipped example
design shifted in right ascension so that it is observed at the hour angle it was designed for;
its wok targets and robot table are computed once by the node logic (FieldLogic, RobotLogic
with the robot node's collision model) and written at every cycle with that cycle's stamp.
Boresight (PointingLogic), guider scale (a known truth plus seeded noise, filtered like the
guider: at most ``max_step_ppm`` a cycle), expected / measured guide pixels and robot commands
are written every cycle. The truth goes into a metadata record ``truth`` (``time_s``, ``scale``:
JSON lists), the form :func:`fps_coords.plot.logdata.truth_from_metadata` reads.
"""

import json
import struct

import numpy as np

NS = 1_000_000_000


def _with_stamp(data, stamp_ns):
    """CDR bytes of a message whose first field is a Header/Time, with that stamp replaced."""
    out = bytearray(data)
    endian = "<" if out[1] & 1 else ">"
    sec, nsec = divmod(int(stamp_ns), NS)
    struct.pack_into(endian + "iI", out, 4, sec, nsec)
    return bytes(out)


def write_synthetic_night(path, *, start="2026-12-14T02:00:00", hours=10.0, rate_hz=1.0, n_fields=8,
                          truth_ppm=None, seed=0, unreachable=(), topics=None, design=None):
    """Write a synthetic APO night to ``path``; returns a dict with what was written: ``truth``
    (time_ns, scale), ``applied`` / ``measured`` (time_ns, scale), ``fields`` [(field_id, t0, t1)].

    ``truth_ppm(hours since start) -> ppm`` (default 300 ppm falling to 100 ppm); ``unreachable``:
    positioner ids whose targets are moved out of reach (flagged UNREACHABLE); ``topics``: the
    topic names to write (default all); ``design``: a design file (default the shipped example).
    """
    from rclpy.serialization import serialize_message

    from fps_msgs_py import topics as T
    from fps_msgs_py.joints import angles_to_joint_state

    from ..config import config_dir
    from ..design import default_collision_model
    from ..instrument import Instrument
    from ..log.msgdef import ros_type_name
    from ..log.qos import qos_to_dict
    from ..log.writer import LogWriter
    from ..nodes.logic import FieldLogic, PointingLogic, RobotLogic, design_columns, expected_guide_pixels
    from ..sky import boresight as sky_boresight
    from ..times import jd_to_unix_ns, unix_ns_to_jd, utc_jd

    design = design or str(config_dir() / "examples" / "apo_example.yaml")
    rng = np.random.default_rng(seed)
    fld, tcols, gcols = design_columns(design)
    inst = Instrument("APO")
    base = inst.site.scale
    truth_ppm = truth_ppm or (lambda h: 300.0 - 20.0 * np.asarray(h, float))
    t0 = jd_to_unix_ns(*utc_jd(start))
    n_cycles = int(round(hours * 3600 * rate_hz))
    dt = NS / rate_hz
    times = t0 + (np.arange(n_cycles) * dt).astype(np.int64)
    per = max(n_cycles // n_fields, 1)
    design_time = jd_to_unix_ns(fld["jd_start"], 0.0)
    ha0 = sky_boresight(fld["ra"], fld["dec"], site=inst.site, time=unix_ns_to_jd(design_time)).hour_angle
    wanted = set(topics) if topics is not None else None
    tops = [T.BORESIGHT, T.GUIDER_SCALE, T.ROBOT_STATUS, T.WOK_TARGETS, T.DESIGN_FIELD, T.GUIDER_EXPECTED,
            T.GUIDER_CENTROIDS, T.ROBOT_COMMANDS]
    tops = [t for t in tops if wanted is None or t.name in wanted]
    truth_t = t0 + np.arange(0, int(hours * 3600) + 61, 60) * NS
    truth_s = base * (1 + 1e-6 * truth_ppm((truth_t - t0) / 3600e9))
    meta = {"truth": {"time_s": json.dumps((truth_t / 1e9).tolist()), "scale": json.dumps(truth_s.tolist())},
            "night": {"site": "APO", "source": "fps_coords.plot.synth", "start": start, "hours": hours}}
    out = dict(truth=(truth_t, truth_s), applied=([], []), measured=([], []), fields=[])
    field_logic = FieldLogic(inst)
    robot_logic = RobotLogic(inst, collisions=default_collision_model(inst))
    pointing = PointingLogic(inst.site)
    applied = base * (1 + 1e-6 * truth_ppm(0.0)) - 200e-6 * base  # starts 200 ppm off
    with LogWriter(path, metadata=meta) as w:
        for t in tops:
            w.add_topic(t.name, ros_type_name(t.msg_type), qos_to_dict(t.qos))

        def put(topic, data, stamp):
            if wanted is None or topic.name in wanted:
                w.write(topic.name, data, log_time_ns=int(stamp))

        for k in range(n_fields):
            c0, c1 = k * per, (n_cycles if k == n_fields - 1 else (k + 1) * per)
            if c0 >= n_cycles:
                break
            fid = int(fld["field_id"]) * 1000 + k + 1
            mid = int(times[(c0 + c1) // 2])
            # same hour angle at mid-field as the design at its own time: shift ra (and targets) by the LST change
            ha_mid = sky_boresight(fld["ra"], fld["dec"], site=inst.site, time=unix_ns_to_jd(mid)).hour_angle
            dra = float(ha_mid - ha0)
            ra = (fld["ra"] + dra) % 360.0
            tk = dict(tcols)
            tk["ra"] = (np.asarray(tcols["ra"]) + dra) % 360.0
            bore = pointing.compute(field_id=fid, ra=ra, dec=fld["dec"], position_angle=fld["position_angle"],
                                    time_ns=mid, design_id=int(fld["design_id"]))
            wok = field_logic.compute(tk, bore, mid)
            for p in unreachable:
                m = wok["positioner_id"] == p
                wok["x_wok"][m] += 40.0
            status, _ = robot_logic.compute(wok)
            obs = field_logic.observation(bore, mid)
            gk = dict(gcols)
            gk["ra"] = (np.asarray(gcols["ra"]) + dra) % 360.0
            expected, on = expected_guide_pixels(inst, obs, gk)
            expected = {n: np.asarray(v)[on] for n, v in expected.items()}
            meas = dict(gfa_id=expected["gfa_id"], catalog_id=expected["catalog_id"],
                        x_pix=expected["x_pix"] + rng.normal(0, 0.05, len(expected["x_pix"])),
                        y_pix=expected["y_pix"] + rng.normal(0, 0.05, len(expected["y_pix"])),
                        flux=np.full(len(expected["x_pix"]), 1e4), design_id=expected["design_id"])
            fcols = {n: np.array([v]) for n, v in fld.items()}
            fcols["field_id"] = np.array([fid])
            fcols["ra"] = np.array([ra])
            put(T.DESIGN_FIELD, serialize_message(T.DESIGN_FIELD.to_msg(fcols, int(times[c0]))), times[c0])
            blobs = [
                (T.ROBOT_STATUS, serialize_message(T.ROBOT_STATUS.to_msg(status, mid))),
                (T.WOK_TARGETS, serialize_message(T.WOK_TARGETS.to_msg(wok, mid))),
                (T.ROBOT_COMMANDS, serialize_message(angles_to_joint_state(status["positioner_id"], status["alpha"],
                                                                          status["beta"], mid))),
                (T.GUIDER_EXPECTED, serialize_message(T.GUIDER_EXPECTED.to_msg(expected, mid))),
                (T.GUIDER_CENTROIDS, serialize_message(T.GUIDER_CENTROIDS.to_msg(meas, mid))),
            ]
            # field order in a cycle as the suite publishes: wok targets before the robot table
            blobs = [blobs[1], blobs[0]] + blobs[2:]
            # boresight on a 60 s grid, interpolated per cycle (the pictures need minutes, not seconds)
            grid = np.arange(times[c0], times[c1 - 1] + 60 * NS, 60 * NS)
            rows = [pointing.compute(field_id=fid, ra=ra, dec=fld["dec"], position_angle=fld["position_angle"],
                                     time_ns=int(g), design_id=int(fld["design_id"])) for g in grid]
            cols = {n: np.array([r[n] for r in rows], float) for n in ("alt", "az", "parallactic_angle", "hour_angle")}
            brow = dict(rows[0])
            bore_blob = serialize_message(T.BORESIGHT.to_msg({n: np.array([v]) for n, v in brow.items()}, mid))
            for c in range(c0, c1):
                t = int(times[c])
                brow.update({n: float(np.interp(t, grid, cols[n])) for n in cols})
                put(T.BORESIGHT, serialize_message(T.BORESIGHT.to_msg({n: np.array([v]) for n, v in brow.items()}, t))
                    if wanted is None or T.BORESIGHT.name in wanted else bore_blob, t)
                true = float(np.interp(t, truth_t, truth_s))
                measured = true * (1 + 1e-6 * rng.normal(0, 5.0))
                step = 100e-6 * applied
                applied += float(np.clip(measured - applied, -step, step))
                out["applied"][0].append(t), out["applied"][1].append(applied)
                out["measured"][0].append(t), out["measured"][1].append(measured)
                srow = dict(field_id=fid, scale=measured, rotation=0.0, offset_x=0.0, offset_y=0.0, rms=0.003,
                            n_stars=len(expected["gfa_id"]), accepted=1, applied_scale=applied,
                            design_id=int(fld["design_id"]), exposure_ns=t)
                put(T.GUIDER_SCALE, serialize_message(T.GUIDER_SCALE.to_msg({n: np.array([v]) for n, v in srow.items()}, t)), t)
                for topic, blob in blobs:
                    put(topic, _with_stamp(blob, t), t)
            out["fields"].append((fid, int(times[c0]), int(times[c1 - 1])))
    out["applied"] = tuple(np.asarray(v) for v in out["applied"])
    out["measured"] = tuple(np.asarray(v) for v in out["measured"])
    return out
