"""Hyperparameter files are checked against the algorithm's constructor before anything runs or is written: YAML
syntax, unknown keys, types and ranges, each a one-line ``ValueError`` naming the file and the key
(agents/sb3.py; issue 33, defect 4). No training here: these are milliseconds each."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

pytest.importorskip("stable_baselines3")

from agents.sb3 import HYPERPARAMS_DIR, read_hyperparams, setup_from_hyperparams

ENV = "lathe_env/TurningRandom-v0"
SOURCE = "my_conf.yml"
BASE: dict[str, dict[str, Any]] = {
    "ppo": {"n_envs": 2, "policy": "MlpPolicy", "n_steps": 64, "batch_size": 64, "n_epochs": 1},
    "sac": {"n_envs": 2, "policy": "MlpPolicy", "learning_starts": 64, "batch_size": 32, "buffer_size": 1000},
    "td3": {"n_envs": 2, "policy": "MlpPolicy", "learning_starts": 64, "batch_size": 32, "policy_delay": 2},
}


def refused(algo: str, **entry: Any) -> str:
    """The message of the refused entry ``BASE[algo]`` with ``entry`` on top (one line, naming the file)."""
    with pytest.raises(ValueError) as info:
        setup_from_hyperparams(algo, ENV, {**BASE[algo], **entry}, source=SOURCE)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and SOURCE in msg, msg
    return msg


@pytest.mark.parametrize(
    ("algo", "key", "value"),
    [
        ("ppo", "n_epochs", 2.5),  # used to be a TypeError in range() after the first rollout
        ("ppo", "n_steps", "abc"),
        ("ppo", "batch_size", True),
        ("ppo", "gamma", "0.99x"),
        ("ppo", "normalize_advantage", "yes please"),
        ("ppo", "policy_kwargs", [64, 64]),
        ("sac", "buffer_size", 1500.5),
        ("sac", "train_freq", "often"),
        ("ppo", "n_envs", 2.5),
        ("ppo", "n_envs", "two"),
        ("ppo", "n_timesteps", "abc"),
        ("ppo", "policy", 3),
        ("ppo", "env_kwargs", "history=16"),
        ("td3", "noise_std", "abc"),
        ("ppo", "residual_volts", "five mV"),
    ],
)
def test_a_value_of_the_wrong_type_is_refused_naming_the_key(algo: str, key: str, value: Any) -> None:
    extra = {"noise_type": "normal"} if key == "noise_std" else {}
    assert key in refused(algo, **{key: value}, **extra)


@pytest.mark.parametrize(
    ("algo", "key", "value"),
    [
        ("ppo", "gamma", 1.5),
        ("ppo", "gamma", float("nan")),
        ("ppo", "gae_lambda", -0.1),
        ("ppo", "batch_size", 0),
        ("ppo", "n_steps", -64),
        ("ppo", "n_epochs", 0),
        ("ppo", "learning_rate", -3e-4),
        ("ppo", "learning_rate", float("inf")),
        ("ppo", "learning_rate", "lin_-1e-3"),
        ("ppo", "learning_rate", "lin_abc"),
        ("ppo", "clip_range", 0.0),
        ("ppo", "ent_coef", -0.01),
        ("ppo", "max_grad_norm", 0.0),
        ("sac", "tau", 1.5),
        ("sac", "learning_starts", -1),
        ("sac", "ent_coef", "sometimes"),
        ("sac", "train_freq", 0),
        ("sac", "train_freq", [1, "fortnight"]),
        ("td3", "policy_delay", 0),
        ("ppo", "n_envs", 0),
        ("ppo", "n_timesteps", -5),
    ],
)
def test_a_value_out_of_range_is_refused_naming_the_key(algo: str, key: str, value: Any) -> None:
    assert key in refused(algo, **{key: value})


def test_an_unknown_key_is_refused_with_the_nearest_known_one() -> None:
    msg = refused("ppo", n_epoch=3)
    assert "'n_epoch'" in msg and "n_epochs" in msg and "PPO" in msg
    assert "buffer_size" in refused("ppo", buffer_size=1000)  # an off-policy key for an on-policy algorithm


@pytest.mark.parametrize("key", ["seed", "env", "device", "verbose", "tensorboard_log"])
def test_keys_train_py_sets_itself_are_refused(key: str) -> None:
    assert key in refused("ppo", **{key: 1})


def test_integral_floats_are_whole_numbers() -> None:
    # YAML writes 1e6 as !!float 1e6: a whole number where the algorithm takes an int
    setup = setup_from_hyperparams("sac", ENV, {**BASE["sac"], "buffer_size": 1e4, "n_envs": 2.0}, source=SOURCE)
    assert setup.algo_kwargs["buffer_size"] == 10_000 and isinstance(setup.algo_kwargs["buffer_size"], int)
    assert setup.n_envs == 2
    setup = setup_from_hyperparams("sac", ENV, {**BASE["sac"], "ent_coef": "auto_0.1", "train_freq": [1, "step"]})
    assert setup.algo_kwargs["ent_coef"] == "auto_0.1" and setup.algo_kwargs["train_freq"] == (1, "step")


def shipped_entries() -> list[tuple[str, str, str]]:
    """(file, algo, env id) of every entry of the shipped hyperparameter files."""
    found = []
    for path in sorted(HYPERPARAMS_DIR.glob("*.yml")):
        if path.name.startswith("search_spaces"):
            continue
        algo = path.stem.split("_")[0]
        found += [(path.name, algo, env_id) for env_id in yaml.safe_load(path.read_text())]
    return found


@pytest.mark.parametrize(("name", "algo", "env_id"), shipped_entries())
def test_every_shipped_entry_passes_the_checks(name: str, algo: str, env_id: str) -> None:
    if algo == "recurrentppo":
        pytest.importorskip("sb3_contrib")
    path = HYPERPARAMS_DIR / name
    setup_from_hyperparams(algo, env_id, read_hyperparams(algo, env_id, path), source=str(path))


@pytest.mark.parametrize(
    ("text", "where"),
    [("lathe_env/TurningRandom-v0:\n  n_envs: [2\n  n_steps: 64\n", "line 3"),
     ("lathe_env/TurningRandom-v0:\n  n_envs: 2\n n_steps: 64\n", "line 3"),
     ("lathe_env/TurningRandom-v0:\n  n_envs: 2\n  n_envs: 4\n", "line 3"),
     ("lathe_env/TurningRandom-v0:\n\tn_envs: 2\n", "line 2")],
)  # fmt: skip
def test_a_yaml_syntax_error_is_one_line_with_its_line_and_column(tmp_path: Path, text: str, where: str) -> None:
    path = tmp_path / "broken.yml"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        read_hyperparams("ppo", ENV, path)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and str(path) in msg and where in msg and "column" in msg, msg


def test_a_file_that_is_not_text_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "binary.yml"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError, match=r"binary\.yml") as info:
        read_hyperparams("ppo", ENV, path)
    assert len(str(info.value).splitlines()) == 1


def test_an_algorithm_is_looked_up_in_its_backend() -> None:
    """SB3 and SBX (its JAX port) are both backends: an algorithm only one has, or an unknown backend, is one line
    naming what exists; an SBX algorithm without sbx-rl installed names the extra to install."""
    from agents.sb3 import algo_class

    assert algo_class("sac").__module__.startswith("stable_baselines3")
    with pytest.raises(ValueError, match="unknown algorithm 'tqc' for backend sb3; known: a2c, ppo"):
        algo_class("tqc")
    with pytest.raises(ValueError, match="unknown backend 'jax'; known: sb3, sbx"):
        algo_class("sac", "jax")
    try:
        import sbx  # noqa: F401
    except ImportError:
        with pytest.raises(ValueError, match=r"needs the package 'sbx-rl' \(pip install 'lathe_env\[sbx\]'\)"):
            algo_class("tqc", "sbx")
    else:
        assert algo_class("tqc", "sbx").__name__ == "TQC"
