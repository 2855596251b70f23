"""Every public function and class of the API reference has numpydoc sections: a function with parameters names each
in ``Parameters``, one that returns something has ``Returns`` (or ``Yields``), a class names its constructor's
parameters in ``Parameters`` (or a dataclass its fields, an enumeration its members, in ``Attributes``), and each
public method follows the function rule. The modules are the ones the docs build documents (docs/_ext/scara_pages.py's
walk)."""

from __future__ import annotations

import dataclasses
import enum
import importlib
import inspect
import re
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs" / "_ext"))
from scara_pages import public_modules

PENDING: frozenset[str] = frozenset()
"""Modules whose docstrings do not have their sections yet (issue 32); each leaves this list when it gets them."""

_HEADER = re.compile(r"^([A-Z][A-Za-z ]*)\n-{3,}[ \t]*$", re.M)
_ENTRY = re.compile(r"^(\S[^\n]*?)(?:\s+:\s+.*)?$")


def sections(doc: str) -> dict[str, str]:
    """The numpydoc sections of a (dedented) docstring: header -> its body. A header is a line followed by a line of
    dashes."""
    found = list(_HEADER.finditer(doc))
    return {m.group(1).strip(): doc[m.end() : nxt.start() if nxt else len(doc)] for m, nxt in _pairs(found)}


def _pairs(found: list[re.Match[str]]) -> Iterator[tuple[re.Match[str], re.Match[str] | None]]:
    for i, m in enumerate(found):
        yield m, found[i + 1] if i + 1 < len(found) else None


def named(body: str) -> set[str]:
    """The names a Parameters-like section documents: its unindented lines' ``a, b : type`` heads (``*args`` and
    ``**kwargs`` without their stars)."""
    names: set[str] = set()
    for line in body.splitlines():
        if not line or line[0].isspace():
            continue
        head = _ENTRY.match(line)
        if head:
            names.update(n.strip().lstrip("*").rstrip("\\").replace("\\", "") for n in head.group(1).split(","))
    return names


def _own_doc(obj: Any) -> str:
    """The object's own docstring, dedented: not one inherited from a base class (the docs build has
    ``autodoc_inherit_docstrings = False``)."""
    return inspect.cleandoc(obj.__doc__ or "")


def _params(func: Callable[..., Any]) -> list[str]:
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # a builtin without a signature
        return []
    return [p for p in sig.parameters if p not in ("self", "cls")]


def _returns_something(func: Callable[..., Any]) -> bool:
    try:
        annotation = inspect.signature(func, eval_str=False).return_annotation
    except (TypeError, ValueError):
        return False
    return annotation not in (inspect.Signature.empty, None, "None", "NoReturn", "Never")


def function_problems(func: Callable[..., Any]) -> list[str]:
    """What the docstring of ``func`` lacks under the function rule."""
    doc = _own_doc(func)
    found = sections(doc)
    problems = []
    if not doc.strip():
        return ["no docstring"]
    params = _params(func)
    if params:
        documented = named(found.get("Parameters", ""))
        missing = [p for p in params if p not in documented]
        if missing:
            problems.append(f"Parameters does not name {', '.join(missing)}")
    if _returns_something(func) and not ({"Returns", "Yields"} & found.keys()):
        problems.append("no Returns (or Yields) section")
    return problems


def class_problems(cls: type) -> list[str]:
    """What the docstring of ``cls`` lacks: its constructor's parameters (a dataclass's init fields declared in it)
    unnamed in its Parameters or Attributes sections (or its ``__init__``'s Parameters); an enumeration's members
    unnamed in its Attributes. An env class documents its arguments in Gymnasium's ``## Arguments`` section instead,
    which its env page shows."""
    doc = _own_doc(cls)
    if not doc.strip():
        return ["no docstring"]
    if any(line.strip() == "## Arguments" for line in doc.splitlines()):
        return []  # an env class: Gymnasium's Markdown sections, its arguments on its env page (docs/_ext)
    found = sections(doc)
    if getattr(cls, "_is_protocol", False):  # an interface: nothing to construct
        return []
    if issubclass(cls, enum.Enum):  # an enumeration: nothing to construct, its members named in Attributes
        wanted = list(cls.__members__)
    elif dataclasses.is_dataclass(cls):
        own = vars(cls).get("__annotations__", {})
        wanted = [f.name for f in dataclasses.fields(cls) if f.init and f.name in own]  # inherited: on the base
    elif "__init__" in vars(cls) or "__new__" in vars(cls):
        wanted = _params(cls)
    else:
        return []
    documented = named(found.get("Parameters", "")) | named(found.get("Attributes", ""))
    init = vars(cls).get("__init__")
    if init is not None and init.__doc__:
        documented |= named(sections(_own_doc(init)).get("Parameters", ""))
    missing = [p for p in wanted if p not in documented]
    return [f"Parameters/Attributes does not name {', '.join(missing)}"] if missing else []


def _methods(cls: type) -> Iterator[tuple[str, Callable[..., Any]]]:
    """The public methods defined in the class body (properties and inherited methods left out)."""
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(value, staticmethod | classmethod):
            value = value.__func__
        if inspect.isfunction(value):
            yield name, value


def checked_modules() -> list[str]:
    """The docs build's public modules less the pending modules."""
    return [m for m in public_modules() if m not in PENDING]


def module_problems(module: str) -> list[str]:
    """Every problem of the public functions, classes and methods defined in ``module`` (names in ``__all__``)."""
    mod = importlib.import_module(module)
    problems = []
    for name in mod.__all__:
        obj = getattr(mod, name)
        if getattr(obj, "__module__", None) != module:  # re-exported: checked where it is defined
            continue
        obj = getattr(obj, "py_func", obj)  # a numba-jitted function: its Python function
        if inspect.isfunction(obj):
            problems += [f"{module}.{name}: {p}" for p in function_problems(obj)]
        elif inspect.isclass(obj):
            problems += [f"{module}.{name}: {p}" for p in class_problems(obj)]
            for meth_name, meth in _methods(obj):
                problems += [f"{module}.{name}.{meth_name}: {p}" for p in function_problems(meth)]
    return problems


@pytest.mark.parametrize("module", checked_modules())
def test_every_public_function_and_class_has_its_numpydoc_sections(module: str) -> None:
    problems = module_problems(module)
    assert not problems, "\n".join(problems)


def test_the_pending_modules_are_modules_of_the_api_reference() -> None:
    modules = set(public_modules())
    assert PENDING <= modules, sorted(PENDING - modules)


def test_the_checker_finds_a_missing_section() -> None:
    def documented(T: float, n: int = 1) -> float:
        """Summary.

        Parameters
        ----------
        T : float
            Sample time [s].
        n : int
            Count.

        Returns
        -------
        float
            The product [s].
        """
        return T * n

    def undocumented(T: float, n: int = 1) -> float:
        """Summary.

        Parameters
        ----------
        T : float
            Sample time [s].
        """
        return T * n

    assert function_problems(documented) == []
    assert function_problems(undocumented) == ["Parameters does not name n", "no Returns (or Yields) section"]


def test_the_checker_finds_an_enumeration_member_left_unnamed() -> None:
    class Column(enum.IntEnum):
        """Summary.

        Attributes
        ----------
        A : int
            The first column.
        """

        A = 0
        B = 1

    assert class_problems(Column) == ["Parameters/Attributes does not name B"]
