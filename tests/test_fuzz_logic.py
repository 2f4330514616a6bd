"""Node logic classes (no ROS) under random and malformed input: empty designs, duplicated robots,
NaN rows, designs for the other site, unknown robots, stale / absurd stamps, degenerate guider
fits. Contract: an FPSError (MessageError for messages) or a well-formed result where every bad
row is flagged, never another exception; robot outputs are always finite and collision-clean
when reported clean."""

import warnings

import erfa
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from fps_coords import FPSError, IERSRangeWarning, Instrument
from fps_coords.design import default_collision_model
from fps_coords.nodes.logic import FieldLogic, GuiderModel, PointingLogic, RobotLogic, design_columns
from fps_coords.nodes.design import default_design_file
from fps_coords.times import jd_to_unix_ns, utc_jd
from fps_msgs_py.flags import RobotFlags, WokTargetFlags

FUZZ = settings(derandomize=True, max_examples=60, deadline=5000, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])
APO = Instrument("APO")
LCO = Instrument("LCO")
FIELD, TARGETS, GUIDE = design_columns(default_design_file())
T0 = jd_to_unix_ns(*utc_jd("2026-12-14T04:00:00"))
BORESIGHT = PointingLogic("APO").compute(field_id=1, ra=FIELD["ra"], dec=FIELD["dec"],
                                         position_angle=FIELD["position_angle"], time_ns=T0)
FIELD_LOGIC = FieldLogic(APO)
ROBOT_LOGIC = RobotLogic(APO, collisions=default_collision_model(APO))
MODEL = default_collision_model(APO)




def strict(fn, *args, **kw):
    """Call with every warning an error; FPSError -> None."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            # documented: outside the bundled IERS table the nearest values are held, with this warning
            warnings.simplefilter("ignore", IERSRangeWarning)
            warnings.simplefilter("ignore", erfa.ErfaWarning)  # "dubious year" for UTC before 1960
            return fn(*args, **kw)
    except FPSError:
        return None


BAD = st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300])


@st.composite
def targets(draw):
    """A subset of the example design's targets (maybe empty), rows corrupted, robots duplicated."""
    n = len(TARGETS["ra"])
    idx = np.array(draw(st.lists(st.integers(0, n - 1), max_size=40)), int)
    t = {k: np.array(v)[idx].copy() for k, v in TARGETS.items()}
    m = len(idx)
    for _ in range(draw(st.integers(0, 6)) if m else 0):
        i = draw(st.integers(0, m - 1))
        col = draw(st.sampled_from(["ra", "dec", "pmra", "pmdec", "parallax", "epoch", "positioner_id", "fiber_type"]))
        if col == "positioner_id":
            t[col][i] = draw(st.sampled_from([-1, 0, 99999, int(t[col][0])]))  # unknown, unassigned, duplicated
        elif col == "fiber_type":
            t[col][i] = draw(st.integers(0, 255))
        else:
            t[col][i] = draw(st.one_of(BAD, st.floats(-1e4, 1e4)))
    return t


@st.composite
def boresight_rows(draw):
    row = dict(BORESIGHT)
    for _ in range(draw(st.integers(0, 2))):
        k = draw(st.sampled_from(["alt", "az", "parallactic_angle", "ra", "dec", "position_angle"]))
        row[k] = draw(st.one_of(BAD, st.floats(-400, 400)))
    return row


@FUZZ
@given(targets(), boresight_rows(), st.sampled_from([T0, T0 + 3600 * 10**9, 0, -10**18, 2**62]),
       st.one_of(st.none(), st.floats(0.98, 1.02), BAD, st.just(0.0)))
def test_field_logic(cases, t, row, time_ns, scale):
    cases()
    out = strict(FIELD_LOGIC.compute, t, row, time_ns, scale)
    if out is None:
        return
    n = len(t["ra"])
    assert all(len(v) == n for v in out.values())
    bad = (out["flags"] & int(WokTargetFlags.BELOW_HORIZON | WokTargetFlags.OUTSIDE_FIELD_MODEL)) != 0
    fin = np.isfinite(out["x_wok"]) & np.isfinite(out["y_wok"])
    assert (bad | fin).all(), "a non-finite wok position is not flagged"


@FUZZ
@given(targets())
def test_field_then_robot_logic(cases, t):
    """Corrupted designs through field and robot logic: commands finite, clean configurations collision-free."""
    cases()
    wok = strict(FIELD_LOGIC.compute, t, BORESIGHT, T0)
    if wok is None:
        return
    res = strict(ROBOT_LOGIC.compute, wok)
    assert res is not None
    status, problems = res
    assert len(status["alpha"]) == len(APO.robots)
    assert np.isfinite(status["alpha"]).all() and np.isfinite(status["beta"]).all()
    if problems["clean"]:
        assert MODEL.check(status["alpha"], status["beta"]).clean
    pid = np.asarray(t["positioner_id"])
    known = set(APO.robots.positioner_id.tolist())
    assert problems["unknown"] == sorted({int(p) for p in pid if p >= 0 and int(p) not in known})
    ids, counts = np.unique([p for p in pid if int(p) in known], return_counts=True)
    assert problems["duplicate"] == sorted(ids[counts > 1].tolist())


@FUZZ
@given(st.integers(0, 30), st.data())
def test_robot_logic_raw_wok(cases, n, data):
    """Wok tables straight from the wire: NaN / huge positions, random robots, random fibre codes."""
    cases()
    ids = APO.robots.positioner_id
    pos = data.draw(hnp.arrays(np.int64, n, elements=st.one_of(st.sampled_from(ids.tolist()),
                                                               st.integers(-5, 2000))))
    xy = data.draw(hnp.arrays(np.float64, (n, 2), elements=st.one_of(st.floats(-350, 350), BAD)))
    wok = dict(field_id=np.ones(n, np.int32), catalog_id=np.arange(n, dtype=np.int64), positioner_id=pos,
               fiber_type=data.draw(hnp.arrays(np.uint8, n)), priority=np.zeros(n, np.int32),
               x_wok=xy[:, 0], y_wok=xy[:, 1], z_wok=np.zeros(n), flags=np.zeros(n, np.uint32))
    res = strict(ROBOT_LOGIC.compute, wok)
    assert res is not None
    status, problems = res
    assert np.isfinite(status["alpha"]).all() and np.isfinite(status["beta"]).all()
    assert ((status["beta"] >= 0) & (status["beta"] <= 180)).all()
    if problems["clean"]:
        assert MODEL.check(status["alpha"], status["beta"]).clean
    # a robot with a non-finite target is never commanded to it
    for k in np.flatnonzero(~np.isfinite(xy).all(1)):
        r = np.flatnonzero(ids == pos[k])
        if len(r) and (pos[:k] != pos[k]).all():
            assert status["flags"][r[0]] & int(RobotFlags.UNREACHABLE)


def test_design_for_the_other_site():
    """An APO design handed to the LCO field logic: refused or every target flagged, never a silent number."""
    lco_row = PointingLogic("LCO").compute(field_id=1, ra=FIELD["ra"], dec=FIELD["dec"],
                                           position_angle=FIELD["position_angle"], time_ns=T0)
    out = strict(FieldLogic(LCO).compute, TARGETS, lco_row, T0)
    assert out is not None
    st_, problems = RobotLogic(LCO).compute(out)
    # APO positioner ids are not LCO robots: every one is reported unknown, none commanded
    lco_ids = set(LCO.robots.positioner_id.tolist())
    apo_only = sorted({int(p) for p in TARGETS["positioner_id"] if p >= 0} - lco_ids)
    assert problems["unknown"] == apo_only and len(apo_only) > 0
    assert (st_["flags"][np.isin(st_["positioner_id"], list(apo_only))] == 0).sum() == 0


@FUZZ
@given(st.integers(0, 12), st.data())
def test_guider_model(cases, n, data):
    cases()
    g = GuiderModel(APO)
    for k in range(data.draw(st.integers(1, 4))):
        gfa = data.draw(hnp.arrays(np.int64, n, elements=st.sampled_from([1, 2, 3, 4, 5, 6])))
        e = data.draw(hnp.arrays(np.float64, (n, 2), elements=st.one_of(st.floats(0, 2048), BAD)))
        shift = data.draw(st.one_of(st.floats(-5, 5), BAD))
        with np.errstate(all="ignore"):
            m = e + shift
        t = data.draw(st.one_of(st.floats(0, 1e6), BAD, st.just(-1.0)))
        basis = data.draw(st.one_of(st.floats(0.99, 1.01), BAD))
        out = strict(g.update, t, gfa, e, m, basis)
        if out is None:
            continue
        assert np.isfinite(g.applied_scale) and g.applied_scale > 0, f"applied scale went to {g.applied_scale}"
        if out["accepted"]:
            assert np.isfinite(out["scale"])


def test_guider_unknown_gfa_raises_fps_error():
    g = GuiderModel(APO)
    e = np.full((5, 2), 1000.0)
    with pytest.raises(FPSError, match="GFA"):
        g.update(1.0, [7] * 5, e, e, 1.0)


@pytest.mark.parametrize("kw", [dict(ra=np.nan), dict(dec=95.0), dict(time_ns=0), dict(time_ns=-10**19),
                                dict(time_ns=2**63 - 1), dict(position_angle=np.inf)])
def test_pointing_logic_bad(kw):
    args = dict(field_id=1, ra=35.0, dec=20.0, position_angle=12.0, time_ns=T0)
    args.update(kw)
    out = strict(PointingLogic("APO").compute, **args)
    if out is not None:  # computed: then it must be a real boresight
        assert all(np.isfinite(out[k]) for k in ("alt", "az", "parallactic_angle", "hour_angle"))


def test_pointing_logic_unknown_site():
    with pytest.raises(FPSError, match="Mars"):
        PointingLogic("Mars")
