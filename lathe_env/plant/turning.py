r"""The turning plant of the paper: four masses, servovalve and oil column (paper eqs. 2-13), as one declaration.

This module is everything that is specific to the machine: its state names, its linear part (the matrices the
exact discretisation of :mod:`lathe_env.plant.maps` uses), where the cutting force acts, what the sensors
measure, and its nonlinear sub-step rules (the hard limits of :class:`lathe_env.plant.rules.Clamp`). The
integrator and the kernel (:mod:`lathe_env.plant.kernel`, :class:`lathe_env.plant.core.TurningCore`) read
the :data:`PLANT` object and do not know which plant they run; a variant of the rig is another such module, and
:mod:`lathe_env.plant.rigs` registers each rig's plants with its sensors and observations.

Model (SI units; paper eqs. 2-14, with the stiffness matrix made symmetric, see below)
-------------------------------------------------------------------------------------
Mechanical degrees of freedom ``q = (x_ct, x_w, x_b, x_e)`` [m]: cutting tool, workpiece at the cutting point,
holder body, eliminator mass::

    m_ct x_ct'' + h_ct x_ct' + k_ct x_ct                                            = -F_mp
    m_w  x_w''  + h_w (x_w' - x_b') + h_ws x_w' + k_ws x_w + k_w (x_w - x_b)        = +F_mp
    m_b  x_b''  + h_b x_b' + h_w (x_b' - x_w') + h_e (x_b' - x_e') + k_b x_b
                + k_w (x_b - x_w)                                                   = -F_ext
    m_e  x_e''  + h_e (x_e' - x_b')                                                 = +F_ext

i.e. ``M q'' + H q' + K q = f``. The paper's printed workpiece equation lacks ``k_w (x_w - x_b)`` while the
holder equation has ``k_w (x_b - x_w)``; that breaks Newton's third law (``K`` would not be symmetric). We use the
symmetric form above: ``M``, ``H``, ``K`` are symmetric positive (semi)definite (tested).

Actuator: coil ``L i' + R i = u`` (eq. 3), spool ``x_v'' + 2 zeta omega_n x_v' + omega_n^2 x_v =
omega_n^2 i / i_max`` (eq. 4, ``x_v`` normalised to [-1, 1]), load pressure
``P_L' = (4 beta / V0) (K_q x_v - A_p (x_e' - x_b'))`` (eq. 12) and ``F_ext = A_p P_L`` (eq. 13).

Cutting (eq. 14, the process, shared by every plant; :mod:`lathe_env.plant.kernel`): ``d = x_w - x_ct``,
``h = a0 - d(t) + s(t - tau)``, ``F_mp = b0 k_s max(h, 0)``.

State vector (``N_STATES = 12``, float64)::

    0 x_ct  1 x_w  2 x_b  3 x_e        [m]
    4 v_ct  5 v_w  6 v_b  7 v_e        [m/s]
    8 P_L [Pa]   9 i [A]   10 x_v [1]   11 x_v' [1/s]

Hard limits (applied after every sub-step): the spool stops at ``|x_v| = 1`` (its velocity into the stop is
removed) and the relief valve holds ``|P_L| <= P_s``; the amplifier limit ``|u| <= u_max`` acts on the input.

The realistic rig (version 1, :data:`PLANT_V1`)
-----------------------------------------------
The same machine with what a real valve, cylinder and sensor chain add (``lathe_env.default_params(version=1)``):

* the spool is driven by the command ``c`` of the valve's input stage instead of ``i / i_max`` (:func:`valve_v1`,
  :class:`~lathe_env.plant.rules.ValveInput`: null bias, a play operator of width ``hysteresis``, a dead band of
  half-width ``threshold``, on the coil current's exact mean over each sub-step);
* cylinder end stops at ``|x_e - x_b| = stroke_max`` (:func:`stop_v1`, :class:`~lathe_env.plant.rules.EndStop`):
  an end cushion ``F = -k_stop (s -+ stroke_max) - h_stop s'`` on the stroke beyond them;
* the accelerometer's anti-aliasing filter, two more states (``N_STATES_V1 = 14``: ``12 a_f``, ``13 adot_f``)
  that drive none of the first twelve, whose output is the measured acceleration ``a_meas``.

Its linear part for the analysis (:func:`analysis_model_v1`) has the input stage at its linear part ``c = i /
i_max`` and the stops open. The controller's latency (``sim.latency_steps``) is the core's
(:class:`lathe_env.plant.core.TurningCore`), not the plant's.

Two bending modes of the bar (``bar.n_modes = 2``, the ``*_BAR2`` plants of either rig)
---------------------------------------------------------------------------------
Near the supports the bar's first mode alone is too stiff at the cut (``lathe_env.workpiece``: -31 % of the
static compliance at 0.1 m, -26 % at 0.7 m). With ``bar.n_modes = 2`` the workpiece at the cut is the sum of two
modal coordinates, ``x_w = y_1 + z``, each a single-degree-of-freedom system driven by the same force at the cut
``F_w = F_mp + k_w (x_b - x_w) + h_w (x_b' - x_w')`` (cutting force and holder jaws)::

    m_w  y_1'' + h_ws  y_1' + k_ws  y_1 = F_w          (mode 1 seen at the cut: mech.m_w, h_ws, k_ws)
    m_w2 z''   + h_ws2 z'   + k_ws2 z   = F_w          (mode 2: mech.m_w2, h_ws2, k_ws2)

The state keeps ``x_w`` and ``v_w`` and appends ``z`` and ``z'`` (``x_w2``, ``v_w2``) after the others, so
``x_w'' = (F_w - k_ws (x_w - z) - h_ws (v_w - z'))/m_w + (F_w - k_ws2 z - h_ws2 z')/m_w2``. With ``mech.m_w2 =
0`` the pair is an undriven, decoupled filler (a damped 1 kHz oscillator) that stays 0: the single-mode machine
exactly (the parameters' own workpiece).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from lathe_env.params import TurningParams
from lathe_env.plant.rules import Clamp, EndStop, Plant, ValveInput
from lathe_env.statespace import StateSpace

__all__ = [
    "BAR2_NAMES",
    "BAR2_SCALE",
    "N_STATES",
    "N_STATES_V1",
    "PLANT",
    "PLANT_BAR2",
    "PLANT_V1",
    "PLANT_V1_BAR2",
    "PROBES",
    "STATE_NAMES",
    "STATE_NAMES_V1",
    "STATE_SCALE",
    "STATE_SCALE_V1",
    "analysis_model_v1",
    "energy",
    "limits",
    "linear_model",
    "linear_model_v1",
    "mechanical_matrices",
    "static_equilibrium",
    "stop_v1",
    "valve_v1",
]

FloatArray = NDArray[np.float64]

#: The number of states of the paper's plant (version 0, :data:`PLANT`).
N_STATES = 12
#: The names of its states, in the order of the state vector.
STATE_NAMES = ("x_ct", "x_w", "x_b", "x_e", "v_ct", "v_w", "v_b", "v_e", "P_L", "i", "x_v", "xdot_v")
X_CT, X_W, X_B, X_E, V_CT, V_W, V_B, V_E, P_L, I_COIL, X_V, XD_V = range(N_STATES)
#: The realistic rig (version 1) appends the accelerometer's anti-aliasing filter: its output [m/s^2] and rate.
N_STATES_V1 = 14
#: The names of the realistic rig's states: the paper's, then the filter's.
STATE_NAMES_V1 = (*STATE_NAMES, "a_f", "adot_f")
ACC_F, ACC_FD = N_STATES, N_STATES + 1

#: Typical size of each state (10 um, 1 cm/s, 1 MPa, 10 mA, full spool, its rate): the similarity scaling that
#: makes the matrix exponential well conditioned (P_L in Pa and x in m are 11 orders of magnitude apart).
STATE_SCALE = np.array([1e-5] * 4 + [1e-2] * 4 + [1e6, 1e-2, 1.0, 1e3])
#: ... and of the realistic rig's filter states (100 m/s^2, and that at about 500 Hz).
STATE_SCALE_V1 = np.concatenate([STATE_SCALE, [1e2, 3e5]])
#: The second bar mode's share of ``x_w`` and its rate (``bar.n_modes = 2``), appended after a rig's states.
BAR2_NAMES = ("x_w2", "v_w2")
#: ... and their typical sizes (10 um, 1 cm/s), as :data:`STATE_SCALE`.
BAR2_SCALE = np.array([1e-5, 1e-2])


def mechanical_matrices(p: TurningParams) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mass, damping and stiffness matrices ``M, H, K`` (4 x 4) of ``q = (x_ct, x_w, x_b, x_e)``.

    ``K`` is the symmetric form (the holder-jaw spring ``k_w`` acts on both workpiece and holder); the oil column
    is not in ``K``: it is the state ``P_L`` (with the valve closed it is the spring ``4 beta A_p^2 / V0``).
    """
    m = p.mech
    M = np.diag([m.m_ct, m.m_w, m.m_b, m.m_e])
    H = np.array(
        [
            [m.h_ct, 0.0, 0.0, 0.0],
            [0.0, m.h_w + m.h_ws, -m.h_w, 0.0],
            [0.0, -m.h_w, m.h_b + m.h_w + m.h_e, -m.h_e],
            [0.0, 0.0, -m.h_e, m.h_e],
        ]
    )
    K = np.array(
        [
            [m.k_ct, 0.0, 0.0, 0.0],
            [0.0, m.k_ws + m.k_w, -m.k_w, 0.0],
            [0.0, -m.k_w, m.k_b + m.k_w, 0.0],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )
    return M, H, K


def linear_model(p: TurningParams) -> StateSpace:
    """The linear part ``x' = A x + b_u u + b_f F_mp`` of the 12-state model of rig version 0 (module docstring).

    Inputs ``("u", "F_mp")`` [V], [N] (the force acts ``+F`` on the workpiece and ``-F`` on the tool); outputs
    ``d = x_w - x_ct`` [m], the workpiece acceleration ``a_w = x_w''`` [m/s^2] (with the feedthrough
    ``F_mp / m_w``), the coil current ``i`` [A], the actuator force ``F_ext = A_p P_L`` [N], what the
    accelerometer measures ``a_meas`` (here ``a_w``: no filter), the stroke ``x_e - x_b`` [m] and its rate [m/s].
    """
    return _linear_model(p, realistic=False)


def linear_model_v1(p: TurningParams) -> StateSpace:
    """The linear part of the realistic rig (version 1, 14 states): v0's with the spool driven by the input ``c``
    (the spool command, fraction of rated current, from the valve's input stage :func:`valve_v1`) instead of
    ``i / i_max``, the end-stop contact force ``F_stop`` (+ on the eliminator, - on the holder) as an input, and the
    accelerometer's anti-aliasing filter (2nd-order Butterworth of corner ``sensor.aa_cutoff_hz``)::

        a_f'' + sqrt(2) w_f a_f' + w_f^2 a_f = w_f^2 a_w,      w_f = 2 pi aa_cutoff_hz

    whose output ``a_f`` is ``a_meas``. The filter states follow the 12 of v0 and drive none of them.
    """
    return _linear_model(p, realistic=True)


def _linear_model(p: TurningParams, realistic: bool) -> StateSpace:
    """The state-space model of either rig (:func:`linear_model`, :func:`linear_model_v1`)."""
    M, H, K = mechanical_matrices(p)
    Minv = np.diag(1.0 / np.diag(M))
    v, hy = p.valve, p.hydraulic
    two = p.bar.n_modes == 2
    n = (N_STATES_V1 if realistic else N_STATES) + (2 if two else 0)
    A = np.zeros((n, n))
    A[0:4, 4:8] = np.eye(4)
    A[4:8, 0:4] = -Minv @ K
    A[4:8, 4:8] = -Minv @ H
    # F_ext = A_p P_L acts -F_ext on the holder and +F_ext on the eliminator (eq. 2).
    A[V_B, P_L] = -hy.A_p / p.mech.m_b
    A[V_E, P_L] = +hy.A_p / p.mech.m_e
    c_mb = 4.0 * hy.beta / hy.V0  # eq. 12
    A[P_L, X_V] = c_mb * hy.K_q
    A[P_L, V_E] = -c_mb * hy.A_p
    A[P_L, V_B] = +c_mb * hy.A_p
    A[I_COIL, I_COIL] = -v.R / v.L  # eq. 3
    A[X_V, XD_V] = 1.0  # eq. 4
    A[XD_V, X_V] = -(v.omega_n**2)
    A[XD_V, XD_V] = -2.0 * v.zeta * v.omega_n
    inputs = ("u", "F_mp", "c", "F_stop") if realistic else ("u", "F_mp")
    B = np.zeros((n, len(inputs)))
    B[I_COIL, 0] = 1.0 / v.L
    B[V_CT, 1] = -1.0 / p.mech.m_ct
    B[V_W, 1] = +1.0 / p.mech.m_w
    if realistic:
        B[XD_V, 2] = v.omega_n**2  # the spool command c is already a fraction of rated current
        B[V_E, 3] = +1.0 / p.mech.m_e
        B[V_B, 3] = -1.0 / p.mech.m_b
    else:
        A[XD_V, I_COIL] = v.omega_n**2 / v.i_max
    a_feed = 1.0 / p.mech.m_w
    if two and p.mech.m_w2 > 0:  # the second bar mode (module docstring); with m_w2 = 0 its pair stays 0
        m = p.mech
        z, vz = n - 2, n - 1
        fw = np.zeros(n)  # F_w without F_mp: the holder jaws on the workpiece
        fw[X_B], fw[X_W], fw[V_B], fw[V_W] = m.k_w, -m.k_w, m.h_w, -m.h_w
        A[z, vz] = 1.0
        A[vz] = fw / m.m_w2
        A[vz, z] -= m.k_ws2 / m.m_w2
        A[vz, vz] -= m.h_ws2 / m.m_w2
        A[V_W] += A[vz]  # x_w'' = y_1'' + z''
        A[V_W, z] += m.k_ws / m.m_w  # mode 1 is stretched by y_1 = x_w - z, not by x_w
        A[V_W, vz] += m.h_ws / m.m_w
        B[vz, 1] = 1.0 / m.m_w2
        B[V_W, 1] += 1.0 / m.m_w2
        a_feed += 1.0 / m.m_w2
    elif two:
        # no second mode: an undriven, decoupled, well-damped filler that stays 0 (a double integrator here
        # would put a defective eigenvalue at 0 into every eigen-decomposition of the analysis)
        w_f = 2.0 * math.pi * 1000.0
        A[n - 2, n - 1] = 1.0
        A[n - 1, n - 2] = -(w_f**2)
        A[n - 1, n - 1] = -1.4 * w_f
    a_row = A[V_W].copy()  # x_w'' = a_row x + a_feed F_mp
    if realistic:
        w_f = 2.0 * math.pi * p.sensor.aa_cutoff_hz
        A[ACC_F, ACC_FD] = 1.0
        A[ACC_FD, ACC_F] = -(w_f**2)
        A[ACC_FD, ACC_FD] = -math.sqrt(2.0) * w_f
        A[ACC_FD] += w_f**2 * a_row
        B[ACC_FD, 1] = w_f**2 * a_feed
    outputs = ("d", "a_w", "i", "F_ext", "a_meas", "stroke", "stroke_rate")
    C = np.zeros((len(outputs), n))
    D = np.zeros((len(outputs), len(inputs)))
    C[0, X_W], C[0, X_CT] = 1.0, -1.0
    C[1] = a_row
    D[1, 1] = a_feed
    C[2, I_COIL] = 1.0
    C[3, P_L] = hy.A_p
    if realistic:
        C[4, ACC_F] = 1.0
    else:
        C[4], D[4, 1] = a_row, a_feed
    C[5, X_E], C[5, X_B] = 1.0, -1.0
    C[6, V_E], C[6, V_B] = 1.0, -1.0
    names = (STATE_NAMES_V1 if realistic else STATE_NAMES) + (BAR2_NAMES if two else ())
    return StateSpace(A, B, C, D, inputs=inputs, outputs=outputs, states=names)


def analysis_model_v1(p: TurningParams) -> StateSpace:
    """The linear part of the realistic rig as the analysis sees it (inputs ``("u", "F_mp")``): the valve's input
    stage replaced by its linear part ``c = i / i_max`` (threshold, hysteresis and null bias are nonlinear; the
    simulated stability maps measure them) and the end stops open (a linear analysis lives about mid-stroke)."""
    lm = linear_model_v1(p)
    A = lm.A + np.outer(lm.b("c"), np.eye(lm.n_states)[I_COIL]) / p.valve.i_max
    keep = [lm.inputs.index("u"), lm.inputs.index("F_mp")]
    return StateSpace(A, lm.B[:, keep], lm.C, lm.D[:, keep], inputs=("u", "F_mp"), outputs=lm.outputs, states=lm.states)


def static_equilibrium(p: TurningParams) -> tuple[FloatArray, float]:
    """Static equilibrium under the steady cutting force ``F0 = b0 k_s a0`` (valve closed, ``P_L = 0``).

    The eliminator has no spring to ground, so its position is fixed by the hydraulic spring being unloaded:
    ``x_e = x_b``. Returns the state (12,) and ``d_eq = x_w - x_ct`` [m].
    """
    _, _, K = mechanical_matrices(p)
    m = p.mech
    two = p.bar.n_modes == 2
    if two and m.m_w2 > 0:  # the two modes in series: the bar's stiffness at the cut is k_ws k_ws2 / (k_ws + k_ws2)
        K[1, 1] += 1.0 / (1.0 / m.k_ws + 1.0 / m.k_ws2) - m.k_ws
    F0 = p.cut.F0
    q = np.linalg.solve(K[:3, :3], np.array([-F0, F0, 0.0]))
    # the realistic rig's plant has the accelerometer's filter states (its parameters have a filter corner; the
    # ideal rig's are validated to have none), which read 0 in equilibrium: no acceleration
    n = (N_STATES_V1 if p.sensor.aa_cutoff_hz > 0 else N_STATES) + (2 if two else 0)
    x = np.zeros(n)
    x[X_CT], x[X_W], x[X_B], x[X_E] = q[0], q[1], q[2], q[2]
    if two and m.m_w2 > 0:
        x[n - 2] = (K[1, 1] - m.k_w) * q[1] / m.k_ws2  # z = F_w / k_ws2, the bar's force F_w = k_bar x_w
    return x, float(q[1] - q[0])


def energy(p: TurningParams, x: FloatArray) -> FloatArray:
    """Stored energy [J] of states ``x`` (..., n_states): kinetic + elastic + oil column ``V0 P_L^2 / (8 beta)``,
    and on the realistic rig the end stops' ``k_stop (|s| - stroke_max)^2 / 2`` while a stop is compressed (the
    sensor filter's states are signals, not energy).

    With no cutting and no valve flow this never grows: the dampers only dissipate, and the oil column exchanges
    ``A_p P_L (x_e' - x_b')`` with the masses without loss (eq. 12).
    """
    M, _, K = mechanical_matrices(p)
    q, v = x[..., 0:4], x[..., 4:8]
    kin = 0.5 * np.einsum("...i,ij,...j->...", v, M, v)
    pot = 0.5 * np.einsum("...i,ij,...j->...", q, K, q)
    oil = p.hydraulic.V0 * x[..., P_L] ** 2 / (8.0 * p.hydraulic.beta)
    total = kin + pot + oil
    m = p.mech
    if p.bar.n_modes == 2 and m.m_w2 > 0:  # mode 1 moves y_1 = x_w - z, mode 2 moves z (the last two states)
        xw, vw, z, vz = x[..., X_W], x[..., V_W], x[..., -2], x[..., -1]
        total = total - 0.5 * (m.m_w * vw**2 + m.k_ws * xw**2)
        total = total + 0.5 * (m.m_w * (vw - vz) ** 2 + m.k_ws * (xw - z) ** 2 + m.m_w2 * vz**2 + m.k_ws2 * z**2)
    if p.hydraulic.stroke_max > 0:  # a cylinder with end stops (the realistic rig; 0: none)
        pen = np.maximum(np.abs(x[..., X_E] - x[..., X_B]) - p.hydraulic.stroke_max, 0.0)
        total = total + 0.5 * p.hydraulic.k_stop * pen**2
    return np.asarray(total)


def limits(p: TurningParams) -> tuple[Clamp, ...]:
    """The hard limits of the rig, applied after every sub-step in this order (:class:`Clamp`)."""
    return (
        # spool end stops: |x_v| <= 1 of full stroke, the velocity into the stop removed
        Clamp("spool_saturated", X_V, -1.0, 1.0, rate=XD_V),
        # relief valve: |P_L| <= P_s (no rate: the pressure is a first-order state)
        Clamp("pressure_saturated", P_L, -p.hydraulic.P_s, p.hydraulic.P_s),
    )


def valve_v1(p: TurningParams) -> ValveInput:
    """The realistic rig's servovalve input stage: dead band, play and null bias between coil current and spool
    command (:class:`~lathe_env.plant.rules.ValveInput`), fractions of the rated current ``i_max``."""
    v = p.valve
    return ValveInput(
        source=I_COIL, command="c", scale=v.i_max, threshold=v.threshold, hysteresis=v.hysteresis, null_bias=v.null_bias
    )


def stop_v1(p: TurningParams) -> EndStop:
    """The realistic rig's cylinder end stops at ``|x_e - x_b| = stroke_max`` (:class:`~lathe_env.plant.rules.EndStop`):
    an end cushion of stiffness ``k_stop`` and damping ``h_stop``."""
    hy = p.hydraulic
    return EndStop(
        a=X_E, b=X_B, force="F_stop", coordinate="stroke", rate="stroke_rate", limit=hy.stroke_max,
        stiffness=hy.k_stop, damping=hy.h_stop,
    )  # fmt: skip


#: What every plant measures at each control instant, in this order (the output columns after the kernel's own).
PROBES = ("a_w", "F_ext", "a_meas", "stroke")

#: The paper's idealised rig (version 0) as the integrator and the kernel see it.
PLANT = Plant(
    name="hydraulic-holder-v0",
    state_names=STATE_NAMES,
    state_scale=STATE_SCALE,
    linear_model=linear_model,
    equilibrium=static_equilibrium,
    limits=limits,
    d_states=(X_W, X_CT),
    probes=PROBES,
)

#: The realistic rig (version 1): a sized valve with its input stage, end stops, the accelerometer's filter.
PLANT_V1 = Plant(
    name="hydraulic-holder-v1",
    state_names=STATE_NAMES_V1,
    state_scale=STATE_SCALE_V1,
    linear_model=linear_model_v1,
    equilibrium=static_equilibrium,
    limits=limits,
    d_states=(X_W, X_CT),
    probes=PROBES,
    valve=valve_v1,
    stop=stop_v1,
    n_core=N_STATES,
    analysis_model=analysis_model_v1,
)

#: The paper's rig with two bending modes of the bar at the cut (``bar.n_modes = 2``; module docstring).
PLANT_BAR2 = dataclasses.replace(
    PLANT,
    name="hydraulic-holder-v0-bar2",
    state_names=STATE_NAMES + BAR2_NAMES,
    state_scale=np.concatenate([STATE_SCALE, BAR2_SCALE]),
)
#: The realistic rig with two bending modes of the bar. Its mode-2 states follow the filter and drive the core, so
#: the kernel runs the whole map (``n_core = None``).
PLANT_V1_BAR2 = dataclasses.replace(
    PLANT_V1,
    name="hydraulic-holder-v1-bar2",
    state_names=STATE_NAMES_V1 + BAR2_NAMES,
    state_scale=np.concatenate([STATE_SCALE_V1, BAR2_SCALE]),
    n_core=None,
)
