# TD3 as a residual on the scheduled LQG of the realistic rig (train.py only: rl-zoo3 does not know residual_volts
# or residual_on; agents/residual.py). The agent's action 1.0 adds residual_volts to the LQG's voltage (the LQG
# itself sends about 34 mV RMS on the v1 benchmark), so an agent whose action is 0 is the LQG, and learning starts
# there. The LQG is scheduled on each episode's programmed speed, width of cut and tool position, and its Kalman
# filter is told the summed voltage. Otherwise as td3.yml's v1 entry: entry starts, TurningRandom-v1's draws with
# the depths as ratios of the passive floor, the log reward to 0.001 um.
# The settings are the best trial (7) of the Optuna sweep `python train.py sweep --algo td3 --env
# lathe_env/TurningRandom-v1 --conf-file agents/hyperparams/td3_residual_lqg.yml --spaces
# agents/hyperparams/search_spaces_residual_lqg.yml --study td3_residual_lqg --trials 12 --timesteps 100000
# --eval-freq 25000` (results/sweeps/td3_residual_lqg.*), rounded to 3 digits: 0.00333 um on the model-selection
# grid, where the LQG alone scores 0.00344. The sweep's baseline trial, this file's first hand-set values (50 mV,
# learning rate 1e-3, noise 0.1 of the range = 5 mV, effort weight 0.01), ended at 0.00710 um: at the default
# learning rate the actor leaves the LQG within 75k steps and does worse.
# python train.py train --algo td3 --env lathe_env/TurningRandom-v1 --conf-file agents/hyperparams/td3_residual_lqg.yml
#   --out runs/residual_lqg --save-to models/residual_lqg
lathe_env/TurningRandom-v1:
  n_envs: 4
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  residual_volts: 0.0727
  residual_on: lqg
  normalize: "dict(norm_obs=True, norm_reward=True, clip_reward=10.0)"
  env_kwargs:
    history: 16
    start: entry
    reward: log
    effort_weight: 0.00358
    log_floor: 1.0e-8
    randomize: {rpm_range: [1200.0, 2000.0], b_ratio_range: [0.5, 2.0], modal_spread: 0.1,
                null_bias_range: [-0.02, 0.02], position_range: [0.05, 0.95], b_reference: 1.501e-4}
  learning_rate: !!float 3.56e-5
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  learning_starts: 4000
  noise_type: normal
  noise_std: 0.251
  policy_kwargs: "dict(net_arch=[64, 64])"

# v2 over the plants the practical LQG does not know (TurningRobust-v2's ROBUST_V2: the LQG under the residual is
# designed on the nominal model, so this is the residual on the practical baseline), the condition observed, as
# sac.yml's TurningRobust-v2 entry; otherwise the v1 entry's settings (not swept on v2):
#   python train.py train --algo td3 --env lathe_env/TurningRobust-v2 --conf-file
#   agents/hyperparams/td3_residual_lqg.yml --selection machinist --ship best
lathe_env/TurningRobust-v2:
  n_envs: 4
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  residual_volts: 0.0727
  residual_on: lqg
  normalize: "dict(norm_obs=True, norm_reward=True, clip_reward=10.0)"
  env_kwargs:
    history: 16
    start: entry
    reward: log
    effort_weight: 0.00358
    log_floor: 1.0e-8
    observe_condition: true
    randomize: {rpm_range: [1000.0, 2500.0], b_ratio_range: [0.5, 3.0], modal_spread: 0.1,
                null_bias_range: [-0.02, 0.02], position_range: [0.05, 0.95],
                plant: {kc: [0.9, 1.1], bar_zeta: [0.7, 1.5], holder_damping: [0.7, 1.5], valve_omega: [0.85, 1.15],
                        valve_play: [0.5, 1.5], supports: [clamped-pinned, clamped-clamped], latency_steps: [1, 2]}}
  learning_rate: !!float 3.56e-5
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  learning_starts: 4000
  noise_type: normal
  noise_std: 0.251
  policy_kwargs: "dict(net_arch=[64, 64])"
