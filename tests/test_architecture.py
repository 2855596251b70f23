"""ARCHITECTURE.md is true: its module index is the tree, every module it indexes is described, every file the
package writes goes through ``open_atomic``, and the benchmarks and experiments use the public API only."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ARCHITECTURE = ROOT / "ARCHITECTURE.md"
FOLDERS = ("scara_gym", "baselines", "tuning", "benchmarks", "experiments")
"""The source folders of the repository (``baselines`` and ``tuning`` are the packages scara_gym.baselines and
scara_gym.tuning)."""
PACKAGE = ("scara_gym", "baselines", "tuning")
SCRIPTS = ("benchmarks", "experiments")


def _sources(folders: tuple[str, ...]) -> list[Path]:
    return sorted(p for f in folders for p in (ROOT / f).rglob("*.py") if "__pycache__" not in p.parts)


def tree_index() -> dict[str, list[str]]:
    """Folder (``tuning/rl/``) -> its modules and its subfolders with modules (``lpv/``), from the tree."""
    rows: dict[str, list[str]] = {}
    for folder in sorted({p.parent for p in _sources(FOLDERS)}):
        subs = sorted(d for d in folder.iterdir() if d.is_dir() and d.name != "__pycache__" and any(d.rglob("*.py")))
        rows[folder.relative_to(ROOT).as_posix() + "/"] = [
            *sorted(p.stem for p in folder.glob("*.py") if p.stem != "__init__"),
            *(d.name + "/" for d in subs),
        ]
    return rows


def doc_index() -> dict[str, list[str]]:
    """The same, from the table of ARCHITECTURE.md's "Module index" section."""
    section = ARCHITECTURE.read_text().split("## Module index", 1)[1]
    rows: dict[str, list[str]] = {}
    for line in section.splitlines():
        m = re.match(r"\| `([^`]+/)` \| (.*) \|$", line)
        if m:
            rows[m[1]] = re.findall(r"`([^`]+)`", m[2])
    return rows


def test_the_module_index_of_architecture_md_is_the_tree() -> None:
    tree, doc = tree_index(), doc_index()
    assert sorted(doc) == sorted(tree), "folders: ARCHITECTURE.md's module index lists other folders than the tree"
    for folder, entries in tree.items():
        missing, stale = sorted(set(entries) - set(doc[folder])), sorted(set(doc[folder]) - set(entries))
        assert not missing and not stale, f"{folder}: not in ARCHITECTURE.md {missing}, not in the tree {stale}"


def test_every_indexed_module_is_described_where_each_module_owns_its_part() -> None:
    text = ARCHITECTURE.read_text()
    owns = text.split("## What each module owns", 1)[1].split("## Where new things go", 1)[0]
    words = {w for tick in re.findall(r"`([^`]+)`", owns) for w in re.split(r"[\s,/().:]+", tick) if w}
    words |= {w.removesuffix(".py") for w in words}
    for folder, entries in tree_index().items():
        for entry in entries:
            assert entry.rstrip("/") in words, f"{folder}{entry} is not described in ARCHITECTURE.md"


# a write that does not go through open_atomic: savefig / savetxt / json.dump / np.save to a path, write_text,
# write_bytes, or a plain open() for writing or appending
_WRITE = re.compile(
    r"\.savefig\((?!fh\b)|np\.save(?:txt|z)?\((?!fh\b)|json\.dump\((?!.*\bfh\))|\.write_text\(|\.write_bytes\("
    r"|(?<![\w.])open\([^)]*[\"'][wax]b?\+?[\"']"
)


def test_every_file_the_package_writes_goes_through_open_atomic() -> None:
    offenders = [
        f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
        for path in _sources(PACKAGE)
        if path != ROOT / "scara_gym" / "files.py"
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if _WRITE.search(line) and not line.lstrip().startswith("#")
    ]
    assert not offenders, "direct writes (use scara_gym.files.open_atomic):\n" + "\n".join(offenders)


def test_the_write_check_catches_direct_writes() -> None:
    for line in ("fig.savefig(path, dpi=110)", 'path.write_text("x")', 'with open(p, "a", newline="") as fh:'):
        assert _WRITE.search(line), line
    for line in ('fig.savefig(fh, format="png")', "with open(path) as fh:", 'with open_atomic(p, "w") as fh:'):
        assert not _WRITE.search(line), line


def _private_uses(tree: ast.AST) -> list[str]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("scara_gym"):
            out += [f"from {node.module} import {a.name}" for a in node.names if a.name.startswith("_")]
        elif isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                out.append(f"{ast.unparse(node)}")
    return out


def test_the_benchmarks_and_experiments_use_the_public_api_only() -> None:
    offenders = [
        f"{path.relative_to(ROOT)}: {use}"
        for path in _sources(SCRIPTS)
        for use in _private_uses(ast.parse(path.read_text()))
    ]
    assert not offenders, "private names used:\n" + "\n".join(offenders)
    assert _private_uses(ast.parse("from scara_gym.kernel import _x\ncb._on_step()\nself._n = 1")) == [
        "from scara_gym.kernel import _x",
        "cb._on_step",
    ]
