"""Turning the simulation's samples into the run record of :mod:`fullcar_bullet.run_record`.

A :class:`Session` collects one sample per ``sample_dt``, hands a :class:`~fullcar_bullet.run_record.RecordBlock`
to the recorder about every 0.5 s of simulated time, and builds the :class:`~fullcar_bullet.run_record.RunRecord`
at the end -- also when the run fails, with ``completed = False`` and the error text (record.py's contract).
"""

from __future__ import annotations

import math
from itertools import chain
from operator import attrgetter

import numpy as np

from fullcar_bullet.run_record import SIGNALS, RecordBlock, RunHeader, RunRecord
from lumped.evaluation.handling import sideslip_angle

BLOCK_DURATION = 0.5  # s of simulated time per block
# signals this package adds to record.SIGNALS: name -> (unit, shape)
EXTRA_SIGNALS: dict[str, tuple[str, tuple[int, ...]]] = {
    "wheel_clearance": ("m", (4,)),   # lowest tyre point above the road (negative: tyre deflected)
    "steer_left": ("rad", ()),        # actual road-wheel angles
    "steer_right": ("rad", ()),
}
UNITS = {name: unit for name, (unit, _) in {**SIGNALS, **EXTRA_SIGNALS}.items()}
# Measurement's fields as Session.flush reads them: the scalars, and the tuples with their lengths
_SCALAR_NAMES = ("roll", "pitch", "yaw", "roll_rate", "pitch_rate", "yaw_rate", "ax", "ay", "speed")
_SCALAR_FIELDS = attrgetter(*_SCALAR_NAMES)
_VECTOR_FIELDS = (("position", 3), ("orientation", 4), ("velocity", 3), ("steer", 2), ("Fz", 4), ("Fx", 4),
                  ("Fy", 4), ("travel", 4), ("wheel_lift", 4), ("clearance", 4))


def ltr(fz):
    """Lateral load transfer ratio (sum right - sum left) / total [-] (record.SIGNALS["ltr"]), 0 where the
    total is not positive.

    ``fz``: the four wheel loads [N] FL, FR, RL, RR (shape (4,), or (n, 4) for n samples: an array of n).
    """
    fz = np.asarray(fz, dtype=float)
    total = fz[..., 0] + fz[..., 1] + fz[..., 2] + fz[..., 3]
    on = total > 0.0
    r = np.where(on, (fz[..., 1] + fz[..., 3] - fz[..., 0] - fz[..., 2]) / np.where(on, total, 1.0), 0.0)
    return float(r) if r.ndim == 0 else r


class Session:
    """One run's recording (possibly several simulation segments one after the other in time).

    ``header``: the run's header (its ``sample_dt`` sets the block length); ``recorder``: a
    :class:`~fullcar_bullet.run_record.Recorder` that receives the blocks as they fill, or None to keep them
    only in memory.
    """

    def __init__(self, header: RunHeader, recorder=None):
        self.header = header
        self.recorder = recorder
        self.block_samples = max(1, int(round(BLOCK_DURATION / header.sample_dt)))
        self.blocks: list[RecordBlock] = []
        self.events: list[dict] = []
        self._rows: list[tuple] = []
        self._controls: list[tuple] = []  # (t, handwheel, target speed, lateral error) of control()
        self._yaw_prev = None
        self._yaw_offset = 0.0
        self.t_offset = 0.0
        if recorder is not None:
            recorder.begin(header)

    def new_segment(self, label: str, t_end_previous: float) -> None:
        """Start a new simulation segment (a new world; its time starts at 0) after the previous one.

        ``label``: the segment's name (an event of kind "segment" marks its start); ``t_end_previous``: end time
        of the previous segment in its own clock [s].
        """
        if self._rows or self.blocks:
            self.t_offset = t_end_previous + self.header.sample_dt
        self._yaw_prev = None
        self._controls = []
        self.event(0.0, "segment", label=label)

    def event(self, t: float, kind: str, **info) -> None:
        """Record an event of ``kind`` at the segment's time ``t`` (shifted onto the run's time axis).

        ``t``: time in the current segment [s]; ``kind``: the event's kind (e.g. "segment", "stop"); ``info``:
        further fields of the event, stored with it.
        """
        self.events.append({"t": round(self.t_offset + t, 9), "kind": kind, **info})

    def sample(self, m, steer_handwheel: float, target_speed: float, lateral_error: float) -> None:
        """Add one sample from a :class:`~fullcar_bullet.sim.Measurement`.

        ``m``: the measurement of the van's state; ``steer_handwheel``: handwheel angle [rad]; ``target_speed``:
        the speed controller's target [m/s]; ``lateral_error``: distance of the CG from the reference path [m]
        (left positive).
        """
        yaw = m.yaw
        if self._yaw_prev is not None:
            d = yaw - self._yaw_prev
            if d > math.pi:
                self._yaw_offset -= 2 * math.pi
            elif d < -math.pi:
                self._yaw_offset += 2 * math.pi
        self._yaw_prev = yaw
        self._rows.append((self.t_offset + m.t, m, yaw + self._yaw_offset, steer_handwheel, target_speed,
                           lateral_error))
        if len(self._rows) >= self.block_samples:
            self.flush()

    @property
    def last_time(self) -> float:
        if self._rows:
            return self._rows[-1][0]
        if self.blocks:
            return float(self.blocks[-1].t[-1])
        return 0.0

    def control(self, t: float, steer_handwheel: float, target_speed: float, lateral_error: float) -> None:
        """The driver's outputs from time ``t`` on, for the samples of :meth:`add_samples` (each sample gets
        those of the last control at or before its time).

        ``t``: time in the current segment [s]; ``steer_handwheel``: handwheel angle [rad]; ``target_speed``:
        the speed controller's target [m/s]; ``lateral_error``: distance of the CG from the reference path [m]
        (left positive).
        """
        self._controls.append((t, steer_handwheel, target_speed, lateral_error))

    def add_samples(self, cols: dict) -> None:
        """Add a block of samples taken inside the step loop (:meth:`fullcar_bullet.sim.VanSim.take_samples`'
        columns), with the driver's outputs of :meth:`control`.

        ``cols``: :class:`~fullcar_bullet.sim.Measurement`'s fields as arrays, one row per sample.
        """
        t = cols["t"]
        if not t.size:
            return
        self.flush()
        ctl = np.array(self._controls, dtype=float).reshape(-1, 4)
        i = np.searchsorted(ctl[:, 0], t, side="right") - 1
        if i[0] < 0:
            raise ValueError(f"a sample at t = {t[0]:.3f} s precedes the first control (Session.control)")
        self._controls = self._controls[i[-1]:]
        # the yaw continued across +-pi as sample() does it, from the last sample before
        yaw = cols["yaw"]
        d = np.diff(yaw, prepend=yaw[0] if self._yaw_prev is None else self._yaw_prev)
        turns = np.where(d > math.pi, -2.0 * math.pi, np.where(d < -math.pi, 2.0 * math.pi, 0.0))
        offset = np.cumsum(np.concatenate(([self._yaw_offset], turns)))[1:]
        self._yaw_prev, self._yaw_offset = float(yaw[-1]), float(offset[-1])
        self._block(self.t_offset + t, cols, yaw + offset, ctl[i, 1], ctl[i, 2], ctl[i, 3])

    def flush(self) -> None:
        """Hand the samples of :meth:`sample` not yet recorded to the record (and the recorder) as one block."""
        if not self._rows:
            return
        rows, self._rows = self._rows, []
        ms = [r[1] for r in rows]
        n = len(ms)
        # the fields' values copied into arrays by iterators (an array built from a list of tuples costs
        # several times as much); the same floats
        scalars = np.array(list(map(_SCALAR_FIELDS, ms)), dtype=float).reshape(n, -1)
        cols = {k: scalars[:, i] for i, k in enumerate(_SCALAR_NAMES)}
        for k, width in _VECTOR_FIELDS:
            cols[k] = np.fromiter(chain.from_iterable(map(attrgetter(k), ms)), float, n * width).reshape(n, width)
        cols["wheel_poses"] = np.fromiter(chain.from_iterable(chain.from_iterable(m.wheel_poses for m in ms)),
                                          float, n * 28).reshape(n, 4, 7)
        self._block(np.array([r[0] for r in rows]), cols, np.array([r[2] for r in rows]),
                    np.array([r[3] for r in rows]), np.array([r[4] for r in rows]), np.array([r[5] for r in rows]))

    def _block(self, t, c, yaw, steer_handwheel, target_speed, lateral_error) -> None:
        """Record one block: times ``t`` [s] on the run's axis, the columns ``c`` (Measurement's fields as
        arrays), the continued ``yaw`` [rad] and the driver's outputs per sample."""
        pos, fz, steer = c["position"], c["Fz"], c["steer"]
        sig = {
            "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2], "roll": c["roll"], "pitch": c["pitch"], "yaw": yaw,
            "roll_rate": c["roll_rate"], "pitch_rate": c["pitch_rate"], "yaw_rate": c["yaw_rate"], "ax": c["ax"],
            "ay": c["ay"], "speed": c["speed"], "steer_handwheel": steer_handwheel,
            "steer_road_wheel": 0.5 * (steer[:, 0] + steer[:, 1]), "Fz": fz, "Fx": c["Fx"], "Fy": c["Fy"],
            "travel": c["travel"], "wheel_lift": c["wheel_lift"],
            "ltr": ltr(fz), "lateral_error": lateral_error,
            # one array call per block (per sample, numpy's scalar overhead cost a tenth of a ride run)
            "sideslip": np.atleast_1d(sideslip_angle(c["velocity"][:, 0], c["velocity"][:, 1], c["yaw"])),
            "target_speed": target_speed, "wheel_clearance": c["clearance"],
            "steer_left": steer[:, 0], "steer_right": steer[:, 1],
        }
        t, sig = np.asarray(t, dtype=float), {k: np.asarray(v, dtype=float) for k, v in sig.items()}
        pose, wheels = np.concatenate([pos, c["orientation"]], axis=1), np.asarray(c["wheel_poses"], dtype=float)
        # samples that arrive in larger batches (add_samples) are recorded in blocks of about block_samples
        parts = max(1, round(t.size / self.block_samples))
        bounds = [t.size * k // parts for k in range(parts + 1)]
        for i, j in zip(bounds[:-1], bounds[1:]):
            block = RecordBlock(t=t[i:j], signals={k: v[i:j] for k, v in sig.items()}, body_pose=pose[i:j],
                                wheel_poses=wheels[i:j])
            self.blocks.append(block)
            if self.recorder is not None:
                self.recorder.append(block)

    def finish(self, summary: dict) -> RunRecord:
        """Flush the last block and return the complete record (the recorder, if any, gets it too).

        ``summary``: the run's summary.
        """
        self.flush()
        record = RunRecord.concatenate(self.header, self.blocks, summary, self.events)
        if self.recorder is not None:
            self.recorder.end(record)
        return record

    def abort(self, error: BaseException, partial_summary: dict | None = None) -> RunRecord:
        """End the recording of a failed run (completed = False, the error text) and return the record.

        ``error``: the exception that stopped the run; ``partial_summary``: what the run had measured before it
        failed (None: nothing).
        """
        self.flush()
        summary = dict(partial_summary or {})
        summary.update(completed=False, passed=False, error=f"{type(error).__name__}: {error}")
        record = RunRecord.concatenate(self.header, self.blocks, summary, self.events)
        if self.recorder is not None:
            self.recorder.end(record)
        return record


def basic_metrics(t: np.ndarray, s: dict, t0: float = -math.inf, t1: float = math.inf) -> dict:
    """Peak and RMS roll angle and rate, peak |ay|, minimum tyre load over the window [t0, t1] [s]; peak
    |sideslip| [rad] and peak |LTR| [-] too when ``s`` has those signals.

    ``t``: sample times [s]; ``s``: the record's signals by name (roll [rad], roll_rate [rad/s], ay [m/s^2], the
    tyre loads [N], ...); ``t0``, ``t1``: the window [s] (an empty window takes the whole run).
    """
    w = (t >= t0) & (t <= t1)
    if not np.any(w):
        w = np.ones_like(t, dtype=bool)
    roll, rate = s["roll"][w], s["roll_rate"][w]
    extra = {f"peak_{k}": float(np.max(np.abs(s[k][w]))) for k in ("sideslip", "ltr") if k in s and roll.size}
    return {**extra,
        "peak_roll": float(np.max(np.abs(roll))) if roll.size else 0.0,
        "rms_roll": float(np.sqrt(np.mean(roll ** 2))) if roll.size else 0.0,
        "peak_roll_rate": float(np.max(np.abs(rate))) if rate.size else 0.0,
        "rms_roll_rate": float(np.sqrt(np.mean(rate ** 2))) if rate.size else 0.0,
        "peak_ay": float(np.max(np.abs(s["ay"][w]))) if roll.size else 0.0,
        "min_Fz": float(np.min(s["Fz"][w])) if roll.size else 0.0,
        "metrics_window_start": float(t[w][0]) if roll.size else 0.0,
        "metrics_window_end": float(t[w][-1]) if roll.size else 0.0,
    }


def passed_segments(summary: dict) -> dict | None:
    """The passed segments of a speed-series run (the fishhook: ``segments`` with ``sequence`` and
    ``entry_speed_mph``), by (sequence, entry speed [mph]); None when ``summary`` is not one."""
    segs = summary.get("segments")
    if not segs or not all("sequence" in r and "entry_speed_mph" in r for r in segs):
        return None
    return {(r["sequence"], r["entry_speed_mph"]): r for r in segs if r["passed"]}


def common_segment_metrics(a: dict, b: dict) -> tuple[dict, dict, list]:
    """The :func:`basic_metrics` of two speed-series run summaries ``a`` and ``b`` over the segments both
    passed (the same sequence and entry speed), so that a set which holds on to a faster run is not compared
    on more severe runs: peaks are the largest over those segments, minima the smallest, and r.m.s. values
    combine the segments' windows by their durations [s]. Returns (metrics of a, metrics of b, the common
    (sequence, entry speed [mph]) keys); the metrics are empty when the two have no passed segment in common.
    ValueError if either is not a speed-series summary."""
    sa, sb = passed_segments(a), passed_segments(b)
    if sa is None or sb is None:
        raise ValueError("common_segment_metrics needs two speed-series summaries (fishhook segments)")
    keys = sorted(set(sa) & set(sb))

    def over(segs):
        if not segs:
            return {}
        d = [max(r["metrics_window_end"] - r["metrics_window_start"], 0.0) for r in segs]
        out = {}
        for k in segs[0]:
            if not all(isinstance(r.get(k), float) for r in segs):
                continue
            if k.startswith("peak_"):
                out[k] = max(r[k] for r in segs)
            elif k.startswith("min_"):
                out[k] = min(r[k] for r in segs)
            elif k.startswith("rms_") and sum(d) > 0.0:
                out[k] = math.sqrt(sum(w * r[k] ** 2 for w, r in zip(d, segs)) / sum(d))
        return out

    return over([sa[k] for k in keys]), over([sb[k] for k in keys]), keys

