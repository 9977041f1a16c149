"""Compiled (numba) simulation loops for the lumped models, and the packed format of the characteristics
they read.

These are the fast paths the optimiser calls thousands of times per case, so they are shaped for the
processor rather than for reading: a suspension leg arrives as one flat float array whose tables are
polynomial coefficients per cell with the eq. 25 scale factors already multiplied in; the RK4 loops are
compiled without reference counting (they allocate nothing) and with FMA contraction only (no
reassociation, so a run is bit-reproducible on a given machine); the latency-bound quarter-car loop
integrates its travel velocity and tyre-deflection rate as states of their own, so each stage's damper input
is one multiply-add after the previous damper force, while the throughput-bound half car does not.
``docs/performance.md`` gives each choice with its measured effect and ``benchmarks/lumped_speed.py``
measures them. Each kernel has a plain-Python reference: :func:`packed_force` mirrors the ``force`` methods
of :mod:`lumped.vehicle.characteristics`, and the RK4 loops integrate exactly the equations of
``quarter_car.rhs`` / ``half_car.rhs``; ``tests/test_characteristics.py``, ``tests/test_quarter_car.py`` and
``tests/test_half_car.py`` compare them.

Integration: classical fourth-order Runge-Kutta with a fixed step ``dt``; the road is supplied on the
half-step grid (2n+1 samples at t = j dt/2) so that the midpoint stages see the true road, not an
interpolation. Accelerations are recorded from the first RK4 stage, i.e. the exact model derivative at each
output time.
"""

from __future__ import annotations

import math
from functools import lru_cache
from types import FunctionType

import numpy as np
from numba import njit, prange, types
from numba.extending import intrinsic

from lumped.vehicle.characteristics import ExpBranch, ExpDamper, Linear, SuspensionLeg, Table, ZeroCharacteristic

# --------------------------------------------------------------------------------------------------------
# The packed format: characteristics and legs as flat float64 arrays (written here, read by the kernels
# below). The first element of a packed characteristic is its kind code.

KIND_ZERO = 0.0
KIND_LINEAR = 1.0
KIND_TABLE = 2.0
KIND_EXP = 3.0
EXP_TABLE_INTERVALS = 256  # uniform intervals per branch of the tabulated exp damper


def pack(characteristic) -> np.ndarray:
    """A characteristic of :mod:`lumped.vehicle.characteristics` as the flat array :func:`packed_force`
    evaluates, the eq. 25 scale factors multiplied into the coefficients (one copy per side):

    * zero: [kind];
    * linear: [kind, C_c k, C_e k];
    * table: [kind, n, 1/h (0 if the abscissa is not uniform), x (n), compression block, extension block].
      A block (4 n + 4) is [F(x_0), F'(x_0), F(x_n-1), F'(x_n-1), cells (4 (n-1)), end cell (4)] times that
      side's scale factor, the cells being the table's cubic on each interval as power-basis coefficients
      in the local coordinate t (:func:`hermite_cells`). A uniform table is indexed directly instead of by
      bisection (same interpolant, fewer branches);
    * exp damper: each branch tabulated on a uniform grid of ``EXP_TABLE_INTERVALS`` intervals with the
      exact force and slope at the knots, evaluated by cubic Hermite interpolation (error below 1e-6 of the
      force for the shipped curves, checked by the tests); outside [v_min, v_max] the same linear
      continuation as ``force``. Two exponentials per call made the damper the dearest part of the
      nonlinear RK4 loops; the table costs a multiply, a floor and a cubic. Layout in :func:`_exp_table`.
    """
    if isinstance(characteristic, ZeroCharacteristic):
        return np.array([KIND_ZERO])
    if isinstance(characteristic, Linear):
        c = characteristic
        return np.array([KIND_LINEAR, c.scale_compression * c.coefficient, c.scale_extension * c.coefficient])
    if isinstance(characteristic, Table):
        c = characteristic
        head, block = _table_payload(c.x, c.f, c._d)
        return np.concatenate([[KIND_TABLE], head, c.scale_compression * block, c.scale_extension * block])
    if isinstance(characteristic, ExpDamper):
        c = characteristic
        head, ext, comp = _exp_table(c.compression, c.extension, c.v_min, c.v_max)
        return np.concatenate([[KIND_EXP], head, c.scale_extension * ext, c.scale_compression * comp])
    raise TypeError(f"no packed form for {type(characteristic).__name__}")


def pack_leg(leg: SuspensionLeg) -> np.ndarray:
    """A suspension leg as one flat array for the compiled kernels: [design_deflection, bump_clearance,
    rebound_clearance, offsets (4), spring, damper, bump shape, rebound shape]. Built once per leg and kept
    on it (the leg is immutable; the step-size check and the simulation both need it): callers must not
    modify it."""
    cached = leg.__dict__.get("_packed")
    if cached is None:
        parts = [pack(leg.spring), pack(leg.damper), pack(leg.bump_stop.shape), pack(leg.rebound_stop.shape)]
        offs = []
        pos = 7
        for p in parts:
            offs.append(float(pos))
            pos += p.size
        cached = np.concatenate([np.array([leg.design_deflection, leg.bump_stop.clearance,
                                           leg.rebound_stop.clearance] + offs)] + parts)
        object.__setattr__(leg, "_packed", cached)
    return cached


def leg_max_rates(leg: SuspensionLeg) -> tuple[float, float]:
    """Largest elastic slope [N/m] over the stop range plus 50 mm either side, and largest damper slope
    [N s/m] over +-3 m/s: the stiffest linearisation, for the RK4 step-size check. Central differences of
    the compiled force laws on 241-point grids (cheap enough to run for every design of a landscape).

    ``leg``: the suspension leg (packed here).
    """
    packed = pack_leg(leg)
    s = np.linspace(-leg.rebound_stop.clearance - 0.05, leg.bump_stop.clearance + 0.05, 241)
    v = np.linspace(-3.0, 3.0, 241)
    zero = np.zeros_like(s)
    elastic = leg_force_array(packed, s, zero) - leg_force_array(packed, zero, zero)
    damper = leg_force_array(packed, zero, v) - leg_force_array(packed, zero, zero)
    return float(np.max(np.diff(elastic) / np.diff(s))), float(np.max(np.diff(damper) / np.diff(v)))


def hermite_cells(f: np.ndarray, d: np.ndarray, h) -> np.ndarray:
    """Cubic Hermite interpolant through values ``f`` [N] and slopes ``d`` [N/m or N s/m] at n knots with
    interval widths ``h`` [m or m/s] (n - 1, or a scalar), as flat power-basis coefficients (c0, c1, c2, c3)
    per interval: on interval i, with t = (x - x_i) / h_i in [0, 1], F = c0 + c1 t + c2 t^2 + c3 t^3. The
    same cubic as the basis-function
    form of ``Table._base`` (to rounding); the compiled kernels evaluate it with a few multiply-adds
    instead of about twenty operations (measured +6 % quarter-car and +12 % half-car RK4 runs per second
    with the exp damper)."""
    f0, f1 = f[:-1], f[1:]
    m0, m1 = h * d[:-1], h * d[1:]
    return np.column_stack([f0, m0, 3.0 * (f1 - f0) - 2.0 * m0 - m1, 2.0 * (f0 - f1) + m0 + m1]).ravel()


def _end_cell(f: float, d: float, h: float) -> np.ndarray:
    """One more cell after the last knot (value f, slope d, width h): the straight continuation. A look-up
    whose cell index rounds up to the end knot lands there and gets the end value, so the kernels index
    the cells without a clamp."""
    return np.array([f, h * d, 0.0, 0.0])


@lru_cache(maxsize=64)
def _exp_table(c: ExpBranch, e: ExpBranch, v_min: float,
               v_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scale-free parts of a packed exp damper, cached: an optimiser packs the same shape with new
    scale factors thousands of times. Packed layout: [kind, n, v_min, v_max, n/|v_min|, n/v_max, extension
    block, compression block]; the extension block is C_e [F(v_min), F'(v_min), cells (4n), end cell (4)], the
    compression block C_c [F(v_max), F'(v_max), cells (4n), end cell (4)], the cells being
    :func:`hermite_cells` of the exact force and slope at n + 1 uniform knots of the branch, and the end
    cell (:func:`_end_cell`) the continuation after the knot at v = 0 and v = v_max respectively."""
    n = EXP_TABLE_INTERVALS
    ve = np.linspace(v_min, 0.0, n + 1)
    vc = np.linspace(0.0, v_max, n + 1)
    cells_e = hermite_cells(np.array([e.force(v) for v in ve]), np.array([e.slope(v) for v in ve]), -v_min / n)
    cells_c = hermite_cells(np.array([c.force(v) for v in vc]), np.array([c.slope(v) for v in vc]), v_max / n)
    head = np.array([float(n), v_min, v_max, n / -v_min, n / v_max])
    ext = np.concatenate([[e.force(v_min), e.slope(v_min)], cells_e, _end_cell(e.force(0.0), e.slope(0.0), -v_min / n)])
    comp = np.concatenate([[c.force(v_max), c.slope(v_max)], cells_c, _end_cell(c.force(v_max), c.slope(v_max),
                                                                                 v_max / n)])
    for a in (head, ext, comp):
        a.flags.writeable = False
    return head, ext, comp



@lru_cache(maxsize=256)
def _table_payload(x: tuple[float, ...], f: tuple[float, ...],
                   d: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The scale-free parts of a packed table, ([n, 1/h, x], block), cached (rescaled copies of a table
    share them)."""
    n = len(x)
    h = np.diff(x)
    inv_h = 1.0 / h[0] if float(np.max(np.abs(h - h[0]))) <= 1e-12 * h[0] else 0.0
    head = np.concatenate([[float(n), inv_h], x])
    block = np.concatenate([[f[0], d[0], f[-1], d[-1]], hermite_cells(np.array(f), np.array(d), h),
                            _end_cell(f[-1], d[-1], h[-1])])
    head.flags.writeable = False
    block.flags.writeable = False
    return head, block



_KL = KIND_LINEAR
_KT = KIND_TABLE
_KE = KIND_EXP


@intrinsic
def _at(typingctx, buf, i):
    """buf[i] as a plain load: the packed look-ups index with offsets that are never negative, and numba's
    negative-index wraparound (a compare and a conditional move per load) is measurable there."""
    if not (isinstance(buf, types.Array) and buf.ndim == 1 and buf.layout == "C" and isinstance(i, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        idx = context.cast(builder, args[1], sig.args[1], types.intp)
        return builder.load(builder.gep(ary.data, [idx], inbounds=True))

    return buf.dtype(buf, i), codegen


@njit(cache=True, inline="never", forceinline=False, _nrt=False)
def _bisect(buf, xs, n, x):
    """(cell, local coordinate) of x in the non-uniform abscissa buf[xs : xs + n], x strictly inside it.
    Out of line (it serves only non-uniform tables): inlined, its copies made the cold compile of the
    kernels 1.5x longer. ``forceinline=False`` keeps LLVM from inlining it either (see ``_stop_force``)."""
    lo = 0
    hi = n - 1
    while hi - lo > 1:  # bisection: buf[xs + lo] <= x < buf[xs + hi]
        mid = (lo + hi) >> 1
        if _at(buf, xs + mid) <= x:
            lo = mid
        else:
            hi = mid
    return lo, (x - _at(buf, xs + lo)) / (_at(buf, xs + lo + 1) - _at(buf, xs + lo))


@njit(cache=True, inline="always")
def packed_force(buf, off, x):
    """Force of the packed characteristic starting at buf[off] (see ``pack()`` of each class). The eq. 25
    scale factors are in the packed coefficients, one copy per side. A NaN argument takes an extrapolation
    branch and returns NaN (never a look-up at a meaningless index).

    ``buf``: the packed array; ``off``: index of the characteristic's kind code in it; ``x``: deflection [m] or
    velocity [m/s], the characteristic's argument.
    """
    kind = _at(buf, off)
    if kind == _KL:  # Linear.pack: [kind, C_c k, C_e k]
        return (_at(buf, off + 1) if x >= 0.0 else _at(buf, off + 2)) * x
    if kind == _KT:
        # Table.pack: [kind, n, 1/h (0: not uniform), x (n), compression block, extension block], each block
        # (4n + 4) C [f(x_0), f'(x_0), f(x_n-1), f'(x_n-1), cells 4(n-1), end cell 4]
        p = off + 1
        n = int(_at(buf, p))
        inv_h = _at(buf, p + 1)
        xs = p + 2
        b = xs + n if x >= 0.0 else xs + 5 * n + 4
        if not x > _at(buf, xs):
            return _at(buf, b) + _at(buf, b + 1) * (x - _at(buf, xs))
        if x >= _at(buf, xs + n - 1):
            return _at(buf, b + 2) + _at(buf, b + 3) * (x - _at(buf, xs + n - 1))
        if inv_h > 0.0:  # uniform abscissa: direct index, u in [0, n - 1]; a rounding at a knot picks the
            u = (x - _at(buf, xs)) * inv_h  # neighbouring cell (or the end cell), same value and slope there
            lo = int(u)
            t = u - np.floor(u)
        else:
            lo, t = _bisect(buf, xs, n, x)
        c = b + 4 + 4 * lo
    elif kind == _KE:
        # tabulated exp damper (ExpDamper.pack): [kind, n, v_min, v_max, n/|v_min|, n/v_max, extension block
        # C_e [F(v_min), F'(v_min), cells 4n, end cell 4], compression block C_c [F(v_max), F'(v_max), cells
        # 4n, end cell 4]] on uniform velocity grids
        p = off + 1
        n = int(_at(buf, p))
        if x >= 0.0:
            vmax = _at(buf, p + 2)
            fo = p + 4 * n + 11
            if x >= vmax:
                return _at(buf, fo) + _at(buf, fo + 1) * (x - vmax)
            u = x * _at(buf, p + 4)
        else:
            vmin = _at(buf, p + 1)
            fo = p + 5
            if not x > vmin:
                return _at(buf, fo) + _at(buf, fo + 1) * (x - vmin)
            u = (x - vmin) * _at(buf, p + 3)
        # u in [0, n]: int() is floor here; floor() for t keeps the conversion back to float off the path
        t = u - np.floor(u)
        c = fo + 2 + 4 * int(u)
    else:
        return 0.0
    # the cell's cubic (hermite_cells) at local coordinate t, in Estrin's form
    return (_at(buf, c) + t * _at(buf, c + 1)) + (t * t) * (_at(buf, c + 2) + t * _at(buf, c + 3))


@njit(cache=True, inline="never", forceinline=False, _nrt=False, fastmath=False)
def _stop_force(buf, off, x):
    """Out-of-line evaluation for the rarely engaged stops (keeps the RK4 loop body small). Its flags are
    given (no FMA contraction, not force-inlined): inherited, they were those of the first kernel that
    compiled it in a process, so the stops' last bits depended on what ran first, and compiled first inside
    an LLVM-inlined look-up it was marked alwaysinline and inlined into every loop compiled after (the half
    car's then ran 23 % slower)."""
    return packed_force(buf, off, x)


@njit(cache=True, inline="always")
def leg_layout(leg):
    """Unpack the header of a packed SuspensionLeg once per run: (design_deflection, bump clearance,
    rebound clearance, offsets of spring, damper, bump shape, rebound shape). Reading these from the
    array inside every force evaluation made the quarter-car loop about 2x slower (measured).

    ``leg``: a leg packed by :func:`pack_leg`.
    """
    return (leg[0], leg[1], leg[2], int(leg[3]), int(leg[4]), int(leg[5]), int(leg[6]))


@njit(cache=True, inline="always")
def leg_forces(leg, lay, travel, velocity):
    """(elastic, damper) force [N] of a packed SuspensionLeg at travel [m] and travel velocity [m/s]: spring
    plus bump and rebound stops, and the damper. Written flat, with the stops out of line: nesting small
    inlined helpers here made the RK4 loops about 2x slower (measured).

    ``leg``: a leg packed by :func:`pack_leg`; ``lay``: its :func:`leg_layout`; ``travel``: travel from the
    design ride height [m] (compression positive); ``velocity``: travel velocity [m/s] (compression positive).
    """
    e = packed_force(leg, lay[3], lay[0] + travel)
    if travel > lay[1]:
        e += _stop_force(leg, lay[5], travel - lay[1])
    if -travel > lay[2]:
        e -= _stop_force(leg, lay[6], -travel - lay[2])
    return e, packed_force(leg, lay[4], velocity)


# The RK4 loops inline the look-ups in LLVM (``forceinline``: compiled once, then marked alwaysinline)
# instead of with numba's own inliner (``inline="always"``), which rebuilds and copies the callee's numba IR
# at every call site and whose passes grow with the copies: with the look-ups numba-inlined the quarter
# car's loop (nine copies) took 10-11 CPU-seconds to compile and the half car's (seventeen) 27-32, now about
# 1.5 and 2. An LLVM-inlined function keeps its own floating-point flags, so these forms have the loops' FMA
# contraction; the outputs are bit-identical to the numba-inlined forms. ``forceinline`` is inherited by
# what a function compiles inside it when that sets none, so the out-of-line helpers above set it False:
# inherited, the stops were inlined into whichever loop compiled them first, and the half car's loop ran
# 23 % slower for it (docs/performance.md).


def _fma_form(fn, name: str, **calls):
    """The compiled function ``fn`` compiled again, to be inlined by LLVM with FMA contraction, as ``name``
    (which gives it cache files of its own), its calls of the global functions named in ``calls`` going to
    the given compiled functions instead.

    ``fn``: a numba dispatcher; ``name``: the new form's name; ``calls``: global name -> compiled function.
    """
    py = fn.py_func
    form = FunctionType(py.__code__, {**py.__globals__, **calls}, name, py.__defaults__, py.__closure__)
    form.__qualname__ = name
    form.__doc__ = py.__doc__
    return njit(cache=True, forceinline=True, _nrt=False, fastmath={"contract"})(form)


_packed_force_fma = _fma_form(packed_force, "_packed_force_fma")
_leg_forces_fma = _fma_form(leg_forces, "_leg_forces_fma", packed_force=_packed_force_fma)


@njit(cache=True)
def packed_force_array(buf, x):
    """The packed characteristic ``buf`` (offset 0) at every element of ``x``: the compiled twin of ``force``
    for tests and plots.

    ``buf``: a characteristic packed by :func:`pack`; ``x``: deflections [m] or velocities [m/s], 1-D.
    """
    out = np.empty(x.size)
    for i in range(x.size):
        out[i] = packed_force(buf, 0, x[i])
    return out


@njit(cache=True)
def leg_force_pair(leg, travel, velocity):
    """(elastic, damper) force [N] of the packed leg ``leg`` at ``travel`` [m] and travel ``velocity``
    [m/s], out of line: the one compiled copy of the look-ups that :func:`leg_force_array` and the full
    car's step (``fullcar_bullet.kernels.van_step``, four legs) call, so a process compiles it once."""
    return leg_forces(leg, leg_layout(leg), travel, velocity)


@njit(cache=True)
def leg_force_array(leg, travel, velocity):
    """Total leg force [N] (elastic plus damper) of a packed leg at each (travel, velocity) pair; used by
    :func:`leg_max_rates` and the tests.

    ``leg``: a leg packed by :func:`pack_leg`; ``travel``: travels from the design ride height [m] (compression
    positive), 1-D; ``velocity``: travel velocities [m/s], same size.
    """
    out = np.empty(travel.size)
    for i in range(travel.size):
        e, d = leg_force_pair(leg, travel[i], velocity[i])
        out[i] = e + d
    return out


# --------------------------------------------------------------------------------------------------------
# Quarter car (paper eq. 1-4), states relative to static equilibrium.
# qp = [m_s, m_u, k_t, c_t, liftoff, travel0, tyre_deflection0]

@njit(cache=True, inline="always")
def _qc_acc(leg, lay, ims, imu, imi, kt, ct, ft0, liftoff, fs0, travel, w, q, y):
    """Quarter-car forces at suspension travel [m] and travel velocity w = v_u - v_s [m/s], tyre deflection
    q = z_r - z_u from static [m] and its rate y = zd_r - v_u [m/s] (imi = 1/m_s + 1/m_u, ft0 the static
    tyre force [N]).

    Returns (p_s, p_u, p_w, F_d, F_susp, F_tyre): the accelerations of body, wheel and travel without the
    damper force F_d, which enters them as + F_d/m_s, - F_d/m_u and - F_d imi. The loop adds it last, in one
    multiply-add, because it ends the stage's longest dependency chain."""
    e, d = _leg_forces_fma(leg, lay, travel, w)
    # forces relative to static, so a car on a flat road does not move (paper step 1b)
    de = e - fs0
    dft = kt * q + ct * y
    if liftoff and dft < -ft0:  # the tyre has lifted off: no tensile force
        dft = -ft0
    tf = dft * imu
    return de * ims, tf - de * imu, tf - de * imi, d, e + d, dft + ft0


@njit(cache=True, _nrt=False, fastmath={"contract"})
def quarter_car_rk4(leg, qp, dt, zr, zrd, x0, out):
    """Integrate the quarter car. zr, zrd: road height [m] and rate [m/s] on the half-step grid (2n+1).
    out: (8, n+1) array filled with z_s, z_u, v_s, v_u, a_s, a_u, F_susp, F_tyre. Returns the index of
    the first non-finite sample or -1.

    Written for latency, as each stage waits for the damper force of the one before: the travel velocity
    w = v_u - v_s is integrated as a fifth state (w' = a_u - a_s, the same RK4 combination), so each stage's
    damper velocity is one multiply-add after the previous stage's damper force, and the tyre-damping
    rate zd_r - v_u likewise (measured +18 %). w equals v_u - v_s to rounding.

    ``leg``: a leg packed by :func:`pack_leg`; ``qp``: the packed parameters of :attr:`QuarterCarParams.packed`
    (m_s [kg], m_u [kg], k_t [N/m], c_t [N s/m], lift-off flag, static travel [m], static tyre deflection [m]);
    ``dt``: the step [s]; ``x0``: initial (z_s, z_u, v_s, v_u) [m, m, m/s, m/s] from static equilibrium.
    """
    ims, imu, kt, ct = 1.0 / qp[0], 1.0 / qp[1], qp[2], qp[3]  # reciprocal masses: multiplies, not divides
    imi = ims + imu
    liftoff = qp[4] != 0.0
    s0, d0 = qp[5], qp[6]
    ft0 = kt * d0
    lay = leg_layout(leg)
    fs0 = _leg_forces_fma(leg, lay, s0, 0.0)[0]
    n = (zr.size - 1) // 2
    zs, zu, vs, vu = x0[0], x0[1], x0[2], x0[3]
    w = vu - vs  # travel velocity, carried as a state
    y = zrd[0] - vu  # tyre deflection rate at the step's start, carried likewise
    h = 0.5 * dt
    g = dt / 6.0
    for k in range(n + 1):
        j = 2 * k
        tr = s0 + zu - zs
        ps1, pu1, pw1, d1, f1, t1 = _qc_acc(leg, lay, ims, imu, imi, kt, ct, ft0, liftoff, fs0, tr, w, zr[j] - zu, y)
        a1 = ps1 + ims * d1
        b1 = pu1 - imu * d1
        out[0, k] = zs
        out[1, k] = zu
        out[2, k] = vs
        out[3, k] = vu
        out[4, k] = a1
        out[5, k] = b1
        out[6, k] = f1
        out[7, k] = t1
        if not (math.isfinite(zs) and math.isfinite(zu) and math.isfinite(a1) and math.isfinite(b1)):
            return k
        if k == n:
            break
        # stages 2-4: travel, travel velocity and tyre deflection rate each one multiply-add after the
        # previous stage's damper force
        ym = zrd[j + 1] - vu
        w2 = (w + h * pw1) - (h * imi) * d1
        ps2, pu2, pw2, d2, _, _ = _qc_acc(leg, lay, ims, imu, imi, kt, ct, ft0, liftoff, fs0, tr + h * w, w2,
                                          zr[j + 1] - (zu + h * vu), (ym - h * pu1) + (h * imu) * d1)
        a2 = ps2 + ims * d2
        b2 = pu2 - imu * d2
        vu2 = vu + h * b1
        w3 = (w + h * pw2) - (h * imi) * d2
        ps3, pu3, pw3, d3, _, _ = _qc_acc(leg, lay, ims, imu, imi, kt, ct, ft0, liftoff, fs0, tr + h * w2, w3,
                                          zr[j + 1] - (zu + h * vu2), (ym - h * pu2) + (h * imu) * d2)
        a3 = ps3 + ims * d3
        b3 = pu3 - imu * d3
        vu3 = vu + h * b2
        w4 = (w + dt * pw3) - (dt * imi) * d3
        ps4, pu4, pw4, d4, _, _ = _qc_acc(leg, lay, ims, imu, imi, kt, ct, ft0, liftoff, fs0, tr + dt * w3, w4,
                                          zr[j + 2] - (zu + dt * vu3),
                                          ((zrd[j + 2] - vu) - dt * pu3) + (dt * imu) * d3)
        a4 = ps4 + ims * d4
        vs2, vs3, vs4 = vs + h * a1, vs + h * a2, vs + dt * a3
        vu4 = vu + dt * b3
        zs += g * (vs + 2.0 * vs2 + 2.0 * vs3 + vs4)
        zu += g * (vu + 2.0 * vu2 + 2.0 * vu3 + vu4)
        vs += g * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        sb = b1 + 2.0 * b2 + 2.0 * b3 + pu4  # RK4 sum of a_u without the last damper term
        y = ((zrd[j + 2] - vu) - g * sb) + (g * imu) * d4
        vu += g * sb - (g * imu) * d4
        sw = (pw1 - imi * d1) + 2.0 * (pw2 - imi * d2) + 2.0 * (pw3 - imi * d3) + pw4
        w = (w + g * sw) - (g * imi) * d4
    return -1


# --------------------------------------------------------------------------------------------------------
# Half car (paper eq. 5-12): body bounce z_s and roll phi_s, axle bounce z_u and roll phi_u.
# hp = [m_s, I_s, m_u, I_u, k_t, c_t, liftoff, y_spring, y_damper, y_tyre, k_arb, travel0, d0]
# (y_* are half-tracks [m]; phi positive lifts the left side).

@njit(cache=True, forceinline=True, _nrt=False, fastmath={"contract"})
def _hc_acc(leg, lay, c, fs0, zs, ps, zu, pu, vzs, vps, vzu, vpu, zl, zld, zrr, zrrd):
    """Accelerations and forces of the half car; c = (1/m_s, 1/I_s, 1/m_u, 1/I_u, k_t, c_t, liftoff, y_s,
    y_d, y_t, k_arb, travel0, tyre deflection0) (reciprocal inertias: multiplies are cheaper than divides).
    Inlined by LLVM (above), as are the look-ups it calls."""
    ims, iIs, imu, iIu, kt, ct, lift, ys, yd, yt, karb, s0, d0 = c
    # travel at the spring seats and velocity at the damper mounts (eq. 9-10), compression positive
    sL = s0 + (zu + ys * pu) - (zs + ys * ps)
    sR = s0 + (zu - ys * pu) - (zs - ys * ps)
    wL = (vzu + yd * vpu) - (vzs + yd * vps)
    wR = (vzu - yd * vpu) - (vzs - yd * vps)
    farb = karb * (sL - sR)
    eL, dL = _leg_forces_fma(leg, lay, sL, wL)
    eR, dR = _leg_forces_fma(leg, lay, sR, wR)
    eL += farb
    eR -= farb
    # tyres (eq. 11-12) at the wheel track
    tL = kt * (d0 + zl - (zu + yt * pu)) + ct * (zld - (vzu + yt * vpu))
    tR = kt * (d0 + zrr - (zu - yt * pu)) + ct * (zrrd - (vzu - yt * vpu))
    if lift:
        if tL < 0.0:
            tL = 0.0
        if tR < 0.0:
            tR = 0.0
    fz = eL + eR + dL + dR - 2.0 * fs0  # net suspension force on the body above static
    mz = ys * (eL - eR) + yd * (dL - dR)  # roll moment on the body (ARB included in e*)
    tz = tL + tR - 2.0 * kt * d0
    tm = yt * (tL - tR)
    return (fz * ims, mz * iIs, (tz - fz) * imu, (tm - mz) * iIu,
            eL + dL, eR + dR, tL, tR)


@njit(cache=True, _nrt=False, fastmath={"contract"})
def half_car_rk4(leg, hp, dt, zl, zld, zrr, zrrd, x0, out):
    """Integrate the half car; both sides use the one packed leg (the model is symmetric). out: (16, n+1):
    z_s, phi_s, z_u, phi_u, their rates, their accelerations, F_susp_L, F_susp_R, F_tyre_L, F_tyre_R.
    Returns the index of the first non-finite sample or -1.

    Unlike the quarter car, the half car is throughput-bound (its two legs overlap): forming the stage
    velocities from their own rates, as the quarter car does, costs more instructions than the latency it
    saves (measured: about 10 % fewer runs per second), so the stages here go through the accelerations.

    ``hp``: the packed parameters of :attr:`HalfCarParams.packed` (masses [kg], roll inertias [kg m^2], tyre
    rate [N/m] and damping [N s/m], lift-off flag, half tracks [m], anti-roll-bar rate [N m/rad], static travel
    and tyre deflection [m]); ``dt``: the step [s]; ``zl``, ``zld``: left road height [m] and rate [m/s] on the
    half-step grid (2n+1); ``zrr``, ``zrrd``: the same for the right track; ``x0``: initial state in the order
    of ``STATE`` from static equilibrium.
    """
    lay = leg_layout(leg)
    c = (1.0 / hp[0], 1.0 / hp[1], 1.0 / hp[2], 1.0 / hp[3], hp[4], hp[5], hp[6] != 0.0, hp[7], hp[8], hp[9], hp[10],
         hp[11], hp[12])
    fs0 = _leg_forces_fma(leg, lay, hp[11], 0.0)[0]
    n = (zl.size - 1) // 2
    z0, z1, z2, z3, v0, v1, v2, v3 = x0[0], x0[1], x0[2], x0[3], x0[4], x0[5], x0[6], x0[7]
    h = 0.5 * dt
    for k in range(n + 1):
        j = 2 * k
        a0, a1, a2, a3, fl, fr, tl, tr = _hc_acc(leg, lay, c, fs0, z0, z1, z2, z3, v0, v1, v2, v3,
                                                 zl[j], zld[j], zrr[j], zrrd[j])
        out[0, k] = z0
        out[1, k] = z1
        out[2, k] = z2
        out[3, k] = z3
        out[4, k] = v0
        out[5, k] = v1
        out[6, k] = v2
        out[7, k] = v3
        out[8, k] = a0
        out[9, k] = a1
        out[10, k] = a2
        out[11, k] = a3
        out[12, k] = fl
        out[13, k] = fr
        out[14, k] = tl
        out[15, k] = tr
        if not (math.isfinite(z0) and math.isfinite(z1) and math.isfinite(z2) and math.isfinite(z3)
                and math.isfinite(a0) and math.isfinite(a1)):
            return k
        if k == n:
            break
        # stage 2
        w0, w1, w2, w3 = v0 + h * a0, v1 + h * a1, v2 + h * a2, v3 + h * a3
        b0, b1, b2, b3, _, _, _, _ = _hc_acc(leg, lay, c, fs0, z0 + h * v0, z1 + h * v1,
                                             z2 + h * v2, z3 + h * v3, w0, w1, w2, w3,
                                             zl[j + 1], zld[j + 1], zrr[j + 1], zrrd[j + 1])
        # stage 3
        u0, u1, u2, u3 = v0 + h * b0, v1 + h * b1, v2 + h * b2, v3 + h * b3
        c0, c1, c2, c3, _, _, _, _ = _hc_acc(leg, lay, c, fs0, z0 + h * w0, z1 + h * w1,
                                             z2 + h * w2, z3 + h * w3, u0, u1, u2, u3,
                                             zl[j + 1], zld[j + 1], zrr[j + 1], zrrd[j + 1])
        # stage 4
        q0, q1, q2, q3 = v0 + dt * c0, v1 + dt * c1, v2 + dt * c2, v3 + dt * c3
        d0, d1, d2, d3, _, _, _, _ = _hc_acc(leg, lay, c, fs0, z0 + dt * u0, z1 + dt * u1,
                                             z2 + dt * u2, z3 + dt * u3, q0, q1, q2, q3,
                                             zl[j + 2], zld[j + 2], zrr[j + 2], zrrd[j + 2])
        g = dt / 6.0
        z0 += g * (v0 + 2.0 * w0 + 2.0 * u0 + q0)
        z1 += g * (v1 + 2.0 * w1 + 2.0 * u1 + q1)
        z2 += g * (v2 + 2.0 * w2 + 2.0 * u2 + q2)
        z3 += g * (v3 + 2.0 * w3 + 2.0 * u3 + q3)
        v0 += g * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
        v1 += g * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        v2 += g * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        v3 += g * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
    return -1


@njit(cache=True, parallel=True)
def quarter_car_batch(legs, qps, dt, zr, zrd, x0, outs, status):
    """Run many quarter cars (one row of ``legs``/``qps`` each) on the same road, in parallel.

    ``legs``: packed legs, one row per car; ``qps``: packed parameters, one row per car; ``dt``: the step [s];
    ``zr``, ``zrd``: road height [m] and rate [m/s] on the half-step grid; ``x0``: the common initial state;
    ``outs``: (cars, 8, n+1) output array, filled; ``status``: per car, the first non-finite sample or -1,
    filled.
    """
    for i in prange(legs.shape[0]):
        status[i] = quarter_car_rk4(legs[i], qps[i], dt, zr, zrd, x0, outs[i])


@njit(cache=True, parallel=True)
def half_car_batch(legs, hps, dt, zl, zld, zrr, zrrd, x0, outs, status):
    """Run many half cars on the same road pair, in parallel.

    ``legs``: packed legs, one row per car; ``hps``: packed parameters, one row per car; ``dt``: the step [s];
    ``zl``, ``zld``, ``zrr``, ``zrrd``: left and right road height [m] and rate [m/s] on the half-step grid;
    ``x0``: the common initial state; ``outs``: (cars, 16, n+1) output array, filled; ``status``: per car, the
    first non-finite sample or -1, filled.
    """
    for i in prange(legs.shape[0]):
        status[i] = half_car_rk4(legs[i], hps[i], dt, zl, zld, zrr, zrrd, x0, outs[i])


# --------------------------------------------------------------------------------------------------------
# The plausibility guards' extremes (lumped.models.guards), in one pass over a run's states instead of the
# travel arrays the guards would otherwise build (two temporaries of the run's length per side, for every
# design of a landscape). No FMA contraction: each travel sample is the value of the models' ``_travel``,
# operation for operation, so the extremes are those of the arrays.

@njit(cache=True)
def quarter_car_extremes(s0, zu, zs):  # pragma: no cover - compiled
    """(min, max) of the quarter car's travel (zu + s0) - zs [m], as ``quarter_car._travel`` computes it
    sample by sample; NaN samples are skipped (the guards' numpy form lets them pass too).

    ``s0``: static travel [m]; ``zu``, ``zs``: wheel and body displacement from static equilibrium [m].
    """
    lo = np.inf
    hi = -np.inf
    for k in range(zu.shape[0]):
        v = (zu[k] + s0) - zs[k]
        lo = v if v < lo else lo
        hi = v if v > hi else hi
    return lo, hi


@njit(cache=True)
def half_car_extremes(s0, ys, zs, ps, zu, pu):  # pragma: no cover - compiled
    """(min left, max left, min right, max right, max |roll|) of the half car's travels
    ((zu +- ys pu) + s0) - (zs +- ys ps) [m] as ``half_car._travel`` computes them, and of the body roll
    |ps| [rad]; NaN samples are skipped (the guards' numpy form lets them pass too).

    ``s0``: static travel [m]; ``ys``: spring half-track [m]; ``zs``, ``ps``: body bounce [m] and roll [rad];
    ``zu``, ``pu``: axle bounce [m] and roll [rad].
    """
    lo_l = lo_r = np.inf
    hi_l = hi_r = roll = -np.inf
    for k in range(zu.shape[0]):
        a = ys * pu[k]
        b = ys * ps[k]
        vl = ((zu[k] + a) + s0) - (zs[k] + b)
        vr = ((zu[k] - a) + s0) - (zs[k] - b)
        lo_l = vl if vl < lo_l else lo_l
        hi_l = vl if vl > hi_l else hi_l
        lo_r = vr if vr < lo_r else lo_r
        hi_r = vr if vr > hi_r else hi_r
        r = abs(ps[k])
        roll = r if r > roll else roll
    return lo_l, hi_l, lo_r, hi_r, roll


# --------------------------------------------------------------------------------------------------------
# Linear fast path: RK4 applied to x' = A x + B u is a fixed linear recurrence
#     x[k+1] = P x[k] + Q0 u[k] + Qh u[k+1/2] + Q1 u[k+1],
# so a linear design is integrated with matrix-vector products only, giving the same numbers as the RK4
# loop above (to rounding). ``rk4_matrices`` builds P, Q0, Qh, Q1 from (A, B); tests check the two paths.

def rk4_matrices(A: np.ndarray, B: np.ndarray, dt: float):
    """(P, Q0, Qh, Q1) of one RK4 step of x' = A x + B u with inputs at t, t + dt/2, t + dt.

    ``A``: the state matrix (nx, nx) [1/s and the ratios of the state units]; ``B``: the input matrix (nx, m)
    [state rate per input unit]; ``dt``: the step [s].
    """
    n = A.shape[0]
    h = dt
    A2 = A @ A
    A3 = A2 @ A
    A4 = A3 @ A
    P = np.eye(n) + h * A + h ** 2 / 2 * A2 + h ** 3 / 6 * A3 + h ** 4 / 24 * A4
    # k1 = A x + B u0; k2 = A x + h/2 A k1 + B uh; k3 = A x + h/2 A k2 + B uh; k4 = A x + h A k3 + B u1
    # x+ = x + h/6 (k1 + 2 k2 + 2 k3 + k4); collect the coefficients of u0, uh, u1:
    Q0 = h / 6 * (np.eye(n) + h * A + h ** 2 / 2 * A2 + h ** 3 / 4 * A3) @ B
    Qh = h / 6 * (4 * np.eye(n) + 2 * h * A + h ** 2 / 2 * A2) @ B
    Q1 = h / 6 * B
    return P, Q0, Qh, Q1


_LINEAR_KERNELS: dict = {}


def linear_states_kernel(nx: int, m: int, ny: int):
    """Compiled RK4-equivalent recurrence for nx states, m inputs and ny extra outputs:
    X[:, k+1] = P X[:, k] + Q [u(k); u(k+1/2); u(k+1)], with Q = [Q0 | Qh | Q1] (nx, 3m), U (m, 2n+1) on
    the half-step grid, X (nx, n+1); and Y[:, k] = Cy X[:, k] + Dy u(k) + y0 (ny rows). It takes the
    transposed matrices PT = P^T (nx, nx), QT = Q^T (3m, nx), CyT = Cy^T (nx, ny), DyT = Dy^T (m, ny)
    (:func:`integrate_linear` passes them). The sizes are compile-time constants of the returned function,
    so the small loops unroll: measured 0.75 ms instead of 2.0 ms for the half car's 20 s run, and the
    outputs cost less here than as a numpy product after.

    Each element is summed in the order of the plain form (a dot product over the columns, the inputs
    after the states), so the numbers are the same bit for bit; only the loops are turned round, every
    row's partial sum advanced by one column at a time. With the half car's 8 states that ran in 0.68-0.81
    of the row-by-row form's time (the quarter car's 4 states: 0.91-0.96), 2026-12-18."""
    key = (nx, m, ny)
    if key not in _LINEAR_KERNELS:

        @njit(cache=True)
        def recurrence(PT, QT, CyT, DyT, y0, U, X, Y):
            n = (U.shape[1] - 1) // 2
            x = np.zeros(nx)
            xn = np.empty(nx)
            yr = np.empty(ny)
            for k in range(n + 1):
                j = 2 * k
                for i in range(nx):
                    X[i, k] = x[i]
                for r in range(ny):
                    yr[r] = y0[r]
                for c in range(nx):
                    xc = x[c]
                    for r in range(ny):
                        yr[r] += CyT[c, r] * xc
                for c in range(m):
                    uc = U[c, j]
                    for r in range(ny):
                        yr[r] += DyT[c, r] * uc
                for r in range(ny):
                    Y[r, k] = yr[r]
                if k == n:
                    break
                for i in range(nx):
                    xn[i] = 0.0
                for c in range(nx):
                    xc = x[c]
                    for i in range(nx):
                        xn[i] += PT[c, i] * xc
                for c in range(m):  # each input's three samples grouped as in Q [u(k); u(k+1/2); u(k+1)]
                    a, b, d = U[c, j], U[c, j + 1], U[c, j + 2]
                    for i in range(nx):
                        xn[i] += QT[c, i] * a + QT[m + c, i] * b + QT[2 * m + c, i] * d
                if not math.isfinite(xn[0]):
                    return k + 1
                for i in range(nx):
                    x[i] = xn[i]
            return -1

        _LINEAR_KERNELS[key] = recurrence
    return _LINEAR_KERNELS[key]


@njit(cache=True)
def quarter_car_linear(PT, QT, CyT, DyT, y0, U, X, Y):  # pragma: no cover - compiled
    """:func:`linear_states_kernel` of the quarter car (4 states, 2 inputs, 2 output rows), the same arguments
    and the same numbers bit for bit (every element summed in the same order), with the matrices' entries and
    the states in scalars: the general form keeps its states in arrays, which the loop stores to and loads
    back at every step, and the quarter car's short recurrence is bound by that chain (measured 0.63-0.65 of its
    time for a 40 s run). The half car's recurrence, bound by its arithmetic, gained nothing in this form.
    ``tests/test_fast_paths.py`` compares the two.

    ``PT``: P^T (4, 4); ``QT``: [Q0 | Qh | Q1]^T (6, 4); ``CyT``, ``DyT``: the output rows' matrices transposed
    (4, 2) and (2, 2) [output unit per state or input unit]; ``y0``: their offsets (2,) [output unit]; ``U``:
    inputs (z_r [m], zd_r [m/s]) on the half-step grid (2, 2n+1); ``X``: receives the states (4, n+1); ``Y``:
    receives the output rows (2, n+1). Returns the first non-finite step or -1.
    """
    n = (U.shape[1] - 1) // 2
    p00, p01, p02, p03 = PT[0, 0], PT[0, 1], PT[0, 2], PT[0, 3]
    p10, p11, p12, p13 = PT[1, 0], PT[1, 1], PT[1, 2], PT[1, 3]
    p20, p21, p22, p23 = PT[2, 0], PT[2, 1], PT[2, 2], PT[2, 3]
    p30, p31, p32, p33 = PT[3, 0], PT[3, 1], PT[3, 2], PT[3, 3]
    q00, q01, q02, q03 = QT[0, 0], QT[0, 1], QT[0, 2], QT[0, 3]  # Q0, input 0
    q10, q11, q12, q13 = QT[1, 0], QT[1, 1], QT[1, 2], QT[1, 3]  # Q0, input 1
    q20, q21, q22, q23 = QT[2, 0], QT[2, 1], QT[2, 2], QT[2, 3]  # Qh, input 0
    q30, q31, q32, q33 = QT[3, 0], QT[3, 1], QT[3, 2], QT[3, 3]  # Qh, input 1
    q40, q41, q42, q43 = QT[4, 0], QT[4, 1], QT[4, 2], QT[4, 3]  # Q1, input 0
    q50, q51, q52, q53 = QT[5, 0], QT[5, 1], QT[5, 2], QT[5, 3]  # Q1, input 1
    c00, c01, c10, c11 = CyT[0, 0], CyT[0, 1], CyT[1, 0], CyT[1, 1]
    c20, c21, c30, c31 = CyT[2, 0], CyT[2, 1], CyT[3, 0], CyT[3, 1]
    d00, d01, d10, d11 = DyT[0, 0], DyT[0, 1], DyT[1, 0], DyT[1, 1]
    o0, o1 = y0[0], y0[1]
    x0 = x1 = x2 = x3 = 0.0
    for k in range(n + 1):
        j = 2 * k
        X[0, k] = x0
        X[1, k] = x1
        X[2, k] = x2
        X[3, k] = x3
        u0, u1 = U[0, j], U[1, j]
        # left to right, as the general form sums: the states' columns, then the inputs'
        Y[0, k] = o0 + c00 * x0 + c10 * x1 + c20 * x2 + c30 * x3 + d00 * u0 + d10 * u1
        Y[1, k] = o1 + c01 * x0 + c11 * x1 + c21 * x2 + c31 * x3 + d01 * u0 + d11 * u1
        if k == n:
            break
        b0, b1 = U[0, j + 1], U[1, j + 1]
        e0, e1 = U[0, j + 2], U[1, j + 2]
        n0 = (0.0 + p00 * x0 + p10 * x1 + p20 * x2 + p30 * x3 + ((q00 * u0 + q20 * b0) + q40 * e0)
              + ((q10 * u1 + q30 * b1) + q50 * e1))
        n1 = (0.0 + p01 * x0 + p11 * x1 + p21 * x2 + p31 * x3 + ((q01 * u0 + q21 * b0) + q41 * e0)
              + ((q11 * u1 + q31 * b1) + q51 * e1))
        n2 = (0.0 + p02 * x0 + p12 * x1 + p22 * x2 + p32 * x3 + ((q02 * u0 + q22 * b0) + q42 * e0)
              + ((q12 * u1 + q32 * b1) + q52 * e1))
        n3 = (0.0 + p03 * x0 + p13 * x1 + p23 * x2 + p33 * x3 + ((q03 * u0 + q23 * b0) + q43 * e0)
              + ((q13 * u1 + q33 * b1) + q53 * e1))
        if not math.isfinite(n0):
            return k + 1
        x0, x1, x2, x3 = n0, n1, n2, n3
    return -1
