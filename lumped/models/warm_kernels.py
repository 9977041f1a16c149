"""Compiling the lumped kernels ahead of their first use: numba compiles a kernel the first time a process
calls it with new argument types (a fresh installation compiles all the lumped kernels the cases run in
about 11 CPU-seconds), and keeps it in its cache for later processes. :func:`warm` runs every kernel a case
runs with the argument types the cases use, so a thread or another process can pay that compile while other
work runs (``python -m lumped.models.warm_kernels quarter half`` prints each model's name when it is done),
and :func:`compiled` tells whether the cache holds a model's kernels already."""

from __future__ import annotations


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


if __name__ == "__main__":  # python -m lumped.models.warm_kernels MODEL ...: warm each, a line with its name when done
    import sys

    for name in sys.argv[1:]:
        warm((name,))
        print(name, flush=True)
