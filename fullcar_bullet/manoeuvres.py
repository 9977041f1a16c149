"""Manoeuvre data files: strict loading, and the ISO 3888 course layouts.

A manoeuvre is a small TOML file with a ``type`` tag (``double_lane_change``, ``fishhook``,
``combined``, ``steady_state_circle``, ``sine_with_dwell``, ``ride``); the shipped ones are in
``fullcar_bullet/data/manoeuvres/``. Every table has a fixed set of keys with types, units (in the key
name) and ranges (one pydantic model per table, :data:`ManoeuvreFile`); unknown keys, missing required keys
and out-of-range values raise :class:`lumped.errors.DataFileError` naming the key and the file. Each file
carries an ``interpretations`` list stating how it reads the standard.

Course layouts (standards.md D; b = the vehicle's overall width, y to the left, x along the course from
the first gate):

* ISO 3888-1 double lane change: lane 1 (0-15 m) 1.1 b + 0.25 wide, lane change (15-45 m), lane 3
  (45-70 m) 1.2 b + 0.25 wide, lane change (70-95 m), lane 5 (95-125 m, sections 5 and 6) 1.3 b + 0.25
  wide. Lanes 1 and 5 share their right-hand boundary. Lateral offset (``course.offset_reading``):
  "edge_to_edge" (the default) puts the right-hand boundary of lane 3 3.5 m to the left of the right-hand
  boundary of lane 1, so the cone rows of one side are 3.5 m apart and the lane centres 3.5 + 0.05 b m.
  That is the reading of MathWorks' Simscape Vehicle Templates (``sm_car_trajectory_double_lane_change_
  iso3888.m``: the cone sets 3.5 m apart, ``cone_set_lat_separation = 3.5``, lanes of equal width) and of
  ChaoHuang90/newpath (``define_manoeuvre2711.m``, case ISO38881: the span from lane 1's right edge to lane
  3's left edge is w3 + 3.5). "chrono" is the reading of Project Chrono's ISO3888_Helper
  (demo_VEH_HMMWV_DoubleLaneChange: lane 3 centred w3/2 + 3.5 m left of lane 1's centre, so its right edge is
  3.5 m from lane 1's centre line, 0.55 b + 0.125 m further left). The standard's own figure could not be
  consulted; two of the three public implementations agree on the default.
* ISO 3888-2 obstacle avoidance: lane 1 (0-12 m) 1.1 b + 0.25, change (12-25.5 m), lane 3 (25.5-36.5 m)
  b + 1, change (36.5-49 m), lane 5 (49-61 m) max(1.3 b + 0.25, 3 m); a 1 m gap between the left edge of
  lane 1 and the right edge of lane 3; lanes 1 and 5 share the right boundary.

Cones stand at the start, the middle and the end of every gated lane on both boundaries, with their bases
tangent to the boundary (outside the lane). Reference path: by default the smoothest line through the
gates (:meth:`Course.racing_line`: least bending energy with the body a margin inside every lane), as a
driver uses the lane widths; the lane-centre path of Chrono's demo (the cubic of its Bezier construction,
y = y0 + (y1 - y0)(3u^2 - 2u^3)) is available but asks for 12-16 m/s^2 at the ends of the lane changes
at 80 km/h (its curvature jumps to 6 dy / L^2 there), more than a tyre gives. A cone counts as hit when
the body outline -- the plan-view rectangle of the overall length and width about the axles
(:func:`body_outline`), turned by the body's yaw -- crosses the lane boundary within that cone's share of
the boundary (half-way to its neighbours): the simulation stand-in for a displaced cone. The body is wider
than the track over the tyre edges (by 35-45 mm on each side for the shipped van), so the tyre corners
that Chrono's demo tests would let a body that touches a cone pass.
"""

from __future__ import annotations

import functools
import math
import operator
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, TypeAdapter, create_model

from fullcar_bullet.driver import Path as RefPath
from lumped.errors import DataFileError, read_toml
from lumped.excitation.road_files import ROAD_TABLES
from lumped.schema import StrictModel, integer, number, unset, validate

MANOEUVRE_TYPES = ("double_lane_change", "fishhook", "combined", "steady_state_circle", "sine_with_dwell", "ride")
LAYOUTS = ("iso3888_1", "iso3888_2")
OFFSET_READINGS = ("edge_to_edge", "chrono")  # ISO 3888-1 lane-3 offset (module docstring)
# Plan-view body outline: the overall length minus the wheelbase is split equally between the front and rear
# overhangs, as the drawn body box of the full car (fullcar_bullet.model) is; no overhang figure of the van is
# public. An error d in the split moves a corner sideways by only d sin(yaw), yaw < 0.1 rad in a lane change.
FRONT_OVERHANG_SHARE = 0.5
MPH = 0.44704  # m/s per mph
KMH = 1.0 / 3.6  # m/s per km/h

# ------------------------------------------------------------------------------------------------------
# The files' schema: one model per table (units in the key names), one file model per manoeuvre type.

_NonEmpty = Field(min_length=1)


class DriverTable(StrictModel):
    preview_time_s: number(0.05, 3.0) = 0.6
    min_preview_m: number(1.0, 50.0) = 6.0
    feedforward_time_s: number(0.0, 1.0) = 0.2


class SimulationTable(StrictModel):
    sample_dt_s: number(1e-3, 0.05) = 0.01
    rays_per_wheel: integer(1, 15) = 1


class CourseTable(StrictModel):
    layout: Literal[LAYOUTS]
    run_in_m: number(10.0, 2000.0) = 60.0
    run_out_m: number(5.0, 2000.0) = 40.0
    cone_base_diameter_m: number(0.05, 1.0) = 0.3
    path: Literal["racing_line", "lane_centres"] = "racing_line"
    path_margin_m: number(0.0, 1.0) = 0.15
    offset_reading: Literal[OFFSET_READINGS] = "edge_to_edge"


class DlcSpeedTable(StrictModel):
    entry_kmh: number(5.0, 200.0)
    mode: Literal["hold", "coast"]


class _SteerCharacterisation(StrictModel):
    handwheel_rate_dps: number(0.5, 200.0)
    max_handwheel_deg: number(10.0, 1000.0)
    fit_ay_min_g: number(0.0, 1.0)
    fit_ay_max_g: number(0.05, 1.5)
    target_ay_g: number(0.05, 1.0)
    stop_ay_g: number(0.05, 1.5)
    directions: Annotated[list[Literal["left", "right"]], _NonEmpty]
    run_in_s: number(0.5, 30.0) = 2.0


class SisTable(_SteerCharacterisation):
    """Slowly increasing steer, which finds the handwheel angle of the fishhook's steering scalar."""

    speed_mph: number(5.0, 100.0)


class SwdSisTable(_SteerCharacterisation):
    """Slowly increasing steer at 80 km/h, which finds the sine with dwell's A (FMVSS 126 gives km/h)."""

    speed_kmh: number(5.0, 200.0)


class FishhookTable(StrictModel):
    steering_scalar: number(0.5, 20.0)
    handwheel_rate_dps: number(10.0, 3000.0)
    roll_rate_threshold_dps: number(0.0, 50.0)
    max_dwell_s: number(0.05, 5.0)
    hold_s: number(0.1, 20.0)
    return_s: number(0.1, 20.0)
    end_s: number(0.0, 20.0) = 1.0
    entry_speeds_mph: Annotated[list[number(5.0, 100.0)], _NonEmpty]
    sequences: Annotated[list[Literal["left_right", "right_left"]], _NonEmpty]
    run_in_s: number(0.5, 30.0) = 2.0
    two_wheel_lift_in: number(0.0, 20.0)
    loss_of_control_sideslip_deg: number(1.0, 90.0) = 10.0


class SineWithDwellTable(StrictModel):
    entry_kmh: number(5.0, 200.0)
    frequency_hz: number(0.1, 5.0)
    dwell_s: number(0.0, 5.0)
    first_scalar: number(0.1, 20.0)
    scalar_step: number(0.05, 10.0)
    last_scalar: number(0.1, 30.0)
    final_min_deg: number(0.0, 1000.0)
    final_max_deg: number(1.0, 1000.0)
    directions: Annotated[list[Literal["left", "right"]], _NonEmpty]
    run_in_s: number(0.5, 30.0) = 2.0
    after_s: number(1.75, 20.0) = 2.0
    displacement_min_m: number(0.0, 10.0)


class CombinedCourseTable(CourseTable):
    gap_m: number(0.0, 1000.0) = 30.0


class CombinedSpeedTable(StrictModel):
    entry_kmh: number(5.0, 200.0)


class StopTable(StrictModel):
    deceleration_mps2: number(0.5, 9.0)
    standstill_s: number(0.5, 30.0)
    gap_m: number(0.0, 500.0) = 10.0


class CombinedSimulationTable(SimulationTable):
    road_dx_m: number(0.01, 0.5) = 0.05
    road_dy_m: number(0.05, 2.0) = 0.25


class CircleTable(StrictModel):
    radius_m: number(10.0, 1000.0)
    direction: Literal["left", "right"]
    lateral_accelerations_mps2: Annotated[list[number(0.05, 15.0)], _NonEmpty]
    settle_s: number(0.5, 60.0)
    measure_s: number(0.2, 60.0)
    fit_max_mps2: number(0.1, 15.0)
    max_lateral_error_m: number(0.1, 20.0) = 2.0
    limit_step_mps2: number(0.0, 2.0) = Field(0.0, description="after the fitted steps, further steps of this "
                                              "size [m/s^2] until the van cannot hold one (the limit); 0: none")
    limit_lateral_error_m: number(0.05, 20.0) = Field(1.0, description="a limit step is not held when the van "
                                                      "runs this far off the circle [m]")
    limit_sideslip_deg: number(1.0, 90.0) = Field(10.0, description="a step is not held (a spin) beyond this "
                                                  "body sideslip angle [deg]")


class _RoadPlacement(StrictModel):
    start_m: number(0.0, 1000.0) = 20.0
    friction: number(0.05, 2.0) = 1.0


# the road table of "combined" is a lumped.excitation road table plus where the road starts and its friction
_PLACEMENT = tuple(_RoadPlacement.model_fields)
_COMBINED_ROADS = tuple(
    create_model(f"Combined{table.__name__}", __base__=(table, _RoadPlacement),
                 __doc__=f"{table.__doc__} Placed at start_m [m] with the friction coefficient [-].")
    for table in ROAD_TABLES.values())
CombinedRoadTable = Annotated[functools.reduce(operator.or_, _COMBINED_ROADS), Field(discriminator="type")]


class _ManoeuvreFile(StrictModel):
    name: str = unset("default: the file name")
    description: str = ""
    interpretations: list[str] = Field(default_factory=list, description="how the file reads the standard")


class DoubleLaneChangeFile(_ManoeuvreFile):
    """ISO 3888-1 / -2 double lane change."""

    type: Literal["double_lane_change"]
    course: CourseTable
    speed: DlcSpeedTable
    driver: DriverTable = Field(default_factory=DriverTable)
    simulation: SimulationTable = Field(default_factory=SimulationTable)


class FishhookFile(_ManoeuvreFile):
    """NHTSA fishhook, its steering amplitude set by a slowly increasing steer."""

    type: Literal["fishhook"]
    sis: SisTable
    fishhook: FishhookTable
    driver: DriverTable = Field(default_factory=DriverTable, description="keeps the van straight in the run-ins")
    simulation: SimulationTable = Field(default_factory=SimulationTable)


class SineWithDwellFile(_ManoeuvreFile):
    """FMVSS 126 / UN ECE R140 sine with dwell, its amplitudes set by a slowly increasing steer."""

    type: Literal["sine_with_dwell"]
    sis: SwdSisTable
    sine_with_dwell: SineWithDwellTable
    driver: DriverTable = Field(default_factory=DriverTable, description="keeps the van straight in the run-ins")
    simulation: SimulationTable = Field(default_factory=SimulationTable)


class CombinedFile(_ManoeuvreFile):
    """The paper's combined scenario: irregular road, double lane change, braking to standstill."""

    type: Literal["combined"]
    road: CombinedRoadTable
    course: CombinedCourseTable
    speed: CombinedSpeedTable
    stop: StopTable
    driver: DriverTable = Field(default_factory=DriverTable)
    simulation: CombinedSimulationTable = Field(default_factory=CombinedSimulationTable)


class RideTable(StrictModel):
    """Straight-line ride over a road at constant speed, evaluated as the lumped cases are."""

    duration_s: number(1.0, 3600.0) = Field(description="time at the speed over the evaluated stretch of road, "
                                                        "from the road's start [s] (the lumped case's duration)")
    transient_cut_s: number(0.0, 600.0) = Field(3.0, description="start of the evaluated stretch [s] after the "
                                                "road's start (the lumped case's transient cut)")
    run_in_m: number(5.0, 1000.0) = Field(20.0, description="flat approach before the road [m]")


class RideSimulationTable(CombinedSimulationTable):
    sample_dt_s: number(1e-3, 0.05) = 0.002


class RideFile(_ManoeuvreFile):
    """Straight-line ride over a road (ISO 8608, the combined road, ...) at constant speed, for the ride at
    the seat and the cross-fidelity comparison with the lumped models."""

    type: Literal["ride"]
    road: CombinedRoadTable
    speed: CombinedSpeedTable
    ride: RideTable
    driver: DriverTable = Field(default_factory=DriverTable)
    simulation: RideSimulationTable = Field(default_factory=RideSimulationTable)


class SteadyStateCircleFile(_ManoeuvreFile):
    """ISO 4138 steady-state circular driving, constant radius."""

    type: Literal["steady_state_circle"]
    circle: CircleTable
    driver: DriverTable = Field(default_factory=DriverTable)
    simulation: SimulationTable = Field(default_factory=SimulationTable)


ManoeuvreFile = Annotated[DoubleLaneChangeFile | FishhookFile | CombinedFile | SteadyStateCircleFile
                          | SineWithDwellFile | RideFile, Field(discriminator="type")]
"""Schema of a manoeuvre file (one model per ``type``)."""
_MANOEUVRE = TypeAdapter(ManoeuvreFile)
_TOP = tuple(_ManoeuvreFile.model_fields) + ("type",)


@dataclass(frozen=True)
class Manoeuvre:
    """A validated manoeuvre: ``type``, ``name``, ``tables`` (table -> key -> value, SI units as named in
    the key), ``road`` (the lumped.excitation table of a combined run, or None) and the file it came from."""

    type: str
    name: str
    description: str
    interpretations: tuple[str, ...]
    tables: dict[str, dict[str, Any]]
    road: dict | None
    source: str

    def __getitem__(self, table: str) -> dict[str, Any]:
        return self.tables[table]

    def to_dict(self) -> dict:
        d = {"type": self.type, "name": self.name, "description": self.description,
             "interpretations": list(self.interpretations)}
        for k, t in self.tables.items():
            d[k] = dict(t)
        if self.road is not None:
            d["road"] = {**self.road, **self.tables.get("road", {})}
        return d


# where each manoeuvre type keeps its entry speed: table, key, unit [m/s per unit]; a list keeps one speed
ENTRY_SPEED_KEYS = {"double_lane_change": ("speed", "entry_kmh", KMH), "combined": ("speed", "entry_kmh", KMH),
                    "ride": ("speed", "entry_kmh", KMH),
                    "fishhook": ("fishhook", "entry_speeds_mph", MPH),
                    "sine_with_dwell": ("sine_with_dwell", "entry_kmh", KMH)}


def with_entry_speed(m: Manoeuvre, speed: float) -> Manoeuvre:
    """The manoeuvre entered at ``speed`` [m/s] instead of its own entry speed (a fishhook's speed series
    becomes this one speed; the slowly-increasing-steer characterisation keeps its standard speed). A
    steady-state circle has no entry speed (its speeds follow from the lateral accelerations)."""
    if m.type not in ENTRY_SPEED_KEYS:
        raise DataFileError(f"{m.source}: a {m.type} manoeuvre has no entry speed to replace")
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not (math.isfinite(speed) and speed > 0.0):
        raise ValueError(f"entry speed must be a positive speed in m/s, got {speed!r}")
    table, key, unit = ENTRY_SPEED_KEYS[m.type]
    value = speed / unit
    tables = {k: dict(t) for k, t in m.tables.items()}
    if m.type == "ride":  # the same stretch of road at the new speed
        ratio = tables[table][key] / value
        tables["ride"]["duration_s"] *= ratio
        tables["ride"]["transient_cut_s"] *= ratio
    tables[table][key] = (value,) if isinstance(tables[table][key], tuple) else value
    return replace(m, tables=tables)


def with_ride_road(m: Manoeuvre, road_class: str | None = None, seed: int | None = None) -> Manoeuvre:
    """The ride manoeuvre ``m`` with every ISO 8608 part of its road set to ``road_class`` ("A" ... "H") and/or every
    seed to ``seed`` (None keeps the file's)."""
    if m.type != "ride":
        raise DataFileError(f"{m.source}: only a ride manoeuvre takes a road class or seed, this is {m.type}")
    from lumped.excitation.iso8608 import ISO8608_CLASSES

    if road_class is not None and road_class not in ISO8608_CLASSES:
        raise ValueError(f"unknown ISO 8608 road class {road_class!r}; use one of {', '.join(ISO8608_CLASSES)}")

    def change(t: dict) -> dict:
        t = dict(t)
        if t.get("type") == "iso8608" and road_class is not None:
            t["road_class"] = road_class
        if seed is not None and "seed" in t:
            t["seed"] = int(seed)
        if "parts" in t:
            t["parts"] = [change(p) for p in t["parts"]]
        return t

    road = change(m.road)
    if road == m.road:
        if road_class is not None and "iso8608" not in str(m.road):
            raise DataFileError(f"{m.source}: [road] has no ISO 8608 part whose class could be set")
    return replace(m, road=road)


def _fail(source: str, key: str, msg: str):
    raise DataFileError(f"{source}: [{key}] {msg}")


def _plain(value):
    return tuple(value) if isinstance(value, list) else value


def parse_manoeuvre(data: dict, source: str = "<dict>") -> Manoeuvre:
    """Validate a manoeuvre given as plain data (see the module docstring).

    ``data``: the manoeuvre as plain data (e.g. a parsed TOML table); ``source``: its name for error messages.
    """
    if not isinstance(data, dict):
        raise DataFileError(f"{source}: a manoeuvre must be a table, got {type(data).__name__}")
    m = validate(_MANOEUVRE, data, source)
    tables: dict[str, dict] = {}
    for tname in type(m).model_fields:
        if tname in _TOP:
            continue
        t = getattr(m, tname)
        keys = _PLACEMENT if tname == "road" else type(t).model_fields
        tables[tname] = {k: _plain(getattr(t, k)) for k in keys}
    if m.type in ("fishhook", "sine_with_dwell"):
        sis = m.sis
        if not sis.fit_ay_min_g < sis.target_ay_g <= sis.fit_ay_max_g < sis.stop_ay_g:
            _fail(source, "sis", "need fit_ay_min_g < target_ay_g <= fit_ay_max_g < stop_ay_g")
    if m.type == "sine_with_dwell":
        swd = m.sine_with_dwell
        if not swd.first_scalar <= swd.last_scalar:
            _fail(source, "sine_with_dwell", "need first_scalar <= last_scalar")
        if not swd.final_min_deg <= swd.final_max_deg:
            _fail(source, "sine_with_dwell", "need final_min_deg <= final_max_deg")
    if m.type in ("double_lane_change", "combined") and m.course.layout != "iso3888_1" \
            and m.course.offset_reading != "edge_to_edge":
        _fail(source, "course.offset_reading", "applies to the iso3888_1 layout only (ISO 3888-2 states its "
                                               "1 m gap explicitly)")
    if m.type == "steady_state_circle":
        acc = m.circle.lateral_accelerations_mps2
        if acc != sorted(set(acc)):
            _fail(source, "circle.lateral_accelerations_mps2", "must be strictly increasing")
        if sum(a <= m.circle.fit_max_mps2 for a in acc) < 3:
            _fail(source, "circle.fit_max_mps2", "at least 3 steps must lie in the fitted (linear) range")
    road = None
    if m.type == "ride" and m.ride.transient_cut_s >= m.ride.duration_s:
        _fail(source, "ride.transient_cut_s", "must be shorter than ride.duration_s")
    if m.type in ("combined", "ride"):
        from lumped.excitation import road_from_dict

        road = {k: v for k, v in data["road"].items() if k not in _PLACEMENT}
        try:
            road_from_dict(road)  # the constructors' checks now; built at run time with the vehicle's track
        except ValueError as e:
            if "track_width" not in str(e):
                _fail(source, "road", str(e))
    name = m.name if m.name is not None else Path(source).stem
    return Manoeuvre(type=m.type, name=name, description=m.description, interpretations=tuple(m.interpretations),
                     tables=tables, road=road, source=source)


def _data_dir() -> Path:
    return Path(str(resources.files("fullcar_bullet") / "data" / "manoeuvres"))


def list_manoeuvres() -> list[str]:
    """Names of the shipped manoeuvres."""
    return sorted(p.stem for p in _data_dir().glob("*.toml"))


def load_manoeuvre(name_or_path: str | Path | dict) -> Manoeuvre:
    """A shipped manoeuvre by name, a TOML file, or a dict; validated strictly.

    ``name_or_path``: a shipped manoeuvre's name, a TOML file's path, a dict, or a :class:`Manoeuvre` (returned
    as it is).
    """
    if isinstance(name_or_path, Manoeuvre):
        return name_or_path
    if isinstance(name_or_path, dict):
        return parse_manoeuvre(name_or_path)
    p = Path(name_or_path)
    if not p.suffix and not p.exists():
        shipped = _data_dir() / f"{p.name}.toml"
        if not shipped.is_file():
            raise DataFileError(f"unknown manoeuvre {str(name_or_path)!r}; shipped: {', '.join(list_manoeuvres())}")
        p = shipped
    return parse_manoeuvre(read_toml(p, "manoeuvre"), str(p))


# ------------------------------------------------------------------------------------------------------
# ISO 3888 courses

# Corners further than this [m] inside a lane's boundaries are inside it without clipping the outline's edges;
# the margin is far above the round-off of the clipping, so the quick answer is always the clipping's.
OUTLINE_INSIDE = 1e-9


@dataclass(frozen=True)
class Gate:
    """A gated lane from x0 to x1 [m] between boundaries y_right < y_left [m]; ``cones`` indexes the course's
    cone list as (right-side cone indices, left-side cone indices)."""

    x0: float
    x1: float
    y_right: float
    y_left: float
    cones_right: tuple[int, ...]
    cones_left: tuple[int, ...]

    @property
    def centre(self) -> float:
        return 0.5 * (self.y_right + self.y_left)


@dataclass(frozen=True, eq=False)
class Course:
    """Gates, cones (K, 2) [m] and the lane-centre reference path of an ISO 3888 course placed at x_start."""

    layout: str
    gates: tuple[Gate, ...]
    cones: np.ndarray
    x_start: float
    x_end: float

    def centre_line(self, x):
        """Lane-centre path y(x) [m] with dy/dx and d2y/dx2 (for :meth:`driver.Path.from_function`)."""
        x = np.asarray(x, float)
        y = np.full_like(x, self.gates[0].centre)
        d1 = np.zeros_like(x)
        d2 = np.zeros_like(x)
        for a, b in zip(self.gates[:-1], self.gates[1:]):
            length = b.x0 - a.x1
            u = (x - a.x1) / length
            inside = (u > 0.0) & (u < 1.0)
            dy = b.centre - a.centre
            y = np.where(u >= 1.0, b.centre, y)
            y = np.where(inside, a.centre + dy * (3 * u ** 2 - 2 * u ** 3), y)
            d1 = np.where(inside, dy * (6 * u - 6 * u ** 2) / length, d1)
            d2 = np.where(inside, dy * (6 - 12 * u) / length ** 2, d2)
        return y, d1, d2

    def path(self, x0: float, x1: float) -> RefPath:
        """The lane-centre path (Chrono's reference) from x0 to x1 [m]."""
        return RefPath.from_function(self.centre_line, x0, x1)

    def racing_line(self, x0: float, x1: float, half_width: float, margin: float, ahead: float = 0.0,
                    behind: float = 0.0, spacing: float = 1.0) -> RefPath:
        """The smoothest CG path through the gates: minimum bending energy (integral of y''^2) subject to
        the CG staying ``half_width + margin`` [m] inside every gated lane's boundaries while either axle is
        in the lane (the front axle is ``ahead`` [m] of the CG, the rear axle ``behind`` [m]; a narrow
        corridor that long keeps the heading, and with it the axles' sideways offset, small). The first
        lane's corridor extends back to x0, the last one's forward to x1 [m], so the path runs straight
        before and after the course. A box-constrained QP (projected Newton); the result is interpolated
        by a cubic spline, so its curvature is continuous.

        ``x0``, ``x1``: the path's ends along the course [m]; ``half_width``: half the vehicle's width [m];
        ``margin``: the clearance kept to the lane boundaries [m]; ``spacing``: distance between the QP's points
        along x [m].
        """
        from scipy.interpolate import CubicSpline

        n = int(math.ceil((x1 - x0) / spacing)) + 1
        x = np.linspace(x0, x1, n)
        h = x[1] - x[0]
        lb = np.full(n, -np.inf)
        ub = np.full(n, np.inf)
        inset = half_width + margin
        first, last = self.gates[0], self.gates[-1]
        for g in self.gates:
            lo = x0 if g is first else g.x0 - ahead
            hi = x1 if g is last else g.x1 + behind
            w = (x >= lo) & (x <= hi)
            if g.y_left - g.y_right <= 2.0 * inset:
                raise ValueError(f"lane {g.x0:.1f}-{g.x1:.1f} m is too narrow for the vehicle and margin")
            lb[w] = g.y_right + inset
            ub[w] = g.y_left - inset
        centre = self.centre_line(x)[0]
        reg = 1e-6  # a tiny pull to the lane centres makes the optimum unique (D2 has a null space)
        y = _box_qp(_bending_hessian(n, h, reg), reg * centre, lb, ub, np.clip(centre, lb, ub))
        spline = CubicSpline(x, y)

        def f(xs):
            return spline(xs), spline(xs, 1), spline(xs, 2)

        return RefPath.from_function(f, x0, x1)

    def outline_hits(self, corners) -> set[int]:
        """Indices of the cones whose share of a lane boundary the closed polygon ``corners`` ((K, 2) [m], in
        order around it; the body outline) crosses. Every edge is clipped to each gated lane; y varies
        linearly along an edge, so the part of it beyond a boundary is an interval, and every cone whose
        share (half-way to its neighbours) overlaps that interval counts."""
        pts = np.asarray(corners, float).tolist()
        hit: set[int] = set()
        xs, ys = [p[0] for p in pts], [p[1] for p in pts]
        x_lo, x_hi, y_lo, y_hi = min(xs), max(xs), min(ys), max(ys)
        # the usual case, first: every corner, and so the whole outline, well inside each lane it overlaps
        if all(g.x1 < x_lo or g.x0 > x_hi or (g.y_right + OUTLINE_INSIDE < y_lo and y_hi < g.y_left - OUTLINE_INSIDE)
               for g in self.gates):
            return hit
        for (xa, ya), (xb, yb) in zip(pts, pts[1:] + pts[:1]):
            if xb < xa:
                xa, ya, xb, yb = xb, yb, xa, ya
            for g in self.gates:
                lo, hi = max(xa, g.x0), min(xb, g.x1)
                if lo > hi:
                    continue
                slope = 0.0 if xb == xa else (yb - ya) / (xb - xa)
                y_lo, y_hi = (ya, yb) if xb == xa else (ya + slope * (lo - xa), ya + slope * (hi - xa))
                for boundary, side, cones in ((g.y_left, 1.0, g.cones_left), (g.y_right, -1.0, g.cones_right)):
                    d_lo, d_hi = side * (y_lo - boundary), side * (y_hi - boundary)  # > 0: outside the lane
                    if d_lo <= 0.0 and d_hi <= 0.0:
                        continue
                    u0 = lo if d_lo > 0.0 else lo + (hi - lo) * d_lo / (d_lo - d_hi)
                    u1 = hi if d_hi > 0.0 else lo + (hi - lo) * d_lo / (d_lo - d_hi)
                    k0, k1 = sorted((self._nearest(cones, u0), self._nearest(cones, u1)),
                                    key=lambda k: self.cones[k, 0])
                    hit.update(k for k in cones if self.cones[k0, 0] <= self.cones[k, 0] <= self.cones[k1, 0])
        return hit

    def _nearest(self, cones: tuple[int, ...], px: float) -> int:
        return min(cones, key=lambda k: abs(self.cones[k, 0] - px))


def _bending_hessian(n: int, h: float, reg: float) -> np.ndarray:
    """D2^T D2 + reg I, D2 the (n - 2, n) second-difference matrix (1, -2, 1) / h^2 on a grid of spacing ``h``
    [m]: a pentadiagonal matrix, as its diagonals (3, n): row k holds H[i, i + k] (zero-padded at the end).
    ``n``: the number of grid points; ``reg``: the diagonal term [1/m^4]."""
    d = np.zeros((3, n))
    w = 1.0 / h ** 4
    for k, c in enumerate((1.0, -2.0, 1.0)):  # row r of D2 has c_k at column r + k
        for l, e in enumerate((1.0, -2.0, 1.0)):
            if l >= k:  # H[r + k, r + l] += c_k c_l for each of the n - 2 rows r
                d[l - k, k:k + n - 2] += w * c * e
    d[0] += reg
    return d


def _band_dot(band, v):
    """The symmetric pentadiagonal matrix of diagonals ``band`` (:func:`_bending_hessian`) times ``v``."""
    out = band[0] * v
    out[:-1] += band[1, :-1] * v[1:]
    out[1:] += band[1, :-1] * v[:-1]
    out[:-2] += band[2, :-2] * v[2:]
    out[2:] += band[2, :-2] * v[:-2]
    return out


def _free_band(band, free):
    """The rows and columns ``free`` (indices, increasing) of the pentadiagonal matrix ``band``, in the upper
    banded form of scipy.linalg.solveh_banded: removing rows and columns of a band matrix leaves one of the
    same bandwidth, as two kept indices at most two apart in the new numbering were at most two apart in
    the old."""
    m = free.size
    ab = np.zeros((3, m))
    ab[2] = band[0, free]
    gap = np.diff(free)
    ab[1, 1:] = np.where(gap == 1, band[1, free[:-1]], np.where(gap == 2, band[2, free[:-1]], 0.0))
    ab[0, 2:] = np.where(free[2:] - free[:-2] == 2, band[2, free[:-2]], 0.0)
    return ab


def _box_qp(band, b, lb, ub, y, max_iter: int = 500):
    """min 1/2 y'Hy - b'y subject to lb <= y <= ub (H symmetric positive definite and pentadiagonal, given as
    its diagonals ``band``, :func:`_bending_hessian`): projected Newton with an Armijo search along the
    projection arc (Bertsekas 1982), each Newton step a banded Cholesky solve on the free variables. Ends
    when the iterate stops moving."""
    from scipy.linalg import solveh_banded

    def f(v):
        return 0.5 * v @ _band_dot(band, v) - b @ v

    for _ in range(max_iter):
        g = _band_dot(band, y) - b
        active = ((y <= lb + 1e-12) & (g > 0.0)) | ((y >= ub - 1e-12) & (g < 0.0))
        free = np.flatnonzero(~active)
        d = np.zeros_like(y)
        d[free] = solveh_banded(_free_band(band, free), -g[free], check_finite=False)
        t, f0 = 1.0, f(y)
        while True:
            y_new = np.clip(y + t * d, lb, ub)
            if f(y_new) <= f0 + 1e-4 * (g @ (y_new - y)) or t < 1e-10:
                break
            t *= 0.5
        if np.max(np.abs(y_new - y)) < 1e-12:
            return y_new
        y = y_new
    raise RuntimeError("racing line: the box-constrained QP did not converge")


def iso3888_course(layout: str, vehicle_width: float, x_start: float, cone_base_diameter: float,
                   offset_reading: str = "edge_to_edge") -> Course:
    """The course of ``layout`` for a vehicle of overall width ``vehicle_width`` b [m], first gate at
    ``x_start`` [m], lane 1 centred on y = 0 (see the module docstring for the layouts). ``offset_reading``
    places ISO 3888-1's lane 3: "edge_to_edge" (its right boundary 3.5 m left of lane 1's right boundary)
    or "chrono" (its right boundary 3.5 m left of lane 1's centre line, 0.55 b + 0.125 m further).

    ``layout``: "iso3888_1" or "iso3888_2"; ``cone_base_diameter``: diameter of a cone's base [m]: each cone
    stands outside its lane boundary, its centre half a diameter away.
    """
    b = vehicle_width
    if offset_reading not in OFFSET_READINGS:
        raise ValueError(f"unknown offset reading {offset_reading!r}; use one of {OFFSET_READINGS}")
    if layout == "iso3888_1":
        w1, w3, w5 = 1.1 * b + 0.25, 1.2 * b + 0.25, 1.3 * b + 0.25
        spans = ((0.0, 15.0), (45.0, 70.0), (95.0, 125.0))
        r1 = -0.5 * w1
        r3 = (r1 if offset_reading == "edge_to_edge" else 0.0) + 3.5
        lanes = ((r1, r1 + w1), (r3, r3 + w3), (r1, r1 + w5))
    elif layout == "iso3888_2":
        if offset_reading != "edge_to_edge":
            raise ValueError("the offset reading applies to the iso3888_1 layout only")
        w1, w3, w5 = 1.1 * b + 0.25, b + 1.0, max(1.3 * b + 0.25, 3.0)
        spans = ((0.0, 12.0), (25.5, 36.5), (49.0, 61.0))
        r1 = -0.5 * w1
        r3 = 0.5 * w1 + 1.0
        lanes = ((r1, r1 + w1), (r3, r3 + w3), (r1, r1 + w5))
    else:
        raise ValueError(f"unknown course layout {layout!r}; use one of {LAYOUTS}")
    rc = 0.5 * cone_base_diameter
    cones: list[tuple[float, float]] = []
    gates = []
    for (x0, x1), (yr, yl) in zip(spans, lanes):
        xs = (x_start + x0, x_start + 0.5 * (x0 + x1), x_start + x1)
        right = []
        left = []
        for x in xs:
            right.append(len(cones))
            cones.append((x, yr - rc))
            left.append(len(cones))
            cones.append((x, yl + rc))
        gates.append(Gate(x_start + x0, x_start + x1, yr, yl, tuple(right), tuple(left)))
    return Course(layout, tuple(gates), np.array(cones), x_start, x_start + spans[-1][1])


def body_outline(front_axle_x: float, wheelbase: float, overall_length: float, overall_width: float
                 ) -> tuple[float, float, float]:
    """The body's plan-view rectangle in its own frame: (x_front, x_rear, half_width) [m] about the CG, from
    the front axle ``front_axle_x`` [m] ahead of the CG, the ``wheelbase`` [m], the ``overall_length`` [m] and the
    ``overall_width`` [m]; the overhangs split the length beyond the wheelbase by FRONT_OVERHANG_SHARE."""
    overhang = overall_length - wheelbase
    if overhang < 0.0:
        raise ValueError(f"overall length {overall_length} m is shorter than the wheelbase {wheelbase} m")
    return (front_axle_x + FRONT_OVERHANG_SHARE * overhang,
            front_axle_x - wheelbase - (1.0 - FRONT_OVERHANG_SHARE) * overhang, 0.5 * overall_width)


def outline_corners(x: float, y: float, yaw: float, outline: tuple[float, float, float]) -> np.ndarray:
    """The four corners (4, 2) [m] of the body rectangle ``outline`` (see :func:`body_outline`) at CG position
    (x, y) [m] and yaw [rad], in order around the rectangle (front left, front right, rear right, rear left)."""
    xf, xr, hw = outline
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([(x + c * u - s * v, y + s * u + c * v) for u, v in ((xf, hw), (xf, -hw), (xr, -hw), (xr, hw))])
