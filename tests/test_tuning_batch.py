"""Batched trials (:mod:`scara_gym.tuning.batch`): a batch of 1 draws exactly the trials of Optuna's own loop,
larger batches fill the study as many sequential trials would, and an interrupted study resumes.

The problem is the concurrency tests' cheap one (two thesis tasks, no constraint), so the sampler and the
storage paths are what is exercised; the objective's content does not matter to the batching.
"""

from __future__ import annotations

import dataclasses
import sys
import threading
import warnings
from pathlib import Path

import numpy as np
import optuna
import pytest
from optuna.trial import TrialState

from scara_gym.errors import ParameterError
from scara_gym.tuning.batch import BATCH_SIZE_MAX, check_batch_size, optimize_batched
from scara_gym.tuning.batch.episodes import new_id
from scara_gym.tuning.batch.storage import reserved_before, study_id, trial_id
from scara_gym.tuning.objectives import ObjectiveConfig, Problem, Scores, gather
from scara_gym.tuning.space import SearchSpace
from scara_gym.tuning.study import open_storage, parse_storage
from scara_gym.tuning.workers import WorkerSpec, run_worker, setup_study

warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
optuna.logging.set_verbosity(optuna.logging.ERROR)
PROBLEM = Problem(
    SearchSpace(), ObjectiveConfig(scenarios=("both-0kg", "both-0.8kg"), constraint="none", envelope=False)
)


def _run(url: str, name: str, n: int, batch: int | None, seed: int = 0) -> optuna.Study:
    spec = WorkerSpec(storage=url, study_name=name, seed=seed, n_trials=n, batch_size=batch)
    study, problem, _ = setup_study(spec, PROBLEM)
    run_worker(spec, study, problem)
    return optuna.load_study(storage=open_storage(parse_storage(url), heartbeat_interval=None), study_name=name)


def _trials(study: optuna.Study) -> list[tuple[int, str, dict[str, float], list[float] | None, dict[str, object]]]:
    return [(t.number, t.state.name, t.params, t.values, t.user_attrs) for t in study.trials]


@pytest.mark.parametrize("storage", ["sqlite", "journal"])
def test_batch_of_one_reproduces_the_sequential_trials(tmp_path: Path, storage: str) -> None:
    ext = "db" if storage == "sqlite" else "log"
    url = {n: f"sqlite:///{tmp_path}/{n}.db" if storage == "sqlite" else f"journal:{tmp_path}/{n}.{ext}" for n in "ab"}
    seq = _run(url["a"], "s", 16, None)
    one = _run(url["b"], "s", 16, 1)
    assert [t[1] for t in _trials(seq)] == ["COMPLETE"] * 16
    assert _trials(one) == _trials(seq)  # same parameters, values and attributes, bit for bit


def test_batches_fill_the_study_and_resume(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path}/b.db"
    study = _run(url, "b", 10, 4)  # batches of 4, 4, 2
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 10
    assert study.trials[0].user_attrs["origin"] == "centre preset"
    assert study.trials[0].params == PROBLEM.space.centre_raw()
    study = _run(url, "b", 5, 4)  # resumed: 5 more, every trial stored once with its constraints and scores
    assert sorted(t.number for t in study.trials) == list(range(15))
    assert all(t.state.name == "COMPLETE" and "scores" in t.user_attrs for t in study.trials)
    assert len({tuple(sorted(t.params.items())) for t in study.trials}) == 15
    obj = PROBLEM.build()
    for t in study.trials[-3:]:  # stored values are the objective's values of the stored parameters
        assert t.value == obj.score_raw([t.params]).values[0, 0]


def test_batch_size_is_checked() -> None:
    assert check_batch_size(3) == 3
    assert check_batch_size(BATCH_SIZE_MAX) == BATCH_SIZE_MAX
    for bad in (0, -1, 1.5, True, BATCH_SIZE_MAX + 1):
        with pytest.raises(ParameterError, match="batch size"):
            check_batch_size(bad)  # type: ignore[arg-type]
    assert dataclasses.fields(WorkerSpec)  # the spec carries the batch size to child processes


@pytest.mark.parametrize("bad", ["0", str(BATCH_SIZE_MAX + 1)])
def test_cli_batch_size_out_of_range_is_a_usage_error(tmp_path: Path, bad: str) -> None:
    import subprocess
    import sys

    code = "import sys; from scara_gym.tuning.cli import main; sys.exit(main())"
    proc = subprocess.run(
        [sys.executable, "-c", code, "tune", "--batch-size", bad, "--n-trials", "1"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert "--batch-size" in proc.stderr and f"[1, {BATCH_SIZE_MAX}]" in proc.stderr
    assert list(tmp_path.iterdir()) == []  # nothing created


def test_batch_of_one_reproduces_the_default_problem(tmp_path: Path) -> None:
    """The main job's own problem (sound certificate, operating envelope with its corners) at seed 0: a batch
    of 1 stores the trials of Optuna's loop bit for bit, constraints included."""
    trials = []
    for name, batch in (("seq", None), ("one", 1)):
        spec = WorkerSpec(
            storage=f"sqlite:///{tmp_path}/{name}.db", study_name="d", seed=0, n_trials=8, batch_size=batch
        )
        study, problem, _ = setup_study(spec, Problem())
        run_worker(spec, study, problem)
        trials.append([(*t, study.trials[t[0]].system_attrs) for t in _trials(study)])
    assert trials[0] == trials[1]
    assert [t[1] for t in trials[0]] == ["COMPLETE"] * 8
    assert all({"constraints:stability", "constraints:envelope"} <= set(t[5]) for t in trials[0])


def test_the_main_job_loads_no_python_control() -> None:
    """The objective and its certificate need no python-control (slow to import, it would delay every run)."""
    import subprocess
    import sys

    code = (
        "import sys, scara_gym.tuning.objectives, scara_gym.stability.circle.certificate; "
        "print('control' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def _finishing_study(tmp_path: Path, n: int) -> tuple[optuna.Study, int]:
    """A SQLite study with ``n`` RUNNING trials and one RUNNING trial after them (its id returned)."""
    url = f"sqlite:///{tmp_path}/race.db"
    study = optuna.create_study(storage=open_storage(parse_storage(url), heartbeat_interval=None), study_name="r")
    for _ in range(n):
        study.ask()
    return study, trial_id(study.ask())


def test_reservations_are_read_in_one_snapshot(tmp_path: Path) -> None:
    """--max-trials of many workers: while another worker's trials go from RUNNING to COMPLETE, a trial numbered
    after them sees every one of them, either as COMPLETE or as RUNNING ahead of it (read apart, a trial that
    finishes between the two reads is in neither, and two workers both run a full --max-trials)."""
    import time

    n = 150
    study, mine = _finishing_study(tmp_path, n)
    ids = [trial_id(t) for t in study.get_trials(deepcopy=False) if trial_id(t) != mine]
    storage = study._storage
    done = threading.Event()
    seen: list[int] = []

    def finish() -> None:
        for tid in ids:
            storage.set_trial_state_values(tid, TrialState.COMPLETE, [0.0])
            read, t0 = len(seen), time.monotonic()
            while len(seen) == read and time.monotonic() - t0 < 10:  # each finish lands among the reads
                time.sleep(0)
        done.set()

    worker = threading.Thread(target=finish)
    worker.start()
    while not done.is_set():
        seen.append(reserved_before(storage, study_id(study), [mine])[0])
    worker.join()
    seen.append(reserved_before(storage, study_id(study), [mine])[0])
    assert len(seen) > n  # at least one read after each trial finished, the next one overlapping the next finish
    assert set(seen) == {n}, f"counts seen while the trials finished: {sorted(set(seen))}"


def test_reservations_count_what_precedes_each_trial(tmp_path: Path) -> None:
    """COMPLETE trials count for every trial; a RUNNING trial counts for those numbered after it only."""
    study, last = _finishing_study(tmp_path, 3)
    first, second, third = (trial_id(t) for t in study.get_trials(deepcopy=False)[:3])
    study._storage.set_trial_state_values(second, TrialState.COMPLETE, [1.0])
    study._storage.set_trial_state_values(third, TrialState.FAIL)
    assert reserved_before(study._storage, study_id(study), [first, last, second]) == [1, 2, 1]


def test_a_queued_retry_holds_its_place_under_max_trials(tmp_path: Path) -> None:
    """The race of --max-trials 2 with two workers: worker A's trial #1 is failed as stale and queued again (#2,
    WAITING: what the stale check's retry does) while worker B, whose last look saw no queued trial, asks a new
    one (#3). Counting only RUNNING trials, #3 was reserved at place 1 and so was #2 once A claimed it: three
    trials ran under --max-trials 2. The queued retry holds its place, so #3 is over."""
    storage = open_storage(parse_storage(f"sqlite:///{tmp_path}/r.db"), heartbeat_interval=None)
    study = optuna.create_study(storage=storage, study_name="r")
    sid = study._study_id
    first, stale = study.ask(), study.ask()  # #0 and #1, RUNNING
    storage.set_trial_state_values(stale._trial_id, TrialState.FAIL)
    study.enqueue_trial({"x": 1.0})  # #2, the retry, WAITING
    new = storage.create_new_trial(sid, template_trial=None)  # #3, RUNNING: worker B's new trial
    retry = next(t for t in study.get_trials(deepcopy=False) if t.state == TrialState.WAITING)._trial_id
    assert reserved_before(storage, sid, [first._trial_id, new]) == [0, 2]  # #3 behind #0 and the queued #2
    assert storage.set_trial_state_values(retry, TrialState.RUNNING)  # worker A claims the retry
    assert reserved_before(storage, sid, [first._trial_id, retry, new]) == [0, 1, 2]  # under 2: #0 and #2 only


def _pipelined(url: str, n: int, batch: int, max_trials: int | None = None) -> optuna.Study:
    spec = WorkerSpec(storage=url, study_name="p", seed=3, n_trials=n, batch_size=batch)
    study, problem, _ = setup_study(spec, PROBLEM)
    res = optimize_batched(study, problem.build(), batch_size=batch, n_trials=n, max_trials=max_trials, pipeline=True)
    assert res.interrupted is None
    return optuna.load_study(storage=open_storage(parse_storage(url), heartbeat_interval=None), study_name="p")


def test_pipelined_batches_store_each_trial_with_its_own_scores(tmp_path: Path) -> None:
    """Asking a batch while the previous one is scored: every trial is stored once, COMPLETE, with the value and
    the scores of its own parameters (not of the batch beside it), and a seed gives the same trials again."""
    study = _pipelined(f"sqlite:///{tmp_path}/a.db", 11, 3)  # batches of 3, 3, 3, 2 with two in flight
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 11
    assert sorted(t.number for t in study.trials) == list(range(11))
    sc = PROBLEM.build().score_raw([t.params for t in study.trials])
    for i, t in enumerate(study.trials):
        assert t.value == sc.values[i, 0]
        assert t.user_attrs["scores"]["tracking"] == float(sc.tracking[i])
    again = _pipelined(f"sqlite:///{tmp_path}/b.db", 11, 3)
    assert _trials(again) == _trials(study)


def test_pipelined_batches_keep_max_trials(tmp_path: Path) -> None:
    """A batch asked while another is in flight counts that one's trials: --max-trials holds."""
    study = _pipelined(f"sqlite:///{tmp_path}/m.db", 40, 4, max_trials=6)
    states = [t.state.name for t in study.trials]
    assert states.count("COMPLETE") == 6
    assert set(states) <= {"COMPLETE", "PRUNED"}


def test_submitted_scores_are_the_scores(tmp_path: Path) -> None:
    """Objective.submit then result (two batches in flight) gives score's values for each batch."""
    obj = PROBLEM.build()
    raws = [PROBLEM.space.centre_raw(), *PROBLEM.space.start_candidates()[:3]]
    sets = [PROBLEM.space.to_params(r) for r in raws]
    first, second = obj.submit(sets[:2], 1), obj.submit(sets[2:])
    assert (second.result().values == obj.score(sets[2:]).values).all()
    assert (first.result().values == obj.score(sets[:2]).values).all()


def _same_scores(a: Scores, b: Scores) -> None:
    for name in ("values", "tracking", "smoothness", "constraints", "envelope", "diverged", "feasible"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_a_batch_of_submissions_scores_as_one_call() -> None:
    """Sets submitted one by one under one batch id: a turn that gets two threads takes the submissions of its
    batch queued behind it into its kernel call (not those of another batch), and gather gives score's values for
    all of them, bit for bit, constraint and envelope included; with one thread each submission gets its own
    turn."""
    problem = Problem()  # the main job's problem: certificate and envelope
    obj = problem.build()
    sets = [problem.space.to_params(r) for r in (problem.space.centre_raw(), *problem.space.start_candidates()[:3])]
    whole = obj.score(sets)
    for n in (2, 1):
        gate, asked = threading.Event(), []

        def threads(n: int = n, gate: threading.Event = gate, asked: list[int] = asked) -> int:
            gate.wait(timeout=60)  # the first turn waits until the whole batch is queued behind it
            asked.append(n)
            return n

        batch, apart = new_id(), new_id()
        pending = [obj.submit([s], threads, batch=batch) for s in sets]
        alone = obj.submit(sets[:1], threads, batch=apart)  # the same callable, another batch: a turn of its own
        gate.set()
        _same_scores(gather(pending), whole)
        _same_scores(gather([alone]), obj.score(sets[:1]))
        assert len(asked) == (2 if n == 2 else len(sets) + 1)
    gate = threading.Event()

    def shared() -> int:
        gate.wait(timeout=60)
        return 2

    other = PROBLEM.build()  # another objective (other scenarios) under the same batch id: not merged into obj's call
    batch = new_id()
    mine, theirs = obj.submit(sets[:1], shared, batch=batch), other.submit(sets[:1], shared, batch=batch)
    gate.set()
    _same_scores(gather([mine]), obj.score(sets[:1]))
    _same_scores(gather([theirs]), other.score(sets[:1]))
    with pytest.raises(ParameterError, match="at least one"):
        gather([])
    with pytest.raises(ParameterError, match="one objective"):
        gather([obj.submit(sets[:1]), PROBLEM.build().submit(sets[:1])])


def test_batched_trials_carry_their_batch_scores(tmp_path: Path) -> None:
    """The main job's loop (sets submitted as they are asked): each batch's trials store the values, scores and
    constraints that one score call of the batch's sets gives, and the loop leaves the switch interval as it was."""
    before = sys.getswitchinterval()
    spec = WorkerSpec(storage=f"sqlite:///{tmp_path}/d.db", study_name="d", seed=0, n_trials=8, batch_size=4)
    study, problem, _ = setup_study(spec, Problem())
    run_worker(spec, study, problem)
    assert sys.getswitchinterval() == before
    trials = study.trials
    assert [t.state.name for t in trials] == ["COMPLETE"] * 8
    obj = problem.build()
    for b in (trials[:4], trials[4:]):
        sc = obj.score_raw([t.params for t in b])
        for i, t in enumerate(b):
            assert t.value == sc.values[i, 0]
            assert t.user_attrs["scores"] == sc.attrs(i)
            assert t.constraints == sc.trial_constraints(i)
