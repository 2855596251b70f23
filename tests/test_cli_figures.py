"""Every figure the CLI writes can be read without the code: a title, labelled axes, a legend where several
series share a panel, and one colour per controller. Read back from the matplotlib objects in the one save
helper (:data:`scara_gym.tuning.io.FIGURE_HOOKS`), just before each figure is written."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from matplotlib.figure import Figure

from scara_gym.plotting import CONTROLLER_COLOURS, controller_colour, figure_problems
from scara_gym.tuning import io
from scara_gym.tuning.cli import main


@pytest.fixture
def seen(monkeypatch: pytest.MonkeyPatch) -> dict[str, Figure]:
    figures: dict[str, Figure] = {}
    monkeypatch.setattr(io, "FIGURE_HOOKS", [lambda fig, path: figures.__setitem__(Path(path).name, fig)])
    return figures


def _titles(fig: Figure) -> str:
    sup = fig._suptitle.get_text() if fig._suptitle is not None else ""
    text = " | ".join([sup, *(ax.get_title(loc=loc) for ax in fig.get_axes() for loc in ("left", "center", "right"))])
    return " ".join(text.split())  # a title wrapped to fit its figure reads as one line


def _assert_readable(figures: dict[str, Figure]) -> None:
    assert figures
    for name, fig in figures.items():
        assert figure_problems(fig) == [], name


def test_figure_problems_finds_what_a_reader_misses() -> None:
    fig = Figure()
    ax = fig.subplots()
    ax.plot([0, 1], label="a")
    ax.plot([1, 0], label="b")
    assert set(figure_problems(fig)) == {
        "no title",
        "axes 0: x axis without a label",
        "axes 0: y axis without a label",
        "axes 0: 2 labelled series without a legend",
    }
    ax.set_title("t")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("angle [deg]")
    ax.legend()
    assert figure_problems(fig) == []


def test_one_colour_per_controller_family() -> None:
    assert len(set(CONTROLLER_COLOURS.values())) == len(CONTROLLER_COLOURS)
    assert controller_colour("CDM I-PD") == controller_colour("CDM I-PD (linear)") == CONTROLLER_COLOURS["CDM I-PD"]
    assert (
        controller_colour("thesis fuzzy")
        == controller_colour("fuzzy I-PD (thesis)")
        == CONTROLLER_COLOURS["thesis fuzzy"]
    )
    assert (
        controller_colour("tuned fuzzy #12")
        == controller_colour("tuned ipd (scara-ipd)")
        == CONTROLLER_COLOURS["tuned"]
    )
    assert controller_colour("agent") == CONTROLLER_COLOURS["agent"]


def test_simulate_and_cdm_figures(tmp_path: Path, seen: dict[str, Figure], capsys: pytest.CaptureFixture) -> None:
    argv = "simulate --controller ipd --joints 1 --payload 0.8 --horizon 0.5 --plot".split()
    assert main([*argv, str(tmp_path / "sim.png")]) == 0
    assert main(["cdm", "--tau", "0.75", "--gammas", "free,3.9809,1.7717", "--plot", str(tmp_path / "cd.svg")]) == 0
    capsys.readouterr()
    _assert_readable(seen)
    assert set(seen) == {"sim.png", "cd.svg"}
    title = _titles(seen["sim.png"])
    assert "CDM I-PD" in title and "1st link (0.8 kg load, 0.5 s)" in title and str(tmp_path) not in title
    lines = [ln for ax in seen["sim.png"].get_axes() for ln in ax.lines if ln.get_label() == "CDM I-PD"]
    assert lines and {ln.get_color() for ln in lines} == {CONTROLLER_COLOURS["CDM I-PD"]}
    assert (tmp_path / "cd.svg").read_bytes().lstrip().startswith(b"<?xml")


def test_reproduce_figures_name_the_thesis_figure(
    tmp_path: Path, seen: dict[str, Figure], capsys: pytest.CaptureFixture
) -> None:
    assert main(["reproduce", "--out", str(tmp_path / "figs")]) == 0
    capsys.readouterr()
    _assert_readable(seen)
    assert sorted(seen) == [f"fig5_{k}.png" for k in range(4, 10)]
    assert "Figure 5.5: simulation results for 1st link (0.8 kg load)" in _titles(seen["fig5_5.png"])
    assert "both links (no load)" in _titles(seen["fig5_8.png"])


def test_report_figures(tmp_path: Path, seen: dict[str, Figure], capsys: pytest.CaptureFixture) -> None:
    db = f"sqlite:///{tmp_path}/s.db"
    assert (
        main(
            [
                "tune",
                "--storage",
                db,
                "--n-trials",
                "6",
                "--scenarios",
                "joint1-0kg",
                "--no-progress",
                "--no-table",
                "--params",
                "L_e,H_I",
            ]
        )
        == 0
    )
    assert main(["report", "--storage", db, "--out", str(tmp_path / "rep"), "--no-empirical"]) == 0
    out = capsys.readouterr().out
    assert "thesis-cond:" in out and "not settled" in out  # the footnote; the CDM I-PD ends at 76 of 90 deg
    _assert_readable(seen)
    assert set(seen) == {"responses_joint1-0kg.png", "history.png", "importances.png", "pareto.png"}
    assert "1st link (no load)" in _titles(seen["responses_joint1-0kg.png"])
    imp = seen["importances.png"]
    assert "constant" in _titles(imp) and "Hyperparameter" not in _titles(imp)
    assert all("Hyperparameter" not in ax.get_xlabel() + ax.get_ylabel() for ax in imp.get_axes())
    hist = seen["history.png"]
    assert "infeasible" in _titles(hist)


@pytest.mark.slow
def test_rl_eval_figures(tmp_path: Path, seen: dict[str, Figure], capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("stable_baselines3")
    run = tmp_path / "run"
    hp = '{"n_steps": 32, "batch_size": 32}'
    assert (
        main(
            [
                "rl",
                "train",
                "--timesteps",
                "64",
                "--n-envs",
                "2",
                "--vec-env",
                "dummy",
                "--eval-freq",
                "0",
                "--eval-episodes",
                "4",
                "--hyperparams",
                hp,
                "--out",
                str(run),
                "--no-progress",
            ]
        )
        == 0
    )
    assert main(["rl", "eval", "--model", str(run), "--episodes", "12", "--no-empirical"]) == 0
    mask = os.umask(0)
    os.umask(mask)
    for folder in (run / "model", run / "best", *(run / "checkpoints").glob("step_*")):  # mkdtemp'd, then renamed
        assert folder.stat().st_mode & 0o777 == 0o777 & ~mask, folder
    capsys.readouterr()
    _assert_readable(seen)
    assert {"constants.png", "heldout_returns.png", "responses_both-0.8kg.png"} <= set(seen)
    const = seen["constants.png"]
    assert len(const.get_axes()) <= 6  # one row per joint, one panel per kind of constant (L, H, K)
    assert all("[" in ax.get_ylabel() and "[" in ax.get_xlabel() for ax in const.get_axes())  # units
    assert "held-out tasks" in _titles(const)


# --- every figure of every command, at degenerate inputs: figure_problems finds nothing

_STUDY = ["--storage", "sqlite:///s.db", "--study-name", "s"]
_TUNE = ["tune", *_STUDY, "--no-progress", "--no-table", "--no-empirical"]
_REPORT = ["report", *_STUDY, "--out", "rep", "--no-empirical"]
FIGURE_CASES: dict[str, list[list[str]]] = {
    "simulate, one joint, 0.2 s": [["simulate", "--joints", "1", "--horizon", "0.2", "--plot", "one.png"]],
    "simulate, fuzzy, both joints, 0.8 kg, 0.3 s": [
        ["simulate", "--controller", "fuzzy", "--payload", "0.8", "--horizon", "0.3", "--plot", "both.png"]
    ],
    "cdm, a free gamma": [["cdm", "--tau", "0.75", "--gammas", "free,3.9809,1.7717", "--plot", "cd.png"]],
    "cdm, gammas at 2": [["cdm", "--tau", "0.75", "--gammas", "2,2,2", "--plot", "cd.svg"]],
    "identify, one 2 s log": [
        ["simulate", "--controller", "fuzzy", "--payload", "0.5", "--horizon", "2", "--out", "log.csv", "--json"],
        ["identify", "--log", "log.csv", "--out", "arm.json", "--plot", "fit.png"],
    ],
    "reproduce": [["reproduce", "--out", "figs"]],
    "report, one trial (infeasible), one scenario": [
        [*_TUNE, "--n-trials", "1", "--scenarios", "joint1-0kg", "--no-envelope"],
        _REPORT,
    ],
    "report, 20 trials, one scenario": [[*_TUNE, "--n-trials", "20", "--scenarios", "joint1-0kg"], _REPORT],
    "report, pareto, 3 trials, one joint": [
        [*_TUNE, "--n-trials", "3", "--objective", "pareto", "--scenarios", "joint2-0.8kg"],
        _REPORT,
    ],
}
"""Each case: the commands run in a fresh folder, in order; every figure they write is checked."""


def _named_values(folder: Path) -> dict[str, float]:
    """What the figures' labels must agree with: the CDM I-PD's objective (its first value) in a report."""
    import json

    rep = folder / "rep" / "report.json"
    if not rep.is_file():
        return {}
    controllers = json.loads(rep.read_text())["comparison"]["controllers"]
    return {c["label"]: float(c["values"][0]) for c in controllers if c["label"] == "CDM I-PD"}


@pytest.mark.parametrize("case", list(FIGURE_CASES))
def test_every_figure_of_every_command_reads_at_degenerate_inputs(
    case: str, tmp_path: Path, seen: dict[str, Figure], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.chdir(tmp_path)
    for argv in FIGURE_CASES[case]:
        assert main(argv) == 0, argv
    capsys.readouterr()
    assert seen
    values = _named_values(tmp_path)
    assert values or not (tmp_path / "rep").exists()
    found = {name: figure_problems(fig, values) for name, fig in seen.items()}
    assert {k: v for k, v in found.items() if v} == {}


# --- the figures of issue 35 as they were: figure_problems finds each problem


def _drawn(fig: Figure) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()
    return fig


def test_a_log_axis_numbered_once_is_found_and_plain_log_ticks_number_it_twice() -> None:
    """The history of a 20-trial study: objectives 1.04 .. 1.00 on a log axis, numbered '1' only."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    from scara_gym.plotting import plain_log_ticks

    def history(fix: bool) -> Figure:
        fig = Figure(layout="constrained")
        ax = fig.subplots()
        ax.scatter([1, 2], [1.039, 1.04], label="feasible trials")
        ax.axhline(1.0, ls="--", label="CDM I-PD")
        ax.set_yscale("log")
        if fix:
            plain_log_ticks(ax)
        else:  # the old 1..9 subs of a range under 0.7 decades: no tick but 1 falls in 1.00 .. 1.04
            ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=range(1, 10), numticks=30))
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set(title="history", xlabel="trial number", ylabel="objective [-]")
        fig.legend(loc="outside lower center")
        return fig

    assert figure_problems(history(fix=False)) == ["history: y axis numbered only ['1'] (no range to read)"]
    assert figure_problems(history(fix=True)) == []
    shown = [t.get_text() for t in _drawn(history(fix=True)).get_axes()[0].get_yticklabels() if t.get_text()]
    assert {"1.01", "1.02", "1.03"} <= set(shown)


def test_a_legend_on_the_last_trials_or_on_a_trace_is_found() -> None:
    """The history's strip with its legend upper right over the last trials' markers, and a residual panel of
    identify's fit.png with its legend on the trace; a legend below the panels covers nothing."""
    import numpy as np

    def strip(outside: bool) -> Figure:
        fig = Figure(figsize=(8, 1.6), layout="constrained")
        ax = fig.subplots()
        ax.scatter(range(1, 20), np.ones(19), marker="x", label="unstable (infeasible, 19)")
        ax.scatter([0], [0], marker="x", label="diverged (infeasible, 1)")
        ax.set_yticks([0, 1], ["diverged", "unstable"])
        ax.set_ylim(-0.7, 1.7)
        ax.set(title="infeasible trials", xlabel="trial number", ylabel="status")
        (fig if outside else ax).legend(loc="outside lower center" if outside else "upper right")
        return fig

    found = figure_problems(strip(outside=False))
    assert found == ["infeasible trials: the legend covers plotted data (unstable (infeasible, 19))"]
    assert figure_problems(strip(outside=True)) == []

    t = np.linspace(0.0, 2.0, 2001)
    fig = Figure(figsize=(5, 2.6))
    ax = fig.subplots()
    residual = np.random.default_rng(0).normal(0.0, 0.01, t.size)  # measurement noise: fills the panel
    ax.plot(t, residual, lw=0.8, label="measured - fitted")
    ax.set(title="residual", xlabel="t [s]", ylabel="residual [deg]")
    ax.legend(loc="upper right", fontsize=8)
    assert any("the legend covers plotted data (measured - fitted)" in p for p in figure_problems(fig))
    ax.get_legend().remove()
    ax.axhline(0.0, color="k", label="_zero")
    fig.legend(loc="outside lower center")  # a level spanning the panel may run under a legend: it stays readable
    assert figure_problems(fig) == []


def test_a_label_whose_number_disagrees_with_its_data_is_found() -> None:
    """'CDM I-PD (= 1)' on the history while the table gives the CDM objective as 1.0100."""

    def history(level: float, label: str) -> Figure:
        fig = Figure(layout="constrained")
        ax = fig.subplots()
        ax.scatter([1, 2, 3], [1.2, 1.1, 1.05], label="feasible trials")
        ax.axhline(level, ls="--", label=label)
        ax.set(title="history", xlabel="trial number", ylabel="objective [-]")
        fig.legend(loc="outside lower center")
        return fig

    cdm = {"CDM I-PD": 1.01}
    assert figure_problems(history(1.0, "CDM I-PD (= 1)")) == []  # consistent in itself: only the data tells
    assert figure_problems(history(1.0, "CDM I-PD (= 1)"), cdm) == [
        "history: 'CDM I-PD (= 1)' states [1.0] but CDM I-PD is 1.01"
    ]
    assert figure_problems(history(1.0, "CDM I-PD"), cdm) == [
        "history: 'CDM I-PD' is drawn at y = 1 but CDM I-PD is 1.01"
    ]
    assert figure_problems(history(1.01, "CDM I-PD (= 1)")) == [
        "history: 'CDM I-PD (= 1)' states [1.0] but its line is at y = 1.01"
    ]
    assert figure_problems(history(1.01, "CDM I-PD (1.01)"), cdm) == []
    assert figure_problems(history(1.0101, "CDM I-PD (1.01)"), cdm) == []  # within 0.5 %


@pytest.mark.parametrize("n", [20, 500])
def test_the_history_of_a_long_study_reads(n: int, tmp_path: Path, seen: dict[str, Figure]) -> None:
    """A study of ``n`` trials whose last ones sit where the old legends were (top right of both panels): its
    history passes every check, with the CDM line at the CDM's objective (1 + tv-weight)."""
    import numpy as np
    import optuna

    from scara_gym.tuning.objectives import Problem
    from scara_gym.tuning.report_figures import _history_figure

    rng = np.random.default_rng(0)
    study = optuna.create_study(study_name=f"{n} trials")
    for k in range(n):
        ok = k % 4 != 0
        value = float(1.0 + 0.05 * rng.random()) if ok else 1e6
        status = "ok" if ok else ("unstable" if k % 8 else "diverged")
        dist = {"x": optuna.distributions.FloatDistribution(0.0, 1.0)}
        study.add_trial(
            optuna.trial.create_trial(params={"x": 0.5}, distributions=dist, value=value, user_attrs={"status": status})
        )
    problem = Problem()
    cdm = 1.0 + problem.objective.tv_weight
    _history_figure(study, problem, tmp_path / "history.png", cdm)
    assert figure_problems(seen["history.png"], {"CDM I-PD": cdm}) == []
