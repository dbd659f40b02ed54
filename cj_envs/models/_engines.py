"""Choosing between a model's numpy reference and its optional numba kernels (the ``fast`` extra).

Shared by the models that have compiled kernels (the wrist simulator, the notched tube's
statics): ``engine="auto"`` is numba when it is importable, else numpy; ``"numba"`` without numba
is an ``ImportError`` naming the extra. Pure Python: no gymnasium, no numba import here.
"""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

__all__ = ["ENGINES", "resolve_engine", "load_kernels"]

#: the values of a model's ``engine`` argument
ENGINES = ("auto", "numpy", "numba")


def resolve_engine(engine: str) -> str:
    """``"numpy"`` or ``"numba"`` for an ``engine`` argument (``"auto"``: numba when importable)."""
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; expected one of {ENGINES}")
    if engine == "auto":
        return "numba" if importlib.util.find_spec("numba") is not None else "numpy"
    return engine


def load_kernels(module: str, what: str) -> ModuleType:
    """The compiled kernels ``module`` (importing it imports numba; its first use in a process
    loads the cached machine code, or compiles it once). ``what`` names the model in the error
    raised when numba is missing."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        if exc.name not in ("numba", "llvmlite"):
            raise
        raise ImportError(
            f"{what}'s engine='numba' needs numba, which is not installed: "
            "pip install 'cj_envs[fast]' (or use engine='numpy' / 'auto')", name=exc.name
        ) from exc
