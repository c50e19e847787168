"""Cubic splines with the seed's boundary conditions (seed 6.3.2), batched over candidates.

The seed builds every gait channel (ankle x/z, torso x/y/z, pelvis yaw, arms) with MATLAB's
``cspline`` through a few knots t1..t4 (eq. 6.8) with some first derivatives prescribed
(eq. 6.7, 6.11, 6.13, 6.15, 6.17, 6.20, F.4-F.13).  Here a channel is a list of
:class:`Knot` s over the whole plan; the spline is split at every knot whose slope is
prescribed and each piece is a scipy :class:`~scipy.interpolate.CubicSpline` that is

* clamped (first derivative given) at a piece end with a prescribed slope,
* natural (second derivative 0, the seed's "natural" cubic spline, 6.3.2) at a piece end
  without one,
* C2 through its interior knots.

So a channel is C1 everywhere, C2 except at prescribed-slope knots, and passes through every
knot value.  Knot values and slopes may be arrays of shape (C,) -- one column per sweep
candidate -- and the spline is evaluated for all candidates at once (scipy solves the
tridiagonal systems column-wise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from aaubot.errors import ConfigError

TIME_TOLERANCE_S = 1e-9
"""Knots closer than this are the same knot (merged)."""


@dataclass(frozen=True)
class Knot:
    """A spline knot: time (s), value (scalar or (C,)), optional prescribed slope (per s)."""

    time_s: float
    value: np.ndarray | float
    slope: np.ndarray | float | None = None


def merge_knots(knots: list[Knot], name: str = "channel") -> list[Knot]:
    """Sort knots in time and merge coincident ones (end of a step = start of the next).

    Merged knots must agree in value; a slope given by either is kept (both: must agree)."""
    out: list[Knot] = []
    for k in sorted(knots, key=lambda k: k.time_s):
        if out and abs(k.time_s - out[-1].time_s) < TIME_TOLERANCE_S:
            prev = out[-1]
            if not np.allclose(prev.value, k.value, atol=1e-9):
                raise ConfigError(f"{name}: two different values at t = {k.time_s:.6f} s")
            slope = prev.slope
            if k.slope is not None:
                if slope is not None and not np.allclose(slope, k.slope, atol=1e-9):
                    raise ConfigError(f"{name}: two different slopes at t = {k.time_s:.6f} s")
                slope = k.slope
            out[-1] = Knot(prev.time_s, prev.value, slope)
        else:
            out.append(k)
    if len(out) < 2:
        raise ConfigError(f"{name}: a spline needs at least two distinct knot times")
    return out


class SplineChannel:
    """One piecewise-cubic channel of a gait (see the module docstring)."""

    def __init__(self, knots: list[Knot], name: str = "channel"):
        self.name = name
        self.knots = merge_knots(knots, name)
        n_cols = 1
        for k in self.knots:
            for v in (k.value, k.slope):
                if v is not None and np.ndim(v) > 0:
                    n_cols = max(n_cols, int(np.shape(v)[0]))
        self.n_candidates = n_cols
        self.scalar = all(np.ndim(k.value) == 0 and (k.slope is None or np.ndim(k.slope) == 0)
                          for k in self.knots)
        breaks = [0] + [i for i, k in enumerate(self.knots)
                        if k.slope is not None and 0 < i < len(self.knots) - 1] \
            + [len(self.knots) - 1]
        self.pieces: list[CubicSpline] = []
        self.piece_start_s = []
        for a, b in zip(breaks[:-1], breaks[1:], strict=True):
            seg = self.knots[a:b + 1]
            t = np.array([k.time_s for k in seg])
            y = np.stack([np.broadcast_to(np.asarray(k.value, dtype=float), (n_cols,))
                          for k in seg])
            bc = []
            for k in (seg[0], seg[-1]):
                if k.slope is None:
                    bc.append((2, np.zeros(n_cols)))
                else:
                    bc.append((1, np.broadcast_to(np.asarray(k.slope, dtype=float),
                                                  (n_cols,)).copy()))
            if len(seg) == 2 and seg[0].slope is None and seg[-1].slope is None:
                bc = [(2, np.zeros(n_cols)), (2, np.zeros(n_cols))]  # straight line
            self.pieces.append(CubicSpline(t, y, bc_type=tuple(bc), extrapolate=True))
            self.piece_start_s.append(t[0])
        self.piece_start_s = np.array(self.piece_start_s)
        self.start_s = self.knots[0].time_s
        self.end_s = self.knots[-1].time_s

    def __call__(self, time_s: np.ndarray, nu: int = 0) -> np.ndarray:
        """Values (N, C) (or (N,) for a scalar channel) of the nu-th derivative.

        Outside [start, end] the channel holds its end value (derivatives 0)."""
        t = np.asarray(time_s, dtype=float)
        out = np.zeros((len(t), self.n_candidates))
        tc = np.clip(t, self.start_s, self.end_s)
        piece = np.clip(np.searchsorted(self.piece_start_s, tc, side="right") - 1, 0,
                        len(self.pieces) - 1)
        for i, sp in enumerate(self.pieces):
            m = piece == i
            if m.any():
                out[m] = sp(tc[m], nu)
        if nu > 0:
            out[(t < self.start_s) | (t > self.end_s)] = 0.0
        return out[:, 0] if self.scalar else out


def constant_channel(value, start_s: float, end_s: float, name: str = "channel"):
    """A channel that holds ``value`` (scalar or (C,)) over [start, end]."""
    return SplineChannel([Knot(start_s, value, 0.0), Knot(end_s, value, 0.0)], name)


__all__ = ["Knot", "SplineChannel", "constant_channel", "merge_knots"]
