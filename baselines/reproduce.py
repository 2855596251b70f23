"""Reproduce the twelve simulations of thesis section 5.3 (figures 5.4-5.9) and their metrics table.

For each of the six tasks (joint 1, joint 2, both; 0 and 0.8 kg) the CDM I-PD baseline and the thesis
fuzzy I-PD run on the nonlinear arm for 2 s; one PNG per task compares them like the thesis' figures, and
a table lists max |e|, final e, IAE, max |v| and TV per controller and joint.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from matplotlib.figure import Figure

from scara_gym.baselines.scenarios import CONTROLLERS, THESIS_FIGURES, THESIS_SCENARIOS
from scara_gym.files import save_figure
from scara_gym.kernel import SimulationResult, simulate
from scara_gym.metrics import CANONICAL_METRICS
from scara_gym.params import THESIS_ARM, ArmParams
from scara_gym.plotting import plot_responses, scenario_title

LABELS = {"ipd": "CDM I-PD", "fuzzy": "fuzzy I-PD (thesis)"}


@dataclass(frozen=True)
class Reproduction:
    """The twelve results of the reproduction and the figure files written.

    Attributes
    ----------
    results : dict
        (scenario name, controller) -> its simulation.
    figures : tuple of Path
        The figure files written (none without an output folder).
    """

    results: dict[tuple[str, str], SimulationResult]
    figures: tuple[Path, ...]

    def rows(self) -> list[dict[str, object]]:
        """One row per (scenario, controller, joint) with the canonical metrics.

        Returns
        -------
        list of dict
            The rows, the metrics of :data:`~scara_gym.metrics.CANONICAL_METRICS` by name.
        """
        out: list[dict[str, object]] = []
        for (name, ctrl), res in self.results.items():
            for joint, m in res.metrics.items():
                out.append(
                    {"scenario": name, "controller": ctrl, "joint": joint, **{k: m[k] for k in CANONICAL_METRICS}}
                )
        return out

    def markdown(self) -> str:
        """The metrics table as Markdown.

        Returns
        -------
        str
            The table of :meth:`rows`, values to 4 significant digits.
        """
        head = "| scenario | controller | joint | " + " | ".join(CANONICAL_METRICS) + " |"
        lines = [head, "|" + "---|" * (3 + len(CANONICAL_METRICS))]
        for r in self.rows():
            vals = " | ".join(f"{float(r[k]):.4g}" for k in CANONICAL_METRICS)  # type: ignore[arg-type]
            lines.append(f"| {r['scenario']} | {LABELS[str(r['controller'])]} | {r['joint']} | {vals} |")
        return "\n".join(lines)


def reproduce(
    out_dir: str | Path | None = None,
    plant: str = "nonlinear",
    save: Callable[[Figure, Path], object] = save_figure,
    arm: ArmParams = THESIS_ARM,
) -> Reproduction:
    """Run the twelve scenarios and, with an output folder, write the thesis' figures 5.4 to 5.9.

    Parameters
    ----------
    out_dir : str, Path or None
        Where fig5_4.png ... fig5_9.png are written (created if missing); None: no figures.
    plant : str
        The plant simulated (:data:`~scara_gym.dynamics.PLANTS`).
    save : callable
        ``save(figure, path)`` writes a figure (default :func:`~scara_gym.files.save_figure`, atomic).
    arm : ArmParams
        The arm simulated (its own payload replaced by each task's 0 or 0.8 kg).

    Returns
    -------
    Reproduction
        The results and the figure files.

    Raises
    ------
    ParameterError
        If ``plant`` is not one of the plants.
    """
    import dataclasses

    results: dict[tuple[str, str], SimulationResult] = {}
    figures: list[Path] = []
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    for name, scenario in THESIS_SCENARIOS.items():
        sc = dataclasses.replace(scenario, plant=plant, arm=arm.with_payload(0.0))
        pair = {LABELS[c]: simulate(laws, sc) for c, laws in CONTROLLERS.items()}
        for c in CONTROLLERS:
            results[(name, c)] = pair[LABELS[c]]
        if out is not None:
            fig_no = THESIS_FIGURES[(scenario.joints, scenario.payload)]
            path = out / f"fig{fig_no.replace('.', '_')}.png"
            title = f"Figure {fig_no}: simulation results for {scenario_title(sc)}"
            save(plot_responses(pair, title=f"{title}, CDM I-PD vs thesis fuzzy I-PD"), path)
            figures.append(path)
    return Reproduction(results=results, figures=tuple(figures))


__all__ = ["LABELS", "Reproduction", "reproduce"]
