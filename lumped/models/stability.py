"""A cheap proof that a design's RK4 step is stable, never less safe than the exact check.

The exact check (``max_stable_dt`` of the models) linearises a design with the leg's stiffest rates, found
on 241-point grids of the compiled force laws (:func:`lumped.models.kernels.leg_max_rates`), and takes the
eigenvalues of the linearised system: 0.2 ms a design, a tenth of its simulation in a sweep. The shipped
cases run far inside the limit (about 13 ms against 1 ms steps), so most of that work only confirms what a
bound shows at once. :func:`certainly_stable` bounds both rates from above by the steepest slope of each
characteristic (known once per base curve) times the design's eq. 25 scale factors, and the spectral radius
from above by the Collatz-Wielandt ratio of the entrywise absolute system matrix. When that proves
``dt <= max_stable_dt`` the exact check would pass, and the models skip it; otherwise they run it, so every
result and every error message is the one of the exact check.

Why each bound holds:

* every grid secant of the elastic force (spring plus stops) is, by the mean value theorem, at most the
  sum of the parts' largest absolute slopes (a stop's slope is 0 or its shape's), and a packed table or
  tabulated exp damper is a piecewise cubic whose largest slope on a cell is at an end or at the vertex of
  its quadratic derivative (:func:`slope_bound`);
* the linearised system matrix is affine in the two rates, A = A0 + k A_k + c A_c, so
  ``|A| <= |A0| + |k| |A_k| + |c| |A_c| = B`` entrywise, and rho(A) <= rho(|A|) <= rho(B) <= max_i (B x)_i / x_i
  for every positive x (Perron-Frobenius; x from a few power iterations of B);
* rounding: the rates carry a relative margin of 1e-9 and the step-size limit one of 1e-6, far above the
  rounding of either side.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import numpy as np
from numba import njit

from lumped.models import kernels
from lumped.models.statespace import RK4_STABILITY_LIMIT
from lumped.vehicle.characteristics import ExpDamper, Linear, SuspensionLeg, Table, ZeroCharacteristic

MARGIN = 1e-6  # relative, on the proven step-size limit
# relative, on the rate bounds: leg_max_rates' secants carry the rounding of the force evaluations (measured
# up to 1e-14 above the exact slope of a linear characteristic)
RATE_MARGIN = 1e-9
_POWER_ITERATIONS = 6


def _cells_slope_sup(cells: np.ndarray, h) -> float:
    """Largest |dF/dx| of the cubic cells ``cells`` (flat (c0, c1, c2, c3) per cell, :func:`kernels.hermite_cells`;
    F = c0 + c1 t + c2 t^2 + c3 t^3 with t = (x - x_i) / h_i) of widths ``h`` [m or m/s] (one per cell, or a
    scalar)."""
    c = np.asarray(cells, dtype=float).reshape(-1, 4)
    c1, c2, c3 = c[:, 1], c[:, 2], c[:, 3]
    ends = np.maximum(np.abs(c1), np.abs(c1 + 2.0 * c2 + 3.0 * c3))
    with np.errstate(divide="ignore", invalid="ignore"):
        tv = np.where(c3 != 0.0, -c2 / (3.0 * c3), -1.0)  # the vertex of the quadratic dF/dt
        vertex = np.where((tv > 0.0) & (tv < 1.0), np.abs(c1 - c2 * c2 / (3.0 * c3)), 0.0)
    return float(np.max(np.maximum(ends, vertex) / np.asarray(h, dtype=float)))


@lru_cache(maxsize=256)
def _table_sup(x: tuple[float, ...], f: tuple[float, ...], d: tuple[float, ...]) -> float:
    """Largest |slope| of the packed (unscaled) table over every abscissa, its linear continuations included."""
    h = np.diff(np.asarray(x))
    cells = kernels.hermite_cells(np.asarray(f), np.asarray(d), h)
    return max(_cells_slope_sup(cells, h), abs(d[0]), abs(d[-1]))


@lru_cache(maxsize=64)
def _exp_sup(compression, extension, v_min: float, v_max: float) -> tuple[float, float]:
    """Largest |slope| of the tabulated (unscaled) exp damper's extension and compression branches, their
    linear continuations included (the layout of :func:`kernels._exp_table`)."""
    _, ext, comp = kernels._exp_table(compression, extension, v_min, v_max)
    n = kernels.EXP_TABLE_INTERVALS
    # a block: [F(end), F'(end), cells (4 n), end cell (4)]; the end cell is the straight continuation
    return (max(abs(ext[1]), _cells_slope_sup(ext[2:], -v_min / n)),
            max(abs(comp[1]), _cells_slope_sup(comp[2:], v_max / n)))


def slope_bound(characteristic) -> float:
    """An upper bound of |dF/dx| [N/m or N s/m] of a characteristic, as the compiled kernels evaluate it
    (:func:`kernels.pack`), over every argument, its eq. 25 scale factors included.

    ``characteristic``: a characteristic of :mod:`lumped.vehicle.characteristics`.
    """
    ch = characteristic
    cached = ch.__dict__.get("_slope_bound")  # characteristics are immutable: kept on the object
    if cached is None:
        cached = _slope_bound(ch)
        object.__setattr__(ch, "_slope_bound", cached)
    return cached


def _slope_bound(ch) -> float:
    if isinstance(ch, ZeroCharacteristic):
        return 0.0
    if isinstance(ch, Linear):
        return max(ch.scale_compression, ch.scale_extension) * abs(ch.coefficient)
    if isinstance(ch, Table):
        return max(ch.scale_compression, ch.scale_extension) * _table_sup(ch.x, ch.f, ch._d)
    if isinstance(ch, ExpDamper):
        e, c = _exp_sup(ch.compression, ch.extension, ch.v_min, ch.v_max)
        return max(ch.scale_extension * e, ch.scale_compression * c)
    raise TypeError(f"no slope bound for {type(ch).__name__}")


def leg_rate_bounds(leg: SuspensionLeg) -> tuple[float, float]:
    """Upper bounds of the absolute values of :func:`kernels.leg_max_rates`: the elastic rate [N/m] (spring and
    both stops) and the damper rate [N s/m].

    ``leg``: the suspension leg (scaled or not).
    """
    k = slope_bound(leg.spring) + slope_bound(leg.bump_stop.shape) + slope_bound(leg.rebound_stop.shape)
    return k * (1.0 + RATE_MARGIN), slope_bound(leg.damper) * (1.0 + RATE_MARGIN)


def affine_parts(matrix: Callable[[float, float], np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(|A0|, |A_k|, |A_c|) of a system matrix affine in the two rates, A(k, c) = A0 + k A_k + c A_c.

    ``matrix``: A as a function of the elastic rate k [N/m] and the damper rate c [N s/m].
    """
    a0 = matrix(0.0, 0.0)
    return np.abs(a0), np.abs(matrix(1.0, 0.0) - a0), np.abs(matrix(0.0, 1.0) - a0)


def spectral_radius_bound(parts: tuple[np.ndarray, np.ndarray, np.ndarray], k: float, c: float) -> float:
    """An upper bound [1/s] of the spectral radius of A(k', c') for every |k'| <= ``k`` and |c'| <= ``c``.

    ``parts``: :func:`affine_parts` of A [1/s, 1/s^2, per N/m, per N s/m];
    ``k``: the bound of the elastic rate [N/m]; ``c``: the bound of the damper rate [N s/m].
    """
    a0, ak, ac = parts
    return _collatz_wielandt(a0, ak, ac, k, c)


@njit(cache=True)
def _collatz_wielandt(a0, ak, ac, k, c):
    """max_i (B x)_i / x_i for B = a0 + k ak + c ac and x from a few power iterations of B (compiled: the
    numpy form cost 0.1 ms a design in small-array overheads)."""
    n = a0.shape[0]
    b = a0 + k * ak + c * ac
    x = np.ones(n)
    y = np.empty(n)
    for _ in range(_POWER_ITERATIONS):
        top = 0.0
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += b[i, j] * x[j]
            y[i] = acc
            top = max(top, acc)
        if not top > 0.0:
            return 0.0 if top == 0.0 else np.inf
        for i in range(n):
            x[i] = max(y[i] / top, 1e-12)  # stays positive, as the Collatz-Wielandt ratio needs
    ratio = 0.0
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += b[i, j] * x[j]
        ratio = max(ratio, acc / x[i])
    return ratio


def certainly_stable(dt: float, leg: SuspensionLeg, parts: tuple[np.ndarray, np.ndarray, np.ndarray]) -> bool:
    """True when the bounds prove ``dt`` [s] <= the design's ``max_stable_dt`` (the exact check would pass);
    False says nothing (run the exact check).

    ``leg``: the design's suspension leg; ``parts``: :func:`affine_parts` of its model's linearised system
    matrix [1/s, 1/s^2, per N/m, per N s/m].
    """
    k, c = leg_rate_bounds(leg)
    return dt * spectral_radius_bound(parts, k, c) * (1.0 + MARGIN) <= RK4_STABILITY_LIMIT
