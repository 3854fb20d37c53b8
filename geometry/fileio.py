"""Atomic file writes: every file stripsynth writes goes through :func:`atomic_write`, so a crash
or a full disk never leaves a half-written assembly, parameter file, mesh or report."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def atomic_write(path: str | os.PathLike, data: str | bytes, mode: int | None = None) -> Path:
    """Write ``data`` to a temporary file beside ``path``, fsync it, then ``os.replace`` it over
    ``path``.  Text is written as UTF-8 with ``\\n`` line ends.  On any failure the old file is
    untouched and no temporary file is left behind.  Returns ``Path(path)``.

    ``mode``: the permission bits of the result (e.g. ``0o600`` for a private file); default:
    an existing file's, else the usual ``0o666 & ~umask``."""
    path = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    if mode is None:
        try:  # keep an existing file's permissions; a new one gets the usual 0666 & ~umask
            mode = path.stat().st_mode & 0o7777
        except FileNotFoundError:
            mode = 0o666 & ~_umask()
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
