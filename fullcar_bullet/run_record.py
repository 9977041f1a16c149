"""What a full-vehicle run produces: the labelled record of a manoeuvre, and the streaming interface a
recorder (the MCAP writer in ``pipeline``) implements.

This module has no dependency on pybullet, mcap or rerun: it is the contract between the simulation
(``fullcar_bullet``) and the logging/replay code (``pipeline``).

Conventions: SI units and radians, world frame ISO 8855 / rerun / Foxglove style (x forward at the start,
y left, z up, right-handed). Quaternions are (x, y, z, w) as in pybullet, Foxglove and rerun. Wheels are
ordered FL, FR, RL, RR everywhere.

Streaming: the simulation calls ``recorder.begin(header)`` once, ``recorder.append(block)`` every block of
samples (about every 0.5 s of simulated time, a ride's 500 Hz samples one block every 0.5 s, so an
interrupted run loses at most that much before the recorder's own flushing), and ``recorder.end(record)``
when the run finishes -- also after an exception, with ``record.summary["completed"] = False`` and the
error text in ``record.summary["error"]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

WHEELS = ("FL", "FR", "RL", "RR")

# Time series every run provides: name -> (unit, shape suffix). Shape () is one value per sample, (4,) is
# one value per wheel in WHEELS order. Runs may add more signals; these names are fixed.
SIGNALS: dict[str, tuple[str, tuple[int, ...]]] = {
    "x": ("m", ()),                      # CG position in the world frame
    "y": ("m", ()),
    "z": ("m", ()),
    "roll": ("rad", ()),                 # body roll angle, positive right side down (ISO 8855, about +x)
    "pitch": ("rad", ()),                # positive nose down (about +y)
    "yaw": ("rad", ()),
    "roll_rate": ("rad/s", ()),
    "pitch_rate": ("rad/s", ()),
    "yaw_rate": ("rad/s", ()),
    "ax": ("m/s^2", ()),                 # longitudinal acceleration of the CG, body frame
    "ay": ("m/s^2", ()),                 # lateral acceleration of the CG, body frame
    "speed": ("m/s", ()),
    "steer_handwheel": ("rad", ()),      # handwheel angle (road-wheel angle x steering ratio)
    "steer_road_wheel": ("rad", ()),     # mean front road-wheel angle
    "Fz": ("N", (4,)),                   # tyre vertical loads
    "Fx": ("N", (4,)),                   # tyre longitudinal forces (wheel frame)
    "Fy": ("N", (4,)),                   # tyre lateral forces (wheel frame)
    "travel": ("m", (4,)),               # suspension travel from design ride height, bump positive
    "wheel_lift": ("-", (4,)),           # 1.0 where the tyre has no contact, else 0.0
    "ltr": ("-", ()),                    # lateral load transfer ratio (sum right - sum left) / total
    "sideslip": ("rad", ()),             # body sideslip atan2(v_y, v_x) of the CG, ISO 8855 intermediate axes
                                         # (0 below 1 m/s, lumped.evaluation.handling.sideslip_angle)
    "lateral_error": ("m", ()),          # distance of the CG from the reference path (left positive)
    "target_speed": ("m/s", ()),         # speed controller target
}


@dataclass(frozen=True, eq=False)
class RunHeader:
    """Static description of a run, known before it starts."""

    manoeuvre: str                       # e.g. "iso3888_1_dlc"
    suspension: str                      # label of the suspension set, e.g. "initial", "linear optimum"
    dt: float                            # simulation step [s]
    sample_dt: float                     # recorded sample interval [s] (a multiple of dt)
    units: dict[str, str]                # unit of every recorded signal
    path: np.ndarray                     # (M, 2) reference path x, y [m] (may be empty)
    cones: np.ndarray                    # (K, 2) cone positions x, y [m] (may be empty)
    vehicle_box: tuple[float, float, float]   # body length, width, height [m] for drawing
    wheel_radius: float                  # [m]
    wheel_width: float                   # [m]
    metadata: dict = field(default_factory=dict)  # config, vehicle data, versions, git commit, seed
    urdf: str = ""                       # the URDF of the simulated van (fullcar_bullet.urdf.urdf_text)


@dataclass(frozen=True, eq=False)
class RecordBlock:
    """Consecutive samples: t (n,), signals name -> (n,) or (n, 4), body pose (n, 7), wheel poses (n, 4, 7).
    Poses are x, y, z, qx, qy, qz, qw in the world frame."""

    t: np.ndarray
    signals: dict[str, np.ndarray]
    body_pose: np.ndarray
    wheel_poses: np.ndarray


@dataclass(frozen=True, eq=False)
class RunRecord:
    """A finished (or interrupted) run: the header, all samples, and scalar results.

    ``summary`` holds scalar metrics (floats, ints, bools, strings, None where a value does not exist): at
    least peak_roll, rms_roll, peak_roll_rate, rms_roll_rate [rad, rad/s], peak_ay [m/s^2], min_Fz [N],
    cones_hit (int), passed (bool), completed (bool) and, for an interrupted run, error (str). A run made of
    several tests (fishhook speeds, sine-with-dwell amplitudes) adds ``segments``: a list of one table of
    such scalars per test, with its label and verdict.
    """

    header: RunHeader
    t: np.ndarray
    signals: dict[str, np.ndarray]
    body_pose: np.ndarray
    wheel_poses: np.ndarray
    summary: dict
    events: list[dict] = field(default_factory=list)   # e.g. {"t": 1.2, "kind": "cone_hit", "cone": 7}

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    @property
    def units(self) -> dict[str, str]:
        return self.header.units

    @staticmethod
    def concatenate(header: RunHeader, blocks: list[RecordBlock], summary: dict,
                    events: list[dict] | None = None) -> RunRecord:
        """Join blocks into one record (used by the simulation and by readers of a recording).

        ``header``: the run's header; ``blocks``: the record blocks in time order; ``summary``: the run's
        summary (copied); ``events``: the run's events (None: none).
        """
        if blocks:
            t = np.concatenate([b.t for b in blocks])
            names = list(blocks[0].signals)
            signals = {n: np.concatenate([b.signals[n] for b in blocks]) for n in names}
            body = np.concatenate([b.body_pose for b in blocks])
            wheels = np.concatenate([b.wheel_poses for b in blocks])
        else:
            t = np.zeros(0)
            signals = {n: np.zeros((0,) + SIGNALS[n][1]) for n in header.units if n in SIGNALS}
            body = np.zeros((0, 7))
            wheels = np.zeros((0, 4, 7))
        return RunRecord(header, t, signals, body, wheels, dict(summary), list(events or []))


class Recorder(Protocol):
    """Receives a run as it happens (implemented by pipeline's MCAP writer)."""

    def begin(self, header: RunHeader) -> None:
        """The run starts: ``header`` describes it (vehicle, suspension, manoeuvre, channels and units)."""
        ...

    def append(self, block: RecordBlock) -> None:
        """``block``: the next block of samples, in time order."""
        ...

    def end(self, record: RunRecord) -> None:
        """The run ended (completed or not): ``record`` is the whole run with its summary."""
        ...
