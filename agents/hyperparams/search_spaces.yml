# Optuna search spaces of `python train.py sweep --algo ALGO` (agents/sweep/), one mapping per algorithm:
#
#     name: {type: float, low: L, high: H, log: false, step: null}   # trial.suggest_float
#     name: {type: int, low: L, high: H, log: false, step: 1}        # trial.suggest_int
#     name: {type: categorical, choices: [a, b, c]}                  # trial.suggest_categorical
#
# RL names are keys of the algorithm's entry in <algo>.yml (rl-zoo3 format); the sampled value replaces the file's
# (a "lin_<v>" learning-rate schedule stays linear, from the sampled start). Special names:
#   env_kwargs.<key>     an env option (TurningEnv keyword) inside env_kwargs
#   policy_kwargs.<key>  a keyword of the policy_kwargs "dict(...)" string
#   net_width            the width of every hidden layer of policy_kwargs net_arch (the depth stays the file's)
# The best trial is written as a hyperparameter file of the same format (<out>/<study>_best.yml). With --baseline
# (default) the study's first trial is the current setting (the file's values, the shipped PID gains): every range
# here contains it, so the sweep always reports the best trial against it.
#
# PID: the tuner's coordinates of agents/tuning/pid.py (_SPACE, _KP_I): signed-log z in [-1, 1] for the outer loop,
# gain = sign(z) 10^(lo + (hi - lo) |z|) with (lo, hi) = (-8, -4) for kp_a, (-5, 0) for ki_a, (-11, -7) for kd_a,
# and log10 of the inner gain kp_i (tuner bounds 1 to 2.8, below the discrete limit of the current loop).
# The ranges here are the shipped gains of agents/pid_gains.json (z = -0.117, -0.667, 0.192; log10 kp_i = 1.99)
# +- 0.25 (one decade of kp_a and kd_a, 1.25 of ki_a), signs as shipped except where the range crosses zero
# (z near 0 is a gain of about 10^lo, i.e. off). Widen them up to the tuner bounds for a global search. The
# objective is agents.pid.tune's (analytic stability gain and training-condition ratios, capped), negated.
pid:
  z_kp_a: {type: float, low: -0.37, high: 0.13}
  z_ki_a: {type: float, low: -0.92, high: -0.42}
  z_kd_a: {type: float, low: -0.06, high: 0.44}
  log10_kp_i: {type: float, low: 1.5, high: 2.5}

sac:
  learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
  gamma: {type: categorical, choices: [0.95, 0.98, 0.99, 0.995]}
  batch_size: {type: categorical, choices: [64, 128, 256, 512]}
  tau: {type: float, low: 0.002, high: 0.05, log: true}
  net_width: {type: categorical, choices: [32, 64, 128, 256]}
  env_kwargs.effort_weight: {type: float, low: 100.0, high: 10000.0, log: true}

td3:
  learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
  gamma: {type: categorical, choices: [0.95, 0.98, 0.99, 0.995]}
  batch_size: {type: categorical, choices: [64, 128, 256, 512]}
  noise_std: {type: float, low: 0.02, high: 0.5, log: true}
  net_width: {type: categorical, choices: [32, 64, 128, 256]}

ppo:
  learning_rate: {type: float, low: 5.0e-5, high: 1.0e-3, log: true}
  gamma: {type: categorical, choices: [0.98, 0.99, 0.995, 0.999]}
  batch_size: {type: categorical, choices: [64, 128, 256, 512]}  # divides n_steps x n_envs = 4096
  ent_coef: {type: float, low: 0.0, high: 0.01}
  clip_range: {type: float, low: 0.1, high: 0.3}
  net_width: {type: categorical, choices: [32, 64, 128, 256]}

# RecurrentPPO (sb3-contrib): batch sizes dividing n_steps x n_envs = 2048, and the LSTM's width
recurrentppo:
  learning_rate: {type: float, low: 5.0e-5, high: 1.0e-3, log: true}
  gamma: {type: categorical, choices: [0.98, 0.99, 0.995, 0.999]}
  batch_size: {type: categorical, choices: [64, 128, 256, 512]}
  clip_range: {type: float, low: 0.1, high: 0.3}
  policy_kwargs.lstm_hidden_size: {type: categorical, choices: [32, 64, 128]}
