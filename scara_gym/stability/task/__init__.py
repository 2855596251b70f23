"""The task certificate, reach then hold (docs/stability/task.md): a verified zonotope enclosure of every
trajectory of a task cell of the nonlinear sampled-data loop (:mod:`.reach`, built on the outward-rounded
interval RK4 of :mod:`.arm` and :mod:`.interval`, and the sound zonotope operations of :mod:`.zonotope`), handed
over to the set-point certificate's invariant ellipsoid at the goal (:mod:`.certify`), or with one joint free to
the free hold's (:mod:`.free_hold`); task families in :mod:`.families`."""

from __future__ import annotations

from scara_gym.lazy import lazy_exports

__all__ = ["HOLD_BOX_DEG", "HoldStep", "TaskCell", "TaskVerdict", "certify_task", "hold_step"]

# certify is imported on first use of one of its names, so that a leaf such as .limits, which the CLI's parser
# reads, loads without the certificate
__getattr__, __dir__ = lazy_exports(__name__, dict.fromkeys(__all__, ".certify"))
