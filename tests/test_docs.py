"""The docs site builds with warnings as errors, its env pages are the env classes' docstrings, its pages show no
raw markup, and its code blocks wrap their long lines."""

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


_MARKUP = {
    "bold (**x**)": r"\*\*[^\s*][^*\n]*?(?<!\s)\*\*",
    "emphasis (*x*)": r"(?<![\w*\\])\*[A-Za-z][^*\n]*?(?<![\s\\])\*(?![\w*])",
    "inline literal (`x` or ``x``)": r"`[^`\n]+`",
    "a role (:func:, {class})": r"(?::(?:py:)?|\{)(?:func|class|meth|mod|data|attr|obj|exc|ref|doc|math)(?::|\})`",
    "a directive (.. x::)": r"^\s*\.\. [\w:-]+::",
    "a heading (## x)": r"^\s*#{1,6} \S",
    "a link ([x](y))": r"\[[^\]\n]+\]\((?:https?:|[\w./-]+\.(?:md|html|rst)\b)",
}
"""Markdown and reST markup that a page shows as typed, when its renderer did not parse it."""


def raw_markup(page: str) -> list[str]:
    """The raw markup in a built HTML page's prose (code blocks, inline code, signatures and scripts left out):
    each as 'what: the text around it'."""
    import html as html_lib
    import re

    body = re.sub(r"<(pre|code|script|style|dt)\b.*?</\1>", " ", page, flags=re.S)
    text = html_lib.unescape(re.sub(r"<[^>]+>", "", body))
    found = []
    for what, pattern in _MARKUP.items():
        for m in re.finditer(pattern, text, flags=re.M):
            found.append(f"{what}: {' '.join(text[max(0, m.start() - 40) : m.end() + 20].split())}")
    return found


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

    html = (site / "api" / "scara_gym.kernel.episode.html").read_text()  # the face's page is not indexed: no ids
    simulate = html[html.index('id="scara_gym.kernel.episode.simulate"') :]
    simulate = simulate[: simulate.index("</dd>", simulate.index("Raises"))]
    for section in ("Parameters", "Returns", "Raises"):
        assert re.search(rf">{section}<", simulate), section  # a field list, not the literal text of the docstring
    assert "laws" in simulate and "ParameterError" in simulate and "----------" not in simulate


def test_a_dataclass_s_attributes_section_renders_one_entry_per_field_with_its_units(site: Path) -> None:
    import dataclasses
    import re

    from scara_gym.trajectory import Move

    html = (site / "api" / "scara_gym.trajectory.html").read_text()
    move = html[html.index('id="scara_gym.trajectory.Move"') : html.index('id="scara_gym.trajectory.Move.t_end"')]
    for f in dataclasses.fields(Move):  # napoleon's Attributes: an attribute entry per field, not the raw section
        assert f'id="scara_gym.trajectory.Move.{f.name}"' in move, f.name
    assert "Length of the move [s]" in move and "----------" not in move
    assert re.search(r">Raises<", move)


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


def test_a_class_a_module_re_exports_is_documented_where_it_is_defined_only(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import types

    from scara_gym.stability.setpoint import cells

    mod = types.ModuleType("scara_docs_reexporter")  # a module listing a class of another module in __all__
    mod.Cell = cells.Cell  # type: ignore[attr-defined]
    mod.__all__ = ["Cell"]  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    assert scara_pages.reexported_classes(mod.__name__) == ["Cell"]
    assert ":exclude-members: Cell" in scara_pages.api_page(mod.__name__)
    # no public module of the project lists another's class: each is documented once, where it is defined
    assert all(scara_pages.reexported_classes(m) == [] for m in scara_pages.public_modules())
    assert ":exclude-members:" not in scara_pages.api_page(cells.__name__)
    assert scara_pages.reexported_classes("scara_gym.stability") == []  # the face's page, not indexed, shows them


def test_raw_markup_is_found_in_a_page_that_shows_it() -> None:
    shown = (
        "<p>A polynomial is a coefficient array **highest power first**, a *core* holds slots, see "
        "``numpy.polyval`` and :func:`scara_gym.cdm.design`.</p>\n<p>## Arguments</p>\n"
        "<p>.. note:: read the [model page](model.md)</p>"
    )
    found = "\n".join(raw_markup(shown))
    for what in _MARKUP:
        assert what in found, what
    assert "**highest power first**" in found
    rendered = (
        "<p>A polynomial is a coefficient array <strong>highest power first</strong>, a <em>core</em> holds "
        'slots, see <code class="docutils literal">numpy.polyval</code>, a*b*c, |x| &lt; a * b, s**i '
        'and <a href="model.html">the model page</a> [A_d, B_d](N).</p>'
        '<pre>## a comment\n**kwargs `x`</pre><dt class="sig">f(*args, **kwargs)</dt>'
    )
    assert raw_markup(rendered) == []


def test_no_page_of_the_site_shows_raw_markup(site: Path) -> None:
    pages = [p for p in site.rglob("*.html") if "_sources" not in p.parts]
    assert len(pages) > 40  # every page: the hand-written ones, the env pages and the API reference
    shown = {str(p.relative_to(site)): raw_markup(p.read_text()) for p in pages}
    assert {k: v for k, v in shown.items() if v} == {}


def test_code_blocks_wrap_their_long_lines(site: Path) -> None:
    """Furo cuts a long code line off at the column's right edge: the site's stylesheet wraps it, and the env
    pages' examples are written to fit without wrapping (80 characters)."""
    import re

    css = (site / "_static" / "scara.css").read_text()
    assert re.search(r"\.highlight pre[^{]*\{[^}]*white-space:\s*pre-wrap", css)
    for page in ("index.html", "envs/ScaraFuzzyIPD.html", "api/scara_gym.cdm.html"):
        assert "_static/scara.css" in (site / page).read_text(), page
    for page in ("ScaraFuzzyIPD", "ScaraFuzzyIPDSchedule", "ScaraFuzzyIPDTune"):
        blocks = re.findall(r"<pre>(.*?)</pre>", (site / "envs" / f"{page}.html").read_text(), flags=re.S)
        lines = [ln for b in blocks for ln in _plain(b).splitlines()]
        assert lines and max(map(len, lines)) <= 80, (page, max(lines, key=len))


def _plain(fragment: str) -> str:
    import html as html_lib
    import re

    return html_lib.unescape(re.sub(r"<[^>]+>", "", fragment))


def test_one_torch_advice_everywhere() -> None:
    """The CPU build of torch on any machine: the missing-extra message's command (defined once in code) is what the
    README's Install section, the rl and promises pages say; the README quickstart keeps its two lines, whose pin
    (a CPU wheel on disk on the CI machine) is the only other torch line, and only in the README."""
    from scara_gym.tuning.commands.common import CPU_TORCH, missing_extra

    root = DOCS.parent
    assert CPU_TORCH in (missing_extra(ModuleNotFoundError(name="torch")) or "")
    readme = (root / "README.md").read_text()
    quickstart = readme.split("## Quickstart", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0].strip().splitlines()
    assert len(quickstart) == 2 and quickstart[1].startswith("pip install torch==")
    pin = quickstart[1].split(" && ")[0]
    install = readme.split("## Install", 1)[1].split("\n## ", 1)[0]
    assert CPU_TORCH in install and pin.split()[2] in install  # the advice, and why the quickstart pins instead
    for page in ("cli-promises.md", "rl.md"):
        assert CPU_TORCH in (DOCS / page).read_text(), page
    pages = {"README.md": readme}
    pages |= {
        str(p.relative_to(root)): p.read_text()
        for p in DOCS.rglob("*.md")
        if not {"_build", "envs", "api"} & set(p.relative_to(DOCS).parts)
    }
    other = [
        (name, line)
        for name, text in pages.items()
        for line in text.splitlines()
        if "pip install torch" in line and CPU_TORCH not in line and not (name == "README.md" and pin in line)
    ]
    assert other == []
