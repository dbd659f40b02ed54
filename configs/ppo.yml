# rl-baselines3-zoo format: one entry per env ID. Env kwargs are not a zoo key: pass them with
# `cj-envs train --env-kwargs '{...}'` (or rl_zoo3's --env-kwargs).

cj_envs/WristSuture-v0: &wrist-ppo
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  n_envs: 4
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  normalize: "dict(norm_obs=True, norm_reward=True)"
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-1.0)"

cj_envs/WristSutureForce-v0:
  <<: *wrist-ppo

cj_envs/NotchedTubeReach-v0: &tube-ppo
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  n_envs: 4
  n_steps: 500
  batch_size: 250
  n_epochs: 10
  gamma: 0.8
  gae_lambda: 0.9
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  normalize: "dict(norm_obs=True, norm_reward=True)"
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-1.0)"

cj_envs/NotchedTubeReachDelta-v0:
  <<: *tube-ppo

# Field's-metal lattice: 90 steps of 1 s; a planner succeeds some 25-40 steps in
cj_envs/LatticeShape-v0: &lattice-ppo
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  n_envs: 4
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.01
  normalize: "dict(norm_obs=True, norm_reward=True)"
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]))"

cj_envs/LatticeShapeDiscrete-v0:
  <<: *lattice-ppo

# the lattice, one step per melt/bend/solidify cycle (MultiDiscrete: axis per segment, tendon
# pull level): episodes of 4 steps, a step ~24 control periods (issue 14)
cj_envs/LatticeShapeCycles-v0:
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_envs: 16
  n_steps: 64
  batch_size: 256
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.01
  normalize: "dict(norm_obs=True, norm_reward=False)"
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]))"

# the same with the Box cycle action (binned axes, a continuous pull: a Gaussian keeps the pull's order)
cj_envs/LatticeShapeCyclesBox-v0:
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_envs: 16
  n_steps: 64
  batch_size: 256
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  normalize: "dict(norm_obs=True, norm_reward=False)"
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.0)"

# helical joint reach: quasi-static, 50-step episodes
cj_envs/HelicalReach-v0: &helical-ppo
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_envs: 4
  n_steps: 500
  batch_size: 250
  n_epochs: 10
  gamma: 0.9
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  normalize: "dict(norm_obs=True, norm_reward=True)"
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-1.0)"

cj_envs/HelicalReach2-v0:
  <<: *helical-ppo
  n_timesteps: !!float 4e5
