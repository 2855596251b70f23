"""The notebooks run top to bottom and show what the `scara` CLI and the modules compute.

Each notebook is executed once per module (nbclient, a kernel of this interpreter, a temporary working
folder, its parameter cell overridden papermill-style), then its files are compared with those of the CLI
run on the same inputs: the same metrics and the same pixels, not merely similar ones.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.style
import nbformat
import numpy as np
import optuna
import pytest
from matplotlib.image import imread
from nbclient import NotebookClient

from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, resolve_preset
from scara_gym.stability import (
    IC_GROUPS,
    THESIS_TABLE_51,
    certify,
    local_stability,
    plant_norm_report,
    table44,
    thesis_test,
)
from scara_gym.tuning.cli import main
from scara_gym.tuning.io import RUN_MARKER

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOK_NAMES = ("01_reproduce_thesis.ipynb", "02_tuning_with_optuna.ipynb", "03_rl_gain_proposal.ipynb")
CELL_TIMEOUT_S = 300
KERNEL = "scara-gym-test-python"

optuna.logging.set_verbosity(optuna.logging.ERROR)


# ------------------------------------------------------------------------------------------------ helpers


def _kernel_manager(root: Path) -> Any:
    """A kernel manager for a kernelspec of this very interpreter (whatever 'python3' means on this machine)."""
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import AsyncKernelManager

    spec_dir = root / "kernels" / KERNEL
    spec_dir.mkdir(parents=True, exist_ok=True)
    (spec_dir / "kernel.json").write_text(
        json.dumps(
            {
                "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
                "display_name": "scara-gym tests",
                "language": "python",
            }
        )
    )
    specs = KernelSpecManager(kernel_dirs=[str(spec_dir.parent)])
    return AsyncKernelManager(kernel_name=KERNEL, kernel_spec_manager=specs)


def run_notebook(name: str, root: Path, **params: Any) -> nbformat.NotebookNode:
    """Execute notebook ``name`` in the folder ``root`` with ``params`` injected after its parameter cell."""
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    tagged = [i for i, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", [])]
    assert len(tagged) == 1, f"{name}: exactly one cell must be tagged 'parameters'"
    cell = nbformat.v4.new_code_cell("\n".join(f"{k} = {v!r}" for k, v in params.items()))
    cell.metadata["tags"] = ["injected-parameters"]
    nb.cells.insert(tagged[0] + 1, cell)
    cwd = root / "cwd"
    cwd.mkdir(parents=True, exist_ok=True)
    NotebookClient(
        nb, km=_kernel_manager(root), timeout=CELL_TIMEOUT_S, resources={"metadata": {"path": str(cwd)}}
    ).execute()
    return nb


def same_pixels(a: Path, b: Path) -> bool:
    """Both PNG files decode to the same image."""
    x, y = imread(a), imread(b)
    return x.shape == y.shape and bool(np.array_equal(x, y))


def assert_same_files(ours: Path, cli: Path, expected: tuple[str, ...] = ()) -> None:
    """Every file the CLI wrote is in ``ours`` with the same content (PNGs: same pixels; JSON: same data); the
    CLI's run-folder marker (:data:`RUN_MARKER`, its own bookkeeping, not a result) aside."""
    for f in expected:  # the files the CLI must have written, first
        assert (cli / f).is_file(), f
    files = sorted(p.relative_to(cli) for p in cli.rglob("*") if p.is_file() and p.name != RUN_MARKER)
    assert files, f"the CLI wrote nothing into {cli}"
    for rel in files:
        a, b = ours / rel, cli / rel
        assert a.is_file(), f"the notebook did not write {rel}"
        if rel.suffix == ".png":
            assert same_pixels(a, b), f"{rel}: the notebook's figure differs from the CLI's"
        elif rel.suffix == ".json":
            assert json.loads(a.read_text()) == json.loads(b.read_text()), rel
        else:
            assert a.read_text() == b.read_text(), rel


def run_cli(argv: list[str]) -> None:
    """Run ``scara ARGV`` in this process from matplotlib's default style, as a fresh process starts."""
    with matplotlib.style.context("default"):
        assert main(argv) == 0, argv


# ---------------------------------------------------------------------------------------- the committed files


@pytest.mark.parametrize("name", NOTEBOOK_NAMES)
def test_notebooks_are_committed_clean_with_a_parameter_cell(name: str) -> None:
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(not c.outputs and c.execution_count is None for c in code), f"{name}: clear the outputs"
    assert "parameters" in code[0].metadata.get("tags", []), f"{name}: the first code cell holds the parameters"
    assert nb.cells[0].cell_type == "markdown" and nb.cells[0].source.startswith("# ")


# ------------------------------------------------------------------------------------ 01: reproducing the thesis


@pytest.fixture(scope="module")
def nb01(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("nb01")
    run_notebook("01_reproduce_thesis.ipynb", root, out_dir=str(root / "out"))
    return root / "out"


def test_01_scenario_figures_and_metrics_equal_scara_reproduce(
    nb01: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    run_cli(["reproduce", "--out", str(tmp_path), "--json"])
    printed = json.loads(capsys.readouterr().out)
    assert json.loads((nb01 / "reproduce" / "metrics.json").read_text()) == printed
    assert len(printed) == 16  # 12 simulations: 8 single-joint rows, 4 two-joint episodes x 2 joints
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [f"fig5_{k}.png" for k in range(4, 10)]
    assert_same_files(nb01 / "reproduce", tmp_path)


def test_01_table_51_is_the_stability_modules(nb01: Path, capsys: pytest.CaptureFixture) -> None:
    table = json.loads((nb01 / "table51.json").read_text())
    expected = {f"joint{j + 1}": {g.group: g.total for g in table44(THESIS_FUZZY[j], "thesis")} for j in (0, 1)}
    assert table == expected
    run_cli(["stability", "--json", "--scenarios", "2"])
    cli = json.loads(capsys.readouterr().out)
    assert {f"joint{t['joint']}": {r["group"]: r["thesis"] for r in t["rows"]} for t in cli["tables"]} == table
    for j in (0, 1):
        for group, published in zip(IC_GROUPS, THESIS_TABLE_51[j], strict=True):
            assert abs(table[f"joint{j + 1}"][group] - published) <= 1.2e-4


def test_01_reproduced_numbers_and_findings(nb01: Path) -> None:
    res = json.loads((nb01 / "results.json").read_text())
    den = res["model_59"]["den"]
    assert den[:2] == pytest.approx([0.03673, 0.4220], rel=1e-3)
    assert res["model_59"]["num"][0][0] == pytest.approx([28.430, 181.893], rel=1e-3)
    assert res["zoh_printed_59_equals_printed_510"] is True
    for joint, (slope, intercept) in {"1": (181.89, 0.2657), "2": (411.04, 0.1563)}.items():
        assert res["identification"][joint]["slope_deg_s"] == pytest.approx(slope, rel=1e-4)
        assert res["identification"][joint]["intercept_s"] == pytest.approx(intercept, rel=1e-3)
    assert res["identification"]["1"]["nonlinear_slope_deg_s"] == pytest.approx(181.89, rel=1e-3)
    tt = thesis_test(THESIS_FUZZY)
    assert res["thesis_test"]["product"] == tt.product and round(tt.product, 4) == 0.4740
    assert round(res["thesis_test"]["implied_plant_norm"], 5) == 0.01793
    pn = plant_norm_report()
    assert res["plant_norm"]["hinf"] == "inf" and math.isinf(pn.hinf)
    assert res["plant_norm"]["crossing_hz"] == list(pn.crossing_hz) and 65.0 < pn.crossing_hz[0] < 67.0
    assert res["plant_norm"]["printed_cubic_max_root"] == pytest.approx(1.0846, abs=1e-4)
    st = res["stability"]
    assert st["certified_fuzzy"] is certify(THESIS_FUZZY).certified is False
    assert st["certified_ipd"] is certify(THESIS_IPD).certified is True
    assert st["local_radius_0"] == local_stability(THESIS_FUZZY, (0.0, 0.0)).spectral_radius > 1.0
    assert st["local_radius_90"] == local_stability(THESIS_FUZZY, (90.0, 90.0)).spectral_radius < 1.0
    assert st["hold0_tail_error_deg"] > 5.0 and st["task_tail_error_deg"] < 1e-6  # diverges at 0, settles at 90
    corners = res["table_4_3_corners"]
    assert [corners[k]["engine"] for k in ("IC6", "IC8", "IC10", "IC12")] == [205.0, 0.0, -205.0, 0.0]
    assert all(c["engine"] != c["table_4_3"] for c in corners.values())
    g = res["map_gains_joint1_I"]
    assert g["max_slope"][0] == pytest.approx(6 * g["origin_slope"][0]) and g["sector"][0] == 2 * g["origin_slope"][0]
    for fig in (
        "identification",
        "plant_sigma_max",
        "cdm_joint1",
        "regions_joint1_I",
        "map_slope_joint1_I",
        "stability_hold_vs_task",
    ):
        assert (nb01 / f"{fig}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", fig


# --------------------------------------------------------------------------------------- 02: tuning with Optuna

N_TRIALS, N_TRIALS_IPD = 20, 12


@pytest.fixture(scope="module")
def nb02(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("nb02")
    run_notebook(
        "02_tuning_with_optuna.ipynb", root, out_dir=str(root / "out"), n_trials=N_TRIALS, n_trials_ipd=N_TRIALS_IPD
    )
    return root / "out"


def test_02_report_equals_scara_report_on_the_same_study(nb02: Path, tmp_path: Path) -> None:
    run_cli(
        [
            "report",
            "--storage",
            f"sqlite:///{nb02 / 'study.db'}",
            "--study-name",
            "scara-fuzzy",
            "--versus",
            "scara-ipd",
            "--out",
            str(tmp_path),
        ]
    )
    assert_same_files(
        nb02 / "report",
        tmp_path,
        (
            "table.txt",
            "report.json",
            "best_preset.json",
            "history.png",
            "importances.png",
            "pareto.png",
            "responses_both-0kg.png",
            "responses_both-0.8kg.png",
        ),
    )


def test_02_study_budget_comparison_and_surfaces(nb02: Path) -> None:
    from scara_gym.tuning.report import study_problem
    from scara_gym.tuning.study import open_storage, parse_storage

    storage = open_storage(parse_storage(f"sqlite:///{nb02 / 'study.db'}"), heartbeat_interval=None)
    fuzzy = optuna.load_study(study_name="scara-fuzzy", storage=storage)
    ipd = optuna.load_study(study_name="scara-ipd", storage=storage)
    assert [t.state.name for t in fuzzy.trials] == ["COMPLETE"] * N_TRIALS
    assert len(ipd.trials) == N_TRIALS_IPD
    assert study_problem(fuzzy).space.to_params(fuzzy.trials[0].params) == THESIS_FUZZY  # the centre preset first
    assert study_problem(ipd).space.to_params(ipd.trials[0].params) == THESIS_IPD
    cmp = json.loads((nb02 / "comparison.json").read_text())
    assert list(cmp) == ["CDM I-PD", "thesis fuzzy", f"tuned fuzzy #{fuzzy.best_trial.number}", "tuned ipd (scara-ipd)"]
    # the report re-simulates the best constants: the same objective the study recorded
    assert cmp[f"tuned fuzzy #{fuzzy.best_trial.number}"]["objective"] == pytest.approx(fuzzy.best_value, rel=1e-12)
    assert cmp["tuned ipd (scara-ipd)"]["objective"] == pytest.approx(ipd.best_value, rel=1e-12)
    assert cmp[f"tuned fuzzy #{fuzzy.best_trial.number}"]["objective"] <= cmp["thesis fuzzy"]["objective"]
    assert cmp["tuned ipd (scara-ipd)"]["objective"] <= cmp["CDM I-PD"]["objective"]
    tuned = resolve_preset(str(nb02 / "report" / "best_preset.json"))
    assert tuned == study_problem(fuzzy).space.to_params(fuzzy.best_trial.params)
    surfaces = sorted(p.name for p in nb02.glob("surface_*.png"))
    assert surfaces == sorted(
        f"surface_joint{j}_{m}_{t}.png" for j in (1, 2) for m in ("I", "PD") for t in ("thesis", "tuned")
    )
    if tuned[0].L_e != THESIS_FUZZY[0].L_e:
        assert not same_pixels(nb02 / "surface_joint1_I_thesis.png", nb02 / "surface_joint1_I_tuned.png")


# ------------------------------------------------------------------------------------- 03: RL gain proposal

RL_PARAMS = {"timesteps": 1024, "eval_episodes": 8, "heldout_episodes": 8}


@pytest.fixture(scope="module")
def nb03(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("nb03")
    run_notebook("03_rl_gain_proposal.ipynb", root, out_dir=str(root / "out"), **RL_PARAMS)
    return root / "out"


def test_03_evaluation_equals_scara_rl_eval(nb03: Path, tmp_path: Path) -> None:
    run_cli(
        [
            "rl",
            "eval",
            "--model",
            str(nb03 / "run"),
            "--episodes",
            str(RL_PARAMS["heldout_episodes"]),
            "--out",
            str(tmp_path),
        ]
    )
    assert_same_files(
        nb03 / "eval",
        tmp_path,
        (
            "table.txt",
            "eval.json",
            "heldout.csv",
            "heldout_returns.png",
            "constants.png",
            "responses_both-0kg.png",
            "agent_preset.json",
        ),
    )


def test_03_training_equals_scara_rl_train_and_learns(nb03: Path, tmp_path: Path) -> None:
    from scara_gym.tuning import rl

    cfg = json.loads((nb03 / "run" / rl.CONFIG_FILE).read_text())
    assert cfg["timesteps"] == RL_PARAMS["timesteps"] and cfg["env_id"] == "ScaraFuzzyIPDTune-v0"
    keys = ("algo", "timesteps", "n_envs", "seed", "eval_freq", "eval_episodes", "checkpoint_freq", "vec_env")
    run_cli(
        [
            "rl",
            "train",
            *(arg for k in keys for arg in (f"--{k.replace('_', '-')}", str(cfg[k]))),  # the run's config as flags
            "--no-progress",
            "--out",
            str(tmp_path),
        ]
    )

    def rewards(run: Path) -> list[str]:
        lines = (run / rl.MONITOR_FILE).read_text().splitlines()[1:]  # after the JSON header: r,l,t rows
        return [row["r"] for row in csv.DictReader(lines)]

    assert rewards(nb03 / "run") == rewards(tmp_path) and len(rewards(tmp_path)) == RL_PARAMS["timesteps"]
    ours = (nb03 / "run" / rl.EVAL_FILE).read_text()
    assert ours == (tmp_path / rl.EVAL_FILE).read_text()
    rows = list(csv.DictReader(ours.splitlines()))
    assert abs(float(rows[0]["agent_mean"]) - float(rows[0]["thesis_mean"])) < 0.1  # starts at the thesis preset
    assert float(rows[-1]["agent_mean"]) > float(rows[-1]["thesis_mean"])  # and learns to beat it
    proposals = json.loads((nb03 / "proposals.json").read_text())
    assert (
        set(proposals) == {"both-0kg", "both-0.8kg"}
        and proposals["both-0kg"]["laws"] != proposals["both-0.8kg"]["laws"]
    )  # the proposal depends on the task
    assert (nb03 / "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
