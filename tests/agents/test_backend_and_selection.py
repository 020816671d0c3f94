"""The training run's choices beside the algorithm: the backend (SB3 or SBX, its JAX port) and the model-selection
score (``--selection machinist``: :mod:`agents.pass_selection`)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import load_script
from test_training import ENV, write_conf

from agents.training import read_evaluations, write_evaluations

train = load_script("train.py", "train")


def _args(out: Path, conf: Path, *extra: str) -> list[str]:
    return ["train", "--algo", "sac", "--env", ENV, "--timesteps", "128", "--seed", "0", "--out", str(out),
            "--conf-file", str(conf), "--no-progress", "--eval-freq", "0", "--checkpoint-freq", "0",
            *extra]  # fmt: skip


def test_an_sbx_run_records_its_backend_and_loads_back(tmp_path: Path) -> None:
    """A run with ``--backend sbx`` trains SBX's SAC, says so in its record, and :func:`load_policy` loads the
    model with SBX again, behind the same ``predict`` as an SB3 model."""
    pytest.importorskip("sbx")
    from agents.policy_files import load_policy

    out = tmp_path / "runs"
    assert train.main(_args(out, write_conf(tmp_path, "sac"), "--backend", "sbx")) == 0
    run = out / "sac_TurningRandom-v0_seed0"
    record = json.loads((run / "sac_TurningRandom-v0_seed0.json").read_text())
    assert record["backend"] == "sbx"
    pol = load_policy(run / "sac_TurningRandom-v0_seed0.zip")
    assert type(pol.model).__module__.startswith("sbx") and pol.backend == "sbx"
    act, _ = pol.predict(np.zeros((3, pol.env_config.n_obs), dtype=np.float32))
    assert act.shape == (3, 1) and np.all(np.abs(act) <= 1.0)


def test_machinist_selection_needs_the_cutting_process_of_v2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "runs"
    assert train.main(_args(out, write_conf(tmp_path, "sac"), "--selection", "machinist")) == 2
    assert "--selection machinist scores passes of v2's cutting process" in capsys.readouterr().err
    assert not out.exists()


def test_evaluations_keep_the_columns_of_every_row(tmp_path: Path) -> None:
    """A resumed run's rows from before the machinist's columns keep them empty, and read back as NaN."""
    rows = [{"step": 1.0, "rms_um": 2.0, "no_chatter": 1.0, "u_rms_V": 0.1, "score": 2.0},
            {"step": 2.0, "rms_um": 1.0, "no_chatter": 1.0, "u_rms_V": 0.1, "score": -9.5, "mrr": 9.5,
             "feasible": 1.0}]  # fmt: skip
    write_evaluations(tmp_path / "evaluations.csv", rows)
    back = read_evaluations(tmp_path / "evaluations.csv")
    assert back[1] == rows[1] and math.isnan(back[0]["mrr"]) and back[0]["score"] == 2.0
