"""The rig registry: the only place that knows the rig versions (``TurningParams.version``).

* :data:`RIG_V0`: the paper's idealised rig (``lathe_env/Turning-v0``), frozen;
* :data:`RIG_V1`: the realistic rig (``lathe_env/Turning-v1``): the valve's input stage, end stops with a stroke
  sensor (LVDT), the accelerometer's anti-aliasing filter, latency, the bar along its length;
* :data:`RIG_V2`: v1 with the cutting process as it is (``lathe_env/Turning-v2``): the Kienzle law, a random
  cutting force, the material along the bar.

A new rig is one plant module, one parameter group and one entry here (:data:`RIGS`); the environments,
controllers and tools read what differs from the :class:`~lathe_env.plant.rig.Rig` that :func:`rig_for`
returns.
"""

from __future__ import annotations

import dataclasses
import math

from lathe_env.params import VERSIONS, TurningParams
from lathe_env.plant.columns import COMMON_COLUMNS, out_columns
from lathe_env.plant.rig import (
    ACC_SCALE,
    PLAY_SCALE,
    POS_SCALE,
    STROKE_SCALE,
    VEL_SCALE,
    Channel,
    Rig,
    StateColumn,
    constant,
    current_scale,
)
from lathe_env.plant.rules import Plant
from lathe_env.plant.turning import PLANT, PLANT_BAR2, PLANT_V1, PLANT_V1_BAR2

__all__ = ["RIGS", "RIG_V0", "RIG_V1", "RIG_V2", "check_rig", "plant_for", "rig_for"]


def aa_rate_scale(p: TurningParams) -> float:
    """The scale of the accelerometer filter's rate: ``ACC_SCALE`` at the filter's corner (1 Hz at least)."""
    return ACC_SCALE * 2.0 * math.pi * max(p.sensor.aa_cutoff_hz, 1.0)


def _piston_speed_scale(p: TurningParams) -> float:
    """The piston speed's scale [m/s]: ``K_q / A_p``, the speed of the full valve opening (named functions, not
    lambdas, so that a rig pickles)."""
    return p.hydraulic.K_q / p.hydraulic.A_p


def _pressure_scale(p: TurningParams) -> float:
    """The load pressure's scale [Pa]: the supply pressure."""
    return p.hydraulic.P_s


def _spool_rate_scale(p: TurningParams) -> float:
    """The spool rate's scale [1/s]: the valve's natural frequency."""
    return p.valve.omega_n


_CURRENT = Channel("i", "state", "i", current_scale, "current_noise", "A", "coil current i")

#: The 13 columns of the paper's model in the ``"full"`` observation: the 12 states about the equilibrium (the
#: eliminator's position and speed relative to the holder: the stroke and the piston speed) and the delayed surface.
_FULL_V0 = (
    StateColumn("x_ct", "deviation", constant(POS_SCALE), "x_ct", unit="m"),
    StateColumn("x_w", "deviation", constant(POS_SCALE), "x_w", unit="m"),
    StateColumn("x_b", "deviation", constant(POS_SCALE), "x_b", unit="m"),
    StateColumn("stroke", "relative", constant(STROKE_SCALE), "x_e", "x_b", unit="m"),
    StateColumn("v_ct", "deviation", constant(VEL_SCALE), "v_ct", unit="m/s"),
    StateColumn("v_w", "deviation", constant(VEL_SCALE), "v_w", unit="m/s"),
    StateColumn("v_b", "deviation", constant(VEL_SCALE), "v_b", unit="m/s"),
    StateColumn("piston_speed", "relative", _piston_speed_scale, "v_e", "v_b", unit="m/s"),
    StateColumn("P_L", "deviation", _pressure_scale, "P_L", unit="Pa"),
    StateColumn("i", "deviation", current_scale, "i", unit="A"),
    StateColumn("x_v", "deviation", constant(1.0), "x_v", unit="1"),
    StateColumn("xdot_v", "deviation", _spool_rate_scale, "xdot_v", unit="1/s"),
    StateColumn("surface", "surface", constant(POS_SCALE), unit="m"),
)

#: The paper's idealised rig (version 0): an ideal valve, no stops, no filter, no latency.
RIG_V0 = Rig(
    version=0,
    name="v0",
    description="the paper's idealised rig: an ideal oversized valve, no end stops, no sensor filter, no latency",
    observation_summary="acceleration and coil current",
    plants={1: PLANT, 2: PLANT_BAR2},
    sensors=(
        Channel("a_w", "output", "a_w", constant(ACC_SCALE), "acc_noise", "m/s^2", "workpiece acceleration x_w''"),
        _CURRENT,
    ),
    full=_FULL_V0,
)

#: The realistic rig (version 1): the measured channels are what its hardware has (the filtered acceleration,
#: the coil current, the LVDT on the stroke) and the action just sent (one control period of latency: the
#: observation holds what the problem needs to stay Markov).
RIG_V1 = Rig(
    version=1,
    name="v1",
    description=(
        "the realistic rig: a micro servovalve with threshold, hysteresis and null bias, cylinder end stops, the "
        "accelerometer's anti-aliasing filter, one control period of latency, the bar along its length"
    ),
    observation_summary=(
        "filtered acceleration, coil current, stroke and the action sent; one control period of latency"
    ),
    plants={1: PLANT_V1, 2: PLANT_V1_BAR2},
    sensors=(
        Channel(
            "a_meas",
            "output",
            "a_meas",
            constant(ACC_SCALE),
            "acc_noise",
            "m/s^2",
            "workpiece acceleration after the anti-aliasing filter",
        ),
        _CURRENT,
        Channel("stroke", "output", "stroke", constant(STROKE_SCALE), "stroke_noise", "m", "stroke x_e - x_b (LVDT)"),
        Channel("action", "action", "", constant(1.0), None, "1", "the action sent (not yet applied: latency)"),
    ),
    full=(
        *_FULL_V0,
        StateColumn("a_f", "raw", constant(ACC_SCALE), "a_f", unit="m/s^2"),
        StateColumn("adot_f", "raw", aa_rate_scale, "adot_f", unit="m/s^3"),
        StateColumn("play", "play", constant(PLAY_SCALE), unit="1"),
        StateColumn("x_w2", "deviation", constant(POS_SCALE), "x_w2", unit="m"),
        StateColumn("v_w2", "raw", constant(VEL_SCALE), "v_w2", unit="m/s"),
    ),
    full_action_history=True,
    acceleration="a_meas",
    along_bar=True,
    min_history_is_latency=True,
)

#: The realistic rig with the cutting process as it is (version 2): v1's machine, sensors and observations; the
#: force follows the Kienzle law and varies at random, and the material's strength varies along the bar
#: (:mod:`lathe_env.plant.process`).
RIG_V2 = dataclasses.replace(
    RIG_V1,
    version=2,
    name="v2",
    description=(
        "the realistic rig with the cutting process as it is: v1's machine, the Kienzle force law, a random "
        "cutting force (5 % of its mean) and the material's hardness varying along the bar"
    ),
    cutting_process=True,
)

#: Every rig by its version.
RIGS: dict[int, Rig] = {0: RIG_V0, 1: RIG_V1, 2: RIG_V2}
assert tuple(RIGS) == VERSIONS, "every rig version of the parameters has a rig"


def check_rig(rig: Rig, params: TurningParams) -> None:
    """``ValueError`` unless every plant of ``rig`` reports the common output columns first
    (:data:`lathe_env.plant.core.COMMON_COLUMNS`, what :class:`~lathe_env.plant.core.OUT` names) and its channels
    read signals the plant has (``params``: a parameter set of the rig, for the limit flags)."""
    for n_modes, plant in rig.plants.items():
        cols = out_columns(plant, params)
        if cols[: len(COMMON_COLUMNS)] != COMMON_COLUMNS:
            raise ValueError(
                f"rig {rig.name} ({n_modes} bar mode(s)): output columns {cols} do not start with {COMMON_COLUMNS}"
            )
        for c in rig.sensors:
            known = cols if c.source == "output" else plant.state_names
            if c.source != "action" and c.ref not in known:
                raise ValueError(f"rig {rig.name}: channel {c.name} reads {c.source} {c.ref!r}, which the plant lacks")


def rig_for(p: TurningParams | int) -> Rig:
    """The rig of parameters ``p`` (their :attr:`TurningParams.version`) or of a version number."""
    version = p.version if isinstance(p, TurningParams) else p
    if isinstance(version, bool) or version not in RIGS:
        raise ValueError(f"rig version must be one of {tuple(RIGS)}, got {version!r}")
    return RIGS[version]


def plant_for(p: TurningParams) -> Plant:
    """The plant of the rig of ``p`` for its bar's modes (``p.bar.n_modes``)."""
    return rig_for(p).plant(p.bar.n_modes)
