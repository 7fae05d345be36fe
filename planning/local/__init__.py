"""Local control: one protocol (:class:`LocalController`), three controllers (classic DWA,
improved DWA, CasADi NMPC) sharing composable cost terms (:mod:`planning.local.critics`)."""

from planning.local.base import (
    STATUSES,
    ControlResult,
    LocalController,
    Obstacles,
    Reference,
)

__all__ = ["STATUSES", "ControlResult", "LocalController", "Obstacles", "Reference"]
