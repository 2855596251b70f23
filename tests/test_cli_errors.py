"""Every bad input of every ``scara`` command: exit status, exactly one line on stderr, no traceback, and every
file that existed before the command byte-for-byte unchanged (nothing new written either).

The cases run against real files and folders in a scratch folder (the working directory of the command):
binary and non-UTF-8 files, JSON of the wrong kind, a foreign folder, a file where a folder goes, a journal
that is not one, and a real read-only tmpfs mount (skipped with the reason where it cannot be mounted).
The error comes before any simulation, so the table runs in seconds.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from scara_gym.presets import THESIS_FUZZY, preset_to_dict
from scara_gym.tuning.cli import COMMANDS, main
from scara_gym.tuning.io import RUN_MARKER


def _preset(**changes: object) -> dict:
    d = preset_to_dict(THESIS_FUZZY)
    d["joints"][0].update(changes)
    return d


FILES: dict[str, bytes] = {
    "good.json": json.dumps(preset_to_dict(THESIS_FUZZY)).encode(),
    "binary.json": bytes(range(256)) * 4,
    "latin1.json": '{"kind": "fuzzy", "meta": {"author": "Müller"}}'.encode("latin-1"),
    "list.json": b"[1, 2, 3]\n",
    "string.json": b'"thesis"\n',
    "broken.json": b'{"kind": "fuzzy", \n',
    "wrongtype.json": json.dumps(_preset(L_e="fourteen")).encode(),
    "booltype.json": json.dumps(_preset(K1=True)).encode(),
    "unknownkey.json": json.dumps({**preset_to_dict(THESIS_FUZZY), "gains": [1, 2]}).encode(),
    "unknownfield.json": json.dumps(_preset(L_ee=14.0)).encode(),
    "badkind.json": json.dumps({**preset_to_dict(THESIS_FUZZY), "kind": "pid"}).encode(),
    "onejoint.json": json.dumps({**preset_to_dict(THESIS_FUZZY), "joints": [{}]}).encode(),
    "v.csv": b"t,v1,v2\n0,0.1,0\n0.001,0.1,0\n0.002,0.1,0\n",
    "v_latin1.csv": "t,v1,v2\n0,0.1,0\n0.001,0.1,0 # é\n".encode("latin-1"),
    "v_binary.csv": b"\x89PNG\r\n\x1a\n" + bytes(200),
    "v_text.csv": b"t,v1,v2\n0,a,b\n0.001,0,0\n",
    "v_nonuniform.csv": b"t,v1,v2\n0,0,0\n0.001,0,0\n0.005,0,0\n",
    "v_missingcol.csv": b"t,v1\n0,0\n0.001,0\n",
    "notajournal.log": b"this is a log file, not an Optuna journal\n",
    "binary.log": bytes(range(256)),
    "notsqlite.db": b"not a database at all" * 10,
    "space_list.json": b"[]\n",
    "space_unknown.json": json.dumps({"controller": "fuzzy", "bogus": 1}).encode(),
    "space_binary.json": bytes(range(256)),
    "space_ratio_text.json": b'{"ratio": "ten"}',
    "space_params_int.json": b'{"params": 5}',
    "existing.csv": b"t,ref\n1,2\n",
    "foreign/notes.txt": b"someone else's folder\n",
    "ours/" + RUN_MARKER: b"written by scara test\n",
    "ours/old.txt": b"an old run\n",
    "afile": b"a file where a folder goes\n",
    "model/readme.txt": b"a folder without a model\n",
}
"""The scratch folder every case starts from (path -> content)."""


def _tree(root: Path) -> dict[str, str]:
    """Every file under root -> sha256 of its bytes (mount points skipped only if unreadable)."""
    out = {}
    for dirpath, _, names in os.walk(root):
        for n in names:
            p = Path(dirpath) / n
            out[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _tmpfs(d: Path, options: str) -> Iterator[Path | None]:
    """A real tmpfs mounted on ``d`` with ``options`` while the fixture lives, unmounted after; None where it cannot
    be mounted (it needs root and mount(8))."""
    if shutil.which("mount") is None or os.geteuid() != 0:
        yield None
        return
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(d)], capture_output=True)
    if r.returncode != 0:
        yield None
        return
    try:
        yield d
    finally:
        subprocess.run(["umount", str(d)], check=False)


@pytest.fixture(scope="module")
def ro_mount(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path | None]:
    """A real read-only tmpfs (root only); None where it cannot be mounted."""
    yield from _tmpfs(tmp_path_factory.mktemp("ro"), "ro,size=64k")


@pytest.fixture(scope="module")
def full_mount(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path | None]:
    """A real 16 KiB tmpfs that fills up mid-write (a run-time I/O error); None where it cannot be mounted."""
    yield from _tmpfs(tmp_path_factory.mktemp("full"), "size=16k")


@pytest.fixture
def scratch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    for rel, data in FILES.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    (tmp_path / "emptydir").mkdir()
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("SCARA_DEBUG", raising=False)
    return tmp_path


def _check(argv: list[str], code: int, needle: str, root: Path, capsys: pytest.CaptureFixture[str]) -> str:
    before = _tree(root)
    rc = main(argv)
    cap = capsys.readouterr()
    err = cap.err
    assert rc == code, (argv, rc, err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].strip(), f"expected one line on stderr, got {err!r}"
    assert "Traceback" not in err
    assert needle.lower() in err.lower(), (needle, err)
    assert _tree(root) == before, "a file was changed, removed or added"
    return err


def _table(text: str) -> list[tuple[str, list[str], int, str]]:
    """The cases of a table whose rows read ``id | text the one line must contain | argv`` (the argv split as a
    shell splits it; lines starting with # are headings); each case is a usage error, exit status 2."""
    rows = []
    for line in text.splitlines():
        if line.strip() and not line.startswith("#"):
            name, needle, argv = (part.strip() for part in line.split("|"))
            rows.append((name, shlex.split(argv), 2, needle))
    return rows


# Paths are relative to the scratch folder.
CASES: list[tuple[str, list[str], int, str]] = _table(
    """
# --- the entry point
no-command              | required               |
unknown-command         | invalid choice         | fly
unknown-option          | unrecognized           | --frobnicate simulate
# --- simulate: values (one range for the CLI and the envs)
sim-controller          | --controller           | simulate --controller pid
sim-joints-3            | --joints               | simulate --joints 3
sim-payload-neg         | --payload              | simulate --payload -2
sim-payload-1e9         | [0, 5]                 | simulate --payload 1e9
sim-payload-nan         | --payload              | simulate --payload nan
sim-horizon-0           | --horizon              | simulate --horizon 0
sim-horizon-1e9         | (0, 60]                | simulate --horizon 1e9
sim-horizon-inf         | --horizon              | simulate --horizon inf
sim-horizon-text        | --horizon              | simulate --horizon abc
sim-noise-99            | --noise                | simulate --noise 99
sim-substeps-0          | --substeps             | simulate --substeps 0
sim-substeps-1000       | --substeps             | simulate --substeps 1000
sim-plant               | --plant                | simulate --plant rigid
sim-seed-neg            | --seed                 | simulate --seed -1
# --- simulate: preset files
sim-preset-name         | --preset               | simulate --preset nope
sim-preset-binary       | binary                 | simulate --preset binary.json
sim-preset-latin1       | UTF-8                  | simulate --preset latin1.json
sim-preset-list         | list                   | simulate --preset list.json
sim-preset-string       | JSON str               | simulate --preset string.json
sim-preset-broken       | not valid JSON         | simulate --preset broken.json
sim-preset-wrongtype    | 'L_e' must be a number | simulate --preset wrongtype.json
sim-preset-bool         | 'K1' must be a number  | simulate --preset booltype.json
sim-preset-unknownkey   | unknown key(s) 'gains' | simulate --preset unknownkey.json
sim-preset-unknownfield | 'L_ee'                 | simulate --preset unknownfield.json
sim-preset-kind         | 'kind'                 | simulate --preset badkind.json
sim-preset-onejoint     | two objects            | simulate --preset onejoint.json
sim-preset-folder       | not a file             | simulate --preset emptydir
# --- simulate: outputs (checked before the simulation)
sim-out-is-preset       | same path              | simulate --preset good.json --out good.json
sim-out-is-preset-alias | same path              | simulate --preset good.json --out ./emptydir/../good.json
sim-plot-is-out         | same path              | simulate --out new.png --plot new.png
sim-plot-is-preset      | --plot                 | simulate --preset good.json --plot good.json
sim-out-folder          | is a folder            | simulate --out emptydir
sim-out-nofolder        | does not exist         | simulate --out missing/x.csv
sim-plot-suffix         | .png                   | simulate --plot fig.xyz
sim-plot-nosuffix       | unsupported            | simulate --plot fig
sim-plot-folder         | --plot                 | simulate --plot emptydir
sim-study-name          | unrecognized           | simulate --study-name x
# --- replay
replay-missing          | no such file           | replay --voltages nope.csv --out o.csv
replay-binary           | binary                 | replay --voltages v_binary.csv --out o.csv
replay-latin1           | UTF-8                  | replay --voltages v_latin1.csv --out o.csv
replay-text             | line 2                 | replay --voltages v_text.csv --out o.csv
replay-nonuniform       | uniform                | replay --voltages v_nonuniform.csv --out o.csv
replay-missingcol       | v2                     | replay --voltages v_missingcol.csv --out o.csv
replay-out-is-input     | same path              | replay --voltages v.csv --out v.csv
replay-out-folder       | is a folder            | replay --voltages v.csv --out emptydir
replay-payload-1e9      | --payload              | replay --voltages v.csv --out o.csv --payload 1e9
replay-substeps-0       | --substeps             | replay --voltages v.csv --out o.csv --substeps 0
replay-no-out           | --out                  | replay --voltages v.csv
# --- reproduce
repro-foreign           | --force                | reproduce --out foreign
repro-file              | is a file              | reproduce --out afile
repro-under-file        | not a folder           | reproduce --out afile/sub
repro-plant             | --plant                | reproduce --plant rigid
# --- cdm
cdm-tau                 | --tau                  | cdm --tau 0 --gammas 2.5,2,2
cdm-gamma               | gamma_2                | cdm --tau 0.75 --gammas 3.5,abc,1.7
cdm-plant               | --plant                | cdm --tau 0.75 --gammas 2.5,2,2 --plant rigid
cdm-payload             | --payload              | cdm --tau 0.75 --gammas 2.5,2,2 --payload 1e9
cdm-sample-time         | --sample-time          | cdm --tau 0.75 --gammas 2.5,2,2 --sample-time 0
cdm-plot-suffix         | --plot                 | cdm --tau 0.75 --gammas 2.5,2,2 --plot cd.doc
cdm-plot-nofolder       | does not exist         | cdm --tau 0.75 --gammas 2.5,2,2 --plot missing/cd.png
cdm-plot-is-file-input  | --plot                 | cdm --tau 0.75 --gammas 2.5,2,2 --plot emptydir
# --- stability
stab-plant              | --plant                | stability --plant rigid
stab-payload            | --payload              | stability --payload 7
stab-scenarios          | --scenarios            | stability --scenarios 0
stab-preset-binary      | binary                 | stability --preset binary.json
stab-preset-wrongtype   | 'L_e'                  | stability --preset wrongtype.json
stab-preset-list        | list                   | stability --preset list.json
# --- tune (the errors come before any storage is created)
tune-study-empty        | must not be empty      | tune --study-name ''
tune-study-blank        | must not be empty      | tune --study-name '  '
tune-study-slash        | --study-name           | tune --study-name a/b
tune-study-dotdot       | --study-name           | tune --study-name ..
tune-journal-not        | not an Optuna journal  | tune --storage journal:notajournal.log --n-trials 1
tune-journal-binary     | journal                | tune --storage journal:binary.log --n-trials 1
tune-sqlite-not         | not a SQLite           | tune --storage sqlite:///notsqlite.db --n-trials 1
tune-storage-scheme     | --storage              | tune --storage ftp://x/y --n-trials 1
tune-storage-folder     | does not exist         | tune --storage sqlite:///missing/x.db --n-trials 1
tune-space-list         | list                   | tune --space space_list.json
tune-space-binary       | binary                 | tune --space space_binary.json
tune-space-unknown      | bogus                  | tune --space space_unknown.json
tune-space-ratio-text   | 'ratio' = 'ten' has the wrong type | tune --space space_ratio_text.json
tune-space-params-int   | 'params' = 5           | tune --space space_params_int.json
tune-space-missing      | no such file           | tune --space nope.json
tune-ratio              | --ratio                | tune --ratio 0
tune-n-trials           | --n-trials             | tune --n-trials 0
tune-scenarios          | nowhere                | tune --scenarios nowhere
tune-sampler            | --sampler              | tune --sampler grid
tune-seed               | --seed                 | tune --seed -3
tune-cost               | --cost must be one of iae | tune --cost l2
tune-objective          | --objective must be one of | tune --objective single
tune-constraint         | --constraint must be one of | tune --constraint lyapunov
# --- report
report-no-db            | no such study file     | report --storage sqlite:///nothere.db
report-journal-not      | not an Optuna journal  | report --storage journal:notajournal.log
report-study-slash      | --study-name           | report --study-name ../x
report-versus-slash     | --versus               | report --versus a/b
report-study-empty      | must not be empty      | report --study-name ''
# --- rl (its parsers load nothing heavy; the checks come before SB3 trains anything)
rl-no-action            | required               | rl
rl-train-algo           | --algo                 | rl train --algo dqn
rl-train-seed           | --seed                 | rl train --seed -1
rl-train-foreign        | --force                | rl train --out foreign --timesteps 8
rl-train-file           | is a file              | rl train --out afile --timesteps 8
rl-train-env-kwargs     | --env-kwargs           | rl train --env-kwargs '[1]' --out new
rl-train-hp-type        | learning_rate          | rl train --hyperparams '{"learning_rate": "fast"}' --out new
rl-train-hp-int         | n_steps                | rl train --hyperparams '{"n_steps": 64.5}' --out new
rl-eval-nomodel         | --model                | rl eval --model model
rl-eval-missing         | --model                | rl eval --model nope
rl-tune-study-empty     | must not be empty      | rl tune --study-name ''
rl-tune-foreign         | --force                | rl tune --out foreign
rl-export-nomodel       | --model                | rl export --model model --out p.onnx
rl-export-missing       | --model                | rl export --model nope --out p.onnx
# --- export
export-foreign          | --force                | export --preset thesis --out foreign
export-file             | is a file              | export --preset thesis --out afile
export-preset-binary    | not UTF-8              | export --preset space_binary.json --out new
export-preset-kind      | preset                 | export --preset space_unknown.json --out new
export-name             | --name                 | export --preset thesis --out new --name a-b
export-precision        | --precision            | export --preset thesis --out new --precision half
export-v-sat            | --v-sat                | export --preset thesis --out new --v-sat 0
# --- identify (and --arm, shared by simulate, replay, reproduce, stability, tune, rl train)
identify-no-q           | lacks column(s) q1, q2 | identify --log v.csv --out arm.json
identify-missing-log    | no such file           | identify --log nope.csv --out arm.json
identify-binary-log     | binary                 | identify --log v_binary.csv --out arm.json
identify-out-is-input   | --out                  | identify --log v.csv --out v.csv
identify-out-dir        | is a folder            | identify --log v.csv --out emptydir
arm-preset-file         | unknown key(s)         | simulate --arm good.json
arm-binary              | not UTF-8              | tune --arm binary.json
"""
)


def test_the_table_is_large_and_covers_every_command() -> None:
    assert len(CASES) >= 60
    assert len({c[0] for c in CASES}) == len(CASES)
    named = {c[1][0] for c in CASES if c[1]}
    assert set(COMMANDS) <= named


@pytest.mark.parametrize(("argv", "code", "needle"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_one_line_no_traceback_nothing_touched(
    scratch: Path, argv: list[str], code: int, needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    _check(argv, code, needle, scratch, capsys)


RO_CASES = [
    ("sim-out", lambda ro: ["simulate", "--out", f"{ro}/x.csv"], "read-only"),
    ("sim-plot", lambda ro: ["simulate", "--plot", f"{ro}/x.png"], "read-only"),
    ("replay-out", lambda ro: ["replay", "--voltages", "v.csv", "--out", f"{ro}/x.csv"], "read-only"),
    ("repro-out", lambda ro: ["reproduce", "--out", f"{ro}/figs"], "read-only"),
    ("repro-out-root", lambda ro: ["reproduce", "--out", str(ro)], "read-only"),
    ("cdm-plot", lambda ro: ["cdm", "--tau", "0.75", "--gammas", "2.5,2,2", "--plot", f"{ro}/cd.png"], "read-only"),
    ("tune-storage", lambda ro: ["tune", "--storage", f"sqlite:///{ro}/s.db", "--n-trials", "1"], "not writable"),
    ("rl-train-out", lambda ro: ["rl", "train", "--out", f"{ro}/run", "--timesteps", "8"], "read-only"),
]


@pytest.mark.parametrize(("make", "needle"), [c[1:] for c in RO_CASES], ids=[c[0] for c in RO_CASES])
def test_read_only_mount_is_a_usage_error_before_the_work(
    scratch: Path, ro_mount: Path | None, make, needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    if ro_mount is None:
        pytest.skip("no read-only mount: needs root and mount(8) (mount -t tmpfs -o ro)")
    _check(make(ro_mount), 2, needle, scratch, capsys)


def test_a_disk_that_refuses_the_write_exits_1_and_leaves_no_partial_file(
    scratch: Path, full_mount: Path | None, capsys: pytest.CaptureFixture[str]
) -> None:
    if full_mount is None:
        pytest.skip("no small tmpfs: needs root and mount(8) (mount -t tmpfs -o size=16k)")
    # a 0.3 s episode is about 20 kB of CSV: the 16 KiB file system fills up during the write
    _check(["simulate", "--horizon", "0.3", "--out", f"{full_mount}/x.csv"], 1, "space", scratch, capsys)
    assert list(full_mount.iterdir()) == []  # the temporary file is gone, no truncated x.csv


def test_debug_shows_the_traceback(
    scratch: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    assert main(["simulate", "--preset", "list.json", "--debug"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith("scara simulate: error: --preset")
    monkeypatch.setenv("SCARA_DEBUG", "1")
    assert main(["simulate", "--preset", "list.json"]) == 2
    assert "Traceback" in capsys.readouterr().err


def test_missing_extra_names_the_pip_command(
    scratch: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    for mod in [m for m in sys.modules if m == "scara_gym.tuning.rl" or m.startswith("scara_gym.tuning.rl.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import stable_baselines3 -> ModuleNotFoundError
    before = _tree(scratch)
    assert main(["rl", "train", "--timesteps", "8", "--out", "new"]) == 1
    err = capsys.readouterr().err
    from scara_gym.tuning.commands.common import CPU_TORCH

    assert err.strip() == (
        "scara rl train: error: this command needs stable_baselines3, which is not installed (part of the rl extra: "
        "stable_baselines3, torch, tensorboard, pandas, yaml, onnx, onnxruntime, onnxscript): "
        'pip install "scara-gym[rl]" '
        f"(for the CPU-only PyTorch, without the CUDA packages, first: {CPU_TORCH})"
    )
    assert _tree(scratch) == before
    from .conftest import REPO

    documented = " ".join((REPO / "docs" / "cli.md").read_text().split())
    assert "error: this command needs stable_baselines3, which is not installed (part of the rl extra" in documented


def test_our_folder_is_reused_and_a_foreign_one_needs_force(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from scara_gym.tuning.io import check_output_dir

    assert check_output_dir("--out", scratch / "ours") == scratch / "ours"
    assert check_output_dir("--out", scratch / "emptydir") == scratch / "emptydir"
    assert check_output_dir("--out", scratch / "foreign", force=True) == scratch / "foreign"
    with pytest.raises(Exception, match="--force"):
        check_output_dir("--out", scratch / "foreign")


def test_writes_honour_the_umask(scratch: Path) -> None:
    from scara_gym.tuning.io import make_temp_dir, mark_run_dir, write_csv_atomic, write_json_atomic

    old = os.umask(0o027)
    try:
        write_csv_atomic(scratch / "a.csv", ["x"], __import__("numpy").zeros((2, 1)))
        write_json_atomic(scratch / "a.json", {"x": 1})
        d = mark_run_dir(scratch / "run", "test")
        t = make_temp_dir(scratch, ".model.")
    finally:
        os.umask(old)
    assert (scratch / "a.csv").stat().st_mode & 0o777 == 0o640
    assert (scratch / "a.json").stat().st_mode & 0o777 == 0o640
    assert d.stat().st_mode & 0o777 == 0o750 and (d / RUN_MARKER).stat().st_mode & 0o777 == 0o640
    assert t.stat().st_mode & 0o777 == 0o750  # mkdtemp alone: 0700 (the RL model/, best/ and checkpoints)
    assert not [p for p in scratch.iterdir() if p.name.endswith(".tmp")]


def test_existing_output_file_is_replaced_whole(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """An output that is not an input may be replaced (atomically, with the umask's permissions)."""
    assert main(["simulate", "--horizon", "0.2", "--out", "existing.csv"]) == 0
    capsys.readouterr()
    assert (scratch / "existing.csv").read_text().splitlines()[0] == "t,ref,q1,q2,v1,v2"
    assert len((scratch / "existing.csv").read_text().splitlines()) == 201


def test_an_int_for_joints_is_named_as_such() -> None:
    import gymnasium as gym

    from scara_gym.errors import ParameterError
    from scara_gym.kernel import Scenario

    for make in (lambda: gym.make("ScaraFuzzyIPDTune-v0", joints=1), lambda: Scenario(joints=1)):
        with pytest.raises(
            ParameterError, match=r"strings '1', '2', 'both'; got 1 of type int \(give the string '1'\)"
        ):
            make()


def test_one_unknown_key_check_for_every_from_dict() -> None:
    import gymnasium as gym

    from scara_gym.errors import ParameterError
    from scara_gym.presets import preset_from_dict
    from scara_gym.tuning.objectives import ObjectiveConfig
    from scara_gym.tuning.space import SearchSpace

    for parse, what in (
        (lambda d: preset_from_dict(d), "preset"),
        (SearchSpace.from_dict, "search space"),
        (ObjectiveConfig.from_dict, "objective config"),
        (lambda d: gym.make("ScaraFuzzyIPDTune-v0", **d), "env"),
    ):
        with pytest.raises(ParameterError, match=rf"^{what}: unknown (key|option)\(s\) 'zzz'; accepted: "):
            parse({"zzz": 1})


def test_the_extras_table_matches_pyproject() -> None:
    """Each module of EXTRAS is installed by the extra it names (pyproject.toml's optional-dependencies)."""
    import re
    import tomllib

    from scara_gym.tuning.commands.common import EXTRAS

    from .conftest import REPO

    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    by_extra = {k: {re.match(r"[A-Za-z0-9_.-]+", r).group(0).lower() for r in v} for k, v in extras.items()}
    dist = {"yaml": "pyyaml"}
    for module, extra in EXTRAS.items():
        assert dist.get(module, module.replace("_", "-")) in by_extra[extra], (module, extra)


def test_tune_help_names_the_objectives_choices_and_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    """`scara tune --help` states the objective's choices in words (to stay fast); they must be the real ones."""
    from scara_gym.tuning.objectives import (
        CONSTRAINT_MODES,
        COSTS,
        DEFAULT_CONSTRAINT,
        DEFAULT_TV_WEIGHT,
        OBJECTIVE_KINDS,
        ObjectiveConfig,
    )

    assert main(["tune", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert f"{next(iter(COSTS))} (default), " + ", ".join(list(COSTS)[1:-1]) in text and list(COSTS)[-1] in text
    assert ObjectiveConfig().cost == next(iter(COSTS)) and ObjectiveConfig().kind == OBJECTIVE_KINDS[0]
    assert f"{OBJECTIVE_KINDS[0]} (default)" in text and all(k in text for k in OBJECTIVE_KINDS)
    assert f"{DEFAULT_CONSTRAINT} (default)" in text and all(f"{m}" in text for m in CONSTRAINT_MODES)
    assert f"smoothness term (default {DEFAULT_TV_WEIGHT:g})" in text
