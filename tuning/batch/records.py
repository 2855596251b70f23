"""The records the batch loop hands the storage: the trials of a batch, and their parameters and attributes as rows.

Plain data built through Optuna's public API (no private name, no SQL): :mod:`~scara_gym.tuning.batch.storage`
writes the rows in its transactions (``WorkbenchRDBStorage``'s tables take them as they are) or the trials through
Optuna's public storage calls.
"""

from __future__ import annotations

import json
from typing import Any

from optuna.trial import FrozenTrial

Claimed = tuple[int, FrozenTrial, FrozenTrial]
"""A claimed queued trial: (storage id, the trial as asked, the trial as stored when it was claimed)."""
Finished = tuple[int, FrozenTrial, FrozenTrial]
"""A finished trial: (storage id, the trial as :meth:`~scara_gym.tuning.batch.storage.StoredStudy.start` wrote it,
the trial as told)."""


def param_rows(tid: int, t: FrozenTrial) -> list[dict[str, Any]]:
    """The parameter rows of trial ``t`` under storage id ``tid``: internal value and distribution JSON per name.

    Parameters
    ----------
    tid : int
        The trial's storage id.
    t : FrozenTrial
        The trial (its ``params`` and ``distributions``).

    Returns
    -------
    list of dict
        One row (``trial_id``, ``param_name``, ``param_value``, ``distribution_json``) per parameter.
    """
    from optuna.distributions import distribution_to_json

    return [
        {
            "trial_id": tid,
            "param_name": name,
            "param_value": t.distributions[name].to_internal_repr(value),
            "distribution_json": distribution_to_json(t.distributions[name]),
        }
        for name, value in t.params.items()
    ]


def attr_rows(tid: int, attrs: dict[str, Any]) -> list[dict[str, Any]]:
    """The attribute rows of storage id ``tid``: each value as JSON.

    Parameters
    ----------
    tid : int
        The trial's storage id.
    attrs : dict
        The attributes (user or system), JSON-serialisable.

    Returns
    -------
    list of dict
        One row (``trial_id``, ``key``, ``value_json``) per attribute.
    """
    return [{"trial_id": tid, "key": k, "value_json": json.dumps(v)} for k, v in attrs.items()]


__all__ = [
    "Claimed",
    "Finished",
    "attr_rows",
    "param_rows",
]
