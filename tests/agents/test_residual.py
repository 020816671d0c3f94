"""Residual policies on the scheduled LQG (agents.residual): the LQG's filter told the voltage really sent, the
training wrapper and a loaded model's policy both exactly the LQG when the agent's action is 0."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.lqg import LQG
from agents.policy_files import SB3Policy, load_policy
from agents.residual import ResidualController
from agents.sb3 import make_training_env, read_hyperparams, setup_from_hyperparams
from lathe_env.envs.batch import ACC_SCALE, STROKE_SCALE
from lathe_env.envs.sb3 import make_sb3_vec_env
from lathe_env.evaluation import evaluate
from lathe_env.evaluation.protocol import EvalProtocol
from lathe_env.params import default_params

ENV = "lathe_env/TurningRandom-v1"
KW: dict[str, Any] = {"history": 4}


class ZeroModel:
    """A model whose action is always 0 (the residual adds nothing)."""

    observation_space = None

    def predict(self, observation: Any, state: Any = None, *args: Any, **kwargs: Any) -> Any:
        return np.zeros((np.asarray(observation).shape[0], 1), dtype=np.float32), state


class ConstModel(ZeroModel):
    """A model whose action is always ``value``."""

    def __init__(self, value: float) -> None:
        self.value = value

    def predict(self, observation: Any, *args: Any, **kwargs: Any) -> Any:
        return np.full((np.asarray(observation).shape[0], 1), self.value, dtype=np.float32), None


def test_the_filter_told_the_sent_voltage_is_the_current_estimator_with_that_voltage() -> None:
    """Oracle: the textbook current estimator ``z_hat = z_pri + M (y - H z_pri)``, ``z_pri+ = F z_hat + G u`` with
    ``u`` the voltage sent (not the LQG's own), from the design's matrices, against predict + sent."""
    p = default_params(1)
    lqg = LQG(p)
    d = lqg.design_for(1600.0, 2e-4, 0.4)
    lqg.schedule([1600.0], [2e-4], [0.4])
    rng = np.random.default_rng(0)
    zp_ref = np.zeros(d.F.shape[0])
    state, n_moved = None, 0
    for k in range(40):
        obs = rng.normal(0.0, 0.01, (1, 8))
        y = np.array([obs[0, 0] * ACC_SCALE, obs[0, 1] * lqg.i_scale, obs[0, 2] * STROKE_SCALE])
        zh = zp_ref + d.M @ (y - d.H @ zp_ref)
        u_own = float(np.clip(-d.K @ zh, -lqg.u_max, lqg.u_max))
        act, state = lqg.predict(obs, state, np.array([k == 0]))
        assert act[0, 0] == pytest.approx(u_own / lqg.u_max, rel=1e-6, abs=1e-9)
        sent = np.clip(act + rng.normal(0.0, 0.05), -1.0, 1.0)
        state = lqg.sent(state, act, sent)
        zp_own = d.F @ zh + d.G * u_own  # what the filter would believe, told its own voltage
        zp_ref = d.F @ zh + d.G * float(sent[0, 0]) * lqg.u_max
        # the fused and the textbook products round differently (states of 1e-8 to 1e2, 40 steps): 1e-5 relative
        np.testing.assert_allclose(state[0], zp_ref, rtol=1e-5, atol=1e-12 * np.abs(zp_ref).max())
        if abs(float(sent[0, 0] - act[0, 0])) > 1e-3:  # the voltage sent enters the filter's command queue
            assert not np.allclose(zp_own, zp_ref, rtol=1e-4, atol=0)
            n_moved += 1
    assert n_moved > 20


def test_a_residual_policy_with_zero_action_scores_as_the_lqg() -> None:
    """Run by run, the evaluation of a zero-action residual model on the LQG is the LQG's (the evaluation
    schedules the residual's LQG through SB3Policy.schedule)."""
    proto = EvalProtocol(
        rpm_grid=(1300.0, 1900.0), b_ratios=(1.2,), seeds=(0,), version=1, positions=(0.2, 0.6), episode_s=0.6
    )
    kw = {**KW, "version": 1}
    pol = SB3Policy(ZeroModel(), None, kw, "zero", "td3", residual_volts=0.05, residual_on="lqg")
    a = evaluate(pol, proto, env_kwargs=kw)
    b = evaluate(LQG(default_params(1)), proto, env_kwargs=kw)
    ra, rb = a.runs, b.runs
    assert len(ra) == len(rb) == 4
    for x, y in zip(ra, rb, strict=True):
        assert x["rms_um"] == y["rms_um"] and x["u_rms_V"] == y["u_rms_V"]
    assert min(r["u_rms_V"] for r in rb) > 1e-3  # the LQG acts
    # a constant residual moves the voltage by exactly its size (no saturation at 5 mV)
    c = evaluate(SB3Policy(ConstModel(0.1), None, kw, "c", "td3", 0.05, "lqg"), proto, env_kwargs=kw)
    assert all(x["u_rms_V"] != y["u_rms_V"] for x, y in zip(c.runs, rb, strict=True))


def test_the_training_wrapper_with_zero_action_is_the_scheduled_lqg() -> None:
    """Step by step over episode ends (a 10 um damage limit ends the first episodes at tool entry), the residual wrapper
    sends what an LQG scheduled from each reset's info sends, and schedules each new episode."""
    kw = {**KW, "damage_limit": 1e-5}
    venv = make_training_env(ENV, 2, 1, kw, None, residual_volts=0.05, residual_on="lqg")
    ref = make_sb3_vec_env(ENV, n_envs=2, seed=1, env_kwargs=kw)  # seeds whose draws all have LQG designs
    lqg = LQG(default_params(1))
    obs_r, obs = venv.reset(), ref.reset()
    np.testing.assert_array_equal(obs_r, obs)

    def schedule() -> None:
        infos = ref.unwrapped.reset_infos
        lqg.schedule([i["rpm"] for i in infos], [i["b0"] for i in infos], [i["position"] for i in infos])

    schedule()
    state, start = None, np.ones(2, dtype=bool)
    u_r, u, n_done = [], [], 0
    for _ in range(150):
        act, state = lqg.predict(np.asarray(obs), state, start)
        obs, _, dones, infos = ref.step(act)
        start = dones
        if dones.any():
            schedule()
            n_done += int(dones.sum())
        obs_r, _, _, infos_r = venv.step(np.zeros((2, 1), dtype=np.float32))
        u.append([i["u"] for i in infos])
        u_r.append([i["u"] for i in infos_r])
    assert n_done >= 2  # episodes ended and new conditions were scheduled
    np.testing.assert_array_equal(obs_r, obs)
    assert np.abs(u).max() > 1e-3
    np.testing.assert_allclose(u_r, u, rtol=0, atol=1e-12)
    assert venv.law.controller._scheduled == lqg._scheduled
    venv.close()
    ref.close()


def test_residual_on_in_the_hyperparameters_and_the_record(tmp_path: Path) -> None:
    hp = read_hyperparams("td3", ENV, Path("agents/hyperparams/td3_residual_lqg.yml"))
    setup = setup_from_hyperparams("td3", ENV, hp)
    assert (setup.residual_volts, setup.residual_on) == (0.0727, "lqg")
    with pytest.raises(ValueError, match="residual_on must be one of pid, lqg"):
        setup_from_hyperparams("td3", ENV, {**hp, "residual_on": "mpc"})
    with pytest.raises(ValueError, match="residual_on needs residual_volts"):
        setup_from_hyperparams("td3", ENV, {k: v for k, v in hp.items() if k != "residual_volts"})
    with pytest.raises(ValueError, match="residual base must be one of"):
        ResidualController(0.05, "mpc", 1)


def test_a_saved_residual_model_loads_on_its_base(tmp_path: Path) -> None:
    from stable_baselines3 import TD3

    from agents.policy_files import save_policy

    venv = make_training_env(ENV, 1, 0, KW, None, residual_volts=0.05, residual_on="lqg")
    model = TD3("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs={"net_arch": [8]}, learning_starts=10)
    path = tmp_path / "td3_TurningRandom-v1_seed0.zip"
    meta = {"algo": "td3", "env_id": ENV, "env_kwargs": KW, "residual_volts": 0.05, "residual_on": "lqg"}
    from agents.policy_files import env_config_for

    meta["env_config"] = env_config_for(ENV, KW).to_dict()
    save_policy(model, path, meta, venv)
    pol = load_policy(path)
    assert pol.residual is not None and pol.residual.base == "lqg" and pol.residual.k == pytest.approx(0.05 / 3.0)
    bad = path.with_suffix(".json")
    bad.write_text(bad.read_text().replace('"residual_on": "lqg"', '"residual_on": "mpc"'))
    with pytest.raises(ValueError, match="residual_on must be one of"):
        load_policy(path)
    venv.close()


def test_where_no_lqg_can_be_designed_the_base_falls_back_to_a_narrower_cut() -> None:
    """A condition TurningRandom-v1 draws (twice the local limit near the stiff end: the chatter is at the tool's
    mode above Nyquist) has no LQG design; the residual's base runs the design at half the width of cut."""
    cond = (1612.7036924894635, 0.002368198697515097, 0.8090019269289745)
    lqg = LQG(default_params(1))
    with pytest.raises(ValueError, match="Riccati"):
        lqg.design_for(*cond)
    law = ResidualController(0.05, "lqg", 1)
    law.schedule([1600.0, cond[0]], [2e-4, cond[1]], [0.4, cond[2]])
    assert law.controller._scheduled[0] == (1600.0, 2e-4, 0.4)
    rpm, b0, pos = law.controller._scheduled[1]
    assert (rpm, pos) == (cond[0], cond[2]) and b0 == cond[1] / 2
    act, _ = law.base_action(np.zeros((2, 8)), None, np.ones(2, dtype=bool))
    assert np.all(np.isfinite(act))


def test_the_lqg_keeps_a_bounded_number_of_designs(monkeypatch: pytest.MonkeyPatch) -> None:
    """A residual's training draws a new condition every episode: the process-wide design cache drops the least
    recently used design beyond DESIGN_CACHE, a kept design is returned as it was, and every LQG of the same
    nominal machine and weights (the LQG baseline and the residuals on it) shares it."""
    from collections import OrderedDict

    import agents.baselines.lqg as lqg_module

    monkeypatch.setattr(lqg_module, "DESIGN_CACHE", 2)
    monkeypatch.setattr(lqg_module, "_DESIGNS", OrderedDict())
    lqg = LQG(default_params(1))
    first = lqg.design_for(1500.0, 1e-4, 0.3)
    assert LQG(default_params(1)).design_for(1500.0, 1e-4, 0.3) is first  # shared by another instance
    lqg.design_for(1600.0, 1e-4, 0.3)
    assert lqg.design_for(1500.0, 1e-4, 0.3) is first  # used again: now the most recent
    lqg.design_for(1700.0, 1e-4, 0.3)
    assert len(lqg_module._DESIGNS) == 2
    assert lqg.design_for(1500.0, 1e-4, 0.3) is first  # 1600 rpm was dropped, not 1500
    assert all(cond != (1600.0, 1e-4, 0.3) for _, _, cond, _ in lqg_module._DESIGNS)
    # another machine is another design
    other = LQG(default_params(1).replace(sim=default_params(1).sim.replace(latency_steps=2)))
    assert other.design_for(1500.0, 1e-4, 0.3) is not first
