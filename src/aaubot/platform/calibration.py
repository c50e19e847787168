"""Six-axis FTS calibration by least squares (seed 3.6.4, eq. 3.4-3.8, App. H).

The model is affine: ``m = C V + c0`` with the load vector (eq. 3.7)
``m = [Fx Fy Fz Mx My Mz]`` (N, N m, sensor frame) and the bridge vector (eq. 3.6)
``V = [vb1 vs1 vb2 vs2 vb3 vs3]`` in amplifier counts (signed 16-bit, seed 4.7.3).
Eq. 3.8 fits ``C = F V^T (V V^T)^-1`` without ``c0``; the amplifier zero offsets then
leak into the loads - the seed's 50 N ``Fz`` offset (App. H.2).  Here the regressor is
``[V; 1]`` (deviation S2), ``rms_error_percent`` is Table H.3's figure: the RMS residual
of each axis in percent of the largest load applied on that axis.

A synthetic three-beam sensor (:class:`ThreeBeamSensor`) and a synthetic rig reproducing
Tables H.1/H.2 give data to try and test the fit with a known answer.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from aaubot.errors import ConfigError

__all__ = [
    "WRENCH_AXES", "BRIDGE_CHANNELS", "CSV_COLUMNS", "TABLE_3_1_MAX_LOAD",
    "SEED_EQ_3_9_PRINTED_ROWS", "FtsCalibration", "ThreeBeamSensor", "CalibrationFit",
    "LoadingCase", "TABLE_H1_CASES", "TABLE_H2_CASES", "rig_wrench", "RigData",
    "generate_rig_data", "fit_calibration", "rms_error_percent", "read_rig_csv",
    "write_rig_csv", "CalibrationDataError",
]

WRENCH_AXES = ("fx", "fy", "fz", "mx", "my", "mz")
"""Load vector order, eq. 3.7."""
BRIDGE_CHANNELS = ("vb1", "vs1", "vb2", "vs2", "vb3", "vs3")
"""Bridge vector order, eq. 3.6: bending and shear bridge of I-beams 1, 2, 3."""
CSV_COLUMNS = ("fx_n", "fy_n", "fz_n", "mx_nm", "my_nm", "mz_nm") + BRIDGE_CHANNELS
TABLE_3_1_MAX_LOAD = np.array([1000.0, 1000.0, 2000.0, 200.0, 230.0, 30.0])
"""Design maximum loads, seed Table 3.1 (N, N, N, N m, N m, N m); used to scale axes."""
GRAVITY_M_S2 = 9.81  # D11

SEED_EQ_3_9_PRINTED_ROWS = np.array([
    [-0.007, -0.0263, -0.0086, 0.0176, 0.0035, -0.0193],
    [0.2093, -0.1552, 0.2375, -0.1925, -0.0229, -0.0107],
    [0.017, 0.0073, 0.0197, -0.0227, -0.0036, 0.0116],
    [-0.0029, -0.0096, -0.0082, -0.0037, 0.0222, -0.0098],
    [0.0002, 0.0009, 0.0007, 0.0005, -0.0021, 0.0009],
])
"""The right FTS matrix of eq. 3.9 / H.2 exactly as printed: 5 rows for 6 loads.  Which
load lost its row is unknown, so it is kept as a record only; no calibration here uses
it and no 6th row is made up (deviation S3)."""


class CalibrationDataError(ConfigError):
    """Calibration data that cannot give a calibration (the message says why)."""


@dataclass(frozen=True)
class FtsCalibration:
    """``wrench = matrix @ counts + offset`` (eq. 3.4 with offset; S2).

    ``matrix`` (6, 6) maps counts to [N, N, N, N m, N m, N m]; ``offset`` (6,) in the
    same units; rows in :data:`WRENCH_AXES` order, columns in :data:`BRIDGE_CHANNELS`.
    """

    matrix: np.ndarray
    offset: np.ndarray

    def __post_init__(self) -> None:
        matrix = np.array(self.matrix, dtype=float)
        offset = np.array(self.offset, dtype=float)
        if matrix.shape != (6, 6) or offset.shape != (6,):
            raise ValueError(f"FtsCalibration needs a (6, 6) matrix and a (6,) offset, got "
                             f"{matrix.shape} and {offset.shape}")
        if not (np.all(np.isfinite(matrix)) and np.all(np.isfinite(offset))):
            raise ValueError("FtsCalibration contains NaN or inf")
        matrix.setflags(write=False)
        offset.setflags(write=False)
        object.__setattr__(self, "matrix", matrix)
        object.__setattr__(self, "offset", offset)

    def wrench_from_counts(self, counts: np.ndarray) -> np.ndarray:
        """Wrench(es) in the sensor frame from bridge counts, shape (6,) or (N, 6)."""
        counts = np.asarray(counts, dtype=float)
        return counts @ self.matrix.T + self.offset

    def counts_from_wrench(self, wrench: np.ndarray) -> np.ndarray:
        """The inverse map (what an emulated sensor outputs for a wrench), unquantised."""
        wrench = np.asarray(wrench, dtype=float)
        return np.linalg.solve(self.matrix, (wrench - self.offset).T).T

    def to_json(self) -> dict:
        return {"matrix": self.matrix.tolist(), "offset": self.offset.tolist()}


@dataclass(frozen=True)
class ThreeBeamSensor:
    """A synthetic model of the seed's FTS (3.6.1-3.6.2): three radial I-beams at
    0, 120, 240 deg about z, ``beam_radius_m`` from the centre; on beam i the shear bridge
    reads its vertical force, the bending bridge its tangential force (deviation S4: the
    lost Figure 3.4 would say which strain each bridge sees).

    Statics of the beam forces (f_z,i vertical, f_t,i tangential, beam i at phi_i, r):
    Fz = sum f_z,i;  Mx = r sum sin(phi_i) f_z,i;  My = -r sum cos(phi_i) f_z,i;
    Fx = -sum sin(phi_i) f_t,i;  Fy = sum cos(phi_i) f_t,i;  Mz = r sum f_t,i.
    Counts = diag(gain) (I + cross_talk) f + zero_counts.
    """

    beam_radius_m: float = 0.035
    shear_counts_per_n: float = 5.0
    bending_counts_per_n: float = 35.0
    gain_spread: float = 0.05
    cross_talk: float = 0.02
    zero_counts_rms: float = 400.0
    seed: int = 0

    def beam_statics(self) -> np.ndarray:
        """A (6, 6): wrench = A @ [f_t1, f_z1, f_t2, f_z2, f_t3, f_z3]."""
        r = self.beam_radius_m
        a = np.zeros((6, 6))
        for i in range(3):
            phi = 2.0 * math.pi * i / 3.0
            t, z = 2 * i, 2 * i + 1
            a[0, t] = -math.sin(phi)
            a[1, t] = math.cos(phi)
            a[5, t] = r
            a[2, z] = 1.0
            a[3, z] = r * math.sin(phi)
            a[4, z] = -r * math.cos(phi)
        return a

    def calibration(self) -> FtsCalibration:
        """The sensor's true calibration (seeded gains, cross-talk and zero offsets)."""
        rng = np.random.default_rng(self.seed)
        nominal = np.tile([self.bending_counts_per_n, self.shear_counts_per_n], 3)
        gains = nominal * (1.0 + self.gain_spread * rng.standard_normal(6))
        mixing = np.eye(6) + self.cross_talk * rng.standard_normal((6, 6)) * (1 - np.eye(6))
        k = np.diag(gains) @ mixing @ np.linalg.inv(self.beam_statics())  # counts per load
        zero = self.zero_counts_rms * rng.standard_normal(6)
        matrix = np.linalg.inv(k)
        return FtsCalibration(matrix, -matrix @ zero)


# ------------------------------------------------------------------------------------- rig


@dataclass(frozen=True)
class LoadingCase:
    """A loading situation of Tables H.1/H.2: masses hung on a wire whose direction, in
    the sensor frame, is (0, 0, -1) turned by the Tait-Bryan angles (z-y-x), pulling on
    ``attachment_m`` (sensor frame, m)."""

    name: str
    theta_x_deg: float
    theta_y_deg: float
    theta_z_deg: float
    masses_kg: tuple[float, ...]
    attachment_m: tuple[float, float, float]


# Attachment points (S4): a single point excites only the 3-D set {(F, p x F)}; the rig's
# stick (App. H.1) gives three non-collinear points, one per theta_z.  Chosen to make the
# six situations as independent as a 0.12 m stick 0.25 m below the sensor allows.
_ATTACH = {40.0: (-0.12, -0.12, -0.25), 0.0: (0.12, 0.12, -0.25), -40.0: (-0.12, 0.12, -0.25)}
_H1_MASSES = (5.0, 15.0, 25.0, 35.0)

TABLE_H1_CASES = tuple(
    LoadingCase(f"M{k + 1}", 0.0, ty, tz, _H1_MASSES, _ATTACH[tz])
    for k, (ty, tz) in enumerate((ty, tz) for ty in (15.9688, 30.1204) for tz in (40.0, 0.0, -40.0))
)
"""Table H.1: M1..M6, calibration loads 5, 15, 25, 35 kg."""
TABLE_H2_CASES = (LoadingCase("M6", 0.0, 30.1204, -40.0, (10.0, 20.0, 30.0, 40.0),
                              _ATTACH[-40.0]),)
"""Table H.2: the test loads 10, 20, 30, 40 kg in situation M6."""


def rig_wrench(case: LoadingCase, mass_kg: float) -> np.ndarray:
    """F = m g R_z R_y R_x (0, 0, -1);  M = p x F  (App. H.1: Tait-Bryan and skew matrix)."""
    rot = Rotation.from_euler("ZYX", [case.theta_z_deg, case.theta_y_deg, case.theta_x_deg],
                              degrees=True)
    force = mass_kg * GRAVITY_M_S2 * rot.apply([0.0, 0.0, -1.0])
    return np.concatenate([force, np.cross(case.attachment_m, force)])


@dataclass(frozen=True)
class RigData:
    """Applied wrenches (N, 6) and mean bridge counts (N, 6), rows by case then mass."""

    wrench: np.ndarray
    counts: np.ndarray
    labels: tuple[str, ...]


def generate_rig_data(calibration: FtsCalibration, cases: Sequence[LoadingCase],
                      rng: np.random.Generator, *, noise_counts_rms: float = 8.0,
                      samples_per_point: int = 2001, load_error_fraction: float = 0.0,
                      quantise: bool = True) -> RigData:
    """Simulate the rig: each row is the mean of ``samples_per_point`` amplifier samples
    (App. H.1: 2001) with Gaussian noise, 16-bit rounding and clipping; the applied mass
    may carry a relative reading error (the seed's drifting Newton meter, App. H.3)."""
    wrenches, counts, labels = [], [], []
    for case in cases:
        for mass in case.masses_kg:
            true_mass = mass * (1.0 + load_error_fraction * rng.standard_normal())
            clean = calibration.counts_from_wrench(rig_wrench(case, true_mass))
            samples = clean + noise_counts_rms * rng.standard_normal((samples_per_point, 6))
            if quantise:
                samples = np.clip(np.round(samples), -32768, 32767)
            wrenches.append(rig_wrench(case, mass))   # what the operator believes
            counts.append(samples.mean(axis=0))
            labels.append(f"{case.name}/{mass:g}kg")
    return RigData(np.array(wrenches), np.array(counts), tuple(labels))


# ------------------------------------------------------------------------------------- fit


@dataclass(frozen=True)
class CalibrationFit:
    """Result of :func:`fit_calibration`."""

    calibration: FtsCalibration
    rms_error_percent: dict[str, float]
    residual_rms: np.ndarray       # (6,) N / N m
    load_singular_values: np.ndarray  # of the centred, Table 3.1-scaled loads
    rows: int
    with_offset: bool

    def to_json(self) -> dict:
        return {**self.calibration.to_json(),
                "rms_error_percent": dict(self.rms_error_percent),
                "residual_rms": dict(zip(WRENCH_AXES, self.residual_rms.tolist(), strict=True)),
                "rows": self.rows, "offset_term": self.with_offset}


EXCITATION_TOLERANCE = 1e-3
"""A load direction counts as not excited when its singular value, relative to the
largest one (loads scaled by Table 3.1), is below this."""


def _describe_unexcited(null_scaled: np.ndarray) -> list[str]:
    """Readable form of the unexcited load directions (rows: orthonormal null vectors of
    the centred loads scaled by Table 3.1): single axes that stay constant, then linear
    relations the loads always satisfy, in physical units, one per remaining direction
    (reduced row echelon form, so each names as few axes as possible)."""
    out = []
    single = [i for i in range(6) if np.linalg.norm(null_scaled[:, i]) > 0.999]
    out += [f"{WRENCH_AXES[i]} (constant over all rows)" for i in single]
    rest = null_scaled.copy()
    rest[:, single] = 0.0
    k = len(null_scaled) - len(single)
    if k <= 0:
        return out
    basis = np.linalg.svd(rest)[2][:k] / TABLE_3_1_MAX_LOAD   # relation coefficients
    row = 0
    for col in range(6):                                       # reduced row echelon form
        if row == k:
            break
        pivot = row + int(np.argmax(np.abs(basis[row:, col])))
        if abs(basis[pivot, col]) < 1e-9 * np.abs(basis).max():
            continue
        basis[[row, pivot]] = basis[[pivot, row]]
        basis[row] /= basis[row, col]
        for r in range(k):
            if r != row:
                basis[r] -= basis[r, col] * basis[row]
        row += 1
    for coeffs in basis:
        terms = [(c, WRENCH_AXES[i]) for i, c in enumerate(coeffs)
                 if abs(c) > 1e-6 * np.abs(coeffs).max()]
        text = " ".join(f"{'-' if c < 0 else '+'} {abs(c):.4g}*{name}" for c, name in terms)
        text = text.replace("+ 1*", "+ ").replace("- 1*", "- ").lstrip("+ ")
        names = [n for _, n in terms]
        joined = ", ".join(names[:-1]) + " and " + names[-1] if len(names) > 1 else names[0]
        out.append(f"{joined} only change together "
                   f"({text} = const; N, N m)")
    return out


def _check_data(wrench: np.ndarray, counts: np.ndarray, with_offset: bool) -> np.ndarray:
    if wrench.ndim != 2 or wrench.shape[1] != 6 or counts.shape != wrench.shape:
        raise CalibrationDataError(f"need (N, 6) loads and (N, 6) bridge counts, got "
                                   f"{wrench.shape} and {counts.shape}")
    for name, arr, cols in (("load", wrench, CSV_COLUMNS[:6]),
                            ("bridge", counts, BRIDGE_CHANNELS)):
        bad = np.argwhere(~np.isfinite(arr))
        if len(bad):
            r, c = bad[0]
            raise CalibrationDataError(f"{name} value {cols[c]} in data row {r + 1} is "
                                       f"{arr[r, c]}; every value must be a finite number")
    n_unknown = 7 if with_offset else 6
    if len(wrench) < n_unknown + 1:
        raise CalibrationDataError(
            f"{len(wrench)} rows are too few: each axis has {n_unknown} unknowns "
            f"({'6 gains + offset' if with_offset else '6 gains'}), so at least "
            f"{n_unknown + 1} rows are needed to fit and estimate the error")
    for c, name in enumerate(BRIDGE_CHANNELS):
        if np.ptp(counts[:, c]) == 0.0:
            raise CalibrationDataError(f"bridge channel {name} never changes (constant "
                                       f"{counts[0, c]:g}): a dead bridge or amplifier")
    scaled = wrench / TABLE_3_1_MAX_LOAD
    if with_offset:
        scaled = scaled - scaled.mean(axis=0)
    _, s, vt = np.linalg.svd(scaled, full_matrices=False)
    if s[0] == 0.0:
        raise CalibrationDataError("no load is applied in any row")
    weak = [k for k in range(6) if s[k] < EXCITATION_TOLERANCE * s[0]]
    if weak:
        what = "; ".join(_describe_unexcited(vt[weak]))
        raise CalibrationDataError(
            f"the loading does not excite {len(weak)} of the 6 load directions: {what}; "
            "add loading cases that change them independently")
    return s


def rms_error_percent(calibration: FtsCalibration, wrench: np.ndarray,
                      counts: np.ndarray) -> dict[str, float]:
    """Table H.3's figure: RMS of (estimated - applied) per axis, in percent of the
    largest |applied| load on that axis in this data set."""
    residual = calibration.wrench_from_counts(counts) - wrench
    rms = np.sqrt(np.mean(residual ** 2, axis=0))
    scale = np.max(np.abs(wrench), axis=0)
    return {axis: float(100.0 * r / s) if s > 0 else math.inf
            for axis, r, s in zip(WRENCH_AXES, rms, scale, strict=True)}


def fit_calibration(wrench: np.ndarray, counts: np.ndarray, *,
                    with_offset: bool = True) -> CalibrationFit:
    """Least squares calibration (eq. 3.8, with an offset term unless ``with_offset`` is
    False, which reproduces the seed's eq. 3.8 exactly).

    Solves ``[V 1] X = M`` (rows = measurements) with ``X = [C^T; c0^T]``; raises
    :class:`CalibrationDataError` naming the problem for NaN, too few rows, a dead bridge
    or loads that leave a direction unexcited (App. H.1: the first rig never loaded Mz).
    """
    wrench = np.asarray(wrench, dtype=float)
    counts = np.asarray(counts, dtype=float)
    s = _check_data(wrench, counts, with_offset)
    scale = np.maximum(np.max(np.abs(counts), axis=0), 1.0)   # column scaling only
    regressor = counts / scale
    if with_offset:
        regressor = np.column_stack([regressor, np.ones(len(counts))])
    solution, _, rank, _ = np.linalg.lstsq(regressor, wrench, rcond=None)
    if rank < regressor.shape[1]:
        raise CalibrationDataError(f"the bridge signals are linearly dependent (rank "
                                   f"{rank} of {regressor.shape[1]}): check the wiring")
    matrix = (solution[:6] / scale[:, None]).T
    offset = solution[6] if with_offset else np.zeros(6)
    calibration = FtsCalibration(matrix, offset)
    residual = calibration.wrench_from_counts(counts) - wrench
    return CalibrationFit(calibration, rms_error_percent(calibration, wrench, counts),
                          np.sqrt(np.mean(residual ** 2, axis=0)), s, len(wrench),
                          with_offset)


# ------------------------------------------------------------------------------------- CSV


def read_rig_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Loads (N, 6) and bridge counts (N, 6) from a CSV with the :data:`CSV_COLUMNS`
    header (extra columns are ignored); errors name the file, row and column."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            reader = csv.reader(fh)
            try:
                header = [h.strip() for h in next(reader)]
            except StopIteration:
                raise CalibrationDataError(f"{path}: empty file, expected a header "
                                           f"{','.join(CSV_COLUMNS)}") from None
            missing = [c for c in CSV_COLUMNS if c not in header]
            if missing:
                raise CalibrationDataError(f"{path}: missing column(s) {', '.join(missing)}; "
                                           f"the header must hold {','.join(CSV_COLUMNS)}")
            index = [header.index(c) for c in CSV_COLUMNS]
            rows = []
            for line_no, row in enumerate(reader, start=2):
                if not row or all(not cell.strip() for cell in row):
                    continue
                values = []
                for c, k in zip(CSV_COLUMNS, index, strict=True):
                    cell = row[k].strip() if k < len(row) else ""
                    try:
                        value = float(cell)
                    except ValueError:
                        raise CalibrationDataError(f"{path}:{line_no}: column {c} holds "
                                                   f"{cell!r}, not a number") from None
                    if not math.isfinite(value):
                        raise CalibrationDataError(f"{path}:{line_no}: column {c} is {cell}; "
                                                   "every value must be finite")
                    values.append(value)
                rows.append(values)
    except OSError as exc:
        raise CalibrationDataError(f"cannot read {path}: {exc.strerror or exc}") from None
    data = np.array(rows, dtype=float).reshape(-1, 12)
    return data[:, :6], data[:, 6:]


def write_rig_csv(path: str | Path, wrench: np.ndarray, counts: np.ndarray) -> None:
    with Path(path).open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(CSV_COLUMNS)
        for w, v in zip(np.asarray(wrench), np.asarray(counts), strict=True):
            writer.writerow([repr(float(x)) for x in (*w, *v)])
