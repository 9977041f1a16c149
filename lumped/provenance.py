"""Where results come from: the software version and the git commit of the code that produced them."""

from __future__ import annotations

import subprocess
from functools import cache
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]


def software_version() -> str:
    """Version of the installed ``suspopt`` distribution, or "unknown" when it is not installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("suspopt")
    except PackageNotFoundError:
        return "unknown"


@cache
def git_state() -> tuple[str, str]:
    """(commit, dirty) of the source tree this package was loaded from: the commit hash and "true"/"false"
    for uncommitted changes to tracked files; ("unknown", "unknown") when the code does not run from a
    git checkout of this project (e.g. a non-editable install: its files are copies). Computed once."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=10,
                              check=True).stdout.strip()

    try:
        # an installed copy inside some other repository must not report that repository's commit
        if Path(git("rev-parse", "--show-toplevel")).resolve() != PROJECT_ROOT:
            return "unknown", "unknown"
        commit = git("rev-parse", "HEAD")
        dirty = "true" if git("status", "--porcelain", "--untracked-files=no") else "false"
        return commit, dirty
    except (OSError, subprocess.SubprocessError):
        return "unknown", "unknown"


def provenance() -> dict[str, str]:
    commit, dirty = git_state()
    return {"software_version": software_version(), "git_commit": commit, "git_dirty": dirty}


@cache
def source_digest() -> str:
    """SHA-256 over the source files and shipped data of the three packages (paths and contents): a
    fingerprint of the code that produced a result, also without git (e.g. to decide whether an earlier
    run's outputs can be reused). Computed once per process."""
    import hashlib

    h = hashlib.sha256()
    for pkg in ("lumped", "fullcar_bullet", "pipeline"):
        root = PROJECT_ROOT / pkg
        for p in sorted(root.rglob("*")):
            if p.is_file() and p.suffix in (".py", ".toml", ".csv", ".json", ".tir") and "__pycache__" not in p.parts:
                h.update(str(p.relative_to(PROJECT_ROOT)).encode())
                h.update(p.read_bytes())
    return h.hexdigest()


def cache_folder(kind: str) -> Path:
    """The machine's suspopt cache folder for ``kind`` (e.g. "numba": the workers' kernel cache seed,
    "fits": the vehicle's damper fits): ``$SUSPOPT_CACHE_DIR/<kind>``, else the XDG cache folder's
    ``suspopt/<kind>`` (``$XDG_CACHE_HOME``, by default ``~/.cache``). Read from the environment at each call.

    ``kind``: the sub-folder's name.
    """
    import os

    base = os.environ.get("SUSPOPT_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "suspopt")
    return Path(base) / kind
