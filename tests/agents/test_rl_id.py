"""The RL-ready id: its defaults are the env options the shipped agents learned on."""

from __future__ import annotations

import lathe_env


def test_the_rl_ready_id_has_the_options_the_shipped_sac_learned_on() -> None:
    """``lathe_env/TurningRL-v0`` is TurningRandom-v0 with sac.yml's env options, so its defaults are what an agent
    learns on; a shipped SAC model's record carries the same options."""
    import json
    from pathlib import Path

    import gymnasium as gym

    from agents.sb3 import read_hyperparams

    hp = read_hyperparams("sac", "lathe_env/TurningRandom-v0")
    assert dict(hp["env_kwargs"]) == lathe_env.RL_OPTIONS_V0
    env = gym.make("lathe_env/TurningRL-v0")
    cfg = env.unwrapped.config
    assert cfg.randomize is not None
    assert {k: getattr(cfg, k) for k in lathe_env.RL_OPTIONS_V0} == lathe_env.RL_OPTIONS_V0
    record = json.loads(Path("models/sac_TurningRandom-v0_seed0.json").read_text(encoding="utf-8"))
    saved = record["env_kwargs"]
    assert {k: saved[k] for k in lathe_env.RL_OPTIONS_V0} == lathe_env.RL_OPTIONS_V0
    obs, _ = env.reset(seed=0)
    assert obs.shape == (32,)
