# rl-baselines3-zoo format: one entry per env ID. Env kwargs are not a zoo key: pass them with
# `cj-envs train --env-kwargs '{...}'` (or rl_zoo3's --env-kwargs).

# Field's-metal lattice, MultiDiscrete actions (six heaters on/off, a tendon level): 90 steps of 1 s
cj_envs/LatticeShapeDiscrete-v0:
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  n_envs: 8
  n_steps: 16
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 7e-4
  ent_coef: 0.01
  normalize: "dict(norm_obs=True, norm_reward=True)"
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]))"

# the lattice, one step per melt/bend/solidify cycle (issue 14): 4-step episodes
cj_envs/LatticeShapeCycles-v0:
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_envs: 16
  n_steps: 8
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: !!float 7e-4
  ent_coef: 0.01
  normalize: "dict(norm_obs=True, norm_reward=False)"
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]))"
