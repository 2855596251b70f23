"""The promises of the ``scara`` command line, kept: one stderr line and exit 2 for a usage error (1 for a run-time
failure), no traceback, no "internal error", every input unchanged and nothing created; files written whole; no
infeasible trial reported as the tuned best; ``--max-trials`` a common total.

The table runs on real files in a scratch folder (the working directory), a real full tmpfs (root only; skipped
with the reason elsewhere), a real study (made once per module) and a real corrupt model folder. The option walk
introspects the argparse parsers, so a new command or option is covered without editing this file. The generated rows
(:data:`GENERATED`) come from the definitions too: every arm field (``ARM_RANGES``) at 1e300, 1e-300 and a
401-digit integer, an absurd arm under every command with ``--arm``, every JSON input nested 10^5 deep and with a
key given twice; every input file option is given /dev/zero, a fifo and a 1 GiB sparse file. Each row checks the
exit status, exactly one stderr line naming the cause, no Python warning and no file created or changed.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, preset_to_dict
from scara_gym.tuning.cli import COMMANDS, build_parser, main
from scara_gym.tuning.commands.common import SEED_MAX, STUDY_NAME_MAX
from scara_gym.tuning.io import RUN_MARKER

from .conftest import REPO


def _preset(**changes: object) -> bytes:
    d = preset_to_dict(THESIS_FUZZY)
    d["joints"][0].update(changes)
    return json.dumps(d).encode()


def _volts(v: float) -> bytes:
    return ("t,v1,v2\n" + "".join(f"{k * 0.001:.3f},{v},0\n" for k in range(5))).encode()


LONG = "n" * 256
"""A file name one byte over the limit of the common file systems."""

DEEP = 100_000
"""Nesting depth of the deep JSON inputs (Python's reader recurses, and gave up with a RecursionError)."""

BIG_INT = 10**400
"""An integer of 401 digits: valid JSON, beyond the float range."""


def _arm(**fields: object) -> bytes:
    return json.dumps({"format": "scara-gym-arm", "version": 1, "arm": fields}).encode()


def _absurd_values(name: str) -> list[tuple[str, object]]:
    """(tag, value) of the absurd values of one arm field: 1e300, 1e-300 (where the range does not start at 0:
    a payload of 1e-300 kg is a legal, if light, payload) and a 401-digit integer."""
    from scara_gym.params import ARM_RANGES

    out: list[tuple[str, object]] = [("1e300", 1e300), ("int400", BIG_INT)]
    if ARM_RANGES[name][0] > 0.0:
        out.insert(1, ("1e-300", 1e-300))
    return out


def _arm_field_files() -> dict[str, bytes]:
    from scara_gym.params import ARM_RANGES

    return {f"arm-{n}-{tag}.json": _arm(**{n: v}) for n in ARM_RANGES for tag, v in _absurd_values(n)}


def _meta_string_preset() -> bytes:
    d = preset_to_dict(THESIS_FUZZY)
    d["meta"] = "a string"
    return json.dumps(d).encode()


FILES: dict[str, bytes] = {
    "good.json": _preset(),
    "k3.json": _preset(K3=1e308),
    "big.csv": _volts(1e7),
    "v1000.csv": _volts(1000.0),
    "v.csv": _volts(0.5),
    "afile": b"a file where a folder goes\n",
    "foreign/notes.txt": b"someone else's folder\n",
    "corrupt/model/model.zip": b"PK\x03\x04 this is not a zip archive" * 8,
    "corrupt/model/meta.json": json.dumps({"algo": "ppo", "env_id": "ScaraFuzzyIPDTune-v0", "timesteps": 8}).encode(),
    "badmeta/model/model.zip": b"PK",
    "badmeta/model/meta.json": b"{not json",
    "deep.json": b"[" * DEEP + b"]" * DEEP,
    "dup.json": b'{"kind": "fuzzy", "kind": "ipd"}',
    "deepmeta/model/model.zip": b"PK",
    "deepmeta/model/meta.json": b"[" * DEEP + b"]" * DEEP,
    "dupmeta/model/model.zip": b"PK",
    "dupmeta/model/meta.json": b'{"algo": "ppo", "algo": "a2c", "env_id": "ScaraFuzzyIPDTune-v0"}',
    "pay10.json": _arm(payload=10),
    "ipd.json": json.dumps(preset_to_dict(THESIS_IPD)).encode(),
    "metastr.json": _meta_string_preset(),
    "ratio1e300.json": b'{"ratio": 1e300}',
    "heavy.json": _arm(m2=1.488),
    **_arm_field_files(),
}
"""The scratch folder every case starts from (path -> content)."""


def _tree(root: Path) -> dict[str, str]:
    out = {}
    for dirpath, dirs, names in os.walk(root):
        dirs[:] = [d for d in dirs if not os.path.ismount(Path(dirpath) / d)]
        for n in names:
            p = Path(dirpath) / n
            out[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _make(root: Path) -> None:
    for rel, data in FILES.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)


@pytest.fixture
def one_numba_thread() -> Iterator[None]:
    """Kernel calls on one thread for the test. numba's runtime count, not the NUMBA_NUM_THREADS variable: numba
    re-reads its variables at every compile and refuses one that changed after its threads were launched."""
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(before)


@pytest.fixture
def scratch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, one_numba_thread: None) -> Path:
    _make(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("SCARA_DEBUG", raising=False)
    return tmp_path


def _mount(d: Path, options: str) -> str | None:
    """Mount a tmpfs on ``d``; the reason it could not be, or None."""
    if shutil.which("mount") is None or os.geteuid() != 0:
        return "needs root and mount(8)"
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(d)], capture_output=True, text=True)
    return None if r.returncode == 0 else f"mount -t tmpfs -o {options} failed: {r.stderr.strip()}"


@pytest.fixture(scope="module")
def full_disk(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A real 64 KiB tmpfs, filled up to its last few KiB (a disk that refuses writes)."""
    d = tmp_path_factory.mktemp("full")
    reason = _mount(d, "size=64k")
    if reason is not None:
        pytest.skip(f"no full tmpfs: {reason}")
    try:
        with open(d / "filler", "wb", buffering=0) as fh:
            try:
                while True:
                    fh.write(b"\0" * 4096)
                    fh.flush()
            except OSError:
                pass
        os.truncate(d / "filler", max(0, (d / "filler").stat().st_size - 1024))  # room for a header, not a study
        yield d
    finally:
        subprocess.run(["umount", str(d)], check=False)


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    rc = main(argv)
    return rc, capsys.readouterr().err


def _check(argv: list[str], code: int, needle: str, root: Path, capsys: pytest.CaptureFixture[str]) -> str:
    """Exit ``code``, exactly one stderr line holding ``needle``, no traceback or internal error, nothing changed."""
    before = _tree(root)
    rc, err = _run(argv, capsys)
    lines = err.splitlines()
    assert rc == code, (argv, rc, err)
    assert len(lines) == 1 and lines[0].strip(), f"expected one line on stderr, got {err!r}"
    assert "Traceback" not in err and "internal error" not in err, err
    assert "Warning" not in err and "warning:" not in err, f"a Python warning escaped: {err!r}"
    assert needle.lower() in err.lower(), (needle, err)
    assert _tree(root) == before, "a file was changed, removed or added"
    return err


HUGE_INT = str(10**30)
"""An integer beyond every option's range."""

# (class, id, argv, exit status, text the one line must contain); paths relative to the scratch folder
CASES: list[tuple[str, str, list[str], int, str]] = [
    # physically absurd inputs: refused with the accepted range, never NaN with exit 0
    ("absurd", "replay-1e7-volts", ["replay", "--voltages", "big.csv", "--out", "o.csv"], 2, "[-8, 8] V"),
    ("absurd", "replay-1000-volts", ["replay", "--voltages", "v1000.csv", "--out", "o.csv"], 2, "amplifier"),
    ("absurd", "simulate-k3-1e308", ["simulate", "--preset", "k3.json", "--out", "o.csv"], 2, "K3 = 1e+308"),
    ("absurd", "stability-k3-1e308", ["stability", "--preset", "k3.json"], 2, "accepted range"),
    # values the library refuses: checked at the command line
    ("library", "tune-seed-2^32", ["tune", "--seed", str(SEED_MAX + 1)], 2, f"[0, {SEED_MAX}]"),
    ("library", "tune-seed-plus-jobs", ["tune", "--seed", str(SEED_MAX), "--n-jobs", "2"], 2, "seed+k"),
    ("library", "simulate-seed-2^32", ["simulate", "--seed", str(2**40)], 2, "--seed"),
    ("library", "stability-seed-2^32", ["stability", "--seed", str(2**40)], 2, "--seed"),
    ("library", "rl-train-seed-2^32", ["rl", "train", "--seed", str(2**33), "--out", "r"], 2, "--seed"),
    ("library", "rl-eval-seed-2^32", ["rl", "eval", "--model", "corrupt", "--seed", str(2**33)], 2, "--seed"),
    ("library", "tune-n-jobs-huge", ["tune", "--n-jobs", "100000"], 2, "--n-jobs"),
    ("library", "tune-grace-huge", ["tune", "--grace", str(10**20)], 2, "--grace"),
    ("library", "rl-train-n-envs-huge", ["rl", "train", "--n-envs", "99999", "--out", "r"], 2, "--n-envs"),
    ("library", "rl-train-eval-episodes-huge", ["rl", "train", "--eval-episodes", HUGE_INT, "--out", "r"], 2, "[1, "),
    # names the OS refuses: refused before the work, whatever the command
    ("names", "simulate-out-256", ["simulate", "--out", LONG + ".csv"], 2, "255"),
    ("names", "simulate-plot-256", ["simulate", "--plot", LONG + ".png"], 2, "255"),
    ("names", "replay-out-256", ["replay", "--voltages", "v.csv", "--out", LONG + ".csv"], 2, "255"),
    ("names", "reproduce-out-256", ["reproduce", "--out", LONG], 2, "255"),
    ("names", "cdm-plot-256", ["cdm", "--tau", "0.75", "--gammas", "2.5,2,2", "--plot", LONG + ".png"], 2, "255"),
    ("names", "tune-study-500", ["tune", "--study-name", "s" * 500], 2, f"at most {STUDY_NAME_MAX}"),
    ("names", "report-study-500", ["report", "--study-name", "s" * 500], 2, f"at most {STUDY_NAME_MAX}"),
    ("names", "rl-tune-study-500", ["rl", "tune", "--study-name", "s" * 500], 2, f"at most {STUDY_NAME_MAX}"),
    ("names", "tune-study-newline", ["tune", "--study-name", "a\nb"], 2, "control characters"),
    ("names", "simulate-out-nul", ["simulate", "--out", "a\0b.csv"], 2, "NUL"),
    ("names", "rl-train-out-256", ["rl", "train", "--out", LONG], 2, "255"),
    # foreign or corrupt files: refused naming what was expected
    ("foreign", "rl-train-cartpole", ["rl", "train", "--env", "CartPole-v1", "--out", "r"], 2, "project's envs"),
    ("foreign", "rl-tune-cartpole", ["rl", "tune", "--env", "CartPole-v1", "--out", "r"], 2, "project's envs"),
    ("foreign", "rl-eval-corrupt-zip", ["rl", "eval", "--model", "corrupt"], 2, "not a readable ppo model"),
    ("foreign", "rl-eval-corrupt-meta", ["rl", "eval", "--model", "badmeta"], 2, "metadata"),
    ("foreign", "rl-eval-corrupt-out", ["rl", "eval", "--model", "corrupt", "--out", "ev"], 2, "model.zip"),
    # the right words
    ("words", "simulate-out-under-file", ["simulate", "--out", "afile/child.csv"], 2, "is a file, not a folder"),
    ("words", "replay-out-under-file", ["replay", "--voltages", "v.csv", "--out", "afile/x.csv"], 2, "is a file"),
    ("words", "simulate-horizon-1e-9", ["simulate", "--horizon", "1e-9"], 2, "one control tick"),
    ("words", "report-foreign-out", ["report", "--storage", "sqlite:///none.db"], 2, "no such study file"),
    # the commands of the sim-to-real path: identify, export, rl export
    ("absurd", "identify-no-angles", ["identify", "--log", "v.csv", "--out", "arm.json"], 2, "q1, q2"),
    ("names", "identify-out-256", ["identify", "--log", "v.csv", "--out", LONG + ".json"], 2, "255"),
    ("names", "export-out-256", ["export", "--preset", "thesis", "--out", LONG], 2, "255"),
    ("words", "export-out-under-file", ["export", "--preset", "thesis", "--out", "afile/ctrl"], 2, "is a file"),
    ("foreign", "rl-export-corrupt-zip", ["rl", "export", "--model", "corrupt", "--out", "p.onnx"], 2, "model"),
    # inputs that raised an internal error: usage errors before any work, nothing created
    (
        "internal",
        "tune-space-ratio-1e300",
        ["tune", "--space", "ratio1e300.json", "--storage", "sqlite:///s.db"],
        2,
        "ratio must be in (1, 1000]",
    ),
    # a failure leaves nothing behind: no storage file, no run folder or marker
    ("left", "tune-arm-payload-10", ["tune", "--arm", "pay10.json", "--storage", "sqlite:///tb.db"], 2, "'payload'"),
    ("left", "reproduce-arm-payload-10", ["reproduce", "--out", "D", "--arm", "pay10.json"], 2, "'payload'"),
    # one line means one line: no Python warning before it
    (
        "warnings",
        "export-v-sat-1e300",
        ["export", "--preset", "thesis", "--out", "ctrl", "--v-sat", "1e300"],
        2,
        "--v-sat: expected a number in (0, 1000]",
    ),
    # the right cause: the arm file and its field, not an option that was not given
    (
        "words",
        "simulate-arm-payload-10",
        ["simulate", "--arm", "pay10.json"],
        2,
        "arm file pay10.json: field 'payload' must be in [0, 5] kg; got 10",
    ),
    # silently accepted before
    (
        "silent",
        "simulate-controller-and-preset",
        ["simulate", "--controller", "fuzzy", "--preset", "ipd.json"],
        2,
        "--controller fuzzy and --preset ipd.json both name the controller",
    ),
    (
        "silent",
        "simulate-preset-meta-string",
        ["simulate", "--preset", "metastr.json"],
        2,
        "'meta' must be a JSON object",
    ),
]

ARM_COMMANDS: list[tuple[str, ...]] = []
"""Every command with ``--arm`` (found by the option walk below, filled in after it)."""


def _generated_cases() -> list[tuple[str, str, list[str], int, str]]:
    """Rows generated from the definitions: every arm field at 1e300, 1e-300 and a 401-digit integer; an absurd
    arm under every command that takes one; every JSON input nested 10^5 deep and with a key given twice."""
    from scara_gym.params import ARM_RANGES

    out = [
        (
            "absurd",
            f"arm-{n}-{tag}",
            ["simulate", "--arm", f"arm-{n}-{tag}.json", "--out", "o.csv"],
            2,
            f"field '{n}' must be in",
        )
        for n in ARM_RANGES
        for tag, _ in _absurd_values(n)
    ]
    out += [
        (
            "absurd",
            f"{'-'.join(w)}-arm-m2-1e300",
            [*w, *BASE[w], "--arm", "arm-m2-1e300.json"],
            2,
            "field 'm2' must be in [0.001, 1000] kg",
        )
        for w in ARM_COMMANDS
    ]
    json_inputs: list[tuple[str, list[str], str]] = [
        ("simulate-arm", ["simulate", "--arm", "{f}"], "arm file {f}"),
        ("simulate-preset", ["simulate", "--preset", "{f}"], "--preset {f}"),
        ("stability-preset", ["stability", "--preset", "{f}"], "--preset {f}"),
        ("export-preset", ["export", "--preset", "{f}", "--out", "ctrl"], "preset file {f}"),
        ("tune-space", ["tune", "--space", "{f}", "--storage", "sqlite:///s.db"], "--space {f}"),
        ("rl-eval-model-meta", ["rl", "eval", "--model", "{m}"], "model metadata {m}/model/meta.json"),
    ]
    deep, twice = " nests deeper than 64 levels", ": the key {k!r} appears twice"
    for kind, f, m, needle in (("deep", "deep.json", "deepmeta", deep), ("dup", "dup.json", "dupmeta", twice)):
        for name, argv, where in json_inputs:
            key = "algo" if "{m}" in where else "kind"
            out.append(
                (
                    "json",
                    f"{name}-{kind}",
                    [a.format(f=f, m=m) for a in argv],
                    2,
                    where.format(f=f, m=m) + needle.format(k=key),
                )
            )
        for opt in ("--env-kwargs", "--hyperparams"):
            text = "[" * DEEP + "]" * DEEP if kind == "deep" else '{"a": 1, "a": 2}'
            out.append(
                (
                    "json",
                    f"rl-train{opt}-{kind}",
                    ["rl", "train", "--out", "r", opt, text],
                    2,
                    opt + needle.format(k="a"),
                )
            )
    return out


def test_the_table_covers_every_class_and_command() -> None:
    assert len({c[1] for c in CASES}) == len(CASES)
    assert {c[0] for c in CASES} >= {"absurd", "library", "names", "foreign", "words", "internal", "left", "silent"}
    assert len(ARM_COMMANDS) >= 8 and len(GENERATED) > 60
    assert set(COMMANDS) <= {c[2][0] for c in CASES}
    assert {"train", "tune", "eval"} <= {c[2][1] for c in CASES if c[2][0] == "rl"}


@pytest.mark.parametrize(("argv", "code", "needle"), [c[2:] for c in CASES], ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_promise_kept(scratch: Path, argv: list[str], code: int, needle: str, capsys: pytest.CaptureFixture[str]):
    _check(argv, code, needle, scratch, capsys)


# --- a disk that refuses the write: one line naming the storage or file, exit 1, nothing left behind


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["tune", "--storage", "sqlite:///{d}/s.db", "--n-trials", "1", "--json"], "--storage sqlite:///"),
        (["tune", "--storage", "journal:{d}/s.log", "--n-trials", "1", "--json", "--no-empirical"], "journal:"),
        (["simulate", "--horizon", "0.3", "--out", "{d}/x.csv"], "space"),
        (["replay", "--voltages", "v.csv", "--out", "{d}/x.csv"], "space"),
    ],
    ids=["tune-sqlite", "tune-journal", "simulate", "replay"],
)
def test_full_disk_is_one_line_and_leaves_nothing(
    scratch: Path, full_disk: Path, argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    before = sorted(p.name for p in full_disk.iterdir())
    argv = [a.replace("{d}", str(full_disk)) for a in argv]
    if argv[0] == "replay":  # a table larger than the room left
        rows = "".join(f"{k * 0.001:.3f},0.5,0\n" for k in range(3000))
        (scratch / "v.csv").write_bytes(("t,v1,v2\n" + rows).encode())
    rc, err = _run(argv, capsys)
    lines = err.splitlines()
    assert rc == 1 and len(lines) == 1, err
    assert "internal error" not in err and needle in err and ("full" in err or "space" in err), err
    if argv[0] == "tune" and "journal" not in argv[2]:
        assert sorted(p.name for p in full_disk.iterdir()) == before  # the storage it created is gone
    else:
        assert not [n for n in os.listdir(full_disk) if n not in before and not n.endswith(".log")], "partial file"


def test_a_legal_255_byte_name_is_written_atomically(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    name = "m" * 251 + ".csv"
    assert main(["simulate", "--horizon", "0.05", "--out", name]) == 0
    capsys.readouterr()
    assert (scratch / name).read_text().startswith("t,ref,q1,q2,v1,v2")
    assert not [p for p in scratch.iterdir() if p.name.endswith(".tmp")]


# --- a real study, made once: an infeasible-only study (interrupted after its first trial)


@pytest.fixture(scope="module")
def one_trial_study(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, str, str]]:
    """A study whose only trial is the thesis preset (infeasible under the default constraints)."""
    d = tmp_path_factory.mktemp("study")
    db = f"sqlite:///{d}/s.db"
    name = "my study"
    old = Path.cwd()
    os.chdir(d)
    try:
        rc = main(
            [
                "tune",
                "--storage",
                db,
                "--study-name",
                name,
                "--n-trials",
                "1",
                "--no-progress",
                "--no-empirical",
                "--scenarios",
                "joint1-0kg",
                "--no-envelope",
            ]
        )
        assert rc == 0
    finally:
        os.chdir(old)
    yield d, db, name


def test_tune_hint_quotes_the_study_name(one_trial_study: tuple[Path, str, str], capfd) -> None:
    import shlex

    d, db, name = one_trial_study
    os.chdir(d)
    try:
        assert (
            main(
                [
                    "tune",
                    "--storage",
                    db,
                    "--study-name",
                    name,
                    "--max-trials",
                    "1",
                    "--no-progress",
                    "--no-table",
                    "--no-empirical",
                    "--scenarios",
                    "joint1-0kg",
                    "--no-envelope",
                ]
            )
            == 0
        )  # no trial
    finally:
        os.chdir(REPO)
    err = capfd.readouterr().err
    hint = next(ln for ln in err.splitlines() if "scara report" in ln)
    argv = shlex.split(hint.split(": ", 1)[1])
    assert argv[argv.index("--study-name") + 1] == name
    assert argv[argv.index("--storage") + 1] == db


def test_report_without_a_feasible_trial_writes_no_best_preset(
    one_trial_study: tuple[Path, str, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import optuna

    from scara_gym.tuning.report import has_feasible

    _, db, name = one_trial_study
    study = optuna.load_study(study_name=name, storage=db)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(done) == 1 and not has_feasible(study)  # the thesis preset only: infeasible
    out = tmp_path / "rep"
    out.mkdir()
    (out / RUN_MARKER).write_text("written by scara report\n")
    (out / "best_preset.json").write_text("{}\n")  # a stale preset of an earlier report of this folder
    assert main(["report", "--storage", db, "--study-name", name, "--out", str(out), "--no-empirical"]) == 0
    cap = capsys.readouterr()
    assert "no feasible trial" in cap.err and "no best_preset.json" in cap.err
    assert not (out / "best_preset.json").exists()
    rep = json.loads((out / "report.json").read_text())
    assert rep["feasible"] is False and rep["files"]["preset"] is None
    assert "least infeasible" in cap.out and "tuned fuzzy" not in cap.out


@pytest.fixture(scope="module")
def read_only_study(one_trial_study: tuple[Path, str, str], tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The one-trial study's SQLite file on a tmpfs remounted read-only (an immutable storage)."""
    d = tmp_path_factory.mktemp("ro")
    reason = _mount(d, "size=2m")
    if reason is not None:
        pytest.skip(f"no read-only tmpfs: {reason}")
    try:
        shutil.copy(one_trial_study[0] / "s.db", d / "s.db")
        r = subprocess.run(["mount", "-o", "remount,ro", str(d)], capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"remount ro failed: {r.stderr.strip()}")
        yield f"sqlite:///{d}/s.db"
    finally:
        subprocess.run(["umount", str(d)], check=False)


def test_an_immutable_storage_is_one_line_naming_it(
    read_only_study: str, one_trial_study: tuple[Path, str, str], scratch: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    name = one_trial_study[2]
    _check(["tune", "--storage", read_only_study, "--study-name", name], 2, "read-only file system", scratch, capsys)
    before = _tree(scratch)
    rc, err = _run(["report", "--storage", read_only_study, "--study-name", name, "--out", "rep"], capsys)
    assert rc == 1 and len(err.splitlines()) == 1 and f"--storage {read_only_study}" in err, err
    assert "internal error" not in err and _tree(scratch) == before


# --- --max-trials: a common total of all workers


def test_max_trials_is_a_common_total_of_the_workers(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import optuna

    db = f"sqlite:///{tmp_path}/s.db"
    argv = [
        "tune",
        "--storage",
        db,
        "--study-name",
        "mt",
        "--max-trials",
        "3",
        "--n-jobs",
        "2",
        "--no-table",
        "--no-progress",
        "--sampler",
        "random",
        "--constraint",
        "none",
        "--no-envelope",
        "--scenarios",
        "joint1-0kg",
        "--no-empirical",
    ]
    assert main(argv) == 0
    capsys.readouterr()
    states = [t.state for t in optuna.load_study(study_name="mt", storage=db).trials]
    assert states.count(optuna.trial.TrialState.COMPLETE) == 3


# --- start-up: help loads nothing heavy


def test_help_loads_no_heavy_module() -> None:
    code = (
        "import sys, contextlib, io\n"
        "from scara_gym.tuning.cli import main\n"
        "for argv in (['--help'], ['simulate', '--help'], ['replay', '--help'], ['stability', '--help']):\n"
        "    with contextlib.redirect_stdout(io.StringIO()):\n"
        "        main(argv)\n"
        "heavy = ('matplotlib', 'control', 'torch', 'stable_baselines3', 'optuna', 'scipy.optimize', 'cvxpy',\n"
        "         'numba', 'scara_gym.stability.task.certify')\n"
        "print([m for m in heavy if m in sys.modules])\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert r.stdout.strip() == "[]", r.stdout + r.stderr


# --- env messages name the real cause


def test_env_messages_name_the_cause() -> None:
    import gymnasium as gym
    from gymnasium.error import ResetNeeded

    from scara_gym.errors import ParameterError

    with pytest.raises(ParameterError, match=r"^horizon must be at least one control tick"):
        gym.make("ScaraFuzzyIPDTune-v0", horizon=1e-9)
    with pytest.raises(ParameterError, match=r"^move_duration .* must not exceed horizon"):
        gym.make("ScaraFuzzyIPDTune-v0", horizon=0.5)
    for env_id in ("ScaraFuzzyIPDTune-v0", "ScaraFuzzyIPD-v2"):
        env = gym.make(env_id).unwrapped
        with pytest.raises(ResetNeeded, match="before the first reset"):
            env.step(env.action_space.sample())


# --- the option walk: every option of every command with out-of-range, wrong-kind and OS-hostile values


BASE: dict[tuple[str, ...], list[str]] = {
    ("replay",): ["--voltages", "v.csv", "--out", "o.csv"],
    ("simulate",): ["--horizon", "0.05"],
    ("reproduce",): ["--out", "repro"],
    ("cdm",): ["--tau", "0.75", "--gammas", "2.5,2,2"],
    ("stability",): [],
    ("tune",): ["--storage", "sqlite:///w.db", "--n-trials", "1", "--no-table", "--no-progress", "--no-empirical"],
    ("report",): ["--storage", "sqlite:///w.db"],
    ("rl", "train"): ["--timesteps", "8", "--vec-env", "dummy", "--n-envs", "1", "--out", "run"],
    ("rl", "tune"): ["--timesteps", "8", "--n-trials", "1", "--vec-env", "dummy", "--n-envs", "1", "--out", "hp"],
    ("rl", "eval"): ["--model", "corrupt"],
    ("rl", "export"): ["--model", "corrupt", "--out", "p.onnx"],
    ("identify",): ["--log", "v.csv", "--out", "arm.json"],
    ("export",): ["--preset", "thesis", "--out", "ctrl"],
}
"""Per command: options that keep an accepted run small (replaced when the walked option is one of them)."""

HOSTILE = {
    "int": ["abc", "-1", HUGE_INT],
    "float": ["abc", "nan", "1e400"],
    "path": ["afile/child", LONG],
    "text": [LONG, "a\0b"],
    "choice": ["no-such-choice"],
}
"""Values by kind of option: wrong kind, out of range, OS-hostile."""


def _leaf_parsers() -> list[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """(command words, parser) of every runnable command, found by walking the subparsers."""
    out = []

    def walk(words: tuple[str, ...], p: argparse.ArgumentParser) -> None:
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            out.append((words, p))
        for a in subs:
            for name, sub in a.choices.items():
                walk((*words, name), sub)

    walk((), build_parser())
    return out


def _kind(action: argparse.Action) -> str:
    if action.choices is not None:
        return "choice"
    t = action.type
    name = getattr(t, "__name__", "")
    if t is int or "integer" in name:
        return "int"
    if t is float or "number" in name:
        return "float"
    if t is Path:
        return "path"
    return "text"


def _walk_cases() -> list[tuple[tuple[str, ...], str, str]]:
    cases = []
    for words, p in _leaf_parsers():
        for a in p._actions:
            if not a.option_strings or a.nargs == 0 or a.option_strings[0] in ("-h", "--help"):
                continue
            for v in HOSTILE[_kind(a)]:
                if words[0] in ("rl", "tune") and v == HUGE_INT:
                    # an accepted huge budget starts a real study or training run, which records the alarm as an
                    # interrupted trial and goes on, or is interrupted inside torch or numba and leaves the
                    # process unusable for the later cases; the bounded options (--seed, --n-jobs, --grace,
                    # --n-envs, --eval-episodes) have rows of their own in CASES
                    continue
                cases.append((words, a.option_strings[0], v))
    return cases


WALK = _walk_cases()


class _Accepted(BaseException):
    """Raised by the alarm in a command that accepted the value and started its work."""


def test_the_walk_covers_every_command() -> None:
    assert {w for w, _, _ in WALK} == set(BASE), "a new command needs a BASE entry (a small accepted run)"
    assert len(WALK) > 100


def test_every_option_refuses_hostile_values_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys, one_numba_thread: None
):
    """Each value is refused (exit 2, one line) or accepted (the run starts: stopped by an alarm after 0.5 s, or
    ends with 0); never an internal error, never a traceback, never exit 1."""
    monkeypatch.delenv("SCARA_DEBUG", raising=False)
    import importlib

    heavy_modules = (
        "torch",
        "torch._dynamo",
        "torch.optim",
        "stable_baselines3",
        "optuna",
        "matplotlib.pyplot",
        "control",
        "sympy",
        "scara_gym.tuning.rl.agent",
        "scara_gym.tuning.report",
        "scara_gym.stability.setpoint.lpv.loop",
        "scara_gym.baselines.reproduce",
    )
    for heavy in heavy_modules:
        importlib.import_module(heavy)  # the alarm below must not land inside an extension module's import
    from scara_gym.kernel import Scenario, evaluate
    from scara_gym.presets import THESIS_FUZZY

    evaluate([THESIS_FUZZY], [Scenario(horizon=0.01)])  # numba's threads launch here, not under the alarm

    def alarm(signum: int, frame: object) -> None:
        raise _Accepted

    old = signal.signal(signal.SIGALRM, alarm)
    bad = []
    try:
        for k, (words, opt, value) in enumerate(WALK):
            root = tmp_path / f"c{k}"
            root.mkdir()
            _make(root)
            os.chdir(root)
            base = list(BASE[words])
            if opt in base:
                i = base.index(opt)
                del base[i : i + 2]
            argv = [*words, *base, opt, value]
            signal.setitimer(signal.ITIMER_REAL, 0.5)
            try:
                rc = main(argv)
            except _Accepted:
                rc = None
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
            err = capsys.readouterr().err
            lines = [ln for ln in err.splitlines() if ln.startswith("scara")]
            if "internal error" in err or "Traceback" in err or rc == 1 or (rc == 2 and len(err.splitlines()) != 1):
                bad.append((argv, rc, lines[-1:] or err[-300:]))
            shutil.rmtree(root, ignore_errors=True)
    finally:
        signal.signal(signal.SIGALRM, old)
        os.chdir(REPO)
    assert not bad, "\n".join(map(repr, bad))


# --- generated rows: every arm field, every command with --arm, every JSON input, every input file option

ARM_COMMANDS[:] = [w for w, p in _leaf_parsers() if any("--arm" in a.option_strings for a in p._actions)]
GENERATED = _generated_cases()


@pytest.mark.parametrize(
    ("argv", "code", "needle"), [c[2:] for c in GENERATED], ids=[f"{c[0]}-{c[1]}" for c in GENERATED]
)
def test_generated_promise_kept(
    scratch: Path, argv: list[str], code: int, needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    _check(argv, code, needle, scratch, capsys)


@pytest.fixture(scope="module")
def special_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """/dev/zero, a fifo and a 1 GiB sparse file (outside the scratch folder, whose tree the checks read)."""
    d = tmp_path_factory.mktemp("special")
    os.mkfifo(d / "fifo")
    with open(d / "sparse", "wb") as fh:
        fh.truncate(2**30)
    return {"dev-zero": "/dev/zero", "fifo": str(d / "fifo"), "sparse-1GiB": str(d / "sparse")}


FILE_OPTIONS: list[list[str]] = [
    ["simulate", "--arm", "{p}"],
    ["simulate", "--preset", "{p}"],
    ["stability", "--preset", "{p}"],
    ["export", "--preset", "{p}", "--out", "ctrl"],
    ["replay", "--voltages", "{p}", "--out", "o.csv"],
    ["identify", "--log", "{p}", "--out", "arm.json"],
    ["identify", "--validate", "{p}", "--log", "big.csv", "--out", "arm.json"],
    ["identify", "--start", "{p}", "--log", "big.csv", "--out", "arm.json"],
    ["tune", "--space", "{p}", "--storage", "sqlite:///s.db"],
]
"""Every input file option (each command's own reading of it; ``--arm`` is one action shared by all)."""


def test_file_options_cover_every_input_file() -> None:
    """Every option whose value names an input JSON or CSV file (found by the walk) has rows below (``--arm`` once:
    it is one argparse action shared by every command)."""
    found = {
        (w[0], a.option_strings[0])
        for w, p in _leaf_parsers()
        for a in p._actions
        if a.option_strings
        and a.option_strings[0] not in ("--out", "--arm")
        and str(a.metavar or "").lower().endswith((".json", ".csv"))
    }
    assert found and found <= {(o[0], o[1]) for o in FILE_OPTIONS}


@pytest.mark.parametrize("kind", ["dev-zero", "fifo", "sparse-1GiB"])
@pytest.mark.parametrize("argv", FILE_OPTIONS, ids=[f"{a[0]}{a[1]}" for a in FILE_OPTIONS])
def test_input_files_that_are_no_files_are_refused_unread(
    scratch: Path, special_files: dict[str, str], kind: str, argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    needle = "bytes long; at most" if kind.startswith("sparse") else "not a file"
    _check([a.format(p=special_files[kind]) for a in argv], 2, needle, scratch, capsys)


# --- the right words, the right ending


def test_resuming_with_another_arm_is_one_short_line(
    one_trial_study: tuple[Path, str, str], scratch: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, db, name = one_trial_study
    argv = [
        "tune",
        "--storage",
        db,
        "--study-name",
        name,
        "--arm",
        "heavy.json",
        "--no-empirical",
        "--scenarios",
        "joint1-0kg",
        "--no-envelope",
        "--n-trials",
        "1",
    ]
    err = _check(argv, 2, "tuned for the thesis arm, not the thesis arm with m2=1.488", scratch, capsys)
    assert len(err.strip()) < 200 and "None" not in err, err


def test_a_closed_pipe_ends_the_command_quietly(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    """``scara cdm --json | head -c 400``: the reader has gone; exit 141 (128 + SIGPIPE) and nothing on stderr."""
    import io

    r, w = os.pipe()
    os.close(r)
    out = io.TextIOWrapper(io.FileIO(w, "w"), write_through=False)
    monkeypatch.setattr(sys, "stdout", out)
    rc = main(["cdm", "--tau", "0.75", "--gammas", "2.5,2,2", "--json"])
    monkeypatch.undo()
    assert rc == 128 + signal.SIGPIPE
    assert capsys.readouterr().err == ""


def test_a_nonfinite_episode_is_a_named_failure_never_a_result() -> None:
    """A load torque of 1e300 N m (finite) drives the state past the float range: the result says so and
    ``check_finite`` raises naming the episode and the time, where the metrics alone would read as a score."""
    from scara_gym.errors import SimulationError
    from scara_gym.kernel import Disturbance, Scenario, simulate

    push = Disturbance(joint=1, t_start=0.05, t_end=0.1, torque=1e300)
    res = simulate(THESIS_FUZZY, Scenario(horizon=0.2, disturbances=(push,)))
    assert res.diverged and res.nonfinite and res.diverged_at == pytest.approx(0.05)
    with pytest.raises(SimulationError, match=r"^the push: the state turned non-finite .* after t = 0\.050 s"):
        res.check_finite("the push")
    hard = simulate(THESIS_FUZZY, Scenario(horizon=0.2, disturbances=(dataclasses.replace(push, torque=1e5),)))
    assert hard.diverged and not hard.nonfinite and hard.check_finite() is hard  # out of bounds, but a result


@pytest.mark.parametrize("corner", ["lo", "hi"])
def test_arms_at_the_corners_of_the_ranges_give_a_result_or_a_named_failure(
    scratch: Path, corner: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every field at the low (or high) end of its range: finite metrics (exit 0) or one line (exit 1)."""
    from scara_gym.params import ARM_RANGES

    fields = {n: r[0 if corner == "lo" else 1] for n, r in ARM_RANGES.items()}
    fields["a1"], fields["a2"] = min(fields["a1"], 1.5 * fields["l1"]), min(fields["a2"], 1.5 * fields["l2"])
    (scratch / "corner.json").write_bytes(_arm(**fields))
    rc = main(["simulate", "--arm", "corner.json", "--horizon", "0.5", "--json"])
    cap = capsys.readouterr()
    if rc == 0:
        metrics = json.loads(cap.out)
        assert all(math.isfinite(v) for m in metrics.values() if isinstance(m, dict) for v in m.values())
    else:
        assert rc == 1 and len(cap.err.splitlines()) == 1 and "non-finite" in cap.err, cap.err


def test_rl_train_says_once_what_it_trained_on(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """64 steps inside PPO's first rollout (the defaults' n_steps x n_envs is larger): collected, none trained on;
    never "trained 64 steps" beside it."""
    argv = ["rl", "train", "--timesteps", "64", "--vec-env", "dummy", "--eval-episodes", "1", "--out", "run"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "collected 64 steps and trained on 0 of them" in out and "trained 64 steps" not in out, out


# --- figures with degenerate inputs: one trial, only infeasible trials, one joint


def test_figures_of_degenerate_inputs_read(
    one_trial_study: tuple[Path, str, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """Every figure the CLI writes passes ``figure_problems``: titles inside the canvas, numbered axes with units,
    every labelled mark in a legend; here for a one-trial, infeasible-only study and one-joint episodes."""
    from scara_gym.plotting import figure_problems
    from scara_gym.tuning import io

    _, db, name = one_trial_study
    problems: dict[str, list[str]] = {}
    monkeypatch.setattr(
        io, "FIGURE_HOOKS", [lambda fig, path: problems.__setitem__(Path(path).name, figure_problems(fig))]
    )
    monkeypatch.chdir(tmp_path)
    assert main(["report", "--storage", db, "--study-name", name, "--out", "rep", "--no-empirical"]) == 0
    assert main(["simulate", "--joints", "1", "--horizon", "0.2", "--plot", "one.png"]) == 0
    assert main(["cdm", "--tau", "0.75", "--gammas", "2.5,2,2", "--plot", "cd.png"]) == 0
    capsys.readouterr()
    assert {"history.png", "pareto.png", "responses_joint1-0kg.png", "one.png", "cd.png"} <= set(problems)
    assert {k: v for k, v in problems.items() if v} == {}


def test_figure_problems_sees_clipped_titles_bare_axes_and_missing_legend_entries() -> None:
    from matplotlib.figure import Figure

    from scara_gym.plotting import figure_problems

    fig = Figure(figsize=(3, 2))
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], label="a")
    ax.plot([0, 1], [1, 0], label="b")
    ax.legend(handles=ax.lines[:1])
    ax.set_xlabel("time")
    ax.set_ylabel("angle [deg]")
    fig.suptitle("a title far too long for a figure three inches wide, clipped at both edges")
    found = figure_problems(fig)
    assert any("does not fit the canvas" in p for p in found)
    assert any("'time' without a unit" in p for p in found)
    assert any("'b' is not in the legend" in p for p in found)
