"""Errors with a one-line message naming file, module and field (the CLI prints them, exit 2)."""

from __future__ import annotations


class StripsynthError(Exception):
    """Base of every error a user can cause with bad input; never shown as a traceback."""


class AssemblyError(StripsynthError, ValueError):
    """Invalid assembly file or module: ``file: module 'id': field 'name': message``."""

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        module: str | None = None,
        field: str | None = None,
    ):
        self.message, self.file, self.module, self.field = message, file, module, field
        super().__init__(str(self))

    def __str__(self) -> str:
        parts = [self.file or "<assembly>"]
        if self.module is not None:
            parts.append(f"module '{self.module}'")
        if self.field is not None:
            parts.append(f"field '{self.field}'")
        return ": ".join(parts) + f": {self.message}"

    def with_file(self, file: str) -> AssemblyError:
        """The same error, naming ``file`` (for errors raised before the file name was known)."""
        return AssemblyError(self.message, file=file, module=self.module, field=self.field)
