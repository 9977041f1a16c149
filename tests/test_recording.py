"""MCAP recordings (pipeline.mcap_io): exact round trip, self-description, crash recovery, bad input.

Evidence kinds: round trips (values, times and metadata read back identical, also through the plain mcap
reader and the protobuf library decoding every channel with the schema the file declares), invariants on
truncated files (any prefix of a file reads back as an exact prefix of the run), a real SIGKILL of a
writing process, and behaviour on bad input (other MCAP files, the old JSON format).
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_protobuf.decoder import DecoderFactory
from synthetic_runs import blocks, synthetic_record

from fullcar_bullet.run_record import WHEELS, RecordBlock, RunRecord
from lumped.errors import DataFileError
from pipeline import mcap_io
from pipeline.mcap_io import (
    TOPIC_DRIVER,
    TOPIC_EVENTS,
    TOPIC_SCENE,
    TOPIC_STATE,
    TOPIC_TF,
    TOPIC_WHEELS,
    McapRecorder,
    read_metadata,
    read_recording,
    sim_time_ns,
    write_record,
)

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent


def _stream(record, path, **options):
    with McapRecorder(path, **options) as rec:
        rec.begin(record.header)
        for block in blocks(record):
            rec.append(block)
        rec.end(record)
    return path


def _assert_same_run(back, record, n=None):
    """back holds the first n samples of record (all if n is None) with identical values."""
    n = len(record.t) if n is None else n
    assert back.t.dtype == np.float64 and np.array_equal(back.t, record.t[:n])
    assert list(back.signals) == list(record.signals)
    for name, values in record.signals.items():
        assert back.signals[name].shape == values[:n].shape, name
        assert np.array_equal(back.signals[name], values[:n]), name
    assert np.array_equal(back.body_pose, record.body_pose[:n])
    assert np.array_equal(back.wheel_poses, record.wheel_poses[:n])
    h, hb = record.header, back.header
    assert (hb.manoeuvre, hb.suspension, hb.dt, hb.sample_dt) == (h.manoeuvre, h.suspension, h.dt, h.sample_dt)
    assert hb.units == h.units and hb.metadata == h.metadata
    assert hb.vehicle_box == h.vehicle_box and (hb.wheel_radius, hb.wheel_width) == (h.wheel_radius, h.wheel_width)
    assert np.array_equal(hb.cones, h.cones) and np.array_equal(hb.path, h.path)


@pytest.mark.parametrize("how", ["streamed", "one_shot"])
def test_round_trip_is_exact(tmp_path, how):
    record = synthetic_record("linear optimum", duration=6.0, sample_dt=0.005)
    # signals in an order of their own (not the header's): the order is part of the record
    record = dataclasses.replace(record, signals=dict(reversed(list(record.signals.items()))))
    path = tmp_path / "run.mcap"
    if how == "streamed":
        _stream(record, path)
    else:
        write_record(record, path)
    back = read_recording(path)
    _assert_same_run(back, record)
    assert back.summary == record.summary and back.events == record.events
    assert "recovered" not in back.summary


def _comments(schema_data: bytes, message: str) -> dict[str, str]:
    """field name -> trailing comment of ``message`` in a schema's FileDescriptorSet."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    (fdp,) = [f for f in fds.file if f.package == "suspopt"]
    index = [m.name for m in fdp.message_type].index(message)
    names = [f.name for f in fdp.message_type[index].field]
    return {names[loc.path[3]]: loc.trailing_comments.strip() for loc in fdp.source_code_info.location
            if list(loc.path[:3]) == [4, index, 2]}


def test_every_channel_decodes_with_its_declared_schema(tmp_path):
    """The plain mcap reader with mcap-protobuf-support's decoder (which builds the message classes from the
    FileDescriptorSet each schema declares, nothing of suspopt) decodes every message of every channel, and
    the decoded values are the run's, at log times of the simulated time in ns."""
    record = synthetic_record("baseline", duration=3.0)
    record.events.append({"t": 1.25, "kind": "cone_hit", "cone": 7})
    path = _stream(record, tmp_path / "run.mcap")
    expected_ns = sim_time_ns(record.t)
    decoded: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        schemas = {c.topic: summary.schemas[c.schema_id] for c in channels.values()}
        assert set(channels) == {TOPIC_STATE, TOPIC_DRIVER, TOPIC_WHEELS, TOPIC_TF, TOPIC_SCENE, TOPIC_EVENTS}
        assert all(c.message_encoding == "protobuf" for c in channels.values())
        assert all(s.encoding == "protobuf" for s in schemas.values())
        assert {t: s.name for t, s in schemas.items()} == {
            TOPIC_STATE: "suspopt.VehicleState", TOPIC_DRIVER: "suspopt.DriverControls",
            TOPIC_WHEELS: "suspopt.WheelStates", TOPIC_TF: "foxglove.FrameTransforms",
            TOPIC_SCENE: "foxglove.SceneUpdate", TOPIC_EVENTS: "foxglove.Log"}
        for _schema, channel, message, proto in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append((message.log_time, proto))
        attachments = list(reader.iter_attachments())
    assert sum(map(len, decoded.values())) == summary.statistics.message_count

    state = [m for _, m in decoded[TOPIC_STATE]]
    assert np.array_equal([t for t, _ in decoded[TOPIC_STATE]], expected_ns)
    assert np.array_equal([s.t for s in state], record.t)
    assert np.array_equal([s.roll for s in state], record["roll"])
    assert np.array_equal([s.body_slip for s in state], record["body_slip"])     # a run's own extra signal
    wheels = [m for _, m in decoded[TOPIC_WHEELS]]
    for i, w in enumerate(WHEELS):
        assert np.array_equal([getattr(m, w).Fz for m in wheels], record["Fz"][:, i]), w
        assert np.array_equal([getattr(m, w).travel for m in wheels], record["travel"][:, i]), w
    driver = [m for _, m in decoded[TOPIC_DRIVER]]
    assert np.array_equal([d.steer_handwheel for d in driver], record["steer_handwheel"])
    fields = state[0].DESCRIPTOR.fields_by_name
    assert "steer_handwheel" not in fields and "Fz" not in fields
    # one double per signal, its unit in the field comment
    assert {f.type for f in state[0].DESCRIPTOR.fields} == {descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE}
    state_comments = _comments(schemas[TOPIC_STATE].data, "VehicleState")
    assert state_comments["t"] == "simulated time [s]" and state_comments["roll"] == "roll [rad]"
    assert state_comments["roll_rate"] == "roll_rate [rad/s]" and state_comments["body_slip"] == "body_slip [rad]"
    assert _comments(schemas[TOPIC_WHEELS].data, "WheelState")["Fz"] == "Fz [N]"
    units = json.loads(channels[TOPIC_STATE].metadata["units"])
    assert units["roll"] == "rad" and units["t"] == "s"

    # foxglove.FrameTransforms named like the URDF links, world -> chassis and the wheels, stamped at the log time
    k = 17
    log_time, tf = decoded[TOPIC_TF][k]
    assert log_time == expected_ns[k]
    assert [x.child_frame_id for x in tf.transforms] == ["chassis", "fl_wheel", "fr_wheel", "rl_wheel", "rr_wheel"]
    for x in tf.transforms:
        assert x.parent_frame_id == "world" and x.timestamp.ToNanoseconds() == expected_ns[k]
    body = tf.transforms[0]
    assert [body.translation.x, body.translation.y, body.translation.z, body.rotation.x, body.rotation.y,
            body.rotation.z, body.rotation.w] == record.body_pose[k].tolist()
    rr = tf.transforms[4]
    assert [rr.translation.x, rr.rotation.w] == [record.wheel_poses[k, 3, 0], record.wheel_poses[k, 3, 6]]

    # the scene: the course, then the body and wheels locked to their frames, then the road and driven path
    entities = {e.id: e for _, scene in decoded[TOPIC_SCENE] for e in scene.entities}
    assert set(entities) == {"cones", "reference_path", "body", "fl_wheel", "fr_wheel", "rl_wheel", "rr_wheel",
                             "road", "driven_path"}
    assert len(entities["cones"].cylinders) == len(record.header.cones)
    assert entities["body"].frame_id == "chassis" and entities["body"].frame_locked
    assert [entities["body"].cubes[0].size.x, entities["body"].cubes[0].size.y] == list(record.header.vehicle_box[:2])
    assert entities["rr_wheel"].frame_id == "rr_wheel" and entities["rr_wheel"].cylinders[0].size.z == 0.22
    assert len(entities["driven_path"].lines[0].points) == len(record.t)
    (log,) = [m for _, m in decoded[TOPIC_EVENTS] if "cone" in m.message]
    assert log.timestamp.ToNanoseconds() == 1_250_000_000 and "cone 7" in log.message
    assert attachments == []          # the synthetic header carries no URDF


def test_the_urdf_is_attached_and_read_back(tmp_path):
    record = synthetic_record("baseline", duration=1.0)
    urdf = '<?xml version="1.0"?>\n<robot name="transit_connect"><link name="chassis"/></robot>\n'
    record = dataclasses.replace(record, header=dataclasses.replace(record.header, urdf=urdf))
    path = write_record(record, tmp_path / "run.mcap")
    with open(path, "rb") as f:
        (att,) = list(make_reader(f).iter_attachments())
    assert (att.name, att.media_type, att.data.decode()) == ("transit_connect.urdf", "application/xml", urdf)
    assert read_recording(path).header.urdf == urdf


def test_the_shipped_proto_file_is_generated_from_the_signal_table():
    """pipeline/data/recording.proto is what the recorder declares for the signals every run records (a new
    signal in the table changes the messages without any .proto edit; this file only documents them)."""
    shipped = (REPO / "pipeline" / "data" / "recording.proto").read_text()
    assert shipped == mcap_io.proto_text(mcap_io.recording_file(mcap_io.standard_layout()))
    assert "double roll = 5;  // roll [rad]" in shipped and "WheelState FL = 2;" in shipped


def test_generic_protobuf_encodings_read_back_the_same(tmp_path):
    """A message written by another Protobuf encoder (here the protobuf library, which leaves out fields
    that are 0) does not match the fixed layout; the reader then decodes it field by field, with the same
    values."""
    record = synthetic_record("baseline", duration=1.0)
    path = write_record(record, tmp_path / "run.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        schema = next(s for s in reader.get_summary().schemas.values() if s.name == "suspopt.WheelStates")
        msgs = [m for _s, ch, _m, m in reader.iter_decoded_messages(topics=[TOPIC_WHEELS])]
    canonical = [m.SerializeToString() for m in msgs]
    layout_bytes = mcap_io._FixedLayout(msgs[0].DESCRIPTOR).dtype.itemsize
    assert any(len(c) < layout_bytes for c in canonical)        # wheel_lift = 0.0 is left out
    values = mcap_io._signal_values(canonical, schema, TOPIC_WHEELS)
    assert np.array_equal(values["RL.Fz"], record["Fz"][:, 2]) and np.array_equal(values["t"], record.t)
    assert np.array_equal(values["FR.wheel_lift"], record["wheel_lift"][:, 1])


def test_metadata_records_describe_the_run(tmp_path):
    record = synthetic_record("baseline", duration=1.0)
    path = _stream(record, tmp_path / "run.mcap")
    meta = read_metadata(path)
    prov, run, head = meta["suspopt.provenance"], meta["suspopt.run"], meta["suspopt.header"]
    assert prov["format"] == "suspopt.recording/2" and head["format"] == "suspopt.recording/2"
    assert prov["software_version"]
    import pipeline.mcap_io

    try:
        head_commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True,
                                     check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        head_commit = "unknown"
    # the commit is known only when the code runs from this checkout (an editable install or PYTHONPATH);
    # a non-editable install runs copies and says "unknown" rather than guess
    from_checkout = Path(pipeline.mcap_io.__file__).resolve().is_relative_to(REPO.resolve())
    assert prov["git_commit"] == (head_commit if from_checkout else "unknown")
    assert prov["git_dirty"] in ("true", "false", "unknown")
    assert head["manoeuvre"] == "iso3888_1_dlc" and head["suspension"] == "baseline"
    assert float(head["sample_dt"]) == record.header.sample_dt and json.loads(head["units"])["roll"] == "rad"
    assert run["seed"] == "7" and run["note"] == "synthetic run for tests"
    assert json.loads(run["config"]) == record.header.metadata["config"]
    assert json.loads(run["vehicle"]) == record.header.metadata["vehicle"]
    summary = json.loads(meta["suspopt.summary"]["summary"])
    assert summary == record.summary


def test_non_finite_values_read_back_exactly(tmp_path):
    record = synthetic_record("baseline", duration=1.0)
    record.signals["roll"][5] = np.nan
    record.signals["Fz"][7, 2] = np.inf
    record.signals["ay"][9] = -np.inf
    back = read_recording(write_record(record, tmp_path / "run.mcap"))
    assert np.isnan(back["roll"][5]) and back["Fz"][7, 2] == np.inf and back["ay"][9] == -np.inf
    assert np.array_equal(back["roll"], record["roll"], equal_nan=True)
    assert np.array_equal(back["Fz"], record["Fz"])


def test_exception_in_the_run_still_finishes_the_file(tmp_path):
    record = synthetic_record("baseline", duration=3.0)
    path = tmp_path / "run.mcap"
    bl = blocks(record)
    with pytest.raises(RuntimeError, match="tyre model blew up"):
        with McapRecorder(path) as rec:
            rec.begin(record.header)
            for block in bl[:4]:
                rec.append(block)
            raise RuntimeError("tyre model blew up")
    # a run that never reached end() is finished but kept under <name>.partial, never the final name
    assert not path.exists()
    path = tmp_path / "run.mcap.partial"
    with open(path, "rb") as f:
        assert make_reader(f).get_summary() is not None          # finished: footer and summary present
    back = read_recording(path)
    n = sum(len(b.t) for b in bl[:4])
    _assert_same_run(back, record, n)
    assert back.summary["completed"] is False and "recovered" not in back.summary


def test_end_after_an_error_keeps_the_summary_and_the_remaining_samples(tmp_path):
    """The simulation calls end() also after an exception; samples it had not appended are written too."""
    full = synthetic_record("baseline", duration=3.0, completed=False)
    full.summary["error"] = "SimulationError: body left the road at t = 2.1 s"
    path = tmp_path / "run.mcap"
    with McapRecorder(path) as rec:
        rec.begin(full.header)
        for block in blocks(full)[:3]:
            rec.append(block)
        rec.end(full)
        assert rec.samples_written == len(full.t)
    back = read_recording(path)
    _assert_same_run(back, full)
    assert back.summary == full.summary


def test_run_without_samples(tmp_path):
    record = synthetic_record("baseline", duration=1.0)
    empty = RunRecord(record.header, record.t[:0], {k: v[:0] for k, v in record.signals.items()},
                      record.body_pose[:0], record.wheel_poses[:0], {"completed": False, "error": "diverged"})
    back = read_recording(write_record(empty, tmp_path / "empty.mcap"))
    assert back.t.shape == (0,) and back.body_pose.shape == (0, 7) and back.wheel_poses.shape == (0, 4, 7)
    assert back["Fz"].shape == (0, 4) and back["roll"].shape == (0,)
    assert back.summary == empty.summary


def test_every_prefix_of_a_file_reads_back_as_a_prefix_of_the_run(tmp_path):
    """Cut a finished file anywhere: the reader returns an exact prefix of the run (complete chunks), never
    more samples for a shorter file, or a clear DataFileError when not even the header survived."""
    record = synthetic_record("nonlinear optimum", duration=4.0)
    data = _stream(record, tmp_path / "full.mcap").read_bytes()
    cut_path = tmp_path / "cut.mcap"
    rng = np.random.default_rng(3)
    cuts = np.unique(np.concatenate([rng.integers(len(data) // 20, len(data), 40), [len(data) - 1]]))
    previous = 0
    for cut in cuts:
        cut_path.write_bytes(data[:cut])
        try:
            back = read_recording(cut_path)
        except DataFileError as e:
            assert "not a suspopt recording" in str(e) and previous == 0
            continue
        n = len(back.t)
        _assert_same_run(back, record, n)
        assert back.summary["recovered"] is True and back.summary["recovered_samples"] == n
        assert n >= previous
        previous = n
    # the last cut loses only the footer: all samples come back
    assert previous == len(record.t)


def test_sigkill_half_way_loses_less_than_one_second(tmp_path):
    """A process streaming a run (slowly) is killed with SIGKILL half way through; the reader recovers every
    sample older than 1 s before the last block the process reported as handed over."""
    path = tmp_path / "killed.mcap"
    duration = 20.0
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    child = subprocess.Popen([sys.executable, str(TESTS / "synthetic_runs.py"), str(path),
                              "--duration", str(duration), "--sleep", "0.03"],
                             stdout=subprocess.PIPE, text=True, env=env)
    last_reported = None
    try:
        deadline = time.monotonic() + 40.0
        for line in child.stdout:
            if line.startswith("block "):
                last_reported = float(line.split()[1])
                if last_reported >= duration / 2:
                    break
            assert time.monotonic() < deadline, "the writer process is too slow"
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL
    assert last_reported is not None and last_reported < duration - 1.0   # really killed half way

    # the killed writer never renamed its file: the final name is absent, the data is in <name>.<pid>.partial
    assert not path.exists()
    (partial,) = tmp_path.glob(f"{path.name}.{child.pid}.partial")
    back = read_recording(partial)
    record = synthetic_record("baseline", duration=duration)
    assert back.summary["recovered"] is True and back.summary["completed"] is False
    n = len(back.t)
    _assert_same_run(back, record, n)
    assert back.t[-1] >= last_reported - 1.0            # the requirement
    # the design's: append() flushes every block to the file before it returns, so nothing reported is lost
    assert back.t[-1] >= last_reported
    print(f"SIGKILL at t >= {last_reported:.2f} s: recovered {n} samples up to {back.t[-1]:.2f} s")


# ---- bad input -------------------------------------------------------------------------------------------


def test_missing_file(tmp_path):
    with pytest.raises(DataFileError, match=r"nope\.mcap: no such file"):
        read_recording(tmp_path / "nope.mcap")


def test_not_an_mcap_file(tmp_path):
    path = tmp_path / "notes.mcap"
    path.write_text("roll angle, roll rate\n0.0, 0.0\n")
    with pytest.raises(DataFileError, match=r"notes\.mcap: not an MCAP file"):
        read_recording(path)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(DataFileError, match="not an MCAP file"):
        read_recording(empty)
    with pytest.raises(DataFileError, match="not a file"):
        read_recording(tmp_path)


def _json_mcap(path, topic, schema, message, metadata=None):
    """An MCAP file with one JSON message on ``topic`` (and one metadata record)."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        if metadata:
            w.add_metadata(*metadata)
        sid = w.register_schema(schema, "jsonschema", b'{"type": "object"}')
        ch = w.register_channel(topic, "json", sid)
        w.add_message(ch, 0, message, 0)
        w.finish()
    return path


def test_mcap_without_the_expected_channels(tmp_path):
    path = _json_mcap(tmp_path / "other.mcap", "/points", "demo.Point", b'{"x": 1.0}')
    with pytest.raises(DataFileError, match=r"other\.mcap: not a suspopt recording: no 'suspopt.header' metadata"
                                            r".*channels: /points"):
        read_recording(path)


def test_recordings_of_the_json_format_are_refused_naming_it(tmp_path):
    """Format suspopt.recording/1 (JSON messages) is not read; the message names the format and what to do."""
    path = _json_mcap(tmp_path / "old.mcap", "/run/header", "suspopt.RunHeader", b'{"format": "suspopt.recording/1"}',
                      ("suspopt.provenance", {"format": "suspopt.recording/1", "software_version": "0.1.0"}))
    with pytest.raises(DataFileError, match=r"old\.mcap: recorded in format suspopt\.recording/1 \(JSON messages.*"
                                            r"reads suspopt\.recording/2 only: record the run again"):
        read_recording(path)


def test_bad_blocks_are_rejected(tmp_path):
    record = synthetic_record("baseline", duration=1.0)
    first, second = blocks(record)[:2]
    with McapRecorder(tmp_path / "run.mcap") as rec:
        with pytest.raises(RuntimeError, match="before begin"):
            rec.append(first)
        rec.begin(record.header)
        rec.append(second)
        with pytest.raises(ValueError, match="increasing"):
            rec.append(first)
        bad = RecordBlock(second.t + 1.0, second.signals, second.body_pose[:, :3], second.wheel_poses)
        with pytest.raises(ValueError, match="poses"):
            rec.append(bad)
        missing = dict(second.signals)
        del missing["roll"]
        with pytest.raises(ValueError, match="differ"):
            rec.append(RecordBlock(second.t + 1.0, missing, second.body_pose, second.wheel_poses))
        reshaped = dict(second.signals, Fz=second.signals["Fz"].reshape(-1, 2))
        with pytest.raises(ValueError, match="'Fz' must have shape"):
            rec.append(RecordBlock(second.t + 1.0, reshaped, second.body_pose, second.wheel_poses))
        rec.append(RecordBlock(second.t + 1.0, second.signals, second.body_pose, second.wheel_poses))
    # the rejected blocks left no trace: the file holds the two good blocks (no end(): kept as .partial)
    back = read_recording(tmp_path / "run.mcap.partial")
    assert np.array_equal(back.t, np.concatenate([second.t, second.t + 1.0]))


@pytest.mark.parametrize("compression", ["lz4", "zstd", "none"])
def test_the_chunk_reader_gives_what_mcaps_reader_gives(tmp_path, compression, monkeypatch):
    """The reader splits the chunks into messages itself (mcap's reader builds a record object per message,
    most of a read's cost): every channel's payloads and log times, in file order, are what mcap's own
    message iterator gives, for each chunk compression and with many chunks."""
    record = synthetic_record("baseline", duration=4.0, sample_dt=0.005)
    record.events.append({"t": 1.25, "kind": "cone_hit", "cone": 7})
    path = _stream(record, tmp_path / "run.mcap", compression=compression, chunk_size=16 * 1024)
    import mcap.reader

    def no_fallback(*args, **kwargs):
        raise AssertionError("the chunks were not split: mcap's iterator ran as the fallback")

    with monkeypatch.context() as m:  # the messages must come from the chunk splitter itself
        m.setattr(mcap.reader.SeekingReader, "iter_messages", no_fallback)
        contents = mcap_io._read_finished(path)
    expected: dict[str, tuple[list, list]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert len(reader.get_summary().chunk_indexes) > 5
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            datas, times = expected.setdefault(channel.topic, ([], []))
            datas.append(message.data)
            times.append(message.log_time)
    assert set(expected) == {TOPIC_STATE, TOPIC_DRIVER, TOPIC_WHEELS, TOPIC_TF, TOPIC_SCENE, TOPIC_EVENTS}
    for topic, (datas, times) in expected.items():
        assert contents.messages[topic] == datas and contents.log_times[topic] == times, topic
    back = read_recording(path)
    _assert_same_run(back, record)
    assert back.summary == record.summary and back.events == record.events


def test_frame_transforms_decode_in_bulk_as_the_protobuf_parser_does():
    """/tf messages in the layout this module writes are decoded in bulk, with timestamps of every varint
    length (0 s, nanoseconds 0, hours); the same messages as the protobuf library writes them (it leaves out
    zero fields, so they have another layout) are decoded message by message, with the same poses."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    rng = np.random.default_rng(3)
    ns = np.array([0, 1, 127, 128, 999_999_999, 1_000_000_000, 1_000_000_001, 3_600_123_456_789, 86_400 * 10**9])
    poses = rng.normal(size=(len(ns), 5, 7))
    poses[2, 1, 0] = 0.0  # a zero the protobuf library leaves out
    messages = mcap_io.encode_frame_transforms(ns, poses)
    assert mcap_io._decode_tf_fixed(messages) is not None
    assert np.array_equal(mcap_io.decode_frame_transforms(messages), poses)
    parsed = [FrameTransforms.FromString(m) for m in messages]
    for m, t in zip(parsed, ns.tolist()):
        assert all(tf.timestamp.ToNanoseconds() == t for tf in m.transforms)
        assert [tf.child_frame_id for tf in m.transforms] == ["chassis", "fl_wheel", "fr_wheel", "rl_wheel", "rr_wheel"]
    canonical = [m.SerializeToString() for m in parsed]
    assert canonical != messages and mcap_io._decode_tf_fixed(canonical) is None
    assert np.array_equal(mcap_io.decode_frame_transforms(canonical), poses)
    with pytest.raises(DataFileError, match="/tf: message 0 is not a valid"):
        mcap_io.decode_frame_transforms([b"\x0a\xff"])


def test_a_subset_of_signals_reads_only_what_it_needs(tmp_path):
    """``read_recording(signals=...)`` gives those signals, the times and the poses exactly as the whole
    read does, without reading the driver and wheel channels when the signals are not on them; a signal the
    recording does not hold is an error naming it. A cut file reads the same way."""
    record = synthetic_record("baseline", duration=3.0)
    path = _stream(record, tmp_path / "run.mcap")
    whole = read_recording(path)
    for signals in (("x", "roll"), ("roll", "Fz"), ("steer_handwheel",), ()):
        part = read_recording(path, signals=signals)
        assert list(part.signals) == [k for k in whole.signals if k in signals]
        for k in signals:
            assert np.array_equal(part[k], whole[k]), k
        assert np.array_equal(part.t, whole.t) and np.array_equal(part.body_pose, whole.body_pose)
        assert np.array_equal(part.wheel_poses, whole.wheel_poses)
        assert part.summary == whole.summary and part.header.metadata == whole.header.metadata
    keep = mcap_io._SampleChannels(("x", "roll"))
    contents = mcap_io._contents(path, keep)
    assert contents.messages[TOPIC_STATE] and contents.messages[TOPIC_TF]
    assert not contents.messages[TOPIC_WHEELS] and not contents.messages[TOPIC_DRIVER]
    assert not contents.messages[TOPIC_EVENTS]
    with pytest.raises(DataFileError, match=r"run.mcap: the recording holds no signal 'nope'"):
        read_recording(path, signals=("roll", "nope"))
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    part, full = read_recording(cut, signals=("roll",)), read_recording(cut)
    assert part.summary["recovered"] and 0 < len(part.t) == len(full.t)
    assert np.array_equal(part["roll"], full["roll"]) and np.array_equal(part.body_pose, full.body_pose)


@pytest.mark.parametrize("chunk_size", [256 * 1024, 3000, 1])
def test_the_bulk_message_path_writes_the_bytes_add_message_writes(chunk_size):
    """The recorder hands a block's messages to the writer at once (mcap's add_message costs about 10 us a
    message); the file is the one add_message writes message by message, byte for byte: the same chunks
    (split where add_message splits them), message indexes, statistics and summary."""
    import io

    rng = np.random.default_rng(5)
    n = 400
    channels = rng.integers(1, 4, size=n).tolist()
    times = np.cumsum(rng.integers(0, 3_000_000, size=n)).tolist()
    datas = [rng.bytes(int(k)) for k in rng.integers(0, 90, size=n)]
    seqs = list(range(n))
    files = []
    for bulk in (False, True):
        f = io.BytesIO()
        w = mcap_io._Writer(f, chunk_size=chunk_size)
        w.start(profile="", library="test")
        sid = w.register_schema(name="x", encoding="protobuf", data=b"")
        for c in (1, 2, 3):
            assert w.register_channel(topic=f"/c{c}", message_encoding="protobuf", schema_id=sid) == c
        if bulk:  # the bulk path itself, not its fallback to add_message (mcap's private state missing)
            w.add_message = lambda *args, **kwargs: pytest.fail("add_messages fell back to add_message")
        for a, b in ((0, 5), (5, 6), (6, 250), (250, 250), (250, n)):  # blocks, an empty one among them
            if bulk:
                w.add_messages(channels[a:b], times[a:b], datas[a:b], seqs[a:b])
            else:
                for c, t, d, q in zip(channels[a:b], times[a:b], datas[a:b], seqs[a:b]):
                    w.add_message(c, t, d, t, q)
            w.flush()
        w.finish()
        files.append(f.getvalue())
    assert files[0] == files[1]
    reader = make_reader(io.BytesIO(files[1]))
    summary = reader.get_summary()
    assert (len(summary.chunk_indexes) > 100) == (chunk_size == 1) and summary.statistics.message_count == n
    back = [(m.channel_id, m.log_time, m.data, m.sequence) for _s, _c, m in reader.iter_messages(log_time_order=False)]
    assert back == list(zip(channels, times, datas, seqs))


@pytest.mark.parametrize("chunk_size", [256 * 1024, 3000])
def test_the_recorder_writes_the_file_add_message_writes(tmp_path, monkeypatch, chunk_size):
    """The recorder lays a block's message records out in numpy, from one template row per length of the
    timestamps (mcap_io._SampleRecords), and hands them to the writer at once (``_Writer.add_records``); the
    file is the one written message by message, each encoded on its own (the fixed layouts field by field,
    the /tf messages by encode_frame_transforms) and added with mcap's ``add_message``, byte for byte: the
    same chunks (split where add_message splits them), indexes and statistics. The run crosses whole seconds
    and every varint length of the nanoseconds."""
    from datetime import datetime

    class Clock:
        @staticmethod
        def now(tz=None):
            return datetime(2026, 1, 1, tzinfo=tz)

    monkeypatch.setattr(mcap_io, "datetime", Clock)
    record = synthetic_record("baseline", duration=2.2, sample_dt=0.001)
    bulk = mcap_io._SampleRecords.records

    def one_by_one(self, values, ns, seq):
        """The messages encoded one by one and added with add_message (returns nothing for add_records)."""
        messages, at = [], 0
        for layout, channel in self.fixed:
            width = len(layout.paths)
            for t, q, msg in zip(ns.tolist(), seq.tolist(), layout.encode(values[:, at:at + width])):
                messages.append((q, channel, t, msg))
            at += width
        tf = mcap_io.encode_frame_transforms(ns, values[:, at:].reshape(len(ns), 5, 7))
        messages += [(q, self.tf, t, m) for q, t, m in zip(seq.tolist(), ns.tolist(), tf)]
        messages.sort(key=lambda m: m[0])  # a sample's messages in record order (the sort is stable)
        for q, channel, t, msg in messages:
            current["writer"].add_message(channel, t, msg, t, q)
        return np.zeros(0, int), np.zeros(0, int), b"", np.zeros(0, int)

    files, current = [], {}
    for records in (bulk, one_by_one):
        monkeypatch.setattr(mcap_io._SampleRecords, "records", records)
        path = tmp_path / f"{len(files)}.mcap"
        with mcap_io.McapRecorder(path, chunk_size=chunk_size) as rec:
            rec.begin(record.header)
            current["writer"] = rec._writer
            for block in blocks(record):
                rec.append(block)
            rec.end(record)
        files.append(path.read_bytes())
    assert files[0] == files[1]
    with open(tmp_path / "0.mcap", "rb") as f:
        chunks = len(make_reader(f).get_summary().chunk_indexes)
    assert chunks > 100 if chunk_size == 3000 else chunks >= len(blocks(record))  # split inside the blocks
    assert np.array_equal(read_recording(tmp_path / "0.mcap").body_pose, record.body_pose)


def test_a_line_from_its_wire_bytes_is_the_line_point_by_point():
    """The scene's lines (the reference and the driven path) are parsed from their points' wire bytes; the
    message serialises as the one whose points are set field by field, also with zeros of either sign, NaN
    and an empty path."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    rng = np.random.default_rng(4)
    for points in (rng.normal(size=(500, 2)), np.array([[0.0, -0.0], [-0.0, 0.0], [np.nan, 1.0], [1e300, -1e-300]]),
                   np.zeros((0, 2))):
        fast, slow = SceneUpdate(), SceneUpdate()
        mcap_io._line(mcap_io._entity(fast, "path"), points, (0.1, 0.2, 0.3), 0.05, 0.01)
        line = mcap_io._entity(slow, "path").lines.add(type=0, thickness=0.05, scale_invariant=False)
        line.pose.orientation.w = 1.0
        for x, y in points.tolist():
            p = line.points.add()
            p.x, p.y, p.z = x, y, 0.01
        mcap_io._colour(line.color, (0.1, 0.2, 0.3))
        assert fast.SerializeToString() == slow.SerializeToString()
