# SAC as a residual on the tuned cascade PID (train.py only: rl-zoo3 does not know residual_volts). The agent's
# action 1.0 adds 5 mV to the PID's voltage (the PID itself needs about 3 mV RMS), so learning starts at the PID.
# Episodes start steady (the workpiece 1 um off the equilibrium of steady cutting): every step is then about
# damping the vibration, not about the entry transient, which the return would otherwise be dominated by.
lathe_env/TurningRandom-v0:
  n_envs: 4
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  residual_volts: 0.005
  normalize: "dict(norm_obs=True, norm_reward=True, clip_reward=10.0)"
  env_kwargs: {history: 16, start: steady, reward: log}
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  learning_starts: 4000
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0)"
