"""MkDocs hooks of the docs build (``mkdocs.yml``: ``hooks``).

* The figures of ``results/`` and ``models/`` without copying them into docs/: the pages link them where they
  are in the repository, ``../results/v1/fig8.png`` (so they show on a forge and in an editor too); this hook
  adds every PNG of those folders to the site under the same paths and points the links at them.
* ``<!-- parameter-table -->`` on a page becomes the table of every parameter: its default on each rig, unit and
  source, read from the field metadata of ``lathe_env.params`` (so the table is the code's, never a copy).
* ``<!-- results-table results/benchmark.md | policy | runs | -->`` becomes the Markdown table of that result file
  whose header row starts with the given text (the benchmark's tables on the pages are the files' own, as the
  last ``make demo`` or ``train.py robustness`` wrote them, never a stale copy); a missing file or table fails
  the build.
"""

from __future__ import annotations

import dataclasses
import re
import sys
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[2]
FIGURE_DIRS = ("results", "models")
_LINK = re.compile(r"\]\(\.\./(?P<path>(?:" + "|".join(FIGURE_DIRS) + r")/[^)\s]+\.png)\)")
PARAMETER_TABLE = "<!-- parameter-table -->"
_RESULTS_TABLE = re.compile(r"<!-- results-table (?P<path>\S+) (?P<head>\|.*?) -->")


def results_table(path: str, head: str) -> str:
    """The Markdown table of ``ROOT/path`` whose header row starts with ``head``."""
    lines = (ROOT / path).read_text(encoding="utf-8").splitlines()
    start = next((k for k, line in enumerate(lines) if line.startswith(head)), None)
    if start is None:
        raise ValueError(f"results-table: no table starting {head!r} in {path}")
    end = start
    while end < len(lines) and lines[end].startswith("|"):
        end += 1
    return "\n".join(lines[start:end])


def on_files(files: Files, *, config: Any) -> Files:
    for top in FIGURE_DIRS:
        for png in sorted((ROOT / top).rglob("*.png")):
            uri = png.relative_to(ROOT).as_posix()
            if files.get_file_from_path(uri) is None:
                files.append(File(uri, src_dir=str(ROOT), dest_dir=config["site_dir"], use_directory_urls=False))
    return files


def _value(v: Any) -> str:
    return f"`{v!r}`" if isinstance(v, str) else f"{v:g}"


def parameter_table() -> str:
    """Markdown table of every field of ``lathe_env.params.TurningParams``: v0 and v1 defaults, unit, source."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from lathe_env.params import default_params  # the parameters layer: numpy only

    v0, v1 = default_params(0), default_params(1)
    lines = ["| parameter | v0 | v1 | unit | source |", "|---|---:|---:|---|---|"]
    for group in dataclasses.fields(v0):
        g0, g1 = getattr(v0, group.name), getattr(v1, group.name)
        if not dataclasses.is_dataclass(g0):
            continue
        for f in dataclasses.fields(g0):
            a, b = getattr(g0, f.name), getattr(g1, f.name)
            source = str(f.metadata.get("source", "")).replace("|", "/")
            cells = [f"`{group.name}.{f.name}`", _value(a), _value(b) if b != a else "=", f.metadata.get("unit", "")]
            lines.append("| " + " | ".join([*cells, source]) + " |")
    return "\n".join(lines)


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    if PARAMETER_TABLE in markdown:
        markdown = markdown.replace(PARAMETER_TABLE, parameter_table())
    markdown = _RESULTS_TABLE.sub(lambda m: results_table(m["path"], m["head"]), markdown)
    # the pages sit at the top of docs/, so ../results/x.png (the repository's path) is results/x.png in the site
    return _LINK.sub(lambda m: f"]({m['path']})", markdown)
