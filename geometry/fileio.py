"""Atomic file writes: every file stripsynth writes goes through :func:`atomic_write`, so a crash
or a full disk never leaves a half-written assembly, parameter file, mesh or report."""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable
from pathlib import Path


def read_text(path: str | os.PathLike, error: Callable[..., Exception]) -> str:
    """Read the UTF-8 text file ``path`` (an assembly, a kit).

    Parameters
    ----------
    path : str or os.PathLike
        The file to read.
    error : callable
        The exception class to raise, called as ``error(message, file=str(path))`` (e.g.
        ``AssemblyError``, ``KitError``), so a read failure is a one-line error naming the file.

    Returns
    -------
    str
        The file's text.

    Raises
    ------
    error
        The file cannot be read (``cannot read: <reason>``) or is not UTF-8 text.
    """
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise error(f"cannot read: {e.strerror}", file=str(path)) from None
    except UnicodeDecodeError:
        raise error("not a UTF-8 text file", file=str(path)) from None


def _create_temp(path: Path) -> tuple[int, Path]:
    """Create a new, empty temporary file beside ``path``: (descriptor, its path).

    Opened with mode 0666 and ``O_EXCL``: the kernel applies the process umask itself, so a new
    file gets the usual ``0666 & ~umask`` without reading the umask (``os.umask`` can only be
    read by setting it, which is process-wide and races with other threads creating files)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"{path}: no free temporary file name beside it")


def atomic_write(
    path: str | os.PathLike, data: str | bytes, mode: int | None = None, *, fsync: bool = True
) -> Path:
    """Write a file so that a crash or a full disk never leaves it half-written.

    ``data`` goes to a temporary file beside ``path``, is fsynced (see ``fsync``), then moved
    over ``path`` (``os.replace``).  On any failure the old file is untouched and no temporary
    file is left behind.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    data : str or bytes
        Text is written as UTF-8 with ``\\n`` line ends.
    mode : int, optional
        The permission bits of the result (e.g. ``0o600`` for a private file).  Default: an
        existing file's bits are kept; a new file gets ``0666 & ~umask``.
    fsync : bool
        Flush the data to the disk before the rename (default).  Without it the write is still
        atomic for every process (a killed writer leaves the old file or the new one), but after
        a power loss or an OS crash the file may be missing or empty: only for files that the
        caller rebuilds from a durable source (the sweep's derived files).  The flush costs
        ~1 ms of CPU and up to several ms of waiting on a busy disk.

    Returns
    -------
    Path
        ``Path(path)``.
    """
    path = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    if mode is None:
        try:
            mode = path.stat().st_mode & 0o7777
        except FileNotFoundError:
            mode = None
    fd, tmp = _create_temp(path)
    try:
        with os.fdopen(fd, "wb") as f:
            if mode is not None:
                os.fchmod(f.fileno(), mode)
            f.write(raw)
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
