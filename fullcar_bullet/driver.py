"""Reference paths, the closed-loop path-following driver and the speed controller.

Driver choice: a single-point **preview (look-ahead) driver with curvature feed-forward**. At every control
update it finds the path point nearest to the CG, takes the lateral offset e (left positive) and heading
error dpsi there, predicts the offset at the preview distance x_p = max(x_min, T_p v) along the current
heading, e_p = e + x_p sin(dpsi), and steers

    delta = (l + K v^2) kappa(s + v T_ff) - 2 l e_p / x_p^2        (bicycle road-wheel angle, rad)

The second term is the pure-pursuit law (Coulter 1992, standards.md G.2): the arc through a point at lateral
offset -e_p and distance x_p has curvature -2 e_p / x_p^2, and l times a curvature is the kinematic steer
angle; the gain therefore follows from the geometry and the preview time alone, no tuning per vehicle.
The feed-forward term steers the path's own curvature a little ahead (T_ff covers the steering and tyre
lags) with the steady-state steering of the linear bicycle model, whose understeer gradient K [rad/(m/s^2)]
the driver knows (K v^2 kappa is the extra angle at lateral acceleration v^2 kappa), so the feedback only
corrects errors. Why not the others: plain pure pursuit cuts the corners of a
lane change by an amount that grows with the look-ahead it needs at 80 km/h; Stanley (cross-track error at
the front axle) is a low-speed law that needs extra yaw damping at motorway speeds. A preview driver is
what the ISO 3888 simulations of Chrono use (ChPathSteeringController, standards.md G.2).

The speed controller is a PI controller on speed acting on the longitudinal force, with acceleration
feed-forward, limited by the driveline (tractive force, wheel power) and the brake system.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class Path:
    """A planar reference path: points (x, y) [m] about ``spacing`` apart, with arc length s [m], heading
    [rad] and curvature [1/m] at each point. ``closed`` paths (circles) wrap around."""

    x: np.ndarray
    y: np.ndarray
    s: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    closed: bool = False

    @classmethod
    def from_function(cls, y_of_x, x0: float, x1: float, spacing: float = 0.25) -> Path:
        """A path y = f(x) [m] for x in [x0, x1] [m]; ``y_of_x`` returns (y, dy/dx, d2y/dx2) for an array.

        ``y_of_x``: the function of x [m] giving (y [m], dy/dx [-], d2y/dx2 [1/m]); ``x0``, ``x1``: the path's
        ends [m]; ``spacing``: distance between the sampled points along x [m].
        """
        n = int(math.ceil((x1 - x0) / spacing)) + 1
        x = np.linspace(x0, x1, n)
        y, d1, d2 = y_of_x(x)
        ds = np.sqrt(1.0 + d1 * d1)
        s = np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * np.diff(x))])
        return cls(x, np.asarray(y, float), s, np.arctan(d1), d2 / ds ** 3)

    @classmethod
    def circle(cls, radius: float, centre=(0.0, 0.0), start_angle: float = -math.pi / 2, direction: int = 1,
               spacing: float = 0.25) -> Path:
        """A closed circle of ``radius`` [m]; direction +1 is counter-clockwise (a left turn).

        ``radius``: the circle's radius [m]; ``centre``: its centre (x, y) [m]; ``start_angle``: polar angle of
        the first point about the centre [rad] (default -pi/2: the point below the centre, heading along +x for
        a left turn); ``direction``: +1 counter-clockwise, -1 clockwise; ``spacing``: distance between points
        along the circle [m].
        """
        n = int(math.ceil(2 * math.pi * radius / spacing))
        th = start_angle + direction * np.arange(n) * (2 * math.pi / n)
        x = centre[0] + radius * np.cos(th)
        y = centre[1] + radius * np.sin(th)
        s = np.arange(n) * (2 * math.pi * radius / n)
        heading = th + direction * math.pi / 2
        return cls(x, y, s, heading, np.full(n, direction / radius), closed=True)

    @property
    def length(self) -> float:
        if self.closed:
            return float(self.s[-1] + math.hypot(self.x[0] - self.x[-1], self.y[0] - self.y[-1]))
        return float(self.s[-1])

    def as_array(self) -> np.ndarray:
        return np.column_stack([self.x, self.y])


@dataclass
class PathTracker:
    """Finds the path point nearest to a moving vehicle, walking from the previous one (the vehicle moves
    a few points per control update), and interpolates the path quantities there."""

    path: Path
    index: int = 0

    def __post_init__(self):
        # the path as Python floats: the walk reads a few points per update, and numpy's scalar indexing
        # and arithmetic cost several times as much
        self._x, self._y, self._s = self.path.x.tolist(), self.path.y.tolist(), self.path.s.tolist()
        self._curvature = self.path.curvature.tolist()

    def locate(self, px: float, py: float):
        """(s [m], lateral offset of (px, py) from the path [m, left of the path positive], path heading
        [rad], index) at the projection of the point onto the path."""
        p = self.path
        x, y, n = self._x, self._y, len(self._x)
        i = self.index

        def d2(j):
            j %= n
            return (x[j] - px) ** 2 + (y[j] - py) ** 2

        step = 1
        while (p.closed or i + 1 < n) and d2(i + step) < d2(i):
            i += step
        while (p.closed or i > 0) and d2(i - 1) < d2(i):
            i -= 1
        if p.closed:
            i %= n
        self.index = i
        # project onto the segment ahead (or behind at the end)
        j = (i + 1) % n if (p.closed or i + 1 < n) else i - 1
        a, b = (i, j) if (p.closed or i + 1 < n) else (j, i)
        ex, ey = x[b] - x[a], y[b] - y[a]
        seg = math.hypot(ex, ey)
        tx, ty = ex / seg, ey / seg
        u = (px - x[a]) * tx + (py - y[a]) * ty
        lateral = -(px - x[a]) * ty + (py - y[a]) * tx
        s = self._s[a] + u
        return s, lateral, math.atan2(ty, tx), i

    def curvature_at(self, s: float) -> float:
        """Path curvature [1/m] at arc length s [m] (nearest point)."""
        p = self.path
        if p.closed:
            s %= p.length
        j = bisect.bisect_left(self._s, s)  # numpy's searchsorted (side "left") on the list
        j = min(max(j, 0), len(self._s) - 1)
        return self._curvature[j]


def wrap_angle(a: float) -> float:
    """Angle wrapped to (-pi, pi].

    ``a``: the angle [rad].
    """
    return math.atan2(math.sin(a), math.cos(a))


@dataclass
class PreviewDriver:
    """The preview path-following driver of the module docstring.

    ``wheelbase`` [m], ``preview_time`` T_p [s], ``min_preview`` x_min [m], ``feedforward_time`` T_ff [s],
    ``max_angle`` [rad] road-wheel limit, ``understeer_gradient`` K [rad/(m/s^2)].
    """

    path: Path
    wheelbase: float
    preview_time: float
    min_preview: float
    feedforward_time: float
    max_angle: float
    understeer_gradient: float = 0.0
    tracker: PathTracker = field(init=False)

    def __post_init__(self):
        self.tracker = PathTracker(self.path)
        self.lateral_error = 0.0

    def steer(self, x: float, y: float, course: float, speed: float) -> float:
        """Road-wheel angle [rad] for a CG at (x, y) [m] moving in direction ``course`` [rad] at ``speed`` [m/s]."""
        s, e, heading, _ = self.tracker.locate(x, y)
        self.lateral_error = e
        dpsi = wrap_angle(course - heading)
        xp = max(self.min_preview, self.preview_time * speed)
        ep = e + xp * math.sin(dpsi)
        kappa = self.tracker.curvature_at(s + speed * self.feedforward_time)
        l = self.wheelbase
        delta = (l + self.understeer_gradient * speed * speed) * kappa - 2.0 * l * ep / (xp * xp)
        return max(-self.max_angle, min(self.max_angle, delta))


@dataclass
class SpeedController:
    """PI speed controller with acceleration feed-forward.

    Returns (drive force, brake force) [N], both >= 0. ``mass`` [kg]; ``kp`` [1/s] and ``ki`` [1/s^2] act on
    the speed error [m/s] as an acceleration demand; the drive is limited to ``max_tractive_force`` [N] and
    ``max_power`` / v [W / (m/s)], the brake to ``max_brake_force`` [N].
    """

    mass: float
    max_tractive_force: float
    max_power: float
    max_brake_force: float
    kp: float = 1.0
    ki: float = 0.3
    integral_limit: float = 2.0  # m/s^2
    integral: float = 0.0

    def __call__(self, target_speed: float, speed: float, dt: float, target_acceleration: float = 0.0):
        err = target_speed - speed
        self.integral = max(-self.integral_limit, min(self.integral_limit, self.integral + self.ki * err * dt))
        demand = self.mass * (target_acceleration + self.kp * err + self.integral)
        if demand >= 0.0:
            limit = min(self.max_tractive_force, self.max_power / max(speed, 1.0))
            return min(demand, limit), 0.0
        return 0.0, min(-demand, self.max_brake_force)


def ackermann_angles(delta: float, wheelbase: float, track: float, fraction: float) -> tuple[float, float]:
    """Left and right road-wheel angles [rad] for a bicycle-equivalent angle ``delta`` [rad].

    Ideal Ackermann steers both front wheels about the rear-axle centre of the turn of radius
    R = l / tan(delta): tan(delta_in/out) = l / (R -/+ t/2). ``fraction`` [-] 0 gives parallel steer, 1 the
    ideal angles, in between a linear blend of the two.

    ``wheelbase``: wheelbase l [m]; ``track``: front track t [m].
    """
    if delta == 0.0 or fraction == 0.0:
        return delta, delta
    radius = wheelbase / math.tan(delta)
    left = math.atan(wheelbase / (radius - 0.5 * track))
    right = math.atan(wheelbase / (radius + 0.5 * track))
    return delta + fraction * (left - delta), delta + fraction * (right - delta)
