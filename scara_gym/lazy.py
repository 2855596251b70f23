"""Package faces that import a submodule on the first use of one of its names (PEP 562), so that importing a
package, or a light leaf of it, does not load what its heavy modules load."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping


def lazy_exports(package: str, where: Mapping[str, str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The module-level ``__getattr__`` and ``__dir__`` of a lazy package face.

    Parameters
    ----------
    package : str
        The face's ``__name__``.
    where : Mapping of str to str
        Each public name to ``"module"`` or ``"module:attribute"`` (a leading ``.`` is relative to ``package``;
        the attribute defaults to the name itself: ``"scara_gym.kernel:JOINT_SETS"`` keeps a former name working).

    Returns
    -------
    getattr : callable
        ``__getattr__(name)``: imports the name's module, keeps the value in the face's namespace, returns it.
    dir : callable
        ``__dir__()``: the face's namespace and the lazy names.

    Raises
    ------
    AttributeError
        From ``getattr``, for a name ``where`` does not hold (as Python's own lookup would).
    """

    def __getattr__(name: str) -> object:
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module, _, attr = where[name].partition(":")
        value = getattr(importlib.import_module(module, package if module.startswith(".") else None), attr or name)
        vars(sys.modules[package])[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *where})

    return __getattr__, __dir__


__all__ = ["lazy_exports"]
