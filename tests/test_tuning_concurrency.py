"""Real concurrency of the tuning workbench: worker processes on SQLite and on a throw-away PostgreSQL cluster.

- 2 ``scara tune`` processes x 50 trials on one new SQLite study: 100 COMPLETE trials, no duplicates;
- 16 workers that create the same new study at the same instant (SQLite and PostgreSQL) all succeed;
- 8 PostgreSQL workers x 20 trials: 160 trials whose values equal a recomputation;
- a ``scara tune`` worker killed with SIGKILL mid-trial: after the grace period its trial is failed and
  retried with the same parameters by the next worker, and the study reaches its trial count.
- ``--max-trials 3`` with two workers whose batch steps are delayed at random (a loaded machine): exactly 3
  COMPLETE trials, the rest PRUNED, on SQLite and on PostgreSQL.

The PostgreSQL cluster is created by the fixture (initdb + pg_ctl on loopback, run as an unprivileged user
when the tests run as root); the PostgreSQL tests are skipped only when no PostgreSQL binaries exist.
"""

from __future__ import annotations

import glob
import json
import os
import pwd
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import optuna
import pytest

from scara_gym.tuning.report import study_problem
from scara_gym.tuning.study import open_storage, parse_storage

from ._helpers import ENV, SCARA, popen_scara, release_together

optuna.logging.set_verbosity(optuna.logging.ERROR)
HERE = Path(__file__).resolve().parent
WORKER = HERE / "tuning_worker.py"


# ---------------------------------------------------------------- PostgreSQL fixture


def _pg_binaries() -> tuple[str, str] | None:
    """(initdb, pg_ctl) from PATH or the newest /usr/lib/postgresql/*/bin."""
    initdb, pg_ctl = shutil.which("initdb"), shutil.which("pg_ctl")
    if initdb and pg_ctl:
        return initdb, pg_ctl
    for d in sorted(glob.glob("/usr/lib/postgresql/*/bin"), key=lambda p: float(p.split("/")[-2]), reverse=True):
        if os.access(f"{d}/initdb", os.X_OK) and os.access(f"{d}/pg_ctl", os.X_OK):
            return f"{d}/initdb", f"{d}/pg_ctl"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class PgServer:
    port: int

    def new_database(self, name: str) -> str:
        """Create an empty database; returns its Optuna storage URL."""
        import psycopg2

        conn = psycopg2.connect(host="127.0.0.1", port=self.port, user="postgres", dbname="postgres")
        conn.autocommit = True
        with conn.cursor() as cur:
            cur.execute(f'CREATE DATABASE "{name}"')
        conn.close()
        return f"postgresql://postgres@127.0.0.1:{self.port}/{name}"


@pytest.fixture(scope="module")
def pg() -> Iterator[PgServer]:
    bins = _pg_binaries()
    if bins is None:
        pytest.skip("no PostgreSQL binaries (initdb, pg_ctl) on PATH or in /usr/lib/postgresql/*/bin")
    initdb, pg_ctl = bins
    base = Path(tempfile.mkdtemp(prefix="scara-pg-"))
    as_user: list[str] = []
    if os.geteuid() == 0:  # initdb and postgres refuse to run as root
        name = "postgres"
        try:
            pw = pwd.getpwnam(name)
        except KeyError:
            name, pw = "nobody", pwd.getpwnam("nobody")
        os.chown(base, pw.pw_uid, pw.pw_gid)
        runuser = shutil.which("runuser")
        as_user = (
            [runuser, "-u", name, "--"]
            if runuser
            else ["setpriv", f"--reuid={pw.pw_uid}", f"--regid={pw.pw_gid}", "--clear-groups"]
        )
    data, port = base / "data", _free_port()
    subprocess.run(
        [*as_user, initdb, "-D", str(data), "-U", "postgres", "--auth=trust", "-E", "UTF8", "--no-sync"],
        check=True,
        capture_output=True,
        timeout=120,
    )
    opts = f"-p {port} -k {base} -c listen_addresses=127.0.0.1 -c fsync=off -c max_connections=300"
    subprocess.run(
        [*as_user, pg_ctl, "-D", str(data), "-l", str(base / "log"), "-w", "-t", "60", "-o", opts, "start"],
        check=True,
        capture_output=True,
        timeout=120,
    )
    try:
        yield PgServer(port)
    finally:
        subprocess.run([*as_user, pg_ctl, "-D", str(data), "-m", "immediate", "stop"], capture_output=True, timeout=60)
        shutil.rmtree(base, ignore_errors=True)


# ---------------------------------------------------------------- helpers


def _study(url: str, name: str) -> optuna.Study:
    return optuna.load_study(study_name=name, storage=open_storage(parse_storage(url), heartbeat_interval=None))


def _start_workers_at_once(url: str, name: str, n_workers: int, n_trials: int, sync: Path) -> list[dict]:
    """Start the worker script n times, release them together once all have imported; their JSON results."""
    argvs = [[sys.executable, str(WORKER), url, name, str(n_trials), str(k), str(sync)] for k in range(n_workers)]
    return [json.loads(out.strip().splitlines()[-1]) for out in release_together(argvs, sync)]


def _check_all_succeeded(url: str, name: str, results: list[dict], n_workers: int, n_trials: int) -> None:
    assert len(results) == n_workers
    assert sum(r["created"] for r in results) == 1  # exactly one worker created the study
    study = _study(url, name)
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * (n_workers * n_trials)
    assert [t.number for t in study.trials] == list(range(n_workers * n_trials))
    assert study_problem(study).objective.scenarios == ("both-0kg", "both-0.8kg")
    assert sum(t.user_attrs.get("origin") == "centre preset" for t in study.trials) == 1


def _sqlite_states(db: Path) -> list[tuple[int, str]]:
    with sqlite3.connect(db, timeout=30) as con:
        return list(con.execute("SELECT number, state FROM trials ORDER BY number"))


# ---------------------------------------------------------------- SQLite


def test_two_cli_processes_share_one_sqlite_study(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path}/two.db"
    procs = [
        popen_scara(
            [
                "tune",
                "--storage",
                url,
                "--study-name",
                "two",
                "--n-trials",
                "50",
                "--seed",
                str(seed),
                "--no-table",
                "--no-progress",
                "--no-empirical",
            ],
            tmp_path,
        )
        for seed in (0, 1)
    ]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    study = _study(url, "two")
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 100
    assert sorted(t.number for t in study.trials) == list(range(100))
    params = {tuple(sorted(t.params.items())) for t in study.trials}
    assert len(params) == 100  # no duplicated trial


def test_sixteen_workers_create_one_new_sqlite_study_at_once(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path}/sixteen.db"
    results = _start_workers_at_once(url, "s16", 16, 2, tmp_path / "sync")
    _check_all_succeeded(url, "s16", results, 16, 2)


def test_sigkilled_worker_trial_is_failed_and_retried_with_its_parameters(tmp_path: Path) -> None:
    db = tmp_path / "kill.db"
    common = [
        "tune",
        "--storage",
        f"sqlite:///{db}",
        "--study-name",
        "k",
        "--heartbeat",
        "1",
        "--grace",
        "2",
        "--no-table",
        "--no-progress",
        "--no-empirical",
    ]
    killed: tuple[int, str] | None = None
    for attempt in range(5):  # the kill may land between two trials: then try again
        proc = subprocess.Popen(
            [*SCARA, *common, "--n-trials", "100000", "--seed", str(attempt)],
            cwd=tmp_path,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            env=ENV,
        )
        deadline = time.monotonic() + 120
        target = 5 * (attempt + 1)
        while time.monotonic() < deadline:
            time.sleep(0.1)
            try:
                states = _sqlite_states(db) if db.exists() else []
            except sqlite3.OperationalError:
                continue
            if [s for _, s in states].count("COMPLETE") >= target and any(s == "RUNNING" for _, s in states):
                break
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
        running = [(n, s) for n, s in _sqlite_states(db) if s == "RUNNING"]
        if running:
            killed = running[0]
            break
    assert killed is not None, "no kill landed inside a trial in 5 attempts"
    number = killed[0]
    study = _study(f"sqlite:///{db}", "k")
    killed_params = study.trials[number].params
    n_complete = sum(t.state.name == "COMPLETE" for t in study.trials)
    time.sleep(3.5)  # past the grace period
    target = n_complete + 5
    done = subprocess.run(
        [*SCARA, *common, "--max-trials", str(target), "--seed", "99"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    study = _study(f"sqlite:///{db}", "k")
    states = [t.state.name for t in study.trials]
    assert "RUNNING" not in states and "WAITING" not in states
    assert study.trials[number].state.name == "FAIL"
    retries = [t for t in study.trials if t.system_attrs.get("failed_trial") == number]
    assert len(retries) == 1 and retries[0].state.name == "COMPLETE"
    assert all(retries[0].params[k] == v for k, v in killed_params.items())
    assert states.count("COMPLETE") == target


# ---------------------------------------------------------------- PostgreSQL


@pytest.mark.postgres
def test_sixteen_workers_create_one_new_postgresql_study_at_once(pg: PgServer, tmp_path: Path) -> None:
    url = pg.new_database("sixteen")
    results = _start_workers_at_once(url, "p16", 16, 2, tmp_path / "sync")
    _check_all_succeeded(url, "p16", results, 16, 2)


@pytest.mark.postgres
def test_eight_postgresql_workers_values_equal_a_recomputation(pg: PgServer, tmp_path: Path) -> None:
    url = pg.new_database("eight")
    results = _start_workers_at_once(url, "p8", 8, 20, tmp_path / "sync")
    _check_all_succeeded(url, "p8", results, 8, 20)
    study = _study(url, "p8")
    objective = study_problem(study).build()
    scores = objective.score_raw([t.params for t in study.trials])
    for t, values, status in zip(study.trials, scores.values, (scores.status(i) for i in range(160)), strict=True):
        assert list(t.values) == pytest.approx(list(values), rel=1e-13, abs=0)
        assert t.user_attrs["status"] == status
    assert len({tuple(sorted(t.params.items())) for t in study.trials}) == 160


# ---------------------------------------------------------------- --max-trials under load

DELAYED = HERE / "tuning_delayed_worker.py"


def _max_trials_under_delays(url: str, sync: Path, *, max_trials: int = 3, n_workers: int = 2) -> list[str]:
    """Create the study as ``scara tune`` does, run ``n_workers`` delayed workers (every storage step of a batch
    preceded and followed by a random sleep of up to 0.2 s) with ``max_trials``; the study's trial states."""
    from scara_gym.tuning.objectives import ObjectiveConfig, Problem
    from scara_gym.tuning.space import SearchSpace
    from scara_gym.tuning.workers import WorkerSpec, setup_study

    problem = Problem(SearchSpace(), ObjectiveConfig(scenarios=("joint1-0kg",), constraint="none", envelope=False))
    setup_study(WorkerSpec(storage=url, study_name="mt", seed=0, max_trials=max_trials), problem)
    release_together(
        [
            [sys.executable, str(DELAYED), url, "mt", str(max_trials), str(k), str(sync), "0.2", "1"]
            for k in range(n_workers)
        ],
        sync,
    )
    return [t.state.name for t in _study(url, "mt").trials]


@pytest.mark.parametrize("run", range(2))
def test_max_trials_is_a_common_total_under_delays_on_sqlite(tmp_path: Path, run: int) -> None:
    states = _max_trials_under_delays(f"sqlite:///{tmp_path}/mt.db", tmp_path / "sync")
    assert states.count("COMPLETE") == 3 and set(states) <= {"COMPLETE", "PRUNED"}, states


@pytest.mark.postgres
@pytest.mark.parametrize("run", range(2))
def test_max_trials_is_a_common_total_under_delays_on_postgresql(pg: PgServer, tmp_path: Path, run: int) -> None:
    states = _max_trials_under_delays(pg.new_database(f"mt{run}"), tmp_path / "sync")
    assert states.count("COMPLETE") == 3 and set(states) <= {"COMPLETE", "PRUNED"}, states
