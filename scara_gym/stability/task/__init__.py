"""The task certificate, reach then hold (docs/stability/task.md): a verified zonotope enclosure of every
trajectory of a task cell of the nonlinear sampled-data loop (:mod:`.reach`, built on the outward-rounded
interval RK4 of :mod:`.arm` and :mod:`.interval`, and the sound zonotope operations of :mod:`.zonotope`), handed
over to the set-point certificate's invariant ellipsoid at the goal (:mod:`.certify`), or with one joint free to
the free hold's (:mod:`.free_hold`); task families in :mod:`.families`."""

from __future__ import annotations

import importlib

__all__ = ["HOLD_BOX_DEG", "HoldStep", "TaskCell", "TaskVerdict", "certify_task", "hold_step"]


def __getattr__(name: str) -> object:
    """Import :mod:`.certify` on first use of one of its names (PEP 562), so that a leaf such as :mod:`.limits`,
    which the CLI's parser reads, loads without the certificate."""
    if name not in __all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.certify"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
