r"""The paper's cascade PID (Fig. 7): outer loop on workpiece acceleration, inner loop on coil current.

Discrete at the env's control rate ``Ts = 1 / params.sim.control_hz``. With ``a`` the measured workpiece
acceleration [m/s^2] and ``i`` the measured coil current [A]::

    outer (set-point 0):   e_a = -a
                           I_a[k+1] = I_a[k] + ki_a Ts e_a                          (clamped, see below)
                           D_a[k]   = Tf/(Tf+Ts) D_a[k-1] - kd_a/(Tf+Ts) (a[k] - a[k-1])   (derivative on the
                                                                                    measurement, filtered)
                           i_ref    = sat(kp_a e_a + I_a + D_a, +-i_ref_max)
    inner:                 e_i = i_ref - i
                           u   = sat(kp_i e_i + I_i, +-u_max),   I_i[k+1] = I_i[k] + ki_i Ts e_i

Anti-windup on both loops by conditional integration (clamping): an integrator does not move further in the
direction that its saturated output already pushes. ``I_a`` is the integral of acceleration, i.e. a velocity
estimate; through the flow valve (``P_L' ~ x_v ~ i``) the proportional acceleration term acts as velocity
feedback of the actuator force, i.e. added damping of the workpiece mode.

The controller implements Stable-Baselines3's ``predict``: observations are batched (``(n_envs, obs_dim)``, the
env's default ``obs="measured"``: scaled acceleration and current first), each env's memory travels in
``state`` (``(n_envs, 5)``: ``I_a, D_a, a_prev, I_i, started``), and ``episode_start`` clears one env's memory.

The law only: its tuning (analytic objectives, the simulated v1 objective, the valve sweep) is
:mod:`agents.tuning.pid`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lathe_env.atomic import atomic_write
from lathe_env.params import TurningParams, default_params
from lathe_env.plant.rigs import rig_for
from lathe_env.statespace import StateSpace, zero_order_hold

__all__ = [
    "CENTRING_RAD_S",
    "GAINS_FILE",
    "GAINS_FILES",
    "GAINS_FILE_V1",
    "CascadePID",
    "PIDGains",
    "centring_gain",
    "default_gains",
    "gains_file",
]

#: The folder of the shipped gains files (``agents/``, beside the modules that have always read them).
_DATA = Path(__file__).parent.parent
#: Where :func:`agents.tuning.pid.tune` writes the tuned gains and :class:`CascadePID` reads them (rig version 0:
#: the paper's).
GAINS_FILE = _DATA / "pid_gains.json"
#: ... for the realistic rig (version 1; :func:`agents.tuning.pid.tune_v1`).
GAINS_FILE_V1 = _DATA / "pid_gains_v1.json"
#: ... for the realistic rig with the cutting process as it is (version 2; until it is tuned, v1's gains: the same
#: machine and controller hardware).
GAINS_FILE_V2 = _DATA / "pid_gains_v2.json"
#: The gains file of each rig version.
GAINS_FILES = {0: GAINS_FILE, 1: GAINS_FILE_V1, 2: GAINS_FILE_V2}
#: The version whose gains a rig version reads while it has no file of its own.
GAINS_FALLBACK = {2: 1}


def _g(default: float, unit: str, doc: str) -> Any:
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class PIDGains:
    """Gains of the cascade PID (SI units; see the module docstring for the law)."""

    kp_a: float = _g(1e-5, "A/(m/s^2)", "outer proportional gain: current reference per acceleration")
    ki_a: float = _g(0.0, "A/(m/s)", "outer integral gain (on the integral of acceleration, a velocity)")
    kd_a: float = _g(0.0, "A/(m/s^3)", "outer derivative gain, on the measurement")
    tf_a: float = _g(1e-3, "s", "time constant of the derivative filter")
    i_ref_max: float = _g(0.05, "A", "saturation of the current reference (u_max / R by default)")
    kp_i: float = _g(100.0, "V/A", "inner proportional gain: voltage per current error (< ~900: discrete limit)")
    ki_i: float = _g(0.0, "V/(A s)", "inner integral gain")
    kp_s: float = _g(0.0, "A/m", "stroke centring: current reference per metre of eliminator stroke (v1)")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"gains.{f.name} must be a finite number, got {v!r}")
        for name in ("tf_a", "i_ref_max"):
            if not getattr(self, name) > 0:
                raise ValueError(f"gains.{name} must be > 0, got {getattr(self, name)!r}")

    @classmethod
    def load(cls, path: str | os.PathLike[str] = GAINS_FILE) -> PIDGains:
        """Gains from a JSON file written by :meth:`save` (a ``gains`` object of field values)."""
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
        return cls(**{k: float(v) for k, v in data["gains"].items()})

    def save(self, path: str | os.PathLike[str], extra: dict[str, Any] | None = None) -> None:
        """Write the gains (with units and ``extra`` information) atomically as JSON."""
        data = {
            "gains": dataclasses.asdict(self),
            "units": {f.name: f.metadata["unit"] for f in dataclasses.fields(self)},
            **(extra or {}),
        }
        atomic_write(path, json.dumps(data, indent=2) + "\n")


def gains_file(version: int = 0) -> Path:
    """The gains file rig ``version`` reads: its own of :data:`GAINS_FILES`, or while it has none, that of the
    version :data:`GAINS_FALLBACK` names (v2: v1's, the same machine); it may not exist (built-in defaults)."""
    path = GAINS_FILES[version]
    if not path.exists() and version in GAINS_FALLBACK:
        return gains_file(GAINS_FALLBACK[version])
    return path


def default_gains(version: int = 0) -> PIDGains:
    """The tuned gains of rig ``version`` (:func:`gains_file`; the built-in defaults if no file exists)."""
    path = gains_file(version)
    return PIDGains.load(path) if path.exists() else PIDGains()


class CascadePID:
    """The paper's cascade PID as an SB3-style policy on the env's ``"measured"`` observation.

    On the realistic rig (version 1) it reads the filtered acceleration, the coil current and the stroke of the
    v1 observation, and the current reference gets the stroke-centring term ``-kp_s (x_e - x_b)``: a slow
    position loop on the eliminator (as active mass dampers have) that holds it off its end stops against the
    valve's null bias (:func:`centring_gain`, :data:`CENTRING_RAD_S`).

    Parameters
    ----------
    params:
        The machine the env simulates (for the control rate, the amplifier range, the observation scales and the
        rig version).
    gains:
        Controller gains; default: the tuned gains of the rig version of ``params`` (:data:`GAINS_FILES`).
    """

    N_MEM = 5

    def __init__(self, params: TurningParams | None = None, gains: PIDGains | None = None) -> None:
        self.params = default_params() if params is None else params
        self.version = self.params.version
        self.rig = rig_for(self.params)
        #: the eliminator's stroke is centred where the rig measures it (an LVDT on the cylinder)
        self._centres = "stroke" in self.rig.sensor_names
        self.gains = default_gains(self.version) if gains is None else gains
        self.Ts = self.params.sim.dt_control
        self.u_max = self.params.valve.u_max
        self.i_scale = self.params.valve.u_max / self.params.valve.R

    def initial_state(self, n_envs: int) -> NDArray[np.float64]:
        """Zeroed controller memory for ``n_envs`` envs."""
        return np.zeros((n_envs, self.N_MEM))

    def control(
        self,
        a: NDArray[np.float64],
        i: NDArray[np.float64],
        mem: NDArray[np.float64],
        stroke: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """One controller step from measured acceleration ``a`` [m/s^2], current ``i`` [A] and (v1) stroke [m]
        (all (n,)); updates ``mem`` (n, 5) in place and returns the voltage [V]."""
        g, Ts = self.gains, self.Ts
        I_a, D_a, a_prev, I_i, started = mem[:, 0], mem[:, 1], mem[:, 2], mem[:, 3], mem[:, 4]
        # no derivative kick at the first step of an episode
        a_prev = np.where(started > 0, a_prev, a)
        e_a = -a
        D_a = (g.tf_a / (g.tf_a + Ts)) * D_a - (g.kd_a / (g.tf_a + Ts)) * (a - a_prev)
        v_a = g.kp_a * e_a + I_a + D_a
        if stroke is not None and g.kp_s:
            v_a = v_a - g.kp_s * stroke
        i_ref = np.clip(v_a, -g.i_ref_max, g.i_ref_max)
        # clamping anti-windup: integrate unless saturated and the error pushes further out
        wind_a = (v_a != i_ref) & (np.sign(e_a * g.ki_a) == np.sign(v_a))
        I_a = np.where(wind_a, I_a, I_a + g.ki_a * Ts * e_a)
        e_i = i_ref - i
        v_i = g.kp_i * e_i + I_i
        u = np.clip(v_i, -self.u_max, self.u_max)
        wind_i = (v_i != u) & (np.sign(e_i * g.ki_i) == np.sign(v_i))
        I_i = np.where(wind_i, I_i, I_i + g.ki_i * Ts * e_i)
        mem[:, 0], mem[:, 1], mem[:, 2], mem[:, 3], mem[:, 4] = I_a, D_a, a, I_i, 1.0
        return u

    def discrete_state_space(self) -> StateSpace:
        """The controller without saturation as ``xc+ = Ad xc + Bd y``, ``u = Cd xc + Dd y`` with ``y = [a_w, i]``
        [m/s^2, A] on v0 and ``y = [a_meas, i, stroke]`` [m/s^2, A, m] on v1 (the inputs name the plant outputs
        it reads), ``u`` [V]; the state is ``(I_a, D_a[k-1], a[k-1], I_i)``; sampled every ``Ts``."""
        g, Ts = self.gains, self.Ts
        al = g.tf_a / (g.tf_a + Ts)
        be = g.kd_a / (g.tf_a + Ts)
        r = np.array([1.0, al, be, 0.0])  # i_ref = r . xc + (-kp_a - be) a
        ka = -g.kp_a - be
        Ad = np.zeros((4, 4))
        Bd = np.zeros((4, 2))
        Ad[0, 0], Bd[0, 0] = 1.0, -g.ki_a * Ts
        Ad[1, 1], Ad[1, 2], Bd[1, 0] = al, be, -be
        Bd[2, 0] = 1.0
        Ad[3] = g.ki_i * Ts * r
        Ad[3, 3] += 1.0
        Bd[3] = [g.ki_i * Ts * ka, -g.ki_i * Ts]
        Cd = g.kp_i * r + np.array([0.0, 0.0, 0.0, 1.0])
        Dd = np.array([g.kp_i * ka, -g.kp_i])
        inputs: tuple[str, ...] = (self.rig.acceleration, "i")
        if self._centres:
            # the stroke enters the current reference as -kp_s s, without memory
            Bd = np.column_stack([Bd, np.array([0.0, 0.0, 0.0, -g.ki_i * Ts * g.kp_s])])
            Dd = np.append(Dd, -g.kp_i * g.kp_s)
            inputs = (*inputs, "stroke")
        return StateSpace(
            Ad, Bd, Cd[None, :], Dd[None, :], Ts, inputs=inputs, outputs=("u",),
            states=("I_a", "D_a", "a_prev", "I_i"),
        )  # fmt: skip

    def frequency_response(self, omega: NDArray[np.float64]) -> tuple[NDArray[np.complex128], ...]:
        """One response per input of :meth:`discrete_state_space` (``(C_a, C_i)`` [V/(m/s^2)], [V/A] on v0, and
        ``C_s`` [V/m] on v1): the discrete law at ``z = e^{j omega Ts}`` times the zero-order hold
        ``(1 - e^{-j omega Ts}) / (j omega Ts)`` (see :class:`lathe_env.stability.LinearController`)."""
        ss = self.discrete_state_space()
        Ad, Bd, Cd, Dd, Ts = ss.A, ss.B, ss.C[0], ss.D[0], ss.dt
        m = Bd.shape[1]
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        z = np.exp(1j * w * Ts)
        X = np.linalg.solve(z[:, None, None] * np.eye(4) - Ad, np.broadcast_to(Bd, (w.size, 4, m)).astype(complex))
        C = np.einsum("j,wjk->wk", Cd, X) + Dd
        zoh = zero_order_hold(w, Ts)
        return tuple(C[:, j] * zoh for j in range(m))

    def predict(
        self,
        observation: NDArray[Any],
        state: NDArray[np.float64] | None = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """SB3's interface: actions ``(n, 1)`` in [-1, 1] (voltage / u_max) and the new controller memory."""
        sig = self.rig.decode(observation, self.params)  # the signals now, in SI units
        a, i = sig[self.rig.acceleration][:, 0], sig["i"][:, 0]
        n = a.shape[0]
        mem = self.initial_state(n) if state is None else np.array(state, dtype=np.float64, copy=True)
        if mem.shape != (n, self.N_MEM):
            raise ValueError(f"state must have shape ({n}, {self.N_MEM}), got {mem.shape}")
        if episode_start is not None:
            mem[np.asarray(episode_start, dtype=bool).reshape(n)] = 0.0
        stroke = sig["stroke"][:, 0] if self._centres else None
        u = self.control(a, i, mem, stroke)
        return (u / self.u_max).astype(np.float32)[:, None], mem


#: Crossover of the v1 PID's stroke-centring loop [rad/s] (about 1 Hz, far below the 148 Hz chatter). The
#: flow integrates to the stroke, ``s' = K_q i / (A_p i_max)``, and the proportional current loop passes a
#: reference at DC with the gain ``kp_i / (R + kp_i)`` (the coil's resistance against it), so the loop gain is
#: ``kp_s kp_i / (R + kp_i) K_q / (A_p i_max)``; a constant null bias ``b`` leaves a stroke offset of
#: ``b i_max (R + kp_i) / (kp_i kp_s) = b K_q / (A_p CENTRING_RAD_S)``: 80 um for 2 %.
CENTRING_RAD_S = 5.0


def centring_gain(p: TurningParams, kp_i: float) -> float:
    """The stroke-centring gain ``kp_s`` [A/m] that puts the centring loop's crossover at
    :data:`CENTRING_RAD_S` on the rig ``p`` with the inner-loop gain ``kp_i`` [V/A] (see there)."""
    v, hy = p.valve, p.hydraulic
    return CENTRING_RAD_S * (hy.A_p * v.i_max / hy.K_q) * (v.R + kp_i) / kp_i
