"""Writing outputs safely: one place for the rules every command follows.

* Every file is written under a temporary name in its own folder and renamed into place when complete
  (:func:`atomic_write_bytes`, :func:`atomic_path`), so a reader never sees a half-written file under
  the final name; an interrupted write leaves a ``*.partial`` file that says what it is.
* Output names come from set, case and manoeuvre names through :func:`file_stem`; two names that map to
  the same file are an error before any work (:func:`unique_stems`), and no name can leave its folder.
* An output location is checked before any work (:func:`prepare_out_dir`, :func:`prepare_out_file`):
  it must be writable, an existing file is not overwritten without ``force``, and an input is never
  overwritten.
* :class:`OutputLock` keeps a second writer off an output folder (an advisory ``fcntl`` lock that the
  kernel releases when its holder dies, so a killed run leaves no false lock behind; the lock file's
  contents tell the next command who held it and when).
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import time
from collections.abc import Iterable
from contextlib import contextmanager
from pathlib import Path

from lumped.errors import SuspoptError

LOCK_NAME = ".suspopt.lock"
PARTIAL_SUFFIX = ".partial"


class OutputError(SuspoptError):
    """An output location that cannot or must not be written (named in the message)."""


# ------------------------------------------------------------------------------------------------------
# names

def file_stem(name: str) -> str:
    """The file-name stem of a set, case or manoeuvre name: letters, digits, '-' and '_' kept, every other
    character (space, '/', '.', ...) replaced by '_'. Cannot contain a path separator or be '.'/'..'."""
    if not isinstance(name, str) or not name.strip():
        raise OutputError(f"an output name must be a non-empty string, got {name!r}")
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def unique_stems(names: Iterable[str], what: str) -> dict[str, str]:
    """{name: file stem} for names that must map to different files; an error names the colliding pair.

    ``names``: the names to map; ``what``: what the names are, for the error message (e.g. "suspension set").
    """
    stems: dict[str, str] = {}
    seen: dict[str, str] = {}
    for n in names:
        s = file_stem(n)
        key = s.lower()  # case-insensitive file systems would merge "Soft" and "soft"
        if key in seen and seen[key] != n:
            raise OutputError(f"{what} names {seen[key]!r} and {n!r} would be written to the same file "
                              f"({s!r}); rename one of them")
        seen[key] = n
        stems[n] = s
    return stems


# ------------------------------------------------------------------------------------------------------
# atomic files

def partial_path(path: str | Path) -> Path:
    """The temporary name a file is written under before its rename: ``<name>.<pid>.partial``, beside it
    (same folder, so the rename is atomic; the pid keeps two writers apart).

    ``path``: the final file name.
    """
    path = Path(path)
    return path.with_name(f"{path.name}.{os.getpid()}{PARTIAL_SUFFIX}")


@contextmanager
def atomic_path(path: str | Path, keep_partial: bool = False):
    """Yield a temporary path in ``path``'s folder; on success it is renamed to ``path``. On an exception
    the temporary file is removed, or with ``keep_partial`` kept as ``<name>.partial`` (what an
    interrupted recording leaves, readable up to where it stopped)."""
    path = Path(path)
    tmp = partial_path(path)
    try:
        yield tmp
    except BaseException:
        if tmp.exists():
            if keep_partial:
                os.replace(tmp, path.with_name(path.name + PARTIAL_SUFFIX))
            else:
                tmp.unlink()
        raise
    os.replace(tmp, path)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_write_bytes`).

    ``path``: the file to write; ``text``: its contents.
    """
    atomic_write_bytes(path, text.encode())


def write_json(path: str | Path, doc: dict, frozen: dict | None = None) -> None:
    """Write ``doc`` as JSON atomically (NaN and infinities are an error, not invalid JSON).

    ``path``: the file to write; ``doc``: plain data (see :func:`pipeline.plain.jsonable`); ``frozen``: parts
    of ``doc`` serialised before (:func:`dumps_json`), for a document that is rewritten often.
    """
    atomic_write_text(path, dumps_json(doc, frozen))


def freeze_json(doc: dict, *keys: str) -> tuple[tuple[str, ...], tuple[object, str]]:
    """An entry of :func:`dumps_json`'s ``frozen``: the value at ``doc[keys[0]][keys[1]]...`` with its JSON
    text, serialised now. The value must not change afterwards (a different object at that place is
    serialised anew).

    ``doc``: the document; ``keys``: the path of keys to the part.
    """
    value = doc
    for k in keys:
        value = value[k]
    return tuple(keys), (value, json.dumps(value, indent=2, allow_nan=False))


def dumps_json(doc: dict, frozen: dict | None = None) -> str:
    """``json.dumps(doc, indent=2, allow_nan=False)``, character for character, with the parts in ``frozen``
    (key path -> (value, its JSON text), :func:`freeze_json`) taken from their text: a summary rewritten
    after every step of a job serialises its large final parts (the cross-fidelity transfer functions,
    about a million characters) once instead of at every step. A part is taken from its text only while
    the same object is at its place.

    ``doc``: plain data; ``frozen``: the parts serialised before (None: none).
    """
    marks = {}
    for n, (keys, (value, text)) in enumerate((frozen or {}).items()):
        parents = [doc]
        for k in keys[:-1]:
            parents.append(parents[-1].get(k) if isinstance(parents[-1], dict) else None)
        if not isinstance(parents[-1], dict) or parents[-1].get(keys[-1]) is not value:
            continue
        mark = f"\x00frozen part {n} {id(value)}\x00"
        # a shallow copy of the dicts along the path, the part replaced by a marker string
        node = mark
        for parent, k in zip(reversed(parents), reversed(keys)):
            node = {**parent, k: node}
        doc = node
        # the part's own lines, indented to its depth as the encoder would
        marks[json.dumps(mark)] = text.replace("\n", "\n" + "  " * len(keys))
    out = json.dumps(doc, indent=2, allow_nan=False)
    for mark, text in marks.items():
        out = out.replace(mark, text, 1)
    return out


def write_set_and_result(out: Path, set_name: str, set_head: str, sset, schema: str, body: dict, figures,
                         vehicle=None) -> dict:
    """The two files every beyond-the-paper job writes last, into folder ``out``: the suspension set
    ``sset`` as ``set_name`` (TOML, the comment ``set_head`` first, file paths relative to ``out``) and
    ``result.json``: ``schema``, the software version, ``body``, the names of the ``figures`` (paths)
    written and the ``vehicle`` (or None). Returns the result document."""
    from lumped.provenance import software_version
    from pipeline.plain import jsonable

    atomic_write_text(Path(out) / set_name, set_head + sset.to_toml(out))
    doc = jsonable({"schema": schema, "software_version": software_version(), **body, "suspension_set": set_name,
                    "figures": [Path(p).name for p in figures],
                    "vehicle": None if vehicle is None else {"name": vehicle.name, "source_file": vehicle.source_file}})
    write_json(Path(out) / "result.json", doc)
    return doc


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's contents, hex.

    ``path``: the file.
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def inputs_digest(*parts) -> str:
    """SHA-256 of plain data (JSON with sorted keys): the fingerprint of what an output was made from.

    ``parts``: the plain data that went into the output (configuration tables, digests, versions).
    """
    from pipeline.plain import jsonable

    return hashlib.sha256(json.dumps(jsonable(list(parts)), sort_keys=True).encode()).hexdigest()


def _names_a_file(root: Path, text: str) -> bool:
    """Whether a string of the vehicle file names a data file next to it (a source text longer than a file
    name can be is not one)."""
    try:
        return (root / text).is_file()
    except OSError:
        return False


def vehicle_digest(vehicle) -> str:
    """Digest of a vehicle's description file and of every data file it names (curves, tyre data)."""
    root = Path(vehicle.source_file).parent
    files = {}

    def walk(node):
        if isinstance(node, dict):
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)
        elif isinstance(node, str) and _names_a_file(root, node):
            files[node] = file_digest(root / node)

    walk(vehicle.raw)
    return inputs_digest(file_digest(vehicle.source_file), files)


# ------------------------------------------------------------------------------------------------------
# checking output locations before any work

def _writable_dir(d: Path, what: str) -> None:
    probe = d / f".suspopt-write-test.{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise OutputError(f"{what} {d} is not writable ({e.strerror or e})") from None


def prepare_out_dir(path: str | Path, what: str = "output folder") -> Path:
    """Create the output folder if needed and check that it can be written; an existing file there is
    an error.

    ``path``: the output folder; ``what``: what it is, for the error message.
    """
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise OutputError(f"{what} {d} exists and is a file, not a folder")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create {what} {d} ({e.strerror or e})") from None
    _writable_dir(d, what)
    return d


def prepare_out_file(path: str | Path, *, force: bool = False, inputs: Iterable[str | Path] = (),
                     what: str = "output file") -> Path:
    """Check an output file before any work: not a folder, not one of ``inputs`` (never, even with
    ``force``), not an existing file unless ``force``, and its folder writable (created if needed).

    ``path``: the output file; ``force``: allow overwriting an existing file; ``inputs``: the command's input
    files; ``what``: what it is, for the error message.
    """
    p = Path(path)
    if p.is_dir():
        raise OutputError(f"{what} {p} is a folder; give a file name")
    for i in inputs:
        if Path(i).exists() and p.exists() and p.resolve() == Path(i).resolve():
            raise OutputError(f"{what} {p} is also an input of this command; it would be overwritten")
    if p.exists() and not force:
        raise OutputError(f"{what} {p} exists; use --force to overwrite it")
    prepare_out_dir(p.parent if str(p.parent) else Path("."), what="folder of the " + what)
    return p


# ------------------------------------------------------------------------------------------------------
# one writer per output folder

def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class OutputLock:
    """Exclusive right to write an output folder (or the folder of an output file), held until
    :meth:`release` or the holder's death.

    ``acquire`` refuses (``OutputError``) while another live process holds it, naming that process and
    its command. The previous holder's record is in :attr:`previous` (None if there was none): a
    previous holder that did not release (``"released": false``) was killed or crashed, which the caller
    reports as a stale folder.

    ``folder``: the folder the lock guards; ``command``: the holder's command line, recorded in the lock file
    and named in a refusal; ``lock_name``: the lock file's name in ``folder``.
    """

    def __init__(self, folder: str | Path, command: str, lock_name: str = LOCK_NAME):
        self.folder = Path(folder)
        self.path = self.folder / lock_name
        self.command = command
        self.previous: dict | None = None
        self._fd: int | None = None

    @classmethod
    def for_file(cls, path: str | Path, command: str) -> OutputLock:
        """The lock of one output file (``.<name>.lock`` beside it): two writers of the same file exclude
        each other, writers of different files in one folder do not.

        ``path``: the output file; ``command``: the holder's command line.
        """
        path = Path(path)
        return cls(path.parent if str(path.parent) else Path("."), command, lock_name=f".{path.name}.lock")

    def acquire(self) -> OutputLock:
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = self._read(fd)
            os.close(fd)
            who = (f"pid {holder.get('pid')} on {holder.get('host')}, '{holder.get('command')}', since "
                   f"{holder.get('started')}") if holder else "another process"
            raise OutputError(f"{self.target} is being written by {who}; wait for it or use another --out") \
                from None
        prev = self._read(fd)
        self.previous = prev or None
        if prev and not prev.get("released", True) and prev.get("host") == socket.gethostname() \
                and _pid_alive(int(prev.get("pid", -1))) and int(prev.get("pid", -1)) != os.getpid():
            # a live holder without the lock: a file system without working flock (e.g. some NFS)
            os.close(fd)
            raise OutputError(f"{self.target} is being written by pid {prev.get('pid')} ('{prev.get('command')}')")
        self._fd = fd
        self._write({"pid": os.getpid(), "host": socket.gethostname(), "command": self.command,
                     "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "released": False})
        return self

    @property
    def target(self) -> Path:
        """What the lock protects: the folder, or the file of :meth:`for_file`."""
        name = self.path.name
        return self.folder / name[1:-5] if name != LOCK_NAME else self.folder

    def release(self) -> None:
        if self._fd is None:
            return
        rec = self._read(self._fd)
        rec["released"] = True
        self._write(rec)
        os.close(self._fd)  # closing drops the flock
        self._fd = None

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()

    def _read(self, fd: int) -> dict:
        os.lseek(fd, 0, os.SEEK_SET)
        data = b""
        while chunk := os.read(fd, 65536):
            data += chunk
        try:
            return json.loads(data) if data.strip() else {}
        except json.JSONDecodeError:
            return {}

    def _write(self, rec: dict) -> None:
        data = json.dumps(rec).encode()
        os.lseek(self._fd, 0, os.SEEK_SET)
        os.ftruncate(self._fd, 0)
        os.write(self._fd, data)
        os.fsync(self._fd)
