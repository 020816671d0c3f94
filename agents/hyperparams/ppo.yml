# PPO on the lathe (rl-zoo3 format, keyed by env id); env_kwargs as in sac.yml. gamma 0.995: chatter grows and
# decays over hundreds of control steps, so the horizon must span a good part of the 2000-step episode.
lathe_env/TurningRandom-v0: &ppo_random
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True)"
  env_kwargs: {history: 16, action_volts: 0.05, start: steady, reward: log}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

lathe_env/Turning-v0:
  <<: *ppo_random
  n_timesteps: !!float 5e5

# The realistic rig: as sac.yml's v1 entry (the whole +-3 V range, entry starts, depths as ratios of the passive
# floor, the log reward to 0.001 um). Learning rate, clip range, initial action noise (exp(-4.25) of the range,
# about 43 mV) and voltage weight are the best of the Optuna sweep `python train.py sweep --algo ppo --env
# lathe_env/TurningRandom-v1 --spaces agents/hyperparams/search_spaces_v1.yml --trials 8 --timesteps 300000
# --eval-freq 50000` (8 trials of 300k steps, results/sweeps/ppo_v1.*): held-out score 29.9 against 33.7 for the
# hand-set start (lr 3e-4, clip 0.2, 13 mV of noise, weight 0.01). A weak choice: no trial learned to damp within
# 300k steps, and the best differs from the rest by one of the 27 runs not chattering at its last evaluation.
lathe_env/TurningRandom-v1: &ppo_random_v1
  <<: *ppo_random
  env_kwargs:
    <<: &ppo_env_v1 {history: 16, start: entry, reward: log, effort_weight: 0.00136, log_floor: 1.0e-8}
    randomize: {rpm_range: [1200.0, 2000.0], b_ratio_range: [0.5, 2.0], modal_spread: 0.1,
                null_bias_range: [-0.02, 0.02], position_range: [0.05, 0.95], b_reference: 1.501e-4}
  learning_rate: lin_9.2e-4
  clip_range: 0.28
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-4.25)"

lathe_env/Turning-v1:
  <<: *ppo_random_v1
  n_timesteps: !!float 5e5
  env_kwargs: *ppo_env_v1  # the fixed condition of Turning-v1: nothing drawn
