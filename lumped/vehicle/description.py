"""The one vehicle description, loaded strictly from TOML into frozen dataclasses.

Every numeric entry of the file is ``{ value = ..., unit = "...", source = "..." }``; the file's schema
(:class:`VehicleFile`, one model per table, see :mod:`lumped.schema`) checks the unit against the unit
expected for that key, checks the value's range, and rejects unknown and missing keys, naming the key and
the file; its JSON Schema ships as ``lumped/data/schemas/vehicle.schema.json``. Characteristic entries
(``type = "linear" | "table" | "exp_fit"``) become characteristic objects from
:mod:`lumped.vehicle.characteristics`, so the quarter car, the half car and the PyBullet car all use the
same force laws.

Load states are part of the description: ``[mass]`` is the empty van (kerb mass and driver), ``[cargo]``
the load floor, and each ``[load_states.NAME]`` adds a payload as a uniform box on that floor; the masses,
CG and inertias of every state follow from these by the parallel-axis theorem (:func:`state_masses`).
A :class:`Vehicle` is the van in one load state (``Vehicle.load_state``, ``Vehicle.with_load_state``);
its springs keep the design ride height of ``design_load_state`` whatever the state, so a heavier state
sits lower on its springs (``SuspensionLeg.static_travel`` of the state's static loads).

The loaded :class:`Vehicle` keeps the provenance string of every number in ``Vehicle.provenance``
(``"front.spring.rate" -> "estimate: ..."``) so results and recordings can carry it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Discriminator, Field, Tag

from lumped.errors import DataFileError, FitError, read_toml
from lumped.schema import NonEmptyStr, StrictModel, quantities, quantity, unset, validate
from lumped.vehicle.characteristics import (
    AntiRollBar,
    BumpStop,
    ExpDamper,
    Linear,
    ReboundStop,
    SuspensionLeg,
    Table,
    fit_exp_damper,
    read_curve,
    spring_deflection,
)
from lumped.vehicle.linearisation import DAMPER_METHODS, SPRING_METHODS, equivalent_damping, equivalent_rate
from lumped.vehicle.tir import TyreProperties, read_tir

GRAVITY = 9.81  # m/s^2, standard value used throughout the project
SCHEMA = "suspopt.vehicle/1"

@dataclass(frozen=True)
class Geometry:
    """Lengths [m]. Tracks are wheel-centre distances; rear spring/damper tracks are their seat spacings."""

    wheelbase: float
    overall_width: float
    overall_length: float
    body_height: float
    track_front: float
    track_rear: float
    rear_spring_track: float
    rear_damper_track: float
    roll_centre_height_front: float
    roll_centre_height_rear: float


@dataclass(frozen=True)
class Masses:
    """Masses [kg], CG heights [m] and inertias [kg m^2] of one load state (:func:`state_masses`). The sprung
    quantities are about the sprung-mass CG, heights above the ground at the design ride height."""

    front_axle_load: float
    rear_axle_load: float
    unsprung_front_corner: float
    unsprung_rear_axle: float
    sprung_cg_height: float
    sprung_roll_inertia: float
    sprung_pitch_inertia: float
    sprung_yaw_inertia: float
    rear_axle_roll_inertia: float
    wheel_spin_inertia: float
    wheel_mass: float  # kg, one wheel with tyre (part of the unsprung masses above)
    cg_height: float  # m, whole-vehicle CG above the ground
    payload: float  # kg, cargo on the load floor (0 for the empty van)

    @property
    def total(self) -> float:
        """Total vehicle mass [kg]."""
        return self.front_axle_load + self.rear_axle_load

    @property
    def sprung_front(self) -> float:
        """Sprung mass carried by the front axle [kg] (both corners)."""
        return self.front_axle_load - 2.0 * self.unsprung_front_corner

    @property
    def sprung_front_corner(self) -> float:
        """Sprung mass of one front quarter car [kg]."""
        return 0.5 * self.sprung_front

    @property
    def sprung_rear(self) -> float:
        """Sprung mass carried by the rear axle [kg]."""
        return self.rear_axle_load - self.unsprung_rear_axle

    @property
    def sprung(self) -> float:
        """Total sprung mass [kg]."""
        return self.sprung_front + self.sprung_rear


@dataclass(frozen=True)
class EmptyVan:
    """The ``[mass]`` table: the empty van (kerb mass plus driver) as a whole, and its unsprung parts.

    Axle loads [kg], whole-vehicle CG height [m] and whole-vehicle inertias about that CG [kg m^2]; the
    unsprung masses [kg] and inertias [kg m^2] as in :class:`Masses`."""

    front_axle_load: float
    rear_axle_load: float
    cg_height: float
    roll_inertia: float
    pitch_inertia: float
    yaw_inertia: float
    unsprung_front_corner: float
    unsprung_rear_axle: float
    rear_axle_roll_inertia: float
    wheel_spin_inertia: float
    wheel_mass: float


@dataclass(frozen=True)
class Cargo:
    """The load floor [m]: ``floor_rear_overhang`` is its rear edge behind the rear axle, ``floor_height``
    its height above the ground; a payload is a box of uniform ``density`` [kg/m^3] covering the floor."""

    floor_length: float
    floor_width: float
    floor_height: float
    floor_rear_overhang: float
    density: float

    def box(self, payload: float, wheelbase: float) -> tuple[float, float, float]:
        """(height [m], x [m] behind the front axle, z [m] above the ground) of the box of ``payload`` [kg].

        ``wheelbase``: wheelbase of the van [m].
        """
        height = payload / (self.density * self.floor_length * self.floor_width)
        return height, wheelbase + self.floor_rear_overhang - 0.5 * self.floor_length, self.floor_height + 0.5 * height


@dataclass(frozen=True)
class LoadState:
    """A load state: ``payload`` [kg] of cargo on the load floor of the empty van, and what it stands for."""

    name: str
    description: str
    payload: float


def state_masses(empty: EmptyVan, cargo: Cargo, geometry: Geometry, tyre_radius: float, tyre_stiffness: float,
                 payload: float) -> Masses:
    """The masses of the empty van plus ``payload`` [kg] of cargo (:meth:`Cargo.box`).

    The empty van's sprung mass is what remains of the whole van without its unsprung parts: the front
    corners (at the front axle, +-track_front/2, wheel-centre height) and the rear axle (at the rear axle,
    on the centre line), with the wheels' own inertias (spin inertia, half of it about a diameter) and the
    rear axle's roll inertia (also taken as its yaw inertia: a beam across the van). Its CG and inertias
    follow by the parallel-axis theorem; the payload box (inertias m (b^2 + c^2) / 12 about its centre) is
    then added to the sprung mass the same way, and its weight shared between the axles by its position.
    Heights are those of the design ride height; the wheel centres sit at the unloaded radius less the
    static tyre deflection of the empty van.

    ``empty``: the empty van's masses and CG; ``cargo``: where the payload sits; ``geometry``: the van's
    geometry; ``tyre_radius``: unloaded tyre radius [m]; ``tyre_stiffness``: vertical tyre stiffness [N/m].
    """
    e, l = empty, geometry.wheelbase
    m = e.front_axle_load + e.rear_axle_load
    a = l * e.rear_axle_load / m  # whole-vehicle CG behind the front axle
    h = e.cg_height
    muf, mur = e.unsprung_front_corner, e.unsprung_rear_axle
    zf = tyre_radius - 0.5 * e.front_axle_load * GRAVITY / tyre_stiffness
    zr = tyre_radius - 0.5 * e.rear_axle_load * GRAVITY / tyre_stiffness
    yf = 0.5 * geometry.track_front
    spin, diam = e.wheel_spin_inertia, 0.5 * e.wheel_spin_inertia
    ms = m - 2.0 * muf - mur
    xs = (m * a - mur * l) / ms
    zs = (m * h - 2.0 * muf * zf - mur * zr) / ms
    # unsprung parts about the whole-vehicle CG
    ux = 2.0 * (diam + muf * (yf ** 2 + (zf - h) ** 2)) + e.rear_axle_roll_inertia + mur * (zr - h) ** 2
    uy = 2.0 * (spin + muf * (a ** 2 + (zf - h) ** 2)) + mur * ((l - a) ** 2 + (zr - h) ** 2)
    uz = 2.0 * (diam + muf * (a ** 2 + yf ** 2)) + e.rear_axle_roll_inertia + mur * (l - a) ** 2
    ixx = e.roll_inertia - ms * (zs - h) ** 2 - ux
    iyy = e.pitch_inertia - ms * ((xs - a) ** 2 + (zs - h) ** 2) - uy
    izz = e.yaw_inertia - ms * (xs - a) ** 2 - uz
    front, rear = e.front_axle_load, e.rear_axle_load
    mp = payload
    if mp > 0.0:
        hp, xp, zp = cargo.box(mp, l)
        lp, wp = cargo.floor_length, cargo.floor_width
        ms2 = ms + mp
        xs2, zs2 = (ms * xs + mp * xp) / ms2, (ms * zs + mp * zp) / ms2
        ixx += ms * (zs - zs2) ** 2 + mp * ((wp ** 2 + hp ** 2) / 12.0 + (zp - zs2) ** 2)
        iyy += ms * ((xs - xs2) ** 2 + (zs - zs2) ** 2) + mp * ((lp ** 2 + hp ** 2) / 12.0 + (xp - xs2) ** 2
                                                               + (zp - zs2) ** 2)
        izz += ms * (xs - xs2) ** 2 + mp * ((lp ** 2 + wp ** 2) / 12.0 + (xp - xs2) ** 2)
        front += mp * (l - xp) / l
        rear += mp * xp / l
        h = (m * h + mp * zp) / (m + mp)
        zs = zs2
    return Masses(front_axle_load=front, rear_axle_load=rear, unsprung_front_corner=muf, unsprung_rear_axle=mur,
                  sprung_cg_height=zs, sprung_roll_inertia=ixx, sprung_pitch_inertia=iyy, sprung_yaw_inertia=izz,
                  rear_axle_roll_inertia=e.rear_axle_roll_inertia, wheel_spin_inertia=spin, wheel_mass=e.wheel_mass,
                  cg_height=h, payload=mp)


@dataclass(frozen=True)
class Tyre:
    """Tyre size and radial properties (one tyre), and the Magic Formula data of the full car.

    ``magic_formula`` holds the coefficients of the ``.tir`` file named by ``[tyre] tir`` (``tir_file``);
    the force law uses them with this vehicle's ``unloaded_radius`` as R0 and ``nominal_load`` [N] as the
    effective nominal load F'z0 (in place of the file's FNOMIN x LFZO). ``low_speed_damping`` [N s/m] and
    ``low_speed_threshold`` [m/s] set the carcass damping blended in below the threshold speed so the tyre
    can hold the vehicle at standstill.
    """

    size: str
    unloaded_radius: float  # m
    width: float  # m
    vertical_stiffness: float  # N/m
    vertical_damping: float  # N s/m
    tir_file: str
    magic_formula: TyreProperties
    nominal_load: float  # N
    low_speed_damping: float  # N s/m
    low_speed_threshold: float  # m/s


@dataclass(frozen=True)
class AxleSuspension:
    """The characteristics of one axle: linear and nonlinear variants of spring and damper, stops, bar, and
    its roll steer [rad/rad] (steer per body roll angle, positive for understeer: see KinematicsTable).

    Front characteristics are wheel-referred; rear ones act at their seats on the axle.
    """

    spring: Linear | Table
    spring_nonlinear: Linear | Table
    damper: Linear | Table | ExpDamper
    damper_nonlinear: Linear | Table | ExpDamper
    bump_stop: BumpStop
    rebound_stop: ReboundStop
    anti_roll_bar: AntiRollBar
    roll_steer: float = 0.0

    def spring_variant(self, variant: str):
        """The axle's spring characteristic of ``variant`` (ValueError for another name).

        ``variant``: "linear" or "nonlinear".
        """
        return _variant(self.spring, self.spring_nonlinear, variant, "spring")

    def damper_variant(self, variant: str):
        """The axle's damper characteristic of ``variant`` (ValueError for another name).

        ``variant``: "linear" or "nonlinear".
        """
        return _variant(self.damper, self.damper_nonlinear, variant, "damper")


def _variant(linear, nonlinear, variant: str, what: str):
    if variant == "linear":
        return linear
    if variant == "nonlinear":
        return nonlinear
    raise ValueError(f"{what} variant must be 'linear' or 'nonlinear', got {variant!r}")


@dataclass(frozen=True)
class Steering:
    ratio: float  # handwheel angle / road-wheel angle [-]
    max_road_wheel_angle: float  # rad
    ackermann_fraction: float  # [-] 0 = parallel steer, 1 = ideal Ackermann inner/outer angles


@dataclass(frozen=True)
class Driveline:
    """Drive and brake layout of the full car."""

    driven_axle: str  # "front" or "rear"
    max_wheel_power: float  # W, at the driven wheels
    max_tractive_force: float  # N, at the driven wheels (low-gear limit)
    brake_balance_front: float  # [-] share of the brake force on the front axle
    max_brake_force: float  # N, all wheels together


@dataclass(frozen=True)
class Aero:
    drag_area: float  # m^2, drag coefficient x frontal area


@dataclass(frozen=True)
class Seat:
    """The driver's seat reference point (seat-surface accelerometer, ISO 2631-1 clause 5.3): ``x`` [m]
    behind the front axle line, ``y`` [m] left of the vehicle centre line, ``height`` [m] above the ground
    at the design ride height."""

    x: float
    y: float
    height: float


def seat_problem(seat: Seat, geometry: Geometry) -> str | None:
    """Why ``seat`` is not inside the body of ``geometry`` (None when it is): the body is the box of the
    overall length, width and body height, its overhangs split equally before the front and behind the
    rear axle (as the drawn body and the cone outline of the full car are)."""
    overhang = 0.5 * (geometry.overall_length - geometry.wheelbase)
    x0, x1 = -overhang, geometry.wheelbase + overhang
    half = 0.5 * geometry.overall_width
    if not x0 < seat.x < x1:
        return (f"x = {seat.x:g} m behind the front axle is outside the body (from {x0:.3f} m, the front "
                f"bumper, to {x1:.3f} m, the rear doors)")
    if not -half < seat.y < half:
        return f"y = {seat.y:g} m is outside the body's half width {half:.3f} m"
    if not 0.0 < seat.height < geometry.body_height:
        return f"height = {seat.height:g} m is outside the body (ground to the roof at {geometry.body_height:g} m)"
    return None


@dataclass(frozen=True)
class Vehicle:
    """The vehicle description in one load state (``load_state``; ``mass`` are its masses). Derived
    quantities used by several models are properties here, so that no model recomputes them its own way.
    :meth:`with_load_state` gives the same van in another state."""

    name: str
    geometry: Geometry
    mass: Masses
    tyre: Tyre
    front: AxleSuspension
    rear: AxleSuspension
    steering: Steering
    driveline: Driveline
    aero: Aero
    source_file: str
    seat: Seat
    provenance: dict[str, str] = field(compare=False, repr=False)
    raw: dict[str, Any] = field(compare=False, repr=False)
    load_state: str = "design"
    design_load_state: str = "design"
    load_states: dict[str, LoadState] = field(default_factory=dict, compare=False, repr=False)
    state_masses: dict[str, Masses] = field(default_factory=dict, compare=False, repr=False)
    empty: EmptyVan | None = field(default=None, compare=False, repr=False)
    cargo: Cargo | None = field(default=None, compare=False, repr=False)

    # --- load states --------------------------------------------------------------------------------
    def with_load_state(self, name: str | None) -> Vehicle:
        """The same van in load state ``name`` (None: this one). An unknown name is a ValueError that lists
        the states of the vehicle file."""
        if name is None or name == self.load_state:
            return self
        if name not in self.state_masses:
            raise ValueError(f"unknown load state {name!r} of {Path(self.source_file).name}; its states are "
                             f"{', '.join(self.state_masses)}")
        return replace(self, mass=self.state_masses[name], load_state=name)

    @property
    def design_mass(self) -> Masses:
        """The masses of the design load state, at which the springs' design ride height is defined."""
        return self.state_masses.get(self.design_load_state, self.mass)

    # --- static loads -------------------------------------------------------------------------------
    @property
    def front_spring_design_load(self) -> float:
        """Load on one front spring at the design ride height [N] (wheel-referred): the sprung weight of a
        front corner in the design load state, whatever this vehicle's state."""
        return self.design_mass.sprung_front_corner * GRAVITY

    @property
    def rear_spring_design_load(self) -> float:
        """Load on one rear spring seat at the design ride height [N]: half the rear sprung weight in the
        design load state."""
        return 0.5 * self.design_mass.sprung_rear * GRAVITY

    @property
    def front_spring_static_load(self) -> float:
        """Static load on one front spring in this load state [N] (wheel-referred)."""
        return self.mass.sprung_front_corner * GRAVITY

    @property
    def rear_spring_static_load(self) -> float:
        """Static load on one rear spring seat in this load state [N]."""
        return 0.5 * self.mass.sprung_rear * GRAVITY

    @property
    def sprung_cg_to_front_axle(self) -> float:
        """Longitudinal distance from the front axle to the sprung-mass CG [m], from the sprung axle loads."""
        return self.geometry.wheelbase * self.mass.sprung_rear / self.mass.sprung

    @property
    def cg_to_front_axle(self) -> float:
        """Longitudinal distance from the front axle to the whole-vehicle CG [m], from the axle loads."""
        return self.geometry.wheelbase * self.mass.rear_axle_load / self.mass.total

    @property
    def static_tyre_deflection_front(self) -> float:
        """Static radial deflection of a front tyre [m]."""
        return 0.5 * self.mass.front_axle_load * GRAVITY / self.tyre.vertical_stiffness

    @property
    def static_tyre_deflection_rear(self) -> float:
        """Static radial deflection of a rear tyre [m]."""
        return 0.5 * self.mass.rear_axle_load * GRAVITY / self.tyre.vertical_stiffness

    def tyre_contact_length(self, axle: str = "front") -> float:
        """Geometric contact-patch length [m] of a statically loaded tyre: the chord 2 sqrt(2 r d - d^2) of
        the unloaded radius r at the static deflection d. Used as the enveloping length of road inputs.

        ``axle``: "front" or "rear" (their static tyre deflections differ).
        """
        d = {"front": self.static_tyre_deflection_front, "rear": self.static_tyre_deflection_rear}.get(axle)
        if d is None:
            raise ValueError(f"axle must be 'front' or 'rear', got {axle!r}")
        r = self.tyre.unloaded_radius
        return 2.0 * math.sqrt(2.0 * r * d - d * d)

    # --- legs -----------------------------------------------------------------------------------------
    def front_leg(self, spring: str = "linear", damper: str = "linear") -> SuspensionLeg:
        """One front corner's leg, wheel-referred, with the design deflection set so the *base* spring
        carries the design load at zero travel.

        ``spring``, ``damper``: the characteristic variants, "linear" or "nonlinear".
        """
        return _leg(self.front, spring, damper, self.front_spring_design_load)

    def rear_leg(self, spring: str = "linear", damper: str = "linear") -> SuspensionLeg:
        """One side of the rear axle (spring seat), see :meth:`front_leg`.

        ``spring``, ``damper``: the characteristic variants, "linear" or "nonlinear".
        """
        return _leg(self.rear, spring, damper, self.rear_spring_design_load)


def _leg(axle: AxleSuspension, spring: str, damper: str, design_load: float) -> SuspensionLeg:
    sp = axle.spring_variant(spring)
    dp = axle.damper_variant(damper)
    design_deflection = spring_deflection(sp, design_load, what=f"{spring} spring")
    return SuspensionLeg(spring=sp, damper=dp, bump_stop=axle.bump_stop, rebound_stop=axle.rebound_stop,
                         design_deflection=design_deflection)


# ------------------------------------------------------------------------------------------------------
# The file's schema: one model per table. Ranges are physical sanity limits (inclusive).

_POS = (1e-9, math.inf)


class GeometryTable(StrictModel):
    wheelbase: quantity("m", 1.0, 6.0)
    overall_width: quantity("m", 1.0, 3.0)
    overall_length: quantity("m", 2.0, 10.0)
    body_height: quantity("m", 0.5, 4.0)
    track_front: quantity("m", 0.8, 2.5)
    track_rear: quantity("m", 0.8, 2.5)
    rear_spring_track: quantity("m", 0.3, 2.5)
    rear_damper_track: quantity("m", 0.3, 2.5)
    roll_centre_height_front: quantity("m", -0.5, 1.5)
    roll_centre_height_rear: quantity("m", -0.5, 1.5)


class MassTable(StrictModel):
    """The empty van (kerb mass plus driver) as a whole, and its unsprung parts."""

    front_axle_load: quantity("kg", 50.0, 20000.0)
    rear_axle_load: quantity("kg", 50.0, 20000.0)
    cg_height: quantity("m", 0.1, 3.0)
    roll_inertia: quantity("kg m^2", *_POS)
    pitch_inertia: quantity("kg m^2", *_POS)
    yaw_inertia: quantity("kg m^2", *_POS)
    unsprung_front_corner: quantity("kg", 1.0, 1000.0)
    unsprung_rear_axle: quantity("kg", 1.0, 2000.0)
    rear_axle_roll_inertia: quantity("kg m^2", *_POS)
    wheel_spin_inertia: quantity("kg m^2", *_POS)
    wheel_mass: quantity("kg", 1.0, 200.0)


class CargoTable(StrictModel):
    """The load floor; a payload is a uniform box covering it."""

    floor_length: quantity("m", 0.2, 10.0)
    floor_width: quantity("m", 0.2, 3.0)
    floor_height: quantity("m", 0.1, 2.0)
    floor_rear_overhang: quantity("m", -5.0, 5.0)
    density: quantity("kg/m^3", 10.0, 5000.0)


class LoadStateTable(StrictModel):
    """One load state: the cargo on the load floor of the empty van."""

    description: NonEmptyStr
    payload: quantity("kg", 0.0, 20000.0)


class TyreTable(StrictModel):
    size: str = Field(description="tyre size designation such as '195/65R15'")
    unloaded_radius: quantity("m", 0.1, 1.5)
    width: quantity("m", 0.05, 1.0)
    vertical_stiffness: quantity("N/m", 1e4, 1e7)
    vertical_damping: quantity("N s/m", 0.0, 1e5)
    tir: str = Field(description="MF tyre property file (.tir) relative to the vehicle file: the full car's "
                                 "force law (lumped.vehicle.tir)")
    nominal_load: quantity("N", 100.0, 1e5)
    low_speed_damping: quantity("N s/m", 0.0, 1e5)
    low_speed_threshold: quantity("m/s", 0.05, 10.0)


_CURVE = Field(description="CSV file (two columns) relative to the vehicle file")


class LinearSpringTable(StrictModel):
    type: Literal["linear"]
    rate: quantity("N/m", 0.0, 1e8)


class TableSpringTable(StrictModel):
    """A force-deflection curve file scaled to the vehicle."""

    type: Literal["table"]
    curve: str = _CURVE
    deflection_scale: quantity("m", 1e-6, 10.0)
    force_scale: quantity("N", 1e-6, 1e8)


class LinearDamperTable(StrictModel):
    type: Literal["linear"]
    coefficient: quantity("N s/m", 0.0, 1e8)


class EquivalentLinearSpringTable(StrictModel):
    """A linear spring derived from this axle's ``spring_nonlinear`` about the design ride height
    (lumped.vehicle.linearisation): "least_squares" over a Gaussian travel of r.m.s. ``travel_rms``, or
    "tangent" (the slope there, no r.m.s. needed)."""

    type: Literal["equivalent_linear"]
    method: Literal[SPRING_METHODS]
    travel_rms: quantity("m", 1e-5, 1.0) = unset("r.m.s. travel the road excites (least_squares)")


class EquivalentLinearDamperTable(StrictModel):
    """A linear damper derived from this axle's ``damper_nonlinear`` at the r.m.s. damper velocity the
    road excites (lumped.vehicle.linearisation): "least_squares" (equal mean dissipated power under a
    Gaussian velocity) or "energy_per_cycle" (equal energy per harmonic cycle of that r.m.s.)."""

    type: Literal["equivalent_linear"]
    method: Literal[DAMPER_METHODS]
    velocity_rms: quantity("m/s", 1e-4, 10.0)


class TableDamperTable(StrictModel):
    """A force-velocity curve file scaled to the vehicle, interpolated."""

    type: Literal["table"]
    curve: str = _CURVE
    velocity_scale: quantity("m/s", 1e-6, 10.0)
    force_scale: quantity("N", 1e-6, 1e8)


class ExpFitDamperTable(TableDamperTable):
    """A force-velocity curve file fitted by the paper's eq. 26."""

    type: Literal["exp_fit"]


SpringTable = Annotated[LinearSpringTable | TableSpringTable | EquivalentLinearSpringTable,
                        Field(discriminator="type")]
DamperTable = Annotated[LinearDamperTable | TableDamperTable | ExpFitDamperTable | EquivalentLinearDamperTable,
                        Field(discriminator="type")]


class LinearStopTable(StrictModel):
    clearance: quantity("m", 0.0, 1.0)
    rate: quantity("N/m", 0.0, 1e9)


class TableStopTable(StrictModel):
    clearance: quantity("m", 0.0, 1.0)
    curve: str = _CURVE
    deflection_scale: quantity("m", 1e-6, 1.0)
    force_scale: quantity("N", 1e-6, 1e8)


def _stop_kind(d) -> str:
    return "linear" if isinstance(d, dict) and "rate" in d else "table"


StopTable = Annotated[Annotated[LinearStopTable, Tag("linear")] | Annotated[TableStopTable, Tag("table")],
                      Discriminator(_stop_kind)]


class AntiRollBarTable(StrictModel):
    roll_stiffness: quantity("N m/rad", 0.0, 1e7)


class KinematicsTable(StrictModel):
    """Steer of the axle's wheels per body roll angle (roll steer), positive where it makes the van
    understeer: the rear axle yawed into the turn, the front wheels steered out of it."""

    roll_steer: quantity("rad/rad", -0.5, 0.5)


class AxleTable(StrictModel):
    spring: SpringTable
    spring_nonlinear: SpringTable
    damper: DamperTable
    damper_nonlinear: DamperTable
    bump_stop: StopTable
    rebound_stop: StopTable
    anti_roll_bar: AntiRollBarTable
    kinematics: KinematicsTable


class SteeringTable(StrictModel):
    ratio: quantity("-", 1.0, 50.0)
    max_road_wheel_angle: quantity("rad", 0.05, 1.2)
    ackermann_fraction: quantity("-", 0.0, 1.5)


class DrivelineTable(StrictModel):
    driven_axle: Literal["front", "rear"]
    max_wheel_power: quantity("W", 1e3, 1e6)
    max_tractive_force: quantity("N", 100.0, 1e5)
    brake_balance_front: quantity("-", 0.0, 1.0)
    max_brake_force: quantity("N", 100.0, 1e5)


class AeroTable(StrictModel):
    drag_area: quantity("m^2", 0.0, 20.0)


class SeatTable(StrictModel):
    """The driver's seat reference point, where the ride at the seat is evaluated (ISO 2631-1)."""

    x_behind_front_axle: quantity("m", -5.0, 15.0)
    y_left: quantity("m", -2.0, 2.0)
    height: quantity("m", 0.0, 4.0)


class VehicleFile(StrictModel):
    """A vehicle description file (``suspopt.vehicle/1``)."""

    schema_: Literal[SCHEMA] = Field(alias="schema")
    name: str
    design_load_state: NonEmptyStr = Field(description="the load state at which the springs carry their "
                                                       "design loads (the design ride height)")
    geometry: GeometryTable
    mass: MassTable
    cargo: CargoTable
    load_states: Annotated[dict[NonEmptyStr, LoadStateTable], Field(min_length=1)]
    tyre: TyreTable
    front: AxleTable
    rear: AxleTable
    steering: SteeringTable
    driveline: DrivelineTable
    aero: AeroTable
    seat: SeatTable


def _values(table: StrictModel) -> dict[str, float]:
    """The values of a table of quantities, by field name (lower case, as the dataclasses spell them)."""
    return {name.lower(): getattr(table, name).value for name in type(table).model_fields}


# ------------------------------------------------------------------------------------------------------
# Loading

class _Builder:
    """Turns the validated tables into characteristic objects (curve files are read relative to the
    vehicle file); errors name the file and the table."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, key: str, msg: str):
        raise DataFileError(f"{self.path}: [{key}] {msg}")

    def table(self, t, where: str, x_scale: float):
        x, f = read_curve(self.path.parent / t.curve)
        try:
            return Table(tuple(x * x_scale), tuple(f * t.force_scale.value), name=f"{self.path.name}:{where}")
        except ValueError as e:
            self.fail(where, str(e))

    def spring(self, t, where: str):
        if isinstance(t, LinearSpringTable):
            return Linear(t.rate.value)
        return self.table(t, where, t.deflection_scale.value)

    def damper(self, t, where: str):
        if isinstance(t, LinearDamperTable):
            return Linear(t.coefficient.value)
        if isinstance(t, ExpFitDamperTable):
            v, f = read_curve(self.path.parent / t.curve)
            try:
                return fit_exp_damper(v * t.velocity_scale.value, f * t.force_scale.value, disk_cache=True)
            except FitError as e:
                # the curve itself is usable as it is: say how
                self.fail(where, f"{t.curve}: {e}; if the measured curve is right, use it as a look-up table "
                                 f"instead of the eq. 26 fit: type = \"table\" in [{where}] (same curve and scales)")
        return self.table(t, where, t.velocity_scale.value)

    def stop(self, t, where: str, bump: bool):
        if isinstance(t, LinearStopTable):
            shape = Linear(t.rate.value)
        else:
            shape = self.table(t, where, t.deflection_scale.value)
        cls = BumpStop if bump else ReboundStop
        return cls(t.clearance.value, shape)

    def equivalent_spring(self, t: EquivalentLinearSpringTable, nonlinear, design_load: float, where: str):
        """The linear spring of ``t`` derived from the axle's nonlinear spring at its design deflection."""
        if t.method == "least_squares" and t.travel_rms is None:
            self.fail(where, "method 'least_squares' needs travel_rms = { value, unit = \"m\", source }")
        if t.method == "tangent" and t.travel_rms is not None:
            self.fail(where, "method 'tangent' takes no travel_rms (it is the slope at the design ride height)")
        try:
            d0 = spring_deflection(nonlinear, design_load, what="nonlinear spring")
        except ValueError as e:
            self.fail(where, str(e))
        sigma = None if t.travel_rms is None else t.travel_rms.value
        k = equivalent_rate(nonlinear, d0, sigma, t.method)
        return Linear(k, derivation={"method": t.method, "of": where.rsplit(".", 1)[0] + ".spring_nonlinear",
                                     "travel_rms": sigma, "design_deflection": d0})

    def equivalent_damper(self, t: EquivalentLinearDamperTable, nonlinear, where: str):
        """The linear damper of ``t`` derived from the axle's nonlinear damper."""
        c = equivalent_damping(nonlinear, t.velocity_rms.value, t.method)
        return Linear(c, derivation={"method": t.method, "of": where.rsplit(".", 1)[0] + ".damper_nonlinear",
                                     "velocity_rms": t.velocity_rms.value})

    def axle(self, t: AxleTable, name: str, arb_track: float, design_load: float) -> AxleSuspension:
        for key in ("spring_nonlinear", "damper_nonlinear"):
            if getattr(t, key).type == "equivalent_linear":
                self.fail(f"{name}.{key}", "type 'equivalent_linear' derives the linear variant ('spring', "
                                           "'damper') from the nonlinear one; it cannot be the nonlinear one")
        spring_nonlinear = self.spring(t.spring_nonlinear, f"{name}.spring_nonlinear")
        damper_nonlinear = self.damper(t.damper_nonlinear, f"{name}.damper_nonlinear")
        spring = (self.equivalent_spring(t.spring, spring_nonlinear, design_load, f"{name}.spring")
                  if t.spring.type == "equivalent_linear" else self.spring(t.spring, f"{name}.spring"))
        damper = (self.equivalent_damper(t.damper, damper_nonlinear, f"{name}.damper")
                  if t.damper.type == "equivalent_linear" else self.damper(t.damper, f"{name}.damper"))
        return AxleSuspension(
            spring=spring,
            spring_nonlinear=spring_nonlinear,
            damper=damper,
            damper_nonlinear=damper_nonlinear,
            bump_stop=self.stop(t.bump_stop, f"{name}.bump_stop", bump=True),
            rebound_stop=self.stop(t.rebound_stop, f"{name}.rebound_stop", bump=False),
            anti_roll_bar=AntiRollBar(t.anti_roll_bar.roll_stiffness.value, track=arb_track),
            roll_steer=t.kinematics.roll_steer.value,
        )


def load_vehicle(path: str | Path | None = None, load_state: str | None = None) -> Vehicle:
    """Load and validate a vehicle description. ``None`` loads the shipped Transit Connect-class van.
    ``load_state`` names one of the file's load states; None is its ``design_load_state``.

    ``path``: the vehicle TOML file (None: the shipped one).
    """
    if path is None:
        path = Path(str(resources.files("lumped") / "data" / "transit_connect.toml"))
    path = Path(path)
    data = read_toml(path, "vehicle")
    f = validate(VehicleFile, data, str(path))
    b = _Builder(path)
    geometry = Geometry(**_values(f.geometry))
    empty = EmptyVan(**_values(f.mass))
    cargo = Cargo(**_values(f.cargo))
    t = f.tyre
    tir_path = path.parent / t.tir
    tyre = Tyre(size=t.size, unloaded_radius=t.unloaded_radius.value, width=t.width.value,
                vertical_stiffness=t.vertical_stiffness.value, vertical_damping=t.vertical_damping.value,
                tir_file=str(tir_path), magic_formula=read_tir(tir_path), nominal_load=t.nominal_load.value,
                low_speed_damping=t.low_speed_damping.value, low_speed_threshold=t.low_speed_threshold.value)
    steering = Steering(**_values(f.steering))
    d = f.driveline
    driveline = Driveline(driven_axle=d.driven_axle, max_wheel_power=d.max_wheel_power.value,
                          max_tractive_force=d.max_tractive_force.value,
                          brake_balance_front=d.brake_balance_front.value, max_brake_force=d.max_brake_force.value)
    aero = Aero(**_values(f.aero))
    st = f.seat
    seat = Seat(x=st.x_behind_front_axle.value, y=st.y_left.value, height=st.height.value)
    problem = seat_problem(seat, geometry)
    if problem is not None:
        b.fail("seat", problem)
    if empty.unsprung_front_corner * 2.0 >= empty.front_axle_load or empty.unsprung_rear_axle >= empty.rear_axle_load:
        b.fail("mass", "unsprung masses exceed the axle loads: the sprung mass would be negative")
    if geometry.rear_spring_track > geometry.track_rear or geometry.rear_damper_track > geometry.track_rear:
        b.fail("geometry", "rear spring and damper tracks must not exceed the rear wheel track")
    states, masses = {}, {}
    for name, st in f.load_states.items():
        states[name] = LoadState(name, st.description, st.payload.value)
        where = f"load_states.{name}.payload"
        height = cargo.box(st.payload.value, geometry.wheelbase)[0]
        if cargo.floor_height + height > geometry.body_height:
            b.fail(where, f"{st.payload.value:g} kg of cargo at {cargo.density:g} kg/m^3 stands "
                          f"{height:.2f} m high on the floor: above the roof (geometry.body_height)")
        m = state_masses(empty, cargo, geometry, tyre.unloaded_radius, tyre.vertical_stiffness, st.payload.value)
        for what, value in (("sprung roll", m.sprung_roll_inertia), ("sprung pitch", m.sprung_pitch_inertia),
                            ("sprung yaw", m.sprung_yaw_inertia)):
            if value <= 0.0:
                b.fail("mass", f"the {what} inertia of load state {name!r} is {value:.1f} kg m^2: the whole-vehicle "
                               "inertia is smaller than its unsprung parts' share")
        masses[name] = m
    if f.design_load_state not in masses:
        b.fail("design_load_state", f"{f.design_load_state!r} is not one of the load states {', '.join(masses)}")
    design = masses[f.design_load_state]  # the springs carry its loads at the design ride height
    front = b.axle(f.front, "front", geometry.track_front, design.sprung_front_corner * GRAVITY)
    rear = b.axle(f.rear, "rear", geometry.rear_spring_track, 0.5 * design.sprung_rear * GRAVITY)
    if 2.0 * empty.wheel_mass >= empty.unsprung_rear_axle or empty.wheel_mass >= empty.unsprung_front_corner:
        b.fail("mass.wheel_mass", "the wheels must be lighter than the unsprung masses that contain them")
    provenance = {key: q.source for key, q in quantities(f).items()}
    for axle_name, axle in (("front", front), ("rear", rear)):
        for element, key in (("spring", "rate"), ("damper", "coefficient")):
            d = getattr(axle, element).derivation
            if d is not None:  # a derived coefficient: say how, as a number typed in the file would
                at = {k: v for k, v in d.items() if k not in ("method", "of")}
                provenance[f"{axle_name}.{element}.{key}"] = (
                    f"derived: equivalent linear {element} of [{d['of']}] by {d['method']} "
                    + ", ".join(f"{k} = {v:.6g}" for k, v in at.items() if v is not None))
    vehicle = Vehicle(name=f.name, geometry=geometry, mass=masses[f.design_load_state], tyre=tyre, front=front,
                      rear=rear, steering=steering, driveline=driveline, aero=aero, source_file=str(path), seat=seat,
                      provenance=provenance, raw=data, load_state=f.design_load_state,
                      design_load_state=f.design_load_state, load_states=states, state_masses=masses,
                      empty=empty, cargo=cargo)
    # the legs must be buildable (springs able to carry the design loads)
    for variant in ("linear", "nonlinear"):
        try:
            vehicle.front_leg(variant)
            vehicle.rear_leg(variant)
        except ValueError as e:
            raise DataFileError(f"{path}: {e}") from None
    if load_state is not None:
        try:
            vehicle = vehicle.with_load_state(load_state)
        except ValueError as e:
            raise DataFileError(f"{path}: {e}") from None
    return vehicle
