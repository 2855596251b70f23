"""The episode queue: the one thread that runs the kernel calls of submitted constant sets, in order.

:meth:`Objective.submit <scara_gym.tuning.objectives.Objective.submit>` queues a submission here and returns at
once, so that its caller computes the stability constraints (or asks the sampler for the next trial) while the
episodes run; kernel launches stay on one thread, and no GIL is held in the kernel.

A submission may carry a key, an explicit batch id of one objective (:func:`new_id` makes both): when the
submission at the head of the queue gets more than one numba thread, the submissions with its key queued
right behind it run in the same kernel call. Each set's episodes are independent of the others in a call, so
a set's scores are those of a call of its own; one kernel call runs one objective's scenarios, which the key
guarantees (a submission without a key is never merged).
"""

from __future__ import annotations

import itertools
import threading
from collections import deque
from collections.abc import Callable, Hashable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from scara_gym.kernel import BatchResult

EpisodeRun = Callable[[np.ndarray, list[Any], int], tuple[BatchResult, np.ndarray | None]]
"""An objective's kernel part: (constant sets (M, 2, CTRL_N), their laws, numba threads) -> (the episodes'
:class:`~scara_gym.kernel.BatchResult`, the envelope constraint (M,) or None)."""

_IDS = itertools.count(1)


def new_id() -> int:
    """A new id, unique in this process: of an objective or of a batch (the parts of a queue key).

    Returns
    -------
    int
        The id.
    """
    return next(_IDS)


@dataclass(frozen=True)
class _Job:
    """The constant sets (M, 2, CTRL_N) of one submission, waiting for the episode thread."""

    key: Hashable | None
    run: EpisodeRun
    ctrls: np.ndarray
    laws: list[Any]
    threads: int | Callable[[], int]
    future: Future[tuple[BatchResult, np.ndarray | None]]


class EpisodeQueue:
    """The submissions waiting for the episode thread (started with the first submission)."""

    def __init__(self) -> None:
        self.jobs: deque[_Job] = deque()
        self.lock = threading.Lock()
        self.pool: ThreadPoolExecutor | None = None

    def submit(
        self,
        run: EpisodeRun,
        ctrls: np.ndarray,
        laws: list[Any],
        threads: int | Callable[[], int],
        key: Hashable | None = None,
    ) -> Future[tuple[BatchResult, np.ndarray | None]]:
        """Queue the episodes of constant sets for the episode thread.

        Parameters
        ----------
        run : callable
            ``run(ctrls, laws, threads)`` runs the episodes and returns (episodes, envelope).
        ctrls : ndarray
            The sets, (M, 2, CTRL_N).
        laws : list
            Their joint laws.
        threads : int or callable
            Numba threads for the episodes, or a callable asked when the turn comes.
        key : Hashable or None
            Merge with the submissions of the same key queued behind it (None: never).

        Returns
        -------
        Future
            Of the (episodes, envelope) of these sets.
        """
        job = _Job(key, run, ctrls, laws, threads, Future())
        with self.lock:
            self.jobs.append(job)
            if self.pool is None:
                self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="scara-episodes")
            pool = self.pool
        pool.submit(self._turn)
        return job.future

    def _turn(self) -> None:
        """Run the next job, with the jobs of its key queued behind it when it gets more than one thread (a turn
        finds nothing left when an earlier turn took its job)."""
        with self.lock:
            if not self.jobs:
                return
            head = self.jobs.popleft()
        try:
            n = head.threads() if callable(head.threads) else head.threads
        except BaseException as e:
            head.future.set_exception(e)
            return
        take = [head]
        with self.lock:
            while n > 1 and head.key is not None and self.jobs and self.jobs[0].key == head.key:
                take.append(self.jobs.popleft())
        try:
            res, env = head.run(np.concatenate([j.ctrls for j in take]), [law for j in take for law in j.laws], n)
        except BaseException as e:
            for j in take:
                j.future.set_exception(e)
            return
        a = 0
        for j in take:
            b = a + len(j.ctrls)
            part = BatchResult(res.metrics[a:b], res.diverged_tick[a:b], res.scenarios)
            j.future.set_result((part, None if env is None else env[a:b]))
            a = b


EPISODES = EpisodeQueue()
"""The process's episode queue (one episode thread per process)."""

__all__ = ["EPISODES", "EpisodeQueue", "EpisodeRun", "new_id"]
