# Best trial of the Optuna study 'td3_residual_lqg' (sqlite:///runs/sweeps_residual/td3_residual_lqg.db): trial 7, held-out score 0.0033325 (baseline 0.0070959; lower is better), 100000 training steps per trial.
# Sampled: learning_rate=3.561e-05, residual_volts=0.07272, noise_std=0.2508, gamma=0.99, batch_size=256, env_kwargs.effort_weight=0.003576.
# Produced by `python train.py sweep --algo td3 --env lathe_env/TurningRandom-v1 --conf-file agents/hyperparams/td3_residual_lqg.yml --spaces agents/hyperparams/search_spaces_residual_lqg.yml --study td3_residual_lqg --trials 12 --timesteps 100000 --eval-freq 25000 --out runs/sweeps_residual --no-progress`; n_timesteps is the base file's full budget.
# Train with: python train.py train --algo td3 --env lathe_env/TurningRandom-v1 --conf-file THIS_FILE
lathe_env/TurningRandom-v1:
  n_envs: 4
  n_timesteps: 200000.0
  policy: MlpPolicy
  residual_volts: 0.072724008797442
  residual_on: lqg
  normalize: dict(norm_obs=True, norm_reward=True, clip_reward=10.0)
  env_kwargs:
    history: 16
    start: entry
    reward: log
    effort_weight: 0.003575918552843324
    log_floor: 1.0e-08
    randomize:
      rpm_range: [1200.0, 2000.0]
      b_ratio_range: [0.5, 2.0]
      modal_spread: 0.1
      null_bias_range: [-0.02, 0.02]
      position_range: [0.05, 0.95]
      b_reference: 0.0001501
  learning_rate: 3.560949129625098e-05
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  learning_starts: 4000
  noise_type: normal
  noise_std: 0.25078922663880066
  policy_kwargs: dict(net_arch=[64, 64])
