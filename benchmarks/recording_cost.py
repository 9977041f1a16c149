"""Cost of recording a full-car run to MCAP, of reading it back and of building its rerun replay, relative to
the simulation.

    PYTHONPATH=. python benchmarks/recording_cost.py [--duration 20] [--repeats 5] [--step-us 35]

The double lane change and the 20 s ride (500 Hz samples) are simulated on the full car without the MCAP
recorder, with it, and with it writing message by message through mcap's ``Writer.add_message`` (the
path before ``mcap_io._Writer.add_messages``), in turns in one process, in CPU time; the recording is
then read back with ``read_recording`` and through mcap's own message iterator (the reader before) with
the same decoding. As a per-sample figure, a synthetic lane-change record (tests/synthetic_runs.py) is
also streamed through ``McapRecorder`` in 0.25 s blocks as the simulation would, and the cost per
recorded sample is compared with a 1 kHz simulation at ``--step-us`` microseconds per step (35 us: the
prototype's 29x real time). Last, the rewrite of a summary.json holding a default job's cross-fidelity
transfer functions, serialised in full and with that block frozen (``outputs.dumps_json``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

from synthetic_runs import blocks, synthetic_record  # noqa: E402

from pipeline.mcap_io import McapRecorder, read_recording, write_record  # noqa: E402
from pipeline.replay import prepare_runs, save_replay  # noqa: E402


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def mcap_write_cost(record, path: Path, repeats: int, compression: str) -> tuple[float, int]:
    """Median wall time of streaming ``record`` (begin, appends, end) [s], and the file size [B]."""
    bl = blocks(record)

    def stream():
        with McapRecorder(path, compression=compression) as rec:
            rec.begin(record.header)
            for block in bl:
                rec.append(block)
            rec.end(record)

    stream()                                       # warm-up (imports, git commit look-up)
    return _median_time(stream, repeats), path.stat().st_size


def _median_cpu(fns: dict, repeats: int) -> dict:
    """Median CPU time of this process [s] of each function of ``fns``, called in turns ``repeats`` times
    (so that a busy neighbour slows them alike)."""
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.process_time()
            fn()
            times[k].append(time.process_time() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def _per_message_writes():
    """A context in which the recorder writes message by message through mcap's add_message."""
    from contextlib import contextmanager

    from pipeline import mcap_io

    @contextmanager
    def ctx():
        bulk = mcap_io._Writer.add_messages

        def one_by_one(self, channels, log_times, datas, sequences):
            for ch, t, d, q in zip(channels, log_times, datas, sequences):
                self.add_message(ch, t, d, t, q)

        mcap_io._Writer.add_messages = one_by_one
        try:
            yield
        finally:
            mcap_io._Writer.add_messages = bulk

    return ctx()


def read_with_mcap_iterator(path: Path):
    """The record of ``path`` read as before the chunk reader: every message through mcap's own iterator
    (a record object per message), /tf decoded message by message; the same decoding otherwise."""
    from mcap.reader import make_reader

    from pipeline import mcap_io

    contents = mcap_io._Contents()
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for ch in summary.channels.values():
            contents.add_channel(ch, summary.schemas.get(ch.schema_id))
        for _schema, ch, msg in reader.iter_messages(log_time_order=False):
            contents.messages[ch.topic].append(msg.data)
            contents.log_times[ch.topic].append(msg.log_time)
        for m in reader.iter_metadata():
            contents.metadata[m.name] = dict(m.metadata)
        contents.attachments = list(reader.iter_attachments())
    fixed = mcap_io._decode_tf_fixed
    mcap_io._decode_tf_fixed = lambda messages: None
    try:
        return mcap_io._assemble(contents)
    finally:
        mcap_io._decode_tf_fixed = fixed


def fullcar_comparison(folder: Path, repeats: int, manoeuvre: str) -> None:
    """``manoeuvre`` on the full car (initial suspension set): without the recorder, with it, with it
    writing message by message; then the recording read back both ways (CPU time, medians)."""
    import numpy as np

    from fullcar_bullet import run_manoeuvre
    from lumped.vehicle.suspension_set import SuspensionSet

    suspension = SuspensionSet()
    path = folder / f"{manoeuvre}.mcap"
    run_manoeuvre(manoeuvre, suspension)  # warm-up (compilation, URDF)

    def recorded_run():
        with McapRecorder(path) as rec:
            run_manoeuvre(manoeuvre, suspension, recorder=rec)

    def per_message_run():
        with _per_message_writes():
            recorded_run()

    cpu = _median_cpu({"plain": lambda: run_manoeuvre(manoeuvre, suspension), "recorded": recorded_run,
                       "per_message": per_message_run}, repeats)
    record = read_recording(path)
    old = read_with_mcap_iterator(path)
    same = all(np.array_equal(record.signals[k], old.signals[k]) for k in record.signals) and \
        np.array_equal(record.t, old.t) and np.array_equal(record.wheel_poses, old.wheel_poses)
    read = _median_cpu({"new": lambda: read_recording(path), "mcap": lambda: read_with_mcap_iterator(path)}, repeats)
    sim_s = float(record.t[-1] - record.t[0]) if len(record.t) else float("nan")
    plain = cpu["plain"]
    print(f"full car, {manoeuvre}: {sim_s:.1f} s simulated, {len(record.t)} samples "
          f"({1 / record.header.sample_dt:.0f} Hz), {path.stat().st_size / 1e6:.1f} MB; CPU time, medians of "
          f"{repeats} in turns")
    print(f"  run without recorder {plain:.3f} s; with the MCAP recorder {cpu['recorded']:.3f} s "
          f"(+{100 * (cpu['recorded'] - plain) / plain:.1f} %); writing message by message "
          f"{cpu['per_message']:.3f} s (+{100 * (cpu['per_message'] - plain) / plain:.1f} %)")
    print(f"  read back: read_recording {read['new']:.3f} s, through mcap's message iterator {read['mcap']:.3f} s "
          f"({read['mcap'] / read['new']:.1f}x); the same record: {same}\n")


def summary_rewrite(folder: Path, repeats: int) -> None:
    """A summary.json with a default job's cross-fidelity transfer functions (3 load states x 3 responses x
    6 arrays of 1,001 floats) and 60 KB of other entries, rewritten in full and with that block frozen."""
    import json

    import numpy as np

    from pipeline.outputs import freeze_json, write_json

    rng = np.random.default_rng(1)
    frf = {k: {a: rng.random(1001).tolist() for a in ("f", "full_car", "coherence", "f_lumped", "lumped",
                                                       "coherence_lumped")} for k in ("front", "rear", "roll")}
    doc = {"cases": {f"case{i}": {"x": rng.random(200).tolist()} for i in range(6)},
           "cross_fidelity": {"ride_iso8608": {"load_states": {ls: {"frf": frf} for ls in ("empty", "half", "gvw")}}}}
    frozen = dict([freeze_json(doc, "cross_fidelity", "ride_iso8608")])
    path = folder / "summary.json"
    cpu = _median_cpu({"full": lambda: write_json(path, doc), "frozen": lambda: write_json(path, doc, frozen)},
                      repeats)
    print(f"summary.json of {path.stat().st_size / 1e6:.1f} MB: a rewrite {cpu['full'] * 1e3:.0f} ms CPU in full, "
          f"{cpu['frozen'] * 1e3:.0f} ms with the cross-fidelity block frozen (the same text: "
          f"{path.read_text() == json.dumps(doc, indent=2)})\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated run length [s]")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--step-us", type=float, default=35.0, help="simulation cost per 1 kHz step [us]")
    args = ap.parse_args(argv)
    sim_per_second = args.step_us * 1e-6 * 1000.0           # wall time per simulated second [s]

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}\n")
        for manoeuvre in ("iso3888_1_dlc", "ride_iso8608"):
            fullcar_comparison(folder, args.repeats, manoeuvre)
        summary_rewrite(folder, args.repeats)
        print(f"synthetic {args.duration:.0f} s lane change, streamed in 0.25 s blocks; simulation reference "
              f"{args.step_us:.0f} us per 1 kHz step ({sim_per_second * 1e3:.0f} ms per simulated second)")
        print(f"{'rate':>6} {'compr.':>6} {'us/sample':>10} {'% of sim':>9} {'B/sample':>9} {'read us/sample':>15} "
              f"{'mcap iterator':>14}")
        for rate in (100, 200):
            record = synthetic_record("baseline", duration=args.duration, sample_dt=1.0 / rate)
            n = len(record.t)
            for compression in ("lz4", "zstd"):
                path = folder / f"run_{rate}_{compression}.mcap"
                wall, size = mcap_write_cost(record, path, args.repeats, compression)
                read = _median_time(lambda p=path: read_recording(p), args.repeats)
                old = _median_time(lambda p=path: read_with_mcap_iterator(p), args.repeats)
                per_sample = wall / n
                fraction = per_sample * rate / sim_per_second
                print(f"{rate:>4}Hz {compression:>6} {per_sample * 1e6:>10.1f} {100 * fraction:>8.1f}% "
                      f"{size / n:>9.0f} {read / n * 1e6:>15.1f} {old / n * 1e6:>14.1f}")

        rate = 200
        records = [synthetic_record(label, duration=args.duration, sample_dt=1.0 / rate)
                   for label in ("baseline", "linear optimum", "nonlinear optimum")]
        paths = [write_record(r, folder / f"{i}.mcap") for i, r in enumerate(records)]
        n = sum(len(r.t) for r in records)
        out = folder / "replay.rrd"
        save_replay(records, out)                                    # warm-up
        build = _median_time(lambda: save_replay(records, out), args.repeats)
        read = _median_time(lambda: prepare_runs(paths), args.repeats)
        whole = _median_time(lambda: save_replay(paths, out), args.repeats)
        print(f"\nreplay of 3 runs x {args.duration:.0f} s at {rate} Hz ({n} samples): build + save .rrd "
              f"{build:.3f} s ({build / n * 1e6:.1f} us/sample, "
              f"{100 * build / n * rate / sim_per_second:.1f} % of the simulation time), "
              f"reading the 3 MCAP files {read:.3f} s, whole `replay --save` {whole:.3f} s, "
              f".rrd {out.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
