"""Full-car test series (``suspopt series``): suspension sets x manoeuvres x speeds x load states x road
friction coefficients, each run with its pass/fail verdict, like CarMaker's TestManager.

A series file (``suspopt.series/1``, strictly validated by :class:`SeriesFile`; JSON Schema
``pipeline/data/schemas/series.schema.json``) lists the sets (inline axle settings or a set file), the
manoeuvres, and the variations; an empty variation list means the manoeuvre's own value. Every run is one
:mod:`pipeline.engine` task (one full-car simulation, seconds to minutes of work) and is recorded to MCAP
(``runs/<manoeuvre>__<set>__<speed>__<load state>__<friction>.mcap``).

A run passes when the manoeuvre's own verdict passes (no cone hit by the body outline and the course
completed; no tip-up, loss of control or rollover in a fishhook; the FMVSS 126 stability and
responsiveness criteria in a sine with dwell: :mod:`lumped.evaluation.handling`) and when it stays within
the series' roll limits (peak roll, peak roll rate; optional). A run that ends with an error (a circle the
van cannot hold, a diverged simulation) fails with that reason. ``series.parquet`` holds one row per run
with the verdict, the reasons and the roll metrics; ``series.html`` shows the pass/fail matrices (sets x
manoeuvre and speed, one matrix per load state and friction) and the roll metrics. ``manifest.json``
records every finished run with the digest of its inputs and recording: ``resume=True`` runs only the
missing ones.
"""

from __future__ import annotations

import html
import itertools
import json
import math
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, model_validator

from lumped.errors import DataFileError, read_toml
from lumped.schema import NonEmptyStr, StrictModel, number, unset, validate
from lumped.vehicle.description import Vehicle
from lumped.vehicle.suspension_set import AxleSetting, AxleSettingTable, SuspensionSet
from pipeline.config import Names
from pipeline.engine import EngineTable
from pipeline.sweep import _relative, check_load_states, vehicle_in

SCHEMA = "suspopt.series/1"
ROLL_COLUMNS = ("peak_roll", "rms_roll", "peak_roll_rate", "rms_roll_rate", "peak_ay", "min_Fz")
UNITS = {"peak_roll": "rad", "rms_roll": "rad", "peak_roll_rate": "rad/s", "rms_roll_rate": "rad/s",
         "peak_ay": "m/s^2", "min_Fz": "N", "speed_kmh": "km/h", "friction": "-", "entry_speed": "m/s"}


# ------------------------------------------------------------------------------------------------------
# The file

class SeriesSetTable(StrictModel):
    """A suspension set: ``file`` (a set file, .toml or .json), or ``name`` with ``front`` and ``rear``."""

    name: NonEmptyStr = unset("the set's name (inline sets)")
    file: NonEmptyStr = unset("suspension set file, relative to the series file")
    front: AxleSettingTable = None
    rear: AxleSettingTable = None

    @model_validator(mode="after")
    def _file_or_inline(self):
        if self.file is not None and (self.name is not None or self.front is not None or self.rear is not None):
            raise ValueError("give either file or name/front/rear, not both")
        if self.file is None and self.name is None:
            raise ValueError("an inline set needs a name")
        return self


class CriteriaTable(StrictModel):
    peak_roll_deg: number(0.0, lo_open=True) = unset("a run fails when its peak roll exceeds this [deg]")
    peak_roll_rate_dps: number(0.0, lo_open=True) = unset("a run fails when its peak roll rate exceeds this "
                                                          "[deg/s]")


class SeriesSimulationTable(StrictModel):
    dt: number(1e-4, 5e-3) = Field(1e-3, description="full-car physics step [s]")
    shorten: number(0.0, 1.0, lo_open=True) = Field(1.0, description="0 < s <= 1 shortens run-ins, holds and "
                                                                     "speed steps (quick checks)")
    seed: int = Field(1, description="seed of a random road (combined scenario)")


_Values = Annotated[list[number(0.0, lo_open=True)], Field(default_factory=list)]


class SeriesFile(StrictModel):
    """A full-car test series (``suspopt.series/1``)."""

    schema_: Literal[SCHEMA] = Field(alias="schema")
    vehicle: str = Field("", description="vehicle description file; '' = the shipped van")
    sets: Annotated[list[SeriesSetTable], Field(min_length=1)]
    manoeuvres: Annotated[Names, Field(min_length=1)] = Field(description="manoeuvre names or files")
    speeds_kmh: list[number(1.0, 250.0)] = Field(default_factory=list,
                                                 description="entry speeds [km/h]; [] = each manoeuvre's own")
    load_states: list[NonEmptyStr] = Field(default_factory=list,
                                           description="load states the vehicle defines; [] = the vehicle's own")
    frictions: list[number(0.05, 2.0)] = Field(default_factory=list,
                                               description="road friction scales [-]; [] = each manoeuvre's own")
    criteria: CriteriaTable = Field(default_factory=CriteriaTable)
    simulation: SeriesSimulationTable = Field(default_factory=SeriesSimulationTable)
    engine: EngineTable = Field(default_factory=EngineTable)


@dataclass(frozen=True)
class SeriesRun:
    """One run of a series: the set, manoeuvre and variation (None: the manoeuvre's or vehicle's own)."""

    index: int
    set: str
    manoeuvre: str
    speed_kmh: float | None
    load_state: str | None
    friction: float | None

    def stem(self, names: dict) -> str:
        """The run's file stem: manoeuvre, set, speed, load state and friction, joined by "__".

        ``names``: {"manoeuvres": name -> stem, "sets": name -> stem} (unique stems of the series).
        """
        from pipeline.outputs import file_stem

        parts = [names["manoeuvres"][self.manoeuvre], names["sets"][self.set],
                 "own_speed" if self.speed_kmh is None else f"{self.speed_kmh:g}kmh",
                 file_stem(self.load_state) if self.load_state else "own_load",
                 "own_mu" if self.friction is None else f"mu{self.friction:g}"]
        return "__".join(parts)


@dataclass(frozen=True)
class SeriesConfig:
    vehicle: str
    sets: tuple[SuspensionSet, ...]
    manoeuvres: tuple[str, ...]
    manoeuvre_files: dict
    speeds_kmh: tuple[float, ...]
    load_states: tuple[str, ...]
    frictions: tuple[float, ...]
    peak_roll: float | None  # rad
    peak_roll_rate: float | None  # rad/s
    dt: float
    shorten: float
    seed: int
    engine: EngineTable
    source: str = "<dict>"
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    def runs(self) -> list[SeriesRun]:
        """Every run, sets slowest, then manoeuvres, speeds, load states, frictions."""
        combos = itertools.product(self.sets, self.manoeuvres, self.speeds_kmh or [None], self.load_states or [None],
                                   self.frictions or [None])
        return [SeriesRun(i, s.name, m, v, ls, f) for i, (s, m, v, ls, f) in enumerate(combos)]


def series_from_dict(d: dict, source: str = "<dict>") -> SeriesConfig:
    """Validate a series given as plain data; every mistake is a DataFileError naming the key.

    ``d``: the series as plain data (a parsed TOML file); ``source``: its name for error messages.
    """
    from fullcar_bullet.manoeuvres import ENTRY_SPEED_KEYS, load_manoeuvre
    from pipeline.outputs import OutputError, unique_stems

    f = validate(SeriesFile, d, source)

    def fail(key, msg):
        raise DataFileError(f"{source}: [{key}] {msg}")

    sets = []
    for i, s in enumerate(f.sets):
        try:
            if s.file is not None:
                sets.append(SuspensionSet.load(_relative(s.file, source)))
            else:
                sets.append(SuspensionSet(s.name, AxleSetting.from_table(s.front) if s.front else AxleSetting(),
                                          AxleSetting.from_table(s.rear) if s.rear else AxleSetting()))
        except (DataFileError, ValueError) as e:
            fail(f"sets[{i}]", str(e))
    files = {}
    for i, m in enumerate(f.manoeuvres):
        try:
            man = load_manoeuvre(_relative(m, source))
        except DataFileError as e:
            fail(f"manoeuvres[{i}]", str(e))
        if f.speeds_kmh and man.type not in ENTRY_SPEED_KEYS:
            fail(f"manoeuvres[{i}]", f"{m} is a {man.type} manoeuvre: it has no entry speed for speeds_kmh")
        files[m] = _relative(m, source)
    for key in ("speeds_kmh", "load_states", "frictions"):
        values = getattr(f, key)
        if len(set(values)) != len(values):
            fail(key, f"repeats a value: {values}")
    try:
        check_load_states(f.load_states, _relative(f.vehicle, source) if f.vehicle else None)
        unique_stems([s.name for s in sets], "suspension set")
        unique_stems([Path(m).stem for m in f.manoeuvres], "manoeuvre")
    except DataFileError as e:
        fail("load_states", str(e))
    except OutputError as e:
        fail("sets", str(e))
    c = f.criteria
    sim = f.simulation
    return SeriesConfig(vehicle=f.vehicle, sets=tuple(sets), manoeuvres=tuple(f.manoeuvres), manoeuvre_files=files,
                        speeds_kmh=tuple(f.speeds_kmh), load_states=tuple(f.load_states),
                        frictions=tuple(f.frictions),
                        peak_roll=math.radians(c.peak_roll_deg) if c.peak_roll_deg is not None else None,
                        peak_roll_rate=math.radians(c.peak_roll_rate_dps) if c.peak_roll_rate_dps is not None else None,
                        dt=sim.dt, shorten=sim.shorten, seed=sim.seed, engine=f.engine, source=source, raw=dict(d))


def load_series(path: str | Path) -> SeriesConfig:
    """Read and validate a series file (:func:`series_from_dict`).

    ``path``: the series TOML file.
    """
    return series_from_dict(read_toml(Path(path), "series"), str(path))


# ------------------------------------------------------------------------------------------------------
# Verdicts

def verdict(summary: dict, peak_roll: float | None = None, peak_roll_rate: float | None = None) -> tuple[bool, list]:
    """(passed, reasons) of one run from its summary: the manoeuvre's own verdict and the roll limits
    [rad, rad/s] (None: no limit).

    ``summary``: the run's summary; ``peak_roll``: the largest peak roll angle allowed [rad];
    ``peak_roll_rate``: the largest peak roll rate allowed [rad/s].
    """
    reasons = []
    if not summary.get("completed", True):
        reasons.append("not completed")
    term = summary.get("termination")
    if term not in (None, "course completed"):
        reasons.append(term)
    if summary.get("cones_hit"):
        reasons.append(f"{summary['cones_hit']} cone{'s' if summary['cones_hit'] != 1 else ''} hit")
    for key, text in (("tip_up", "tip-up"), ("loss_of_control", "loss of control"), ("rollover", "rollover")):
        if summary.get(key):
            reasons.append(text)
    if summary.get("stable") is False:
        reasons.append("not stable (FMVSS 126 yaw-rate ratios)")
    if summary.get("responsive") is False:
        reasons.append("not responsive (FMVSS 126 lateral displacement)")
    own = bool(summary.get("passed", not reasons))
    if not own and not reasons:
        reasons.append("manoeuvre criteria not met")
    if peak_roll is not None and summary.get("peak_roll", 0.0) > peak_roll:
        reasons.append(f"peak roll {math.degrees(summary['peak_roll']):.2f} deg > {math.degrees(peak_roll):g} deg")
    if peak_roll_rate is not None and summary.get("peak_roll_rate", 0.0) > peak_roll_rate:
        reasons.append(f"peak roll rate {math.degrees(summary['peak_roll_rate']):.1f} deg/s > "
                       f"{math.degrees(peak_roll_rate):g} deg/s")
    return own and not reasons, reasons


# ------------------------------------------------------------------------------------------------------
# What a worker does

def run_recorded(task: dict) -> dict:
    """One full-car run recorded to ``task["mcap"]`` (written atomically by the recorder): the summary
    (plain data), wall time and simulated time [s]. Keys: manoeuvre, set (SuspensionSet.to_dict), vehicle
    (file or ""), load_state, dt, shorten, seed, entry_speed [m/s] and friction [-] (the last three may be
    absent or None: the manoeuvre's own); the vehicle may also be a Vehicle object (already in its load
    state). A run that fails (a plausibility guard, a blow-up, a set the
    full car cannot run) is reported, not raised: its summary says ``failed`` and the ``error``, with the
    metrics of its recording up to the failure when it has one. A cross-fidelity ride run (``ride`` true)
    that completed also returns ``ride``: :func:`ride_essentials` of its record.

    ``task``: the run, as above."""
    from fullcar_bullet import run_manoeuvre
    from lumped.errors import SuspoptError
    from pipeline.mcap_io import McapRecorder, read_recording
    from pipeline.plain import jsonable

    vehicle = task["vehicle"]
    if not isinstance(vehicle, Vehicle):  # a file ("" = the shipped van)
        ls = task.get("load_state")
        vehicle = vehicle_in(vehicle, ls) if vehicle else _shipped_vehicle(ls)
    suspension = SuspensionSet.from_dict(task["set"])
    t0 = time.perf_counter()
    shorten = task["shorten"] if task["shorten"] < 1.0 else None
    try:
        with McapRecorder(task["mcap"]) as rec:
            record = run_manoeuvre(task["manoeuvre"], suspension, vehicle=vehicle, dt=task["dt"], recorder=rec,
                                   shorten=shorten, seed=task["seed"], entry_speed=task.get("entry_speed"),
                                   friction=task.get("friction"))
    except (SuspoptError, ValueError) as e:
        record = read_recording(task["mcap"]) if Path(task["mcap"]).is_file() else None
        summary = dict(record.summary) if record is not None else {}
        summary.update(completed=False, failed=True, error=f"{type(e).__name__}: {e}")
    else:
        summary = record.summary
    simulated = float(record.t[-1] - record.t[0]) if record is not None and record.t.size else 0.0
    out = {"summary": jsonable(summary), "wall_time_s": time.perf_counter() - t0, "simulated_s": simulated}
    if task.get("ride") and not summary.get("failed"):
        # what the cross-fidelity comparison reads of the run, so that it need not read the recording
        out["ride"] = ride_essentials(record)
    return out


@lru_cache(maxsize=8)
def _shipped_vehicle(load_state: str | None) -> Vehicle:
    """The shipped van in ``load_state`` (None: its own), loaded once per process: a worker runs many tasks
    on it, and reading the description costs about 20 ms (the object is frozen, so the runs can share it).

    ``load_state``: one of the van's load states, or None."""
    return vehicle_in(None, load_state)


def ride_essentials(record):
    """The part of a full-car ride ``record`` (a RunRecord; so is the result) that
    :func:`fullcar_bullet.ride_compare.compare_ride` reads: the header without the course and the URDF and
    with only the manoeuvre of its metadata, the times [s], the signals of ``RIDE_SIGNALS``, the body poses
    (x, y, z [m], quaternion x, y, z, w), the summary; the manoeuvre and the summary as plain data (what
    the recording's JSON gives back). A worker hands this back in place of the whole record (a fraction
    of its samples), and a record read back from the run's recording reduces to the same, bit for bit.
    """
    from dataclasses import replace

    import numpy as np

    from fullcar_bullet.ride_compare import RIDE_SIGNALS
    from fullcar_bullet.run_record import RunRecord
    from pipeline.plain import jsonable

    header = replace(record.header, path=np.zeros((0, 2)), cones=np.zeros((0, 2)), urdf="",
                     metadata={"manoeuvre": jsonable(record.header.metadata["manoeuvre"])})
    n = len(record.t)
    return RunRecord(header=header, t=np.array(record.t, dtype=np.float64),
                     signals={k: np.array(record.signals[k], dtype=np.float64) for k in RIDE_SIGNALS},
                     body_pose=np.array(record.body_pose, dtype=np.float64), wheel_poses=np.zeros((n, 0, 7)),
                     summary=jsonable(record.summary), events=[])


def warm() -> None:
    """Compile (or load from the cache) the full car's kernels: a run's step-size check (the legs' compiled
    force laws) and a few steps of the van, sampled as a run records them (the wheels' frames are a kernel of
    their own, compiled when samples are first taken)."""
    from fullcar_bullet.model import check_dt
    from fullcar_bullet.sim import VanSim
    from lumped.vehicle.description import load_vehicle

    vehicle, suspension = load_vehicle(), SuspensionSet("initial")
    check_dt(1e-3, vehicle, suspension.front_leg(vehicle), suspension.rear_leg(vehicle))
    sim = VanSim(vehicle, suspension, 1e-3, speed=5.0)
    try:
        sim.set_controls(0.01, 0.01, 100.0, 0.0)
        sim.record_samples(1)
        sim.advance(5)
        sim.measure()
        sim.take_samples()
    finally:
        sim.close()


# ------------------------------------------------------------------------------------------------------
# The driver

def _names(cfg: SeriesConfig) -> dict:
    """File stems of the sets and manoeuvres (a manoeuvre file by its stem); a collision is an error."""
    from pipeline.outputs import unique_stems

    stems = unique_stems([Path(m).stem for m in cfg.manoeuvres], "manoeuvre")
    return {"sets": unique_stems([s.name for s in cfg.sets], "suspension set"),
            "manoeuvres": {m: stems[Path(m).stem] for m in cfg.manoeuvres}}


def run_series(cfg: SeriesConfig, out_dir: str | Path, *, resume: bool = False, scheduler: str | None = None,
               workers: int | None = None, progress=None, notify=None) -> dict:
    """Run a series into ``out_dir`` and return its summary (also ``out_dir/summary.json``); see the module
    docstring for the outputs. scheduler / workers override the file's [engine] table.

    ``cfg``: the validated series; ``resume``: keep the runs of an earlier series in ``out_dir`` whose inputs
    and code match; ``progress``: the progress display (None: none); ``notify``: called with one-line messages
    for the user.
    """
    from lumped.provenance import provenance, source_digest
    from pipeline.engine import Engine, TaskFailure
    from pipeline.outputs import OutputLock, file_digest, prepare_out_dir, write_json
    from pipeline.outputs import inputs_digest as _digest
    from pipeline.outputs import vehicle_digest as _vehicle_digest
    from pipeline.plain import jsonable

    notify = notify or (lambda msg: None)
    t_start = time.perf_counter()
    out = prepare_out_dir(out_dir)
    lock = OutputLock(out, f"suspopt series {cfg.source} --out {out}").acquire()
    try:
        names = _names(cfg)
        vehicle_file = _relative(cfg.vehicle, cfg.source) if cfg.vehicle else ""
        code = source_digest()
        vdig = _vehicle_digest(vehicle_in(vehicle_file or None, None))
        sets = {s.name: s for s in cfg.sets}
        # the vehicle travels to the workers as an object in each load state
        vehicles = {ls: vehicle_in(vehicle_file or None, ls) for ls in (cfg.load_states or [None])}
        runs = cfg.runs()
        tasks = []
        for r in runs:
            rel = f"runs/{r.stem(names)}.mcap"
            task = {"manoeuvre": cfg.manoeuvre_files[r.manoeuvre], "set": sets[r.set].to_dict(),
                    "vehicle": vehicles[r.load_state], "load_state": r.load_state, "dt": cfg.dt, "shorten": cfg.shorten,
                    "seed": cfg.seed, "entry_speed": None if r.speed_kmh is None else r.speed_kmh / 3.6,
                    "friction": r.friction, "mcap": str(out / rel)}
            man_digest = file_digest(task["manoeuvre"]) if Path(task["manoeuvre"]).is_file() else task["manoeuvre"]
            task["inputs"] = _digest({k: v for k, v in task.items() if k not in ("mcap", "vehicle", "manoeuvre")},
                                     man_digest, vdig, code)
            tasks.append((r, rel, task))
        manifest = _previous_manifest(out, lock, resume, notify)
        done = {}
        for r, rel, task in tasks:
            old = (manifest or {}).get("runs", {}).get(rel)
            if old and old.get("inputs") == task["inputs"] and (out / rel).is_file() \
                    and file_digest(out / rel) == old.get("sha256"):
                done[r.index] = old
        pending = [t for t in tasks if t[0].index not in done]
        if done:
            notify(f"{out}: reusing {len(done)} finished runs of {len(tasks)}; running {len(pending)}")
        (out / "runs").mkdir(exist_ok=True)
        prov = provenance()
        manifest = {"schema": "suspopt.series-manifest/1", "status": "running",
                    "runs": {tasks[i][1]: e for i, e in sorted(done.items())},
                    "software_version": prov["software_version"], "git_commit": prov["git_commit"], "engine": None}
        write_json(out / "manifest.json", manifest)
        engine = Engine(scheduler=scheduler if scheduler is not None else cfg.engine.scheduler or None,
                        workers=workers if workers is not None else cfg.engine.workers, warm="pipeline.series:warm")

        def record(k: int, res) -> None:
            r, rel, task = pending[k]
            if isinstance(res, TaskFailure):  # the worker died under the run
                entry = {"status": "error", "error": str(res), "inputs": task["inputs"]}
            elif res["summary"].get("failed"):
                entry = {"status": "error", "error": res["summary"]["error"], "inputs": task["inputs"]}
            else:
                entry = {"status": "complete", "inputs": task["inputs"], "sha256": file_digest(out / rel),
                         "bytes": (out / rel).stat().st_size, **res}
            manifest["runs"][rel] = entry
            done[r.index] = entry
            write_json(out / "manifest.json", manifest)

        t_run = time.perf_counter()
        try:
            with engine:
                manifest["engine"] = engine.describe()
                engine.map(run_recorded, [t for _, _, t in pending], on_result=record, progress=progress)
        except KeyboardInterrupt:
            manifest["status"] = "interrupted"
            write_json(out / "manifest.json", manifest)
            raise
        t_end = time.perf_counter()
        rows = [_row(cfg, r, rel, done[r.index]) for r, rel, _ in tasks]
        _write_table(out / "series.parquet", rows)
        _write_html(out / "series.html", cfg, rows, names)
        manifest["status"] = "complete"
        write_json(out / "manifest.json", manifest)
        files = {rel: {"status": "complete", "bytes": (out / rel).stat().st_size, "sha256": file_digest(out / rel)}
                 for rel in ["series.parquet", "series.html"] + [rel for r, rel, _ in tasks
                                                                 if done[r.index]["status"] == "complete"]}
        summary = {"schema": "suspopt.series-summary/1", "status": "complete", "source": cfg.source,
                   "config": jsonable(cfg.raw), "runs": len(tasks), "runs_reused": len(tasks) - len(pending),
                   "runs_run": len(pending), "passed": sum(r["passed"] for r in rows),
                   "errors": sum(r["status"] == "error" for r in rows), "engine": manifest["engine"],
                   "timings_s": {"total": time.perf_counter() - t_start, "runs": t_end - t_run},
                   "scheduling": engine.overhead(), "files": files, "units": UNITS,
                   "software_version": prov["software_version"], "git_commit": prov["git_commit"],
                   "git_dirty": prov["git_dirty"]}
        write_json(out / "summary.json", summary)
        return summary
    finally:
        lock.release()


def _previous_manifest(out: Path, lock, resume: bool, notify) -> dict | None:
    path = out / "manifest.json"
    prev = None
    if path.is_file():
        try:
            prev = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            prev = None
    held = lock.previous
    if held and not held.get("released", True):
        notify(f"{out}: the previous series (pid {held.get('pid')}) did not finish: it was killed or crashed; "
               + ("resuming from its finished runs" if resume else "starting a clean folder (--resume would keep "
                                                                   "its finished runs)"))
    if resume:
        return prev
    for p in list(out.glob("runs/*.mcap")) + list(out.glob("runs/*.partial")) \
            + [out / "series.parquet", out / "series.html", out / "summary.json", path]:
        if p.is_file():
            p.unlink()
    return None


def _row(cfg: SeriesConfig, r: SeriesRun, rel: str, entry: dict) -> dict:
    row = {"run": r.index, "set": r.set, "manoeuvre": r.manoeuvre,
           "speed_kmh": math.nan if r.speed_kmh is None else r.speed_kmh, "load_state": r.load_state or "",
           "friction": math.nan if r.friction is None else r.friction, "status": entry["status"], "mcap": rel}
    if entry["status"] != "complete":
        row.update(passed=False, manoeuvre_passed=False, reasons=f"error: {entry['error']}", error=entry["error"],
                   termination="error", cones_hit=0, tip_up=False, loss_of_control=False, rollover=False,
                   entry_speed=math.nan, wall_time_s=math.nan, simulated_s=math.nan,
                   **{k: math.nan for k in ROLL_COLUMNS})
        return row
    s = entry["summary"]
    passed, reasons = verdict(s, cfg.peak_roll, cfg.peak_roll_rate)
    row.update(passed=passed, manoeuvre_passed=bool(s.get("passed", True)), reasons="; ".join(reasons), error="",
               termination=str(s.get("termination", "")), cones_hit=int(s.get("cones_hit") or 0),
               tip_up=bool(s.get("tip_up", False)), loss_of_control=bool(s.get("loss_of_control", False)),
               rollover=bool(s.get("rollover", False)), entry_speed=float(s.get("entry_speed", math.nan)),
               wall_time_s=entry["wall_time_s"], simulated_s=entry["simulated_s"],
               **{k: float(s.get(k, math.nan)) for k in ROLL_COLUMNS})
    return row


def _write_table(path: Path, rows: list[dict]) -> None:
    import pyarrow as pa

    from pipeline.sweep import _write_parquet

    _write_parquet(path, pa.Table.from_pylist(rows))


def _write_html(path: Path, cfg: SeriesConfig, rows: list[dict], names: dict) -> None:
    """The series page: one pass/fail matrix per load state and friction (sets x manoeuvre and speed; each
    cell the verdict and the peak roll, its reasons on hover), then the roll metrics of every run."""
    from pipeline.outputs import atomic_write_text

    e = html.escape

    def speed(v):
        return "own speed" if math.isnan(v) else f"{v:g} km/h"

    cols = list(dict.fromkeys((r["manoeuvre"], r["speed_kmh"]) for r in rows))
    cols = sorted(cols, key=lambda c: ([*cfg.manoeuvres].index(c[0]), c[1]))
    groups = list(dict.fromkeys((r["load_state"], r["friction"]) for r in rows))
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>suspopt test series</title><style>",
             "body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;margin:0.5em 0 1.5em}"
             "td,th{border:1px solid #bbb;padding:4px 8px;text-align:center}td.pass{background:#c8f0c8}"
             "td.fail{background:#f6c4c4}td.error{background:#f0dca0}th.set{text-align:left}",
             "</style></head><body>", f"<h1>Test series {e(Path(cfg.source).name)}</h1>",
             f"<p>{len(rows)} runs, {sum(r['passed'] for r in rows)} passed. Criteria: the manoeuvre's own verdict"
             + (f", peak roll &le; {math.degrees(cfg.peak_roll):g} deg" if cfg.peak_roll is not None else "")
             + (f", peak roll rate &le; {math.degrees(cfg.peak_roll_rate):g} deg/s"
                if cfg.peak_roll_rate is not None else "") + ".</p>"]
    by_key = {(r["set"], r["manoeuvre"], r["speed_kmh"], r["load_state"], r["friction"]): r for r in rows}
    for ls, mu in groups:
        parts.append(f"<h2>Pass/fail: load state {e(ls or 'of the vehicle')}, friction "
                     f"{'of the manoeuvre' if math.isnan(mu) else f'{mu:g}'}</h2><table><tr><th></th>")
        parts += [f"<th>{e(m)}<br>{speed(v)}</th>" for m, v in cols]
        parts.append("</tr>")
        for s in cfg.sets:
            parts.append(f"<tr><th class='set'>{e(s.name)}</th>")
            for m, v in cols:
                r = next((x for k, x in by_key.items() if k[0] == s.name and k[1] == m and _same(k[2], v)
                          and k[3] == ls and _same(k[4], mu)), None)
                if r is None:
                    parts.append("<td></td>")
                    continue
                cls = "error" if r["status"] == "error" else "pass" if r["passed"] else "fail"
                roll = "" if math.isnan(r["peak_roll"]) else f"<br>{math.degrees(r['peak_roll']):.2f} deg"
                parts.append(f"<td class='{cls}' title='{e(r['reasons'])}' data-run='{r['run']}'>"
                             f"{'pass' if r['passed'] else 'FAIL'}{roll}</td>")
            parts.append("</tr>")
        parts.append("</table>")
    parts.append("<h2>Roll metrics of every run</h2><table><tr><th>run</th><th>set</th><th>manoeuvre</th>"
                 "<th>speed</th><th>load state</th><th>friction</th><th>verdict</th><th>peak roll [deg]</th>"
                 "<th>r.m.s. roll [deg]</th><th>peak roll rate [deg/s]</th><th>r.m.s. roll rate [deg/s]</th>"
                 "<th>peak a<sub>y</sub> [m/s&sup2;]</th><th>min F<sub>z</sub> [kN]</th><th>reasons</th>"
                 "<th>recording</th></tr>")
    for r in rows:
        vals = [math.degrees(r[k]) for k in ("peak_roll", "rms_roll", "peak_roll_rate", "rms_roll_rate")]
        vals += [r["peak_ay"], r["min_Fz"] * 1e-3]
        cells = "".join(f"<td>{'' if math.isnan(v) else f'{v:.2f}'}</td>" for v in vals)
        mu = "own" if math.isnan(r["friction"]) else f"{r['friction']:g}"
        parts.append(f"<tr><td>{r['run']}</td><td>{e(r['set'])}</td><td>{e(r['manoeuvre'])}</td>"
                     f"<td>{speed(r['speed_kmh'])}</td><td>{e(r['load_state'] or 'own')}</td>"
                     f"<td>{mu}</td>"
                     f"<td class='{'pass' if r['passed'] else 'fail'}'>{'pass' if r['passed'] else 'FAIL'}</td>"
                     f"{cells}<td>{e(r['reasons'])}</td><td><a href='{e(r['mcap'])}'>{e(Path(r['mcap']).name)}</a>"
                     "</td></tr>")
    parts.append("</table></body></html>\n")
    atomic_write_text(path, "".join(parts))


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b
