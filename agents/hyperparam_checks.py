"""Checks of a hyperparameter entry against its algorithm's constructor, before anything runs or is written.

The known keys and their types are read from the algorithm class itself (:func:`inspect.signature` of SB3's
constructor: parameter names and annotations), so an SB3 release's arguments are known without a list of them
here; the ranges are a table of the arguments whose meaning bounds them (discount factors in (0, 1], sizes at
least 1, ...). Every refusal is a one-line ``ValueError`` that starts with ``where`` (the file and the env id of
the entry) and names the key: a value SB3 would take and fail on only after the first rollout (``n_epochs: 2.5``
in ``range()``) is refused here instead.
"""

from __future__ import annotations

import collections.abc
import difflib
import inspect
import math
import types
import typing
from collections.abc import Callable
from typing import Any

__all__ = ["RESERVED", "check_algo_kwargs", "number", "whole_number"]

#: Constructor arguments that ``train.py`` sets itself (from the command line or the run): not file keys.
RESERVED = frozenset({"env", "seed", "device", "verbose", "tensorboard_log", "_init_setup_model"})

#: Bounds of the arguments whose meaning has them: (what the message says, the test).
_RANGES: dict[str, tuple[str, Callable[[float], bool]]] = {
    "n_steps": (">= 1", lambda v: v >= 1),
    "batch_size": (">= 1", lambda v: v >= 1),
    "n_epochs": (">= 1", lambda v: v >= 1),
    "buffer_size": (">= 1", lambda v: v >= 1),
    "learning_starts": (">= 0", lambda v: v >= 0),
    "gradient_steps": (">= -1 (-1: as many as env steps)", lambda v: v >= -1),
    "target_update_interval": (">= 1", lambda v: v >= 1),
    "policy_delay": (">= 1", lambda v: v >= 1),
    "stats_window_size": (">= 1", lambda v: v >= 1),
    "sde_sample_freq": (">= -1", lambda v: v >= -1),
    "gamma": ("in (0, 1]", lambda v: 0 < v <= 1),
    "gae_lambda": ("in [0, 1]", lambda v: 0 <= v <= 1),
    "tau": ("in (0, 1]", lambda v: 0 < v <= 1),
    "learning_rate": ("> 0", lambda v: v > 0),
    "clip_range": ("> 0", lambda v: v > 0),
    "clip_range_vf": ("> 0", lambda v: v > 0),
    "ent_coef": (">= 0", lambda v: v >= 0),
    "vf_coef": (">= 0", lambda v: v >= 0),
    "max_grad_norm": ("> 0", lambda v: v > 0),
    "target_kl": ("> 0", lambda v: v > 0),
    "target_policy_noise": (">= 0", lambda v: v >= 0),
    "target_noise_clip": (">= 0", lambda v: v >= 0),
    "rms_prop_eps": ("> 0", lambda v: v > 0),
}
_TRAIN_FREQ_UNITS = ("step", "episode")  # stable_baselines3.common.type_aliases.TrainFrequencyUnit


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def whole_number(value: Any, key: str, where: str, low: int | None = None) -> int:
    """``value`` as an int: an int, or a float without a fraction (YAML writes ``!!float 1e6``); ``low`` the
    smallest allowed. Anything else is a one-line ``ValueError`` naming ``key``."""
    if not (_is_number(value) and math.isfinite(value) and float(value).is_integer()):
        raise ValueError(f"{where}: {key} must be a whole number, got {value!r}")
    if low is not None and value < low:
        raise ValueError(f"{where}: {key} must be >= {low}, got {value!r}")
    return int(value)


def number(value: Any, key: str, where: str, test: Callable[[float], bool] = lambda v: True, bound: str = "") -> float:
    """``value`` as a finite float passing ``test`` (``bound`` says it in the message); otherwise one line."""
    if not (_is_number(value) and math.isfinite(value)):
        raise ValueError(f"{where}: {key} must be a finite number{' ' + bound if bound else ''}, got {value!r}")
    if not test(float(value)):
        raise ValueError(f"{where}: {key} must be {bound}, got {value!r}")
    return float(value)


def _arms(tp: Any) -> tuple[Any, ...]:
    """The alternatives of a union annotation (``int | None``, ``Union[...]``), or the annotation alone."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return typing.get_args(tp)
    return (tp,)


def _accepts(tp: Any, value: Any) -> bool:
    """Whether ``value`` (read from YAML and converted) fits the annotation ``tp``; an annotation that cannot be
    checked here (a forward reference, ``Any``, a class YAML cannot name) lets it pass to SB3."""
    if tp is inspect.Parameter.empty or tp is Any or isinstance(tp, str | typing.ForwardRef):
        return True
    if len(_arms(tp)) > 1:
        return any(_accepts(arm, value) for arm in _arms(tp))
    if tp is None or tp is type(None):
        return value is None
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return _is_number(value)
    origin = typing.get_origin(tp) or tp
    if origin is collections.abc.Callable:
        return callable(value)
    if origin is type:
        return isinstance(value, type)
    return isinstance(value, origin) if isinstance(origin, type) else True


def _describe(tp: Any) -> str:
    """The annotation ``tp`` in words (``int | None``: "a whole number or null")."""
    words = []
    for arm in _arms(tp):
        origin = typing.get_origin(arm) or arm
        word = {
            bool: "true or false",
            int: "a whole number",
            float: "a number",
            str: "a string",
            dict: "a mapping",
            tuple: "a list",
            list: "a list",
            type(None): "null",
            collections.abc.Callable: "a schedule 'lin_<value>'",
        }.get(origin, getattr(origin, "__name__", str(origin)))
        if word not in words:
            words.append(word)
    return " or ".join(words)


def _check_value(cls: Any, key: str, value: Any, tp: Any, where: str) -> Any:
    """``value`` of argument ``key`` checked against its annotation ``tp`` and range; the value to pass."""
    if isinstance(value, float) and value.is_integer() and not _accepts(tp, value) and _accepts(tp, int(value)):
        value = int(value)  # !!float 1e6 where the algorithm takes an int
    if not _accepts(tp, value):
        raise ValueError(
            f"{where}: {key} must be {_describe(tp)} for {cls.__name__}, got {value!r} ({type(value).__name__})"
        )
    if key == "train_freq":
        freq = value if isinstance(value, tuple) else (value, "step")
        if len(freq) != 2 or not _accepts(int, freq[0]) or freq[0] < 1 or freq[1] not in _TRAIN_FREQ_UNITS:
            raise ValueError(
                f"{where}: train_freq must be a whole number >= 1 or [n, 'step' | 'episode'], got {value!r}"
            )
    elif key in ("ent_coef", "target_entropy") and isinstance(value, str):
        # SAC: "auto" (learned), "auto_<initial value>" for ent_coef; a number otherwise
        init = value.removeprefix("auto_") if key == "ent_coef" and value.startswith("auto_") else None
        ok = value == "auto" or (init is not None and _positive(init))
        if not ok:
            raise ValueError(f"{where}: {key} must be a number, 'auto' or 'auto_<initial value>', got {value!r}")
    elif _is_number(value):
        if not math.isfinite(value):
            raise ValueError(f"{where}: {key} must be finite, got {value!r}")
        if key in _RANGES and not _RANGES[key][1](value):
            raise ValueError(f"{where}: {key} must be {_RANGES[key][0]}, got {value!r}")
    return value


def _positive(text: str) -> bool:
    try:
        v = float(text)
    except ValueError:
        return False
    return math.isfinite(v) and v > 0


def check_algo_kwargs(cls: Any, kwargs: dict[str, Any], where: str) -> dict[str, Any]:
    """``kwargs`` (constructor arguments of algorithm class ``cls``, schedules and dict strings already converted)
    checked against the constructor's signature: every key one of its arguments (not one ``train.py`` sets), every
    value of its annotated type and in range. The arguments to pass (integral floats as ints)."""
    params = inspect.signature(cls).parameters  # the library's own list of what the algorithm takes
    takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    known = [k for k in params if k not in RESERVED and k not in ("policy", "self")]
    out: dict[str, Any] = {}
    for key, value in kwargs.items():
        if key in RESERVED:
            raise ValueError(f"{where}: {key!r} is set by train.py (its command line and the run), not by the file")
        if key not in params:
            if takes_any:
                out[key] = value
                continue
            near = difflib.get_close_matches(str(key), known, n=1)
            hint = f"did you mean {near[0]!r}?" if near else f"its arguments: {', '.join(sorted(known))}"
            raise ValueError(f"{where}: unknown key {key!r}: {cls.__name__} takes no such argument ({hint})")
        out[key] = _check_value(cls, key, value, params[key].annotation, where)
    return out
