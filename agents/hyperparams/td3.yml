# TD3 on the lathe (rl-zoo3 format, keyed by env id); env_kwargs as in sac.yml.
lathe_env/TurningRandom-v0: &td3_random
  n_envs: 4
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True, clip_reward=10.0)"
  env_kwargs: {history: 16, action_volts: 0.05, start: steady, reward: log}
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  gamma: 0.98
  train_freq: 1
  gradient_steps: 1
  learning_starts: 4000
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"

lathe_env/Turning-v0:
  <<: *td3_random
  n_timesteps: !!float 1e5

# The realistic rig: as sac.yml's v1 entry (the whole +-3 V range, entry starts, depths as ratios of the passive
# floor, the log reward to 0.001 um, the LQG's voltage weighting); exploration noise 0.005 of the range (15 mV:
# with 0.05 the actor ran into the +3 V end within 25k steps and stayed there). Kept after the Optuna sweep
# `python train.py sweep --algo td3 --env lathe_env/TurningRandom-v1 --spaces agents/hyperparams/search_spaces_v1.yml
# --trials 4 --timesteps 150000` (results/sweeps/td3_v1.*): its best trial at 150k steps (lr 6.8e-4, batch 512,
# 80 mV of noise, 128 units, weight 0.0117), trained for 300k steps with seed 0, ends at 0.0755 um on the
# model-selection grid where these settings reach 0.0112 um (the shipped seed 0).
lathe_env/TurningRandom-v1: &td3_random_v1
  <<: *td3_random
  env_kwargs:
    <<: &td3_env_v1 {history: 16, start: entry, reward: log, effort_weight: 0.01, log_floor: 1.0e-8}
    randomize: {rpm_range: [1200.0, 2000.0], b_ratio_range: [0.5, 2.0], modal_spread: 0.1,
                null_bias_range: [-0.02, 0.02], position_range: [0.05, 0.95], b_reference: 1.501e-4}
  noise_std: 0.005
  gamma: 0.99

lathe_env/Turning-v1:
  <<: *td3_random_v1
  n_timesteps: !!float 1e5
  env_kwargs: *td3_env_v1  # the fixed condition of Turning-v1: nothing drawn

# v2 over the plants the practical baselines do not know: as sac.yml's TurningRobust-v2 entry (its comment says
# why), with this file's v1 settings (not swept on v2).
lathe_env/TurningRobust-v2:
  <<: *td3_random_v1
  env_kwargs:
    <<: *td3_env_v1
    observe_condition: true
    randomize: {rpm_range: [1000.0, 2500.0], b_ratio_range: [0.5, 3.0], modal_spread: 0.1,
                null_bias_range: [-0.02, 0.02], position_range: [0.05, 0.95],
                plant: {kc: [0.9, 1.1], bar_zeta: [0.7, 1.5], holder_damping: [0.7, 1.5], valve_omega: [0.85, 1.15],
                        valve_play: [0.5, 1.5], supports: [clamped-pinned, clamped-clamped], latency_steps: [1, 2]}}
