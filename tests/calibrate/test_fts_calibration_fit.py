"""FTS least-squares calibration (seed 3.6.4, eq. 3.8, App. H) against a known sensor."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from aaubot.platform.calibration import (
    SEED_EQ_3_9_PRINTED_ROWS,
    TABLE_H1_CASES,
    TABLE_H2_CASES,
    WRENCH_AXES,
    CalibrationDataError,
    FtsCalibration,
    LoadingCase,
    ThreeBeamSensor,
    fit_calibration,
    generate_rig_data,
    read_rig_csv,
    rig_wrench,
    write_rig_csv,
)

NOISE = 8.0        # counts RMS per amplifier sample
SAMPLES = 2001     # samples averaged per rig row (App. H.1)


@pytest.fixture(scope="module")
def truth() -> FtsCalibration:
    return ThreeBeamSensor(seed=5).calibration()


def row_sigma_counts() -> float:
    # one row is the mean of SAMPLES rounded samples: variance (noise^2 + 1/12) / SAMPLES
    return math.sqrt((NOISE ** 2 + 1 / 12) / SAMPLES)


def test_tables_h1_h2_loading_cases():
    assert [c.name for c in TABLE_H1_CASES] == ["M1", "M2", "M3", "M4", "M5", "M6"]
    assert [(c.theta_y_deg, c.theta_z_deg) for c in TABLE_H1_CASES] == [
        (15.9688, 40.0), (15.9688, 0.0), (15.9688, -40.0),
        (30.1204, 40.0), (30.1204, 0.0), (30.1204, -40.0)]
    assert all(c.masses_kg == (5.0, 15.0, 25.0, 35.0) for c in TABLE_H1_CASES)
    assert TABLE_H2_CASES[0].masses_kg == (10.0, 20.0, 30.0, 40.0)
    assert TABLE_H2_CASES[0].theta_y_deg == 30.1204 and TABLE_H2_CASES[0].theta_z_deg == -40.0


def test_rig_wrench_geometry():
    for case in TABLE_H1_CASES:
        w = rig_wrench(case, 25.0)
        force, moment = w[:3], w[3:]
        assert np.linalg.norm(force) == pytest.approx(25.0 * 9.81, rel=1e-12)
        # the wire is tilted theta_y from the sensor's -z axis
        tilt = math.degrees(math.acos(-force[2] / np.linalg.norm(force)))
        assert tilt == pytest.approx(case.theta_y_deg, abs=1e-9)
        assert float(moment @ force) == pytest.approx(0.0, abs=1e-9)   # M = p x F is normal to F
        np.testing.assert_allclose(moment, np.cross(case.attachment_m, force), atol=1e-12)


def test_three_beam_statics():
    sensor = ThreeBeamSensor()
    a = sensor.beam_statics()
    beam_forces = np.linalg.solve(a, [0, 0, -300.0, 0, 0, 0])
    # a pure vertical load spreads equally over the three vertical beam forces
    np.testing.assert_allclose(beam_forces[1::2], [-100.0] * 3, atol=1e-9)
    np.testing.assert_allclose(beam_forces[0::2], 0.0, atol=1e-9)
    beam_forces = np.linalg.solve(a, [0, 0, 0, 0, 0, 3 * sensor.beam_radius_m])
    np.testing.assert_allclose(beam_forces[0::2], [1.0] * 3, atol=1e-9)   # Mz: tangential


def test_noise_free_recovery_is_exact(truth):
    data = generate_rig_data(truth, TABLE_H1_CASES, np.random.default_rng(0),
                             noise_counts_rms=0.0, samples_per_point=1, quantise=False)
    fit = fit_calibration(data.wrench, data.counts)
    np.testing.assert_allclose(fit.calibration.matrix, truth.matrix, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(fit.calibration.offset, truth.offset, atol=1e-7)
    assert max(fit.rms_error_percent.values()) < 1e-8


def test_noisy_recovery_within_its_standard_errors(truth):
    rng = np.random.default_rng(42)
    data = generate_rig_data(truth, TABLE_H1_CASES, rng, noise_counts_rms=NOISE,
                             samples_per_point=SAMPLES)
    fit = fit_calibration(data.wrench, data.counts)
    # Noise sits in the regressor V; to first order it acts as load noise
    # sigma_i = sigma_V * |row i of C|.  OLS covariance of axis i's parameters:
    # sigma_i^2 (A^T A)^-1 with A = [V 1].  Each of the 42 parameters must lie within
    # 5 standard errors (two-sided probability 6e-7 each).
    a = np.column_stack([data.counts, np.ones(len(data.counts))])
    cov_unit = np.linalg.inv(a.T @ a)
    sigma_axis = row_sigma_counts() * np.linalg.norm(truth.matrix, axis=1)
    est = np.column_stack([fit.calibration.matrix, fit.calibration.offset])
    ref = np.column_stack([truth.matrix, truth.offset])
    se = sigma_axis[:, None] * np.sqrt(np.diag(cov_unit))[None, :]
    assert np.all(np.abs(est - ref) <= 5 * se), np.max(np.abs(est - ref) / se)
    # residual RMS: n * rms^2 / sigma^2 ~ chi^2(n - 7); two-sided 99.9 % interval per axis
    n = len(data.counts)
    stat = n * fit.residual_rms ** 2 / sigma_axis ** 2
    assert np.all(stat >= chi2.ppf(0.0005, n - 7)) and np.all(stat <= chi2.ppf(0.9995, n - 7))


def test_leaving_out_the_offset_term_gives_the_seeds_fz_offset_error(truth):
    # the seed's eq. 3.8 has no offset term; the bridges' zero offsets (400 counts RMS here)
    # then appear as a load bias (App. H.2: 50 N on Fz, 16.7 % RMS).
    rng = np.random.default_rng(7)
    data = generate_rig_data(truth, TABLE_H1_CASES, rng, noise_counts_rms=NOISE)
    with_offset = fit_calibration(data.wrench, data.counts)
    without = fit_calibration(data.wrench, data.counts, with_offset=False)
    assert not without.with_offset and np.all(without.calibration.offset == 0.0)
    noise_level = row_sigma_counts() * np.linalg.norm(truth.matrix, axis=1)
    # with the offset the residual is at the noise level (chi^2 bound above, 3x margin);
    # without it the Fz residual is bias-dominated: at least 100x the noise level
    assert np.all(with_offset.residual_rms <= 3 * noise_level)
    assert without.residual_rms[2] >= 100 * noise_level[2]


def test_test_loads_of_table_h2(truth):
    rng = np.random.default_rng(9)
    cal = fit_calibration(*_rig(truth, TABLE_H1_CASES, rng)).calibration
    test_w, test_v = _rig(truth, TABLE_H2_CASES, rng)
    err = cal.wrench_from_counts(test_v) - test_w
    # prediction error on new rows: noise of those rows plus the parameter error; bound
    # each by 5 sigma of the row noise times sqrt(2) for the parameter contribution
    sigma_axis = row_sigma_counts() * np.linalg.norm(truth.matrix, axis=1)
    assert np.all(np.abs(err) <= 5 * math.sqrt(2) * sigma_axis)


def _rig(truth, cases, rng):
    d = generate_rig_data(truth, cases, rng, noise_counts_rms=NOISE, samples_per_point=SAMPLES)
    return d.wrench, d.counts


def test_unexcited_mz_is_named(truth):
    # the seed's first rig: the wire at the beam axis (no stick) never loads Mz
    cases = [LoadingCase(c.name, 0.0, c.theta_y_deg, c.theta_z_deg, c.masses_kg,
                         (0.0, 0.0, -0.25)) for c in TABLE_H1_CASES]
    data = generate_rig_data(truth, cases, np.random.default_rng(1))
    with pytest.raises(CalibrationDataError, match=r"does not excite 3 of the 6") as info:
        fit_calibration(data.wrench, data.counts)
    message = str(info.value)
    assert "mz (constant over all rows)" in message
    # with p = (0, 0, -h), M = p x F = (h Fy, -h Fx, 0): fx + my/h and fy - mx/h stay 0,
    # h = 0.25 m -> coefficients 1/h = 4
    assert "fx and my only change together (fx + 4*my = const" in message
    assert "fy and mx only change together (fy - 4*mx = const" in message


def test_constant_load_axis_is_named(truth):
    cases = [c for c in TABLE_H1_CASES if c.theta_z_deg == 0.0]   # M2, M5: Fy = 0 throughout
    data = generate_rig_data(truth, cases, np.random.default_rng(2))
    with pytest.raises(CalibrationDataError, match="does not excite"):
        fit_calibration(data.wrench, data.counts)


def test_input_errors(truth):
    data = generate_rig_data(truth, TABLE_H1_CASES, np.random.default_rng(3))
    w, v = data.wrench.copy(), data.counts.copy()
    v[4, 3] = np.nan
    with pytest.raises(CalibrationDataError, match=r"vs2 in data row 5"):
        fit_calibration(w, v)
    with pytest.raises(CalibrationDataError, match="7 rows are too few"):
        fit_calibration(data.wrench[:7], data.counts[:7])
    v = data.counts.copy()
    v[:, 5] = 123.0
    with pytest.raises(CalibrationDataError, match="vs3 never changes"):
        fit_calibration(data.wrench, v)
    with pytest.raises(CalibrationDataError, match=r"\(N, 6\)"):
        fit_calibration(data.wrench[:, :5], data.counts)


def test_csv_round_trip(tmp_path, truth):
    data = generate_rig_data(truth, TABLE_H1_CASES, np.random.default_rng(4))
    path = tmp_path / "rig.csv"
    write_rig_csv(path, data.wrench, data.counts)
    w, v = read_rig_csv(path)
    np.testing.assert_array_equal(w, data.wrench)   # repr() floats round-trip exactly
    np.testing.assert_array_equal(v, data.counts)


def test_inverse_calibration_round_trip(truth):
    w = np.array([[10.0, -20.0, -300.0, 5.0, -7.0, 0.5], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    np.testing.assert_allclose(truth.wrench_from_counts(truth.counts_from_wrench(w)), w,
                               atol=1e-9)


def test_seed_matrix_is_kept_as_printed_only():
    # eq. 3.9 / H.2 print 5 rows for the 6 loads (SEED-NOTES); nothing completes it
    assert SEED_EQ_3_9_PRINTED_ROWS.shape == (5, 6)
    assert len(WRENCH_AXES) == 6
    with pytest.raises(ValueError, match=r"\(6, 6\)"):
        FtsCalibration(SEED_EQ_3_9_PRINTED_ROWS, np.zeros(6))
