"""lathe_env: chatter in turning a slender workpiece with a hydraulic active holder, as Gymnasium environments.

>>> import gymnasium as gym, lathe_env
>>> env = gym.make("lathe_env/Turning-v1")
>>> obs, info = env.reset(seed=0)
"""

from __future__ import annotations

from typing import Any

from gymnasium.envs.registration import register, registry

from lathe_env.envs import EnvConfig, RandomConditions, TurningEnv, TurningVectorEnv
from lathe_env.envs.plant_spread import ROBUST_V2
from lathe_env.params import (
    BarParams,
    CutParams,
    HydraulicParams,
    MechParams,
    SensorParams,
    SimParams,
    TurningParams,
    ValveParams,
    default_params,
)
from lathe_env.workpiece import bar_at

__version__ = "0.1.0"

__all__ = [
    "PASS_DRAW",
    "PASS_SECONDS",
    "RANDOM_ROBUST_V2",
    "RANDOM_V1",
    "RL_OPTIONS_V0",
    "BarParams",
    "CutParams",
    "EnvConfig",
    "HydraulicParams",
    "MechParams",
    "RandomConditions",
    "SensorParams",
    "SimParams",
    "TurningEnv",
    "TurningParams",
    "TurningVectorEnv",
    "ValveParams",
    "bar_at",
    "default_params",
    "register_envs",
]


_ENTRY = "lathe_env.envs.env:TurningEnv"
_VECTOR = "lathe_env.envs.vector_env:TurningVectorEnv"


#: What ``lathe_env/TurningRandom-v1`` draws at each reset: v0's draw, the valve's null shift in +-2 % of rated
#: current (Moog 760-class catalogue: null shift up to 2 % with temperature and supply pressure) and the tool's
#: position over the default bar's working length (0.05-0.95 m from the tailstock; the workpiece of that position,
#: :func:`lathe_env.workpiece.bar_at`).
RANDOM_V1 = RandomConditions(null_bias_range=(-0.02, 0.02), position_range=BarParams().working_range)

#: What ``lathe_env/TurningRobust-v2`` draws at each reset: :data:`RANDOM_V1`'s draw and the plant uncertainty
#: :data:`lathe_env.envs.plant_spread.ROBUST_V2` (material, dampings, valve, supports, latency), in ranges the
#: machinist's held-out plants lie outside: what a controller learned over many plants trains on.
RANDOM_ROBUST_V2 = RandomConditions(
    null_bias_range=(-0.02, 0.02), position_range=BarParams().working_range, plant=ROBUST_V2
)

#: The env options the shipped SAC agents learned on (``agents/hyperparams/sac.yml``): 16 steps of history, action
#: 1.0 = 10 mV, starts 1 um off the cutting equilibrium, the log reward, the voltage weighed 1e4: the defaults of
#: ``lathe_env/TurningRL-v0`` (the idealised rig; the realistic rig's own are found by its RL work).
RL_OPTIONS_V0 = {"history": 16, "action_volts": 0.01, "start": "steady", "reward": "log", "effort_weight": 1e4}


#: What ``lathe_env/TurningPass-v2`` draws at each reset: the spindle speed over the machine's range and the depth
#: of cut as 0.5-4 x 0.15 mm, the passive holder's whole-bar limit at its worst speeds (0.57 mm at most, past what
#: it holds at its best: 0.46 mm at 2050 rpm); the nominal machine (no modal spread), the tool from entry at the
#: start of the working length.
PASS_DRAW = RandomConditions(rpm_range=(1000.0, 2500.0), b_ratio_range=(0.5, 4.0), modal_spread=0.0,
                             b_reference=1.5e-4)  # fmt: skip
#: The longest pass of that draw: 0.9 m at 0.1 mm/rev and 1000 rpm is 540 s of cutting.
PASS_SECONDS = 600.0


def register_envs() -> None:
    """Register ``lathe_env/Turning-v2``, ``lathe_env/TurningRandom-v2`` (the realistic rig with the cutting
    process as it is), ``lathe_env/TurningPass-v2`` (one whole pass per episode: :data:`PASS_DRAW`),
    ``lathe_env/Turning-v1``, ``lathe_env/TurningRandom-v1`` (the realistic rig),
    ``lathe_env/Turning-v0``, ``lathe_env/TurningRandom-v0`` and ``lathe_env/TurningRL-v0`` (the paper's idealised
    rig) (idempotent).

    ``Turning-v2``: ``Turning-v1``'s machine (:func:`lathe_env.default_params` with ``version=2``) cutting with
    the Kienzle force law, a random force variation of 5 % of the mean and the material's strength varying along
    the bar, drawn per episode (:mod:`lathe_env.plant.process`). ``TurningRandom-v2``: ``TurningRandom-v1``'s
    draw (:data:`RANDOM_V1`) on that rig. ``TurningRobust-v2``: that draw and the plant's uncertainty
    (:data:`RANDOM_ROBUST_V2`: material, dampings, valve, supports, latency), for controllers learned over many
    plants.

    ``Turning-v1``: the realistic rig (:func:`lathe_env.default_params` with ``version=1``: a micro servovalve
    with threshold and hysteresis, cylinder end stops, the accelerometer's anti-aliasing filter, one control
    period of latency) at the default cutting condition. ``TurningRandom-v1``: ``TurningRandom-v0``'s draw, a
    null bias of the valve uniform in +-2 % of rated current and the tool's position uniform over the bar's
    working length (:data:`RANDOM_V1`).

    ``TurningRL-v0``: ``TurningRandom-v0`` with the options the shipped SAC agents learned on
    (:data:`RL_OPTIONS_V0`), ready for an RL library's defaults.

    ``Turning-v0``: the default cutting condition, 1500 rpm and b0 = 0.2447 mm = 1.3 x the passive limit there
    (the passive system chatters). ``TurningRandom-v0``: each reset draws rpm in 1200-2000, the modal parameters
    within +-10 % and b0 from 0.5 to 2 x the passive limit of the drawn machine (:class:`RandomConditions`).
    Every spec has ``max_episode_steps`` = the default episode (``params.sim.episode_s`` = 1 s: 2000 control
    steps), so ``gym.make`` adds Gymnasium's ``TimeLimit`` and libraries know the horizon; the envs also end their
    episodes themselves after ``params.sim.episode_s``. A parameter set with a longer episode needs
    ``gym.make(id, params=p, max_episode_steps=p.sim.max_steps)`` (the env warns at its first reset when the
    ``TimeLimit`` around it is shorter than its episode; the native vector env takes the same keyword and warns when
    it cuts). Every id has the native vector env :class:`lathe_env.envs.vector_env.TurningVectorEnv` as its
    ``vector_entry_point``: ``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``.
    """
    ids: dict[str, dict[str, Any]] = {
        "lathe_env/Turning-v2": {"version": 2},
        "lathe_env/TurningRandom-v2": {"version": 2, "randomize": RANDOM_V1},
        "lathe_env/TurningRobust-v2": {"version": 2, "randomize": RANDOM_ROBUST_V2},
        "lathe_env/Turning-v1": {"version": 1},
        "lathe_env/TurningRandom-v1": {"version": 1, "randomize": RANDOM_V1},
        "lathe_env/Turning-v0": {},
        "lathe_env/TurningRandom-v0": {"randomize": RandomConditions()},
        "lathe_env/TurningRL-v0": {"randomize": RandomConditions(), **RL_OPTIONS_V0},
    }
    p2 = default_params(2)
    pass_params = p2.replace(sim=p2.sim.replace(episode_s=PASS_SECONDS))
    ids["lathe_env/TurningPass-v2"] = {
        "version": 2, "params": pass_params, "randomize": PASS_DRAW, "traverse": True, "traverse_bin": 5e-3,
        "reward": "pass", "d_ref": 5e-6,
    }  # fmt: skip
    for env_id, kwargs in ids.items():
        if env_id not in registry:
            steps = kwargs["params"].sim.max_steps if "params" in kwargs else None
            register(
                id=env_id,
                entry_point=_ENTRY,
                vector_entry_point=_VECTOR,
                kwargs=kwargs,
                max_episode_steps=steps or default_params(int(kwargs.get("version", 0))).sim.max_steps,
            )


register_envs()
