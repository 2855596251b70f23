"""The wall around Optuna's private API (:mod:`scara_gym.tuning.batch.storage`): each private name it uses works on
the installed Optuna (a failure names the name and the version), and no other module of the project uses one.

Each name of :data:`~scara_gym.tuning.batch.storage.PRIVATE_NAMES` has one probe here that runs the wall's code
built on it against a real SQLite study and checks the result through Optuna's public API.
"""

from __future__ import annotations

import copy
import re
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import optuna
import pytest
from optuna.distributions import FloatDistribution
from optuna.storages import RDBStorage
from optuna.trial import TrialState

from scara_gym.tuning.batch.storage import (
    PRIVATE_NAMES,
    MemoryStudy,
    StoredStudy,
    WorkbenchRDBStorage,
    count_trials,
    reserved_before,
    storage_backend,
    study_id,
    study_storage,
    trial_id,
)
from scara_gym.tuning.study import open_storage, parse_storage

warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
optuna.logging.set_verbosity(optuna.logging.ERROR)
pytestmark = pytest.mark.filterwarnings("ignore:Heartbeat of storage is supposed to be used with Study.optimize")
ROOT = Path(__file__).resolve().parents[1]
DIST = FloatDistribution(0.0, 1.0)


def _study(tmp_path: Path, heartbeat: int | None = None, grace: int | None = None) -> optuna.Study:
    url = f"sqlite:///{tmp_path}/s.db"
    storage = open_storage(parse_storage(url), heartbeat_interval=heartbeat, grace_period=grace)
    return optuna.create_study(storage=storage, study_name="s", load_if_exists=True)


def _started(tmp_path: Path) -> tuple[optuna.Study, StoredStudy, int, float]:
    """A study with one trial written RUNNING by the wall (parameter x, one user and one system attribute)."""
    study = _study(tmp_path, heartbeat=60)
    mem = MemoryStudy(study.directions, study.sampler)
    t = mem.study.ask()
    x = t.suggest_float("x", 0.0, 1.0)
    t.set_user_attr("u", [1, 2])
    asked = copy.deepcopy(mem.get(trial_id(t)))
    asked.system_attrs = {"s": "a"}
    stored = StoredStudy(study)
    (tid,) = stored.start([asked], [])
    return study, stored, tid, x


def _scoped_session(tmp_path: Path) -> None:
    study = _study(tmp_path)
    first, second, third = (study.ask() for _ in range(3))
    study.tell(second, 1.0)
    ids = [trial_id(t) for t in (first, second, third)]
    assert reserved_before(study._storage, study_id(study), ids) == [1, 1, 2]  # finished: the COMPLETE count
    assert StoredStudy(study)._ids_above(ids[0]) == ids[1:]


def _models(tmp_path: Path) -> None:
    study, stored, tid, x = _started(tmp_path)
    t = study_storage(study).get_trial(tid)
    assert (t.state, t.params, t.distributions, t.user_attrs, t.system_attrs) == (
        TrialState.RUNNING,
        {"x": x},
        {"x": DIST},
        {"u": [1, 2]},
        {"s": "a"},
    )
    done = copy.deepcopy(t)
    done.state, done.values = TrialState.COMPLETE, [0.5]
    done.set_user_attr("v", 3)
    stored.finish([(tid, t, done)])
    again = study_storage(study).get_trial(tid)
    assert (again.state, again.values, again.user_attrs) == (TrialState.COMPLETE, [0.5], {"u": [1, 2], "v": 3})
    assert stored.n_complete() == 1


def _cached_storage(tmp_path: Path) -> None:
    from optuna.storages._cached_storage import _CachedStorage

    assert isinstance(_study(tmp_path)._storage, _CachedStorage)


def _backend(tmp_path: Path) -> None:
    study = _study(tmp_path)
    assert isinstance(storage_backend(study._storage), WorkbenchRDBStorage)
    assert study_storage(study) is storage_backend(study._storage)


def _create_new_trial(tmp_path: Path) -> None:
    study = _study(tmp_path, heartbeat=60)
    storage = study_storage(study)
    beats: list[int] = []
    storage.record_heartbeat = beats.append  # type: ignore[method-assign]
    made = [storage.create_new_trial(study_id(study)), trial_id(study.ask())]  # the plain and the cached path
    assert beats == made, "a trial created RUNNING gets its heartbeat at once (WorkbenchRDBStorage._create_new_trial)"


def _get_stale_trial_ids(tmp_path: Path) -> None:
    plain = _study(tmp_path)  # no heartbeats: a trial RUNNING without one, as a worker killed before its first beat
    orphan = trial_id(plain.ask())
    study = _study(tmp_path, heartbeat=1, grace=1)
    beaten = trial_id(study.ask())  # with a heartbeat that then stops
    time.sleep(2.2)  # past the grace period [s] (SQLite's clock counts whole seconds)
    assert sorted(study_storage(study)._get_stale_trial_ids(study_id(study))) == [orphan, beaten]  # type: ignore[attr-defined]
    optuna.storages.fail_stale_trials(study)
    assert [t.state for t in study.get_trials()[:2]] == [TrialState.FAIL, TrialState.FAIL]


def _get_trials(tmp_path: Path) -> None:
    study = _study(tmp_path)
    ids = [trial_id(study.ask()) for _ in range(4)]
    stored = StoredStudy(study)
    everything, last = stored.delta(-1, set(), set())
    assert ([trial_id(t) for t in everything], last) == (ids, -1)
    delta, last = stored.delta(ids[1], {ids[0]}, {ids[3]})  # above ids[1] but this worker's own, and ids[0] again
    assert ([trial_id(t) for t in delta], last) == ([ids[0], ids[2]], ids[3])


def _set_trial_attr_without_commit(tmp_path: Path) -> None:
    study = _study(tmp_path)
    study.enqueue_trial({"x": 0.5}, user_attrs={"origin": "queued"})
    (tid,) = [trial_id(t) for t in study.get_trials()]
    stored = StoredStudy(study)
    was = study_storage(study).get_trial(tid)
    assert stored.claim(tid) and not stored.claim(tid)
    asked = copy.deepcopy(was)
    asked.set_user_attr("origin", "claimed")
    stored.start([], [(tid, asked, was)])
    assert study_storage(study).get_trial(tid).user_attrs == {"origin": "claimed"}


def _set_trial(tmp_path: Path) -> None:
    study = _study(tmp_path)
    mem = MemoryStudy(study.directions, study.sampler)
    first, second = mem.study.ask(), mem.study.ask()
    mem.study.tell(first, 2.0)
    mem.replace(trial_id(second), mem.get(trial_id(first)))
    got = mem.get(trial_id(second))
    assert (got.number, trial_id(got), got.state, got.values) == (1, trial_id(second), TrialState.COMPLETE, [2.0])


def _study_storage(tmp_path: Path) -> None:
    study = _study(tmp_path)
    study.tell(study.ask(), 1.0)
    study.ask()
    assert count_trials(study, TrialState.COMPLETE) == 1 and count_trials(study, TrialState.RUNNING) == 1


def _study_id(tmp_path: Path) -> None:
    study = _study(tmp_path)
    assert study_id(study) == study_storage(study).get_study_id_from_name("s")


def _trial_id(tmp_path: Path) -> None:
    study = _study(tmp_path)
    trials = [study.ask() for _ in range(3)]
    storage = study_storage(study)
    for t in [*trials, *study.get_trials()]:
        assert trial_id(t) == storage.get_trial_id_from_study_id_trial_number(study_id(study), t.number)


PROBES: dict[str, Callable[[Path], None]] = {
    "optuna.storages._rdb.storage._create_scoped_session": _scoped_session,
    "optuna.storages._rdb.models": _models,
    "optuna.storages._cached_storage._CachedStorage": _cached_storage,
    "RDBStorage._create_new_trial": _create_new_trial,
    "RDBStorage._get_stale_trial_ids": _get_stale_trial_ids,
    "RDBStorage._get_trials": _get_trials,
    "RDBStorage._set_trial_attr_without_commit": _set_trial_attr_without_commit,
    "InMemoryStorage._set_trial": _set_trial,
    "_CachedStorage._backend": _backend,
    "Study._storage": _study_storage,
    "Study._study_id": _study_id,
    "FrozenTrial._trial_id": _trial_id,
}


def test_every_private_name_has_a_probe() -> None:
    assert set(PROBES) == set(PRIVATE_NAMES)


@pytest.mark.parametrize("name", PRIVATE_NAMES)
def test_each_private_optuna_name_works_on_the_installed_optuna(tmp_path: Path, name: str) -> None:
    method = re.fullmatch(r"(RDBStorage|InMemoryStorage)\.(\w+)", name)
    try:
        if method is not None:  # the method is there, with the arguments the wall passes
            cls = RDBStorage if method[1] == "RDBStorage" else optuna.storages.InMemoryStorage
            assert callable(getattr(cls, method[2])), f"{name} is not a method"
        PROBES[name](tmp_path)
    except Exception as exc:
        pytest.fail(
            f"the private Optuna name {name} does not work as scara_gym.tuning.batch.storage uses it on optuna "
            f"{optuna.__version__}: {type(exc).__name__}: {exc}",
            pytrace=False,
        )


PRIVATE_USE = re.compile(
    r"_rdb\b|_create_scoped_session|_create_new_trial|_get_stale_trial_ids|_set_trial_attr_without_commit|"
    r"\._get_trials\(|\._set_trial\(|_CachedStorage|\._trial_id\b|\._study_id\b|\._storage\b|\._backend\b|\.storages\._"
)


def test_no_other_module_uses_a_private_optuna_name() -> None:
    """The wall is the one module of the package (and its baselines) that reaches Optuna's private API."""
    users = sorted(
        str(p.relative_to(ROOT))
        for folder in ("scara_gym", "tuning", "baselines")
        for p in (ROOT / folder).rglob("*.py")
        if PRIVATE_USE.search(p.read_text())
    )
    assert users == ["tuning/batch/storage.py"]
