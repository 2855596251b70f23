"""The optional dependencies of the ``scara`` commands: the extra installing each, the message when one is missing."""

from __future__ import annotations

EXTRAS = {
    "optuna": "tuning",
    "sqlalchemy": "tuning",
    "cmaes": "tuning",
    "tqdm": "tuning",
    "rich": "tuning",
    "stable_baselines3": "rl",
    "torch": "rl",
    "tensorboard": "rl",
    "pandas": "rl",
    "yaml": "rl",
    "onnx": "rl",
    "onnxruntime": "rl",
    "onnxscript": "rl",
}
"""Top-level module of an optional dependency -> the extra of pyproject.toml that installs it."""

EXTRA_MODULES = {extra: tuple(m for m, e in EXTRAS.items() if e == extra) for extra in dict.fromkeys(EXTRAS.values())}
"""Extra -> the top-level modules it installs (the inverse of :data:`EXTRAS`)."""
CPU_TORCH = "pip install torch --index-url https://download.pytorch.org/whl/cpu"
"""Installs PyTorch's CPU build (the plain ``pip install torch`` on Linux pulls CUDA and its nvidia packages)."""


def missing_extra(exc: ModuleNotFoundError) -> str | None:
    """The one-line 'install the extra' message for a missing optional dependency (None if not optional).

    It names the extra and the module that is missing (torch may be missing under an installed
    stable_baselines3); for the rl extra it says how to get PyTorch's CPU build first.

    Parameters
    ----------
    exc : ModuleNotFoundError
        The import error.

    Returns
    -------
    str or None
        The message, or None when the missing module is not an optional dependency.
    """
    top = (exc.name or "").split(".")[0]
    extra = EXTRAS.get(top)
    if extra is None:
        return None
    msg = (
        f"this command needs {top}, which is not installed (part of the {extra} extra: "
        f'{", ".join(EXTRA_MODULES[extra])}): pip install "scara-gym[{extra}]"'
    )
    if extra == "rl":
        msg += f" (for the CPU-only PyTorch, without the CUDA packages, first: {CPU_TORCH})"
    return msg


__all__ = [
    "CPU_TORCH",
    "EXTRAS",
    "EXTRA_MODULES",
    "missing_extra",
]
