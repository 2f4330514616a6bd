"""Night plans without ROS: shipped plans load and cover the night, bad plans fail before anything
starts with a PlanError naming the field and the problem, truth model, summary helpers."""

import os

import numpy as np
import pytest

from fps_coords import FPSError
from fps_coords.design import read_design, write_design
from fps_coords.nodes.design import default_design_file
from fps_coords.sim import PlanError, converged_after, load_plan
from fps_coords.sim.truth import NS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLANS = os.path.join(ROOT, "config", "plans")
SHORT = """
name: t
site: {site}
night: {{start: "2026-12-14T04:00:00", end: "2026-12-14T05:00:00"}}
fields:
  - {{name: a, field_id: 1, ra: {ra}, dec: {dec}, start: next, exposure_s: 60, n_exposures: 2, design: {design}}}
"""


def write(tmp_path, text, name="plan.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("name, hours, nfields", [("apo_2026-12-14.yaml", 9.9, 10), ("lco_2026-12-14.yaml", 7.9, 8)])
def test_shipped_full_nights_observe_every_field_near_transit(name, hours, nfields):
    plan = load_plan(os.path.join(PLANS, name))
    slots = plan.schedule()
    assert len(slots) == nfields and not any(s.skipped for s in slots)
    assert (slots[-1].end_ns - slots[0].start_ns) / 3.6e12 >= hours
    for s in slots:
        assert s.n_exposures == 4 and plan.altitude(s.field, (s.start_ns + s.end_ns) // 2) > 55.0
        assert s.start_ns % plan.period_ns == 0


def test_short_plan_and_generated_designs(tmp_path):
    plan = load_plan(os.path.join(PLANS, "short_apo.yaml"))
    slots = plan.prepare_designs(plan.schedule(), str(tmp_path))
    assert [s.n_exposures for s in slots] == [2, 2]
    doc, targets, guide = read_design(slots[0].design_file)
    assert doc["field_id"] == 9001 and len(targets) == 500 and len(guide) >= 20
    again = plan.prepare_designs(plan.schedule(), str(tmp_path / "again"))  # seeded: the same design
    assert np.array_equal(read_design(again[0].design_file)[1], targets)


def test_unknown_site(tmp_path):
    with pytest.raises(PlanError, match="site: .*'Paranal'"):
        load_plan(write(tmp_path, SHORT.format(site="Paranal", ra=37, dec=25, design="generate")))


def test_malformed_yaml(tmp_path):
    with pytest.raises(PlanError, match="not valid YAML"):
        load_plan(write(tmp_path, "site: APO\nfields: [ {name: a, ra: 3\n"))
    with pytest.raises(PlanError, match=r"field 'a'.*unknown key.*'exposure'"):
        load_plan(write(tmp_path, SHORT.format(site="APO", ra=37, dec=25, design="generate")
                        .replace("exposure_s", "exposure")))
    with pytest.raises(PlanError, match=r"field 'a': dec 95 is outside"):
        load_plan(write(tmp_path, SHORT.format(site="APO", ra=37, dec=95, design="generate")))


def test_field_below_the_horizon_all_night(tmp_path):
    with pytest.raises(PlanError, match=r"field 'a' \(ra 37, dec -80\): below the horizon all night"):
        load_plan(write(tmp_path, SHORT.format(site="APO", ra=37, dec=-80, design="generate")))
    with pytest.raises(PlanError, match=r"field 'a' .*below the altitude limit all night"):
        load_plan(write(tmp_path, SHORT.format(site="APO", ra=37, dec=-40, design="generate")))  # peaks at ~17 deg


def test_missing_design_file(tmp_path):
    with pytest.raises(PlanError, match=r"field 'a': design file .*nowhere.yaml' does not exist"):
        load_plan(write(tmp_path, SHORT.format(site="APO", ra=37, dec=25, design="nowhere.yaml")))


def test_design_file_used_and_checked(tmp_path):
    doc, targets, guide = read_design(default_design_file())
    write_design(str(tmp_path), "d", site="APO", field_id=1, design_id=7, ra=doc["ra"], dec=doc["dec"],
                 position_angle=doc["position_angle"], time=doc["time"], targets=targets, guide_stars=guide)
    plan = load_plan(write(tmp_path, SHORT.format(site="APO", ra=35, dec=20, design="d.yaml")))
    assert plan.fields[0].field_id == 1 and plan.fields[0].design == str(tmp_path / "d.yaml")
    with pytest.raises(PlanError, match=r"field 'a': design file .* is for site APO, the plan for LCO"):
        load_plan(write(tmp_path, SHORT.format(site="LCO", ra=35, dec=20, design="d.yaml")))


def test_fixed_window_below_limit_fails_but_next_field_is_skipped(tmp_path):
    # ra 150 dec 20 rises above 30 deg only at ~08:30 UTC at APO
    fixed = SHORT.format(site="APO", ra=150, dec=20, design="generate").replace(
        "end: \"2026-12-14T05:00:00\"", "end: \"2026-12-14T11:00:00\"").replace("start: next", "start: '2026-12-14T04:00:00'")
    with pytest.raises(PlanError, match=r"field 'a': not risen .* for its whole window"):
        load_plan(write(tmp_path, fixed)).schedule()
    two = SHORT.format(site="APO", ra=37, dec=25, design="generate").replace(
        "end: \"2026-12-14T05:00:00\"", "end: \"2026-12-14T11:00:00\"") + \
        "  - {name: b, field_id: 2, ra: 150, dec: 20, exposure_s: 60, n_exposures: 2}\n" + \
        "  - {name: c, field_id: 3, ra: 40, dec: 25, exposure_s: 36000, n_exposures: 1}\n"
    slots = load_plan(write(tmp_path, two)).schedule()
    assert not slots[0].skipped
    assert slots[1].skipped and slots[1].reason.startswith("not risen") and "above it from" in slots[1].reason
    assert slots[2].skipped and slots[2].reason.startswith("past dawn")
    assert issubclass(PlanError, FPSError)


def test_truth_model_thermal_and_table():
    plan = load_plan(os.path.join(PLANS, "apo_2026-12-14.yaml"))
    tr, w = plan.truth, plan.weather
    t0, t1 = plan.night_start_ns, plan.night_end_ns
    assert tr.scale(t0) / tr.base - 1 == pytest.approx(300e-6, abs=1e-12)
    assert w.temperature(t1) < w.temperature(t0) - 5  # cooling through the night
    mid = (t0 + t1) // 2
    expect = 300 + 15.0 * (w.temperature(mid) - w.temperature(t0))
    assert (tr.scale(mid) / tr.base - 1) * 1e6 == pytest.approx(expect, abs=0.01)
    cam = tr.camera_parameters()
    assert len(cam["truth_time_s"]) == len(cam["truth_scale"]) > 600
    assert np.all(np.diff(cam["truth_time_s"]) == 60.0) and cam["truth_time_s"][0] * NS < t0


def test_converged_after():
    assert converged_after(np.array([300, 200, 100, 4, -3, 2])) == 3
    assert converged_after(np.array([300, 4, 6, 1])) == 3
    assert converged_after(np.array([300, 4, 6])) is None
    assert converged_after(np.array([])) is None


def test_fvc_plan_key(tmp_path):
    """``fvc``: on by default when the robots move, off with them; on without moves, an unknown
    key or a bad value is a PlanError naming it."""
    base = SHORT.format(site="APO", ra=37.0, dec=25.0, design="generate")
    plan = load_plan(write(tmp_path, base))
    assert plan.robots.moves and plan.fvc.on and plan.fvc.max_images == 2 and plan.fvc.target_p90_um == 30.0
    assert plan.fvc.seed == plan.truth.seed and plan.fvc.turbulence_um == 0.0
    plan = load_plan(write(tmp_path, base + "robots: {moves: false}\n", "nomoves.yaml"))
    assert not plan.fvc.on
    plan = load_plan(write(tmp_path, base + "fvc: {turbulence_um: 5, max_images: 3, seed: 4}\n", "turb.yaml"))
    assert plan.fvc.on and plan.fvc.turbulence_um == 5.0 and plan.fvc.max_images == 3 and plan.fvc.seed == 4
    for extra, msg in (("robots: {moves: false}\nfvc: {enabled: true}\n", "fvc: enabled needs robot moves"),
                       ("fvc: {exposure: 5}\n", "exposure"),
                       ("fvc: {max_images: 0}\n", "max_images"),
                       ("fvc: {enabled: 1}\n", "enabled must be true or false"),
                       ("fvc: [1]\n", "fvc must be a mapping")):
        with pytest.raises(PlanError, match=msg):
            load_plan(write(tmp_path, base + extra, "bad.yaml"))
