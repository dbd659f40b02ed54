"""Frames of the scene-rendered envs (helical, wrist, tube) and the Canvas / TextFields helpers.

A scene is made once and its artists updated; these tests check that what a frame shows does not
depend on that history (the same state gives the same pixels as a fresh scene), that a reset
forgets the episode's trail, that each frame has its legend and units, and that a frame is cheap.
"""

from __future__ import annotations

import copy
import pickle
import time

import gymnasium as gym
import numpy as np
import pytest

import cj_envs
from cj_envs.rendering import Canvas, TextFields, set_line_3d

gym.register_envs(cj_envs)

SCENE_IDS = ["cj_envs/HelicalReach-v0", "cj_envs/HelicalReach2-v0", "cj_envs/WristSuture-v0",
             "cj_envs/NotchedTubeReach-v0"]


def _actions(env, n, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1, 1, env.action_space.shape).astype(np.float32) for _ in range(n)]


def _run(env_id, actions, *, render_each=False, seed=3):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=seed)
    if render_each:
        env.render()
    for a in actions:
        env.step(a)
        if render_each:
            env.render()
    return env


@pytest.mark.parametrize("env_id", SCENE_IDS)
def test_a_frame_does_not_depend_on_the_frames_before(env_id):
    probe = gym.make(env_id)
    acts = _actions(probe, 12)
    a = _run(env_id, acts, render_each=True)  # the scene updated 13 times
    b = _run(env_id, acts)  # the scene made on this frame
    fa, fb = a.render(), b.render()
    assert fa.shape == fb.shape and fa.dtype == np.uint8
    assert np.array_equal(fa, fb)
    a.close(), b.close()


@pytest.mark.parametrize("env_id", SCENE_IDS)
def test_a_reset_forgets_the_episode_and_steps_change_the_frame(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=5)
    f0 = env.render()
    for a in _actions(env, 8, seed=1):
        env.step(a)
    f1 = env.render()
    assert np.mean(np.abs(f1.astype(int) - f0.astype(int))) > 0.2, "eight steps did not change the frame"
    env.reset(seed=5)
    assert np.array_equal(env.render(), f0), "the frame after a reset shows something of the last episode"
    env.close()


@pytest.mark.parametrize("env_id", SCENE_IDS)
def test_frames_have_legends_and_units(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    canvas = env.unwrapped._canvas
    fig = canvas.figure
    labels = [t.get_text() for leg in [*fig.legends, *(ax.get_legend() for ax in fig.axes)] if leg is not None
              for t in leg.get_texts()]
    assert any("target" in s or "reference" in s for s in labels), labels
    assert any("trail" in s for s in labels), labels
    if "Helical" in env_id:
        assert any("yield" in s for s in labels), labels  # the colouring by peak stress is explained
    if "Wrist" in env_id:
        assert {"δ", "δ_ref", "θ", "θ_ref"} <= set(labels)
    if "Tube" in env_id:
        assert any("set-point" in s for s in labels), labels
        assert "hysteresis" in canvas.axes
    for ax in fig.axes:
        names = [ax.get_xlabel(), ax.get_ylabel(), *([ax.get_zlabel()] if hasattr(ax, "get_zlabel") else [])]
        assert all("(" in n and ")" in n for n in names), f"an axis without its unit: {names}"
    env.close()


@pytest.mark.parametrize("env_id", SCENE_IDS)
def test_a_frame_costs_a_fraction_of_a_full_draw(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    canvas = env.unwrapped._canvas
    frame_s, full_s = [], []
    for a in _actions(env, 15):
        env.step(a)
        t0 = time.perf_counter()
        env.render()
        frame_s.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        canvas._agg.draw()  # what a redraw of the figure costs (without even the changing artists)
        full_s.append(time.perf_counter() - t0)
    # measured on 2 shared cores: 6-9 ms a frame against 60-100 ms for the draw
    assert np.median(frame_s) < 0.4 * np.median(full_s), (np.median(frame_s), np.median(full_s))
    env.close()


@pytest.mark.parametrize("env_id", ["cj_envs/WristSuture-v0", "cj_envs/NotchedTubeReach-v0"])
def test_pickled_and_copied_envs_render_again(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=2)
    for a in _actions(env, 3):
        env.step(a)
    f = env.render()
    for other in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        assert np.array_equal(other.render(), f)


def test_wrist_time_axis_grows_past_the_episode_length():
    env = gym.make("cj_envs/WristSuture-v0", render_mode="rgb_array", max_episode_steps=None)
    env.reset(seed=0)
    env.render()
    panel = env.unwrapped._canvas.axes["angles"]
    assert panel.get_xlim()[1] == pytest.approx(10.0)  # 500 steps of 20 ms, the registered length
    env.unwrapped._t = 12.0  # as after 600 steps
    env.render()
    assert panel.get_xlim()[1] == pytest.approx(20.0)


def test_canvas_scene_keeps_its_background_until_invalidated():
    canvas = Canvas(200, 150)
    ax = canvas.ax
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    fixed = ax.plot([0, 1], [0.5, 0.5], lw=3, color="black")[0]  # part of the background
    line = canvas.animate("line", ax.plot([0, 1], [0, 1], lw=4, color="red")[0])
    assert canvas.has_scene and canvas.artists["line"] is line and line.get_animated()
    f0 = canvas.frame()
    line.set_data([0, 1], [1, 0])
    f1 = canvas.frame()
    assert not np.array_equal(f0, f1)
    line.set_data([0, 1], [0, 1])
    assert np.array_equal(canvas.frame(), f0), "the kept background changed"
    fixed.set_ydata([0.2, 0.2])  # the background is kept until invalidated
    assert np.array_equal(canvas.frame(), f0)
    canvas.invalidate()
    assert not np.array_equal(canvas.frame(), f0)
    with pytest.raises(ValueError, match="already registered"):
        canvas.animate("line", ax.plot([0], [0])[0])
    # the redraw API draws everything, the animated artists aside
    assert canvas.to_rgb().shape == (150, 200, 3)


def test_set_line_3d_hides_an_empty_line():
    canvas = Canvas(120, 120, projection="3d")
    line = canvas.animate("l", canvas.ax.plot([], [], [])[0])
    set_line_3d(line, np.zeros((0, 3)))
    assert not line.get_visible()
    set_line_3d(line, [1.0, 2.0, 3.0])
    assert line.get_visible() and np.array_equal(np.asarray(line.get_data_3d()).T, [[1.0, 2.0, 3.0]])
    canvas.frame()


def test_text_fields_draw_their_values_only():
    canvas = Canvas(300, 80)
    canvas.ax.set_axis_off()
    title = TextFields(canvas, "t", "error {e:6.2f} mm\nforce {f:5.1f} N", y=0.95)
    assert title.names == {"e", "f"} and canvas.texts["t"] is title
    assert len(canvas.artists) == 2  # the fixed words are in the background
    title.set(e=1.0, f=2.0)
    f0 = canvas.frame()
    title.set(e=1.0, f=2.0)
    assert np.array_equal(canvas.frame(), f0)
    title.set(e=12.5, f=2.0)
    assert not np.array_equal(canvas.frame(), f0)
    with pytest.raises(KeyError, match="'f'"):
        title.set(e=1.0)
    with pytest.raises(ValueError, match="needs a width"):
        TextFields(canvas, "u", "error {e:.2f} mm")
    with pytest.raises(ValueError, match="exists"):
        TextFields(canvas, "t", "x {e:3d}")


def test_window_problem_names_what_is_missing():
    from cj_envs.rendering import window_problem

    assert "DISPLAY" in window_problem({}, "linux", "TkAgg")
    assert "draws offscreen" in window_problem({"DISPLAY": ":0"}, "linux", "agg")
    assert "draws offscreen" in window_problem({"DISPLAY": ":0"}, "linux", "module://matplotlib_inline.backend_inline")
    assert window_problem({"DISPLAY": ":0"}, "linux", "TkAgg") is None
    assert window_problem({}, "darwin", "macosx") is None


def test_human_mode_on_an_analytic_backend_shows_the_frames_in_a_window(monkeypatch):
    """With a window possible (faked: a display and a stand-in for the GUI's pause), render() shows
    each rgb_array frame, returns None, paces at render_fps and reopens a closed window."""
    import matplotlib.pyplot as plt

    import cj_envs.rendering as rendering

    monkeypatch.setattr(rendering, "window_problem", lambda *a, **k: None)
    pauses = []
    monkeypatch.setattr(plt, "pause", lambda t: pauses.append(t))
    monkeypatch.setattr(plt, "show", lambda *a, **k: None)
    env = gym.make("cj_envs/HelicalReach-v0", render_mode="human")
    assert "human" in env.unwrapped.metadata["render_modes"]
    frames = gym.make("cj_envs/HelicalReach-v0", render_mode="rgb_array")
    env.reset(seed=3)
    frames.reset(seed=3)
    for _ in range(2):
        a = env.action_space.sample()
        env.step(a)
        frames.step(a)
        assert env.render() is None
    window = env.unwrapped._viewer
    assert isinstance(window, rendering.FrameWindow) and window.title == "cj_envs/HelicalReach-v0"
    np.testing.assert_array_equal(np.asarray(window._image.get_array()), frames.render())
    assert pauses == [pytest.approx(1.0 / env.unwrapped.metadata["render_fps"])] * 2
    plt.close(window._figure)  # the user closed the window: the next render opens another
    first = window._figure
    env.render()
    assert window._figure is not first and plt.fignum_exists(window._figure.number)
    env.close()
    assert window._figure is None
