"""The docs site builds with warnings as errors, and its env pages are the env classes' docstrings."""

from __future__ import annotations

import inspect
import shutil
import sys
from pathlib import Path

import pytest

pytest.importorskip("sphinx")
pytest.importorskip("myst_parser")
pytest.importorskip("furo")
from sphinx.cmd.build import build_main

# Sphinx's and myst-parser's own deprecation notices about each other
pytestmark = pytest.mark.filterwarnings("ignore::PendingDeprecationWarning", "ignore::DeprecationWarning")

DOCS = Path(__file__).resolve().parents[1] / "docs"
sys.path.insert(0, str(DOCS / "_ext"))
import scara_pages  # noqa: E402

from scara_gym.envs.fuzzy_ipd import ScaraFuzzyIPDEnv  # noqa: E402
from scara_gym.envs.fuzzy_ipd_tune import ScaraFuzzyIPDTuneEnv  # noqa: E402


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site built from a copy of docs/ (the build writes its generated pages into its source folder)."""
    root = tmp_path_factory.mktemp("docs")
    src = root / "src"
    shutil.copytree(DOCS, src, ignore=shutil.ignore_patterns("_build", "envs", "api"))
    out = root / "html"
    assert build_main(["-W", "--keep-going", "-b", "html", "-j", "1", "-q", str(src), str(out)]) == 0
    return out


def _text(html: Path) -> str:
    import html as html_lib
    import re

    return html_lib.unescape(re.sub(r"<[^>]+>", "", html.read_text()))


def test_the_site_builds_without_warnings_and_has_its_pages(site: Path) -> None:
    for page in ("index", "model", "controllers", "cli", "tuning", "rl", "results/index", "api/index"):
        assert (site / f"{page}.html").is_file(), page
    for page in ("ScaraFuzzyIPD", "ScaraFuzzyIPDSchedule", "ScaraFuzzyIPDTune"):
        assert (site / "envs" / f"{page}.html").is_file(), page
    assert (site / "api" / "scara_gym.kernel.html").is_file()
    # every "SPEC section N" of the code points at a numbered section of the model page
    model = _text(site / "model.html")
    for n in range(1, 7):
        assert f"{n}. " in model


def test_the_api_reference_renders_the_numpydoc_sections(site: Path) -> None:
    import re

    html = (site / "api" / "scara_gym.kernel.html").read_text()
    simulate = html[html.index('id="scara_gym.kernel.simulate"') :]
    simulate = simulate[: simulate.index("</dd>", simulate.index("Raises"))]
    for section in ("Parameters", "Returns", "Raises"):
        assert re.search(rf">{section}<", simulate), section  # a field list, not the literal text of the docstring
    assert "laws" in simulate and "ParameterError" in simulate and "----------" not in simulate


@pytest.mark.parametrize("cls", [ScaraFuzzyIPDEnv, ScaraFuzzyIPDTuneEnv])
def test_an_env_page_is_its_class_docstring_in_gymnasiums_sections(site: Path, cls: type) -> None:
    name = {ScaraFuzzyIPDEnv: "ScaraFuzzyIPD", ScaraFuzzyIPDTuneEnv: "ScaraFuzzyIPDTune"}[cls]
    page = _text(site / "envs" / f"{name}.html")
    for section in (
        "Description",
        "Action Space",
        "Observation Space",
        "Rewards",
        "Starting State",
        "Episode End",
        "Arguments",
        "Version History",
    ):
        assert section in page
    assert "Num" in page and "Min" in page and "Max" in page and "Unit" in page
    summary = (inspect.getdoc(cls) or "").split("\n")[0]
    assert summary in " ".join(page.split())  # the docstring's summary line, as the page shows it
    assert "gym.make(" in page and "tv_weight" in page  # the example and the generated options table


def test_a_changed_docstring_changes_its_page(monkeypatch: pytest.MonkeyPatch) -> None:
    groups = scara_pages.env_groups()
    before = scara_pages.env_page("ScaraFuzzyIPD", groups["ScaraFuzzyIPD"])
    doc = ScaraFuzzyIPDEnv.__doc__ or ""
    changed = doc.replace("## Description\n", "## Description\n\n    A new line.\n")
    monkeypatch.setattr(ScaraFuzzyIPDEnv, "__doc__", changed)
    after = scara_pages.env_page("ScaraFuzzyIPD", groups["ScaraFuzzyIPD"])
    assert "A new line." in after and "A new line." not in before


def test_toctree_entries_of_pages_not_written_yet_are_dropped(tmp_path: Path) -> None:
    (tmp_path / "export.md").write_text("# Export\n")
    text = "```{toctree}\nmodel\nexport\nsim-to-real\nstability/*\n```\n"
    out = scara_pages.drop_missing(text, tmp_path, ["export", "sim-to-real", "stability/*"])
    assert out == "```{toctree}\nmodel\nexport\n```\n"


def test_plain_text_formulas_of_the_docstrings_are_escaped_for_rest() -> None:
    assert scara_pages.escape_plain("|x| < a*b, L_ and ``|y|``") == "\\|x\\| < a\\*b, L\\_ and ``|y|``"
    assert scara_pages.escape_plain("* a bullet with |z|") == "* a bullet with \\|z\\|"
    assert scara_pages.rst_roles_to_myst(":class:`~a.B` and :func:`c`") == "{class}`~a.B` and {func}`c`"
