"""The stability modes a constraint can take, held once for the envs, the tuning layer and the CLI.

A leaf module (no numerics): importing it does not load python-control or the certificates, so ``gym.make``
can validate ``stability=`` without paying for the analysis it may never run.
"""

from __future__ import annotations

from typing import Literal

ConstraintMode = Literal["thesis", "sound", "none"]
CONSTRAINT_MODES: tuple[str, ...] = ("thesis", "sound", "none")
"""Accepted values of a stability constraint's ``mode``: the published test, the sound certificate, none."""

__all__ = ["CONSTRAINT_MODES", "ConstraintMode"]
