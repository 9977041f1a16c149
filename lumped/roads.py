"""Road inputs as functions of distance: chirp, multisine, ISO 8608 random roads and discrete events.

Every road is an immutable object with a ``name``, a ``length`` [m] and two methods,

* ``height(x, track="left")``: road height z_r [m] at distance x [m] along the road,
* ``slope(x, track="left")``: dz_r/dx [-], analytic (never finite-differenced),

with ``track`` "left" or "right". Heights and slopes outside [0, length] are 0 (flat run-in and
run-out); a road that does not start at zero height therefore has a step at x = 0 unless it fades in
(the random road does by default). :func:`sample` turns a road into the time signals seen by a wheel at
constant speed; the rear axle sees the front track delayed by wheelbase / speed.

Roads can be written as plain data (a TOML table with a ``type`` tag) and rebuilt with
:func:`road_from_dict`; :func:`road_to_dict` is the inverse. Randomness comes only from the ``seed``:
the same seed gives a bit-identical road.

ISO 8608 roads (:class:`ISO8608Road`)
-------------------------------------
Displacement PSD G_d(n) = G_d(n0) * (n/n0)^-w, n0 = 0.1 cycles/m, w = 2 for the classes A-H (ISO 8608;
class values in standards.md C.2). The profile is a sum of cosines with random phases,
z(x) = sum_i sqrt(2 G_d(n_i) dn) cos(2 pi n_i x + phi_i), on the lines n_i = i/L (dn = 1/L, L = road
length) between n_min and n_max (ISO 8608 practice, standards.md C.3).

Left and right tracks use the exact mixing of standards.md C.4: with a second set of independent phases
psi_i, z_R = sum A_i [rho_i cos(theta_i + phi_i) + sqrt(1 - rho_i^2) cos(theta_i + psi_i)], which keeps
the PSD of both tracks and gives the cross-spectral coherency rho_i. rho is the Loehe-Zehelein coherence
model used by Chrono's RandomSurfaceTerrain, Xi(Omega) = [1 + (Omega b^a / omega_p)^w]^-p (Omega = 2 pi n
[rad/m], b = track width [m]), with Chrono's per-class (omega_p, p) for classes A-E; classes F-H have no
published parameters and are uncorrelated. Xi is taken as the coherency, the cross-spectral density
normalised by the auto-spectral density (the usual road-track "coherence" in Mitschke & Wallentowitz),
so the magnitude-squared coherence of scipy.signal.coherence is Xi^2. "identical" and "uncorrelated" are
also available. The left track never depends on the coherence choice.

Evaluation: the profile, its slope and its curvature are computed once on a uniform grid by an inverse
FFT (exact at the grid points) and then interpolated by cubic Hermite splines (height from height and
slope, slope from slope and curvature). With ``points_per_wavelength`` q grid points per shortest
wavelength the interpolation error of the shortest-wave line is at most (2 pi / q)^4 / 384 of its
amplitude, 6e-5 for the default q = 16; tests/test_roads.py checks the result against the direct cosine
sum.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import KW_ONLY, dataclass, field

import numpy as np
import scipy.fft

from lumped.signals import schroeder_phases

__all__ = [
    "CLASS_COHERENCE",
    "ISO8608_CLASSES",
    "N0",
    "ROAD_TYPES",
    "BumpRoad",
    "ChirpRoad",
    "CoherenceModel",
    "CompositeRoad",
    "ISO8608Road",
    "MultisineRoad",
    "PotholeRoad",
    "StepRoad",
    "class_gd_n0",
    "iso8608_psd",
    "road_from_dict",
    "road_to_dict",
    "rough_road",
    "sample",
]

TRACKS = ("left", "right")

N0 = 0.1
"""Reference spatial frequency of ISO 8608 [cycles/m]."""

ISO8608_CLASSES = ("A", "B", "C", "D", "E", "F", "G", "H")
"""Road classes, smoothest first."""


# --------------------------------------------------------------------------------------------------
# validation helpers


def _finite(name: str, value, *, allow_none: bool = False) -> float:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def _positive(name: str, value) -> float:
    value = _finite(name, value)
    if value <= 0.0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return value


def _non_negative(name: str, value) -> float:
    value = _finite(name, value)
    if value < 0.0:
        raise ValueError(f"{name} must be non-negative, got {value!r}")
    return value


def _choice(name: str, value, options: Sequence[str]) -> str:
    if value not in options:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, options))}, got {value!r}")
    return value


def _set(obj, name: str, value) -> None:
    """Assign a (normalised or derived) attribute of a frozen dataclass in __post_init__."""
    object.__setattr__(obj, name, value)


def _positions(x) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"x must be an array of distances in metres, got {x!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError("x contains NaN or infinite distances")
    return arr


def _track(track: str) -> str:
    if track not in TRACKS:
        raise ValueError(f"track must be 'left' or 'right', got {track!r}")
    return track


class _Road:
    """Shared behaviour: input checks and the zero outside [0, length]. Subclasses implement
    ``_height(x, track)`` and ``_slope(x, track)`` for 1-D arrays of x inside [0, length]."""

    name: str
    length: float

    def height(self, x, track: str = "left") -> np.ndarray:
        """Road height z_r [m] at distances ``x`` [m] on ``track`` ("left" or "right"); 0 outside
        [0, length]."""
        return self._evaluate(x, track, self._height)

    def slope(self, x, track: str = "left") -> np.ndarray:
        """Road slope dz_r/dx [-] at distances ``x`` [m] on ``track``; analytic; 0 outside [0, length]."""
        return self._evaluate(x, track, self._slope)

    def _evaluate(self, x, track, fn) -> np.ndarray:
        arr = _positions(x)
        _track(track)
        flat = arr.reshape(-1)
        out = np.zeros(flat.shape, dtype=np.float64)
        inside = (flat >= 0.0) & (flat <= self.length)
        if np.all(inside):
            out[:] = fn(flat, track)
        elif np.any(inside):
            out[inside] = fn(flat[inside], track)
        return out.reshape(arr.shape)

    def to_dict(self) -> dict:
        """This road as plain data, see :func:`road_to_dict`."""
        return road_to_dict(self)


def _side_gain(side: str, track: str) -> float:
    """Sign/gain of a single-track road on ``track``: side is 'both', 'left', 'right' or 'antiphase'."""
    if side == "both":
        return 1.0
    if side == "antiphase":
        return 1.0 if track == "left" else -1.0
    return 1.0 if side == track else 0.0


# --------------------------------------------------------------------------------------------------
# swept sine and multisine


@dataclass(frozen=True)
class ChirpRoad(_Road):
    """Swept-sine road (the paper's quarter-car Case 1: a 0.1-20 Hz chirp).

    In time at the design ``speed`` the height is z(t) = A(f(t)) * w(t) * sin(theta(t)), with the
    instantaneous frequency f(t) sweeping ``f_start`` -> ``f_end`` over ``duration``; in distance
    x = speed * t. At another speed the same road gives frequencies scaled by speed / design speed.

    Sweep: "log" (default) spends equal time in every octave, f(t) = f0 (f1/f0)^(t/T), so each band of a
    logarithmic Bode axis gets the same number of cycles and the H1 estimate is equally good across the
    band; "linear", f(t) = f0 + (f1 - f0) t/T, spends only 0.5 % of its time below 0.2 Hz for 0.1-20 Hz.

    Amplitude law A(f): "displacement" (default, constant amplitude as the paper implies),
    "velocity" (A = amplitude * f_ref / f: constant vertical-velocity amplitude, the same spectral shape
    as an ISO 8608 road, keeps body and tyre accelerations realistic at 20 Hz) or "acceleration"
    (A = amplitude * (f_ref / f)^2). ``amplitude`` is the displacement amplitude at ``f_ref``.
    A constant 10 mm displacement at 20 Hz means 158 m/s^2 of road acceleration, enough to lift a tyre.

    Parameters
    ----------
    amplitude : float
        Displacement amplitude [m] (at ``f_ref`` for the velocity and acceleration laws).
    f_start, f_end : float
        Start and end frequency [Hz] at the design speed, 0 < f_start < f_end.
    speed : float
        Design speed [m/s] (keyword).
    duration : float
        Sweep duration [s] at the design speed (keyword); length = speed * duration [m].
    sweep : str
        "log" or "linear".
    amplitude_law : str
        "displacement", "velocity" or "acceleration".
    f_ref : float
        Reference frequency [Hz] of the amplitude law.
    taper : float
        Raised-cosine fade-in and fade-out time [s] (0: none; the sweep starts at zero height).
    side : str
        "both" (default), "left", "right" (the other track flat) or "antiphase" (right = -left, pure roll).
    """

    amplitude: float
    f_start: float = 0.1
    f_end: float = 20.0
    _: KW_ONLY
    speed: float
    duration: float
    sweep: str = "log"
    amplitude_law: str = "displacement"
    f_ref: float = 1.0
    taper: float = 0.0
    side: str = "both"
    name: str = "chirp"
    length: float = field(init=False)

    def __post_init__(self):
        _set(self, "amplitude", _positive("amplitude", self.amplitude))
        _set(self, "f_start", _positive("f_start", self.f_start))
        _set(self, "f_end", _positive("f_end", self.f_end))
        if self.f_end <= self.f_start:
            raise ValueError(f"f_end ({self.f_end} Hz) must be above f_start ({self.f_start} Hz)")
        _set(self, "speed", _positive("speed", self.speed))
        _set(self, "duration", _positive("duration", self.duration))
        _choice("sweep", self.sweep, ("log", "linear"))
        _choice("amplitude_law", self.amplitude_law, ("displacement", "velocity", "acceleration"))
        _set(self, "f_ref", _positive("f_ref", self.f_ref))
        _set(self, "taper", _non_negative("taper", self.taper))
        if 2.0 * self.taper > self.duration:
            raise ValueError(f"taper ({self.taper} s) must be at most half the duration ({self.duration} s)")
        _choice("side", self.side, ("both", "left", "right", "antiphase"))
        _set(self, "length", self.speed * self.duration)

    def frequency(self, t) -> np.ndarray:
        """Instantaneous frequency f(t) [Hz] at time ``t`` [s] at the design speed."""
        t = np.asarray(t, dtype=np.float64)
        r = t / self.duration
        if self.sweep == "log":
            return self.f_start * (self.f_end / self.f_start) ** r
        return self.f_start + (self.f_end - self.f_start) * r

    def _phase_terms(self, x):
        """theta(t), f(t), df/dt, A(f), dA/df, w(t), dw/dt at t = x / speed."""
        t = x / self.speed
        f0, f1, big_t = self.f_start, self.f_end, self.duration
        f = self.frequency(t)
        if self.sweep == "log":
            k = math.log(f1 / f0)
            theta = 2.0 * math.pi * f0 * big_t / k * np.expm1(k * t / big_t)
            fdot = f * k / big_t
        else:
            theta = 2.0 * math.pi * (f0 * t + 0.5 * (f1 - f0) * t * t / big_t)
            fdot = np.full_like(t, (f1 - f0) / big_t)
        if self.amplitude_law == "displacement":
            amp, damp = np.full_like(t, self.amplitude), np.zeros_like(t)
        elif self.amplitude_law == "velocity":
            amp = self.amplitude * self.f_ref / f
            damp = -amp / f
        else:
            amp = self.amplitude * (self.f_ref / f) ** 2
            damp = -2.0 * amp / f
        w, wdot = _cosine_fade(t, self.taper, big_t)
        return theta, f, fdot, amp, damp, w, wdot

    def _height(self, x, track):
        theta, _, _, amp, _, w, _ = self._phase_terms(x)
        return _side_gain(self.side, track) * amp * w * np.sin(theta)

    def _slope(self, x, track):
        theta, f, fdot, amp, damp, w, wdot = self._phase_terms(x)
        dzdt = (damp * fdot * w + amp * wdot) * np.sin(theta) + amp * w * 2.0 * math.pi * f * np.cos(theta)
        return _side_gain(self.side, track) * dzdt / self.speed


def _cosine_fade(t: np.ndarray, fade: float, total: float):
    """Raised-cosine fade-in over [0, fade] and fade-out over [total - fade, total]: weight and d/dt."""
    w = np.ones_like(t)
    wdot = np.zeros_like(t)
    if fade <= 0.0:
        return w, wdot
    for u, sign in ((t, 1.0), (total - t, -1.0)):
        m = u < fade
        if np.any(m):
            arg = math.pi * u[m] / fade
            w[m] *= 0.5 * (1.0 - np.cos(arg))
            wdot[m] = sign * 0.5 * math.pi / fade * np.sin(arg)
    # both fades overlap only if total < 2 fade, which the constructors forbid
    return w, wdot


@dataclass(frozen=True)
class MultisineRoad(_Road):
    """Sum of cosines in time at the design speed: z(t) = sum_i A_i cos(2 pi f_i t + phi_i), x = speed t.

    For frequency-response estimates (see lumped.frf): choose the line frequencies as multiples of
    1 / period (e.g. with :func:`lumped.frf.log_spaced_lines`) and analyse whole periods.

    Parameters
    ----------
    frequencies : sequence of float
        Line frequencies [Hz] at the design speed.
    amplitudes : float or sequence of float
        Displacement amplitude of each line [m] (one number: the same for all).
    speed : float
        Design speed [m/s].
    duration : float
        Duration [s] at the design speed; length = speed * duration [m].
    phases : str
        "schroeder" (deterministic, low crest factor) or "random" (uniform, from ``seed``).
    seed : int, optional
        Seed for the random phases.
    side : str
        "both", "left", "right" or "antiphase".
    """

    frequencies: tuple[float, ...]
    amplitudes: tuple[float, ...] | float
    _: KW_ONLY
    speed: float
    duration: float
    phases: str = "schroeder"
    seed: int | None = None
    side: str = "both"
    name: str = "multisine"
    length: float = field(init=False)
    _phi: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        freqs = tuple(_positive("frequencies[]", f) for f in np.atleast_1d(self.frequencies).tolist())
        if not freqs:
            raise ValueError("frequencies must contain at least one line")
        _set(self, "frequencies", freqs)
        amps = np.atleast_1d(np.asarray(self.amplitudes, dtype=object)).tolist()
        if len(amps) == 1:
            amps = amps * len(freqs)
        if len(amps) != len(freqs):
            raise ValueError(f"amplitudes has {len(amps)} entries, frequencies has {len(freqs)}")
        _set(self, "amplitudes", tuple(_positive("amplitudes[]", a) for a in amps))
        _set(self, "speed", _positive("speed", self.speed))
        _set(self, "duration", _positive("duration", self.duration))
        _choice("phases", self.phases, ("schroeder", "random"))
        _choice("side", self.side, ("both", "left", "right", "antiphase"))
        if self.phases == "random":
            if self.seed is None:
                raise ValueError("phases='random' needs a seed")
            phi = np.random.default_rng(self.seed).uniform(0.0, 2.0 * np.pi, len(freqs))
        else:
            phi = schroeder_phases(self.amplitudes)
        _set(self, "_phi", phi)
        _set(self, "length", self.speed * self.duration)

    def _sum(self, x, derivative: bool):
        k = 2.0 * np.pi * np.asarray(self.frequencies) / self.speed  # wavenumbers [rad/m]
        amp = np.asarray(self.amplitudes)
        out = np.empty_like(x)
        for start in range(0, x.size, 8192):  # chunks keep the (chunk x lines) temporary small
            xs = x[start:start + 8192, None]
            arg = xs * k + self._phi
            out[start:start + 8192] = (-(np.sin(arg) * (amp * k)) if derivative else np.cos(arg) * amp).sum(1)
        return out

    def _height(self, x, track):
        return _side_gain(self.side, track) * self._sum(x, False)

    def _slope(self, x, track):
        return _side_gain(self.side, track) * self._sum(x, True)


# --------------------------------------------------------------------------------------------------
# ISO 8608 random road


def class_gd_n0(road_class: str, level: str = "mean") -> float:
    """G_d(n0) [m^3] of an ISO 8608 class at n0 = 0.1 cycles/m.

    ``level`` "mean" is the geometric mean of the class (16e-6 * 4^k m^3 for class A + k), "lower" and
    "upper" the class limits (half and twice the mean; class A has no lower and H no upper limit).
    """
    if road_class not in ISO8608_CLASSES:
        raise ValueError(
            f"unknown ISO 8608 road class {road_class!r}; use one of {', '.join(ISO8608_CLASSES)}"
        )
    _choice("level", level, ("mean", "lower", "upper"))
    k = ISO8608_CLASSES.index(road_class)
    mean = 16e-6 * 4.0**k
    if level == "mean":
        return mean
    if level == "lower":
        if road_class == "A":
            raise ValueError("class A has no lower limit in ISO 8608; use level='mean' or 'upper'")
        return 0.5 * mean
    if road_class == "H":
        raise ValueError("class H has no upper limit in ISO 8608; use level='mean' or 'lower'")
    return 2.0 * mean


def iso8608_psd(n, gd_n0: float, waviness: float = 2.0) -> np.ndarray:
    """One-sided displacement PSD G_d(n) = G_d(n0) (n/n0)^-w [m^3] at spatial frequencies n [cycles/m]."""
    n = np.asarray(n, dtype=np.float64)
    return gd_n0 * (n / N0) ** (-waviness)


@dataclass(frozen=True)
class CoherenceModel:
    """Loehe-Zehelein coherency between parallel tracks (as in Chrono RandomSurfaceTerrain).

    Xi(Omega) = [1 + (Omega * b^a / omega_p)^w]^(-p), Omega = 2 pi n [rad/m], b = track width [m],
    w = the road's waviness. ``omega_p`` and ``p`` are fitted constants (the units follow Chrono: Omega b^a
    / omega_p is dimensionless for a = 1).
    """

    omega_p: float
    p: float
    a: float = 1.0

    def __post_init__(self):
        _set(self, "omega_p", _positive("coherence.omega_p", self.omega_p))
        _set(self, "p", _positive("coherence.p", self.p))
        _set(self, "a", _positive("coherence.a", self.a))

    def __call__(self, omega, track_width: float, waviness: float = 2.0) -> np.ndarray:
        """Coherency Xi [-] at angular spatial frequencies ``omega`` [rad/m] for ``track_width`` [m]."""
        omega = np.asarray(omega, dtype=np.float64)
        return (1.0 + (omega * track_width**self.a / self.omega_p) ** waviness) ** (-self.p)


CLASS_COHERENCE: dict[str, CoherenceModel | None] = {
    "A": CoherenceModel(8.5, 3.5),
    "B": CoherenceModel(5.3, 2.2),
    "C": CoherenceModel(3.0, 1.3),
    "D": CoherenceModel(1.6, 0.8),
    "E": CoherenceModel(0.8, 0.5),
    "F": None,  # no published parameters: uncorrelated (Chrono: "lack of test results")
    "G": None,
    "H": None,
}
"""Per-class (omega_p, p) of Chrono's RandomSurfaceTerrain (standards.md C.4); None = uncorrelated."""


@dataclass(frozen=True)
class ISO8608Road(_Road):
    """Random road of ISO 8608 class A-H with correlated left and right tracks (see the module docstring).

    Parameters
    ----------
    road_class : str
        "A" (very good) ... "H" (very poor). Sets the PSD level (unless ``gd_n0`` is given) and, with
        ``coherence="class"``, the coherence parameters.
    length : float
        Road length [m]; the spectral lines are spaced 1 / length.
    seed : int or numpy.random.Generator
        Random phases. The same int gives a bit-identical road (a Generator is consumed).
    track_width : float, optional
        Distance between the left and right tracks [m]. Needed for the right track when the coherence
        depends on it ("class" or a :class:`CoherenceModel`); without it only the left track exists.
    coherence : str or CoherenceModel
        "class" (Loehe-Zehelein with the class parameters, default), "identical", "uncorrelated", or a
        :class:`CoherenceModel` (a TOML table {omega_p, p, a}).
    n_min, n_max : float
        Band of spatial frequencies [cycles/m] (ISO 8608: down to 0.01 for on-road use, up to 10 for
        tyre enveloping).
    level : str
        "mean" (geometric mean of the class, default), "lower" or "upper" class limit.
    gd_n0 : float, optional
        Explicit G_d(n0) [m^3], overriding ``level``.
    waviness : float
        PSD exponent w [-]; 2 for the ISO classes.
    fade : float
        Raised-cosine fade-in/out length [m] at both ends (avoids a height step at x = 0; 0 for none).
    points_per_wavelength : int
        Interpolation grid density q (points per shortest wavelength 1/n_max), >= 4.
    """

    road_class: str
    length: float
    seed: int | np.random.Generator
    track_width: float | None = None
    coherence: str | CoherenceModel = "class"
    n_min: float = 0.01
    n_max: float = 10.0
    level: str = "mean"
    gd_n0: float | None = None
    waviness: float = 2.0
    fade: float = 10.0
    points_per_wavelength: int = 16
    name: str = "iso8608"
    _grid: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.road_class not in ISO8608_CLASSES:
            raise ValueError(
                f"unknown ISO 8608 road class {self.road_class!r}; use one of {', '.join(ISO8608_CLASSES)}"
            )
        _set(self, "length", _positive("length", self.length))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer, np.random.Generator)):
            raise ValueError(f"seed must be an int or a numpy.random.Generator, got {self.seed!r}")
        if self.track_width is not None:
            _set(self, "track_width", _positive("track_width", self.track_width))
        if isinstance(self.coherence, Mapping):
            _set(self, "coherence", CoherenceModel(**self.coherence))
        if not isinstance(self.coherence, CoherenceModel):
            _choice("coherence", self.coherence, ("class", "identical", "uncorrelated"))
        _set(self, "n_min", _positive("n_min", self.n_min))
        _set(self, "n_max", _positive("n_max", self.n_max))
        if self.n_min >= self.n_max:
            raise ValueError(f"n_min ({self.n_min}) must be below n_max ({self.n_max}) cycles/m")
        if self.gd_n0 is not None:
            _set(self, "gd_n0", _positive("gd_n0", self.gd_n0))
        else:
            class_gd_n0(self.road_class, self.level)  # validates level for this class
        _set(self, "waviness", _positive("waviness", self.waviness))
        _set(self, "fade", _non_negative("fade", self.fade))
        if 2.0 * self.fade > self.length:
            raise ValueError(f"fade ({self.fade} m) must be at most half the length ({self.length} m)")
        q = self.points_per_wavelength
        if isinstance(q, bool) or not isinstance(q, (int, np.integer)) or q < 4:
            raise ValueError(f"points_per_wavelength must be an integer >= 4, got {q!r}")
        dn = 1.0 / self.length
        i_lo, i_hi = math.ceil(self.n_min / dn - 1e-9), math.floor(self.n_max / dn + 1e-9)
        if i_hi < max(i_lo, 1):
            raise ValueError(
                f"no spectral line between n_min = {self.n_min} and n_max = {self.n_max} cycles/m "
                f"for a {self.length} m road (line spacing 1/length = {dn:g} cycles/m)"
            )
        _set(self, "_grid", self._build(max(i_lo, 1), i_hi))

    @property
    def psd_level(self) -> float:
        """G_d(n0) [m^3] used for this road."""
        return self.gd_n0 if self.gd_n0 is not None else class_gd_n0(self.road_class, self.level)

    def coherency(self, n) -> np.ndarray:
        """Target coherency rho between the tracks at spatial frequencies ``n`` [cycles/m]."""
        n = np.asarray(n, dtype=np.float64)
        model = self.coherence
        if model == "identical":
            return np.ones_like(n)
        if model == "uncorrelated":
            return np.zeros_like(n)
        if model == "class":
            model = CLASS_COHERENCE[self.road_class]
            if model is None:
                return np.zeros_like(n)
        if self.track_width is None:
            raise ValueError(
                f"this road has no right track: coherence {self.coherence!r} needs track_width (m)"
            )
        return model(2.0 * np.pi * n, self.track_width, self.waviness)

    def _build(self, i_lo: int, i_hi: int) -> dict:
        seed = self.seed
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(int(seed))
        idx = np.arange(i_lo, i_hi + 1)
        n = idx / self.length
        amp = np.sqrt(2.0 * iso8608_psd(n, self.psd_level, self.waviness) / self.length)
        phi = rng.uniform(0.0, 2.0 * np.pi, n.size)  # left track
        psi = rng.uniform(0.0, 2.0 * np.pi, n.size)  # independent part of the right track
        c_left = amp * np.exp(1j * phi)
        grid = {"n": n, "idx": idx, "c_left": c_left, "c_right": None, "tracks": {}}
        try:
            rho = self.coherency(n)
        except ValueError as exc:
            grid["right_error"] = str(exc)
        else:
            grid["c_right"] = amp * (rho * np.exp(1j * phi) + np.sqrt(1.0 - rho * rho) * np.exp(1j * psi))
        target = max(math.ceil(self.points_per_wavelength * self.n_max * self.length), 4 * (i_hi + 1))
        m = 2 * scipy.fft.next_fast_len(math.ceil(target / 2), real=True)  # even, FFT-friendly
        grid["m"], grid["h"] = m, self.length / m
        return grid

    def lines(self, track: str = "left") -> tuple[np.ndarray, np.ndarray]:
        """Spectral lines (n [cycles/m], complex amplitude C [m]) with z(x) = Re sum C exp(j 2 pi n x)
        before the fade (the direct-sum definition of the profile)."""
        _track(track)
        c = self._grid["c_left"] if track == "left" else self._grid["c_right"]
        if c is None:
            raise ValueError(self._grid["right_error"])
        return self._grid["n"].copy(), c.copy()

    def _track_grid(self, track: str):
        """Height, slope and curvature of ``track`` on the uniform grid (inverse FFT, computed once)."""
        cache = self._grid["tracks"]
        if track not in cache:
            n, c = self.lines(track)
            m, idx = self._grid["m"], self._grid["idx"]
            spec = np.zeros(m // 2 + 1, dtype=np.complex128)
            kw = 2.0 * np.pi * n
            arrays = []
            for factor in (1.0, 1j * kw, -(kw**2)):
                spec[:] = 0.0
                spec[idx] = 0.5 * m * c * factor  # irfft: x_j = (1/m) sum_k X_k e^{2 pi i k j/m}, both halves
                values = scipy.fft.irfft(spec, m)
                arrays.append(np.append(values, values[0]))  # periodic: node m = node 0
            cache[track] = tuple(arrays)
        return cache[track]

    def _raw(self, x, track, derivative: bool):
        z, dz, ddz = self._track_grid(track)
        h = self._grid["h"]
        u = x / h
        i = np.minimum(np.floor(u).astype(np.intp), self._grid["m"] - 1)
        t = u - i
        t2 = t * t
        t3 = t2 * t
        h00, h10 = 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t
        h01, h11 = -2 * t3 + 3 * t2, t3 - t2
        f, df = (dz, ddz) if derivative else (z, dz)
        return h00 * f[i] + h10 * h * df[i] + h01 * f[i + 1] + h11 * h * df[i + 1]

    def _height(self, x, track):
        w, _ = _cosine_fade(x, self.fade, self.length)
        return w * self._raw(x, track, False)

    def _slope(self, x, track):
        w, wdot = _cosine_fade(x, self.fade, self.length)
        return w * self._raw(x, track, True) + wdot * self._raw(x, track, False)


# --------------------------------------------------------------------------------------------------
# discrete events


def _plateau(x, start, ramp_up, flat, ramp_down):
    """Smooth trapezoid in [0, 1]: half-cosine rise over ``ramp_up``, ``flat`` metres at 1 (may be inf),
    half-cosine fall over ``ramp_down``. Returns (value, d/dx). Slope is continuous everywhere."""
    u = x - start
    s = np.zeros_like(x)
    ds = np.zeros_like(x)
    up = (u >= 0.0) & (u < ramp_up)
    s[up] = 0.5 * (1.0 - np.cos(np.pi * u[up] / ramp_up))
    ds[up] = 0.5 * np.pi / ramp_up * np.sin(np.pi * u[up] / ramp_up)
    top = (u >= ramp_up) & (u <= ramp_up + flat)
    s[top] = 1.0
    if math.isfinite(flat):
        v = u - ramp_up - flat
        down = (v > 0.0) & (v < ramp_down)
        s[down] = 0.5 * (1.0 + np.cos(np.pi * v[down] / ramp_down))
        ds[down] = -0.5 * np.pi / ramp_down * np.sin(np.pi * v[down] / ramp_down)
    return s, ds


def _event_length(obj, end: float) -> None:
    """Default length = end of the event + the run-in ``start``; an explicit length must cover the event."""
    if obj.length is None:
        _set(obj, "length", end + obj.start)
    else:
        _set(obj, "length", _positive("length", obj.length))
        if obj.length < end:
            raise ValueError(f"length ({obj.length} m) must reach the end of the event at {end} m")


class _EventRoad(_Road):
    """A discrete disturbance: a signed amplitude [m] times a unit shape on the chosen side ("both",
    "left" or "right"). Subclasses give ``_amplitude`` [m] and ``_shape(x)`` -> (shape, d shape/dx)."""

    side: str

    @property
    def _amplitude(self) -> float:
        raise NotImplementedError

    def _height(self, x, track):
        return _side_gain(self.side, track) * self._amplitude * self._shape(x)[0]

    def _slope(self, x, track):
        return _side_gain(self.side, track) * self._amplitude * self._shape(x)[1]


@dataclass(frozen=True)
class BumpRoad(_EventRoad):
    """Raised-cosine bump z = H (1 - cos(2 pi (x - start) / bump_length)) / 2, optionally with a flat top.

    Parameters
    ----------
    bump_height : float
        Height H [m] (> 0).
    bump_length : float
        Base length of the cosine part [m]; the rise and the fall each take half of it.
    start : float
        Distance of the bump's leading edge [m].
    plateau : float
        Length of a flat top [m] between rise and fall (0: a plain cosine bump).
    side : str
        "both" (default), "left" (a one-sided bump: only the left wheels) or "right".
    length : float, optional
        Road length [m]; default: the end of the bump plus ``start`` (equal run-in and run-out).
    """

    bump_height: float
    bump_length: float
    start: float = 10.0
    plateau: float = 0.0
    side: str = "both"
    length: float | None = None
    name: str = "bump"

    def __post_init__(self):
        _set(self, "bump_height", _positive("bump_height", self.bump_height))
        _set(self, "bump_length", _positive("bump_length", self.bump_length))
        _set(self, "start", _non_negative("start", self.start))
        _set(self, "plateau", _non_negative("plateau", self.plateau))
        _choice("side", self.side, ("both", "left", "right"))
        _event_length(self, self.start + self.bump_length + self.plateau)

    def _shape(self, x):
        half = 0.5 * self.bump_length
        return _plateau(x, self.start, half, self.plateau, half)

    @property
    def _amplitude(self) -> float:
        return self.bump_height


@dataclass(frozen=True)
class PotholeRoad(_EventRoad):
    """Pothole: a depression of ``depth`` with half-cosine edges of ``edge_length`` and a flat bottom.

    The road surface is opened over ``pothole_length`` (edges included). The edges are what the point
    contact of a simple tyre model sees; real tyres envelope short potholes, so do not make them shorter
    than the tyre model can follow.

    Parameters
    ----------
    depth : float
        Depth [m] (> 0; the height is -depth at the bottom).
    pothole_length : float
        Length at the surface [m], at least 2 * edge_length (equal: no flat bottom).
    start : float
        Distance of the leading edge [m].
    edge_length : float
        Length of each edge ramp [m] (> 0, so that slopes are finite).
    side : str
        "both", "left" or "right" (default "both").
    length : float, optional
        Road length [m]; default: the end of the pothole plus ``start``.
    """

    depth: float
    pothole_length: float
    start: float = 10.0
    edge_length: float = 0.05
    side: str = "both"
    length: float | None = None
    name: str = "pothole"

    def __post_init__(self):
        _set(self, "depth", _positive("depth", self.depth))
        _set(self, "pothole_length", _positive("pothole_length", self.pothole_length))
        _set(self, "start", _non_negative("start", self.start))
        _set(self, "edge_length", _positive("edge_length", self.edge_length))
        if self.pothole_length < 2.0 * self.edge_length:
            raise ValueError(
                f"pothole_length ({self.pothole_length} m) must be at least twice edge_length "
                f"({self.edge_length} m)"
            )
        _choice("side", self.side, ("both", "left", "right"))
        _event_length(self, self.start + self.pothole_length)

    def _shape(self, x):
        e = self.edge_length
        return _plateau(x, self.start, e, self.pothole_length - 2.0 * e, e)

    @property
    def _amplitude(self) -> float:
        return -self.depth


@dataclass(frozen=True)
class StepRoad(_EventRoad):
    """Smoothed step: a half-cosine ramp of ``ramp_length`` from 0 to ``step_height`` that stays up to the
    end of the road (and, like every road, is 0 beyond ``length``).

    Parameters
    ----------
    step_height : float
        Step height [m]; negative for a step down. Not zero.
    start : float
        Distance where the ramp begins [m].
    ramp_length : float
        Ramp length [m] (> 0, so that slopes are finite).
    side : str
        "both", "left" or "right" (default "both").
    length : float, optional
        Road length [m]; default: end of the ramp plus ``start``.
    """

    step_height: float
    start: float = 10.0
    ramp_length: float = 0.1
    side: str = "both"
    length: float | None = None
    name: str = "step"

    def __post_init__(self):
        _set(self, "step_height", _finite("step_height", self.step_height))
        if self.step_height == 0.0:
            raise ValueError("step_height must not be zero")
        _set(self, "start", _non_negative("start", self.start))
        _set(self, "ramp_length", _positive("ramp_length", self.ramp_length))
        _choice("side", self.side, ("both", "left", "right"))
        _event_length(self, self.start + self.ramp_length)

    def _shape(self, x):
        return _plateau(x, self.start, self.ramp_length, math.inf, 0.0)

    @property
    def _amplitude(self) -> float:
        return self.step_height


@dataclass(frozen=True)
class CompositeRoad(_Road):
    """Sum of roads: height and slope are the sums of the parts'. length = the longest part's length.

    Parameters
    ----------
    parts : sequence of roads
        At least one road object (each keeps its own zero outside its own [0, length]).
    """

    parts: tuple
    name: str = "composite"
    length: float = field(init=False)

    def __post_init__(self):
        parts = tuple(self.parts)
        if not parts:
            raise ValueError("a CompositeRoad needs at least one part")
        for k, part in enumerate(parts):
            if not isinstance(part, _Road):
                raise ValueError(f"parts[{k}] is not a road: {part!r}")
        _set(self, "parts", parts)
        _set(self, "length", max(p.length for p in parts))

    def _height(self, x, track):
        return sum(p.height(x, track) for p in self.parts)

    def _slope(self, x, track):
        return sum(p.slope(x, track) for p in self.parts)


def rough_road(seed: int, length: float = 400.0, road_class: str = "D", track_width: float | None = None,
               *, name: str = "rough_road") -> CompositeRoad:
    """The "rougher road" preset: an ISO 8608 random road plus three discrete disturbances.

    Used for the paper's half-car Case 3 and the irregular road of the full-car combined scenario.
    Contents (positions drawn from ``seed``, one event in each of the second, third and fourth quarter
    of the road, so the first quarter is free for the transient cut): a 30 mm raised-cosine bump across
    the road (0.5 m), a 25 mm bump under the left wheels only
    (0.4 m) and a 40 mm pothole under the right wheels only (0.6 m, 50 mm edges).

    Parameters
    ----------
    seed : int
        Seed of the random profile and of the disturbance positions (bit-identical for the same seed).
    length : float
        Road length [m], >= 100.
    road_class : str
        ISO 8608 class of the random part (default "D", poor; "C" for a milder variant).
    track_width : float, optional
        Track width [m] for the left/right coherence (needed for the right track).
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an int, got {seed!r}")
    length = _positive("length", length)
    if length < 100.0:
        raise ValueError(f"length must be at least 100 m for the rough-road preset, got {length}")
    road_seed, event_seed = np.random.SeedSequence(int(seed)).spawn(2)
    base = ISO8608Road(road_class, length, int(road_seed.generate_state(1, np.uint32)[0]),
                       track_width=track_width, name=f"{name}:iso8608")
    rng = np.random.default_rng(event_seed)
    quarter = (length - 40.0) / 4.0
    x1, x2, x3 = (20.0 + quarter * (k + rng.uniform(0.2, 0.8)) for k in range(1, 4))
    events = (
        BumpRoad(0.030, 0.5, start=x1, length=length, name=f"{name}:bump"),
        BumpRoad(0.025, 0.4, start=x2, side="left", length=length, name=f"{name}:left_bump"),
        PotholeRoad(0.040, 0.6, start=x3, edge_length=0.05, side="right", length=length,
                    name=f"{name}:right_pothole"),
    )
    return CompositeRoad((base,) + events, name=name)


# --------------------------------------------------------------------------------------------------
# time signals


def sample(road, speed: float, t, track: str = "left", delay: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Road height and vertical velocity under a wheel at constant speed.

    x = speed * (t - delay); z = road.height(x), zdot = speed * road.slope(x).

    Parameters
    ----------
    road : road object
        Any road of this module.
    speed : float
        Vehicle speed [m/s], > 0.
    t : array-like
        Times [s].
    track : str
        "left" or "right".
    delay : float
        Time delay [s] of this wheel behind the reference (front) axle: wheelbase / speed for the rear.

    Returns
    -------
    (z, zdot) : tuple of numpy.ndarray
        Height [m] and vertical velocity [m/s], shaped like ``t``.
    """
    speed = _positive("speed", speed)
    delay = _finite("delay", delay)
    try:
        t = np.asarray(t, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"t must be an array of times in seconds, got {t!r}") from None
    if not np.all(np.isfinite(t)):
        raise ValueError("t contains NaN or infinite times")
    x = speed * (t - delay)
    return road.height(x, track), speed * road.slope(x, track)


# --------------------------------------------------------------------------------------------------
# plain-data description


ROAD_TYPES: dict[str, type] = {
    "chirp": ChirpRoad,
    "multisine": MultisineRoad,
    "iso8608": ISO8608Road,
    "bump": BumpRoad,
    "pothole": PotholeRoad,
    "step": StepRoad,
    "composite": CompositeRoad,
}
_TYPE_OF = {cls: tag for tag, cls in ROAD_TYPES.items()}
_ROUGH_KEYS = {"seed": int, "length": float, "road_class": str, "track_width": float, "name": str}


class _TypeMismatch(ValueError):
    """A plain-data value of the wrong kind (number/string/list/table) for its key."""


def _convert(value, hint, key: str):
    """Check a plain-data value against a field annotation and convert it (strictly)."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        # a Generator seed cannot come from plain data, so it is not offered as an alternative
        args = [a for a in typing.get_args(hint) if a is not type(None) and a is not np.random.Generator]
        if value is None and len(args) < len(typing.get_args(hint)):
            return None
        mismatches = []
        for arg in args:
            try:
                return _convert(value, arg, key)
            except _TypeMismatch as exc:
                mismatches.append(str(exc))
            # any other ValueError: the kind matched but the content is wrong; report it as it is
        raise _TypeMismatch(" or ".join(mismatches))
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _TypeMismatch(f"key {key!r} must be a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _TypeMismatch(f"key {key!r} must be an integer, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise _TypeMismatch(f"key {key!r} must be a string, got {value!r}")
        return value
    if origin is tuple:
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
            raise _TypeMismatch(f"key {key!r} must be a list, got {value!r}")
        item = typing.get_args(hint)[0]
        return tuple(_convert(v, item, f"{key}[{i}]") for i, v in enumerate(value))
    if hint is CoherenceModel:
        if not isinstance(value, Mapping):
            raise _TypeMismatch(f"key {key!r} must be a table {{omega_p, p, a}}, got {value!r}")
        allowed = {"omega_p": float, "p": float, "a": float}
        unknown = set(value) - set(allowed)
        if unknown:
            raise ValueError(f"unknown key(s) {sorted(unknown)} in {key!r}; allowed: {sorted(allowed)}")
        missing = {"omega_p", "p"} - set(value)
        if missing:
            raise ValueError(f"missing key(s) {sorted(missing)} in {key!r}")
        return CoherenceModel(**{k: _convert(v, allowed[k], f"{key}.{k}") for k, v in value.items()})
    if hint is np.random.Generator:
        raise _TypeMismatch(f"key {key!r} cannot be a numpy Generator in plain data")
    raise _TypeMismatch(f"key {key!r}: unsupported value {value!r}")


def road_from_dict(d: Mapping, *, context: Mapping | None = None):
    """Build a road from plain data, e.g. ``{"type": "iso8608", "road_class": "C", "length": 500,
    "seed": 1}``.

    Types: "chirp", "multisine", "iso8608", "bump", "pothole", "step", "composite" (key ``parts``: a list
    of tables) and "rough" (:func:`rough_road`; keys seed, length, road_class, track_width, name). The
    other keys are the constructor arguments of the matching class.

    Validation is strict: a missing ``type``, an unknown type, an unknown or missing key, a value of the
    wrong type and any value the constructor rejects raise ValueError naming the key.

    ``context`` supplies values that belong to the vehicle rather than to the road, e.g.
    ``{"track_width": 1.72}``: they fill keys the table leaves out (only for road types that have the key),
    and a table value that disagrees with the context is an error (a number is never typed twice).
    """
    if not isinstance(d, Mapping):
        raise ValueError(f"a road description must be a table/dict, got {type(d).__name__}")
    if "type" not in d:
        raise ValueError(f"road table has no 'type' key (one of {', '.join([*ROAD_TYPES, 'rough'])})")
    tag = d["type"]
    body = {k: v for k, v in d.items() if k != "type"}
    context = dict(context or {})
    if tag == "rough":
        return _build_checked(tag, rough_road, _ROUGH_KEYS, {"seed"}, body, context)
    if tag not in ROAD_TYPES:
        raise ValueError(f"unknown road type {tag!r}; known: {', '.join([*ROAD_TYPES, 'rough'])}")
    cls = ROAD_TYPES[tag]
    hints = typing.get_type_hints(cls)
    init_fields = [f for f in dataclasses.fields(cls) if f.init and f.name != "_"]
    schema = {f.name: hints[f.name] for f in init_fields}
    required = {
        f.name for f in init_fields
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    }
    if tag == "composite":
        unknown = set(body) - set(schema)
        if unknown:
            raise ValueError(f"unknown key(s) {sorted(unknown)} for road type 'composite'")
        if "parts" not in body:
            raise ValueError("missing key 'parts' for road type 'composite'")
        parts = body["parts"]
        if isinstance(parts, (str, bytes, Mapping)) or not isinstance(parts, Sequence):
            raise ValueError("key 'parts' must be a list of road tables")
        built = []
        for i, part in enumerate(parts):
            try:
                built.append(road_from_dict(part, context=context))
            except ValueError as exc:
                raise ValueError(f"parts[{i}]: {exc}") from None
        name = _convert(body.get("name", "composite"), str, "name")
        return CompositeRoad(tuple(built), name=name)
    return _build_checked(tag, cls, schema, required, body, context)


def _build_checked(tag, factory, schema, required, body, context):
    unknown = set(body) - set(schema)
    if unknown:
        raise ValueError(f"unknown key(s) {sorted(unknown)} for road type {tag!r}; allowed: {sorted(schema)}")
    kwargs = {}
    for key, value in body.items():
        kwargs[key] = _convert(value, schema[key], key)
    for key, value in context.items():
        if key not in schema:
            continue
        if key in kwargs:
            if kwargs[key] != value:
                raise ValueError(
                    f"key {key!r} = {kwargs[key]!r} in the road table disagrees with the vehicle's {value!r}"
                )
        else:
            kwargs[key] = value
    missing = set(required) - set(kwargs)
    if missing:
        raise ValueError(f"missing key(s) {sorted(missing)} for road type {tag!r}")
    try:
        return factory(**kwargs)
    except ValueError as exc:
        raise ValueError(f"road type {tag!r}: {exc}") from None


def road_to_dict(road) -> dict:
    """Plain-data description of ``road`` (inverse of :func:`road_from_dict`; TOML-serialisable)."""
    if isinstance(road, CompositeRoad):
        return {"type": "composite", "name": road.name, "parts": [road_to_dict(p) for p in road.parts]}
    tag = _TYPE_OF.get(type(road))
    if tag is None:
        raise ValueError(f"not a road of lumped.roads: {road!r}")
    out = {"type": tag}
    for f in dataclasses.fields(road):
        if not f.init or f.name == "_":
            continue
        value = getattr(road, f.name)
        if value is None:
            continue  # TOML has no null; absent means the default None
        if isinstance(value, np.random.Generator):
            raise ValueError("a road seeded with a numpy Generator cannot be written as plain data")
        if isinstance(value, CoherenceModel):
            value = {"omega_p": value.omega_p, "p": value.p, "a": value.a}
        elif isinstance(value, tuple):
            value = list(value)
        elif isinstance(value, np.integer):
            value = int(value)
        out[f.name] = value
    return out
