"""``python train.py machinist``: the files it writes and what the table says, on a short stretch of mid-span with
a cheap active law in the PID's row (the command's path, not the baselines' numbers: those are in
``results/v2/machinist.md``)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import lathe_env
from lathe_env.cli import machinist as cli
from lathe_env.cli import main
from lathe_env.evaluation import PassivePolicy
from lathe_env.evaluation.machinist import Entry, MachinistConfig
from lathe_env.evaluation.tables import open_runs

P = lathe_env.default_params(2).replace(bar=lathe_env.default_params(2).bar.replace(margin=0.47))


class Gain:
    """A proportional valve law standing in for the PID (cheap)."""

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:  # fmt: skip
        return np.clip(-0.3 * np.asarray(observation)[:, :1], -1.0, 1.0).astype(np.float32), state


def test_quick_writes_its_own_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                    capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    gain = Gain()
    monkeypatch.setattr(cli, "default_params", lambda version: P)
    monkeypatch.setattr(cli, "entries", lambda p: [Entry("passive", "passive", lambda _q: PassivePolicy()),
                                                   Entry("pid", "practical", lambda _q: gain)])  # fmt: skip
    monkeypatch.setattr(MachinistConfig, "quick", classmethod(lambda cls, p: cls(
        speeds=(1500.0, 2050.0), refine=(), plants=("kc1.1 -20 %",), segments=3, lobe_step=25.0)))  # fmt: skip
    assert main(["machinist", "--quick", "--workers", "1", "--out", str(tmp_path)]) == 0
    names = sorted(f.name for f in tmp_path.iterdir())
    assert names == ["machinist_quick.md", "machinist_searches_quick.csv.gz", "mrr_speed_quick.png"]
    md = (tmp_path / "machinist_quick.md").read_text()
    assert "**The answer for this lathe**" in md and "| cascade PID | nominal model |" in md
    assert "speed selection (passive, nominal lobes)" in md and "(mrr_speed_quick.png)" in md
    with open_runs(tmp_path / "machinist_searches_quick.csv.gz") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["plant"] for r in rows} == {"nominal", "kc1.1 -20 %"}
    for r in rows:  # every search ends on a clean depth below a chattering one
        assert 0.0 < float(r["b0_mm"]) < float(r["b_chatter_mm"])
    assert "wrote" in capsys.readouterr().out


def test_a_rig_without_a_bar_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["machinist", "--version", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--version" in err and len(err.strip().splitlines()) == 1
    assert main(["machinist", "--workers", "0", "--out", str(tmp_path)]) == 2
    assert "--workers must be a whole number >= 1" in capsys.readouterr().err
