"""The base class every cj_envs environment derives from.

It owns what is the same in every env, so each env module holds only its task:

* the params (``params=`` kwarg, default the model's nominal params) and the backend
  (``backend=`` name, ``backend_kwargs=``), created through :func:`cj_envs.backends.make_backend`;
* domain randomization (``randomization=`` preset name or spec dict): at every reset the spec is
  drawn from ``self.np_random``, the params are replaced, the backend is given them and the draw
  is returned for ``info["randomized"]`` (see :mod:`cj_envs.randomization`);
* the matplotlib canvas of ``render_mode="rgb_array"`` (dropped when pickled), and
  ``render_mode="human"``: MuJoCo's interactive viewer on a mujoco backend, the ``rgb_array``
  frames in a matplotlib window on the others, where a display exists
  (:mod:`cj_envs.backends._mujoco_viewer`; ``render()`` shows the current state and returns
  None; a ``NoDisplayError`` naming what is missing when the env is made);
* the evaluation protocol (:class:`cj_envs.evaluation.EvalProtocol`) and the per-episode
  metrics the leaderboard stores (:meth:`episode_metrics`).

Subclasses set ``system``, ``params_class``, ``config_name`` and ``eval_protocol``, call
``super().__init__(...)`` first, and call :meth:`_begin_episode` at the top of ``reset`` after
``super().reset(seed=seed)``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from cj_envs.backends import Backend, make_backend
from cj_envs.evaluation import EvalProtocol
from cj_envs.randomization import Randomizer
from cj_envs.rendering import Canvas

__all__ = ["CJEnv", "checked_number"]


class CJEnv(gym.Env):
    """Common machinery of the cj_envs environments (not registered itself)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": 25}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Every env class that draws ``"rgb_array"`` frames also lists ``"human"`` (so that
        ``gym.make(..., render_mode="human")`` reaches it): MuJoCo's viewer on a mujoco backend, a
        matplotlib window of the frames on the others, where a display exists. An instance that
        cannot show it drops it from its own ``metadata`` and refuses it, naming why, when asked."""
        super().__init_subclass__(**kwargs)
        modes = list(cls.metadata.get("render_modes", []))
        if "rgb_array" in modes and "human" not in modes:
            cls.metadata = {**cls.metadata, "render_modes": [*modes, "human"]}

    #: backend system name (``cj_envs.backends``), e.g. ``"wrist"``
    system: ClassVar[str]
    #: the model's frozen params dataclass
    params_class: ClassVar[type]
    #: stem of this env's files in configs/ (``configs/randomization/<config_name>.yml``)
    config_name: ClassVar[str]
    #: how the leaderboard evaluates agents on this env
    eval_protocol: ClassVar[EvalProtocol]
    #: True when every step's info has ``is_success`` (SB3's Monitor then logs the success rate)
    reports_success: ClassVar[bool] = False
    #: the info key of the task's distance to its goal (reset and step infos), which reward
    #: shaping uses for dense rewards and the potential Φ = −distance
    shaping_distance_key: ClassVar[str | None] = None
    #: info keys of boolean safety events (``yield_exceeded``, ``solver_failed``, …)
    safety_flags: ClassVar[tuple[str, ...]] = ()

    def __init__(
        self,
        *,
        params: Any = None,
        backend: str = "analytic",
        backend_kwargs: Mapping[str, Any] | None = None,
        randomization: str | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if params is None:
            params = self.params_class()
        elif not isinstance(params, self.params_class):
            raise TypeError(f"params must be a {self.params_class.__name__}, got {type(params).__name__}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            modes = self.metadata["render_modes"]
            raise ValueError(f"render_mode={render_mode!r} is not supported; use one of {modes}")
        self.render_mode = render_mode
        self.nominal_params = params
        self.params = params
        self.randomizer = Randomizer.from_arg(randomization, params, self.config_name)
        self.backend_name = backend
        self.backend: Backend = make_backend(self.system, backend, params, **dict(backend_kwargs or {}))
        check = getattr(self.backend, "check_params", None)  # optional: params a backend cannot simulate
        if callable(check):
            check(params)
            self.randomizer.check_with(check, f"backend {backend!r}")
        self._canvas: Canvas | None = None
        self._viewer: Any = None
        from cj_envs.backends._mujoco_viewer import human_available  # imports no mujoco

        if "human" in self.metadata["render_modes"] and not human_available(self.backend):
            # this instance lists only what it can show (Gymnasium's checker renders every listed mode)
            self.metadata = {**self.metadata,
                             "render_modes": [m for m in self.metadata["render_modes"] if m != "human"]}
        if render_mode == "human":  # a clear error, naming what is missing, when no window can open
            self._viewer = self._human_view()

    # --- episode start ------------------------------------------------------------------
    def _begin_episode(self) -> dict[str, Any]:
        """Draw the randomized params for this episode; returns ``{name: value}`` of the draw."""
        if not self.randomizer.active:
            return {}
        params, draw = self.randomizer.sample(self.np_random)
        self.params = params
        self.backend.set_params(params)
        return draw

    # --- evaluation ---------------------------------------------------------------------
    def episode_metrics(self, infos: Sequence[Mapping[str, Any]]) -> dict[str, float]:
        """Metrics of one finished episode from its step infos (the leaderboard's columns).

        The default reports ``is_success`` of the last step when the env defines it.
        """
        if infos and "is_success" in infos[-1]:
            return {"success": float(bool(infos[-1]["is_success"]))}
        return {}

    # --- rendering ----------------------------------------------------------------------
    def _get_canvas(self, *, projection: str | None = None, size: tuple[int, int] = (480, 480)) -> Canvas:
        if self._canvas is None:
            self._canvas = Canvas(*size, projection=projection)
        return self._canvas

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; make the env with render_mode='rgb_array'"
            )
            return None
        if self.render_mode == "human":  # the scene posed as for a frame (targets), then shown
            if self._viewer is None:  # unpickled: the window is opened again
                self._viewer = self._human_view()
            self._viewer.show(self._render_frame())
            return None
        return self._render_frame()

    def _human_view(self) -> Any:
        from cj_envs.backends._mujoco_viewer import human_view

        def title() -> str:  # asked when the window opens: gym.make sets the spec after __init__
            spec = getattr(self, "spec", None)
            return spec.id if spec is not None else type(self).__name__

        return human_view(self.backend, self.backend_name, title=title, fps=self.metadata.get("render_fps", 25))

    def _render_frame(self) -> np.ndarray:
        raise NotImplementedError

    def close(self) -> None:
        self._canvas = None
        if getattr(self, "_viewer", None) is not None:
            self._viewer.close()
        super().close()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_canvas"] = None  # matplotlib figures are remade on the next render
        state["_viewer"] = None  # a window does not pickle
        return state


def checked_number(name: str, value: Any, *, low: float = -math.inf, high: float = math.inf,
                   low_open: bool = False, integer: bool = False) -> Any:
    """Env kwarg ``name`` as a float (an int with ``integer``): a real number (an integral one with
    ``integer``; not a bool), finite, within its bounds; else a ``TypeError`` or ``ValueError``
    naming it. The envs check every numeric kwarg with it when they are made."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral if integer else numbers.Real):
        raise TypeError(f"{name} must be {'an integer' if integer else 'a number'}, got {value!r} "
                        f"({type(value).__name__})")
    v = int(value) if integer else float(value)
    if not (math.isfinite(v) and (v > low if low_open else v >= low) and v <= high):
        bound = (f"{'>' if low_open else '>='} {low:g}" if high == math.inf
                 else f"in {'(' if low_open else '['}{low:g}, {high:g}]")
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")
    return v
