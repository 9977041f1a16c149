"""The lumped ride models: the quarter car of the front corner (paper eq. 1-4) and the half car of the
rear axle (eq. 5-12), their linear state-space forms, the compiled RK4 kernels with the packed format of
the characteristics they read (:mod:`~lumped.models.kernels`), batch simulation and the labelled time
response."""

import os

# numba's OpenMP threading layer (``parallel=True`` batch kernels) lets idle threads spin by default, which
# cost 8-27 % more CPU time in a landscape at the same wall time (docs/performance.md, "What makes the
# lumped models fast") and takes a core from the full-car workers running beside it. libgomp reads the
# policy when it loads, at the first parallel call, so setting it here (before any kernel runs) suffices;
# a value the user set is kept.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
