# SAC on the lathe (rl-zoo3 format, keyed by env id). Read by `python train.py train --algo sac` and by
# `python -m rl_zoo3.train --algo sac --env <id> --gym-packages lathe_env --conf-file agents/hyperparams/sac.yml`.
# env_kwargs: 16 control steps of (acceleration, current) history (8 ms: more than one period of the ~150 Hz
# chatter modes, so a linear map of it can form the velocity the PID integrates), and action 1.0 = 50 mV (the
# tuned PID needs a few mV: a 10 V range would make every exploratory action a hammer blow).
lathe_env/TurningRandom-v0: &sac_random
  n_envs: 4
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True, clip_reward=10.0)"
  env_kwargs: {history: 16, action_volts: 0.05, start: steady, reward: log, effort_weight: 1000.0}
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  learning_starts: 4000
  policy_kwargs: "dict(net_arch=[64, 64])"

lathe_env/Turning-v0:
  <<: *sac_random
  n_timesteps: !!float 1e5
