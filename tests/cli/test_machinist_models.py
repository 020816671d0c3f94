"""Learned models in the machinist's benchmark (``python train.py machinist --models``): a model trained on v2 is
scored as a practical holder beside the baselines, in the search processes (it pickles as its file), and bad
folders are refused in one line. A tiny SAC model of 128 steps on 10 mm of mid-span, a coarse bisection: the
command's path, not a learned controller's numbers (two processes give the searches of one:
``tests/evaluation/test_parallel_search.py``)."""

from __future__ import annotations

import csv
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import load_script
from test_machinist_cli import Gain, P

import lathe_env
from lathe_env.cli import machinist as cli
from lathe_env.cli import main
from lathe_env.evaluation import PassivePolicy
from lathe_env.evaluation.machinist import Entry, MachinistConfig
from lathe_env.evaluation.tables import open_runs

pytest.importorskip("stable_baselines3")
train = load_script("train.py", "train")
ENV_V2 = "lathe_env/TurningRandom-v2"
#: 10 mm of mid-span (a policy of torch's per-step cost makes each millimetre count)
NARROW = P.replace(bar=P.bar.replace(margin=0.495))


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with one SAC model trained 128 steps on v2."""
    root = tmp_path_factory.mktemp("v2models")
    conf = root / "sac_tiny.yml"
    conf.write_text(
        yaml.safe_dump(
            {
                ENV_V2: {
                    "n_envs": 2,
                    "policy": "MlpPolicy",
                    "normalize": "dict(norm_obs=True, norm_reward=True)",
                    "learning_starts": 64,
                    "batch_size": 32,
                    "buffer_size": 10_000,
                    "policy_kwargs": "dict(net_arch=[16, 16])",
                }
            }
        )
    )
    args = ["train", "--algo", "sac", "--env", ENV_V2, "--timesteps", "128", "--seed", "0", "--out", str(root / "runs"),
            "--conf-file", str(conf), "--no-progress", "--eval-freq", "0", "--checkpoint-freq", "0",
            "--save-to", str(root / "models")]  # fmt: skip
    assert train.main(args) == 0
    return root / "models"


def _quick(monkeypatch: pytest.MonkeyPatch) -> None:
    """The quick score on the stretch, with a cheap law in the PID's row and no LQG."""
    gain = Gain()
    monkeypatch.setattr(cli, "default_params", lambda version: NARROW)
    monkeypatch.setattr(cli, "entries", lambda p: [Entry("passive", "passive", lambda _q: PassivePolicy()),
                                                   Entry("pid", "practical", lambda _q: gain)])  # fmt: skip
    monkeypatch.setattr(MachinistConfig, "quick", classmethod(lambda cls, p: cls(
        speeds=(1500.0,), refine=(), plants=("kc1.1 -20 %",), segments=2, lobe_step=50.0,
        rtol=0.15)))  # fmt: skip


def _searches(out: Path) -> list[dict[str, Any]]:
    with open_runs(out / "machinist_searches_quick.csv.gz") as fh:
        return list(csv.DictReader(fh))


def test_a_loaded_model_pickles_as_its_file(models: Path) -> None:
    """The search processes get a learned policy by loading its file again: the same actions; a policy built in
    memory (no file) is refused with its name."""
    from agents.policy_files import SB3Policy, load_policy

    pol = load_policy(next(models.glob("*.zip")))
    back = pickle.loads(pickle.dumps(pol))
    obs = np.random.default_rng(0).normal(size=(4, pol.env_config.n_obs)).astype(np.float32)
    np.testing.assert_array_equal(pol.predict(obs)[0], back.predict(obs)[0])
    bare = SB3Policy(pol.model, pol.normalization, pol.env_config, "in memory", "sac")
    with pytest.raises(TypeError, match="in memory: an SB3Policy pickles only as the file"):
        pickle.dumps(bare)


def test_models_join_the_score(models: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every model under ``--models`` gets a row (training spread, practical), its searches on the nominal and the
    held-out plant (each ending on a clean depth below a chattering one), a line naming its file."""
    _quick(monkeypatch)
    assert main(["machinist", "--quick", "--workers", "1", "--models", str(models), "--out", str(tmp_path)]) == 0
    name = next(models.glob("*.zip")).stem
    mine = [r for r in _searches(tmp_path) if r["holder"] == name]
    assert {r["plant"] for r in mine} == {"nominal", "kc1.1 -20 %"}
    for r in mine:
        assert 0.0 < float(r["b0_mm"]) < float(r["b_chatter_mm"])
    md = (tmp_path / "machinist_quick.md").read_text()
    assert f"| {name} | training spread |" in md
    assert f"  - {name}: SB3 SAC model `{next(models.glob('*.zip'))}`" in md


def test_bad_model_folders_are_refused_in_one_line(
    models: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["machinist", "--quick", "--models", str(tmp_path / "nowhere"), "--out", str(tmp_path)]) != 0
    assert f"--models {str(tmp_path / 'nowhere')!r}: no such folder" in capsys.readouterr().err
    assert main(["machinist", "--quick", "--version", "1", "--models", str(models), "--out", str(tmp_path)]) != 0
    err = capsys.readouterr().err.strip()
    assert err.endswith("no SB3 model trained on rig v1 there") and "\n" not in err
    assert not any(tmp_path.glob("machinist*"))
    assert lathe_env.default_params(2).bar.margin != NARROW.bar.margin  # the stretch is the test's own
