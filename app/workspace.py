"""The one directory the configurator server may write assembly files into.

A browser client names a file; it never gives a path. :meth:`Workspace.target` turns a typed
name into a path inside the workspace or refuses it with a one-line reason (a separator, ``..``,
a hidden or non-``.toml`` name, a symlink that leads out). Everything else a client wants leaves
the server as a browser download.

Default directory (:func:`default_workspace`): the directory of the opened file, or, for a new
design and for the aircraft bundled with stripsynth (never overwritten by a client),
``$STRIPSYNTH_WORKSPACE``, else ``$XDG_DATA_HOME/stripsynth`` or ``~/.local/share/stripsynth``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from geometry.errors import StripsynthError

#: The aircraft shipped with stripsynth: opening one of them does not make its folder the
#: workspace (a client's "Save" must not overwrite the examples).
BUNDLED = Path(__file__).resolve().parent.parent / "assets"
SUFFIX = ".toml"


class WorkspaceError(StripsynthError):
    """A save the workspace refuses (the message says why, in one line)."""


def data_dir() -> Path:
    """Where new designs are saved (see the module docstring)."""
    env = os.environ.get("STRIPSYNTH_WORKSPACE")
    if env:
        return Path(env)
    data = os.environ.get("XDG_DATA_HOME") or os.path.join(Path.home(), ".local", "share")
    return Path(data) / "stripsynth"


def _is_bundled(path: Path) -> bool:
    try:
        path.resolve().relative_to(BUNDLED)
        return True
    except ValueError:
        return False


def default_workspace(opened: str | os.PathLike | None) -> Path:
    """The directory browser saves go to by default.

    Parameters
    ----------
    opened : str or os.PathLike or None
        The assembly file opened.

    Returns
    -------
    Path
        Its directory, or :func:`data_dir` for none or a bundled example.
    """
    if opened is None or _is_bundled(Path(opened)):
        return data_dir()
    return Path(opened).resolve().parent


@dataclass(frozen=True)
class Workspace:
    """Saving confined to ``root`` (created on the first save if missing)."""

    root: Path

    @classmethod
    def for_file(cls, opened: str | os.PathLike | None, root: str | os.PathLike | None = None):
        """The workspace for an opened file.

        Parameters
        ----------
        opened : str or os.PathLike or None
            The assembly file opened.
        root : str or os.PathLike, optional
            The workspace (it must be an existing directory); default :func:`default_workspace`.

        Returns
        -------
        Workspace
        """
        if root is None:
            return cls(default_workspace(opened))
        p = Path(root).expanduser()
        if not p.is_dir():
            raise WorkspaceError(f"--workspace {root}: not an existing directory")
        return cls(p.resolve())

    def contains(self, path: str | os.PathLike | None) -> bool:
        """Whether a path is a file directly in the workspace (symlinks resolved).

        Parameters
        ----------
        path : str or os.PathLike or None

        Returns
        -------
        bool
        """
        if path is None:
            return False
        return Path(path).resolve().parent == self.root.resolve()

    def target(self, name: str) -> Path:
        """The path a "Save as" of a file name writes.

        Parameters
        ----------
        name : str
            A plain file name; ``.toml`` is appended when it has no suffix.

        Returns
        -------
        Path
            ``root / name``.

        Raises
        ------
        WorkspaceError
            Anything that is not a plain file name in the workspace.
        """
        name = name.strip()
        if not name:
            raise WorkspaceError("type a file name (e.g. my_plane.toml) into 'Save as name' first")
        if "/" in name or "\\" in name or os.sep in name or (os.altsep and os.altsep in name):
            raise WorkspaceError(
                f"'{name}': a file name only, no folders (files are saved in {self.root})"
            )
        if name in (".", "..") or ".." in Path(name).parts:
            raise WorkspaceError(f"'{name}': '..' is not a file name")
        if name.startswith("."):
            raise WorkspaceError(f"'{name}': hidden file names are not allowed")
        if any(ord(c) < 32 or c == "\x7f" for c in name):
            raise WorkspaceError(f"{name!r}: control characters are not allowed in a file name")
        suffix = Path(name).suffix
        if not suffix:
            name += SUFFIX
        elif suffix.lower() != SUFFIX:
            raise WorkspaceError(f"'{name}': assembly files end in {SUFFIX}")
        path = self.root / name
        if path.is_symlink() and not self.contains(path):
            raise WorkspaceError(f"'{name}' is a link that leads out of the workspace {self.root}")
        if path.exists() and not path.is_file():
            raise WorkspaceError(f"'{name}' exists in {self.root} and is not a file")
        return path

    def check_save(self, path: str | os.PathLike | None) -> Path:
        """The opened file, if "Save" may overwrite it (it lies in the workspace).

        Parameters
        ----------
        path : str or os.PathLike or None
            The opened file.

        Returns
        -------
        Path

        Raises
        ------
        WorkspaceError
            No file yet, or one outside the workspace (or a symlink): use Save as.
        """
        if path is None:
            raise WorkspaceError("the assembly has no file yet: use Save as")
        if not self.contains(path) or Path(path).is_symlink():
            raise WorkspaceError(
                f"{path} is outside the workspace {self.root}: use Save as (a file name)"
            )
        return Path(path)
