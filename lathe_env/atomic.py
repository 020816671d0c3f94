"""Files written whole or not at all: every result, model, checkpoint and gains file of the project goes through here.

A file is written to a temporary name in its own folder, flushed to disk, given the usual permissions (mkstemp
makes it private) and renamed over the target with :func:`os.replace`, which is atomic on POSIX: a reader, or a
run killed half-way, sees the old file or the new one, never half of one.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["atomic_output", "atomic_write"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_output(path: str | os.PathLike[str], write: Callable[[Path], Any], suffix: str = "") -> None:
    """``write(tmp)`` writes the content to the temporary path ``tmp``, which is then renamed over ``path``.

    ``suffix`` ends the temporary name (writers such as SB3's ``model.save`` append ``.zip`` to a name without it).
    The parent folder is created; on any error the temporary file is removed and the error re-raised.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp" + suffix)
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        with tmp.open("rb+") as fh:  # on disk before the rename, so that a crash cannot leave an empty file
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write(path: str | os.PathLike[str], data: bytes | str) -> None:
    """Write ``data`` (text as UTF-8) to ``path`` atomically (:func:`atomic_output`)."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    atomic_output(path, lambda tmp: tmp.write_bytes(raw))
