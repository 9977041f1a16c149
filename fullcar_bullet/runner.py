"""Running a manoeuvre on the full car: :func:`run_manoeuvre` and one runner per manoeuvre type.

Every run samples the van every ``sample_dt`` (100 Hz by default, a multiple of the physics step) and
updates the driver, the speed controller and the steering targets at the same instants; between them the
physics runs at ``dt`` (1 kHz by default) with the steering targets interpolated linearly (one control
period of actuator delay). The ride samples at 500 Hz and updates at 100 Hz (``CONTROL_DT``): its samples
are taken inside each 10 ms block's step loop (:meth:`fullcar_bullet.sim.VanSim.record_samples`). Runs are
deterministic: no wall clock, no unseeded random numbers, a fresh pybullet world per simulation segment.

``shorten`` (0 < shorten <= 1, None = the full manoeuvre) shortens what does not change the nature of a
manoeuvre -- run-in and run-out distances, holding times, the number of speed steps -- never the course,
the steering inputs or the speeds themselves; each runner says what it scales.
"""

from __future__ import annotations

import math

import numpy as np

from fullcar_bullet.analysis import axle_utilisation, bicycle_understeer_gradient
from fullcar_bullet.driver import Path as RefPath
from fullcar_bullet.driver import PreviewDriver, SpeedController, ackermann_angles
from fullcar_bullet.manoeuvres import (
    KMH,
    MPH,
    Manoeuvre,
    body_outline,
    iso3888_course,
    load_manoeuvre,
    outline_corners,
    with_entry_speed,
)
from fullcar_bullet.model import VanGeometry, check_dt
from fullcar_bullet.run_record import RunHeader, RunRecord
from fullcar_bullet.sampling import UNITS, Session, basic_metrics
from fullcar_bullet.sim import ROW_POS, ROW_T, Ground, VanSim, euler_from_quaternion, van_urdf_text
from fullcar_bullet.tyre import MagicFormulaTyre
from fullcar_bullet.world import road_heightfield
from lumped.errors import SimulationError, SuspoptError
from lumped.evaluation.handling import (
    DISPLACEMENT_MIN_SCALAR,
    SIDESLIP_MIN_SPEED,
    YAW_RATIO_TIMES,
    completion_of_steer,
    lateral_displacement,
    sine_with_dwell_criteria,
    sine_with_dwell_scalars,
    sine_with_dwell_steer,
    two_wheel_lift,
)
from lumped.provenance import git_state, software_version
from lumped.signals import lstsq_exact
from lumped.vehicle.description import GRAVITY, Vehicle, load_vehicle
from lumped.vehicle.suspension_set import SuspensionSet

ROLLOVER_ANGLE = math.radians(50.0)  # a run ends here: the body would be about to touch the ground
SPEED_RAMP = 1.0  # m/s^2: steady-state circle speed steps are ramped at this rate


class UnattainableSpeedError(SuspoptError, ValueError):
    """A requested speed needs more grip than the tyres have (e.g. a circle the van cannot hold)."""


def _check_shorten(shorten) -> float:
    if shorten is None:
        return 1.0
    if isinstance(shorten, bool) or not isinstance(shorten, (int, float)) or not (0.0 < shorten <= 1.0):
        raise ValueError(f"shorten must be a number in (0, 1] or None, got {shorten!r}")
    return float(shorten)


def _steps_per_sample(sample_dt: float, dt: float) -> int:
    n = int(round(sample_dt / dt))
    if n < 1 or abs(n * dt - sample_dt) > 1e-9 * sample_dt:
        raise ValueError(f"the sample interval {sample_dt} s must be a multiple of the step dt = {dt} s")
    return n


class _Context:
    """What every runner needs: vehicle, suspension, step, controller factories, and (after
    :meth:`start`) the recording session."""

    def __init__(self, m: Manoeuvre, suspension: SuspensionSet, vehicle: Vehicle, dt: float, recorder,
                 shorten: float, seed, friction: float | None = None):
        self.m, self.suspension, self.vehicle, self.dt = m, suspension, vehicle, dt
        self.friction = friction  # road friction scale lambda_mu [-]; None: the manoeuvre's own (1 on flat ground)
        self.recorder = recorder
        self.shorten = shorten
        self.seed = seed
        self.n = _steps_per_sample(m["simulation"]["sample_dt_s"], dt)
        self.sample_dt = self.n * dt
        self.session: Session | None = None
        self._understeer: float | None = None  # the driver's understeer gradient K [rad/(m/s^2)]
        g = vehicle.geometry
        self.track = 0.5 * (g.track_front + g.track_rear)
        # the body's plan-view rectangle about the sprung CG (the point the pose is given for): cone hits
        self.outline = body_outline(VanGeometry.from_vehicle(vehicle).front.x, g.wheelbase, g.overall_length,
                                    g.overall_width)

    def start(self, path=None, cones=None) -> Session:
        """Open the recording with the run's reference path (M, 2) and cones (K, 2) [m]."""
        m, v, g = self.m, self.vehicle, self.vehicle.geometry
        header = RunHeader(
            manoeuvre=m.name, suspension=self.suspension.name, dt=self.dt, sample_dt=self.sample_dt,
            units=dict(UNITS),
            path=np.zeros((0, 2)) if path is None else np.asarray(path, float).reshape(-1, 2),
            cones=np.zeros((0, 2)) if cones is None else np.asarray(cones, float).reshape(-1, 2),
            vehicle_box=(g.overall_length, g.overall_width, g.body_height),
            wheel_radius=v.tyre.unloaded_radius, wheel_width=v.tyre.width,
            metadata={"manoeuvre": m.to_dict(), "manoeuvre_source": m.source,
                      "suspension": self.suspension.to_dict(), "vehicle_name": v.name,
                      "vehicle_file": v.source_file, "load_state": v.load_state, "vehicle_data": v.raw, "dt": self.dt,
                      "shorten": self.shorten, "seed": self.seed, "friction": self.friction, "software": _software(),
                      "git_commit": git_state()[0],
                      "model": "fullcar_bullet: pybullet multibody, ray-cast MF 5.2 tyres with aligning torque"},
            urdf=van_urdf_text(v))
        self.session = Session(header, self.recorder)
        return self.session

    def speed_controller(self) -> SpeedController:
        d = self.vehicle.driveline
        return SpeedController(mass=self.vehicle.mass.total, max_tractive_force=d.max_tractive_force,
                               max_power=d.max_wheel_power, max_brake_force=d.max_brake_force)

    def ground(self, heightfield=None, friction: float = 1.0) -> Ground:
        """The ground of a run: ``heightfield`` (None: flat) with the run's friction override, else
        ``friction`` [-]."""
        return Ground(heightfield, self.friction if self.friction is not None else friction)

    def sim(self, **kw) -> VanSim:
        kw.setdefault("ground", self.ground())
        return VanSim(self.vehicle, self.suspension, self.dt,
                      rays_per_wheel=self.m["simulation"]["rays_per_wheel"], **kw)

    def advance(self, sim: VanSim, delta: float, drive: float, brake: float, steps: int | None = None) -> None:
        """Set the road-wheel angles for the bicycle angle ``delta`` [rad] (Ackermann), the drive and brake
        commands [N at the wheels], and run the physics for ``steps`` steps (None: to the next sample)."""
        left, right = self.steer(delta)
        sim.set_controls(left, right, drive, brake)
        sim.advance(self.n if steps is None else steps)

    def steer(self, delta: float) -> tuple[float, float]:
        v = self.vehicle
        return ackermann_angles(delta, v.geometry.wheelbase, v.geometry.track_front, v.steering.ackermann_fraction)

    def course_path(self, course, x0: float, x1: float) -> RefPath:
        """The reference path through an ISO 3888 course (racing line or lane centres, see manoeuvres)."""
        c = self.m["course"]
        if c["path"] == "lane_centres":
            return course.path(x0, x1)
        v = self.vehicle
        g = v.geometry
        half_width = 0.5 * g.overall_width  # the body outline is what must stay inside the lanes
        a = v.cg_to_front_axle
        # the line depends on the gates and the van's dimensions alone: every set's run of a manoeuvre (in one
        # worker) drives the same one, and its QP costs a tenth of a lane change's CPU time
        key = (course.gates, x0, x1, half_width, c["path_margin_m"], a, g.wheelbase - a)
        line = _RACING_LINES.get(key)
        if line is None:
            line = course.racing_line(x0, x1, half_width, c["path_margin_m"], ahead=a, behind=g.wheelbase - a)
            if len(_RACING_LINES) >= 16:
                _RACING_LINES.clear()
            _RACING_LINES[key] = line
        return line

    def driver(self, path: RefPath) -> PreviewDriver:
        d = self.m["driver"]
        v = self.vehicle
        if self._understeer is None:  # once per run (a fishhook has twelve drivers)
            self._understeer = bicycle_understeer_gradient(v)
        return PreviewDriver(path, v.geometry.wheelbase, d["preview_time_s"], d["min_preview_m"],
                             d["feedforward_time_s"], v.steering.max_road_wheel_angle,
                             understeer_gradient=self._understeer)

    def collected(self, *names: str) -> tuple[np.ndarray, dict]:
        """Time [s] and the named signals of everything recorded so far."""
        s = self.session
        s.flush()
        t = np.concatenate([b.t for b in s.blocks])
        return t, {k: np.concatenate([b.signals[k] for b in s.blocks]) for k in names}


_RACING_LINES: dict[tuple, RefPath] = {}  # the racing lines computed in this process (_Context.course_path)


def _software() -> dict:
    from fullcar_bullet._bullet import pb

    return {"suspopt": software_version(), "pybullet_api": str(pb.getAPIVersion()), "numpy": np.__version__}


def _course(m) -> float:
    """Direction of the CG velocity [rad] (the heading at very low speed): the driver predicts along it, so a
    steady sideslip angle does not bias the steering."""
    return _course_of(m.velocity, m.orientation)


def _course_of(velocity, orientation) -> float:
    """:func:`_course` of the CG ``velocity`` [m/s] (world x, y, ...) and the body's ``orientation``
    (quaternion x, y, z, w)."""
    vx, vy = velocity[0], velocity[1]
    return math.atan2(vy, vx) if vx * vx + vy * vy > 0.25 else euler_from_quaternion(orientation)[2]


def sample_sideslip(vx: float, vy: float, yaw: float) -> float:
    """:func:`lumped.evaluation.handling.sideslip_angle` of one sample [rad], the same value bit for bit (the
    same numpy functions on the same operands) without its array handling, which cost 13 us a sample.

    ``vx``, ``vy``: the CG's world velocity [m/s]; ``yaw``: the yaw angle [rad].
    """
    c, s = np.cos(yaw), np.sin(yaw)
    u, v = c * vx + s * vy, -s * vx + c * vy
    return float(np.arctan2(v, u)) if np.hypot(vx, vy) >= SIDESLIP_MIN_SPEED else 0.0


def sideslip_beyond(vx: float, vy: float, yaw: float, limit: float) -> bool:
    """Whether ``abs(sample_sideslip(vx, vy, yaw)) > limit``: decided with math's functions where their
    angle is far from the limit and the speed far from the minimum (their values and numpy's differ in the
    last bits at most), else by :func:`sample_sideslip` itself; a fraction of its cost on most samples.

    ``vx``, ``vy``: the CG's world velocity [m/s]; ``yaw``: the yaw angle [rad]; ``limit``: the sideslip
    angle [rad] >= 0.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    beta = math.atan2(-s * vx + c * vy, c * vx + s * vy)
    if abs(beta) < limit * (1.0 - 1e-9) or math.hypot(vx, vy) < SIDESLIP_MIN_SPEED * (1.0 - 1e-9):
        return False
    return abs(sample_sideslip(vx, vy, yaw)) > limit


def sample_two_wheel_lift(clearance) -> float:
    """:func:`lumped.evaluation.handling.two_wheel_lift` of one sample [m], the same value: the larger of the
    two sides' smaller clearance, with Python's min and max where they agree with numpy's (no NaN, no zero,
    whose sign numpy's minimum may pick differently), else numpy's own.

    ``clearance``: the four wheels' clearance above the road FL, FR, RL, RR [m].
    """
    c0, c1, c2, c3 = clearance
    if c0 * c1 * c2 * c3 != 0.0 and c0 == c0 and c1 == c1 and c2 == c2 and c3 == c3:
        return max(min(c0, c2), min(c1, c3))
    return two_wheel_lift(clearance)


def _finish(ctx: _Context, summary: dict) -> RunRecord:
    summary.setdefault("completed", True)
    return ctx.session.finish(summary)


# ------------------------------------------------------------------------------------------------------
# Double lane change (ISO 3888-1 / ISO 3888-2) and the combined scenario


def _course_run(ctx: _Context, course, path: RefPath, entry_speed: float, coast: bool, x_end: float,
                ground: Ground, stop=None) -> dict:
    """Drive the path through ``course`` from x = 0 to ``x_end`` (then stop, if ``stop`` is given as
    (x_brake, deceleration, standstill_s)). Returns the result fields of the summary."""
    session = ctx.session
    sim = ctx.sim(ground=ground, start=(0.0, 0.0, 0.0), speed=entry_speed)
    ratio = ctx.vehicle.steering.ratio
    driver = ctx.driver(path)
    speed_ctl = ctx.speed_controller()
    hit: set[int] = set()
    front_x = sim.geometry.front.x
    reach = ctx.vehicle.geometry.overall_length  # the wheels are within this of the CG
    t_max = 10.0 + 2.0 * (x_end + (0.0 if stop is None else stop[0])) / max(entry_speed, 1.0)
    if stop is not None:
        t_max += entry_speed / stop[1] + stop[2]
    reason = "course completed"
    t_course = [None, None]
    brake_start = None
    stopped_at = None
    target = entry_speed
    try:
        while True:
            m = sim.measure()
            x, y = m.position[0], m.position[1]
            delta = driver.steer(x, y, _course(m), m.speed)
            if t_course[0] is None and x + front_x >= course.x_start:
                t_course[0] = m.t
            if t_course[1] is None and x >= course.x_end:
                t_course[1] = m.t
            accel = 0.0
            if stop is not None and x >= stop[0]:
                if brake_start is None:
                    brake_start = (m.t, m.speed)
                    session.event(m.t, "braking", speed=m.speed)
                target = max(0.0, brake_start[1] - stop[1] * (m.t - brake_start[0]))
                accel = -stop[1] if target > 0.0 else 0.0
            if coast and x + front_x >= course.x_start and brake_start is None:
                drive = brake = 0.0
                target = float("nan")
            else:
                drive, brake = speed_ctl(target, m.speed, ctx.sample_dt, accel)
                if brake_start is not None and target == 0.0:
                    # the target is reached: the driver holds the brake (it fades out at zero wheel speed)
                    drive, brake = 0.0, max(brake, ctx.vehicle.mass.total * stop[1])
            session.sample(m, delta * ratio, target, driver.lateral_error)
            if course.x_start - reach <= x <= course.x_end + reach:
                corners = outline_corners(x, y, m.yaw, ctx.outline)
                for k in sorted(course.outline_hits(corners) - hit):
                    hit.add(k)
                    session.event(m.t, "cone_hit", cone=int(k))
            if abs(m.roll) > ROLLOVER_ANGLE:
                reason = "rollover"
                session.event(m.t, "rollover", roll=m.roll)
                break
            if abs(driver.lateral_error) > 8.0:
                reason = "left the course"
                session.event(m.t, "left_course", lateral_error=driver.lateral_error)
                break
            if stop is None and x >= x_end:
                break
            if stop is not None and brake_start is not None and target == 0.0:
                if stopped_at is None and m.speed < 0.05:
                    stopped_at = m.t
                    session.event(m.t, "standstill")
                if stopped_at is not None and m.t - stopped_at >= stop[2]:
                    break
            if not coast and m.speed < 0.5 and brake_start is None:
                reason = "stalled"
                break
            if m.t > t_max:
                reason = "time limit"
                break
            ctx.advance(sim, delta, drive, brake)
        result = {"cones_hit": len(hit), "termination": reason,
                  "entry_speed": entry_speed, "course_entry_time": t_course[0] if t_course[0] is not None else -1.0,
                  "course_exit_time": t_course[1] if t_course[1] is not None else -1.0}
        if stop is not None:
            result["stopped"] = stopped_at is not None
            if stopped_at is not None:
                result["standstill_time"] = session.t_offset + stopped_at
        ok = reason == "course completed" and not hit and (stop is None or stopped_at is not None)
        result["passed"] = bool(ok)
        return result
    finally:
        sim.close()


STANDSTILL_SETTLE = 1.5  # s: the body's pitch rebound after the stop is left out of the standstill check


def _standstill_check(record_t, s, t_stop: float) -> dict:
    """Chatter check of the standstill hold: from STANDSTILL_SETTLE after the stop on, the largest CG speed
    [m/s], the scatter of ax [m/s^2] and the distance crept [m]."""
    w = record_t >= t_stop + STANDSTILL_SETTLE
    if not np.any(w):
        return {}
    return {"standstill_max_speed": float(np.max(s["speed"][w])),
            "standstill_ax_std": float(np.std(s["ax"][w])),
            "standstill_creep": float(np.ptp(s["x"][record_t >= t_stop]))}


def _run_dlc(ctx: _Context) -> RunRecord:
    """ISO 3888-1 / -2 on a flat road. shorten scales the run-in (>= 20 m) and run-out (>= 10 m)."""
    m = ctx.m
    c, sp = m["course"], m["speed"]
    run_in = max(20.0, c["run_in_m"] * ctx.shorten)
    run_out = max(10.0, c["run_out_m"] * ctx.shorten)
    course = iso3888_course(c["layout"], ctx.vehicle.geometry.overall_width, run_in, c["cone_base_diameter_m"],
                            c["offset_reading"])
    x_end = course.x_end + run_out
    path = ctx.course_path(course, -20.0, x_end + 60.0)
    ctx.start(path.as_array(), course.cones).new_segment(m.name, 0.0)
    res = _course_run(ctx, course, path, sp["entry_kmh"] * KMH, sp["mode"] == "coast", x_end, ctx.ground())
    t, sig = ctx.collected("roll", "roll_rate", "ay", "Fz")
    t1 = res["course_exit_time"] + 1.0 if res["course_exit_time"] >= 0 else math.inf
    summary = basic_metrics(t, sig, max(res["course_entry_time"], 0.0), t1)
    summary.update(res)
    return _finish(ctx, summary)


def _run_combined(ctx: _Context) -> RunRecord:
    """The paper's combined ride-and-handling scenario: an irregular road with a disturbance (a heightfield
    from lumped.excitation), a gap, an ISO 3888-1 double lane change, then a stop and a standstill hold.
    shorten scales the standstill hold (>= 2.5 s) and the length of a "rough" preset road (>= 100 m);
    a road given part by part is kept as it is. ``seed`` replaces every seed in the road table."""
    from lumped.excitation import road_from_dict

    m = ctx.m
    rd, c, st = m["road"], m["course"], m["stop"]
    road_data = _reseed(m.road, ctx.seed)
    if ctx.shorten < 1.0 and road_data.get("type") == "rough":
        road_data["length"] = max(100.0, float(road_data.get("length", 400.0)) * ctx.shorten)
    try:
        road = road_from_dict(road_data, context={"track_width": ctx.track})
    except ValueError as e:
        raise SuspoptError(f"{m.source}: [road] {e}") from None
    x_road = rd["start_m"]
    x_course = x_road + road.length + c["gap_m"]
    course = iso3888_course(c["layout"], ctx.vehicle.geometry.overall_width, x_course, c["cone_base_diameter_m"],
                            c["offset_reading"])
    v0 = m["speed"]["entry_kmh"] * KMH
    x_brake = course.x_end + st["gap_m"]
    x_stop = x_brake + v0 * v0 / (2.0 * st["deceleration_mps2"])
    path = ctx.course_path(course, -20.0, x_stop + 80.0)
    sim_cfg = m["simulation"]
    # the heightfield spans the irregular road (and 4 m of flat either side); flat slabs carry the rest
    half = 0.5 * ctx.track + 3.0
    hf = road_heightfield(road, x_road - 4.0, x_road + road.length + 4.0, -half, half, ctx.track,
                          dx=sim_cfg["road_dx_m"], dy=sim_cfg["road_dy_m"], s0=x_road)
    ctx.start(path.as_array(), course.cones).new_segment(m.name, 0.0)
    hold = max(STANDSTILL_SETTLE + 1.0, st["standstill_s"] * ctx.shorten)
    res = _course_run(ctx, course, path, v0, False, x_stop, ctx.ground(hf, rd["friction"]),
                      stop=(x_brake, st["deceleration_mps2"], hold))
    t, sig = ctx.collected("roll", "roll_rate", "ay", "Fz", "speed", "ax", "x")
    summary = basic_metrics(t, sig)
    summary.update(res)
    summary["road_length"] = float(road.length)
    xs = sig["x"]
    for name, w in (("road", (xs >= x_road) & (xs <= x_road + road.length)),
                    ("dlc", (xs >= course.x_start) & (xs <= course.x_end))):
        if np.any(w):
            summary[f"peak_roll_{name}"] = float(np.max(np.abs(sig["roll"][w])))
            summary[f"rms_roll_{name}"] = float(np.sqrt(np.mean(sig["roll"][w] ** 2)))
            summary[f"min_Fz_{name}"] = float(np.min(sig["Fz"][w]))
    if res.get("stopped"):
        summary.update(_standstill_check(t, sig, res["standstill_time"]))
    return _finish(ctx, summary)


CONTROL_DT = 0.01  # s: the ride's driver and speed controller update rate
TAKE_BLOCKS = 1  # the ride's samples are taken every record block (0.5 s at 500 Hz)


def ride_road(m: Manoeuvre, vehicle: Vehicle, seed: int | None = None):
    """The road object of a ride manoeuvre ``m`` for ``vehicle`` (tracks correlated over the rear track, as
    the half-car cases build it), its seeds replaced by ``seed`` when given."""
    from lumped.excitation import road_from_dict

    try:
        return road_from_dict(_reseed(m.road, seed), context={"track_width": vehicle.geometry.track_rear})
    except ValueError as e:
        raise SuspoptError(f"{m.source}: [road] {e}") from None


def ride_stretch(m: Manoeuvre):
    """The evaluated stretch of the ride manoeuvre ``m`` (:class:`fullcar_bullet.ride.RideStretch`)."""
    from fullcar_bullet.ride import RideStretch

    v, r = m["speed"]["entry_kmh"] * KMH, m["ride"]
    return RideStretch(x_road=m["road"]["start_m"], s0=v * r["transient_cut_s"], s1=v * r["duration_s"])


def _run_ride(ctx: _Context) -> RunRecord:
    """Straight-line ride over a road at constant speed (ride_iso8608.toml states the interpretations): a
    flat run-in, then the road as a heightfield between the rear tracks; the run ends when the rear axle
    has crossed the evaluated stretch. The summary adds the ride metrics of
    :func:`fullcar_bullet.ride.evaluate_ride`. shorten scales ride.duration_s (>= transient cut + 2 s)."""
    from fullcar_bullet.ride import check_heightfield_resolution, evaluate_ride

    m = ctx.m
    v = ctx.vehicle
    speed = m["speed"]["entry_kmh"] * KMH
    r, sim_cfg = m["ride"], m["simulation"]
    if ctx.shorten < 1.0:
        tables = {k: dict(t) for k, t in m.tables.items()}
        tables["ride"]["duration_s"] = max(r["transient_cut_s"] + 2.0, r["duration_s"] * ctx.shorten)
        m = ctx.m = Manoeuvre(m.type, m.name, m.description, m.interpretations, tables, m.road, m.source)
    from lumped.evaluation.iso2631 import min_sampling_rate

    fs_min = max(min_sampling_rate("Wk"), min_sampling_rate("Wd"))
    if 1.0 / ctx.sample_dt < fs_min - 1e-9:
        raise SuspoptError(f"{m.source}: [simulation] sample_dt_s = {ctx.sample_dt:g} s samples at "
                           f"{1.0 / ctx.sample_dt:g} Hz; the ISO 2631-1 weightings need at least {fs_min:g} Hz "
                           f"(sample_dt_s <= {1.0 / fs_min:g} s)")
    stretch = ride_stretch(m)
    road = ride_road(m, v, ctx.seed)
    if road.length < stretch.s1:
        raise SuspoptError(f"{m.source}: [road] the road is {road.length:g} m long, but ride.duration_s at "
                           f"{speed:g} m/s needs {stretch.s1:g} m of it")
    sim_geo = VanGeometry.from_vehicle(v)
    rays = sim_cfg["rays_per_wheel"]
    envelope = v.tyre_contact_length("front") if rays > 1 else 0.0
    check_heightfield_resolution(road, speed, sim_cfg["road_dx_m"], v, 0.0, stretch.s1, envelope,
                                 where=f"{m.source}: [simulation] road_dx_m")
    x_road = stretch.x_road
    track = v.geometry.track_rear
    # the heightfield spans what the wheels cross on the straight (1 m beside the tracks, the driver holds
    # the line within centimetres): its set-up cost grows with its size
    half = 0.5 * track + 1.0
    s_end = min(road.length, stretch.s1 + v.geometry.wheelbase + 5.0)
    hf = road_heightfield(road, x_road - 4.0, x_road + s_end + 4.0, -half, half, track,
                          dx=sim_cfg["road_dx_m"], dy=sim_cfg["road_dy_m"], s0=x_road)
    # start: the front axle run_in_m before the road
    x0 = x_road - r["run_in_m"] - sim_geo.front.x
    x_end = x_road + stretch.s1 + (v.geometry.wheelbase - sim_geo.front.x) + 0.5
    path = _straight_path(x_end + 40.0)
    ctx.start(path.as_array()).new_segment(m.name, 0.0)
    session = ctx.session
    sim = ctx.sim(ground=ctx.ground(hf, m["road"]["friction"]), start=(x0, 0.0, 0.0), speed=speed)
    driver = ctx.driver(path)
    speed_ctl = ctx.speed_controller()
    t_max = 10.0 + 2.0 * (x_end - x0) / speed
    reason = "road completed"
    # driver and speed controller at 100 Hz as in the other manoeuvres, one control block of the physics
    # each; the 500 Hz samples are taken inside the blocks' step loops (VanSim.record_samples)
    every = max(1, int(round(CONTROL_DT / ctx.sample_dt)))
    block = every * ctx.n
    samples = sim.record_samples(ctx.n)
    ratio = v.steering.ratio
    checked = 0  # samples checked for the end of the run
    try:
        while True:
            t, pos, orn, vel = samples.latest
            speed_now = math.hypot(vel[0], vel[1])
            delta = driver.steer(pos[0], pos[1], _course_of(vel, orn), speed_now)
            drive, brake = speed_ctl(speed, speed_now, every * ctx.sample_dt)
            session.control(t, delta * ratio, speed, driver.lateral_error)
            # the run ends at the first sample past the road's end (or the time limit); one of the block's
            # samples can be past it only if the newest is within a block's travel (1 m: 100 m/s)
            if pos[0] >= x_end - 1.0 or t > t_max:
                rows = samples.rows[checked:samples.n]
                end = (rows[:, ROW_POS] >= x_end) | (rows[:, ROW_T] > t_max)
                if end.any():
                    i = int(end.argmax())
                    reason = "road completed" if rows[i, ROW_POS] >= x_end else "time limit"
                    samples.n = checked + i + 1
                    break
            checked = samples.n
            if checked >= TAKE_BLOCKS * session.block_samples:  # in bulk: numpy's cost is per call
                _take_samples(sim, session)
                checked = 0
            ctx.advance(sim, delta, drive, brake, block)
    except SimulationError:
        session.add_samples(sim.take_samples()[0])  # the samples before the failure
        raise
    finally:
        sim.close()
    _take_samples(sim, session)
    session.flush()
    t, sig = ctx.collected("roll", "roll_rate", "ay", "Fz", "x", "pitch")
    summary = basic_metrics(t, sig)
    summary.update(termination=reason, entry_speed=speed, road_length=float(road.length), cones_hit=0,
                   ride_stretch_start=stretch.s0, ride_stretch_end=stretch.s1)
    if reason == "road completed":
        # what evaluate_ride reads (the times, x, pitch, roll, Fz and the body pose), not the whole record
        pose = np.concatenate([b.body_pose for b in session.blocks])
        summary.update(evaluate_ride(RunRecord(session.header, t, sig, pose, np.zeros((0, 4, 7)), {}), v, stretch))
    summary["passed"] = reason == "road completed"
    return _finish(ctx, summary)


def _take_samples(sim: VanSim, session: Session) -> None:
    """Hand the samples ``sim`` took inside its step loop to ``session``; SimulationError (after the samples
    before it) if one of them fails the plausibility guard."""
    cols, error = sim.take_samples()
    session.add_samples(cols)
    if error is not None:
        raise error


def _reseed(road: dict, seed: int | None) -> dict:
    """A copy of a road table with every ``seed`` (also in composite parts) replaced by ``seed``."""
    out = dict(road)
    if seed is not None and "seed" in out:
        out["seed"] = int(seed)
    if "parts" in out:
        out["parts"] = [_reseed(p, seed) for p in out["parts"]]
    return out


# ------------------------------------------------------------------------------------------------------
# Steady-state circular driving (ISO 4138, constant radius)


def _fit_gradient(ay: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(slope of a straight-line fit with intercept -- the ISO regression over the linear range --, slope at
    a_y = 0 of an odd cubic y = c1 a_y + c3 a_y^3: the model is left/right symmetric, so roll angle and
    understeer angle are odd functions of a_y, which vanish at a_y = 0 and have no even terms)."""
    lin = lstsq_exact([ay, np.ones_like(ay)], y)
    slope0 = lstsq_exact([ay, ay ** 3], y)[0] if ay.size >= 3 else lin[0]
    return float(lin[0]), float(slope0)


def tyre_lateral_limit(vehicle: Vehicle, friction: float = 1.0) -> float:
    """Lateral acceleration [m/s^2] the tyres can give at the static loads: the smaller axle peak friction
    mu_y(Fz_static) times g (load transfer lowers it further; the circle check uses this upper bound).

    ``vehicle``: the vehicle in its load state; ``friction``: road friction scale [-] on the tyre's friction
    coefficients.
    """
    tyre = MagicFormulaTyre.from_vehicle_tyre(vehicle.tyre)
    loads = (0.5 * vehicle.mass.front_axle_load * GRAVITY, 0.5 * vehicle.mass.rear_axle_load * GRAVITY)
    return min(tyre.friction(fz, friction)[1] for fz in loads) * GRAVITY


def _run_circle(ctx: _Context) -> RunRecord:
    """ISO 4138 constant radius: speed steps on the circle, steady-state averages, gradient fits, then (with
    ``limit_step_mps2`` > 0) further steps to the limit (see steady_state_circle.toml for the
    interpretations). shorten keeps at least 4 of the steps in the fitted range (spread over it) and scales
    the settling (>= 2 s) and averaging (>= 1 s) times."""
    m = ctx.m
    c = m["circle"]
    v = ctx.vehicle
    radius = c["radius_m"]
    sign = 1.0 if c["direction"] == "left" else -1.0
    accels = list(c["lateral_accelerations_mps2"])
    limit = tyre_lateral_limit(v, ctx.ground().friction)
    for a in accels:
        if a >= limit:
            raise UnattainableSpeedError(
                f"{m.source}: [circle.lateral_accelerations_mps2] {a} m/s^2 on a {radius} m circle means "
                f"{math.sqrt(a * radius):.2f} m/s, but the tyres cannot hold more than {limit:.2f} m/s^2 "
                "(peak friction at the static loads)")
    if ctx.shorten < 1.0:
        fit = [a for a in accels if a <= c["fit_max_mps2"]]
        keep = max(4, int(round(len(fit) * ctx.shorten)))
        idx = np.unique(np.round(np.linspace(0, len(fit) - 1, keep)).astype(int))
        accels = [fit[i] for i in idx]
    path = RefPath.circle(radius, centre=(0.0, sign * radius), start_angle=-sign * math.pi / 2, direction=int(sign))
    session = ctx.start(path.as_array())
    session.new_segment(m.name, 0.0)
    l = v.geometry.wheelbase
    speed0 = math.sqrt(accels[0] * radius)
    steer0 = ctx.steer(sign * l / radius)
    sim = ctx.sim(start=(0.0, 0.0, 0.0), speed=speed0, yaw_rate=sign * speed0 / radius, steer=steer0)
    step = _CircleStep(ctx, sim, path, sign, speed0)
    points = []
    limit = None
    try:
        for a_k in accels:
            point, failure = step(a_k)
            if failure is not None:
                raise UnattainableSpeedError(
                    f"the van cannot hold the {radius} m circle at {a_k:g} m/s^2 "
                    f"({math.sqrt(a_k * radius):.2f} m/s): {failure} (tyres saturated)")
            points.append(point)
            session.event(sim.t, **point)
        if c["limit_step_mps2"] > 0.0:
            limit = _steps_to_limit(ctx, step, points)
            session.event(sim.t, kind="circle_limit", **limit)
    finally:
        sim.close()
    ay = sign * np.array([p["ay"] for p in points])
    roll = sign * np.array([p["roll"] for p in points])
    # ISO 8855: understeer gradient = d(delta_H / i_s)/d(ay) - d(l / R)/d(ay), R = v / yaw rate (the path
    # actually driven); delta_H / i_s is the bicycle road-wheel angle the driver commands
    delta = sign * np.array([p["road_wheel_angle"] for p in points])
    curvature = np.array([abs(p["yaw_rate"]) / p["speed"] for p in points])
    u = delta - l * curvature
    w = np.array(accels) <= c["fit_max_mps2"]
    rg, rg0 = _fit_gradient(ay[w], roll[w])
    ug, ug0 = _fit_gradient(ay[w], u[w])
    t, sig = ctx.collected("roll", "roll_rate", "ay", "Fz")
    summary = basic_metrics(t, sig)
    summary.update({
        "radius": radius, "steps": len(points),
        "roll_gradient": rg, "roll_gradient_at_zero": rg0,
        "understeer_gradient": ug, "understeer_gradient_at_zero": ug0,
        "fit_max_ay": c["fit_max_mps2"], "max_steady_ay": float(np.max(np.abs(ay))),
        "max_lateral_error": float(max(abs(p["lateral_error"]) for p in points)),
        "cones_hit": 0, "passed": True,
    })
    if limit is not None:
        summary.update(limit)
    return _finish(ctx, summary)


# Integral path trim of the circle driver [rad/(m s)]: the preview driver is proportional, so its lateral
# error grows with the steer it lacks as the understeer rises towards the limit; the trim integrates the
# error (time constant of about 2 s against the preview gain 2 l / x_p^2) so that the van stays on the
# circle until the tyres, not the driver, give out.
PATH_TRIM_GAIN = 0.01
# A limit step is held when its steady lateral acceleration is within this of its target [m/s^2] (the
# speed reached: an unloaded driven wheel that spins with the open differential also ends the series).
LIMIT_AY_TOLERANCE = 0.3
LIMIT_FIT_POINTS = 3  # the limit slip gradients are fitted over the last held steps


class _CircleStep:
    """Drives one steady-state step of the circle: a speed ramp at SPEED_RAMP to the speed of the target
    lateral acceleration, ``settle_s`` to settle, ``measure_s`` averaged. The driver is the preview driver
    with an integral path trim (PATH_TRIM_GAIN). Returns (point, None) for a held step, or (point, reason)
    when the van ran ``max_lateral_error`` [m] off the circle, spun (sideslip beyond
    ``limit_sideslip_deg``) or rolled over. The point holds the averages of the measuring window (a_y, roll,
    bicycle road-wheel angle, yaw rate, speed, lateral error, mean road-wheel angle, body sideslip, rear
    roll steer [SI units]) and the axle utilisations (analysis.axle_utilisation)."""

    def __init__(self, ctx: _Context, sim: VanSim, path: RefPath, sign: float, speed: float):
        c = ctx.m["circle"]
        self.ctx, self.sim, self.sign, self.speed = ctx, sim, sign, speed
        self.radius = c["radius_m"]
        self.settle = max(2.0, c["settle_s"] * ctx.shorten)
        self.measure = max(1.0, c["measure_s"] * ctx.shorten)
        self.max_beta = math.radians(c["limit_sideslip_deg"])
        self.driver = ctx.driver(path)
        self.speed_ctl = ctx.speed_controller()
        self.tyre = MagicFormulaTyre.from_vehicle_tyre(ctx.vehicle.tyre)
        self.trim = 0.0
        self.max_lateral_error = c["max_lateral_error_m"]

    def __call__(self, a_target: float) -> tuple[dict, str | None]:
        ctx, sim, driver = self.ctx, self.sim, self.driver
        v_k = math.sqrt(a_target * self.radius)
        v_from, t_start = self.speed, sim.t
        ramp = abs(v_k - v_from) / SPEED_RAMP
        t_end = t_start + ramp + self.settle + self.measure
        acc, failure = [], None
        while sim.t < t_end - 1e-9:
            meas = sim.measure()
            tau = sim.t - t_start
            self.speed = target = v_k if tau >= ramp else v_from + (v_k - v_from) * tau / ramp
            a_ff = SPEED_RAMP * math.copysign(1.0, v_k - v_from) if tau < ramp else 0.0
            self.trim -= PATH_TRIM_GAIN * driver.lateral_error * ctx.sample_dt
            delta = driver.steer(meas.position[0], meas.position[1], _course(meas), meas.speed) + self.trim
            drive, brake = self.speed_ctl(target, meas.speed, ctx.sample_dt, a_ff)
            ctx.session.sample(meas, delta * ctx.vehicle.steering.ratio, target, driver.lateral_error)
            beta = math.remainder(_course(meas) - meas.yaw, 2.0 * math.pi)
            if abs(driver.lateral_error) > self.max_lateral_error:
                failure = f"lateral error {driver.lateral_error:.2f} m at t = {meas.t:.2f} s"
            elif abs(beta) > self.max_beta:
                failure = f"spin: body sideslip {math.degrees(beta):.1f} deg at t = {meas.t:.2f} s"
            elif abs(meas.roll) > ROLLOVER_ANGLE:
                failure = f"rollover at t = {meas.t:.2f} s"
            if failure is not None:
                break
            if sim.t >= t_end - self.measure - 1e-9:
                eta_f, eta_r = axle_utilisation(self.tyre, meas.Fx, meas.Fy, meas.Fz)
                acc.append((meas.ay, meas.roll, delta, meas.yaw_rate, meas.speed, driver.lateral_error,
                            0.5 * (meas.steer[0] + meas.steer[1]), beta, meas.rear_steer, eta_f, eta_r))
            ctx.advance(sim, delta, drive, brake)
        if not acc:
            meas = sim.measure()
            eta_f, eta_r = axle_utilisation(self.tyre, meas.Fx, meas.Fy, meas.Fz)
            acc.append((meas.ay, meas.roll, delta, meas.yaw_rate, meas.speed, driver.lateral_error,
                        0.5 * (meas.steer[0] + meas.steer[1]), beta, meas.rear_steer, eta_f, eta_r))
        a = np.mean(np.array(acc), axis=0)
        names = ("ay", "roll", "road_wheel_angle", "yaw_rate", "speed", "lateral_error", "mean_wheel_angle",
                 "sideslip", "rear_steer", "front_utilisation", "rear_utilisation")
        point = {"kind": "steady_state_point", "target_ay": a_target, **{k: float(x) for k, x in zip(names, a)},
                 "ay_std": float(np.std(np.array(acc)[:, 0]))}
        return point, failure


def _steps_to_limit(ctx: _Context, step: _CircleStep, points: list[dict]) -> dict:
    """ISO 4138 constant radius to the limit: after the fitted steps, further steps of ``limit_step_mps2``
    until one is not held -- the van runs ``limit_lateral_error_m`` off the circle, spins (body sideslip
    beyond ``limit_sideslip_deg``), rolls over, or its steady lateral acceleration stays LIMIT_AY_TOLERANCE
    below the target (the tyres, or the driven wheels' traction, give no more). Steady steps keep the
    evaluation free of the transients a continuous ramp has at the limit. Returns the limit fields of the
    summary, from the held steps (the last is the limit):

    * ``limit_ay`` [m/s^2], the steady lateral acceleration of the last held step; ``limit_termination``,
      why the next one failed; ``limit_steps``, the steps beyond the fitted ones;
    * ``front_slip_gradient_at_limit``, ``rear_slip_gradient_at_limit`` [rad/(m/s^2)]: the slopes of the axle
      slip angles against a_y over the last LIMIT_FIT_POINTS held steps (single-track kinematics:
      alpha_f = delta - beta - a r / v, alpha_r = delta_r - beta + b r / v with the steer, the body sideslip
      beta, the yaw rate and the rear roll steer delta_r), ``front_slip_at_limit``, ``rear_slip_at_limit``
      [rad] at the limit, and their difference ``limit_understeer_gradient``: positive while the front slip
      angle grows faster (limit understeer), negative past a neutral-steer point (QC/T 480's criterion: the
      slope of the front-minus-rear slip-angle difference turning to zero); a and b are measured from the
      sprung-mass CG, whose sideslip is recorded;
    * ``saturating_axle``: the axle whose slip angle grows faster at the limit -- the one at its force
      limit, whose force no longer grows with its slip ("front": the van ploughs; "rear": it oversteers);
    * ``front_utilisation_at_limit``, ``rear_utilisation_at_limit`` [-] at the last held step
      (analysis.axle_utilisation: the friction-ellipse estimate, a little below 1 at the limit where
      combined slip takes more than the ellipse);
    * ``sideslip_at_limit`` [rad]; ``limit_failed_steer_change`` [rad]: the bicycle road-wheel angle of the
      failed step less that of the limit (positive: the driver steered more as the van ran wide; negative:
      he counter-steered a sliding rear)."""
    c = ctx.m["circle"]
    v = ctx.vehicle
    # the recorded position and sideslip are the sprung-mass CG's: its distance from the front axle
    sign, l, a = step.sign, v.geometry.wheelbase, v.sprung_cg_to_front_axle
    step.max_lateral_error = c["limit_lateral_error_m"]
    ceiling = 1.5 * tyre_lateral_limit(v)
    held = list(points)
    a_k = sign * points[-1]["ay"]
    n_steps = 0
    while True:
        a_k = a_k + c["limit_step_mps2"]
        if a_k > ceiling:
            termination, failed = "the steps reached 1.5 x the static tyre limit", None
            break
        point, failure = step(a_k)
        n_steps += 1
        ctx.session.event(step.sim.t, **{**point, "kind": "limit_step"})
        if failure is None and sign * point["ay"] < a_k - LIMIT_AY_TOLERANCE:
            failure = f"steady lateral acceleration {sign * point['ay']:.2f} m/s^2 below the target {a_k:.2f}"
        if failure is not None:
            termination, failed = failure, point
            break
        held.append(point)
    last = held[-LIMIT_FIT_POINTS:]
    ay = np.array([sign * p["ay"] for p in last])
    delta = np.array([sign * p["road_wheel_angle"] for p in last])
    kappa = np.array([abs(p["yaw_rate"]) / p["speed"] for p in last])
    beta = np.array([sign * p["sideslip"] for p in last])
    delta_r = np.array([sign * p["rear_steer"] for p in last])
    alpha_f, alpha_r = delta - beta - a * kappa, delta_r - beta + (l - a) * kappa
    ones = np.ones(ay.size)
    s_f = lstsq_exact([ay, ones], alpha_f)[0]
    s_r = lstsq_exact([ay, ones], alpha_r)[0]
    lim = held[-1]
    return {"limit_ay": float(ay[-1]), "limit_termination": termination, "limit_steps": n_steps,
            "saturating_axle": "front" if s_f > s_r else "rear",
            "limit_understeer_gradient": float(s_f - s_r),
            "front_slip_gradient_at_limit": float(s_f), "rear_slip_gradient_at_limit": float(s_r),
            "front_slip_at_limit": float(alpha_f[-1]), "rear_slip_at_limit": float(alpha_r[-1]),
            "front_utilisation_at_limit": lim["front_utilisation"],
            "rear_utilisation_at_limit": lim["rear_utilisation"],
            "sideslip_at_limit": float(beta[-1]),
            "limit_failed_steer_change": float(sign * (failed["road_wheel_angle"] - lim["road_wheel_angle"]))
            if failed is not None else 0.0}


# ------------------------------------------------------------------------------------------------------
# Slowly increasing steer, the NHTSA fishhook and the FMVSS 126 sine with dwell


def _straight_path(length: float) -> RefPath:
    return RefPath.from_function(lambda x: (np.zeros_like(x), np.zeros_like(x), np.zeros_like(x)), -20.0, length)


def _run_sis(ctx: _Context, direction: str, speed: float) -> tuple[float, dict]:
    """One slowly-increasing-steer run at ``speed`` [m/s]; returns (handwheel angle at the target ay [rad],
    result fields)."""
    s = ctx.m["sis"]
    v = ctx.vehicle
    rate = math.radians(s["handwheel_rate_dps"])
    max_hw = math.radians(s["max_handwheel_deg"])
    sign = 1.0 if direction == "left" else -1.0
    session = ctx.session
    session.new_segment(f"SIS {direction}", session.last_time)
    run_in = max(1.0, s["run_in_s"] * ctx.shorten)
    sim = ctx.sim(start=(0.0, 0.0, 0.0), speed=speed)
    driver = ctx.driver(_straight_path(speed * (run_in + 2.0)))
    speed_ctl = ctx.speed_controller()
    data = []
    try:
        while True:
            m = sim.measure()
            if m.t < run_in:
                delta = driver.steer(m.position[0], m.position[1], _course(m), m.speed)
                hw = delta * v.steering.ratio
            else:
                hw = sign * min(max_hw, rate * (m.t - run_in))
                delta = hw / v.steering.ratio
                data.append((abs(hw), sign * m.ay))
                if sign * m.ay >= s["stop_ay_g"] * GRAVITY or abs(hw) >= max_hw:
                    session.sample(m, hw, speed, 0.0)
                    break
            drive, brake = speed_ctl(speed, m.speed, ctx.sample_dt)
            session.sample(m, hw, speed, 0.0)
            ctx.advance(sim, delta, drive, brake)
    finally:
        sim.close()
    d = np.array(data)
    g = GRAVITY
    w = (d[:, 1] >= s["fit_ay_min_g"] * g) & (d[:, 1] <= s["fit_ay_max_g"] * g)
    if w.sum() < 3:
        raise SimulationError(f"SIS {direction}: the van did not reach {s['fit_ay_max_g']} g with "
                              f"{s['max_handwheel_deg']} deg of handwheel; no handwheel angle at "
                              f"{s['target_ay_g']} g can be fitted")
    slope, icept = lstsq_exact([d[w, 1], np.ones(int(w.sum()))], d[w, 0])
    hw_target = float(slope * s["target_ay_g"] * g + icept)
    return hw_target, {f"sis_{direction}_handwheel_at_target": hw_target}


def _characterise(ctx: _Context, speed: float) -> tuple[float, dict]:
    """The SIS runs at ``speed`` [m/s] in the file's directions (shorten keeps one: the model is left/right
    symmetric); returns (mean handwheel angle at the target ay [rad], summary fields)."""
    directions = list(ctx.m["sis"]["directions"])
    if ctx.shorten < 1.0:
        directions = directions[:1]
    summary: dict = {}
    angles = []
    for d in directions:
        hw, info = _run_sis(ctx, d, speed)
        angles.append(abs(hw))
        summary.update(info)
    angle = float(np.mean(angles))
    summary["handwheel_at_target_ay"] = angle
    return angle, summary


def _spread(items: list, keep: int, include=()) -> list:
    """``keep`` (>= 2) of ``items`` spread from the first to the last, plus those at the indices ``include``."""
    if keep >= len(items):
        return list(items)
    idx = set(np.round(np.linspace(0, len(items) - 1, max(2, keep))).astype(int)) | set(include)
    return [items[i] for i in sorted(idx)]


def _windowed(t: np.ndarray, sig: dict, windows) -> dict:
    """:func:`basic_metrics` over the union of the time windows [(t0, t1), ...] [s]."""
    w = np.zeros(t.shape, bool)
    for t0, t1 in windows:
        w |= (t >= t0) & (t <= t1)
    return basic_metrics(t[w], {k: v[w] for k, v in sig.items()})


_METRIC_SIGNALS = ("roll", "roll_rate", "ay", "Fz", "sideslip", "ltr")


def _run_fishhook_once(ctx: _Context, speed: float, first: float, amplitude: float, label: str) -> dict:
    """One fishhook at entry ``speed`` [m/s]; ``first`` = +1 steers left first. Returns the segment's
    results: the outcome ("passed", "tip_up", "loss_of_control", "rollover"), the events' data and the
    manoeuvre window (first steer to the end of the hold, or to the loss of control) in record time [s]."""
    f = ctx.m["fishhook"]
    v = ctx.vehicle
    rate = math.radians(f["handwheel_rate_dps"])
    threshold = math.radians(f["roll_rate_threshold_dps"])
    lift_limit = f["two_wheel_lift_in"] * 0.0254
    beta_limit = math.radians(f["loss_of_control_sideslip_deg"])
    hold = max(0.5, f["hold_s"] * ctx.shorten)
    ret = max(0.5, f["return_s"] * ctx.shorten)
    run_in = max(1.0, f["run_in_s"] * ctx.shorten)
    session = ctx.session
    session.new_segment(label, session.last_time)
    sim = ctx.sim(start=(0.0, 0.0, 0.0), speed=speed)
    driver = ctx.driver(_straight_path(speed * (run_in + 2.0)))
    speed_ctl = ctx.speed_controller()
    ramp = amplitude / rate
    phase = "run_in"
    t_phase = 0.0
    hw = 0.0
    roll_peak_seen = False
    out = {"label": label, "entry_speed": speed, "tip_up": False,
           "loss_of_control": False, "rollover": False, "max_two_wheel_lift": 0.0, "any_wheel_lift": False,
           "loss_of_control_time": None, "loss_of_control_speed": None, "loss_of_control_sideslip": None}
    try:
        while True:
            m = sim.measure()
            t = m.t
            if phase == "run_in":
                delta = driver.steer(m.position[0], m.position[1], _course(m), m.speed)
                hw = delta * v.steering.ratio
                drive, brake = speed_ctl(speed, m.speed, ctx.sample_dt)
                if t >= run_in:
                    phase, t_phase, hw0 = "steer", t, hw
                    out["speed_at_steer"] = m.speed
                    out["window_start"] = session.t_offset + t
                    session.event(t, "steer_start", speed=m.speed)
            if phase != "run_in":
                drive = brake = 0.0  # throttle released at steer initiation, no brakes
                tau = t - t_phase
                if phase == "steer":
                    hw = hw0 + (first * amplitude - hw0) * min(1.0, tau / ramp)
                    if tau >= ramp:
                        roll_peak_seen = roll_peak_seen or abs(m.roll_rate) > threshold
                        if (roll_peak_seen and abs(m.roll_rate) <= threshold) or tau - ramp >= f["max_dwell_s"]:
                            phase, t_phase = "counter", t
                            session.event(t, "countersteer", roll_rate=m.roll_rate)
                elif phase == "counter":
                    hw = first * amplitude * (1.0 - min(2.0, tau * rate / amplitude))
                    if tau >= 2.0 * ramp:
                        phase, t_phase = "hold", t
                elif phase == "hold":
                    hw = -first * amplitude
                    if tau >= hold:
                        phase, t_phase = "return", t
                        out["window_end"] = session.t_offset + t
                elif phase == "return":
                    hw = -first * amplitude * (1.0 - min(1.0, tau / ret))
                    if tau >= ret:
                        phase, t_phase = "end", t
                elif phase == "end":
                    hw = 0.0
                    if tau >= f["end_s"]:
                        session.sample(m, hw, float("nan"), 0.0)
                        break
            session.sample(m, hw, speed if phase == "run_in" else float("nan"), 0.0)
            if phase != "run_in":
                lift = sample_two_wheel_lift(m.clearance)
                out["max_two_wheel_lift"] = max(out["max_two_wheel_lift"], lift)
                out["any_wheel_lift"] = out["any_wheel_lift"] or any(m.wheel_lift)
                if lift >= lift_limit and not out["tip_up"]:
                    out["tip_up"] = True
                    session.event(t, "two_wheel_lift", lift=lift)
                if m.speed >= SIDESLIP_MIN_SPEED and sideslip_beyond(m.velocity[0], m.velocity[1], m.yaw, beta_limit):
                    beta = sample_sideslip(m.velocity[0], m.velocity[1], m.yaw)
                    # a spin: the test driver would abort; what follows says nothing about the suspension
                    out.update(loss_of_control=True, loss_of_control_time=session.t_offset + t,
                               loss_of_control_speed=m.speed, loss_of_control_sideslip=beta)
                    session.event(t, "loss_of_control", speed=m.speed, sideslip=beta)
                    break
                if abs(m.roll) > ROLLOVER_ANGLE:
                    out["rollover"] = True
                    session.event(t, "rollover", roll=m.roll)
                    break
            delta = hw / v.steering.ratio
            ctx.advance(sim, delta, drive, brake)
    finally:
        sim.close()
    if "window_end" not in out:  # ended by a loss of control or a rollover before the hold was over
        out["window_end"] = session.last_time
    out["outcome"] = ("rollover" if out["rollover"] else "tip_up" if out["tip_up"] else
                      "loss_of_control" if out["loss_of_control"] else "passed")
    out["passed"] = out["outcome"] == "passed"
    return out


def _highest_passed(runs: list[dict]) -> float | None:
    """Highest entry speed [mph] of the passed runs before the first failure of a speed series (None if the
    first speed already fails)."""
    ok = [r["entry_speed_mph"] for r in runs if r["passed"]]
    return max(ok) if ok else None


def _run_fishhook(ctx: _Context) -> RunRecord:
    """NHTSA fishhook: SIS characterisation, then the fishhook at each entry speed and in both sequences
    (fishhook.toml states the interpretations). The segments follow each other in the record's time axis;
    "segment" events mark their starts. A speed series ends at its first tip-up, loss of control or
    rollover. Metrics are computed in each fishhook's manoeuvre window (first steer to the end of the
    hold, or to the loss of control); the run's metrics over all those windows. shorten keeps one SIS
    direction (the model is symmetric), the lowest and highest entry speeds (or round(n x shorten) spread
    between them) and scales run-ins, the hold and the return (>= 0.5 s; run-ins >= 1 s)."""
    m = ctx.m
    s, f = m["sis"], m["fishhook"]
    ctx.start()
    delta_target, summary = _characterise(ctx, s["speed_mph"] * MPH)
    amplitude = f["steering_scalar"] * delta_target
    summary["fishhook_handwheel_amplitude"] = amplitude
    speeds = list(f["entry_speeds_mph"])
    if ctx.shorten < 1.0:
        speeds = _spread(speeds, int(round(len(speeds) * ctx.shorten)))
    runs = []
    session = ctx.session
    for seq in f["sequences"]:
        first = 1.0 if seq == "left_right" else -1.0
        series = []
        for mph in speeds:
            out = _run_fishhook_once(ctx, mph * MPH, first, amplitude, f"fishhook {seq} {mph:g} mph")
            out.update(sequence=seq, entry_speed_mph=mph)
            series.append(out)
            session.event(session.last_time - session.t_offset, "fishhook_result",
                          **{k: out[k] for k in ("label", "outcome", "entry_speed", "max_two_wheel_lift")})
            if not out["passed"]:
                break  # NHTSA: a termination condition ends the speed series of this sequence
        summary[f"max_speed_passed_mph_{seq}"] = _highest_passed(series)
        runs += series
    t, sig = ctx.collected(*_METRIC_SIGNALS)
    for r in runs:
        r.update(basic_metrics(t, sig, r["window_start"], r["window_end"]))
    summary.update(_windowed(t, sig, [(r["window_start"], r["window_end"]) for r in runs]))
    per_seq = [summary[f"max_speed_passed_mph_{seq}"] for seq in f["sequences"]]
    summary.update({
        "segments": runs, "runs": len(runs),
        "tip_up": any(r["tip_up"] or r["rollover"] for r in runs),
        "loss_of_control": any(r["loss_of_control"] for r in runs),
        "rollover": any(r["rollover"] for r in runs),
        "two_wheel_lift_max": max(r["max_two_wheel_lift"] for r in runs),
        "any_wheel_lift": any(r["any_wheel_lift"] for r in runs),
        # passed in every sequence (each series runs up from the lowest speed, so this is its minimum)
        "max_speed_passed_mph": None if None in per_seq else min(per_seq),
        "cones_hit": 0, "passed": all(r["passed"] for r in runs),
    })
    return _finish(ctx, summary)


def _run_swd_once(ctx: _Context, amplitude: float, scalar: float, label: str) -> dict:
    """One sine with dwell of signed ``amplitude`` [rad] (positive: left first) from the entry speed,
    coasting from the start of the steer; returns the verdict (lumped.evaluation.handling) and the run's
    window (start of steer to 1.75 s after the completion of steer) in record time [s]."""
    w = ctx.m["sine_with_dwell"]
    v = ctx.vehicle
    speed = w["entry_kmh"] * KMH
    freq, dwell = w["frequency_hz"], w["dwell_s"]
    run_in = max(1.0, w["run_in_s"] * ctx.shorten)
    t_end = run_in + completion_of_steer(freq, dwell) + w["after_s"]
    session = ctx.session
    session.new_segment(label, session.last_time)
    sim = ctx.sim(start=(0.0, 0.0, 0.0), speed=speed)
    driver = ctx.driver(_straight_path(speed * (t_end + 2.0)))
    speed_ctl = ctx.speed_controller()
    rows = []  # record time, yaw rate, handwheel, x, y over the steer and after it
    start = None
    out = {"label": label, "scalar": scalar, "amplitude": amplitude, "rollover": False,
           "lock_limited": abs(amplitude) / v.steering.ratio > v.steering.max_road_wheel_angle}
    try:
        while True:
            m = sim.measure()
            if m.t < run_in - 1e-9:
                delta = driver.steer(m.position[0], m.position[1], _course(m), m.speed)
                hw = delta * v.steering.ratio
                drive, brake = speed_ctl(speed, m.speed, ctx.sample_dt)
                target = speed
            else:
                if start is None:
                    start = (m.position[0], m.position[1], _course(m))
                    out.update(speed_at_steer=m.speed, window_start=session.t_offset + m.t)
                    session.event(m.t, "steer_start", speed=m.speed)
                hw = sine_with_dwell_steer(m.t - run_in, amplitude, freq, dwell)
                delta = hw / v.steering.ratio
                drive = brake = 0.0  # coasting from the start of the steer
                target = float("nan")
                rows.append((session.t_offset + m.t, m.yaw_rate, hw, m.position[0], m.position[1]))
            session.sample(m, hw, target, 0.0)
            if m.t >= t_end - 1e-9:
                break
            if abs(m.roll) > ROLLOVER_ANGLE:
                out["rollover"] = True
                session.event(m.t, "rollover", roll=m.roll)
                break
            ctx.advance(sim, delta, drive, brake)
    finally:
        sim.close()
    d = np.array(rows)
    disp = lateral_displacement(d[:, 3], d[:, 4], *start)
    if out["rollover"]:
        out.update(stable=False, responsive=None, passed=False, window_end=float(d[-1, 0]))
        return out
    verdict = sine_with_dwell_criteria(d[:, 0], d[:, 1], d[:, 2], disp, scalar, w["displacement_min_m"])
    out.update(verdict.to_dict())
    out["window_end"] = verdict.t_cos + YAW_RATIO_TIMES[-1]
    return out


def _run_swd(ctx: _Context) -> RunRecord:
    """FMVSS 126 / UN ECE R140 sine with dwell (sine_with_dwell.toml states the interpretations): SIS at the
    entry speed for the handwheel angle A at 0.3 g (rounded to 0.1 deg), then one series of sine-with-dwell
    runs per direction at the scalars of S7.9.4, each verdict computed by
    :func:`lumped.evaluation.handling.sine_with_dwell_criteria`; the run's roll metrics come from the windows
    (start of steer to 1.75 s after its completion) of the stable runs. shorten keeps one direction and
    round(n x shorten) of the scalars (at least the first, the last and the first at 5A or more) and scales
    the run-ins (>= 1 s); the steer itself and the 1.75 s after it are never shortened."""
    m = ctx.m
    w = m["sine_with_dwell"]
    ctx.start()
    a, summary = _characterise(ctx, m["sis"]["speed_kmh"] * KMH)
    a = math.radians(round(math.degrees(a), 1))
    summary["swd_a"] = a
    summary["swd_displacement_min"] = w["displacement_min_m"]
    scalars = sine_with_dwell_scalars(a, w["first_scalar"], w["scalar_step"], w["last_scalar"],
                                      math.radians(w["final_min_deg"]), math.radians(w["final_max_deg"]))
    directions = list(w["directions"])
    if ctx.shorten < 1.0:
        directions = directions[:1]
        five = [i for i, k in enumerate(scalars) if k >= DISPLACEMENT_MIN_SCALAR - 1e-9][:1]
        scalars = _spread(scalars, int(round(len(scalars) * ctx.shorten)), include=five)
    runs = []
    for direction in directions:
        sign = 1.0 if direction == "left" else -1.0
        for k in scalars:
            out = _run_swd_once(ctx, sign * k * a, k, f"sine with dwell {direction} {k:.2f}A")
            out["direction"] = direction
            runs.append(out)
            ctx.session.event(ctx.session.last_time - ctx.session.t_offset, "swd_result",
                              **{key: out[key] for key in ("label", "passed", "stable", "responsive")})
    t, sig = ctx.collected(*_METRIC_SIGNALS)
    for r in runs:
        r.update(basic_metrics(t, sig, r["window_start"], r["window_end"]))
    # the run's roll metrics from the stable runs: a van that spins (or rolls over after the spin) says
    # nothing about its suspension; all runs only when none is stable
    steady = [r for r in runs if r["stable"]] or runs
    summary.update(_windowed(t, sig, [(r["window_start"], r["window_end"]) for r in steady]))
    summary["metrics_runs"] = len(steady)
    applicable = [r["responsive"] for r in runs if r["responsive"] is not None]
    big = [r["lateral_displacement"] for r in runs if r["responsive"] is not None]
    summary.update({
        "segments": runs, "runs": len(runs), "swd_scalars": len(scalars),
        "stable": all(r["stable"] for r in runs),
        "responsive": all(applicable) if applicable else None,
        "max_yaw_ratio_1s": max((r["yaw_ratio_1s"] for r in runs if "yaw_ratio_1s" in r), default=None),
        "max_yaw_ratio_175s": max((r["yaw_ratio_175s"] for r in runs if "yaw_ratio_175s" in r), default=None),
        "min_lateral_displacement_5a": min(big) if big else None,
        "cones_hit": 0, "passed": all(r["passed"] for r in runs),
    })
    return _finish(ctx, summary)


# ------------------------------------------------------------------------------------------------------

RUNNERS = {"double_lane_change": _run_dlc, "combined": _run_combined, "steady_state_circle": _run_circle,
           "fishhook": _run_fishhook, "sine_with_dwell": _run_swd, "ride": _run_ride}


def run_manoeuvre(manoeuvre, suspension: SuspensionSet, vehicle: Vehicle | None = None, dt: float = 1e-3,
                  recorder=None, shorten: float | None = None, seed: int | None = None,
                  entry_speed: float | None = None, friction: float | None = None,
                  load_state: str | None = None) -> RunRecord:
    """Run a manoeuvre on the full car and return its :class:`~fullcar_bullet.run_record.RunRecord`.

    Parameters
    ----------
    manoeuvre : str, Path, dict or Manoeuvre
        A shipped name (see :func:`list_manoeuvres`), a TOML file or plain data.
    suspension : SuspensionSet
        The spring/damper settings to verify ("initial", "linear optimum", ...).
    vehicle : Vehicle, optional
        The vehicle description (default: the shipped van).
    dt : float
        Physics step [s] (1e-3: 1 kHz).
    recorder : Recorder, optional
        Receives the header, the blocks as they are produced and the final record (record.Recorder).
    shorten : float, optional
        Factor [-], 0 < shorten <= 1, that shortens run-ins, holds and the number of speed steps (for tests);
        None = full.
    seed : int, optional
        Replaces the seed of a random road (combined scenario).
    entry_speed : float, optional
        Replaces the manoeuvre's entry speed [m/s] (see :func:`~fullcar_bullet.manoeuvres.with_entry_speed`).
    friction : float, optional
        Road friction scale lambda_mu [-] of the whole run, replacing the manoeuvre's (1 on flat ground).
    load_state : str, optional
        One of the vehicle file's load states ("empty", "half", "gvw" for the shipped van); None runs the
        vehicle in the state it is in (the shipped van loads in its design state, half payload).
    """
    m = load_manoeuvre(manoeuvre)
    if entry_speed is not None:
        m = with_entry_speed(m, entry_speed)
    if friction is not None and (isinstance(friction, bool) or not isinstance(friction, (int, float))
                                 or not (math.isfinite(friction) and friction > 0.0)):
        raise ValueError(f"friction must be a positive road friction scale, got {friction!r}")
    if not isinstance(suspension, SuspensionSet):
        raise ValueError(f"suspension must be a lumped.vehicle.SuspensionSet, got {type(suspension).__name__}")
    vehicle = (vehicle or load_vehicle()).with_load_state(load_state)
    shorten = _check_shorten(shorten)
    dt = check_dt(dt, vehicle, suspension.front_leg(vehicle), suspension.rear_leg(vehicle))
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise ValueError(f"seed must be an int or None, got {seed!r}")
    ctx = _Context(m, suspension, vehicle, float(dt), recorder, shorten, seed,
                   None if friction is None else float(friction))
    try:
        return RUNNERS[m.type](ctx)
    except BaseException as e:
        if ctx.session is None:
            ctx.start()
        ctx.session.abort(e)
        raise
