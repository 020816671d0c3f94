"""What the commands share: the error they raise, the dataclass -> argparse translation, loading a policy by
its command-line name (a baseline of :mod:`agents.baselines.registry`, a model file, ``module:attr``), the
protocol of ``--reduced`` and the command line recorded in the result files."""

from __future__ import annotations

import argparse
import ast
import dataclasses
import importlib
import importlib.util
import inspect
import itertools
import json
import math
import os
import shlex
import sys
import textwrap
import types
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.baselines.registry import baseline, baseline_names
from agents.policy_files import load_policy as load_sb3_policy
from lathe_env.envs import EnvConfig
from lathe_env.evaluation import EnvOptionConflict, EvalProtocol, EvalResult, Policy, default_protocol, evaluate
from lathe_env.params import VERSIONS
from lathe_env.plant.rigs import rig_for

__all__ = [
    "OPTIONAL_PACKAGES",
    "REDUCED_PROTOCOL",
    "CLIError",
    "LoadedPolicy",
    "add_dataclass_arguments",
    "command_line",
    "extra_error",
    "field_docs",
    "import_pid",
    "load_attr",
    "load_baseline",
    "load_lqg",
    "load_pid",
    "load_policy",
    "load_sb3",
    "parse_env_kwargs",
    "protocol",
    "require_extra",
    "require_pid",
    "require_plotting",
    "run_evaluation",
    "show_progress",
    "whole_number",
]

#: The reduced protocol of ``--reduced`` (tests and quick checks): 2 speeds x 2 widths of cut x 1 seed, 0.3 s.
REDUCED_PROTOCOL = EvalProtocol(rpm_grid=(1300.0, 1900.0), b_ratios=(0.7, 1.6), seeds=(0,), episode_s=0.3)


class CLIError(Exception):
    """A bad command-line value or an unusable input file: printed as ``error: ...``, exit ``code``."""

    def __init__(self, message: str, code: int = 2) -> None:
        super().__init__(message)
        self.code = code


def check_version(version: int | None) -> None:
    """``CLIError`` unless ``version`` is a rig version (:data:`lathe_env.params.VERSIONS`; ``None``: not given)."""
    if version is not None and version not in VERSIONS:
        raise CLIError(f"--version must be one of {', '.join(map(str, VERSIONS))}, got {version}")


def protocol(reduced: bool, version: int = 0) -> EvalProtocol:
    """The protocol of ``--reduced`` or the default one, on the machine of rig ``version``."""
    if reduced:  # on v1 at two positions: the soft middle and the stiff end near the tailstock
        return dataclasses.replace(
            REDUCED_PROTOCOL, version=version, positions=(0.1, 0.5) if rig_for(version).along_bar else ()
        )
    return default_protocol(version)


def command_line(argv: Sequence[str]) -> str:
    """The command as the result files record it (``python train.py ARGS``)."""
    return "python train.py " + shlex.join(argv)


#: The optional packages (the extras of pyproject.toml) by import name: (distribution, extra). A core install
#: (``pip install lathe_env``) has none of them; the commands that need one say which extra to install.
OPTIONAL_PACKAGES: dict[str, tuple[str, str]] = {
    "matplotlib": ("matplotlib", "plot"),
    "moviepy": ("moviepy", "plot"),
    "stable_baselines3": ("stable-baselines3", "sb3"),
    "sb3_contrib": ("sb3-contrib", "sb3"),
    "rl_zoo3": ("rl-zoo3", "sb3"),
    "torch": ("torch", "sb3"),
    "tensorboard": ("tensorboard", "sb3"),
    "yaml": ("pyyaml", "sb3"),
    "optuna": ("optuna", "sb3"),
    "psycopg2": ("psycopg2-binary", "sb3"),
    "tqdm": ("tqdm", "sb3"),
    "rich": ("rich", "sb3"),
    "requests": ("requests", "sb3"),
    "jitcdde": ("jitcdde", "bench"),
}


def extra_error(what: str, modules: Sequence[str], purpose: str = "") -> CLIError:
    """The one-line CLIError (exit 1) of ``what`` missing the optional packages ``modules`` (import names of
    :data:`OPTIONAL_PACKAGES`): the distributions, then the ``pip install`` of their extras."""
    names = ", ".join(OPTIONAL_PACKAGES[m][0] for m in modules)
    extras = ",".join(sorted({OPTIONAL_PACKAGES[m][1] for m in modules}))
    return CLIError(f"{what} needs {names}{' ' + purpose if purpose else ''}: pip install 'lathe_env[{extras}]'", 1)


def require_extra(what: str, *modules: str, purpose: str = "") -> None:
    """A CLIError (exit 1) unless every one of ``modules`` (import names of :data:`OPTIONAL_PACKAGES`) is
    installed; checked before a command spends time computing or writes anything."""
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise extra_error(what, missing, purpose)


def require_plotting(what: str) -> None:
    """A CLIError (exit 1) unless matplotlib is installed; checked before a command spends time computing."""
    require_extra(what, "matplotlib", purpose="for its figures")


# ------------------------------------------------------------------------------------------- dataclass -> CLI
def field_docs(cls: type) -> dict[str, str]:
    """The docstrings under the fields of dataclass ``cls`` (CleanRL/tyro convention), whitespace collapsed."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError, SyntaxError):  # no source (frozen app): help without field texts
        return {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    docs: dict[str, str] = {}
    for node, nxt in itertools.pairwise(body):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def add_dataclass_arguments(parser: argparse.ArgumentParser, cls: type) -> None:
    """One ``--field-name`` option per field of ``cls``; the field docstring is its help."""
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        typ: Any = hints[f.name]
        flag = "--" + f.name.replace("_", "-")
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        help_text = docs.get(f.name, "")
        if not required and f.default is not None and f.default is not False:  # flags and None say it themselves
            help_text += f" (default: {f.default})" if help_text else f"default: {f.default}"
        kwargs: dict[str, Any] = {"dest": f.name, "help": help_text.replace("%", "%%")}
        if not required:
            kwargs["default"] = f.default
        if isinstance(typ, types.UnionType) or typing.get_origin(typ) is typing.Union:
            args = [a for a in typing.get_args(typ) if a is not type(None)]
            if len(args) != 1:
                raise TypeError(f"{cls.__name__}.{f.name}: unsupported type {typ}")
            typ = args[0]
        if typ is bool:
            kwargs["action"] = "store_true" if f.default is False else argparse.BooleanOptionalAction
        else:
            kwargs["type"] = whole_number if typ is int else typ
            choices = f.metadata.get("choices")
            # the choices are shown, not enforced by argparse: the command checks them with a one-line error
            kwargs["metavar"] = "{" + ",".join(choices) + "}" if choices else f.name.upper()
            kwargs["required"] = required
        parser.add_argument(flag, **kwargs)


def whole_number(text: str) -> int:
    """An integer option: ``20000``, ``2e4`` or ``2_0000``; a fraction is refused (argparse prints the message)."""
    try:
        value = float(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not (math.isfinite(value) and value.is_integer()):
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(value)


def show_progress(flag: bool | None) -> bool:
    """Progress bars: as asked, or by default only when stderr is a terminal (never into a log file)."""
    return sys.stderr.isatty() if flag is None else flag


# --------------------------------------------------------------------------------------------------- policies
@dataclass
class LoadedPolicy:
    """A policy ready for :func:`lathe_env.evaluation.evaluate`, its name and the env options it needs."""

    name: str
    policy: Policy
    description: str
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)


def import_pid() -> Any:
    """The ``agents.pid`` module; ``None`` if it does not exist (other import errors propagate)."""
    try:
        import agents.pid as pid_module  # optional module: the benchmark runs without it
    except ModuleNotFoundError as exc:
        if exc.name in ("agents", "agents.pid"):
            return None
        raise
    return pid_module


def require_pid(what: str) -> Any:
    """The ``agents.pid`` module, or a CLIError (exit 1) naming ``what`` needed it."""
    mod = import_pid()
    if mod is None:
        raise CLIError(f"{what}: agents/pid.py does not exist (agents.pid cannot be imported)", code=1)
    return mod


def load_baseline(name: str, version: int = 0) -> LoadedPolicy:
    """The registered baseline ``name`` (:mod:`agents.baselines.registry`) on the nominal machine of rig
    ``version``, described as the reports print it; an unknown name is a :class:`CLIError` listing the known."""
    try:
        b = baseline(name)
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    policy = b.make(version)
    return LoadedPolicy(b.name, policy, b.describe(policy))


def load_pid(version: int = 0) -> LoadedPolicy:
    """``agents.pid.CascadePID(default_params(version))`` with the tuned gains of that rig version."""
    return load_baseline("pid", version)


def load_lqg(version: int = 0) -> LoadedPolicy:
    """``agents.lqg.LQG(default_params(version))``: the scheduled LQG with its default weights."""
    return load_baseline("lqg", version)


def parse_env_kwargs(text: str | None) -> EnvConfig | None:
    """``--env-kwargs`` (a JSON object of env options, e.g. '{"history": 16, "action_volts": 0.01}') as an
    :class:`EnvConfig`; None when not given. Bad JSON or options are a :class:`CLIError`."""
    if text is None:
        return None
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CLIError(f"--env-kwargs: not JSON ({exc.msg} at character {exc.pos})") from None
    if not isinstance(raw, dict):
        raise CLIError(f"--env-kwargs must be a JSON object of env options, got {type(raw).__name__}")
    try:
        return EnvConfig.from_dict(raw)
    except (ValueError, TypeError) as exc:
        raise CLIError(f"--env-kwargs: {exc}") from None


def load_attr(spec: str, env_config: EnvConfig | None, version: int = 0) -> LoadedPolicy:
    """``module:attr``: a policy object with ``predict``, or a class or factory that makes one when called
    without arguments (your own controller, scored like the PID). Its env options: ``env_config``, else the
    object's own ``env_kwargs`` (a policy that says what it observes), else the defaults of rig ``version``."""
    mod_name, _, attr = spec.partition(":")
    try:
        module = importlib.import_module(mod_name)
    except ImportError as exc:
        hint = (
            ""
            if (exc.name or "") != mod_name.split(".")[0]
            else (
                f"; Python looks for it on sys.path, not in the current folder: run from the folder that holds "
                f"{mod_name.replace('.', '/')}.py with PYTHONPATH=. (or install it)"
            )
        )
        raise CLIError(f"--policy {spec!r}: cannot import {mod_name!r} ({exc}){hint}") from None
    if not hasattr(module, attr):
        raise CLIError(f"--policy {spec!r}: module {mod_name!r} has no attribute {attr!r}")
    obj = getattr(module, attr)
    if not hasattr(obj, "predict") or inspect.isclass(obj):
        if not callable(obj):
            raise CLIError(f"--policy {spec!r}: {attr!r} has no predict and is not a class or factory")
        try:
            obj = obj()
        except Exception as exc:  # the user's constructor: any failure is reported in one line
            raise CLIError(f"--policy {spec!r}: {attr}() failed: {type(exc).__name__}: {exc}") from None
    if not callable(getattr(obj, "predict", None)):
        raise CLIError(f"--policy {spec!r}: {type(obj).__name__} has no predict(observation, state, episode_start)")
    own = getattr(obj, "env_kwargs", None)
    try:
        cfg = env_config or (EnvConfig.from_kwargs(own) if own is not None else EnvConfig(version=version))
    except (ValueError, TypeError) as exc:
        raise CLIError(f"--policy {spec!r}: its env_kwargs: {exc}") from None
    return LoadedPolicy(attr, obj, f"`{spec}` (your own policy)", cfg.to_kwargs())


def _threads_from_env(name: str) -> int:
    """A thread count from ``$<name>``, else ``$OMP_NUM_THREADS``, else 1; anything but a whole number >= 1 is a
    :class:`CLIError` naming the variable."""
    raw = os.environ.get(name) or os.environ.get("OMP_NUM_THREADS") or "1"
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise CLIError(f"{name} (or OMP_NUM_THREADS) = {raw!r}: expected a whole number >= 1")
    return n


def limit_blas_threads() -> int:
    """Run numpy's BLAS and LAPACK on one thread for the command (``$OPENBLAS_NUM_THREADS`` or
    ``$OMP_NUM_THREADS`` when set; :mod:`threadpoolctl`); returns the number. The package's matrices are small
    (the LQG's designs: 139 states), so BLAS's threads gain nothing and fight numba's for the cores: on 2 cores,
    40 LQG designs with the Schur solver took 6.5 s on OpenBLAS's default of 2 threads against 3.0 s on one, and
    12 passes of the machinist's benchmark 21.7 and 26.6 s against 21.0 and 18.1 s (alternating, in one process);
    the numbers are the same either way. A bad value is a :class:`CLIError`."""
    n = _threads_from_env("OPENBLAS_NUM_THREADS")
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=n, user_api="blas")
    return n


#: The environment variable that sets torch's threads while a command scores a model (:func:`set_torch_threads`).
TORCH_THREADS_ENV = "LATHE_ENV_TORCH_THREADS"


def set_torch_threads() -> int:
    """Give torch the threads a command scores models with: ``$LATHE_ENV_TORCH_THREADS``, else
    ``$OMP_NUM_THREADS``, else 1; returns the number. The network of a policy is small and the simulation needs
    the cores: torch's default threads can fight numba's for them on a shared machine (`evaluate` of a v1 SAC
    model was seen at 223 s against 32 s on one thread; on a quiet 2-core machine 42.7 s against 39.5 s), and
    the numbers are the same either way. A bad value is a :class:`CLIError`."""
    n = _threads_from_env(TORCH_THREADS_ENV)
    import torch  # only a model needs it (the sb3 extra)

    torch.set_num_threads(n)
    return n


def load_sb3(path: Path, env_config: EnvConfig | None = None, vecnormalize: str | None = None) -> LoadedPolicy:
    """An SB3 model from ``path`` through :func:`agents.policy_files.load_policy` (its record; ``env_config`` for a
    bare model), with torch on :func:`set_torch_threads` threads."""
    if not path.exists():
        raise CLIError(f"--policy {str(path)!r}: no such model file or run folder")
    require_extra(f"the SB3 model {str(path)!r}", "stable_baselines3", "torch")
    set_torch_threads()
    try:
        pol = load_sb3_policy(path, env_config=env_config, vecnormalize=vecnormalize)
    except ValueError as exc:
        msg = str(exc)
        if "no model record" in msg:
            msg += " (on the command line: --env-kwargs '{\"history\": ...}')"
        raise CLIError(msg) from exc
    # the options that differ from the defaults; randomize only draws training conditions (the protocol sets them)
    defaults = EnvConfig().to_kwargs()
    changed = {k: v for k, v in pol.env_kwargs.items() if k != "randomize" and v != defaults[k]}
    opts = f", env options {changed}" if changed else ""
    norm = ", observations normalised as in training" if pol.normalization is not None else ""
    residual = f", {pol.residual.describe()}" if pol.residual_volts else ""
    desc = f"{pol.backend.upper()} {pol.algo.upper()} model `{path}`{opts}{norm}{residual}"
    if vecnormalize is not None:
        desc += f" (normaliser: {vecnormalize})"
    return LoadedPolicy(pol.name, pol, desc, pol.env_kwargs)


def load_policy(
    spec: str, env_config: EnvConfig | None = None, vecnormalize: str | None = None, version: int = 0
) -> LoadedPolicy:
    """A registered baseline's name (:func:`agents.baselines.registry.baseline_names`: ``passive``, ``pid``,
    ``lqg``, on rig ``version``), the path of an SB3 model ``.zip`` or ``module:attr``; anything else is a
    :class:`CLIError`. ``env_config`` (``--env-kwargs``) gives the env options of a bare model or your own
    policy."""
    if spec in baseline_names():
        return load_baseline(spec, version)
    path = Path(spec)
    if path.suffix.lower() == ".zip" or path.is_dir():  # a model file, or an rl-zoo3 run folder
        return load_sb3(path, env_config, vecnormalize)
    if ":" in spec and not path.exists():
        return load_attr(spec, env_config, version)
    names = ", ".join(repr(name) for name in baseline_names())
    raise CLIError(f"unknown --policy {spec!r}: expected {names}, the path of an SB3 model .zip or module:attr")


def run_evaluation(lp: LoadedPolicy, proto: EvalProtocol, progress: bool | None = None) -> EvalResult:
    """:func:`lathe_env.evaluation.evaluate` under the policy's name (a progress bar on a terminal); env options
    that contradict the policy's own are a :class:`CLIError`."""
    try:
        return evaluate(
            lp.policy, proto, name=lp.name, progress=show_progress(progress), env_kwargs=lp.env_kwargs or None
        )
    except EnvOptionConflict as exc:
        raise CLIError(f"{exc}; the command line's --env / --env-kwargs give the env options") from None
