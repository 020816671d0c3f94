# Best trial of the Optuna study 'sac_sweep' (sqlite:///runs/sweeps_v1/sac_sweep.db): trial 2, held-out score 0.20349 (baseline 0.67005; lower is better), 150000 training steps per trial.
# Sampled: learning_rate=0.0006793, gamma=0.99, batch_size=512, tau=0.02999, net_width=128, target_entropy=-4.797, env_kwargs.effort_weight=0.007075.
# Produced by `python train.py sweep --algo sac --env lathe_env/TurningRandom-v1 --spaces agents/hyperparams/search_spaces_v1.yml --trials 6 --timesteps 150000 --eval-freq 50000 --out runs/sweeps_v1 --no-progress`; n_timesteps is the base file's full budget.
# Train with: python train.py train --algo sac --env lathe_env/TurningRandom-v1 --conf-file THIS_FILE
lathe_env/TurningRandom-v1:
  n_envs: 4
  n_timesteps: 300000.0
  policy: MlpPolicy
  normalize: dict(norm_obs=True, norm_reward=True, clip_reward=10.0)
  env_kwargs:
    history: 16
    start: entry
    reward: log
    effort_weight: 0.007074893332760847
    log_floor: 1.0e-08
    randomize:
      rpm_range: [1200.0, 2000.0]
      b_ratio_range: [0.5, 2.0]
      modal_spread: 0.1
      null_bias_range: [-0.02, 0.02]
      position_range: [0.05, 0.95]
      b_reference: 0.0001501
  learning_rate: 0.0006793336602452984
  buffer_size: 300000
  batch_size: 512
  gamma: 0.99
  tau: 0.02999364510904528
  train_freq: 1
  gradient_steps: 1
  learning_starts: 4000
  policy_kwargs: dict(net_arch=[128, 128], log_std_init=-5.5)
  target_entropy: -4.796966753931629
