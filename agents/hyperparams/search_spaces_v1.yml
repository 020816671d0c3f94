# Optuna search spaces for the realistic rig (lathe_env/TurningRandom-v1): `python train.py sweep --algo ALGO
# --env lathe_env/TurningRandom-v1 --spaces agents/hyperparams/search_spaces_v1.yml`. The format is that of
# search_spaces.yml. Every range contains the file's current value (the baseline trial, --baseline): the voltage
# weight around the LQG's own weighting (0.01: 1 um of vibration as dear as 3 V), the exploration around 13 mV.
sac:
  learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
  gamma: {type: categorical, choices: [0.98, 0.99, 0.995]}
  batch_size: {type: categorical, choices: [128, 256, 512]}
  tau: {type: float, low: 0.002, high: 0.05, log: true}
  net_width: {type: categorical, choices: [64, 128, 256]}
  target_entropy: {type: float, low: -8.0, high: -2.0}
  env_kwargs.effort_weight: {type: float, low: 0.001, high: 0.1, log: true}

td3:
  learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
  gamma: {type: categorical, choices: [0.98, 0.99, 0.995]}
  batch_size: {type: categorical, choices: [128, 256, 512]}
  noise_std: {type: float, low: 0.001, high: 0.05, log: true}
  net_width: {type: categorical, choices: [64, 128, 256]}
  env_kwargs.effort_weight: {type: float, low: 0.001, high: 0.1, log: true}

ppo:
  learning_rate: {type: float, low: 5.0e-5, high: 1.0e-3, log: true}
  gamma: {type: categorical, choices: [0.99, 0.995, 0.999]}
  batch_size: {type: categorical, choices: [64, 128, 256, 512]}
  clip_range: {type: float, low: 0.1, high: 0.3}
  net_width: {type: categorical, choices: [64, 128, 256]}
  policy_kwargs.log_std_init: {type: float, low: -7.0, high: -3.0}
  env_kwargs.effort_weight: {type: float, low: 0.001, high: 0.1, log: true}

# RecurrentPPO (sb3-contrib): the PPO ranges with batch sizes dividing n_steps x n_envs = 2048, and the LSTM's width
recurrentppo:
  learning_rate: {type: float, low: 5.0e-5, high: 1.0e-3, log: true}
  gamma: {type: categorical, choices: [0.99, 0.995, 0.999]}
  batch_size: {type: categorical, choices: [128, 256, 512]}
  clip_range: {type: float, low: 0.1, high: 0.3}
  policy_kwargs.lstm_hidden_size: {type: categorical, choices: [32, 64, 128]}
  policy_kwargs.log_std_init: {type: float, low: -7.0, high: -3.0}
  env_kwargs.effort_weight: {type: float, low: 0.001, high: 0.1, log: true}
