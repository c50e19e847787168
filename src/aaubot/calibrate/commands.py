"""`aaubot calibrate fts`: least-squares FTS calibration from rig data (seed 3.6.4, App. H).

    aaubot calibrate fts DATA.csv [--json] [--test TEST.csv] [--no-offset]
    aaubot calibrate fts --generate-rig OUT.csv [--rig-cases h1|h2] [--seed N] ...

DATA.csv has the header ``fx_n,fy_n,fz_n,mx_nm,my_nm,mz_nm,vb1,vs1,vb2,vs2,vb3,vs3``:
applied loads in the sensor frame (N, N m) and mean bridge readings (amplifier counts).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from aaubot.cli import print_json
from aaubot.cli_types import (
    check_input_file,
    check_output_file,
    finite_float,
    int_in,
    seed_int,
)
from aaubot.errors import ConfigError

CSV_COLUMNS = ("fx_n", "fy_n", "fz_n", "mx_nm", "my_nm", "mz_nm", "vb1", "vs1", "vb2", "vs2",
               "vb3", "vs3")  # = aaubot.platform.calibration.CSV_COLUMNS (no SciPy at start)


def _finite_or_none(d: dict[str, float]) -> dict[str, float | None]:
    return {k: (v if math.isfinite(v) else None) for k, v in d.items()}


def _generate(args: argparse.Namespace) -> int:
    import numpy as np

    from aaubot.platform.calibration import (
        TABLE_H1_CASES,
        TABLE_H2_CASES,
        ThreeBeamSensor,
        generate_rig_data,
        write_rig_csv,
    )

    sensor = ThreeBeamSensor(seed=args.seed, zero_counts_rms=args.zero_offset_counts)
    truth = sensor.calibration()
    cases = TABLE_H1_CASES if args.rig_cases == "h1" else TABLE_H2_CASES
    rng = np.random.default_rng([args.seed, 1 if args.rig_cases == "h1" else 2])
    data = generate_rig_data(truth, cases, rng, noise_counts_rms=args.noise_counts,
                             samples_per_point=args.samples_per_point,
                             load_error_fraction=args.load_error_percent / 100.0)
    write_rig_csv(args.generate_rig, data.wrench, data.counts)
    doc = {"wrote": str(args.generate_rig), "rows": len(data.labels),
           "cases": "Table H.1" if args.rig_cases == "h1" else "Table H.2",
           "labels": list(data.labels), "true_calibration": truth.to_json(),
           "noise_counts_rms_per_sample": args.noise_counts,
           "samples_per_point": args.samples_per_point}
    if args.json:
        print_json(doc)
    else:
        print(f"wrote {args.generate_rig}: {len(data.labels)} rows ({doc['cases']}, synthetic "
              f"three-beam sensor, seed {args.seed}, noise {args.noise_counts:g} counts RMS "
              f"per sample, mean of {args.samples_per_point})")
    return 0


def _fit(args: argparse.Namespace) -> int:
    from aaubot.platform.calibration import (
        WRENCH_AXES,
        fit_calibration,
        read_rig_csv,
        rms_error_percent,
    )

    wrench, counts = read_rig_csv(args.data)
    fit = fit_calibration(wrench, counts, with_offset=not args.no_offset)
    doc = fit.to_json()
    doc["rms_error_percent"] = _finite_or_none(fit.rms_error_percent)
    if args.test is not None:
        tw, tc = read_rig_csv(args.test)
        if len(tw) == 0:
            raise ConfigError(f"{args.test}: no data rows")
        doc["test_rows"] = len(tw)
        doc["test_rms_error_percent"] = _finite_or_none(
            rms_error_percent(fit.calibration, tw, tc))
    if args.json:
        print_json(doc)
        return 0
    print(f"FTS calibration from {args.data} ({fit.rows} rows, "
          f"{'with' if fit.with_offset else 'without'} offset term)")
    print("matrix (rows fx fy fz [N] mx my mz [N m]; columns vb1 vs1 vb2 vs2 vb3 vs3 [counts]):")
    for axis, row in zip(WRENCH_AXES, fit.calibration.matrix, strict=True):
        print(f"  {axis}: " + " ".join(f"{v:+.5e}" for v in row))
    print("offset: " + " ".join(f"{v:+.4f}" for v in fit.calibration.offset))
    print("RMS error in % of the largest applied load (Table H.3):")
    for axis in WRENCH_AXES:
        line = f"  {axis}: {fit.rms_error_percent[axis]:.3f} %"
        if args.test is not None:
            line += f"   test: {doc['test_rms_error_percent'][axis]:.3f} %"
        print(line)
    return 0


def _fts(args: argparse.Namespace) -> int:
    if (args.data is None) == (args.generate_rig is None):
        raise ConfigError("give either DATA.csv to calibrate or --generate-rig OUT.csv to "
                          "write a synthetic rig data set")
    if args.generate_rig is not None:
        for name in ("noise_counts", "load_error_percent", "zero_offset_counts"):
            if getattr(args, name) < 0:
                raise ConfigError(f"--{name.replace('_', '-')} must not be negative")
        if args.load_error_percent > 100:
            raise ConfigError("--load-error-percent must be <= 100")
        if args.samples_per_point < 1:
            raise ConfigError("--samples-per-point must be at least 1")
        check_output_file(args.generate_rig, "--generate-rig")
        return _generate(args)
    check_input_file(args.data, "rig data")
    if args.test is not None:
        check_input_file(args.test, "--test")
    return _fit(args)


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    from aaubot.calibrate.pots import register_pots  # `calibrate pots` (issue 16)

    register_pots(groups)
    p = groups["calibrate"].add_parser(
        "fts", help="least-squares calibration of a six-axis FTS (seed eq. 3.8 + offset)",
        description="Fit wrench = C V + c0 to rig data (seed 3.6.4, App. H) and print the "
                    "6x6 matrix C, the offset c0 and the RMS error per axis in percent of the "
                    "largest applied load (Table H.3).  CSV header: " + ",".join(CSV_COLUMNS)
                    + " (loads in N and N m in the sensor frame, bridges in amplifier counts).")
    p.add_argument("data", nargs="?", type=Path, help="rig data CSV")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--test", type=Path, help="a second CSV to evaluate the calibration on "
                                             "(the seed's Table H.2 test loads)")
    p.add_argument("--no-offset", action="store_true",
                   help="fit eq. 3.8 exactly, without the offset term (shows the seed's Fz "
                        "offset error)")
    g = p.add_argument_group("synthetic rig (Tables H.1/H.2)")
    g.add_argument("--generate-rig", type=Path, metavar="OUT.csv",
                   help="write a synthetic rig data set instead of calibrating")
    g.add_argument("--rig-cases", choices=("h1", "h2"), default="h1",
                   help="h1: calibration loads of Table H.1 (24 rows); h2: test loads of "
                        "Table H.2 (4 rows)")
    g.add_argument("--seed", type=seed_int, default=0,
                   help="seed of the synthetic sensor and noise")
    g.add_argument("--noise-counts", type=finite_float, default=8.0,
                   help="amplifier noise per sample, counts RMS (default 8)")
    g.add_argument("--samples-per-point", type=int_in(None, 1_000_000), default=2001,
                   help="samples averaged per row (App. H.1: 2001)")
    g.add_argument("--load-error-percent", type=finite_float, default=0.0,
                   help="relative error of the applied mass, percent RMS (default 0)")
    g.add_argument("--zero-offset-counts", type=finite_float, default=400.0,
                   help="RMS of the bridges' zero offsets, counts (default 400)")
    p.set_defaults(func=_fts)
