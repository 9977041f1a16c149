"""Spring and damper characteristics shared by every model (lumped and PyBullet).

One place turns a characteristic description into a force law. Each characteristic is a small frozen
object with

* ``force(x)``        -- plain-float evaluation (the PyBullet step loop calls this; no numpy overhead),
* ``force_array(x)``  -- vectorised evaluation for plots and checks,
* ``slope(x)``        -- dF/dx, used for static equilibrium and linearisation,
* ``with_scale(compression, extension=None)`` -- the paper's shape-preserving scaling (eq. 25),
  F_opt(x) = C_opt * F(x), with optionally separate factors for the compression branch (x >= 0) and
  the extension branch (x < 0), as the paper stresses non-symmetric characteristics,
The compiled lumped kernels evaluate the same laws from a packed array
(:func:`lumped.models.kernels.pack`); ``tests/test_characteristics.py`` checks the two agree.

Sign convention: the argument ``x`` is positive in compression (bump) -- spring deflection from the free
length [m], damper velocity [m/s] or stop penetration [m] -- and the force is positive when it pushes the
body up and the wheel down (compressive).

Scale factors are absolute, relative to the base shape: ``c.with_scale(1.2).with_scale(0.9)`` has scale
0.9, not 1.08, so a design variable of the optimiser maps to exactly one characteristic.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import ClassVar

import numpy as np

from lumped.errors import DataFileError, FitError, read_text_file


def _check_scale(compression: float, extension: float) -> None:
    for name, value in (("compression", compression), ("extension", extension)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
            raise ValueError(f"scale factor ({name}) must be a finite positive number, got {value!r}")


@dataclass(frozen=True)
class _Scaled:
    """Mixin holding the eq. 25 scale factors."""

    def with_scale(self, compression: float, extension: float | None = None):
        """Return a copy scaled as in eq. 25: F_opt(x) = C * F(x).

        ``compression`` [-] applies where x >= 0, ``extension`` [-] (default: the same) where x < 0.
        """
        extension = compression if extension is None else extension
        _check_scale(compression, extension)
        if compression != extension and abs(self._base(0.0)) > 1e-9:
            raise ValueError(
                "separate compression/extension scale factors need a characteristic with F(0) = 0, "
                f"this one has F(0) = {self._base(0.0):.6g} N"
            )
        return replace(self, scale_compression=float(compression), scale_extension=float(extension))

    @property
    def is_symmetric_scale(self) -> bool:
        return self.scale_compression == self.scale_extension

    def force(self, x: float) -> float:
        """Force [N] at x (deflection [m] or velocity [m/s], compression positive)."""
        s = self.scale_compression if x >= 0.0 else self.scale_extension
        return s * self._base(x)

    def slope(self, x: float) -> float:
        """dF/dx at x [N/m or N s/m]."""
        s = self.scale_compression if x >= 0.0 else self.scale_extension
        return s * self._base_slope(x)

    def force_array(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return np.vectorize(self.force, otypes=[float])(x)



@dataclass(frozen=True)
class ZeroCharacteristic(_Scaled):
    """An absent element (no force). Lets a model omit a stop or an anti-roll bar without branches."""

    scale_compression: float = 1.0
    scale_extension: float = 1.0

    @property
    def is_linear(self) -> bool:
        return True

    def _base(self, x: float) -> float:
        return 0.0

    def _base_slope(self, x: float) -> float:
        return 0.0

    def describe(self) -> dict:
        return {"type": "zero"}


@dataclass(frozen=True)
class Linear(_Scaled):
    """Linear characteristic F = C * k * x: a linear spring (k in N/m) or damper (k in N s/m)."""

    coefficient: float
    scale_compression: float = 1.0
    scale_extension: float = 1.0
    # how the coefficient was derived from a nonlinear curve (lumped.vehicle.linearisation), if it was:
    # {"method", "of", the r.m.s. value used, ...}; None for a coefficient given as a number
    derivation: dict | None = field(default=None, compare=False)

    def __post_init__(self):
        if not (math.isfinite(self.coefficient) and self.coefficient >= 0.0):
            raise ValueError(f"linear coefficient must be finite and >= 0, got {self.coefficient!r}")

    @property
    def is_linear(self) -> bool:
        return self.is_symmetric_scale

    @property
    def effective_coefficient(self) -> float:
        """C * k; only meaningful with a symmetric scale."""
        return self.scale_compression * self.coefficient

    def _base(self, x: float) -> float:
        return self.coefficient * x

    def _base_slope(self, x: float) -> float:
        return self.coefficient

    def describe(self) -> dict:
        d = {"type": "linear", "coefficient": self.coefficient,
             "scale_compression": self.scale_compression, "scale_extension": self.scale_extension}
        if self.derivation is not None:
            d["derivation"] = dict(self.derivation)
        return d


@lru_cache(maxsize=256)
def _pchip_slopes(x: tuple[float, ...], y: tuple[float, ...]) -> tuple[float, ...]:
    """Fritsch-Carlson monotone cubic slopes (as scipy.interpolate.PchipInterpolator); cached, because
    every rescaled copy of a table (an optimiser makes thousands) has the same knots."""
    from scipy.interpolate import PchipInterpolator

    xa, ya = np.asarray(x), np.asarray(y)
    return tuple(float(v) for v in PchipInterpolator(xa, ya).derivative()(xa))


@dataclass(frozen=True)
class Table(_Scaled):
    """Look-up table characteristic with monotone (PCHIP, Fritsch-Carlson) interpolation.

    Used for the progressive rear leaf spring, the bump stops, or a damper given as a table. Outside the
    table the force continues linearly with the end slopes (documented extrapolation, no clipping).
    """

    x: tuple[float, ...]
    f: tuple[float, ...]
    scale_compression: float = 1.0
    scale_extension: float = 1.0
    name: str = "table"
    _d: tuple[float, ...] = field(default=(), repr=False, compare=False)

    def __post_init__(self):
        x = np.asarray(self.x, dtype=float)
        f = np.asarray(self.f, dtype=float)
        if x.ndim != 1 or x.size < 2 or x.shape != f.shape:
            raise ValueError(f"{self.name}: a table needs two equal-length columns of at least 2 points")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(f))):
            raise ValueError(f"{self.name}: table contains NaN or infinite values")
        if np.any(np.diff(x) <= 0.0):
            i = int(np.argmax(np.diff(x) <= 0.0))
            raise ValueError(f"{self.name}: table abscissa must be strictly increasing (row {i + 1} to {i + 2})")
        if np.any(np.diff(f) < 0.0):
            i = int(np.argmax(np.diff(f) < 0.0))
            raise ValueError(f"{self.name}: table force must be monotone non-decreasing (row {i + 1} to {i + 2})")
        object.__setattr__(self, "x", tuple(float(v) for v in x))
        object.__setattr__(self, "f", tuple(float(v) for v in f))
        object.__setattr__(self, "_d", _pchip_slopes(self.x, self.f))

    @property
    def is_linear(self) -> bool:
        return False

    def _locate(self, x: float) -> int:
        i = bisect_right(self.x, x) - 1
        return min(max(i, 0), len(self.x) - 2)

    def _base(self, x: float) -> float:
        xs, fs, ds = self.x, self.f, self._d
        if x <= xs[0]:
            return fs[0] + ds[0] * (x - xs[0])
        if x >= xs[-1]:
            return fs[-1] + ds[-1] * (x - xs[-1])
        i = self._locate(x)
        h = xs[i + 1] - xs[i]
        t = (x - xs[i]) / h
        t2 = t * t
        t3 = t2 * t
        return ((2 * t3 - 3 * t2 + 1) * fs[i] + (t3 - 2 * t2 + t) * h * ds[i]
                + (-2 * t3 + 3 * t2) * fs[i + 1] + (t3 - t2) * h * ds[i + 1])

    def _base_slope(self, x: float) -> float:
        xs, fs, ds = self.x, self.f, self._d
        if x <= xs[0]:
            return ds[0]
        if x >= xs[-1]:
            return ds[-1]
        i = self._locate(x)
        h = xs[i + 1] - xs[i]
        t = (x - xs[i]) / h
        t2 = t * t
        return ((6 * t2 - 6 * t) * fs[i] / h + (3 * t2 - 4 * t + 1) * ds[i]
                + (-6 * t2 + 6 * t) * fs[i + 1] / h + (3 * t2 - 2 * t) * ds[i + 1])

    def describe(self) -> dict:
        return {"type": "table", "name": self.name, "x": list(self.x), "f": list(self.f),
                "scale_compression": self.scale_compression, "scale_extension": self.scale_extension}


@dataclass(frozen=True)
class ExpBranch:
    """One operating mode of the paper's damper function: B_F(v) = A exp(-k v) + B exp(q v) (eq. 26),
    force = B_F(v) * v (eq. 2). A, B in N s/m; k, q in s/m; v in m/s."""

    A: float
    k: float
    B: float
    q: float

    def coefficient(self, v: float) -> float:
        """The damping coefficient B_F(v) [N s/m] (eq. 26).

        ``v``: damper velocity [m/s] (compression positive).
        """
        return self.A * math.exp(-self.k * v) + self.B * math.exp(self.q * v)

    def canonical(self) -> ExpBranch:
        """The two terms are interchangeable (A e^(-k v) = B' e^(q' v) with B' = A, q' = -k); order them so
        that k >= -q, which makes fitted coefficients comparable."""
        if self.k >= -self.q:
            return self
        return ExpBranch(A=self.B, k=-self.q, B=self.A, q=-self.k)

    def force(self, v: float) -> float:
        """Force B_F(v) v [N] (eq. 2).

        ``v``: damper velocity [m/s] (compression positive).
        """
        return self.coefficient(v) * v

    def slope(self, v: float) -> float:
        """dF/dv [N s/m] of :meth:`force`.

        ``v``: damper velocity [m/s] (compression positive).
        """
        ea = self.A * math.exp(-self.k * v)
        eb = self.B * math.exp(self.q * v)
        return ea + eb + v * (-self.k * ea + self.q * eb)


@dataclass(frozen=True)
class ExpDamper(_Scaled):
    """Nonlinear damper in the paper's form, F(v) = B_F(v) v with B_F(v) = A e^(-k v) + B e^(q v)
    (eq. 2 and 26), one branch fitted to the compression data (v >= 0) and one to the extension data
    (v < 0), as the paper fits "each operating mode" separately.

    Outside the fitted velocity range [v_min, v_max] the force continues linearly with the slope at the
    range end: the exponentials are not trusted beyond their data.
    """

    compression: ExpBranch
    extension: ExpBranch
    v_min: float  # m/s, < 0 (fastest extension in the data)
    v_max: float  # m/s, > 0 (fastest compression in the data)
    scale_compression: float = 1.0
    scale_extension: float = 1.0
    fit: FitReport | None = field(default=None, compare=False)

    def __post_init__(self):
        if not (self.v_min < 0.0 < self.v_max):
            raise ValueError(f"exp damper velocity range must straddle 0, got [{self.v_min}, {self.v_max}]")
        _check_monotone_branch("compression", self.compression, 0.0, self.v_max)
        _check_monotone_branch("extension", self.extension, self.v_min, 0.0)

    @property
    def is_linear(self) -> bool:
        return False

    def _base(self, v: float) -> float:
        if v >= 0.0:
            b = self.compression
            if v > self.v_max:
                return b.force(self.v_max) + b.slope(self.v_max) * (v - self.v_max)
            return b.force(v)
        b = self.extension
        if v < self.v_min:
            return b.force(self.v_min) + b.slope(self.v_min) * (v - self.v_min)
        return b.force(v)

    def _base_slope(self, v: float) -> float:
        if v >= 0.0:
            return self.compression.slope(min(v, self.v_max))
        return self.extension.slope(max(v, self.v_min))

    def describe(self) -> dict:
        c, e = self.compression, self.extension
        d = {"type": "exp_fit",
             "compression": {"A": c.A, "k": c.k, "B": c.B, "q": c.q},
             "extension": {"A": e.A, "k": e.k, "B": e.B, "q": e.q},
             "v_min": self.v_min, "v_max": self.v_max,
             "scale_compression": self.scale_compression, "scale_extension": self.scale_extension}
        if self.fit is not None:
            d["fit"] = self.fit.describe()
        return d


@lru_cache(maxsize=256)
def _check_monotone_branch(name: str, branch: ExpBranch, lo: float, hi: float) -> None:
    """A fitted branch must be monotone increasing over its data range (cached: rescaled copies of a
    damper share their branches)."""
    slopes = [branch.slope(v) for v in np.linspace(lo, hi, 201)]
    if min(slopes) <= 0.0 or not all(map(math.isfinite, slopes)):
        raise FitError(f"exp damper {name} branch is not monotone increasing on [{lo}, {hi}] m/s "
                       f"(min slope {min(slopes):.4g} N s/m); the fitted shape cannot be used")


@dataclass(frozen=True)
class FitReport:
    """Residuals of a characteristic fit, in N and relative to the largest |force| of the data."""

    rms_residual: float
    max_residual: float
    force_range: float
    n_points: int

    @property
    def relative_rms(self) -> float:
        return self.rms_residual / self.force_range

    @property
    def relative_max(self) -> float:
        return self.max_residual / self.force_range

    def describe(self) -> dict:
        return {"rms_residual_N": self.rms_residual, "max_residual_N": self.max_residual,
                "relative_rms": self.relative_rms, "relative_max": self.relative_max, "n_points": self.n_points}


def _fit_branch(v: np.ndarray, f: np.ndarray) -> ExpBranch:
    """Least-squares fit of F = (A e^(-k v) + B e^(q v)) v to one branch, from several starting points."""
    from scipy.optimize import least_squares

    vscale = float(np.max(np.abs(v)))
    fscale = float(np.max(np.abs(f)))
    u = v / vscale
    g = f / fscale

    def resid(p):
        a, k, b, q = p
        return (a * np.exp(-k * u) + b * np.exp(q * u)) * u - g

    best = None
    # starting coefficient: the least-squares slope through the origin. It is summed exactly (math.fsum)
    # rather than taken from np.polyfit: LAPACK's result depended on the alignment of its workspace, so
    # the start point, and through the fit every later result, differed in the last bits between processes.
    slope0 = math.fsum(u * g) / math.fsum(u * u)
    with np.errstate(over="ignore", invalid="ignore"):  # wild trial steps of LM are rejected anyway
        for k0 in (-5.0, -1.0, 1.0, 5.0):
            for q0 in (-5.0, -1.0, 1.0, 5.0):
                r = least_squares(resid, [slope0, k0, 0.1 * slope0, q0], method="lm", max_nfev=4000)
                if np.all(np.isfinite(r.x)) and np.isfinite(r.cost) and (best is None or r.cost < best.cost):
                    best = r
    if best is None:
        raise FitError("exp damper fit did not converge from any starting point")
    a, k, b, q = best.x
    # back to physical units: coefficient in N s/m, exponents in s/m
    c = fscale / vscale
    return ExpBranch(A=float(a * c), k=float(k / vscale), B=float(b * c), q=float(q / vscale)).canonical()


@lru_cache(maxsize=32)
def _fit_branches(v: tuple[float, ...], f: tuple[float, ...], disk: bool = False) -> ExpDamper:
    """The two branch fits of :func:`fit_exp_damper` (checked data), cached: every case loads the vehicle,
    and these least-squares fits from several starting points took two thirds of a case's run time. With
    ``disk`` the fit is also kept on disk for every later process of the machine (:func:`_fit_cache_file`)."""
    path = _fit_cache_file(v, f) if disk else None
    if path is not None:
        damper = _read_fit(path, v, f)
        if damper is not None:
            return damper
    va, fa = np.array(v), np.array(f)
    comp, ext = va > 0.0, va < 0.0
    damper = ExpDamper(compression=_fit_branch(va[comp], fa[comp]), extension=_fit_branch(va[ext], fa[ext]),
                       v_min=float(va.min()), v_max=float(va.max()))
    if path is not None:
        _write_fit(path, v, f, damper)
    return damper


FIT_CACHE_SCHEMA = "suspopt.exp-damper-fit/1"


def _fit_cache_file(v: tuple[float, ...], f: tuple[float, ...]) -> Path:
    """Where the disk cache keeps the fit of the curve (``v`` [m/s], ``f`` [N]): a file under the machine's
    suspopt cache folder (:func:`lumped.provenance.cache_folder`) named by a digest of the curve's exact
    values and of the fit code (this module's source, numpy's and scipy's versions), so a changed curve or
    a changed fit is a miss, never a stale hit."""
    import hashlib

    import scipy

    from lumped.provenance import cache_folder

    h = hashlib.sha256(Path(__file__).read_bytes())
    h.update(f"{np.__version__} {scipy.__version__}".encode())
    h.update(np.array(v, dtype=np.float64).tobytes() + b"|" + np.array(f, dtype=np.float64).tobytes())
    return cache_folder("fits") / f"exp-damper-{h.hexdigest()[:32]}.json"


def _branch_hex(b: ExpBranch) -> dict:
    return {name: float(getattr(b, name)).hex() for name in ("A", "k", "B", "q")}


def _read_fit(path: Path, v: tuple[float, ...], f: tuple[float, ...]) -> ExpDamper | None:
    """The fit kept in ``path`` for the curve ``v`` [m/s], ``f`` [N] (its floats stored exactly, as hex), or
    None when there is none or it is unreadable, for another curve or not a valid damper (then refitted)."""
    import json

    try:
        doc = json.loads(path.read_text())
        if doc.get("schema") != FIT_CACHE_SCHEMA or doc.get("n_points") != len(v) \
                or [float.fromhex(x) for x in doc["velocity"]] != list(v) \
                or [float.fromhex(x) for x in doc["force"]] != list(f):
            return None
        branches = {side: ExpBranch(**{k: float.fromhex(doc[side][k]) for k in ("A", "k", "B", "q")})
                    for side in ("compression", "extension")}
        return ExpDamper(compression=branches["compression"], extension=branches["extension"],
                         v_min=float(min(v)), v_max=float(max(v)))
    except (OSError, ValueError, TypeError, KeyError, AttributeError, FitError):
        return None


def _write_fit(path: Path, v: tuple[float, ...], f: tuple[float, ...], damper: ExpDamper) -> None:
    """Keep the fit ``damper`` of the curve ``v`` [m/s], ``f`` [N] in ``path`` (through a temporary name and a
    rename, so a concurrent reader sees the whole file or none); a folder that cannot be written only
    means the next process fits again."""
    import json
    import os

    doc = {"schema": FIT_CACHE_SCHEMA, "n_points": len(v), "velocity": [float(x).hex() for x in v],
           "force": [float(x).hex() for x in f], "compression": _branch_hex(damper.compression),
           "extension": _branch_hex(damper.extension)}
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(doc))
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)


def fit_exp_damper(velocity, force, max_relative_rms: float = 0.02,
                   max_relative_error: float = 0.05, disk_cache: bool = False) -> ExpDamper:
    """Fit the paper's damper function (eq. 2, 26) to curve data, each operating mode separately.

    velocity [m/s] (compression positive) and force [N] must include both signs. The fit is rejected with
    :class:`FitError` when its r.m.s. residual exceeds ``max_relative_rms`` or its largest residual exceeds
    ``max_relative_error`` (both relative to the largest |force| in the data), or when a branch is not
    monotone over its data range. The returned damper carries its :class:`FitReport`.

    ``velocity``: damper velocities of the curve data [m/s]; ``force``: the forces [N]; ``max_relative_rms``,
    ``max_relative_error``: the acceptance limits [-] as fractions of the largest |force| (default 2 % and 5 %);
    ``disk_cache``: keep the fit on disk for every later process of this machine (the vehicle loader's
    curves: each process of a job loads the vehicle, and the fits took 0.56 CPU-s of a worker's start);
    the result is the same to the last bit, and a changed curve or fit code is fitted again.
    """
    v = np.asarray(velocity, dtype=float)
    f = np.asarray(force, dtype=float)
    if v.shape != f.shape or v.ndim != 1:
        raise FitError("velocity and force must be 1-D arrays of equal length")
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(f))):
        raise FitError("damper curve contains NaN or infinite values")
    comp = v > 0.0
    ext = v < 0.0
    if comp.sum() < 4 or ext.sum() < 4:
        raise FitError("each operating mode (compression v > 0, extension v < 0) needs at least 4 points "
                       f"to fit 4 coefficients; got {int(comp.sum())} and {int(ext.sum())}")
    if np.any(np.abs(f[v == 0.0]) > 1e-9 * max(1.0, float(np.max(np.abs(f))))):
        raise FitError("a damper curve must pass through F = 0 at v = 0")
    damper = _fit_branches(tuple(v.tolist()), tuple(f.tolist()), disk_cache)
    res = np.array([damper.force(vi) for vi in v]) - f
    report = FitReport(rms_residual=float(np.sqrt(np.mean(res ** 2))), max_residual=float(np.max(np.abs(res))),
                       force_range=float(np.max(np.abs(f))), n_points=int(v.size))
    if report.relative_rms > max_relative_rms or report.relative_max > max_relative_error:
        raise FitError(f"exp damper fit residual too large: r.m.s. {100 * report.relative_rms:.2f} % "
                       f"(limit {100 * max_relative_rms:.1f} %), max {100 * report.relative_max:.2f} % "
                       f"(limit {100 * max_relative_error:.1f} %) of the largest force")
    return replace(damper, fit=report)


# --------------------------------------------------------------------------------------------------------
# Stops and anti-roll bar, built from the characteristics above.

@dataclass(frozen=True)
class _Stop:
    """A stop that engages when the travel beyond ``clearance`` [m] in its direction is positive; the
    shape gives the force over that penetration."""

    clearance: float
    shape: Table | Linear
    _direction: ClassVar[float]  # +1 bump (compression), -1 rebound (extension)
    _what: ClassVar[str]

    def __post_init__(self):
        if not (math.isfinite(self.clearance) and self.clearance >= 0.0):
            raise ValueError(f"{self._what} clearance must be >= 0 m, got {self.clearance!r}")

    def force(self, travel: float) -> float:
        p = self._direction * travel - self.clearance
        return self._direction * self.shape.force(p) if p > 0.0 else 0.0

    def slope(self, travel: float) -> float:
        p = self._direction * travel - self.clearance
        return self.shape.slope(p) if p > 0.0 else 0.0


class BumpStop(_Stop):
    """Bump stop: engages when the suspension travel from the design ride height exceeds ``clearance`` [m];
    its force is ``shape(travel - clearance)`` (compressive, positive)."""

    _direction = 1.0
    _what = "bump stop"


class ReboundStop(_Stop):
    """Rebound (droop) stop: engages when the travel is below ``-clearance`` [m]; its force is tensile
    (negative): ``-shape(-travel - clearance)``."""

    _direction = -1.0
    _what = "rebound stop"


@dataclass(frozen=True)
class AntiRollBar:
    """Anti-roll bar acting as a force pair at lateral spacing ``track`` [m].

    ``roll_stiffness`` K [N m/rad] is the moment per radian of relative roll between the body and the
    axle (or the wheels). With the travel difference d = travel_left - travel_right [m] at that spacing,
    the left side gets +k*d and the right side -k*d with k = K / track^2, so the moment is K * d / track.
    """

    roll_stiffness: float
    track: float
    scale: float = 1.0

    def __post_init__(self):
        if not (math.isfinite(self.roll_stiffness) and self.roll_stiffness >= 0.0):
            raise ValueError(f"anti-roll bar roll stiffness must be >= 0 N m/rad, got {self.roll_stiffness!r}")
        if not (math.isfinite(self.track) and self.track > 0.0):
            raise ValueError(f"anti-roll bar track must be > 0 m, got {self.track!r}")

    @property
    def rate(self) -> float:
        """k = C * K / track^2 [N/m]: force on the left side per metre of travel difference."""
        return self.scale * self.roll_stiffness / self.track ** 2

    def force(self, travel_difference: float) -> float:
        """Force [N] on the left side (the right side gets the negative).

        ``travel_difference``: travel of the left side minus the right side [m].
        """
        return self.rate * travel_difference

    def with_scale(self, scale: float) -> AntiRollBar:
        """A copy with the eq. 25 scale factor ``scale`` on the roll stiffness.

        ``scale``: the scale factor C [-] (> 0).
        """
        _check_scale(scale, scale)
        return replace(self, scale=float(scale))


# --------------------------------------------------------------------------------------------------------
# A complete suspension leg: what sits between one wheel (or spring seat) and the body.

RIDE_HEIGHT_MODES = ("preserved", "free_length")


def spring_deflection(spring, load: float, guess: float | None = None, what: str = "scaled spring") -> float:
    """Deflection [m] from the free length at which the monotone ``spring`` carries ``load`` [N].

    Without a ``guess`` [m] the root is searched on [-1, 1] m (a base spring of the vehicle description);
    with one, in a bracket grown from guess +- 0.05 m in 0.25 m steps up to +- 5 m (a rescaled copy of a
    spring whose base deflection is the guess).

    ``what``: what the spring is, for the error message.
    """
    from scipy.optimize import brentq

    g = lambda x: spring.force(x) - load  # noqa: E731
    if guess is None:
        if g(1.0) < 0.0:
            raise ValueError(f"the {what} cannot carry the design load {load:.1f} N within 1 m")
        return float(brentq(g, -1.0, 1.0, xtol=1e-13))
    lo, hi = guess - 0.05, guess + 0.05
    while g(lo) > 0.0 and lo > guess - 5.0:
        lo -= 0.25
    while g(hi) < 0.0 and hi < guess + 5.0:
        hi += 0.25
    if g(lo) > 0.0 or g(hi) < 0.0:
        raise ValueError(f"the {what} cannot carry the design load {load:.1f} N")
    return float(brentq(g, lo, hi, xtol=1e-13, rtol=1e-15))

@dataclass(frozen=True)
class SuspensionLeg:
    """Spring, damper and stops of one corner or one side of an axle.

    The suspension ``travel`` [m] is measured from the design ride height (positive in bump); the spring
    sees deflection ``design_deflection + travel`` from its free length. For the base (unscaled) spring,
    ``design_deflection`` is where it carries the design static load; how a scaled spring sets it is the
    ``ride_height`` option of :meth:`with_scales`. The stops keep their clearances from the design ride
    height either way.
    """

    spring: Linear | Table
    damper: Linear | Table | ExpDamper
    bump_stop: BumpStop
    rebound_stop: ReboundStop
    design_deflection: float
    base_design_deflection: float | None = None  # of the unscaled spring; defaults to design_deflection

    def __post_init__(self):
        if self.base_design_deflection is None:
            object.__setattr__(self, "base_design_deflection", float(self.design_deflection))

    def spring_force(self, travel: float) -> float:
        """Force [N] of the spring alone at ``travel``.

        ``travel``: travel from the design ride height [m] (compression positive).
        """
        return self.spring.force(self.design_deflection + travel)

    def elastic_force(self, travel: float) -> float:
        """Spring plus stops [N] at travel [m]."""
        return (self.spring.force(self.design_deflection + travel) + self.bump_stop.force(travel)
                + self.rebound_stop.force(travel))

    def elastic_slope(self, travel: float) -> float:
        """Elastic slope [N/m] (spring plus bump and rebound stops) at ``travel``.

        ``travel``: travel from the design ride height [m] (compression positive).
        """
        return (self.spring.slope(self.design_deflection + travel) + self.bump_stop.slope(travel)
                + self.rebound_stop.slope(travel))

    def force(self, travel: float, velocity: float) -> float:
        """Total leg force [N], compressive positive, at travel [m] and travel velocity [m/s]."""
        return self.elastic_force(travel) + self.damper.force(velocity)

    def static_travel(self, load: float) -> float:
        """Travel [m] from the design ride height at which spring + stops carry ``load`` [N]."""
        from scipy.optimize import brentq

        g = lambda s: self.elastic_force(s) - load  # noqa: E731
        lo, hi = -0.5, 0.5
        if g(lo) > 0.0 or g(hi) < 0.0:
            raise ValueError(f"the spring cannot carry a static load of {load:.1f} N within +-0.5 m of "
                             "the design ride height")
        return float(brentq(g, lo, hi, xtol=1e-12, rtol=1e-14))

    def with_scales(self, spring: tuple[float, float] | float | None = None,
                    damper: tuple[float, float] | float | None = None,
                    ride_height: str = "preserved") -> SuspensionLeg:
        """Copy with the spring and/or damper scaled (eq. 25); a float means the same factor both ways.

        ``ride_height`` says what a scaled spring keeps fixed:

        * ``"preserved"`` (default): the design ride height. The spring's free length (leaf camber, seat
          preload) is re-chosen so that the scaled spring carries the same design load at zero travel --
          how a spring rate is changed in practice, where ride height is a packaging constraint. The stops
          keep their clearances, and the static equilibrium stays at the design ride height.
        * ``"free_length"``: the spring's free length. The scaled spring then sags to a new static
          position (a softer spring sits lower, closer to the bump stop), the literal reading of eq. 25
          applied to a force-deflection curve measured from the free length.

        ``spring``, ``damper``: eq. 25 scale factors [-] as (compression, extension), or one float for both, or
        None to keep that element unscaled.
        """
        if ride_height not in RIDE_HEIGHT_MODES:
            raise ValueError(f"ride_height must be one of {RIDE_HEIGHT_MODES}, got {ride_height!r}")
        leg = self
        if spring is not None:
            c, e = (spring, spring) if isinstance(spring, (int, float)) else spring
            scaled = leg.spring.with_scale(c, e)
            deflection = self.base_design_deflection
            if ride_height == "preserved":
                load = self.design_load
                deflection = spring_deflection(scaled, load, self.base_design_deflection)
            leg = replace(leg, spring=scaled, design_deflection=deflection)
        if damper is not None:
            c, e = (damper, damper) if isinstance(damper, (int, float)) else damper
            leg = replace(leg, damper=leg.damper.with_scale(c, e))
        return leg

    @property
    def design_load(self) -> float:
        """Force [N] of the base (unscaled) spring at the base design deflection: the design static load."""
        # the unscaled law itself: the same number as spring.with_scale(1.0).force (a factor 1.0 is exact),
        # without building (and validating) a copy of the spring for every design
        return self.spring._base(self.base_design_deflection)

    @property
    def is_linear(self) -> bool:
        """True when spring and damper are linear (stops may still engage at large travel)."""
        return self.spring.is_linear and self.damper.is_linear

    def describe(self) -> dict:
        return {"spring": self.spring.describe(), "damper": self.damper.describe(),
                "bump_stop": {"clearance": self.bump_stop.clearance, "shape": self.bump_stop.shape.describe()},
                "rebound_stop": {"clearance": self.rebound_stop.clearance,
                                 "shape": self.rebound_stop.shape.describe()},
                "design_deflection": self.design_deflection}


# --------------------------------------------------------------------------------------------------------
# Reading curve files.

def read_curve(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a two-column CSV curve (``#`` comment lines, one header line). Returns (x, f) arrays.

    ``path``: the CSV file.
    """
    path = Path(path)
    rows = []
    header_seen = False
    for n, line in enumerate(read_text_file(path, "curve").splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        if not header_seen:
            header_seen = True
            if len(s.split(",")) != 2:
                raise DataFileError(f"{path}:{n}: expected a two-column header, got {s!r}")
            continue
        cells = s.split(",")
        if len(cells) != 2:
            raise DataFileError(f"{path}:{n}: expected 2 columns, got {len(cells)}")
        try:
            a, b = float(cells[0]), float(cells[1])
        except ValueError:
            raise DataFileError(f"{path}:{n}: not a number in {s!r}") from None
        if not (math.isfinite(a) and math.isfinite(b)):
            raise DataFileError(f"{path}:{n}: NaN or infinite value")
        rows.append((a, b))
    if len(rows) < 2:
        raise DataFileError(f"{path}: a curve needs at least 2 data rows")
    arr = np.array(rows)
    return arr[:, 0], arr[:, 1]


def curve_text(x, f, comments: str, header: tuple[str, str] = ("velocity", "force")) -> str:
    """The curve ``x`` (velocity or travel, SI or normalised), ``f`` (force, same convention) in the format
    :func:`read_curve` reads (and ``lumped/data/curves/`` holds): ``#`` comment lines (``comments``, one or
    more lines), the two-column ``header``, then the rows, each number with enough digits to read back
    exactly (repr)."""
    lines = [f"# {c}".rstrip() for c in comments.splitlines()] + [",".join(header)]
    lines += [f"{float(a)!r},{float(b)!r}" for a, b in zip(x, f)]
    return "\n".join(lines) + "\n"
