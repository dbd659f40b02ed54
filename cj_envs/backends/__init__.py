"""Physics backends: the one small protocol every env delegates its physics to.

An env owns the task (goal sampling, observation, reward, termination); a backend owns the
physics of one *system* ("wrist", "hybrid_arm", "lattice", "helical", "notched_tube") and
answers named questions about it (``wire_positions()``, ``tip_position()``), dm_control style.
Backends are picked by name through the env's ``backend=`` kwarg:

* ``"analytic"`` — the pure-numpy models of :mod:`cj_envs.models`;
* ``"mujoco"``   — MJCF generated from the same params (a later issue);
* ``"learned"``  — a learned estimator standing in for the model (:mod:`cj_envs.backends.learned`;
  the hybrid arm and the notched tube).

Every backend implements :class:`Backend`; each system adds its own named queries in its own
protocol (e.g. :class:`cj_envs.backends.wrist.WristBackend`). Factories are registered as
``"module:attr"`` strings, so optional dependencies (mujoco, torch) are imported only when that
backend is asked for.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

__all__ = ["Backend", "register_backend", "make_backend", "available_backends", "BackendError"]


class BackendError(RuntimeError):
    """A backend could not be created (unknown name, missing optional dependency)."""


@runtime_checkable
class Backend(Protocol):
    """What every backend offers, whatever its system.

    ``params`` is the frozen params dataclass of the system's model; ``set_params`` swaps it
    (domain randomization does this at reset) and must not change array shapes or spaces.
    ``reset`` puts the physics in a defined initial state from keyword arguments that the
    system's protocol documents; ``step`` advances it by one control step with a command in
    physical units (the env scales its Box(-1, 1) action first). A backend that cannot simulate
    part of a params class's range may add ``check_params(params)`` (raising ``ValueError``): the
    env calls it on its params and on the corners of its randomization when it is made.
    """

    system: str
    name: str

    @property
    def params(self) -> Any: ...

    def set_params(self, params: Any) -> None: ...

    def reset(self, **initial_state: Any) -> None: ...

    def step(self, command: Any) -> None: ...


_REGISTRY: dict[tuple[str, str], str | Callable[..., Backend]] = {}
_REQUIRES: dict[tuple[str, str], str] = {}

# The built-in backends, as import strings so nothing heavy loads before it is asked for.
# One line per (system, name); the optional extra it needs, if any, last.
_BUILTIN: list[tuple[str, str, str, str | None]] = [
    ("wrist", "analytic", "cj_envs.backends.wrist:AnalyticWristBackend", None),
    ("lattice", "analytic", "cj_envs.backends.lattice:AnalyticLatticeBackend", None),
    ("notched_tube", "analytic", "cj_envs.backends.notched_tube:AnalyticNotchedTubeBackend", None),
    ("hybrid_arm", "analytic", "cj_envs.backends.hybrid_arm:AnalyticHybridArmBackend", None),
    ("helical", "analytic", "cj_envs.backends.helical:AnalyticHelicalBackend", None),
    ("helical_series", "analytic", "cj_envs.backends.helical:AnalyticHelicalSeriesBackend", None),
    ("helical", "mujoco", "cj_envs.backends.mujoco_helical:MujocoHelicalBackend", "mujoco"),
    ("helical_series", "mujoco", "cj_envs.backends.mujoco_helical:MujocoHelicalSeriesBackend", "mujoco"),
    ("hybrid_arm", "learned", "cj_envs.backends.learned:LearnedHybridArmBackend", "learn"),
    ("notched_tube", "learned", "cj_envs.backends.learned:LearnedNotchedTubeBackend", "learn"),
    ("helical", "learned", "cj_envs.backends.learned:LearnedHelicalBackend", "learn"),
    ("helical_series", "learned", "cj_envs.backends.learned:LearnedHelicalSeriesBackend", "learn"),
    ("wrist", "mujoco", "cj_envs.backends.mujoco_wrist:MujocoWristBackend", "mujoco"),
    ("lattice", "mujoco", "cj_envs.backends.mujoco_lattice:MujocoLatticeBackend", "mujoco"),
    ("notched_tube", "mujoco", "cj_envs.backends.mujoco_notched_tube:MujocoNotchedTubeBackend", "mujoco"),
    ("hybrid_arm", "mujoco", "cj_envs.backends.mujoco_hybrid_arm:MujocoHybridArmBackend", "mujoco"),
]


def register_backend(
    system: str, name: str, factory: str | Callable[..., Backend], *, requires: str | None = None
) -> None:
    """Register ``factory`` (a callable or ``"module:attr"``) as backend ``name`` of ``system``.

    ``requires`` names the pip extra that provides its optional dependency (for the error
    message when it is missing), e.g. ``"mujoco"``.
    """
    _REGISTRY[(system, name)] = factory
    if requires:
        _REQUIRES[(system, name)] = requires


def available_backends(system: str) -> list[str]:
    """Names of the backends registered for ``system``."""
    return sorted(n for s, n in _REGISTRY if s == system)


for _system, _name, _factory, _extra in _BUILTIN:
    register_backend(_system, _name, _factory, requires=_extra)


def make_backend(system: str, name: str, params: Any, **kwargs: Any) -> Backend:
    """Create backend ``name`` of ``system`` with ``params`` (and backend-specific kwargs)."""
    key = (system, name)
    if key not in _REGISTRY:
        known = ", ".join(repr(n) for n in available_backends(system)) or "none"
        raise ValueError(f"unknown backend {name!r} for system {system!r}; available: {known}")
    factory = _REGISTRY[key]
    if isinstance(factory, str):
        module_name, _, attr = factory.partition(":")
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            extra = _REQUIRES.get(key)
            hint = f"; install it with `pip install cj_envs[{extra}]`" if extra else ""
            raise BackendError(f"backend {name!r} of {system!r} needs {exc.name!r}{hint}") from exc
        factory = getattr(module, attr)
    return factory(params, **kwargs)
