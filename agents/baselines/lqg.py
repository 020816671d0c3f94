r"""A model-based baseline: a discrete LQG (Kalman filter and LQR) on a finite model of the delayed cutting loop,
scheduled on what the machine knows (spindle speed, width of cut and, on the realistic rig, the tool's position
along the bar).

The design model
----------------
The rig's linear part (``plant_for(params).linear_part(params)``: the same equations the simulator integrates,
the valve's input stage by its linear part on version 1) is sampled with the controller's zero-order hold at the
control period ``Ts``. The regenerative cutting force, linearised about steady cutting,
``F = k_c (d(t - tau) - d(t))`` with ``k_c = b0 k_s`` and ``tau = 60 / rpm``, enters as in the
semi-discretisation (:mod:`lathe_env.analysis.semidiscretisation`) with one step per control period: the
``-k_c d(t)`` part exactly in the continuous matrix, the delayed ``d`` held over the period at its midpoint value,
linearly interpolated between the stored samples ``d[k - qi]`` and ``d[k - qi - 1]`` (``qi = floor(tau / Ts -
1/2)``). The discrete state is::

    z = [x (the plant's states that the voltage or the force reach and the sensors or d see),
         d[k-1] .. d[k-R] (the surface the tool left one revolution ago, R = qi + 2 samples [m]),
         the L commands not yet applied (the rig's latency, L = params.sim.latency_steps) [V],
         beta (v1 only: the valve's null shift, a fraction of rated current, constant)]

so ``z[k+1] = F z[k] + G u[k] + Gw w[k]`` with ``w`` a white force on the workpiece [N] (the process noise that
the Kalman filter weighs: chip-thickness variation, the cutting process), and the sensors
``y[k] = H z[k] + noise``: the workpiece acceleration and the coil current on v0 (``("a_w", "i")``, the PID's
signals), plus the stroke on v1 (``("a_meas", "i", "stroke")``: the filtered acceleration, the current, the LVDT),
each with the noise of ``params.sensor``. About 100-120 states at 1200-2000 rpm.

The controller
--------------
LQR: ``u = -K z`` minimising ``sum (d / d_ref)^2 + (s / s_ref)^2 + (u / u_ref)^2`` (``d`` the vibration at the
cut [m], ``s`` the stroke [m], v1 only; ``u`` the voltage [V]; :class:`LQGWeights`) on the model without ``beta``,
plus on v1 the feedforward ``-beta i_max / g_i`` (``g_i`` the coil's DC gain [A/V]) that cancels the null shift.
Kalman filter in the current-estimator form (``u[k]`` uses ``y[k]``, as the PID's law does)::

    z_hat[k]  = z_pri[k] + M (y[k] - H z_pri[k])
    u[k]      = sat(-K_e z_hat[k], +-u_max)
    z_pri[k+1] = F z_hat[k] + G u[k]             (the saturated voltage: the filter knows what was sent)

``M`` from the filter's Riccati equation with the process noise ``w`` and the sensor noise. Unsaturated it is the
linear controller ``xc+ = Ad xc + Bd y, u = Cd xc + Dd y`` with ``Ad = (F - G K_e)(I - M H)``,
``Bd = (F - G K_e) M``, ``Cd = -K_e (I - M H)``, ``Dd = -K_e M`` (:meth:`LQGDesign.discrete_state_space`): the
analysis (:func:`lathe_env.stability.lobes`, :func:`~lathe_env.stability.closed_loop_poles`,
:func:`~lathe_env.stability.sd_b_lim`) reads it as it reads the PID's.

Weights: the LQR's and the filter's weights trade nominal performance against robustness (a fast filter, a
large ``force_noise``, wins nominally and chatters with one more step of latency). :func:`agents.tuning.lqg.tune`
chooses them for the worst plant error of the robustness set on the model-selection grid
(``python train.py tune-lqg``; :data:`WEIGHTS_FILES`, read by :func:`default_weights`).

Scheduling: the machine knows the programmed speed and width of cut, and the carriage's position; the design for
each is cached. The model is always the *nominal* machine of ``params`` (never the run's drawn or varied plant):
the errors a real machine has stay errors for the LQG too. :meth:`LQG.schedule` sets the condition of every env
of a batch (:func:`lathe_env.evaluation.run_lockstep` calls it after each reset with the ``rpm``, ``b0`` and
``position`` of the reset's ``info``); an env never scheduled runs the design of ``params``' own condition.

Analytic lobes: at each speed the boundary of the scheduled controller is the largest ``b0`` whose design is
stable at ``b0`` (:meth:`LQG.b_lim`: bisection on the fixed design's analytic limit).

References
----------
Franklin, G. F., Powell, J. D., Workman, M. L., *Digital Control of Dynamic Systems*, 3rd ed., 1998, ch. 9
(the current estimator, LQG).
Insperger, T., Stepan, G., Semi-discretization method for delayed systems, Int. J. Numer. Meth. Engng 55 (2002).
"""

from __future__ import annotations

import json
import math
import os
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from agents.baselines.riccati import SOLVERS, dare
from agents.baselines.sparse import CooStack, filter_step
from lathe_env.analysis.frequency import measured_outputs
from lathe_env.params import TurningParams, default_params
from lathe_env.plant.maps import step_maps
from lathe_env.plant.process import force_noise_psd
from lathe_env.plant.rigs import RIGS, rig_for
from lathe_env.statespace import StateSpace, zero_order_hold
from lathe_env.workpiece import bar_at

__all__ = [
    "LQG",
    "WEIGHTS_FALLBACK",
    "WEIGHTS_FILES",
    "DelayedModel",
    "LQGDesign",
    "LQGWeights",
    "default_weights",
    "delayed_model",
    "design",
    "filter_force_noise",
]


#: The folder of the shipped weights files (``agents/``, beside the modules that have always read them).
_DATA = Path(__file__).parent.parent
#: Where :func:`agents.tuning.lqg.tune` writes the chosen weights of each rig version and :class:`LQG` reads them.
WEIGHTS_FILES = {0: _DATA / "lqg_weights.json", 1: _DATA / "lqg_weights_v1.json", 2: _DATA / "lqg_weights_v2.json"}
#: The version whose weights a rig version reads while it has no file of its own (v2: v1's, the same machine; its
#: filter's force noise comes from the force model, :func:`filter_force_noise`).
WEIGHTS_FALLBACK = {2: 1}

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

#: Designs kept for every :class:`LQG` of the process (least recently used dropped first; about 0.2 MB each at 100
#: states): the benchmark's and the held-out grid's 300 conditions of v1 fit, the LQG and the residual policies on
#: it share them (a design is a function of the nominal machine, the weights and the condition only), and a
#: residual's training, which draws a new condition every episode, does not grow them without bound.
DESIGN_CACHE = 512
_DESIGNS: OrderedDict[tuple[TurningParams, LQGWeights, tuple[float, float, float | None], str], LQGDesign] = (
    OrderedDict()
)

#: The sensors of each rig version, as its rig declares them (the PID's signals; v1 with the stroke).
SENSORS = {version: rig.sensor_names for version, rig in RIGS.items()}


@dataclass(frozen=True)
class LQGWeights:
    """The design's weights, in physical units (module docstring).

    ``d_ref`` [m], ``u_ref`` [V]: the LQR trades a vibration ``d_ref`` against a voltage ``u_ref`` one for one;
    ``s_ref`` [m]: the stroke that costs as much (v1; a large value leaves the eliminator's slow centring to the
    null-shift estimate). ``force_noise`` [N]: 1 sigma of the white force on the workpiece per control period that
    the Kalman filter assumes (against the sensors' own noise: larger = a faster, noisier filter);
    ``bias_walk`` [1/step]: 1 sigma of the null shift's random walk per control period (v1: how fast the filter
    may follow a drifting null).
    """

    d_ref: float = 1e-6
    u_ref: float = 1.0
    s_ref: float = 1e-3
    force_noise: float = 1.0
    bias_walk: float = 1e-5

    def __post_init__(self) -> None:
        for name, v in asdict(self).items():
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"LQGWeights.{name} must be a finite number > 0, got {v!r}")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> LQGWeights:
        """Weights from a JSON file with a ``weights`` object (written by :func:`agents.tuning.lqg.tune`)."""
        with open(path, encoding="utf-8") as fh:
            return cls(**{k: float(v) for k, v in json.load(fh)["weights"].items()})


def default_weights(version: int = 0) -> LQGWeights:
    """The weights :func:`agents.tuning.lqg.tune` chose for rig ``version`` (:data:`WEIGHTS_FILES`); the built-in
    :class:`LQGWeights` if the file is missing."""
    path = WEIGHTS_FILES[version]
    if not path.exists() and version in WEIGHTS_FALLBACK:
        return default_weights(WEIGHTS_FALLBACK[version])
    return LQGWeights.load(path) if path.exists() else LQGWeights()


def filter_force_noise(params: TurningParams, weights: LQGWeights) -> float:
    r"""The Kalman filter's force noise [N, 1 sigma per control period]: on a rig whose cutting force varies at
    random (version 2, ``cut.force_sigma > 0``), the held white force of the same low-frequency spectrum as the
    force model's, ``sqrt(2 pi S_F(0) / Ts) = F0 sigma sqrt(2 / (w_c Ts))``
    (:func:`lathe_env.plant.process.force_noise_psd`: flat through the structure's band); otherwise the tuned
    ``weights.force_noise``."""
    if not (rig_for(params).cutting_process and params.cut.force_sigma > 0):
        return weights.force_noise
    Ts = params.sim.dt_control
    return math.sqrt(2.0 * math.pi * float(force_noise_psd(params, 0.0)) / Ts)


@dataclass(frozen=True, eq=False)
class DelayedModel:
    """The sampled model of the delayed loop (module docstring): ``z+ = F z + G u + Gw w``, ``y = H z``, with
    ``d = c_d z`` [m] and the stroke ``s = c_s z`` [m] (zero row on v0); ``n_ctrl`` leading states are those the
    LQR sees (all but the null shift); ``y_noise`` the sensors' 1-sigma noise in the units of ``sensors``;
    ``i_dc`` the coil's DC gain [A/V] and ``i_max`` [A] (the null shift's feedforward)."""

    F: FloatArray
    G: FloatArray
    Gw: FloatArray
    H: FloatArray
    c_d: FloatArray
    c_s: FloatArray
    n_ctrl: int
    sensors: tuple[str, ...]
    y_noise: FloatArray
    Ts: float
    i_dc: float
    i_max: float


def _structural_keep(A: FloatArray, B: FloatArray, C: FloatArray) -> NDArray[np.int64]:
    """Indices of the states that the inputs ``B`` reach (through ``A``'s pattern) and that reach an output row
    of ``C``: the others (the eliminator's position on v0, which drives nothing and no sensor reads; the bar's
    absent second mode) are invisible to the loop and only cost the Riccati solvers their detectability."""
    n = A.shape[0]
    adj = A != 0.0  # adj[i, j]: state j drives state i
    reach = np.any(B != 0.0, axis=1)
    for _ in range(n):
        new = reach | np.any(adj[:, reach], axis=1)
        if np.array_equal(new, reach):
            break
        reach = new
    seen = np.any(C != 0.0, axis=0)
    for _ in range(n):
        new = seen | np.any(adj[seen, :], axis=0)
        if np.array_equal(new, seen):
            break
        seen = new
    return np.flatnonzero(reach & seen)


def delayed_model(params: TurningParams) -> DelayedModel:
    """The design model of ``params`` at its own speed and width of cut (module docstring)."""
    rig = rig_for(params)
    plant = rig.plant(params.bar.n_modes)
    lm = plant.linear_part(params)
    sensors = rig.sensor_names
    Cy_all = measured_outputs(lm, sensors)
    b_u, b_f, c_all = lm.b("u"), lm.b("F_mp"), lm.c("d")
    i_coil = lm.state("i")
    # the null shift moves the spool as a current of beta * i_max would: the current's column of A without the
    # coil's own row
    b_beta = lm.A[:, i_coil].copy() * params.valve.i_max
    b_beta[i_coil] = 0.0
    keep = _structural_keep(lm.A, np.column_stack([b_u, b_f]), np.vstack([Cy_all, c_all]))
    A = lm.A[np.ix_(keep, keep)]
    b_u, b_f, b_beta, c = b_u[keep], b_f[keep], b_beta[keep], c_all[keep]
    Cy = Cy_all[:, keep]
    scale = plant.state_scale[keep]
    n = keep.size
    Ts = params.sim.dt_control
    tau = params.cut.tau
    kc = params.cut.b0 * params.cut.k_t
    L = params.sim.latency_steps
    q = tau / Ts - 0.5  # the delayed midpoint of the period sits q samples back
    qi, qf = math.floor(q), q - math.floor(q)
    q0 = tau / Ts  # ... and the delayed sample at the sampling instant (the force the accelerometer feels)
    q0i, q0f = math.floor(q0), q0 - math.floor(q0)
    R = qi + 2
    # a valve with an input stage has a null shift, which the filter estimates as a constant state
    has_beta = plant.valve(params) is not None
    nz = n + R + L + (1 if has_beta else 0)
    ih, iq, ib = n, n + R, n + R + L
    P, Gm = step_maps(A - kc * np.outer(b_f, c), np.column_stack([kc * b_f, b_u, b_f, b_beta]), Ts, scale)

    def d_row(back: int) -> FloatArray:
        """The row of ``z`` that picks ``d[k - back]``."""
        r = np.zeros(nz)
        if back == 0:
            r[:n] = c
        else:
            r[ih + back - 1] = 1.0
        return r

    F = np.zeros((nz, nz))
    G = np.zeros(nz)
    F[:n, :n] = P
    F[:n] += np.outer(Gm[:, 0], (1.0 - qf) * d_row(qi) + qf * d_row(qi + 1))
    if L == 0:
        G[:n] = Gm[:, 1]
    else:
        F[:n, iq] += Gm[:, 1]  # the oldest pending command acts during this period
        F[iq : iq + L - 1, iq + 1 : iq + L] = np.eye(L - 1)
        G[iq + L - 1] = 1.0
    F[ih] = d_row(0)
    F[ih + 1 : ih + R, ih : ih + R - 1] = np.eye(R - 1)
    Gw = np.zeros(nz)
    Gw[:n] = Gm[:, 2]
    if has_beta:
        F[:n, ib] = Gm[:, 3]
        F[ib, ib] = 1.0
    # the sensors at the sampling instant: y = Cy x + D_f F, F = k_c (d(t - tau) - d)
    d_del = (1.0 - q0f) * d_row(q0i) + q0f * d_row(q0i + 1)
    H = np.zeros((len(sensors), nz))
    for m, name in enumerate(sensors):
        H[m, :n] = Cy[m]
        d_m = lm.d(name, "F_mp")
        if d_m:
            H[m] += kc * d_m * (d_del - d_row(0))
    c_s = np.zeros(nz)
    if "stroke" in sensors:
        c_s[:n] = lm.c("stroke")[keep]
    noise = params.sensor
    y_noise = np.array([getattr(noise, str(rig.channel(s).noise)) for s in sensors])
    # the coil's DC gain: L di/dt = u - R i (its row depends on itself and the voltage only)
    i_dc = float(-lm.b("u")[i_coil] / lm.A[i_coil, i_coil])
    return DelayedModel(
        F=F, G=G, Gw=Gw, H=H, c_d=d_row(0), c_s=c_s, n_ctrl=nz - (1 if has_beta else 0), sensors=sensors,
        y_noise=y_noise, Ts=Ts, i_dc=i_dc, i_max=params.valve.i_max,
    )  # fmt: skip


@dataclass(frozen=True, eq=False)
class LQGDesign:
    """One LQG design (module docstring): the filter's model ``F, G, H``, its gain ``M``, the control gain ``K``
    (over all of ``z``, the null shift's feedforward included), the voltage limit ``u_max`` [V] and the
    sensors' names. A :class:`lathe_env.stability.LinearController`."""

    F: FloatArray
    G: FloatArray
    H: FloatArray
    M: FloatArray
    K: FloatArray
    u_max: float
    sensors: tuple[str, ...]
    Ts: float

    def fused(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(F A1, F M, K A1, K M)`` with ``A1 = I - M H``: the law in terms of the prior ``z_pri`` and the
        sensors, ``u = -(K A1 z_pri + K M y)``, ``z_pri+ = F A1 z_pri + F M y + G u`` (:meth:`LQG.predict` runs it
        with ``u`` saturated; unsaturated it is :meth:`discrete_state_space`)."""
        A1 = np.eye(self.F.shape[0]) - self.M @ self.H
        return self.F @ A1, self.F @ self.M, self.K @ A1, self.K @ self.M

    def discrete_state_space(self) -> StateSpace:
        """The unsaturated controller ``xc+ = Ad xc + Bd y``, ``u = Cd xc + Dd y`` (``xc`` the filter's prior
        estimate; inputs the sensors, output ``u`` [V]): ``Ad = (F - G K) A1``, ``Bd = (F - G K) M``,
        ``Cd = -K A1``, ``Dd = -K M`` (:meth:`fused`)."""
        FA1, FM, KA1, KM = self.fused()
        return StateSpace(
            FA1 - np.outer(self.G, KA1), FM - np.outer(self.G, KM), -KA1[None, :], -KM[None, :], self.Ts,
            inputs=self.sensors, outputs=("u",),
        )  # fmt: skip

    def frequency_response(self, omega: ArrayLike) -> tuple[ComplexArray, ...]:
        """``C_m(e^{j omega Ts})`` times the zero-order hold, one array per sensor (as
        :meth:`agents.pid.CascadePID.frequency_response`), by :meth:`lathe_env.statespace.StateSpace.transfer`."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        C = self.discrete_state_space().transfer(np.exp(1j * w * self.Ts))[:, 0, :]
        zoh = zero_order_hold(w, self.Ts)
        return tuple(C[:, m] * zoh for m in range(C.shape[1]))


def design(params: TurningParams, weights: LQGWeights | None = None, solver: str = "schur") -> LQGDesign:
    """The LQG of ``params`` at its own speed and width of cut (module docstring); ``solver``: the Riccati
    solver (:data:`SOLVERS`)."""
    wts = LQGWeights() if weights is None else weights
    mdl = delayed_model(params)
    nc = mdl.n_ctrl
    F, G = mdl.F[:nc, :nc], mdl.G[:nc, None]
    Q = np.outer(mdl.c_d[:nc], mdl.c_d[:nc]) / wts.d_ref**2
    if np.any(mdl.c_s):
        Q = Q + np.outer(mdl.c_s[:nc], mdl.c_s[:nc]) / wts.s_ref**2
    Rw = np.array([[1.0 / wts.u_ref**2]])
    X = dare(F, G, Q, Rw, solver)
    K = np.linalg.solve(Rw + G.T @ X @ G, G.T @ X @ F)[0]
    if mdl.n_ctrl < mdl.F.shape[0]:
        # cancel the estimated null shift at DC: a current of -beta i_max needs a voltage of -beta i_max / g_i
        K = np.append(K, mdl.i_max / mdl.i_dc)
    W = np.outer(mdl.Gw, mdl.Gw) * filter_force_noise(params, wts) ** 2
    if mdl.n_ctrl < mdl.F.shape[0]:
        W[-1, -1] += wts.bias_walk**2
    # (the force noise reaches the v0 accelerometer directly too, a_w = ... + w / m_w: that cross-covariance is
    # left out, so the filter trusts the acceleration a little more than it should)
    if np.any(mdl.y_noise <= 0):
        names = ", ".join(n for n, v in zip(mdl.sensors, mdl.y_noise, strict=True) if v <= 0)
        raise ValueError(f"the LQG's Kalman filter needs sensor noise > 0 on every sensor it reads; zero on: {names}")
    # scale the sensors to unit noise for the solver (the gain is invariant to it)
    S = 1.0 / mdl.y_noise
    Hs = mdl.H * S[:, None]
    P = dare(mdl.F.T, Hs.T, W, np.eye(len(S)), solver)
    Ms = P @ Hs.T @ np.linalg.inv(Hs @ P @ Hs.T + np.eye(len(S)))
    M = Ms * S[None, :]
    return LQGDesign(F=mdl.F, G=mdl.G, H=mdl.H, M=M, K=K, u_max=params.valve.u_max, sensors=mdl.sensors, Ts=mdl.Ts)


class LQG:
    """The scheduled LQG as an SB3-style policy on the env's ``"measured"`` observation (module docstring).

    Parameters
    ----------
    params:
        The nominal machine the designs model (its control rate, valve, sensors, rig version; on v1 the bar,
        whose modes at the scheduled position it takes).
    weights:
        Design weights; default: those :func:`agents.tuning.lqg.tune` chose for the rig version
        (:func:`default_weights`).
    solver:
        The Riccati solver of the designs (:data:`SOLVERS`): ``"schur"`` (the shipped results') or ``"doubling"``
        (the machinist's benchmark, which designs thousands).
    sparse:
        Run the filter's big product on its non-zero entries (:mod:`agents.baselines.sparse`; the same law to the
        rounding of the sums, 10-20 x less memory a step on many envs) instead of dense (the shipped results').
    """

    def __init__(
        self,
        params: TurningParams | None = None,
        weights: LQGWeights | None = None,
        solver: str = "schur",
        sparse: bool = False,
    ) -> None:
        if solver not in SOLVERS:
            raise ValueError(f"LQG: solver must be one of {SOLVERS}, got {solver!r}")
        self.solver = solver
        self.sparse = bool(sparse)
        self.params = default_params() if params is None else params
        self.version = self.params.version
        self.rig = rig_for(self.params)
        self.weights = default_weights(self.version) if weights is None else weights
        self.u_max = self.params.valve.u_max
        self.i_scale = self.params.valve.u_max / self.params.valve.R
        self._scheduled: list[tuple[float, float, float | None]] = []
        self._stacked: dict[str, Any] = {}
        self._stacked_key: tuple[tuple[float, float, float | None], ...] | None = None

    def machine(self, rpm: float, b0: float, position: float | None = None) -> TurningParams:
        """The nominal machine at a condition: speed ``rpm`` [1/min], width of cut ``b0`` [m] and, on v1, the
        bar's modes at ``position`` [m from the tailstock end]."""
        p = self.params if position is None or not self.rig.along_bar else bar_at(self.params, position)
        return p.replace(cut=p.cut.replace(rpm=float(rpm), b0=float(b0)))

    def design_for(self, rpm: float, b0: float, position: float | None = None) -> LQGDesign:
        """The design at a condition (:meth:`machine`), cached for the process (:data:`DESIGN_CACHE`)."""
        cond = (round(float(rpm), 6), round(float(b0) * 1e9) / 1e9, None if position is None else round(position, 6))
        if not self.rig.along_bar:  # the bar's modes do not depend on the tool's position
            cond = (cond[0], cond[1], None)
        solver = getattr(self, "solver", "schur")  # an LQG pickled before the solver was a choice
        key = (self.params, self.weights, cond, solver)
        if key in _DESIGNS:
            _DESIGNS.move_to_end(key)
        else:
            _DESIGNS[key] = design(self.machine(*cond), self.weights, solver)
            if len(_DESIGNS) > DESIGN_CACHE:
                _DESIGNS.popitem(last=False)
        return _DESIGNS[key]

    @property
    def designs(self) -> dict[tuple[float, float, float | None], LQGDesign]:
        """The cached designs of this LQG's machine and weights, by condition ``(rpm, b0, position)``."""
        return {
            c: d
            for (p, w, c, sv), d in _DESIGNS.items()
            if w == self.weights and sv == self.solver and (p is self.params or p == self.params)
        }

    def discrete_state_space(self) -> StateSpace:
        """The design at ``params``' own condition (:class:`lathe_env.stability.LinearController`)."""
        return self.design_for(self.params.cut.rpm, self.params.cut.b0).discrete_state_space()

    def frequency_response(self, omega: ArrayLike) -> tuple[ComplexArray, ...]:
        """... and its frequency response."""
        return self.design_for(self.params.cut.rpm, self.params.cut.b0).frequency_response(omega)

    def schedule(self, rpm: ArrayLike, b0: ArrayLike, position: ArrayLike | None = None) -> None:
        """Set each env's condition (arrays of ``n_envs``: speeds [1/min], widths of cut [m], positions [m]);
        the next :meth:`predict` with ``episode_start`` runs their designs."""
        r, b = np.atleast_1d(np.asarray(rpm, dtype=float)), np.atleast_1d(np.asarray(b0, dtype=float))
        x: Sequence[float | None] = (
            [None] * r.size if position is None else list(np.atleast_1d(np.asarray(position, dtype=float)))
        )
        if not (r.size == b.size == len(x)):
            raise ValueError(
                f"schedule: rpm, b0 and position must have one entry per env, got {r.size}, {b.size}, {len(x)}"
            )
        if np.any(~np.isfinite(r) | (r <= 0)) or np.any(~np.isfinite(b) | (b < 0)):
            raise ValueError("schedule: rpm must be finite and > 0 and b0 finite and >= 0")
        self._scheduled = [
            (float(a), float(c), None if p is None else float(p)) for a, c, p in zip(r, b, x, strict=True)
        ]

    def _stack(self, n: int) -> dict[str, Any]:
        """The designs of ``n`` envs stacked (zero-padded to the largest state: a padded state stays 0), so one
        batched product per step serves all; rebuilt when the schedule changes."""
        conds = self._scheduled if len(self._scheduled) == n else [(self.params.cut.rpm, self.params.cut.b0, None)] * n
        key = tuple(conds)
        if self._stacked_key != key:
            designs = [self.design_for(*c) for c in conds]
            N = max(d.F.shape[0] for d in designs)
            p = designs[0].H.shape[0]
            # fused: u = -(K A1 zp + K M y), zp+ = F A1 zp + F M y + G u with A1 = I - M H (one batched product
            # of the big matrices a step: the step is memory-bound, 5 ms for 420 envs of 92 states)
            sparse = getattr(self, "sparse", False)
            shapes = (("FM", (n, N, p)), ("G", (n, N)), ("KA1", (n, N)), ("KM", (n, p)))
            st: dict[str, Any] = {k: np.zeros(shape) for k, shape in shapes}
            st["N"] = N
            if not sparse:
                st["FA1"] = np.zeros((n, N, N))
            fa1 = []
            for e, d in enumerate(designs):
                k = d.F.shape[0]
                FA1, st["FM"][e, :k], st["KA1"][e, :k], st["KM"][e] = d.fused()
                if sparse:
                    fa1.append(FA1)
                else:
                    st["FA1"][e, :k, :k] = FA1
                st["G"][e, :k] = d.G
            if sparse:  # the delay line's shift is most of F A1: its non-zero entries only (agents.baselines.sparse)
                st["FA1"] = CooStack.of(fa1, N)
            self._stacked, self._stacked_key = st, key
        return self._stacked

    def predict(
        self,
        observation: NDArray[Any],
        state: FloatArray | None = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], FloatArray]:
        """SB3's interface: actions ``(n, 1)`` in [-1, 1] (voltage / u_max) and the filter's memory (each env's
        prior estimate ``z_pri``, ``(n, N)``; ``None`` or ``episode_start`` start it at 0: the cutting
        equilibrium)."""
        sig = self.rig.decode(observation, self.params)  # the signals now, in SI units
        y = np.column_stack([sig[s][:, 0] for s in self.rig.sensor_names])  # in the design's sensor order
        n = y.shape[0]
        st = self._stack(n)
        N = st["N"]
        zp = np.zeros((n, N)) if state is None or np.shape(state) != (n, N) else np.array(state, dtype=np.float64)
        if episode_start is not None:
            zp[np.asarray(episode_start, dtype=bool).reshape(n)] = 0.0
        FA1 = st["FA1"]
        if isinstance(FA1, CooStack):  # the whole step in one compiled pass (agents.baselines.sparse)
            u, zp = filter_step(FA1, st["FM"], st["G"], st["KA1"], st["KM"], zp, y, self.u_max)
        else:
            u = np.clip(
                -(np.einsum("ni,ni->n", st["KA1"], zp) + np.einsum("ni,ni->n", st["KM"], y)), -self.u_max, self.u_max
            )
            zp = np.matmul(FA1, zp[:, :, None])[:, :, 0] + np.einsum("nij,nj->ni", st["FM"], y) + st["G"] * u[:, None]
        return (u / self.u_max).astype(np.float32)[:, None], zp

    def sent(self, state: FloatArray, planned: ArrayLike, sent: ArrayLike) -> FloatArray:
        """The filter's memory after :meth:`predict` when another voltage than its own went to the valve.

        ``state`` is what :meth:`predict` returned with its action ``planned``; ``sent`` is the action that
        was applied (both ``(n, 1)`` or ``(n,)``, voltage / u_max; a residual policy's sum,
        :mod:`agents.residual`). The prior is ``z_pri[k+1] = F z_hat[k] + G u[k]`` with the voltage really
        sent, so it moves by ``G (sent - planned) u_max``: the filter knows what the valve was told, and an
        added voltage is not mistaken for a disturbance of the plant."""
        n = np.shape(state)[0]
        st = self._stack(n)
        du = (np.asarray(sent, dtype=np.float64) - np.asarray(planned, dtype=np.float64)).reshape(n) * self.u_max
        return np.asarray(state, dtype=np.float64) + st["G"] * du[:, None]

    def b_lim(self, rpm: float, *, position: float | None = None, rtol: float = 2e-3) -> float:
        """The scheduled controller's analytic stability limit [m] at ``rpm`` [1/min]: the largest ``b0`` whose
        own design is stable at ``b0``, by bisection to ``rtol`` on the semi-discretisation's spectral radius
        (:func:`lathe_env.stability.sd_spectral_radius`: the sampled loop with its hold and latency exact). Not
        the frequency-domain lobes: a design made for cutting at ``b0`` may be unstable without cutting, which
        those lobes assume stable. ``position`` [m]: the tool's place along the bar (v1)."""
        from lathe_env import stability

        def stable(b: float) -> bool:
            return (
                stability.sd_spectral_radius(self.machine(rpm, b, position), b, self.design_for(rpm, b, position)) < 1.0
            )

        lo = float(stability.b_lim(self.machine(rpm, self.params.cut.b0, position), rpm, df_hz=0.25))
        if not stable(lo):
            return 0.0
        hi = 2.0 * lo
        while stable(hi):
            lo, hi = hi, 2.0 * hi
            if hi > 1e3 * lo:
                break
        while hi - lo > rtol * hi:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        return lo
