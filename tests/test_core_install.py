"""A core install (``pip install lathe_env``, no extras): ``ci/core_checks.py --simulate`` hides every package
outside the core dependencies of pyproject.toml and runs the checks of ``ci/core_install.sh`` (which runs them in
a real fresh venv); the table of optional packages behind the command line's one-line errors matches the extras."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from lathe_env import cli
from lathe_env.cli.common import OPTIONAL_PACKAGES

ROOT = Path(__file__).resolve().parents[1]
#: The extras whose packages the library and the command line import (docs and dev are tools of the repository).
RUNTIME_EXTRAS = ("plot", "sb3", "bench")


def _dist(requirement: str) -> str:
    return re.split(r"[\s;<>=!~\[(@]", requirement, maxsplit=1)[0].lower()


def test_a_core_install_imports_makes_and_steps_the_envs_and_prints_the_help(tmp_path: Path) -> None:
    # a fresh interpreter (this one has imported the extras already), the repository first on its path
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "ci" / "core_checks.py"), "--simulate"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    assert not [line for line in lines if line.startswith("FAIL")]
    for what in ("import lathe_env", "lathe_env/Turning-v2", "lathe-env --help", "none of the extras", "refused"):
        assert any(line.startswith("ok: ") and what in line for line in lines), (what, proc.stdout)


def test_the_optional_packages_are_the_extras_of_pyproject() -> None:
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["optional-dependencies"]
    declared = {(_dist(r), name) for name in RUNTIME_EXTRAS for r in extras[name]}
    assert set(OPTIONAL_PACKAGES.values()) == declared


@pytest.mark.parametrize(("missing", "code"), [("optuna.trial", 1), ("not_an_extra", None)])
def test_a_missing_package_of_an_extra_is_one_line_naming_the_extra(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], missing: str, code: int | None
) -> None:
    # a command that meets a missing package no up-front check named: the extra's package is one line; any
    # other missing module is a bug and keeps its traceback
    def run(cfg: object, argv: object) -> int:
        raise ModuleNotFoundError(f"No module named {missing!r}", name=missing)

    monkeypatch.setitem(cli.COMMANDS, "headroom", (cli.COMMANDS["headroom"][0], run))
    if code is None:
        with pytest.raises(ModuleNotFoundError):
            cli.main(["headroom"])
        return
    assert cli.main(["headroom"]) == code
    err = capsys.readouterr().err
    assert err == "python train.py headroom: error: headroom needs optuna: pip install 'lathe_env[sb3]'\n"
