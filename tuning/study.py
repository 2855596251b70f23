"""Optuna plumbing of the workbench: samplers, safe study creation, interruptible runs; the storages are in
:mod:`scara_gym.tuning.storage` (re-exported here).

Creating a study is safe when many workers start at once: upstream Optuna lets 3-15 of 16 simultaneous
``create_study(load_if_exists=True)`` calls crash on the table-creation and study-insert races
(IntegrityError on alembic_version or pg_type); :func:`create_or_load_study` retries those with jittered
backoff, and exactly one worker (the one whose insert wins) runs the ``on_create`` set-up.

SIGINT/SIGTERM (:class:`Interrupt`): the running trial is ended cleanly as FAIL (the objective raises at
its next safe point, so no storage write is torn) and no further trial starts; a second signal interrupts
at once.
"""

from __future__ import annotations

import math
import signal
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import FrameType
from typing import Any

import optuna
from optuna.trial import FrozenTrial, TrialState

from scara_gym.errors import ParameterError
from scara_gym.tuning.batch.storage import StoredStudy, count_trials, trial_id
from scara_gym.tuning.storage import DEFAULT_GRACE_S as DEFAULT_GRACE_S
from scara_gym.tuning.storage import DEFAULT_HEARTBEAT_S as DEFAULT_HEARTBEAT_S
from scara_gym.tuning.storage import DEFAULT_STORAGE as DEFAULT_STORAGE
from scara_gym.tuning.storage import StorageFailure as StorageFailure
from scara_gym.tuning.storage import StorageSpec as StorageSpec
from scara_gym.tuning.storage import _retry
from scara_gym.tuning.storage import check_storage as check_storage
from scara_gym.tuning.storage import open_checked_storage as open_checked_storage
from scara_gym.tuning.storage import open_storage as open_storage
from scara_gym.tuning.storage import parse_storage as parse_storage
from scara_gym.tuning.storage import storage_errors as storage_errors
from scara_gym.tuning.storage import storage_files as storage_files

SAMPLERS = ("tpe", "cmaes", "nsga2", "random")
"""Accepted ``--sampler`` values."""
CONSTRAINT_SAMPLERS = ("tpe", "nsga2", "random")
"""Samplers that accept ``trial.set_constraint`` (CMA-ES ignores constraints and warns; it sees the penalty)."""


def make_sampler(
    name: str, seed: int | None, *, n_objectives: int = 1, ei_candidates: int | None = None
) -> optuna.samplers.BaseSampler:
    """A seeded sampler: 'tpe' (multivariate, constraint-aware), 'cmaes', 'nsga2' or 'random'.

    Parameters
    ----------
    name : str
        One of :data:`SAMPLERS`.
    seed : int or None
        The sampler's seed.
    n_objectives : int
        Objectives of the study (NSGA-II for several).
    ei_candidates : int or None
        TPE's candidates of the expected improvement per ask (None: Optuna's default, 24); fewer make an ask
        cheaper (``experiments/faster_asks.py`` measures what that costs in bests).

    Returns
    -------
    optuna.samplers.BaseSampler
        The sampler.

    Raises
    ------
    ParameterError
        If ``name`` is not a choice, cmaes is asked for several objectives, or ``ei_candidates`` is not an integer
        >= 1 of a TPE sampler.
    """
    if name not in SAMPLERS:
        raise ParameterError(f"sampler must be one of {', '.join(SAMPLERS)}; got {name!r}")
    if name == "cmaes" and n_objectives > 1:
        raise ParameterError("sampler cmaes is single-objective; use nsga2 or tpe for --objective pareto")
    if ei_candidates is not None and (
        name != "tpe" or isinstance(ei_candidates, bool) or not isinstance(ei_candidates, int) or ei_candidates < 1
    ):
        raise ParameterError(f"ei_candidates must be an integer >= 1 and needs sampler tpe; got {ei_candidates!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if name == "tpe":
            extra = {} if ei_candidates is None else {"n_ei_candidates": ei_candidates}
            return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True, **extra)
        if name == "cmaes":
            return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
        if name == "nsga2":
            return optuna.samplers.NSGAIISampler(seed=seed)
        return optuna.samplers.RandomSampler(seed=seed)


def create_or_load_study(
    storage: optuna.storages.BaseStorage,
    name: str,
    directions: Sequence[str],
    sampler: optuna.samplers.BaseSampler | None = None,
    on_create: Callable[[optuna.Study], None] | None = None,
) -> tuple[optuna.Study, bool]:
    """Create study ``name`` or load it if it exists; returns (study, created). Safe under concurrency.

    Exactly one of many simultaneous callers gets ``created=True`` and runs ``on_create`` (e.g. to record the
    problem and enqueue the centre preset); the others load the study.

    Parameters
    ----------
    storage : optuna.storages.BaseStorage
        The storage.
    name : str
        The study's name.
    directions : sequence of str
        ``"minimize"`` or ``"maximize"`` per objective.
    sampler : optuna.samplers.BaseSampler or None
        The sampler.
    on_create : callable or None
        Run with the study by the caller that creates it.

    Returns
    -------
    study : optuna.Study
        The study.
    created : bool
        This caller created it.

    Raises
    ------
    ParameterError
        If a loaded study has other directions.
    """

    def attempt() -> tuple[optuna.Study, bool]:
        try:
            study = optuna.create_study(
                storage=storage, study_name=name, directions=list(directions), sampler=sampler, load_if_exists=False
            )
        except optuna.exceptions.DuplicatedStudyError:
            study = optuna.load_study(storage=storage, study_name=name, sampler=sampler)
            return study, False
        return study, True

    study, created = _retry("create study", attempt)
    if created and on_create is not None:
        _retry("set up study", lambda: on_create(study))
    want = [
        optuna.study.StudyDirection.MINIMIZE if d == "minimize" else optuna.study.StudyDirection.MAXIMIZE
        for d in directions
    ]
    if list(study.directions) != want:
        raise ParameterError(
            f"study {name!r} exists with {len(study.directions)} objective(s) "
            f"{[d.name.lower() for d in study.directions]}; this run needs {list(directions)}"
        )
    return study, created


def load_study(
    storage: optuna.storages.BaseStorage, name: str, sampler: optuna.samplers.BaseSampler | None = None
) -> optuna.Study:
    """Load an existing study.

    Parameters
    ----------
    storage, name, sampler
        As :func:`create_or_load_study`.

    Returns
    -------
    optuna.Study
        The study.

    Raises
    ------
    ParameterError
        Naming the studies that exist when it does not.
    """
    names = [s.study_name for s in optuna.get_all_study_summaries(storage, include_best_trial=False)]
    if name not in names:
        raise ParameterError(f"no study named {name!r} in this storage; studies: {', '.join(names) or 'none'}")
    return optuna.load_study(storage=storage, study_name=name, sampler=sampler)


def wait_for_study_attr(study: optuna.Study, key: str, timeout: float = 60.0) -> Any:
    """A study user attribute, waiting for the creating worker to write it.

    Parameters
    ----------
    study : optuna.Study
        The study.
    key : str
        The attribute.
    timeout : float
        How long to wait [s].

    Returns
    -------
    object
        Its value.

    Raises
    ------
    ParameterError
        If it is not written within ``timeout``.
    """
    deadline = time.monotonic() + timeout
    wait = 0.02
    while True:
        attrs = study.user_attrs
        if key in attrs:
            return attrs[key]
        if time.monotonic() > deadline:
            raise ParameterError(
                f"study {study.study_name!r} has no {key!r} attribute: it was not created by `scara tune`"
            )
        time.sleep(wait)
        wait = min(wait * 2, 1.0)


class Interrupt:
    """SIGINT/SIGTERM handling for a study run (use as a context manager in the main thread).

    The first signal sets ``signum``: a running objective (wrapped by :meth:`wrap`) raises KeyboardInterrupt
    when it returns, so Optuna records the trial as FAIL, and :meth:`callback` stops the study after the
    trial in flight. A second signal raises KeyboardInterrupt at once.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> Interrupt:
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old.clear()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt(f"signal {signum}")
        self.signum = signum

    def wrap(self, objective: Callable[[optuna.trial.Trial], Any]) -> Callable[[optuna.trial.Trial], Any]:
        """``objective`` that raises KeyboardInterrupt (trial -> FAIL) once a signal has arrived.

        Parameters
        ----------
        objective : callable
            The study's objective.

        Returns
        -------
        callable
            The wrapped objective.
        """

        def run(trial: optuna.trial.Trial) -> Any:
            if self.signum is not None:
                raise KeyboardInterrupt(f"signal {self.signum} before the trial")
            value = objective(trial)
            if self.signum is not None:
                trial.set_user_attr("interrupted", signal.Signals(self.signum).name)
                raise KeyboardInterrupt(f"signal {self.signum} during the trial")
            return value

        return run

    def callback(self, study: optuna.Study, trial: FrozenTrial) -> None:
        """Optuna callback: stop the study once a signal has arrived.

        Parameters
        ----------
        study : optuna.Study
            The study.
        trial : FrozenTrial
            The trial that finished.
        """
        if self.signum is not None:
            study.stop()


class Progress:
    """A tqdm progress bar fed by an Optuna callback (one tick per finished trial, best feasible value shown).

    Parameters
    ----------
    total : int or None
        The trials expected (None: unknown).
    enabled : bool or None
        Show the bar (None: tqdm decides, on a terminal).
    desc : str
        The bar's label.
    """

    def __init__(self, total: int | None, enabled: bool | None = None, desc: str = "trials") -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(
            total=total,
            desc=desc,
            unit="trial",
            disable=(None if enabled is None else not enabled),
            dynamic_ncols=True,
            leave=True,
        )
        self.best = math.inf

    def update(self, n: int = 1, best: float | None = None) -> None:
        """Advance the bar.

        Parameters
        ----------
        n : int
            Trials finished.
        best : float or None
            A new objective value, shown when it is the best so far.
        """
        if best is not None and best < self.best:
            self.best = best
            self.bar.set_postfix(best=f"{best:.5g}", refresh=False)
        self.bar.update(n)

    def callback(self, study: optuna.Study, trial: FrozenTrial) -> None:
        """Optuna callback: one tick, with the trial's value when it is feasible and single-objective.

        Parameters
        ----------
        study, trial
            As :meth:`Interrupt.callback`.
        """
        feasible = trial.user_attrs.get("status", "ok") == "ok"
        best = (
            trial.value if (trial.state == TrialState.COMPLETE and len(trial.values or ()) == 1 and feasible) else None
        )
        self.update(1, best)

    def close(self) -> None:
        """Close the bar."""
        self.bar.close()


@dataclass(frozen=True)
class RunResult:
    """What one optimize call did.

    Attributes
    ----------
    states : dict of str to int
        Trials finished, by state name.
    interrupted : int or None
        The signal that stopped it (None: none).
    elapsed_s : float
        Its duration [s].
    """

    states: dict[str, int]
    interrupted: int | None
    elapsed_s: float


def optimize(
    study: optuna.Study,
    objective: Callable[[optuna.trial.Trial], Any],
    *,
    n_trials: int | None,
    timeout: float | None = None,
    max_trials: int | None = None,
    progress: Progress | None = None,
    callbacks: Sequence[Callable[[optuna.Study, FrozenTrial], None]] = (),
) -> RunResult:
    """Run trials until ``n_trials`` (this call), ``timeout`` [s] or ``max_trials`` COMPLETE in the study.

    ``max_trials`` is a common total of all workers: before its objective runs, a trial counts the COMPLETE trials
    and the RUNNING or queued trials numbered before it (:func:`reserved_before`); if they reach ``max_trials`` it is
    PRUNED unevaluated and this worker stops, so the study never holds more than ``max_trials`` COMPLETE trials
    (fewer only if a reserved trial then fails). SIGINT/SIGTERM end the trial in flight as FAIL and return with
    ``interrupted`` set (no exception).

    Parameters
    ----------
    study : optuna.Study
        The study.
    objective : callable
        The objective.
    n_trials : int or None
        Trials of this call (None: no limit).
    timeout : float or None
        Time limit of this call [s].
    max_trials : int or None
        COMPLETE trials of the study, all workers together.
    progress : Progress or None
        The progress bar fed.
    callbacks : sequence of callable
        Further Optuna callbacks.

    Returns
    -------
    RunResult
        The trials finished by state and the signal, if one stopped it.
    """
    if max_trials is not None:
        objective = _reserving(objective, max_trials)
    cbs: list[Callable[[optuna.Study, FrozenTrial], None]] = list(callbacks)
    if max_trials is not None:
        cbs.append(optuna.study.MaxTrialsCallback(max_trials, states=(TrialState.COMPLETE,)))
    counts: dict[str, int] = {}

    def count(study: optuna.Study, trial: FrozenTrial) -> None:
        counts[trial.state.name] = counts.get(trial.state.name, 0) + 1

    cbs.append(count)
    if progress is not None:
        cbs.append(progress.callback)
    if max_trials is not None and count_trials(study, TrialState.COMPLETE) >= max_trials:
        return RunResult({}, None, 0.0)
    t0 = time.perf_counter()
    with Interrupt() as intr, warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        cbs.append(intr.callback)
        try:
            study.optimize(
                intr.wrap(objective), n_trials=n_trials, timeout=timeout, callbacks=cbs, catch=(), gc_after_trial=False
            )
        except KeyboardInterrupt:
            if intr.signum is None:
                raise
            counts["FAIL"] = counts.get("FAIL", 0) + 1  # the interrupted trial (no callback runs for it)
    return RunResult(counts, intr.signum, time.perf_counter() - t0)


RESERVED_ATTR = "over_max_trials"
"""Trial user attribute of a trial pruned unevaluated because ``--max-trials`` was already reserved."""


def _reserving(objective: Callable[[optuna.trial.Trial], Any], max_trials: int) -> Callable[[optuna.trial.Trial], Any]:
    """``objective`` that first reserves its place under the common total ``max_trials`` (see :func:`optimize`)."""

    def run(trial: optuna.trial.Trial) -> Any:
        study = trial.study
        if StoredStudy(study).reserved_before([trial_id(trial)])[0] >= max_trials:
            trial.set_user_attr(RESERVED_ATTR, max_trials)
            study.stop()
            raise optuna.TrialPruned(f"the study already holds or runs {max_trials} trials (--max-trials)")
        return objective(trial)

    return run


def trials_by_state(study: optuna.Study) -> dict[str, int]:
    """Number of the study's trials per state name.

    Parameters
    ----------
    study : optuna.Study
        The study.

    Returns
    -------
    dict of str to int
        State name -> count.
    """
    out: dict[str, int] = {}
    for t in study.get_trials(deepcopy=False):
        out[t.state.name] = out.get(t.state.name, 0) + 1
    return out


__all__ = [
    "CONSTRAINT_SAMPLERS",
    "RESERVED_ATTR",
    "SAMPLERS",
    "Interrupt",
    "Progress",
    "RunResult",
    "create_or_load_study",
    "load_study",
    "make_sampler",
    "optimize",
    "trials_by_state",
    "wait_for_study_attr",
]
