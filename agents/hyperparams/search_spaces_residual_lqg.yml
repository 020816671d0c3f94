# Optuna search space of TD3 as a residual on the scheduled LQG (agents/hyperparams/td3_residual_lqg.yml):
# `python train.py sweep --algo td3 --env lathe_env/TurningRandom-v1 --conf-file agents/hyperparams/td3_residual_lqg.yml
# --spaces agents/hyperparams/search_spaces_residual_lqg.yml`. The format is that of search_spaces.yml; every range
# contains the file's value (the baseline trial). The residual's size from 5 mV (a trim of the LQG's 34 mV RMS) to
# 100 mV, the exploration noise as a fraction of it, and slower learning rates than td3.yml's (the critic has to
# resolve a return that differs from the LQG's by a few per cent).
td3:
  learning_rate: {type: float, low: 3.0e-5, high: 1.0e-3, log: true}
  residual_volts: {type: float, low: 0.005, high: 0.1, log: true}
  noise_std: {type: float, low: 0.01, high: 0.3, log: true}
  gamma: {type: categorical, choices: [0.98, 0.99, 0.995]}
  batch_size: {type: categorical, choices: [128, 256, 512]}
  env_kwargs.effort_weight: {type: float, low: 0.001, high: 0.1, log: true}
