"""Checkpoints that survive a kill at any stage of writing and pruning, and a resume that verifies them
(agents/checkpoints.py). Kills are injected at each stage through the ``stage`` hook, not by timing luck; each
file of a checkpoint is removed, truncated and altered in turn."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import load_script
from stable_baselines3 import SAC

from agents.checkpoints import (
    KEEP,
    CheckpointError,
    checkpoint_dirs,
    load_newest,
    verify,
    write_checkpoint,
)
from agents.sb3 import make_training_env

#: The stages of writing a checkpoint of an off-policy run with an observation normaliser, then pruning.
STAGES = ("folder", "model.zip", "vecnormalize.pkl", "replay_buffer.pkl", "state.json", "renamed",
          "prune-renamed", "pruned")  # fmt: skip
PARTS = ("model.zip", "vecnormalize.pkl", "replay_buffer.pkl", "state.json")


class Killed(BaseException):
    """A kill: nothing after it runs (not an Exception, so no handler of the code under test catches it)."""


@pytest.fixture(scope="module")
def model() -> Any:
    venv = make_training_env("lathe_env/Turning-v0", 1, 0, {"action_volts": 0.05}, {"norm_obs": True}, None)
    m = SAC("MlpPolicy", venv, learning_starts=8, batch_size=8, buffer_size=200, policy_kwargs={"net_arch": [8]})
    m.learn(16)
    return m


def at(model: Any, run: Path, step: int, **kw: Any) -> Path:
    model.num_timesteps = step
    return write_checkpoint(model, run, "sac", **kw)


def leftovers(run: Path) -> list[str]:
    return sorted(p.name for p in (run / "checkpoints").iterdir() if p.name.startswith("."))


def test_a_checkpoint_lists_its_files_and_keeps_the_one_before(model: Any, tmp_path: Path) -> None:
    for step in (100, 200, 300):
        folder = at(model, tmp_path, step)
        assert verify(folder) is None
    state = json.loads((folder / "state.json").read_text())
    assert sorted(state["files"]) == ["model.zip", "replay_buffer.pkl", "vecnormalize.pkl"]
    assert all(len(f["sha256"]) == 64 and f["bytes"] > 0 for f in state["files"].values())
    assert [s for s, _ in checkpoint_dirs(tmp_path)] == [200, 300][-KEEP:]
    assert leftovers(tmp_path) == []


def test_the_end_of_run_write_at_the_same_step_keeps_the_complete_one(model: Any, tmp_path: Path) -> None:
    first = at(model, tmp_path, 100)
    mtime = (first / "model.zip").stat().st_mtime_ns
    second = at(model, tmp_path, 100)
    assert second == first and (first / "model.zip").stat().st_mtime_ns == mtime


@pytest.mark.parametrize("stage", STAGES)
def test_a_kill_at_any_stage_loses_nothing_resumable(model: Any, tmp_path: Path, stage: str) -> None:
    at(model, tmp_path, 100)
    at(model, tmp_path, 200)

    def kill(name: str) -> None:
        if name == stage:
            raise Killed

    with pytest.raises(Killed):
        at(model, tmp_path, 300, stage=kill)
    complete = [(s, d) for s, d in checkpoint_dirs(tmp_path) if verify(d) is None]
    newest = complete[-1][0]
    assert newest == (300 if STAGES.index(stage) >= STAGES.index("renamed") else 200)
    assert len(complete) >= 1 and all(verify(d) is None for _, d in checkpoint_dirs(tmp_path))
    _, loaded = load_newest(tmp_path, lambda d: d.name, warn=pytest.fail)
    assert loaded == f"step_{newest:012d}"
    # the next write cleans what the kill left behind
    at(model, tmp_path, 400)
    assert leftovers(tmp_path) == []
    assert [s for s, _ in checkpoint_dirs(tmp_path)][-1] == 400


@pytest.mark.parametrize("part", PARTS)
@pytest.mark.parametrize("damage", ["removed", "truncated", "altered"])
def test_a_damaged_checkpoint_falls_back_to_the_one_before(model: Any, tmp_path: Path, part: str, damage: str) -> None:
    at(model, tmp_path, 100)
    newest = at(model, tmp_path, 200)
    path = newest / part
    if damage == "removed":
        path.unlink()
    elif damage == "truncated":
        path.write_bytes(path.read_bytes()[: max(1, path.stat().st_size // 2)])
    else:
        raw = bytearray(path.read_bytes())
        raw[len(raw) // 2] ^= 0xFF
        path.write_bytes(bytes(raw))
    warnings: list[str] = []
    folder, _ = load_newest(tmp_path, lambda d: None, warn=warnings.append)
    # without state.json it is no checkpoint at all (never renamed into place), but it is named, not skipped silently
    assert len(warnings) == 1 and "step_000000000200" in warnings[0] and "\n" not in warnings[0]
    assert folder.name == "step_000000000100"


def test_no_whole_checkpoint_is_refused_naming_each(model: Any, tmp_path: Path) -> None:
    for step in (100, 200):
        (at(model, tmp_path, step) / "replay_buffer.pkl").unlink()
    with pytest.raises(CheckpointError, match=r"step_000000000200: replay_buffer.pkl is missing; step_000000000100"):
        load_newest(tmp_path, lambda d: None, warn=lambda m: None)


def test_a_state_that_names_another_step_is_damaged(model: Any, tmp_path: Path) -> None:
    folder = at(model, tmp_path, 100)
    state = json.loads((folder / "state.json").read_text())
    state["num_timesteps"] = 50
    (folder / "state.json").write_text(json.dumps(state))
    assert verify(folder) == "state.json says step 50, the folder 100"


def test_a_checkpoint_that_verifies_but_does_not_load_falls_back(model: Any, tmp_path: Path) -> None:
    at(model, tmp_path, 100)
    at(model, tmp_path, 200)

    def load(folder: Path) -> str:
        if folder.name.endswith("200"):
            raise RuntimeError("unpickling failed\nsecond line")
        return folder.name

    warnings: list[str] = []
    _, loaded = load_newest(tmp_path, load, warn=warnings.append)
    assert loaded.endswith("100") and "RuntimeError: unpickling failed" in warnings[0] and "\n" not in warnings[0]


# ------------------------------------------------------------------------------------------ through train()
cli = load_script("train.py", "train_for_checkpoints")


def _conf(tmp_path: Path) -> Path:
    entry = {"n_envs": 2, "policy": "MlpPolicy", "normalize": "dict(norm_obs=True)", "n_steps": 64, "batch_size": 64,
             "n_epochs": 1, "policy_kwargs": "dict(net_arch=[8])"}  # fmt: skip
    path = tmp_path / "ppo.yml"
    path.write_text(yaml.safe_dump({"lathe_env/Turning-v0": entry}))
    return path


def _args(tmp_path: Path, *extra: str) -> list[str]:
    return ["train", "--algo", "ppo", "--env", "lathe_env/Turning-v0", "--timesteps", "128", "--out",
            str(tmp_path / "runs"), "--conf-file", str(_conf(tmp_path)), "--no-progress", "--eval-freq", "0",
            *extra]  # fmt: skip


def test_a_finished_run_is_not_overwritten_without_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # with --checkpoint-freq 0 a finished run has no checkpoint, only its model: it used to be overwritten silently
    assert cli.main(_args(tmp_path, "--checkpoint-freq", "0")) == 0
    model = next((tmp_path / "runs").glob("*/ppo_Turning-v0_seed0.zip"))
    before = model.stat().st_mtime_ns
    assert cli.main(_args(tmp_path, "--checkpoint-freq", "0")) == 2
    assert "already holds a run" in capsys.readouterr().err and model.stat().st_mtime_ns == before
    assert cli.main(_args(tmp_path, "--checkpoint-freq", "0", "--force")) == 0
    assert model.stat().st_mtime_ns != before


def test_resume_refuses_a_run_without_a_whole_checkpoint(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(_args(tmp_path, "--checkpoint-freq", "64")) == 0
    run = next((tmp_path / "runs").iterdir())
    for _, folder in checkpoint_dirs(run):
        (folder / "vecnormalize.pkl").unlink()  # the normaliser of every checkpoint gone
    assert cli.main([*_args(tmp_path, "--checkpoint-freq", "64"), "--resume", "--timesteps", "256"]) == 2
    err = capsys.readouterr().err
    assert "no complete checkpoint with all its parts" in err and "vecnormalize.pkl is missing" in err


def test_resume_needs_the_normaliser_the_run_uses(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a checkpoint whose record lists no normaliser (an old one, or edited) is damaged for a normalising run: it
    # used to resume with normalisation silently off
    assert cli.main(_args(tmp_path, "--checkpoint-freq", "64")) == 0
    run = next((tmp_path / "runs").iterdir())
    for _, folder in checkpoint_dirs(run):
        state = json.loads((folder / "state.json").read_text())
        del state["files"]["vecnormalize.pkl"]
        (folder / "state.json").write_text(json.dumps(state))
        (folder / "vecnormalize.pkl").unlink()
    assert cli.main([*_args(tmp_path, "--checkpoint-freq", "64"), "--resume", "--timesteps", "256"]) == 2
    assert "the run normalises observations but the checkpoint has no vecnormalize.pkl" in capsys.readouterr().err
