"""The recipes of ``docs/evaluate-your-controller.md`` run exactly as the page writes them: its files are written
from the page's code blocks (a block whose first line is ``# NAME.py``) into a fresh folder and its shell lines run
there, with the project's environment first on ``PATH`` (as ``source .venv/bin/activate`` puts it). A line without
``--reduced`` scores the whole protocol (minutes), so it is parsed and resolved (the policy loaded, the rig
chosen) instead of run to the end."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "evaluate-your-controller.md"
BLOCK = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)


def _blocks(kind: str) -> list[str]:
    return [body for lang, body in BLOCK.findall(DOC.read_text(encoding="utf-8")) if lang == kind]


def _files() -> dict[str, str]:
    """The page's files: its python blocks that start with ``# NAME.py``."""
    out = {}
    for body in _blocks("python"):
        m = re.match(r"# (\w+\.py)\b", body)
        if m:
            out[m.group(1)] = body
    return out


def _commands(name: str) -> list[str]:
    """The shell lines of the block that uses ``name`` (comments dropped)."""
    block = next(b for b in _blocks("sh") if name in b)
    lines = [line.split("  #")[0].strip() for line in block.splitlines()]
    return [line for line in lines if line]


def _run(line: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    env["OMP_NUM_THREADS"] = "1"
    env.pop("PYTHONPATH", None)  # the page's lines set what they need
    return subprocess.run(line, shell=True, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def _resolve(line: str, cwd: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[str, int, int]:
    """A ``lathe-env evaluate`` line parsed and resolved in-process: (policy name, rig version, runs)."""
    from lathe_env.cli import build_parser
    from lathe_env.cli.common import protocol
    from lathe_env.cli.evaluate import EvaluateArgs, resolve

    words = shlex.split(line)
    if words[0] == "PYTHONPATH=.":
        monkeypatch.syspath_prepend(str(cwd))
        words = words[1:]
    for name in [k for k, m in sys.modules.items() if (getattr(m, "__file__", None) or "").startswith(str(cwd))]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.delitem(sys.modules, "my_controller", raising=False)  # another test's module of that name
    assert words[:2] == ["lathe-env", "evaluate"], line
    ns = build_parser().parse_args(words[1:])
    cfg = EvaluateArgs(**{k: v for k, v in vars(ns).items() if k != "command"})
    monkeypatch.chdir(cwd)
    lp, version = resolve(cfg)
    return lp.name, version, protocol(cfg.reduced, version).n_runs


def _table_row(out: str, name: str) -> list[str]:
    row = next(line for line in out.splitlines() if line.startswith(f"| {name} |"))
    return [c.strip() for c in row.strip("|").split("|")]


def test_the_own_controller_recipe(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    files = _files()
    (tmp_path / "my_controller.py").write_text(files["my_controller.py"])
    lines = _commands("my_controller:AccelerationFeedback")
    assert len(lines) == 3 and sum("--reduced" in line for line in lines) == 1, lines
    for line in lines:
        if "--reduced" in line:
            done = _run(line, tmp_path)
            assert done.returncode == 0, done.stderr[-2000:]
            assert "scoring AccelerationFeedback on rig version 2 (Turning-v2), 8 runs" in done.stdout
            # gain 0: the passive holder's runs, number for number (steady RMS and peak)
            mine, passive = _table_row(done.stdout, "AccelerationFeedback"), _table_row(done.stdout, "passive")
            assert mine[1:3] == passive[1:3]
            assert (tmp_path / "runs" / "evaluate" / "eval_AccelerationFeedback.csv").is_file()
        else:
            name, version, n_runs = _resolve(line, tmp_path, monkeypatch)
            assert (name, n_runs) == ("AccelerationFeedback", 180)
            assert version == (1 if "Turning-v1" in line else 2)


def test_the_decoding_snippet_reads_the_acceleration() -> None:
    """The page's ``rig.decode`` example (no file of its own) acts on a Turning-v2 observation, in [-1, 1]."""
    import gymnasium as gym

    snippet = next(b for b in _blocks("python") if "rig.decode" in b)
    ns: dict[str, object] = {"np": np}
    exec(snippet, ns)  # the page's own code
    env = gym.make("lathe_env/Turning-v2")
    obs, _ = env.reset(seed=0)
    for _ in range(200):  # into the cut: a real acceleration
        obs, *_ = env.step(np.zeros(1, np.float32))
    action, _ = ns["predict"](obs[None, :])  # type: ignore[operator]
    assert action.shape == (1, 1) and action.dtype == np.float32 and abs(float(action[0, 0])) <= 1.0


def test_the_own_sb3_model_recipe(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    (tmp_path / "train_mine.py").write_text(_files()["train_mine.py"])
    lines = _commands("train_mine.py")
    assert lines[0] == "python train_mine.py" and len(lines) == 2, lines
    for line in lines:
        done = _run(line, tmp_path)
        assert done.returncode == 0, done.stderr[-2000:]
    assert "scoring mine on rig version 2 (Turning-v2), 8 runs" in done.stdout
    assert "warning" not in done.stderr  # its normaliser was given
    assert len(_table_row(done.stdout, "mine")) > 3
