"""A shipped model whose record was edited is refused in one line that says what is wrong, not scored on the wrong
observations (agents/policy_files.py; issue 33, defects 3 and 6), and actions the env cannot take are refused
(defect 5, the env's part)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from conftest import load_script

pytest.importorskip("stable_baselines3")

from agents.policy_files import load_policy

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "models" / "ppo_TurningRandom-v1_seed0.zip"  # normalises observations (its hyperparams say so)
cli = load_script("train.py", "train_for_records")


def edited(tmp_path: Path, edit: Any) -> Path:
    """A copy of the shipped model whose record went through ``edit(record)``."""
    model = tmp_path / SHIPPED.name
    shutil.copyfile(SHIPPED, model)
    record = json.loads(SHIPPED.with_suffix(".json").read_text())
    edit(record)
    model.with_suffix(".json").write_text(json.dumps(record))
    return model


def one_line_error(path: Path) -> str:
    with pytest.raises(ValueError) as info:
        load_policy(path)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and str(path.with_suffix(".json")) in msg, msg
    return msg


@pytest.mark.parametrize("how", ["removed", "null"])
def test_a_normalising_record_without_its_statistics_is_refused(tmp_path: Path, how: str) -> None:
    def drop(record: dict[str, Any]) -> None:
        if how == "removed":
            del record["normalization"]
        else:
            record["normalization"] = None

    msg = one_line_error(edited(tmp_path, drop))
    assert "normaliz" in msg and "norm_obs" in msg


def test_a_record_that_does_not_normalise_needs_no_statistics(tmp_path: Path) -> None:
    def plain(record: dict[str, Any]) -> None:
        record["hyperparams"]["normalize"] = "dict(norm_obs=False, norm_reward=True)"
        record["normalization"] = None

    assert load_policy(edited(tmp_path, plain)).normalization is None


def test_evaluate_refuses_it_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = edited(tmp_path, lambda r: r.pop("normalization"))
    args = ["evaluate", "--policy", str(model), "--reduced", "--out", str(tmp_path / "out")]
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "normaliz" in err, err
    assert not (tmp_path / "out").exists()


def test_a_record_edited_from_rig_1_to_rig_0_is_refused_naming_the_version(tmp_path: Path) -> None:
    def to_v0(record: dict[str, Any]) -> None:
        record["env_config"]["version"] = 0

    model = edited(tmp_path, to_v0)
    with pytest.raises(ValueError) as info:
        load_policy(model)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and str(model) in msg, msg
    assert "rig version 0" in msg and "rig version 1" in msg, msg
