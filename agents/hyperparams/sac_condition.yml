# SAC on TurningRandom-v1 with the programmed cutting condition in the observation (observe_condition: the spindle
# speed, the width of cut and the tool's position along the bar, what the gain-scheduled LQG is given); every other
# setting is the hand-set one sac.yml's TurningRandom-v1 entry had before the SAC sweep's settings replaced it (lr
# 3e-4, batch 256, tau 0.01, 64 units, target entropy -4, voltage weight 0.01; sac.yml's comments say why). The
# policy still sees neither the drawn modal errors nor the valve's null bias. Train:
#   python train.py train --algo sac --env lathe_env/TurningRandom-v1 --conf-file agents/hyperparams/sac_condition.yml
lathe_env/TurningRandom-v1:
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True, clip_reward=10.0)"
  env_kwargs:
    history: 16
    start: entry
    reward: log
    effort_weight: 0.01
    log_floor: 1.0e-8
    observe_condition: true
    randomize: {rpm_range: [1200.0, 2000.0], b_ratio_range: [0.5, 2.0], modal_spread: 0.1,
                null_bias_range: [-0.02, 0.02], position_range: [0.05, 0.95], b_reference: 1.501e-4}
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  learning_starts: 4000
  target_entropy: -4.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-5.5)"
