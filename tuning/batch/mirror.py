"""The in-memory mirror of a stored study that the batch loop's sampler works on.

Asking trials of the mirror (and each ``suggest``) costs no storage round trip. :meth:`Mirror.sync` brings it
up to date at the start of every batch: the trials other workers added or finished since (read as one
delta), and the queued (WAITING) trials, which :meth:`Mirror.claim` takes into the mirror's queue so that the
mirror pops them exactly as Optuna pops its queue. The storage side is :class:`~.storage.StoredStudy`.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import optuna
from optuna.trial import FrozenTrial, TrialState

from scara_gym.tuning.batch.storage import MemoryStudy, StoredStudy, trial_id


class Mirror:
    """An in-memory copy of a stored study (storage trial ids <-> mirror ids); ``mem.study`` is the study the
    sampler asks and tells, ``stored`` the storage side.

    Parameters
    ----------
    study : optuna.Study
        The stored study (its directions and sampler are the mirror's).
    """

    def __init__(self, study: optuna.Study) -> None:
        self.study = study
        self.stored = StoredStudy(study)
        self.mem = MemoryStudy(study.directions, study.sampler)
        self.to_mem: dict[int, int] = {}  # storage trial id -> mirror trial id
        self.to_store: dict[int, int] = {}  # mirror trial id -> storage trial id
        self.mine: set[int] = set()  # storage ids this worker writes
        self.open: set[int] = set()  # other workers' storage ids mirrored unfinished (re-read at each sync)
        self.waiting: dict[int, FrozenTrial] = {}  # queued storage trials not claimed yet
        self.claimed: dict[int, FrozenTrial] = {}  # mirror id -> the queued storage trial it was claimed as
        self.last = -1

    def sync(self) -> None:
        """Mirror other workers' new and progressed trials; remember the queued ones."""
        delta, self.last = self.stored.delta(self.last, self.open | set(self.waiting), self.mine)
        for t in sorted(delta, key=trial_id):
            tid = trial_id(t)
            self.last = max(self.last, tid)
            self.waiting.pop(tid, None)
            if tid in self.mine:
                continue
            if t.state == TrialState.WAITING:
                self.waiting[tid] = t
                continue
            if tid in self.to_mem:
                self.mem.replace(self.to_mem[tid], t)
            else:
                mid = self.mem.add(t)
                self.to_mem[tid], self.to_store[mid] = mid, tid
            if t.state.is_finished():
                self.open.discard(tid)
            else:
                self.open.add(tid)

    def claim(self, k: int) -> None:
        """Claim queued storage trials (atomically, as Optuna pops its queue) into the mirror's queue.

        Parameters
        ----------
        k : int
            The most trials claimed.
        """
        for tid in sorted(self.waiting)[:k] if k > 0 else []:
            t = self.waiting.pop(tid)
            if not self.stored.claim(tid):
                continue
            queued = copy.deepcopy(t)
            queued.state, queued.datetime_start = TrialState.WAITING, None
            mid = self.mem.add(queued)
            self.to_mem[tid], self.to_store[mid] = mid, tid
            self.claimed[mid] = t
            self.mine.add(tid)

    def start(self, trials: Sequence[FrozenTrial]) -> list[int]:
        """Write the asked mirror trials to the storage as RUNNING with their parameters.

        Parameters
        ----------
        trials : sequence of FrozenTrial
            The asked mirror trials.

        Returns
        -------
        list of int
            Their storage ids.
        """
        new = [t for t in trials if trial_id(t) not in self.to_store]
        claimed = [
            (self.to_store[trial_id(t)], t, self.claimed[trial_id(t)]) for t in trials if trial_id(t) in self.to_store
        ]
        ids = self.stored.start(new, claimed)
        for t, tid in zip(new, ids, strict=True):
            self.to_mem[tid], self.to_store[trial_id(t)] = trial_id(t), tid
            self.mine.add(tid)
        return [self.to_store[trial_id(t)] for t in trials]

    def finish(self, asked: Sequence[FrozenTrial], trials: Sequence[FrozenTrial]) -> None:
        """Write the finished mirror trials (attributes, values, state) to the storage.

        Parameters
        ----------
        asked : sequence of FrozenTrial
            The same trials as :meth:`start` wrote them.
        trials : sequence of FrozenTrial
            The finished trials.
        """
        self.stored.finish([(self.to_store[trial_id(t)], a, t) for a, t in zip(asked, trials, strict=True)])


__all__ = ["Mirror"]
