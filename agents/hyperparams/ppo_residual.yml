# PPO as a residual on the tuned cascade PID (train.py only: rl-zoo3 does not know residual_volts); see
# sac_residual.yml for the reasoning. log_std_init -2: exploration of about 0.7 mV around the PID's voltage.
lathe_env/TurningRandom-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  residual_volts: 0.005
  normalize: "dict(norm_obs=True, norm_reward=True)"
  env_kwargs: {history: 16, start: steady, reward: log}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
