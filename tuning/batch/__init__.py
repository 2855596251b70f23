"""Batched trials: a study's trials asked, scored and stored k at a time (``scara tune --batch-size``).

The sampler runs on an in-memory mirror of the study, so asking k trials (and each ``suggest``) costs no
storage round trip. The mirror is brought up to date from the storage at the start of every batch: the
trials other workers added or finished since (read as one delta), and the queued (WAITING) trials this
batch claims, which the mirror then pops exactly as Optuna pops its queue.

RDB storages (SQLite, PostgreSQL) see a batch as two transactions: its trials are written RUNNING with
their parameters (and heartbeats) once it is asked, while its episodes run, and finished after. A worker
killed mid-batch leaves RUNNING trials that the next worker fails after the grace period and retries with
the same parameters; other workers' samplers see the batch in flight (the constant liar). The journal
storage gets the same writes through Optuna's public storage calls.

Five modules, each importing only those before it:

- :mod:`.records`: the records the loop hands the storage (a claimed and a finished trial, a trial's parameters and
  attributes as rows), plain data.
- :mod:`.storage`: every private Optuna name and every SQL statement of the project, behind a small interface
  (the stored study as the loop reads and writes it, the in-memory study, the workbench's RDB storage).
- :mod:`.episodes`: the episode queue, the one thread that runs the kernel calls of submitted constant sets;
  submissions carrying one key (an objective's batch id) share a kernel call.
- :mod:`.mirror`: the in-memory mirror of a stored study.
- :mod:`.loop`: :func:`optimize_batched` and the batch size.

The face is lazy (a name imports its module on first use): the storage and the episode queue sit below
:mod:`scara_gym.tuning.study` and :mod:`scara_gym.tuning.objectives`, the loop above them.
"""

from __future__ import annotations

from scara_gym.lazy import lazy_exports

_EXPORTS = {
    "BATCH_SIZE_MAX": "loop",
    "DEFAULT_BATCH_SIZE": "loop",
    "SWITCH_INTERVAL_S": "loop",
    "check_batch_size": "loop",
    "optimize_batched": "loop",
}
"""The package's public names and their modules."""

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, {name: f".{module}" for name, module in _EXPORTS.items()})
