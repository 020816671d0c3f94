"""What a core install (``pip install lathe_env``, no extras) must do: import, make and step every registered env,
print the help of the command line and of each command, and refuse each command that needs an extra with one
line naming the extra to install, before it writes anything.

    python ci/core_checks.py                    # in a venv with the core install only (ci/core_install.sh)
    python ci/core_checks.py --simulate         # in a full dev venv, every package outside the core hidden
    python ci/core_checks.py --evaluate         # also score the passive holder on the reduced protocol

``--simulate`` hides every installed top-level module that is neither the standard library, ``lathe_env`` and
``agents`` (the installed packages of pyproject.toml) nor a module of the core dependencies
(``[project] dependencies`` of pyproject.toml) and of what they require in turn: importing it raises
``ModuleNotFoundError`` and ``importlib.util.find_spec`` finds nothing, as in a core install
(``tests/test_core_install.py`` runs it). Prints one ``ok:`` line per check; exit 0 when all pass, 1 with a
``FAIL:`` line at the first that does not.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.abc
import importlib.machinery
import importlib.metadata
import io
import math
import pkgutil
import re
import sys
import tempfile
import time
import tomllib
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from _typeshed.importlib import MetaPathFinderProtocol

ROOT = Path(__file__).resolve().parents[1]
#: The packages that pyproject.toml installs (``[tool.setuptools.packages.find]``).
OWN_PACKAGES = frozenset({"lathe_env", "agents"})


class CheckFailed(Exception):
    """A check that did not pass: its message is the ``FAIL:`` line."""


def _dist_name(requirement: str) -> str:
    """The normalised distribution name of a requirement string (``numba>=0.59`` -> ``numba``)."""
    name = re.split(r"[\s;<>=!~\[(@]", requirement.strip(), maxsplit=1)[0]
    return re.sub(r"[-_.]+", "-", name).lower()


def core_distributions(pyproject: Path = ROOT / "pyproject.toml") -> set[str]:
    """The core dependencies of ``pyproject`` and, through the installed metadata, everything they require that
    is not behind an extra (markers are not evaluated: a requirement of another Python is allowed, not needed)."""
    todo = [_dist_name(r) for r in tomllib.loads(pyproject.read_text(encoding="utf-8"))["project"]["dependencies"]]
    seen: set[str] = set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        try:
            requires = importlib.metadata.requires(name) or []
        except importlib.metadata.PackageNotFoundError:
            continue
        todo += [_dist_name(r) for r in requires if "extra ==" not in r.partition(";")[2].replace('"', "'")]
    return seen


def core_modules(pyproject: Path = ROOT / "pyproject.toml") -> set[str]:
    """The top-level modules a core install has: the standard library, :data:`OWN_PACKAGES` and the modules of
    :func:`core_distributions`."""
    dists = core_distributions(pyproject)
    allowed = set(sys.stdlib_module_names) | OWN_PACKAGES
    for module, owners in importlib.metadata.packages_distributions().items():
        if any(_dist_name(d) in dists for d in owners):
            allowed.add(module)
    return allowed


class _CoreOnly(importlib.abc.MetaPathFinder):
    """The import system's finders behind a filter: a module whose top-level name is outside ``allowed`` is not
    found (``import`` raises ``ModuleNotFoundError``, ``importlib.util.find_spec`` returns ``None``), as in an
    environment where it is not installed; every other module is looked up by ``finders`` in their order."""

    def __init__(self, allowed: set[str], finders: Sequence[MetaPathFinderProtocol]) -> None:
        self.allowed = allowed
        self.finders = list(finders)

    def find_spec(
        self, fullname: str, path: Sequence[str] | None = None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname.partition(".")[0] not in self.allowed:
            return None
        for finder in self.finders:
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                return spec
        return None

    def invalidate_caches(self) -> None:
        for finder in self.finders:
            if hasattr(finder, "invalidate_caches"):
                finder.invalidate_caches()


def hide_all_but(allowed: set[str]) -> None:
    """Put :class:`_CoreOnly` in front of the import system: only the modules of ``allowed`` can be imported from
    now on. A module outside ``allowed`` that this interpreter has imported already (a ``.pth`` file's, say) is a
    :class:`CheckFailed`: it could not be hidden."""
    loaded = sorted({m.partition(".")[0] for m in sys.modules} - allowed - {"__main__"})
    public = [m for m in loaded if not m.startswith("_")]
    if public:
        raise CheckFailed(f"imported before they could be hidden: {', '.join(public)}")
    sys.meta_path[:] = [_CoreOnly(allowed | set(loaded), sys.meta_path)]


# --------------------------------------------------------------------------------------------------- the checks
def check_import() -> str:
    """``import lathe_env`` and the env ids it registers."""
    import lathe_env

    return f"import lathe_env {lathe_env.__version__} from {Path(lathe_env.__file__ or '?').parent}"


def check_envs() -> str:
    """``gymnasium.make`` of every registered ``lathe_env/`` id, ``reset`` and one ``step`` of a zero action."""
    import gymnasium as gym
    import numpy as np

    import lathe_env  # noqa: F401  (registers the ids)

    ids = sorted(k for k in gym.registry if k.startswith("lathe_env/"))
    if "lathe_env/Turning-v2" not in ids:
        raise CheckFailed(f"lathe_env/Turning-v2 is not registered (registered: {ids})")
    for env_id in ids:
        with warnings.catch_warnings():  # gymnasium's note that a -v0 or -v1 id is not the newest version
            warnings.simplefilter("ignore", DeprecationWarning)
            env = gym.make(env_id)
        obs, _ = env.reset(seed=0)
        obs, reward, _, _, _ = env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))
        env.close()
        if not (env.observation_space.contains(obs) and math.isfinite(float(reward))):
            raise CheckFailed(f"{env_id}: step gave an observation outside the space or a reward of {reward}")
    return f"make, reset and step of {len(ids)} envs: {', '.join(ids)}"


def _cli(argv: Sequence[str]) -> tuple[int, str, str]:
    """``lathe_env.cli.main(argv)``: its exit code (``SystemExit`` included), stdout and stderr."""
    from lathe_env.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    return code, out.getvalue(), err.getvalue()


def check_help() -> str:
    """``lathe-env --help`` and ``lathe-env COMMAND --help`` of every command: exit 0 and a usage line."""
    from lathe_env.cli import COMMANDS

    for argv in (["--help"], *([name, "--help"] for name in COMMANDS)):
        code, out, err = _cli(argv)
        if code != 0 or not out.startswith("usage:"):
            raise CheckFailed(f"lathe-env {' '.join(argv)}: exit {code}, stderr {err.strip()[-300:]!r}")
    return f"lathe-env --help and the --help of {len(COMMANDS)} commands"


#: A command that needs an extra on a core install -> the extra its one-line error must name. ``{tmp}``: a new
#: empty folder (nothing may be written into it), ``{zip}``: an empty file ``model.zip`` beside it.
NEEDS_EXTRA: dict[tuple[str, ...], str] = {
    ("train", "--out", "{tmp}", "--save-to", "{tmp}"): "sb3",
    ("sweep", "--algo", "sac", "--out", "{tmp}"): "sb3",
    ("sweep", "--algo", "pid", "--out", "{tmp}"): "sb3",
    ("tune-pid", "--out", "{tmp}/gains.json"): "sb3",
    ("evaluate", "--policy", "{zip}", "--out", "{tmp}"): "sb3",
    ("benchmark", "--reduced", "--out", "{tmp}"): "plot",
    ("lobes", "--out", "{tmp}"): "plot",
    ("demo", "--out", "{tmp}"): "plot",
    ("response", "--out", "{tmp}"): "plot",
}


def check_extras_refused() -> str:
    """Each command of :data:`NEEDS_EXTRA`: exit 1, one line on stderr naming ``pip install 'lathe_env[EXTRA]'``,
    nothing written."""
    with tempfile.TemporaryDirectory() as work:
        model = Path(work) / "model.zip"
        model.write_bytes(b"")
        for argv, extra in NEEDS_EXTRA.items():
            tmp = Path(work) / "out"
            tmp.mkdir()
            args = [a.format(tmp=tmp, zip=model) for a in argv]
            code, _, err = _cli(args)
            lines = err.strip().splitlines()
            if code != 1 or len(lines) != 1 or f"pip install 'lathe_env[{extra}]'" not in lines[0]:
                raise CheckFailed(f"lathe-env {' '.join(args)}: exit {code}, expected 1 and one line naming the "
                                  f"{extra} extra; stderr: {err.strip()[-500:]!r}")  # fmt: skip
            if any(tmp.iterdir()):
                raise CheckFailed(f"lathe-env {' '.join(args)} wrote {sorted(p.name for p in tmp.iterdir())}")
            tmp.rmdir()
    return f"{len(NEEDS_EXTRA)} commands that need an extra refused in one line, nothing written"


def check_no_extras() -> str:
    """None of the packages of the extras can be imported (the install really is a core one)."""
    import importlib.util

    from lathe_env.cli.common import OPTIONAL_PACKAGES

    found = [m for m in OPTIONAL_PACKAGES if importlib.util.find_spec(m) is not None]
    if found:
        raise CheckFailed(f"not a core install: {', '.join(found)} can be imported")
    return f"none of the extras' packages importable ({', '.join(OPTIONAL_PACKAGES)})"


def check_evaluate() -> str:
    """``lathe-env evaluate --policy passive --reduced``: the passive holder, the PID and the LQG scored."""
    with tempfile.TemporaryDirectory() as tmp:
        code, out, err = _cli(["evaluate", "--policy", "passive", "--reduced", "--out", tmp])
        if code != 0 or not (Path(tmp) / "eval_passive.csv").is_file():
            raise CheckFailed(f"lathe-env evaluate --policy passive --reduced: exit {code}: {err.strip()[-500:]!r}")
    return "lathe-env evaluate --policy passive --reduced: " + out.strip().splitlines()[-1]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the checks (``--simulate``: behind :func:`hide_all_but`); 0 when all pass, 1 at the first failure."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--simulate", action="store_true", help="hide every package outside the core install")
    parser.add_argument("--evaluate", action="store_true", help="also score the passive holder (slower)")
    args = parser.parse_args(argv)
    if args.simulate:
        allowed = core_modules()
        try:
            hide_all_but(allowed)
        except CheckFailed as exc:
            print(f"FAIL: hide_all_but: {exc}", flush=True)
            return 1
        hidden = {m.name for m in pkgutil.iter_modules()} - allowed
        print(f"ok: {len(hidden)} installed top-level modules outside the core dependencies hidden", flush=True)
    checks: list[Callable[[], str]] = [check_import, check_envs, check_help, check_no_extras, check_extras_refused]
    if args.evaluate:
        checks.append(check_evaluate)
    for check in checks:
        t0 = time.perf_counter()
        try:
            message = check()
        except CheckFailed as exc:
            print(f"FAIL: {check.__name__}: {exc}", flush=True)
            return 1
        except Exception as exc:  # anything a check raised: its traceback, then the one line
            traceback.print_exc()
            print(f"FAIL: {check.__name__}: {type(exc).__name__}: {exc}", flush=True)
            return 1
        print(f"ok: {message} ({time.perf_counter() - t0:.1f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
