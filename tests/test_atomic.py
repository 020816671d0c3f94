"""Atomic file output: a file is replaced whole or not at all, with the usual permissions."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from lathe_env.atomic import atomic_output, atomic_write


def test_write_replaces_the_file_with_umask_permissions(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "table.md"
    atomic_write(target, "old\n")
    atomic_write(target, "néw\n")
    assert target.read_text(encoding="utf-8") == "néw\n"
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~mask  # not mkstemp's private 0600
    assert sorted(p.name for p in target.parent.iterdir()) == ["table.md"]


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "model.zip"
    atomic_write(target, b"complete")

    def half_then_fail(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise KeyboardInterrupt  # a killed run: BaseException, not only Exception

    with pytest.raises(KeyboardInterrupt):
        atomic_output(target, half_then_fail, suffix=".zip")
    assert target.read_bytes() == b"complete"
    assert [p.name for p in tmp_path.iterdir()] == ["model.zip"]


def test_suffix_ends_the_temporary_name(tmp_path: Path) -> None:
    seen: list[str] = []
    atomic_output(tmp_path / "m.zip", lambda tmp: (seen.append(tmp.name), tmp.write_bytes(b"x")), suffix=".zip")
    assert seen[0].endswith(".zip") and seen[0].startswith(".m.zip.")
    assert (tmp_path / "m.zip").read_bytes() == b"x"
