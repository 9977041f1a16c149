"""ISO 2631-1:1997 whole-body vibration: frequency weightings and evaluation quantities.

Frequency weightings
--------------------
Each weighting is the product of four analog sections (ISO 2631-1 Annex A, the same formulae as
ISO 8041-1:2017 Formulae (1)-(5)), with p = j*2*pi*f and w_i = 2*pi*f_i:

* band-limiting high-pass  H_h = 1 / (1 + sqrt(2)*w1/p + (w1/p)^2)
* band-limiting low-pass   H_l = 1 / (1 + sqrt(2)*p/w2 + (p/w2)^2)
* a-v transition           H_t = (1 + p/w3) / (1 + p/(Q4*w4) + (p/w4)^2)   (numerator 1 if f3 = inf)
* upward step              H_s = (w5/w6)^2 * (1 + p/(Q5*w5) + (p/w5)^2) / (1 + p/(Q6*w6) + (p/w6)^2)

times the gain K (1 for all ISO 2631-1 weightings). Parameters are in :data:`WEIGHTINGS`
(ISO 2631-1 Annex A; sources and cross-checks in ../shared/notes/standards.md A.2).
:func:`weighting_response` evaluates this analog definition exactly.

Discretisation (:func:`design_weighting`)
-----------------------------------------
The weighting is realised as one second-order section (scipy ``sos`` row) per analog section:

* high-pass and upward step: bilinear transform pre-warped at the section's pole frequency. Both are
  flat at high frequency, so the bilinear frequency warping costs nothing there.
* a-v transition and low-pass ("matched", the default): poles mapped exactly, z = exp(s/fs), and the
  numerator chosen so that the digital magnitude equals the analog one at DC, at the section frequency
  and at the Nyquist frequency (M. Vicanek, "Matched second order digital filters", 2016). These two
  sections roll off above their corner, which is where the bilinear warping hurts.

Measured on the digital filters (tests/test_iso2631.py), 0.1-80 Hz:

==========  =======================  ===========================
fs          "matched" (default)      "bilinear" (all sections)
==========  =======================  ===========================
500 Hz      -2.8 % at 80 Hz          -5.7 % at 80 Hz
1 kHz       -0.79 % at 80 Hz         -1.4 % at 80 Hz
2 kHz       -0.20 % at 80 Hz         -0.35 % at 80 Hz
==========  =======================  ===========================

The matched filters lead the analog phase by a constant ~0.3-0.7 sample (a pure time shift, which no
ISO 2631 quantity depends on); after removing that shift the phase error is below 0.1 deg at 1 kHz.
The bilinear filters have up to 1.2 deg phase error at 80 Hz, 1 kHz.

Sampling-rate rule: ``fs >= 5 * f2`` (f2 = upper band-limit frequency; 500 Hz for Wk, Wd, Wc, We, Wj,
Wb, Wm; 3.15 Hz for Wf). At that limit the "matched" magnitude error is within 3 % up to 0.8*f2 and
within 1 % up to 0.4*f2. Lower rates raise ValueError; resample first (scipy.signal.resample_poly).

Filtering (:func:`apply_weighting`) is causal (scipy.signal.sosfilt), as an ISO 8041 instrument does;
the filter starts at rest, so the first seconds carry the filter transient (the 0.4 Hz band limit of Wk
settles in about 3 s): cut them with ``t_cut`` or :func:`lumped.signals.cut_transient` after weighting.
Many signals at once (rows of a 2-D array, e.g. the runs of a landscape's batch) are filtered side by side
by a compiled loop that gives sosfilt's values to the bit (a filter on one signal waits for its own
multiply-add chain: 0.22 ms for 20 s at 1 kHz, 0.09 ms per signal in rows of 16).

Evaluation quantities
---------------------
weighted r.m.s. (ISO 2631-1 eq. 1), running r.m.s. (eq. 2 linear, eq. 3 exponential), MTVV (eq. 4),
VDV (eq. 5), crest factor (clause 6.2), vibration total value (eq. 10) with the multiplying factors
of clauses 7.2.3 (health) and 8.2 (comfort), the comfort reaction scale (Annex C.2.3) and the
clause 6.3.3 ratios that say when the basic r.m.s. method is not enough.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import signal as sps

from lumped.signals import as_signal

__all__ = [
    "AXIS_FACTORS",
    "COMFORT_SCALE",
    "WEIGHTINGS",
    "AxisFactors",
    "ChannelEvaluation",
    "WeightingParameters",
    "apply_weighting",
    "comfort_reaction",
    "crest_factor",
    "cut_index",
    "design_weighting",
    "evaluate",
    "min_sampling_rate",
    "msdv",
    "mtvv",
    "running_rms",
    "vdv",
    "vibration_total_value",
    "weighted_rms",
    "weighting_sections",
    "weighting_response",
    "window_samples",
]

_INF = math.inf


@dataclass(frozen=True)
class WeightingParameters:
    """Corner frequencies [Hz], quality factors [-] and gain [-] of one frequency weighting.

    ``math.inf`` for a frequency means the section (or its numerator, for f3) is absent.
    """

    kind: str
    use: str
    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float
    q5: float
    f6: float
    q6: float
    gain: float = 1.0


# ISO 2631-1:1997 Annex A (Wk, Wd, Wf, Wc, We, Wj); Wb from ISO 2631-4 / BS 6841 (K = 1.024, ISO 8041
# normalisation); Wm from ISO 2631-2:2003. Cross-checked in four public implementations (standards.md A.2).
WEIGHTINGS: dict[str, WeightingParameters] = {
    p.kind: p
    for p in (
        WeightingParameters("Wk", "z-axis seat, standing, feet (health, comfort)",
                            0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
        WeightingParameters("Wd", "x- and y-axis seat and standing",
                            0.4, 100.0, 2.0, 2.0, 0.63, _INF, 1.0, _INF, 1.0),
        WeightingParameters("Wc", "x-axis seat back",
                            0.4, 100.0, 8.0, 8.0, 0.63, _INF, 1.0, _INF, 1.0),
        WeightingParameters("We", "rotational rx, ry, rz (seat)",
                            0.4, 100.0, 1.0, 1.0, 0.63, _INF, 1.0, _INF, 1.0),
        WeightingParameters("Wf", "z-axis motion sickness",
                            0.08, 0.63, _INF, 0.25, 0.86, 0.0625, 0.80, 0.10, 0.80),
        WeightingParameters("Wj", "x-axis head, recumbent",
                            0.4, 100.0, _INF, _INF, 1.0, 3.75, 0.91, 5.32, 0.91),
        WeightingParameters("Wb", "z-axis seat, rail vehicles (ISO 2631-4, BS 6841)",
                            0.4, 100.0, 16.0, 16.0, 0.55, 2.5, 0.90, 4.0, 0.95, 1.024),
        WeightingParameters("Wm", "buildings (ISO 2631-2)",
                            10.0**-0.1, 100.0, 1.0 / (0.028 * 2.0 * math.pi), 1.0 / (0.028 * 2.0 * math.pi),
                            0.5, _INF, 1.0, _INF, 1.0),
    )
}

_METHODS = ("matched", "bilinear")
_FS_FACTOR = 5.0  # fs >= 5 * f2, see the module docstring


def _parameters(kind: str) -> WeightingParameters:
    try:
        return WEIGHTINGS[kind]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown frequency weighting {kind!r}; known: {', '.join(sorted(WEIGHTINGS))}"
        ) from None


@dataclass(frozen=True)
class _Section:
    """One analog section b(s)/a(s), coefficients in descending powers of s; ``w`` [rad/s] its frequency."""

    role: str  # "highpass", "lowpass", "transition", "step"
    b: tuple[float, ...]
    a: tuple[float, ...]
    w: float


def _sections(p: WeightingParameters) -> list[_Section]:
    """The analog sections of ISO 2631-1 Annex A (ISO 8041-1 Formulae (1)-(4)) as polynomials in s."""
    w1, w2 = 2 * math.pi * p.f1, 2 * math.pi * p.f2
    sqrt2 = math.sqrt(2.0)
    out = [
        # H_h = s^2 / (s^2 + sqrt2*w1*s + w1^2)
        _Section("highpass", (1.0, 0.0, 0.0), (1.0, sqrt2 * w1, w1 * w1), w1),
        # H_l = w2^2 / (s^2 + sqrt2*w2*s + w2^2)
        _Section("lowpass", (w2 * w2,), (1.0, sqrt2 * w2, w2 * w2), w2),
    ]
    if math.isfinite(p.f4):
        w4 = 2 * math.pi * p.f4
        # H_t = w4^2 (1 + s/w3) / (s^2 + w4/Q4 s + w4^2)
        num = (w4 * w4,) if not math.isfinite(p.f3) else (w4 * w4 / (2 * math.pi * p.f3), w4 * w4)
        out.append(_Section("transition", num, (1.0, w4 / p.q4, w4 * w4), w4))
    if math.isfinite(p.f5):
        w5, w6 = 2 * math.pi * p.f5, 2 * math.pi * p.f6
        # H_s = (w5/w6)^2 (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2)
        #     = (s^2 + w5/Q5 s + w5^2) / (s^2 + w6/Q6 s + w6^2)
        out.append(_Section("step", (1.0, w5 / p.q5, w5 * w5), (1.0, w6 / p.q6, w6 * w6), w6))
    return out


def weighting_response(kind: str, f) -> np.ndarray:
    """Analog frequency response H(j*2*pi*f) of weighting ``kind`` (the definition, ISO 2631-1 Annex A).

    Parameters
    ----------
    kind : str
        "Wk", "Wd", "Wc", "We", "Wf", "Wj", "Wb" or "Wm".
    f : array-like
        Frequencies [Hz], >= 0.

    Returns
    -------
    numpy.ndarray (complex)
        Dimensionless weighting factor; ``abs()`` gives the tabulated weighting factor.
    """
    p = _parameters(kind)
    f = np.asarray(f, dtype=np.float64)
    if not np.all(np.isfinite(f)) or np.any(f < 0.0):
        raise ValueError("frequencies must be finite and non-negative (Hz)")
    s = 2j * np.pi * f
    h = np.full(s.shape, p.gain, dtype=np.complex128)
    for sec in _sections(p):
        h *= np.polyval(sec.b, s) / np.polyval(sec.a, s)
    return h


def weighting_sections(kind: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """The analog weighting ``kind`` (e.g. "Wk") as a cascade of rational sections b(s) / a(s) (those of the module
    docstring, the gain K in the first), coefficients in descending powers of s (s in rad/s). A cascade of
    second-order sections stays well conditioned where the product polynomial (eighth order for Wk, poles from 2.5
    to 630 rad/s) would not. Every weighting is strictly proper (the band-limiting low-pass), so a linear model's
    weighted output has a finite variance under a white input (:func:`lumped.models.statespace.filtered_output`)."""
    p = _parameters(kind)
    out = [(np.array(sec.b, dtype=float), np.array(sec.a, dtype=float)) for sec in _sections(p)]
    out[0] = (p.gain * out[0][0], out[0][1])
    return out


def min_sampling_rate(kind: str) -> float:
    """Lowest sampling rate [Hz] accepted for weighting ``kind``: 5 times its upper band limit f2."""
    return _FS_FACTOR * _parameters(kind).f2


def _check_fs(kind: str, fs: float) -> float:
    try:
        fs = float(fs)
    except (TypeError, ValueError):
        raise ValueError(f"fs must be a number in Hz, got {fs!r}") from None
    if not math.isfinite(fs) or fs <= 0.0:
        raise ValueError(f"fs must be a positive, finite sampling rate in Hz, got {fs!r}")
    fs_min = min_sampling_rate(kind)
    if fs < fs_min:
        raise ValueError(
            f"fs = {fs:g} Hz is too low for weighting {kind}: it needs fs >= {fs_min:g} Hz "
            f"(5 x its {_parameters(kind).f2:g} Hz upper band limit) to stay within 3 % up to "
            f"{0.8 * _parameters(kind).f2:g} Hz; resample the signal first (e.g. scipy.signal.resample_poly)"
        )
    return fs


def _bilinear_prewarped(sec: _Section, fs: float) -> np.ndarray:
    """Bilinear transform of one section, pre-warped so that frequency ``sec.w`` maps exactly."""
    fs_warp = sec.w / (2.0 * math.tan(sec.w / (2.0 * fs)))
    bz, az = sps.bilinear(np.asarray(sec.b), np.asarray(sec.a), fs=fs_warp)
    bz = np.concatenate([np.asarray(bz, dtype=float), np.zeros(3 - len(bz))])
    az = np.concatenate([np.asarray(az, dtype=float), np.zeros(3 - len(az))])
    return np.concatenate([bz / az[0], az / az[0]])


def _matched(sec: _Section, fs: float) -> np.ndarray:
    """Pole-matched section whose magnitude equals the analog one at DC, at ``sec.w`` and at Nyquist.

    Poles: z = exp(s_p / fs). With phi = sin^2(omega/2), the squared magnitude of a numerator
    b0 + b1 z^-1 + b2 z^-2 is the quadratic c0 + c1 phi + c2 phi^2, where c0 = (b0+b1+b2)^2,
    c0 + c1 + c2 = (b0-b1+b2)^2 and c2 = 16 b0 b2 (as in Vicanek 2016). The three target magnitudes
    fix c0, c1, c2; the numerator is their minimum-phase factorisation.
    """
    poles = np.roots(sec.a)
    zp = np.exp(poles / fs)
    az = np.real(np.poly(zp))

    def denom_sq(omega: float) -> float:  # |A(e^{j omega})|^2 in product form (accurate near DC)
        e = np.exp(-1j * omega)
        return float(np.abs((1.0 - zp[0] * e) * (1.0 - zp[1] * e)) ** 2)

    def analog_sq(w: float) -> float:
        s = 1j * w
        return float(np.abs(np.polyval(sec.b, s) / np.polyval(sec.a, s)) ** 2)

    omega_m = sec.w / fs
    t0 = analog_sq(0.0) * denom_sq(0.0)
    tn = analog_sq(math.pi * fs) * denom_sq(math.pi)
    tm = analog_sq(sec.w) * denom_sq(omega_m)
    phi_m = math.sin(omega_m / 2.0) ** 2
    c1 = (tm - t0 - (tn - t0) * phi_m**2) / (phi_m * (1.0 - phi_m))
    c2 = tn - t0 - c1
    s_sum = math.sqrt(t0)  # b0 + b1 + b2 (positive DC gain)
    best = None
    for d in (math.sqrt(tn), -math.sqrt(tn)):  # b0 - b1 + b2 has either sign
        b1 = 0.5 * (s_sum - d)
        s02, p02 = 0.5 * (s_sum + d), c2 / 16.0  # b0 + b2 and b0 * b2
        disc = s02 * s02 - 4.0 * p02
        if disc < 0.0:
            continue
        r = math.sqrt(disc)
        roots = sorted(((s02 + r) / 2.0, (s02 - r) / 2.0), key=abs, reverse=True)
        bz = np.array([roots[0], b1, roots[1]])  # |b0| >= |b2|: zeros inside the unit circle
        _, hd = sps.freqz(bz, az, worN=[sec.w / (2 * math.pi)], fs=fs)
        ha = np.polyval(sec.b, 1j * sec.w) / np.polyval(sec.a, 1j * sec.w)
        phase_error = abs(np.angle(hd[0] / ha))
        if best is None or phase_error < best[0]:
            best = (phase_error, bz)
    if best is None:  # never happens for the ISO parameter sets at fs >= 5 f2 (tested); be loud if it does
        raise RuntimeError(f"no real matched factorisation for the {sec.role} section at fs = {fs:g} Hz")
    return np.concatenate([best[1], az])


@functools.lru_cache(maxsize=64)
def _design_cached(kind: str, fs: float, method: str) -> np.ndarray:
    sos = []
    for sec in _sections(_parameters(kind)):
        if method == "matched" and sec.role in ("lowpass", "transition"):
            sos.append(_matched(sec, fs))
        else:
            sos.append(_bilinear_prewarped(sec, fs))
    sos = np.array(sos)
    sos[0, :3] *= _parameters(kind).gain
    sos.setflags(write=False)
    return sos


def design_weighting(kind: str, fs: float, method: str = "matched") -> np.ndarray:
    """Digital second-order sections of weighting ``kind`` for sampling rate ``fs`` [Hz].

    Parameters
    ----------
    kind : str
        "Wk", "Wd", "Wc", "We", "Wf", "Wj" (ISO 2631-1), "Wb" (ISO 2631-4) or "Wm" (ISO 2631-2).
    fs : float
        Sampling rate [Hz]; must be at least :func:`min_sampling_rate` (5 x the upper band limit f2).
    method : str
        "matched" (default; pole-matched, magnitude-matched low-pass and transition sections) or
        "bilinear" (every section bilinear, pre-warped at its pole frequency). See the module docstring
        for the measured accuracy of both.

    Returns
    -------
    numpy.ndarray, shape (n_sections, 6)
        scipy ``sos`` array (b0, b1, b2, a0=1, a1, a2 per row), usable with ``scipy.signal.sosfilt``.
    """
    fs = _check_fs(kind, fs)
    if method not in _METHODS:
        raise ValueError(f"unknown discretisation method {method!r}; use one of {_METHODS}")
    return _design_cached(kind, fs, method).copy()


def apply_weighting(signal, fs: float, kind: str, *, method: str = "matched", initial: str = "zero",
                    axis: int = -1) -> np.ndarray:
    """Frequency-weight ``signal`` (causal filtering, like an ISO 8041 instrument).

    Parameters
    ----------
    signal : array-like
        Unweighted acceleration [m/s^2] (rad/s^2 for We), uniformly sampled at ``fs``.
    fs : float
        Sampling rate [Hz], at least :func:`min_sampling_rate` of ``kind``.
    kind : str
        Weighting name, e.g. "Wk" (vertical), "Wd" (horizontal), "We" (rotational), "Wf" (motion sickness).
    method : str
        Discretisation, see :func:`design_weighting`.
    initial : str
        "zero": the filter starts at rest (an instrument switched on at the first sample).
        "steady": the filter starts in the steady state of a signal that was constant at its first value
        before t = 0; this removes the start-up transient of a constant offset (e.g. gravity).
    axis : int
        Time axis of ``signal``.

    Returns
    -------
    numpy.ndarray
        The weighted signal, same shape and unit as ``signal``.
    """
    x = as_signal(signal, "signal")
    sos = design_weighting(kind, fs, method)
    if initial == "zero":
        if x.ndim >= 2 and axis in (-1, x.ndim - 1):
            return _filter_rows(sos, x)
        return sps.sosfilt(sos, x, axis=axis)
    if initial == "steady":
        xm = np.moveaxis(x, axis, -1)
        zi_unit = sps.sosfilt_zi(sos)  # state after a unit step has settled, (n_sections, 2)
        zi = zi_unit.reshape((sos.shape[0],) + (1,) * (xm.ndim - 1) + (2,)) * xm[np.newaxis, ..., :1]
        y, _ = sps.sosfilt(sos, xm, axis=-1, zi=zi)
        return np.moveaxis(y, -1, axis)
    raise ValueError(f"initial must be 'zero' or 'steady', got {initial!r}")


_ROWS = 16  # signals filtered side by side: 16 measured 0.086 ms a signal, 32 0.109 ms (the cache)


def _filter_rows(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``sps.sosfilt(sos, x, axis=-1)`` from rest, to the bit, for ``x`` with two or more axes: the rows filtered
    side by side by :func:`lumped.evaluation.kernels.weighted_rows`, in groups of :data:`_ROWS`."""
    from lumped.evaluation import kernels

    rows = np.ascontiguousarray(x.reshape(-1, x.shape[-1]))
    if not rows.flags.writeable:  # a read-only array would be a signature of its own to compile
        rows = rows.copy()
    out = np.empty_like(rows)
    for i in range(0, rows.shape[0], _ROWS):
        kernels.weighted_rows(rows[i:i + _ROWS], sos, out[i:i + _ROWS])
    return out.reshape(x.shape)


def cut_index(n_samples: int, fs: float, t_cut: float) -> int:
    """Index of the first sample kept when the first ``t_cut`` [s] of a weighted signal of ``n_samples``
    samples at ``fs`` [Hz] are cut (ValueError if the cut is negative, not finite or leaves nothing).

    ``n_samples``: length of the signal [samples]; ``fs``: its sampling rate [Hz]; ``t_cut``: the part cut
    from its start [s].
    """
    t_cut = float(t_cut)
    if not math.isfinite(t_cut) or t_cut < 0.0:
        raise ValueError(f"t_cut must be a finite, non-negative time in seconds, got {t_cut!r}")
    first = int(round(t_cut * fs))
    if first >= n_samples:
        raise ValueError(f"t_cut = {t_cut:g} s leaves nothing of a {n_samples / fs:g} s signal")
    return first


def _cut(a_w: np.ndarray, fs: float, t_cut: float) -> np.ndarray:
    return a_w[..., cut_index(a_w.shape[-1], fs, t_cut):]


def weighted_rms(a, fs: float, kind: str, *, t_cut: float = 0.0, method: str = "matched"):
    """Frequency-weighted r.m.s. a_w (ISO 2631-1 eq. 1) of an unweighted signal.

    Parameters
    ----------
    a : array-like
        Unweighted acceleration [m/s^2] (rad/s^2 for We), sampled at ``fs``, time along the last axis.
    fs : float
        Sampling rate [Hz].
    kind : str
        Weighting, e.g. "Wk".
    t_cut : float
        Initial part [s] discarded *after* weighting (drops the run's and the filter's transient).
    method : str
        Discretisation, see :func:`design_weighting`.

    Returns
    -------
    float (1-D input) or numpy.ndarray (one value per channel)
        a_w in the unit of ``a``.
    """
    x = as_signal(a, "a")
    a_w = _cut(apply_weighting(x, fs, kind, method=method), float(fs), t_cut)
    value = np.sqrt(np.mean(a_w * a_w, axis=-1))
    return float(value) if value.ndim == 0 else value


def _check_tau(tau: float) -> float:
    tau = float(tau)
    if not math.isfinite(tau) or tau <= 0.0:
        raise ValueError(f"tau must be a positive integration time in seconds, got {tau!r}")
    return tau


def _check_rate(fs: float) -> float:
    fs = float(fs)
    if not math.isfinite(fs) or fs <= 0.0:
        raise ValueError(f"fs must be a positive, finite sampling rate in Hz, got {fs!r}")
    return fs


def window_samples(fs: float, tau: float = 1.0) -> int:
    """Samples in the linear running r.m.s. window (ISO 2631-1 eq. 2) of integration time ``tau`` [s] at
    sampling rate ``fs`` [Hz]: the nearest whole number, at least one."""
    return max(1, int(round(_check_tau(tau) * _check_rate(fs))))


def running_rms(a_w, fs: float, tau: float = 1.0, method: str = "linear") -> np.ndarray:
    """Running r.m.s. a_w(t0) of an already weighted signal (ISO 2631-1 clause 6.3, eqs. 2 and 3).

    * "linear" (eq. 2): a_w(t0) = [ (1/tau) * integral_{t0-tau}^{t0} a_w(t)^2 dt ]^(1/2)
    * "exponential" (eq. 3): a_w(t0) = [ (1/tau) * integral_{-inf}^{t0} a_w(t)^2 exp((t-t0)/tau) dt ]^(1/2)

    The signal is taken as zero before its first sample (an instrument started at t = 0), so the first
    ``tau`` seconds build up from zero; the maximum (MTVV) of a signal longer than ``tau`` is not
    affected by that.

    Parameters
    ----------
    a_w : array-like, 1-D
        Weighted acceleration [m/s^2].
    fs : float
        Sampling rate [Hz].
    tau : float
        Integration time [s]; 1 s ("slow") is recommended by ISO 2631-1.
    method : str
        "linear" or "exponential".

    Returns
    -------
    numpy.ndarray
        a_w(t0) at every sample [m/s^2], same length as ``a_w``.
    """
    x = as_signal(a_w, "a_w")
    if x.ndim != 1:
        raise ValueError(f"a_w must be one-dimensional, got shape {x.shape}")
    fs, tau = _check_rate(fs), _check_tau(tau)
    sq = x * x
    if method == "linear":
        n = window_samples(fs, tau)
        c = np.cumsum(sq)
        window_sum = c.copy()
        window_sum[n:] -= c[:-n]
        # rectangle rule: (1/tau) * sum(a^2) * dt = sum(a^2) / n
        return np.sqrt(np.maximum(window_sum, 0.0) / n)
    if method == "exponential":
        alpha = math.exp(-1.0 / (tau * fs))
        # exact for a^2 held constant over a sample: y_k = alpha y_{k-1} + (1 - alpha) a_k^2
        y = sps.lfilter([1.0 - alpha], [1.0, -alpha], sq)
        return np.sqrt(np.maximum(y, 0.0))
    raise ValueError(f"method must be 'linear' or 'exponential', got {method!r}")


def mtvv(a_w, fs: float, tau: float = 1.0, method: str = "linear") -> float:
    """Maximum transient vibration value (ISO 2631-1 eq. 4): the maximum of :func:`running_rms` [m/s^2].

    ``a_w``: the frequency-weighted acceleration [m/s^2] (1-D); ``fs``: its sampling rate [Hz]; ``tau``:
    integration time of the running r.m.s. [s] (1 s, "slow", as ISO 2631-1 recommends); ``method``: "linear"
    (eq. 2) or "exponential" (eq. 3).
    """
    return float(np.max(running_rms(a_w, fs, tau, method)))


def vdv(a_w, fs: float) -> float:
    """Fourth-power vibration dose value (ISO 2631-1 eq. 5) [m/s^1.75].

    VDV = [ integral_0^T a_w(t)^4 dt ]^(1/4) of the weighted acceleration ``a_w`` [m/s^2] sampled at
    ``fs`` [Hz] (rectangle rule).
    """
    x = as_signal(a_w, "a_w")
    fs = _check_rate(fs)
    return float(np.sum(x**4) / fs) ** 0.25


def msdv(a_w, fs: float) -> float:
    """Motion sickness dose value [m/s^1.5] of a Wf-weighted vertical acceleration ``a_w`` [m/s^2].

    MSDV_z = [ integral_0^T a_w(t)^2 dt ]^(1/2) (ISO 2631-1 clause 9, motion sickness).

    ``fs``: sampling rate [Hz] of ``a_w``.
    """
    x = as_signal(a_w, "a_w")
    fs = _check_rate(fs)
    return float(math.sqrt(np.sum(x * x) / fs))


def crest_factor(a_w) -> float:
    """Crest factor (ISO 2631-1 clause 6.2): max |a_w| / r.m.s. of the weighted signal [-]."""
    x = as_signal(a_w, "a_w")
    r = float(np.sqrt(np.mean(x * x)))
    if r == 0.0:
        raise ValueError("crest factor is undefined for an all-zero signal")
    return float(np.max(np.abs(x))) / r


@dataclass(frozen=True)
class AxisFactors:
    """Multiplying factors k_x, k_y, k_z for the vibration total value (ISO 2631-1 eq. 10) [-]."""

    kx: float
    ky: float
    kz: float
    source: str


AXIS_FACTORS: dict[str, AxisFactors] = {
    "health_seated": AxisFactors(1.4, 1.4, 1.0, "ISO 2631-1 clause 7.2.3, seat surface, Wd/Wd/Wk"),
    "comfort_seat_surface": AxisFactors(1.0, 1.0, 1.0, "ISO 2631-1 clause 8.2, seat surface, Wd/Wd/Wk"),
    "comfort_seat_back": AxisFactors(0.8, 0.5, 0.4, "ISO 2631-1 clause 8.2, seat back, Wc/Wd/Wd"),
    "comfort_feet": AxisFactors(0.25, 0.25, 0.4, "ISO 2631-1 clause 8.2, feet, Wk/Wk/Wk"),
    # Rotational factors in m/rad (a_w in rad/s^2 -> m/s^2). Recalled, not verified against the
    # standard's text (standards.md A.5 marks them RECALLED - UNVERIFIED).
    "comfort_seat_rotation": AxisFactors(0.63, 0.4, 0.2, "ISO 2631-1 clause 8.2, rx/ry/rz (We) [unverified]"),
}


def vibration_total_value(a_wx, a_wy, a_wz, *, kx: float | None = None, ky: float | None = None,
                          kz: float | None = None, preset: str = "comfort_seat_surface"):
    """Vibration total value a_v = (kx^2 a_wx^2 + ky^2 a_wy^2 + kz^2 a_wz^2)^(1/2) (ISO 2631-1 eq. 10).

    Parameters
    ----------
    a_wx, a_wy, a_wz : float or array-like
        Weighted r.m.s. values of the three axes [m/s^2] (rad/s^2 with the rotation preset).
    kx, ky, kz : float, optional
        Multiplying factors [-]; each one left out is taken from ``preset``.
    preset : str
        A key of :data:`AXIS_FACTORS`: "health_seated" (1.4, 1.4, 1), "comfort_seat_surface" (1, 1, 1,
        the default), "comfort_seat_back", "comfort_feet", "comfort_seat_rotation".

    Returns
    -------
    float or numpy.ndarray
        a_v [m/s^2].
    """
    try:
        factors = AXIS_FACTORS[preset]
    except KeyError:
        raise ValueError(f"unknown axis-factor preset {preset!r}; known: {', '.join(AXIS_FACTORS)}") from None
    k = [factors.kx if kx is None else kx, factors.ky if ky is None else ky,
         factors.kz if kz is None else kz]
    for name, value in zip(("kx", "ky", "kz"), k, strict=True):
        if not math.isfinite(value) or value < 0.0:
            raise ValueError(f"{name} must be a finite, non-negative factor, got {value!r}")
    comps = [np.asarray(v, dtype=np.float64) for v in (a_wx, a_wy, a_wz)]
    for name, c in zip(("a_wx", "a_wy", "a_wz"), comps, strict=True):
        if not np.all(np.isfinite(c)) or np.any(c < 0.0):
            raise ValueError(f"{name} must be finite, non-negative r.m.s. values")
    value = np.sqrt(sum((ki * c) ** 2 for ki, c in zip(k, comps, strict=True)))
    return float(value) if value.ndim == 0 else value


# ISO 2631-1 Annex C.2.3: the printed bands overlap (0.315-0.63, 0.5-1, 0.8-1.6, 1.25-2.5, > 2 m/s^2).
# A single-valued scale needs cut points; the lower edge of each band is used (0.315/0.5/0.8/1.25/2.0),
# as in a public Matlab implementation (standards.md A.6). Each entry: (lower limit [m/s^2], reaction).
COMFORT_SCALE: tuple[tuple[float, str], ...] = (
    (0.0, "not uncomfortable"),
    (0.315, "a little uncomfortable"),
    (0.5, "fairly uncomfortable"),
    (0.8, "uncomfortable"),
    (1.25, "very uncomfortable"),
    (2.0, "extremely uncomfortable"),
)


def comfort_reaction(a_v: float) -> str:
    """Likely reaction to an overall vibration total value ``a_v`` [m/s^2] (ISO 2631-1 Annex C.2.3).

    Single-valued version of the standard's overlapping bands: a value at or above a cut point of
    :data:`COMFORT_SCALE` (0.315, 0.5, 0.8, 1.25, 2.0 m/s^2) gets the next reaction.
    """
    a_v = float(a_v)
    if not math.isfinite(a_v) or a_v < 0.0:
        raise ValueError(f"a_v must be a finite, non-negative acceleration in m/s^2, got {a_v!r}")
    reaction = COMFORT_SCALE[0][1]
    for lower, label in COMFORT_SCALE:
        if a_v >= lower:
            reaction = label
    return reaction


# ISO 2631-1 clause 6.2 (crest factor) / 6.3.3 (ratios) limits
CREST_FACTOR_LIMIT = 9.0
MTVV_RATIO_LIMIT = 1.5
VDV_RATIO_LIMIT = 1.75


@dataclass(frozen=True)
class ChannelEvaluation:
    """ISO 2631-1 evaluation of one weighted channel.

    Attributes (units of the input acceleration, m/s^2 unless rotational):
    kind, fs [Hz], duration T [s] (after the cut), a_w (r.m.s., eq. 1), mtvv (eq. 4, tau = ``tau`` s),
    vdv [m/s^1.75] (eq. 5), crest_factor [-], mtvv_ratio = MTVV/a_w [-], vdv_ratio = VDV/(a_w T^1/4) [-],
    additional_methods_needed (clause 6.3.3: ratio above 1.5 or 1.75, or crest factor above 9) and the
    human-readable ``reasons`` for it.
    """

    kind: str
    fs: float
    tau: float
    duration: float
    a_w: float
    mtvv: float
    vdv: float
    crest_factor: float
    mtvv_ratio: float
    vdv_ratio: float
    additional_methods_needed: bool
    reasons: tuple[str, ...]


def evaluate(a, fs: float, kind: str = "Wk", *, t_cut: float = 0.0, tau: float = 1.0,
             method: str = "matched") -> ChannelEvaluation:
    """Weight ``a`` and compute every ISO 2631-1 quantity of one channel.

    Parameters
    ----------
    a : array-like, 1-D
        Unweighted acceleration [m/s^2] (rad/s^2 for We), sampled at ``fs``.
    fs : float
        Sampling rate [Hz].
    kind : str
        Weighting, default "Wk".
    t_cut : float
        Initial part [s] discarded after weighting (run transient and filter transient).
    tau : float
        Running r.m.s. integration time [s] for the MTVV (linear, eq. 2).
    method : str
        Discretisation, see :func:`design_weighting`.
    """
    x = as_signal(a, "a")
    if x.ndim != 1:
        raise ValueError(f"a must be one-dimensional, got shape {x.shape}")
    fs = float(fs)
    a_w = _cut(apply_weighting(x, fs, kind, method=method), fs, t_cut)
    duration = a_w.size / fs
    aw = float(np.sqrt(np.mean(a_w * a_w)))
    if aw == 0.0:
        raise ValueError("the weighted signal is identically zero; the ratios are undefined")
    m = mtvv(a_w, fs, tau)
    v = vdv(a_w, fs)
    cf = crest_factor(a_w)
    mtvv_ratio = m / aw
    vdv_ratio = v / (aw * duration**0.25)
    reasons = []
    if cf > CREST_FACTOR_LIMIT:
        reasons.append(f"crest factor {cf:.2f} > {CREST_FACTOR_LIMIT:g} (clause 6.2)")
    if mtvv_ratio > MTVV_RATIO_LIMIT:
        reasons.append(f"MTVV/a_w = {mtvv_ratio:.2f} > {MTVV_RATIO_LIMIT:g} (clause 6.3.3)")
    if vdv_ratio > VDV_RATIO_LIMIT:
        reasons.append(f"VDV/(a_w T^1/4) = {vdv_ratio:.2f} > {VDV_RATIO_LIMIT:g} (clause 6.3.3)")
    return ChannelEvaluation(kind=kind, fs=fs, tau=float(tau), duration=duration, a_w=aw, mtvv=m, vdv=v,
                       crest_factor=cf, mtvv_ratio=mtvv_ratio, vdv_ratio=vdv_ratio,
                       additional_methods_needed=bool(reasons), reasons=tuple(reasons))
