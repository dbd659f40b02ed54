"""Choosing between a model's numpy reference and its optional numba kernels (the ``fast`` extra).

Shared by the models that have compiled kernels (the wrist simulator, the notched tube's
statics): ``engine="auto"`` is numba when it is importable, else numpy; ``"numba"`` without numba
is an ``ImportError`` naming the extra. Pure Python: no gymnasium, no numba import here.
"""

from __future__ import annotations

import importlib
import importlib.util
import numbers
from types import ModuleType

__all__ = ["ENGINES", "resolve_engine", "load_kernels", "check_threads", "parallel_chunks", "MIN_CHUNK_ROWS"]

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


#: the fewest rows a chunk of a threaded kernel call gets (below, a parallel launch, ~10 µs, costs
#: more than the rows' work shared)
MIN_CHUNK_ROWS = 128


def check_threads(threads: object, engine: str, what: str) -> int:
    """``threads`` (how many of numba's threads a batched kernel may use) as an int ≥ 1, or a
    ``ValueError``/``TypeError`` naming it; more than 1 needs the numba engine."""
    if isinstance(threads, bool) or not isinstance(threads, numbers.Integral):  # numpy integers are Integral
        raise TypeError(f"{what}: threads must be an integer >= 1, got {threads!r}")
    threads = int(threads)
    if threads < 1:
        raise ValueError(f"{what}: threads must be an integer >= 1, got {threads}")
    if threads > 1 and engine != "numba":
        raise ValueError(f"{what}: threads={threads} needs engine='numba' (the numpy engine runs on one thread)")
    return threads


def parallel_chunks(rows: int, threads: int) -> int:
    """How many contiguous chunks a compiled kernel splits ``rows`` independent rows into, one per
    thread: at most ``threads``, each of at least :data:`MIN_CHUNK_ROWS` rows; 1 means "run on
    the calling thread". The threads are numba's pool (``NUMBA_NUM_THREADS``, default the CPU
    count): chunks beyond it queue on it. The rows are independent, so every split gives the
    same bits."""
    if threads <= 1 or rows < 2 * MIN_CHUNK_ROWS:
        return 1
    return max(1, min(int(threads), rows // MIN_CHUNK_ROWS))
