"""Metrology loading: real rows of both sites, and malformed files named by file, row and column."""

import shutil

import numpy as np
import pytest

import fps_coords as fc
from fps_coords.calibration import load_metrology
from fps_coords.config import config_dir


def test_real_rows_both_sites():
    apo = load_metrology("APO")
    assert len(apo.robots) == 500 and apo.robots.has_apogee.sum() == 298
    i = apo.robots.index("R+7C7")
    assert apo.robots.positioner_id[i] == 16
    assert apo.robots.alpha_length[i] == 7.363654137219877
    assert tuple(apo.robots.fibers["boss"][i]) == (14.95398677115498, -0.3566896891881774)
    lco = load_metrology("LCO")
    j = lco.robots.index(1157)
    assert lco.robots.hole_id[j] == "R+10C1"
    assert lco.robots.alpha_offset[j] == 1.3521004323666876
    g = lco.gfas
    assert g.gfa_id.tolist() == [1, 2, 3, 4, 5, 6]
    assert tuple(g.origin[g.index(5)]) == (0.2768130426788202, -328.4209807330313)
    assert len(apo.fiducials.xy) == 60
    assert apo.focal_models["gfa"].radius == 9164 and lco.focal_models["apogee"].b == 7912


def test_loaded_on_demand_and_cached():
    assert load_metrology("APO") is load_metrology("apo")


def test_unknown_robot_and_gfa():
    inst = fc.Instrument("APO")
    with pytest.raises(fc.ConfigurationError, match="unknown robot 99999"):
        inst.robots.index([3, 99999])
    with pytest.raises(fc.ConfigurationError, match="unknown GFA 7"):
        inst.gfas.index(7)


def _copy_config(tmp_path):
    dst = tmp_path / "config"
    shutil.copytree(config_dir(), dst)
    return dst


def _edit(path, old, new):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def test_malformed_value_names_file_row_column(tmp_path):
    cfg = _copy_config(tmp_path)
    _edit(cfg / "apo" / "positionerTable.csv", "7.363654137219877", "seven")
    with pytest.raises(fc.CalibrationError, match=r"positionerTable.csv, row 2, column 'alphaArmLen'"):
        load_metrology("APO", config=cfg)


def test_missing_column_and_file(tmp_path):
    cfg = _copy_config(tmp_path)
    _edit(cfg / "lco" / "gfaCoords.csv", ",ix,", ",i_x,")
    with pytest.raises(fc.CalibrationError, match=r"gfaCoords.csv, column 'ix'"):
        load_metrology("LCO", config=cfg)
    (cfg / "apo" / "fiducialCoords.csv").unlink()
    with pytest.raises(fc.CalibrationError, match="fiducialCoords.csv"):
        load_metrology("APO", config=cfg)


def test_metrology_of_the_other_site_is_refused(tmp_path):
    cfg = _copy_config(tmp_path)
    with pytest.raises(fc.CalibrationError, match="expected 'APO'"):
        load_metrology("APO", folder=cfg / "lco", config=cfg)


def test_truncated_row_and_duplicate_robot(tmp_path):
    cfg = _copy_config(tmp_path)
    p = cfg / "apo" / "positionerTable.csv"
    lines = p.read_text().splitlines()
    p.write_text("\n".join(lines[:5] + [lines[5].rsplit(",", 3)[0]] + lines[6:]) + "\n")
    with pytest.raises(fc.CalibrationError, match="row 5"):
        load_metrology("APO", config=cfg)
    lines2 = list(lines)
    lines2[3] = lines2[3].replace(",R+12C6,", ",R+7C7,")
    p.write_text("\n".join(lines2) + "\n")
    with pytest.raises(fc.CalibrationError, match="duplicate holeID"):
        load_metrology("APO", config=cfg)


def test_missing_focal_model_row(tmp_path):
    cfg = _copy_config(tmp_path)
    p = cfg / "apo" / "focalPlaneModel.csv"
    p.write_text("\n".join(ln for ln in p.read_text().splitlines() if not ln.startswith("field,APO,Apogee")) + "\n")
    with pytest.raises(fc.CalibrationError, match="no 'field' row for waveCat 'Apogee'"):
        load_metrology("APO", config=cfg)


def test_unit_vectors_checked(tmp_path):
    cfg = _copy_config(tmp_path)
    _edit(cfg / "apo" / "gfaCoords.csv", "0.9999793167584708,0.0064316448333083", "0.8,0.0064316448333083")
    with pytest.raises(fc.CalibrationError, match="not a unit vector"):
        load_metrology("APO", config=cfg)
    assert np.isfinite(load_metrology("APO").gfas.origin).all()
