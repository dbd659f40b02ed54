# rl-baselines3-zoo format: one entry per env ID. Env kwargs are not a zoo key: pass them with
# `cj-envs train --env-kwargs '{...}'` (or rl_zoo3's --env-kwargs).

cj_envs/WristSuture-v0: &wrist-sac
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.95
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[256, 256])"

cj_envs/WristSutureForce-v0:
  <<: *wrist-sac

# notched tube: quasi-static set-points, a short horizon is enough (each step settles)
cj_envs/NotchedTubeReach-v0: &tube-sac
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  learning_rate: !!float 7e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.8
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  normalize: "dict(norm_obs=True, norm_reward=False)"
  policy_kwargs: "dict(net_arch=[128, 128])"

cj_envs/NotchedTubeReachDelta-v0:
  <<: *tube-sac

# hybrid arm reach: quasi-static set points (each step settles), tip error in mm; small nets
# because an update of a 256x256 net costs ~40 ms on these CPUs
cj_envs/HybridArmReach-v0: &hybrid-arm-sac
  n_timesteps: !!float 5e4
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 100000
  batch_size: 128
  learning_starts: 2000
  gamma: 0.9
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  normalize: "dict(norm_obs=True, norm_reward=True)"
  policy_kwargs: "dict(net_arch=[128, 128])"

# the goal variants with hindsight relabelling (sparse reward -(d >= 2 mm); dense -d)
cj_envs/HybridArmReachGoal-v0: &hybrid-arm-her
  <<: *hybrid-arm-sac
  policy: MultiInputPolicy
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(n_sampled_goal=4, goal_selection_strategy='future')"
  normalize: "dict(norm_obs=True, norm_reward=False)"

cj_envs/HybridArmReachGoalDense-v0:
  <<: *hybrid-arm-her

# the arm through a trocar port round a tissue block (MuJoCo only: the `mujoco` extra); the reach
# config, the budget the same; one env (no native vector env), ~20-80 ms a step on one core
cj_envs/HybridArmReachPort-v0:
  <<: *hybrid-arm-sac

# Field's-metal lattice (continuous actions only: SAC does not take the MultiDiscrete ID)
cj_envs/LatticeShape-v0:
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[256, 256])"

# the lattice, one step per melt/bend/solidify cycle, Box actions (issue 14): 4-step episodes
cj_envs/LatticeShapeCyclesBox-v0:
  n_timesteps: !!float 5e4
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.95
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[256, 256])"

# helical joint reach: quasi-static (each step is an equilibrium), 50-step episodes, error in mm
cj_envs/HelicalReach-v0: &helical-sac
  n_timesteps: !!float 5e4
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.9
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  normalize: "dict(norm_obs=True, norm_reward=False)"
  policy_kwargs: "dict(net_arch=[128, 128])"

cj_envs/HelicalReach2-v0:
  <<: *helical-sac
  n_timesteps: !!float 1e5
