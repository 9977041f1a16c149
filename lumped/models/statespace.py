"""State-space form of the linear lumped models, its fast RK4-equivalent integration, and the exact
stationary response variances for a white-noise road velocity (the Lyapunov equation), which score a
linear design without simulating it."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from lumped.errors import SimulationError
from lumped.models import kernels

# RK4's stability boundary is |lambda dt| ~ 2.78 (real axis) / 2.83 (imaginary axis); keep a margin.
RK4_STABILITY_LIMIT = 2.5


@dataclass(frozen=True, eq=False)
class StateSpace:
    """x' = A x + B u, y = C x + D u with named states, inputs and outputs (SI units)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def output_index(self, name: str) -> int:
        """Row of output ``name`` in C and D; an unknown name is a ValueError listing the outputs.

        ``name``: the output's name, one of :attr:`outputs`.
        """
        if name not in self.outputs:
            raise ValueError(f"unknown output {name!r}; outputs are {', '.join(self.outputs)}")
        return self.outputs.index(name)

    def input_index(self, name: str) -> int:
        """Column of input ``name`` in B and D; an unknown name is a ValueError listing the inputs.

        ``name``: the input's name, one of :attr:`inputs`.
        """
        if name not in self.inputs:
            raise ValueError(f"unknown input {name!r}; inputs are {', '.join(self.inputs)}")
        return self.inputs.index(name)

    def frequency_response(self, f, input_name: str | dict, output_name: str) -> np.ndarray:
        """Complex response at frequencies f [Hz] from an input to an output.

        ``input_name`` may be a dict {input: weight}, which gives the response to a combination of inputs
        driven together (e.g. a road height and its rate, {"z_r": 1, "zd_r": 1j*w} is built for you by
        :meth:`road_response`).

        ``f``: frequencies [Hz]; ``input_name``: an input's name, or {input: weight} where a weight is a number
        or a function of s = j 2 pi f [rad/s] (called once with the array of every frequency's s);
        ``output_name``: the output's name.

        All frequencies are solved in one batch ((s I - A) x = B u, numpy's LAPACK solve of each matrix): the
        Bode figures ask for about a thousand frequencies per response, and a Python loop of single solves
        was 30-60x the time (the same bits on the shipped cases' Bode data).
        """
        f = np.asarray(f, dtype=float)
        weights = {input_name: 1.0} if isinstance(input_name, str) else dict(input_name)
        o = self.output_index(output_name)
        n = self.A.shape[0]
        s = 2j * np.pi * f.ravel()
        u = np.zeros((s.size, len(self.inputs)), dtype=complex)
        for name, wgt in weights.items():
            u[:, self.input_index(name)] = wgt(s) if callable(wgt) else wgt
        rhs = (u @ self.B.T.astype(complex))[:, :, None]
        x = np.linalg.solve(s[:, None, None] * np.eye(n) - self.A, rhs)[:, :, 0]
        return (x @ self.C[o].astype(complex) + u @ self.D[o].astype(complex)).reshape(f.shape)

    def road_response(self, f, output_name: str, heights: dict[str, float], rates: dict[str, str]) -> np.ndarray:
        """Response to road heights where each height input has a paired rate input (rate = s * height).

        ``heights`` maps height inputs to their amplitude [m] (e.g. {"z_rL": 1, "z_rR": -1}); ``rates`` maps each
        height input to its rate input name (e.g. {"z_rL": "zd_rL", ...}).

        ``f``: frequencies [Hz]; ``output_name``: the output's name.
        """
        weights: dict = {}
        for name, amp in heights.items():
            weights[name] = amp
            weights[rates[name]] = (lambda a: (lambda s: a * s))(amp)
        return self.frequency_response(f, weights, output_name)

    @property
    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)


def rk4_stable_dt(A: np.ndarray) -> float:
    """Largest RK4 step [s] with margin for x' = A x.

    ``A``: the state matrix (nx, nx) [1/s and the ratios of the state units].
    """
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    return RK4_STABILITY_LIMIT / rho


def check_dt(dt: float, limit: float, model: str) -> None:
    """Raise ValueError when the RK4 step ``dt`` exceeds the design's stability limit (the message gives both in
    ms).

    ``dt``: the integration step [s]; ``limit``: the largest stable step, from :func:`rk4_stable_dt` [s];
    ``model``: the model's name for the message ("quarter car", "half car").
    """
    if dt > limit:
        raise ValueError(f"time step {dt * 1e3:.3g} ms is too large for a stable {model} simulation "
                         f"(RK4 needs dt <= {limit * 1e3:.3g} ms for this design)")


def integrate_linear(ss: StateSpace, U: np.ndarray, dt: float, model: str, Cy: np.ndarray, Dy: np.ndarray,
                     y0: np.ndarray, stable: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """States X (nx, n+1) on the output grid for inputs U (m, 2n+1) on the half-step grid, from the
    RK4-equivalent linear recurrence (:func:`lumped.models.kernels.rk4_matrices`), so the numbers equal those of
    the RK4 kernels to rounding; and the output rows Y = Cy X + Dy u + y0 computed alongside.

    ``ss``: the linear model; ``U``: inputs on the half-step grid (m, 2n+1) [SI unit of each input],
    in the order of ``ss.inputs``; ``dt``: the step [s]; ``model``: the model's name for the step-size error; ``Cy``,
    ``Dy``: output matrices of the rows to compute (ny, nx) and (ny, m) [output unit per state or input unit];
    ``y0``: constant offsets added to the rows (ny,) [unit of each output], e.g. static loads; ``stable``: True
    when the caller has proven the step stable (the models' ``certainly_stable``, a bound of the same system
    matrix over every rate up to the leg's steepest), which skips the eigenvalues of the exact check.
    """
    if not stable:
        check_dt(dt, rk4_stable_dt(ss.A), model)
    P, Q0, Qh, Q1 = kernels.rk4_matrices(ss.A, ss.B, dt)
    nx, m = ss.B.shape
    n = (U.shape[1] - 1) // 2
    X = np.empty((nx, n + 1))
    Y = np.empty((Cy.shape[0], n + 1))
    # the inputs as a read-only view always: a road's cached arrays are read-only and others are not, and
    # each flavour would be a signature of its own to compile
    U = np.ascontiguousarray(U).view()
    U.flags.writeable = False
    # the quarter car's own form (the same bits, faster; see kernels.quarter_car_linear)
    kernel = kernels.quarter_car_linear if (nx, m, Cy.shape[0]) == (4, 2, 2) else \
        kernels.linear_states_kernel(nx, m, Cy.shape[0])
    bad = kernel(
        np.ascontiguousarray(P.T), np.ascontiguousarray(np.hstack([Q0, Qh, Q1]).T), np.ascontiguousarray(Cy.T),
        np.ascontiguousarray(Dy.T), np.ascontiguousarray(y0, dtype=float), U, X, Y)
    if bad >= 0:
        raise SimulationError(f"{model} simulation diverged at t = {bad * dt:.4f} s (non-finite state)")
    return X, Y


def output_rows(Cy: np.ndarray, Dy: np.ndarray, y0: np.ndarray, X: np.ndarray, U0: np.ndarray, rows) -> np.ndarray:
    """Rows of Y = Cy X + Dy U0 + y0 (only those asked for): X (nx, n), U0 (m, n) inputs at the output times.

    ``Cy``, ``Dy``: output matrices (ny, nx) and (ny, m) [output unit per state or input unit]; ``y0``: constant
    offsets (ny,) [unit of each output]; ``X``: states (nx, n) [SI unit of each state]; ``U0``: inputs at the
    output times (m, n) [SI unit of each input]; ``rows``: indices of the rows of Y to compute.
    """
    rows = list(rows)
    Y = Cy[rows] @ X
    Y += Dy[rows] @ U0  # in place: the same operations as Cy X + Dy U0 + y0, one temporary fewer
    Y += y0[rows, None]
    return Y


@lru_cache(maxsize=64)
def _realisation(b: tuple[float, ...], a: tuple[float, ...]):
    """State-space realisation of b(s) / a(s), cached (scipy's tf2ss costs more than the Lyapunov solve)."""
    from scipy.signal import tf2ss

    return tf2ss(b, a)


def filtered_output(ss: StateSpace, output: str, sections, name: str) -> StateSpace:
    """``ss`` with one more output ``name``: output ``output`` passed through the cascade of analog
    ``sections`` [(b, a), ...] (coefficients in descending powers of s, s in rad/s; each proper), whose
    states are appended to the model's (named ``name[i]``). With a frequency weighting's sections
    (:func:`lumped.evaluation.iso2631.weighting_sections`) the weighted output's stationary variance
    follows from :func:`white_noise_variances` like any other output's."""
    A, B = ss.A, ss.B
    cy, dy = ss.C[ss.output_index(output)][None, :], ss.D[ss.output_index(output)][None, :]
    for b, a in sections:
        af, bf, cf, df = _realisation(tuple(map(float, b)), tuple(map(float, a)))
        n, k = A.shape[0], af.shape[0]
        A = np.block([[A, np.zeros((n, k))], [bf @ cy, af]])
        B = np.vstack([B, bf @ dy])
        cy = np.hstack([df @ cy, cf])
        dy = df @ dy
    n0 = ss.A.shape[0]
    pad = np.zeros((ss.C.shape[0], A.shape[0] - n0))
    states = ss.states + tuple(f"{name}[{i}]" for i in range(A.shape[0] - n0))
    return StateSpace(A, B, np.vstack([np.hstack([ss.C, pad]), cy]), np.vstack([ss.D, dy]), states, ss.inputs,
                      ss.outputs + (name,))


def kronecker_sum(A: np.ndarray) -> np.ndarray:
    """I kron A + A kron I for row-major vec, built by broadcasting: the matrix K of the Lyapunov equation
    A S + S A^T = -Q as K vec(S) = -vec(Q). Linear in ``A``.

    ``A``: square system matrix (n, n) [1/s]."""
    n = A.shape[0]
    eye = np.eye(n)
    # K[(i, j), (k, l)] = A[i, k] delta[j, l] + delta[i, k] A[j, l]
    K = A[:, None, :, None] * eye[None, :, None, :] + eye[:, None, :, None] * A[None, :, None, :]
    return K.reshape(n * n, n * n)


def lyapunov(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """The solution S of A S + S A^T + Q = 0. For the small systems here (n <= 10 states) as the linear
    system (I kron A + A kron I) vec(S) = -vec(Q), built by broadcasting: a 4-state model solves in
    about 15 us, where scipy.linalg.solve_continuous_lyapunov (Bartels-Stewart, used for larger n) spends
    about 100 us in validation and the Schur form.

    ``A``: a stable state matrix (n, n) [1/s and the ratios of the state units]; ``Q``: the symmetric forcing
    term (n, n), e.g. G W G^T [products of the state units per second].
    """
    n = A.shape[0]
    if n > 10:
        from scipy.linalg import solve_continuous_lyapunov

        return solve_continuous_lyapunov(A, -Q)
    S = np.linalg.solve(kronecker_sum(A), -Q.reshape(n * n)).reshape(n, n)
    return 0.5 * (S + S.T)


def white_noise_variances(ss: StateSpace, outputs, heights, rates, intensity) -> dict[str, float]:
    """Exact stationary variances of ``outputs`` when each road height input is the integral of a white
    noise: the road *velocity* is white, as an ISO 8608 road of waviness 2 without tyre enveloping is.

    ``heights`` names the height inputs (e.g. ("z_r",)), ``rates`` their rate inputs in the same order
    (("zd_r",)); ``intensity`` W [m^2/s] is the two-sided spectral density of the rate,
    E[w(t) w(t + tau)] = W delta(tau) (a scalar, or a matrix of cross-intensities between the tracks:
    W * ones((2, 2)) for identical tracks, W * eye(2) for independent ones). For an ISO 8608 road,
    W = 2 pi^2 G_d(n0) n0^2 v (:func:`lumped.study.analytic.white_noise_intensity`).

    The road height itself is a random walk, so the states are taken relative to it: with E the static
    gain of the states to a unit height (-A^-1 B_h), xi = x - E h obeys xi' = A xi + (B_w - E) w, whose
    covariance S solves the Lyapunov equation A S + S A^T + G W G^T = 0 (:func:`lyapunov`). An output
    that follows the absolute road level (z_s, z_u) or passes the white rate straight through (the tyre
    force or wheel acceleration with tyre damping) has no finite variance: ValueError naming it. So does
    an unstable A. Returns {output: variance} in the output's unit squared.

    ``ss``: the linear model; ``outputs``: names of the outputs whose variances are wanted.
    """
    outputs = tuple(outputs)
    hi = [ss.input_index(h) for h in heights]
    ri = [ss.input_index(r) for r in rates]
    if len(hi) != len(ri) or not hi:
        raise ValueError("give one rate input per height input")
    A = ss.A
    if np.max(np.linalg.eigvals(A).real) >= 0.0:
        raise ValueError("the system is not asymptotically stable: no stationary response")
    E = -np.linalg.solve(A, ss.B[:, hi])
    G = ss.B[:, ri] - E
    W = np.asarray(intensity, dtype=float)
    W = W * np.eye(len(hi)) if W.ndim == 0 else W
    if W.shape != (len(hi), len(hi)):
        raise ValueError(f"intensity must be a scalar or a {len(hi)} x {len(hi)} matrix, got shape {W.shape}")
    rows = [ss.output_index(name) for name in outputs]
    C = ss.C[rows]
    level = np.abs(C @ E + ss.D[np.ix_(rows, hi)]) > 1e-9 * (1.0 + np.abs(C).max(axis=1, keepdims=True))
    through = ss.D[np.ix_(rows, ri)] != 0.0
    for j, name in enumerate(outputs):
        if level[j].any():
            raise ValueError(f"output {name} follows the absolute road level: it has no stationary variance")
        if through[j].any():
            raise ValueError(f"output {name} passes the white road velocity straight through (e.g. tyre "
                             "damping): its variance is infinite")
    S = lyapunov(A, G @ W @ G.T)
    return dict(zip(outputs, map(float, np.einsum("ij,jk,ik->i", C, S, C))))
