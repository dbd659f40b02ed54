"""Frames of the lattice env: a scene made once and updated (see cj_envs.rendering).

What a frame shows must not depend on the frames before it, a reset forgets the episode, the
artists show the state (molten axes, frozen creases, heaters, zone temperatures, the trail), the
frame has its legend and units, and it is cheap.
"""

from __future__ import annotations

import copy
import pickle
import time

import gymnasium as gym
import numpy as np
import pytest

import cj_envs
from cj_envs.envs.lattice_shape import crease_vertices

gym.register_envs(cj_envs)

ID = "cj_envs/LatticeShape-v0"


def _heat(segment_heaters, tendon_fraction):
    """A continuous action: the given heaters on, the tendon at a fraction of its range."""
    a = -np.ones(7, dtype=np.float32)
    a[list(segment_heaters)] = 1.0
    a[6] = 2.0 * tendon_fraction - 1.0
    return a


def _episode(n=14):
    """Heat heater 2 (segment 1, diagonal a: axis 1) with a pull, then let it freeze."""
    return [_heat([2], 0.3)] * n + [_heat([], 0.3)] * n


def _run(actions, *, render_each=False, seed=3):
    env = gym.make(ID, render_mode="rgb_array", n_cycles=1)
    env.reset(seed=seed)
    if render_each:
        env.render()
    for a in actions:
        env.step(a)
        if render_each:
            env.render()
    return env


def test_a_frame_does_not_depend_on_the_frames_before():
    acts = _episode(6)
    a = _run(acts, render_each=True)
    b = _run(acts)
    fa, fb = a.render(), b.render()
    assert fa.dtype == np.uint8 and fa.shape == (480, 600, 3)
    assert np.array_equal(fa, fb)


def test_a_reset_forgets_the_episode_and_steps_change_the_frame():
    env = gym.make(ID, render_mode="rgb_array")
    env.reset(seed=5)
    f0 = env.render()
    u = env.unwrapped
    assert len(u._trail) == 1 and not u._canvas.artists["trail"].get_visible()
    for a in _episode(8):
        env.step(a)
    f1 = env.render()
    assert np.mean(np.abs(f1.astype(int) - f0.astype(int))) > 0.2, "the steps did not change the frame"
    assert len(u._trail) == 17 and u._canvas.artists["trail"].get_visible()
    env.reset(seed=5)
    assert np.array_equal(env.render(), f0), "the frame after a reset shows something of the last episode"


def test_the_artists_show_molten_axes_frozen_creases_and_heaters():
    env = gym.make(ID, render_mode="rgb_array", n_cycles=1)
    env.reset(seed=1)
    u = env.unwrapped
    env.render()
    art = u._canvas.artists
    assert not art["molten"].get_visible() and not art["frozen"].get_visible()
    assert not art["zones_molten"].get_xdata().size
    for a in _episode()[:14]:
        env.step(a)
    env.render()
    be = u.backend
    assert be.compliant_axes()[1] == 1 and be.melted()[2]
    v = be.vertex_positions()
    i, j = crease_vertices(1, 1)
    xs, ys, zs = art["molten"].get_data_3d()
    assert np.allclose(np.column_stack([xs, ys, zs])[:2], v[[i, j]])  # the molten crease, then a break
    assert np.isnan(xs[2]) and len(xs) == 3
    red, grey = (0.839, 0.153, 0.157), (0.753, 0.753, 0.753)  # tab:red, silver
    assert np.allclose(art["zone2"].get_facecolor()[:3], red, atol=1e-3)
    assert np.allclose(art["zone0"].get_facecolor()[:3], grey, atol=1e-3)
    bottom = u.nominal_params.T_ambient - 10.0
    assert art["zone2"].get_height() == pytest.approx(be.temperatures()[2] - bottom)
    assert list(art["zones_molten"].get_xdata()) == [2]
    assert art["T_melt"].get_ydata()[0] == u.params.T_melt
    for a in _episode()[14:]:
        env.step(a)
    env.render()
    assert not be.melted().any() and be.reference().axes == (0, 1, 0)
    assert not art["molten"].get_visible()
    xs, ys, zs = art["frozen"].get_data_3d()
    assert np.allclose(np.column_stack([xs, ys, zs])[:2], be.vertex_positions()[[i, j]])
    assert np.allclose(art["zone2"].get_facecolor()[:3], grey, atol=1e-3)
    tip = be.tip_frame()
    assert np.allclose(np.asarray(art["tip_normal"].get_data_3d()).T, [tip[:3, 3], tip[:3, 3] + 10 * tip[:3, 2]])


def test_frames_have_legends_and_units():
    env = gym.make(ID, render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    fig = env.unwrapped._canvas.figure
    labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    for word in ("lattice", "target shape", "target tip", "molten axis", "frozen", "tendon", "trail",
                 "heater on", "heater off", "zone molten", "T_melt"):
        assert any(word in s for s in labels), (word, labels)
    for ax in fig.axes:
        names = [ax.get_xlabel(), ax.get_ylabel(), *([ax.get_zlabel()] if hasattr(ax, "get_zlabel") else [])]
        assert all("(" in n and ")" in n for n in names), f"an axis without its unit: {names}"


def test_a_frame_costs_a_fraction_of_a_full_draw():
    env = gym.make(ID, render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    canvas = env.unwrapped._canvas
    rng = np.random.default_rng(0)
    frame_s, full_s = [], []
    for _ in range(15):
        env.step(rng.uniform(-1, 1, 7).astype(np.float32))
        t0 = time.perf_counter()
        env.render()
        frame_s.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        canvas._agg.draw()  # a redraw of the whole figure (without even the changing artists)
        full_s.append(time.perf_counter() - t0)
    # measured on 2 shared cores: ~10 ms a frame (median of 50) against ~100 ms for the old redraw
    assert np.median(frame_s) < 0.4 * np.median(full_s), (np.median(frame_s), np.median(full_s))


def test_pickled_and_copied_envs_render_again():
    env = _run(_episode(4))
    f = env.render()
    for other in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        assert np.array_equal(other.render(), f)
