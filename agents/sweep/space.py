"""Search spaces: :class:`ParamSpec` and :func:`load_space` (``agents/hyperparams/search_spaces.yml``), and the
mapping of sampled values to PID gains (:func:`pid_gains_from`) and to rl-zoo3 hyperparameters
(:func:`rl_hyperparams`), with the current setting as a baseline trial (:func:`_pid_baseline`,
:func:`_rl_baseline`)."""

from __future__ import annotations

import ast
import contextlib
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: The search spaces beside the hyperparameter files (``agents/hyperparams/``, one level above this package).
SEARCH_SPACES = Path(__file__).resolve().parents[1] / "hyperparams" / "search_spaces.yml"


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of a search space (see the header of ``search_spaces.yml``)."""

    name: str
    type: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    choices: tuple[Any, ...] = ()

    def distribution(self) -> Any:
        """The Optuna distribution of this parameter."""
        # heavy optional dependency: imported when used
        from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

        if self.type == "categorical":
            return CategoricalDistribution(self.choices)
        assert self.low is not None and self.high is not None
        if self.type == "int":
            return IntDistribution(int(self.low), int(self.high), log=self.log, step=int(self.step or 1))
        return FloatDistribution(self.low, self.high, log=self.log, step=self.step)

    def suggest(self, trial: Any) -> Any:
        """``trial.suggest_*`` of this parameter."""
        if self.type == "categorical":
            return trial.suggest_categorical(self.name, list(self.choices))
        assert self.low is not None and self.high is not None
        if self.type == "int":
            return trial.suggest_int(self.name, int(self.low), int(self.high), log=self.log, step=int(self.step or 1))
        return trial.suggest_float(self.name, self.low, self.high, log=self.log, step=self.step)

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form (stored in the study: workers must agree on the space)."""
        if self.type == "categorical":
            return {"type": self.type, "choices": list(self.choices)}
        d: dict[str, Any] = {"type": self.type, "low": self.low, "high": self.high, "log": self.log}
        if self.step is not None:
            d["step"] = self.step
        return d


# ---------------------------------------------------------------------------------------------- search spaces
def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _spec(name: str, raw: Any, where: str) -> ParamSpec:
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: must be a mapping {{type: ..., ...}}, got {raw!r}")
    unknown = set(raw) - {"type", "low", "high", "log", "step", "choices"}
    if unknown:
        raise ValueError(f"{where}: unknown keys {sorted(unknown)}")
    kind = raw.get("type")
    if kind == "categorical":
        choices = raw.get("choices")
        if not isinstance(choices, list) or not choices:
            raise ValueError(f"{where}: a categorical parameter needs a non-empty list of choices")
        for c in choices:
            if not (c is None or isinstance(c, bool | int | float | str)):
                raise ValueError(f"{where}: choices must be numbers, strings, booleans or null, got {c!r}")
        return ParamSpec(name, "categorical", choices=tuple(choices))
    if kind not in ("float", "int"):
        raise ValueError(f"{where}: type must be float, int or categorical, got {kind!r}")
    low, high = _number(raw.get("low"), f"{where}.low"), _number(raw.get("high"), f"{where}.high")
    log = raw.get("log", False)
    if not isinstance(log, bool):
        raise ValueError(f"{where}.log must be true or false, got {log!r}")
    step = None if raw.get("step") is None else _number(raw["step"], f"{where}.step")
    if not low < high:
        raise ValueError(f"{where}: need low < high, got {low}, {high}")
    if log and (low <= 0 or step is not None):
        raise ValueError(f"{where}: a log range needs low > 0 and no step")
    if kind == "int" and not (low.is_integer() and high.is_integer() and (step is None or step.is_integer())):
        raise ValueError(f"{where}: an int parameter needs integer low, high and step")
    return ParamSpec(name, kind, low=low, high=high, log=log, step=step)


def load_space(algo: str, path: str | os.PathLike[str] | None = None) -> list[ParamSpec]:
    """The search space of ``algo`` in ``path`` (default :data:`SEARCH_SPACES`); ``ValueError`` naming the problem."""
    p = Path(path) if path is not None else SEARCH_SPACES
    if not p.is_file():
        raise ValueError(f"search-space file {str(p)!r} does not exist")
    import yaml  # the sb3 extra (pyyaml): imported when used, so that a core install imports the command line

    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{p}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict) or algo not in data:
        known = ", ".join(sorted(data)) if isinstance(data, dict) else "none"
        raise ValueError(f"{p}: no search space for {algo!r} (spaces: {known})")
    entry = data[algo]
    if not isinstance(entry, dict) or not entry:
        raise ValueError(f"{p}: the space of {algo!r} must be a non-empty mapping of parameters")
    specs = [_spec(str(name), raw, f"{p}: {algo}.{name}") for name, raw in entry.items()]
    if algo == "pid":
        allowed = set(_pid_names())
        bad = [s.name for s in specs if s.name not in allowed]
        if bad:
            raise ValueError(f"{p}: pid parameters must be among {sorted(allowed)}, got {bad}")
    else:
        for s in specs:
            head, _, key = s.name.partition(".")
            if (key and head not in ("env_kwargs", "policy_kwargs")) or not re.fullmatch(r"[A-Za-z_][\w.]*", s.name):
                raise ValueError(
                    f"{p}: {algo}.{s.name}: a name is a hyperparameter key, env_kwargs.<key> or policy_kwargs.<key>"
                )
    return specs


# --------------------------------------------------------------------------------------------------- PID space
def _pid_names() -> list[str]:
    from agents.tuning.pid import _SPACE  # agents.tuning.pid loads lathe_env (numba): imported when used

    return [f"z_{name}" for name, _, _ in _SPACE] + ["log10_kp_i"]


def pid_gains_from(params: dict[str, float]) -> Any:
    """:class:`agents.pid.PIDGains` from sampled tuner coordinates; missing ones stay at the shipped gains."""
    from agents.tuning.pid import _gains_of, _x_of, default_gains  # loads lathe_env (numba): imported when used

    x = _x_of(default_gains())
    for j, name in enumerate(_pid_names()):
        if name in params:
            x[j] = float(params[name])
    return _gains_of(x)


def _pid_baseline(specs: list[ParamSpec]) -> dict[str, Any]:
    from agents.tuning.pid import _x_of, default_gains  # loads lathe_env (numba): imported when used

    x = _x_of(default_gains())
    names = _pid_names()
    return {s.name: float(x[names.index(s.name)]) for s in specs}


# ---------------------------------------------------------------------------------------------------- RL space
def _net_arch_call(text: str) -> ast.Call:
    tree = ast.parse(text.strip(), mode="eval").body
    if not (isinstance(tree, ast.Call) and isinstance(tree.func, ast.Name) and tree.func.id == "dict"):
        raise ValueError(f"policy_kwargs {text!r} must be a 'dict(...)' string")
    return tree


def _set_policy_kwarg(text: str | None, key: str, value_src: str) -> str:
    """``policy_kwargs`` string ``dict(...)`` with keyword ``key`` set to the Python source ``value_src``."""
    call = _net_arch_call(text or "dict()")
    node = ast.parse(value_src, mode="eval").body
    for kw in call.keywords:
        if kw.arg == key:
            kw.value = node
            break
    else:
        call.keywords.append(ast.keyword(arg=key, value=node))
    return ast.unparse(call)


def _net_arch(text: str | None) -> list[int] | None:
    """The hidden widths of a ``policy_kwargs`` string's ``net_arch`` list (None: not a plain list)."""
    if not text:
        return None
    for kw in _net_arch_call(text).keywords:
        if kw.arg == "net_arch":
            try:
                value = ast.literal_eval(kw.value)
            except ValueError:
                return None
            return (
                [int(v) for v in value] if isinstance(value, list) and all(isinstance(v, int) for v in value) else None
            )
    return None


def rl_hyperparams(base: dict[str, Any], params: dict[str, Any]) -> dict[str, Any]:
    """The hyperparameter entry ``base`` with the sampled ``params`` applied (see ``search_spaces.yml``)."""
    hp = dict(base)
    hp["env_kwargs"] = dict(base.get("env_kwargs") or {})
    for name, value in params.items():
        head, _, key = name.partition(".")
        if head == "env_kwargs" and key:
            hp["env_kwargs"][key] = value
        elif head == "policy_kwargs" and key:
            hp["policy_kwargs"] = _set_policy_kwarg(hp.get("policy_kwargs"), key, repr(value))
        elif name == "net_width":
            depth = len(_net_arch(hp.get("policy_kwargs")) or [0, 0])
            hp["policy_kwargs"] = _set_policy_kwarg(hp.get("policy_kwargs"), "net_arch", repr([int(value)] * depth))
        elif name in ("learning_rate", "clip_range") and isinstance(hp.get(name), str):
            hp[name] = f"lin_{value}"  # keep the file's linear schedule, from the sampled start
        else:
            hp[name] = value
    if not hp["env_kwargs"]:
        hp.pop("env_kwargs")
    return hp


def _rl_baseline(specs: list[ParamSpec], base: dict[str, Any]) -> dict[str, Any] | None:
    """The file's value of every parameter of the space (None if one is missing or outside its range)."""
    out: dict[str, Any] = {}
    for s in specs:
        head, _, key = s.name.partition(".")
        value: Any
        if head == "env_kwargs" and key:
            value = (base.get("env_kwargs") or {}).get(key)
        elif head == "policy_kwargs" and key:
            value = None
            text = base.get("policy_kwargs")
            for kw in _net_arch_call(text).keywords if text else []:
                if kw.arg == key:
                    with contextlib.suppress(ValueError):
                        value = ast.literal_eval(kw.value)
        elif s.name == "net_width":
            arch = _net_arch(base.get("policy_kwargs"))
            value = arch[0] if arch and len(set(arch)) == 1 else None
        else:
            value = base.get(s.name)
            if isinstance(value, str) and value.startswith("lin_"):
                with contextlib.suppress(ValueError):
                    value = float(value[4:])
        if value is None:
            return None
        try:
            if not s.distribution()._contains(s.distribution().to_internal_repr(value)):
                return None
        except (ValueError, TypeError):
            return None
        out[s.name] = value
    return out
