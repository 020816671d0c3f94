"""The API reference is complete: every name of a public module's ``__all__`` in ``lathe_env`` and ``agents`` is
rendered by a ``::: identifier`` directive of a docs page.

No site is built. The packages are loaded as the docs build loads them (griffe, statically, with the griffe
extensions of ``mkdocs.yml``), and each directive's members are selected as mkdocstrings-python selects them:

* the directive's object itself is rendered (``::: lathe_env.RL_OPTIONS_V0`` renders that constant);
* ``members: [a, b]``: exactly the members named; ``members: true``: every member; ``members: false`` (or
  ``[]``): none;
* no ``members`` option: every member whose name passes ``filters`` (default ``["!^_[^_]"]``: no ``_private``
  name), that has a docstring (``show_if_no_docstring: false``) and that is defined in the module or listed in
  its ``__all__`` (an imported name is rendered only when it is exported);
* submodules are rendered only with ``show_submodules`` (not used: the test refuses it); the members of a
  rendered class are not module names, so a class directive counts for the class alone.

A name counts as rendered when the object it refers to (an alias followed to its definition) is rendered anywhere:
``lathe_env.TurningEnv`` is documented where ``lathe_env.envs.env.TurningEnv`` is. Options the test does not know
fail it, so a new directive style is taught here before it is relied on.
"""

from __future__ import annotations

import pkgutil
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

_DOCS_EXTRA = "the docs extra is not installed (pip install -e '.[docs]')"
griffe = pytest.importorskip("griffe", reason=_DOCS_EXTRA)
yaml = pytest.importorskip("yaml", reason=_DOCS_EXTRA)

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PACKAGES = ("lathe_env", "agents")

#: Public modules left out, with the reason. The command line's interface is its commands (``python train.py
#: COMMAND --help``, on the pages with the results they write); the ``__all__`` of its modules lists the parser
#: and the pieces the command modules share, and nothing outside the command line imports them (the top layer).
EXCLUDED = {
    "lathe_env.cli": "the command line: its interface is the commands, not the names of its modules",
}

# mkdocstrings' directive: `::: identifier` on its own line, its YAML options in the indented lines below it
_DIRECTIVE = re.compile(r"^(?:#{1,6} *)?::: ?(?P<name>.+?) *$")
_FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
_DEFAULT_FILTERS = ["!^_[^_]"]
_KINDS = (griffe.Kind.ATTRIBUTE, griffe.Kind.TYPE_ALIAS, griffe.Kind.CLASS, griffe.Kind.FUNCTION)
# the options that decide which members of a module are rendered (handled below; inherited members exist only
# in classes); every other known option only changes how they look
_SELECTION = {"members", "filters", "show_if_no_docstring", "show_submodules", "inherited_members"}
_PRESENTATION = {
    "docstring_style",
    "extensions",
    "heading_level",
    "members_order",
    "merge_init_into_class",
    "separate_signature",
    "show_root_full_path",
    "show_root_heading",
    "show_signature_annotations",
    "show_source",
}


def is_excluded(module: str) -> bool:
    """Whether ``module`` is ``EXCLUDED`` or inside an excluded package."""
    return any(module == name or module.startswith(name + ".") for name in EXCLUDED)


def public_modules() -> list[str]:
    """Dotted names of the public modules of ``PACKAGES`` (no ``_`` component), walked with pkgutil on the
    source folders (nothing is imported)."""

    def walk(path: Path, prefix: str) -> Iterator[str]:
        for info in pkgutil.iter_modules([str(path)]):
            if info.name.startswith("_"):
                continue
            yield prefix + info.name
            if info.ispkg:
                yield from walk(path / info.name, prefix + info.name + ".")

    return [name for package in PACKAGES for name in (package, *walk(ROOT / package, package + "."))]


def handler_options() -> dict[str, Any]:
    """The python handler's global options of ``mkdocs.yml``."""
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    plugin = next(p["mkdocstrings"] for p in config["plugins"] if isinstance(p, dict) and "mkdocstrings" in p)
    return dict(plugin["handlers"]["python"].get("options", {}))


def directives() -> list[tuple[str, str, dict[str, Any]]]:
    """``(page, identifier, local options)`` of every ``:::`` directive of the docs pages (code blocks skipped)."""
    found = []
    for page in sorted(DOCS.glob("*.md")):
        lines = _FENCE.sub("", page.read_text(encoding="utf-8")).splitlines()
        for k, line in enumerate(lines):
            match = _DIRECTIVE.match(line)
            if not match:
                continue
            block = []
            for following in lines[k + 1 :]:
                if not following.startswith("    "):
                    break
                block.append(following[4:])
            config = yaml.safe_load("\n".join(block)) or {}
            found.append((page.name, match["name"], dict(config.get("options") or {})))
    return found


def load_packages(options: dict[str, Any]) -> Any:
    """The modules collection of ``PACKAGES`` as the docs build loads it (its paths and griffe extensions)."""
    # an extension given as a file (``path.py``, ``path.py:Class``) is relative to mkdocs.yml, as mkdocstrings reads it
    extensions = [
        str(ROOT / ext) if ".py" in ext and not Path(ext).is_absolute() else ext for ext in options["extensions"]
    ]
    loader = griffe.GriffeLoader(extensions=griffe.load_extensions(*extensions), search_paths=[str(ROOT)])
    for package in PACKAGES:
        loader.load(package, try_relative_path=False)
    loader.resolve_aliases(implicit=False, external=None)
    return loader.modules_collection


def target(obj: Any) -> str:
    """The path of the object ``obj`` refers to (an alias followed to its definition, when it resolves)."""
    try:
        return str(obj.final_target.path) if obj.is_alias else str(obj.path)
    except (griffe.AliasResolutionError, griffe.CyclicAliasError):
        return str(obj.path)


def _keep(name: str, filters: list[str]) -> bool:
    # mkdocstrings-python's filters: the last matching pattern decides; no match keeps unless all of them include
    keep = None
    for spec in filters:
        if re.search(spec.removeprefix("!"), name):
            keep = not spec.startswith("!")
    return keep if keep is not None else any(spec.startswith("!") for spec in filters)


def selected_members(obj: Any, options: dict[str, Any]) -> list[Any]:
    """The members of the directive's object ``obj`` that mkdocstrings renders under it with ``options``."""
    members = options.get("members")
    # rendered by kind (attributes, type aliases, classes, functions): an alias that does not resolve is none of them
    kinds = set(_KINDS) | ({griffe.Kind.MODULE} if options.get("show_submodules", False) else set())
    children = [child for child in obj.all_members.values() if child.kind in kinds and not child.inherited]
    if members is True:
        return children
    if members is False or members == []:
        return []
    if members is not None:
        return [child for child in children if child.name in set(members)]
    filters = options.get("filters", _DEFAULT_FILTERS)
    if filters == "public":
        return [child for child in children if child.is_public]
    if filters:
        children = [child for child in children if _keep(child.name, filters)]
    if not options.get("show_if_no_docstring", False):
        children = [child for child in children if child.has_docstrings]
    return [child for child in children if not child.is_imported or child.is_public]


def rendered(collection: Any, options: dict[str, Any]) -> set[str]:
    """Paths of every object the docs pages render (directive objects and their selected members)."""
    paths = set()
    for page, identifier, local in directives():
        merged = {**options, **local}
        unknown = set(merged) - _SELECTION - _PRESENTATION
        assert not unknown, f"{page}: ::: {identifier} uses options this test does not know: {sorted(unknown)}"
        assert not merged.get("show_submodules"), f"{page}: ::: {identifier}: show_submodules is not handled here"
        obj = collection[identifier]
        paths.add(target(obj))
        if obj.is_module:
            paths.update(target(child) for child in selected_members(obj, merged))
    return paths


def exported_names(collection: Any) -> dict[str, str]:
    """``{module.name: target}`` for every name of every public, not excluded module's ``__all__``."""
    names = {}
    for module in public_modules():
        if is_excluded(module):
            continue
        obj = collection[module]
        for name in obj.exports or ():
            assert isinstance(name, str), f"{module}.__all__: griffe could not read {name!r} as a name"
            names[f"{module}.{name}"] = target(obj[name])
    return names


def missing_names() -> list[str]:
    """The exported names whose object no directive renders."""
    options = handler_options()
    collection = load_packages(options)
    shown = rendered(collection, options)
    return sorted(name for name, path in exported_names(collection).items() if path not in shown)


def test_every_exported_name_is_rendered() -> None:
    t0 = time.perf_counter()
    missing = missing_names()
    wall = time.perf_counter() - t0
    assert not missing, f"{len(missing)} names of __all__ are rendered by no ::: directive of docs/: {missing}"
    assert wall < 5, f"the check took {wall:.1f} s"


def test_the_walk_and_the_directives_see_the_packages() -> None:
    # a walk or a parse that found nothing would pass vacuously
    modules = public_modules()
    assert {"lathe_env.analysis.along_bar", "agents.policy_files", "lathe_env.cli.common"} <= set(modules)
    assert not any(part.startswith("_") for name in modules for part in name.split("."))
    found = {identifier: local for _, identifier, local in directives()}
    assert "lathe_env.stability" in found and "lathe_env.envs.env.TurningEnv" in found
    assert "Baseline" in found["agents.baselines.registry"]["members"]


def test_the_selection_follows_mkdocstrings() -> None:
    options = handler_options()
    collection = load_packages(options)
    registry = collection["agents.baselines.registry"]
    listed = {child.name for child in selected_members(registry, {**options, "members": ["Baseline", "baseline"]})}
    assert listed == {"Baseline", "baseline"}
    assert selected_members(registry, {**options, "members": False}) == []
    chosen = {child.name for child in selected_members(collection["lathe_env"], options)}
    assert {"register_envs", "RANDOM_V1", "TurningEnv"} <= chosen  # defined, documented by #:, exported alias
    assert "_ENTRY" not in chosen and "register" not in chosen  # private; imported and not exported
