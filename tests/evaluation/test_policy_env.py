"""Every public function that takes a policy runs it with the policy's own env options (its ``env_kwargs``) when
the caller passes none, and refuses a caller's other value of one of them in one line naming the function, the
option and both values (:func:`lathe_env.evaluation.rollout.policy_env_config`)."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

import agents
import lathe_env
from agents.linearise import operating_point, steady_state
from lathe_env.envs.config import EnvConfig
from lathe_env.evaluation import (
    ROBUSTNESS_V0,
    RUN_OPTIONS,
    EnvOptionConflict,
    EvalProtocol,
    evaluate,
    evaluate_robustness,
    pass_limit,
    pass_limits,
    policy_env_config,
    productivity_curve,
    record_episode,
    run_lockstep,
    simulate_pass,
    simulate_passes,
    stability_gain,
    stability_map,
)
from lathe_env.params import TurningParams

ROOT = Path(__file__).resolve().parents[2]
#: The fake policy's own options: none of them the defaults (history 4, no programmed condition, u_max).
OWN = {"history": 7, "observe_condition": True, "action_volts": 1.5}
#: A caller's options that contradict the policy's own history.
OTHER = {"history": 4}
P0 = lathe_env.default_params()
#: 0.1 s episodes: 200 control steps.
SHORT = P0.replace(sim=P0.sim.replace(episode_s=0.1))
#: A bar with 2 mm of working length: a pass of 0.8 s at 1500 rpm and 0.1 mm/rev, in 4 segments of 0.2 s.
SHORT_BAR = P0.replace(bar=P0.bar.replace(margin=0.5 * P0.bar.L - 1e-3))
TINY = EvalProtocol(rpm_grid=(1600.0,), b_ratios=(0.7,), seeds=(0,), episode_s=0.1)
#: The shortest search of a pass limit: two passes, the bracket taken as given
PASS_SEARCH: dict[str, Any] = {"b_lo": 5e-5, "b_hi": 4e-4, "rtol": 0.9, "segments": 2, "window": 1e-3,
                               "check_bracket": False}  # fmt: skip


class OwnOptionsPolicy:
    """The passive holder (action 0) that carries env options and checks the observation they give."""

    def __init__(self, env_kwargs: dict[str, Any] | None = None) -> None:
        self.env_kwargs = dict(OWN if env_kwargs is None else env_kwargs)
        self.n_obs = EnvConfig.from_dict(self.env_kwargs).n_obs
        self.calls = 0

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        obs = np.atleast_2d(observation)
        assert obs.shape[1] == self.n_obs, f"observation {obs.shape} under the policy's own options ({self.n_obs},)"
        self.calls += 1
        return np.zeros((obs.shape[0], 1), dtype=np.float32), state


#: Every public function that takes a policy and builds envs for it, called at its smallest setting with
#: ``env_kwargs`` (``None``: the caller passes none).
CASES: dict[str, Callable[[Any, dict[str, Any] | None], object]] = {
    "evaluate": lambda pol, kw: evaluate(pol, TINY, env_kwargs=kw, noise_floor=False),
    "evaluate_robustness": lambda pol, kw: evaluate_robustness(
        pol, TINY, variations=ROBUSTNESS_V0[:1], env_kwargs=kw, nominal=False
    ),
    "run_lockstep": lambda pol, kw: run_lockstep(pol, [SHORT], [0], {"start": "entry"}, env_kwargs=kw),
    "record_episode": lambda pol, kw: record_episode(pol, SHORT, **(kw or {})),
    "stability_map": lambda pol, kw: stability_map(pol, P0, [1500.0], [1e-4], duration=0.2, env_kwargs=kw),
    "stability_gain": lambda pol, kw: stability_gain(
        pol, P0, [1500.0], (1e-6,), False, b_grid=[1e-4, 2e-4], duration=0.2, env_kwargs=kw
    ),
    "simulate_pass": lambda pol, kw: simulate_pass(pol, SHORT_BAR, segments=4, window=1e-3, env_kwargs=kw),
    "pass_limit": lambda pol, kw: pass_limit(pol, SHORT_BAR, 1500.0, **PASS_SEARCH, env_kwargs=kw),
    "simulate_passes": lambda pol, kw: simulate_passes(pol, [SHORT_BAR], segments=2, window=1e-3, env_kwargs=kw),
    "pass_limits": lambda pol, kw: pass_limits(
        pol, [SHORT_BAR], 2e-4, rtol=0.5, grow=1.6, segments=2, window=1e-3, env_kwargs=kw
    ),
    "productivity_curve": lambda pol, kw: productivity_curve(pol, SHORT_BAR, [1500.0], **PASS_SEARCH, env_kwargs=kw),
    "operating_point": lambda pol, kw: operating_point(pol, P0, kw, seconds=0.1),
    "steady_state": lambda pol, kw: steady_state(pol, P0, kw, seconds=0.1),
}
#: Public functions with a ``policy`` parameter that build no env from env options, and why.
EXEMPT = {
    # an SB3 model's tangent law: it reads the loaded model's own env_config (and its network) itself and takes
    # no env options; its operating point is operating_point's, a case above
    "linearise": "takes no env options: the SB3Policy's own env_config",
    # the machinist's selection score of a checkpoint: the policy's own options, the selection set's bins
    "pass_selection_score": "takes no env options: the policy's own, through pass_limits (a case above)",
    # the helper every case goes through, checked on its own below
    "policy_env_config": "the resolution itself",
}
#: The packages whose modules' public functions are checked.
PACKAGES = (lathe_env, agents)


def _public_policy_functions() -> dict[str, str]:
    """Every function named in an ``__all__`` of lathe_env (but its command line) or agents with a ``policy``
    parameter, by name, with the module that defines it."""
    found: dict[str, str] = {}
    for pkg in PACKAGES:
        names = [pkg.__name__] + [m.name for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")]
        for name in names:
            if name.startswith("lathe_env.cli"):
                continue
            try:
                module = importlib.import_module(name)
            except ModuleNotFoundError as exc:  # an optional dependency (the sb3 extra) not installed
                if (exc.name or "").split(".")[0] in ("lathe_env", "agents"):
                    raise
                continue
            for attr in getattr(module, "__all__", ()):
                obj = getattr(module, attr)
                if inspect.isfunction(obj) and "policy" in inspect.signature(obj).parameters:
                    found[obj.__name__] = obj.__module__
    return found


def test_every_public_function_that_takes_a_policy_is_a_case() -> None:
    found = _public_policy_functions()
    assert {"evaluate", "stability_gain", "operating_point"} <= set(found)  # the walk sees both packages
    missing = sorted(set(found) - set(CASES) - set(EXEMPT))
    assert not missing, f"public functions with a policy parameter and no case here: {missing}"
    gone = sorted((set(CASES) | set(EXEMPT)) - set(found))
    assert not gone, f"cases of functions that are no longer public: {gone}"


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_policy_s_own_options_are_the_default(name: str) -> None:
    pol = OwnOptionsPolicy()
    CASES[name](pol, None)
    assert pol.calls > 0


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_contradicting_option_is_refused_in_one_line(name: str) -> None:
    pol = OwnOptionsPolicy()
    with pytest.raises(EnvOptionConflict) as err:  # a ValueError of its own type: a command line names the flag
        CASES[name](pol, OTHER)
    msg = str(err.value)
    assert msg.startswith(f"{name}: env_kwargs history = 4 contradicts the policy's own history = 7"), msg
    assert "\n" not in msg
    assert pol.calls == 0  # refused before any run


def test_options_the_policy_leaves_open_and_the_run_s_stay_the_caller_s() -> None:
    pol = OwnOptionsPolicy({"history": 7, "damage_limit": 1e-4})
    cfg = policy_env_config(pol, {"obs": "measured", "damage_limit": 5e-4, "start": "steady"}, "f")
    assert (cfg.history, cfg.damage_limit, cfg.start) == (7, 5e-4, "steady")
    assert policy_env_config(pol, {"history": 7}, "f") == EnvConfig(history=7, damage_limit=1e-4)
    # the same value in another type is no contradiction; an EnvConfig sets every option
    assert policy_env_config(pol, {"history": np.int64(7)}, "f").history == 7
    with pytest.raises(ValueError, match=r"^f: env_kwargs history = 4 contradicts"):
        policy_env_config(pol, EnvConfig(damage_limit=1e-4), "f")
    # a policy without options: the defaults with the caller's, as before
    assert policy_env_config(object(), None, "f") == EnvConfig()
    assert policy_env_config(object(), {"history": 9}, "f") == EnvConfig(history=9)
    # an EnvConfig as the policy's options fixes every one of them
    fixed = OwnOptionsPolicy()
    fixed.env_kwargs = EnvConfig(history=7)  # type: ignore[assignment]
    with pytest.raises(ValueError, match=r"^f: env_kwargs obs = 'full' contradicts the policy's own obs = 'measured'"):
        policy_env_config(fixed, {"obs": "full"}, "f")


def test_a_policy_of_another_rig_or_with_bad_options_is_refused_in_one_line() -> None:
    pol = OwnOptionsPolicy({"history": 7, "version": 1})
    with pytest.raises(ValueError, match=r"^stability_map: the parameters are of rig version 0 but the policy's own"):
        stability_map(pol, P0, [1500.0], [1e-4], duration=0.2)
    with pytest.raises(ValueError, match=r"^evaluate: env_kwargs version = 0 contradicts the policy's own version = 1"):
        evaluate(pol, TINY, env_kwargs={"version": 0})
    bad = OwnOptionsPolicy()
    bad.env_kwargs = {"histroy": 7}
    with pytest.raises(ValueError, match=r"^f: the policy's env_kwargs: unknown env options \['histroy'\]"):
        policy_env_config(bad, None, "f")
    bad.env_kwargs = 7  # type: ignore[assignment]
    with pytest.raises(ValueError, match=r"^f: the policy's env_kwargs must be a mapping"):
        policy_env_config(bad, None, "f")


def test_every_env_option_is_the_policy_s_or_the_run_s() -> None:
    # a new option must be classified: the policy's (refused when contradicted) unless it is listed as the run's
    fields = {f.name for f in dataclasses.fields(EnvConfig)}
    assert RUN_OPTIONS <= fields
    assert fields - RUN_OPTIONS == {"obs", "history", "version", "observe_condition", "action_volts"}


def test_a_shipped_model_s_stability_gain_needs_no_env_kwargs() -> None:
    pytest.importorskip("stable_baselines3")
    from agents.policy_files import load_policy

    pol = load_policy(ROOT / "models" / "sac_TurningRandom-v1_seed0.zip")
    p: TurningParams = lathe_env.default_params(pol.env_config.version)
    gain = stability_gain(pol, p, [1500.0], (1e-6,), False, b_grid=[1e-4, 2e-4], duration=0.2)
    assert np.isfinite(gain.worst)
    with pytest.raises(ValueError, match=r"^stability_gain: env_kwargs history = 4 contradicts .* history = 16"):
        stability_gain(pol, p, [1500.0], (1e-6,), False, b_grid=[1e-4, 2e-4], duration=0.2, env_kwargs=OTHER)
