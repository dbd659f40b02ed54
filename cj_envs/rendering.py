"""Offscreen matplotlib drawing for ``render_mode="rgb_array"`` (no pyplot, no global state), and
the window of ``render_mode="human"`` on backends without a MuJoCo model (:class:`FrameWindow`).

Each env keeps one :class:`Canvas`; the figure is made once. Two ways to draw on it:

* **redraw** (:meth:`Canvas.to_rgb`): the env clears and redraws its axes every frame
  (``canvas.ax.cla()``, then plot). Simple; a 3D frame costs 70-250 ms, most of it the axes,
  panes, grid and tick labels, drawn again each time.
* **scene** (:meth:`Canvas.frame`): the env makes its artists once, on the first frame
  (:meth:`Canvas.animate` registers those that change: the manipulator, the target, the trail,
  the texts), and afterwards only updates their data. The figure is drawn once without the
  animated artists and kept as a background bitmap; a frame restores that bitmap and draws the
  animated artists over it (matplotlib's blitting). Axes limits, ticks and legends belong to the
  background and so must not change between frames; :meth:`Canvas.invalidate` redraws it when
  they do (e.g. a time axis that grows). A 3D frame then costs a few milliseconds.

Text is the dear part of a frame (matplotlib renders it glyph by glyph, ~0.1 ms a character):
:class:`TextFields` draws a caption's fixed words with the background and only its numbers each
frame.

A 3D artist that changes should be a line (``ax.plot``, with markers for points): a
``Line3D`` projects itself when drawn, while 3D collections (``scatter``) are projected by the
axes' own ``draw`` and would not move. The canvas, its artists and its background are not pickled
(envs drop the canvas in ``__getstate__`` and make it again on the next render).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["Canvas", "TextFields", "FrameWindow", "window_problem", "constant_curvature_arc", "set_line_3d"]

# matplotlib backends that draw to files or memory, never to a window
_NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}


def window_problem(environ: Mapping[str, str] | None = None, platform: str | None = None,
                   mpl_backend: str | None = None) -> str | None:
    """Why :class:`FrameWindow` cannot open a window here (a sentence), or ``None`` when it can try.

    It needs a display (on Linux ``DISPLAY`` or ``WAYLAND_DISPLAY``) and an interactive matplotlib
    backend (``MPLBACKEND=Agg``, or no GUI toolkit installed, leaves matplotlib offscreen).
    ``environ``/``platform``/``mpl_backend`` default to this process's.
    """
    import os
    import sys

    env = os.environ if environ is None else environ
    plat = sys.platform if platform is None else platform
    if plat.startswith("linux") and not env.get("DISPLAY") and not env.get("WAYLAND_DISPLAY"):
        return "no display: neither DISPLAY (X11) nor WAYLAND_DISPLAY (Wayland) is set"
    if mpl_backend is None:
        import matplotlib

        mpl_backend = matplotlib.get_backend()
    if mpl_backend.lower() in _NON_INTERACTIVE or mpl_backend.startswith("module://matplotlib_inline"):
        return (f"matplotlib's backend {mpl_backend!r} draws offscreen (set MPLBACKEND to an interactive one, "
                "e.g. TkAgg or QtAgg, with its toolkit installed)")
    return None


class FrameWindow:
    """``render_mode="human"`` for backends without a MuJoCo model: the env's ``rgb_array`` frame in
    a matplotlib window, redrawn at each ``show(frame)`` and paced at ``fps`` (``plt.pause``).

    Raises :class:`cj_envs.backends._mujoco_viewer.NoDisplayError` naming what is missing (see
    :func:`window_problem`) before any window is opened. Closing the window ends the display; the
    next ``show`` opens it again.
    """

    def __init__(self, title: str | Callable[[], str] = "cj_envs", fps: float = 25.0) -> None:
        from cj_envs.backends._mujoco_viewer import NoDisplayError

        problem = window_problem()
        if problem is not None:
            raise NoDisplayError(
                f"render_mode='human' shows the env's frames in a matplotlib window, which needs one: {problem}. "
                "Use render_mode='rgb_array' for pictures without a display."
            )
        self._title = title
        self.fps = float(fps) if fps and fps > 0 else 25.0
        self._figure: Any = None
        self._image: Any = None

    @property
    def title(self) -> str:
        """The window's title (``title`` given as a callable is asked when the window opens: an env's
        ``spec`` is set only after it is made)."""
        return str(self._title() if callable(self._title) else self._title)

    def show(self, frame: np.ndarray) -> None:
        """Show ``frame`` (H × W × 3 uint8), opening the window on first use or after it closed."""
        import matplotlib.pyplot as plt

        if self._figure is None or not plt.fignum_exists(self._figure.number):
            self._figure = plt.figure(self.title, figsize=(frame.shape[1] / 100, frame.shape[0] / 100), dpi=100)
            ax = self._figure.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
            plt.show(block=False)
        else:
            self._image.set_data(frame)
        plt.pause(1.0 / self.fps)  # draws the window and runs its event loop for one frame's time

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
        self._figure = None
        self._image = None


class Canvas:
    """A matplotlib figure on an Agg canvas, ``width`` × ``height`` pixels, with one axes
    (``ax``, filling the figure as ``add_subplot(1, 1, 1)`` does); more with :meth:`add_axes`."""

    def __init__(self, width: int = 480, height: int = 480, *, projection: str | None = None, dpi: int = 80):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.figure = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        self._agg = FigureCanvasAgg(self.figure)
        self.ax = self.figure.add_subplot(1, 1, 1, projection=projection)
        #: the scene's changing artists by name (empty until the env has made its scene)
        self.artists: dict[str, Any] = {}
        #: further axes by name (:meth:`add_axes`)
        self.axes: dict[str, Any] = {}
        #: captions by name (:class:`TextFields`)
        self.texts: dict[str, TextFields] = {}
        self._background: Any = None

    @property
    def has_scene(self) -> bool:
        """True once artists were registered with :meth:`animate` (the scene is made)."""
        return bool(self.artists)

    def add_axes(self, name: str, rect: Sequence[float], *, projection: str | None = None) -> Any:
        """A further axes at ``rect`` = (left, bottom, width, height) in figure fractions, kept
        as ``axes[name]``."""
        if name in self.axes:
            raise ValueError(f"an axes named {name!r} exists")
        self._background = None
        self.axes[name] = self.figure.add_axes(rect, projection=projection)
        return self.axes[name]

    def animate(self, name: str, artist: Any) -> Any:
        """Register ``artist`` as changing from frame to frame (drawn over the background by
        :meth:`frame`, in registration order); returns it. ``name`` is its key in :attr:`artists`."""
        if name in self.artists:
            raise ValueError(f"an artist named {name!r} is already registered")
        artist.set_animated(True)
        self.artists[name] = artist
        return artist

    def invalidate(self) -> None:
        """Draw the background again on the next :meth:`frame` (limits, ticks or legends changed)."""
        self._background = None

    def frame(self) -> np.ndarray:
        """The scene as an (height, width, 3) uint8 array: the kept background with the animated
        artists drawn over it in their current state."""
        agg = self._agg
        if self._background is None:
            agg.draw()  # everything but the animated artists, which matplotlib leaves out of a full draw
            self._background = agg.copy_from_bbox(self.figure.bbox)
        else:
            agg.restore_region(self._background)
        renderer = agg.get_renderer()
        for artist in self.artists.values():
            if artist.get_visible():
                artist.draw(renderer)
        return np.asarray(agg.buffer_rgba())[..., :3].copy()

    def to_rgb(self) -> np.ndarray:
        """The current drawing (a full draw) as an (height, width, 3) uint8 array."""
        self._agg.draw()
        self._background = None  # a redraw may have changed what a kept background shows
        return np.asarray(self._agg.buffer_rgba())[..., :3].copy()


class TextFields:
    """Lines of monospaced text on a :class:`Canvas` whose fixed words are part of the background
    and whose fields are drawn each frame (see the module docstring on the cost of text).

    ``template`` is a format string whose fields all give a width, e.g.
    ``"step {step:3d}: error {err:6.2f} mm\\nforce {f:5.1f} N"``; each field is its own small
    animated text at its column, so a value wider than its field runs into the words after it.
    ``x``, ``y``: the anchor in figure fractions, at the top of the first line; ``ha``: how the
    block sits on it (``"center"`` or ``"left"``).
    """

    def __init__(self, canvas: Canvas, name: str, template: str, *, x: float = 0.5, y: float = 0.985,
                 fontsize: float = 10.0, ha: str = "center", color: str = "black") -> None:
        import re
        from string import Formatter

        from matplotlib.font_manager import FontProperties
        from matplotlib.transforms import offset_copy

        if ha not in ("center", "left"):
            raise ValueError(f"ha must be 'center' or 'left', got {ha!r}")
        if name in canvas.texts:
            raise ValueError(f"a caption named {name!r} exists")
        fig = canvas.figure
        prop = FontProperties(family="monospace", size=fontsize)
        probe = "0" * 20
        width_px = canvas._agg.get_renderer().get_text_width_height_descent(probe, prop, ismath=False)[0]
        char_pt = width_px / len(probe) * 72.0 / fig.dpi  # monospaced: every character this wide
        line_pt = 1.3 * fontsize
        lines = []
        for line in template.split("\n"):
            fixed, fields, col = [], [], 0
            for literal, field, spec, conversion in Formatter().parse(line):
                fixed.append(literal)
                col += len(literal)
                if field is None:
                    continue
                width = re.match(r"^(?:.?[<>=^])?[-+ ]?[z#]?0?(\d*)", spec or "").group(1)
                if not width or conversion:
                    raise ValueError(f"field {{{field}}} of {template!r} needs a width in its format, e.g. "
                                     f"{{{field}:6.2f}} (and no !conversion)")
                fields.append((field, spec, col))
                fixed.append(" " * int(width))
                col += int(width)
            lines.append(("".join(fixed), fields))
        left = -0.5 * max(len(fixed) for fixed, _ in lines) * char_pt if ha == "center" else 0.0
        self._fields: list[tuple[Any, str, str]] = []
        for i, (fixed, fields) in enumerate(lines):
            # baselines, not tops, line the pieces up: a top depends on the glyphs of each piece
            def at(col: int, i: int = i) -> Any:
                return offset_copy(fig.transFigure, fig=fig, x=left + col * char_pt,
                                   y=-(i + 1) * line_pt + 0.25 * fontsize, units="points")

            fig.text(x, y, fixed, transform=at(0), fontproperties=prop, va="baseline", ha="left", color=color)
            for field, spec, col in fields:
                text = fig.text(x, y, "", transform=at(col), fontproperties=prop, va="baseline", ha="left",
                                color=color)
                self._fields.append((canvas.animate(f"{name}[{len(self._fields)}].{field}", text), field, spec))
        canvas.texts[name] = self
        canvas.invalidate()

    @property
    def names(self) -> set[str]:
        """The template's field names."""
        return {field for _, field, _ in self._fields}

    def set(self, **values: Any) -> None:
        """Give every field its value (formatted by the template's spec)."""
        missing = self.names - set(values)
        if missing:
            raise KeyError(f"no value for the fields {sorted(missing)}")
        for text, field, spec in self._fields:
            text.set_text(format(values[field], spec))


def set_line_3d(line: Any, points: np.ndarray) -> None:
    """Give a 3D line (``Line3D``) the points (k, 3); an empty array hides it."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    line.set_visible(len(pts) > 0)
    line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])


def constant_curvature_arc(length: float, theta: float, delta: float, n: int = 30) -> np.ndarray:
    """Points (n, 3) of an arc of ``length`` (mm) bent by ``theta`` (rad) in the plane at angle
    ``delta`` (rad) from x, starting at the origin along +z (straight when theta → 0)."""
    s = np.linspace(0.0, 1.0, n)
    a = theta * s
    # (1 - cos a)/theta and sin(a)/theta, written to stay finite as theta → 0
    radial = length * s * np.sinc(a / (2 * np.pi)) * np.sin(a / 2)
    axial = length * s * np.sinc(a / np.pi)
    return np.stack([radial * np.cos(delta), radial * np.sin(delta), axial], axis=-1)
