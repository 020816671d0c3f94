# Best trial of the Optuna study 'recurrentppo_sweep' (sqlite:///runs/sweeps_v1/recurrentppo_sweep.db): trial 1, held-out score 28.917 (baseline 33.65; lower is better), 200000 training steps per trial.
# Sampled: learning_rate=0.0009229, gamma=0.995, batch_size=512, clip_range=0.2093, policy_kwargs.lstm_hidden_size=32, policy_kwargs.log_std_init=-6.159, env_kwargs.effort_weight=0.02368.
# Produced by `python train.py sweep --algo recurrentppo --env lathe_env/TurningRandom-v1 --spaces agents/hyperparams/search_spaces_v1.yml --trials 2 --timesteps 200000 --eval-freq 50000 --out runs/sweeps_v1 --no-progress`; n_timesteps is the base file's full budget.
# Train with: python train.py train --algo recurrentppo --env lathe_env/TurningRandom-v1 --conf-file THIS_FILE
lathe_env/TurningRandom-v1:
  n_envs: 8
  n_timesteps: 1000000.0
  policy: MlpLstmPolicy
  normalize: dict(norm_obs=True, norm_reward=True)
  env_kwargs:
    start: entry
    reward: log
    effort_weight: 0.023683119664722224
    log_floor: 1.0e-08
    randomize:
      rpm_range: [1200.0, 2000.0]
      b_ratio_range: [0.5, 2.0]
      modal_spread: 0.1
      null_bias_range: [-0.02, 0.02]
      position_range: [0.05, 0.95]
      b_reference: 0.0001501
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_0.0009229164471241066
  clip_range: 0.2093097794458988
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=[64, 64], lstm_hidden_size=32, log_std_init=-6.159035600549872,
    ortho_init=False)
