# Best trial of the Optuna study 'ppo_small' (sqlite:///runs/sweeps/ppo_small.db): trial 3, held-out score 62.923 (baseline 70.101; lower is better), 40960 training steps per trial.
# Sampled: learning_rate=0.0002101, gamma=0.98, batch_size=64, ent_coef=0.008936, clip_range=0.2227, net_width=64.
# Produced by `python train.py sweep --algo ppo --trials 12 --timesteps 40960 --eval-freq 8192 --study ppo_small --no-progress`; n_timesteps is the base file's full budget.
# Train with: python train.py train --algo ppo --env lathe_env/TurningRandom-v0 --conf-file THIS_FILE
lathe_env/TurningRandom-v0:
  n_envs: 8
  n_timesteps: 1000000.0
  policy: MlpPolicy
  normalize: dict(norm_obs=True, norm_reward=True)
  env_kwargs: {history: 16, action_volts: 0.05, start: steady, reward: log}
  n_steps: 512
  batch_size: 64
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: lin_0.00021008212056068982
  clip_range: 0.2227007347017932
  ent_coef: 0.008935713276896786
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=[64, 64], log_std_init=-1.0)
