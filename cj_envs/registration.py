"""Registration of every cj_envs environment ID (called on ``import cj_envs``)."""

from __future__ import annotations

import importlib

import gymnasium as gym

# (id, entry point, max_episode_steps, kwargs). One line per ID; a behaviour change bumps the
# version (…-v1) and keeps the old line, as Gymnasium does. Each env class has a native vector env
# named in _VECTOR (batched numpy, see cj_envs/envs/vector.py): `gym.make_vec` uses it.
_SPECS: list[tuple[str, str, int, dict]] = [
    ("cj_envs/WristSuture-v0", "cj_envs.envs.wrist_suture:WristSutureEnv", 500, {}),
    # the same task with force references tracked by the paper's inner PI loop (Fig. 6)
    ("cj_envs/WristSutureForce-v0", "cj_envs.envs.wrist_suture:WristSutureEnv", 500, {"action_mode": "force"}),
    # two-DOF notched NiTi tube, wire friction hysteresis: four set-points of 25 steps
    ("cj_envs/NotchedTubeReach-v0", "cj_envs.envs.notched_tube_reach:NotchedTubeReachEnv", 100, {}),
    ("cj_envs/NotchedTubeReachDelta-v0", "cj_envs.envs.notched_tube_reach:NotchedTubeReachEnv", 100,
     {"action_mode": "delta"}),
    # shaft-driven hybrid arm: reach a sampled reachable target with the jaw tip (dense, goal, goal-dense)
    ("cj_envs/HybridArmReach-v0", "cj_envs.envs.hybrid_arm_reach:HybridArmReachEnv", 100, {}),
    ("cj_envs/HybridArmReachGoal-v0", "cj_envs.envs.hybrid_arm_reach:HybridArmReachGoalEnv", 100,
     {"reward_type": "sparse"}),
    ("cj_envs/HybridArmReachGoalDense-v0", "cj_envs.envs.hybrid_arm_reach:HybridArmReachGoalEnv", 100,
     {"reward_type": "dense"}),
    # Field's-metal lattice: melt axes, pull the tendon, freeze a target shape (90 s of 1 s steps)
    ("cj_envs/LatticeShape-v0", "cj_envs.envs.lattice_shape:LatticeShapeEnv", 90, {}),
    ("cj_envs/LatticeShapeDiscrete-v0", "cj_envs.envs.lattice_shape:LatticeShapeEnv", 90,
     {"action_mode": "multidiscrete"}),
    # the same task, one step per melt/bend/solidify cycle (4 cycles of 24 s; the action design of issue 14)
    ("cj_envs/LatticeShapeCycles-v0", "cj_envs.envs.lattice_shape:LatticeShapeEnv", 4, {"action_mode": "cycle"}),
    ("cj_envs/LatticeShapeCyclesBox-v0", "cj_envs.envs.lattice_shape:LatticeShapeEnv", 4,
     {"action_mode": "cycle_box"}),
    # helical 3D-printed joint (TC4): reach a target position with two cable pairs; the series of Fig. 16
    ("cj_envs/HelicalReach-v0", "cj_envs.envs.helical_reach:HelicalReachEnv", 50, {}),
    ("cj_envs/HelicalReach2-v0", "cj_envs.envs.helical_reach:HelicalReach2Env", 50, {}),
]

# MuJoCo-only IDs (need the `mujoco` extra; no native vector env, so not in ENV_IDS, whose tests
# make every ID on the analytic backend): registered all the same
_MUJOCO_SPECS: list[tuple[str, str, int, dict]] = [
    # the hybrid arm through a trocar port, reaching round a soft tissue block (contact penalty)
    ("cj_envs/HybridArmReachPort-v0", "cj_envs.envs.hybrid_arm_reach_port:HybridArmReachPortEnv", 100, {}),
]

# single-env entry point -> its native vector env, in the same module
_VECTOR: dict[str, str] = {
    "cj_envs.envs.wrist_suture:WristSutureEnv": "cj_envs.envs.wrist_suture:WristSutureVectorEnv",
    "cj_envs.envs.notched_tube_reach:NotchedTubeReachEnv": "cj_envs.envs.notched_tube_reach:NotchedTubeReachVectorEnv",
    "cj_envs.envs.hybrid_arm_reach:HybridArmReachEnv": "cj_envs.envs.hybrid_arm_reach:HybridArmReachVectorEnv",
    "cj_envs.envs.hybrid_arm_reach:HybridArmReachGoalEnv": "cj_envs.envs.hybrid_arm_reach:HybridArmReachGoalVectorEnv",
    "cj_envs.envs.lattice_shape:LatticeShapeEnv": "cj_envs.envs.lattice_shape:LatticeShapeVectorEnv",
    "cj_envs.envs.helical_reach:HelicalReachEnv": "cj_envs.envs.helical_reach:HelicalReachVectorEnv",
    "cj_envs.envs.helical_reach:HelicalReach2Env": "cj_envs.envs.helical_reach:HelicalReach2VectorEnv",
}

ENV_IDS: tuple[str, ...] = tuple(s[0] for s in _SPECS)
#: the MuJoCo-only IDs (``backend="mujoco"`` only, the `mujoco` extra; `cj-envs list` marks them)
MUJOCO_ENV_IDS: tuple[str, ...] = tuple(s[0] for s in _MUJOCO_SPECS)


def register_all() -> None:
    """Register every ID; idempotent (re-importing the package does not warn)."""
    for env_id, entry_point, max_steps, kwargs in _SPECS:
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps, kwargs=dict(kwargs),
                     vector_entry_point=_VECTOR[entry_point])
    for env_id, entry_point, max_steps, kwargs in _MUJOCO_SPECS:
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps, kwargs=dict(kwargs))


def env_class(env_id: str) -> type:
    """The class behind a registered ID (its entry point, imported)."""
    entry = gym.spec(env_id).entry_point
    if isinstance(entry, str):
        module, _, attr = entry.partition(":")
        return getattr(importlib.import_module(module), attr)
    return entry


def vector_env_class(env_id: str) -> type:
    """The native vector env class behind a registered ID (its vector entry point, imported)."""
    entry = gym.spec(env_id).vector_entry_point
    if isinstance(entry, str):
        module, _, attr = entry.partition(":")
        return getattr(importlib.import_module(module), attr)
    return entry
