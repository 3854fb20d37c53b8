"""Autosave / crash recovery of unsaved edits.

The session writes the current assembly (TOML, via ``dumps_assembly``) to a recovery file after
edits that leave it dirty, and removes it on a clean save and on exit without unsaved changes.
Recovery files live under ``$STRIPSYNTH_RECOVERY_DIR``, else ``$XDG_CACHE_HOME/stripsynth`` or
``~/.cache/stripsynth`` (never beside the user's file: asset directories may be read-only, and
a stray ``*.recovery.toml`` next to a design would be confusing). One file per assembly path:
``<stem>-<hash of the absolute path>.recovery.toml``, ``untitled.recovery.toml`` without a path.
The first line is a comment naming the original file and the time, so it can be inspected by hand.
Recovery files are private to the user (``0600``; the directory is created ``0700``): they hold
unsaved designs, and a shared machine's other users have no business reading them.
"""

from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass
from pathlib import Path

from geometry.fileio import atomic_write

HEADER = "# stripsynth recovery"


def default_dir() -> Path:
    """Where recovery files go (see the module docstring)."""
    env = os.environ.get("STRIPSYNTH_RECOVERY_DIR")
    if env:
        return Path(env)
    cache = os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache")
    return Path(cache) / "stripsynth"


@dataclass(frozen=True)
class Recovery:
    """A recovery file found on disk: its path, the file it belongs to, when it was written."""

    path: Path
    original: Path | None
    mtime: float

    def text(self) -> str:
        return self.path.read_text(encoding="utf-8")

    def describe(self) -> str:
        when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(self.mtime))
        what = str(self.original) if self.original else "an untitled assembly"
        return f"unsaved changes to {what} from {when} ({self.path})"


class RecoveryStore:
    """Reads and writes recovery files in one directory."""

    def __init__(self, directory: str | os.PathLike | None = None):
        self.dir = Path(directory) if directory is not None else default_dir()

    def path_for(self, original: str | os.PathLike | None) -> Path:
        """Where the recovery of a file is written: ``<stem>-<hash of its path>.recovery.toml``.

        Parameters
        ----------
        original : str or os.PathLike or None
            The assembly file being edited (None: a design without a file yet).

        Returns
        -------
        Path
        """
        if original is None:
            return self.dir / "untitled.recovery.toml"
        p = Path(original).resolve()
        h = hashlib.sha1(str(p).encode()).hexdigest()[:10]
        return self.dir / f"{p.stem}-{h}.recovery.toml"

    def write(self, text: str, original: str | os.PathLike | None) -> Path:
        """Atomically write assembly TOML as the recovery of a file (mode 0600).

        Parameters
        ----------
        text : str
            The assembly TOML.
        original : str or os.PathLike or None
            The assembly file being edited (None: a design without a file yet).

        Returns
        -------
        Path
        """
        target = self.path_for(original)
        self.dir.mkdir(mode=0o700, parents=True, exist_ok=True)
        orig = str(Path(original).resolve()) if original is not None else "<untitled>"
        head = f"{HEADER} of {orig} at {time.strftime('%Y-%m-%dT%H:%M:%S')}\n"
        return atomic_write(target, head + text, mode=0o600)

    def remove(self, original: str | os.PathLike | None) -> None:
        """Delete the recovery of a file, if there is one.

        Parameters
        ----------
        original : str or os.PathLike or None
            The assembly file being edited (None: a design without a file yet).
        """
        try:
            self.path_for(original).unlink()
        except FileNotFoundError:
            pass

    def find(self, original: str | os.PathLike | None) -> Recovery | None:
        """The recovery file of a file, if there is one.

        Parameters
        ----------
        original : str or os.PathLike or None
            The assembly file being edited (None: a design without a file yet).

        Returns
        -------
        Recovery or None
        """
        p = self.path_for(original)
        if not p.is_file():
            return None
        orig = Path(original).resolve() if original is not None else None
        return Recovery(p, orig, p.stat().st_mtime)
