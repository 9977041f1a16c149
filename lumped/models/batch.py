"""Simulating many designs of one model on one road (optimiser finite differences, landscapes)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lumped.errors import SimulationError
from lumped.models.statespace import check_dt


def check_step(design, dt: float, model: str) -> None:
    """ValueError when RK4 at step ``dt`` [s] is unstable for ``design``: ``check_dt`` against the design's
    ``max_stable_dt``, which is computed only when the cheap bound (``design.certainly_stable``,
    :mod:`lumped.models.stability`) cannot prove the step stable. Same outcome and message as the exact check.

    ``design``: the model parameters (quarter or half car); ``model``: the model's name for the message.
    """
    if not design.certainly_stable(dt):
        check_dt(dt, design.max_stable_dt, model)


def simulate_designs(designs: list, linear_response: Callable, rk4_batch: Callable, respond: Callable,
                     n_rows: int, n_samples: int, dt: float, model: str, buffer: dict | None = None) -> list:
    """Linear designs through ``linear_response(design)`` (None when the run left the linear regime);
    the others together through the parallel RK4 kernel ``rk4_batch(legs, params, outs, status)``, whose
    rows ``respond(design, out)`` turns into a response (or raises SimulationError for an implausible
    run). A diverged or implausible design gives a :class:`SimulationError` in its place rather than
    stopping the batch, and so does a design too stiff for the time step (RK4 would be unstable).

    ``designs``: the model parameter objects (each with ``is_linear``); ``n_rows``: rows of the RK4 output array
    per design (8 for the quarter car, 16 for the half car); ``n_samples``: output samples per design (steps +
    1); ``dt``: the integration step [s], checked against each nonlinear design's stiffest rate; ``model``: the
    model's name for error messages ("quarter car", "half car"); ``buffer``: a dict the caller keeps between
    batches, in which the RK4 output array is kept and reused (a fresh array of a chunk's 20 MB costs its page
    faults, measured 1.5 % of the kernel's time); the responses of a batch are then views into it, valid until
    the next batch with the same buffer. None: a new array per batch.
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
            check_step(d, dt, model)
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
        shape = (len(rk4), n_rows, n_samples)
        outs = None if buffer is None else buffer.get("outs")
        if outs is None or outs.shape[1:] != shape[1:] or outs.shape[0] < shape[0]:
            outs = np.empty(shape)
            if buffer is not None:
                buffer["outs"] = outs
        outs = outs[:len(rk4)]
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

