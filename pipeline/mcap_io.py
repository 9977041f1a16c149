"""MCAP recordings of full-car runs: a streaming writer (the ``Recorder`` of ``fullcar_bullet.run_record``), a
one-shot writer for finished records, and a reader that also recovers files of runs that were killed.

This is the only module of the project that imports ``mcap``.

File layout (format ``suspopt.recording/2``). Every message is Protobuf: Foxglove's well-known schemas
(``foxglove-schemas-protobuf``) where one fits, so Foxglove draws them and rerun's importer (``rerun mcap
convert``) turns them into its own types, and for the signals messages built in code from the signal table
(:func:`recording_file`), one ``double`` field per signal with its unit in the field's comment:

=====================  =============================  ===============================================
topic                  schema                         content
=====================  =============================  ===============================================
``/vehicle/state``     ``suspopt.VehicleState``       one message per sample: ``t`` [s] and every signal
                                                      that is neither the driver's nor per wheel
``/driver/controls``   ``suspopt.DriverControls``     one per sample: ``t``, handwheel and road-wheel
                                                      angle, target speed
``/vehicle/wheels``    ``suspopt.WheelStates``        one per sample: ``t`` and a ``suspopt.WheelState``
                                                      per wheel (FL, FR, RL, RR) with the per-wheel signals
``/tf``                ``foxglove.FrameTransforms``   one per sample: world -> ``chassis`` and world ->
                                                      ``fl_wheel`` ... ``rr_wheel`` (the URDF link names)
``/scene``             ``foxglove.SceneUpdate``       the course at 0 s (cones, reference path); the body
                                                      box and the wheels, locked to their frames, at the
                                                      first sample; the road and the driven path at the end
``/run/events``        ``foxglove.Log``               cone hits, segment starts ... at their times (written
                                                      at the end of the run)
=====================  =============================  ===============================================

MCAP metadata records: ``suspopt.provenance`` (format, software version, git commit), ``suspopt.header``
(the run header: manoeuvre, suspension set, steps, units, drawing sizes), ``suspopt.run`` (the run's
metadata: configuration, vehicle data, seed ..., plain text or JSON) and, when the run ends,
``suspopt.summary`` (summary metrics and events as JSON). The URDF of the van that was simulated is an
MCAP attachment (``<robot>.urdf``, ``application/xml``). Units are SI and radians; the world frame is
right-handed with z up (as in rerun and Foxglove); quaternions are x, y, z, w. Message log times are the
simulated time in integer nanoseconds (:func:`sim_time_ns`); the exact float time is the ``t`` field.

Why Protobuf through the plain ``mcap`` writer, and not the ``foxglove-sdk`` writer: the recorder must flush
every block to disk (crash safety), keep the ``.partial`` naming of :mod:`pipeline.outputs`, write metadata
and attachments, and register message types that only exist at run time; ``mcap``'s ``Writer`` does all of
it, and ``foxglove-schemas-protobuf`` supplies the compiled Foxglove types and ``mcap-protobuf-support``
their descriptor sets. Encoding: every sample message has a fixed layout (all fields present, doubles are
8 bytes on the wire), so a block's messages are written at once from a numpy structured array
(:class:`_FixedLayout`); the frame transforms, whose timestamps are varints, are assembled the same way
with a byte mask. Decoding uses the same layouts when a message matches them byte for byte, else the
generic Protobuf parser (``google.protobuf``). NaN and infinities are ordinary doubles.

Crash safety: the writer flushes the chunk in progress to the file at least every ``flush_interval`` of
simulated time (default: every appended block), so a killed run loses at most that much plus the block
the simulation had not handed over yet. An unfinished file has no footer and summary section, which the
seeking reader needs; :func:`read_recording` then scans the file linearly and returns every complete chunk,
with ``summary["recovered"] = True``. Recordings of format ``suspopt.recording/1`` (JSON messages) are
refused with a message naming the format.
"""

from __future__ import annotations

import io
import json
import os
import re
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import cache, lru_cache
from itertools import chain
from pathlib import Path

import lz4.frame
import mcap.exceptions
import numpy as np
import zstandard
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import DecodeError
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import StreamReader, make_reader
from mcap.records import Attachment, Channel, Chunk, Message, MessageIndex, Metadata, Schema
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from fullcar_bullet.model import WHEEL_LINKS
from fullcar_bullet.run_record import SIGNALS, WHEELS, RecordBlock, RunHeader, RunRecord
from lumped.errors import DataFileError
from lumped.provenance import provenance
from pipeline.outputs import PARTIAL_SUFFIX, partial_path
from pipeline.palette import set_colour, unit_colour
from pipeline.plain import jsonable

FORMAT = "suspopt.recording/2"
PACKAGE = "suspopt"
PROTO_FILE = "suspopt/recording.proto"

TOPIC_STATE = "/vehicle/state"
TOPIC_DRIVER = "/driver/controls"
TOPIC_WHEELS = "/vehicle/wheels"
TOPIC_TF = "/tf"
TOPIC_SCENE = "/scene"
TOPIC_EVENTS = "/run/events"

SCHEMA_STATE = f"{PACKAGE}.VehicleState"
SCHEMA_DRIVER = f"{PACKAGE}.DriverControls"
SCHEMA_WHEELS = f"{PACKAGE}.WheelStates"
SCHEMA_WHEEL = f"{PACKAGE}.WheelState"
SCHEMA_TF = "foxglove.FrameTransforms"
SCHEMA_SCENE = "foxglove.SceneUpdate"
SCHEMA_LOG = "foxglove.Log"

META_PROVENANCE = "suspopt.provenance"
META_HEADER = "suspopt.header"
META_RUN = "suspopt.run"
META_SUMMARY = "suspopt.summary"

# signals that go to /driver/controls; per-wheel signals (shape (n, 4)) go to /vehicle/wheels, the rest
# to /vehicle/state
DRIVER_SIGNALS = ("steer_handwheel", "steer_road_wheel", "target_speed")

WORLD_FRAME = "world"
BODY_FRAME = "chassis"               # the URDF's base link
WHEEL_FRAMES = tuple(WHEEL_LINKS)    # fl_wheel, fr_wheel, rl_wheel, rr_wheel: the URDF's wheel links

# traffic cone drawn in the scene [m]; the course stores only the cone positions
CONE_HEIGHT = 0.5
CONE_BASE_DIAMETER = 0.3
# colours of the scene (RGB 0-255)
CONE_COLOUR = (255, 115, 0)
PATH_COLOUR = (230, 230, 230)
ROAD_COLOUR = (90, 90, 95)
TYRE_COLOUR = (35, 35, 35)

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_NS_PER_S = 1_000_000_000
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def sim_time_ns(t) -> np.ndarray:
    """Simulated time [s] -> int64 nanoseconds, rounded to the nearest ns (the MCAP log time, and the
    rerun ``sim_time`` timeline).

    ``t``: simulated times [s].
    """
    return np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


def _dumps(obj) -> str:
    # Python's json writes floats with repr, which round-trips exactly; objects JSON does not know (a Path,
    # an enum) are stored as their text
    return json.dumps(jsonable(obj), allow_nan=False, separators=(",", ":"), default=str)


# --------------------------------------------------------------------------------------------------------
# The signal messages: descriptors built from the signal table


@dataclass(frozen=True)
class SignalLayout:
    """Which signals a recording holds and on which message: names in the simulation's order, by kind."""

    state: tuple[str, ...]
    driver: tuple[str, ...]
    wheel: tuple[str, ...]
    units: Mapping[str, str]

    @staticmethod
    def from_shapes(widths: Mapping[str, int], units: Mapping[str, str]) -> SignalLayout:
        """``widths``: signal -> values per sample (0 for a scalar, 4 for a per-wheel signal), in order.

        ``units``: signal -> unit string (e.g. "rad/s"), as written into the recording.
        """
        for name, w in widths.items():
            if name == "t":
                raise ValueError("a signal must not be called 't' (the time field)")
            if not _NAME.match(name):
                raise ValueError(f"signal name {name!r} is not an identifier (letters, digits, _)")
            if w not in (0, len(WHEELS)):
                raise ValueError(f"signal {name!r} must have one value per sample or one per wheel "
                                 f"({len(WHEELS)}), got {w}")
        return SignalLayout(
            state=tuple(k for k, w in widths.items() if not w and k not in DRIVER_SIGNALS),
            driver=tuple(k for k, w in widths.items() if not w and k in DRIVER_SIGNALS),
            wheel=tuple(k for k, w in widths.items() if w),
            units={k: units.get(k, SIGNALS.get(k, ("-",))[0]) for k in widths})


def _comment(name: str, unit: str) -> str:
    return f" {name} [{unit}]"


def recording_file(layout: SignalLayout) -> descriptor_pb2.FileDescriptorProto:
    """The ``suspopt/recording.proto`` file of a recording: VehicleState, DriverControls, WheelState and
    WheelStates, one ``double`` field per signal (numbered in the simulation's order), the unit of each
    in its comment (the descriptor's source info, which tools show and :func:`proto_text` writes).

    ``layout``: the signal layout of the recording.
    """
    D = descriptor_pb2.FieldDescriptorProto
    fdp = descriptor_pb2.FileDescriptorProto(name=PROTO_FILE, package=PACKAGE, syntax="proto3")
    info = fdp.source_code_info

    def message(name: str, doc: str, fields: list[tuple[str, str, str | None]]):
        index = len(fdp.message_type)
        m = fdp.message_type.add(name=name)
        info.location.add(path=[4, index], leading_comments=f" {doc}\n")
        for j, (fname, comment, type_name) in enumerate(fields):
            if type_name is None:
                m.field.add(name=fname, number=j + 1, type=D.TYPE_DOUBLE, label=D.LABEL_OPTIONAL)
            else:
                m.field.add(name=fname, number=j + 1, type=D.TYPE_MESSAGE, label=D.LABEL_OPTIONAL,
                            type_name=f".{PACKAGE}.{type_name}")
            info.location.add(path=[4, index, 2, j], trailing_comments=comment)

    u = layout.units
    time_field = ("t", " simulated time [s]", None)
    message("VehicleState", "Vehicle state at one sample (SI units, radians).",
            [time_field] + [(k, _comment(k, u[k]), None) for k in layout.state])
    message("DriverControls", "Steering and driver targets at one sample.",
            [time_field] + [(k, _comment(k, u[k]), None) for k in layout.driver])
    message("WheelState", "Signals of one wheel at one sample.",
            [(k, _comment(k, u[k]), None) for k in layout.wheel])
    message("WheelStates", f"The per-wheel signals at one sample, wheel by wheel ({', '.join(WHEELS)}).",
            [time_field] + [(w, f" wheel {w}", "WheelState") for w in WHEELS])
    return fdp


def proto_text(fdp: descriptor_pb2.FileDescriptorProto) -> str:
    """The ``.proto`` source of a file built by :func:`recording_file` (with its comments).

    ``fdp``: the file descriptor of :func:`recording_file`.
    """
    comments = {tuple(loc.path): (loc.leading_comments, loc.trailing_comments)
                for loc in fdp.source_code_info.location}
    types = {descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE: "double"}
    out = [f'// {fdp.name}: the signal messages of a suspopt recording ({FORMAT}).',
           "// Generated from the signal table (pipeline.mcap_io.recording_file); do not edit by hand.",
           f'syntax = "{fdp.syntax}";', "", f"package {fdp.package};", ""]
    for i, m in enumerate(fdp.message_type):
        lead = comments.get((4, i), ("", ""))[0].strip()
        if lead:
            out.append(f"// {lead}")
        out.append(f"message {m.name} {{")
        for j, f in enumerate(m.field):
            typ = types.get(f.type) or f.type_name.rsplit(".", 1)[-1]
            tail = comments.get((4, i, 2, j), ("", ""))[1].strip()
            out.append(f"  {typ} {f.name} = {f.number};" + (f"  // {tail}" if tail else ""))
        out.append("}")
        out.append("")
    return "\n".join(out)


def standard_layout() -> SignalLayout:
    """The signals every full-car run records (``fullcar_bullet.run_record.SIGNALS`` and the sampler's
    extras), in the simulation's order: what the shipped ``recording.proto`` describes."""
    from fullcar_bullet.sampling import EXTRA_SIGNALS

    table = {**SIGNALS, **EXTRA_SIGNALS}
    return SignalLayout.from_shapes({k: (shape[0] if shape else 0) for k, (_, shape) in table.items()},
                                    {k: unit for k, (unit, _) in table.items()})


def _classes(fdp: descriptor_pb2.FileDescriptorProto) -> dict[str, type]:
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    return {m.name: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{fdp.package}.{m.name}"))
            for m in fdp.message_type}


def _varint(v: int) -> bytes:
    out = bytearray()
    while True:
        b = v & 0x7F
        v >>= 7
        if v:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


class _FixedLayout:
    """The wire layout of a Protobuf message whose fields are doubles or messages of doubles, every field
    present: the bytes are fixed except the 8 of each double, so n messages are one numpy structured array.

    ``paths`` are the double fields in wire order ("t", "FL.Fz", ...), the columns of :meth:`encode` and
    :meth:`decode`.
    """

    def __init__(self, descriptor):
        self.descriptor = descriptor
        self.paths: list[str] = []
        pieces = self._pieces(descriptor, "")
        fields, self._constants = [], []
        for k, p in enumerate(pieces):
            if isinstance(p, bytes):
                fields.append((f"c{k}", np.uint8, (len(p),)))
                self._constants.append((f"c{k}", np.frombuffer(p, dtype=np.uint8)))
            else:
                fields.append((f"d{p}", "<f8"))
        self.dtype = np.dtype(fields)

    def _pieces(self, descriptor, prefix: str) -> list:
        out: list = []
        for f in descriptor.fields:
            if f.type == f.TYPE_DOUBLE:
                out += [_varint(f.number << 3 | 1), len(self.paths)]
                self.paths.append(prefix + f.name)
            elif f.type == f.TYPE_MESSAGE:
                sub = self._pieces(f.message_type, f"{prefix}{f.name}.")
                size = sum(len(p) if isinstance(p, bytes) else 8 for p in sub)
                out += [_varint(f.number << 3 | 2) + _varint(size)] + sub
            else:
                raise ValueError(f"{descriptor.full_name}.{f.name}: only double and message fields have a fixed layout")
        merged: list = []
        for p in out:  # adjacent constants make one piece
            if isinstance(p, bytes) and merged and isinstance(merged[-1], bytes):
                merged[-1] += p
            else:
                merged.append(p)
        return merged

    def template(self) -> tuple[np.ndarray, np.ndarray]:
        """(a message's constant bytes as one row, the byte positions of its doubles in ``paths`` order): what
        :class:`_SampleRecords` fills in."""
        if not hasattr(self, "_template"):
            t = np.zeros(1, dtype=self.dtype)
            for name, value in self._constants:
                t[name] = value
            self._template = t.view(np.uint8).copy()
            self._double_bytes = np.concatenate([np.arange(8) + self.dtype.fields[f"d{k}"][1]
                                                 for k in range(len(self.paths))]) if self.paths else \
                np.zeros(0, dtype=np.int64)
        return self._template, self._double_bytes

    def encode(self, columns: np.ndarray) -> list[bytes]:
        """The n messages with the values ``columns`` (n, len(paths)), one bytes object each."""
        n = columns.shape[0]
        if columns.shape != (n, len(self.paths)):
            raise ValueError(f"expected ({n}, {len(self.paths)}) values, got {columns.shape}")
        a = np.empty(n, dtype=self.dtype)
        for name, value in self._constants:
            a[name] = value
        for k in range(len(self.paths)):
            a[f"d{k}"] = columns[:, k]
        data, size = a.tobytes(), self.dtype.itemsize
        return [data[i:i + size] for i in range(0, n * size, size)]

    def decode(self, messages: Sequence[bytes]) -> np.ndarray | None:
        """(n, len(paths)) values, or None when a message does not have exactly this layout."""
        size = self.dtype.itemsize
        if any(len(m) != size for m in messages):
            return None
        a = np.frombuffer(b"".join(messages), dtype=self.dtype)
        for name, value in self._constants:
            if not (a[name] == value).all():
                return None
        return np.column_stack([a[f"d{k}"] for k in range(len(self.paths))]) if len(a) else \
            np.zeros((0, len(self.paths)))


def _decode_generic(cls, paths: list[str], messages: Sequence[bytes], topic: str) -> np.ndarray:
    """The values at ``paths`` of messages of any valid encoding (absent fields are 0, as in proto3)."""
    out = np.zeros((len(messages), len(paths)))
    steps = [p.split(".") for p in paths]
    for i, data in enumerate(messages):
        try:
            msg = cls.FromString(data)
        except DecodeError as e:
            raise DataFileError(f"{topic}: message {i} is not a valid {cls.DESCRIPTOR.full_name}: {e}") from None
        for j, parts in enumerate(steps):
            v = msg
            for p in parts:
                v = getattr(v, p)
            out[i, j] = v
    return out


# --------------------------------------------------------------------------------------------------------
# foxglove.FrameTransforms for many samples at once


def _varints(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 10) varint bytes of non-negative int64 values and their lengths (n,)."""
    v = np.asarray(v, dtype=np.uint64)
    shifts = np.arange(10, dtype=np.uint64) * np.uint64(7)
    groups = (v[:, None] >> shifts[None, :]) & np.uint64(0x7F)
    length = np.maximum(1, np.sum((v[:, None] >> shifts[None, :]) > 0, axis=1))
    more = np.arange(10)[None, :] < (length[:, None] - 1)
    return (groups | np.where(more, 0x80, 0).astype(np.uint64)).astype(np.uint8), length


def _tf_tail_dtype(child: str) -> tuple[np.dtype, list[tuple[str, np.ndarray]]]:
    """The bytes of a FrameTransform after its timestamp: frame ids, translation and rotation."""
    consts = [b"\x12" + _varint(len(WORLD_FRAME)) + WORLD_FRAME.encode() + b"\x1a" + _varint(len(child))
              + child.encode() + b"\x22\x1b\x09", b"\x11", b"\x19", b"\x2a\x24\x09", b"\x11", b"\x19", b"\x21"]
    fields, values = [], []
    for k, c in enumerate(consts):
        fields += [(f"c{k}", np.uint8, (len(c),)), (f"d{k}", "<f8")]
        values.append((f"c{k}", np.frombuffer(c, dtype=np.uint8)))
    return np.dtype(fields), values


@cache
def _tf_tails() -> list[tuple[np.dtype, list]]:
    return [_tf_tail_dtype(child) for child in (BODY_FRAME, *WHEEL_FRAMES)]


@cache
def _tf_templates() -> list[tuple[np.ndarray, np.ndarray]]:
    """Per frame, the tail's constant bytes as one row and the byte positions of its seven doubles."""
    out = []
    for dtype, consts in _tf_tails():
        t = np.zeros(1, dtype=dtype)
        for name, value in consts:
            t[name] = value
        out.append((t.view(np.uint8).copy(), np.concatenate([np.arange(8) + dtype.fields[f"d{k}"][1]
                                                             for k in range(7)])))
    return out


def _frame_transform_rows(ns: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bytes of the ``foxglove.FrameTransforms`` messages of :func:`encode_frame_transforms`, one row per
    sample padded to the longest timestamps, and the mask of the bytes that are the message's (n, width)."""
    n = len(ns)
    sec, nsec = np.divmod(np.asarray(ns, dtype=np.int64), _NS_PER_S)
    vs, ls = _varints(sec)
    vn, ln = _varints(nsec)
    ts_len = 2 + ls + ln                         # 0x08 sec 0x10 nsec
    values = np.ascontiguousarray(poses, dtype="<f8").view(np.uint8).reshape(n, poses.shape[1], 56)
    ms, mn = np.arange(10)[None, :] < ls[:, None], np.arange(10)[None, :] < ln[:, None]
    parts, masks = [], []
    for j, (template, doubles) in enumerate(_tf_templates()):
        size = template.shape[-1]
        tail = np.empty((n, size), dtype=np.uint8)
        tail[:] = template
        tail[:, doubles] = values[:, j]
        ft_len = 2 + ts_len + size     # 0x0a len timestamp + tail
        if ft_len.max() > 127:
            raise ValueError("frame transform longer than 127 bytes")  # the frame names are short
        head = np.empty((n, 5), dtype=np.uint8)
        head[:, 0], head[:, 1], head[:, 2], head[:, 3], head[:, 4] = 0x0A, ft_len, 0x0A, ts_len, 0x08
        parts += [head, vs, np.full((n, 1), 0x10, np.uint8), vn, tail]
        masks += [np.ones((n, 5), bool), ms, np.ones((n, 1), bool), mn, np.ones((n, size), bool)]
    return np.concatenate(parts, axis=1), np.concatenate(masks, axis=1)


def encode_frame_transforms(ns: np.ndarray, poses: np.ndarray) -> list[bytes]:
    """``foxglove.FrameTransforms`` messages: for sample i at ``ns[i]`` [ns], world -> chassis and world ->
    each wheel link with ``poses[i, j]`` = x, y, z [m], qx, qy, qz, qw (j = body, FL, FR, RL, RR)."""
    if len(ns) == 0:
        return []
    full, mask = _frame_transform_rows(ns, poses)
    data = full[mask].tobytes()
    ends = np.cumsum(mask.sum(axis=1))
    starts = np.concatenate([[0], ends[:-1]])
    return [data[a:b] for a, b in zip(starts.tolist(), ends.tolist())]


@cache
def _tf_dtype(ts_len: int) -> tuple[np.dtype, list[tuple[str, np.ndarray]]]:
    """The bytes of a /tf message as :func:`encode_frame_transforms` writes it, with timestamps of
    ``ts_len`` bytes (the varints of the seconds and nanoseconds with their tags), and its constant pieces:
    per transform the field tags and lengths, the timestamp (not decoded: the poses do not need it) and the
    tail (frame ids, translation, rotation)."""
    fields, consts = [], []
    for j, (tail, tail_consts) in enumerate(_tf_tails()):
        head = np.array([0x0A, 2 + ts_len + tail.itemsize, 0x0A, ts_len], dtype=np.uint8)
        fields += [(f"h{j}", np.uint8, (4,)), (f"s{j}", np.uint8, (ts_len,))]
        consts.append((f"h{j}", head))
        for name in tail.names:
            sub = tail.fields[name][0]
            fields.append((f"t{j}{name}", sub))
        consts += [(f"t{j}{name}", value) for name, value in tail_consts]
    return np.dtype(fields), consts


def _decode_tf_fixed(messages: Sequence[bytes]) -> np.ndarray | None:
    """(n, 5, 7) poses of /tf messages that have exactly the layout :func:`encode_frame_transforms` writes,
    decoded in bulk (messages of one length share their timestamps' length); None if one does not."""
    n = len(messages)
    lengths = np.fromiter(map(len, messages), dtype=np.int64, count=n)
    fixed = sum(4 + tail.itemsize for tail, _ in _tf_tails())
    out = np.empty((n, 1 + len(WHEEL_FRAMES), 7))
    for length in np.unique(lengths).tolist():
        ts_len, rest = divmod(length - fixed, 1 + len(WHEEL_FRAMES))
        if rest or ts_len < 4 or 2 + ts_len + max(t.itemsize for t, _ in _tf_tails()) > 127:
            return None
        dtype, consts = _tf_dtype(ts_len)
        rows = np.flatnonzero(lengths == length)
        a = np.frombuffer(b"".join([messages[i] for i in rows.tolist()]), dtype=dtype)
        if not all((a[name] == value).all() for name, value in consts):
            return None
        for j in range(1 + len(WHEEL_FRAMES)):
            for k in range(7):
                out[rows, j, k] = a[f"t{j}d{k}"]
    return out


def decode_frame_transforms(messages: Sequence[bytes]) -> np.ndarray:
    """(n, 5, 7) poses x, y, z, qx, qy, qz, qw of chassis, fl_wheel ... rr_wheel from /tf messages: in
    bulk when they have the layout this module writes, else message by message with the Protobuf parser.

    ``messages``: the payloads of the /tf messages.
    """
    frames = (BODY_FRAME, *WHEEL_FRAMES)
    fixed = _decode_tf_fixed(messages) if len(messages) else None
    if fixed is not None:
        return fixed
    out = np.zeros((len(messages), len(frames), 7))
    for i, data in enumerate(messages):
        try:
            msg = FrameTransforms.FromString(data)
        except DecodeError as e:
            raise DataFileError(f"{TOPIC_TF}: message {i} is not a valid {SCHEMA_TF}: {e}") from None
        if [tf.child_frame_id for tf in msg.transforms] != list(frames):
            raise DataFileError(f"{TOPIC_TF}: every message must hold the transforms of {frames} in this order")
        for j, tf in enumerate(msg.transforms):
            a, r = tf.translation, tf.rotation
            out[i, j] = (a.x, a.y, a.z, r.x, r.y, r.z, r.w)
    return out


# --------------------------------------------------------------------------------------------------------
# The scene (foxglove.SceneUpdate)


def body_box_centre(header: RunHeader, body_pose0: np.ndarray, wheel_poses0: np.ndarray) -> list[float]:
    """Centre of the drawn body box in the body frame [m]: the header gives only the box size, so place it
    over the middle of the wheelbase with its floor at wheel-centre height, as at the first sample.

    ``header``: the run's header; ``body_pose0``: body pose at the first sample (x, y, z, qx, qy, qz, qw) [m,
    quaternion]; ``wheel_poses0``: wheel poses at the first sample (4, 7) [m, quaternion].
    """
    wheels = _rotate_inverse(body_pose0[3:], wheel_poses0[:, :3] - body_pose0[:3])    # wheel centres, body frame
    floor = header.wheel_radius - body_pose0[2]      # wheel-centre height above z = 0, in the body frame
    return [float(wheels[:, 0].mean()), 0.0, float(floor + header.vehicle_box[2] / 2)]


def _rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by the inverse of unit quaternions q (..., 4), x y z w."""
    u, w = -q[..., :3], q[..., 3:]
    tt = 2.0 * np.cross(u, v)
    return v + w * tt + np.cross(u, tt)


def _colour(target, rgb, alpha: float = 1.0) -> None:
    target.r, target.g, target.b, target.a = unit_colour(rgb, alpha)


def _entity(scene: SceneUpdate, entity_id: str, frame: str = WORLD_FRAME, locked: bool = False):
    e = scene.entities.add(id=entity_id, frame_id=frame, frame_locked=locked)
    return e


# a LinePrimitive's point as the wire carries it: field 5, a Point3 of 27 bytes with its x, y, z (fields 1-3)
# all written; _line parses a path's points from these bytes, which gives the message the values that setting
# each point's fields gives it (and so the same serialisation), in C instead of a Python step per point
_POINT_WIRE = np.dtype([("tag", "u1", (2,)), ("tx", "u1"), ("x", "<f8"), ("ty", "u1"), ("y", "<f8"), ("tz", "u1"),
                        ("z", "<f8")])


def _line(entity, points: np.ndarray, rgb, thickness: float, z: float) -> None:
    line = entity.lines.add(type=0, thickness=thickness, scale_invariant=False)  # LINE_STRIP
    line.pose.orientation.w = 1.0
    xy = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    wire = np.empty(len(xy), dtype=_POINT_WIRE)
    wire["tag"], wire["tx"], wire["ty"], wire["tz"] = (5 << 3 | 2, 27), 1 << 3 | 1, 2 << 3 | 1, 3 << 3 | 1
    wire["x"], wire["y"], wire["z"] = xy[:, 0], xy[:, 1], z
    line.MergeFromString(wire.tobytes())
    _colour(line.color, rgb)


def course_scene(cones: np.ndarray, path: np.ndarray) -> SceneUpdate:
    """The cones (cone-shaped cylinders standing on the road) and the reference path, frame ``world``.

    ``cones``: cone positions (x, y) [m], any shape that reshapes to (n, 2); ``path``: the reference path's
    points (x, y) [m], likewise.
    """
    scene = SceneUpdate()
    cones = np.asarray(cones, dtype=np.float64).reshape(-1, 2)
    e = _entity(scene, "cones")
    for x, y in cones.tolist():
        c = e.cylinders.add(bottom_scale=1.0, top_scale=0.0)
        c.pose.position.x, c.pose.position.y, c.pose.position.z = x, y, CONE_HEIGHT / 2
        c.pose.orientation.w = 1.0
        c.size.x = c.size.y = CONE_BASE_DIAMETER
        c.size.z = CONE_HEIGHT
        _colour(c.color, CONE_COLOUR)
    e = _entity(scene, "reference_path")
    if len(np.asarray(path).reshape(-1, 2)):
        _line(e, path, PATH_COLOUR, 0.05, 0.01)
    return scene


def vehicle_scene(header: RunHeader, body_pose0: np.ndarray, wheel_poses0: np.ndarray) -> SceneUpdate:
    """The body box (in the set's colour) locked to ``chassis`` and a tyre cylinder locked to each wheel.

    ``header``: the run's header (box size, wheel radius, suspension set); ``body_pose0``: body pose at the
    first sample (x, y, z, qx, qy, qz, qw) [m, quaternion]; ``wheel_poses0``: wheel poses at the first sample
    (4, 7) [m, quaternion].
    """
    scene = SceneUpdate()
    e = _entity(scene, "body", BODY_FRAME, locked=True)
    box = e.cubes.add()
    box.pose.position.x, box.pose.position.y, box.pose.position.z = body_box_centre(header, body_pose0,
                                                                                     wheel_poses0)
    box.pose.orientation.w = 1.0
    box.size.x, box.size.y, box.size.z = header.vehicle_box
    _colour(box.color, set_colour(header.suspension), 0.85)
    s = float(np.sqrt(0.5))
    for frame in WHEEL_FRAMES:
        e = _entity(scene, frame, frame, locked=True)
        c = e.cylinders.add(bottom_scale=1.0, top_scale=1.0)
        # a cylinder's axis is its local z: turn it onto the wheel's spin axis y
        c.pose.orientation.x, c.pose.orientation.w = s, s
        c.size.x = c.size.y = 2.0 * header.wheel_radius
        c.size.z = header.wheel_width
        _colour(c.color, TYRE_COLOUR)
    return scene


def road_scene(header: RunHeader, body_pose: np.ndarray) -> SceneUpdate:
    """A road slab under all that was driven and the course, and the path the CG drove.

    ``header``: the run's header (cones and reference path); ``body_pose``: body poses of the run (n, 7) [m,
    quaternion].
    """
    scene = SceneUpdate()
    xy = [a for a in (body_pose[:, :2], header.cones.reshape(-1, 2), header.path.reshape(-1, 2)) if len(a)]
    xy = np.concatenate(xy or [np.zeros((1, 2))])
    lo, hi = xy.min(axis=0) - (10.0, 5.0), xy.max(axis=0) + (10.0, 5.0)
    e = _entity(scene, "road")
    slab = e.cubes.add()
    (slab.pose.position.x, slab.pose.position.y), slab.pose.position.z = ((lo + hi) / 2).tolist(), -0.01
    slab.pose.orientation.w = 1.0
    (slab.size.x, slab.size.y), slab.size.z = (hi - lo).tolist(), 0.02
    _colour(slab.color, ROAD_COLOUR)
    e = _entity(scene, "driven_path")
    if len(body_pose) > 1:
        _line(e, body_pose[:, :2], set_colour(header.suspension), 0.06, 0.02)
    return scene


def _log_message(event: dict) -> bytes:
    info = ", ".join(f"{k} {v}" for k, v in event.items() if k not in ("t", "kind"))
    level = Log.WARNING if "hit" in str(event.get("kind", "")) else Log.INFO
    msg = Log(level=level, message=f"{event.get('kind', 'event')}" + (f": {info}" if info else ""), name="suspopt")
    msg.timestamp.FromNanoseconds(int(sim_time_ns(float(event.get("t", 0.0)))))
    return msg.SerializeToString()


# --------------------------------------------------------------------------------------------------------
# Writer


# a message record (mcap's layout): opcode and record length, then channel id, sequence, log and publish time
# [ns] and the payload; the writer packs the whole head, the reader unpacks its parts
_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<HIQ")  # channel id, sequence, log time (the publish time follows)
_MESSAGE_HEAD_SIZE = _MESSAGE_HEAD.size + 8  # up to the payload
_MESSAGE_RECORD = struct.Struct("<BQHIQQ")
assert _MESSAGE_RECORD.size == _RECORD_HEAD.size + _MESSAGE_HEAD_SIZE


class _MessageIndex(MessageIndex):
    """A chunk's message index for one channel, written as mcap's ``MessageIndex`` writes it (the same
    bytes), its (log time, offset) pairs packed in one call instead of two calls a message."""

    def write(self, stream) -> None:
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(self.records) * 16)
        stream.write(np.fromiter(chain.from_iterable(self.records), dtype="<u8", count=2 * len(self.records)).tobytes())
        stream.finish_record()


class _Writer(Writer):
    """mcap's ``Writer`` with :meth:`add_messages`: a block's messages at once, each written as
    ``add_message`` writes it (the same file, byte for byte). ``add_message`` costs about 10 us a message in
    Python (a record object, a record builder call per field, the statistics and index updates one by one);
    a 20 s ride run writes 43,000 messages. The bulk path keeps mcap's chunk builder, indexes, statistics
    and chunk boundaries, through the writer's private state (mcap 1.6); when that is not there (another
    mcap version), it calls ``add_message`` for each message."""

    def add_messages(self, channels: Sequence[int], log_times: Sequence[int], datas: Sequence[bytes],
                     sequences: Sequence[int]) -> None:
        """Add messages in order, as ``add_message(channels[i], log_times[i], datas[i], log_times[i],
        sequences[i])`` would one by one (the publish time is the log time).

        ``channels``: channel ids; ``log_times``: log times [ns]; ``datas``: payloads; ``sequences``: the
        messages' sequence numbers.
        """
        if not len(log_times):
            return
        m = len(log_times)
        sizes = np.fromiter(map(len, datas), dtype=np.int64, count=m)
        heads = _record_heads(np.asarray(channels), sizes, np.asarray(sequences), np.asarray(log_times))
        size = _MESSAGE_RECORD.size
        data = b"".join([p for i, d in enumerate(datas) for p in (heads[i * size:(i + 1) * size], d)])
        self.add_records(np.asarray(channels), np.asarray(log_times, dtype=np.int64), data, sizes + size)

    def add_records(self, channels: np.ndarray, log_times: np.ndarray, data: bytes, sizes: np.ndarray) -> None:
        """Add message records already laid out as ``add_message`` writes them (opcode, length, channel,
        sequence, log and publish time, payload), one after the other in ``data``: the same file, chunk
        boundaries, indexes and statistics, without a Python step per message.

        ``channels``: the records' channel ids (m,); ``log_times``: their log times [ns] (m,); ``data``: the
        records' bytes; ``sizes``: each record's size [B] (m,).
        """
        builder = getattr(self, "_Writer__chunk_builder", None)
        stats = getattr(self, "_Writer__statistics", None)
        limit = getattr(self, "_Writer__chunk_size", None)
        finalize = getattr(self, "_Writer__finalize_chunk", None)
        writer = getattr(builder, "record_writer", None)
        m = len(sizes)
        ends = np.cumsum(sizes)
        starts = ends - sizes
        if builder is None or stats is None or limit is None or finalize is None \
                or not hasattr(writer, "_buffer") or not hasattr(builder, "message_indices"):
            head = _MESSAGE_RECORD.size
            for ch, t, a, b in zip(np.asarray(channels).tolist(), np.asarray(log_times).tolist(), starts.tolist(),
                                   ends.tolist()):
                seq = _MESSAGE_HEAD.unpack_from(data, a + _RECORD_HEAD.size)[1]
                self.add_message(ch, t, data[a + head:b], t, seq)
            return
        if not m:
            return
        channels, times = np.asarray(channels, dtype=np.int64), np.asarray(log_times, dtype=np.int64)
        counts = stats.channel_message_counts
        lo_all, hi_all = int(times.min()), int(times.max())
        stats.message_start_time = lo_all if stats.message_count == 0 else min(stats.message_start_time, lo_all)
        stats.message_end_time = max(stats.message_end_time, hi_all)
        stats.message_count += m
        present, first_at, k = np.unique(channels, return_index=True, return_counts=True)
        for i in np.argsort(first_at).tolist():  # the statistics' channels in the order add_message meets them
            counts[int(present[i])] += int(k[i])
        start = 0
        while start < m:
            # the records up to the one that fills the chunk (add_message then finalises it)
            indices = builder.message_indices
            buffer = builder.record_writer._buffer  # a new one after each chunk
            pos = buffer.tell() - int(starts[start])  # the chunk position of a record is pos + starts
            first = builder.num_messages == 0
            end = min(max(int(np.searchsorted(ends, limit - pos, side="right")), start) + 1, m)
            buffer.write(data[int(starts[start]):int(ends[end - 1])])
            seg_ch, seg_t = channels[start:end], times[start:end]
            present, first_at = np.unique(seg_ch, return_index=True)
            for ch in present[np.argsort(first_at)].tolist():  # the channels in the order add_message meets them
                sel = seg_ch == ch
                index = indices.get(ch)
                if index is None:
                    index = indices[ch] = _MessageIndex(channel_id=ch, records=[])
                index.records.extend(zip(seg_t[sel].tolist(), (starts[start:end][sel] + pos).tolist()))
            lo, hi = int(seg_t.min()), int(seg_t.max())
            builder.message_start_time = lo if first else min(builder.message_start_time, lo)
            builder.message_end_time = max(builder.message_end_time, hi)
            builder.num_messages += end - start
            if builder.count > limit:
                finalize()
            start = end


_RECORD_DTYPE = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                          ("log_time", "<u8"), ("publish_time", "<u8")])
assert _RECORD_DTYPE.itemsize == _MESSAGE_RECORD.size


def _record_heads(channels, sizes, sequences, log_times) -> bytes:
    """The heads of message records (opcode, length, channel, sequence, log time, publish time = log time)
    for payloads of ``sizes`` [B], as ``_MESSAGE_RECORD`` packs them, one after the other."""
    return _record_rows(channels, sizes, sequences, log_times).tobytes()


def _record_rows(channels, sizes, sequences, log_times) -> np.ndarray:
    """:func:`_record_heads` as rows (m, 31) of bytes; each argument an array of m or a scalar."""
    m = np.broadcast(channels, sizes, sequences, log_times).size
    h = np.empty(m, dtype=_RECORD_DTYPE)
    h["op"] = int(Opcode.MESSAGE)
    h["length"] = np.asarray(sizes) + _MESSAGE_HEAD_SIZE
    h["channel"], h["sequence"], h["log_time"] = channels, sequences, log_times
    h["publish_time"] = h["log_time"]
    return h.view(np.uint8).reshape(m, _RECORD_DTYPE.itemsize)


class _SampleRecords:
    """The message records of a sample (the fixed-layout messages, then its /tf message) as one row of bytes, as
    ``add_message`` would write them one after the other: rows of the same timestamp lengths share one template
    (every constant byte: record heads, field tags, frame names), and a block's doubles, sequence numbers, times
    and timestamp varints go into their places in a few indexed copies.

    ``fixed``: (layout, channel id) of each fixed-layout message in record order; ``tf``: the /tf channel id.
    """

    def __init__(self, fixed: list, tf: int):
        self.fixed, self.tf = fixed, tf
        self._templates: dict[tuple[int, int], tuple] = {}

    def _template(self, ls: int, ln: int) -> tuple:
        """(row template, byte positions of the doubles, of the records' sequence numbers (R, 4), of their log
        and publish times (2R, 8), of the seconds' and nanoseconds' varints (5, ls), (5, ln), the records'
        sizes, their channels) for timestamps whose varints have ``ls`` and ``ln`` bytes."""
        key = (ls, ln)
        if key in self._templates:
            return self._templates[key]
        pieces, doubles, seqs, times, sec, nsec, sizes, channels = [], [], [], [], [], [], [], []
        at = 0

        def head(size, channel):
            nonlocal at
            h = _record_rows(channel, size, 0, 0)[0]
            seqs.append(at + 11 + np.arange(4))
            times.extend([at + 15 + np.arange(8), at + 23 + np.arange(8)])
            sizes.append(_MESSAGE_RECORD.size + size)
            channels.append(channel)
            pieces.append(h)
            at += h.size

        for layout, channel in self.fixed:
            constant, positions = layout.template()
            head(constant.size, channel)
            doubles.append(at + positions)
            pieces.append(constant.reshape(-1))
            at += constant.size
        ts_len = 2 + ls + ln
        tails = _tf_templates()
        head(sum(4 + ts_len + template.size for template, _ in tails), self.tf)
        for template, positions in tails:
            ft = np.array([0x0A, 2 + ts_len + template.size, 0x0A, ts_len, 0x08], dtype=np.uint8)
            pieces += [ft, np.zeros(ls, np.uint8), np.array([0x10], np.uint8), np.zeros(ln, np.uint8),
                       template.reshape(-1)]
            sec.append(at + 5 + np.arange(ls))
            nsec.append(at + 6 + ls + np.arange(ln))
            doubles.append(at + 6 + ls + ln + positions)
            at += 6 + ls + ln + template.size
        out = (np.concatenate(pieces), np.concatenate(doubles), np.array(seqs), np.array(times), np.array(sec),
               np.array(nsec), np.array(sizes), np.array(channels))
        self._templates[key] = out
        return out

    def records(self, values: np.ndarray, ns: np.ndarray, seq: np.ndarray) -> tuple:
        """(channels, log times [ns], the records' bytes, their sizes [B]) of n samples: ``values`` (n, K) every
        double of a sample's messages in record order, ``ns`` the samples' times [ns], ``seq`` their sequence
        numbers."""
        n = len(ns)
        sec, nsec = np.divmod(np.asarray(ns, dtype=np.int64), _NS_PER_S)
        vs, ls = _varints(sec)
        vn, ln = _varints(nsec)
        key = ls * 16 + ln
        cuts = [0, *(np.flatnonzero(np.diff(key)) + 1).tolist(), n]  # runs of equal timestamp lengths
        doubles = np.ascontiguousarray(values, dtype="<f8").view(np.uint8).reshape(n, -1)
        seq_bytes = np.asarray(seq, dtype="<u4").view(np.uint8).reshape(n, 1, 4)
        ns_bytes = np.asarray(ns, dtype="<u8").view(np.uint8).reshape(n, 1, 8)
        data, sizes, channels = [], [], []
        for a, b in zip(cuts[:-1], cuts[1:]):
            ls_a, ln_a = int(ls[a]), int(ln[a])
            template, at_doubles, at_seq, at_times, at_sec, at_nsec, size, channel = self._template(ls_a, ln_a)
            rows = np.empty((b - a, template.size), dtype=np.uint8)
            rows[:] = template
            rows[:, at_doubles] = doubles[a:b]
            rows[:, at_seq] = seq_bytes[a:b]
            rows[:, at_times] = ns_bytes[a:b]
            rows[:, at_sec] = vs[a:b, None, :ls_a]
            rows[:, at_nsec] = vn[a:b, None, :ln_a]
            data.append(rows.tobytes())
            sizes.append(np.tile(size, b - a))
            channels.append(np.tile(channel, b - a))
        k = len(self.fixed) + 1
        return (np.concatenate(channels), np.repeat(ns, k), data[0] if len(data) == 1 else b"".join(data),
                np.concatenate(sizes))


class McapRecorder:
    """Writes a full-car run to an MCAP file as it happens (implements ``fullcar_bullet.run_record.Recorder``).

    ``begin(header)`` opens ``path`` and writes the metadata, the URDF and the course; ``append(block)`` writes
    one message per sample on ``/vehicle/state``, ``/driver/controls``, ``/vehicle/wheels`` and ``/tf``;
    ``end(record)`` writes the samples of ``record`` not appended yet, the events, the road and the driven
    path and the summary, and finishes the file. Use it as a context manager (or call ``close()``) so that
    the file is finished even when the run raises before ``end``.

    chunk_size: bytes of messages per compressed chunk before it is written out [B].
    flush_interval: the chunk in progress is written out once it holds this much simulated time [s];
        0 flushes after every appended block. A killed run loses at most this plus one block.
    compression: of the chunks, "lz4" (fast), "zstd" (smaller) or "none".
    """

    def __init__(self, path: str | Path, *, chunk_size: int = 256 * 1024, flush_interval: float = 0.0,
                 compression: str = "lz4"):
        self.path = Path(path)
        self.chunk_size = int(chunk_size)
        self.flush_interval = float(flush_interval)
        try:
            self._compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                                 "none": CompressionType.NONE}[compression]
        except KeyError:
            raise ValueError(f"compression must be 'zstd', 'lz4' or 'none', not {compression!r}") from None
        self._file = None
        self._writer: Writer | None = None
        self._finished = False
        self._header: RunHeader | None = None
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._layout: SignalLayout | None = None
        self._encoders: dict[str, _FixedLayout] = {}
        self._rows: _SampleRecords | None = None
        self._n_written = 0
        self._last_t: float | None = None
        self._last_ns = 0
        self._flushed_t: float | None = None
        self._tmp: Path | None = None
        self._ended = False

    # -- context manager -----------------------------------------------------------------------------
    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    @property
    def samples_written(self) -> int:
        return self._n_written

    # -- Recorder protocol -----------------------------------------------------------------------------
    def begin(self, header: RunHeader) -> None:
        """Open the file (under its partial name) and write the metadata, the URDF and the course.

        ``header``: the run's header.
        """
        if self._writer is not None or self._finished:
            raise RuntimeError(f"{self.path}: begin() called twice")
        self._header = header
        # written under a temporary name beside the final one, renamed by close(): the final name only
        # ever holds a finished recording; a killed writer leaves <name>.<pid>.partial (readable, see
        # read_recording), a run interrupted before end() <name>.partial
        self._tmp = partial_path(self.path)
        self._file = open(self._tmp, "wb")     # closed in close()
        w = self._writer = _Writer(self._file, chunk_size=self.chunk_size, compression=self._compression)
        prov = provenance()
        w.start(profile="", library=f"suspopt {prov['software_version']} (pipeline.mcap_io)")
        w.add_metadata(META_PROVENANCE, {"format": FORMAT, **prov,
                                         "created_utc": datetime.now(UTC).isoformat(timespec="seconds")})
        w.add_metadata(META_HEADER, _header_metadata(header))
        w.add_metadata(META_RUN, _run_metadata(header.metadata))
        if header.urdf:
            robot = re.search(r'<robot\s+name="([^"]+)"', header.urdf)
            w.add_attachment(0, 0, f"{robot.group(1) if robot else 'vehicle'}.urdf", "application/xml",
                             header.urdf.encode())
        self._register_known(TOPIC_SCENE, SceneUpdate, {"units": "m"})
        self._register_known(TOPIC_EVENTS, Log)
        self._add(TOPIC_SCENE, 0, course_scene(header.cones, header.path).SerializeToString())
        self._flush()

    def append(self, block: RecordBlock) -> None:
        """Write one block of samples as messages on the recording's channels.

        ``block``: the next block of samples, in time order.
        """
        if self._writer is None:
            raise RuntimeError(f"{self.path}: append() before begin() or after end()")
        t = np.asarray(block.t, dtype=np.float64)
        n = t.shape[0]
        if t.ndim != 1:
            raise ValueError(f"block.t must be 1-D, got shape {t.shape}")
        if n == 0:
            return
        body = np.asarray(block.body_pose, dtype=np.float64)
        wheels = np.asarray(block.wheel_poses, dtype=np.float64)
        if body.shape != (n, 7) or wheels.shape != (n, len(WHEELS), 7):
            raise ValueError(f"block poses must be ({n}, 7) and ({n}, 4, 7), got {body.shape} and {wheels.shape}")
        first = self._layout is None
        if first:
            self._setup_signal_channels(block.signals, n)
        lay = self._layout
        expected = set(lay.state) | set(lay.driver) | set(lay.wheel)
        if set(block.signals) != expected:
            raise ValueError(f"block signals {sorted(block.signals)} differ from the first block's "
                             f"{sorted(expected)}")
        ns = sim_time_ns(t)
        if ns[0] < 0 or (self._last_t is not None and t[0] <= self._last_t) or np.any(np.diff(t) <= 0):
            raise ValueError(f"sample times must be >= 0 and increasing; block starts at t = {t[0]!r} s")
        sig = block.signals
        if first:
            self._add(TOPIC_SCENE, int(ns[0]), vehicle_scene(self._header, body[0], wheels[0]).SerializeToString())
        # every double of a sample's four messages in the order the records hold them: state, driver and wheel
        # messages (t, then their signals), the /tf poses
        columns = [t, *(self._column(sig, k, n, 0) for k in lay.state)]
        if lay.driver:
            columns += [t, *(self._column(sig, k, n, 0) for k in lay.driver)]
        per_wheel = [self._column(sig, k, n, len(WHEELS)) for k in lay.wheel]
        columns += [t, np.stack(per_wheel, axis=2).reshape(n, -1) if per_wheel else np.zeros((n, 0)), body,
                    wheels.reshape(n, -1)]
        values = np.column_stack(columns)
        self._writer.add_records(*self._rows.records(values, ns, np.arange(self._n_written, self._n_written + n)))
        self._n_written += n
        self._last_t = float(t[-1])
        self._last_ns = int(ns[-1])
        if self._flushed_t is None or self._last_t - self._flushed_t >= self.flush_interval:
            self._flush()

    def end(self, record: RunRecord) -> None:
        """Write what ``record`` holds beyond the appended blocks, then the summary; finish the file."""
        if self._writer is None:
            if self._finished:
                return
            self.begin(record.header)
        try:
            try:
                k = self._n_written
                if len(record.t) > k:
                    self.append(RecordBlock(record.t[k:], {n: v[k:] for n, v in record.signals.items()},
                                            record.body_pose[k:], record.wheel_poses[k:]))
                if self._layout is None:              # a run without samples still gets its channels
                    self._setup_signal_channels(record.signals, 0)
                self._add(TOPIC_SCENE, 0, road_scene(self._header, record.body_pose).SerializeToString())
                for event in record.events:
                    self._add(TOPIC_EVENTS, int(sim_time_ns(float(event.get("t", 0.0)))), _log_message(event))
            finally:
                self._writer.add_metadata(META_SUMMARY, {"summary": _dumps(record.summary),
                                                         "events": _dumps(record.events)})
                self._ended = True
        finally:
            self.close()

    def close(self) -> None:
        """Finish the file (summary section and footer) and close it; safe to call more than once."""
        if self._finished:
            return
        self._finished = True
        try:
            if self._writer is not None:
                self._writer.finish()
        finally:
            self._writer = None
            if self._file is not None:
                self._file.close()
                self._file = None
                final = self.path if self._ended else self.path.with_name(self.path.name + PARTIAL_SUFFIX)
                os.replace(self._tmp, final)

    # -- internals -------------------------------------------------------------------------------------
    def _register(self, topic: str, schema_name: str, fds: descriptor_pb2.FileDescriptorSet,
                  metadata: dict | None = None) -> None:
        sid = self._writer.register_schema(name=schema_name, encoding="protobuf", data=fds.SerializeToString())
        self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding="protobuf",
                                                              schema_id=sid, metadata=metadata or {})
        self._seq[topic] = 0

    def _register_known(self, topic: str, cls, metadata: dict | None = None) -> None:
        self._register(topic, cls.DESCRIPTOR.full_name, build_file_descriptor_set(cls), metadata)

    def _add(self, topic: str, log_time: int, data: bytes) -> None:
        seq = self._seq[topic]
        self._writer.add_message(self._channels[topic], log_time, data, log_time, seq)
        self._seq[topic] = seq + 1

    def _setup_signal_channels(self, signals: Mapping[str, np.ndarray], n: int) -> None:
        widths = {}
        for name, arr in signals.items():
            shape = np.shape(arr)
            if len(shape) not in (1, 2) or shape[0] != n:
                raise ValueError(f"signal {name!r} must have shape ({n},) or ({n}, {len(WHEELS)}), got {shape}")
            widths[name] = shape[1] if len(shape) == 2 else 0
        lay = self._layout = SignalLayout.from_shapes(widths, self._header.units)
        fdp = recording_file(lay)
        fds = descriptor_pb2.FileDescriptorSet(file=[fdp])
        classes = _classes(fdp)
        unit_meta = {"t": "s", **lay.units}
        order = json.dumps(list(signals))
        for topic, schema, names in ((TOPIC_STATE, SCHEMA_STATE, lay.state), (TOPIC_DRIVER, SCHEMA_DRIVER, lay.driver),
                                     (TOPIC_WHEELS, SCHEMA_WHEELS, lay.wheel)):
            if topic == TOPIC_DRIVER and not names:
                continue
            meta = {"units": json.dumps({k: unit_meta[k] for k in ["t", *names]}), "signals": order}
            self._register(topic, schema, fds, meta)
            self._encoders[topic] = _FixedLayout(classes[schema.rsplit(".", 1)[1]].DESCRIPTOR)
        self._register_known(TOPIC_TF, FrameTransforms, {
            "units": "m (translation), unit quaternion x y z w (rotation)",
            "frames": json.dumps([BODY_FRAME, *WHEEL_FRAMES])})
        self._rows = _SampleRecords([(self._encoders[tp], self._channels[tp])
                                     for tp in (TOPIC_STATE, TOPIC_DRIVER, TOPIC_WHEELS) if tp in self._encoders],
                                    self._channels[TOPIC_TF])

    def _column(self, signals: Mapping[str, np.ndarray], name: str, n: int, width: int) -> np.ndarray:
        arr = np.asarray(signals[name], dtype=np.float64)
        shape = (n, width) if width else (n,)
        if arr.shape != shape:
            raise ValueError(f"signal {name!r} must have shape {shape} in this block, got {arr.shape}")
        return arr

    def _flush(self) -> None:
        self._writer.flush()        # writes the chunk in progress and flushes the file object
        self._flushed_t = self._last_t


def _header_metadata(h: RunHeader) -> dict[str, str]:
    return {"format": FORMAT, "manoeuvre": h.manoeuvre, "suspension": h.suspension, "dt": repr(float(h.dt)),
            "sample_dt": repr(float(h.sample_dt)), "units": json.dumps(dict(h.units)),
            "vehicle_box": json.dumps([float(v) for v in h.vehicle_box]),
            "wheel_radius": repr(float(h.wheel_radius)), "wheel_width": repr(float(h.wheel_width)),
            "json_keys": json.dumps([str(k) for k, v in h.metadata.items() if not isinstance(v, str)])}


def _run_metadata(metadata: Mapping) -> dict[str, str]:
    """The run's metadata as MCAP metadata: text stays text, anything else is JSON (``json_keys`` in the
    header record names those keys, so the reader gives back exactly what was written)."""
    return {str(k): v if isinstance(v, str) else _dumps(v) for k, v in metadata.items()}


def write_record(record: RunRecord, path: str | Path, **options) -> Path:
    """Write a finished run to ``path`` in one go (options as for :class:`McapRecorder`).

    ``record``: the finished run; ``path``: the MCAP file to write; ``options``: keyword options of
    :class:`McapRecorder` (chunk size, flush interval, compression).
    """
    with McapRecorder(path, **options) as rec:
        rec.begin(record.header)
        rec.end(record)
    return Path(path)


# --------------------------------------------------------------------------------------------------------
# Reader


@dataclass
class _Contents:
    """What a file holds, by topic, in file order: the payloads and log times [ns] of the messages."""

    channels: dict[str, tuple[Channel, Schema | None]] = field(default_factory=dict)
    messages: dict[str, list[bytes]] = field(default_factory=dict)
    log_times: dict[str, list[int]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[Attachment] = field(default_factory=list)
    truncated: str = ""                        # why a linear scan stopped early ("" if the file is complete)

    def add_channel(self, channel: Channel, schema: Schema | None) -> None:
        self.channels.setdefault(channel.topic, (channel, schema))
        self.messages.setdefault(channel.topic, [])
        self.log_times.setdefault(channel.topic, [])


def _check_file(path: Path) -> None:
    if not path.exists():
        raise DataFileError(f"{path}: no such file")
    if not path.is_file():
        raise DataFileError(f"{path}: not a file")
    with open(path, "rb") as f:
        magic = f.read(len(_MCAP_MAGIC))
    if magic != _MCAP_MAGIC:
        raise DataFileError(f"{path}: not an MCAP file (it does not start with the MCAP magic bytes)")


def _chunk_records(chunk: Chunk) -> bytes:
    """The uncompressed records of a chunk, as mcap's own reader decompresses them."""
    if chunk.compression == "lz4":
        return lz4.frame.decompress(chunk.data)
    if chunk.compression == "zstd":
        return zstandard.decompress(chunk.data, chunk.uncompressed_size)
    if chunk.compression == "":
        return chunk.data
    raise mcap.exceptions.McapError(f"unknown chunk compression {chunk.compression!r}")


def _split_messages(records: bytes, wanted: dict[int, tuple[list, list]]) -> None:
    """Append the payload and log time of every message record in ``records`` (a chunk's records) on a
    channel of ``wanted`` (channel id -> (payloads, log times)). Other records (schemas, channels) and
    channels are skipped; mcap's reader builds a record object per message, which costs most of a read."""
    pos, end = 0, len(records)
    record_head, message_head = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    head_size, message = _RECORD_HEAD.size, int(Opcode.MESSAGE)
    while pos < end:
        op, length = record_head(records, pos)
        pos += head_size
        if op == message:
            channel, _seq, log_time = message_head(records, pos)
            dst = wanted.get(channel)
            if dst is not None:
                dst[0].append(records[pos + _MESSAGE_HEAD_SIZE:pos + length])
                dst[1].append(log_time)
        pos += length
    if pos != end:
        raise mcap.exceptions.McapError("a chunk's last record runs past its end")


def _read_finished(path: Path, keep=None) -> _Contents:
    """Read a complete file with the seeking reader (needs the footer and summary section): the messages of
    the channels ``keep(topic, schema)`` is true for (None: all), chunk by chunk in file order. The chunks
    are found by the summary's chunk index and split into messages here; a file without chunks (or whose
    chunks do not hold the messages its statistics count) is read through mcap's message iterator."""
    out = _Contents()
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            raise mcap.exceptions.McapError("file has no summary section")
        wanted = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            out.add_channel(ch, schema)
            if keep is None or keep(ch.topic, schema):
                wanted[cid] = (out.messages[ch.topic], out.log_times[ch.topic])
        stats = summary.statistics
        fast = bool(summary.chunk_indexes)
        if fast:
            for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                f.seek(index.chunk_start_offset + 1 + 8)
                _split_messages(_chunk_records(Chunk.read(ReadDataStream(f))), wanted)
            fast = stats is None or all(len(wanted[c][0]) == stats.channel_message_counts.get(c, 0) for c in wanted)
        if not fast:
            for datas, times in wanted.values():
                datas.clear()
                times.clear()
            topics = [summary.channels[c].topic for c in wanted]
            for _schema, ch, msg in reader.iter_messages(topics=topics, log_time_order=False):
                out.messages[ch.topic].append(msg.data)
                out.log_times[ch.topic].append(msg.log_time)
        for m in reader.iter_metadata():
            out.metadata[m.name] = dict(m.metadata)
        out.attachments = list(reader.iter_attachments())
    return out


def _scan(path: Path, keep=None) -> _Contents:
    """Linear scan of every record up to the first damaged or missing one (a killed writer leaves a file
    without footer, possibly ending in the middle of a chunk); the messages of the channels ``keep(topic,
    schema)`` is true for (None: all)."""
    out = _Contents()
    kept: set[int] = set()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                    out.add_channel(rec, schemas.get(rec.schema_id))
                    if keep is None or keep(rec.topic, schemas.get(rec.schema_id)):
                        kept.add(rec.id)
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is not None and rec.channel_id in kept:
                        out.messages[ch.topic].append(rec.data)
                        out.log_times[ch.topic].append(rec.log_time)
                elif isinstance(rec, Metadata):
                    out.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Attachment):
                    out.attachments.append(rec)
        except Exception as e:  # noqa: BLE001
            # the tail of a killed run: a record cut short or garbage after it, on which the record parser,
            # struct, lz4 or zstd raise their own errors; everything read before it is kept
            out.truncated = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
        else:
            out.truncated = "" if _has_footer(path) else "file ends without footer"
    return out


def _has_footer(path: Path) -> bool:
    with open(path, "rb") as f:
        f.seek(0, io.SEEK_END)
        size = f.tell()
        if size < 2 * len(_MCAP_MAGIC):
            return False
        f.seek(size - len(_MCAP_MAGIC))
        return f.read() == _MCAP_MAGIC


def _contents(path: Path, keep=None) -> _Contents:
    """The contents of a file, finished or not; ``keep(topic, schema)``: whether to read a channel's messages
    (None: every channel's)."""
    try:
        return _read_finished(path, keep)
    except Exception:  # noqa: BLE001
        # no valid footer/summary (the writer was killed): the seeking reader raises McapError, EOFError,
        # struct.error or others depending on where the file ends; scan what is there instead
        contents = _scan(path, keep)
        if not contents.truncated:
            contents.truncated = "the seeking reader could not open the file"
        return contents


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """The MCAP metadata records of a recording (``suspopt.provenance``, ``suspopt.header``, ``suspopt.run``,
    ``suspopt.summary``) as plain dicts.

    ``path``: the MCAP file.
    """
    path = Path(path)
    _check_file(path)
    return _contents(path).metadata


def read_recording(path: str | Path, signals: Sequence[str] | None = None) -> RunRecord:
    """Read a recording written by :class:`McapRecorder` back into a ``RunRecord``.

    A finished file reads back exactly as written (values, times, metadata, summary, URDF). A file whose
    writer was killed is scanned linearly; the record then holds every sample of the complete chunks (all
    but the last ``flush_interval`` or block of the run), and its summary is ``{"completed": False,
    "recovered": True, "recovered_samples": n, "recovered_until": t_last [s], "error": ...}``.

    Raises ``DataFileError`` (naming the file and the cause) for a missing file, a file that is not MCAP,
    an MCAP without the records of a suspopt recording, or a recording of another format version.

    ``path``: the MCAP file; ``signals``: the signals to read (None: all of them); the record then holds
    only these (with the times and the body and wheel poses), and the sample channels that hold none of
    them are not read at all. A signal the recording does not hold is a ``DataFileError``.
    """
    path = Path(path)
    _check_file(path)
    keep = _SampleChannels(None if signals is None else tuple(signals))
    contents = _contents(path, keep)
    try:
        return _assemble(contents, keep)
    except DataFileError as e:
        raise DataFileError(f"{path}: {e}") from None
    except (ValueError, KeyError, TypeError, json.JSONDecodeError) as e:
        raise DataFileError(f"{path}: malformed suspopt recording ({type(e).__name__}: {e})") from e


def recovery_note(record: RunRecord) -> str | None:
    """What a reader must know about a recording read back from a cut or damaged file (None for a complete
    one): where it was cut and how much of the run came back.

    ``record``: a record read by :func:`read_recording`.
    """
    s = record.summary
    if not s.get("recovered"):
        return None
    n = int(s.get("recovered_samples", 0))
    span = f"{record.t[0]:.2f}-{record.t[-1]:.2f} s ({record.t[-1] - record.t[0]:.2f} s)" if n else "nothing"
    return (f"the file is cut or damaged ({s.get('error', 'no footer')}); recovered {n} samples, {span} of the "
            "run: what followed is lost")


def _check_format(contents: _Contents) -> None:
    prov = contents.metadata.get(META_PROVENANCE, {})
    fmt = prov.get("format") or contents.metadata.get(META_HEADER, {}).get("format")
    if fmt is None and "/run/header" in contents.channels:
        fmt = "suspopt.recording/1"  # the JSON layout wrote its header as a message
    if fmt is not None and fmt != FORMAT:
        if fmt.startswith("suspopt.recording/"):
            raise DataFileError(f"recorded in format {fmt} (JSON messages, suspopt 0.1 before the Protobuf "
                                f"recordings); this version reads {FORMAT} only: record the run again "
                                "(suspopt verify or suspopt run)")
        raise DataFileError(f"unknown recording format {fmt!r}, expected {FORMAT!r}")
    if META_HEADER not in contents.metadata:
        have = ", ".join(sorted(contents.channels)) or "none"
        what = " (the file is truncated)" if contents.truncated else ""
        raise DataFileError(f"not a suspopt recording: no {META_HEADER!r} metadata record{what}; channels: {have}")


def _require(contents: _Contents, topic: str, schema_name: str) -> tuple[list[bytes], Schema]:
    if topic not in contents.channels:
        have = ", ".join(sorted(contents.channels)) or "none"
        what = " (the file is truncated)" if contents.truncated else ""
        raise DataFileError(f"not a suspopt recording: no channel {topic!r}{what}; channels: {have}")
    ch, schema = contents.channels[topic]
    if ch.message_encoding != "protobuf" or schema is None or schema.name != schema_name \
            or schema.encoding != "protobuf":
        got = schema.name if schema is not None else None
        raise DataFileError(f"channel {topic!r} has encoding {ch.message_encoding!r} and schema {got!r}, "
                            f"expected 'protobuf' and {schema_name!r}")
    return contents.messages[topic], schema


@lru_cache(maxsize=32)
def _declared_layout(schema_data: bytes, schema_name: str) -> tuple[type, _FixedLayout] | None:
    """The message class and wire layout a signal channel's schema declares (None: it declares no suspopt
    messages); the recordings of a job share their schemas, so each is built once per process."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    fdp = next((f for f in fds.file if f.package == PACKAGE), None)
    if fdp is None:
        return None
    cls = _classes(fdp)[schema_name.rsplit(".", 1)[1]]
    return cls, _FixedLayout(cls.DESCRIPTOR)


def _schema_layout(schema: Schema, topic: str) -> tuple[type, _FixedLayout]:
    declared = _declared_layout(bytes(schema.data), schema.name)
    if declared is None:
        raise DataFileError(f"{topic}: the schema declares no {PACKAGE} messages")
    return declared


def _signal_values(datas: list[bytes], schema: Schema, topic: str) -> dict[str, np.ndarray]:
    """Field path -> (n,) values of one signal channel, decoded with the descriptor the file declares."""
    cls, layout = _schema_layout(schema, topic)
    values = layout.decode(datas)
    if values is None:
        values = _decode_generic(cls, layout.paths, datas, topic)
    return {p: values[:, j] for j, p in enumerate(layout.paths)}


def _course(datas: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    cones, path = np.zeros((0, 2)), np.zeros((0, 2))
    for data in datas:
        for entity in SceneUpdate.FromString(data).entities:
            if entity.id == "cones":
                cones = np.array([[c.pose.position.x, c.pose.position.y] for c in entity.cylinders],
                                 dtype=np.float64).reshape(-1, 2)
            elif entity.id == "reference_path" and entity.lines:
                path = np.array([[p.x, p.y] for p in entity.lines[0].points], dtype=np.float64).reshape(-1, 2)
        if len(cones) or len(path):
            break
    return cones, path


# the channels a record is made of (the events come from the summary metadata)
_SAMPLE_TOPICS = (TOPIC_STATE, TOPIC_DRIVER, TOPIC_WHEELS, TOPIC_TF, TOPIC_SCENE)


def _channel_signals(topic: str, schema: Schema | None) -> list[str] | None:
    """The signals a sample channel's schema declares (per-wheel ones by name), None if it declares no
    suspopt message (the reader then reports the channel as it finds it)."""
    if schema is None or schema.encoding != "protobuf":
        return None
    try:
        declared = _declared_layout(bytes(schema.data), schema.name)
    except (DecodeError, KeyError, TypeError, ValueError):
        return None
    if declared is None:
        return None
    paths = declared[1].paths
    return [p.split(".", 1)[1] for p in paths if "." in p] if topic == TOPIC_WHEELS else [p for p in paths if p != "t"]


class _SampleChannels:
    """Which channels a record of the signals ``only`` (None: all) needs: the state (it has the times), the
    transforms and the scene always, the driver and wheel channels when they hold one of ``only``."""

    def __init__(self, only: tuple[str, ...] | None):
        self.only = only

    def __call__(self, topic: str, schema: Schema | None) -> bool:
        if topic not in _SAMPLE_TOPICS:
            return False
        if self.only is None or topic not in (TOPIC_DRIVER, TOPIC_WHEELS):
            return True
        names = _channel_signals(topic, schema)
        return names is None or any(k in names for k in self.only)


def _assemble(contents: _Contents, keep: _SampleChannels | None = None) -> RunRecord:
    """The record of a file's contents, with the signals ``keep.only`` (None: all)."""
    keep = keep or _SampleChannels(None)
    only = keep.only
    _check_format(contents)
    h = contents.metadata[META_HEADER]
    run = contents.metadata.get(META_RUN, {})
    json_keys = set(json.loads(h.get("json_keys", "[]")))
    metadata = {k: json.loads(v) if k in json_keys else v for k, v in run.items()}
    scene = _require(contents, TOPIC_SCENE, SCHEMA_SCENE)[0] if TOPIC_SCENE in contents.channels else []
    cones, path = _course(scene)
    urdf = next((a.data.decode() for a in contents.attachments if a.name.endswith(".urdf")), "")
    header = RunHeader(manoeuvre=h["manoeuvre"], suspension=h["suspension"], dt=float(h["dt"]),
                       sample_dt=float(h["sample_dt"]), units=json.loads(h["units"]), path=path, cones=cones,
                       vehicle_box=tuple(json.loads(h["vehicle_box"])), wheel_radius=float(h["wheel_radius"]),
                       wheel_width=float(h["wheel_width"]), metadata=metadata, urdf=urdf)

    state_msgs, state_schema = _require(contents, TOPIC_STATE, SCHEMA_STATE)
    wheel_msgs, wheel_schema = _require(contents, TOPIC_WHEELS, SCHEMA_WHEELS)
    tf_msgs, _ = _require(contents, TOPIC_TF, SCHEMA_TF)
    has_driver = TOPIC_DRIVER in contents.channels
    driver_msgs, driver_schema = _require(contents, TOPIC_DRIVER, SCHEMA_DRIVER) if has_driver else ([], None)
    topics = [TOPIC_STATE, TOPIC_WHEELS, TOPIC_TF] + ([TOPIC_DRIVER] if has_driver else [])
    read = {tp: keep(tp, contents.channels[tp][1]) for tp in topics}
    if only is not None:
        held = {k for tp in (TOPIC_STATE, TOPIC_DRIVER, TOPIC_WHEELS) if tp in contents.channels
                for k in _channel_signals(tp, contents.channels[tp][1]) or []}
        missing = [k for k in only if k not in held]
        if missing:
            raise DataFileError(f"the recording holds no signal {', '.join(map(repr, missing))}")
    topics = [tp for tp in topics if read[tp]]
    counts = [len(contents.messages[tp]) for tp in topics]
    if not contents.truncated and len(set(counts)) != 1:
        raise DataFileError(f"sample channels hold different numbers of messages: {counts}")
    # a killed writer may have cut a sample between its channels: keep the samples complete on all of them
    n = min(counts)
    log_times = np.array(contents.log_times[TOPIC_STATE][:n], dtype=np.int64)
    for topic in topics[1:]:
        if not np.array_equal(log_times, contents.log_times[topic][:n]):
            raise DataFileError(f"{topic} and {TOPIC_STATE} are not sampled at the same times")

    state = _signal_values(state_msgs[:n], state_schema, TOPIC_STATE)
    t = state.pop("t")
    signals = dict(state)
    if has_driver and read[TOPIC_DRIVER]:
        driver = _signal_values(driver_msgs[:n], driver_schema, TOPIC_DRIVER)
        driver.pop("t")
        signals.update(driver)
    if read[TOPIC_WHEELS]:
        wheel = _signal_values(wheel_msgs[:n], wheel_schema, TOPIC_WHEELS)
        wheel.pop("t")
        names = list(dict.fromkeys(p.split(".", 1)[1] for p in wheel))
        for name in names:
            signals[name] = (np.column_stack([wheel[f"{w}.{name}"] for w in WHEELS]) if n
                             else np.zeros((0, len(WHEELS))))
    # the simulation's order of signals (the channel metadata keeps it; else the header's unit order)
    stored = contents.channels[TOPIC_STATE][0].metadata.get("signals")
    order = json.loads(stored) if stored else list(header.units)
    order = [k for k in order if k in signals] + [k for k in signals if k not in order]
    if only is not None:
        order = [k for k in order if k in only]
    signals = {k: signals[k] for k in order}
    poses = decode_frame_transforms(tf_msgs[:n]) if n else np.zeros((0, 5, 7))

    if META_SUMMARY in contents.metadata:
        s = contents.metadata[META_SUMMARY]
        summary, events = json.loads(s["summary"]), json.loads(s["events"])
    else:
        summary = {"completed": False, "error": "recording has no summary: the run did not end normally"}
        events = []
    if contents.truncated:
        summary.update(completed=False, recovered=True, recovered_samples=int(n),
                       recovered_until=float(t[-1]) if n else 0.0,
                       error=f"recording truncated ({contents.truncated}); recovered {n} samples")
    return RunRecord(header=header, t=t, signals=signals, body_pose=poses[:, 0, :],
                     wheel_poses=poses[:, 1:, :], summary=summary, events=events)
