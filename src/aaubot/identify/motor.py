"""Motor parameter identification on a recorded trace (seed App. A.1, the SENSTOOLS step).

Model (seed eq. A.1), motor side, the amplifier in current mode::

    J theta'' = K_t i - mu theta' - tau_c sign(theta') - T_l sin(theta / G)

theta is the motor angle (0 = arm hanging down), G the gear ratio and K_t the torque
constant (both known); J, tau_c, T_l = m l g / G and mu are estimated.  The Coulomb term
acts against the motion and holds the shaft while |K_t i - T_l sin(theta/G)| <= tau_c
(seed eq. 5.4 with tau_s = 0, as in 5.3.7: stiction was not identifiable); the model is
simulated with the stick-exact backward-Euler step of :mod:`aaubot.dynamics.motor` with the
measured current held between samples (the seed feeds the measured current to the model).

Estimation is output error, as SENSTOOLS does it: minimise sum_k (theta_k - theta_sim,k)^2
over (J, tau_c, T_l, mu) by nonlinear least squares (scipy ``least_squares``, trust region
reflective, parameters >= 0).  The starting point comes from an equation-error linear
least squares on Savitzky-Golay derivatives of the measured angle (eq. A.1 is linear in the
parameters once theta, theta', theta'' are known), so no hand tuning is needed.

Reported: the estimates, the normalised mean squared error
NMSE = sum (theta - theta_sim)^2 / sum (theta - mean theta)^2 (the seed quotes 12.1 %), and
the parameter standard deviations sqrt(diag(s^2 (S^T S)^-1)) from the sensitivity matrix S
at the optimum with s^2 = SSR / (N - 4) (the usual asymptotic covariance; it assumes white
measurement noise and says nothing about model error).

Input: the seed's escalating pulse-train current (Fig. A.2) is :func:`escalating_pulse_train`.
"""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

from aaubot.dynamics.motor import stick_slip_velocity
from aaubot.errors import ConfigError

TRACE_COLUMNS = ("time_s", "current_a", "motor_angle_rad")
MIN_SAMPLES = 50
PARAMETER_NAMES = ("inertia_kg_m2", "coulomb_friction_nm", "load_constant_nm",
                   "viscous_friction_nm_s_per_rad")


@dataclass(frozen=True)
class ArmMotorParameters:
    """The four unknowns of eq. A.1 (SI units, motor side)."""

    inertia_kg_m2: float  # J
    coulomb_friction_nm: float  # tau_c
    load_constant_nm: float  # T_l = m l g / G
    viscous_friction_nm_s_per_rad: float  # mu

    def as_array(self) -> np.ndarray:
        return np.array([self.inertia_kg_m2, self.coulomb_friction_nm, self.load_constant_nm,
                         self.viscous_friction_nm_s_per_rad])

    @classmethod
    def from_array(cls, x) -> ArmMotorParameters:
        return cls(*(float(v) for v in x))


SEED_APP_A1_ESTIMATES = ArmMotorParameters(12.15e-6, 48.76e-3, 21.40e-3, 52.42e-6)
"""The seed's SENSTOOLS result for the left arm (App. A.1.2); J read as kg m^2 (the seed
writes kg/cm^2, deviation Y4)."""
SEED_ARM_GEAR_RATIO = 111.0  # App. A.1.1 (Table 5.2, joint 19)
SEED_ARM_TORQUE_CONSTANT_NM_PER_A = 53.8e-3  # App. A.1.1 (Table 5.1, 60 W)


@dataclass(frozen=True)
class MotorTrace:
    """A recorded trace: sample times (s, strictly increasing), measured motor current (A)
    and motor angle (rad)."""

    time_s: np.ndarray
    current_a: np.ndarray
    motor_angle_rad: np.ndarray

    def __post_init__(self) -> None:
        validate_trace(self.time_s, self.current_a, self.motor_angle_rad)

    def to_csv(self, path: str | Path) -> None:
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(TRACE_COLUMNS)
            for row in zip(self.time_s, self.current_a, self.motor_angle_rad, strict=True):
                w.writerow([repr(float(v)) for v in row])


def validate_trace(t, i, theta, source: str = "trace") -> None:
    """Raise ConfigError naming what is wrong with a trace."""
    t, i, theta = (np.asarray(a, dtype=float) for a in (t, i, theta))
    if not (t.ndim == i.ndim == theta.ndim == 1 and t.shape == i.shape == theta.shape):
        raise ConfigError(f"{source}: time, current and angle must be 1-D of equal length, got "
                          f"shapes {t.shape}, {i.shape}, {theta.shape}")
    if t.size < MIN_SAMPLES:
        raise ConfigError(f"{source}: too short: {t.size} samples, need at least {MIN_SAMPLES}")
    for name, a in zip(TRACE_COLUMNS, (t, i, theta), strict=True):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ConfigError(f"{source}: column {name} has a non-finite value (NaN/inf) at "
                              f"sample {int(bad[0])} ({bad.size} in all)")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = int(bad[0])
        raise ConfigError(f"{source}: time_s is not strictly increasing at sample {k + 1} "
                          f"({t[k]!r} -> {t[k + 1]!r})")


def read_trace(path: str | Path) -> MotorTrace:
    """Read a CSV trace with the header ``time_s,current_a,motor_angle_rad``."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"trace file {str(path)!r} does not exist")
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ConfigError(f"{path}: empty file, expected the header "
                              f"{','.join(TRACE_COLUMNS)}") from None
        missing = [c for c in TRACE_COLUMNS if c not in header]
        if missing:
            raise ConfigError(f"{path}: missing column(s) {', '.join(missing)}; the header must "
                              f"contain {','.join(TRACE_COLUMNS)} (got {','.join(header)})")
        cols = [header.index(c) for c in TRACE_COLUMNS]
        rows = []
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            try:
                rows.append([float(row[c]) for c in cols])
            except (ValueError, IndexError):
                raise ConfigError(f"{path}: line {line_no}: not a number in one of "
                                  f"{','.join(TRACE_COLUMNS)}: {row!r}") from None
    data = np.array(rows, dtype=float).reshape(-1, 3)
    validate_trace(data[:, 0], data[:, 1], data[:, 2], source=str(path))
    return MotorTrace(data[:, 0], data[:, 1], data[:, 2])


def escalating_pulse_train(sample_time_s: float = 0.004,
                           amplitudes_a=(0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6),
                           pulse_s: float = 0.3, pause_s: float = 0.3,
                           alternate: bool = True, lead_s: float = 0.2
                           ) -> tuple[np.ndarray, np.ndarray]:
    """The escalating pulse-train current command of seed Fig. A.2.

    Returns (time_s, current_a): ``lead_s`` of zero current, then for each amplitude a
    pulse of ``pulse_s`` followed by ``pause_s`` at zero; with ``alternate`` the pulses
    alternate in sign so the arm swings back and forth instead of running into its stop.
    The default amplitudes bracket the ~0.75 A at which the seed's arm starts to move
    (App. A.1.1)."""
    if not (sample_time_s > 0 and pulse_s > 0 and pause_s >= 0 and lead_s >= 0):
        raise ConfigError("pulse train: times must be positive")
    amps = [float(a) for a in amplitudes_a]
    if not amps:
        raise ConfigError("pulse train: give at least one amplitude")
    period = pulse_s + pause_s
    total = lead_s + period * len(amps)
    n = int(round(total / sample_time_s)) + 1
    t = np.arange(n) * sample_time_s
    i = np.zeros(n)
    for k, a in enumerate(amps):
        start = lead_s + k * period
        on = (t >= start - 1e-12) & (t < start + pulse_s - 1e-12)
        i[on] = a * (-1.0 if alternate and k % 2 else 1.0)
    return t, i


def simulate_angle(params: ArmMotorParameters | np.ndarray, time_s: np.ndarray,
                   current_a: np.ndarray, gear_ratio: float, torque_constant_nm_per_a: float,
                   theta0_rad: float = 0.0, omega0_rad_s: float = 0.0,
                   substeps: int = 4) -> np.ndarray:
    """Motor angle of eq. A.1 at the sample times, current held (ZOH) between samples,
    ``substeps`` backward-Euler stick-slip steps per sample interval."""
    J, tau_c, T_l, mu = (params.as_array() if isinstance(params, ArmMotorParameters)
                         else np.asarray(params, float))
    J, tau_c, T_l, mu = float(J), float(tau_c), float(T_l), float(mu)
    if not J > 0:
        raise ConfigError(f"inertia must be > 0, got {J!r}")
    t = np.asarray(time_s, float)
    tau_m = torque_constant_nm_per_a * np.asarray(current_a, float)
    G = float(gear_ratio)
    out = np.empty_like(t)
    th, w = float(theta0_rad), float(omega0_rad_s)
    out[0] = th
    sin = math.sin
    step = stick_slip_velocity
    for k in range(1, t.size):
        h = (t[k] - t[k - 1]) / substeps
        tm = tau_m[k - 1]
        for _ in range(substeps):
            w = step(w, tm - T_l * sin(th / G), h, J, mu, tau_c, 0.0)[0]
            th += h * w
        out[k] = th
    return out


@dataclass(frozen=True)
class MotorIdentification:
    """Result of :func:`identify_motor`."""

    estimate: ArmMotorParameters
    std: ArmMotorParameters  # one standard deviation of each estimate
    initial: ArmMotorParameters
    normalized_mse: float
    n_samples: int
    gear_ratio: float
    torque_constant_nm_per_a: float
    success: bool
    message: str
    n_function_evals: int

    def to_json(self) -> dict:
        doc = dict(asdict(self.estimate))
        doc["normalized_mse"] = self.normalized_mse
        doc["std"] = asdict(self.std)
        doc["relative_std"] = {k: (v / e if e else None) for (k, v), e in
                               zip(asdict(self.std).items(), self.estimate.as_array(),
                                   strict=True)}
        doc["initial"] = asdict(self.initial)
        doc.update(n_samples=self.n_samples, gear_ratio=self.gear_ratio,
                   torque_constant_nm_per_a=self.torque_constant_nm_per_a,
                   converged=self.success, solver_message=self.message,
                   n_function_evals=self.n_function_evals)
        return doc


def equation_error_estimate(trace: MotorTrace, gear_ratio: float,
                            torque_constant_nm_per_a: float) -> ArmMotorParameters:
    """Linear least-squares start for eq. A.1 from filtered derivatives (sliding samples).

    K_t i = [theta'', theta', sign(theta'), sin(theta/G)] . [J, mu, tau_c, T_l]"""
    t, th = trace.time_s, trace.motor_angle_rad
    dt = float(np.median(np.diff(t)))
    n = th.size
    win = max(7, min(n // 4 * 2 + 1, int(round(0.06 / dt)) // 2 * 2 + 1))
    win = min(win, n - 1 if n % 2 == 0 else n)
    w = savgol_filter(th, win, 3, deriv=1, delta=dt)
    a = savgol_filter(th, win, 3, deriv=2, delta=dt)
    moving = np.abs(w) > 0.1 * max(np.max(np.abs(w)), 1e-12)
    # keep the samples away from the stick/slip edges, where the filter smears
    if moving.sum() < 10:
        raise ConfigError("trace: the motor hardly moves; the identification needs motion "
                          "(use an escalating pulse train, seed Fig. A.2)")
    A = np.column_stack([a, w, np.sign(w), np.sin(th / gear_ratio)])[moving]
    b = (torque_constant_nm_per_a * trace.current_a)[moving]
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    J, mu, tau_c, T_l = x
    # fall back to physically meaningful magnitudes where the linear fit is not
    J = J if J > 0 else 1e-5
    mu = mu if mu > 0 else 1e-5
    tau_c = tau_c if tau_c > 0 else 0.5 * float(np.max(np.abs(b)))
    T_l = abs(T_l)
    return ArmMotorParameters(float(J), float(tau_c), float(T_l), float(mu))


def normalized_mse(measured: np.ndarray, simulated: np.ndarray) -> float:
    """sum (y - y_sim)^2 / sum (y - mean y)^2."""
    y = np.asarray(measured, float)
    den = float(np.sum((y - y.mean()) ** 2))
    if den == 0:
        raise ConfigError("trace: the measured angle is constant; nothing to fit")
    return float(np.sum((y - simulated) ** 2) / den)


def identify_motor(trace: MotorTrace, gear_ratio: float, torque_constant_nm_per_a: float,
                   initial: ArmMotorParameters | None = None, substeps: int = 4,
                   max_nfev: int = 200) -> MotorIdentification:
    """Estimate J, tau_c, T_l, mu of eq. A.1 from a trace (seed App. A.1), output error."""
    if not gear_ratio > 0:
        raise ConfigError(f"gear ratio must be > 0, got {gear_ratio!r}")
    if not torque_constant_nm_per_a > 0:
        raise ConfigError(f"torque constant must be > 0 N m/A, got {torque_constant_nm_per_a!r}")
    t, i, y = trace.time_s, trace.current_a, trace.motor_angle_rad
    start = initial or equation_error_estimate(trace, gear_ratio, torque_constant_nm_per_a)
    x0 = start.as_array()
    scale = np.maximum(np.abs(x0), 1e-9)
    # initial angle: the mean of the first samples (noise), initial rate zero (at rest)
    th0 = float(np.mean(y[: max(1, min(5, y.size // 10))]))

    def residual(z: np.ndarray) -> np.ndarray:
        x = z * scale
        if x[0] <= 0:
            return np.full(y.size, 1e6)
        return simulate_angle(x, t, i, gear_ratio, torque_constant_nm_per_a, th0, 0.0,
                              substeps) - y

    lower = np.array([1e-12, 0.0, 0.0, 0.0]) / scale
    res = least_squares(residual, x0 / scale, bounds=(lower, np.inf), method="trf",
                        x_scale=1.0, diff_step=1e-6, max_nfev=max_nfev, xtol=1e-10,
                        ftol=1e-10, gtol=1e-10)
    x = res.x * scale
    r = res.fun
    n, p = y.size, x.size
    s2 = float(r @ r) / max(n - p, 1)
    S = res.jac * (1.0 / scale)[None, :]  # sensitivities wrt the physical parameters
    try:
        cov = s2 * np.linalg.inv(S.T @ S)
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        std = np.full(p, np.inf)
    sim = r + y
    return MotorIdentification(ArmMotorParameters.from_array(x),
                               ArmMotorParameters.from_array(std), start,
                               normalized_mse(y, sim), int(n), float(gear_ratio),
                               float(torque_constant_nm_per_a), bool(res.success),
                               str(res.message), int(res.nfev))


def synthetic_trace(params: ArmMotorParameters, gear_ratio: float = SEED_ARM_GEAR_RATIO,
                    torque_constant_nm_per_a: float = SEED_ARM_TORQUE_CONSTANT_NM_PER_A,
                    sample_time_s: float = 0.004, angle_noise_rad: float = 0.0,
                    current_ripple_a: float = 0.0, current_noise_a: float = 0.0,
                    encoder_counts_per_rev: int | None = None,
                    rng: np.random.Generator | None = None, substeps: int = 16,
                    **pulse_kw) -> MotorTrace:
    """A simulated App. A.1 experiment: the pulse train (Fig. A.2, ``pulse_kw``) through
    eq. A.1 on a fine step (``substeps`` per sample).

    Noise (seeded ``rng``): ``current_ripple_a`` is current-loop ripple that the motor
    really gets and the amplifier records; ``current_noise_a`` is recording noise only (an
    errors-in-variables disturbance the output-error fit cannot remove); the angle gets
    Gaussian noise ``angle_noise_rad`` and is then quantised to the encoder resolution."""
    t, i_cmd = escalating_pulse_train(sample_time_s, **pulse_kw)
    if (angle_noise_rad or current_noise_a or current_ripple_a) and rng is None:
        raise ConfigError("synthetic_trace: pass a seeded rng to add noise")
    i_true = i_cmd + (rng.normal(0.0, current_ripple_a, t.size) if current_ripple_a else 0.0)
    theta = simulate_angle(params, t, i_true, gear_ratio, torque_constant_nm_per_a,
                           substeps=substeps)
    if angle_noise_rad:
        theta = theta + rng.normal(0.0, angle_noise_rad, theta.size)
    if encoder_counts_per_rev:
        q = 2 * math.pi / encoder_counts_per_rev
        theta = np.round(theta / q) * q
    i_meas = i_true + (rng.normal(0.0, current_noise_a, t.size) if current_noise_a else 0.0)
    return MotorTrace(t, i_meas, theta)


__all__ = ["PARAMETER_NAMES", "SEED_APP_A1_ESTIMATES", "TRACE_COLUMNS", "ArmMotorParameters",
           "MotorIdentification", "MotorTrace", "escalating_pulse_train", "identify_motor",
           "normalized_mse", "read_trace", "simulate_angle", "synthetic_trace",
           "validate_trace"]
