"""A training run never ships stale weights, one process writes a run folder, and what a killed run left behind
is reported or cleaned (agents/training.py, agents/run_folder.py, agents/checkpoints.py; issue 33).

The held-out evaluation is replaced by a stub here (it is what costs seconds, and these tests are about the files of
the run, not its score); tiny PPO and SAC runs on TurningRandom-v0 with 2 envs and 8-unit networks.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import load_script

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.save_util import load_from_zip_file

import agents.training as training
from agents.checkpoints import checkpoint_dirs, latest_checkpoint

ROOT = Path(__file__).resolve().parents[2]
ENV = "lathe_env/TurningRandom-v0"
CONFS: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1},
    "sac": {"learning_starts": 64, "batch_size": 32, "buffer_size": 2_000, "train_freq": 1},
}
cli = load_script("train.py", "train_for_integrity")


def fake_score(model: Any, env_kwargs: dict[str, Any], algo: str, *rest: Any, **kw: Any) -> dict[str, float]:
    """A held-out evaluation that costs nothing (the score falls with the step, so every evaluation is the best)."""
    return {"rms_um": 1.0, "no_chatter": 1.0, "u_rms_V": 0.01, "score": 1.0 / (1 + model.num_timesteps)}


@pytest.fixture(autouse=True)
def cheap_evaluation(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(training, "held_out_score", fake_score)


def conf(folder: Path, algo: str) -> Path:
    entry = {"n_envs": 2, "policy": "MlpPolicy", "normalize": "dict(norm_obs=True, norm_reward=True)",
             "env_kwargs": {"action_volts": 0.05}, "policy_kwargs": "dict(net_arch=[8])", **CONFS[algo]}  # fmt: skip
    path = folder / f"{algo}.yml"
    path.write_text(yaml.safe_dump({ENV: entry}))
    return path


def args(algo: str, out: Path, timesteps: int, *extra: str) -> list[str]:
    return ["train", "--algo", algo, "--env", ENV, "--timesteps", str(timesteps), "--out", str(out), "--conf-file",
            str(conf(out.parent, algo)), "--no-progress", "--no-tensorboard", "--eval-freq", "0",
            "--checkpoint-freq", "128", *extra]  # fmt: skip


def weights(path: Path) -> dict[str, np.ndarray]:
    """The policy parameters stored in an SB3 model file."""
    _, params, _ = load_from_zip_file(path, device="cpu")
    assert params is not None
    return {k: v.detach().numpy().copy() for k, v in params["policy"].items()}


def same_weights(a: Path, b: Path) -> bool:
    wa, wb = weights(a), weights(b)
    return wa.keys() == wb.keys() and all(np.array_equal(wa[k], wb[k]) for k in wa)


def digest(folder: Path) -> dict[str, str]:
    """SHA-256 of every file under ``folder`` (what a no-op must leave as it was)."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != ".lock"}  # fmt: skip


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Path]]:
    """One finished run per algorithm (256 steps, a checkpoint every 128: one at the last step); copy before
    changing it."""
    runs = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(training, "held_out_score", fake_score)
        for algo in CONFS:
            out = tmp_path_factory.mktemp(algo) / "runs"
            assert cli.main(args(algo, out, 256)) == 0
            runs[algo] = out
    yield runs


def copy_run(src: Path, tmp_path: Path) -> tuple[Path, Path]:
    """A copy of a finished ``runs`` folder: (out, run folder)."""
    out = tmp_path / "runs"
    shutil.copytree(src, out)
    return out, next(out.iterdir())


# ------------------------------------------------------------------------------------- defect 1: stale weights
@pytest.mark.parametrize("algo", list(CONFS))
def test_the_final_checkpoint_holds_the_final_models_weights(algo: str, finished: dict[str, Path]) -> None:
    run = next(finished[algo].iterdir())
    newest = latest_checkpoint(run)
    assert newest is not None and newest.name == f"step_{256:012d}"
    # the checkpoint of the last step is written after the last gradient update, not before it
    assert same_weights(newest / "model.zip", run / f"{run.name}.zip")


@pytest.mark.parametrize("algo", list(CONFS))
def test_resuming_a_finished_run_is_a_no_op_that_says_so(
    algo: str, finished: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, run = copy_run(finished[algo], tmp_path)
    before = digest(run)
    assert cli.main([*args(algo, out, 256), "--resume"]) == 0
    captured = capsys.readouterr()
    assert "already finished" in captured.out + captured.err
    assert digest(run) == before  # nothing trained, nothing rewritten


@pytest.mark.parametrize("algo", list(CONFS))
def test_a_run_killed_before_its_final_model_resumes_to_the_trained_weights(
    algo: str, finished: dict[str, Path], tmp_path: Path
) -> None:
    out, run = copy_run(finished[algo], tmp_path)
    model = run / f"{run.name}.zip"
    trained = tmp_path / "trained.zip"
    shutil.copyfile(model, trained)
    # killed while writing the final model: the new file never replaced the old name (atomic), a temporary remains
    model.unlink()
    model.with_suffix(".json").unlink()
    (run / f".{model.name}.k1ll3d.tmp.zip").write_bytes(b"half a model")
    assert cli.main([*args(algo, out, 256), "--resume"]) == 0
    assert same_weights(model, trained)
    assert not list(run.glob(".*.tmp*"))


# ------------------------------------------------------------------------------------- defect 2: one writer
HOLD = """
import sys, time
from pathlib import Path
from agents.run_folder import hold_run
with hold_run(Path(sys.argv[1])):
    print("held", flush=True)
    time.sleep(60)
"""


def test_a_second_writer_of_a_run_folder_is_refused_naming_the_holder(
    finished: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, run = copy_run(finished["ppo"], tmp_path)
    partial = run / "checkpoints" / f".step_{384:012d}.partial"  # the holder's checkpoint being written
    partial.mkdir()
    before = digest(run)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(run)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        for extra in (("--force",), ("--resume",)):
            assert cli.main([*args("ppo", out, 384), *extra]) == 2
            err = capsys.readouterr().err.strip()
            assert len(err.splitlines()) == 1, err
            assert f"pid {holder.pid}" in err and str(run) in err
        assert digest(run) == before and partial.is_dir()  # the holder's files untouched
    finally:
        holder.kill()
        holder.wait()
    # the lock dies with its holder (a SIGKILL too): the folder is free again
    assert cli.main([*args("ppo", out, 256), "--resume"]) == 0


# ------------------------------------------------------------------------------------- defect 6: smaller items
def test_resume_reports_a_newer_checkpoint_without_state_json(
    finished: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, run = copy_run(finished["ppo"], tmp_path)
    broken = run / "checkpoints" / f"step_{384:012d}"
    broken.mkdir()
    (broken / "model.zip").write_bytes(b"a model without its state.json")
    assert cli.main([*args("ppo", out, 256), "--resume"]) == 0
    err = capsys.readouterr().err
    assert str(broken) in err and "state.json" in err
    assert [s for s, _ in checkpoint_dirs(run)] == [128, 256]


def test_leftover_temporary_files_of_a_killed_run_are_removed(finished: dict[str, Path], tmp_path: Path) -> None:
    out, run = copy_run(finished["ppo"], tmp_path)
    left = [run / f".{run.name}_curve.png.x1y2z3.tmp.png", run / ".evaluations.csv.abcdef.tmp",
            run / "best" / f".{run.name}.zip.q9.tmp.zip"]  # fmt: skip
    for path in left:
        path.write_bytes(b"half")
    mine = run / "notes.tmp.txt"  # a user's file: not a temporary of ours
    mine.write_text("keep me")
    assert cli.main([*args("ppo", out, 256), "--resume"]) == 0
    assert not any(p.exists() for p in left) and mine.read_text() == "keep me"


def test_save_to_that_cannot_be_written_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "a_file").write_text("not a folder")
    out = tmp_path / "runs"
    t0 = time.perf_counter()
    assert cli.main([*args("ppo", out, 256), "--save-to", str(tmp_path / "a_file" / "models")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--save-to" in err and "a_file" in err, err
    assert not out.exists() and time.perf_counter() - t0 < 5


# ------------------------------------------------------------------------------------- defect 5: budgets
@pytest.mark.parametrize("budget", ["1e12", "1e30"])
def test_a_budget_beyond_the_sanity_limit_is_refused_without_force(
    budget: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "runs"
    assert cli.main(args("ppo", out, 1, "--timesteps", budget)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--timesteps" in err and "--force" in err, err
    assert not out.exists()


def test_force_lets_a_budget_pass_the_sanity_limit() -> None:
    with pytest.raises(ValueError, match="sanity limit"):
        training.check_budget(10**12, force=False, source="--timesteps")
    training.check_budget(10**12, force=True, source="--timesteps")  # no error
    training.check_budget(training.MAX_TIMESTEPS, force=False, source="--timesteps")
