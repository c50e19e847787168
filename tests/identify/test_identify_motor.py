"""Motor identification of seed App. A.1 (eq. A.1) on synthetic noisy traces, and the CLI."""

import json

import numpy as np
import pytest

from aaubot.cli import main
from aaubot.errors import ConfigError
from aaubot.identify.motor import (
    PARAMETER_NAMES,
    SEED_APP_A1_ESTIMATES,
    TRACE_COLUMNS,
    ArmMotorParameters,
    escalating_pulse_train,
    identify_motor,
    read_trace,
    simulate_angle,
    synthetic_trace,
)

# (name, true parameters, gear ratio, K_t): the seed's arm estimates (App. A.1.2) and two
# made-up motors on other joints' gears/constants (Tables 5.1, 5.2).
CASES = [
    ("seed_arm", SEED_APP_A1_ESTIMATES, 111.0, 53.8e-3),
    ("hip_150W", ArmMotorParameters(30e-6, 60e-3, 10e-3, 100e-6), 257.0, 60.3e-3),
    ("yaw_90W_low_friction", ArmMotorParameters(8e-6, 20e-3, 30e-3, 20e-6), 250.0, 62.2e-3),
]


def _trace(params, gear, kt, seed):
    # pulses bracket the current at which the motor breaks away against friction + load
    i_break = (params.coulomb_friction_nm + params.load_constant_nm) / kt
    amps = tuple(i_break * np.linspace(0.6, 1.8, 7))
    rng = np.random.default_rng(seed)
    # encoder 500 lines x 4 (2000 counts/rev), 0.02 rad Gaussian angle noise, 2 % current
    # ripple the motor really gets, 1 mA recording noise on the current
    return synthetic_trace(params, gear, kt, angle_noise_rad=0.02, current_ripple_a=0.02 *
                           i_break, current_noise_a=1e-3, encoder_counts_per_rev=2000, rng=rng,
                           amplitudes_a=amps)


@pytest.mark.parametrize("name,params,gear,kt", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("seed", [0, 1])
def test_recovers_parameters_within_5_percent(name, params, gear, kt, seed):
    trace = _trace(params, gear, kt, seed)
    res = identify_motor(trace, gear, kt)
    rel = res.estimate.as_array() / params.as_array() - 1
    # the acceptance bound: 5 % on every parameter from a noisy trace
    assert np.all(np.abs(rel) < 0.05), dict(zip(PARAMETER_NAMES, rel, strict=True))
    # the fit explains the trace: the noise floor is ~1e-6 of the angle variance here
    assert res.normalized_mse < 1e-3
    assert np.all(np.isfinite(res.std.as_array())) and np.all(res.std.as_array() > 0)


def test_noise_free_trace_is_recovered_to_solver_precision():
    p = SEED_APP_A1_ESTIMATES
    trace = synthetic_trace(p, substeps=4)
    res = identify_motor(trace, 111.0, 53.8e-3, substeps=4)
    # same model and step as generated: only solver tolerance (xtol 1e-10) remains
    np.testing.assert_allclose(res.estimate.as_array(), p.as_array(), rtol=1e-6)
    assert res.normalized_mse < 1e-12


def test_pulse_train_escalates_and_alternates():
    t, i = escalating_pulse_train(0.01, amplitudes_a=(0.5, 1.0, 1.5), pulse_s=0.2, pause_s=0.1,
                                  lead_s=0.1)
    assert t[-1] == pytest.approx(0.1 + 3 * 0.3)
    assert i[t < 0.1 - 1e-9].max() == 0
    peaks = [i[(t >= 0.1 + k * 0.3) & (t < 0.3 + k * 0.3 - 1e-9)] for k in range(3)]
    assert [float(p[0]) for p in peaks] == [0.5, -1.0, 1.5]
    assert all(np.all(p == p[0]) and p.size == 20 for p in peaks)


def test_model_holds_below_breakaway():
    # |K_t i| < tau_c and no gravity load at theta = 0: the shaft must not move (eq. A.1 with
    # the sticking branch of eq. 5.4)
    t = np.arange(200) * 0.004
    i = np.full(200, 0.9 * SEED_APP_A1_ESTIMATES.coulomb_friction_nm / 53.8e-3)
    th = simulate_angle(SEED_APP_A1_ESTIMATES, t, i, 111.0, 53.8e-3)
    assert np.all(th == 0.0)


def _write(path, header, rows):
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(map(str, r)) for r in rows))
    return path


def test_cli_json(tmp_path, capsys):
    trace = _trace(*CASES[0][1:], seed=5)
    path = tmp_path / "trace.csv"
    trace.to_csv(path)
    assert main(["identify", "motor", str(path), "--gear", "111", "--kt", "0.0538",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for key in ("inertia_kg_m2", "coulomb_friction_nm", "load_constant_nm",
                "viscous_friction_nm_s_per_rad", "normalized_mse"):
        assert key in doc
    assert doc["coulomb_friction_nm"] == pytest.approx(48.76e-3, rel=0.05)  # issue's 5 % bound


@pytest.mark.parametrize("kind,match", [
    ("missing_column", "missing column.*motor_angle_rad"),
    ("non_monotonic", "not strictly increasing at sample 10"),
    ("nan", "current_a has a non-finite value.*sample 7"),
    ("short", "too short: 10 samples"),
    ("text", "line 4: not a number"),
    ("empty", "empty file"),
])
def test_bad_traces_give_clear_errors(tmp_path, capsys, kind, match):
    n = 10 if kind == "short" else 100
    rows = [[0.004 * k, 1.0, 0.01 * k] for k in range(n)]
    header = list(TRACE_COLUMNS)
    if kind == "missing_column":
        header = header[:2]
        rows = [r[:2] for r in rows]
    elif kind == "non_monotonic":
        rows[10][0] = rows[9][0]
    elif kind == "nan":
        rows[7][1] = "nan"
    elif kind == "text":
        rows[2][2] = "abc"
    path = tmp_path / "bad.csv"
    if kind == "empty":
        path.write_text("")
    else:
        _write(path, header, rows)
    with pytest.raises(ConfigError, match=match):
        read_trace(path)
    assert main(["identify", "motor", str(path), "--json"]) == 2
    assert "error" in capsys.readouterr().err


def test_cli_missing_file(capsys):
    assert main(["identify", "motor", "/nonexistent/trace.csv"]) == 2
    assert "does not exist" in capsys.readouterr().err
