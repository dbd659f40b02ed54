"""cj_envs/HybridArmReachPort-v0 (issue 11): checkers, targets behind the tissue block, the
contact penalty when the arm pushes into the tissue, determinism, and the MuJoCo-only rule."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import cj_envs  # noqa: F401 - registers the envs

pytest.importorskip("mujoco", reason="the mujoco extra is not installed (pip install cj_envs[mujoco])")

ENV_ID = "cj_envs/HybridArmReachPort-v0"


def test_checkers_pass():
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    reach = gym.make("cj_envs/HybridArmReach-v0").observation_space
    assert gym.make(ENV_ID, observe_contact=False).observation_space == reach
    env = gym.make(ENV_ID)
    space = env.observation_space
    assert space.shape == (reach.shape[0] + 1,)
    np.testing.assert_array_equal(space.low[:-1], reach.low)
    assert space.low[-1] == 0.0 and space.high[-1] == 50.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(env.unwrapped, skip_render_check=True)
        sb3_check(env.unwrapped, warn=True)


def test_targets_lie_behind_the_block_and_clear_of_it():
    env = gym.make(ENV_ID).unwrapped
    scene = env.scene
    near_face = scene.tissue_centre[2] - scene.tissue_half_size[2]
    for seed in range(3):
        env.reset(seed=seed)
        assert env._target[2] > near_face
        assert not env._inside(env._target, env.target_clearance_mm)


def test_pushing_into_the_tissue_fires_the_contact_penalty():
    env = gym.make(ENV_ID, contact_threshold_n=0.3)
    _, info = env.reset(seed=0)
    assert info["tissue_force_n"] == 0.0 and info["reward_contact"] == 0.0
    push = np.zeros(9, dtype=np.float32)
    push[8] = 1.0  # straight in, the block sits in front of the straight arm
    forces, penalties = [], []
    for _ in range(30):
        _, reward, _, _, info = env.step(push)
        forces.append(info["tissue_force_n"])
        penalties.append(info["reward_contact"])
        assert reward == pytest.approx(info["reward_distance"] + info["reward_contact"])
    assert max(forces) > 0.3
    k = int(np.argmax(forces))
    assert penalties[k] == pytest.approx(-2.0 * (forces[k] - 0.3))
    assert all(p == 0.0 for f, p in zip(forces, penalties, strict=True) if f <= 0.3)


def test_seeded_determinism():
    runs = []
    for _ in range(2):
        env = gym.make(ENV_ID)
        obs, _ = env.reset(seed=2)
        env.action_space.seed(2)
        trace = [obs] + [env.step(env.action_space.sample())[0] for _ in range(3)]
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_mujoco_only_and_arguments_checked():
    with pytest.raises(ValueError, match="backend='mujoco'"):
        gym.make(ENV_ID, backend="analytic")
    with pytest.raises(ValueError, match="contact_threshold_n"):
        gym.make(ENV_ID, contact_threshold_n=-1.0)
    with pytest.raises(ValueError, match="env's argument"):
        gym.make(ENV_ID, backend_kwargs={"dynamic": True})


def test_pressed_arm_settles_within_the_cap():
    """Pushed into the block, the settle reaches its tolerance (elliptic cones and noslip): every
    step pressing with more than 0.5 N settles well inside the 600-step cap, and the mount force
    grows as the insertion goes on (it used to end in a limit cycle at the cap)."""
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    push = np.zeros(9, dtype=np.float32)
    push[8] = 1.0
    pressed = []
    for _ in range(30):
        _, _, _, _, info = env.step(push)
        if info["tissue_force_n"] > 0.5:
            pressed.append((info["settled"], info["settle_steps"], info["tissue_force_n"]))
    assert len(pressed) >= 10
    obs = env.unwrapped._obs()
    blocks = env.unwrapped.observation_blocks(obs)
    assert blocks["contact"][0] == pytest.approx(info["tissue_force_n"], rel=1e-6)
    assert obs[-1] == pytest.approx(info["tissue_force_n"], rel=1e-6)
    assert all(settled for settled, _, _ in pressed)
    assert max(steps for _, steps, _ in pressed) < 400
    assert pressed[-1][2] > 2.0


def test_cannula_has_friction_and_scene_arguments_are_checked():
    from cj_envs.models.mjcf.hybrid_arm import PortScene

    model = gym.make(ENV_ID).unwrapped.backend.model
    import mujoco

    wall = model.geom("cannula0")
    assert wall.condim[0] == 3 and wall.friction[0] == pytest.approx(PortScene().cannula_friction)
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and model.opt.noslip_iterations > 0
    with pytest.raises(ValueError, match="cannula_friction"):
        PortScene(cannula_friction=-0.1)


def test_dynamic_port_env_stays_stable_when_pressing():
    """dynamic=True: 3 MuJoCo steps of 20/3 ms per control step; the tissue mount oscillates at
    the model's omega, so it is stable at that step (a 1500 rad/s mount diverged to 1e6 N)."""
    env = gym.make(ENV_ID, dynamic=True)
    env.reset(seed=0)
    push = np.zeros(9, dtype=np.float32)
    push[8] = 1.0
    forces = []
    for _ in range(40):
        _, _, _, _, info = env.step(push)
        assert not info["solver_failed"]
        forces.append(info["tissue_force_n"])
    assert max(forces) > 0.5 and max(forces) < 30.0


def test_cli_list_marks_the_port_env_mujoco_only(capsys):
    from cj_envs.cli import main

    assert main(["list"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith(ENV_ID))
    assert "MuJoCo only" in line
