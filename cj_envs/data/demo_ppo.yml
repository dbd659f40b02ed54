# `cj-envs demo`'s training config, in the rl-baselines3-zoo format like configs/ppo.yml: PPO on
# HelicalReach-v0 with 16 envs in one native batched vector env (cj-envs train picks it for n_envs > 1),
# short rollouts and a larger learning rate than configs/ppo.yml, so that 200k steps train in about
# a minute on 2 cores and reach 100 % success (final error ~0.3 mm) on the env's 50-target protocol.
# The same run by hand:
#   cj-envs train --algo ppo --env cj_envs/HelicalReach-v0 --conf-file <this file>
cj_envs/HelicalReach-v0:
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_envs: 16
  n_steps: 128
  batch_size: 512
  n_epochs: 5
  gamma: 0.9
  gae_lambda: 0.95
  learning_rate: !!float 1e-3
  clip_range: 0.2
  ent_coef: 0.0
  normalize: "dict(norm_obs=True, norm_reward=True)"
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.0)"
