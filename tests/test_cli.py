"""fps-coords command line: a real conversion of the shipped design, stages, and clear errors."""

import csv
import subprocess
import sys

import numpy as np

from fps_coords import Instrument
from fps_coords.cli import main
from fps_coords.config import config_dir

EXAMPLE = config_dir() / "examples" / "apo_example_targets.csv"
FIELD = ["--site", "APO", "--time", "2026-12-14T04:00:00", "--field-ra", "35", "--field-dec", "20",
         "--position-angle", "12"]


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_convert_shipped_targets_to_positioner_matches_library(tmp_path):
    out = tmp_path / "out.csv"
    assert main(["convert", str(EXAMPLE), *FIELD, "--from", "icrs", "--to", "positioner", "--stages",
                 "-o", str(out)]) == 0
    rows = _rows(out)
    assert len(rows) == 500
    assert {"alt", "phi", "x_focal", "x_wok", "x_tangent", "alpha", "beta", "ok_wok", "ok"} <= set(rows[0])
    inst = Instrument("APO")
    obs = inst.observation(ra=35, dec=20, position_angle=12, time="2026-12-14T04:00:00")
    ra = np.array([float(r["ra"]) for r in rows])
    dec = np.array([float(r["dec"]) for r in rows])
    pid = np.array([int(r["positioner_id"]) for r in rows])
    fib = np.array([r["fiber_type"] for r in rows])
    a, b, ok = inst.convert(ra, dec, from_frame="icrs", to_frame="positioner", observation=obs, robot=pid,
                            fiber=fib, epoch=2016.0)
    assert ok.all() and all(r["ok"] == "1" for r in rows)
    np.testing.assert_allclose([float(r["alpha"]) for r in rows], a, atol=1e-12, rtol=0)
    np.testing.assert_allclose([float(r["beta"]) for r in rows], b, atol=1e-12, rtol=0)


def test_convert_back_from_positioner(tmp_path):
    out = tmp_path / "pos.csv"
    main(["convert", str(EXAMPLE), *FIELD, "--from", "icrs", "--to", "positioner", "-o", str(out)])
    back = tmp_path / "back.csv"
    assert main(["convert", str(out), *FIELD, "--from", "positioner", "--to", "icrs", "-o", str(back)]) == 0
    rows = _rows(back)
    d = max(abs(float(r["ra_out"]) - float(r["ra"])) for r in rows)
    assert d < 1e-6  # deg; epoch column carried through


def test_missing_column_is_named(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("ra,declination\n1,2\n")
    assert main(["convert", str(bad), *FIELD, "--from", "icrs", "--to", "wok"]) == 2
    assert "no column 'dec'" in capsys.readouterr().err


def test_bad_value_is_named_with_line(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("x_wok,y_wok,positioner_id\n1,2,3\n1,abc,3\n")
    assert main(["convert", str(bad), "--site", "APO", "--from", "wok", "--to", "positioner"]) == 2
    err = capsys.readouterr().err
    assert "line 3" in err and "'y_wok'" in err and "'abc'" in err


def test_unknown_robot_and_site(tmp_path, capsys):
    f = tmp_path / "t.csv"
    f.write_text("x_wok,y_wok,positioner_id\n1,2,99999\n")
    assert main(["convert", str(f), "--site", "APO", "--from", "wok", "--to", "positioner"]) == 2
    assert "unknown robot 99999" in capsys.readouterr().err
    assert main(["convert", str(f), "--site", "XYZ", "--from", "wok", "--to", "positioner"]) == 2
    assert "unknown site" in capsys.readouterr().err


def test_design_command_writes_a_reachable_design(tmp_path):
    from fps_coords.design import read_design

    assert main(["design", "--site", "LCO", "--field-ra", "80", "--field-dec", "-40", "--time",
                 "2026-12-14T05:00:00", "--fill", "0.5", "--seed", "2", "--name", "f", "-o", str(tmp_path)]) == 0
    doc, targets, guide = read_design(tmp_path / "f.yaml")
    assert doc["site"] == "LCO" and len(targets) == 250 and len(guide) > 0
    assert len(np.unique(targets["positioner_id"])) == 250


def test_console_script_runs():
    res = subprocess.run([sys.executable, "-m", "fps_coords.cli", "--version"], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0 and "fps_coords" in res.stdout
