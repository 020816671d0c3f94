"""``python train.py train`` with a bad configuration: one line on stderr naming the file and the key (or the
option), exit 2, and nothing written, before a single env step (issue 33, defects 4 and 5)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import load_script

pytest.importorskip("stable_baselines3")

ENV = "lathe_env/TurningRandom-v0"
GOOD = {"n_envs": 2, "policy": "MlpPolicy", "n_steps": 64, "batch_size": 64, "n_epochs": 1,
        "policy_kwargs": "dict(net_arch=[8])"}  # fmt: skip
cli = load_script("train.py", "train_for_errors")


def refused(tmp_path: Path, capsys: pytest.CaptureFixture[str], conf_text: str, *extra: str) -> str:
    """stderr of a PPO run with the hyperparameter file ``conf_text`` (``--timesteps 256`` unless ``extra`` gives
    a budget), checked: exit 2, one line, nothing written."""
    conf = tmp_path / "hp.yml"
    conf.write_text(conf_text)
    out = tmp_path / "runs"
    budget = () if "--timesteps" in extra or "n_timesteps" in conf_text else ("--timesteps", "256")
    args = ["train", "--algo", "ppo", "--env", ENV, *budget, "--out", str(out), "--conf-file", str(conf),
            "--no-progress", "--no-tensorboard", "--eval-freq", "0", *extra]  # fmt: skip
    code = cli.main(args)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1, err  # one line, no traceback
    assert not out.exists(), sorted(p.name for p in out.rglob("*"))  # nothing written
    return err


def entry(**changes: Any) -> str:
    return yaml.safe_dump({ENV: {**GOOD, **changes}})


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        ({"n_epochs": 2.5}, "n_epochs"),  # a TypeError after the first rollout, and a config.json left behind
        ({"n_steps": "abc"}, "n_steps"),  # one line, but it did not name the key
        ({"n_epoch": 3}, "n_epoch"),
        ({"gamma": 1.5}, "gamma"),
        ({"batch_size": 1}, "batch_size"),  # PPO's own assertion, before anything is written
        ({"env_kwargs": {"histroy": 16}}, "histroy"),
        ({"n_timesteps": 1e12}, "n_timesteps"),
    ],
)
def test_a_bad_hyperparameter_is_one_line_naming_the_file_and_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], changes: dict[str, Any], key: str
) -> None:
    err = refused(tmp_path, capsys, entry(**changes))
    assert "hp.yml" in err and key in err, err


def test_a_yaml_syntax_error_is_one_line_with_its_position(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = refused(tmp_path, capsys, f"{ENV}:\n  n_envs: [2\n  n_steps: 64\n")  # a 61-line parser traceback
    assert "hp.yml" in err and "line 3" in err and "column" in err, err


@pytest.mark.parametrize("budget", ["1e12", "1e30"])
def test_a_budget_beyond_the_sanity_limit_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], budget: str
) -> None:
    err = refused(tmp_path, capsys, entry(), "--timesteps", budget)
    assert "--timesteps" in err and "--force" in err and "sanity limit" in err, err
