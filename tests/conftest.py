"""Shared fixtures: parameter sets used as oracles."""

from __future__ import annotations

import csv
import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import pytest

import lathe_env
from lathe_env.params import TurningParams

ROOT = Path(__file__).resolve().parents[1]


def load_script(relpath: str, name: str) -> ModuleType:
    """The repository's script ``relpath`` (``train.py``, ``bench/throughput.py``, ...) imported as module ``name``
    (once per process: scripts are not part of the package). It is registered in ``sys.modules`` before it runs,
    because dataclass type hints and ``inspect.getsource`` look the module up by name."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / relpath)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def one_dof(params: TurningParams, k: float = 1e7, zeta: float = 0.02, fn: float = 200.0) -> TurningParams:
    """The 1-DOF reference of the parameter table: holder decoupled (k_w = h_w = 0), tool rigid (k_ct = 1e12)."""
    wn = 2 * math.pi * fn
    m = k / wn**2
    return params.replace(
        mech=params.mech.replace(m_w=m, k_ws=k, h_ws=2 * zeta * math.sqrt(k * m), k_w=0.0, h_w=0.0, k_ct=1e12)
    )


@pytest.fixture
def p() -> TurningParams:
    return lathe_env.default_params()


@pytest.fixture
def p1() -> TurningParams:
    return one_dof(lathe_env.default_params())


def read_csv(path: Path) -> list[dict[str, str]]:
    """The rows of the CSV file ``path`` (``.csv.gz`` too) as dicts (the per-run tables the commands write)."""
    from lathe_env.evaluation.tables import open_runs

    with open_runs(path) as fh:
        return list(csv.DictReader(fh))


def table_rows(md: str) -> dict[str, list[str]]:
    """The rows of the Markdown tables in ``md`` by their first cell (the first table's, where later tables have
    rows of the same name: a benchmark's main table comes first, its position and part tables after it)."""
    rows: dict[str, list[str]] = {}
    for line in md.splitlines():
        if line.startswith("| ") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            rows.setdefault(cells[0], cells[1:])
    return rows
