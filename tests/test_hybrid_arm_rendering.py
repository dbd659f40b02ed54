"""Frames of the hybrid arm envs: a scene made once and updated (see cj_envs.rendering).

A frame must not depend on which frames came before it, a reset forgets the episode, the artists
show the state (shape, wrist, target, tensions), the view box is tight around the arm and the
target and stable within an episode, the frame has its legend and units, and it is cheap.
"""

from __future__ import annotations

import copy
import pickle
import time

import gymnasium as gym
import numpy as np
import pytest

import cj_envs
from cj_envs.models.hybrid_arm import HybridArmParams

gym.register_envs(cj_envs)

REACH = "cj_envs/HybridArmReach-v0"


def _actions(n, seed=0, dim=9):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1, 1, dim).astype(np.float32) for _ in range(n)]


def _run(actions, *, render_each=False, seed=3, **kwargs):
    env = gym.make(REACH, render_mode="rgb_array", **kwargs)
    env.reset(seed=seed)
    if render_each:
        env.render()
    for a in actions:
        env.step(a)
        if render_each:
            env.render()
    return env


def _line_points(line):
    return np.column_stack(line.get_data_3d())


def test_a_frame_does_not_depend_on_the_frames_before():
    acts = _actions(12)
    a = _run(acts, render_each=True)
    b = _run(acts)
    fa, fb = a.render(), b.render()
    assert fa.dtype == np.uint8 and fa.shape == (480, 640, 3)
    assert np.array_equal(fa, fb)


def test_a_reset_forgets_the_episode_and_steps_change_the_frame():
    env = gym.make(REACH, render_mode="rgb_array")
    env.reset(seed=5)
    f0 = env.render()
    u = env.unwrapped
    assert not u._canvas.artists["trail"].get_visible()
    for a in _actions(6):
        env.step(a)
    f1 = env.render()
    assert np.mean(np.abs(f1.astype(int) - f0.astype(int))) > 0.2, "the steps did not change the frame"
    assert u._canvas.artists["trail"].get_visible() and len(_line_points(u._canvas.artists["trail"])) == 7
    env.reset(seed=5)
    assert np.array_equal(env.render(), f0), "the frame after a reset shows something of the last episode"


def test_the_artists_show_the_arm_the_wrist_the_target_and_the_tensions():
    env = _run(_actions(5), approach_direction=True)
    env.render()
    u = env.unwrapped
    art, st = u._canvas.artists, u.backend.state
    assert np.allclose(_line_points(art["backbone"]), u.backend.backbone_points())
    disks = _line_points(art["disks"])
    rings = disks[~np.isnan(disks[:, 0])].reshape(u.params.n_units, -1, 3)
    r = np.linalg.norm(rings - st.disk_frames[1:, None, :3, 3], axis=-1)
    assert np.allclose(r, 0.5 * u.params.disk_diameter)  # each ring about its disk's centre
    pivot = st.roll_frame[:3, 3]
    assert np.allclose(_line_points(art["wrist"]), [st.disk_frames[-1, :3, 3], pivot])
    assert np.allclose(_line_points(art["jaws"]), [st.jaw_points[0], pivot, st.jaw_points[1]])
    assert art["wrist"].get_visible() and art["jaws"].get_visible()
    assert np.allclose(_line_points(art["tip"]), [st.tip_frame[:3, 3]])
    assert np.allclose(_line_points(art["target"]), [u._target])
    ta = _line_points(art["target_approach"])
    assert np.allclose(ta[1], u._target) and np.allclose((ta[1] - ta[0]) / np.linalg.norm(ta[1] - ta[0]),
                                                          u._target_approach)
    # the close-up: the same parts relative to the jaw pivot
    assert np.allclose(_line_points(art["close_jaws"]), _line_points(art["jaws"]) - pivot)
    for k in range(u.params.n_shafts):
        assert art[f"tension_motor{k}"].get_height() == pytest.approx(u._command[k])
        assert art[f"tension_base{k}"].get_height() == pytest.approx(st.tensions[k])
    assert art[f"tension_base{0}"].get_height() < art[f"tension_motor{0}"].get_height()  # the guide tube's loss


def test_the_view_box_is_tight_holds_the_arm_and_is_stable_in_an_episode():
    env = gym.make(REACH, render_mode="rgb_array")
    u = env.unwrapped
    for seed in range(3):
        env.reset(seed=seed)
        env.render()
        box0 = u._canvas.view_box.copy()
        pts = u._view_points()
        size = box0[1] - box0[0]
        # tight: the arm and the target span most of each side (the old frame was a 286 mm box
        # on the sides and 246 mm tall, whatever the arm did)
        span = pts.max(axis=0) - pts.min(axis=0)
        assert np.all(size <= np.maximum(span, 40.0) + 0.5 * u.params.disk_diameter * 2 + 12.0 + 1e-9)
        assert size[2] < 246.0 and np.prod(size) < 0.3 * 286.0 ** 2 * 246.0
        boxes = [box0]
        for a in _actions(40, seed=seed, dim=9):
            env.step(0.3 * a)
            env.render()
            box = u._canvas.view_box
            p = u._view_points()
            assert np.all(p >= box[0]) and np.all(p <= box[1]), "a part of the arm or the target is outside"
            if not np.array_equal(box, boxes[-1]):
                assert np.all(box[0] <= boxes[-1][0]) and np.all(box[1] >= boxes[-1][1]), "the box only grows"
                boxes.append(box.copy())
        assert len(boxes) <= 4, f"the box changed {len(boxes) - 1} times in 40 steps"
        xlim, zlim = u._canvas.ax.get_xlim(), u._canvas.ax.get_zlim()
        assert xlim == pytest.approx(tuple(boxes[-1][:, 0])) and zlim == pytest.approx(tuple(boxes[-1][:, 2]))


def test_frames_have_legends_and_units():
    for kwargs, wrist in (({}, True), ({"params": HybridArmParams.single_segment()}, False)):
        env = gym.make(REACH, render_mode="rgb_array", **kwargs)
        env.reset(seed=0)
        env.render()
        fig = env.unwrapped._canvas.figure
        labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
        words = ["backbone", "spacer disks", "marker disks", "rigid base", "tip", "jaw approach", "target",
                 "target approach", "trail", "motor set point", "at the arm base", "pretension"]
        words += ["wrist pitch link", "jaws"] if wrist else []
        for word in words:
            assert any(word in s for s in labels), (word, labels)
        assert wrist == any("jaws (" in s for s in labels)
        for ax in fig.axes:
            names = [ax.get_xlabel(), ax.get_ylabel(), *([ax.get_zlabel()] if hasattr(ax, "get_zlabel") else [])]
            assert all("(" in n and ")" in n for n in names), f"an axis without its unit: {names}"


def test_a_failed_solve_is_said_on_the_frame():
    env = gym.make(REACH, render_mode="rgb_array")
    env.reset(seed=1)
    u = env.unwrapped

    def texts():
        env.render()
        return [t.get_text().strip() for t in u._canvas.artists.values() if hasattr(t, "get_text")]

    assert "solver failed: state kept" not in texts()
    u.backend.tol, u.backend.max_iter = 1e-300, 1  # no solve can converge now
    env.step(np.full(9, 0.8, dtype=np.float32))
    assert "solver failed: state kept" in texts()


def test_a_frame_costs_a_fraction_of_a_full_draw():
    env = gym.make(REACH, render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    canvas = env.unwrapped._canvas
    frame_s, full_s = [], []
    for a in _actions(15):
        env.step(0.2 * a)  # small steps: the box stays (a growing box redraws the background)
        t0 = time.perf_counter()
        env.render()
        frame_s.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        canvas._agg.draw()  # a redraw of the whole figure (without even the changing artists)
        full_s.append(time.perf_counter() - t0)
    # measured on 2 shared cores: ~13 ms a frame (median of 50) against 60-130 ms for the old redraw
    assert np.median(frame_s) < 0.4 * np.median(full_s), (np.median(frame_s), np.median(full_s))


def test_pickled_and_copied_envs_render_again():
    env = _run(_actions(4))
    f = env.render()
    for other in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        assert np.array_equal(other.render(), f)
