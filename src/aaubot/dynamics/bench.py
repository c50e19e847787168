"""Dynamics benchmark: M (CRBA), RNEA and ABA calls per second through the Python API on
the full model, and the analytical linearisation against finite differences (the naive
baseline, as the seed's ``linmod``) in the same run.  Timings are ratios in one run, never
thresholds (STYLE)."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from aaubot.dynamics.linear import linearize, linearize_finite_difference
from aaubot.dynamics.rigid import FloatingBaseDynamics, PinnedToeDynamics


def _rate(fn, seconds: float) -> tuple[float, int]:
    """Calls per second of ``fn`` over about ``seconds`` (after one warm-up call)."""
    fn()
    n, t0 = 0, time.perf_counter()
    deadline = t0 + seconds
    batch = 1
    while True:
        for _ in range(batch):
            fn()
        n += batch
        t = time.perf_counter()
        if t >= deadline:
            return n / (t - t0), n
        batch = min(batch * 2, 1024)


def _best_time(fn, repeats: int) -> float:
    fn()
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return float(best)


def run_benchmark(seconds: float = 0.3, repeats: int = 5, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    fb = FloatingBaseDynamics()
    th = rng.uniform(-0.3, 0.3, 19)
    quat = rng.normal(size=4)
    base = pin.XYZQUATToSE3(np.concatenate([rng.normal(size=3), quat / np.linalg.norm(quat)]))
    q = fb.robot.q_pin(th, base)
    v = rng.uniform(-1, 1, fb.model.nv)
    a = rng.uniform(-1, 1, fb.model.nv)
    tau = rng.uniform(-10, 10, fb.model.nv)
    m, d = fb.model, fb.data
    out: dict = {"model": {"floating_base_nv": int(m.nv)}}
    rates = {}
    for name, fn in (("crba_mass_matrix", lambda: pin.crba(m, d, q)),
                     ("rnea", lambda: pin.rnea(m, d, q, v, a)),
                     ("aba", lambda: pin.aba(m, d, q, v, tau))):
        r, n = _rate(fn, seconds)
        rates[name] = {"calls_per_s": r, "calls": n}
    out["floating_base"] = rates
    pt = PinnedToeDynamics("right")
    pm, pdd = pt.model, pt.data
    qp, vp = pt.q(th), pt.v(v[6:])
    rates = {}
    for name, fn in (("crba_mass_matrix", lambda: pin.crba(pm, pdd, qp)),
                     ("rnea", lambda: pin.rnea(pm, pdd, qp, vp, vp)),
                     ("aba", lambda: pin.aba(pm, pdd, qp, vp, vp)),
                     ("seed_mass_matrix_19x19", lambda: pt.mass_matrix(th))):
        r, n = _rate(fn, seconds)
        rates[name] = {"calls_per_s": r, "calls": n}
    out["pinned_toe_ssp_r"] = rates
    t_an = _best_time(lambda: linearize(pt), repeats)
    t_fd = _best_time(lambda: linearize_finite_difference(pt), repeats)
    out["linearization"] = {
        "analytical_aba_derivatives_s": t_an,
        "finite_difference_baseline_s": t_fd,
        "speedup_ratio": t_fd / t_an,
        "note": "both include the ZOH discretisation (expm of a 55 x 55 matrix)",
    }
    # the derivative step alone, without the shared ZOH
    qz, vz = pt.q(np.zeros(19)), pt.v(np.zeros(19))
    tz = pt.v(pt.gravity_nm(np.zeros(19)))
    t_der = _best_time(lambda: pin.computeABADerivatives(pm, pdd, qz, vz, tz), repeats)

    def fd_only():
        eps = 1e-6
        for k in range(19):
            e = np.zeros(19)
            e[k] = eps
            pin.aba(pm, pdd, qz + e, vz, tz)
            pin.aba(pm, pdd, qz - e, vz, tz)
            pin.aba(pm, pdd, qz, vz + e, tz)
            pin.aba(pm, pdd, qz, vz - e, tz)
            pin.aba(pm, pdd, qz, vz, tz + e)
            pin.aba(pm, pdd, qz, vz, tz - e)

    t_fd_raw = _best_time(fd_only, repeats)
    out["derivatives_only"] = {"aba_derivatives_s": t_der, "central_difference_aba_s": t_fd_raw,
                               "speedup_ratio": t_fd_raw / t_der}
    out["settings"] = {"seconds_per_rate": seconds, "repeats": repeats}
    return out
