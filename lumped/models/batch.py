"""Simulating many designs of one model on one road (optimiser finite differences, landscapes)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lumped.errors import SimulationError
from lumped.models.statespace import check_dt


def simulate_designs(designs: list, linear_response: Callable, rk4_batch: Callable, respond: Callable,
                     n_rows: int, n_samples: int, dt: float, model: str) -> list:
    """Linear designs through ``linear_response(design)`` (None when the run left the linear regime);
    the others together through the parallel RK4 kernel ``rk4_batch(legs, params, outs, status)``, whose
    rows ``respond(design, out)`` turns into a response (or raises SimulationError for an implausible
    run). A diverged or implausible design gives a :class:`SimulationError` in its place rather than
    stopping the batch, and so does a design too stiff for the time step (RK4 would be unstable).

    ``designs``: the model parameter objects (each with ``is_linear``); ``n_rows``: rows of the RK4 output array
    per design (8 for the quarter car, 16 for the half car); ``n_samples``: output samples per design (steps +
    1); ``dt``: the integration step [s], checked against each nonlinear design's stiffest rate; ``model``: the
    model's name for error messages ("quarter car", "half car").
    """
    res: list = [None] * len(designs)
    rk4 = []
    for i, d in enumerate(designs):
        if d.is_linear:
            try:
                r = linear_response(d)
            except SimulationError as e:
                res[i] = e
                continue
            except ValueError as e:  # too stiff for the time step
                res[i] = SimulationError(str(e))
                continue
            if r is not None:
                res[i] = r
                continue
        try:
            check_dt(dt, d.max_stable_dt, model)
        except ValueError as e:
            res[i] = SimulationError(str(e))
            continue
        rk4.append(i)
    if rk4:
        packs = [designs[i].packed() for i in rk4]
        width = max(lp.size for lp, _ in packs)
        legs = np.zeros((len(rk4), width))
        for j, (lp, _) in enumerate(packs):
            legs[j, :lp.size] = lp
        params = np.array([pp for _, pp in packs])
        outs = np.empty((len(rk4), n_rows, n_samples))
        status = np.empty(len(rk4), dtype=np.int64)
        rk4_batch(legs, params, outs, status)
        for j, i in enumerate(rk4):
            if status[j] >= 0:
                res[i] = SimulationError(f"{model} simulation diverged at t = {status[j] * dt:.4f} s")
                continue
            try:
                res[i] = respond(designs[i], outs[j])
            except SimulationError as e:  # an implausible run (lumped.models.guards)
                res[i] = e
    return res


def warm(models: tuple[str, ...] = ("quarter", "half")) -> None:
    """Compile, or load from numba's cache, the kernels the cases of ``models`` run, with the argument types
    they run them with: a nonlinear and a linear design of the shipped vehicle on a 0.2 s road, each alone and
    in a batch. The first use of a kernel in a fresh installation compiles it (seconds); calling this in a
    thread or another process while other work runs takes that off the critical path.

    ``models``: "quarter" and/or "half".
    """
    from lumped.excitation import inputs
    from lumped.models import half_car, quarter_car
    from lumped.vehicle.description import load_vehicle

    vehicle = load_vehicle()
    road = inputs.sine(0.01, 2.0, 0.2, 1e-3)
    for model in models:
        if model == "quarter":
            designs = [quarter_car.QuarterCarParams.from_vehicle(vehicle, "nonlinear", "nonlinear"),
                       quarter_car.QuarterCarParams.from_vehicle(vehicle, "linear", "linear")]
            quarter_car.simulate_batch(designs, road)
            quarter_car.simulate(designs[0], road)
        elif model == "half":
            designs = [half_car.HalfCarParams.from_vehicle(vehicle, "nonlinear", "nonlinear"),
                       half_car.HalfCarParams.from_vehicle(vehicle, "linear", "linear")]
            half_car.simulate_batch(designs, road, road)
            half_car.simulate(designs[0], road, road)
        else:
            raise ValueError(f"unknown model {model!r}: 'quarter' or 'half'")


_BATCH_KERNELS = {"quarter": "quarter_car_batch", "half": "half_car_batch"}


def compiled(model: str) -> bool:
    """Whether numba's cache holds ``model``'s batch kernel (compiled last by :func:`warm`) for the present
    source, i.e. whether its first use loads rather than compiles; False when that cannot be told.

    ``model``: "quarter" or "half".
    """
    from lumped.models import kernels

    try:
        return bool(getattr(kernels, _BATCH_KERNELS[model])._cache._cache_file._load_index())
    except Exception:  # numba's cache internals changed: assume a compile is needed
        return False


if __name__ == "__main__":  # python -m lumped.models.batch MODEL ...: warm each, a line with its name when done
    import sys

    for name in sys.argv[1:]:
        warm((name,))
        print(name, flush=True)
