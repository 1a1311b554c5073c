"""Writing a file so that a crash never leaves it half-written.

The data goes to a temporary file in the same folder, which is then renamed over the
target: readers see the old file or the new one, never a mix. Used for every JSON and model
file the project writes (captures commit several files in order: synth.capture_io).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

_UMASK = os.umask(0)
os.umask(_UMASK)


def stage_bytes(path: str | Path, data: bytes) -> Path:
    """Write `data` to a new temporary file beside `path` (flushed to disk, with the
    permissions a plain write would give) and return its name; `os.replace` it onto
    `path` to commit, or unlink it to abandon."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write `data` to `path` atomically (its folder must exist); returns the path."""
    tmp = stage_bytes(path, data)
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return Path(path)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write UTF-8 `text` to `path` atomically; returns the path."""
    return write_bytes_atomic(path, text.encode("utf-8"))
