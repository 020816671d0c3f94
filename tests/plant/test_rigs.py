"""The rig registry and the rig object: every rig is consistent with its plants, the env's observations are what
the rig declares (sizes, channels decoded back to the physical signals the env reports), and only the registry
compares version numbers."""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import lathe_env
from lathe_env.params import VERSIONS
from lathe_env.plant.columns import COMMON_COLUMNS, out_columns
from lathe_env.plant.rigs import RIGS, check_rig, plant_for, rig_for
from lathe_env.workpiece import bar_at

ROOT = Path(__file__).resolve().parents[2]


def quiet(version: int) -> lathe_env.TurningParams:
    """The rig's default parameters without sensor noise (decoded signals are then the plant's exactly)."""
    p = lathe_env.default_params(version)
    return p.replace(sensor=p.sensor.replace(acc_noise=0.0, current_noise=0.0, stroke_noise=0.0))


def test_registry_covers_every_version_and_refuses_others() -> None:
    assert tuple(RIGS) == VERSIONS
    for v in VERSIONS:
        assert rig_for(v) is rig_for(lathe_env.default_params(v)) is RIGS[v]
        assert rig_for(v).version == v
    for bad in (3, -1, True, "1"):
        with pytest.raises(ValueError, match="rig version must be one of"):
            rig_for(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("version", VERSIONS)
def test_each_rig_is_consistent_with_its_plants(version: int) -> None:
    rig = rig_for(version)
    p = lathe_env.default_params(version)
    check_rig(rig, p)
    for n_modes, plant in rig.plants.items():
        assert out_columns(plant, p)[: len(COMMON_COLUMNS)] == COMMON_COLUMNS
        q = p.replace(bar=p.bar.replace(n_modes=n_modes))
        assert plant_for(q) is plant
    with pytest.raises(ValueError, match=r"has no plant with bar\.n_modes = 3"):
        rig.plant(3)


def test_check_rig_names_what_is_wrong() -> None:
    import dataclasses

    rig = rig_for(1)
    ch = dataclasses.replace(rig.sensors[0], ref="no_such_probe")
    broken = dataclasses.replace(rig, sensors=(ch, *rig.sensors[1:]))
    with pytest.raises(ValueError, match="reads output 'no_such_probe'"):
        check_rig(broken, lathe_env.default_params(1))


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("obs", ["measured", "full"])
@pytest.mark.parametrize("history", [1, 3, 6])
def test_observation_size_is_the_rigs(version: int, obs: str, history: int) -> None:
    env = gym.make(f"lathe_env/Turning-v{version}", obs=obs, history=history)
    assert env.observation_space.shape == (rig_for(version).n_signals(obs, history),)
    o, _ = env.reset(seed=0)
    assert o.shape == env.observation_space.shape
    env.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_decode_gives_back_the_signals_the_env_reports(version: int) -> None:
    """With the noise off, each decoded channel is the plant signal of the step it was measured at (float32
    rounding), the history is the same signals shifted, and the action echo is the action sent."""
    rig = rig_for(version)
    p = quiet(version)
    if rig.along_bar:
        p = bar_at(p, 0.3)
    H = 3
    env = gym.make(f"lathe_env/Turning-v{version}", params=p, history=H).unwrapped
    env.reset(seed=1)
    core = env.core  # type: ignore[attr-defined]
    cols = out_columns(core.plant, p)
    seen: list[dict[str, float]] = []
    for k in range(40):
        a = np.array([0.4 * np.sin(0.3 * k)], dtype=np.float32)
        obs, _, _, _, info = env.step(a)
        sig = rig.decode(obs, p, history=H)
        now = {"i": info["i"], "stroke": info["stroke"], "action": float(a[0])}
        now["a_w"] = float(core.out[0, cols.index("a_w")])
        now["a_meas"] = float(core.out[0, cols.index("a_meas")])
        seen.append(now)
        assert set(sig) == {c.name for c in rig.sensors}
        for name, values in sig.items():
            assert values.shape == (1, H)
            for j in range(min(H, len(seen))):
                expect = seen[-1 - j][name]
                assert values[0, j] == pytest.approx(expect, rel=2e-7, abs=1e-12 * max(1.0, abs(expect)))
    env.close()


def test_decode_refuses_an_observation_too_short() -> None:
    with pytest.raises(ValueError, match="v1 rig's 'measured' kind"):
        rig_for(1).decode(np.zeros(3), lathe_env.default_params(1))
    with pytest.raises(ValueError, match=r"obs_dim >= 8\) of the v0 rig's"):
        rig_for(0).decode(np.zeros((2, 7)), lathe_env.default_params(0), history=4)


def test_full_observation_reads_every_state() -> None:
    """Each plant's full observation reads all its states; where a rig's layout has no place for one (the ideal
    rig's with a second bar mode) the env refuses it by name."""
    for rig in RIGS.values():
        read = {c.a for c in rig.full} | {c.b for c in rig.full}
        for n_modes, plant in rig.plants.items():
            missing = [s for s in plant.state_names if s not in read]
            assert missing == ([] if rig.version >= 1 or n_modes == 1 else ["x_w2", "v_w2"])
    p = lathe_env.default_params(0)
    p = p.replace(bar=p.bar.replace(n_modes=2))
    with pytest.raises(ValueError, match=r"has no place for the states \['x_w2', 'v_w2'\]"):
        gym.make("lathe_env/Turning-v0", params=p, obs="full")


def test_only_the_registry_compares_rig_versions() -> None:
    """``version ==`` appears in the rig registry (and the parameters' per-version defaults) only: every other
    module reads what differs from the rig."""
    allowed = {"lathe_env/plant/rigs.py", "lathe_env/params.py"}
    pattern = re.compile(r"version\s*==")
    hits = [
        f"{path.relative_to(ROOT)}:{n}"
        for top in ("lathe_env", "agents")
        for path in sorted((ROOT / top).rglob("*.py"))
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if pattern.search(line) and str(path.relative_to(ROOT)) not in allowed
    ]
    assert hits == []


@pytest.mark.parametrize("version", VERSIONS)
def test_decode_full_gives_back_the_state_about_equilibrium(version: int) -> None:
    """Each decoded column of the full observation is its state's deviation from the static equilibrium (the
    stroke and piston speed relative to the holder, the delayed surface about d_eq), to float32 rounding."""
    rig = rig_for(version)
    p = quiet(version)
    if rig.along_bar:
        p = bar_at(p, 0.3)
    H = 2
    env = gym.make(f"lathe_env/Turning-v{version}", params=p, obs="full", history=H).unwrapped
    env.reset(seed=2)
    core = env.core  # type: ignore[attr-defined]
    names = core.plant.state_names
    for k in range(30):
        obs, _, _, _, _ = env.step(np.array([0.3 * np.cos(0.2 * k)], dtype=np.float32))
    x, x_eq = core.x[0], core.x_eq[0]
    got = rig.decode_full(obs, p)

    def dev(s: str) -> float:
        return float(x[names.index(s)] - x_eq[names.index(s)])

    expect = {"x_w": dev("x_w"), "v_ct": dev("v_ct"), "P_L": dev("P_L"), "i": dev("i")}
    expect["stroke"] = float(x[names.index("x_e")] - x[names.index("x_b")])
    expect["surface"] = float(core.delayed_surface(0)) - float(core.d_eq(0))
    for name, value in expect.items():
        assert got[name][0] == pytest.approx(value, rel=2e-7, abs=1e-18), name
    assert ("actions" in got) == rig.full_action_history
    if rig.full_action_history:
        assert got["actions"].shape == (1, H)
    with pytest.raises(ValueError, match="'full' kind"):
        rig.decode_full(np.zeros(3), p)
    env.close()
