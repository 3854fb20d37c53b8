"""Errors of the aerodynamic analysis (one line, shown by the CLI/GUI without a traceback)."""

from __future__ import annotations

from geometry.errors import StripsynthError


class AeroError(StripsynthError):
    """The aircraft cannot be analysed as asked: untrimmable, beyond the airfoil's range, no
    pitch control, no lifting surface."""
