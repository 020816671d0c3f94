"""The docs site (docs/, mkdocs.yml): every page exists, every relative link resolves, and the strict build passes."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = (
    "index.md",
    "getting-started.md",
    "environments.md",
    "physics.md",
    "results.md",
    "benchmark.md",
    "machinist.md",
    "training.md",
    "evaluate-your-controller.md",
    "api.md",
    "speed.md",
    "layout.md",
    "changelog.md",
)

_FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
_CODE = re.compile(r"``.+?``|`[^`\n]+`")
_LINK = re.compile(r"!?\[[^\]]*\]\((?P<target>[^)\s]+)(?:\s+\"[^\"]*\")?\)")


def nav_pages() -> list[str]:
    """The pages of mkdocs.yml's nav (`  - Title: page.md` lines)."""
    text = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    nav = text.split("\nnav:\n", 1)[1].split("\n\n", 1)[0]
    return re.findall(r"^\s+- [^:]+:\s*(\S+\.md)\s*$", nav, re.M)


def relative_links(path: Path) -> list[str]:
    """Link and image targets of a Markdown file that are neither URLs nor anchors on the same page."""
    text = _CODE.sub("", _FENCE.sub("", path.read_text(encoding="utf-8")))
    targets = [m["target"] for m in _LINK.finditer(text)]
    return [t for t in targets if not re.match(r"^([a-z][a-z0-9+.-]*:|#)", t)]


def test_every_page_exists_and_is_in_the_nav():
    assert nav_pages() == list(PAGES)
    for page in PAGES:
        assert (DOCS / page).is_file(), page
    assert sorted(p.name for p in DOCS.glob("*.md")) == sorted(PAGES)


@pytest.mark.parametrize("path", [ROOT / "README.md", *(DOCS / p for p in PAGES)], ids=lambda p: p.name)
def test_relative_links_point_to_files(path):
    missing = []
    for target in relative_links(path):
        file = target.split("#", 1)[0]
        if not (path.parent / file).resolve().exists():
            missing.append(target)
    assert not missing, f"{path.relative_to(ROOT)} links to missing files: {missing}"


def test_the_link_check_sees_links():
    # the README links the docs pages and a figure; a check that found none would pass vacuously
    links = relative_links(ROOT / "README.md")
    assert "docs/index.md" in links and "results/v2/mrr_speed.png" in links
    assert any(t.startswith("../results/") for t in relative_links(DOCS / "benchmark.md"))


def test_snippets_exist():
    for page in PAGES:
        for name in re.findall(r'^--8<-- "([^"]+)"', (DOCS / page).read_text(encoding="utf-8"), re.M):
            assert (ROOT / name).is_file(), f"{page} includes missing {name}"


@pytest.mark.slow
@pytest.mark.skipif(
    any(importlib.util.find_spec(m) is None for m in ("mkdocs", "material", "mkdocstrings_handlers.python")),
    reason="the docs extra is not installed (pip install -e '.[docs]')",
)
def test_strict_build(tmp_path):
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    cmd = [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    wall = time.perf_counter() - t0
    log = out.stdout + out.stderr
    assert out.returncode == 0, log
    assert "WARNING" not in log, log
    assert wall < 60, f"the docs build took {wall:.0f} s"
    site = tmp_path / "site"
    for page in PAGES:
        assert (site / page.replace(".md", ".html")).is_file(), page
    assert (site / "results" / "v1" / "fig8.png").is_file()  # the figures hook
    env_page = (site / "environments.html").read_text(encoding="utf-8")
    assert 'id="lathe_env.envs.env.TurningEnv"' in env_page  # the docstrings rendered
    assert ":class:`" not in env_page  # the Sphinx roles rewritten
    physics = (site / "physics.html").read_text(encoding="utf-8")
    assert "<td><code>mech.m_w</code></td>" in physics and "parameter-table" not in physics  # the generated table
