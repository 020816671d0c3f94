# SAC on the lathe (rl-zoo3 format, keyed by env id). Read by `python train.py train --algo sac` and by
# `python -m rl_zoo3.train --algo sac --env <id> --gym-packages lathe_env --conf-file agents/hyperparams/sac.yml`.
# env_kwargs: 16 control steps of (acceleration, current) history (8 ms: more than one period of the ~150 Hz
# chatter modes, so a linear map of it can form the velocity the PID integrates); action 1.0 = 10 mV (the tuned
# PID needs about 3 mV RMS: on a 10 V range every exploratory action is a hammer blow, and on 50 mV SAC's
# exploration noise alone costs more voltage than the PID uses); episodes start steady (1 um off the cutting
# equilibrium: every step is about damping, not about the entry transient); reward "log" (its return measures the
# decay rate at every amplitude, see TurningEnv); effort_weight 1e4 weighs the voltage against the vibration
# (the default 0.01 is negligible at millivolts; with 1e4, 3 mV costs as much as 0.3 um of vibration).
# Measured, seed 0 at 2e5 steps: benchmark RMS 0.067 um at 2.1 mV (the PID: 0.346 um at 3.0 mV); with a 50 mV
# range and effort 1e3: 0.103 um at 7.9 mV.
lathe_env/TurningRandom-v0: &sac_random
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True, clip_reward=10.0)"
  env_kwargs: {history: 16, action_volts: 0.01, start: steady, reward: log, effort_weight: 10000.0}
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

# The realistic rig: the amplifier's whole +-3 V range (the v1 valve is sized so that it is useful: the PID's
# entry transient peaks near 1 V), episodes from tool entry (where the benchmark starts), TurningRandom-v1's draws
# (position along the bar, null bias, modal errors) with the depths as ratios of the passive floor (b_reference =
# 0.1501 mm, the v1 protocol's): with the local limit, 16 % of the episodes cut near the bar's stiff ends at up to
# 2 x 1.3 mm and chatter at the tool's mode above the 1 kHz Nyquist frequency, which no action can help.
# Reward "log" with a floor of 1e-8 (0.001 um: the old 1e-4 made everything below 0.1 um free, and the LQG holds
# 0.003 um). log_std_init -5.5 starts the Gaussian at about 0.004 x 3 V = 13 mV before the squash (the default
# keeps 0.27 V of exploration noise, more than the LQG's whole 34 mV); gamma 0.99.
# The learning rate, batch, tau, width, target entropy and voltage weight are the best trial (2) of the Optuna
# sweep `python train.py sweep --algo sac --env lathe_env/TurningRandom-v1 --spaces
# agents/hyperparams/search_spaces_v1.yml --trials 6 --timesteps 150000 --eval-freq 50000` (results/sweeps/sac_v1.*),
# rounded to 3 digits: held-out score 0.203 against 0.670 for the hand-set start (lr 3e-4, batch 256, tau 0.01,
# 64 units, target entropy -4, the LQG's weight 0.01: 1 um of vibration costs as much as 3 V). Trained for 300k
# steps with seed 0 these settings reach 0.0162 um on the model-selection grid at 200k and 0.0215 at 300k (the
# hand-set seed 0: 0.061 at 200k), so the budget is 200k steps.
lathe_env/TurningRandom-v1: &sac_random_v1
  <<: *sac_random
  n_timesteps: !!float 2e5
  env_kwargs:
    <<: &sac_env_v1 {history: 16, start: entry, reward: log, effort_weight: 0.00707, log_floor: 1.0e-8}
    randomize: {rpm_range: [1200.0, 2000.0], b_ratio_range: [0.5, 2.0], modal_spread: 0.1,
                null_bias_range: [-0.02, 0.02], position_range: [0.05, 0.95], b_reference: 1.501e-4}
  learning_rate: !!float 6.79e-4
  batch_size: 512
  gamma: 0.99
  tau: 0.03
  target_entropy: -4.8
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-5.5)"

lathe_env/Turning-v1:
  <<: *sac_random_v1
  n_timesteps: !!float 1e5
  env_kwargs: *sac_env_v1  # the fixed condition of Turning-v1: nothing drawn

# The cutting process as it is (v2: force noise, Kienzle law, hardness along the bar) over plants the practical
# baselines do not know (TurningRobust-v2 draws the material, the dampings, the valve, the supports and the latency:
# lathe_env.envs.plant_spread.ROBUST_V2), over the machinist's whole speed range and up to 3 x the local passive
# limit, with the programmed speed, width of cut and tool position observed (what the CNC knows; the scheduled
# LQG is given the same). Otherwise the v1 entry's settings (not swept on v2). Model selection by the machinist's
# score (agents/pass_selection.py):
#   python train.py train --algo sac --env lathe_env/TurningRobust-v2 --selection machinist --ship best
lathe_env/TurningRobust-v2: &sac_robust_v2
  <<: *sac_random_v1
  n_timesteps: !!float 2e5
  env_kwargs:
    <<: *sac_env_v1
    observe_condition: true
    randomize: {rpm_range: [1000.0, 2500.0], b_ratio_range: [0.5, 3.0], modal_spread: 0.1,
                null_bias_range: [-0.02, 0.02], position_range: [0.05, 0.95],
                plant: {kc: [0.9, 1.1], bar_zeta: [0.7, 1.5], holder_damping: [0.7, 1.5], valve_omega: [0.85, 1.15],
                        valve_play: [0.5, 1.5], supports: [clamped-pinned, clamped-clamped], latency_steps: [1, 2]}}
