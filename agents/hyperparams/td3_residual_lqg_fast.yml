# The residual TD3 on the practical LQG (td3_residual_lqg.yml's TurningRobust-v2 entry) with a learning rate ten
# times larger (3.56e-4 instead of 3.56e-5), everything else the same. At the v1 sweep's rate the residual's
# selection score stayed the LQG's own over 200k steps (8.69 cm^3/min at 100k and 200k, the LQG's 8.71): the actor
# did not move. This entry asks whether a residual that moves fixes the practical LQG where it breaks (its current
# and roundness on the drawn plants of the selection set: agents/pass_selection.py):
#   python train.py train --algo td3 --backend sbx --env lathe_env/TurningRobust-v2 --conf-file
#   agents/hyperparams/td3_residual_lqg_fast.yml --selection machinist --ship best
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
  learning_rate: !!float 3.56e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  learning_starts: 4000
  noise_type: normal
  noise_std: 0.251
  policy_kwargs: "dict(net_arch=[64, 64])"
