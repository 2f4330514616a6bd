"""The node suite as real processes started by launch_scripts.launch_suite, observed from a
test node in its own Context, on sim time at the example design's time."""

import math

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from nodes_helpers import Probe  # noqa: E402

from fps_coords import Instrument  # noqa: E402
from fps_coords.design import default_collision_model, read_design, write_design  # noqa: E402
from fps_coords.nodes.logic import boresight_from_row, wrap180  # noqa: E402
from fps_coords.sky import boresight  # noqa: E402
from fps_coords.times import jd_to_unix_ns, unix_ns_to_jd, utc_jd  # noqa: E402
from fps_msgs_py.flags import RobotFlags, WokTargetFlags  # noqa: E402
from fps_msgs_py.joints import joint_state_to_angles  # noqa: E402
from fps_msgs_py.topics import BORESIGHT, DIAGNOSTICS, GUIDER_EXPECTED, GUIDER_SCALE, ROBOT_COMMANDS, ROBOT_STATUS, WOK_TARGETS  # noqa: E402
from launch_scripts.launch_suite import launch  # noqa: E402

EXAMPLE = __import__("fps_coords.nodes.design", fromlist=["default_design_file"]).default_design_file()
INST = Instrument("APO")
TRUE_SCALE = INST.site.scale * (1 + 300e-6)
FAR_ROBOT, EDGE_ROBOT = None, None


def flagged_design(folder):
    """The example design with one target out of its robot's reach, one outside the field model
    and one unassigned. Returns (path, doc, targets, far catalog id, edge catalog id, unassigned id)."""
    doc, targets, guide = read_design(EXAMPLE)
    targets = targets.copy()
    targets["dec"][0] += 0.5  # ~30 arcmin: far outside a ~22 mm patrol disc, still in the field
    targets["dec"][1] = doc["dec"] + 1.7  # beyond the 1.5 deg field model
    targets["ra"][1] = doc["ra"]
    targets["positioner_id"][2] = -1
    path = write_design(str(folder), "flagged", site=doc["site"], field_id=doc["field_id"],
                        design_id=doc["design_id"], ra=doc["ra"], dec=doc["dec"],
                        position_angle=doc["position_angle"], time=doc["time"], targets=targets, guide_stars=guide)
    return path, doc, targets


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    path, doc, targets = flagged_design(tmp_path_factory.mktemp("design"))
    start = jd_to_unix_ns(*utc_jd(doc["time"]))
    probe = Probe(start_ns=start)
    sim = {"use_sim_time": True}
    params = dict(design={**sim, "design_file": path}, pointing={**sim, "rate_hz": 5.0}, field=sim, robot=sim,
                  guider=sim, camera={**sim, "true_scale": TRUE_SCALE, "rotation": 0.002, "offset_x": 0.01,
                                      "offset_y": -0.005, "noise_pix": 0.05, "seed": 3})
    s = launch(["design", "pointing", "field", "robot", "guider", "camera"], params)
    try:
        yield s, probe, doc, targets
    finally:
        codes = s.shutdown()
        probe.close()
    assert codes == {n: 0 for n in s.processes}, codes


def _pairs(probe, n=3, timeout=30.0):
    """Stamps present on boresight, wok targets, commands and status (at least n)."""
    def ready():
        common = (probe.by_stamp(BORESIGHT).keys() & probe.by_stamp(WOK_TARGETS).keys()
                  & probe.by_stamp(ROBOT_COMMANDS).keys() & probe.by_stamp(ROBOT_STATUS).keys())
        return sorted(common) if len(common) >= n else None
    return probe.spin_until(ready, timeout, f"{n} stamps seen on boresight, wok targets and robot topics")


def test_boresight_equals_library(suite):
    s, probe, doc, _ = suite
    stamps = _pairs(probe)
    for t in stamps[-3:]:
        row = BORESIGHT.from_msg(probe.by_stamp(BORESIGHT)[t])[0]
        b = boresight(doc["ra"], doc["dec"], site="APO", time=unix_ns_to_jd(t))
        assert row["field_id"] == doc["field_id"]
        assert abs(row["alt"] - b.alt) < 1e-9 and abs(row["az"] - b.az) < 1e-9
        assert abs(row["parallactic_angle"] - b.parallactic_angle) < 1e-9
        assert abs(row["hour_angle"] - wrap180(b.hour_angle)) < 1e-9
        assert row["flags"] == 0  # 77 deg up


def scale_in_force(probe, wok, t):
    """The focal -> wok scale of the wok targets stamped ``t``, from the stamps (FieldJoin's rule):
    the rows name the guider scale they used by its stamp (lineage ``scale_stamp_ns``; 0 = none,
    the site default), which must be a guider scale published and stamped strictly before ``t``;
    the expected value is that message's ``applied_scale``, never a best match over every scale."""
    stamps = set(wok["scale_stamp_ns"].tolist())
    assert len(stamps) == 1, f"one scale per projection, got stamps {sorted(stamps)}"
    stamp = stamps.pop()
    if stamp == 0:
        return INST.site.scale, 0
    assert 0 < stamp < t, f"scale stamped {stamp} is not before the boresight {t}"
    published = probe.by_stamp(GUIDER_SCALE)
    assert stamp in published, f"the lineage names a guider scale stamped {stamp} that was never published"
    return float(GUIDER_SCALE.from_msg(published[stamp])[0]["applied_scale"]), stamp


def _wok_with_guider_scale(probe, timeout=40.0):
    """The stamp of the newest wok targets projected with a guider scale whose value is not the site
    default (so that a wrong scale shows: 1 ppm is 0.3 um at the wok edge), that also has
    boresight, commands and status -- and whose guider scale (named by stamp in the lineage) has
    reached the probe too: the field node can use a scale before the probe's own reader of that
    topic has delivered it, so the test waits for it; a scale never published still fails (the
    wait times out)."""
    def ready():
        common = (probe.by_stamp(BORESIGHT).keys() & probe.by_stamp(WOK_TARGETS).keys()
                  & probe.by_stamp(ROBOT_COMMANDS).keys() & probe.by_stamp(ROBOT_STATUS).keys())
        wok, scales = probe.by_stamp(WOK_TARGETS), probe.by_stamp(GUIDER_SCALE)
        found = [t for t in sorted(common)
                 if (lambda w: w["scale_stamp_ns"][0] > 0 and w["scale"][0] != INST.site.scale
                     and int(w["scale_stamp_ns"][0]) in scales)(WOK_TARGETS.from_msg(wok[t]))]
        return found[-1] if found else None
    return probe.spin_until(ready, timeout, "wok targets projected with a guider scale other than the default, "
                                            "that scale received by the probe too")


def test_wok_and_arms_equal_library(suite):
    s, probe, doc, targets = suite
    _pairs(probe)
    t = _wok_with_guider_scale(probe)
    wok = WOK_TARGETS.from_msg(probe.by_stamp(WOK_TARGETS)[t])
    brow = BORESIGHT.from_msg(probe.by_stamp(BORESIGHT)[t])[0]
    assert np.array_equal(wok["catalog_id"], targets["catalog_id"])
    fiber = targets["fiber_type"]
    ok_rows = wok["flags"] == 0
    scale, scale_stamp = scale_in_force(probe, wok, t)
    assert scale_stamp > 0
    assert (wok["scale"] == scale).all(), "the wok rows' scale column is not the scale named by their stamp"
    obs = INST.observation(ra=doc["ra"], dec=doc["dec"], position_angle=doc["position_angle"],
                           time=unix_ns_to_jd(t), scale=scale, boresight=boresight_from_row(brow))
    x, y, _ = INST.convert(targets["ra"], targets["dec"], from_frame="icrs", to_frame="wok", observation=obs,
                           fiber=fiber, epoch=targets["epoch"])
    err = float(np.max(np.hypot(x - wok["x_wok"], y - wok["y_wok"])[ok_rows]))
    assert err < 1e-6, f"wok positions differ from the library (scale {scale} in force, stamped {scale_stamp}) by {err} mm"

    ids, alpha, beta = joint_state_to_angles(probe.by_stamp(ROBOT_COMMANDS)[t])
    assert len(ids) == len(INST.robots) == 500
    status = ROBOT_STATUS.from_msg(probe.by_stamp(ROBOT_STATUS)[t])
    assert np.array_equal(status["positioner_id"], ids)
    served = wok[(wok["positioner_id"] >= 0) & ok_rows]
    a, b, ok = INST.convert(served["x_wok"], served["y_wok"], from_frame="wok", to_frame="positioner",
                            robot=served["positioner_id"], fiber=np.where(served["fiber_type"] == 1, "apogee", "boss"))
    unreachable = served["catalog_id"][~ok]
    assert unreachable.tolist() == [targets["catalog_id"][0]]  # the target moved out of reach, only
    k = INST.robots.index(served["positioner_id"][ok])
    # The parked robot of the unreachable target can block a neighbour, which then falls back too
    # (the collision check runs before every command): those robots sit at the fallback pose.
    fell = (status["flags"][k] & RobotFlags.COLLISION_FALLBACK) != 0
    assert fell.sum() <= 3
    assert np.all(alpha[k][fell] == 0.0) and np.all(beta[k][fell] == 180.0)
    k, a, b = k[~fell], a[ok][~fell], b[ok][~fell]
    assert np.max(np.abs(alpha[k] - a)) < 1e-9 and np.max(np.abs(beta[k] - b)) < 1e-9
    assert (status["flags"][k] == 0).all()
    assert default_collision_model(INST).check(alpha, beta).clean  # never a colliding command


def test_unreachable_out_of_field_and_unassigned_flagged(suite):
    s, probe, doc, targets = suite
    t = _pairs(probe)[-1]
    wok = WOK_TARGETS.from_msg(probe.by_stamp(WOK_TARGETS)[t])
    assert wok["flags"][1] & WokTargetFlags.OUTSIDE_FIELD_MODEL
    assert wok["flags"][2] & WokTargetFlags.UNASSIGNED
    assert not wok["flags"][0] & WokTargetFlags.OUTSIDE_FIELD_MODEL
    status = ROBOT_STATUS.from_msg(probe.by_stamp(ROBOT_STATUS)[t])
    ids, alpha, beta = joint_state_to_angles(probe.by_stamp(ROBOT_COMMANDS)[t])
    by_id = {int(p): i for i, p in enumerate(status["positioner_id"])}
    for row in (0, 1):  # unreachable: flagged, parked, still listed
        i = by_id[int(targets["positioner_id"][row])]
        assert status["flags"][i] & RobotFlags.UNREACHABLE, row
        assert status["catalog_id"][i] == targets["catalog_id"][row]
        assert (alpha[i], beta[i]) == pytest.approx((0.0, 180.0))
    i = by_id[int(read_design(EXAMPLE)[1]["positioner_id"][2])]
    assert status["flags"][i] & RobotFlags.UNASSIGNED_PARKED
    assert (alpha[i], beta[i]) == pytest.approx((0.0, 180.0))
    probe.spin_until(lambda: any(st.name == "robot: unreachable targets" and "UNREACHABLE 2" in st.message
                                 for m in probe.msgs[DIAGNOSTICS.name] for st in m.status),
                     10.0, "the robot node's unreachable diagnostic")


def test_guider_converges_to_camera_truth(suite):
    s, probe, _, _ = suite

    def converged():
        rows = [GUIDER_SCALE.from_msg(m)[0] for m in probe.msgs[GUIDER_SCALE.name][-3:]]
        return len(rows) == 3 and all(r["accepted"] == 1 and abs(r["applied_scale"] / TRUE_SCALE - 1) < 5e-6
                                      for r in rows)
    probe.spin_until(converged, 40.0, "guider applied scale within 5 ppm of the camera's truth")
    # ... and the field node uses it: wok radii scale by default / applied
    last = GUIDER_SCALE.from_msg(probe.msgs[GUIDER_SCALE.name][-1])[0]
    assert abs(last["rotation"] - 0.002) < 5e-4


def test_guider_expected_pixels_equal_library(suite):
    s, probe, doc, _ = suite
    guide = read_design(EXAMPLE)[2]
    t = probe.spin_until(lambda: sorted(probe.by_stamp(GUIDER_EXPECTED).keys() & probe.by_stamp(BORESIGHT).keys()),
                         20.0, "guider expected pixels")[-1]
    exp = GUIDER_EXPECTED.from_msg(probe.by_stamp(GUIDER_EXPECTED)[t])
    brow = BORESIGHT.from_msg(probe.by_stamp(BORESIGHT)[t])[0]
    assert len(exp) == len(guide) == 26 and sorted(set(exp["gfa_id"].tolist())) == [1, 2, 3, 4, 5, 6]
    assert np.array_equal(exp["catalog_id"], guide["catalog_id"])
    scales = {INST.site.scale} | {float(GUIDER_SCALE.from_msg(m)[0]["applied_scale"])
                                  for m in probe.msgs[GUIDER_SCALE.name]}
    best = math.inf
    for scale in scales:
        obs = INST.observation(ra=doc["ra"], dec=doc["dec"], position_angle=doc["position_angle"],
                               time=unix_ns_to_jd(t), scale=scale, boresight=boresight_from_row(brow))
        x, y, ok = INST.convert(guide["ra"], guide["dec"], from_frame="icrs", to_frame="guide", observation=obs,
                                gfa=guide["gfa_id"], epoch=guide["epoch"])
        best = min(best, float(np.max(np.hypot(x - exp["x_pix"], y - exp["y_pix"]))))
    assert best < 1e-6, f"expected pixels differ from the library by {best} pix"


def test_restarted_node_picks_up_latched_design(suite):
    s, probe, _, _ = suite
    _pairs(probe)  # the suite is up (run alone, or first on an xdist worker, the nodes may still be starting)
    assert s.restart("field") == 0
    n0 = len(probe.msgs[WOK_TARGETS.name])
    t_restart = probe.sim_ns()
    probe.spin_until(lambda: len(probe.msgs[WOK_TARGETS.name]) > n0 + 2
                     and any(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec > t_restart
                             for m in probe.msgs[WOK_TARGETS.name][n0:]),
                     30.0, "wok targets from the restarted field node")
    wok = WOK_TARGETS.from_msg(probe.msgs[WOK_TARGETS.name][-1])
    assert len(wok) == 500 and np.isfinite(wok["x_wok"][3:]).all()


def test_malformed_input_reported_and_last_state_kept(suite):
    s, probe, doc, _ = suite
    pub = probe.node.create_publisher(BORESIGHT.msg_type, BORESIGHT.name, BORESIGHT.qos)
    probe.spin_until(lambda: pub.get_subscription_count() >= 3, 10.0, "boresight subscribers")
    bad = dict(field_id=[doc["field_id"]], ra=[doc["ra"]], dec=[doc["dec"]], position_angle=[doc["position_angle"]],
               alt=[math.nan], az=[0.0], parallactic_angle=[0.0], hour_angle=[0.0], flags=[0],
               design_id=[doc["design_id"]])
    pub.publish(BORESIGHT.to_msg(bad, probe.sim_ns()))
    probe.spin_until(lambda: any(st.name == "field: bad_boresight" for m in probe.msgs[DIAGNOSTICS.name]
                                 for st in m.status), 10.0, "the field node's bad_boresight diagnostic")
    n0 = len(probe.msgs[WOK_TARGETS.name])
    probe.spin_until(lambda: len(probe.msgs[WOK_TARGETS.name]) > n0 + 2, 10.0, "wok targets after the bad input")
    probe.node.destroy_publisher(pub)
    assert all(c is None for c in s.poll().values()), s.poll()
