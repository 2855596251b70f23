"""Sphinx extension: the env pages and the API reference, written from the code at every build.

* ``envs/<Name>.md``, one page per env name: the latest version's class docstring (Gymnasium's sections,
  Markdown), a header table of its spaces, and the options table of its options dataclass. Change a docstring
  or an option and the page changes.
* ``api/<module>.md``, one page per public module (one with ``__all__``) of the installed package, found by
  walking it, so a module that is added, moved or removed needs no edit here.

Both folders are generated into the source folder before Sphinx reads it, and are not tracked by git.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import re
import warnings
from collections import defaultdict
from pathlib import Path
from typing import Any

PACKAGES = ("scara_gym", "scara_gym.tuning", "scara_gym.baselines")
"""Packages whose public modules make the API reference (the last two live in their own folders, so a walk of
the first does not find them)."""
SKIP_MODULES = ("scara_gym.tuning.workers",)
"""Modules that run as programs, not libraries."""
_ROLE = re.compile(r":(?:py:)?(class|func|mod|meth|data|attr|exc|obj|doc|ref):`([^`]+)`")


def rst_roles_to_myst(text: str) -> str:
    """Sphinx roles written the reST way (``:class:`X```) in their MyST form (``{class}`X```)."""
    return _ROLE.sub(lambda m: "{" + m.group(1) + "}`" + m.group(2) + "`", text)


def env_groups() -> dict[str, list[str]]:
    """The project's current env ids grouped by name (``ScaraFuzzyIPDSchedule`` -> its versions, newest first)."""
    from gymnasium.envs.registration import parse_env_id

    from scara_gym.envs import ENV_IDS

    groups: dict[str, list[str]] = defaultdict(list)
    for env_id in ENV_IDS:
        groups[parse_env_id(env_id)[1]].append(env_id)
    return {name: sorted(ids, key=lambda i: parse_env_id(i)[2] or 0, reverse=True) for name, ids in groups.items()}


def _load(entry_point: str) -> Any:
    module, name = entry_point.split(":")
    return getattr(importlib.import_module(module), name)


def _default(field: dataclasses.Field) -> str:  # type: ignore[type-arg]
    if field.default is not dataclasses.MISSING:
        return f"`{field.default!r}`"
    if field.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f"`{field.default_factory()!r}`"  # type: ignore[misc]
    return "required"


def env_page(name: str, ids: list[str], cls: type | None = None) -> str:
    """The Markdown page of env ``name`` (its versions ``ids``, newest first) from its newest class's docstring."""
    import gymnasium as gym

    spec = gym.spec(ids[0])
    cls = cls or _load(str(spec.entry_point))
    doc = inspect.getdoc(cls) or ""
    summary, _, body = doc.partition("\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # an older version's id: Gymnasium points at the newer one
        env = gym.make(ids[0])
    options = cls.options_class
    rows = "\n".join(f"| `{f.name}` | {_default(f)} |" for f in dataclasses.fields(options) if f.init)
    versions = ", ".join(f"`{i}`" for i in ids)
    obs = env.observation_space
    observation = f"`Box({obs.low.min():g} .. {obs.high.max():g}, {obs.shape}, {obs.dtype})`"
    body = rst_roles_to_myst(body.strip())
    arguments, history = body, ""
    if "## Version History" in body:
        arguments, _, history = body.partition("## Version History")
        history = "## Version History" + history
    table = [
        f"The options of `{ids[0]}`: the fields of {{class}}`{options.__module__}.{options.__qualname__}`, keyword "
        "arguments of `gym.make`, with their defaults.",
        "",
        "| option | default |",
        "|---|---|",
        rows,
        "",
    ]
    out = [
        f"# {name}",
        "",
        rst_roles_to_myst(summary.strip()),
        "",
        "| | |",
        "|---|---|",
        f"| Ids | {versions} |",
        f"| Action Space | `{env.action_space}` |",
        f"| Observation Space | {observation} (see the table below) |",
        f"| Episode steps (TimeLimit) | {spec.max_episode_steps or 'one step'} |",
        f'| Import | `gym.make("{ids[0]}")` |',
        f"| Class | {{class}}`{cls.__module__}.{cls.__qualname__}` |",
        "",
        arguments.rstrip(),
        "",
        *table,
        history,
        "",
    ]
    env.close()
    return "\n".join(out)


def public_modules() -> list[str]:
    """Every importable module of :data:`PACKAGES` that declares ``__all__``, sorted."""
    found = []
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(pkg_name)
        names = [pkg_name] + [m.name for m in pkgutil.walk_packages(pkg.__path__, pkg_name + ".")]
        for mod_name in names:
            if mod_name in SKIP_MODULES or any(part.startswith("_") for part in mod_name.split(".")):
                continue
            try:
                mod = importlib.import_module(mod_name)
            except ImportError:  # an optional extra that is not installed
                continue
            if hasattr(mod, "__all__"):
                found.append(mod_name)
    return sorted(set(found))


def reexported_classes(module: str) -> list[str]:
    """The classes a module (not a package) lists in ``__all__`` but defines elsewhere: their page is the defining
    module's, since a class documented twice makes every type description that names it ambiguous."""
    mod = importlib.import_module(module)
    if hasattr(mod, "__path__"):  # a package face: its page is not indexed, so it documents what it re-exports
        return []
    return [
        n for n in getattr(mod, "__all__", ()) if inspect.isclass(obj := getattr(mod, n)) and obj.__module__ != module
    ]


def api_page(module: str) -> str:
    """The autodoc page of one module."""
    moved = reexported_classes(module)
    return "\n".join(
        [
            f"# `{module}`",
            "",
            "```{eval-rst}",
            f".. automodule:: {module}",
            "   :members:",
            *([f"   :exclude-members: {', '.join(moved)}"] if moved else []),
            "   :no-index:" if hasattr(importlib.import_module(module), "__path__") else "",
            "```",
            "",
        ]
    )


def _write(path: Path, text: str) -> None:
    """Write only when the text changed, so an unchanged page is not rebuilt."""
    if not path.exists() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def generate(srcdir: str | Path) -> None:
    """Write ``envs/`` and ``api/`` under ``srcdir``."""
    src = Path(srcdir)
    groups = env_groups()
    envs = src / "envs"
    for name, ids in groups.items():
        _write(envs / f"{name}.md", env_page(name, ids))
    listing = "\n".join(f"{name}" for name in groups)
    _write(
        envs / "index.md",
        "# Environments\n\n"
        "One page per environment, generated from its class docstring at every build (Gymnasium's sections).\n"
        "All are registered on `import scara_gym`; each has a native vector form "
        '(`gym.make_vec(id, num_envs=n, vectorization_mode="vector_entry_point")`).\n\n'
        f"```{{toctree}}\n:maxdepth: 1\n\n{listing}\n```\n",
    )
    for stale in envs.glob("*.md"):
        if stale.stem not in groups and stale.name != "index.md":
            stale.unlink()
    api = src / "api"
    modules = public_modules()
    for module in modules:
        _write(api / f"{module}.md", api_page(module))
    for stale in api.glob("*.md"):
        if stale.stem not in modules and stale.name != "index.md":
            stale.unlink()
    _write(
        api / "index.md",
        "# API reference\n\nEvery public module (one with `__all__`), from its docstrings.\n\n"
        "```{toctree}\n:maxdepth: 1\n\n" + "\n".join(modules) + "\n```\n",
    )


def _env_docstring(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """In the API reference an env class's Markdown docstring becomes its summary and a link to its page."""
    if what == "class" and any(line.strip() == "## Description" for line in lines):
        page = _page_of(obj)
        lines[:] = [lines[0], "", f"Its documentation is the page :doc:`/envs/{page}`." if page else ""]


_PROTECTED = re.compile(r"(``.+?``|:[a-z:]+:`[^`]+`|`[^`]+`_?)")
_BARE = re.compile(r"(?<![\\])([|*])")
_REF_END = re.compile(r"(\w)_(?=[^\w`]|$)")  # "L_ " would be a reST reference


def escape_plain(line: str) -> str:
    """One docstring line with the characters that the project's plain-text formulas use (``|x|``, ``a*b``)
    escaped for reST, outside inline literals and roles; a bullet ``* `` at the line's start stays a bullet."""
    stripped = line.lstrip()
    lead = line[: len(line) - len(stripped)]
    bullet = ""
    if stripped.startswith("* "):
        bullet, stripped = "* ", stripped[2:]
    parts = _PROTECTED.split(stripped)
    for i in range(0, len(parts), 2):
        parts[i] = _REF_END.sub(r"\1\\_", _BARE.sub(r"\\\1", parts[i]))
    return lead + bullet + "".join(parts)


def _plain_docstring(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """The project's docstrings are reST with formulas in plain text: escape what reST would read as markup."""
    lines[:] = [escape_plain(line) for line in lines]


_STASH: dict[str, list[str]] = {}
_PLACEHOLDER = "scara-pages-stashed"


def _stash_data(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """Before napoleon: hide a constant's docstring, which napoleon would split at its first colon as
    "type: description" (the project's constants are documented in prose)."""
    if what in ("data", "attribute") and lines:
        _STASH[name] = list(lines)
        lines[:] = [_PLACEHOLDER]


def _restore_data(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """After napoleon: the constant's docstring back."""
    if lines == [_PLACEHOLDER] and name in _STASH:
        lines[:] = _STASH.pop(name)


def _page_of(cls: type) -> str | None:
    import gymnasium as gym

    for page, ids in env_groups().items():
        for env_id in ids:
            if _load(str(gym.spec(env_id).entry_point)) is cls:
                return page
    return None


def _builder_inited(app: Any) -> None:
    generate(app.srcdir)


def drop_missing(text: str, docdir: Path, optional: list[str], self_page: str = "") -> str:
    """``text`` without the toctree entries named in ``optional`` that match no page under ``docdir`` (the pages
    that other parts of the project add: a checkout without them still builds, a typo elsewhere still warns)."""
    out = []
    for line in text.splitlines(keepends=True):
        entry = line.strip()
        pattern = entry + ("" if "*" in entry else ".md")
        if entry in optional and not any(p.suffix == ".md" and p.name != self_page for p in docdir.glob(pattern)):
            continue
        out.append(line)
    return "".join(out)


def _source_read(app: Any, docname: str, source: list[str]) -> None:
    docdir = (Path(app.srcdir) / docname).parent
    source[0] = drop_missing(source[0], docdir, app.config.scara_optional_pages, Path(docname).name + ".md")


def setup(app: Any) -> dict[str, Any]:
    app.add_config_value("scara_optional_pages", [], "env")
    app.connect("builder-inited", _builder_inited)
    app.connect("source-read", _source_read)
    app.connect("autodoc-process-docstring", _env_docstring)
    app.connect("autodoc-process-docstring", _plain_docstring, priority=400)
    app.connect("autodoc-process-docstring", _stash_data, priority=450)  # napoleon runs at 500
    app.connect("autodoc-process-docstring", _restore_data, priority=550)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
