# RecurrentPPO (sb3-contrib) on the lathe (rl-zoo3 format, keyed by env id). The observation is partial (the
# valve lags, the delayed surface is not measured): the LSTM carries what a short history cannot. It gets the
# default 4-step history and action 1.0 = 50 mV.
lathe_env/TurningRandom-v0: &rppo_random
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpLstmPolicy
  normalize: "dict(norm_obs=True, norm_reward=True)"
  env_kwargs: {action_volts: 0.05, start: steady, reward: log}
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], lstm_hidden_size=64, log_std_init=-1.0, ortho_init=False)"

lathe_env/Turning-v0:
  <<: *rppo_random
  n_timesteps: !!float 5e5

# The realistic rig: as sac.yml's v1 entry (the whole +-3 V range, entry starts, depths as ratios of the passive
# floor, the log reward to 0.001 um), the default 4-step history (the LSTM carries the rest). Learning rate, batch
# size, clip range, LSTM width, initial action noise (exp(-6.16) of the range, about 6 mV) and voltage weight are
# the best of the Optuna sweep `python train.py sweep --algo recurrentppo --env lathe_env/TurningRandom-v1 --spaces
# agents/hyperparams/search_spaces_v1.yml --timesteps 200000 --eval-freq 50000` (2 trials of 200k steps,
# results/sweeps/recurrentppo_v1.*): held-out score 28.9 against 33.6 for the hand-set start (lr 3e-4, batch 256,
# clip 0.2, LSTM 64, 12 mV of noise, the LQG's weight 0.01). A weak choice: neither trial learned to damp, and
# the best differs by one of the 27 runs not chattering. The shipped model is that trial's kept checkpoint.
lathe_env/TurningRandom-v1: &rppo_random_v1
  <<: *rppo_random
  env_kwargs:
    <<: &recurrentppo_env_v1 {start: entry, reward: log, effort_weight: 0.0237, log_floor: 1.0e-8}
    randomize: {rpm_range: [1200.0, 2000.0], b_ratio_range: [0.5, 2.0], modal_spread: 0.1,
                null_bias_range: [-0.02, 0.02], position_range: [0.05, 0.95], b_reference: 1.501e-4}
  learning_rate: lin_9.23e-4
  batch_size: 512
  clip_range: 0.209
  policy_kwargs: "dict(net_arch=[64, 64], lstm_hidden_size=32, log_std_init=-6.16, ortho_init=False)"

lathe_env/Turning-v1:
  <<: *rppo_random_v1
  n_timesteps: !!float 5e5
  env_kwargs: *recurrentppo_env_v1  # the fixed condition of Turning-v1: nothing drawn
