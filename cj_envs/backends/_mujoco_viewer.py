"""``render_mode="human"`` for the mujoco backends: MuJoCo's own interactive viewer.

:class:`HumanViewer` opens ``mujoco.viewer.launch_passive`` on a backend's ``model`` and
``data`` (every mujoco backend has both) and shows the current state at each
:meth:`HumanViewer.show` (the env's ``render()``). The window is the user's: mouse to orbit,
double-click to select, the usual MuJoCo keys; the simulation is not paused or stepped by it.
When a backend rebuilds its model (domain randomization of geometry at a reset), the viewer is
reopened on the new one. Closing the window ends the display; the next ``render()`` reopens it.

There must be a display: on Linux an X11 ``DISPLAY`` or a Wayland ``WAYLAND_DISPLAY``, and
MuJoCo's GL through GLFW (``MUJOCO_GL`` unset or ``glfw``; ``egl`` and ``osmesa`` are offscreen
only). Without one, :func:`require_display` raises :class:`NoDisplayError` naming what is
missing when the env is made, and ``render_mode="rgb_array"`` is the way to get pictures
(``MUJOCO_GL=egl`` works offscreen without a GPU). On macOS ``launch_passive`` needs the
program to be run by ``mjpython`` (MuJoCo's rule), which MuJoCo itself reports.

Backends without a MuJoCo model (the analytic ones) show the env's ``rgb_array`` frames in a
matplotlib window instead (:class:`cj_envs.rendering.FrameWindow`); :func:`human_view` picks
one of the two for a backend.
"""

from __future__ import annotations

import os
import sys
from typing import Any

__all__ = ["NoDisplayError", "display_problem", "require_display", "human_available", "human_view", "HumanViewer",
           "MujocoFrames"]


class NoDisplayError(RuntimeError):
    """``render_mode="human"`` asked for where no display can show MuJoCo's viewer."""


def display_problem(environ: dict[str, str] | None = None, platform: str | None = None) -> str | None:
    """Why MuJoCo's viewer cannot open here (a sentence), or ``None`` when it can try.
    ``environ``/``platform`` default to this process's (``os.environ``, ``sys.platform``)."""
    env = os.environ if environ is None else environ
    plat = sys.platform if platform is None else platform
    gl = env.get("MUJOCO_GL", "").strip().lower()
    if gl and gl != "glfw":
        return (f"MUJOCO_GL={env.get('MUJOCO_GL')!r} selects an offscreen GL; MuJoCo's viewer needs a window "
                "(unset MUJOCO_GL or set MUJOCO_GL=glfw)")
    if plat.startswith("linux") and not env.get("DISPLAY") and not env.get("WAYLAND_DISPLAY"):
        return "no display: neither DISPLAY (X11) nor WAYLAND_DISPLAY (Wayland) is set"
    return None


def require_display(environ: dict[str, str] | None = None, platform: str | None = None) -> None:
    """Raise :class:`NoDisplayError` naming the missing display (see :func:`display_problem`)."""
    problem = display_problem(environ, platform)
    if problem is not None:
        raise NoDisplayError(
            f"render_mode='human' opens MuJoCo's interactive viewer, which needs a display: {problem}. "
            "Use render_mode='rgb_array' for pictures without one (MUJOCO_GL=egl renders offscreen)."
        )


def _has_mujoco_model(backend: Any) -> bool:
    return hasattr(type(backend), "model") and hasattr(type(backend), "data")


def human_available(backend: Any) -> bool:
    """Whether ``render_mode="human"`` can show ``backend`` here: MuJoCo's viewer for a mujoco
    backend, a matplotlib window of the frames for the others (each needs a display)."""
    if _has_mujoco_model(backend):
        return display_problem() is None
    from cj_envs.rendering import window_problem

    return window_problem() is None


def human_view(backend: Any, backend_name: str, *, title: Any = "cj_envs", fps: float = 25.0) -> Any:
    """The ``render_mode="human"`` view of ``backend``: :class:`HumanViewer` on a mujoco backend,
    else a :class:`cj_envs.rendering.FrameWindow` of the env's frames. Either raises
    :class:`NoDisplayError` naming what is missing before a window opens. Both have
    ``show(frame)`` (the env's ``rgb_array`` frame; MuJoCo's viewer draws the state itself) and
    ``close()``."""
    if _has_mujoco_model(backend):
        return HumanViewer(backend, backend_name)
    from cj_envs.rendering import FrameWindow

    return FrameWindow(title=title, fps=fps)


class HumanViewer:
    """MuJoCo's passive viewer on ``backend.model`` / ``backend.data`` (see the module docstring).

    Raises ``ValueError`` when the backend has no MuJoCo model (the analytic backends) and
    :class:`NoDisplayError` when there is no display, both before any window is opened.
    """

    def __init__(self, backend: Any, backend_name: str = "mujoco") -> None:
        if not _has_mujoco_model(backend):
            raise ValueError(
                f"render_mode='human' is MuJoCo's viewer: it needs backend='mujoco' (backend {backend_name!r} "
                "has no MuJoCo model); use render_mode='rgb_array' with this backend"
            )
        require_display()
        self._backend = backend
        self._handle: Any = None
        self._model: Any = None

    def show(self, frame: Any = None) -> None:
        """Show the backend's current state (open the window on first use, or again after the
        window was closed or the model rebuilt); ``frame`` (the env's offscreen frame) is not needed."""
        model, data = self._backend.model, self._backend.data
        if self._handle is not None and (self._model is not model or not self._handle.is_running()):
            self.close()
        if self._handle is None:
            import mujoco.viewer

            self._handle = mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)
            self._model = model
        with self._handle.lock():
            self._handle.sync()

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
        self._handle = None
        self._model = None


class MujocoFrames:
    """The ``rgb_array`` pictures of the mujoco backends: one ``mujoco.Renderer`` (offscreen:
    ``MUJOCO_GL=egl`` where there is no display) kept for a model and picture size, made again when
    either changes. It pickles empty (a GL context does not pickle); the next :meth:`draw` makes
    its renderer again."""

    def __init__(self) -> None:
        self._renderer: Any = None
        self.model: Any = None
        self._size: tuple[int, int] | None = None

    def draw(self, model: Any, data: Any, camera: str, width: int, height: int) -> Any:
        """The picture (height, width, 3) uint8 of ``data`` (posed: its kinematics computed) seen
        from ``camera``."""
        if self._renderer is None or self.model is not model or self._size != (width, height):
            import mujoco

            self.close()
            self._renderer = mujoco.Renderer(model, height=height, width=width)
            self.model, self._size = model, (width, height)
        self._renderer.update_scene(data, camera=camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
        self._renderer = None
        self.model = None
        self._size = None

    def __getstate__(self) -> dict[str, Any]:
        return {}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__()
