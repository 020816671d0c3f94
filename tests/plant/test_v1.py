"""The realistic rig (version 1): each nonideality against its definition, the end stops' physics, the sensor
filter against its transfer function, the latency, and the limit in which v1 is v0."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

import lathe_env
from lathe_env.params import TurningParams
from lathe_env.plant import OUT, TurningCore
from lathe_env.plant.turning import (
    I_COIL,
    P_L,
    PLANT_V1,
    V_B,
    V_E,
    X_B,
    X_E,
    X_V,
    energy,
    linear_model,
    linear_model_v1,
)

FloatArray = NDArray[np.float64]


def rig(**valve: float) -> TurningParams:
    """v1 without a cut (b0 = 0), without latency, with a tiny flow gain so that the eliminator stays put while
    the spool moves (the valve's input stage is what these tests look at), and ``valve`` changes."""
    p = lathe_env.default_params(1)
    return p.replace(
        cut=p.cut.replace(b0=0.0),
        valve=p.valve.replace(**valve),
        hydraulic=p.hydraulic.replace(K_q=1e-12),
        sim=p.sim.replace(latency_steps=0),
    )


def drive_current(p: TurningParams, i_ref: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Run one machine with the voltage that makes the coil follow ``i_ref`` [A] per control step
    (``u = R i + L di/dt``); returns the coil current and the spool position at every step."""
    core = TurningCore(1, p)
    core.reset(0, "steady", 0.0)
    core.x[0, I_COIL] = i_ref[0]  # the coil starts on the reference (the play at its centre, 0)
    v = p.valve
    dt = p.sim.dt_control
    di = np.diff(i_ref, append=i_ref[-1]) / dt
    u = v.R * i_ref + v.L * di
    i, xv = np.empty(len(i_ref)), np.empty(len(i_ref))
    for k in range(len(i_ref)):
        core.step(u[k : k + 1])
        i[k], xv[k] = core.x[0, I_COIL], core.x[0, X_V]
    return i, xv


def triangle(amplitude: float, hz: float, seconds: float, dt: float) -> FloatArray:
    """A triangle wave of ``amplitude`` and frequency ``hz``, starting at 0 and rising."""
    t = np.arange(round(seconds / dt)) * dt
    phase = (t * hz + 0.25) % 1.0
    return amplitude * (4.0 * np.abs(phase - 0.5) - 1.0) * -1.0


# ------------------------------------------------------------------------------------------- the valve
def test_a_sub_threshold_sine_moves_no_spool() -> None:
    p = rig(threshold=0.005, hysteresis=0.0)
    t = np.arange(4000) * p.sim.dt_control
    amp = 0.9 * 0.005 * p.valve.i_max  # 90 % of the dead band
    i, xv = drive_current(p, amp * np.sin(2 * math.pi * 20.0 * t))
    assert np.max(np.abs(i)) > 0.8 * amp  # the coil did carry the sine
    assert np.max(np.abs(xv)) == 0.0  # and the spool did not move at all
    # above the threshold it moves
    _, xv2 = drive_current(p, 1.5 * 0.005 * p.valve.i_max * np.sin(2 * math.pi * 20.0 * t))
    assert np.max(np.abs(xv2)) > 1e-3


def branch_currents(i: FloatArray, xv: FloatArray, level: float) -> tuple[float, float]:
    """Currents where the spool crosses ``level`` on the rising and on the falling branch (last cycle)."""
    half = len(i) // 2
    i, xv = i[half:], xv[half:]
    up = np.flatnonzero((xv[:-1] < level) & (xv[1:] >= level))
    down = np.flatnonzero((xv[:-1] > level) & (xv[1:] <= level))
    assert up.size and down.size

    def at(k: int) -> float:
        f = (level - xv[k]) / (xv[k + 1] - xv[k])
        return float(i[k] + f * (i[k + 1] - i[k]))

    return at(int(up[-1])), at(int(down[-1]))


@pytest.mark.parametrize("hysteresis", [0.01, 0.03])
def test_the_hysteresis_loop_is_as_wide_as_the_parameter(hysteresis: float) -> None:
    """Slow triangle of +-10 % of rated current: at the same spool position the falling branch needs
    ``hysteresis * i_max`` more current than the rising one. The spool's own lag behind a ramp, ``2 zeta /
    omega_n`` (1.27 ms), widens the measured loop by twice the ramp's slope times that lag (2.5e-4 of rated
    current here), which the expected value includes."""
    p = rig(threshold=0.0, hysteresis=hysteresis)
    i_max = p.valve.i_max
    amplitude, hz = 0.1, 0.25
    i, xv = drive_current(p, triangle(amplitude * i_max, hz, 8.0, p.sim.dt_control))
    lag = 2.0 * p.valve.zeta / p.valve.omega_n
    expected = hysteresis + 2.0 * (4.0 * amplitude * hz) * lag
    for level in (0.02, 0.05, -0.03):
        up, down = branch_currents(i, xv, level)
        assert (up - down) / i_max == pytest.approx(expected, rel=0.005)


@pytest.mark.parametrize("bias", [0.01, -0.02])
def test_a_null_bias_shifts_the_zero_flow_current_by_exactly_that_much(bias: float) -> None:
    p = rig(threshold=0.002, hysteresis=0.02, null_bias=bias)
    i_max = p.valve.i_max
    # the centre of the loop (the mean of its two branches at the spool's null) is the zero-flow current
    i, xv = drive_current(p, triangle(0.1 * i_max, 0.25, 8.0, p.sim.dt_control))
    up, down = branch_currents(i, xv, 1e-4)
    up2, down2 = branch_currents(i, xv, -1e-4)
    centre = 0.25 * (up + down + up2 + down2)
    assert centre / i_max == pytest.approx(-bias, abs=2e-4)
    # and a steady current of -bias * i_max from rest gives no spool at all
    _, xv_null = drive_current(p, np.full(2000, -bias * i_max))
    assert np.max(np.abs(xv_null)) == 0.0


# ------------------------------------------------------------------------------------------- end stops
def test_the_eliminator_stops_at_the_end_of_the_cylinder() -> None:
    """The rated current drives the piston at full no-load speed (3.3 mm/s); it ends on its stop, compressing the
    cushion by no more than the relief pressure's force over the cushion's stiffness, and the flag says so."""
    p = lathe_env.default_params(1)
    p = p.replace(cut=p.cut.replace(b0=0.0), sim=p.sim.replace(latency_steps=0))
    core = TurningCore(1, p)
    core.reset(0, "steady", 0.0)
    u = np.array([p.valve.R * p.valve.i_max])
    stroke, flag = [], []
    for _ in range(round(8.0 * p.sim.control_hz)):
        out = core.step(u)
        stroke.append(out[0, OUT.STROKE])
        flag.append(out[0, OUT.AT_END_STOP])
    s, f = np.array(stroke), np.array(flag)
    hy = p.hydraulic
    squeeze = hy.A_p * hy.P_s / hy.k_stop  # at most the relief pressure's force on the cushion
    assert abs(s[-1]) > hy.stroke_max  # on the stop
    assert np.max(np.abs(s)) <= hy.stroke_max + 1.05 * squeeze
    assert f[-1] == 1.0 and f[0] == 0.0
    assert np.array_equal(f > 0, np.abs(s) > hy.stroke_max) or np.mean((f > 0) == (np.abs(s) > hy.stroke_max)) > 0.999


def impact_energy(substeps: int) -> tuple[float, float, float]:
    """The eliminator thrown at its stop at 0.3 m/s from 20 um before it (valve closed, no cut): the stored
    energy at the start, its largest value over the run, and at the end (0.1 s)."""
    p = lathe_env.default_params(1)
    p = p.replace(cut=p.cut.replace(b0=0.0), sim=p.sim.replace(latency_steps=0, substeps=substeps))
    core = TurningCore(1, p)
    core.reset(0, "steady", 0.0)
    x = core.x[0]
    x[X_E] = x[X_B] + p.hydraulic.stroke_max - 2e-5
    x[V_E] = 0.3
    e0 = float(energy(p, x))
    es = [e0]
    for _ in range(200):
        core.step(np.zeros(1))
        es.append(float(energy(p, core.x[0])))
    return e0, max(es), es[-1]


def test_an_impact_on_the_stop_dissipates_energy_and_its_error_converges() -> None:
    """Stiff contact with damping: the energy after the impact is below the start. The contact starts at the
    first sub-step that begins beyond the stop, so the energy may rise by up to the cushion's energy at one
    sub-step's penetration, ``k_stop (v h)^2 / 2``: that rise shrinks as the sub-step does (second order)."""
    rises = []
    for substeps in (10, 20, 40):
        e0, emax, eend = impact_energy(substeps)
        assert eend < 0.5 * e0
        rises.append((emax - e0) / e0)
    assert rises[0] < 0.1
    assert rises[2] < rises[0] / 4 or rises[2] < 1e-9


# ------------------------------------------------------------------------------------------- sensor filter
def test_the_accelerometer_filter_is_a_second_order_butterworth() -> None:
    """``a_meas / a_w`` of the linear part is ``1 / (1 + sqrt(2) s / w_f + (s / w_f)^2)``: -3 dB and -90 deg at
    the corner, 1 at low frequency."""
    p = lathe_env.default_params(1)
    lm = linear_model_v1(p)
    wf = 2 * math.pi * p.sensor.aa_cutoff_hz
    for f_hz in (20.0, 148.0, p.sensor.aa_cutoff_hz, 900.0):
        s = 2j * math.pi * f_hz
        x = np.linalg.solve(s * np.eye(lm.n_states) - lm.A, lm.b("F_mp"))
        a_w = lm.c("a_w") @ x + lm.d("a_w", "F_mp")
        a_m = lm.c("a_meas") @ x + lm.d("a_meas", "F_mp")
        expected = 1.0 / (1.0 + math.sqrt(2.0) * s / wf + (s / wf) ** 2)
        assert a_m / a_w == pytest.approx(expected, rel=1e-9)


def test_the_filter_drives_no_physical_state() -> None:
    lm = linear_model_v1(lathe_env.default_params(1))
    assert not np.any(lm.A[: PLANT_V1.n_core, PLANT_V1.n_core :])


# ------------------------------------------------------------------------------------------- latency
@pytest.mark.parametrize("lag", [1, 3])
def test_latency_is_the_command_sequence_delayed(lag: int) -> None:
    """With ``latency_steps = L`` the trajectory is, bit for bit, that of the commands shifted by L steps."""
    p = lathe_env.default_params(1)
    rng = np.random.default_rng(0)
    u = rng.uniform(-1.0, 1.0, 300)
    runs = []
    for latency, cmds in ((lag, u), (0, np.concatenate([np.zeros(lag), u[:-lag]]))):
        core = TurningCore(1, p.replace(sim=p.sim.replace(latency_steps=latency)))
        core.reset(0, "steady", 1e-6)
        runs.append(np.array([core.step(cmds[k : k + 1])[0].copy() for k in range(len(u))]))
    assert np.array_equal(runs[0], runs[1])


def test_a_batch_runs_one_rig_version() -> None:
    with pytest.raises(ValueError, match="same rig version"):
        TurningCore(2, [lathe_env.default_params(0), lathe_env.default_params(1)])
    core = TurningCore(1, lathe_env.default_params(1))
    with pytest.raises(ValueError, match="batch of their own"):
        core.set_params(0, lathe_env.default_params(0))


# ------------------------------------------------------------------------------------------- v1 -> v0
def ideal_v1(p0: TurningParams) -> TurningParams:
    """v0's machine and valve as a version-1 parameter set with every nonideality off (stops far away)."""
    return TurningParams(
        mech=p0.mech,
        valve=p0.valve,
        hydraulic=p0.hydraulic.replace(stroke_max=0.018),
        cut=p0.cut,
        sensor=p0.sensor.replace(aa_cutoff_hz=500.0),
        sim=p0.sim,
        version=1,
    )


def driven_d(p: TurningParams, seconds: float = 0.25) -> FloatArray:
    core = TurningCore(1, p)
    core.reset(0, "steady", 1e-6)
    n = round(seconds * p.sim.control_hz)
    t = np.arange(n) * p.sim.dt_control
    u = 0.2 * np.sin(2 * math.pi * 148.0 * t)  # a voltage that moves the valve, near the chatter frequency
    return np.array([core.step(u[k : k + 1])[0, OUT.D] for k in range(n)]) - core.d_eq(0)


def test_v1_with_an_ideal_valve_is_v0() -> None:
    """v1's spool is driven by the sub-step mean of the coil current instead of the current itself: the same
    physics held over a sub-step, so it agrees with v0 to well within the sub-step halving tolerance of the
    simulator (1e-3), and the difference shrinks with the sub-step."""
    p0 = lathe_env.default_params(0)
    diffs = []
    for substeps in (10, 20):
        q0 = p0.replace(sim=p0.sim.replace(substeps=substeps))
        d0, d1 = driven_d(q0), driven_d(ideal_v1(q0))
        diffs.append(np.max(np.abs(d1 - d0)) / np.max(np.abs(d0)))
    assert diffs[0] < 1e-3
    assert diffs[1] < diffs[0] / 2


def test_v1_linear_part_for_the_analysis_is_v0s_plus_the_filter() -> None:
    p0 = lathe_env.default_params(0)
    p1 = ideal_v1(p0)
    a0, a1 = linear_model(p0), PLANT_V1.linear_part(p1)
    assert np.array_equal(a1.A[:12, :12], a0.A)
    assert np.array_equal(a1.B[:12], a0.B)
    assert a1.inputs == a0.inputs


def test_passive_v1_keeps_the_oil_column_and_its_pressure() -> None:
    """With the valve closed the v1 cylinder is v0's hydraulic spring: the same pressure response to a holder
    kick, sample for sample to rounding."""
    outs = []
    for p in (lathe_env.default_params(0), ideal_v1(lathe_env.default_params(0))):
        core = TurningCore(1, p)
        core.reset(0, "steady", 0.0)
        core.x[0, V_B] = 1e-3
        outs.append(np.array([core.step(np.zeros(1))[0, OUT.F_EXT] for _ in range(200)]))
        assert core.x[0, P_L] != 0.0
    np.testing.assert_allclose(outs[1], outs[0], rtol=1e-9, atol=1e-12 * np.max(np.abs(outs[0])))
