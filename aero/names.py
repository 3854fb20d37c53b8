"""Names shared by the aerodynamics' readers that must not import the aerodynamics (a sweep's
client builds its table's columns before any worker runs: docs/sweep.md)."""

from __future__ import annotations

#: The derivatives the accuracy target (within 10 % of AVL, docs/validation.md) applies to, and
#: the derivative columns of a sweep's table.
KEY_DERIVATIVES: tuple[str, ...] = (
    "CL_alpha",
    "Cm_alpha",
    "Cl_p",
    "Cm_q",
    "Cn_r",
    "Cn_beta",
    "Cl_delta_a",
    "Cm_delta_e",
    "Cn_delta_r",
)
