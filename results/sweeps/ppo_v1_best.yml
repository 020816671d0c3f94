# Best trial of the Optuna study 'ppo_sweep' (sqlite:///runs/sweeps_v1/ppo_sweep.db): trial 1, held-out score 29.907 (baseline 33.696; lower is better), 300000 training steps per trial.
# Sampled: learning_rate=0.0009229, gamma=0.995, batch_size=256, clip_range=0.2815, net_width=64, policy_kwargs.log_std_init=-4.251, env_kwargs.effort_weight=0.001355.
# Produced by `python train.py sweep --algo ppo --env lathe_env/TurningRandom-v1 --spaces agents/hyperparams/search_spaces_v1.yml --trials 8 --timesteps 300000 --eval-freq 50000 --out runs/sweeps_v1 --no-progress`; n_timesteps is the base file's full budget.
# Train with: python train.py train --algo ppo --env lathe_env/TurningRandom-v1 --conf-file THIS_FILE
lathe_env/TurningRandom-v1:
  n_envs: 8
  n_timesteps: 1000000.0
  policy: MlpPolicy
  normalize: dict(norm_obs=True, norm_reward=True)
  env_kwargs:
    history: 16
    start: entry
    reward: log
    effort_weight: 0.0013551098885601573
    log_floor: 1.0e-08
    randomize:
      rpm_range: [1200.0, 2000.0]
      b_ratio_range: [0.5, 2.0]
      modal_spread: 0.1
      null_bias_range: [-0.02, 0.02]
      position_range: [0.05, 0.95]
      b_reference: 0.0001501
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_0.0009229164471241066
  clip_range: 0.2815008925144312
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=[64, 64], log_std_init=-4.251122181268494)
