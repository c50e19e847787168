"""`aaubot calibrate fts` on good and bad CSV files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aaubot.cli import main
from aaubot.platform.calibration import CSV_COLUMNS, fit_calibration, read_rig_csv


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def rig_csv(tmp_path, capsys):
    path = tmp_path / "rig.csv"
    code, out, _ = run(capsys, "calibrate", "fts", "--generate-rig", str(path), "--json")
    assert code == 0
    return path, json.loads(out)


def test_generate_then_calibrate(rig_csv, capsys, tmp_path):
    path, generated = rig_csv
    assert generated["rows"] == 24 and path.read_text().splitlines()[0] == ",".join(CSV_COLUMNS)
    test_path = tmp_path / "test.csv"
    assert run(capsys, "calibrate", "fts", "--generate-rig", str(test_path), "--rig-cases",
               "h2")[0] == 0
    code, out, err = run(capsys, "calibrate", "fts", str(path), "--json", "--test",
                         str(test_path))
    assert code == 0, err
    doc = json.loads(out)
    assert np.shape(doc["matrix"]) == (6, 6) and np.shape(doc["offset"]) == (6,)
    assert set(doc["rms_error_percent"]) == {"fx", "fy", "fz", "mx", "my", "mz"}
    assert doc["test_rows"] == 4 and set(doc["test_rms_error_percent"]) == set(
        doc["rms_error_percent"])
    # the CLI prints exactly what the library computes from the same file
    fit = fit_calibration(*read_rig_csv(path))
    np.testing.assert_array_equal(doc["matrix"], fit.calibration.matrix)
    assert doc["rms_error_percent"] == fit.rms_error_percent
    # and recovers the synthetic sensor written by --generate-rig: predicted loads at the
    # Table 3.1 scale agree to 0.1 % of full scale (noise 8 counts / sqrt(2001) per row
    # gives ~1e-3 % here; the margin is the parameter error on an extrapolated load)
    true_m = np.array(generated["true_calibration"]["matrix"])
    probe = np.linalg.solve(true_m, [1000.0, 1000.0, 2000.0, 200.0, 230.0, 30.0])
    err = (np.array(doc["matrix"]) - true_m) @ probe + np.array(doc["offset"]) - \
        np.array(generated["true_calibration"]["offset"])
    assert np.all(np.abs(err) <= 1e-3 * np.array([1000, 1000, 2000, 200, 230, 30]))


def test_text_output_and_no_offset(rig_csv, capsys):
    path, _ = rig_csv
    code, out, _ = run(capsys, "calibrate", "fts", str(path))
    assert code == 0 and "RMS error" in out and "fz:" in out
    code, out, _ = run(capsys, "calibrate", "fts", str(path), "--json", "--no-offset")
    doc = json.loads(out)
    assert doc["offset_term"] is False and doc["offset"] == [0.0] * 6


def write(tmp_path, header: str, rows: list[str]):
    path = tmp_path / "bad.csv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def test_missing_column(tmp_path, capsys):
    header = ",".join(c for c in CSV_COLUMNS if c != "vs2")
    code, _, err = run(capsys, "calibrate", "fts", str(write(tmp_path, header, [])))
    assert code == 2 and "missing column(s) vs2" in err and "Traceback" not in err


def test_nan_and_text_cells(rig_csv, tmp_path, capsys):
    path, _ = rig_csv
    lines = path.read_text().splitlines()
    cells = lines[3].split(",")
    cells[7] = "nan"
    bad = write(tmp_path, lines[0], [*lines[1:3], ",".join(cells), *lines[4:]])
    code, _, err = run(capsys, "calibrate", "fts", str(bad))
    assert code == 2 and ":4: column vs1 is nan" in err
    cells[7] = "abc"
    bad = write(tmp_path, lines[0], [*lines[1:3], ",".join(cells), *lines[4:]])
    code, _, err = run(capsys, "calibrate", "fts", str(bad))
    assert code == 2 and "'abc', not a number" in err


def test_too_few_rows(rig_csv, tmp_path, capsys):
    path, _ = rig_csv
    lines = path.read_text().splitlines()
    code, _, err = run(capsys, "calibrate", "fts", str(write(tmp_path, lines[0], lines[1:6])))
    assert code == 2 and "5 rows are too few" in err


def test_rank_deficient_loading(rig_csv, tmp_path, capsys):
    path, _ = rig_csv
    lines = path.read_text().splitlines()
    # keep only M2 and M5 (theta_z = 0): rows 5-8 and 17-20 of the 24
    rows = lines[5:9] + lines[17:21]
    code, _, err = run(capsys, "calibrate", "fts", str(write(tmp_path, lines[0], rows)))
    assert code == 2 and "does not excite" in err and "fy (constant over all rows)" in err


def test_argument_errors(tmp_path, capsys):
    code, _, err = run(capsys, "calibrate", "fts")
    assert code == 2 and "either DATA.csv" in err
    code, _, err = run(capsys, "calibrate", "fts", str(tmp_path / "none.csv"))
    assert code == 2 and "cannot read" in err
    code, _, err = run(capsys, "calibrate", "fts", "--generate-rig", str(tmp_path / "x.csv"),
                       "--noise-counts", "-1")
    assert code == 2 and "--noise-counts" in err
