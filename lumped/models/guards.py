"""Plausibility guards of the lumped models: a run that leaves the range where the model means anything
ends as a :class:`~lumped.errors.SimulationError` naming the reason and the time, never as a result.

A numerical blow-up is caught by the kernels (non-finite state). These guards catch runs that stay finite
but are physically meaningless for the model:

* the suspension compressed through its bump stop: beyond the stop curve's last point the stop is solid
  (metal to metal) and the extrapolated stop force is no model of anything;
* a stop given as a plain rate (no curve, so no solid point) carrying more than ``STOP_LOAD_FACTOR``
  times the leg's static design load: a several-g load through a rebound stop or strap is a wheel torn
  off the road, not a ride;
* (half car) body roll beyond ``ROLL_LIMIT``: the half car is a small-angle roll model, and long before
  that the van would have tipped.
"""

from __future__ import annotations

import math

import numpy as np

from lumped.errors import SimulationError
from lumped.vehicle.characteristics import SuspensionLeg, Table

STOP_LOAD_FACTOR = 3.0  # -, stop force limit in multiples of the static design load of the leg
ROLL_LIMIT = math.radians(20.0)  # rad


def stop_penetration_limits(leg: SuspensionLeg) -> tuple[float, float]:
    """(bump, rebound) penetration [m] beyond each stop's contact at which the guard trips.

    ``leg``: the suspension leg whose bump and rebound stops are checked.
    """
    load = STOP_LOAD_FACTOR * leg.design_load
    out = []
    for stop in (leg.bump_stop, leg.rebound_stop):
        shape = stop.shape
        if isinstance(shape, Table):
            out.append(float(shape.x[-1]))  # the solid point: the end of the stop's measured curve
        else:
            rate = shape.force(1.0)
            out.append(load / rate if rate > 0.0 else math.inf)
    return out[0], out[1]


def travel_range(leg: SuspensionLeg) -> tuple[float, float]:
    """(lowest, highest) plausible suspension travel [m] from the design ride height (bump positive): the
    rebound and bump stops' contact plus :func:`stop_penetration_limits`.

    ``leg``: the suspension leg whose stops set the range.
    """
    bump, rebound = stop_penetration_limits(leg)
    return -(leg.rebound_stop.clearance + rebound), leg.bump_stop.clearance + bump


def inside(leg: SuspensionLeg, lows, highs, roll_peak: float | None = None) -> bool:
    """True when a run whose travels [m] reach at least ``lows`` and at most ``highs`` (one value per leg) and
    whose largest |body roll| is ``roll_peak`` [rad] (None: no roll check) passes :func:`check`; the models
    take the extremes in one compiled pass (:func:`lumped.models.kernels.half_car_extremes`) and build the
    travel arrays for :func:`check` only when this is False, so the outcome and the message are the check's.

    ``leg``: the leg whose stops set the limits; ``lows``, ``highs``: the travels' minima and maxima [m].
    """
    lo, hi = travel_range(leg)
    return (all(v <= hi for v in highs) and all(v >= lo for v in lows)
            and (roll_peak is None or roll_peak <= ROLL_LIMIT))


def check(t: np.ndarray, travels: list[np.ndarray], leg: SuspensionLeg, model: str,
          roll: np.ndarray | None = None) -> None:
    """Raise SimulationError at the first sample of ``t`` [s] where a travel [m] (one array per leg, from
    the design ride height, bump positive) or the body roll [rad] leaves the plausible range.

    ``t``: sample times [s]; ``travels``: suspension travel per leg [m]; ``leg``: the leg whose stops set the
    limits; ``model``: the model's name for the error message; ``roll``: body roll angle per sample [rad], or
    None (quarter car) for no roll check.
    """
    lo, hi = travel_range(leg)
    first = []
    for s in travels:
        # the extremes first: a plausible run (nearly every run) needs no index search
        over = np.nonzero(s > hi)[0] if s.max() > hi else ()
        if len(over):
            first.append((over[0], f"the suspension travel {s[over[0]] * 1e3:.0f} mm passes the bump stop's solid "
                                   f"point ({hi * 1e3:.0f} mm)"))
        under = np.nonzero(s < lo)[0] if s.min() < lo else ()
        if len(under):
            first.append((under[0], f"the droop {-s[under[0]] * 1e3:.0f} mm loads the rebound stop with more than "
                                    f"{STOP_LOAD_FACTOR:g} times the static load (limit {-lo * 1e3:.0f} mm)"))
    if roll is not None:
        big = np.nonzero(np.abs(roll) > ROLL_LIMIT)[0]
        if big.size:
            first.append((big[0], f"the body roll {math.degrees(abs(roll[big[0]])):.1f} deg exceeds "
                                  f"{math.degrees(ROLL_LIMIT):.0f} deg, the range of the small-angle model"))
    if first:
        k, why = min(first)
        raise SimulationError(f"{model} run implausible at t = {t[k]:.4f} s: {why}; the road is too rough for "
                              "this suspension or the design is outside its range")
