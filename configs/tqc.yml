# rl-baselines3-zoo format: one entry per env ID. Env kwargs are not a zoo key: pass them with
# `cj-envs train --env-kwargs '{...}'` (or rl_zoo3's --env-kwargs). TQC is sb3_contrib's
# (rl_zoo3 `train --algo tqc --gym-packages cj_envs --conf-file configs/tqc.yml`).

# hybrid arm, goal variants: rl-baselines3-zoo's TQC + HER settings for FetchReach (gamma 0.95,
# lr 1e-3, batch 256, 64x64 nets with one critic, 'future' goals x4, normalized observations),
# with a goal-tolerance curriculum from 20 mm to the task's 2 mm over the first 40k steps
# (cj_envs.curriculum; training only: the policy is evaluated at 2 mm)
cj_envs/HybridArmReachGoal-v0: &hybrid-arm-tqc-her
  n_timesteps: !!float 6e4
  policy: MultiInputPolicy
  buffer_size: 1000000
  ent_coef: auto
  batch_size: 256
  gamma: 0.95
  learning_rate: !!float 1e-3
  learning_starts: 1000
  normalize: "dict(norm_obs=True, norm_reward=False)"
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[64, 64], n_critics=1)"
  env_wrapper:
    - cj_envs.curriculum.GoalToleranceCurriculum:
        start_mm: 20.0
        end_mm: 2.0
        steps: 40000

# the dense goal variant: its reward is -d (mm) whatever the threshold, so no curriculum
cj_envs/HybridArmReachGoalDense-v0:
  n_timesteps: !!float 6e4
  policy: MultiInputPolicy
  buffer_size: 1000000
  ent_coef: auto
  batch_size: 256
  gamma: 0.95
  learning_rate: !!float 1e-3
  learning_starts: 1000
  normalize: "dict(norm_obs=True, norm_reward=False)"
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[64, 64], n_critics=1)"

# hybrid arm, flat observation, dense reward: the SAC entry's settings with TQC's critics
cj_envs/HybridArmReach-v0:
  n_timesteps: !!float 5e4
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 100000
  batch_size: 128
  learning_starts: 2000
  gamma: 0.9
  tau: 0.02
  normalize: "dict(norm_obs=True, norm_reward=True)"
  policy_kwargs: "dict(net_arch=[128, 128], n_critics=2)"

# helical joint, two sections: quasi-static, 50-step episodes, error in mm
cj_envs/HelicalReach2-v0:
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.9
  tau: 0.02
  normalize: "dict(norm_obs=True, norm_reward=False)"
  policy_kwargs: "dict(net_arch=[128, 128], n_critics=2)"
