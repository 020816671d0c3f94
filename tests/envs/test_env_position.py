"""The tool's position along the bar in the envs: the ``position`` reset and env option, ``info["position"]``, the
drawn positions of ``TurningRandom-v1``, and the static deflection at a position against the FRF's static value."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import lathe_env
from lathe_env.analysis.frequency import b_lim, frf
from lathe_env.envs.vector_env import TurningVectorEnv
from lathe_env.workpiece import DEFAULT_POSITION, bar_at


def _unwrapped_params(env: gym.Env) -> lathe_env.TurningParams:  # type: ignore[type-arg]
    return env.unwrapped._batch.params[0]  # type: ignore[attr-defined]


@pytest.mark.parametrize("version", [0, 1])
@pytest.mark.parametrize("x", [0.08, 0.3, 0.5, 0.85])
def test_reset_at_a_position_runs_the_bar_there(version: int, x: float) -> None:
    env = gym.make(f"lathe_env/Turning-v{version}")
    _, info = env.reset(seed=0, options={"position": x})
    base = lathe_env.default_params(version)
    want = bar_at(base, x)
    assert _unwrapped_params(env) == want
    assert info["position"] == x
    # the static deflection of steady cutting: G(0) k_s b0 a0 of the machine at x (an independent formula)
    c = want.cut
    d_eq = float(np.real(frf(want, 0.0))) * c.k_s * c.b0 * c.a0
    assert info["d_eq"] == pytest.approx(d_eq, rel=1e-6)
    _, _, _, _, step_info = env.step(np.zeros(1, dtype=np.float32))
    assert step_info["position"] == x
    # a reset without the option goes back to the parameters' own workpiece
    _, info = env.reset(seed=0)
    assert _unwrapped_params(env) == base
    assert info["position"] == DEFAULT_POSITION
    env.close()


def test_stiffer_near_the_supports() -> None:
    """The static deflection under the same cutting force is largest mid-span and falls toward both supports."""
    env = gym.make("lathe_env/Turning-v1")
    d = [env.reset(seed=0, options={"position": x})[1]["d_eq"] for x in (0.05, 0.2, 0.45, 0.8, 0.95)]
    assert d[2] > d[1] > d[0] and d[2] > d[3] > d[4]
    env.close()


def test_env_option_sets_the_default_position() -> None:
    env = gym.make("lathe_env/Turning-v1", position=0.2)
    _, info = env.reset(seed=0)
    assert info["position"] == 0.2
    assert _unwrapped_params(env) == bar_at(lathe_env.default_params(1), 0.2)
    _, info = env.reset(seed=0, options={"position": 0.7})  # the reset option wins
    assert info["position"] == 0.7
    env.close()


@pytest.mark.parametrize("bad", [float("nan"), -0.1, 1.5, "mid", None])
def test_bad_positions_are_refused_naming_the_option(bad: object) -> None:
    env = gym.make("lathe_env/Turning-v1")
    if bad is None:  # None means "no position": allowed
        env.reset(seed=0, options={"position": None})
        return
    with pytest.raises(ValueError, match=re.escape("options['position']")):
        env.reset(seed=0, options={"position": bad})
    env.close()


def test_a_position_at_a_support_is_refused() -> None:
    env = gym.make("lathe_env/Turning-v1")
    with pytest.raises(ValueError, match="position"):
        env.reset(seed=0, options={"position": 0.0})  # the tailstock centre: a node of every mode
    with pytest.raises(ValueError, match="position"):
        gym.make("lathe_env/Turning-v1", position=2.0)
    env.close()


def test_random_v1_draws_positions_over_the_working_length() -> None:
    env = gym.make("lathe_env/TurningRandom-v1")
    lo, hi = lathe_env.default_params(1).bar.working_range
    xs = []
    for seed in range(12):
        _, info = env.reset(seed=seed)
        x = info["position"]
        xs.append(x)
        assert lo <= x <= hi
        p = _unwrapped_params(env)
        # the limit in info is the drawn machine's (bar at x, modal spread, drawn speed), and b0 its drawn ratio
        assert info["b_lim"] == pytest.approx(float(b_lim(p, info["rpm"], df_hz=0.1)), rel=1e-9)
        assert p.cut.b0 == pytest.approx(info["b_ratio"] * info["b_lim"], rel=1e-12)
    assert max(xs) - min(xs) > 0.3  # spread over the bar, not one point
    # a fixed position with the rest drawn
    _, info = env.reset(seed=3, options={"position": 0.6})
    assert info["position"] == 0.6
    env.close()


def test_vector_env_reports_positions() -> None:
    venv = TurningVectorEnv(3, version=1, position=0.3)
    _, info = venv.reset(seed=0)
    assert np.all(info["position"] == 0.3)
    _, _, _, _, info = venv.step(np.zeros((3, 1), dtype=np.float32))
    assert np.all(info["position"] == 0.3)
    venv.close()


def test_v1_runs_two_bar_modes_and_observes_the_second() -> None:
    """The realistic rig's bar has two modes at a position (16 states); its full observation shows the second
    mode's share of x_w (index 16, 10 um) and rate (17, 1 cm/s); on a bar of one mode they read 0."""
    from lathe_env.plant.turning import PLANT_V1_BAR2

    env = gym.make("lathe_env/Turning-v1", obs="full", history=2)
    obs, _ = env.reset(seed=0, options={"start": "steady", "perturbation": 5e-6, "position": 0.2})
    core = env.unwrapped._batch.core  # type: ignore[attr-defined]
    assert core.plant is PLANT_V1_BAR2 and core.x.shape[1] == 16
    for _ in range(3):
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    z, vz = core.x[0, 14] - core.x_eq[0, 14], core.x[0, 15]
    assert abs(z) > 0
    assert obs[16] == pytest.approx(z / 1e-5, rel=1e-5) and obs[17] == pytest.approx(vz / 1e-2, rel=1e-5)
    p1 = lathe_env.default_params(1)
    p1 = p1.replace(bar=p1.bar.replace(n_modes=1))
    one = gym.make("lathe_env/Turning-v1", params=p1, obs="full", history=2)
    obs, _ = one.reset(seed=0, options={"position": 0.2})
    obs, *_ = one.step(np.zeros(1, dtype=np.float32))
    assert obs[16] == 0.0 and obs[17] == 0.0
    with pytest.raises(ValueError, match=re.escape("bar.n_modes = 2")):
        p0 = lathe_env.default_params(0)
        gym.make("lathe_env/Turning-v0", params=p0.replace(bar=p0.bar.replace(n_modes=2)), obs="full")


def test_at_position_reports_the_position_and_keeps_the_parameters() -> None:
    """An evaluation run's parameters already hold the bar's modes at its position, and perhaps a plant error
    after them (here k_ws + 20 %): ``at_position`` reports and observes the position, the parameters stay (a
    ``position`` option would recompute the modes and undo the error)."""
    p = bar_at(lathe_env.default_params(1), 0.2)
    varied = p.replace(mech=p.mech.replace(k_ws=1.2 * p.mech.k_ws))
    env = gym.make("lathe_env/Turning-v1", params=varied, observe_condition=True)
    obs, info = env.reset(seed=0, options={"at_position": 0.2})
    assert info["position"] == 0.2
    assert _unwrapped_params(env) == varied
    bar_len = env.unwrapped._batch.bar_len[0]  # type: ignore[attr-defined]
    assert obs[-1] == pytest.approx(0.2 / bar_len)  # the observed condition: the position over the bar's length
    _, info = env.reset(seed=0)  # without it, the parameters' own values are reported as mid-span's
    assert info["position"] == DEFAULT_POSITION
    env.close()
    # the env's own position option is a default: a run that says where it is wins, and keeps its parameters
    env = gym.make("lathe_env/Turning-v1", params=varied, position=0.6)
    _, info = env.reset(seed=0, options={"at_position": 0.2})
    assert info["position"] == 0.2 and _unwrapped_params(env) == varied
    env.close()


@pytest.mark.parametrize(
    ("options", "kwargs", "message"),
    [
        ({"at_position": 0.2, "position": 0.3}, {}, "not with options['position']"),
        ({"at_position": 0.2}, {"traverse": True}, "a traverse"),
        ({"at_position": float("nan")}, {}, "options['at_position'] must be a finite number"),
        ({"at_position": "mid"}, {}, "options['at_position'] must be a finite number"),
        ({"at_position": 1.5}, {}, "options['at_position']"),
    ],
)
def test_bad_at_position_is_refused_naming_the_option(
    options: dict[str, object], kwargs: dict[str, object], message: str
) -> None:
    env = gym.make("lathe_env/Turning-v1", **kwargs)
    with pytest.raises(ValueError, match=re.escape(message)):
        env.reset(seed=0, options=options)
    env.close()
    rand = gym.make("lathe_env/TurningRandom-v1")
    with pytest.raises(ValueError, match="a randomised env"):
        rand.reset(seed=0, options={"at_position": 0.2})
    rand.close()


def test_vector_env_takes_one_at_position_per_env() -> None:
    params = [bar_at(lathe_env.default_params(1), x) for x in (0.1, 0.5, 0.8)]
    venv = TurningVectorEnv(3, params, version=1)
    _, info = venv.reset(seed=0, options={"at_position": [0.1, 0.5, 0.8]})
    np.testing.assert_array_equal(info["position"], [0.1, 0.5, 0.8])
    assert [venv._batch.params[e] for e in range(3)] == params
    with pytest.raises(ValueError, match=r"options\['at_position'\]: a sequence must have num_envs=3 entries"):
        venv.reset(seed=0, options={"at_position": [0.1, 0.5]})
    venv.close()
