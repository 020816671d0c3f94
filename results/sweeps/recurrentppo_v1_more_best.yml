# Best trial of the Optuna study 'recurrentppo_v1_more' (sqlite:///runs/sweeps_rppo/recurrentppo_v1_more.db): trial 3, held-out score 33.664 (baseline 33.761; lower is better), 100000 training steps per trial.
# Sampled: learning_rate=0.0007215, gamma=0.99, batch_size=128, clip_range=0.1673, policy_kwargs.lstm_hidden_size=128, policy_kwargs.log_std_init=-4.113, env_kwargs.effort_weight=0.003333.
# Produced by `python train.py sweep --algo recurrentppo --env lathe_env/TurningRandom-v1 --spaces agents/hyperparams/search_spaces_v1.yml --study recurrentppo_v1_more --trials 6 --timesteps 100000 --eval-freq 50000 --seed 1 --out runs/sweeps_rppo`; n_timesteps is the base file's full budget.
# Train with: python train.py train --algo recurrentppo --env lathe_env/TurningRandom-v1 --conf-file THIS_FILE
lathe_env/TurningRandom-v1:
  n_envs: 8
  n_timesteps: 1000000.0
  policy: MlpLstmPolicy
  normalize: dict(norm_obs=True, norm_reward=True)
  env_kwargs:
    start: entry
    reward: log
    effort_weight: 0.0033328568274866763
    log_floor: 1.0e-08
    randomize:
      rpm_range: [1200.0, 2000.0]
      b_ratio_range: [0.5, 2.0]
      modal_spread: 0.1
      null_bias_range: [-0.02, 0.02]
      position_range: [0.05, 0.95]
      b_reference: 0.0001501
  n_steps: 256
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_0.0007215491075836707
  clip_range: 0.16726784663631591
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=[64, 64], lstm_hidden_size=128, log_std_init=-4.112998586252559,
    ortho_init=False)
